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
    indptr : (k + 1,) int64 and indices : (2 e,) int64, the vertex graph in CSR form, each
        row's neighbours in increasing order (e edges)
    boundary_edges : (b, 2) int64, the edges in one triangle only, as directed in it (the
        domain on their left)
    boundary_owner : (b,) int64, that triangle
    nbr : (t, 3) int64, the triangle across the edge opposite each corner, -1 on the boundary
    vt_ptr : (k + 1,) int64 and vt_idx : (3 t,) int64, the triangles around each vertex (CSR),
        in increasing order
    vertices : (k, 2) float64, the mesh's own array (not a copy), for the lengths and the
        angular link order

    Derived on first use (the routes of the mesh walk and descent need none of them):
    :attr:`edges` (e, 2), :attr:`lengths` (2 e,) and :attr:`link_order`.

    Every edge is in one or two triangles (a manifold mesh, as Triangle makes); corners of a
    triangle are distinct.  Derived by counting sorts, no comparison sort: at k = 200k
    (office, 400,682 triangles, shared 2-core machine) in 62 ms, where the numpy sort of the
    half-edges it replaced took 0.22 s for the same arrays bit for bit (51 ms against 59,
    in one compiled call, once the edges and lengths were left to first use: 24 MB fewer
    pages to write); the link order takes 53 ms more on first use (0.095 s before).
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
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
        F = np.ascontiguousarray(triangles, dtype=np.int64)
        if F.ndim != 2 or F.shape[1] != 3:
            raise ParameterError(f"triangles must have shape (t, 3), got {F.shape}")
        k, t = len(V), len(F)
        # Strategy: every large array is made by numpy, which asks the kernel for huge pages
        # (madvise); numba's allocator takes 4 KB pages, whose faults cost more than the
        # work at k = 200k (3.3 ms against 0.9 ms to fill 9.6 MB, measured).  The arrays
        # whose length follows from the number of edges e (known once the half-edges are
        # sorted) are made for the most there can be, 3 t, and cut: pages never written are
        # never mapped.  All of the compiled steps run in one call (_derive): one kernel to
        # load from numba's cache (about 4 ms each, 8 before), one release of the GIL.
        vt_ptr = np.zeros(k + 1, np.int64)
        lo_ptr = np.zeros(k + 1, np.int64)
        vt_idx = np.empty(3 * t, np.int64)
        vt_corner = np.empty(3 * t, np.int8)
        order = np.empty(3 * t + 1, np.int32)
        key = np.empty(3 * t + 1, np.int64)
        nbr = np.full((t, 3), -1, np.int64)
        single = np.empty(3 * t, np.int64)
        counts = np.zeros((2, k), np.int64)
        indptr = np.zeros(k + 1, np.int64)
        indices = np.empty(6 * t, np.int64)
        status = np.zeros(5, np.int64)
        boundary_edges, boundary_owner = _derive(
            V, F, vt_ptr, lo_ptr, vt_idx, vt_corner, order, key, nbr, single, counts, indptr,
            indices, status)
        lo, hi, repeated, e, third = status.tolist()
        if t and (lo < 0 or hi >= k):
            raise ParameterError(f"triangles must index the {k} vertices, got indices from "
                                 f"{lo} to {hi}")
        if repeated >= 0:
            raise ParameterError(f"triangles must have three distinct corners, got triangle "
                                 f"{repeated} with corners {F[repeated].tolist()}")
        if third >= 0:
            i, j = divmod(third, t)
            lo, hi = sorted((int(F[j, (i + 1) % 3]), int(F[j, (i + 2) % 3])))
            raise ParameterError(f"triangles must put each edge in at most two triangles, "
                                 f"got edge ({lo}, {hi}) in three or more")
        return cls(indptr, indices[:2 * e], boundary_edges, boundary_owner, nbr, vt_ptr,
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
    def edges(self) -> NDArray[np.int64]:
        """(e, 2) int64, the undirected edges, smaller index first, in lexicographic order:
        the upper halves of the CSR rows (derived on first use)."""
        rows = np.repeat(np.arange(self.n_vertices), np.diff(self.indptr))
        upper = self.indices > rows
        return np.stack([rows[upper], self.indices[upper]], axis=1)

    @cached_property
    def lengths(self) -> NDArray[np.float64]:
        """(2 e,) float64, the Euclidean length of each CSR entry's edge, as numpy's norm of
        ``V[u] - V[v]`` (u < v) rounds it (derived on first use)."""
        out = np.empty(len(self.indices))
        _entry_lengths(self.vertices, self.indptr, self.indices, out)
        return out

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
        arrays = [self.indptr, self.indices, self.boundary_edges, self.boundary_owner,
                  self.nbr, self.vt_ptr, self.vt_idx]
        arrays += [self.__dict__[name] for name in ("edges", "lengths") if name in self.__dict__]
        if "link_order" in self.__dict__:
            arrays += self.link_order[1:]
        return int(sum(a.nbytes for a in arrays))

    def __repr__(self) -> str:
        return (f"Topology(vertices={self.n_vertices}, edges={len(self.indices) // 2}, "
                f"triangles={len(self.nbr)}, boundary_edges={len(self.boundary_edges)})")


@njit
def _derive(V, F, vt_ptr, lo_ptr, vt_idx, vt_corner, order, key, nbr, single, counts,
            indptr, indices, status):
    """The compiled steps of :meth:`Topology.from_triangles` into its arrays, in one call;
    returns the boundary edges and their triangles (:func:`_boundary`).

    ``status`` gets (smallest corner, largest corner, the first triangle with a repeated
    corner or -1, the number of edges e, a half-edge found third on an edge or -1); the
    steps after a failed check are skipped."""
    k, t = V.shape[0], F.shape[0]
    status[2] = status[4] = -1
    if t:
        lo, hi = F[0, 0], F[0, 0]
        for j in range(t):
            for c in range(3):
                lo, hi = min(lo, F[j, c]), max(hi, F[j, c])
        status[0], status[1] = lo, hi
        if lo < 0 or hi >= k:
            return np.empty((0, 2), np.int64), single[:0]
    status[2] = _repeated_corner(F)
    if status[2] >= 0:
        return np.empty((0, 2), np.int64), single[:0]
    _corner_counts(F, vt_ptr, lo_ptr)
    _place_corners(F, vt_ptr, vt_idx, vt_corner)
    _by_edge(F, vt_ptr, vt_idx, vt_corner, lo_ptr, order, key)
    H = 3 * t
    e = _count_runs(key[:H])
    status[3] = e
    b, status[4] = _pair_halves(order[:H], key[:H], t, e, nbr, single, counts)
    for v in range(k):
        indptr[v + 1] = indptr[v] + counts[0, v] + counts[1, v]
    _fill_rows(key[:H], indptr, counts[0], indices[:2 * e])
    return _boundary(F, single[:b])


@njit
def _repeated_corner(F):
    """The first triangle with a repeated corner, -1 if none."""
    for j in range(F.shape[0]):
        if F[j, 0] == F[j, 1] or F[j, 1] == F[j, 2] or F[j, 2] == F[j, 0]:
            return j
    return -1


@njit
def _corner_counts(F, ptr, lo_ptr):
    """The prefix sums of the corners by vertex (``vt_ptr``) and of the half-edges by their
    smaller end, into ``ptr`` and ``lo_ptr`` (k + 1 zeros)."""
    k = len(ptr) - 1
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
    long, the last a spare), given the triangles around each vertex (``vt_ptr``,
    ``vt_idx``, ``vt_corner``: :func:`_place_corners`).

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
def _pair_halves(order, key, t, e, nbr, single, counts):
    """The triangle neighbours from the sorted half-edges (e runs of equal keys, the edges).

    A run of two equal keys is an interior edge, whose halves name each other's triangles
    in ``nbr``; a run of one a boundary edge, put in ``single`` as ``((i + 1) % 3) t + j``.
    ``counts`` gets, per vertex, its neighbours below it (row 0) and above it (row 1).
    Returns the number of boundary half-edges and a half-edge found third on an edge (-1 if
    none)."""
    H = len(key)
    b = 0
    third = -1
    q = 0
    for _ in range(e):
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
        counts[1, key[q - 1] >> 32] += 1
        counts[0, key[q - 1] & 0xFFFFFFFF] += 1
    return b, third


@njit
def _fill_rows(key, indptr, below, indices):
    """The CSR entries: each row holds its lower half (the edges (u, v), in the order of u),
    then its upper half; one pass over the edges (the runs of the sorted keys, in
    lexicographic order) fills both in order."""
    low_at = indptr[:-1].copy()
    up_at = indptr[:-1] + below
    for q in range(len(key)):
        if q and key[q] == key[q - 1]:
            continue
        v, w = key[q] >> 32, key[q] & 0xFFFFFFFF
        indices[up_at[v]] = w
        up_at[v] += 1
        indices[low_at[w]] = v
        low_at[w] += 1


@njit
def _entry_lengths(V, indptr, indices, out):
    """|V[u] - V[v]| of each CSR entry's edge (u < v) as numpy's norm rounds it (the sum
    of the two squares), into ``out``."""
    for r in range(len(indptr) - 1):
        for p in range(indptr[r], indptr[r + 1]):
            u, v = min(r, indices[p]), max(r, indices[p])
            dx, dy = V[u, 0] - V[v, 0], V[u, 1] - V[v, 1]
            out[p] = math.sqrt(dx * dx + dy * dy)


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
