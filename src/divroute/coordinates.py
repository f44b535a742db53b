"""Reduced coordinates (harmonic measures of boundary segments) by one factorization.

The Dirichlet problem of eq. (6) is solved on the interior vertices: with ``L`` the cotangent
Laplacian split into interior (I) and boundary (B) blocks, the coordinates are
``Phi_B = G`` (the basis values at the boundary) and ``Phi_I = -L_II^{-1} L_IB G``; ``L_II`` is
factored once (sparse Cholesky) and all n right-hand sides are solved as one block.

Numerics, deliberately
----------------------
Harmonic measure decays exponentially along corridors, so far from a segment the true value
can be far below the solve's absolute accuracy (~1e-16) and the computed one may be tiny,
zero, or slightly negative.  Interior coordinates are therefore clipped from below at
:data:`COORD_FLOOR` = 1e-300: every interior vertex keeps strictly positive coordinates, so
logarithms stay finite (>= -690.8) and no interior vertex is ever at infinite KL distance.
The clipped amounts are below 1e-16, so the coordinates still sum to one to rounding.
Boundary vertices keep their exact basis values, zeros included (see
:mod:`divroute.divergence` for what zeros mean).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import ResourceLimitError
from .laplacian import cotangent_laplacian, dirichlet_split
from .mesh import Mesh

if TYPE_CHECKING:
    import scipy.sparse as sp

COORD_FLOOR = 1e-300
#: Default memory limit of the full Poisson kernel (bytes); change it with ``memory_limit=``.
FULL_KERNEL_LIMIT = 4 * 2**30


class HarmonicSolver:
    """Factor the Dirichlet Laplacian of a mesh once; extend boundary data harmonically.

    Parameters
    ----------
    mesh : Mesh
    backend : str
        Sparse Cholesky backend (see :mod:`divroute.solvers`), ``"auto"`` picks the fastest.

    Examples
    --------
    >>> solver = HarmonicSolver(mesh)            # doctest: +SKIP
    >>> Phi = solver.extend(G)   # (k, n) from (b, n) boundary data  # doctest: +SKIP
    """

    def __init__(self, mesh: Mesh, *, backend: str = "auto") -> None:
        self.mesh = mesh
        t0 = time.perf_counter()
        L = cotangent_laplacian(mesh.vertices, mesh.triangles)
        self.laplacian_seconds = time.perf_counter() - t0
        self.boundary_order = np.concatenate(mesh.loop_vertices)
        L_II, L_IB, interior, boundary = dirichlet_split(L, self.boundary_order)
        self.interior = interior
        self.boundary = boundary  # sorted
        # Map from the loop order of boundary_order to the sorted order of L_IB's columns.
        self._perm = np.searchsorted(boundary, self.boundary_order)
        self.L_IB = L_IB
        t0 = time.perf_counter()
        from .solvers import CholeskyFactor  # scipy.sparse.linalg: only where a build needs it

        self.factor = CholeskyFactor(L_II, backend=backend)
        self.factor_seconds = time.perf_counter() - t0
        self.solve_seconds = 0.0

    @property
    def backend(self) -> str:
        return self.factor.backend

    def extend(
        self,
        G: sp.spmatrix | NDArray,
        *,
        floor: float | None = COORD_FLOOR,
        dtype=np.float64,
        block: int | None = None,
        progress=None,
        order: str = "C",
    ) -> NDArray:
        """Harmonic extension of boundary data.

        Parameters
        ----------
        G : (b, r) sparse or dense, rows in loop order (``np.concatenate(mesh.loop_vertices)``)
        floor : float or None
            Interior values are clipped from below at ``floor`` (module docstring).
        dtype : output dtype (float64, or float32 for the full kernel)
        block : int, optional
            Solve in blocks of this many columns (bounds the float64 working memory).
        order : "C" or "F", the memory layout of the result (column blocks fill "F" fastest)

        Returns
        -------
        U : (k, r) array; boundary rows equal G, interior rows are discrete harmonic.
        """
        import scipy.sparse as sp

        k = self.mesh.n_vertices
        Gs = (
            sp.csr_matrix(G)[np.argsort(self._perm)]
            if sp.issparse(G)
            else np.asarray(G)[np.argsort(self._perm)]
        )
        r = Gs.shape[1]
        U = np.empty((k, r), dtype=dtype, order=order)
        block = r if block is None else max(1, int(block))
        t0 = time.perf_counter()
        for a in range(0, r, block):
            Gb = Gs[:, a : a + block]
            rhs = -(self.L_IB @ Gb)
            rhs = rhs.toarray() if sp.issparse(rhs) else np.asarray(rhs)
            X = self.factor.solve(np.ascontiguousarray(rhs, dtype=np.float64))
            if floor is not None:
                np.clip(X, floor, None, out=X)
            U[self.interior, a : a + block] = X
            Gd = Gb.toarray() if sp.issparse(Gb) else np.asarray(Gb)
            U[self.boundary, a : a + block] = Gd
            if progress is not None:
                progress(min(a + block, r) - a)
        self.solve_seconds += time.perf_counter() - t0
        return U

    def __repr__(self) -> str:
        return (
            f"HarmonicSolver(k={self.mesh.n_vertices}, interior={len(self.interior)}, "
            f"boundary={len(self.boundary)}, backend={self.backend!r})"
        )


def full_kernel_bytes(mesh: Mesh, *, block: int = 256) -> int:
    """Memory the full Poisson kernel needs: k x b float32, plus a float64 solve block."""
    k, b = mesh.n_vertices, len(mesh.boundary)
    return 4 * k * b + 8 * 3 * k * min(block, b)


def full_poisson_kernel(
    solver: HarmonicSolver,
    *,
    memory_limit: int | None = FULL_KERNEL_LIMIT,
    block: int = 256,
    progress=None,
) -> NDArray[np.float32]:
    """The CGH17 coordinates: one harmonic measure per boundary vertex (float32 storage).

    Column ``c`` is the harmonic extension of the hat function of boundary vertex
    ``np.concatenate(mesh.loop_vertices)[c]``.  Refuses up front, with the estimate, when
    :func:`full_kernel_bytes` exceeds ``memory_limit`` (bytes; None for no limit).
    """
    import scipy.sparse as sp

    need = full_kernel_bytes(solver.mesh, block=block)
    if memory_limit is not None and need > memory_limit:
        k, b = solver.mesh.n_vertices, len(solver.mesh.boundary)
        raise ResourceLimitError(
            f"the full Poisson kernel needs about {need / 2**30:.2f} GiB ({k:,} vertices x "
            f"{b:,} boundary vertices as float32), over the limit of "
            f"{memory_limit / 2**30:.2f} GiB; raise memory_limit or use reduced coordinates"
        )
    b = len(solver.boundary_order)
    G = sp.identity(b, format="csr")
    # float32 cannot hold the 1e-300 floor: interior values are kept at least the smallest
    # normal float32 (1.2e-38), so they stay positive and their logarithms finite (>= -87.3).
    return solver.extend(G, floor=float(np.finfo(np.float32).tiny), dtype=np.float32,
                         block=block, progress=progress, order="F")
