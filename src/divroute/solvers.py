"""Factor a sparse SPD matrix once, then solve for many right-hand sides (eq. 6 of the paper).

Eq. (6) asks for ``A Phi_j = b_j`` for j = 1..n with one matrix, the Dirichlet-restricted
cotangent Laplacian ``L_II`` (up to about 10^6 rows), so the matrix is factored once and
every right-hand side costs only two triangular solves.  :class:`CholeskyFactor` hides
three backends behind one ``.solve(B)``:

``"sksparse"``
    ``sksparse_minimal.SparseCholesky`` (CHOLMOD, supernodal LL').  The supernodal factor
    is then converted in place to a simplicial one: the supernodal solve runs on the
    reference BLAS these wheels bundle and was twice as slow (1.36 s against 0.74 s for 64
    right-hand sides at 200k rows, in a side measurement).
``"cholespy"``
    ``cholespy.CholeskySolverD`` (CHOLMOD, simplicial LL').  A required dependency.
``"scipy"``
    ``scipy.sparse.linalg.splu`` with the symmetric minimum-degree ordering
    ``MMD_AT_PLUS_A``, ``diag_pivot_thresh=0`` and ``SymmetricMode``, so the LU is an
    L D L' without pivoting; column blocks are solved on one thread per core (SuperLU
    releases the GIL).  Always available.

What was measured (``benchmarks/cholesky_backends.py``; ``benchmarks/results/``): the
202,136-row ``L_II`` of a square with four square holes (triangle ``pq25a3e-6``), on 2
cores shared with other jobs (load average about 2), Python 3.11, each backend in its own
process, medians of 5 repeats (700 right-hand sides: one run)::

    backend    factor s   solve 30 RHS s   solve 64 RHS s   factor + 64 s   factor + 700 s
    sksparse      1.12         0.63             1.30            2.42            15.1
    cholespy      2.25         0.49             1.01            3.26            14.2
    scipy         2.43         0.63             1.26            3.69            29.6

and once at 1,016,622 rows (``cholesky_backends_1M.md``): factor 10.5 / 17.4 / 27.8 s,
64 right-hand sides 6.9 / 6.1 / 14.2 s (sksparse / cholespy / scipy).  Earlier runs on a
quieter machine gave the same ranking (sksparse factor 0.78 s, cholespy 1.72 s).

Hence ``backend="auto"`` tries sksparse, then cholespy, then scipy: for the paper's
workload (one factorization, n = 10 to 64 right-hand sides) sksparse was the fastest,
1.3 to 1.4 times faster than cholespy at both sizes, because it factors about twice as
fast.  cholespy's sparser factor makes each solve 10 to 25 % cheaper, so it catches up
near 250 (200k rows) to 550 (10^6 rows) right-hand sides and is ahead for the thousands of
the full Poisson kernel.  Reorder :data:`BACKENDS` to change the preference.  CHOLMOD
solves run 16 columns at a time (8 to 16 were fastest; 64 in one call was 40 % slower), and
no block takes more than about 256 MB of scratch.

The two CHOLMOD wheels cannot live in one process: both are nanobind builds of the same
C++ class, so whichever is imported second fails (``RuntimeWarning: nanobind: type ...
was already registered``, then ``ImportError``).  This module therefore never imports the
second one: once either is loaded, :func:`available_backends` stops listing the other and
asking for it raises :class:`~divroute.errors.ParameterError`.  Other modules should reach
CHOLMOD through this module only, not import either wheel themselves.

BLAS threads: the CHOLMOD wheels use their own single-threaded reference BLAS.  SuperLU's
solve calls OpenBLAS, whose threads fight the solve threads: two solve threads with
OpenBLAS threads on took 1.2 to 7.8 s for 64 right-hand sides instead of 0.7 s.  So the
scipy backend uses two solve threads only while ``threadpoolctl`` (if installed) holds
OpenBLAS to one thread, or when ``OPENBLAS_NUM_THREADS=1`` / ``OMP_NUM_THREADS=1`` is set;
otherwise it solves its blocks one after another.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from divroute.errors import ParameterError

#: Every backend name this module knows, in the order ``"auto"`` tries them (see the
#: module docstring for the measurements behind it).
BACKENDS: tuple[str, ...] = ("sksparse", "cholespy", "scipy")

# Package, the module that holds the solver class once loaded, and that class: a wheel
# imported second is in sys.modules but lacks its class.
_CHOLMOD_WHEELS: dict[str, tuple[str, str, str]] = {
    "sksparse": ("sksparse_minimal", "sksparse_minimal._cholespy_core", "CholeskySolver"),
    "cholespy": ("cholespy", "cholespy", "CholeskySolverD"),
}

# Right-hand sides per CHOLMOD call: 8-16 were fastest at 200k rows (cache reuse versus
# the C <-> Fortran copies both wheels make), 64 in one call 40 % slower.
_CHOLMOD_BLOCK = 16
# Columns per SuperLU call; at least one block per core is used when there are enough.
_SCIPY_BLOCK = 32
# Upper bound on the scratch one block may take (each backend copies a block ~4 times).
_BLOCK_BYTES = 256 * 2**20

# Relative tolerances of the input checks.
_SYMMETRY_RTOL = 1e-10
_DOMINANCE_RTOL = 1e-8
# A condition estimate above this means a singular matrix whose zero pivot rounding made
# positive (the full Laplacian at 200k rows: 4e15; its L_II: 1e2).
_SINGULAR_COND = 1e12


# ----------------------------------------------------------------------------- discovery


def _loaded_cholmod() -> str | None:
    """The CHOLMOD backend already usable in this process, if any.

    A wheel counts as loaded only if its extension module exports its solver class: when
    the second wheel was imported despite the conflict, its module is in ``sys.modules``
    but broken.
    """
    for name, (_, holder, cls) in _CHOLMOD_WHEELS.items():
        module = sys.modules.get(holder)
        if module is not None and hasattr(module, cls):
            return name
    return None


def _installed(package: str) -> bool:
    """Whether ``package`` can be found, without importing (and so loading) it."""
    try:
        return importlib.util.find_spec(package) is not None
    except (ImportError, ValueError):
        return False


def available_backends() -> tuple[str, ...]:
    """The backends that can be used in this process now, in the order ``"auto"`` tries them.

    Returns
    -------
    names : tuple of str
        A subset of :data:`BACKENDS`, always ending with ``"scipy"``.  Once a CHOLMOD
        backend has been imported (by this module or anyone else), the other one is no
        longer listed: the two wheels cannot share a process.

    Notes
    -----
    Nothing is imported: a CHOLMOD backend not yet loaded is listed when
    ``importlib.util.find_spec`` finds it, and may still fail to import, in which case
    ``backend="auto"`` moves on to the next one.

    Examples
    --------
    >>> available_backends()[-1]
    'scipy'
    """
    loaded = _loaded_cholmod()
    if loaded is not None:
        return (loaded, "scipy")
    return tuple(
        name
        for name in BACKENDS
        if name not in _CHOLMOD_WHEELS or _installed(_CHOLMOD_WHEELS[name][0])
    )


def _import_cholmod(name: str) -> Any:
    """Import the CHOLMOD wheel ``name``, refusing if the other one is loaded."""
    package, holder, cls = _CHOLMOD_WHEELS[name]
    loaded = _loaded_cholmod()
    if loaded is not None and loaded != name:
        raise ParameterError(
            f"backend={name!r} cannot be used in this process: {_CHOLMOD_WHEELS[loaded][0]} "
            f"is already loaded, and {package} bundles the same CHOLMOD extension classes, "
            f"so importing both fails; use backend={loaded!r} or 'scipy' here, or run "
            f"{name!r} in a separate process"
        )
    if holder in sys.modules and not hasattr(sys.modules[holder], cls):
        raise ParameterError(f"backend={name!r}: {package} was imported but is broken here")
    try:
        return importlib.import_module(package)
    except ImportError as exc:
        raise ParameterError(
            f"backend={name!r} needs {package}, which failed to import: {exc}"
        ) from exc


# ----------------------------------------------------------------------------- validation


def _as_square_csc(A: Any) -> sp.csc_matrix:
    """A canonical float64 CSC copy of the sparse square matrix ``A``."""
    if not sp.issparse(A):
        raise ParameterError(
            f"A must be a scipy.sparse matrix, got {type(A).__name__}; "
            "convert dense input with scipy.sparse.csc_matrix"
        )
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ParameterError(f"A must be square, got shape {A.shape}")
    if A.shape[0] == 0:
        raise ParameterError("A must have at least one row, got shape (0, 0)")
    if not (np.issubdtype(A.dtype, np.floating) or np.issubdtype(A.dtype, np.integer)):
        raise ParameterError(f"A must be real, got dtype {A.dtype}")
    if A.shape[0] >= 2**31 - 1 or A.nnz >= 2**31 - 1:
        raise ParameterError(f"A is too large for 32-bit indices: shape {A.shape}, nnz {A.nnz}")
    C = sp.csc_matrix(A, dtype=np.float64, copy=True)
    C.sum_duplicates()  # also sorts the indices, as CHOLMOD expects
    if not np.all(np.isfinite(C.data)):
        raise ParameterError("A must have finite entries, found NaN or infinity")
    return C


def _check_symmetric_positive_diagonal(A: sp.csc_matrix) -> None:
    """Raise unless ``A`` is symmetric with a positive diagonal (necessary for SPD)."""
    scale = float(np.abs(A.data).max(initial=0.0))
    asym = abs(A - A.T)
    worst = float(asym.max()) if asym.nnz else 0.0
    if worst > _SYMMETRY_RTOL * scale:
        raise ParameterError(
            f"A must be symmetric positive definite, but max |A - A.T| = {worst:.3g} "
            f"exceeds {_SYMMETRY_RTOL:g} * max |A| = {_SYMMETRY_RTOL * scale:.3g}"
        )
    d = A.diagonal()
    bad = np.flatnonzero(~(d > 0))
    if bad.size:
        raise ParameterError(
            f"A must be symmetric positive definite, but its diagonal has {bad.size} "
            f"non-positive entries (first A[{bad[0]}, {bad[0]}] = {d[bad[0]]:.3g})"
        )


def _not_spd(backend: str, detail: str) -> ParameterError:
    return ParameterError(
        f"A must be symmetric positive definite, but the {backend} factorization "
        f"failed: {detail} (for a Dirichlet Laplacian: does every connected component of the "
        "mesh have a boundary vertex?)"
    )


def _pivots_ok(d: NDArray[np.float64]) -> bool:
    """Whether the L D L' pivots ``d`` are all positive and not lost in rounding."""
    if not np.all(np.isfinite(d)) or not np.all(d > 0):
        return False
    return bool(d.min() > d.size * np.finfo(np.float64).eps * d.max())


def _certified_by_dominance(A: sp.csc_matrix) -> bool:
    """Whether ``A`` is provably PD by diagonal dominance (Taussky's theorem).

    A symmetric matrix with positive diagonal that is weakly diagonally dominant is PSD;
    it is PD if, in every connected component of its graph, some row is strictly dominant.
    Cotangent Laplacians of constrained Delaunay meshes restricted to the interior pass.
    """
    d = A.diagonal()
    off = abs(A).sum(axis=0).A1 - np.abs(d)
    margin = d - off
    if np.any(margin < -_DOMINANCE_RTOL * d):
        return False
    strict = margin > _DOMINANCE_RTOL * d
    _, labels = csgraph.connected_components(A, directed=False)
    return bool(np.all(np.bincount(labels, weights=strict) > 0))


# ----------------------------------------------------------------------------- backends


def _block_size(n: int, preferred: int) -> int:
    """Columns per solve call: ``preferred``, unless that exceeds the scratch budget."""
    return max(1, min(preferred, _BLOCK_BYTES // (32 * n)))


def _c_block(B: NDArray[np.float64], j0: int, j1: int) -> NDArray[np.float64]:
    """Columns ``j0:j1`` of ``B`` as a C-contiguous array (1-D if ``B`` is)."""
    return np.ascontiguousarray(B if B.ndim == 1 else B[:, j0:j1])


class _CholespyBackend:
    """cholespy.CholeskySolverD: CHOLMOD simplicial LL'."""

    name = "cholespy"

    def __init__(self, A: sp.csc_matrix) -> None:
        cholespy = _import_cholmod(self.name)
        n = A.shape[0]
        try:
            # Fresh index copies: the wheel may sort them in place.
            self._solver = cholespy.CholeskySolverD(
                n,
                A.indptr.astype(np.int32),
                A.indices.astype(np.int32),
                A.data.copy(),
                cholespy.MatrixType.CSC,
            )
        except ValueError as exc:
            raise _not_spd(self.name, str(exc)) from None
        self.block = _block_size(n, _CHOLMOD_BLOCK)

    def solve(self, B: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        r = 1 if B.ndim == 1 else B.shape[1]
        for j0 in range(0, r, self.block):
            j1 = min(r, j0 + self.block)
            b = _c_block(B, j0, j1)
            x = np.empty_like(b)
            self._solver.solve(b, x)
            if B.ndim == 1:
                out[:] = x
            else:
                out[:, j0:j1] = x


class _SksparseBackend:
    """sksparse_minimal.SparseCholesky: CHOLMOD supernodal factor, simplicial solve."""

    name = "sksparse"

    def __init__(self, A: sp.csc_matrix) -> None:
        sksparse = _import_cholmod(self.name)
        n = A.shape[0]
        # The wheel sorts the arrays in place and reallocs them to the de-duplicated size:
        # hand it private canonical copies, so that realloc is a no-op on memory we own.
        C = sp.csc_matrix(
            (A.data.copy(), A.indices.astype(np.int32), A.indptr.astype(np.int32)),
            shape=A.shape,
        )
        try:
            self._factor = sksparse.SparseCholesky(C)
        except ValueError as exc:
            raise _not_spd(self.name, str(exc)) from None
        # CHOLMOD picks a simplicial L D L' for small fill, and that succeeds on indefinite
        # matrices; solve_D(1) = 1 / D exposes its pivots (all ones for an LL' factor).
        with np.errstate(divide="ignore", invalid="ignore"):
            pivots = 1.0 / self._factor.solve_D(np.ones(n))
        if not _pivots_ok(pivots):
            raise _not_spd(self.name, "the L D L' factorization has non-positive pivots")
        core = getattr(self._factor, "_solver", None)  # private, hence the guard
        if core is not None and core.is_super():
            # Supernodal solves use the bundled reference BLAS: simplicial is ~2x faster.
            core.change_factor(True, False)
        self.block = _block_size(n, _CHOLMOD_BLOCK)

    def solve(self, B: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        r = 1 if B.ndim == 1 else B.shape[1]
        for j0 in range(0, r, self.block):
            j1 = min(r, j0 + self.block)
            x = self._factor.solve_A(_c_block(B, j0, j1))
            if B.ndim == 1:
                out[:] = x
            else:
                out[:, j0:j1] = x


def _workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _blas_limiter() -> Any:
    """A factory of contexts confining BLAS to one thread, or None if that is impossible.

    SuperLU's solve calls OpenBLAS, whose own threads fight the solve threads: 64
    right-hand sides at 200k rows took 1.2-6 s with OpenBLAS threads and 0.7 s with one
    BLAS thread and two solve threads.  threadpoolctl can switch them off at run time;
    without it only ``OPENBLAS_NUM_THREADS=1`` (or ``OMP_NUM_THREADS=1``) set before
    start-up does.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        pass
    else:
        # threadpool_limits acts when called, so it is called only inside ``with``.
        return lambda: threadpool_limits(limits=1, user_api="blas")
    if os.environ.get("OPENBLAS_NUM_THREADS", os.environ.get("OMP_NUM_THREADS")) == "1":
        return nullcontext
    return None


class _ScipyBackend:
    """SuperLU with a symmetric ordering and no pivoting, column blocks on threads."""

    name = "scipy"

    def __init__(self, A: sp.csc_matrix) -> None:
        n = A.shape[0]
        try:
            self._lu = spla.splu(
                A,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise _not_spd(self.name, str(exc)) from None
        if not np.array_equal(self._lu.perm_r, self._lu.perm_c):
            raise _not_spd(self.name, "SuperLU had to pivot off the diagonal")
        if not _certified_by_dominance(A):
            # U = D L' here, so its diagonal holds the pivots.  Reading it makes SuperLU
            # cache a copy of L and U, doubling memory, hence only when dominance fails.
            if not _pivots_ok(self._lu.U.diagonal()):
                raise _not_spd(self.name, "the L D L' factorization has non-positive pivots")
        self.block = _block_size(n, _SCIPY_BLOCK)
        self.workers = _workers()

    def _spans(self, r: int, workers: int) -> list[tuple[int, int]]:
        # At least one block per worker when there are enough columns.
        size = max(1, min(self.block, -(-r // workers)))
        return [(j0, min(r, j0 + size)) for j0 in range(0, r, size)]

    def solve(self, B: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        if B.ndim == 1:
            out[:] = self._lu.solve(B)
            return
        limiter = _blas_limiter() if self.workers > 1 else None
        # Without a BLAS thread limit, solve threads only add to the oversubscription.
        workers = self.workers if limiter is not None else 1
        spans = self._spans(B.shape[1], workers)

        def run(span: tuple[int, int]) -> None:
            j0, j1 = span
            out[:, j0:j1] = self._lu.solve(np.asfortranarray(B[:, j0:j1]))

        if workers == 1 or len(spans) == 1:
            for span in spans:
                run(span)
            return
        with limiter(), ThreadPoolExecutor(min(workers, len(spans))) as pool:
            # list() re-raises the first exception of any block.
            list(pool.map(run, spans))


_BACKEND_CLASSES = {
    "sksparse": _SksparseBackend,
    "cholespy": _CholespyBackend,
    "scipy": _ScipyBackend,
}


def _factor_auto(A: sp.csc_matrix) -> Any:
    """Factor with the first backend of :func:`available_backends` that imports."""
    for name in available_backends():
        if name in _CHOLMOD_WHEELS:
            try:
                _import_cholmod(name)
            except ParameterError:
                continue  # installed but broken: fall through to the next backend
        return _BACKEND_CLASSES[name](A)
    return _ScipyBackend(A)


def _condition_estimate(A: sp.csc_matrix, impl: Any) -> float:
    """A cheap lower-bound-like estimate ``||A||_1 ||x|| / ||b||`` with ``x = A^-1 b``.

    One solve with a fixed random ``b``; a numerically singular A makes ``x`` explode.
    """
    n = A.shape[0]
    b = np.random.default_rng(0).standard_normal(n)
    x = np.empty(n)
    impl.solve(b, x)
    if not np.all(np.isfinite(x)):
        return float("inf")
    norm_A = float(abs(A).sum(axis=0).max())
    return norm_A * float(np.linalg.norm(x)) / float(np.linalg.norm(b))


# ----------------------------------------------------------------------------- facade


class CholeskyFactor:
    """A sparse symmetric positive definite matrix, factored once, solved many times.

    Parameters
    ----------
    A : (n, n) scipy.sparse matrix of float
        Symmetric positive definite, CSC or CSR (other formats are converted), such as the
        Dirichlet-restricted cotangent Laplacian ``L_II`` of
        :func:`divroute.laplacian.dirichlet_split`.
    backend : {"auto", "sksparse", "cholespy", "scipy"}, keyword-only
        ``"auto"`` takes the fastest of :func:`available_backends` that loads; see the
        module docstring for the measurements behind that order.

    Attributes
    ----------
    backend : str
        The backend actually used.
    shape : tuple of int
        ``(n, n)``.
    nnz : int
        Stored entries of ``A``.
    factor_seconds : float
        Wall-clock time of the factorization (input checks included).

    Raises
    ------
    ParameterError
        If ``backend`` is unknown or cannot be loaded in this process (the two CHOLMOD
        wheels exclude each other), or if ``A`` is not sparse, not square, not finite, not
        symmetric, or not positive definite.

    Notes
    -----
    This is the "pre-factoring A and performing back-substitution for the different
    b_j" of eq. (6) of the paper.  Positive definiteness is checked, not assumed:
    symmetry and a positive diagonal up front; CHOLMOD LL' fails on a non-positive pivot;
    L D L' pivots are checked explicitly (or, for scipy, diagonal dominance certifies them);
    and one solve with a random right-hand side estimates the condition number, which
    catches a singular semi-definite matrix (a Laplacian without boundary rows) whose zero
    pivot rounding happened to make positive.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> A = sp.csc_matrix(np.array([[4.0, -1.0], [-1.0, 3.0]]))
    >>> factor = CholeskyFactor(A, backend="scipy")
    >>> np.allclose(A @ factor.solve(np.array([1.0, 2.0])), [1.0, 2.0])
    True
    """

    def __init__(self, A: Any, *, backend: str = "auto") -> None:
        if backend != "auto" and backend not in BACKENDS:
            raise ParameterError(
                f"backend must be 'auto' or one of {', '.join(map(repr, BACKENDS))}; "
                f"got {backend!r}"
            )
        start = time.perf_counter()
        C = _as_square_csc(A)
        _check_symmetric_positive_diagonal(C)
        impl = _factor_auto(C) if backend == "auto" else _BACKEND_CLASSES[backend](C)
        cond = _condition_estimate(C, impl)
        if not cond <= _SINGULAR_COND:
            raise _not_spd(impl.name, f"numerically singular, condition estimate {cond:.3g}")
        self.factor_seconds: float = time.perf_counter() - start
        self._impl = impl
        # CHOLMOD keeps its scratch in one shared ``common`` per factor (and SuperLU in its
        # own object): two threads must not solve with one factor at the same time.
        self._lock = threading.Lock()
        self.backend: str = impl.name
        self.shape: tuple[int, int] = (int(C.shape[0]), int(C.shape[1]))
        self.nnz: int = int(C.nnz)

    def solve(self, B: ArrayLike) -> NDArray[np.float64]:
        """Solve ``A X = B``.

        Parameters
        ----------
        B : (n,) or (n, r) array_like of float
            One right-hand side, or ``r`` of them as columns (any ``r``; large blocks are
            solved a few columns at a time to bound scratch memory).

        Returns
        -------
        X : ndarray of float64, the shape of ``B``

        Raises
        ------
        ParameterError
            If ``B`` is not real, not finite, or its first dimension is not ``n``.
        """
        B = np.asarray(B)
        if np.iscomplexobj(B) or not (
            np.issubdtype(B.dtype, np.floating) or np.issubdtype(B.dtype, np.integer)
        ):
            raise ParameterError(f"B must be a real array, got dtype {B.dtype}")
        n = self.shape[0]
        if B.ndim not in (1, 2) or B.shape[0] != n:
            raise ParameterError(f"B must have shape ({n},) or ({n}, r), got {B.shape}")
        B = B.astype(np.float64, copy=False)
        if not np.all(np.isfinite(B)):
            raise ParameterError("B must have finite entries, found NaN or infinity")
        out = np.empty(B.shape, dtype=np.float64)
        if B.size:
            with self._lock:
                self._impl.solve(B, out)
        return out

    def __repr__(self) -> str:
        n = self.shape[0]
        return (
            f"CholeskyFactor(n={n}, nnz={self.nnz}, backend={self.backend!r}, "
            f"factor_seconds={self.factor_seconds:.3g})"
        )


__all__ = ["BACKENDS", "CholeskyFactor", "available_backends"]
