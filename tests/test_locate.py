"""Point location (divroute.locate): the grid against a brute-force test of every triangle,
on the dense mesh and the navmesh, for points inside, exactly on edges and vertices, a
rounding error away from them, outside, in holes and in the sliver the meshed boundary cuts
off; and the mesh's snapping of the sliver onto its boundary."""

import threading

import numpy as np
import pytest
import shapely

from divroute import OutsideDomainError, ParameterError, gallery
from divroute.locate import Locator, edge_lines
from divroute.mesh import Mesh, barycentric, triangulate
from divroute.navmesh import coarse_triangulation


def reference_lines(V, F):
    """The edge lines by numpy, the same operations as the kernels' (so the same bits)."""
    P = V[F]
    a, b = np.roll(P, -1, axis=1), np.roll(P, -2, axis=1)
    e = b - a
    length = np.sqrt(e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1])
    nx, ny = -e[..., 1] / length, e[..., 0] / length
    return np.stack([nx, ny, -(nx * a[..., 0] + ny * a[..., 1])], axis=-1)


def brute_force(V, F, P, tol):
    """The locator's rule by testing every triangle: the lowest-numbered triangle all of
    whose signed edge distances are >= 0, else the lowest-numbered one where they are
    >= -tol, else -1."""
    G = reference_lines(V, F)
    out = np.empty(len(P), np.int64)
    for s in range(0, len(P), 250):
        x, y = P[s:s + 250, 0, None], P[s:s + 250, 1, None]
        exact = np.ones((len(x), len(F)), bool)
        near = np.ones((len(x), len(F)), bool)
        for e in range(3):
            d = G[:, e, 0] * x + G[:, e, 1] * y + G[:, e, 2]  # (n, t), the kernels' order
            exact &= d >= 0
            near &= d >= -tol
        first_exact = np.where(exact.any(axis=1), exact.argmax(axis=1), -1)
        first_near = np.where(near.any(axis=1), near.argmax(axis=1), -1)
        out[s:s + 250] = np.where(first_exact >= 0, first_exact, first_near)
    return out


def hard_points(mesh, n, rng):
    """n points: uniform over the grown bounding box (inside, outside, in holes), mesh
    vertices, points on edges (midpoints and random fractions), points a fraction of the
    tolerance off vertices and off boundary edges (both sides), and points in the sliver
    beyond the boundary (half the snap distance out)."""
    V, tol = mesh.vertices, mesh.tolerance
    T = mesh.topology
    lo, hi = V.min(axis=0), V.max(axis=0)
    pad = 0.05 * (hi - lo)
    parts = [rng.uniform(lo - pad, hi + pad, (n // 4, 2)),
             V[rng.integers(0, len(V), n // 8)]]
    E = T.edges[rng.integers(0, len(T.edges), n // 8)]
    a, b = V[E[:, 0]], V[E[:, 1]]
    parts.append(0.5 * (a + b))
    parts.append(a + rng.uniform(0, 1, (len(E), 1)) * (b - a))
    parts.append(V[rng.integers(0, len(V), n // 10)] + rng.normal(scale=tol, size=(n // 10, 2)))
    B = T.boundary_edges[rng.integers(0, len(T.boundary_edges), n // 10)]
    a, b = V[B[:, 0]], V[B[:, 1]]
    d = b - a
    out = np.stack([d[:, 1], -d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
    mid = a + rng.uniform(0.1, 0.9, (len(B), 1)) * d
    parts.append(mid + out * rng.uniform(-2 * tol, 2 * tol, (len(B), 1)))
    parts.append(mid + out * 0.5 * mesh.snap_distance)
    P = np.concatenate(parts)
    return np.concatenate([P, rng.uniform(lo, hi, (n - len(P), 2))])


@pytest.fixture(scope="module")
def dense():
    return triangulate(gallery.get("holes5"), 6000)


@pytest.fixture(scope="module")
def nav():
    return coarse_triangulation(triangulate(gallery.get("holes5"), 6000))


def test_edge_lines_are_numpys_bits(dense):
    np.testing.assert_array_equal(edge_lines(dense.vertices, dense.triangles),
                                  reference_lines(dense.vertices, dense.triangles))


@pytest.mark.parametrize("which", ["dense", "nav"])
def test_against_brute_force(which, request):
    mesh = request.getfixturevalue(which)
    P = hard_points(mesh, 10_000, np.random.default_rng(11))
    loc = mesh.locator
    want = brute_force(mesh.vertices, mesh.triangles, P, mesh.tolerance)
    got = loc.find(P)
    np.testing.assert_array_equal(got, want)
    # Every case occurs: exact hits, tolerance-only hits, misses; and the single-point
    # kernel and the small-batch path (unsorted) agree with the sorted batch.
    G = reference_lines(mesh.vertices, mesh.triangles)
    D = np.einsum("nek,nk->ne", G[np.maximum(got, 0), :, :2], P) + G[np.maximum(got, 0), :, 2]
    exact = (D >= 0).all(axis=1) & (got >= 0)
    assert exact.sum() > 1000 and (~exact & (got >= 0)).sum() > 10 and (got < 0).sum() > 1000
    sample = np.arange(0, len(P), 37)
    assert [loc.triangle_at(x, y) for x, y in P[sample]] == got[sample].tolist()
    np.testing.assert_array_equal(np.concatenate([loc.find(P[s:s + 100])
                                                  for s in range(0, 2000, 100)]), got[:2000])
    # A vertex goes to the lowest-numbered triangle around it that holds it exactly.
    v = 17
    around = mesh.topology.vertex_triangles(v)
    t = loc.triangle_at(*mesh.vertices[v])
    assert t in around and t == min(u for u in around if (G[u] @ [*mesh.vertices[v], 1] >= 0).all())


def test_points_outside_the_grid_and_not_finite(dense):
    loc = dense.locator
    V = dense.vertices
    far = np.array([[1e300, 0.0], [-1e300, -1e300], [V[:, 0].max() + 1.0, V[0, 1]],
                    [np.nan, 0.0], [0.0, np.inf], [np.inf, np.inf]])
    assert loc.find(far).tolist() == [-1] * len(far)
    assert loc.triangle_at(np.nan, np.nan) == -1
    assert loc.find(np.zeros((0, 2))).shape == (0,)


def test_mesh_snaps_the_sliver_and_refuses_the_rest(dense):
    m = dense
    rng = np.random.default_rng(2)
    P = hard_points(m, 4000, rng)
    loc = m.locator.find(P)
    tri, Q = m.find_triangles(P, m.snap_distance)
    inside = loc >= 0
    np.testing.assert_array_equal(tri[inside], loc[inside])
    np.testing.assert_array_equal(Q[inside], P[inside])
    # Outside the grown triangles: the triangle of the nearest boundary edge within the snap
    # distance (brute force over the boundary edges), moved onto that edge.
    E, owner = m.topology.boundary_edges, m.topology.boundary_owner
    lines = shapely.linestrings(m.vertices[E])
    out = np.flatnonzero(~inside)
    dist = shapely.distance(shapely.points(P[out])[:, None], lines[None, :])
    nearest = dist.min(axis=1)
    near = nearest <= m.snap_distance
    assert near.sum() > 300 and (~near).sum() > 300
    assert (tri[out[~near]] == -1).all()
    hit = out[near]
    # The chosen triangle owns an edge at the nearest distance, and the point moved onto it.
    for n, d in zip(hit, nearest[near]):
        owned = np.flatnonzero(owner == tri[n])
        assert np.isclose(dist[np.searchsorted(out, n), owned].min(), d, rtol=1e-9, atol=0)
        assert np.linalg.norm(Q[n] - P[n]) == pytest.approx(d, rel=1e-9, abs=1e-15)
    # locate: weights that rebuild the moved points; the far points refused, named.
    t, W = m.locate(P[hit])
    np.testing.assert_array_equal(t, tri[hit])
    rebuilt = np.einsum("ij,ijk->ik", W, m.vertices[m.triangles[t]])
    np.testing.assert_allclose(rebuilt, Q[hit], atol=1e-12 * np.ptp(m.vertices))
    with pytest.raises(OutsideDomainError, match="outside the domain"):
        m.locate(P[out[~near][:3]])


def test_hole_points_are_outside(dense):
    dom = gallery.get("holes5")
    holes = [shapely.Polygon(h) for h in dom.holes]
    P = np.concatenate([gallery.points_inside(
        type(dom)(np.asarray(h.exterior.coords)[:-1]), 200, seed=i) for i, h in enumerate(holes)])
    # Well inside the holes (farther than the snap distance from their rings).
    rings = [h.exterior for h in holes]
    far = np.array([min(r.distance(shapely.Point(p)) for r in rings) for p in P])
    P = P[far > 2 * dense.snap_distance]
    assert len(P) > 500
    assert (dense.locator.find(P) == -1).all()
    assert (dense.find_triangles(P, dense.snap_distance)[0] == -1).all()


def test_thread_safe_and_rebuilt_after_pickling(dense):
    import pickle

    P = hard_points(dense, 20_000, np.random.default_rng(4))
    want = dense.locator.find(P)
    results = [None] * 4

    def work(i):
        results[i] = dense.locator.find(P[i::4])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for i in range(4):
        np.testing.assert_array_equal(results[i], want[i::4])
    again = pickle.loads(pickle.dumps(dense))
    assert "locator" not in again.__dict__
    np.testing.assert_array_equal(again.locator.find(P), want)


def test_small_cases_and_refusals():
    # Two triangles sharing the diagonal: a point on it goes to the lower-numbered one that
    # holds it exactly; each triangle's interior to itself; outside to -1.
    V = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    m = Mesh(V, np.array([[0, 1, 2], [0, 2, 3]]), (), (), None)
    loc = m.locator
    assert loc.find([[0.7, 0.2], [0.2, 0.7], [1.5, 0.5], [-1e-3, 0.5]]).tolist() == [0, 1, -1, -1]
    on = loc.find([[0.5, 0.5], [0.25, 0.25], [0.0, 0.0], [1.0, 1.0]])
    assert on.tolist() == brute_force(V, m.triangles, np.array(
        [[0.5, 0.5], [0.25, 0.25], [0.0, 0.0], [1.0, 1.0]]), m.tolerance).tolist()
    assert set(on.tolist()) <= {0, 1}
    # A point a tenth of the tolerance outside is held; ten tolerances out, not.
    assert loc.triangle_at(0.5, -0.1 * m.tolerance) == 0
    assert loc.triangle_at(0.5, -10 * m.tolerance) == -1
    assert "Locator(triangles=2" in repr(loc) and loc.nbytes > 0
    empty = Locator.from_triangles(V, np.zeros((0, 3), np.int64), 0.0)
    assert empty.find(V).tolist() == [-1] * 4
    with pytest.raises(ParameterError, match="index the 4 vertices"):
        Locator.from_triangles(V, [[0, 1, 4]], 0.0)
    with pytest.raises(ParameterError, match="tolerance"):
        Locator.from_triangles(V, [[0, 1, 2]], -1.0)
    with pytest.raises(ParameterError, match="shape"):
        Locator.from_triangles(V, [0, 1, 2], 0.0)


def test_locate_checked_equals_locate_and_the_plain_weights(dense):
    """The route's fast path gives locate's triangles and weights bit for bit, for points in
    triangles (its compiled weights) and in the sliver (it falls back), and the weights are
    the numpy formula's, clipped and renormalised."""
    m = dense
    P = hard_points(m, 4000, np.random.default_rng(5))
    tri, Q = m.find_triangles(P, m.snap_distance)
    ok = tri >= 0
    P, tri, Q = np.ascontiguousarray(P[ok]), tri[ok], Q[ok]
    W0 = np.clip(barycentric(m.vertices[m.triangles[tri]], Q), 0.0, None)
    W0 /= W0.sum(axis=1, keepdims=True)
    t, W = m.locate(P)
    np.testing.assert_array_equal(t, tri)
    np.testing.assert_array_equal(W, W0)
    for i in range(0, len(P) - 1, 7):  # as routes call it: two points at a time
        pair = np.ascontiguousarray(P[i:i + 2])
        t2, W2 = m.locate_checked(pair)
        np.testing.assert_array_equal(t2, t[i:i + 2])
        np.testing.assert_array_equal(W2, W[i:i + 2])


def test_locator_of_huge_coordinates_neither_overflows_nor_hangs():
    """A model file's vertex mutated to 1e200 (the fuzzer): the grid's cell size came from
    the product of the extents, which overflowed (a numpy warning, then a bogus grid)."""
    from divroute.errors import ParameterError
    from divroute.locate import Locator

    V = np.array([[0.0, 0.0], [1e149, 0.0], [0.0, 1e149]])
    F = np.array([[0, 1, 2]])
    loc = Locator.from_triangles(V, F, 0.0)
    assert loc.triangle_at(1e148, 1e148) == 0 and loc.triangle_at(-1e148, 1e148) == -1
    for big in (1e160, 1e308):  # squares overflow; 2e308 is not even a float
        with pytest.raises(ParameterError, match="span less than 1e"):
            Locator.from_triangles(np.array([[-big, 0.0], [big, 0.0], [0.0, big]]), F, 0.0)


@pytest.mark.parametrize("name", gallery.names())
def test_surely_inside_never_vouches_for_a_point_the_polygon_does_not_contain(name):
    """The route's fast inside test (NavMesh.surely_inside, on the navmesh of the domain's
    own rings) says True only for points shapely's exact test puts strictly inside: on
    hard points (vertices, edges, a rounding error off them, outside, in holes), points
    1e-13 of the extent inside boundary edges, and exactly on them; and it does vouch for
    nearly every point well inside, which is what makes it worth having."""
    dom = gallery.get(name)
    nav = coarse_triangulation(dom)
    poly = dom.to_shapely()
    rng = np.random.default_rng(3)
    P = hard_points(nav, 6000, rng)
    V = nav.vertices
    extent = float(np.ptp(V, axis=0).max())
    B = nav.topology.boundary_edges[rng.integers(0, len(nav.topology.boundary_edges), 600)]
    a, b = V[B[:, 0]], V[B[:, 1]]
    d = b - a
    inward = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.linalg.norm(d, axis=1)[:, None]
    mid = a + rng.uniform(0, 1, (len(B), 1)) * d
    P = np.concatenate([P, mid, a, mid + inward * 1e-13 * extent,
                        mid + inward * rng.uniform(-1e-11, 1e-11, (len(B), 1)) * extent])
    sure = np.array([nav.surely_inside(p) for p in P])
    contained = shapely.contains_xy(poly, P[:, 0], P[:, 1])
    assert not (sure & ~contained).any(), P[sure & ~contained][:5]
    # Random points (on no edge of the navmesh) 1e-6 of the extent or more inside.
    U = rng.uniform(V.min(axis=0), V.max(axis=0), (3000, 2))
    deep = shapely.contains_xy(poly, U[:, 0], U[:, 1]) & (
        shapely.distance(poly.boundary, shapely.points(U)) > 1e-6 * extent)
    assert np.mean([nav.surely_inside(u) for u in U[deep]]) > 0.99 and deep.sum() > 1000
    # Both points at once: True only when both are.
    i, o = np.flatnonzero(sure)[0], np.flatnonzero(~contained)[0]
    assert nav.surely_inside(P[[i, i]]) and not nav.surely_inside(P[[i, o]])
    assert not nav.surely_inside(np.array([[np.nan, 0.0], P[i]]))
