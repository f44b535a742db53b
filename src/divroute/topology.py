"""The topology of a triangle mesh, derived once from one sort of its half-edges: edges, the
vertex graph (CSR), boundary edges, triangle neighbours, vertex-to-triangle lists and the
angular order of each vertex's neighbours."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True, eq=False)
class Topology:
    """Connectivity of a mesh of k vertices and t counter-clockwise triangles.

    Half-edge ``h = i * t + j`` is the edge of triangle j opposite its corner i, directed
    counter-clockwise: from ``F[j, (i + 1) % 3]`` to ``F[j, (i + 2) % 3]``, so triangle j lies
    on its left.

    Attributes
    ----------
    edges : (e, 2) int64, the undirected edges, smaller index first, in lexicographic order
    indptr : (k + 1,) int64 and indices : (2 e,) int64, the vertex graph in CSR form, each
        row's neighbours in increasing order
    lengths : (2 e,) float64, the Euclidean length of each CSR entry's edge
    boundary_edges : (b, 2) int64, the edges in one triangle only, as directed in it (the
        domain on their left)
    boundary_owner : (b,) int64, that triangle
    nbr : (t, 3) int64, the triangle across the edge opposite each corner, -1 on the boundary
    vt_ptr : (k + 1,) int64 and vt_idx : (3 t,) int64, the triangles around each vertex (CSR),
        in increasing order
    vertices : (k, 2) float64, the mesh's own array (not a copy), for the angular link order,
        which is derived on first use

    Derived at k = 200k in about 0.2 s (0.08 s more for the link order), where the separate
    derivations it replaces took 2.4 s.
    """

    edges: NDArray[np.int64]
    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    lengths: NDArray[np.float64]
    boundary_edges: NDArray[np.int64]
    boundary_owner: NDArray[np.int64]
    nbr: NDArray[np.int64]
    vt_ptr: NDArray[np.int64]
    vt_idx: NDArray[np.int64]
    vertices: NDArray[np.float64]

    @classmethod
    def from_triangles(cls, vertices: ArrayLike, triangles: ArrayLike) -> Topology:
        """Derive the topology of the mesh (V (k, 2), F (t, 3) counter-clockwise)."""
        V = np.asarray(vertices, dtype=np.float64)
        F = np.asarray(triangles, dtype=np.int64)
        k, t = len(V), len(F)
        h = _HalfEdges(k, F)
        edges = h.edges
        indptr, indices, edge = _edge_csr(k, edges)
        # Per undirected edge, both CSR entries get the same length, as a symmetric matrix.
        lengths = np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1)[edge]
        # Strategy: the two half-edges of an interior edge are neighbours in the sorted
        # order; each names the other's triangle across it.
        nbr = np.full((t, 3), -1, dtype=np.int64)
        i1, i2 = h.order[h.pair], h.order[h.pair + 1]
        nbr[i1 % t, i1 // t] = i2 % t
        nbr[i2 % t, i2 // t] = i1 % t
        # Boundary half-edges in the order of the blocks (0, 1), (1, 2), (2, 0) of the
        # corners, then by triangle, as mesh snapping has always enumerated them.
        once = h.single
        once = once[np.argsort((once // t + 1) % 3 * t + once % t)]
        boundary_edges = np.stack([h.a[once], h.b[once]], axis=1)
        counts = np.bincount(F.ravel(), minlength=k)
        vt_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        vt_idx = (_stable_argsort_int(F.ravel(), k) // 3).astype(np.int64)
        return cls(edges, indptr, indices, lengths, boundary_edges, once % t, nbr, vt_ptr,
                   vt_idx, V)

    @property
    def n_vertices(self) -> int:
        return len(self.indptr) - 1

    def neighbours(self, v: int) -> NDArray[np.int64]:
        """The neighbours of vertex v, in increasing order."""
        return self.indices[self.indptr[v]:self.indptr[v + 1]]

    def vertex_triangles(self, v: int) -> NDArray[np.int64]:
        """The triangles around vertex v, in increasing order."""
        return self.vt_idx[self.vt_ptr[v]:self.vt_ptr[v + 1]]

    @cached_property
    def link_order(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Neighbours of every vertex in counter-clockwise angular order from the direction
        -x (CSR: ptr, neighbour, row); the ptr is :attr:`indptr`."""
        k, ptr = self.n_vertices, self.indptr
        degree = np.diff(ptr)
        rows = np.repeat(np.arange(k), degree)
        d = self.vertices[self.indices] - self.vertices[rows]
        angle = np.arctan2(d[:, 1], d[:, 0])
        width = int(degree.max(initial=0))
        if k * width <= 4 * len(rows) + 64:
            # Strategy: rows padded with +inf to the largest degree and sorted along axis 1
            # (stable, as lexsort), 8x faster than one lexsort of every entry at k = 200k.
            M = np.full((k, width), np.inf)
            M[rows, np.arange(len(rows)) - ptr[rows]] = angle
            col = np.argsort(M, axis=1, kind="stable")
            order = (ptr[:-1, None] + col)[np.arange(width) < degree[:, None]]
        else:  # a few vertices of very high degree: padding would waste memory
            order = np.lexsort((angle, rows))
        return ptr, self.indices[order], rows[order]

    @property
    def nbytes(self) -> int:
        arrays = (self.edges, self.indptr, self.indices, self.lengths, self.boundary_edges,
                  self.boundary_owner, self.nbr, self.vt_ptr, self.vt_idx)
        total = sum(a.nbytes for a in arrays)
        if "link_order" in self.__dict__:
            total += sum(a.nbytes for a in self.link_order[1:])
        return int(total)

    def __repr__(self) -> str:
        return (f"Topology(vertices={self.n_vertices}, edges={len(self.edges)}, "
                f"triangles={len(self.nbr)}, boundary_edges={len(self.boundary_edges)})")


class _HalfEdges:
    """The 3 t half-edges of F sorted by their undirected edge: the one sort."""

    def __init__(self, k: int, F: NDArray[np.int64]) -> None:
        self.a = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
        self.b = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
        lo, hi = np.minimum(self.a, self.b), np.maximum(self.a, self.b)
        key = lo * np.int64(k) + hi
        self.order = np.argsort(key)
        ks = key[self.order]
        first = np.ones(len(ks), dtype=bool)
        first[1:] = ks[1:] != ks[:-1]
        starts = self.order[first]
        self.edges = np.stack([lo[starts], hi[starts]], axis=1)
        #: Positions p in the sorted order where p and p + 1 are the two halves of one edge.
        self.pair = np.flatnonzero(~first[1:])
        paired = np.zeros(len(ks), dtype=bool)
        paired[self.pair] = True
        paired[self.pair + 1] = True
        #: The half-edges alone on their edge (the boundary), in no particular order.
        self.single = self.order[~paired]


def _edge_csr(k: int, edges: NDArray[np.int64]):
    """CSR (indptr, indices, edge) of the symmetric vertex graph of lexicographically sorted
    edges (lo < hi), rows sorted; ``edge`` names each entry's edge."""
    import scipy.sparse as sp

    # Strategy: the sorted edges are already the upper triangle U in CSR form, its data the
    # edge ids (+ 1, so none is an explicit zero); U + U^T is scipy's counting sort in C.
    lo, hi = edges[:, 0], edges[:, 1]
    indptr_up = np.concatenate([[0], np.cumsum(np.bincount(lo, minlength=k))])
    U = sp.csr_matrix((np.arange(1, len(edges) + 1, dtype=np.int64), hi, indptr_up),
                      shape=(k, k))
    A = (U + U.T).tocsr()
    return (A.indptr.astype(np.int64), A.indices.astype(np.int64),
            A.data.astype(np.int64) - 1)


def _stable_argsort_int(x: NDArray[np.int64], bound: int) -> NDArray[np.int64]:
    """Stable argsort of integers in [0, bound): two 16-bit radix passes where they fit in 32
    bits (numpy radix-sorts 16-bit keys, several times faster than its timsort of int64)."""
    x = np.asarray(x)
    if bound <= 1 << 16:
        return np.argsort(x.astype(np.uint16), kind="stable")
    if bound > 1 << 32:  # pragma: no cover - meshes are capped at 5 million vertices
        return np.argsort(x, kind="stable")
    low = np.argsort((x & 0xFFFF).astype(np.uint16), kind="stable")
    high = np.argsort((x[low] >> 16).astype(np.uint16), kind="stable")
    return low[high]


def vertex_graph(k: int, triangles: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The CSR pattern (indptr, indices) of the vertex graph of triangles F, rows sorted."""
    h = _HalfEdges(k, np.asarray(triangles, dtype=np.int64))
    indptr, indices, _ = _edge_csr(k, h.edges)
    return indptr, indices
