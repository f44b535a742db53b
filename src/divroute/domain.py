"""Domain: the polygon with holes that every divroute pipeline starts from."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from divroute._validate import is_real
from divroute.errors import InvalidDomainError, ModelFileError, ParameterError

#: Features closer than ``REL_TOL`` times a ring's extent (plus a few ulps of its coordinates'
#: magnitude) count as coincident, so validation behaves the same at every scale.
REL_TOL = 1e-10
_ULPS = 8 * np.finfo(np.float64).eps
_MAX_ABS = 1e150  # beyond this, squared lengths (areas) overflow float64
_POLYGONAL = ("Polygon", "MultiPolygon")
_WKT_TYPES = ("POLYGON", "MULTIPOLYGON", "POINT", "MULTIPOINT", "LINESTRING", "MULTILINESTRING",
              "LINEARRING", "GEOMETRYCOLLECTION")  # fmt: skip
_POINT_RE = re.compile(r"\[\s*([^\s\]]+)\s+([^\s\]]+)")  # "Self-intersection[x y]"


def _fmt(p: ArrayLike) -> str:
    x, y = (float(v) for v in np.asarray(p, dtype=np.float64)[:2])
    return f"({x:.15g}, {y:.15g})"


def _tol(P: NDArray[np.float64]) -> float:
    return float(REL_TOL * np.ptp(P, axis=0).max() + _ULPS * np.abs(P).max())


def _signed_area(P: NDArray[np.float64]) -> float:
    # Translating to the bounding-box corner first avoids cancellation at huge offsets.
    Q = P - P.min(axis=0)
    return 0.5 * float(np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1]))


def _as_xy(obj: Any, what: str, item: str, exc: type[Exception]) -> NDArray[np.float64]:
    """Coerce to a (n, 2) float64 array of finite numbers, or raise ``exc`` saying what came."""
    try:
        raw = np.asarray(obj)
        ok = raw.dtype.kind in "iufO" and raw.ndim == 2 and raw.shape[1] == 2
        P = np.array(raw, dtype=np.float64) if ok else None
    except (TypeError, ValueError, OverflowError) as err:  # OverflowError: an int > 1e308
        raise exc(f"{what} is not a (n, 2) array of numbers ({err})") from None
    if P is None:
        raise exc(f"{what} must be a (n, 2) array of numbers, got shape {raw.shape} ({raw.dtype})")
    bad = ~(np.abs(P) <= _MAX_ABS).all(axis=1)  # NaN compares False, so it is caught too
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        why = "is not finite" if not np.isfinite(P[i]).all() else f"exceeds {_MAX_ABS:g}"
        raise exc(f"{what}: {item} {i} {P[i].tolist()} {why}")
    return P


def _as_ring(obj: Any, where: str) -> NDArray[np.float64]:
    """One ring as a (n, 2) float64 array, its closing vertex (equal to the first) dropped."""
    P = _as_xy(obj, where, "vertex", InvalidDomainError)
    return P[:-1] if len(P) >= 2 and np.array_equal(P[-1], P[0]) else P


def _check_ring(P: NDArray[np.float64], where: str) -> float:
    """Raise InvalidDomainError unless P is a simple ring of positive area; return signed area."""
    n = len(P)
    if len(np.unique(P, axis=0)) < 3:
        raise InvalidDomainError(f"{where} has fewer than 3 distinct vertices ({n} given)")
    if np.ptp(P, axis=0).max() < 1 / _MAX_ABS:
        raise InvalidDomainError(f"{where} is too small to compute with (extent below 1e-150)")
    tol, pts = _tol(P), shapely.points(P)
    i, j = shapely.STRtree(pts).query(pts, predicate="dwithin", distance=tol)
    if (i < j).any():
        a, b = min(zip(i[i < j].tolist(), j[i < j].tolist(), strict=True))
        raise InvalidDomainError(f"{where}: vertex {b} {_fmt(P[b])} repeats vertex {a}")
    C = P - P.mean(axis=0)
    if np.abs(C @ np.linalg.svd(C, full_matrices=False)[2][1]).max() <= tol:
        raise InvalidDomainError(f"{where} has zero area: all {n} vertices lie on one line")
    reason = shapely.is_valid_reason(shapely.Polygon(P))
    if reason != "Valid Geometry":
        m = _POINT_RE.search(reason)
        at = f" at {_fmt([float(m[1]), float(m[2])])}" if m else ""
        raise InvalidDomainError(f"{where} self-intersects{at} (shapely: {reason})")
    # Strategy: a vertex within tol of an edge other than its own two is a (near) pinch that
    # GEOS may round to "valid"; one STRtree query over all vertex-edge pairs finds it.
    segs = shapely.linestrings(np.stack([P, np.roll(P, -1, axis=0)], axis=1))
    v, e = shapely.STRtree(segs).query(pts, predicate="dwithin", distance=tol)
    touch = (e != v) & (e != (v - 1) % n)
    if touch.any():
        a, b = int(v[touch][0]), int(e[touch][0])
        raise InvalidDomainError(
            f"{where} self-intersects at {_fmt(P[a])}: vertex {a} touches edge {b}-{(b + 1) % n}"
        )
    area = _signed_area(P)
    if abs(area) <= tol * np.ptp(P, axis=0).max():
        raise InvalidDomainError(f"{where} has numerically zero area ({abs(area):.3g})")
    return area


def _segments(rings: Sequence[NDArray[np.float64]]) -> tuple[NDArray[Any], NDArray[np.intp]]:
    """Every edge of every ring as a shapely LineString, and the index of its ring."""
    P = np.concatenate(rings)
    Q = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
    owner = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return shapely.linestrings(np.stack([P, Q], axis=1)), owner


def _check_holes(O: NDArray[np.float64], H: list[NDArray[np.float64]], tol: float) -> None:
    """Holes must lie strictly inside the outer ring and strictly apart from each other."""
    if not H:
        return
    # Strategy: one STRtree over all edges finds every pair of edges of different rings that
    # cross or come within tol, in O(E log E); only then is a contact point worked out.
    segs, owner = _segments([O, *H])
    a, b = shapely.STRtree(segs).query(segs, predicate="dwithin", distance=tol)
    keep = owner[a] < owner[b]
    if keep.any():
        a, b = a[keep], b[keep]
        ra, rb = min(zip(owner[a].tolist(), owner[b].tolist(), strict=True))
        sel = (owner[a] == ra) & (owner[b] == rb)
        gaps = shapely.distance(segs[a[sel]], segs[b[sel]])
        k = int(np.argmin(gaps))
        line = shapely.shortest_line(segs[a[sel][k]], segs[b[sel][k]])
        at = _fmt(shapely.get_coordinates(line)[1])
        if gaps[k] > 0:
            at += f" (gap {gaps[k]:.3g} <= tolerance {tol:.3g})"
        p, q = shapely.Polygon([O, *H][ra]), shapely.Polygon(H[rb - 1])
        if ra == 0:
            how = "crosses" if shapely.overlaps(p, q) else "touches"
            raise InvalidDomainError(f"hole {rb - 1} {how} the outer ring at {at}")
        if shapely.contains(p, q) or shapely.contains(q, p):
            big, small = (ra - 1, rb - 1) if shapely.contains(p, q) else (rb - 1, ra - 1)
            raise InvalidDomainError(f"hole {big} contains hole {small} (touching at {at})")
        how = "cross" if shapely.overlaps(p, q) else "touch"
        raise InvalidDomainError(f"holes {ra - 1} and {rb - 1} {how} at {at}")
    # No boundaries meet, so one vertex of each hole decides containment.
    first = np.array([h[0] for h in H])
    outside = ~shapely.contains_xy(shapely.Polygon(O), first[:, 0], first[:, 1])
    if outside.any():
        raise InvalidDomainError(
            f"hole {int(np.flatnonzero(outside)[0])} lies outside the outer ring"
        )
    inner, outer = shapely.STRtree([shapely.Polygon(h) for h in H]).query(
        shapely.points(first), predicate="intersects"
    )
    for i, j in sorted(zip(outer.tolist(), inner.tolist(), strict=True)):
        if i != j:
            raise InvalidDomainError(f"hole {i} contains hole {j}")


def _start_at_min(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate a ring to start at its lexicographically smallest vertex (x, then y)."""
    return np.roll(P, -int(np.lexsort((P[:, 1], P[:, 0]))[0]), axis=0)


def _readonly(P: ArrayLike) -> NDArray[np.float64]:
    P = np.array(P, dtype=np.float64)
    P.flags.writeable = False
    return P


class Domain:
    """An immutable planar polygon with holes, validated and normalised.

    Parameters
    ----------
    outer : (p, 2) array_like of float
        Outer ring, either orientation; a closing vertex equal to the first is dropped.
    holes : iterable of (q, 2) array_like of float, optional
        The holes, either orientation.
    name : str, optional
        A label shown by ``repr``; it takes no part in equality.

    Attributes
    ----------
    outer : (p, 2) ndarray of float64
        Counter-clockwise, starting at its lexicographically smallest vertex (smallest x,
        then smallest y); implicitly closed; read-only.
    holes : tuple of (q, 2) ndarray of float64
        Each clockwise and starting at its smallest vertex; sorted by that start vertex.
    name : str or None

    Raises
    ------
    InvalidDomainError
        If a ring is not a (n, 2) numeric array, has a non-finite vertex, fewer than 3
        distinct vertices, (numerically) zero area, a repeated vertex or a
        self-intersection; if a hole is outside, crossing or touching the outer ring; or if
        holes cross, touch or contain each other. "Touching" means within the
        scale-relative tolerance ``REL_TOL`` times the extent, so the checks hold at any scale.

    Notes
    -----
    The start vertex of the outer ring is the deterministic starting point ``t_1`` of the
    boundary partition into segments ``E_j = [t_j, t_{j+1}]`` (Section 4, eq. 3).

    Examples
    --------
    >>> hole = [(0.25, 0.25), (0.5, 0.25), (0.25, 0.5)]
    >>> d = Domain([(1, 0), (0, 0), (0, 1), (1, 1)], holes=[hole], name="square")
    >>> d.outer.tolist()
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    >>> d
    Domain(name='square', vertices=7, holes=1, area=0.96875)
    """

    __slots__ = ("outer", "holes", "name", "_polygon", "_tree", "_area", "_lengths")

    def __init__(self, outer: ArrayLike, holes: Any = (), *, name: str | None = None) -> None:
        if name is not None and not isinstance(name, str):
            raise ParameterError(f"name must be a str or None, got {type(name).__name__}")
        O = _as_ring(outer, "outer ring")
        O = _readonly(_start_at_min(O if _check_ring(O, "outer ring") > 0 else O[::-1]))
        H = []
        for k, hole in enumerate(_hole_list(holes)):
            P = _as_ring(hole, f"hole {k}")
            H.append(_start_at_min(P if _check_ring(P, f"hole {k}") < 0 else P[::-1]))
        _check_holes(O, H, _tol(O))
        H = tuple(_readonly(h) for h in sorted(H, key=lambda h: (h[0, 0], h[0, 1])))
        polygon = shapely.Polygon(O, H)
        shapely.prepare(polygon)
        area = abs(_signed_area(O)) - sum(abs(_signed_area(h)) for h in H)
        lengths = [np.linalg.norm(np.roll(L, -1, axis=0) - L, axis=1).sum() for L in (O, *H)]
        for key, value in zip(
            self.__slots__,
            (O, H, name, polygon, None, area, _readonly(lengths)),
            strict=True,
        ):
            object.__setattr__(self, key, value)

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"Domain is immutable; cannot set {key!r}")

    def __delattr__(self, key: str) -> None:
        raise AttributeError(f"Domain is immutable; cannot delete {key!r}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild, (self.outer, self.holes, self.name))

    @property
    def loops(self) -> list[NDArray[np.float64]]:
        """list of (q, 2) ndarray: the outer ring, then the holes."""
        return [self.outer, *self.holes]

    @property
    def n_holes(self) -> int:
        """int: number of holes."""
        return len(self.holes)

    @property
    def is_simply_connected(self) -> bool:
        """bool: True when there are no holes."""
        return not self.holes

    @property
    def area(self) -> float:
        """float: area of the outer ring minus the areas of the holes."""
        return float(self._area)

    @property
    def loop_lengths(self) -> NDArray[np.float64]:
        """(1 + n_holes,) ndarray of float64: length of each loop, in `loops` order."""
        return self._lengths

    @property
    def perimeter(self) -> float:
        """float: total boundary length, holes included."""
        return float(self._lengths.sum())

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """tuple of float: ``(xmin, ymin, xmax, ymax)``."""
        (x0, y0), (x1, y1) = self.outer.min(axis=0), self.outer.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)

    @property
    def width(self) -> float:
        """float: longer side of the bounding box, the domain's length scale."""
        return float(np.ptp(self.outer, axis=0).max())

    @property
    def diameter(self) -> float:
        """float: diagonal of the bounding box (bounds every distance inside)."""
        return float(np.hypot(*np.ptp(self.outer, axis=0)))

    def contains(self, points: ArrayLike, *, tol: float = 0.0) -> NDArray[np.bool_] | bool:
        """Whether points lie strictly inside the domain.

        Parameters
        ----------
        points : (N, 2) or (2,) array_like of float
        tol : float, optional
            With ``tol > 0``, points within ``tol`` of the boundary also count as outside.

        Returns
        -------
        inside : (N,) ndarray of bool, or bool for a single point
            False on the boundary, in a hole and outside.
        """
        P, single = _as_points(points)
        if not (is_real(tol) and 0 <= tol < np.inf):
            raise ParameterError(f"tol must be a finite number >= 0, got {tol!r}")
        inside = shapely.contains_xy(self._polygon, P[:, 0], P[:, 1])
        if tol > 0 and inside.any():
            idx = np.flatnonzero(inside)
            near = self._edges().query(shapely.points(P[idx]), predicate="dwithin", distance=tol)
            inside[idx[near[0]]] = False
        return bool(inside[0]) if single else inside

    def boundary_distance(self, points: ArrayLike) -> NDArray[np.float64] | float:
        """Unsigned distance from points to the nearest boundary loop (holes included).

        Parameters
        ----------
        points : (N, 2) or (2,) array_like of float

        Returns
        -------
        dist : (N,) ndarray of float64, or float for a single point
        """
        P, single = _as_points(points)
        (i, _), d = self._edges().query_nearest(
            shapely.points(P), return_distance=True, all_matches=False
        )
        dist = np.empty(len(P))
        dist[i] = d
        return float(dist[0]) if single else dist

    def _edges(self) -> shapely.STRtree:
        if self._tree is None:  # a cache built on first use, not observable state
            object.__setattr__(self, "_tree", shapely.STRtree(_segments(self.loops)[0]))
        return self._tree

    def to_shapely(self) -> shapely.Polygon:
        """shapely.Polygon: the same geometry (outer CCW, holes CW)."""
        return self._polygon

    def grown(self, extra: float = 0.0) -> shapely.Polygon:
        """The polygon grown by 1e-9 of the diameter (so that rounding on the boundary counts
        as inside) plus ``extra``; not prepared (see :func:`thread_copy`).

        Buffered at the origin and by at least a few ulps of the coordinates: far from the
        origin (offset 1e12, extent 10) GEOS returned an empty polygon for 1e-9 x diameter.
        """
        lo = np.asarray(self.bounds[:2])
        amount = max(1e-9 * self.diameter, _ULPS * float(np.abs(self.bounds).max())) + extra
        return shapely.transform(shapely.transform(self._polygon, lambda c: c - lo)
                                 .buffer(amount), lambda c: c + lo)

    def where_outside(self, point: ArrayLike) -> str:
        """``"on the boundary of"`` or ``"outside"``: how a point that is not strictly inside
        lies (the words of every "is outside the domain" message)."""
        P = np.asarray(point, dtype=np.float64).reshape(1, 2)
        on = self.boundary_distance(P)[0] <= 1e-12 * self.diameter
        return "on the boundary of" if on else "outside"

    def to_geojson(self, *, feature: bool = False) -> dict[str, Any]:
        """GeoJSON Polygon geometry dict, closed rings in RFC 7946 orientation.

        With ``feature=True``, a Feature whose ``properties`` are ``{"name": name}``.
        """
        rings = [np.vstack([L, L[:1]]).tolist() for L in self.loops]
        geometry = {"type": "Polygon", "coordinates": rings}
        if feature:
            return {"type": "Feature", "properties": {"name": self.name}, "geometry": geometry}
        return geometry

    def to_wkt(self) -> str:
        """str: WKT ``POLYGON`` with closed rings and exact, round-tripping coordinates."""
        rings = [
            ", ".join(f"{x!r} {y!r}" for x, y in [*L.tolist(), L[0].tolist()]) for L in self.loops
        ]
        return "POLYGON (" + ", ".join(f"({r})" for r in rings) + ")"

    def __repr__(self) -> str:
        n = sum(len(L) for L in self.loops)
        return (
            f"Domain(name={self.name!r}, vertices={n}, holes={self.n_holes}, area={self.area:.6g})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Domain):
            return NotImplemented
        return len(self.holes) == len(other.holes) and all(
            np.array_equal(a, b) for a, b in zip(self.loops, other.loops, strict=True)
        )

    def __hash__(self) -> int:
        return hash(tuple(L.tobytes() for L in self.loops))

    @classmethod
    def from_shapely(cls, geom: Any, *, component: Any = None, name: str | None = None) -> Domain:
        """Domain from a shapely Polygon or MultiPolygon.

        Parameters
        ----------
        geom : shapely.Polygon or shapely.MultiPolygon
        component : None, "largest" or (x, y), optional
            Which part of a multi-part geometry to take (required when there are several):
            the one of largest area, or the one that covers the point. Every part is
            validated.
        name : str, optional

        Raises
        ------
        InvalidDomainError
            Another geometry type (named), an empty geometry, several parts without
            ``component``, a point in no part, or an invalid part (numbered).
        ParameterError
            A ``component`` that is neither None, "largest" nor a finite point.
        """
        if not isinstance(geom, shapely.Geometry):
            raise InvalidDomainError(f"expected a shapely Polygon, got {type(geom).__name__}")
        if not isinstance(geom, (shapely.Polygon, shapely.MultiPolygon)):
            raise InvalidDomainError(f"expected a Polygon or MultiPolygon, got a {geom.geom_type}")
        if geom.is_empty:
            raise InvalidDomainError(f"the {geom.geom_type} is empty")
        polys = [geom] if isinstance(geom, shapely.Polygon) else list(geom.geoms)
        coords = shapely.get_coordinates
        parts = [(coords(p.exterior), [coords(r) for r in p.interiors]) for p in polys]
        return _pick(parts, component, name, geom.geom_type)

    @classmethod
    def from_geojson(
        cls, obj: dict[str, Any] | str, *, component: Any = None, name: str | None = None
    ) -> Domain:
        """Domain from a GeoJSON dict or JSON text.

        A Polygon or MultiPolygon geometry, a Feature holding one, or a FeatureCollection
        with exactly one polygonal feature (or several, with ``component`` as in
        `from_shapely`). Altitudes are dropped. Without ``name``, a Feature's string
        ``properties["name"]`` is used. Raises InvalidDomainError for invalid JSON, another
        type (named in the message), missing members or an invalid polygon.
        """
        if isinstance(obj, str):
            try:
                obj = json.loads(obj)
            except json.JSONDecodeError as err:
                raise InvalidDomainError(
                    f"GeoJSON text is not valid JSON: {err.msg} (line {err.lineno}, "
                    f"column {err.colno})"
                ) from None
            except RecursionError:  # json's C decoder recurses once per nested [ or {
                raise InvalidDomainError("GeoJSON text is nested too deeply to parse") from None
        if not isinstance(obj, dict):
            raise InvalidDomainError(f"expected a GeoJSON object (dict), got {type(obj).__name__}")
        parts, name, what = _geojson_parts(obj, name)
        return _pick(parts, component, name, what)

    @classmethod
    def from_wkt(cls, text: str, *, component: Any = None, name: str | None = None) -> Domain:
        """Domain from WKT text (``POLYGON`` or ``MULTIPOLYGON``); options as in `from_shapely`."""
        if not isinstance(text, str):
            raise InvalidDomainError(f"expected WKT text (str), got {type(text).__name__}")
        if not text.strip():
            raise InvalidDomainError("WKT text is empty")
        try:
            with np.errstate(all="ignore"):  # NaN coordinates: reported by Domain instead
                geom = shapely.from_wkt(text)
        except shapely.errors.ShapelyError as err:
            raise InvalidDomainError(f"cannot parse WKT {text.strip()[:40]!r}: {err}") from None
        return cls.from_shapely(geom, component=component, name=name)

    @classmethod
    def from_file(
        cls, path: str | os.PathLike[str], *, component: Any = None, name: str | None = None
    ) -> Domain:
        """Domain from a ``.geojson`` / ``.json`` (GeoJSON) or ``.wkt`` file.

        Without ``name``, a GeoJSON Feature's name, or else the file's stem, is used.

        Raises
        ------
        ModelFileError
            The file is missing, not a regular file, unreadable, or has another suffix.
        InvalidDomainError
            The content is empty, not UTF-8, garbled or not a valid domain; the message
            starts with the file's path.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidDomainError(f"expected a file path, got {type(path).__name__}")
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix not in (".geojson", ".json", ".wkt"):
            raise ModelFileError(
                f"{p}: unsupported suffix {p.suffix!r} (use .geojson, .json, .wkt)"
            )
        if not p.is_file():
            raise ModelFileError(f"{p}: domain file not found (or not a regular file)")
        try:
            text = p.read_bytes().decode("utf-8-sig")
        except OSError as err:
            raise ModelFileError(f"{p}: cannot read domain file ({err.strerror})") from None
        except UnicodeDecodeError:
            raise InvalidDomainError(f"{p}: domain file is not UTF-8 text") from None
        if not text.strip():
            raise InvalidDomainError(f"{p}: domain file is empty")
        parse = cls.from_wkt if suffix == ".wkt" else cls.from_geojson
        try:
            dom = parse(text, component=component, name=name)
        except InvalidDomainError as err:
            raise InvalidDomainError(f"{p}: {err}") from None
        if dom.name is not None:
            return dom
        renamed = object.__new__(cls)  # same validated geometry, no second validation
        for slot in cls.__slots__:
            object.__setattr__(renamed, slot, p.stem if slot == "name" else getattr(dom, slot))
        return renamed


def _rebuild(outer: Any, holes: Any, name: str | None) -> Domain:
    return Domain(outer, holes, name=name)


def _hole_list(holes: Any) -> list[Any]:
    got = type(holes).__name__ + (f" of shape {holes.shape}" if hasattr(holes, "shape") else "")
    if holes is None:
        return []
    if isinstance(holes, (str, bytes, dict)) or (isinstance(holes, np.ndarray) and holes.ndim != 3):
        raise InvalidDomainError(f"holes must be an iterable of (q, 2) arrays, got {got}")
    try:
        return list(holes)
    except TypeError:
        raise InvalidDomainError(f"holes must be an iterable of (q, 2) arrays, got {got}") from None


def _as_points(points: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    try:
        raw = np.asarray(points)
    except (TypeError, ValueError) as err:
        raise ParameterError(f"points is not a (N, 2) array of numbers ({err})") from None
    single = raw.shape == (2,)
    return _as_xy(raw.reshape(1, 2) if single else raw, "points", "row", ParameterError), single


def _geometry_type(feature: Any) -> Any:
    g = feature.get("geometry") if isinstance(feature, dict) else None
    return g.get("type") if isinstance(g, dict) else None


def _geojson_parts(obj: dict[str, Any], name: str | None) -> tuple[list[Any], str | None, str]:
    """``(parts, name, kind)`` of a GeoJSON geometry, Feature or FeatureCollection."""
    typ = obj.get("type")
    if typ == "FeatureCollection":
        feats = obj.get("features") if isinstance(obj.get("features"), list) else []
        polygonal = [f for f in feats if _geometry_type(f) in _POLYGONAL]
        if not polygonal:
            found = ", ".join(sorted({str(_geometry_type(f)) for f in feats})) or "no features"
            raise InvalidDomainError(
                f"GeoJSON FeatureCollection has no polygonal feature ({found})"
            )
        if len(polygonal) == 1:
            return _geojson_parts(polygonal[0], name)
        parts = [p for f in polygonal for p in _geojson_parts(f, name)[0]]
        return parts, name, f"FeatureCollection of {len(polygonal)} polygonal features"
    if typ == "Feature":
        props = obj.get("properties")
        if name is None and isinstance(props, dict) and isinstance(props.get("name"), str):
            name = props["name"]
        if not isinstance(obj.get("geometry"), dict):
            raise InvalidDomainError("GeoJSON Feature has no geometry object")
        inner = obj["geometry"].get("type")
        if inner in ("Feature", "FeatureCollection"):  # else nesting recurses without bound
            raise InvalidDomainError(f"GeoJSON Feature's geometry is a {inner}, not a geometry")
        return _geojson_parts(obj["geometry"], name)
    if typ not in _POLYGONAL:
        raise InvalidDomainError(
            f"expected a GeoJSON Polygon, MultiPolygon, Feature or FeatureCollection, got {typ!r}"
        )
    polys = [obj.get("coordinates")] if typ == "Polygon" else obj.get("coordinates")
    if not isinstance(polys, (list, tuple)) or not polys:
        raise InvalidDomainError(f"GeoJSON {typ} has no coordinates")
    parts = []
    for k, rings in enumerate(polys):
        if not isinstance(rings, (list, tuple)) or not rings:
            where = typ if typ == "Polygon" else f"{typ} polygon {k}"
            raise InvalidDomainError(f"GeoJSON {where} must be a non-empty list of rings")
        parts.append((_drop_altitude(rings[0]), [_drop_altitude(r) for r in rings[1:]]))
    return parts, name, typ


def _drop_altitude(ring: Any) -> Any:
    try:
        A = np.asarray(ring, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return ring  # Domain reports the bad shape (or the int beyond float range)
    return A[:, :2] if A.ndim == 2 and A.shape[1] > 2 else ring


def _pick(parts: Sequence[tuple[Any, Any]], component: Any, name: str | None, what: str) -> Domain:
    """Build the chosen part: the only one, the largest, or the one covering a point."""
    point = None
    if component is not None and not (isinstance(component, str) and component == "largest"):
        try:
            point = np.asarray(component, dtype=np.float64)
        except (TypeError, ValueError):
            point = np.empty(0)
        if isinstance(component, str) or point.shape != (2,) or not np.isfinite(point).all():
            raise ParameterError(f"component must be None, 'largest' or (x, y), got {component!r}")
    if len(parts) > 1 and component is None:
        raise InvalidDomainError(
            f"{what} has {len(parts)} parts; pass component='largest' to take the part of "
            "largest area, or component=(x, y) to take the part containing that point"
        )
    domains = []
    for k, (outer, holes) in enumerate(parts):
        try:
            domains.append(Domain(outer, holes, name=name))
        except InvalidDomainError as err:
            prefix = f"{what} part {k}: " if len(parts) > 1 else ""
            raise InvalidDomainError(f"{prefix}{err}") from None
    if point is None:
        return max(domains, key=lambda d: d.area)
    hits = [d for d in domains if shapely.intersects_xy(d._polygon, *point)]
    if not hits:
        raise InvalidDomainError(f"no part of the {what} contains the point {_fmt(point)}")
    return hits[0]


def thread_copy(geometry: shapely.Geometry) -> shapely.Geometry:
    """A prepared copy of ``geometry`` for one thread: GEOS prepared geometries must not be
    used by two threads at once (libgeos/geos issue 825), so each thread keeps its own."""
    copy = shapely.from_wkb(shapely.to_wkb(geometry))
    shapely.prepare(copy)
    return copy


def as_domain(obj: Any, *, component: Any = None, name: str | None = None) -> Domain:
    """Coerce any supported description of a domain to a `Domain`.

    Parameters
    ----------
    obj : Domain, shapely geometry, GeoJSON dict, WKT or GeoJSON text, or file path
        A Domain is returned as-is (``name`` and ``component`` are then ignored). A string
        starting with a WKT keyword (``POLYGON``, ``MULTIPOLYGON``, ...) is WKT, one starting
        with ``{`` or ``[`` is GeoJSON text; any other string or ``os.PathLike`` is a path.
    component, name
        As in `Domain.from_shapely`.

    Raises
    ------
    InvalidDomainError
        For an unsupported type (named in the message) or invalid content.
    ModelFileError
        For a missing or unreadable file.
    """
    if isinstance(obj, Domain):
        return obj
    if isinstance(obj, shapely.Geometry):
        return Domain.from_shapely(obj, component=component, name=name)
    if isinstance(obj, dict):
        return Domain.from_geojson(obj, component=component, name=name)
    if isinstance(obj, str):
        if not obj.strip():
            raise InvalidDomainError("cannot make a Domain from an empty string")
        head = obj.lstrip()[:20].upper()
        if head.startswith(_WKT_TYPES):
            return Domain.from_wkt(obj, component=component, name=name)
        if head.startswith(("{", "[")):
            return Domain.from_geojson(obj, component=component, name=name)
    if isinstance(obj, (str, os.PathLike)):
        return Domain.from_file(obj, component=component, name=name)
    raise InvalidDomainError(
        f"cannot make a Domain from type {type(obj).__name__}; expected a Domain, a shapely "
        "Polygon/MultiPolygon, a GeoJSON dict, WKT or GeoJSON text, or a file path"
    )


__all__ = ["REL_TOL", "Domain", "as_domain"]
