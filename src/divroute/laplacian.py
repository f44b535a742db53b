"""Cotangent Laplacian (linear FEM, Pinkall & Polthier 1993) of a planar triangle mesh."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    import scipy.sparse as sp


def cotangent_weights(V: ArrayLike, F: ArrayLike) -> NDArray[np.float64]:
    """Half-cotangents of the angles of every triangle.

    Parameters
    ----------
    V : (k, 2) array_like of float
        Vertex positions.
    F : (t, 3) array_like of int
        Triangles, counter-clockwise.

    Returns
    -------
    C : (t, 3) ndarray of float64
        ``C[f, i]`` is ``cot(angle at corner i) / 2``; it weighs the edge opposite corner i,
        joining ``F[f, (i + 1) % 3]`` and ``F[f, (i + 2) % 3]``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    # Strategy: for corner i, the two edge vectors leaving it are a = V[i+1]-V[i] and
    # b = V[i+2]-V[i]; cot = (a.b) / |a x b|, one vectorised pass per corner.
    C = np.empty(F.shape, dtype=np.float64)
    for i in range(3):
        p = V[F[:, i]]
        a = V[F[:, (i + 1) % 3]] - p
        b = V[F[:, (i + 2) % 3]] - p
        dot = np.einsum("ij,ij->i", a, b)
        cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        C[:, i] = 0.5 * dot / cross
    return C


def cotangent_laplacian(V: ArrayLike, F: ArrayLike) -> sp.csr_matrix:
    """The cotangent Laplacian, symmetric positive semi-definite, rows summing to zero.

    Parameters
    ----------
    V : (k, 2) array_like of float
    F : (t, 3) array_like of int

    Returns
    -------
    L : (k, k) scipy.sparse.csr_matrix of float64
        ``L[i, j] = -(cot a_ij + cot b_ij) / 2`` for an edge ij with opposite angles
        a_ij, b_ij (one of them for a boundary edge), and ``L[i, i] = -sum_j L[i, j]``.

    Notes
    -----
    This is the stiffness matrix of linear finite elements, the matrix A of eq. (6) of the
    paper before the Dirichlet rows are replaced.  On a constrained Delaunay triangulation
    every interior edge weight is non-negative.
    """
    import scipy.sparse as sp

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    k = len(V)
    C = cotangent_weights(V, F)
    i = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    w = np.concatenate([C[:, 0], C[:, 1], C[:, 2]])
    off = sp.coo_matrix((-w, (i, j)), shape=(k, k))
    off = off + off.T
    off = off.tocsr()
    diag = -np.asarray(off.sum(axis=1)).ravel()
    L = off + sp.diags(diag)
    return sp.csr_matrix(L)


def edge_weights(V: ArrayLike, F: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Every undirected edge once, with its cotangent weight ``(cot a + cot b) / 2``.

    Returns
    -------
    E : (e, 2) ndarray of int64, ``E[:, 0] < E[:, 1]``
    w : (e,) ndarray of float64; negative entries are non-Delaunay edges.
    """
    F = np.asarray(F, dtype=np.int64)
    C = cotangent_weights(V, F)
    i = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    w = np.concatenate([C[:, 0], C[:, 1], C[:, 2]])
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    key = lo * (int(hi.max(initial=0)) + 1) + hi
    uniq, inv = np.unique(key, return_inverse=True)
    wsum = np.bincount(inv, weights=w, minlength=len(uniq))
    first = np.zeros(len(uniq), dtype=np.int64)
    first[inv[::-1]] = np.arange(len(inv))[::-1]
    E = np.stack([lo[first], hi[first]], axis=1)
    return E, wsum


def negative_cotangent_weights(V: ArrayLike, F: ArrayLike, *, tol: float = 1e-12
                               ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The edges whose cotangent weight is negative (below ``-tol``), and their weights.

    On a constrained Delaunay triangulation only boundary edges opposite an obtuse angle (and
    constrained edges) can appear; a negative weight breaks the discrete maximum principle,
    so the coordinates may dip below zero near such an edge.
    """
    E, w = edge_weights(V, F)
    bad = w < -tol
    return E[bad], w[bad]


def dirichlet_split(
    L: sp.spmatrix, boundary: ArrayLike
) -> tuple[sp.csc_matrix, sp.csr_matrix, NDArray[np.int64], NDArray[np.int64]]:
    """Restrict L to the interior vertices for a Dirichlet problem.

    Parameters
    ----------
    L : (k, k) sparse matrix
    boundary : (b,) array_like of int
        Indices of the boundary vertices (the Dirichlet set).

    Returns
    -------
    L_II : (k-b, k-b) csc_matrix, symmetric positive definite on a connected mesh
    L_IB : (k-b, b) csr_matrix
    interior, boundary : index arrays, in the order of the rows and columns above

    Notes
    -----
    The discrete harmonic extension of boundary values ``g`` is ``u_I = -L_II^{-1} L_IB g``,
    which is eq. (6) of the paper with the boundary rows of A replaced by the identity.
    """
    import scipy.sparse as sp

    L = sp.csr_matrix(L)
    k = L.shape[0]
    boundary = np.unique(np.asarray(boundary, dtype=np.int64))
    mask = np.ones(k, dtype=bool)
    mask[boundary] = False
    interior = np.flatnonzero(mask)
    L_I = L[interior]
    return sp.csc_matrix(L_I[:, interior]), sp.csr_matrix(L_I[:, boundary]), interior, boundary
