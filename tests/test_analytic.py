"""Tests of divroute.analytic: the unit disk's closed forms (Appendix A) and Theorem A.1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import minimize

from divroute.analytic import (
    disk_divergence,
    disk_divergence_gradient,
    disk_harmonic_measure,
    disk_harmonic_measure_gradient,
)
from divroute.divergence import naive_distance

# f, f' and f''(1) of the two divergences of section 5.1.
F = {
    "kl": (lambda x: -np.log(x), lambda x: -1.0 / x, 1.0),
    "hellinger": (lambda x: 2.0 * (1.0 - np.sqrt(x)), lambda x: -1.0 / np.sqrt(x), 0.5),
}


def partition(n: int, kind: str | int) -> np.ndarray:
    """Increasing angles in (-pi, pi]: ``"uniform"`` (rotated off the axes) or a seeded random
    one.  Random draws are kept only if no arc is shorter than a quarter of 2 pi / n: the
    theorem holds for every partition, but a finite grid cannot resolve how small the
    gradient gets when two partition points nearly merge (n = 3 then behaves like n = 2)."""
    if kind == "uniform":
        return -np.pi + 0.3 + 2 * np.pi * np.arange(n) / n
    rng = np.random.default_rng(1000 * n + int(kind))
    while True:
        theta = np.sort(rng.uniform(-np.pi, np.pi, n))
        arcs = np.diff(np.append(theta, theta[0] + 2 * np.pi))
        if arcs.min() > 0.25 * 2 * np.pi / n:
            return theta


def arcs_of(theta):
    theta = np.asarray(theta)
    return np.diff(np.append(theta, theta[0] + 2 * np.pi))


def random_points(rng, m, rmax):
    r = rmax * np.sqrt(rng.random(m))
    return r * np.exp(2j * np.pi * rng.random(m))


def poisson_kernel(t, z):
    return (1.0 - abs(z) ** 2) / (2 * np.pi * abs(z - np.exp(1j * t)) ** 2)


# ---- eq. (8): harmonic measure of arcs -----------------------------------------------------


def test_harmonic_measure_matches_poisson_kernel_integral():
    rng = np.random.default_rng(0)
    theta = partition(7, 0)
    Z = np.concatenate([[0.0, 0.95 * np.exp(0.4j), -0.99j], random_points(rng, 15, 0.97)])
    phi = disk_harmonic_measure(Z, theta)
    assert phi.shape == (len(Z), 7)
    t1 = np.append(theta[1:], theta[0] + 2 * np.pi)
    for i, z in enumerate(Z):
        for j in range(7):
            # Tell quad where the kernel peaks (at arg z, or arg z + 2 pi on the last arc).
            peaks = [p for p in np.angle(z) + 2 * np.pi * np.arange(-1, 2) if theta[j] < p < t1[j]]
            val, err = quad(
                poisson_kernel,
                theta[j],
                t1[j],
                args=(z,),
                points=peaks or None,
                epsabs=1e-13,
                epsrel=1e-12,
                limit=200,
            )
            assert err < 1e-10
            assert phi[i, j] == pytest.approx(val, abs=1e-10)


def test_harmonic_measure_is_a_probability_vector():
    rng = np.random.default_rng(1)
    for n in (2, 3, 10, 40):
        theta = partition(n, "uniform" if n == 40 else 1)
        Z = np.concatenate([random_points(rng, 2000, 0.9999), [0.0]])
        phi = disk_harmonic_measure(Z, theta)
        assert np.all(phi >= -1e-12)
        np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-12)
        # At the centre each arc has its share of the circumference.
        np.testing.assert_allclose(phi[-1], arcs_of(theta) / (2 * np.pi), atol=1e-14)


def test_harmonic_measure_tends_to_one_on_its_arc():
    theta = partition(6, 2)
    t1 = np.append(theta[1:], theta[0] + 2 * np.pi)
    for j in range(6):
        beta = 0.5 * (theta[j] + t1[j])
        phi = disk_harmonic_measure((1 - 1e-9) * np.exp(1j * beta), theta)
        assert phi[j] > 1 - 1e-6
        assert np.argmax(phi) == j


def test_harmonic_measure_accepts_xy_arrays():
    rng = np.random.default_rng(2)
    Z = random_points(rng, 50, 0.9)
    theta = partition(5, 0)
    np.testing.assert_array_equal(
        disk_harmonic_measure(np.c_[Z.real, Z.imag], theta), disk_harmonic_measure(Z, theta)
    )


def mobius(a):
    """The disk automorphism z -> (z - a) / (1 - conj(a) z), orientation preserving."""
    return lambda z: (z - a) / (1 - np.conj(a) * z)


def mapped_partition(M, theta):
    """Increasing angles of the images M(e^{i theta_j}) (arcs map to arcs, in order)."""
    ang = np.angle(M(np.exp(1j * np.asarray(theta))))
    steps = np.mod(np.diff(ang), 2 * np.pi)
    return ang[0] + np.concatenate([[0.0], np.cumsum(steps)])


def test_conformal_invariance_theorems_2_and_3():
    # phi(C(E), C(z)) = phi(E, z) for the disk's Moebius maps, hence d_f is invariant too.
    rng = np.random.default_rng(3)
    theta = partition(6, 1)
    Z = random_points(rng, 200, 0.95)
    y = 0.3 - 0.2j
    for a in (0.5 + 0.1j, -0.7j, 0.0):
        for beta in (0.0, 2.0):
            M0 = mobius(a)
            M = lambda z, M0=M0, beta=beta: np.exp(1j * beta) * M0(z)  # noqa: E731
            theta2 = mapped_partition(M, theta)
            assert np.all(np.diff(theta2) > 0) and theta2[-1] - theta2[0] < 2 * np.pi
            np.testing.assert_allclose(
                disk_harmonic_measure(M(Z), theta2), disk_harmonic_measure(Z, theta), atol=1e-11
            )
            for f, _, _ in F.values():
                np.testing.assert_allclose(
                    disk_divergence(M(Z), theta2, f, target=M(y)),
                    disk_divergence(Z, theta, f, target=y),
                    rtol=1e-9,
                    atol=1e-11,
                )
    # Negative control: moving the points without moving the partition changes phi.
    M = mobius(0.5 + 0.1j)
    assert not np.allclose(disk_harmonic_measure(M(Z), theta), disk_harmonic_measure(Z, theta))


def test_disk_divergence_is_eq4_of_the_closed_form_coordinates():
    rng = np.random.default_rng(4)
    theta = partition(8, 0)
    Z = random_points(rng, 300, 0.99)
    for y in (0.0, 0.4 + 0.3j):
        py = disk_harmonic_measure(np.complex128(y), theta)
        pz = disk_harmonic_measure(Z, theta)
        np.testing.assert_allclose(
            disk_divergence(Z, theta, F["kl"][0], target=y),
            naive_distance("kl", py, pz),
            rtol=1e-12,
            atol=1e-14,
        )
        np.testing.assert_allclose(
            disk_divergence(Z, theta, F["hellinger"][0], target=y),
            naive_distance("hellinger", py, pz),
            rtol=1e-12,
            atol=1e-14,
        )


# ---- Lemma A.4 and the chain rule of A.3 ---------------------------------------------------


def central_difference(fun, Z, h=1e-6):
    """Complex gradient d/dx + i d/dy of a real function (vectorised over Z, any trailing
    axes) by central differences."""
    Z = np.asarray(Z)
    dx = (fun(Z + h) - fun(Z - h)) / (2 * h)
    dy = (fun(Z + 1j * h) - fun(Z - 1j * h)) / (2 * h)
    return dx + 1j * dy


def test_harmonic_measure_gradient_matches_finite_differences():
    rng = np.random.default_rng(5)
    for n in (2, 3, 9):
        theta = partition(n, 0)
        Z = np.concatenate([[0.0], random_points(rng, 200, 0.9)])
        g = disk_harmonic_measure_gradient(Z, theta)
        fd = central_difference(lambda z, th=theta: disk_harmonic_measure(z, th), Z)
        assert g.shape == (len(Z), n)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)
        # The coordinates sum to one, so their gradients sum to zero.
        np.testing.assert_allclose(g.sum(axis=1), 0.0, atol=1e-12)


def second_intersection(theta, z):
    """e^{i psi}: where the chord from e^{i theta} through z meets the circle again."""
    a = np.exp(1j * theta)
    d = z[..., None] - a
    t = -2 * np.real(np.conj(a) * d) / np.abs(d) ** 2  # |a + t d| = 1, t != 0
    return a + t * d


def test_harmonic_measure_gradient_antipode_form():
    # Lemma A.4: grad phi_j = i / (pi (1 - |z|^2)) (e^{i psi_{j+1}} - e^{i psi_j}), with the
    # antipodes found here by intersecting chords, independently of Lemma A.1.
    rng = np.random.default_rng(6)
    theta = partition(7, 1)
    Z = random_points(rng, 300, 0.98)
    e = second_intersection(theta, Z)
    np.testing.assert_allclose(np.abs(e), 1.0, atol=1e-12)
    expected = 1j / (np.pi * (1 - np.abs(Z) ** 2))[:, None] * (np.roll(e, -1, axis=1) - e)
    np.testing.assert_allclose(
        disk_harmonic_measure_gradient(Z, theta), expected, rtol=1e-9, atol=1e-11
    )
    # Lemma A.3: phi_j = (psi_{j+1} - psi_j) / (2 pi).
    psi_steps = np.mod(np.angle(np.roll(e, -1, axis=1)) - np.angle(e), 2 * np.pi)
    np.testing.assert_allclose(disk_harmonic_measure(Z, theta), psi_steps / (2 * np.pi), atol=1e-11)


@pytest.mark.parametrize("name", list(F))
@pytest.mark.parametrize("target", [0.0, 0.35 - 0.4j])
def test_divergence_gradient_matches_finite_differences(name, target):
    f, fprime, _ = F[name]
    rng = np.random.default_rng(7)
    theta = partition(6, 0)
    Z = random_points(rng, 200, 0.9)
    g = disk_divergence_gradient(Z, theta, fprime, target=target)
    fd = central_difference(lambda z: disk_divergence(z, theta, f, target=target), Z)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)
    # The gradient vanishes at the target (property (2), "if" part).
    at_target = disk_divergence_gradient(np.array([target]), theta, fprime, target=target)
    assert abs(at_target[0]) < 1e-12


# ---- Theorem A.1: the gradient vanishes only at the target ---------------------------------

RADII = np.geomspace(1e-3, 0.999, 120)
ANGLES = np.linspace(-np.pi, np.pi, 480, endpoint=False)
GRID = RADII[:, None] * np.exp(1j * ANGLES)[None, :]  # (radius, angle)


def grid_local_minima(A):
    """Indices of the strict local minima of A on the polar grid (angle periodic)."""
    c = A[1:-1]
    is_min = np.ones(c.shape, bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                is_min &= c < np.roll(A, dj, axis=1)[1 + di : A.shape[0] - 1 + di]
    i, j = np.nonzero(is_min)
    return i + 1, j


def refined_minimum(fun, A, *, rmin, rmax, starts=5):
    """Smallest value of ``fun`` (scalar of complex z) on rmin <= |z| <= rmax, by
    Nelder-Mead from the grid's global minimum and its lowest local minima (A = fun on
    GRID)."""
    inside = (RADII >= rmin) & (RADII <= rmax)
    Ain = np.where(inside[:, None], A, np.inf)
    i, j = grid_local_minima(Ain)
    seeds = [np.unravel_index(np.argmin(Ain), A.shape)]
    order = np.argsort(Ain[i, j])[:starts]
    seeds += list(zip(i[order], j[order], strict=True))

    def obj(p):
        z = complex(p[0], p[1])
        return fun(z) if rmin <= abs(z) <= rmax else 1e300

    best = (np.inf, None)
    for a, b in seeds:
        z0 = GRID[a, b]
        res = minimize(
            obj,
            [z0.real, z0.imag],
            method="Nelder-Mead",
            options={"xatol": 1e-11, "fatol": 1e-15, "maxiter": 1500},
        )
        if res.fun < best[0]:
            best = (float(res.fun), complex(*res.x))
    assert best[0] <= Ain.min()
    return best


def gradient_ratio(theta, fprime):
    """|grad d_f(z)| / |z| with the target at 0: on GRID, and as a function of one z."""
    q = np.abs(disk_divergence_gradient(GRID, theta, fprime)) / np.abs(GRID)
    one = lambda z: abs(disk_divergence_gradient(np.array([z]), theta, fprime)[0]) / abs(z)  # noqa: E731
    return q, one


def hessian_at_origin(theta, fpp1):
    """Hessian of d_f at its minimum 0: f''(1) sum_j grad phi_j grad phi_j^T / phi_j(0)."""
    g = disk_harmonic_measure_gradient(np.complex128(0.0), theta)
    G = np.c_[g.real, g.imag]
    return fpp1 * (G.T / disk_harmonic_measure(np.complex128(0.0), theta)) @ G


CASES = [(n, kind) for n in (3, 5, 10) for kind in ("uniform", 0, 1)]


@pytest.mark.parametrize("name", list(F))
@pytest.mark.parametrize("n, kind", CASES)
def test_theorem_A1_gradient_bounded_away_from_zero(n, kind, name):
    _, fprime, fpp1 = F[name]
    theta = partition(n, kind)
    q, one = gradient_ratio(theta, fprime)
    scale = np.median(q)
    # Away from 0: the smallest |grad d_f| / |z| on the annulus, refined by a local search
    # from the grid's minima, stays a fixed fraction of its typical value.  For n = 2 the
    # same search ends on a zero (test_two_arcs_criterion_fails below).
    qmin, zmin = refined_minimum(one, q, rmin=RADII[0], rmax=RADII[-1])
    assert qmin > 1e-2 * scale, f"|grad d_f|/|z| = {qmin:.3g} at z = {zmin:.4f}"
    # Near 0: grad d_f(z) = H z + O(|z|^2) with H positive definite, so |grad|/|z| >= lam_min.
    H = hessian_at_origin(theta, fpp1)
    lam = np.linalg.eigvalsh(H)
    assert lam[0] > 1e-2 * lam[1]
    z = GRID[0]
    predicted = H @ np.vstack([z.real, z.imag])
    g = disk_divergence_gradient(z, theta, fprime)
    np.testing.assert_allclose(
        g, predicted[0] + 1j * predicted[1], rtol=0, atol=1e-2 * lam[1] * abs(z[0])
    )
    assert q[0].min() >= 0.99 * lam[0]


def normalized_descent(theta, fprime, z0, *, step=0.004, iters=400):
    """Gradient descent with fixed-length steps; returns final points and the largest |z|
    ever visited."""
    z = np.array(z0, dtype=np.complex128)
    rmax = np.abs(z).max()
    for _ in range(iters):
        g = disk_divergence_gradient(z, theta, fprime)
        z = z - step * g / np.abs(g)
        rmax = max(rmax, np.abs(z).max())
    return z, rmax


STARTS = (np.array([0.2, 0.5, 0.8, 0.95])[:, None] * np.exp(1j * ANGLES[::20])[None]).ravel()


@pytest.mark.parametrize("name", list(F))
@pytest.mark.parametrize("n, kind", CASES)
def test_theorem_A1_descent_reaches_the_target(n, kind, name):
    # No critical point but 0, so every descent path ends at the target (within one step).
    z, rmax = normalized_descent(partition(n, kind), F[name][1], STARTS)
    assert rmax < 1.0
    assert np.abs(z).max() < 2 * 0.004


# ---- n = 2 (Remark A.1): a whole circle of zeros -------------------------------------------


def remark_circle(theta):
    """Centre and radius of the circle through e^{i theta_1}, e^{i theta_2} and 0."""
    a, b = np.exp(1j * theta)
    # |c - a| = |c| <=> Re(conj(c) a) = 1/2 (|a| = 1), same for b.
    cx, cy = np.linalg.solve([[a.real, a.imag], [b.real, b.imag]], [0.5, 0.5])
    c = complex(cx, cy)
    return c, abs(c)


TWO_ARCS = [np.array([-2.0, 0.2]), np.array([0.5, 2.9]), np.sort(np.array([1.1, -0.4]))]


@pytest.mark.parametrize("theta", TWO_ARCS, ids=lambda t: f"{t[0]:.1f},{t[1]:.1f}")
@pytest.mark.parametrize("name", list(F))
def test_two_arcs_zero_set_is_the_remark_circle(theta, name):
    f, fprime, _ = F[name]
    c, R = remark_circle(theta)
    assert abs(abs(c - np.exp(1j * theta[0])) - R) < 1e-12
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    on = c + R * np.exp(1j * t)
    on = on[(np.abs(on) > 0.05) & (np.abs(on) < 0.97)]
    assert len(on) > 20
    np.testing.assert_allclose(disk_divergence(on, theta, f), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(disk_divergence_gradient(on, theta, fprime)), 0.0, atol=1e-10)
    # Independently of the closed-form gradient: d_f has a minimum (0) along the circle.
    fd = central_difference(lambda z: disk_divergence(z, theta, f), on)
    np.testing.assert_allclose(np.abs(fd), 0.0, atol=1e-7)
    # Off the circle the distance and its gradient are not zero.
    for s in (0.8, 1.2):
        off = c + s * R * np.exp(1j * t)
        off = off[(np.abs(off) > 0.05) & (np.abs(off) < 0.97)]
        assert np.all(disk_divergence(off, theta, f) > 1e-6)
        assert np.all(np.abs(disk_divergence_gradient(off, theta, fprime)) > 1e-4)


@pytest.mark.parametrize("name", list(F))
def test_two_arcs_criterion_fails(name):
    # Theorem A.1 needs n >= 3: the very criteria used above fail for n = 2.
    _, fprime, fpp1 = F[name]
    theta = TWO_ARCS[0]
    q, one = gradient_ratio(theta, fprime)
    qmin, zmin = refined_minimum(one, q, rmin=RADII[0], rmax=RADII[-1])
    assert qmin < 1e-8 * np.median(q)
    lam = np.linalg.eigvalsh(hessian_at_origin(theta, fpp1))
    assert lam[0] < 1e-12 * lam[1]
    z, _ = normalized_descent(theta, fprime, STARTS)
    c, R = remark_circle(theta)
    stuck = np.abs(z) > 0.1
    assert stuck.sum() > len(z) // 4
    # ...and they are stuck on the circle of zeros.
    assert np.all(np.abs(np.abs(z[stuck] - c) - R) < 0.01)


@pytest.mark.parametrize("name", list(F))
def test_min_gradient_two_versus_three_arcs(name):
    # The n = 3 partition refines the n = 2 one by splitting its longer arc.
    _, fprime, _ = F[name]
    th2 = TWO_ARCS[1]
    arcs = arcs_of(th2)
    k = int(np.argmax(arcs))
    mid = th2[k] + arcs[k] / 2
    th3 = np.sort(np.append(th2, np.angle(np.exp(1j * mid))))
    out = {}
    for n, th in ((2, th2), (3, th3)):
        A = np.abs(disk_divergence_gradient(GRID, th, fprime))
        one = lambda z, th=th: abs(disk_divergence_gradient(np.array([z]), th, fprime)[0])  # noqa: E731
        ring = RADII > 0.05
        gmin = A[ring].min()
        rmin, zmin = refined_minimum(one, A, rmin=0.05, rmax=RADII[-1])
        out[n] = (gmin, rmin, zmin, np.median(A[ring]))
    g2, r2, z2, m2 = out[2]
    g3, r3, z3, m3 = out[3]
    assert r2 < 1e-9 * m2  # a genuine zero of the gradient away from 0 ...
    c, R = remark_circle(th2)
    assert abs(abs(z2 - c) - R) < 1e-4  # ... on the circle of Remark A.1
    assert g3 > 1e-2 * m3 and r3 > 1e-2 * m3  # none for n = 3
    assert g2 < 1e-2 * g3
