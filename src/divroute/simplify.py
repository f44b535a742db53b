"""Douglas-Peucker simplification that never grows the free space.

A plain simplification (shapely's, topology preserving) moves a polygon's boundary both ways
by up to its tolerance: a chord that cuts across an obstacle's convex corner hands a sliver
of the obstacle to the free space, and a path through that sliver enters the obstacle.  On a
grid map simplified by one cell, that put routes up to a cell into occupied pixels, and a
robot radius ``inflate=R`` left less than R of clearance (a QA sweep: 0.113 m for R = 0.15
m on a 5 cm map).

Here the simplification's dropped vertices are put back wherever the simplified free space
would cover them, until none is covered (:func:`restore_covered`): every chord left cuts
across a corner of the free space, never of an obstacle, so the result lies within the
given polygon (up to rounding) and is within the tolerance of it.  A diagonal staircase of
cells becomes the line through its obstacle-side corners.  Where that does not settle, the
exact polygon is kept.

Both the map readers (:mod:`divroute.maps`) and the mesher
(:func:`divroute.mesh.simplified_loops`) simplify this way.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

#: Rounds of :func:`restore_covered` before it gives up (the caller keeps every vertex).
ROUNDS = 32

#: Chords closer than this fraction of the rings' extent to another chord count as meeting
#: it (the domain refuses rings that come within about 1e-10 of it of each other).
TOUCH = 1e-8

#: Vertices within this fraction of the tolerance of the line through their neighbours are
#: dropped after the rounds (the collinear corners of a staircase).
COLLINEAR = 1e-6


def restore_covered(refs: list[NDArray[np.float64]], loops: list[NDArray[np.float64]]
                    ) -> list[NDArray[np.float64]] | None:
    """The simplified rings ``loops`` (each a subset of the vertices of the ring of
    ``refs`` at its position, outer ring first, no closing vertex) with dropped vertices put
    back until the polygon of the rings lies within the polygon of ``refs``: every dropped
    vertex it would cover (inside or on its boundary) is put back, and every vertex skipped
    by a chord that crosses an edge of ``refs`` or meets another chord (not its neighbour)
    too.  None when a simplified vertex is not found in its ring, or when that does not
    settle in :data:`ROUNDS` rounds.

    Measured (a QA sweep, a 100 m square with 1,200 obstacles at k = 20k): the mesher's plain
    simplification let 8-10 % of mesh, descent and graph routes into obstacles, by up to
    8.8 mm; with the vertices put back, none.
    """
    # Strategy: every ring's vertices in one array (ring id per vertex), one mask of the
    # kept ones; a round is one polygon and one vectorised point test, then (when no vertex
    # is covered) one search of the chords against the given edges, then against each other.
    # A chord into an obstacle either covers one of its vertices or crosses one of its
    # edges (an obstacle sliver whose vertices all lie outside, between two chords).
    sizes = np.array([len(R) for R in refs])
    if len(loops) != len(refs) or sizes.min(initial=3) < 3:
        return None
    XY = np.ascontiguousarray(np.concatenate(refs), dtype=np.float64)
    rid = np.repeat(np.arange(len(refs)), sizes)
    mask = _kept_mask(XY, rid, loops)
    if mask is None:
        return None
    starts = np.r_[0, np.cumsum(sizes)[:-1]]
    following = np.arange(len(XY)) + 1
    following[starts + sizes - 1] = starts
    edges = None  # the given edges' search tree, made when first needed
    touch = TOUCH * float(np.ptp(XY, axis=0).max())
    searched = np.zeros(0, np.int64)  # chords (start * len(XY) + end) found crossing none
    for _ in range(ROUNDS):
        if np.bincount(rid[mask], minlength=len(refs)).min() < 3:
            return None
        rings = shapely.linearrings(XY[mask], indices=rid[mask])
        polygon = shapely.Polygon(rings[0], rings[1:])
        shapely.prepare(polygon)
        out = np.flatnonzero(~mask)
        # On the boundary counts: such a vertex may sit on one chord while the next chord
        # cuts the obstacle corner beside it.
        covered = shapely.intersects_xy(polygon, XY[out, 0], XY[out, 1])
        if covered.any():
            mask[out[covered]] = True
            continue
        g, nxt, lines = _chords(XY, rid, mask)
        if edges is None:
            edges = shapely.STRtree(shapely.linestrings(np.stack([XY, XY[following]], axis=1)))
        # Only chords that skip a vertex, each searched once (a given edge crosses none).
        key = g * len(XY) + nxt
        fresh = np.flatnonzero((nxt != following[g]) & ~np.isin(key, searched))
        searched = np.union1d(searched, key[fresh])
        crossing = fresh[np.unique(edges.query(lines[fresh], predicate="crosses")[0])]
        if _unskip(crossing, g, nxt, rid, starts, sizes, mask):
            continue
        # Chords that meet, or come within rounding of each other (of two rings, or of one
        # ring in a narrow passage: a diagonal chord through another ring's corner), are
        # made exact again too; the exact rings keep apart.  Rounding's reach: TOUCH of the
        # rings' extent, above the domain's own tolerance for touching rings.
        i, j = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=touch)
        keep = i < j
        i, j = i[keep], j[keep]
        neighbours = (rid[g[i]] == rid[g[j]]) & ((g[i] == nxt[j]) | (nxt[i] == g[j]))
        meeting = np.unique(np.concatenate([i[~neighbours], j[~neighbours]]))
        if _unskip(meeting, g, nxt, rid, starts, sizes, mask):
            continue
        if polygon.is_valid:
            return [R[m] for R, m in zip(refs, np.split(mask, starts[1:]), strict=True)]
        return None
    return None


def _chords(XY, rid, mask):
    """The simplified rings' chords: start vertices g, end vertices nxt (indices into XY,
    ring by ring, each ring's last chord closing it) and their line strings."""
    g = np.flatnonzero(mask)
    r = rid[g]
    first = np.r_[True, r[1:] != r[:-1]]
    last = np.r_[r[1:] != r[:-1], True]
    nxt = np.roll(g, -1)
    nxt[last] = g[first]
    return g, nxt, shapely.linestrings(np.stack([XY[g], XY[nxt]], axis=1))


def _unskip(chords, g, nxt, rid, starts, sizes, mask) -> bool:
    """Put back every vertex the given chords skip; False when they skip none."""
    done = False
    for c in chords:
        lo, hi = g[c], nxt[c]
        if hi > lo:
            skipped = np.arange(lo + 1, hi)
        else:  # the closing chord: past the ring's end, then from its start
            r = rid[lo]
            skipped = np.r_[np.arange(lo + 1, starts[r] + sizes[r]), np.arange(starts[r], hi)]
        if len(skipped) and not mask[skipped].all():
            mask[skipped] = True
            done = True
    return done


def _kept_mask(XY, rid, loops) -> NDArray[np.bool_] | None:
    """Which vertices of XY (rings ``rid``) the simplified ``loops`` kept, found by ring and
    exact coordinates; None when one is not there."""
    def keys(P, r):
        return np.ascontiguousarray(np.column_stack([r.astype(np.float64), P])
                                    ).view(np.dtype((np.void, 24))).ravel()

    have = keys(XY, rid)
    order = np.argsort(have)
    ranked = have[order]
    L = np.concatenate(loops)
    want = keys(L, np.repeat(np.arange(len(loops)), [len(q) for q in loops]))
    at = np.minimum(np.searchsorted(ranked, want), len(ranked) - 1)
    if not (ranked[at] == want).all():
        return None
    mask = np.zeros(len(XY), dtype=bool)
    mask[order[at]] = True
    return mask


def ring_arrays(polygon: shapely.Polygon) -> list[NDArray[np.float64]]:
    """The polygon's rings (exterior first, then the interiors in order) as (p, 2) arrays
    without the closing vertex."""
    XY, ring_of = shapely.get_coordinates(shapely.get_rings(polygon), return_index=True)
    last = np.r_[ring_of[1:] != ring_of[:-1], True]  # each ring's repeated first vertex
    XY, ring_of = XY[~last], ring_of[~last]
    cuts = np.flatnonzero(np.diff(ring_of)) + 1
    return np.split(XY, cuts)


def simplify_inside(geom: Any, tolerance: float) -> Any:
    """``geom`` (a Polygon or MultiPolygon: free space) simplified by Douglas-Peucker within
    ``tolerance``, with no point outside it (module docstring).  A polygon whose
    simplification would change its rings (a ring lost, an invalid result) or does not
    settle is kept exact."""
    if tolerance <= 0 or geom.is_empty:
        return geom
    if isinstance(geom, shapely.MultiPolygon):
        return shapely.MultiPolygon([_inside(p, tolerance) for p in geom.geoms])
    return _inside(geom, tolerance)


def _ring_dp(poly: shapely.Polygon, tolerance: float):
    """(refs, loops): the polygon's rings (:func:`ring_arrays`) and each simplified by itself
    (GEOS's Douglas-Peucker, vectorised: 12 ms for the 18,000 rings of a 512 x 512 map at
    20 % random obstacles, where the topology-preserving simplification of the polygon took
    9 s); a ring left with fewer than 3 vertices keeps them all."""
    simple = shapely.simplify(shapely.get_rings(poly), tolerance, preserve_topology=False)
    refs = ring_arrays(poly)
    pieces = np.split(shapely.get_coordinates(simple),
                      np.cumsum(shapely.get_num_coordinates(simple))[:-1])
    return refs, [P[:-1] if len(P) >= 4 else R for P, R in zip(pieces, refs, strict=True)]


def plain_kept(geom: Any, tolerance: float) -> int:
    """The coordinates (each ring's closing one included, as shapely counts them) that the
    ring by ring simplification keeps before any vertex is put back: what a plain
    simplification would leave, for comparison with :func:`simplify_inside`'s."""
    polys = geom.geoms if isinstance(geom, shapely.MultiPolygon) else [geom]
    return sum(len(L) + 1 for p in polys for L in _ring_dp(p, tolerance)[1])


def _inside(poly: shapely.Polygon, tolerance: float) -> shapely.Polygon:
    # Strategy: each ring by itself (_ring_dp), then restore_covered, which also makes exact
    # again the chords that cross another ring or chord.
    refs, loops = _ring_dp(poly, tolerance)
    if sum(map(len, loops)) == sum(map(len, refs)):
        return poly  # nothing dropped
    kept = restore_covered(refs, loops)
    if kept is None:
        return poly
    out = shapely.Polygon(kept[0], kept[1:])
    # The vertices put back on a staircase are its obstacle-side corners, on one line: drop
    # those that are collinear (within COLLINEAR of the tolerance, below any rounding that
    # matters), unless that makes the polygon invalid.
    lean = shapely.simplify(out, COLLINEAR * tolerance, preserve_topology=False)
    return lean if (lean.geom_type == "Polygon" and lean.is_valid
                    and len(lean.interiors) == len(out.interiors)) else out


__all__ = ["COLLINEAR", "ROUNDS", "TOUCH", "plain_kept", "restore_covered", "ring_arrays",
           "simplify_inside"]
