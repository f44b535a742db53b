import numpy as np
import scipy.sparse as sp

from divroute.laplacian import (
    cotangent_laplacian,
    dirichlet_split,
    edge_weights,
    negative_cotangent_weights,
)


def _cot(a, b):
    return np.dot(a, b) / abs(a[0] * b[1] - a[1] * b[0])


def test_single_triangle_closed_form():
    # A generic triangle; L_ij = -(cot of the angle opposite edge ij) / 2.
    V = np.array([[0.0, 0.0], [2.0, 0.3], [0.7, 1.4]])
    F = np.array([[0, 1, 2]])
    L = cotangent_laplacian(V, F).toarray()
    cot0 = _cot(V[1] - V[0], V[2] - V[0])
    cot1 = _cot(V[2] - V[1], V[0] - V[1])
    cot2 = _cot(V[0] - V[2], V[1] - V[2])
    expected = np.array([
        [(cot1 + cot2) / 2, -cot2 / 2, -cot1 / 2],
        [-cot2 / 2, (cot0 + cot2) / 2, -cot0 / 2],
        [-cot1 / 2, -cot0 / 2, (cot0 + cot1) / 2],
    ])
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=1e-14)


def test_invariant_to_triangle_orientation():
    V = np.array([[0.0, 0.0], [2.0, 0.3], [0.7, 1.4]])
    a = cotangent_laplacian(V, np.array([[0, 1, 2]])).toarray()
    b = cotangent_laplacian(V, np.array([[0, 2, 1]])).toarray()
    np.testing.assert_allclose(a, b)


def test_symmetric_rows_sum_to_zero_and_psd(disk_planner):
    m = disk_planner.mesh
    L = cotangent_laplacian(m.vertices, m.triangles)
    assert abs(L - L.T).max() < 1e-12
    assert np.abs(np.asarray(L.sum(axis=1))).max() < 1e-10
    # Linear functions are in the kernel on interior rows (FEM reproduces linears).
    x = m.vertices[:, 0]
    r = L @ x
    interior = ~m.is_boundary
    assert np.abs(r[interior]).max() < 1e-10
    # Positive semi-definite: x^T L x >= 0 for random x.
    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=m.n_vertices)
        assert v @ (L @ v) > 0


def test_edge_weights_match_matrix(disk_planner):
    m = disk_planner.mesh
    L = cotangent_laplacian(m.vertices, m.triangles)
    E, w = edge_weights(m.vertices, m.triangles)
    np.testing.assert_allclose(-np.asarray(L[E[:, 0], E[:, 1]]).ravel(), w, rtol=1e-12,
                               atol=1e-12)


def test_dirichlet_split_blocks():
    rng = np.random.default_rng(1)
    A = sp.random(12, 12, density=0.4, random_state=1)
    A = A + A.T
    b = np.array([7, 1, 3])
    L_II, L_IB, interior, boundary = dirichlet_split(A, b)
    D = A.toarray()
    np.testing.assert_allclose(L_II.toarray(), D[np.ix_(interior, interior)])
    np.testing.assert_allclose(L_IB.toarray(), D[np.ix_(interior, boundary)])
    assert list(boundary) == [1, 3, 7]
    assert len(interior) + len(boundary) == 12
    del rng


def test_cdt_interior_weights_nonnegative(gallery_planner):
    m = gallery_planner.mesh
    E, w = edge_weights(m.vertices, m.triangles)
    interior_edge = ~(m.is_boundary[E[:, 0]] & m.is_boundary[E[:, 1]])
    # Constrained Delaunay: interior edges have non-negative cotangent weights (to rounding).
    assert w[interior_edge].min() > -1e-9


def test_negative_weight_report_finds_obtuse_boundary_angle():
    # Two triangles sharing edge 0-2; the angle at vertex 3 is obtuse (> 90 degrees), so the
    # shared edge's weight cot(a)+cot(b) is negative when both opposite angles are obtuse.
    V = np.array([[0.0, 0.0], [0.5, -0.1], [1.0, 0.0], [0.5, 0.1]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    E, w = negative_cotangent_weights(V, F)
    assert E.tolist() == [[0, 2]]
    assert w[0] < 0
    V2 = np.array([[0.0, 0.0], [0.5, -1.0], [1.0, 0.0], [0.5, 1.0]])
    E2, _ = negative_cotangent_weights(V2, F)
    assert len(E2) == 0
