"""Tests of divroute.solvers: every backend against scipy's spsolve, and its refusals.

The cholespy and sksparse_minimal wheels cannot share a process, so a CHOLMOD backend that
cannot be loaded here (because the other one is) is tested by re-running this module in a
subprocess restricted to that backend.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import triangle

from divroute.errors import DivrouteError, ParameterError
from divroute.laplacian import cotangent_laplacian, dirichlet_split
from divroute.solvers import BACKENDS, CholeskyFactor, available_backends

_PACKAGES = {"sksparse": "sksparse_minimal", "cholespy": "cholespy", "scipy": "scipy"}
_ONLY_ENV = "DIVROUTE_TEST_SOLVER_BACKEND"
_ONLY = os.environ.get(_ONLY_ENV)
INSTALLED = [b for b in BACKENDS if importlib.util.find_spec(_PACKAGES[b]) is not None]
BACKENDS_HERE = [_ONLY] if _ONLY else INSTALLED
CHOLMOD_INSTALLED = [b for b in INSTALLED if b != "scipy"]
SRC = Path(__file__).resolve().parents[1] / "src"


# ----------------------------------------------------------------------------- fixtures


def square_with_hole(area: float) -> dict:
    """Quality CDT of the unit square minus a centred square hole of side 0.4."""
    V = [(0, 0), (1, 0), (1, 1), (0, 1), (0.3, 0.3), (0.7, 0.3), (0.7, 0.7), (0.3, 0.7)]
    S = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4)]
    pslg = {"vertices": np.array(V, float), "segments": np.array(S), "holes": [(0.5, 0.5)]}
    return triangle.triangulate(pslg, f"pq25a{area:.10f}")


def laplacians(area: float) -> tuple[sp.csr_matrix, sp.csc_matrix]:
    """The full cotangent Laplacian of the mesh and its Dirichlet block L_II."""
    mesh = square_with_hole(area)
    L = cotangent_laplacian(mesh["vertices"], mesh["triangles"])
    boundary = np.flatnonzero(mesh["vertex_markers"].ravel() != 0)
    L_II, _, _, _ = dirichlet_split(L, boundary)
    return L, L_II


@pytest.fixture(scope="module")
def small() -> tuple[sp.csr_matrix, sp.csc_matrix]:
    return laplacians(2e-3)  # ~400 vertices: CHOLMOD chooses a simplicial factor


@pytest.fixture(scope="module")
def medium() -> tuple[sp.csr_matrix, sp.csc_matrix]:
    return laplacians(6e-5)  # ~12k vertices: CHOLMOD chooses a supernodal factor


def usable_here(backend: str) -> None:
    """Skip if ``backend`` cannot be loaded in this process (the other CHOLMOD is)."""
    if backend not in available_backends():
        pytest.skip(f"{backend} cannot share this process; see test_backend_in_subprocess")


def indefinite_shift(A: sp.spmatrix) -> sp.csc_matrix:
    """``A - 2 lambda_min I``: one negative eigenvalue, yet a positive diagonal."""
    lam = spla.eigsh(sp.csc_matrix(A), k=1, sigma=0, which="LM", return_eigenvectors=False)[0]
    M = sp.csc_matrix(A - 2.0 * lam * sp.eye(A.shape[0]))
    assert lam > 0 and M.diagonal().min() > 0  # so the factorization itself must object
    return M


def rhs(n: int, r: int | None, seed: int = 0) -> np.ndarray:
    shape = (n,) if r is None else (n, r)
    return np.random.default_rng(seed).standard_normal(shape)


def relative_residual(A: sp.spmatrix, X: np.ndarray, B: np.ndarray) -> float:
    R = (A @ X - B).reshape(len(B), -1)
    return float(np.max(np.linalg.norm(R, axis=0) / np.linalg.norm(B.reshape(len(B), -1), axis=0)))


# ----------------------------------------------------------------------------- cross-checks


@pytest.mark.parametrize("backend", BACKENDS_HERE)
@pytest.mark.parametrize("r", [None, 1, 7, 70])
def test_matches_spsolve(backend, r, medium):
    usable_here(backend)
    _, A = medium
    B = rhs(A.shape[0], r)
    factor = CholeskyFactor(A, backend=backend)
    X = factor.solve(B)
    reference = spla.spsolve(sp.csc_matrix(A), B)
    assert factor.backend == backend
    assert X.shape == B.shape and X.dtype == np.float64
    assert relative_residual(A, X, B) < 1e-10
    assert np.max(np.abs(X - reference.reshape(X.shape))) < 1e-9 * np.max(np.abs(reference))


@pytest.mark.parametrize("backend", BACKENDS_HERE)
def test_small_mesh_and_csr_input(backend, small):
    usable_here(backend)
    _, A = small
    B = rhs(A.shape[0], 5, seed=3)
    X = CholeskyFactor(sp.csr_matrix(A), backend=backend).solve(B)
    assert relative_residual(A, X, B) < 1e-10


@pytest.mark.parametrize("backend", BACKENDS_HERE)
def test_1d_dirichlet_laplacian_closed_form(backend):
    # -u'' = 1 on (0, n+1), u(0) = u(n+1) = 0, central differences: exact u_i = i(n+1-i)/2.
    usable_here(backend)
    n = 200
    A = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csc")
    i = np.arange(1, n + 1)
    x = CholeskyFactor(A, backend=backend).solve(np.ones(n))
    np.testing.assert_allclose(x, i * (n + 1 - i) / 2.0, rtol=1e-11)


@pytest.mark.parametrize("backend", BACKENDS_HERE)
def test_odd_right_hand_sides(backend, small):
    usable_here(backend)
    _, A = small
    n = A.shape[0]
    factor = CholeskyFactor(A, backend=backend)
    wide = rhs(n, 40, seed=1)
    for B in (np.asfortranarray(wide), wide[:, ::3], np.ones((n, 2), dtype=np.int64)):
        X = factor.solve(B)
        assert X.shape == B.shape and X.dtype == np.float64
        assert relative_residual(A, X, B.astype(float)) < 1e-10
    assert factor.solve(np.empty((n, 0))).shape == (n, 0)
    b = wide[:, 0].copy()
    factor.solve(b)
    np.testing.assert_array_equal(b, wide[:, 0])  # the input is left alone


# ----------------------------------------------------------------------------- refusals


@pytest.mark.parametrize("backend", BACKENDS_HERE)
@pytest.mark.parametrize("kind", ["indefinite", "singular", "negative", "asymmetric"])
def test_not_spd_is_refused(backend, kind, small, medium):
    usable_here(backend)
    for L, A in (small, medium):
        M = {
            "indefinite": indefinite_shift(A),
            "singular": L,  # the full Laplacian: constants are in its kernel
            "negative": -A,
            "asymmetric": A + 0.1 * sp.triu(A, 1),
        }[kind]
        with pytest.raises(DivrouteError, match="symmetric positive definite"):
            CholeskyFactor(sp.csc_matrix(M), backend=backend)


@pytest.mark.parametrize(
    "A",
    [
        sp.csc_matrix(np.ones((3, 4))),
        np.eye(3),
        sp.csc_matrix((0, 0)),
        sp.csc_matrix(np.array([[1.0, np.nan], [np.nan, 1.0]])),
        sp.csc_matrix(np.eye(2) * (1 + 1j)),
    ],
    ids=["not-square", "dense", "empty", "nan", "complex"],
)
def test_bad_matrix_is_refused(A):
    with pytest.raises(ParameterError):
        CholeskyFactor(A, backend="scipy")


def test_unknown_backend_names_the_valid_ones():
    with pytest.raises(ParameterError, match="cholespy.*scipy") as info:
        CholeskyFactor(sp.eye(3, format="csc"), backend="mkl")
    assert "'mkl'" in str(info.value) and "auto" in str(info.value)


def test_bad_right_hand_side_is_refused(small):
    _, A = small
    n = A.shape[0]
    factor = CholeskyFactor(A, backend="scipy")
    for B in (np.ones(n + 1), np.ones((n, 2, 2)), np.full(n, np.nan), np.ones(n) * 1j):
        with pytest.raises(ParameterError):
            factor.solve(B)


# ----------------------------------------------------------------------------- selection


def test_auto_takes_the_first_available(small):
    _, A = small
    factor = CholeskyFactor(A)
    assert factor.backend == available_backends()[0]
    assert factor.factor_seconds > 0 and factor.shape == A.shape
    text = repr(factor)
    assert f"n={A.shape[0]}" in text and f"nnz={A.nnz}" in text and factor.backend in text


def test_available_backends_lists_at_most_one_loaded_cholmod():
    names = available_backends()
    assert names[-1] == "scipy" and set(names) <= set(BACKENDS)
    loaded = [b for b in CHOLMOD_INSTALLED if _PACKAGES[b] in sys.modules]
    if loaded:
        assert [b for b in names if b != "scipy"] == loaded[:1]


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    full_env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), *sys.path]), **env}
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=300,
    )


@pytest.mark.skipif(len(CHOLMOD_INSTALLED) < 2, reason="needs both cholespy and sksparse")
@pytest.mark.skipif(_ONLY is not None, reason="runs in the parent process only")
@pytest.mark.parametrize("first", ["cholespy", "sksparse"])
def test_second_cholmod_backend_is_refused_cleanly(first):
    second = "sksparse" if first == "cholespy" else "cholespy"
    out = _run(
        f"""
        import scipy.sparse as sp
        from divroute.errors import ParameterError
        from divroute.solvers import CholeskyFactor, available_backends
        A = sp.eye(5, format="csc") * 2.0
        assert CholeskyFactor(A, backend={first!r}).backend == {first!r}
        assert available_backends() == ({first!r}, "scipy"), available_backends()
        assert CholeskyFactor(A).backend == {first!r}
        try:
            CholeskyFactor(A, backend={second!r})
        except ParameterError as exc:
            assert "separate process" in str(exc), exc
        else:
            raise AssertionError("the second CHOLMOD backend was accepted")
        print("ok")
        """
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@pytest.mark.skipif(_ONLY is not None, reason="runs in the parent process only")
@pytest.mark.parametrize("backend", CHOLMOD_INSTALLED)
def test_backend_in_subprocess(backend):
    if backend in available_backends():
        pytest.skip(f"{backend} is tested in this process")
    out = subprocess.run(
        [sys.executable, "-m", "pytest", __file__, "-q", "-p", "no:cacheprovider"],
        capture_output=True,
        text=True,
        env={
            **os.environ,
            _ONLY_ENV: backend,
            "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
        },
        cwd=Path(__file__).resolve().parents[1],
        timeout=600,
    )
    summary = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "passed" in summary and "failed" not in summary and "error" not in summary, summary
