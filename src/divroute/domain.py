"""Domain: the polygon with holes that every divroute pipeline starts from.

Rings that touch at isolated points
-----------------------------------
GEOS (shapely) calls a polygon valid when its holes touch the outer ring or each other at
single points, and maps made from grids often have such contacts, or an outer ring that
touches itself (pinched: GEOS's "Ring Self-intersection", the "inverted" polygons of ESRI
shapefiles and of some GeoJSON). A `Domain` accepts all of these and stores rings that are
pairwise apart, by three rules:

1. *Pinches are cut.* A ring that passes twice through a point (or through a point of one of
   its own edges) is cut there into loops. An outer ring must give one loop of its own
   orientation, the boundary, and loops of the other, which become holes (pockets of the
   exterior pinched off inside it); a hole gives holes. Lobes side by side, or an island in
   a hole, would disconnect the domain, and are refused as before ("repeats vertex",
   "self-intersects").
2. *Contacts are separated.* Where rings meet at isolated points (vertex on vertex, or vertex
   on an edge, within the tolerance `REL_TOL`), every ring vertex at the contact moves by
   ``delta = SEPARATION * diameter`` (``diameter``: the outer ring's bounding-box diagonal;
   a tenth of the shorter edge at the vertex if that is less) along the bisector of its
   corner, into the obstacle that ring bounds: into the hole, or out of the domain for the
   outer ring. The gap opened at a vertex of corner angle ``theta`` is at least
   ``delta * sin(theta / 2)``, and a moved vertex changes the area by at most
   ``delta * |next - previous| / 2``: obstacles shrink by a sliver. Where a feature narrower
   than ``delta`` lies at the contact, so that a move would cross or turn a ring inside out,
   the contact is refused as before ("hole 0 touches the outer ring at ...").
3. *Contacts are closed.* A contact is a wall: no robot fits through it, a grid map's
   diagonal contact of blocked cells is one (:mod:`divroute.maps.raster` cuts a diamond
   there too), and a path through it would let the exact method pass where the mesh walks
   cannot. So from the separated polygon a diamond of half-diagonal ``CLOSE_FACTOR`` (4)
   times the move is cut around each moved vertex's original position; it overlaps the
   obstacles on both sides, which join there: a hole touching the outer ring becomes a
   notch in it, holes touching each other one hole, a pinched-off pocket part of the
   exterior again. The boundary stays within ``4 delta`` of the given one (Hausdorff), the
   area changes by at most the diamonds and the slivers, and the rings GEOS returns are
   checked again (vertices it computed within twice the tolerance of another merged).
   Slivers of free space a diamond cuts off are dropped; a cut that splits the domain into
   parts of comparable size is refused ("closing the contacts there cuts the domain
   apart").

Contacts along a stretch of positive length (a shared edge or part of one), crossings and
overlaps are refused with their messages ("hole 0 touches the outer ring at", "holes 0 and
1 cross at", ...), and so are contacts that close a cycle of rings (a hole touching the outer
ring twice, say), which cut the interior apart (GEOS: "Interior is disconnected"), and
touching rings that GEOS calls invalid as given (a vertex that rounding left a hair across
the other ring: a crossing), so that every accepted polygon is one shapely accepts too
(pinches apart, which GEOS refuses and rule 1 cuts first).
Closing is idempotent: a closed domain has no contacts, and rebuilding it from its rings
(pickling, saved models) gives it back unchanged.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from divroute._validate import is_real
from divroute.errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError

#: Features closer than ``REL_TOL`` times a ring's extent (plus a few ulps of its coordinates'
#: magnitude) count as coincident, so validation behaves the same at every scale.
REL_TOL = 1e-10
#: Where rings touch at isolated points, each vertex at the contact moves this fraction of the
#: outer ring's bounding-box diagonal (at most a tenth of its shorter edge) into its obstacle.
SEPARATION = 1e-6
_ULPS = 8 * np.finfo(np.float64).eps
#: Most boundary samples :meth:`Domain.near_boundary` takes (80 MB); beyond, the exact query.
_NEAR_SAMPLES = 5_000_000
_MAX_ABS = 1e150  # beyond this, squared lengths (areas) overflow float64
_POLYGONAL = ("Polygon", "MultiPolygon")
_WKT_TYPES = ("POLYGON", "MULTIPOLYGON", "POINT", "MULTIPOINT", "LINESTRING", "MULTILINESTRING",
              "LINEARRING", "GEOMETRYCOLLECTION", "CURVEPOLYGON", "MULTISURFACE",
              "COMPOUNDCURVE", "CIRCULARSTRING", "MULTICURVE", "TRIANGLE", "TIN",
              "POLYHEDRALSURFACE")  # fmt: skip
#: WKT text: a type keyword, an optional dimension, then "(" or EMPTY (so that a file
#: named "polygon.geojson" is a file name, not WKT).
_WKT_RE = re.compile(r"\s*(?:" + "|".join(_WKT_TYPES) + r")\s*(?:ZM|Z|M)?\s*"
                     r"(?:\(|EMPTY\b)", re.IGNORECASE)


_EWKT_SRID = re.compile(r"^\s*SRID\s*=\s*-?\d+\s*;", re.IGNORECASE)


def _is_wkt(text: str) -> bool:
    """Whether text starts like WKT (or PostGIS's EWKT, "SRID=...;" first)."""
    return bool(_WKT_RE.match(_EWKT_SRID.sub("", text, count=1)))


def is_geometry_text(text: str) -> bool:
    """Whether a string is WKT or GeoJSON text rather than a name or path: WKT by
    :data:`_WKT_RE`, GeoJSON when it starts with ``{`` or ``[``; but never the name of an
    existing file (``polygon.geojson``, ``{map}.map``: files, as on the command line)."""
    if not (_is_wkt(text) or text.lstrip()[:1] in ("{", "[")):
        return False
    if "\n" in text or len(text) > 4096:
        return True
    try:
        return not os.path.exists(text)
    except (OSError, ValueError):  # a NUL byte, a name too long: not a file
        return True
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


def _ring_of_geometry(g: Any, what: str, exc: type[Exception]) -> NDArray[np.float64]:
    """The (n, 2) coordinates of a shapely ring given where a ring is wanted."""
    if isinstance(g, shapely.Polygon) and not len(g.interiors):
        g = g.exterior
    closed = isinstance(g, shapely.LineString) and not g.is_empty and g.is_closed
    if not (isinstance(g, shapely.LinearRing) or closed):
        kind = (" with holes" if isinstance(g, shapely.Polygon) else
                ", not closed" if isinstance(g, shapely.LineString) else "")
        raise exc(f"{what} must be a ring: a (n, 2) array of numbers, a shapely LinearRing, a "
                  f"closed LineString or a Polygon without holes, got a {g.geom_type}{kind}")
    return shapely.get_coordinates(g)


def _as_xy(obj: Any, what: str, item: str, exc: type[Exception]) -> NDArray[np.float64]:
    """Coerce to a (n, 2) float64 array of finite numbers, or raise ``exc`` saying what came.
    A shapely LinearRing or LineString gives its coordinates, a Polygon its exterior's (one
    without holes: a ring is wanted)."""
    if isinstance(obj, shapely.Geometry):
        obj = _ring_of_geometry(obj, what, exc)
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
    """One ring as a (n, 2) float64 array, each vertex exactly equal to the one before it
    dropped: the closing vertex (equal to the first), and repeats as exported files carry
    them (GEOS accepts them too).  A vertex merely near another is still refused."""
    return _drop_repeats(_as_xy(obj, where, "vertex", InvalidDomainError))


def _drop_repeats(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """P without the vertices exactly equal to the next one (cyclically: the closing vertex,
    equal to the first, is the last one)."""
    if len(P) < 2:
        return P
    repeat = np.all(P == np.roll(P, -1, axis=0), axis=1)
    if repeat.all():
        return P[:1]
    return P[~repeat] if repeat.any() else P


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
    sizes = np.fromiter(map(len, rings), dtype=np.intp, count=len(rings))
    start, owner, nxt, _ = _layout(sizes)
    P = np.concatenate(rings)
    return shapely.linestrings(np.stack([P, P[nxt]], axis=1)), owner


def _layout(sizes: NDArray[np.intp]) -> tuple[NDArray[np.intp], ...]:
    """``(start, ring, nxt, prv)`` of rings of these sizes laid end to end: each ring's first
    index, each vertex's ring, and the indices of its successor and predecessor in its ring."""
    start = np.zeros(len(sizes), dtype=np.intp)
    np.cumsum(sizes[:-1], out=start[1:])
    ring = np.repeat(np.arange(len(sizes)), sizes)
    idx = np.arange(int(sizes.sum()))
    last = start + sizes - 1
    nxt, prv = idx + 1, idx - 1
    nxt[last], prv[start] = start, last
    return start, ring, nxt, prv


def _ring_sums(x: NDArray[np.float64], start: NDArray[np.intp],
               sizes: NDArray[np.intp]) -> NDArray[np.float64]:
    """``np.sum`` of each ring's stretch of x, bit for bit (rows of equal size are summed as
    one 2-D block, which numpy sums row by row with the same pairwise order)."""
    out = np.empty(len(sizes))
    order = np.argsort(sizes, kind="stable")
    cuts = np.flatnonzero(np.diff(sizes[order])) + 1
    for group in np.split(order, cuts):
        out[group] = x[start[group][:, None] + np.arange(sizes[group[0]])].sum(axis=1)
    return out


def _cross_terms(P: NDArray[np.float64], ring: NDArray[np.intp], nxt: NDArray[np.intp],
                 lo: NDArray[np.float64]) -> NDArray[np.float64]:
    """The shoelace terms of `_signed_area`, each ring translated to its bounding-box corner."""
    Q = P - lo[ring]
    return Q[:, 0] * Q[nxt, 1] - Q[nxt, 0] * Q[:, 1]


def _oriented(P0: NDArray[np.float64], area: NDArray[np.float64], start: NDArray[np.intp],
              ring: NDArray[np.intp], sizes: NDArray[np.intp]) -> NDArray[np.float64]:
    """The rings laid end to end in P0 (signed areas ``area``), oriented as a domain's loops:
    the first counter-clockwise, the others clockwise, each starting at its smallest vertex
    (x, then y; the first of equal ones)."""
    flip = np.where(np.arange(len(sizes)) == 0, ~(area > 0), ~(area < 0))
    order = np.lexsort((P0[:, 1], P0[:, 0], ring))
    m = (order[start] - start)[ring]
    local = np.arange(len(P0)) - start[ring]
    return P0[start[ring] + np.where(flip[ring], m - local, m + local) % sizes[ring]]


def oriented_rings(P0: NDArray[np.float64], sizes: NDArray[np.intp]) -> list[NDArray[np.float64]]:
    """Rings of these sizes laid end to end in P0, outer first, as loops oriented and started
    as a `Domain`'s (:func:`_oriented`), one array each."""
    start, ring, nxt, _ = _layout(sizes)
    area = _ring_sums(_cross_terms(P0, ring, nxt, np.minimum.reduceat(P0, start)), start, sizes)
    return np.split(_oriented(P0, area, start, ring, sizes), start[1:])


def _point_segment_distance(X: NDArray[np.float64], A: NDArray[np.float64],
                            B: NDArray[np.float64]) -> NDArray[np.float64]:
    AB, AX = B - A, X - A
    den = np.einsum("ij,ij->i", AB, AB)
    t = np.clip(np.einsum("ij,ij->i", AX, AB) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    R = AX - t[:, None] * AB
    return np.sqrt(np.einsum("ij,ij->i", R, R))


def _cross(U: NDArray[np.float64], W: NDArray[np.float64]) -> NDArray[np.float64]:
    return U[:, 0] * W[:, 1] - U[:, 1] * W[:, 0]


def _segment_distance(A: NDArray[np.float64], B: NDArray[np.float64], C: NDArray[np.float64],
                      D: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distances between segments AB and CD, row by row (0 where they cross)."""
    d = np.minimum(np.minimum(_point_segment_distance(A, C, D), _point_segment_distance(B, C, D)),
                   np.minimum(_point_segment_distance(C, A, B), _point_segment_distance(D, A, B)))
    side_ab = np.sign(_cross(B - A, C - A)) * np.sign(_cross(B - A, D - A))
    side_cd = np.sign(_cross(D - C, A - C)) * np.sign(_cross(D - C, B - C))
    d[(side_ab < 0) & (side_cd < 0)] = 0.0
    return d


def _ring_name(r: int) -> str:
    return "outer ring" if r == 0 else f"hole {r - 1}"


def _ring_error(P: NDArray[np.float64], r: int) -> InvalidDomainError:
    """The error the strict check of one ring gives (what a ring that touches itself in a way
    that cannot be split is refused with)."""
    try:
        _check_ring(P, _ring_name(r))
    except InvalidDomainError as err:
        return err
    return InvalidDomainError(f"{_ring_name(r)} touches itself")


def _checked_or_split(P: NDArray[np.float64], r: int) -> list[NDArray[np.float64]] | None:
    """None for a simple ring; its loops for a ring pinched at isolated points (see
    `_split_pinches`); InvalidDomainError, with the strict check's message, for any other."""
    try:
        _check_ring(P, _ring_name(r))
        return None
    except InvalidDomainError as err:
        # Two loops through one point need 5 vertices at least (two triangles, one shared).
        pinchable = len(P) >= 5 and np.ptp(P, axis=0).max() >= 1 / _MAX_ABS
        parts = _split_pinches(P, _tol(P), outer=r == 0) if pinchable else None
        if parts is None:
            raise
        try:
            for part in parts:
                _check_ring(part, _ring_name(r))
            # The loops must make a domain of their own (pockets inside the boundary, lobes
            # side by side), so that this ring's error comes before any later ring's.
            if r == 0:
                _validated(parts[0], parts[1:])
            else:
                lo, hi = P.min(axis=0), P.max(axis=0)
                box = np.array([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]]) * 3 - (lo + hi)
                _validated(box, parts)
        except InvalidDomainError:
            raise err from None
        return parts


def _split_pinches(P: NDArray[np.float64], tol: float, *,
                   outer: bool) -> list[NDArray[np.float64]] | None:
    """A ring that touches itself at isolated points, cut there into loops; None if it does
    not, or if the loops do not bound a connected domain.

    A vertex within ``tol`` of one of its ring's other edges is first inserted into that edge,
    so every contact is a vertex met twice. The outer ring must come apart into one loop of
    its orientation, the domain's boundary, and loops of the other (pockets of the exterior
    pinched off inside it, that is holes touching it); a hole into loops of one orientation
    (holes touching each other). Any other outcome (two lobes side by side, an island in a
    hole) disconnects the domain.
    """
    n = len(P)
    segs = shapely.linestrings(np.stack([P, np.roll(P, -1, axis=0)], axis=1))
    v, e = shapely.STRtree(segs).query(shapely.points(P), predicate="dwithin", distance=tol)
    other = (e != v) & (e != (v - 1) % n)
    v, e = v[other], e[other]
    A, B = P[e], P[(e + 1) % n]
    tee = (np.hypot(*(P[v] - A).T) > tol) & (np.hypot(*(P[v] - B).T) > tol)
    AB = B - A
    den = np.einsum("ij,ij->i", AB, AB)
    t = np.einsum("ij,ij->i", P[v] - A, AB) / np.where(den > 0, den, 1.0)
    inserts: dict[int, list[tuple[float, int]]] = {}
    for vi, ei, ti in zip(v[tee].tolist(), e[tee].tolist(), t[tee].tolist(), strict=True):
        inserts.setdefault(ei, []).append((ti, vi))
    src: list[int] = []  # the vertex of P that each vertex of the new ring copies
    for i in range(n):
        src.append(i)
        src.extend(vi for _, vi in sorted(inserts.get(i, [])))
    Q = P[src]
    # Vertices within tol of each other (a copy and its vertex among them) form one contact.
    root = list(range(n))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    a, b = shapely.STRtree(shapely.points(P)).query(shapely.points(P), predicate="dwithin",
                                                    distance=tol)
    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        root[find(i)] = find(j)
    loops, stack, seen = [], [], {}  # seen: contact -> its place in stack
    for i, s in enumerate(src):
        c = find(s)
        if c in seen:
            k = seen[c]
            loops.append(stack[k:])
            for j in stack[k + 1:]:
                del seen[find(src[j])]
            del stack[k + 1:]
        else:
            seen[c] = len(stack)
            stack.append(i)
    loops.append(stack)
    if len(loops) < 2 or min(map(len, loops)) < 3:
        return None
    parts = [Q[idx] for idx in loops]
    sign = np.sign([_signed_area(p) for p in parts])
    main = int(np.argmax([abs(_signed_area(p)) for p in parts]))
    if outer:
        if (sign == sign[main]).sum() != 1:
            return None
        return [parts[main], *(p for k, p in enumerate(parts) if k != main)]
    return parts if (sign == sign[main]).all() else None


#: Holes of at most this many vertices are one item of the envelope tree (all pairs of their
#: own edges are compared directly); the outer ring and larger holes give an item per edge.
_SMALL_RING = 16


class _EdgeIndex:
    """An STRtree over the envelopes, grown by ``pad``, of the holes of at most `_SMALL_RING`
    vertices and of every edge of the other rings, so a map of many small holes puts one box
    per hole in the tree, not one per edge. Item k stands for the edges ``first[k]`` to
    ``first[k] + count[k] - 1`` (none for a large hole's own box, kept to find nesting)."""

    __slots__ = ("tree", "first", "count", "n_ring_items")

    def __init__(self, P: NDArray[np.float64], sizes: NDArray[np.intp], start: NDArray[np.intp],
                 ring: NDArray[np.intp], nxt: NDArray[np.intp], lo: NDArray[np.float64],
                 hi: NDArray[np.float64], pad: float) -> None:
        small = sizes <= _SMALL_RING
        small[0] = False
        edges = np.flatnonzero(~small[ring])
        A, B = P[edges], P[nxt[edges]]
        lo_b = np.concatenate([lo[1:], np.minimum(A, B)]) - pad
        hi_b = np.concatenate([hi[1:], np.maximum(A, B)]) + pad
        self.tree = shapely.STRtree(shapely.box(lo_b[:, 0], lo_b[:, 1], hi_b[:, 0], hi_b[:, 1]))
        self.n_ring_items = len(sizes) - 1
        self.first = np.concatenate([start[1:], edges])
        self.count = np.concatenate([np.where(small[1:], sizes[1:], 0),
                                     np.ones(len(edges), dtype=np.intp)])

    def edges_of(self, items: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """``(which, edge)``: every edge of each item, and the position of its item."""
        cnt = self.count[items]
        which = np.repeat(np.arange(len(items)), cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        return which, self.first[items][which] + k

    def pairs(self, sizes: NDArray[np.intp],
              start: NDArray[np.intp]) -> tuple[NDArray[np.intp], ...]:
        """``(s, t, a, b)``: each pair of edges whose grown envelopes overlap, once (adjacent
        ones included), and the pairs of holes ``a < b`` whose grown boxes overlap."""
        i, j = self.tree.query(self.tree.geometries)
        i, j = i[i < j], j[i < j]
        boxes = (i < self.n_ring_items) & (j < self.n_ring_items)
        a, b = i[boxes] + 1, j[boxes] + 1
        # Strategy: the edge pairs of two items are their product, numbered in one pass.
        ci, cj = self.count[i], self.count[j]
        cnt = ci * cj
        rep = np.repeat(np.arange(len(i)), cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        s, t = [self.first[i][rep] + k // cj[rep]], [self.first[j][rep] + k % cj[rep]]
        small = sizes <= _SMALL_RING
        small[0] = False
        for n in np.unique(sizes[small]).tolist():
            p, q = np.triu_indices(n, 2)
            p, q = p[q - p < n - 1], q[q - p < n - 1]  # not the closing edge's neighbours
            first = start[small & (sizes == n)][:, None]
            s.append((first + p).ravel())
            t.append((first + q).ravel())
        return np.concatenate(s), np.concatenate(t), a, b


class _Loops:
    """Validated rings laid end to end: the outer ring first (counter-clockwise), then the
    holes (clockwise), each starting at its smallest vertex; with what the checks between
    rings need (the envelope tree of the edges, the pairs of edges of different rings that may
    come within the tolerance) and, for each loop, the input ring it came from."""

    __slots__ = ("P", "sizes", "start", "ring", "nxt", "prv", "tol", "origin", "index", "pad",
                 "near", "overlap")

    def loops(self) -> list[NDArray[np.float64]]:
        return [self.P[a:b] for a, b in zip(self.start.tolist(),
                                            (self.start + self.sizes).tolist(), strict=True)]

    def rotated(self) -> None:
        """Rotate every loop to start at its smallest vertex (x, then y) again."""
        order = np.lexsort((self.P[:, 1], self.P[:, 0], self.ring))
        local = np.arange(len(self.P)) - self.start[self.ring]
        m = (order[self.start] - self.start)[self.ring]
        self.P = self.P[self.start[self.ring] + (m + local) % self.sizes[self.ring]]


def _screened(rings: list[NDArray[np.float64]], origin: list[int] | None = None) -> _Loops:
    """Check every ring and orient it; raise the first ring's error, in input order.

    Strategy: every check of `_check_ring` has a vectorised counterpart over all rings at
    once that flags at least the rings it refuses (with slack); only the flagged rings, few
    or none, are checked one by one, for their message or for the pinches `_split_pinches`
    separates. Edges come near each other only where their envelopes, grown by the largest
    tolerance, overlap: one STRtree query lists those pairs, numpy measures them.
    """
    R = len(rings)
    sizes = np.fromiter(map(len, rings), dtype=np.intp, count=R)
    if (sizes < 3).any():  # a ring that is no ring: the checks in order find it (or before)
        for r in range(R):
            _checked_or_split(rings[r], r)
    P0 = np.concatenate(rings)
    start, ring, nxt, prv = _layout(sizes)
    lo, hi = np.minimum.reduceat(P0, start), np.maximum.reduceat(P0, start)
    ext = (hi - lo).max(axis=1)
    tol = REL_TOL * ext + _ULPS * np.maximum.reduceat(np.abs(P0), start).max(axis=1)
    area = 0.5 * _ring_sums(_cross_terms(P0, ring, nxt, lo), start, sizes)
    flag = (ext < 1 / _MAX_ABS) | (np.abs(area) <= 4 * tol * ext)
    E = P0[nxt] - P0
    short = np.hypot(E[:, 0], E[:, 1]) <= 2 * tol[ring]
    flag |= np.logical_or.reduceat(short, start)
    # All vertices within tol of one line: the principal axes of each ring's vertices.
    scale = np.where(ext > 0, ext, 1.0)
    C = (P0 - (np.add.reduceat(P0, start) / sizes[:, None])[ring]) / scale[ring, None]
    sxx, syy, sxy = (np.add.reduceat(x, start) for x in (C[:, 0] ** 2, C[:, 1] ** 2,
                                                          C[:, 0] * C[:, 1]))
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    off = np.abs(C[:, 1] * np.cos(theta)[ring] - C[:, 0] * np.sin(theta)[ring])
    flag |= np.maximum.reduceat(off, start) * scale <= 2 * tol
    P = _oriented(P0, area, start, ring, sizes)
    pad = float(tol.max())
    A, B = P, P[nxt]
    index = _EdgeIndex(P, sizes, start, ring, nxt, lo, hi, pad)
    s, t, *overlap = index.pairs(sizes, start)
    same = ring[s] == ring[t]
    keep = ~(same & ((nxt[s] == t) | (nxt[t] == s)))
    s, t, same = s[keep], t[keep], same[keep]
    d = _segment_distance(A[s], B[s], A[t], B[t])
    flag[ring[s[same & (d <= 2 * tol[ring[s]])]]] = True
    if origin is None:
        split = {}
        for r in np.flatnonzero(flag).tolist():
            parts = _checked_or_split(rings[r], r)
            if parts is not None:
                split[r] = parts
        if split:
            loops = [p for r in range(R) for p in split.get(r, [rings[r]])]
            return _screened(loops, [r for r in range(R) for _ in split.get(r, [0])])
        origin = list(range(R))
    out = _Loops()
    out.P, out.sizes, out.start, out.ring, out.nxt, out.prv = P, sizes, start, ring, nxt, prv
    out.tol, out.origin, out.index, out.pad = tol, np.asarray(origin), index, pad
    out.overlap = overlap
    near = ~same & (d <= 2 * tol[0])
    out.near = (s[near], t[near])
    return out


def _pair_phrase(L: _Loops, ra: int, rb: int, rings: list[Any], at: str, how: tuple[str, str],
                 tail: str = "") -> InvalidDomainError:
    """The error for loops ``ra < rb`` meeting at ``at``, in the words of the input rings;
    ``how`` is the verb for a hole and the outer ring, and for two holes."""
    oa, ob = int(L.origin[ra]), int(L.origin[rb])
    if oa == ob:  # two loops of one pinched ring: that ring's own error
        return _ring_error(rings[oa], oa)
    if oa == 0:
        return InvalidDomainError(f"hole {ob - 1} {how[0]} the outer ring at {at}{tail}")
    return InvalidDomainError(f"holes {oa - 1} and {ob - 1} {how[1]} at {at}{tail}")


def _contact_error(L: _Loops, rings: list[Any], pairs: set[tuple[int, int]]) -> InvalidDomainError:
    """The error for the first pair of loops (in ``pairs``, or any if none of those meets)
    whose edges come within the tolerance: where, and whether they cross or touch."""
    loops = L.loops()
    segs, owner = _segments(loops)
    a, b = shapely.STRtree(segs).query(segs, predicate="dwithin", distance=float(L.tol[0]))
    keep = owner[a] < owner[b]
    chosen = keep & np.array([(x, y) in pairs for x, y in zip(owner[a], owner[b], strict=True)],
                             dtype=bool).reshape(-1)
    if chosen.any():
        keep = chosen
    if not keep.any():
        ra, rb = min(pairs)
        return _pair_phrase(L, ra, rb, rings, _fmt(loops[rb][0]), ("touches", "touch"))
    a, b = a[keep], b[keep]
    ra, rb = min(zip(owner[a].tolist(), owner[b].tolist(), strict=True))
    sel = (owner[a] == ra) & (owner[b] == rb)
    gaps = shapely.distance(segs[a[sel]], segs[b[sel]])
    k = int(np.argmin(gaps))
    line = shapely.shortest_line(segs[a[sel][k]], segs[b[sel][k]])
    at = _fmt(shapely.get_coordinates(line)[1])
    if gaps[k] > 0:
        at += f" (gap {gaps[k]:.3g} <= tolerance {float(L.tol[0]):.3g})"
    p, q = shapely.Polygon(loops[ra]), shapely.Polygon(loops[rb])
    oa, ob = int(L.origin[ra]), int(L.origin[rb])
    # A shared edge: of a hole and the outer ring (a notch, unless the hole is all of it),
    # or of two holes side by side (not one in the other); neither overlaps.
    side = (shapely.covers(p, q) and not shapely.equals(p, q)) if oa == 0 \
        else shapely.touches(p, q)
    shared = (_shared_stretch(loops[ra], loops[rb], float(L.tol[0]))
              if oa != ob and side else None)
    if shared is not None:
        who = (f"hole {ob - 1} shares an edge with the outer ring" if oa == 0
               else f"holes {oa - 1} and {ob - 1} share an edge")
        fix = ("a hole on the outer ring is a notch in it: cut it out of the outer ring "
               "(shapely: outer.difference(hole))" if oa == 0
               else "merge them into one hole (shapely: union)")
        return InvalidDomainError(f"{who}, {shared}; rings may touch only at isolated "
                                  f"points: {fix}")
    if oa == 0 or oa == ob:
        how = "crosses" if shapely.overlaps(p, q) else "touches"
        return _pair_phrase(L, ra, rb, rings, at, (how, how))
    if shapely.contains(p, q) or shapely.contains(q, p):
        big, small = (oa - 1, ob - 1) if shapely.contains(p, q) else (ob - 1, oa - 1)
        return InvalidDomainError(f"hole {big} contains hole {small} (touching at {at})")
    return _pair_phrase(L, ra, rb, rings, at, ("", "cross" if shapely.overlaps(p, q) else "touch"))


def _shared_stretch(a: Any, b: Any, tol: float) -> str | None:
    """Where two rings share a stretch of boundary longer than ``tol`` ("from (x, y) to
    (x, y)", the longest), else None."""
    common = shapely.intersection(shapely.LinearRing(a), shapely.LinearRing(b))
    parts = [g for g in getattr(common, "geoms", [common])
             if g.geom_type in ("LineString", "LinearRing") and g.length > tol]
    if not parts:
        return None
    line = max(parts, key=lambda g: g.length)
    P = shapely.get_coordinates(line)
    return f"from {_fmt(P[0])} to {_fmt(P[-1])}"


def _separated(L: _Loops, rings: list[Any]) -> NDArray[np.float64] | None:
    """Pull apart the loops that touch at isolated points (`SEPARATION`), in place, or raise
    the error of the first pair of loops that cross, overlap or share an edge, or of contacts
    that cut the domain's interior apart.  Returns the contacts, (c, 3): each moved vertex's
    position before the move and the length of its move (None: no contact)."""
    tol = float(L.tol[0])
    s, t = L.near
    segs = shapely.linestrings(np.stack([L.P, L.P[L.nxt]], axis=1)[np.concatenate([s, t])])
    hit = shapely.distance(segs[: len(s)], segs[len(s):]) <= tol
    s, t = s[hit], t[hit]
    if not len(s):
        return None
    swap = L.ring[s] > L.ring[t]
    s, t = np.where(swap, t, s), np.where(swap, s, t)
    P, nxt, loop = L.P, L.nxt, L.ring
    # Strategy: which ends of each pair of edges lie within tol of the other edge. None: the
    # edges cross; both ends of one edge, or one end of each far apart: they overlap along a
    # stretch; else they touch at one point, a vertex (or two coincident ones).
    ends = np.stack([s, nxt[s], t, nxt[t]], axis=1)
    near = np.stack([_point_segment_distance(P[ends[:, i]], P[ends[:, j]], P[nxt[ends[:, j]]])
                     for i, j in ((0, 2), (1, 2), (2, 0), (3, 0))], axis=1) <= tol
    na, nb = near[:, :2].sum(axis=1), near[:, 2:].sum(axis=1)
    pa = np.where(near[:, 0], ends[:, 0], ends[:, 1])
    pb = np.where(near[:, 2], ends[:, 2], ends[:, 3])
    apart = np.hypot(*(P[pa] - P[pb]).T) > 2 * tol
    bad = (na + nb == 0) | (na == 2) | (nb == 2) | ((na == 1) & (nb == 1) & apart)
    failing = set(zip(loop[s[bad]].tolist(), loop[t[bad]].tolist(), strict=True))
    s, t, na, nb, pa, pb = (x[~bad] for x in (s, t, na, nb, pa, pb))
    before = P.copy()
    V = np.zeros(0, dtype=np.intp)
    if len(s):
        V = np.unique(ends[~bad][near[~bad]])
        P[V] += _separation(before, V, L.prv[V], nxt[V], _diameter(before[: L.sizes[0]]))
        failing |= _recheck(L, V, before, s, t)
    if failing:  # the first pair of rings (in input order) that cannot be separated
        L.P = before
        raise _contact_error(L, rings, failing)
    pv = np.where(na == 1, pa, pb)  # the contact vertex (of the first edge, if both)
    _check_contact_tree(L, rings, s, t, pv, np.where(na + nb == 2, pb, pv), before)
    _check_geos(L, rings, before, s, t)
    contacts = np.column_stack([before[V], np.hypot(*(P[V] - before[V]).T)])
    L.rotated()
    return contacts if len(V) else None


def _check_geos(L: _Loops, rings: list[Any], P: NDArray[np.float64], s: NDArray[np.intp],
                t: NDArray[np.intp]) -> None:
    """The touching rings as given (pinches cut) must make a polygon GEOS calls valid: a
    contact that rounding left a hair across the other ring is a crossing to GEOS, and is
    refused as one, so that an accepted domain is one shapely accepts too."""
    n0 = int(L.sizes[0])
    polygon = shapely.polygons(shapely.linearrings(P[:n0]),
                               holes=shapely.linearrings(P[n0:], indices=L.ring[n0:] - 1))
    reason = shapely.is_valid_reason(polygon)
    if reason == "Valid Geometry":
        return
    m = _POINT_RE.search(reason)
    if m:  # the contacts at the point GEOS names
        at = shapely.points(float(m[1]), float(m[2]))
        segs = shapely.linestrings(np.stack([P[s], P[L.nxt[s]]], axis=1))
        here = shapely.distance(segs, at) <= 2 * float(L.tol[0])
        s, t = (s[here], t[here]) if here.any() else (s, t)
    L.P = P
    raise _contact_error(L, rings, set(zip(L.ring[s].tolist(), L.ring[t].tolist(), strict=True)))


def _diameter(O: NDArray[np.float64]) -> float:
    return float(np.hypot(*np.ptp(O, axis=0)))


def _separation(P: NDArray[np.float64], V: NDArray[np.intp], prv: NDArray[np.intp],
                nxt: NDArray[np.intp], diameter: float) -> NDArray[np.float64]:
    """The moves of the contact vertices V: `SEPARATION` x diameter, or a tenth of the shorter
    edge at the vertex if that is less, along the bisector of its corner into the obstacle it
    bounds (the right of the loops, which have the domain on their left)."""
    E1, E2 = P[V] - P[prv], P[nxt] - P[V]
    l1, l2 = np.hypot(*E1.T), np.hypot(*E2.T)
    t1, t2 = E1 / l1[:, None], E2 / l2[:, None]
    normals = np.stack([t1[:, 1] + t2[:, 1], -t1[:, 0] - t2[:, 0]], axis=1)  # right normals
    bisector = t2 - t1  # splits the corner of angle < pi; it points into the obstacle at a
    bisector *= np.where(_cross(t1, t2) < 0, 1.0, -1.0)[:, None]  # right turn
    # The normals cancel at a hairpin, the bisector at a straight vertex: take the larger.
    n_len, b_len = np.hypot(*normals.T), np.hypot(*bisector.T)
    direction = np.where((n_len >= b_len)[:, None],
                         normals / np.where(n_len > 0, n_len, 1.0)[:, None],
                         bisector / np.where(b_len > 0, b_len, 1.0)[:, None])
    delta = np.minimum(SEPARATION * diameter, 0.1 * np.minimum(l1, l2))
    return delta[:, None] * direction


def _check_contact_tree(L: _Loops, rings: list[Any], s: NDArray[np.intp], t: NDArray[np.intp],
                        pv: NDArray[np.intp], qv: NDArray[np.intp],
                        P: NDArray[np.float64]) -> None:
    """Raise if the contacts close a cycle of rings (ring, point, ring, ..., the first ring):
    the interior would fall apart there, only joined through points, as GEOS says
    ("Interior is disconnected")."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    # Coincident contact vertices (pv, qv) are one contact point; rings and points are the
    # nodes of a graph whose edges say "this ring passes through this point". Where it has
    # more edges than nodes less components, it has a cycle.
    N, R = len(L.P), len(L.sizes)
    _, point = connected_components(sp.coo_matrix((np.ones(len(pv)), (pv, qv)), shape=(N, N)),
                                    directed=False)
    edges = np.unique(np.stack([np.concatenate([L.ring[s], L.ring[t]]),
                                R + np.concatenate([point[pv], point[pv]])], axis=1), axis=0)
    nodes, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    k, _ = connected_components(sp.coo_matrix((np.ones(len(edges)), (inv[:, 0], inv[:, 1])),
                                              shape=(len(nodes),) * 2), directed=False)
    if len(edges) == len(nodes) - k:
        return
    root = list(range(len(nodes)))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for (x, y), (ring_x, pt) in zip(inv.tolist(), edges.tolist(), strict=True):
        if find(x) == find(y):  # this ring closes the cycle at this point
            others = edges[(edges[:, 1] == pt) & (edges[:, 0] != ring_x), 0]
            ra, rb = sorted((ring_x, int(others.min())))
            at = _fmt(P[pv[point[pv] == pt - R][0]])
            raise _pair_phrase(L, ra, rb, rings, at, ("touches", "touch"),
                               ", and the contacts cut the domain's interior apart")
        root[find(x)] = find(y)


def _recheck(L: _Loops, V: NDArray[np.intp], before: NDArray[np.float64],
             s: NDArray[np.intp], t: NDArray[np.intp]) -> set[tuple[int, int]]:
    """After the moves of V, no edge may come within the tolerance of another ring or of a
    non-adjacent edge of its own. The pairs of rings where one does, or whose contact
    (edges s, t) moved a ring into itself, cannot be separated so (a crossing at the
    contact, a feature narrower than the move)."""
    P, nxt, loop = L.P, L.nxt, L.ring
    moved = np.unique(np.concatenate([V, L.prv[V]]))
    grow = L.pad + 2 * float(np.abs(P[V] - before[V]).max())
    A, B = P[moved], P[nxt[moved]]
    lo, hi = np.minimum(A, B) - grow, np.maximum(A, B) + grow
    i, items = L.index.tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
    which, u = L.index.edges_of(items)
    m = moved[i[which]]
    keep = (m != u) & ~((loop[m] == loop[u]) & ((nxt[m] == u) | (nxt[u] == m)))
    m, u = m[keep], u[keep]
    limit = np.where(loop[m] == loop[u], L.tol[loop[m]], L.tol[0])
    close = _segment_distance(P[m], P[nxt[m]], P[u], P[nxt[u]]) <= 2 * limit
    if close.any():
        m, u, limit = m[close], u[close], limit[close]
        segs = shapely.linestrings(np.stack([P, P[nxt]], axis=1))
        close = shapely.distance(segs[m], segs[u]) <= limit
    x, y = loop[m[close]], loop[u[close]]
    # A vertex moved across a part of its own ring thinner than the move may leave it simple
    # but turned inside out (a 4-vertex hole whose far vertex lies within delta): the sign of
    # each loop's area must stay, and its size clear of the tolerance.
    lo = np.minimum.reduceat(P, L.start)
    ext = (np.maximum.reduceat(P, L.start) - lo).max(axis=1)
    area = 0.5 * _ring_sums(_cross_terms(P, loop, nxt, lo), L.start, L.sizes)
    sign = np.where(np.arange(len(area)) == 0, 1.0, -1.0)
    turned = np.flatnonzero(~(sign * area > 4 * L.tol * ext))
    if not close.any() and not len(turned):
        return set()
    out = set(zip(np.minimum(x, y).tolist(), np.maximum(x, y).tolist(), strict=True))
    selfish = set(x[x == y].tolist()) | set(turned.tolist())
    out |= {(a, b) for a, b in zip(loop[s].tolist(), loop[t].tolist(), strict=True)
            if a in selfish or b in selfish}
    return {pair for pair in out if pair[0] != pair[1]}


def _contained(L: _Loops, rings: list[Any]) -> None:
    """Holes that meet no other ring must lie inside the outer ring and outside each other;
    one vertex of each decides."""
    if len(L.sizes) == 1:
        return
    O = shapely.Polygon(L.P[: L.sizes[0]])
    shapely.prepare(O)
    first = L.P[L.start[1:]]
    outside = ~shapely.contains_xy(O, first[:, 0], first[:, 1])
    if outside.any():
        li = 1 + int(np.flatnonzero(outside)[0])
        k = int(L.origin[li])
        if k == 0:  # a pocket of the outer ring outside it: the ring crosses itself
            raise _ring_error(rings[0], 0)
        hole = shapely.Polygon(L.P[L.start[li]:L.start[li] + L.sizes[li]])
        if shapely.contains_xy(hole, *L.P[0]):  # the rings in the wrong order
            raise InvalidDomainError(
                f"hole {k - 1} contains the outer ring: the outer ring comes first (in "
                "GeoJSON and WKT, a polygon's first ring is its exterior)")
        raise InvalidDomainError(f"hole {k - 1} lies outside the outer ring")
    a, b = L.overlap  # only holes whose boxes overlap can nest
    if not len(a):
        return
    need = np.unique(np.concatenate([a, b]))
    sel = np.isin(L.ring, need)
    polygons = shapely.polygons(shapely.linearrings(L.P[sel],
                                                    indices=np.searchsorted(need, L.ring[sel])))
    pa, pb = polygons[np.searchsorted(need, a)], polygons[np.searchsorted(need, b)]
    fa, fb = L.P[L.start[a]], L.P[L.start[b]]
    b_in_a = shapely.intersects_xy(pa, fb[:, 0], fb[:, 1])
    a_in_b = shapely.intersects_xy(pb, fa[:, 0], fa[:, 1])
    nested = sorted([*zip(a[b_in_a].tolist(), b[b_in_a].tolist(), strict=True),
                     *zip(b[a_in_b].tolist(), a[a_in_b].tolist(), strict=True)])
    if nested:
        i, j = nested[0]
        oi, oj = int(L.origin[i]), int(L.origin[j])
        if oi == oj:
            raise _ring_error(rings[oi], oi)
        if oi == 0:
            raise InvalidDomainError(f"hole {oj - 1} lies outside the outer ring")
        raise InvalidDomainError(f"hole {oi - 1} contains hole {oj - 1}")


def _parse_ring(obj: Any, where: str) -> NDArray[np.float64]:
    """`_as_ring` without the check of finiteness (done once for all rings), which a plain
    numeric array takes in about a microsecond; anything else goes to `_as_ring`."""
    try:
        raw = np.asarray(obj)
    except (TypeError, ValueError, OverflowError):
        return _as_ring(obj, where)
    if raw.dtype.kind not in "iuf" or raw.ndim != 2 or raw.shape[1] != 2:
        return _as_ring(obj, where)
    P = raw.astype(np.float64, copy=False)
    closed = len(P) >= 2 and P[-1, 0] == P[0, 0] and P[-1, 1] == P[0, 1]
    return P[:-1] if closed else P


def _validated(outer: Any, holes: Any) -> _Loops:
    """The rings of a domain, checked in the order of `_check_ring` per ring (outer first),
    then between rings; pinches and contacts at isolated points separated."""
    rings = [_parse_ring(outer, "outer ring")]
    try:
        raw = _hole_list(holes)
        for k, hole in enumerate(raw):
            rings.append(_parse_ring(hole, f"hole {k}"))
    except InvalidDomainError:
        _screened(rings)  # an earlier ring's error comes first
        raise
    sizes = np.fromiter(map(len, rings), dtype=np.intp, count=len(rings))
    P = np.concatenate(rings)
    bad = ~(np.abs(P) <= _MAX_ABS).all(axis=1)  # NaN compares False, so it is caught too
    if bad.any():
        k = int(np.searchsorted(np.cumsum(sizes), int(np.flatnonzero(bad)[0]), side="right"))
        if k:
            _screened(rings[:k])
        _as_ring(outer if k == 0 else raw[k - 1], _ring_name(k))
    # Exact repeats of a vertex, as `_as_ring` drops them (the closing vertex went above).
    nxt = _layout(sizes)[2]
    repeat = np.flatnonzero(np.all(P == P[nxt], axis=1))
    if len(repeat):
        ends = np.cumsum(sizes)
        for k in np.unique(np.searchsorted(ends, repeat, side="right")).tolist():
            rings[k] = _drop_repeats(rings[k])
    L = _screened(rings)
    contacts = _separated(L, rings) if len(L.near[0]) else None
    _contained(L, rings)
    if contacts is not None:
        L = _closed(L, contacts)
    return L


#: Where rings touched, the diamond cut from the free space has this half-diagonal, in units
#: of the separating move of the vertices there (rule 3 of the module docstring).
CLOSE_FACTOR = 4.0


def _closed(L: _Loops, contacts: NDArray[np.float64]) -> _Loops:
    """The separated loops with every contact closed (rule 3 of the module docstring): the
    free space minus a diamond of half-diagonal `CLOSE_FACTOR` x the move around each
    contact vertex's original position, which overlaps the obstacles on both sides and so
    joins them there; the rings are read back and checked again."""
    n0 = int(L.sizes[0])
    polygon = shapely.polygons(shapely.linearrings(L.P[:n0]),
                               holes=shapely.linearrings(L.P[n0:], indices=L.ring[n0:] - 1)
                               if len(L.sizes) > 1 else None)
    c, r = _contact_points(contacts, 2 * float(L.tol[0]))
    corners = np.stack([c + np.column_stack([r, 0 * r]), c + np.column_stack([0 * r, r]),
                        c - np.column_stack([r, 0 * r]), c - np.column_stack([0 * r, r])],
                       axis=1)
    diamonds = shapely.polygons(corners)
    # One diamond per contact; they are apart (each reaches at most 0.4 of the edges at its
    # contact), so they make a valid MultiPolygon, but a union settles any that meet (a
    # union of 10,000 took 0.5 s, the difference itself 0.26 s).
    i, j = shapely.STRtree(diamonds).query(diamonds, predicate="intersects")
    cut = shapely.union_all(diamonds) if (i != j).any() else shapely.multipolygons(diamonds)
    free = shapely.difference(polygon, cut)
    parts = sorted(shapely.get_parts(free), key=lambda g: -g.area)
    if not parts or sum(g.area for g in parts[1:]) > 1e-3 * parts[0].area:
        at = _fmt(c[0])
        raise InvalidDomainError(f"the rings touch at {at}, and closing the contacts there "
                                 "cuts the domain apart")
    # (Slivers of the free space cut off between a diamond and the rings are dropped.)
    main = shapely.normalize(parts[0])
    rings = [np.asarray(main.exterior.coords)[:-1]] + [np.asarray(h.coords)[:-1]
                                                      for h in main.interiors]
    return _screened([_merge_close(R) for R in rings], origin=None)


def _contact_points(contacts: NDArray[np.float64], tol: float):
    """The contacts' points, coincident vertices (within ``tol``) as one, and the diamond's
    half-diagonal at each: `CLOSE_FACTOR` x the largest move there."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    c = contacts[:, :2]
    pairs = cKDTree(c).query_pairs(tol, output_type="ndarray")
    n = len(c)
    _, group = connected_components(coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                                               shape=(n, n)), directed=False)
    first = np.unique(group, return_index=True)[1]
    reach = np.zeros(len(first))
    np.maximum.at(reach, group, CLOSE_FACTOR * contacts[:, 2])
    return c[first], reach


def _merge_close(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """A ring from GEOS with every vertex within twice the tolerance of the one kept before it
    dropped (an intersection GEOS computed next to an input vertex)."""
    limit = 2 * _tol(P)
    while len(P) > 3:
        close = np.hypot(*(P - np.roll(P, 1, axis=0)).T) <= limit
        if not close.any():
            break
        close[1:] &= ~close[:-1]  # of a run of close vertices, drop every other one per pass
        P = P[~close]
    return P


def _readonly(P: ArrayLike) -> NDArray[np.float64]:
    P = np.array(P, dtype=np.float64)
    P.flags.writeable = False
    return P


class Domain:
    """An immutable planar polygon with holes, validated and normalised.

    Parameters
    ----------
    outer : (p, 2) array_like of float
        Outer ring, either orientation; a vertex exactly equal to the next (a closing
        vertex, a repeat) is dropped.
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
        self-intersection; if a hole is outside or crossing the outer ring, or touches it
        along an edge; if holes cross, contain each other or touch along an edge; or if
        contacts cut the interior apart. "Touching" means within the scale-relative
        tolerance ``REL_TOL`` times the extent, so the checks hold at any scale.

    Notes
    -----
    Rings that touch at isolated points are accepted and stored pulled apart: an outer ring
    pinched at a point is cut there into the boundary and holes, and at every contact
    between rings each ring vertex there moves by ``SEPARATION`` (1e-6) times the diameter
    (at most a tenth of its shorter edge) along its corner's bisector into its obstacle (the
    hole, or the exterior). So ``outer`` and ``holes`` may differ from the input by those
    moves (and have more holes); the area grows by at most ``delta * |next - previous| / 2``
    per moved vertex. See the module docstring for the rules.

    Validation is vectorised over all rings: measured about 7 us per hole (a square with
    10,000 square holes in 0.07 s, 75,000 in 0.6 s; 0.3-0.4 ms per hole before).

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
        L = _validated(outer, holes)
        n0 = int(L.sizes[0])
        # Holes sorted by their start vertex (x, then y; stable, as sorted() was), laid out
        # in one read-only array of which outer and holes are views.
        order = np.lexsort((L.P[L.start[1:], 1], L.P[L.start[1:], 0]))
        sizes = np.concatenate([L.sizes[:1], L.sizes[1:][order]])
        start, ring, nxt, _ = _layout(sizes)
        src = np.arange(len(L.P))
        src[n0:] += np.repeat(L.start[1:][order] - start[1:], sizes[1:])
        P = L.P[src]
        P.flags.writeable = False
        ends = (start + sizes).tolist()
        O, H = P[:n0], tuple(P[a:b] for a, b in zip(start[1:].tolist(), ends[1:], strict=True))
        shell = shapely.linearrings(O)
        if H:
            polygon = shapely.polygons(shell, holes=shapely.linearrings(P[n0:],
                                                                         indices=ring[n0:] - 1))
        else:
            polygon = shapely.polygons(shell)
        shapely.prepare(polygon)
        # Bit for bit the per-ring _signed_area and np.linalg.norm(...).sum() of each loop.
        lo = np.minimum.reduceat(P, start)
        areas = 0.5 * _ring_sums(_cross_terms(P, ring, nxt, lo), start, sizes)
        area = abs(float(areas[0])) - sum(np.abs(areas[1:]).tolist())
        E = P[nxt] - P
        lengths = _ring_sums(np.sqrt(E[:, 0] * E[:, 0] + E[:, 1] * E[:, 1]), start, sizes)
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

    def near_boundary(self, points: ArrayLike, distance: float) -> NDArray[np.bool_]:
        """Where points lie closer than ``distance`` to the boundary: exactly
        ``boundary_distance(points) < distance``, and much faster for many points.

        Strategy: the boundary sampled at spacing h = distance / 4 (every ring vertex and
        evenly spaced points between) in a KD-tree.  Every boundary point lies within h / 2
        of a sample, so the distance d_s to the nearest sample bounds the exact one,
        ``d_s - h/2 <= d <= d_s`` (up to rounding, allowed for): d_s < distance decides
        near, d_s >= distance + h/2 decides far, and only the points between (a band of
        width h/2 around the threshold) take the exact query of :meth:`boundary_distance`.
        At 400,000 points among 12,000 grid obstacles this is 0.5 s instead of 9 s.

        Parameters
        ----------
        points : (N, 2) array_like of float
        distance : float, finite, >= 0

        Returns
        -------
        near : (N,) ndarray of bool
        """
        P, _ = _as_points(points)
        if not (is_real(distance) and 0 <= distance < np.inf):
            raise ParameterError(f"distance must be a finite number >= 0, got {distance!r}")
        distance = float(distance)
        near = np.zeros(len(P), dtype=bool)
        if distance == 0 or not len(P):
            return near
        A = np.concatenate(self.loops)
        sizes = np.fromiter(map(len, self.loops), dtype=np.intp, count=len(self.loops))
        B = A[_layout(sizes)[2]]
        h = distance / 4
        with np.errstate(all="ignore"):  # a tiny distance: inf samples, the exact query
            fcount = np.ceil(np.linalg.norm(B - A, axis=1) / h)
        if not float(fcount.sum()) <= _NEAR_SAMPLES:  # a long boundary for the distance
            return self.boundary_distance(P) < distance
        count = fcount.astype(np.int64)
        total = int(count.sum())
        seg = np.repeat(np.arange(len(A)), count)
        t = (np.arange(total) - np.repeat(np.cumsum(count) - count, count)) / count[seg]
        S = np.concatenate([A, A[seg] + t[:, None] * (B - A)[seg]])
        from scipy.spatial import cKDTree

        eps = 1e-9 * self.diameter + _ULPS * float(np.abs(self.bounds).max())
        bound = distance + h / 2 + 2 * eps
        d_s, _ = cKDTree(S).query(P, distance_upper_bound=bound)
        near[d_s < distance - eps] = True
        unsure = np.flatnonzero((d_s >= distance - eps) & (d_s < bound))
        if len(unsure):
            near[unsure] = self.boundary_distance(P[unsure]) < distance
        return near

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
        if not (np.abs(P) <= _MAX_ABS).all():  # far beyond any domain (and any rounding)
            return "outside"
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
    def from_shapely(cls, geom: Any, *, component: Any = None, name: str | None = None,
                     source: str | None = None) -> Domain:
        """Domain from a shapely Polygon or MultiPolygon.

        Parameters
        ----------
        geom : shapely.Polygon or shapely.MultiPolygon
        component : None, "largest" or (x, y), optional
            Several parts nest first (:func:`_nested`: a part inside another is an obstacle
            of it, parts side by side are joined); where that leaves several separate free
            areas, which to take (required then): the one of largest area, or the one that
            covers the point. Every part is validated.
        name : str, optional
        source : str, optional
            How messages and warnings name the geometry (a file it was read from); default
            its type.

        Raises
        ------
        InvalidDomainError
            Another geometry type (named), an empty geometry, parts that overlap without
            nesting, several separate free areas without ``component``, a point in none,
            or an invalid part (numbered).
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
        return _pick(parts, component, name, source or geom.geom_type)

    @classmethod
    def from_geojson(
        cls, obj: dict[str, Any] | str, *, component: Any = None, name: str | None = None
    ) -> Domain:
        """Domain from a GeoJSON dict or JSON text.

        A Polygon or MultiPolygon geometry, a Feature holding one, or a FeatureCollection
        of polygonal features (several nest, with ``component`` as in `from_shapely`).
        Altitudes are dropped. Without ``name``, a Feature's string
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
        _warn_if_degrees(parts)
        return _pick(parts, component, name, what)

    @classmethod
    def from_wkt(cls, text: str, *, component: Any = None, name: str | None = None) -> Domain:
        """Domain from WKT text (``POLYGON`` or ``MULTIPOLYGON``); options as in `from_shapely`."""
        if not isinstance(text, str):
            raise InvalidDomainError(f"expected WKT text (str), got {type(text).__name__}")
        if not text.strip():
            raise InvalidDomainError("WKT text is empty")
        # As files circulate: PostGIS's EWKT puts "SRID=4326;" before the geometry (the
        # coordinates are taken as they are), and SQL dumps end a statement with ";".
        text = _EWKT_SRID.sub("", text, count=1).rstrip().removesuffix(";")
        try:
            with np.errstate(all="ignore"):  # NaN coordinates: reported by Domain instead
                geom = shapely.from_wkt(text)
        except shapely.errors.ShapelyError as err:
            raise InvalidDomainError(f"cannot parse WKT {text.strip()[:40]!r}: {err}") from None
        except NotImplementedError:  # shapely has no class for curved types
            kind = text.strip().split("(")[0].strip()[:40]
            raise InvalidDomainError(
                f"WKT type {kind!r} is not supported: curves must be made linear first "
                "(for example ST_CurveToLine, or ogr2ogr -nlt CONVERT_TO_LINEAR)") from None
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
        if p.is_dir():
            raise ModelFileError(f"{p} is a folder, not a map file (use .geojson, .json, .wkt)")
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


#: GeoJSON geometries that would be walls if read: a map's lines are meant as obstacles.
_LINEAR = ("LineString", "MultiLineString")


def _check_other_features(feats: list[Any]) -> None:
    """Refuse a FeatureCollection's line features (walls drawn as lines have no area: read
    as nothing, routes would cross them), and warn of the other features not read
    (points, geometry collections, features without geometry)."""
    kinds = [_geometry_type(f) for f in feats]
    lines = [i for i, k in enumerate(kinds) if k in _LINEAR]
    if lines:
        shown = ", ".join(map(str, lines[:5])) + (", ..." if len(lines) > 5 else "")
        types = ", ".join(sorted({str(kinds[i]) for i in lines}))
        raise InvalidDomainError(
            f"GeoJSON FeatureCollection has {len(lines)} line feature"
            f"{'s' if len(lines) > 1 else ''} ({types}: feature{'s' if len(lines) > 1 else ''} "
            f"{shown}): divroute "
            "reads free space and obstacles as polygons only, so walls drawn as lines would "
            "not block anything; give them as polygons (for example shapely's "
            "line.buffer(half the wall's thickness)), or remove them")
    other = [i for i, k in enumerate(kinds) if k not in _POLYGONAL]
    if other:
        names = ", ".join(sorted({str(kinds[i]) for i in other}))
        warnings.warn(
            f"GeoJSON FeatureCollection: {len(other)} feature{'s' if len(other) > 1 else ''} "
            f"not read ({names}; the first is feature {other[0]}): only polygons make the "
            "domain", DivrouteWarning, stacklevel=4)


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
        _check_other_features(feats)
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


def _warn_if_degrees(parts: list[Any]) -> None:
    """Warn when a GeoJSON domain's coordinates look like longitude and latitude, as RFC 7946
    has them: all within [-180, 180] x [-90, 90], the whole spanning between 1e-5 of a degree
    (a metre) and a degree (about 100 km), lying more than ten times its size from (0, 0),
    where drawings in a local frame of metres start, and written with more than four
    decimals, as degrees are (a drawing's are mostly round).  divroute takes coordinates as
    planar lengths."""
    try:
        P = np.concatenate([np.asarray(outer, dtype=np.float64).reshape(-1, 2)
                            for outer, _ in parts])
    except (TypeError, ValueError, OverflowError):
        return  # the Domain names what is wrong with the rings
    if not len(P) or not np.isfinite(P).all():
        return
    lo, hi = P.min(axis=0), P.max(axis=0)
    size = float((hi - lo).max())
    fine = np.abs(P * 1e4 - np.round(P * 1e4)) > 1e-6  # digits beyond the 4th decimal
    if (abs(lo[0]) <= 180 and abs(hi[0]) <= 180 and abs(lo[1]) <= 90 and abs(hi[1]) <= 90
            and 1e-5 < size < 1 and float(np.abs(P).min(axis=0).max()) > 10 * size
            and fine.mean() > 0.5):
        warnings.warn(
            f"GeoJSON coordinates look like longitude/latitude (x {lo[0]:.6g}..{hi[0]:.6g}, "
            f"y {lo[1]:.6g}..{hi[1]:.6g}), as RFC 7946 has them: divroute takes coordinates "
            "as planar lengths, so paths would be shortest in degrees and lengths given in "
            "them; project the file to metres first (for example geopandas' to_crs, to the "
            "local UTM zone)", DivrouteWarning, stacklevel=3)


def _drop_altitude(ring: Any) -> Any:
    """A GeoJSON ring's positions without their altitude (and any further values): RFC 7946
    allows them, and exported files mix [x, y] and [x, y, z] in one ring."""
    try:
        A = np.asarray(ring, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        if isinstance(ring, (list, tuple)) and all(
                isinstance(p, (list, tuple)) and len(p) >= 2 for p in ring):
            return [p[:2] for p in ring]  # positions of mixed lengths
        return ring  # Domain reports the bad shape (or the int beyond float range)
    return A[:, :2] if A.ndim == 2 and A.shape[1] > 2 else ring


#: Free areas dropped beside the largest are worth a warning from this fraction of its area
#: (pockets of a few cells on a game map are not; a second room is).
DROPPED_WARN = 0.05


def warn_dropped(kept: Any, dropped: Sequence[Any], what: str) -> None:
    """Warn (:class:`DivrouteWarning`) when keeping the largest free area ``kept`` drops
    others of at least `DROPPED_WARN` of its area: how many, how large, where the largest
    is, and how to keep another.  Polygons in, nothing out."""
    if not len(dropped):
        return
    areas = np.asarray(shapely.area(np.asarray(dropped, dtype=object)), dtype=float)
    big = areas >= DROPPED_WARN * float(kept.area)
    if not big.any():
        return
    i = int(np.argmax(areas))
    at = shapely.point_on_surface(dropped[i])
    total = float(kept.area) + float(areas.sum())
    warnings.warn(
        f"{what}: kept the largest of {len(dropped) + 1} separate free areas "
        f"({float(kept.area):.6g} of {total:.6g}, {100 * float(kept.area) / total:.1f} %); "
        f"the largest dropped one ({areas[i]:.6g}) holds {_fmt((at.x, at.y))}: pass "
        "component=(x, y) (--free-point X Y) to keep the area holding that point",
        DivrouteWarning, stacklevel=2)


#: ``component`` of the map readers by default: the largest free area, with a warning
#: (`warn_dropped`) when others of note are dropped; an explicit "largest" keeps it quietly.
LARGEST_NOTED = "largest, noted"


def _pick(parts: Sequence[tuple[Any, Any]], component: Any, name: str | None, what: str) -> Domain:
    """Build the chosen free area: the parts nested (:func:`_nested`), then the only area
    left, the largest, or the one covering a point."""
    point = None
    noted = isinstance(component, str) and component == LARGEST_NOTED
    if noted:
        component = "largest"
    if component is not None and not (isinstance(component, str) and component == "largest"):
        try:
            point = np.asarray(component, dtype=np.float64)
        except (TypeError, ValueError):
            point = np.empty(0)
        if isinstance(component, str) or point.shape != (2,) or not np.isfinite(point).all():
            raise ParameterError(f"component must be None, 'largest' or (x, y), got {component!r}")
    domains = []
    for k, (outer, holes) in enumerate(parts):
        try:
            domains.append(Domain(outer, holes, name=name))
        except InvalidDomainError as err:
            prefix = f"{what} part {k}: " if len(parts) > 1 else ""
            raise InvalidDomainError(f"{prefix}{err}") from None
    if len(domains) > 1:
        domains = _nested(domains, what, name)
    if len(domains) > 1 and component is None:
        raise InvalidDomainError(
            f"{what} makes {len(domains)} separate free areas; pass component='largest' to "
            "take the one of largest area, or component=(x, y) to take the one containing "
            "that point (divroute.build: map_options={'component': ...}; the command line: "
            "--free-point X Y)"
        )
    if point is None:
        kept = max(domains, key=lambda d: d.area)
        if noted:
            warn_dropped(kept._polygon, [d._polygon for d in domains if d is not kept], what)
        return kept
    hits = [d for d in domains if shapely.intersects_xy(d._polygon, *point)]
    if not hits:
        raise InvalidDomainError(f"no part of the {what} contains the point {_fmt(point)}")
    return hits[0]


def _nested(domains: list[Domain], what: str, name: str | None) -> list[Domain]:
    """The free areas that several polygons make, nested by the even-odd rule: a polygon
    inside another is an obstacle of it, one inside that obstacle free again (an island),
    and so on; polygons whose interiors are disjoint are free space side by side, joined
    where they share an edge.

    This is how files with several polygons are drawn: a room and one polygon per obstacle
    (a FeatureCollection), or several rooms.  A polygon that overlaps another without lying
    inside it (or holding it) has no such reading and is refused, naming both; an exact
    repeat of a polygon is dropped.  Returns the connected free areas, largest first.
    """
    polys = [d._polygon for d in domains]
    tree = shapely.STRtree(polys)
    a, b = tree.query(polys, predicate="intersects")
    pair = a < b
    a, b = a[pair], b[pair]
    inner = shapely.relate_pattern(np.asarray(polys, dtype=object)[a],
                                   np.asarray(polys, dtype=object)[b], "T********")
    a, b = a[inner], b[inner]  # interiors meet
    P = np.asarray(polys, dtype=object)
    a_in_b = shapely.covered_by(P[a], P[b])
    b_in_a = shapely.covered_by(P[b], P[a])
    same = a_in_b & b_in_a
    bad = ~a_in_b & ~b_in_a
    if bad.any():
        i, j = int(a[bad][0]), int(b[bad][0])
        raise InvalidDomainError(
            f"{what}: polygons {i} and {j} overlap without one lying inside the other; draw "
            "each obstacle inside its free area (it is then cut out) and free areas side by "
            "side (they are then joined)")
    dropped = np.zeros(len(polys), dtype=bool)
    dropped[b[same]] = True  # a repeat: the first copy stays
    keep = ~dropped[a] & ~dropped[b] & ~same
    depth = np.zeros(len(polys), dtype=np.int64)
    np.add.at(depth, a[keep & a_in_b], 1)
    np.add.at(depth, b[keep & b_in_a], 1)
    alive = np.flatnonzero(~dropped)
    free = None
    for d in range(int(depth[alive].max()), -1, -1):  # D0 - (D1 - (D2 - ...))
        layer = shapely.union_all(P[alive[depth[alive] == d]])
        free = layer if free is None else shapely.difference(layer, free)
    free = shapely.normalize(free)
    parts = [free] if isinstance(free, shapely.Polygon) else list(getattr(free, "geoms", []))
    parts = [g for g in parts if isinstance(g, shapely.Polygon) and not g.is_empty]
    if not parts:
        raise InvalidDomainError(f"{what}: the obstacles cover all of the free area")
    out = []
    for k, g in enumerate(sorted(parts, key=lambda g: -g.area)):
        try:
            out.append(Domain(shapely.get_coordinates(g.exterior),
                              [shapely.get_coordinates(r) for r in g.interiors], name=name))
        except InvalidDomainError as err:
            raise InvalidDomainError(f"{what}, free area {k} after nesting: {err}") from None
    return out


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
        that starts like WKT (a type keyword such as ``POLYGON`` or ``MULTIPOLYGON``, then
        ``(`` or ``EMPTY``) is WKT, one starting with ``{`` or ``[`` GeoJSON text, unless it
        names an existing file; any other string or ``os.PathLike`` is a path
        (:func:`is_geometry_text`).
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
        if is_geometry_text(obj):
            if _is_wkt(obj):
                return Domain.from_wkt(obj, component=component, name=name)
            return Domain.from_geojson(obj, component=component, name=name)
    if isinstance(obj, (str, os.PathLike)):
        return Domain.from_file(obj, component=component, name=name)
    raise InvalidDomainError(
        f"cannot make a Domain from type {type(obj).__name__}; expected a Domain, a shapely "
        "Polygon/MultiPolygon, a GeoJSON dict, WKT or GeoJSON text, or a file path"
    )


__all__ = ["REL_TOL", "SEPARATION", "Domain", "as_domain"]
