"""The topology of a triangle mesh, derived once by counting sorts (numba): edges, the vertex
graph (CSR), boundary edges, triangle neighbours, vertex-to-triangle lists and the angular
order of each vertex's neighbours."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import njit
from .errors import ParameterError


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

    Every edge is in one or two triangles (a manifold mesh, as Triangle makes); corners of a
    triangle are distinct.  Derived by counting sorts, no comparison sort: at k = 200k
    (office, 400,682 triangles, shared 2-core machine) in 62 ms, where the numpy sort of the
    half-edges it replaced took 0.22 s for the same arrays bit for bit; the link order
    takes 53 ms more on first use (0.095 s before).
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
        """Derive the topology of the mesh (V (k, 2), F (t, 3) counter-clockwise).

        Raises
        ------
        ParameterError
            If F indexes no vertex of V, repeats a corner, or puts an edge in more than two
            triangles.
        """
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        F = _checked_triangles(len(V), triangles)
        vt_ptr, vt_idx, order, key = _sorted_half_edges(len(V), F)
        t, e = len(F), _count_runs(key)
        # Strategy: every large array is made by numpy, which asks the kernel for huge pages
        # (madvise); numba's allocator takes 4 KB pages, whose faults cost more than the
        # work at k = 200k (3.3 ms against 0.9 ms to fill 9.6 MB, measured).
        edges = np.empty((e, 2), np.int64)
        length = np.empty(e)
        nbr = np.full((t, 3), -1, np.int64)
        single = np.empty(3 * t, np.int64)
        counts = np.zeros((2, len(V)), np.int64)
        b, third = _pair_halves(V, order, key, t, edges, length, nbr, single, counts)
        if third >= 0:
            i, j = divmod(int(third), t)
            lo, hi = sorted((int(F[j, (i + 1) % 3]), int(F[j, (i + 2) % 3])))
            raise ParameterError(f"triangles must put each edge in at most two triangles, "
                                 f"got edge ({lo}, {hi}) in three or more")
        indptr = np.zeros(len(V) + 1, np.int64)
        np.cumsum(counts.sum(axis=0), out=indptr[1:])
        indices = np.empty(2 * e, np.int64)
        lengths = np.empty(2 * e)
        _fill_rows(edges, length, indptr, counts[0], indices, lengths)
        boundary_edges, boundary_owner = _boundary(F, single[:b])
        return cls(edges, indptr, indices, lengths, boundary_edges, boundary_owner, nbr,
                   vt_ptr, vt_idx, V)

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
        -x (CSR: ptr, neighbour, row); the ptr is :attr:`indptr`.  Equal angles keep the
        rows' increasing order."""
        k, ptr = self.n_vertices, self.indptr
        rows = np.repeat(np.arange(k), np.diff(ptr))
        d = self.vertices[self.indices] - self.vertices[rows]
        # numpy's arctan2 (which may be vectorised, and round otherwise than libm's), then a
        # stable insertion sort of each row.
        angle = np.arctan2(d[:, 1], d[:, 0])
        order = np.arange(len(angle))
        _sort_rows(ptr, angle, order)
        return ptr, self.indices[order], rows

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


def _checked_triangles(k: int, triangles: ArrayLike) -> NDArray[np.int64]:
    """F as int64 (t, 3), checked to index k vertices with three distinct corners each."""
    F = np.ascontiguousarray(triangles, dtype=np.int64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ParameterError(f"triangles must have shape (t, 3), got {F.shape}")
    if len(F) and (F.min() < 0 or F.max() >= k):
        raise ParameterError(f"triangles must index the {k} vertices, got indices from "
                             f"{F.min()} to {F.max()}")
    j = _repeated_corner(F)
    if j >= 0:
        raise ParameterError(f"triangles must have three distinct corners, got triangle {j} "
                             f"with corners {F[j].tolist()}")
    return F


@njit
def _repeated_corner(F):
    """The first triangle with a repeated corner, -1 if none."""
    for j in range(F.shape[0]):
        if F[j, 0] == F[j, 1] or F[j, 1] == F[j, 2] or F[j, 2] == F[j, 0]:
            return j
    return -1


def _sorted_half_edges(k: int, F: NDArray[np.int64]):
    """(vt_ptr, vt_idx, order, key): the triangles around each vertex, and the half-edges
    ``h = i t + j`` (the edge of triangle j opposite its corner i) in the order of their
    undirected edges, with the sorted keys ``lo << 32 | hi`` (:func:`_by_edge`)."""
    t = len(F)
    vt_ptr, lo_ptr = _corner_counts(k, F)
    vt_idx = np.empty(3 * t, np.int64)
    vt_corner = np.empty(3 * t, np.int8)
    _place_corners(F, vt_ptr, vt_idx, vt_corner)
    order = np.empty(3 * t + 1, np.int32)
    key = np.empty(3 * t + 1, np.int64)
    _by_edge(F, vt_ptr, vt_idx, vt_corner, lo_ptr, order, key)
    return vt_ptr, vt_idx, order[:-1], key[:-1]


@njit
def _corner_counts(k, F):
    """The prefix sums of the corners by vertex (``vt_ptr``) and of the half-edges by their
    smaller end."""
    ptr = np.zeros(k + 1, np.int64)
    lo_ptr = np.zeros(k + 1, np.int64)
    for j in range(F.shape[0]):
        a, b, c = F[j, 0], F[j, 1], F[j, 2]
        ptr[a + 1] += 1
        ptr[b + 1] += 1
        ptr[c + 1] += 1
        lo_ptr[min(a, b) + 1] += 1
        lo_ptr[min(b, c) + 1] += 1
        lo_ptr[min(c, a) + 1] += 1
    for v in range(k):
        ptr[v + 1] += ptr[v]
        lo_ptr[v + 1] += lo_ptr[v]
    return ptr, lo_ptr


@njit
def _place_corners(F, ptr, idx, corner):
    """The counting sort of the corners by vertex, which keeps the triangles' order: the
    triangles around each vertex in increasing order, and the vertex's corner in each."""
    cursor = ptr[:-1].astype(np.int32)  # int32: half the cache lines
    for j in range(F.shape[0]):
        for c in range(3):
            v = F[j, c]
            q = cursor[v]
            idx[q] = j
            corner[q] = c
            cursor[v] = q + 1


@njit
def _by_edge(F, vt_ptr, vt_idx, vt_corner, lo_ptr, order, key):
    """The half-edges sorted by undirected edge (lo, hi) into ``order`` and ``key`` (3 t + 1
    long, the last a spare).

    A radix sort: the half-edges by hi come from the triangles around each vertex w in turn
    (those of its half-edges whose other end is smaller: (w, a) opposite corner c + 2 and
    (b, w) opposite corner c + 1 of triangle (w, a, b) counter-clockwise from corner c),
    placed at once by a counting sort by lo, which keeps that order."""
    t = F.shape[0]
    H = 3 * t
    cursor = lo_ptr[:-1].astype(np.int32)
    for w in range(len(vt_ptr) - 1):
        for p in range(vt_ptr[w], vt_ptr[w + 1]):
            j, c = vt_idx[p], np.int64(vt_corner[p])
            c1 = (c + 1) - 3 * (c == 2)
            c2 = (c1 + 1) - 3 * (c1 == 2)
            a, b = F[j, c1], F[j, c2]
            # Without branches (which halves a triangle gives is unpredictable): a half
            # not taken goes to the spare slot.
            take = np.int64(a < w)
            r = take * cursor[a] + (1 - take) * H
            order[r], key[r] = c2 * t + j, (a << 32) | w
            cursor[a] += take
            take = np.int64(b < w)
            r = take * cursor[b] + (1 - take) * H
            order[r], key[r] = c1 * t + j, (b << 32) | w
            cursor[b] += take


@njit
def _count_runs(key):
    """The number of distinct values of sorted ``key``: the edges."""
    e = 0
    for q in range(len(key)):
        if q == 0 or key[q] != key[q - 1]:
            e += 1
    return e


@njit
def _pair_halves(V, order, key, t, edges, length, nbr, single, counts):
    """Edges, their lengths and the triangle neighbours from the sorted half-edges.

    A run of two equal keys is an interior edge, whose halves name each other's triangles
    in ``nbr``; a run of one a boundary edge, put in ``single`` as ``((i + 1) % 3) t + j``.
    The runs come in lexicographic order: ``edges``.  ``counts`` gets, per vertex, its
    neighbours below it (row 0) and above it (row 1).  Returns the number of boundary
    half-edges and a half-edge found third on an edge (-1 if none)."""
    H = len(key)
    b = 0
    third = -1
    q = 0
    for p in range(edges.shape[0]):
        h1 = np.int64(order[q])
        i1 = (h1 >= t) + (h1 >= 2 * t)
        if q + 1 < H and key[q + 1] == key[q]:
            h2 = np.int64(order[q + 1])
            i2 = (h2 >= t) + (h2 >= 2 * t)
            nbr[h1 - i1 * t, i1] = h2 - i2 * t
            nbr[h2 - i2 * t, i2] = h1 - i1 * t
            q += 2
        else:
            single[b] = ((i1 + 1) % 3) * t + h1 - i1 * t
            b += 1
            q += 1
        while q < H and key[q] == key[q - 1]:  # the third and later halves of an edge
            if third < 0:
                third = order[q]
            q += 1
        v, w = key[q - 1] >> 32, key[q - 1] & 0xFFFFFFFF
        edges[p, 0], edges[p, 1] = v, w
        # |V[v] - V[w]| as numpy's norm rounds it (the sum of the two squares).
        dx, dy = V[v, 0] - V[w, 0], V[v, 1] - V[w, 1]
        length[p] = math.sqrt(dx * dx + dy * dy)
        counts[1, v] += 1
        counts[0, w] += 1
    return b, third


@njit
def _fill_rows(edges, length, indptr, below, indices, lengths):
    """The CSR entries: each row holds its lower half (the edges (u, v), in the order of u),
    then its upper half; one pass over the edges in lexicographic order fills both in
    order."""
    low_at = indptr[:-1].copy()
    up_at = indptr[:-1] + below
    for p in range(edges.shape[0]):
        v, w = edges[p, 0], edges[p, 1]
        indices[up_at[v]], lengths[up_at[v]] = w, length[p]
        up_at[v] += 1
        indices[low_at[w]], lengths[low_at[w]] = v, length[p]
        low_at[w] += 1


@njit
def _boundary(F, single):
    """Boundary half-edges as directed in their triangle, and those triangles: in the blocks
    of corner pairs (0, 1), (1, 2), (2, 0), then by triangle, as mesh snapping has always
    enumerated them (``single`` holds ``((i + 1) % 3) t + j``)."""
    t = F.shape[0]
    block = np.sort(single)
    boundary = np.empty((len(block), 2), np.int64)
    owner = np.empty(len(block), np.int64)
    for q in range(len(block)):
        i, j = (block[q] // t + 2) % 3, block[q] % t
        boundary[q, 0], boundary[q, 1] = F[j, (i + 1) % 3], F[j, (i + 2) % 3]
        owner[q] = j
    return boundary, owner


@njit
def _sort_rows(ptr, key, order):
    """Sort each CSR row's stretch of ``order`` (entry indices) by ``key``, stably
    (insertion sort: rows are short)."""
    for v in range(len(ptr) - 1):
        for p in range(ptr[v] + 1, ptr[v + 1]):
            q, x = p, order[p]
            while q > ptr[v] and key[order[q - 1]] > key[x]:
                order[q] = order[q - 1]
                q -= 1
            order[q] = x


def vertex_graph(k: int, triangles: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The CSR pattern (indptr, indices) of the vertex graph of triangles F, rows sorted."""
    T = Topology.from_triangles(np.zeros((int(k), 2)), triangles)
    return T.indptr, T.indices
