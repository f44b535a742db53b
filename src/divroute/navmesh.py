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

Cost (measured, shared 2-core machine, k = 200k dense meshes): 0.25 ms for the office (100
vertices, 108 triangles, at any k; 0.45 ms with the topology, edge lines and point locator
derived on first use), 6.5 ms for a 100 x 100 square with 1,000 square holes (4,004
vertices, 6,002 triangles; 8 ms with the rest).
"""

from __future__ import annotations

import math
import time
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidDomainError, ParameterError
from .locate import SURE_MARGIN, _surely_inside, edge_lines
from .mesh import SIMPLIFY_FRACTION, BoundaryLoops, Mesh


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
        the triangle's side (the tautening's test that a point stays in a triangle;
        :func:`divroute.locate.edge_lines`, whose operations the locator's test repeats)."""
        return edge_lines(self.vertices, self.triangles)

    @property
    def grid(self) -> tuple:
        """The point-location grid of :attr:`locator`, (x0, y0, inv_h, nx, ny, ptr, tri):
        cell (i, j) the square of side h = 1 / inv_h at (x0 + i h, y0 + j h) and
        ``tri[ptr[c]:ptr[c + 1]]`` the triangles whose bounding box, grown as far as the
        triangle grown by the tolerance reaches, meets cell c = j nx + i
        (:class:`divroute.locate.Locator`)."""
        return self.locator.grid

    def triangle_at(self, x: float, y: float) -> int:
        """The triangle holding point (x, y) by the locator's rule (the lowest-numbered one
        holding it exactly, else the lowest-numbered one holding it grown by the
        tolerance, by the distances of :attr:`edge_lines`), or -1 when none does (numba,
        about 1 us)."""
        return self.locator.triangle_at(x, y)

    @cached_property
    def inside_args(self) -> tuple:
        """(edge lines, x0, y0, inv_h, nx, ny, ptr, tri, margin): what
        :func:`divroute.locate._surely_inside` takes besides the points, made once; the
        margin is :data:`divroute.locate.SURE_MARGIN` times the largest coordinate
        magnitude."""
        scale = float(np.abs(self.vertices).max(initial=0.0))
        return (self.edge_lines, *self.grid, SURE_MARGIN * max(scale, 1e-300))

    def surely_inside(self, points) -> bool:
        """Whether every point (N, 2) lies strictly inside a triangle by a margin far above
        rounding (:func:`divroute.locate._surely_inside`), so strictly inside the union of
        the triangles: the domain, for a navmesh of its own rings.  False says only that
        an exact test must decide (a point near an edge, or outside)."""
        P = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        return bool(_surely_inside(*self.inside_args, P))

    @property
    def departure(self) -> float:
        return float(self.info.get("departure", 0.0))

    def __repr__(self) -> str:
        return (f"NavMesh(vertices={self.n_vertices}, triangles={len(self.triangles)}, "
                f"holes={len(self.loop_vertices) - 1})")


#: The smallest nonzero coordinate, relative to the largest, that Triangle gets: products of
#: four coordinate differences must stay far above float64's smallest normal number.
_SMALLEST = 1e-70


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
    if not np.isfinite(V).all():  # Triangle crashes the process on NaN
        raise InvalidDomainError("the loops hold a coordinate that is not finite")
    n, h = len(V), len(rings) - 1
    start = np.concatenate([[0], np.cumsum(sizes)])
    ring = np.repeat(np.arange(len(rings)), sizes)
    idx = np.arange(n)
    nxt = idx + 1
    nxt[start[1:] - 1] = start[:-1]  # each ring closes on its first vertex
    # Triangle's exact predicates multiply up to four coordinates: beyond about 1e77 that
    # overflows (its "Internal error in finddirection()"), so it gets the loops scaled by a
    # power of two to a largest coordinate in [0.5, 1), which is exact and so changes none
    # of its decisions; its vertices are these, scaled back (exact again).
    shift = -math.frexp(float(np.abs(V).max()))[1]
    Vs = np.ldexp(V, shift)
    small = np.abs(Vs)[Vs != 0]
    if small.size and small.min() < _SMALLEST:  # its products would underflow: it crashes
        raise InvalidDomainError(
            f"the loops are not a valid domain for Triangle: their coordinates span "
            f"{math.log10(1 / small.min()):.0f} orders of magnitude (at most "
            f"{math.log10(1 / _SMALLEST):.0f})")
    try:
        result = tr.triangulate({"vertices": Vs, "segments": np.stack([idx, nxt], axis=1)}, "p")
    except RuntimeError as exc:  # Triangle's own refusal of degenerate input
        raise InvalidDomainError(f"the loops are not a valid domain (Triangle: {exc})") from None
    out = np.asarray(result["vertices"], dtype=np.float64)
    if out.shape != V.shape or not np.array_equal(out, Vs):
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
