"""Point location in a triangle mesh: a uniform grid of triangle lists, built by one counting
sort and queried point by point (numba); shared by the dense mesh and the navmesh."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._jit import njit
from .errors import ParameterError

#: The largest extent of a mesh the grid takes: the edge tests square edge lengths, which
#: overflow float64 beyond about 1.3e154.
MAX_EXTENT = 1e150

#: Grid cells per triangle (the cell side follows from the triangles' bounding box).
CELLS_PER_TRIANGLE = 0.5
#: The most (triangle, cell) entries per triangle on average before the grid is made coarser
#: (long thin triangles would otherwise each fill many cells).
MAX_ENTRIES_PER_TRIANGLE = 16
# Batches from this size are located row of cells by row.
_SORTED_BATCH = 256


@dataclass(frozen=True, eq=False)
class Locator:
    """Which triangle of a mesh holds a point: a uniform grid of triangle lists.

    Cell (i, j) is the square of side h with lower-left corner (x0 + i h, y0 + j h), the
    grid spanning the vertices' bounding box; the list of cell c = j nx + i,
    ``tri[ptr[c]:ptr[c + 1]]``, holds in increasing order every triangle whose bounding box,
    grown as far as the triangle grown by the tolerance reaches, meets the cell.  A point
    beyond the grid is looked up in the nearest cell on its edge, where the boxes that reach
    beyond it are listed too (cell indices are clamped alike).  Read-only after it is built,
    so threads share it.

    A point p is answered with

    * the lowest-numbered triangle holding it exactly: its three signed distances to the
      triangle's edge lines (:func:`edge_lines`, as rounded) are all >= 0;
    * else the lowest-numbered triangle holding it within the tolerance: they are all
      >= -tolerance (a point a rounding error outside the mesh, or in the gap the rounded
      lines of two triangles may leave along their shared edge);
    * else -1 (outside every triangle grown by the tolerance).

    A point on an edge or a vertex shared by several triangles thus gets the
    lowest-numbered of those its rounded distances put it in.  The distances are computed
    as :func:`edge_lines` computes its lines (the same operations, so bit for bit the same
    tests as the navmesh's ``edge_lines`` make), from the vertices, so no per-triangle
    array is stored.

    Attributes
    ----------
    vertices : (k, 2) float64 and triangles : (t, 3) int64, the mesh's own arrays
    tolerance : float
    x0, y0 : float, the grid's lower-left corner
    inv_h : float, 1 / h
    nx, ny : int, the grid's columns and rows
    ptr : (nx ny + 1,) int64 and tri : (ptr[-1],) int32, the cells' triangle lists (CSR)

    Notes
    -----
    One cell per two triangles (``CELLS_PER_TRIANGLE``), coarser where the lists would hold
    more than ``MAX_ENTRIES_PER_TRIANGLE`` entries per triangle on average (long thin
    triangles).  Built by a counting sort: one pass over the triangles to find their cells
    and count each cell's entries, one to place them; no comparison sort.  Measured at
    k = 200k (office, 400,682 triangles, 1.6 million entries, 4 per triangle, on a shared
    2-core machine): built in 35 ms, where matplotlib's trapezoid map took 5.8 s; 100,000
    points located in 45 ms (matplotlib: 0.46 s); two points in 1.6 us.
    """

    vertices: NDArray[np.float64]
    triangles: NDArray[np.int64]
    tolerance: float
    x0: float
    y0: float
    inv_h: float
    nx: int
    ny: int
    ptr: NDArray[np.int64]
    tri: NDArray[np.int32]

    @classmethod
    def from_triangles(cls, vertices: ArrayLike, triangles: ArrayLike, tolerance: float
                       ) -> Locator:
        """Build the grid of the mesh (V (k, 2), F (t, 3) counter-clockwise) for points
        held within ``tolerance`` (>= 0)."""
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        F = np.ascontiguousarray(triangles, dtype=np.int64)
        tol = float(tolerance)
        if V.ndim != 2 or V.shape[1] != 2 or F.ndim != 2 or F.shape[1] != 3:
            raise ParameterError(f"vertices must have shape (k, 2) and triangles (t, 3), got "
                                 f"{V.shape} and {F.shape}")
        if len(F) and (F.min() < 0 or F.max() >= len(V)):
            raise ParameterError(f"triangles must index the {len(V)} vertices, got indices "
                                 f"from {F.min()} to {F.max()}")
        if not (math.isfinite(tol) and tol >= 0):
            raise ParameterError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
        if len(F) == 0:
            return cls(V, F, tol, 0.0, 0.0, 1.0, 1, 1, np.zeros(2, np.int64),
                       np.zeros(0, np.int32))
        x0, y0, x1, y1 = V[:, 0].min(), V[:, 1].min(), V[:, 0].max(), V[:, 1].max()
        with np.errstate(over="ignore", invalid="ignore"):
            extent = np.maximum([x1 - x0, y1 - y0], max(tol, np.finfo(np.float64).tiny))
        if not (np.isfinite(extent).all() and extent.max() < MAX_EXTENT):
            raise ParameterError(f"vertices must span less than {MAX_EXTENT:.0e} (edge lengths "
                                 f"are squared), got x in [{x0:.3g}, {x1:.3g}], y in "
                                 f"[{y0:.3g}, {y1:.3g}]")
        # Square roots first: the product of two extents of 1e200 would overflow.
        h = float(np.sqrt(extent[0]) * np.sqrt(extent[1]) / np.sqrt(CELLS_PER_TRIANGLE * len(F)))
        # Strategy: the large arrays are made by numpy, which asks the kernel for huge pages
        # (madvise), where numba's allocator takes 4 KB pages and their faults (measured
        # 3.3 ms against 0.9 ms to fill 9.6 MB).
        cells = np.empty((len(F), 4), np.int32)
        while True:
            inv_h = 1.0 / h
            nx, ny = (int(v) for v in np.ceil(extent * inv_h).astype(np.int64) + 1)
            ptr = np.zeros(nx * ny + 1, np.int64)
            entries = _count_cells(V, F, tol, float(x0), float(y0), inv_h, nx, ny, cells, ptr)
            if entries <= MAX_ENTRIES_PER_TRIANGLE * len(F):
                break
            h *= 2.0
        tri = np.empty(entries, np.int32)
        _place_cells(cells, nx, ptr, tri)
        return cls(V, F, tol, float(x0), float(y0), inv_h, nx, ny, ptr, tri)

    @property
    def grid(self) -> tuple:
        """(x0, y0, inv_h, nx, ny, ptr, tri): the grid as the kernels take it."""
        return self.x0, self.y0, self.inv_h, self.nx, self.ny, self.ptr, self.tri

    @cached_property
    def kernel_args(self) -> tuple:
        """(vertices, triangles, x0, y0, inv_h, nx, ny, ptr, tri, tolerance): what
        :func:`_find_one` takes besides the point, in its order, for kernels that locate
        points themselves (one tuple, made once)."""
        return (self.vertices, self.triangles, *self.grid, self.tolerance)

    def find(self, points: ArrayLike) -> NDArray[np.int64]:
        """The triangle of each point (N, 2) by the rule above, -1 where there is none
        (numba)."""
        P = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return _find_many(self.vertices, self.triangles, self.x0, self.y0, self.inv_h,
                          self.nx, self.ny, self.ptr, self.tri, P, self.tolerance)

    def triangle_at(self, x: float, y: float) -> int:
        """The triangle of point (x, y) by the rule above, or -1 (numba)."""
        return int(_find_one(self.vertices, self.triangles, self.x0, self.y0, self.inv_h,
                             self.nx, self.ny, self.ptr, self.tri, float(x), float(y),
                             self.tolerance))

    @property
    def nbytes(self) -> int:
        """Bytes of the grid (the vertices and triangles are the mesh's)."""
        return int(self.ptr.nbytes + self.tri.nbytes)

    def __repr__(self) -> str:
        return (f"Locator(triangles={len(self.triangles)}, cells={self.nx}x{self.ny}, "
                f"entries={len(self.tri)})")


def edge_lines(vertices: ArrayLike, triangles: ArrayLike) -> NDArray[np.float64]:
    """(t, 3, 3) float64: for the edge opposite each corner of each counter-clockwise
    triangle, (nx, ny, c) with ``nx x + ny y + c`` the signed distance of (x, y) to the
    edge's line, positive on the triangle's side (numba; the :class:`Locator`'s test makes
    the same operations)."""
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(triangles, dtype=np.int64)
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise ParameterError(f"triangles must index the {len(V)} vertices, got indices "
                             f"from {F.min()} to {F.max()}")
    return _edge_lines(V, F)


# --------------------------------------------------------------------------- numba kernels

@njit
def _line(V, a, b):
    """(nx, ny, c) of the line from vertex a to vertex b, the unit normal to its left."""
    ex, ey = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1]
    length = math.sqrt(ex * ex + ey * ey)
    nx, ny = -ey / length, ex / length
    return nx, ny, -(nx * V[a, 0] + ny * V[a, 1])


@njit
def _edge_lines(V, F):
    G = np.empty((F.shape[0], 3, 3))
    for j in range(F.shape[0]):
        for i in range(3):
            G[j, i, 0], G[j, i, 1], G[j, i, 2] = _line(V, F[j, (i + 1) % 3], F[j, (i + 2) % 3])
    return G


@njit
def _grown_box(V, F, j, tol):
    """(xmin, ymin, xmax, ymax) of triangle j grown by tol, with room to spare.

    The grown triangle reaches tol / sin(angle / 2) <= 2 tol / sin(angle) beyond a corner,
    and 2 / sin(angle) = 2 |u| |w| / |u x w| <= 2 l^2 / |u x w| for the corner's edges u, w
    and the longest edge l: the box is grown by twice that, with no square root.  A
    triangle of zero area is grown by tol alone."""
    p, q, r = F[j, 0], F[j, 1], F[j, 2]
    ux, uy = V[q, 0] - V[p, 0], V[q, 1] - V[p, 1]
    wx, wy = V[r, 0] - V[p, 0], V[r, 1] - V[p, 1]
    vx, vy = wx - ux, wy - uy
    longest = max(ux * ux + uy * uy, wx * wx + wy * wy, vx * vx + vy * vy)
    cross = abs(ux * wy - uy * wx)
    grow = 4.0 * tol * longest / cross if cross > 0.0 else tol
    if not grow < np.inf:  # overflow, or NaN from a non-finite vertex
        grow = tol
    return (min(V[p, 0], V[q, 0], V[r, 0]) - grow, min(V[p, 1], V[q, 1], V[r, 1]) - grow,
            max(V[p, 0], V[q, 0], V[r, 0]) + grow, max(V[p, 1], V[q, 1], V[r, 1]) + grow)


@njit
def _cell(v, origin, inv_h, n):
    """The cell index of coordinate v along one axis, clamped to [0, n): a point beyond the
    grid goes to the cells on its edge, as do the boxes that reach beyond it."""
    return int(min(max((v - origin) * inv_h, 0.0), n - 1.0))


@njit
def _count_cells(V, F, tol, x0, y0, inv_h, nx, ny, cells, ptr):
    """Into ``cells`` (t, 4) the cells (i0, j0, i1, j1) each triangle's grown box meets,
    into ``ptr`` (zeros, nx ny + 1) the prefix sums of the cells' entries; returns their
    total."""
    for j in range(F.shape[0]):
        a, b, c, d = _grown_box(V, F, j, tol)
        i0, i1 = _cell(a, x0, inv_h, nx), _cell(c, x0, inv_h, nx)
        j0, j1 = _cell(b, y0, inv_h, ny), _cell(d, y0, inv_h, ny)
        cells[j, 0], cells[j, 1], cells[j, 2], cells[j, 3] = i0, j0, i1, j1
        for cj in range(j0, j1 + 1):
            for ci in range(i0, i1 + 1):
                ptr[cj * nx + ci + 1] += 1
    for c in range(nx * ny):
        ptr[c + 1] += ptr[c]
    return ptr[-1]


@njit
def _place_cells(cells, nx, ptr, tri):
    """The cells' lists into ``tri``, each triangle placed in increasing order, so every
    list comes out sorted."""
    cursor = ptr[:-1].astype(np.int32)  # int32: half the cache lines
    for j in range(cells.shape[0]):
        for cj in range(cells[j, 1], cells[j, 3] + 1):
            for ci in range(cells[j, 0], cells[j, 2] + 1):
                c = cj * nx + ci
                tri[cursor[c]] = j
                cursor[c] += 1


@njit
def _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, x, y, tol):
    """The Locator's rule for one point (see :class:`Locator`)."""
    if not (abs(x) < np.inf and abs(y) < np.inf):
        return -1
    c = _cell(y, y0, inv_h, ny) * nx + _cell(x, x0, inv_h, nx)
    near = -1
    for k in range(ptr[c], ptr[c + 1]):
        t = tri[k]
        held, exact = True, True
        for i in range(3):
            lx, ly, lc = _line(V, F[t, (i + 1) % 3], F[t, (i + 2) % 3])
            d = lx * x + ly * y + lc
            if not d >= -tol:  # also NaN, the line of a zero-length edge
                held = False
                break
            if not d >= 0.0:
                exact = False
        if held:
            if exact:
                return t
            if near < 0:
                near = t
    return near


#: How far inside a triangle's rounded edge lines a point must lie for
#: :func:`_surely_inside` to vouch for it, in units of the coordinates' magnitude: far above
#: the rounding of the lines (a few units of float64's 2.2e-16, :func:`_line`), so a point
#: that passes lies strictly inside the triangle in exact arithmetic.
SURE_MARGIN = 1e-12


@njit
def _surely_inside(G, x0, y0, inv_h, nx, ny, ptr, tri, margin, P):
    """Whether every point of P (N, 2) lies in some triangle with all three signed distances
    to its edge lines ``G`` (:func:`edge_lines`) above ``margin`` (then strictly inside it,
    rounding and all); False as soon as one does not, or is not finite.  A conservative
    test: a point near an edge, inside or not, is left to an exact one."""
    for n in range(P.shape[0]):
        x, y = P[n, 0], P[n, 1]
        if not (abs(x) < np.inf and abs(y) < np.inf):
            return False
        c = _cell(y, y0, inv_h, ny) * nx + _cell(x, x0, inv_h, nx)
        found = False
        for k in range(ptr[c], ptr[c + 1]):
            t = tri[k]
            if (G[t, 0, 0] * x + G[t, 0, 1] * y + G[t, 0, 2] > margin
                    and G[t, 1, 0] * x + G[t, 1, 1] * y + G[t, 1, 2] > margin
                    and G[t, 2, 0] * x + G[t, 2, 1] * y + G[t, 2, 2] > margin):
                found = True
                break
        if not found:
            return False
    return True


@njit
def _find_many(V, F, x0, y0, inv_h, nx, ny, ptr, tri, P, tol):
    """The rule for each point; a batch of ``_SORTED_BATCH`` points or more is taken row of
    cells by row (a counting sort), so that consecutive points share cache lines (100,000
    random points at k = 200k: 43 ms, against 70 ms in their own order)."""
    N = P.shape[0]
    out = np.empty(N, np.int64)
    if N < _SORTED_BATCH:
        for n in range(N):
            out[n] = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, P[n, 0], P[n, 1], tol)
        return out
    row = np.empty(N, np.int64)
    start = np.zeros(ny + 1, np.int64)
    for n in range(N):
        row[n] = _cell(P[n, 1], y0, inv_h, ny) if abs(P[n, 1]) < np.inf else 0
        start[row[n] + 1] += 1
    for r in range(ny):
        start[r + 1] += start[r]
    order = np.empty(N, np.int64)
    for n in range(N):
        order[start[row[n]]] = n
        start[row[n]] += 1
    for n in order:
        out[n] = _find_one(V, F, x0, y0, inv_h, nx, ny, ptr, tri, P[n, 0], P[n, 1], tol)
    return out


__all__ = ["Locator", "edge_lines", "CELLS_PER_TRIANGLE", "MAX_ENTRIES_PER_TRIANGLE"]
