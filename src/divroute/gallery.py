"""Built-in example domains, shared by the tests, the benchmarks and the demo.

Every domain is a :class:`divroute.domain.Domain` built afresh by :func:`get` from
coordinates fixed in this file (a few by shapely overlay of fixed boxes and lines), so a
domain is the same on every machine.

=========  =====  ========  =========  =========  =============================================
name       holes  vertices  size       narrowest  what it is
=========  =====  ========  =========  =========  =============================================
disk           0       512  2 x 2      2          unit disk, regular 512-gon, vertices at
                                                  angles 2 pi k / 512 on the unit circle
                                                  (closed forms, App. A); Domain starts the
                                                  ring at (-1, 0), angle pi
nonconvex      0        22  10 x 9     1.4        six arms between concave notches (Fig. 3)
spiral         0        22  8.5 x 8    1.0        square spiral corridor of 2.5 turns, walls 0.5
                                                  thick; straight lines fail (Fig. 1)
holes3         3        24  12 x 9     1.2        notched polygon; triangle, L and pentagon
                                                  holes (Fig. 4 top)
holes5         5        43  16 x 12    1.2        non-convex polygon; star, U, triangle, tilted
                                                  rectangle and hexagon holes (Fig. 4 bottom)
office         5       100  20 x 12 m  0.8 m      office floor (Fig. 10): corridor, 9 rooms,
                                                  walls 0.15 m, doors 0.9 m; holes are a lab
                                                  bench, a table, two columns and the wall
                                                  piece between the lab's two doors
=========  =====  ========  =========  =========  =============================================

Sizes are in domain units (metres for ``office``); *vertices* counts the outer ring and the
holes together; *narrowest* is the width of the narrowest passage (a corridor, a door, the
gap between two holes or between a hole and the outer ring).  It is at least 1/25 of the
domain width everywhere, so a mesh of a few thousand vertices resolves every passage.

Examples
--------
>>> from divroute import gallery
>>> gallery.names()
['disk', 'nonconvex', 'spiral', 'holes3', 'holes5', 'office']
>>> office = gallery.get("office")
>>> office.name, office.n_holes
('office', 5)
>>> gallery.points_inside(office, 3, seed=1).shape
(3, 2)
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon, box
from shapely.geometry.polygon import orient

from divroute.domain import Domain
from divroute.errors import ParameterError

from ._validate import is_integer

DEFAULT = "office"
"""The domain the demo shows when none is named."""

_Rings = tuple[NDArray[np.float64], list[NDArray[np.float64]]]


# --------------------------------------------------------------------------- helpers


def _regular_polygon(
    center: tuple[float, float], radius: float, n: int, *, start: float = 0.0
) -> NDArray[np.float64]:
    """Counter-clockwise regular n-gon, first vertex at angle ``start``."""
    theta = start + 2.0 * np.pi * np.arange(n) / n
    return np.column_stack([center[0] + radius * np.cos(theta), center[1] + radius * np.sin(theta)])


def _star(
    center: tuple[float, float], r_out: float, r_in: float, points: int, *, start: float
) -> NDArray[np.float64]:
    """Counter-clockwise star polygon with ``points`` tips (a non-convex hole shape)."""
    theta = start + np.pi * np.arange(2 * points) / points
    r = np.where(np.arange(2 * points) % 2 == 0, r_out, r_in)
    return np.column_stack([center[0] + r * np.cos(theta), center[1] + r * np.sin(theta)])


def _rings_of(polygon: Polygon) -> _Rings:
    """Outer ring (counter-clockwise) and holes (clockwise) of a shapely polygon.

    The closing vertex is dropped, collinear vertices are removed and coordinates are
    rounded to 1e-9 so that overlay round-off does not leak into the gallery.  (Domain then
    starts every ring at its smallest vertex, whatever GEOS chose.)
    """
    polygon = orient(shapely.simplify(polygon, 0.0), sign=1.0)
    outer = np.round(np.asarray(polygon.exterior.coords, dtype=np.float64)[:-1], 9)
    holes = [np.round(np.asarray(r.coords, dtype=np.float64)[:-1], 9) for r in polygon.interiors]
    return outer, holes


# --------------------------------------------------------------------------- domains


def _disk() -> _Rings:
    # Radius-1 vertices at angles 2*pi*k/512, k = 0..511: the unit disk of Appendix A, where
    # reduced coordinates are arc angles (eq. 8).  The four axis points are made exact
    # ((-1, 0) rather than (-1, 1.2e-16)), since Domain starts the ring at (-1, 0).
    V = _regular_polygon((0.0, 0.0), 1.0, 512)
    V[np.abs(V) < 1e-15] = 0.0
    return V, []


def _nonconvex() -> _Rings:
    # A body with six arms of different length, width and direction, and concave
    # notches between them, in the spirit of Fig. 3.
    outer = np.array(
        [
            [0.0, 0.0],
            [3.0, 0.4],
            [3.4, 2.4],
            [4.6, 2.2],
            [5.4, 0.0],
            [9.4, 0.8],
            [6.8, 3.0],
            [9.6, 4.0],
            [10.0, 6.4],
            [8.8, 6.6],
            [7.8, 5.0],
            [6.6, 5.6],
            [6.8, 8.8],
            [5.0, 9.0],
            [4.6, 5.8],
            [3.4, 6.0],
            [2.4, 8.2],
            [0.4, 7.4],
            [2.2, 5.2],
            [0.0, 4.6],
            [0.6, 3.0],
            [1.8, 2.6],
        ]
    )
    return outer, []


def _spiral() -> _Rings:
    # Strategy: a square spiral centre line (legs of 1, 1, 2, 2, 3, 3, ... pitches) thickened
    # to a corridor of width 1 with flat ends; parallel legs lie one pitch (1.5) apart, so the
    # corridors are separated by walls of 0.5.  Ten legs make 2.5 turns.
    pitch, width = 1.5, 1.0
    directions = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
    point = np.zeros(2)
    line = [point.copy()]
    for leg in range(10):
        step = pitch * (leg // 2 + 1)
        point = point + step * np.asarray(directions[leg % 4])
        line.append(point.copy())
    corridor = shapely.LineString(line).buffer(width / 2, cap_style="flat", join_style="mitre")
    return _rings_of(corridor)


def _holes3() -> _Rings:
    # A rectangle with a V-shaped notch in the top and a step in the right side; a
    # triangle, a non-convex L and a pentagon as holes (Fig. 4 top).
    outer = np.array(
        [
            [0.0, 0.0],
            [12.0, 0.0],
            [12.0, 4.5],
            [11.0, 5.5],
            [12.0, 6.5],
            [12.0, 9.0],
            [7.2, 9.0],
            [6.0, 7.0],
            [4.8, 9.0],
            [0.0, 9.0],
        ]
    )
    triangle = np.array([[1.8, 1.6], [4.8, 1.4], [2.8, 4.2]])
    ell = np.array([[7.0, 1.5], [10.2, 1.5], [10.2, 2.6], [8.2, 2.6], [8.2, 5.2], [7.0, 5.2]])
    pentagon = _regular_polygon((3.0, 6.6), 1.2, 5, start=np.pi / 2)
    return outer, [triangle[::-1], ell[::-1], pentagon[::-1]]


def _holes5() -> _Rings:
    # An irregular non-convex outer polygon with five holes of different kinds: a star and
    # a U (non-convex), a triangle, a tilted rectangle and a hexagon (Fig. 4 bottom).
    outer = np.array(
        [
            [0.0, 1.0],
            [5.0, 0.0],
            [9.0, 1.5],
            [14.0, 0.0],
            [16.0, 4.0],
            [14.5, 7.0],
            [16.0, 11.0],
            [10.0, 12.0],
            [8.0, 10.0],
            [6.0, 12.0],
            [1.0, 11.0],
            [2.0, 6.0],
        ]
    )
    star = _star((4.5, 8.2), 1.6, 0.7, 5, start=np.pi / 2)
    u_shape = np.array(
        [
            [10.0, 7.0],
            [13.0, 7.0],
            [13.0, 10.0],
            [12.0, 10.0],
            [12.0, 8.0],
            [11.0, 8.0],
            [11.0, 10.0],
            [10.0, 10.0],
        ]
    )
    triangle = np.array([[3.0, 2.0], [6.5, 2.2], [4.2, 4.6]])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    half = np.array([[-1.6, -0.5], [1.6, -0.5], [1.6, 0.5], [-1.6, 0.5]])
    rectangle = half @ np.array([[c, s], [-s, c]]) + np.array([7.8, 5.0])
    hexagon = _regular_polygon((12.2, 3.4), 1.3, 6, start=np.pi / 6)
    holes = [star, u_shape, triangle, rectangle, hexagon]
    return outer, [h[::-1] for h in holes]


def _office() -> _Rings:
    # Strategy: free space = the building's inside [0, 20] x [0, 12] minus every obstacle.
    # Walls attached to the outer wall are drawn past it (to -1 or 13), so they cut notches
    # into the outer ring without touching it along a line; the rest become holes.
    t = 0.15  # wall thickness
    d = 0.9  # door width
    south, north = 5.0, 7.0  # faces of the two corridor walls (corridor 2 m clear)
    walls = []
    # Corridor walls, interrupted by doors (left end of each door gap).
    south_doors = [3.6, 5.5, 10.2, 13.6, 18.5]  # S1, S2, S3, and two into the lab S4
    north_doors = [1.0, 6.6, 8.5, 14.6, 16.5]  # N1 .. N5
    for doors, y0, y1 in ((south_doors, south - t, south), (north_doors, north, north + t)):
        edges = [-1.0] + [x for door in doors for x in (door, door + d)] + [21.0]
        for x0, x1 in zip(edges[::2], edges[1::2], strict=True):
            walls.append(box(x0, y0, x1, y1))
    # Partitions between rooms, from the outer wall into the corridor wall.
    for x in (5.0, 9.0, 13.0):
        walls.append(box(x - t / 2, -1.0, x + t / 2, south - t / 2))
    for x in (4.0, 8.0, 12.0, 16.0):
        walls.append(box(x - t / 2, north + t / 2, x + t / 2, 13.0))
    # A 2.4 m divider from the outer wall makes an alcove in the corner room N5.
    walls.append(box(18.0 - t / 2, 9.6, 18.0 + t / 2, 13.0))
    # Free-standing obstacles (holes): a lab bench, a meeting table, two columns; the wall
    # piece between the lab's two doors is the fifth hole.
    obstacles = [
        box(15.0, 1.8, 18.0, 2.7),  # bench in the lab S4
        box(9.0, 9.1, 11.0, 10.1),  # table in the meeting room N3
        box(6.8, 5.8, 7.2, 6.2),  # corridor columns, 0.8 m clear on either side
        box(14.0, 5.8, 14.4, 6.2),
    ]
    free = box(0.0, 0.0, 20.0, 12.0).difference(shapely.union_all(walls + obstacles))
    assert isinstance(free, Polygon), "office floor plan must be one connected polygon"
    return _rings_of(free)


_REGISTRY: dict[str, tuple[Callable[[], _Rings], str]] = {
    "disk": (_disk, "unit disk: regular 512-gon, vertices at angles 2 pi k / 512 (Appendix A)"),
    "nonconvex": (_nonconvex, "simply-connected polygon with arms and notches (Fig. 3)"),
    "spiral": (_spiral, "square spiral corridor, 2.5 turns, maze-like: straight paths fail"),
    "holes3": (_holes3, "notched polygon with 3 holes: triangle, L, pentagon (Fig. 4 top)"),
    "holes5": (_holes5, "non-convex polygon with 5 holes, two non-convex (Fig. 4 bottom)"),
    "office": (_office, "20 x 12 m office floor: corridor, 9 rooms, 0.9 m doors (Fig. 10)"),
}


# --------------------------------------------------------------------------- public API


def names() -> list[str]:
    """Names of the built-in domains, in the order of the module's table.

    Returns
    -------
    names : list of str

    Examples
    --------
    >>> "office" in names()
    True
    """
    return list(_REGISTRY)


def get(name: str) -> Domain:
    """A new :class:`~divroute.domain.Domain` for a built-in domain.

    Parameters
    ----------
    name : str
        One of :func:`names`.

    Returns
    -------
    domain : Domain
        With ``domain.name == name``; every call builds a new (equal) object.

    Raises
    ------
    ParameterError
        If `name` is not a built-in domain; the message lists the valid names.

    Examples
    --------
    >>> get("disk").outer.shape
    (512, 2)
    >>> get("holes3").n_holes
    3
    """
    entry = _REGISTRY.get(name) if isinstance(name, str) else None
    if entry is None:
        raise ParameterError(
            f"name must be one of {', '.join(repr(n) for n in _REGISTRY)}; got {name!r}"
        )
    outer, holes = entry[0]()
    return Domain(outer, holes, name=name)


def describe() -> list[tuple[str, str, int, int]]:
    """One row per built-in domain, for the ``divroute gallery`` listing.

    Returns
    -------
    rows : list of (str, str, int, int)
        ``(name, one-line description, number of holes, number of polygon vertices)``,
        the vertices counted over the outer ring and all holes.

    Examples
    --------
    >>> describe()[0][::2]
    ('disk', 0)
    """
    rows = []
    for name, (_, description) in _REGISTRY.items():
        domain = get(name)
        n_vertices = len(domain.outer) + sum(len(h) for h in domain.holes)
        rows.append((name, description, domain.n_holes, n_vertices))
    return rows


def points_inside(
    domain: Domain,
    count: int,
    *,
    seed: int | np.random.Generator | None = 0,
    margin: float | None = None,
) -> NDArray[np.float64]:
    """Uniform random points strictly inside a domain, away from its boundary.

    Parameters
    ----------
    domain : Domain
        Any domain (not only the gallery's).
    count : int
        Number of points, ``>= 0``.
    seed : int or numpy.random.Generator or None, default 0
        Seed of :func:`numpy.random.default_rng`; the same seed gives the same points.
    margin : float, optional
        Least distance of every point to the boundary (outer ring and holes).  Default
        ``0.01 * domain.width``.

    Returns
    -------
    points : (count, 2) ndarray of float64
        Points uniformly distributed over the part of the domain farther than `margin`
        from its boundary.

    Raises
    ------
    ParameterError
        If `count` is negative or not an integer, `margin` is negative or not finite, or
        `margin` is so large that (almost) no point of the domain qualifies.

    Examples
    --------
    >>> from divroute import gallery
    >>> disk = gallery.get("disk")
    >>> P = gallery.points_inside(disk, 100, seed=3, margin=0.1)
    >>> bool((np.hypot(P[:, 0], P[:, 1]) < 0.9).all())
    True
    """
    if not is_integer(count) or count < 0:
        raise ParameterError(f"count must be a non-negative integer; got {count!r}")
    given = 0.01 * float(domain.width) if margin is None else margin
    try:
        margin = float(given)
    except (TypeError, ValueError):
        margin = math.nan
    if not math.isfinite(margin) or margin < 0:
        raise ParameterError(f"margin must be a finite number >= 0; got {given!r}")
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = domain.bounds
    # Strategy: draw batches in the bounding box, sized by the running acceptance rate, and
    # keep the points inside the domain farther than margin from its boundary.  Batch
    # sizes depend only on earlier draws, so the points are a function of the seed.
    accepted: list[NDArray[np.float64]] = []
    have, drawn = 0, 0
    rate = domain.area / ((xmax - xmin) * (ymax - ymin))
    while have < count:
        batch = int(min(1.2 * (count - have) / max(rate, 1e-3) + 64, 1_000_000))
        P = rng.uniform((xmin, ymin), (xmax, ymax), size=(batch, 2))
        ok = domain.contains(P, tol=margin)
        accepted.append(P[ok])
        drawn += batch
        have += len(accepted[-1])
        rate = have / drawn
        if have == 0 and drawn >= 200_000:
            raise ParameterError(
                f"margin must leave room inside domain {getattr(domain, 'name', None)!r} "
                f"(width {float(domain.width):g}); got margin={margin:g}, and no point of "
                f"{drawn} drawn qualified"
            )
    return np.concatenate(accepted + [np.empty((0, 2))])[:count]


__all__ = ["DEFAULT", "names", "get", "describe", "points_inside"]
