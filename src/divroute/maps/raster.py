"""Occupancy grids to polygons: the free cells of a map as a `Domain`.

Rules (deterministic, shared by the ROS and Moving AI readers):

1. *Exact union.* Free space is the union of the free cells, computed in cell units (integer
   coordinates, so it is exact) by tracing the edges between free and blocked cells into
   rings; a ring keeps only the vertices where it turns.
2. *Corners are not passages.* Where two free cells meet only at a corner (a 2 x 2 block
   ``[[free, blocked], [blocked, free]]`` or its mirror), a diamond of half-diagonal
   `CORNER_CUT` cells around that corner is removed, so the two cells do not join there and
   every boundary ring stays simple. No robot fits through a corner, and Moving AI's octile
   moves never cut one. The free area lost is ``CORNER_CUT**2`` cells per such corner.
3. *Specks.* Holes (obstacle components) of area below ``min_hole_area`` are filled.
4. *Robot radius.* ``inflate = R > 0`` grows every obstacle, the map's border included, by
   R (free space shrinks by R, mitred corners).
5. *One component.* The free component of largest area, or the one containing a point.
6. *Simplification.* Douglas-Peucker with ``simplify`` as tolerance, keeping the topology,
   that only shrinks the free space (:func:`divroute.simplify.simplify_inside`: no free
   point lies in a blocked cell, and a robot radius keeps its clearance; a diagonal
   staircase becomes the line through its blocked corners); 0 = exact, and collinear
   vertices are always dropped.
7. *World coordinates.* Cell ``(r, c)`` (row r of the grid as stored, column c) covers
   ``x in [x0 + c h, x0 + (c + 1) h]`` and, with ``y_down=True``, ``y in [y0 + r h,
   y0 + (r + 1) h]``; with ``y_down=False`` (images, whose first row is the top) ``y in
   [y0 + (H - 1 - r) h, y0 + (H - r) h]``. Then the map is rotated by ``yaw`` radians
   counter-clockwise about ``(x0, y0)``.

Everything outside the grid counts as blocked.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from .._validate import is_real
from ..domain import Domain, warn_dropped
from ..errors import InvalidDomainError, ParameterError
from ..simplify import simplify_inside

#: Half-diagonal, in cells, of the diamond removed at a corner where free cells meet.
CORNER_CUT = 0.1


def _as_grid(free: ArrayLike, source: str) -> NDArray[np.bool_]:
    G = np.asarray(free)
    if G.ndim != 2 or G.shape[0] < 1 or G.shape[1] < 1:
        raise InvalidDomainError(f"{source}: the grid must be 2-D and non-empty, got shape "
                                 f"{G.shape}")
    if G.dtype != np.bool_:
        raise ParameterError(f"{source}: free must be a boolean grid, got {G.dtype}")
    return G


#: Unit steps of the four edge directions: +x, +y, -x, -y (a left turn adds 1, modulo 4).
_STEP = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)


def _pinch_mask(G: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``(H + 1, W + 1)``: True at the grid corners (row y, column x) where free cells meet
    only diagonally."""
    P = np.zeros((G.shape[0] + 2, G.shape[1] + 2), dtype=bool)
    P[1:-1, 1:-1] = G
    a, b, c, d = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]  # around corner (i, j)
    return ((a & d) & ~(b | c)) | ((b & c) & ~(a | d))


def _boundary_edges(G: NDArray[np.bool_]) -> tuple[NDArray[np.int64], ...]:
    """The unit edges between a free cell and a blocked one (or the outside), directed with
    the free cell on the left: start x, start y, direction (index into `_STEP`), and the
    free cell's row and column."""
    H, W = G.shape
    P = np.zeros((H + 2, W + 2), dtype=bool)
    P[1:-1, 1:-1] = G
    above, below = P[:-1, 1:-1], P[1:, 1:-1]  # (H + 1, W): edge on y = r, x from c to c + 1
    left, right = P[1:-1, :-1], P[1:-1, 1:]  # (H, W + 1): edge on x = c, y from r to r + 1
    parts = []
    r, c = np.nonzero(below & ~above)
    parts.append((c, r, 0, r, c))  # free cell below (larger y): towards +x
    r, c = np.nonzero(above & ~below)
    parts.append((c + 1, r, 2, r - 1, c))
    r, c = np.nonzero(right & ~left)
    parts.append((c, r + 1, 3, r, c))
    r, c = np.nonzero(left & ~right)
    parts.append((c, r, 1, r, c - 1))
    x, y, fr, fc = (np.concatenate([np.asarray(p[i], dtype=np.int64) for p in parts])
                    for i in (0, 1, 3, 4))
    d = np.concatenate([np.full(len(p[0]), p[2], dtype=np.int64) for p in parts])
    return x, y, d, fr, fc


def _rings(succ: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The cycles of the permutation ``succ``: edge indices in ring order, and where each
    ring starts in that order."""
    nxt = succ.tolist()
    seen = bytearray(len(nxt))
    order: list[int] = []
    starts: list[int] = []
    for i in range(len(nxt)):
        if seen[i]:
            continue
        starts.append(len(order))
        j = i
        while not seen[j]:
            seen[j] = 1
            order.append(j)
            j = nxt[j]
    return np.asarray(order, dtype=np.int64), np.asarray(starts, dtype=np.int64)


def _traced(G: NDArray[np.bool_]) -> shapely.Geometry:
    """Rules 1 and 2 by tracing the cell edges: polygons in cell units, y down."""
    # Strategy: every unit edge between a free and a blocked cell, directed with free space
    # on its left, is followed by the edge leaving its end vertex; only at a pinch corner do
    # two leave, and the left turn keeps the two diagonal cells apart.  The successors form
    # a permutation whose cycles are the rings (outer rings counter-clockwise in these
    # coordinates, holes clockwise).  A ring keeps the vertices where it turns; at a pinch
    # corner it cuts across the corner from CORNER_CUT before it to CORNER_CUT after it,
    # which is the edge of the diamond removed there.  A ring belongs to the 4-connected
    # component of its free cells.  The result equals GEOS's union of the cells minus the
    # diamonds, collinear vertices dropped, vertex for vertex (tests/test_raster.py), and
    # takes 0.2 s where the union took 16 s (512 x 512, 20 % of the cells blocked).
    H, W = G.shape
    x, y, d, fr, fc = _boundary_edges(G)
    # The edge leaving a vertex in a direction, by binary search in the sorted (vertex,
    # direction) keys: memory in proportion to the edges, not to the grid's corners.
    key = (y * (W + 1) + x) * 4 + d
    by_key = np.argsort(key)
    keys = key[by_key]
    end = ((y + _STEP[d, 1]) * (W + 1) + x + _STEP[d, 0]) * 4

    def leaving(want: NDArray[np.int64]) -> NDArray[np.int64]:
        at = np.minimum(np.searchsorted(keys, want), len(keys) - 1)
        return np.where(keys[at] == want, by_key[at], -1)

    succ = leaving(end + (d + 1) % 4)  # left first
    for turn in (0, 3):  # straight on, then right
        miss = succ < 0
        succ[miss] = leaving(end[miss] + (d[miss] + turn) % 4)
    order, starts = _rings(succ)
    n = len(order)
    ring_of = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, n)))
    prev = np.arange(n) - 1
    prev[starts] = np.append(starts[1:], n) - 1
    d_in, d_out = d[order[prev]], d[order]
    vx, vy = x[order], y[order]
    pinch = _pinch_mask(G)[vy, vx]
    count = np.where(pinch, 2, (d_in != d_out).astype(np.int64))
    at = np.repeat(np.arange(n), count)
    after = np.zeros(len(at), dtype=bool)  # the second point of a pinch: past the corner
    after[(np.cumsum(count) - 1)[count == 2]] = True
    step = _STEP[np.where(after, d_out[at], d_in[at])] * np.where(after, CORNER_CUT,
                                                                   -CORNER_CUT)[:, None]
    XY = np.column_stack([vx[at], vy[at]]).astype(np.float64)
    XY[pinch[at]] += step[pinch[at]]
    rid = ring_of[at]
    first = np.searchsorted(rid, np.arange(len(starts)))
    nxt = np.arange(len(XY)) + 1
    nxt[np.append(first[1:], len(XY)) - 1] = first
    twice_area = np.add.reduceat(XY[:, 0] * XY[nxt, 1] - XY[nxt, 0] * XY[:, 1], first)
    from scipy import ndimage  # here: 0.16 s to import, and loading a model needs none

    labels, _ = ndimage.label(G)  # 4-connected
    comp = labels[fr[order[starts]], fc[order[starts]]]
    key = np.lexsort((twice_area < 0, comp))  # by component, its outer ring first
    rings = shapely.linearrings(XY, indices=rid)[key]
    polys = shapely.polygons(rings, indices=np.unique(comp[key], return_inverse=True)[1])
    # Normal form (GEOS's order of rings and vertices): simplifying a ring depends on where
    # it starts, and this makes the result independent of the tracing order.
    return shapely.normalize(polys[0] if len(polys) == 1 else shapely.MultiPolygon(list(polys)))


def free_space(free: ArrayLike, *, source: str = "map") -> shapely.Geometry:
    """The exact free space of a grid in cell units (rules 1 and 2), y pointing down: a
    Polygon, or a MultiPolygon when the free cells make several components."""
    G = _as_grid(free, source)
    if not G.any():
        raise InvalidDomainError(f"{source}: no free space (every cell is blocked)")
    return _traced(G)


def _polygons(geom: shapely.Geometry) -> list[shapely.Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, shapely.Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, shapely.Polygon)
            and not g.is_empty]


def fill_small_holes(poly: shapely.Polygon, min_area: float) -> shapely.Polygon:
    """Fill the holes below ``min_area`` (the grids call it in cell units, where cell areas
    are exact; the relative slack keeps a hole of exactly the threshold whatever its
    position)."""
    if min_area <= 0:
        return poly
    holes = np.asarray(poly.interiors, dtype=object)
    if not len(holes):
        return poly
    keep = shapely.area(shapely.polygons(holes)) >= min_area * (1 - 1e-9)
    return shapely.Polygon(poly.exterior, list(holes[keep]))


def _to_world(geom: shapely.Geometry, H: int, cell: float, origin: tuple[float, float],
              y_down: bool, yaw: float) -> shapely.Geometry:
    x0, y0 = origin
    c, s = np.cos(yaw), np.sin(yaw)

    def f(P: NDArray[np.float64]) -> NDArray[np.float64]:
        u = P[:, 0] * cell
        v = (P[:, 1] if y_down else H - P[:, 1]) * cell
        return np.column_stack([x0 + c * u - s * v, y0 + s * u + c * v])

    return shapely.transform(geom, f)


def check_component(component: Any, *, source: str = "") -> NDArray[np.float64] | None:
    """``component`` as None (None or "largest": the largest) or a finite point;
    ParameterError otherwise."""
    if component is None or (isinstance(component, str) and component == "largest"):
        return None
    try:
        point = np.asarray(component, dtype=np.float64)
    except (TypeError, ValueError):
        point = np.empty(0)
    if isinstance(component, str) or point.shape != (2,) or not np.isfinite(point).all():
        where = f"{source}: " if source else ""
        raise ParameterError(f"{where}component must be 'largest' or a world point (x, y), "
                             f"got {component!r}")
    return point


def _check_options(cell: Any, origin: Any, yaw: Any, simplify: Any, min_hole_area: Any,
                   inflate: Any, source: str) -> tuple[float, tuple[float, float]]:
    for key, val in (("cell", cell), ("yaw", yaw), ("simplify", simplify),
                     ("min_hole_area", min_hole_area), ("inflate", inflate)):
        if not is_real(val) or not np.isfinite(val):
            raise ParameterError(f"{source}: {key} must be a finite number, got {val!r}")
    if cell <= 0:
        raise ParameterError(f"{source}: the cell size must be positive, got {cell!r}")
    for key, val in (("simplify", simplify), ("min_hole_area", min_hole_area),
                     ("inflate", inflate)):
        if val < 0:
            raise ParameterError(f"{source}: {key} must be >= 0, got {val!r}")
    try:
        o = np.asarray(origin, dtype=np.float64)
    except (TypeError, ValueError):
        o = np.empty(0)
    if o.shape != (2,) or not np.isfinite(o).all():
        raise ParameterError(f"{source}: origin must be a finite (x, y), got {origin!r}")
    return float(cell), (float(o[0]), float(o[1]))


def grid_to_domain(free: ArrayLike, *, cell: float = 1.0, origin: ArrayLike = (0.0, 0.0),
                   y_down: bool = False, yaw: float = 0.0, simplify: float = 0.0,
                   min_hole_area: float = 0.0, inflate: float = 0.0,
                   component: Any = None, name: str | None = None,
                   source: str = "map") -> Domain:
    """The free space of an occupancy grid as a `Domain` in world coordinates.

    Parameters
    ----------
    free : (H, W) bool array
        True for a free cell; ``free[r, c]`` is row r, column c of the grid as stored.
    cell : float
        Cell size h in world units (metres for ROS maps).
    origin : (x0, y0)
        World position of the grid's corner, see rule 7 of the module docstring.
    y_down : bool
        True when row 0 is at ``y0`` and rows go up in y (Moving AI: y points down as in the
        file); False for images, whose row 0 is the top (ROS).
    yaw : float
        Rotation in radians, counter-clockwise about the origin.
    simplify : float
        Douglas-Peucker tolerance in world units (0 = exact).
    min_hole_area : float
        Holes of smaller area (world units squared) are filled.
    inflate : float
        Robot radius in world units: obstacles grow by it.
    component : None, "largest" or (x, y)
        The free component to keep: the largest (None, the default, warns when it drops
        others of at least 5 % of its area, :func:`divroute.domain.warn_dropped`; "largest"
        keeps it quietly), or the one containing this point.
    name : str, optional
    source : str
        How messages name the map (a file path).

    Raises
    ------
    InvalidDomainError
        No free cell; no free space left after inflating; no component contains the point;
        a polygon Domain rejects (the message says why). Messages start with ``source``.
    ParameterError
        A non-boolean grid, a negative or non-finite option, a bad ``component``.
    """
    point = check_component(component, source=source)
    parts = _world_parts(free, cell, origin, y_down, yaw, simplify, min_hole_area, inflate,
                         source)
    if point is None:
        poly = max(parts, key=lambda p: p.area)
        if component is None:  # the default: say what is dropped ("largest": as asked)
            warn_dropped(poly, [p for p in parts if p is not poly], source)
    else:
        hits = [p for p in parts if shapely.intersects_xy(p, *point)]
        if not hits:
            raise InvalidDomainError(
                f"{source}: the point ({point[0]:g}, {point[1]:g}) is in no free component "
                f"(it is blocked, unknown, outside the map, or inside the inflated margin)")
        poly = hits[0]
    return _finish(poly, float(simplify), name, source)


def grid_to_domains(free: ArrayLike, points: ArrayLike, *, cell: float = 1.0,
                    origin: ArrayLike = (0.0, 0.0), y_down: bool = False, yaw: float = 0.0,
                    simplify: float = 0.0, min_hole_area: float = 0.0, inflate: float = 0.0,
                    name: str | None = None, source: str = "map") -> list[Domain | None]:
    """The free component of each point, as in :func:`grid_to_domain`, from one union.

    Returns one entry per point: the Domain of the component containing it (the same object
    for points in the same component), or None for a point in no component.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    parts = _world_parts(free, cell, origin, y_down, yaw, simplify, min_hole_area, inflate,
                         source)
    made: dict[int, Domain] = {}
    out: list[Domain | None] = []
    for x, y in P:
        hit = next((i for i, p in enumerate(parts) if shapely.intersects_xy(p, x, y)), None)
        if hit is not None and hit not in made:
            made[hit] = _finish(parts[hit], float(simplify), name, source)
        out.append(None if hit is None else made[hit])
    return out


def _world_parts(free: ArrayLike, cell: Any, origin: Any, y_down: bool, yaw: Any,
                 simplify: Any, min_hole_area: Any, inflate: Any, source: str
                 ) -> list[shapely.Polygon]:
    """Rules 1-4 and 7: the free components in world coordinates, obstacles grown."""
    G = _as_grid(free, source)
    h, o = _check_options(cell, origin, yaw, simplify, min_hole_area, inflate, source)
    cells = [fill_small_holes(p, float(min_hole_area) / h**2)
             for p in _polygons(free_space(G, source=source))]
    parts = [_to_world(p, G.shape[0], h, o, y_down, float(yaw)) for p in cells]
    return inflate_parts(parts, float(inflate), source=source) if inflate > 0 else parts


def inflate_parts(parts: list[shapely.Polygon], inflate: float, *, source: str = "map"
                  ) -> list[shapely.Polygon]:
    """Rule 4: free space shrunk by the robot radius (obstacles and walls grown, mitred),
    as the polygons that remain; InvalidDomainError when none does."""
    grown = _polygons(shapely.buffer(shapely.MultiPolygon(parts), -inflate, join_style="mitre"))
    if not grown:
        raise InvalidDomainError(f"{source}: no free space is left after inflating the "
                                 f"obstacles by {inflate:g} (robot radius)")
    # GEOS's buffer (of a rotated outline, say) leaves vertices a rounding apart, which the
    # domain refuses as repeats: those within 1e-9 of the radius of their chord go (inward
    # only).
    return [simplify_inside(p, 1e-9 * inflate) for p in grown]


def _finish(poly: shapely.Polygon, simplify: float, name: str | None, source: str) -> Domain:
    """Rule 6, then the Domain (its validation errors prefixed by ``source``)."""
    simple = simplify_inside(poly, simplify)  # within the free cells: no route enters one
    try:
        return Domain.from_shapely(simple, name=name)
    except InvalidDomainError as err:
        if simple is poly:
            raise InvalidDomainError(f"{source}: the free space is not a valid domain: {err}"
                                     ) from None
    # The simplified outline is refused where the exact one may not be (rings within the
    # domain's tolerance of each other, after rounding): the exact outline, then.
    try:
        return Domain.from_shapely(poly, name=name)
    except InvalidDomainError as err:
        raise InvalidDomainError(f"{source}: the free space is not a valid domain: {err}"
                                 ) from None


__all__ = ["CORNER_CUT", "check_component", "fill_small_holes", "free_space", "grid_to_domain",
           "grid_to_domains", "inflate_parts"]
