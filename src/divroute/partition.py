"""Boundary partition into segments, and the box / tent / Gaussian bases over it.

Rules (deterministic; the paper's sections 4, 5.1 and 8):

* ``"uniform"``: ``n`` segments of equal arclength *per loop*, the loops (outer ring and every
  hole) sharing the ``n`` segments in proportion to their lengths, by largest remainder, with
  at least one segment per loop.  On every loop the first partition point is the loop's start
  vertex, which :class:`~divroute.domain.Domain` fixes as the ring's lexicographically
  smallest vertex (smallest x, then smallest y); the others follow in the ring's orientation
  (counter-clockwise for the outer ring, clockwise for holes).
* ``"edges"``: at least one segment per polygon edge; an edge longer than
  ``max_segment_length`` is split into equal parts shorter than it.  The partition points are
  the polygon's vertices and those split points.  Given ``n`` and no
  ``max_segment_length``, the longest length that yields at least ``n`` segments is used, so
  ``n`` is a lower bound and the count can be larger (one per edge at least).

* ``"clusters"``: at most ``n`` coordinates however many loops there are (maps with
  hundreds or thousands of obstacles).  The outer ring and every *large* hole (perimeter at
  least ``1 / n`` of the whole boundary's) keep segments of their own, split as
  ``"uniform"`` splits loops; the *small* holes are grouped by proximity (k-means of their
  centroids, farthest-point seeded, deterministic), and each group is one coordinate: the
  harmonic measure of all its holes' boundaries together.  With ``n`` at least the number of
  loops this is ``"uniform"``.  See :func:`cluster_partition` for the reasoning.

Segment ``j`` is the half-open arc ``[t_j, t_{j+1})`` along its loop, so every boundary
vertex belongs to exactly one segment and the box coordinates sum to one everywhere.
Segments are numbered loop by loop (outer ring first) and along each loop in order.  Each
segment belongs to one coordinate (:attr:`Partition.coordinate`): its own, except under
``"clusters"``, where the segments of a group of small holes share one, so the coordinates
still sum to one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .mesh import BoundaryLoops, point_at_arclength

if TYPE_CHECKING:
    import scipy.sparse as sp

RULES = ("uniform", "edges", "clusters")
BASES = ("box", "tent", "gaussian")
#: Default width of each basis, in units of the local segment length (see :func:`basis_values`).
DEFAULT_WIDTH = {"box": 1.0, "tent": 1.0, "gaussian": 0.5}


@dataclass(frozen=True)
class Partition:
    """Partition points ``t_1 .. t_n`` along the boundary loops.

    Attributes
    ----------
    loop : (s,) int64, the loop of each point (0 = outer ring); s segments
    arclength : (s,) float64, its arclength position from the loop's start vertex
    points : (s, 2) float64, its position
    loop_lengths : (loops,) float64
    rule : str
    coordinate : (s,) int64 or None, the coordinate of each segment (None: segment j is
        coordinate j, s = n); every coordinate 0..n-1 has at least one segment
    """

    loop: NDArray[np.int64]
    arclength: NDArray[np.float64]
    points: NDArray[np.float64]
    loop_lengths: NDArray[np.float64]
    rule: str
    coordinate: NDArray[np.int64] | None = None

    @property
    def n(self) -> int:
        """The number of coordinates."""
        return len(self.loop) if self.coordinate is None else int(self.coordinate.max()) + 1

    @property
    def n_segments(self) -> int:
        return len(self.loop)

    @property
    def arc_lengths(self) -> NDArray[np.float64]:
        """(s,) arclength of each segment ``[t_j, t_{j+1})``."""
        nxt = self.next_index()
        d = self.arclength[nxt] - self.arclength
        return np.where(d <= 0, d + self.loop_lengths[self.loop], d)

    @property
    def segment_lengths(self) -> NDArray[np.float64]:
        """(n,) the boundary length of each coordinate (the arcs of its segments together):
        the weights of the ``"l2"`` divergence."""
        arcs = self.arc_lengths
        if self.coordinate is None:
            return arcs
        return np.bincount(self.coordinate, weights=arcs, minlength=self.n)

    def merge(self) -> sp.csr_matrix | None:
        """(s, n) 0/1 matrix taking segment data to coordinates, or None when they are the
        same."""
        if self.coordinate is None:
            return None
        import scipy.sparse as sp

        s = self.n_segments
        return sp.csr_matrix((np.ones(s), (np.arange(s), self.coordinate)), shape=(s, self.n))

    def next_index(self) -> NDArray[np.int64]:
        """Index of ``t_{j+1}``, the next point on the same loop (cyclically)."""
        nxt = np.arange(self.n_segments) + 1
        _, first = np.unique(self.loop, return_index=True)
        _, last = np.unique(self.loop[::-1], return_index=True)
        nxt[self.n_segments - 1 - last] = first
        return nxt

    def marks(self, n_loops: int, *, guard: float = 0.0) -> list[NDArray[np.float64]]:
        """Per loop, the arclength positions that the mesh must hold as vertices.

        With ``guard > 0`` a second vertex is placed ``min(guard, seglen / 4)`` before each
        partition point, so that the piecewise-linear boundary data of the box basis jumps
        within that distance of ``t_j`` rather than across a whole mesh edge.
        """
        loop, s = self.loop, self.arclength
        if guard > 0:
            prv = np.empty(self.n_segments, dtype=np.int64)
            prv[self.next_index()] = np.arange(self.n_segments)
            several = np.bincount(loop, minlength=n_loops)[loop] > 1
            g = np.minimum(guard, self.arc_lengths[prv][several] / 4)
            guards = np.mod(s[several] - g, self.loop_lengths[loop[several]])
            loop, s = np.concatenate([loop, loop[several]]), np.concatenate([s, guards])
        order = np.lexsort((s, loop))  # by loop, then by position
        cuts = np.searchsorted(loop[order], np.arange(1, n_loops))
        return np.split(s[order], cuts)

    def segment_of(self, loop_index: int, arclength: NDArray[np.float64]) -> NDArray[np.int64]:
        """Segment index of boundary positions on one loop (half-open arcs)."""
        sel = np.flatnonzero(self.loop == loop_index)
        s = self.arclength[sel]
        pos = np.searchsorted(s, arclength, side="right") - 1
        # Before the first point: the loop's last segment, which wraps around.
        pos = np.where(pos < 0, len(sel) - 1, pos)
        return sel[pos]

    def segments_of(self, loops: NDArray[np.int64],
                    arclength: NDArray[np.float64]) -> NDArray[np.int64]:
        """:meth:`segment_of` of many positions on many loops at once: position i on loop
        ``loops[i]``; the same indices.

        Strategy: the segments' starts and the positions in one sort by (loop, arclength),
        starts before positions on ties (side="right"); a position's segment is the last
        start before it on its loop, or the loop's last segment before the first start.
        One loop at a time cost a scan of every segment per loop: 1 s for 12,000 loops."""
        loops = np.asarray(loops, dtype=np.int64)
        arclength = np.asarray(arclength, dtype=np.float64)
        n_loops = int(max(self.loop.max(initial=-1), loops.max(initial=-1))) + 1
        order = np.lexsort((self.arclength, self.loop))  # each loop's segments, in order
        count = np.bincount(self.loop, minlength=n_loops)
        first = np.cumsum(count) - count
        m, q = len(order), len(loops)
        key_loop = np.concatenate([self.loop[order], loops])
        key_arc = np.concatenate([self.arclength[order], arclength])
        kind = np.r_[np.zeros(m, np.int8), np.ones(q, np.int8)]
        merged = np.lexsort((kind, key_arc, key_loop))
        starts_before = np.cumsum(kind[merged] == 0)
        at = np.empty(q, dtype=np.int64)
        is_q = kind[merged] == 1
        at[merged[is_q] - m] = starts_before[is_q]
        pos = at - first[loops] - 1
        pos = np.where(pos < 0, count[loops] - 1, pos)
        return order[first[loops] + pos]


def _allocate(n: int, lengths: NDArray[np.float64]) -> NDArray[np.int64]:
    """Largest-remainder split of n segments over loops, at least one each."""
    quota = n * lengths / lengths.sum()
    count = np.maximum(1, np.floor(quota).astype(np.int64))
    rem = quota - np.floor(quota)
    while count.sum() < n:
        i = int(np.argmax(np.where(count < quota + 1, rem, -np.inf)))
        count[i] += 1
        rem[i] = -np.inf
    while count.sum() > n:
        # Take back from the loop with the most segments per unit length.
        dens = np.where(count > 1, count / lengths, -np.inf)
        count[int(np.argmax(dens))] -= 1
    return count


def uniform_partition(loops: BoundaryLoops, n: int) -> Partition:
    """``n`` segments equal in arclength on each loop (rule ``"uniform"``)."""
    lengths = loops.lengths
    if n < len(lengths):
        raise ParameterError(
            f"coords must be at least the number of boundary loops ({len(lengths)}: the outer "
            f"ring and {len(lengths) - 1} holes) with partition 'uniform', got {n}; use "
            "partition 'clusters' (or 'auto', the default), which groups small holes"
        )
    counts = _allocate(n, lengths)
    loop, arc, pts = [], [], []
    for li, (P, c) in enumerate(zip(loops.loops, counts)):
        s = lengths[li] * np.arange(c) / c
        loop.append(np.full(c, li))
        arc.append(s)
        pts.append(point_at_arclength(P, s))
    return Partition(
        np.concatenate(loop), np.concatenate(arc), np.concatenate(pts), lengths, "uniform"
    )


#: Most segments a partition may have (each is a coordinate, a column of the k x n table).
MAX_SEGMENTS = 100_000


def _edge_counts(edge_len: NDArray[np.float64], max_len: float) -> NDArray[np.int64]:
    return np.maximum(1, np.ceil(edge_len / max_len * (1 - 1e-12)).astype(np.int64))


def edge_partition(
    loops: BoundaryLoops, n: int | None = None, *, max_segment_length: float | None = None
) -> Partition:
    """At least one segment per polygon edge, long edges split (rule ``"edges"``)."""
    cums = [loops.cumlength(i) for i in range(len(loops.loops))]
    edge_len = np.concatenate([np.diff(c) for c in cums])
    if max_segment_length is None:
        if n is None or _edge_counts(edge_len, np.inf).sum() >= n:
            max_segment_length = np.inf
        else:
            # Strategy: the count is a decreasing step function of the length; bisect for the
            # longest length giving at least n segments.
            lo, hi = edge_len.sum() / (4 * n), edge_len.max()
            for _ in range(100):
                mid = 0.5 * (lo + hi)
                if _edge_counts(edge_len, mid).sum() >= n:
                    lo = mid
                else:
                    hi = mid
            max_segment_length = lo
    elif not max_segment_length > 0:
        raise ParameterError(f"max_segment_length must be > 0, got {max_segment_length}")
    # Counted in floating point before any array of segments exists: a tiny length would
    # allocate them by the billion (1e-9 on the unit disk: the process was killed).
    with np.errstate(over="ignore"):
        estimate = float(np.sum(np.ceil(edge_len / max_segment_length)))
    if not estimate <= MAX_SEGMENTS:
        raise ParameterError(
            f"max_segment_length={max_segment_length:g} would split the boundary (length "
            f"{edge_len.sum():g}) into about {estimate:.3g} segments, more than "
            f"{MAX_SEGMENTS:,} (and each is a coordinate); give a longer length")
    loop, arc, pts = [], [], []
    for li, (P, cum) in enumerate(zip(loops.loops, cums)):
        el = np.diff(cum)
        c = _edge_counts(el, max_segment_length)
        s = np.concatenate([cum[e] + el[e] * np.arange(c[e]) / c[e] for e in range(len(el))])
        loop.append(np.full(len(s), li))
        arc.append(s)
        pts.append(point_at_arclength(P, s))
    return Partition(
        np.concatenate(loop), np.concatenate(arc), np.concatenate(pts), loops.lengths, "edges"
    )


def _centroids(loops: BoundaryLoops, idx: NDArray[np.int64]) -> NDArray[np.float64]:
    """Vertex means of the loops ``idx`` (a point inside or near each small hole)."""
    return np.array([loops.loops[i].mean(axis=0) for i in idx]).reshape(-1, 2)


def proximity_groups(points: NDArray[np.float64], c: int, *, iterations: int = 20
                     ) -> NDArray[np.int64]:
    """Group points (p, 2) into exactly ``c`` non-empty groups of nearby points, 1 <= c <= p:
    k-means (Lloyd) from farthest-point seeds, deterministic (ties to the lower index).  A
    group left empty takes the point farthest from its group's centre.  Returns each
    point's group, numbered by their first point."""
    from scipy.spatial import cKDTree

    P = np.asarray(points, dtype=np.float64)
    p = len(P)
    if not 1 <= c <= p:
        raise ParameterError(f"cannot make {c} groups of {p} points")
    seeds = [0]
    d = np.linalg.norm(P - P[0], axis=1)
    for _ in range(c - 1):
        i = int(np.argmax(d))
        seeds.append(i)
        np.minimum(d, np.linalg.norm(P - P[i], axis=1), out=d)
    centre = P[seeds].copy()
    label = np.zeros(p, np.int64)
    for it in range(iterations):
        dist, new = cKDTree(centre).query(P)
        new = np.asarray(new, np.int64)
        count = np.bincount(new, minlength=c)
        for g in np.flatnonzero(count == 0):  # refill an empty group: the worst-served point
            i = int(np.argmax(dist))
            new[i], dist[i] = g, 0.0
            count = np.bincount(new, minlength=c)
        if it and np.array_equal(new, label):
            break
        label = new
        for axis in range(2):
            centre[:, axis] = np.bincount(label, weights=P[:, axis], minlength=c) / count
    # Number the groups in order of their first point.
    first = np.full(c, p, np.int64)
    np.minimum.at(first, label, np.arange(p))
    rank = np.empty(c, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(c)
    return rank[label]


def cluster_partition(loops: BoundaryLoops, n: int) -> Partition:
    """At most ``n`` coordinates however many loops (rule ``"clusters"``).

    Reasoning.  A coordinate per loop makes n, and with it the k x n coordinate store, the
    distance evaluation and the routing table, grow with the obstacle count (a 192^2 map with
    10 % blocked cells had 2,283).  But the harmonic measure of a small obstacle is
    negligible except near it, so small obstacles add little to telling points apart far
    away, and near an obstacle its neighbours' boundaries see the same directions.  So:

    * the loops that carry much of the boundary (the outer ring, and holes with at least
      ``1 / n`` of the total perimeter) keep arcs of their own, as ``"uniform"`` splits them;
      they get their share of ``n`` by length, at least one each;
    * the small holes are grouped by proximity into the remaining coordinates
      (:func:`proximity_groups` of their vertex means); a group's coordinate is the harmonic
      measure of all its holes together.

    The opposite sharing was measured too: near holes given *different* coordinates (each
    hole taking a coordinate none of its 32 nearest holes has, so that locally every hole
    is told apart as with a coordinate each).  On a 96^2 grid with 20 % blocked cells (601
    loops, n = 100, k = 60k, 60 pairs) it was worse in every figure: mesh taut / A* 1.205
    against 1.076, graph 1.273 against 1.159, 3.6 against 2.7 escapes per route, a graph
    build 4x slower.  Far coordinates mixed into every neighbourhood blur the field's
    direction; grouped ones leave near points sharing a dominant coordinate, which the
    walks' escapes handle (and the graph tells apart sites float32 cannot, by distance:
    :func:`divroute.sitegraph.routing_order`).

    Every boundary vertex still lies on exactly one coordinate's boundary, so the box
    coordinates sum to one, and n >= 3 keeps Theorem 1's setting; the theorem's
    arcs become unions of loops, and the escapes of the walks and the augmentation of the
    routing graph keep arrival guaranteed whatever the field's minima (measured in
    benchmarks/cluttered.py).
    """
    L = loops.lengths
    nl = len(L)
    if n >= nl:
        part = uniform_partition(loops, n)
        return Partition(part.loop, part.arclength, part.points, part.loop_lengths, "clusters")
    if n < 3:
        raise ParameterError(f"coords must be at least 3, got {n}")
    holes = np.arange(1, nl)
    big = holes[L[1:] >= L.sum() / n]
    big = big[np.argsort(-L[big], kind="stable")]
    # The outer ring, the large holes' shares by length, and at least one group: what is
    # left of n after the large loops' shares (the outer ring's at least one arc).
    while True:
        own = np.r_[0, big].astype(np.int64)
        small = np.setdiff1d(holes, big)
        n_own = max(len(own), int(round(n * L[own].sum() / L.sum())))
        n_own = min(n_own, n - 1)
        c = min(n - n_own, len(small))
        n_own = n - c
        if n_own >= len(own):
            break
        big = big[:-1]  # more large holes than coordinates: the smallest of them join groups
    counts = _allocate(n_own, L[own])
    group = proximity_groups(_centroids(loops, small), c)
    # Each own loop its arcs from its start vertex, numbered in loop order; each small hole
    # one segment from its start vertex, its group's coordinate numbered after them.
    per_loop = np.ones(nl, dtype=np.int64)
    per_loop[own] = counts
    loop = np.repeat(np.arange(nl), per_loop)
    first = np.cumsum(per_loop) - per_loop
    arc = np.zeros(len(loop))
    pts = np.array([P[0] for P in loops.loops], dtype=np.float64)[loop]
    coord = np.empty(len(loop), dtype=np.int64)
    coord[first[small]] = n_own + group
    next_own = 0
    for li in np.sort(own).tolist():
        cnt = int(per_loop[li])
        at = first[li] + np.arange(cnt)
        arc[at] = L[li] * np.arange(cnt) / cnt
        pts[at] = point_at_arclength(loops.loops[li], arc[at])
        coord[at] = next_own + np.arange(cnt)
        next_own += cnt
    return Partition(loop, arc, pts, L, "clusters", coord)


def make_partition(
    loops: BoundaryLoops, n: int, rule: str = "uniform", *, max_segment_length: float | None = None
) -> Partition:
    """Dispatch on ``rule`` (``"uniform"``, ``"edges"`` or ``"clusters"``)."""
    if rule == "uniform":
        return uniform_partition(loops, n)
    if rule == "edges":
        return edge_partition(loops, n, max_segment_length=max_segment_length)
    if rule == "clusters":
        return cluster_partition(loops, n)
    raise ParameterError(f"partition must be one of {', '.join(RULES)}, got {rule!r}")


def basis_values(
    partition: Partition,
    loop_vertices,
    loop_arclength,
    basis: str = "box",
    width: float | None = None,
) -> sp.csr_matrix:
    """Boundary data ``b_j`` of every coordinate at every boundary vertex.

    Parameters
    ----------
    partition : Partition
    loop_vertices, loop_arclength : per loop, mesh boundary vertex indices and positions
    basis : {"box", "tent", "gaussian"}
        * box: the indicator of segment j (eq. 5); ``width`` is ignored.
        * tent: a hat centred on the midpoint of segment j, falling to zero ``width`` segments
          away (at the neighbouring midpoints for the default width 1, which is the
          piecewise-linear hat of [JMD*07]).
        * gaussian: ``exp(-d^2 / (2 sigma^2))`` in arclength ``d`` along the loop from the
          midpoint of segment j, with ``sigma = width * (length of segment j)``.
        Tent and Gaussian values are normalised to sum to one at every boundary vertex, so the
        coordinates sum to one everywhere whatever the width.
    width : float, optional
        In units of the local segment length; defaults are :data:`DEFAULT_WIDTH`.

    Returns
    -------
    G : (b, n) csr_matrix, rows in the order of ``np.concatenate(loop_vertices)``
    """
    import scipy.sparse as sp

    if basis not in BASES:
        raise ParameterError(f"basis must be one of {', '.join(BASES)}, got {basis!r}")
    if width is not None and (isinstance(width, bool) or
                              not isinstance(width, (int, float, np.integer, np.floating))):
        raise ParameterError(f"basis width must be a positive number, got {width!r}")
    width = DEFAULT_WIDTH[basis] if width is None else float(width)
    if not (np.isfinite(width) and width > 0):
        raise ParameterError(f"basis width must be a positive number, got {width}")
    n = partition.n_segments
    seglen = partition.arc_lengths
    mid = np.mod(partition.arclength + seglen / 2, partition.loop_lengths[partition.loop])
    rows, cols, vals = [], [], []
    sizes = np.fromiter(map(len, loop_arclength), dtype=np.int64, count=len(loop_arclength))
    all_seg = partition.segments_of(np.repeat(np.arange(len(sizes)), sizes),
                                    np.concatenate(loop_arclength) if len(sizes) else [])
    if basis == "box":
        b = int(sizes.sum())
        G = sp.csr_matrix((np.ones(b), (np.arange(b), all_seg)), shape=(b, n))
        M = partition.merge()
        return G if M is None else (G @ M).tocsr()
    offset = 0
    for li, s in enumerate(loop_arclength):
        nb = len(s)
        r = offset + np.arange(nb)
        offset += nb
        seg = all_seg[r]
        sel = np.flatnonzero(partition.loop == li)
        L = partition.loop_lengths[li]
        # Strategy: dense (boundary vertices of this loop) x (segments of this loop) block.
        d = s[:, None] - mid[sel][None, :]
        d = np.mod(d + L / 2, L) - L / 2
        if len(sel) == 1:
            H = np.ones((nb, 1))
        elif basis == "tent":
            nxt = np.roll(np.arange(len(sel)), -1)
            prv = np.roll(np.arange(len(sel)), 1)
            right = np.mod(mid[sel][nxt] - mid[sel], L)
            left = np.mod(mid[sel] - mid[sel][prv], L)
            scale = np.where(d >= 0, right[None, :], left[None, :]) * width
            H = np.clip(1 - np.abs(d) / scale, 0, None)
        else:
            sigma = width * seglen[sel]
            # A tiny width: (d / sigma)^2 overflows to inf (the value 0), or is 0 / 0 where
            # sigma underflows at d = 0; such a vertex falls back to its own segment below.
            with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
                H = np.exp(-0.5 * (d / sigma[None, :]) ** 2)
            H[~np.isfinite(H)] = 0.0
        tot = H.sum(axis=1, keepdims=True)
        # A vertex beyond every tent (narrow width) falls back to its own segment.
        empty = tot[:, 0] <= 0
        if np.any(empty):
            H[empty] = 0
            H[empty, np.searchsorted(sel, seg[empty])] = 1
            tot = H.sum(axis=1, keepdims=True)
        H = H / tot
        rr, cc = np.nonzero(H > 0)
        rows.append(r[rr])
        cols.append(sel[cc])
        vals.append(H[rr, cc])
    G = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(offset, n)
    )
    M = partition.merge()
    return G if M is None else (G @ M).tocsr()
