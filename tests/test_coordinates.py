import numpy as np
import pytest
import scipy.sparse as sp

import divroute
from divroute import gallery
from divroute.analytic import disk_harmonic_measure
from divroute.coordinates import HarmonicSolver, full_kernel_bytes, full_poisson_kernel
from divroute.errors import ResourceLimitError
from divroute.laplacian import cotangent_laplacian
from divroute.partition import basis_values


def _disk_error(planner, Z):
    th = np.arctan2(planner.partition_points[:, 1], planner.partition_points[:, 0])
    order = np.argsort(th)
    exact = disk_harmonic_measure(Z, th[order])
    return np.abs(planner.coordinates_at(Z)[:, order] - exact).max()


def test_disk_against_appendix_a_eq8():
    rng = np.random.default_rng(7)
    r = np.sqrt(rng.uniform(0, 0.85**2, 80))
    a = rng.uniform(0, 2 * np.pi, 80)
    Z = np.c_[r * np.cos(a), r * np.sin(a)]
    errors = [_disk_error(divroute.build("disk", vertices=k, coords=12), Z)
              for k in (3000, 12000, 50000)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] <= 2e-3


@pytest.mark.parametrize("basis", ["box", "tent", "gaussian"])
def test_coordinates_nonnegative_and_partition_of_unity(gallery_planner, basis):
    p = divroute.build(gallery_planner.domain, vertices=4000, coords=16, basis=basis)
    Phi = p.coordinates
    assert Phi.min() >= -1e-12
    np.testing.assert_allclose(Phi.sum(axis=1), 1.0, atol=1e-9)


def test_coordinates_are_discrete_harmonic(disk_planner):
    m = disk_planner.mesh
    L = cotangent_laplacian(m.vertices, m.triangles)
    R = L @ disk_planner.coordinates
    interior = ~m.is_boundary
    assert np.abs(R[interior]).max() < 1e-10


def test_interior_strictly_positive_boundary_exact(disk_planner):
    Phi = disk_planner.coordinates
    m = disk_planner.mesh
    assert Phi[~m.is_boundary].min() > 0
    B = Phi[m.boundary]
    assert set(np.unique(B)) <= {0.0, 1.0}


def test_partition_vertex_sits_in_its_own_segment(disk_planner):
    m = disk_planner.mesh
    idx = np.argmin(np.linalg.norm(m.vertices[:, None] - disk_planner.partition_points[None],
                                   axis=2), axis=0)
    # Vertex at t_j has coordinate j equal to 1.
    assert np.all(disk_planner.coordinates[idx, np.arange(len(idx))] == 1.0)


def test_full_poisson_kernel_sums_to_one_and_refuses():
    p = divroute.build("nonconvex", vertices=2000, coords=8)
    solver = HarmonicSolver(p.mesh)
    K = full_poisson_kernel(solver)
    assert K.dtype == np.float32
    assert K.shape == (p.n_vertices, len(p.mesh.boundary))
    np.testing.assert_allclose(K.sum(axis=1), 1.0, atol=1e-5)
    # Aggregating the full kernel over a segment's boundary vertices gives the reduced one.
    from divroute.partition import basis_values

    G = basis_values(p.partition, p.mesh.loop_vertices, p.mesh.loop_arclength, "box")
    np.testing.assert_allclose(K.astype(np.float64) @ G.toarray(), p.coordinates, atol=1e-5)
    need = full_kernel_bytes(p.mesh)
    with pytest.raises(ResourceLimitError, match="GiB"):
        full_poisson_kernel(solver, memory_limit=need // 2)


def test_extend_matches_direct_solve():
    p = divroute.build("holes3", vertices=2000, coords=6)
    solver = HarmonicSolver(p.mesh)
    rng = np.random.default_rng(0)
    g = rng.uniform(size=(len(p.mesh.boundary), 2))
    U = solver.extend(g, floor=None)
    L = cotangent_laplacian(p.mesh.vertices, p.mesh.triangles).tolil()
    b = np.zeros((p.n_vertices, 2))
    order = np.concatenate(p.mesh.loop_vertices)
    for v in order:
        L.rows[v] = [v]
        L.data[v] = [1.0]
    b[order] = g
    ref = sp.linalg.spsolve(L.tocsc(), b)
    np.testing.assert_allclose(U, ref, atol=1e-10)


def test_gallery_multiply_connected_has_coordinates_on_every_hole():
    p = divroute.build("holes5", vertices=4000, coords=20)
    loops = p.partition.loop
    assert set(loops) == set(range(gallery.get("holes5").n_holes + 1))


def _disk_poisson_integral(Z, theta0, n, basis, width):
    """Harmonic extension on the unit disk of a basis on n equal arcs from angle theta0, by
    quadrature of the Poisson kernel (1 - |z|^2) / |e^{i theta} - z|^2 / (2 pi)."""
    th = theta0 + np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    u = (th - theta0) / (2 * np.pi) * n  # arclength in segment lengths, 0 at t_1
    d = np.mod(u[:, None] - (np.arange(n) + 0.5)[None] + n / 2, n) - n / 2
    if basis == "box":
        B = (np.floor(u)[:, None] == np.arange(n)).astype(float)
    elif basis == "tent":
        B = np.clip(1 - np.abs(d) / width, 0, None)
    else:
        B = np.exp(-0.5 * (d / width) ** 2)
    B /= B.sum(axis=1, keepdims=True)
    z = Z[:, 0] + 1j * Z[:, 1]
    P = (1 - np.abs(z)[:, None] ** 2) / np.abs(np.exp(1j * th)[None] - z[:, None]) ** 2
    return P @ B / len(th)


@pytest.mark.parametrize("basis, width, tol", [
    ("box", None, 3e-3), ("tent", 1.0, 1e-3), ("tent", 2.0, 1e-3), ("gaussian", None, 1e-3),
    ("gaussian", 1.0, 1e-3)])  # fmt: skip
def test_disk_coordinates_are_the_poisson_integral_of_their_basis(basis, width, tol):
    """Each basis gives coordinates of its own: the harmonic extension of that boundary data
    (measured at 8000 vertices: box 1.9e-3, its jumps; tent 2.2e-4 and 5e-5; Gaussian 1.1e-4
    and 1.7e-5), and they differ from the box's (eq. 8) by 0.1-0.4."""
    p = divroute.build("disk", vertices=8000, coords=8, basis=basis, width=width)
    assert p.params["basis"] == basis and p.params["width"] == width
    rng = np.random.default_rng(7)
    r, a = np.sqrt(rng.uniform(0, 0.85**2, 60)), rng.uniform(0, 2 * np.pi, 60)
    Z = np.c_[r * np.cos(a), r * np.sin(a)]
    theta0 = np.arctan2(p.partition_points[0, 1], p.partition_points[0, 0])
    Y = p.coordinates_at(Z)
    gw = {"box": 1.0, "tent": 1.0, "gaussian": 0.5}[basis] if width is None else width
    assert np.abs(Y - _disk_poisson_integral(Z, theta0, 8, basis, gw)).max() < tol
    box = _disk_poisson_integral(Z, theta0, 8, "box", 1.0)
    if basis != "box":
        assert np.abs(Y - box).max() > 0.05
    # On the boundary the coordinates are the basis values themselves: a box coordinate is
    # exactly 1 on its segment and 0 elsewhere, a tent's or Gaussian's takes values between.
    m = p.mesh
    G = basis_values(p.partition, m.loop_vertices, m.loop_arclength, basis, width).toarray()
    np.testing.assert_array_equal(p.coordinates[np.concatenate(m.loop_vertices)], G)
    B = p.coordinates[m.boundary]
    fractional = ((B > 1e-12) & (B < 1 - 1e-12)).any(axis=1).mean()
    assert fractional == 0.0 if basis == "box" else fractional > 0.9
