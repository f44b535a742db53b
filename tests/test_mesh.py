import numpy as np
import pytest
from scipy.spatial import cKDTree

from divroute import gallery
from divroute.errors import OutsideDomainError, ParameterError
from divroute.mesh import mesh_spacing, point_at_arclength, simplified_loops, triangulate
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
