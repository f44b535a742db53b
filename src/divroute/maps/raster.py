"""Occupancy grids to polygons: the free cells of a map as a `Domain`.

Rules (deterministic, shared by the ROS and Moving AI readers):

1. *Exact union.* Free space is the union of the free cells, computed in cell units (integer
   coordinates, so the union is exact): each row's runs of free cells become rectangles,
   runs repeated in the next rows grow them, and GEOS unites the rectangles.
2. *Corners are not passages.* Where two free cells meet only at a corner (a 2 x 2 block
   ``[[free, blocked], [blocked, free]]`` or its mirror), a diamond of half-diagonal
   `CORNER_CUT` cells around that corner is removed, so the two cells do not join there and
   every boundary ring stays simple. No robot fits through a corner, and Moving AI's octile
   moves never cut one. The free area lost is ``CORNER_CUT**2`` cells per such corner.
3. *Specks.* Holes (obstacle components) of area below ``min_hole_area`` are filled.
4. *Robot radius.* ``inflate = R > 0`` grows every obstacle, the map's border included, by
   R (free space shrinks by R, mitred corners).
5. *One component.* The free component of largest area, or the one containing a point.
6. *Simplification.* Douglas-Peucker with ``simplify`` as tolerance, keeping the topology
   (0 = exact; collinear vertices are always dropped).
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
from ..domain import Domain
from ..errors import InvalidDomainError, ParameterError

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


def _rectangles(G: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Free cells as ``(x0, r0, x1, r1)`` rectangles in cell units (rows as y, down)."""
    # Strategy: per row, the runs of free cells from the sign changes of a padded row; a run
    # with the same columns as an open one in the row above extends it instead of starting
    # a new rectangle, which cuts the count GEOS must unite by the map's typical wall length.
    H, W = G.shape
    pad = np.zeros((H, W + 2), dtype=np.int8)
    pad[:, 1:-1] = G
    d = np.diff(pad, axis=1)
    rows_s, cols_s = np.nonzero(d == 1)
    _, cols_e = np.nonzero(d == -1)
    out: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}
    bounds = np.searchsorted(rows_s, np.arange(H + 1))
    for r in range(H):
        lo, hi = bounds[r], bounds[r + 1]
        runs = set(zip(cols_s[lo:hi].tolist(), cols_e[lo:hi].tolist()))
        for run in [k for k in open_runs if k not in runs]:
            out.append((run[0], open_runs.pop(run), run[1], r))
        for run in runs:
            open_runs.setdefault(run, r)
    out.extend((c0, r0, c1, H) for (c0, c1), r0 in open_runs.items())
    return np.array(sorted(out), dtype=np.float64).reshape(-1, 4)


def _pinch_corners(G: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Grid corners (column, row) where free cells meet only diagonally."""
    P = np.zeros((G.shape[0] + 2, G.shape[1] + 2), dtype=bool)
    P[1:-1, 1:-1] = G
    a, b, c, d = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]  # around corner (i, j)
    pinch = ((a & d) & ~(b | c)) | ((b & c) & ~(a | d))
    r, c_ = np.nonzero(pinch)
    return np.column_stack([c_, r]).astype(np.float64)


def free_space(free: ArrayLike, *, source: str = "map") -> shapely.Geometry:
    """The exact free space of a grid in cell units (rules 1 and 2), y pointing down."""
    G = _as_grid(free, source)
    if not G.any():
        raise InvalidDomainError(f"{source}: no free space (every cell is blocked)")
    R = _rectangles(G)
    geom = shapely.union_all(shapely.box(R[:, 0], R[:, 1], R[:, 2], R[:, 3]))
    corners = _pinch_corners(G)
    if len(corners):
        e = CORNER_CUT
        ring = np.array([[e, 0], [0, e], [-e, 0], [0, -e]])
        diamonds = shapely.polygons(corners[:, None, :] + ring[None])
        geom = shapely.difference(geom, shapely.union_all(diamonds))
    # Drops the collinear vertices of the union.  Plain Douglas-Peucker: at 1e-9 cells it
    # removes only those (every feature of the free space is at least CORNER_CUT across),
    # the same result as the topology-preserving variant, which took 15 s of a 512 x 512
    # grid with 20 % of its cells blocked at random (18,718 holes) where this takes 0.4 s.
    return shapely.simplify(geom, 1e-9, preserve_topology=False)


def _polygons(geom: shapely.Geometry) -> list[shapely.Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, shapely.Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, shapely.Polygon)
            and not g.is_empty]


def _fill_small_holes(poly: shapely.Polygon, min_cells: float) -> shapely.Polygon:
    """Fill the holes below ``min_cells`` (in cell units, where cell areas are exact; the
    relative slack keeps a hole of exactly the threshold whatever its position)."""
    keep = [r for r in poly.interiors
            if shapely.Polygon(r).area >= min_cells * (1 - 1e-9)]
    return shapely.Polygon(poly.exterior, keep)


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
    """``component`` as None ("largest") or a finite point; ParameterError otherwise."""
    if isinstance(component, str) and component == "largest":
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
                   component: Any = "largest", name: str | None = None,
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
    component : "largest" or (x, y)
        Which free component to keep: largest area, or the one containing this world point.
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
    cells = [_fill_small_holes(p, float(min_hole_area) / h**2)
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
    return grown


def _finish(poly: shapely.Polygon, simplify: float, name: str | None, source: str) -> Domain:
    """Rule 6, then the Domain (its validation errors prefixed by ``source``)."""
    if simplify > 0:
        poly = shapely.simplify(poly, simplify, preserve_topology=True)
        poly = _polygons(shapely.make_valid(poly)) if not poly.is_valid else [poly]
        poly = max(poly, key=lambda p: p.area)
    try:
        return Domain.from_shapely(poly, name=name)
    except InvalidDomainError as err:
        raise InvalidDomainError(f"{source}: the free space is not a valid domain: {err}"
                                 ) from None


__all__ = ["CORNER_CUT", "check_component", "free_space", "grid_to_domain", "grid_to_domains",
           "inflate_parts"]
