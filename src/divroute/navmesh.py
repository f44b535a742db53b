"""The coarse triangulation of a domain: a constrained Delaunay triangulation of the loops the
dense mesh meshes, with no Steiner points, for taut paths (:mod:`divroute.taut`) and walks.

Its vertices are exactly the vertices of ``mesh.loops`` (the domain's rings after the
simplification that drops vertices within 1 % of the mesh spacing of the line through their
neighbours, :func:`divroute.mesh.simplified_loops`), in loop order: loop 0 (the outer ring,
counter-clockwise) first, then the holes (clockwise).  Its union is the polygon of those
loops, which is the dense mesh's union too (the dense mesh only adds vertices on the loops'
edges and inside).  Every vertex is a boundary vertex, so the dual graph of its triangles
(triangles joined across interior edges) has cycle rank h, the number of holes: it carries
the domain's homotopy, which is what the tautening needs.

Rules, as built here:

* Triangle (Shewchuk) with the switch ``p`` alone: "generates a constrained Delaunay
  triangulation (CDT) fitting the input; or, if -s, -q, -a, or -u is used, a conforming
  constrained Delaunay triangulation" (Triangle's manual), so no Steiner points; the only
  other source of new vertices, crossing segments, cannot occur in valid loops.  The
  function checks that the output vertices are the input ones, bit for bit.
* No hole points: Triangle removes the concavities of the outer ring by itself, and the
  triangles inside the holes are recognised combinatorially and dropped.  A triangle all of
  whose corners lie on one hole lies inside that hole exactly when its corners, listed in
  the hole's order, turn the hole's way (clockwise); corners on one ring listed in ring
  order turn the other way in a pocket outside the ring.  Triangle lists corners
  counter-clockwise and decides orientation exactly, so the test is a parity of indices,
  with no rounding.  The count ``t = n + 2 h - 2`` (n vertices, h holes) is checked.
* Coordinates go to Triangle as they are (its predicates are exact), so the vertices are the
  loops' own floats.

Cost (measured, 2-core machine, k = 200k dense meshes): 0.15 ms for the office (100
vertices, 108 triangles, at any k; 1.5 ms with the topology, edge lines and location grid
derived on first use), 5.5 ms for a 100 x 100 square with 1,000 square holes (4,004
vertices, 6,002 triangles; 14 ms with the rest).
"""

from __future__ import annotations

import math
import time
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ._jit import njit
from .errors import InvalidDomainError, ParameterError
from .mesh import SIMPLIFY_FRACTION, BoundaryLoops, Mesh

# Cells of the point-location grid per triangle, and the most bounding-box cells its lists
# may hold per triangle before the grid is made coarser (long thin triangles).
_CELLS_PER_TRIANGLE = 1.0
_MAX_ENTRIES_PER_TRIANGLE = 16


class NavMesh(Mesh):
    """A :class:`~divroute.mesh.Mesh` with no Steiner points (:func:`coarse_triangulation`).

    Everything a Mesh has works on it (``topology``, ``tolerance``, ``find_triangles``,
    :func:`divroute.walk.walk_segment`).  Its ``info`` holds:

    * ``departure``: how far the domain's boundary may lie outside the loops (1 % of the
      dense mesh's spacing, ``SIMPLIFY_FRACTION``; 0 when built from loops or a domain as
      they are), the slack the tautening allows a polyline before calling it outside;
    * ``holes``: the number of holes; ``seconds``: the build time.
    """

    @cached_property
    def reflex(self) -> NDArray[np.bool_]:
        """(n,) bool: whether each vertex is reflex (the loop turns away from the domain
        there: a right turn, the domain being on the loops' left)."""
        out = np.zeros(self.n_vertices, dtype=bool)
        V = self.vertices
        for idx in self.loop_vertices:
            P = V[idx]
            a = P - np.roll(P, 1, axis=0)
            b = np.roll(P, -1, axis=0) - P
            out[idx] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < 0
        return out

    @cached_property
    def edge_lines(self) -> NDArray[np.float64]:
        """(t, 3, 3) float64: for the edge opposite each corner, (nx, ny, c) with
        ``nx x + ny y + c`` the signed distance of (x, y) to the edge's line, positive on
        the triangle's side (the tautening's test that a point stays in a triangle)."""
        P = self.vertices[self.triangles]
        a = np.roll(P, -1, axis=1)  # corner i + 1
        b = np.roll(P, -2, axis=1)  # corner i + 2
        e = b - a
        length = np.hypot(e[..., 0], e[..., 1])
        nx, ny = -e[..., 1] / length, e[..., 0] / length
        c = -(nx * a[..., 0] + ny * a[..., 1])
        return np.ascontiguousarray(np.stack([nx, ny, c], axis=-1))

    @cached_property
    def grid(self) -> tuple:
        """The point-location grid: (x0, y0, 1 / h, nx, ny, ptr, tri) with cell (i, j) the
        square of side h at (x0 + i h, y0 + j h) and ``tri[ptr[c]:ptr[c + 1]]`` the
        triangles whose bounding box, grown as the triangle grown by the tolerance is,
        meets cell c = j nx + i.

        About one cell per triangle, coarser where long thin triangles would fill more than
        16 cells each on average; built in about 1 ms for 6,000 triangles."""
        F = self.triangles
        tol = self.tolerance
        P = self.vertices[F]
        # The triangle grown by tol reaches tol / sin(angle / 2) beyond each corner.
        a = np.roll(P, -1, axis=1) - P
        b = np.roll(P, -2, axis=1) - P
        cos = np.einsum("tik,tik->ti", a, b) / (np.linalg.norm(a, axis=2)
                                                 * np.linalg.norm(b, axis=2))
        half = np.sqrt(np.clip(0.5 * (1.0 - cos), 1e-300, 1.0))  # sin(angle / 2)
        grow = (2 * tol / half.min(axis=1))[:, None]
        bmin, bmax = P.min(axis=1) - grow, P.max(axis=1) + grow
        lo, hi = bmin.min(axis=0), bmax.max(axis=0)
        extent = np.maximum(hi - lo, tol)
        h = float(np.sqrt(extent[0] * extent[1] / (_CELLS_PER_TRIANGLE * len(F))))
        while True:
            n = np.ceil(extent / h).astype(np.int64) + 1
            i0 = np.clip(np.floor((bmin - lo) / h), 0, n - 1).astype(np.int64)
            i1 = np.clip(np.floor((bmax - lo) / h), 0, n - 1).astype(np.int64)
            w = i1 - i0 + 1
            counts = w[:, 0] * w[:, 1]
            if counts.sum() <= _MAX_ENTRIES_PER_TRIANGLE * len(F):
                break
            h *= 2.0
        # Strategy: one entry per (triangle, cell of its box), cells enumerated row by row
        # inside each box, then a counting sort by cell.
        tri = np.repeat(np.arange(len(F), dtype=np.int64), counts)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        j = np.arange(len(tri)) - np.repeat(first, counts)
        wx = np.repeat(w[:, 0], counts)
        cell = ((np.repeat(i0[:, 1], counts) + j // wx) * n[0]
                + np.repeat(i0[:, 0], counts) + j % wx)
        order = np.argsort(cell, kind="stable")
        ptr = np.concatenate([[0], np.cumsum(np.bincount(cell, minlength=n[0] * n[1]))])
        return (float(lo[0]), float(lo[1]), 1.0 / h, int(n[0]), int(n[1]),
                ptr.astype(np.int64), np.ascontiguousarray(tri[order]))

    def triangle_at(self, x: float, y: float) -> int:
        """A triangle holding point (x, y) grown by the tolerance (the lowest-numbered
        one in its grid cell), or -1 when none does (numba, about 0.3 us)."""
        x0, y0, inv_h, nx, ny, ptr, tri = self.grid
        return int(_triangle_at(self.edge_lines, x0, y0, inv_h, nx, ny, ptr, tri,
                                float(x), float(y), self.tolerance))

    @property
    def departure(self) -> float:
        return float(self.info.get("departure", 0.0))

    def __repr__(self) -> str:
        return (f"NavMesh(vertices={self.n_vertices}, triangles={len(self.triangles)}, "
                f"holes={len(self.loop_vertices) - 1})")


@njit
def _triangle_at(G, x0, y0, inv_h, nx, ny, ptr, tri, x, y, tol):
    i = int(math.floor((x - x0) * inv_h))
    j = int(math.floor((y - y0) * inv_h))
    if i < 0 or j < 0 or i >= nx or j >= ny:
        return -1
    c = j * nx + i
    for k in range(ptr[c], ptr[c + 1]):
        t = tri[k]
        ok = True
        for e in range(3):
            if G[t, e, 0] * x + G[t, e, 1] * y + G[t, e, 2] < -tol:
                ok = False
                break
        if ok:
            return t
    return -1


def coarse_triangulation(source, *, departure: float | None = None) -> NavMesh:
    """The constrained Delaunay triangulation of a domain's loops, without Steiner points.

    Parameters
    ----------
    source : Mesh, BoundaryLoops or Domain
        A dense mesh (its ``loops``: the same polylines it triangulates), the loops
        themselves, or a domain (its rings as they are).
    departure : float, optional
        How far polylines may stray outside the loops (``info["departure"]``, the slack of
        :mod:`divroute.taut`).  Default: 1 % of a dense mesh's spacing, else 0; give a
        mesh's value when building from its domain and tautening paths made on that mesh.

    Returns
    -------
    NavMesh
        Vertices: the loops' vertices in loop order; triangles counter-clockwise;
        ``loop_vertices`` the index ranges of the loops.

    Raises
    ------
    InvalidDomainError
        If the loops are not those of a valid polygon with holes (Triangle then adds
        vertices where they cross, or the triangle count is not ``n + 2 h - 2``).

    Examples
    --------
    >>> from divroute import Domain
    >>> nav = coarse_triangulation(Domain([(0, 0), (3, 0), (3, 3), (0, 3)],
    ...                                   [[(1, 1), (2, 1), (2, 2), (1, 2)]]))
    >>> nav.n_vertices, len(nav.triangles)          # 8 + 2 * 1 - 2
    (8, 8)
    """
    import triangle as tr

    t0 = time.perf_counter()
    default_departure = 0.0
    if isinstance(source, Mesh):
        if source.loops is None:
            raise InvalidDomainError("this mesh carries no boundary loops to triangulate")
        default_departure = SIMPLIFY_FRACTION * float(source.info.get("spacing", 0.0))
        loops = source.loops
    elif isinstance(source, BoundaryLoops):
        loops = source
    elif hasattr(source, "loops"):  # a Domain
        loops = BoundaryLoops(tuple(np.ascontiguousarray(L, dtype=np.float64)
                                    for L in source.loops))
    else:
        raise InvalidDomainError(f"expected a Mesh, BoundaryLoops or Domain, got "
                                 f"{type(source).__name__}")
    rings = [np.asarray(L, dtype=np.float64).reshape(-1, 2) for L in loops.loops]
    sizes = np.array([len(R) for R in rings], dtype=np.int64)
    if len(rings) == 0 or np.any(sizes < 3):
        raise InvalidDomainError(f"every loop needs at least 3 vertices, got sizes "
                                 f"{sizes.tolist()}")
    V = np.ascontiguousarray(np.concatenate(rings))
    n, h = len(V), len(rings) - 1
    start = np.concatenate([[0], np.cumsum(sizes)])
    ring = np.repeat(np.arange(len(rings)), sizes)
    idx = np.arange(n)
    nxt = idx + 1
    nxt[start[1:] - 1] = start[:-1]  # each ring closes on its first vertex
    result = tr.triangulate({"vertices": V, "segments": np.stack([idx, nxt], axis=1)}, "p")
    out = np.asarray(result["vertices"], dtype=np.float64)
    if out.shape != V.shape or not np.array_equal(out, V):
        raise InvalidDomainError(
            f"the loops cross or repeat a vertex: Triangle returned {len(out)} vertices for "
            f"{n} loop vertices")
    F = np.asarray(result["triangles"], dtype=np.int64).reshape(-1, 3)
    # Strategy: a triangle with its three corners on one hole lies in that hole iff its
    # corners in ring order turn clockwise; Triangle lists them counter-clockwise, so that is
    # iff (a, b, c) is an odd permutation of the sorted triple: not a rotation of it.
    r = ring[F]
    one_hole = (r[:, 0] == r[:, 1]) & (r[:, 1] == r[:, 2]) & (r[:, 0] > 0)
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    rotation = ((a < b) & (b < c)) | ((b < c) & (c < a)) | ((c < a) & (a < b))
    F = np.ascontiguousarray(F[~(one_hole & ~rotation)])
    if len(F) != n + 2 * h - 2:
        raise InvalidDomainError(
            f"the coarse triangulation has {len(F)} triangles where a polygon with {n} "
            f"vertices and {h} holes has {n + 2 * h - 2}: the loops are not a valid domain")
    # Arclength of each vertex along its loop from the loop's first vertex, all loops at once.
    run = np.concatenate([[0.0], np.cumsum(np.linalg.norm(V[nxt] - V, axis=1))])
    arc = run[:-1] - run[start[:-1]][ring]
    arcs = tuple(np.split(arc, start[1:-1]))
    loop_vertices = tuple(np.split(idx, start[1:-1]))
    if departure is not None:
        departure = float(departure)
        if not (math.isfinite(departure) and departure >= 0):
            raise ParameterError(f"departure must be a finite number >= 0, got {departure!r}")
    info = {"departure": departure if departure is not None else default_departure,
            "holes": h, "seconds": time.perf_counter() - t0}
    return NavMesh(V, F, loop_vertices, arcs, loops, info)


__all__ = ["NavMesh", "coarse_triangulation"]
