import numpy as np
import pytest
from scipy.spatial import cKDTree

from divroute import gallery
from divroute.errors import OutsideDomainError, ParameterError
from divroute.mesh import (
    SIMPLIFY_FRACTION,
    Mesh,
    _resample_loop,
    _resample_loops,
    barycentric_gradients_plain,
    cached_per_mesh,
    load_kernels,
    mesh_spacing,
    point_at_arclength,
    simplified_loops,
    triangulate,
)
from divroute.partition import make_partition


def _topological_boundary(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    u, c = np.unique(E, axis=0, return_counts=True)
    return np.unique(u[c == 1])


@pytest.mark.parametrize("name", gallery.names())
@pytest.mark.parametrize("k", [1000, 8000])
def test_vertex_count_angles_and_boundary(name, k):
    dom = gallery.get(name)
    m = triangulate(dom, k)
    assert abs(m.n_vertices - k) <= 0.15 * k
    assert m.min_angle() >= 25.0 - 1e-6
    # The recorded boundary loops are exactly the topological boundary of the mesh.
    assert np.array_equal(_topological_boundary(m.triangles), m.boundary)
    assert len(m.loop_vertices) == dom.n_holes + 1
    # Arclength positions are increasing along each loop and within its length.
    for s, L in zip(m.loop_arclength, m.loops.lengths):
        assert np.all(np.diff(s) > 0) and s[0] >= 0 and s[-1] < L
    # Triangles are counter-clockwise, non-degenerate, and cover the domain's area.
    assert m.triangle_areas.min() > 0
    assert m.triangle_areas.sum() == pytest.approx(dom.area, rel=2e-3)


def test_partition_points_are_mesh_vertices():
    dom = gallery.get("holes3")
    h = mesh_spacing(dom.area, 5000)
    loops = simplified_loops(dom, h)
    part = make_partition(loops, 20)
    m = triangulate(dom, 5000, loops=loops, marks=part.marks(len(loops.loops)), spacing=h)
    d, _ = cKDTree(m.vertices).query(part.points)
    assert d.max() < 1e-9 * dom.diameter


def test_boundary_vertices_lie_on_loops():
    dom = gallery.get("nonconvex")
    m = triangulate(dom, 3000)
    for li, (idx, s) in enumerate(zip(m.loop_vertices, m.loop_arclength)):
        P = point_at_arclength(m.loops.loops[li], s)
        np.testing.assert_allclose(m.vertices[idx], P, atol=1e-9 * dom.diameter)


def test_scale_invariance_of_meshing():
    dom = gallery.get("holes3")
    from divroute.domain import Domain

    big = Domain(dom.outer * 1e6 + 3e6, [h * 1e6 + 3e6 for h in dom.holes])
    small = Domain(dom.outer * 1e-6, [h * 1e-6 for h in dom.holes])
    a, b, c = (triangulate(d, 2000) for d in (dom, big, small))
    assert abs(a.n_vertices - b.n_vertices) <= 0.02 * a.n_vertices
    assert abs(a.n_vertices - c.n_vertices) <= 0.02 * a.n_vertices


def test_locate_many_points_against_brute_force():
    dom = gallery.get("holes5")
    m = triangulate(dom, 4000)
    pts = gallery.points_inside(dom, 500, seed=3)
    tri, W = m.locate(pts)
    assert np.all(W >= 0) and np.allclose(W.sum(1), 1)
    recon = np.einsum("ij,ijk->ik", W, m.vertices[m.triangles[tri]])
    np.testing.assert_allclose(recon, pts, atol=1e-9 * dom.diameter)


def test_locate_outside_names_point():
    m = triangulate(gallery.get("holes3"), 2000)
    hole_pt = np.asarray(gallery.get("holes3").to_shapely().interiors[0].centroid.coords)[0]
    with pytest.raises(OutsideDomainError, match="outside"):
        m.locate([[1e3, 1e3]])
    with pytest.raises(OutsideDomainError, match=f"{hole_pt[0]:.4g}"[:4]):
        m.locate([hole_pt])


def test_bad_parameters():
    dom = gallery.get("disk")
    with pytest.raises(ParameterError, match="at least 100"):
        triangulate(dom, 50)
    with pytest.raises(ParameterError, match="min_angle"):
        triangulate(dom, 1000, min_angle=40)


def test_large_mesh_count():
    m = triangulate(gallery.get("office"), 60_000)
    assert abs(m.n_vertices - 60_000) <= 0.15 * 60_000


def test_barycentric_one_formula_two_forms():
    """The vectorised weights and the descent's scalar form are the same operations: equal
    bit for bit, unclipped; Mesh.barycentric clips and renormalises them."""
    from divroute.mesh import barycentric, barycentric_point

    m = triangulate(gallery.get("holes3"), 2000)
    rng = np.random.default_rng(4)
    tri = rng.integers(0, len(m.triangles), 300)
    T = m.vertices[m.triangles[tri]]
    Z = T.mean(axis=1) + rng.normal(scale=0.05, size=(300, 2))  # some outside
    W = barycentric(T, Z)
    for i in range(300):
        np.testing.assert_array_equal(barycentric_point(T[i], Z[i]), W[i])
    np.testing.assert_allclose(np.einsum("ij,ijk->ik", W, T), Z, atol=1e-12)
    assert (W < 0).any()
    C = m.barycentric(Z, tri)
    assert np.all(C >= 0) and np.allclose(C.sum(1), 1)
    inside = np.all(W >= 0, axis=1)
    np.testing.assert_allclose(C[inside], W[inside], atol=1e-15)
    np.testing.assert_array_equal(m.barycentric(T[:, 1], tri), np.tile([0, 1, 0], (300, 1)))


def test_nearest_interior_corner_and_interior_corners():
    m = triangulate(gallery.get("office"), 3000)
    F, V, B = m.triangles, m.vertices, m.is_boundary
    rng = np.random.default_rng(1)
    tri = np.concatenate([rng.integers(0, len(F), 200),
                          np.flatnonzero(B[F].all(axis=1))])  # all corners on the boundary
    W = rng.dirichlet(np.ones(3), len(tri))
    got = m.nearest_interior_corner(tri, W)
    for t, w, v in zip(tri, W, got):
        p = w @ V[F[t]]
        cand = [c for c in F[t] if not B[c]] or list(F[t])
        assert v == min(cand, key=lambda c: np.linalg.norm(V[c] - p))
    assert m.nearest_interior_corner(int(tri[0]), W[0]).shape == (1,)
    T = m.topology
    for t in tri[:50]:
        inner = m.interior_corners(t)
        ring = m.interior_corners(t, ring=True)
        around = set(F[t].tolist()).union(*(T.neighbours(v).tolist() for v in F[t]))
        want_ring = sorted(v for v in around if not B[v]) or sorted(F[t].tolist())
        assert ring.tolist() == want_ring
        want = [c for c in F[t] if not B[c]]
        assert inner.tolist() == (want if want else want_ring)


def test_find_triangles_never_raises_and_pickle_drops_caches():
    import pickle

    m = triangulate(gallery.get("holes3"), 2000)
    hole_pt = np.asarray(gallery.get("holes3").to_shapely().interiors[0].centroid.coords)[0]
    V = m.vertices
    e = m.topology.boundary_edges[0]
    edge_pt = 0.5 * (V[e[0]] + V[e[1]])
    out = edge_pt + 1e-3 * m.tolerance * (V[e[1]] - V[e[0]])[::-1] * [1, -1]
    tri, moved = m.find_triangles([[1e3, 1e3], hole_pt, V[5], edge_pt, out], m.tolerance)
    assert tri[0] == -1 and tri[1] == -1 and tri[2] >= 0 and tri[3] >= 0 and tri[4] >= 0
    assert 5 in m.triangles[tri[2]]
    assert np.linalg.norm(moved[4] - out) <= m.tolerance
    assert m.tolerance == pytest.approx(1e-9 * np.hypot(*np.ptp(V, axis=0)))
    m.locate(V[:3])
    _ = m.topology, m.adjacency
    copy = pickle.loads(pickle.dumps(m))
    assert set(copy.__dict__) == {"vertices", "triangles", "loop_vertices", "loop_arclength",
                                  "loops", "info"}
    np.testing.assert_array_equal(copy.locate(V[:3])[0], m.locate(V[:3])[0])


@pytest.mark.parametrize("name", ["holes5", "office"])
def test_barycentric_gradients_are_their_plain_twin(name):
    """The compiled gradients, bit for bit the numpy formula (no fastmath), and a gradient's
    dot product with the edges out of its corner is -1 and 0 (barycentric coordinates)."""
    m = triangulate(gallery.get(name), 3000)
    G = m.barycentric_gradients
    want = barycentric_gradients_plain(m.vertices, m.triangles)
    assert G.shape == (len(m.triangles), 3, 2) and G.dtype == np.float64
    assert G.tobytes() == want.tobytes()
    P = m.vertices[m.triangles]
    for i in range(3):
        to_next = P[:, (i + 1) % 3] - P[:, i]
        np.testing.assert_allclose(np.einsum("ij,ij->i", G[:, i], to_next), -1.0, atol=1e-9)
        np.testing.assert_allclose(np.einsum("ij,ij->i", G[:, (i + 1) % 3],
                                             P[:, (i + 2) % 3] - P[:, i]), 0.0, atol=1e-9)
    assert m.barycentric_gradients is G


def test_load_kernels_leaves_no_mesh_behind():
    load_kernels()  # the kernels the topology, locator and gradients run: loaded or compiled
    load_kernels()


class _Slow:
    """Instances whose cached value waits for an event (for the lock test)."""

    calls = 0

    def __init__(self, gate):
        self.gate = gate

    @cached_per_mesh
    def value(self):
        """The value."""
        type(self).calls += 1
        self.gate.wait(30)
        return id(self)


def test_cached_properties_of_one_mesh_do_not_wait_for_another_meshs():
    """functools.cached_property in Python 3.11 holds one lock for every instance: a thread
    deriving one mesh's topology made the navmesh's wait.  One lock per instance: another
    instance goes on, two first uses of one instance derive it once."""
    import threading

    blocked, free = threading.Event(), threading.Event()
    free.set()
    slow, fast = _Slow(blocked), _Slow(free)
    got = []
    threads = [threading.Thread(target=lambda: got.append(slow.value)) for _ in range(2)]
    for t in threads:
        t.start()
    other = threading.Thread(target=lambda: got.append(fast.value))
    other.start()
    other.join(5)
    assert not other.is_alive() and got == [id(fast)]  # it did not wait for the other one
    blocked.set()
    for t in threads:
        t.join()
    assert got == [id(fast), id(slow), id(slow)] and _Slow.calls == 2  # once each
    assert _Slow.value.__doc__ == "The value." and isinstance(Mesh.topology, cached_per_mesh)


def _loops_to_resample(rng):
    """Rings of the gallery and of a random grid, and awkward ones: a zero-length edge, a
    repeated vertex, edges of many lengths, a ring far from the origin."""
    from divroute.maps.raster import grid_to_domain

    loops = [L for name in gallery.names() for L in gallery.get(name).loops]
    loops += list(grid_to_domain(rng.random((30, 30)) > 0.2).loops)
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    loops += [np.insert(sq, 2, sq[1], axis=0), sq * 1e-7, sq * 37.3 + 1e6,
              np.column_stack([np.cos(t := np.sort(rng.uniform(0, 6.2, 40))), np.sin(t)])]
    return [np.ascontiguousarray(L, dtype=np.float64) for L in loops]


def _marks_for(loops, rng):
    """Partition points as the partitions make them: none, a loop's start (arclength 0, a
    corner), corners and points between them, a guard just before each, and positions
    given outside [0, length) or twice."""
    from divroute.mesh import _ring_cumlength

    out = []
    for i, P in enumerate(loops):
        cum = _ring_cumlength(P)
        kind = i % 5
        if kind == 4:  # many, as on a long outer ring: clusters, repeats, the ends
            t = rng.uniform(-0.1, 1.1, 150) * cum[-1]
            out.append(np.concatenate([t, t[:20], np.nextafter(t[20:40], np.inf),
                                       [0.0, cum[-1], np.nextafter(cum[-1], 0)]]))
        elif kind == 0:
            out.append(np.zeros(0))
        elif kind == 1:
            out.append(np.zeros(1))
        elif kind == 2:
            t = np.sort(np.concatenate([rng.choice(cum[:-1], 3), rng.uniform(0, cum[-1], 3)]))
            out.append(np.sort(np.concatenate([t, t - 0.01 * cum[-1]])))
        else:
            out.append(np.array([-0.25, 0.5, 0.5, 1.25]) * cum[-1])
    return out


def test_min_angle_is_the_plain_one(rng):
    """The compiled quality check equals the angle-by-angle numpy one: gallery meshes, with
    and without excluded corners, a degenerate triangle (NaN), every corner excluded."""
    from divroute.mesh import _min_angle, _min_angle_plain

    for name in gallery.names():
        m = triangulate(gallery.get(name), 3000)
        V, F = m.vertices, m.triangles
        W = V + rng.normal(0, 0.2 * np.sqrt(gallery.get(name).area / 3000), V.shape)
        for P in (V, W):  # the mesh, and its vertices moved (smaller angles, other corners)
            for sharp in (None, m.info["sharp_corners"], np.arange(0, len(V), 5),
                          np.unique(F[F[:, 0] % 3 == 0])):
                assert _min_angle(P, F, sharp) == _min_angle_plain(P, F, sharp)
    V = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])  # the second has two equal vertices
    assert np.isnan(_min_angle(V, F)) and np.isnan(_min_angle_plain(V, F))
    assert _min_angle(V, F[:1], np.arange(3)) == _min_angle_plain(V, F[:1], np.arange(3)) \
        == np.inf
    assert _min_angle(V, F[:1]) == pytest.approx(45.0)


def test_nearest_mark_is_the_minimum_over_all_marks(rng):
    """The sorted-neighbour search gives the distances of the comparison with every mark."""
    from divroute.mesh import _cyclic_diff, _nearest_mark

    period = 7.3
    for trial in range(30):
        count = int(rng.integers(1, 300))
        marks = np.mod(rng.uniform(-2, 10, count), period)
        if trial % 3 == 0:  # clusters: repeats, neighbours an ulp apart, both ends
            marks = np.concatenate([marks, marks[:5], np.nextafter(marks[:5], np.inf),
                                    [0.0, period, np.nextafter(period, 0)]])
        s = np.sort(np.concatenate([rng.uniform(0, period, 2000), marks[:10], [0.0]]))
        full = np.min(np.abs(_cyclic_diff(s[:, None], marks[None, :], period)), axis=1)
        np.testing.assert_array_equal(_nearest_mark(s, marks, period), full)


def test_batched_resampling_is_the_plain_one_bit_for_bit(rng):
    """The compiled resampling of the loops, with and without marks, equals
    :func:`_resample_loop` exactly, so meshes do not change."""
    loops = _loops_to_resample(rng)
    for spacing in (0.013, 0.1, 0.77, 5.0):
        marks = _marks_for(loops, rng)
        Q, S = _resample_loops(loops, spacing, marks)
        for P, m, q, a in zip(loops, marks, Q, S):
            q0, a0 = _resample_loop(P, spacing, m)
            np.testing.assert_array_equal(a, a0)
            np.testing.assert_array_equal(q, q0)


def _orient_like_one(ring, ref):
    """The plain reference, one ring at a time (the former loop)."""
    def area(P):
        x, y = P[:, 0], P[:, 1]
        return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))

    if np.sign(area(ring)) != np.sign(area(ref)):
        ring = ring[::-1]
    start = np.flatnonzero(np.all(ring == ref[0], axis=1))
    if len(start):
        return np.roll(ring, -int(start[0]), axis=0)
    return np.roll(ring, -int(np.lexsort((ring[:, 1], ring[:, 0]))[0]), axis=0)


def test_simplified_loops_orient_like_the_domain_ring_by_ring(rng):
    """All rings at once, as the plain one-ring reference: orientation, start vertex (kept,
    or the least when the simplification dropped it) and vertices."""
    import shapely

    from divroute.maps.raster import grid_to_domain

    doms = [gallery.get(name) for name in gallery.names()]
    doms.append(grid_to_domain(rng.random((40, 40)) > 0.25))
    for dom in doms:
        for spacing in (0.05 * dom.diameter, 1e-4 * dom.diameter):
            got = simplified_loops(dom, spacing).loops
            simple = shapely.simplify(dom.to_shapely(), SIMPLIFY_FRACTION * spacing)
            rings = [np.asarray(simple.exterior.coords)[:-1]]
            rings += [np.asarray(r.coords)[:-1] for r in simple.interiors]
            assert len(got) == len(rings) == len(dom.loops)
            for g, ring, ref in zip(got, rings, dom.loops):
                np.testing.assert_array_equal(g, _orient_like_one(ring, np.asarray(ref)))
    # Reversed rings, moved starts and dropped start vertices, in one call.
    from divroute.domain import oriented_rings

    refs = [np.asarray(L) for L in doms[-1].loops]
    rings = []
    for i, L in enumerate(refs):
        R = np.roll(L, int(rng.integers(len(L))), axis=0)
        R = R[::-1] if i % 2 else R
        rings.append(np.delete(R, int(np.flatnonzero((R == L[0]).all(axis=1))[0]), axis=0)
                     if i % 3 == 0 and len(R) > 3 else R)
    got = oriented_rings(np.concatenate(rings), np.array([len(r) for r in rings]))
    for g, ring, ref in zip(got, rings, refs):
        np.testing.assert_array_equal(g, _orient_like_one(ring, ref))


def _grid_with_passages():
    """48 x 48 cells, 20 % blocked at random: at k = 4000 the mesh spacing is about a cell,
    so Triangle spans the 1-cell gaps from wall to wall."""
    from divroute.maps.raster import grid_to_domain

    free = np.random.default_rng(1).random((48, 48)) >= 0.2
    return grid_to_domain(free, cell=1.0)


def _interior_components(m):
    from scipy.sparse.csgraph import connected_components

    inter = np.flatnonzero(~m.is_boundary)
    return connected_components(m.adjacency.tocsr()[inter][:, inter], directed=False)[0]


def _chords_reference(F, boundary, segments):
    seg = {tuple(sorted(map(int, e))) for e in segments}
    ears, edges = set(), set()
    for tri in F.tolist():
        sides = [tuple(sorted((tri[i], tri[(i + 1) % 3]))) for i in range(3)]
        on = [e in seg for e in sides]
        if all(boundary[v] for v in tri) and sum(on) == 2:
            ears.add(sides[on.index(False)])
        edges.update(e for e, s in zip(sides, on)
                     if not s and boundary[e[0]] and boundary[e[1]])
    return sorted(edges - ears)


def test_passage_chords_are_the_plain_rule(monkeypatch):
    import divroute.mesh as mesh_mod

    monkeypatch.setattr(mesh_mod, "_PASSAGE_ROUNDS", 0)
    m = triangulate(_grid_with_passages(), 4000)
    assert m.info["passage_vertices"] == 0 and _interior_components(m) > 20
    segments = np.concatenate([np.stack([lv, np.roll(lv, -1)], axis=1)
                               for lv in m.loop_vertices])
    got = mesh_mod.passage_chords(m.triangles, m.is_boundary, segments)
    want = _chords_reference(m.triangles, m.is_boundary, segments)
    assert len(want) > 100 and got.tolist() == [list(e) for e in want]


def test_passage_vertices_join_the_interior():
    """Every 1-cell gap gets interior vertices: the interior vertices form one component,
    so the walk and the descent can cross every passage; the mesh keeps its angle bound."""
    from divroute.mesh import _min_angle

    m = triangulate(_grid_with_passages(), 4000)
    assert m.info["passage_vertices"] > 100 and _interior_components(m) == 1
    assert _min_angle(m.vertices, m.triangles, m.info["sharp_corners"]) >= 25 - 1e-6


def test_passage_vertices_survive_the_fallback_without_d(monkeypatch):
    """Where the passage mesh breaks the angle bound with Triangle's D switch, it is meshed
    again without D with every passage vertex found so far (forced here: the angle checks
    pass until the passages are added, then fail)."""
    import divroute.mesh as mesh_mod

    found, real = [], mesh_mod._with_passages

    def with_passages(tr, A, flags, result, extra):
        out = real(tr, A, flags, result, extra)
        found.append(len(out[1]))
        return out

    monkeypatch.setattr(mesh_mod, "_with_passages", with_passages)
    monkeypatch.setattr(mesh_mod, "_min_angle", lambda V, F, sharp=None: 0.0 if found else 90.0)
    m = triangulate(_grid_with_passages(), 4000)
    assert len(found) == 2 and found[0] > 100 and m.info["conforming_delaunay"] is False
    assert m.info["passage_vertices"] == found[1] >= found[0]
    assert _interior_components(m) == 1


def test_loop_lengths_and_hole_points_equal_the_plain_loops(rng):
    """The compiled loop lengths and the vectorised points inside the holes (Triangle's
    hole switch) are exactly the former per-loop values."""
    from shapely.geometry import Polygon

    from divroute.mesh import BoundaryLoops, _hole_points, _ring_cumlength

    loops = _loops_to_resample(rng)
    bl = BoundaryLoops(tuple(loops))
    np.testing.assert_array_equal(bl.lengths, [_ring_cumlength(L)[-1] for L in loops])
    centre, scale = np.array([0.3, -2.0]), 7.5
    want = [[(p.x - centre[0]) / scale, (p.y - centre[1]) / scale]
            for p in (Polygon(H).representative_point() for H in loops[1:])]
    np.testing.assert_array_equal(_hole_points(None, bl, centre, scale), want)
    assert _hole_points(None, BoundaryLoops((loops[0],)), centre, scale).shape == (0, 2)


def test_loops_kept_whole_stay_whole_at_finer_spacings(rng):
    """The build reuses the loops when simplification dropped nothing (planner.build's
    vertex-count rounds): then it drops nothing at any finer spacing either. Checked on
    grid maps (right angles only) and on rings with nearly collinear vertices, where a
    coarse spacing drops some and a fine one none."""
    from divroute import Domain
    from divroute.maps.raster import grid_to_domain
    from divroute.mesh import simplified_loops

    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    wobbly = Domain(np.column_stack([np.cos(t), np.sin(t)]) * 10)
    seen_whole = 0
    for dom in (grid_to_domain(rng.random((40, 40)) > 0.2), gallery.get("office"), wobbly):
        total = sum(len(L) for L in dom.loops)
        whole = None
        for h in (5.0, 1.0, 0.3, 0.1, 0.03, 0.01):
            loops = simplified_loops(dom, h)
            if whole is not None:
                assert len(loops.loops) == len(whole.loops)
                for a, b in zip(loops.loops, whole.loops):
                    np.testing.assert_array_equal(a, b)
            elif sum(len(L) for L in loops.loops) == total:
                whole, seen_whole = loops, seen_whole + 1
    assert seen_whole == 3


def test_vertex_order_follows_a_hilbert_curve(monkeypatch):
    """On a grid the order visits every cell once, each step to a side neighbour (the
    Hilbert curve's defining property); on a mesh, neighbours get nearby indices."""
    import divroute.mesh as mesh_module

    monkeypatch.setattr(mesh_module, "_HILBERT_BITS", 4)
    xs, ys = np.meshgrid(np.arange(16.0), np.arange(16.0))
    V = np.c_[xs.ravel(), ys.ravel()]
    order = mesh_module._locality_order(V)
    assert sorted(order.tolist()) == list(range(256))
    steps = np.abs(np.diff(V[order], axis=0)).sum(axis=1)
    assert (steps == 1).all()
    monkeypatch.undo()
    m = triangulate(gallery.get("office"), 20_000)
    src = np.repeat(np.arange(m.n_vertices), np.diff(m.topology.indptr))
    gap = np.abs(m.topology.indices - src)
    assert np.median(gap) <= 8 and np.percentile(gap, 90) < 0.02 * m.n_vertices


def test_simplification_only_shrinks_free_space():
    """A vertex within the tolerance of its neighbours' chord is dropped where that cuts
    free space off (the outer ring bulging out, a notch of a hole) and kept where it would
    give an obstacle's corner to free space (a hole bulging out): the meshed free space lies
    within the domain, so a path in the mesh never enters an obstacle (a QA sweep measured
    up to 8.8 mm inside on a map of 1,200 convex obstacles at k = 20k)."""
    import shapely

    from divroute.domain import Domain

    spacing = 1.0
    tol = SIMPLIFY_FRACTION * spacing
    e = 0.4 * tol
    outer = [(0, 0), (5, -e), (10, 0), (10, 10), (0, 10)]  # bulges out of the domain
    hole_out = [(2, 2), (3, 2), (4, 2), (4, 4), (2, 4)]
    hole_out[1] = (3, 2 - e)  # bulges into free space: an obstacle's corner
    hole_in = [(6, 6), (7, 6 + e), (8, 6), (8, 8), (6, 8)]  # a notch of the obstacle
    d = Domain(outer, [hole_out, hole_in])
    L = simplified_loops(d, spacing)
    kept = {tuple(map(float, p)) for loop in L.loops for p in loop}
    assert (5.0, -e) not in kept and (7.0, 6 + e) not in kept  # free space shrinks there
    assert (3.0, 2 - e) in kept  # the obstacle keeps its corner
    meshed = shapely.Polygon(L.loops[0], list(L.loops[1:]))
    assert meshed.is_valid
    assert meshed.difference(d.to_shapely()).area <= 1e-12
    m = triangulate(d, 3000)
    inside = shapely.contains_xy(d.to_shapely().buffer(1e-9), *m.vertices.T)
    assert inside.all()


def test_a_tiny_part_far_from_the_origin_is_refused_naming_the_precision():
    """A 2 mm star at UTM-like coordinates: back from Triangle's unit box, its smallest
    triangles are a few float64 roundings high (the Laplacian divided by zero areas, with
    numpy's warnings and an error about a matrix "A"). Refused before, with the magnitude and
    the remedy; the same part at the origin builds, as does a 2 cm one far away."""
    import warnings

    import divroute
    from divroute import Domain, InvalidDomainError

    t = np.linspace(0, 2 * np.pi, 20, endpoint=False)
    r = np.where(np.arange(20) % 2 == 0, 1.0, 0.3)

    def star(x0, y0, size):
        return Domain(np.c_[x0 + size * r * np.cos(t), y0 + size * r * np.sin(t)], [])

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning on the way
        with pytest.raises(InvalidDomainError, match=r"too small for float64 at coordinates "
                                                     r"of magnitude 5e\+06 .*move the domain "
                                                     r"near the origin"):
            divroute.build(star(5e5, 5e6, 1e-3), vertices=8000, coords=8)
        assert divroute.build(star(0.0, 0.0, 1e-3), vertices=8000, coords=8).n_vertices > 0
        p = divroute.build(star(5e5, 5e6, 1e-2), vertices=8000, coords=8)
        assert p.route((5e5, 5e6), (5e5 + 5e-3, 5e6)).reached
