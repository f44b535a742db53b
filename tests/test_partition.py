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


def test_bad_basis_and_width():
    dom = gallery.get("disk")
    m = triangulate(dom, 1000)
    p = uniform_partition(m.loops, 6)
    with pytest.raises(ParameterError, match="box, tent, gaussian"):
        basis_values(p, m.loop_vertices, m.loop_arclength, "hat")
    with pytest.raises(ParameterError, match="width"):
        basis_values(p, m.loop_vertices, m.loop_arclength, "gaussian", width=-1)
