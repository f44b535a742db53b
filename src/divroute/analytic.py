"""Closed forms on the unit disk (Appendix A): harmonic measures of arcs and their gradients.

Used as ground truth by the tests and benchmarks.  Points are complex numbers or (N, 2)
arrays; a partition is given by increasing angles ``theta_1 < ... < theta_n`` in radians and
arc j is ``(theta_j, theta_{j+1})`` with ``theta_{n+1} = theta_1 + 2 pi``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def _as_complex(z: ArrayLike) -> NDArray[np.complex128]:
    z = np.asarray(z)
    if np.iscomplexobj(z):
        return z.astype(np.complex128)
    z = z.astype(np.float64)
    if z.ndim >= 1 and z.shape[-1] == 2:
        return z[..., 0] + 1j * z[..., 1]
    return z.astype(np.complex128)


def disk_harmonic_measure(z: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
    """Eq. (8): ``phi_j(z) = (2 alpha_j(z) - (theta_{j+1} - theta_j)) / (2 pi)``.

    ``alpha_j(z)`` is the angle the arc subtends at z, measured counter-clockwise from
    ``e^{i theta_j} - z`` to ``e^{i theta_{j+1}} - z``.

    Returns
    -------
    phi : (..., n) float64, non-negative, summing to one
    """
    z = _as_complex(z)
    theta = np.asarray(theta, dtype=np.float64)
    t1 = np.append(theta[1:], theta[0] + 2 * np.pi)
    a = np.angle(np.exp(1j * theta) - z[..., None])
    b = np.angle(np.exp(1j * t1) - z[..., None])
    alpha = np.mod(b - a, 2 * np.pi)
    return (2 * alpha - (t1 - theta)) / (2 * np.pi)


def disk_harmonic_measure_gradient(z: ArrayLike, theta: ArrayLike) -> NDArray[np.complex128]:
    """Lemma A.4: ``grad phi_j(z) = -(i / pi) (1 / conj(v_{j+1}) - 1 / conj(v_j))``,
    ``v_j = e^{i theta_j} - z``, as complex numbers (x + i y components)."""
    z = _as_complex(z)
    theta = np.asarray(theta, dtype=np.float64)
    v = np.exp(1j * theta) - z[..., None]
    inv = 1.0 / np.conj(v)
    return -(1j / np.pi) * (np.roll(inv, -1, axis=-1) - inv)


def disk_divergence_gradient(
    z: ArrayLike, theta: ArrayLike, fprime, target: complex = 0.0
) -> NDArray[np.complex128]:
    """Gradient (by z) of the reduced f-divergence ``d_f(target, z)`` on the unit disk,
    by the chain rule ``sum_j f'(phi_j(z) / phi_j(y)) grad phi_j(z)`` (Appendix A.3)."""
    y = disk_harmonic_measure(np.asarray(target, dtype=np.complex128), theta)
    phi = disk_harmonic_measure(z, theta)
    g = disk_harmonic_measure_gradient(z, theta)
    return np.sum(fprime(phi / y) * g, axis=-1)


def disk_divergence(
    z: ArrayLike, theta: ArrayLike, f, target: complex = 0.0
) -> NDArray[np.float64]:
    """Eq. (10): ``d_f(target, z)`` from the closed-form coordinates."""
    y = disk_harmonic_measure(np.asarray(target, dtype=np.complex128), theta)
    phi = disk_harmonic_measure(z, theta)
    return np.sum(y * f(phi / y), axis=-1)
