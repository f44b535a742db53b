import numpy as np
import pytest

from divroute import gallery
from divroute.errors import ParameterError
from divroute.mesh import BoundaryLoops, triangulate
from divroute.partition import basis_values, edge_partition, make_partition, uniform_partition


def _loops(name):
    dom = gallery.get(name)
    return dom, BoundaryLoops(tuple(np.asarray(L, float) for L in dom.loops))


def test_uniform_spread_over_loops_in_proportion():
    dom, loops = _loops("holes5")
    n = 40
    p = uniform_partition(loops, n)
    assert p.n == n
    counts = np.bincount(p.loop, minlength=len(loops.loops))
    assert counts.min() >= 1
    quota = n * loops.lengths / loops.lengths.sum()
    assert np.all(np.abs(counts - quota) <= 1.0 + 1e-9)
    # Equal arclength within each loop, starting at the loop's start vertex.
    for li in range(len(loops.loops)):
        s = p.arclength[p.loop == li]
        assert s[0] == 0.0
        np.testing.assert_allclose(np.diff(np.r_[s, loops.lengths[li]]),
                                   loops.lengths[li] / counts[li])
    np.testing.assert_allclose(p.points[0], dom.outer[0])
    np.testing.assert_allclose(p.segment_lengths.sum(), loops.lengths.sum())


def test_uniform_at_least_one_per_loop_even_for_tiny_holes():
    dom, loops = _loops("office")
    p = uniform_partition(loops, len(loops.loops))
    assert np.array_equal(np.bincount(p.loop), np.ones(len(loops.loops)))
    with pytest.raises(ParameterError, match="number of boundary loops"):
        uniform_partition(loops, len(loops.loops) - 1)


def test_deterministic():
    _, loops = _loops("holes3")
    a, b = uniform_partition(loops, 17), uniform_partition(loops, 17)
    assert np.array_equal(a.points, b.points)


def test_edge_rule():
    dom, loops = _loops("nonconvex")
    n_edges = sum(len(L) for L in loops.loops)
    p = edge_partition(loops, 5)
    assert p.n == n_edges  # one per edge; n is only a lower bound
    # Every polygon vertex is a partition point.
    for V in dom.loops:
        d = np.min(np.linalg.norm(p.points[:, None] - np.asarray(V)[None], axis=2), axis=0)
        assert d.max() < 1e-12
    L = 0.7
    q = edge_partition(loops, max_segment_length=L)
    assert q.segment_lengths.max() < L
    r = edge_partition(loops, 3 * n_edges)
    assert r.n >= 3 * n_edges and r.n <= 3 * n_edges + n_edges


def test_bad_rule():
    _, loops = _loops("disk")
    with pytest.raises(ParameterError, match="uniform, edges"):
        make_partition(loops, 5, "random")


@pytest.mark.parametrize("basis", ["box", "tent", "gaussian"])
@pytest.mark.parametrize("name", ["disk", "holes3", "office"])
def test_basis_rows_sum_to_one(basis, name):
    dom = gallery.get(name)
    m = triangulate(dom, 2500)
    p = uniform_partition(m.loops, 12)
    G = basis_values(p, m.loop_vertices, m.loop_arclength, basis)
    assert G.shape == (len(m.boundary), p.n)
    assert G.min() >= 0
    np.testing.assert_allclose(np.asarray(G.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    if basis == "box":
        # Each boundary vertex in exactly one segment, the one whose arc holds it.
        assert np.all(np.diff(G.indptr) == 1)


def test_box_segment_membership_half_open():
    dom = gallery.get("disk")
    m = triangulate(dom, 2000)
    p = uniform_partition(m.loops, 6)
    seg = p.segment_of(0, np.array([0.0, p.arclength[1] - 1e-12, p.arclength[1],
                                    m.loops.lengths[0] - 1e-9]))
    assert seg.tolist() == [0, 0, 1, 5]


def _segment_queries(p, rng):
    """Positions on every loop, in shuffled order: each segment's start (a tie), just
    before it, 0, just below the loop's length, and random ones."""
    loops, pos = [], []
    for li in range(len(p.loop_lengths)):
        starts = p.arclength[p.loop == li]
        L = p.loop_lengths[li]
        q = np.concatenate([starts, np.nextafter(starts, -np.inf).clip(0), [0.0, L * (1 - 1e-12)],
                            rng.uniform(0, L, 5)])
        loops.append(np.full(len(q), li))
        pos.append(q)
    loops, pos = np.concatenate(loops), np.concatenate(pos)
    perm = rng.permutation(len(pos))
    return loops[perm], pos[perm]


def test_segments_of_is_segment_of_loop_by_loop(rng):
    from divroute.maps.raster import grid_to_domain
    from divroute.mesh import BoundaryLoops
    from divroute.partition import cluster_partition

    grid = rng.random((30, 30)) > 0.15
    fl = BoundaryLoops(tuple(np.asarray(r) for r in grid_to_domain(grid).loops))
    disk = triangulate(gallery.get("disk"), 1000).loops
    office = triangulate(gallery.get("office"), 3000).loops
    import dataclasses

    e = make_partition(office, 40, "edges")
    assert len(np.unique(e.loop)) > 2
    # Starts past 0 (a position before the first start lies on the loop's last segment).
    moved = dataclasses.replace(e, arclength=e.arclength + 0.3 * e.arc_lengths.min())
    for p in (uniform_partition(disk, 7), e, moved,
              cluster_partition(fl, 12), make_partition(fl, 3 * len(fl.loops), "uniform")):
        loops, pos = _segment_queries(p, rng)
        want = np.empty(len(pos), dtype=np.int64)
        for li in np.unique(loops):
            at = loops == li
            want[at] = p.segment_of(li, pos[at])
        np.testing.assert_array_equal(p.segments_of(loops, pos), want)
    assert p.segments_of(np.zeros(0, np.int64), np.zeros(0)).shape == (0,)


def test_bad_basis_and_width():
    dom = gallery.get("disk")
    m = triangulate(dom, 1000)
    p = uniform_partition(m.loops, 6)
    with pytest.raises(ParameterError, match="box, tent, gaussian"):
        basis_values(p, m.loop_vertices, m.loop_arclength, "hat")
    with pytest.raises(ParameterError, match="width"):
        basis_values(p, m.loop_vertices, m.loop_arclength, "gaussian", width=-1)


# --- what the tent and Gaussian bases are (not only what they share with the box) ----------


def _disk_basis(basis, width=None, *, n=8, k=2500):
    """Basis values on the disk's uniform partition, with each boundary vertex's signed
    arclength distance to every segment's midpoint (periodic, in [-L/2, L/2))."""
    m = triangulate(gallery.get("disk"), k)
    p = uniform_partition(m.loops, n)
    G = basis_values(p, m.loop_vertices, m.loop_arclength, basis, width).toarray()
    s, L = m.loop_arclength[0], p.loop_lengths[0]
    mid = p.arclength + p.segment_lengths / 2
    d = np.mod(s[:, None] - mid[None, :] + L / 2, L) - L / 2
    return G, d, p.segment_lengths[0], p.segment_of(0, s)


def test_box_is_the_indicator_of_its_half_open_segment():
    G, _, _, own = _disk_basis("box")
    np.testing.assert_array_equal(G, np.eye(8)[own])
    # width is ignored by the box (eq. 5)
    np.testing.assert_array_equal(_disk_basis("box", 3.0)[0], G)


@pytest.mark.parametrize("width", [1.0, 2.0, 0.75])
def test_tent_is_a_hat_on_the_segment_midpoint(width):
    """Unnormalised, segment j's tent is max(0, 1 - |d| / (width h)), d the arclength from
    its midpoint and h the segment length; the values are that, divided by the row sum."""
    G, d, h, own = _disk_basis("tent", width)
    H = np.clip(1 - np.abs(d) / (width * h), 0, None)
    np.testing.assert_allclose(G, H / H.sum(axis=1, keepdims=True), atol=1e-12)
    if width == 1.0:
        # The piecewise-linear hat of [JMD*07]: already a partition of unity, so no
        # normalisation; at most two neighbouring segments overlap, at a partition point
        # (d = +-h/2 from both midpoints) half each.
        np.testing.assert_allclose(G, H, atol=1e-12)
        assert np.count_nonzero(G, axis=1).max() == 2
        at_t = np.abs(np.abs(d).min(axis=1) - h / 2) < 1e-9
        assert at_t.sum() == 8  # the partition points are mesh vertices
        np.testing.assert_allclose(np.sort(G[at_t], axis=1)[:, -2:], 0.5, atol=1e-12)
    # Neighbours overlap: a vertex's own segment is not its only one (unlike box), except
    # within (1 - width) h of a midpoint for narrow tents (a fraction 2 - 2 width).
    two = np.count_nonzero(G, axis=1) >= 2
    assert two.mean() == pytest.approx(min(1.0, 2 * width - 1), abs=0.05)
    assert np.all(G[two, own[two]] < 1)


def test_tent_width_sets_the_support():
    counts = {w: np.count_nonzero(_disk_basis("tent", w)[0], axis=1) for w in (1.0, 2.0, 3.0)}
    assert counts[1.0].max() == 2 and counts[2.0].max() == 4 and counts[3.0].max() == 6
    # wider tents are flatter: the largest value of a row falls
    peak = {w: _disk_basis("tent", w)[0].max(axis=1).mean() for w in (1.0, 2.0, 3.0)}
    assert peak[1.0] > peak[2.0] > peak[3.0]


def test_narrow_tent_falls_back_to_the_own_segment_between_tents():
    G, d, h, own = _disk_basis("tent", 0.4)
    beyond = np.abs(d).min(axis=1) >= 0.4 * h  # no tent reaches these vertices
    assert beyond.sum() >= 8
    np.testing.assert_array_equal(G[beyond], np.eye(8)[own[beyond]])
    inside = ~beyond  # within one tent only: its value normalised to one
    assert np.all(np.count_nonzero(G[inside], axis=1) == 1)
    np.testing.assert_array_equal(G[inside].max(axis=1), 1.0)
    assert np.array_equal(np.argmax(G[inside], axis=1), own[inside])


@pytest.mark.parametrize("width", [None, 0.25, 1.0])
def test_gaussian_is_exp_of_squared_arclength_from_the_midpoint(width):
    G, d, h, own = _disk_basis("gaussian", width)
    sigma = (0.5 if width is None else width) * h  # DEFAULT_WIDTH["gaussian"] = 0.5
    E = np.exp(-0.5 * (d / sigma) ** 2)
    np.testing.assert_allclose(G, E / E.sum(axis=1, keepdims=True), rtol=1e-12, atol=1e-300)
    # Full support, largest on the own segment (ties at the partition points).
    assert (G > 0).all()
    assert np.all(G[np.arange(len(G)), own] >= G.max(axis=1) * (1 - 1e-12))


def test_gaussian_width_changes_the_values():
    narrow, wide = _disk_basis("gaussian", 0.25)[0], _disk_basis("gaussian", 1.0)[0]
    default = _disk_basis("gaussian")[0]
    assert narrow.max(axis=1).min() > default.max(axis=1).min() > wide.max(axis=1).min()
    assert np.abs(wide - narrow).max() > 0.5


def test_tent_on_unequal_segments_peaks_at_midpoints():
    """Rule "edges" on the nonconvex domain: segments of different lengths. The default tent
    is still 1 at its own midpoint, linear down to 0 at each neighbouring midpoint."""
    dom, loops = _loops("nonconvex")
    m = triangulate(dom, 3000)
    p = edge_partition(m.loops, 12)
    assert np.ptp(p.segment_lengths) > 0.1 * p.segment_lengths.max()
    G = basis_values(p, m.loop_vertices, m.loop_arclength, "tent").toarray()
    s, L = m.loop_arclength[0], p.loop_lengths[0]
    mid = np.mod(p.arclength + p.segment_lengths / 2, L)
    order = np.argsort(mid)
    ms = mid[order]
    # piecewise-linear interpolation of the unit hats through the sorted midpoints
    for jj, j in enumerate(order):
        hat = np.zeros(len(ms))
        hat[jj] = 1.0
        ref = np.interp(s, np.r_[ms[-1] - L, ms, ms[0] + L], np.r_[hat[-1], hat, hat[0]])
        np.testing.assert_allclose(G[:, j], ref, atol=1e-12)


def _plain_next_index(p):
    """The plain reference: one loop at a time (the former loop)."""
    nxt = np.arange(p.n_segments) + 1
    for li in np.unique(p.loop):
        idx = np.flatnonzero(p.loop == li)
        nxt[idx[-1]] = idx[0]
    return nxt


def _plain_marks(p, n_loops, guard):
    prv = np.empty(p.n_segments, dtype=np.int64)
    prv[_plain_next_index(p)] = np.arange(p.n_segments)
    prev_len = p.arc_lengths[prv]
    out = []
    for li in range(n_loops):
        sel = np.flatnonzero(p.loop == li)
        s = p.arclength[sel]
        if guard > 0 and len(sel) > 1:
            g = np.minimum(guard, prev_len[sel] / 4)
            s = np.concatenate([s, np.mod(s - g, p.loop_lengths[li])])
        out.append(np.sort(s))
    return out


@pytest.mark.parametrize("rule, n", [("uniform", 150), ("clusters", 12), ("edges", 5)])
def test_marks_and_next_index_equal_the_plain_loops(rule, n, rng):
    """Vectorised over the loops (a loop at a time was quadratic in the obstacle count: 5 s
    of a 512 x 512 grid's build); exactly the former values, guards included, on a grid
    with many holes where the clusters give most loops one segment and some several."""
    from divroute.maps.raster import grid_to_domain

    dom = grid_to_domain(rng.random((40, 40)) > 0.15)
    loops = BoundaryLoops(tuple(np.asarray(L, float) for L in dom.loops))
    p = make_partition(loops, n, rule)
    assert len(loops.loops) > 50 and np.bincount(p.loop).max() > 1
    np.testing.assert_array_equal(p.next_index(), _plain_next_index(p))
    for guard in (0.0, 0.05, 10.0):
        got, want = p.marks(len(loops.loops), guard=guard), _plain_marks(p, len(loops.loops),
                                                                          guard)
        assert len(got) == len(want)
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)
