"""The discrete routing graph (paper section 7): sites, the edges of their Delaunay
triangulation that lie inside the domain, and the augmentation until greedy routing on
``d_f`` reaches every target (Definitions 3 and 4).

Rules, each deliberate:

* **Sites** are interior mesh vertices: farthest-point sampling (even coverage; the default)
  among the vertices at least a quarter of the site spacing ``sqrt(area / m)`` from the
  boundary, started at the vertex nearest the domain's centroid; or seeded random vertices;
  or user points, which get their coordinates by barycentric interpolation.
* **Coordinates of sites** are rounded to float32 once, and every distance between sites is
  computed in float64 from those values.  The compact routing table stores exactly these
  float32 numbers, so a robot that loads it makes bit-for-bit the decisions verified here.
* **Initial graph**: by default the dual of the sites' *geodesic* Voronoi diagram on the dense
  mesh (:func:`divroute.graphroute.voronoi_edges`): one multi-source Dijkstra from all
  sites, and two sites are neighbours where their regions meet, joined by the mesh path
  through the cheapest crossing, pulled taut (:mod:`divroute.taut`; straight where the sites
  see each other).  It is the geodesic Delaunay graph: in a convex region it is the Delaunay
  triangulation; among many obstacles it still joins every site to its neighbours around
  them, where the straight Delaunay edges that stay inside the domain (the paper's initial
  graph, ``initial="delaunay"``) leave most sites of a cluttered map with few neighbours
  (225 of them on a StarCraft map with 142 obstacles and m = 200).
* **Ties** in ``d_f`` are broken by Euclidean distance (:func:`routing_order`): every
  decision compares rows of the matrix ``R``, whose row t orders the sites by ``d_f(t, .)``,
  then by their distance to site t, then by index.  Deep in a maze or a pocket of clutter
  the harmonic measures of far boundaries fall below float32's range, and sites there share
  the very same coordinates: ``d_f = 0`` between them and equal values to every other site.
  Greedy routing on ``d_f`` alone cannot move between such sites; the tie-break lets it, as
  the mesh walk's plateaus do (:mod:`divroute.descent`), and keeps every strict inequality of
  ``d_f``, so a graph verified on ``d_f`` alone (older files) stays verified.
* **Augmentation** (Definition 4): for every site s and every target t != s there must be a
  neighbour r of s with ``R[t, r] < R[t, s]`` (``d_f(t, r) < d_f(t, s)`` where they
  differ).  For each s, candidate sites are tried in order of increasing Euclidean
  distance, and a candidate is added when it mends at least one violating target.  A
  candidate whose straight segment leaves the domain is skipped; when no straight
  candidate mends the remaining violations, the violating target itself is joined
  by its **geodesic**: the shortest path between the two sites in the dense mesh graph, a
  polyline inside the domain, pulled taut.  The geodesics are found together, one search per
  site that needs them, never one per edge: on the Voronoi graph, the shortest path through
  it (its edges are mesh paths, so the joined polyline is inside), pulled taut; on the
  Delaunay graph, a bounded Dijkstra on the mesh.  Either way every edge the robot
  follows lies in the domain, and since ``R[t, t] = 0 < R[t, s]`` the property holds
  when the loop ends.
* **Stats** (``graph.stats``): ``initial_graph`` ("voronoi" or "delaunay"),
  ``delaunay_edges`` (the initial graph's edges), ``augmented_edges``, ``geodesic_edges``,
  ``max_degree``, ``tied_rows`` (the targets whose row of d_f has a tie), and the seconds
  of each stage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ._jit import HAVE_NUMBA, njit
from ._validate import as_points, point_text
from .divergence import (
    Divergence,
    affine_transform,
    affine_weights,
    naive_distance,
    termwise_distance,
)
from .errors import NoPathError, OutsideDomainError, ParameterError

if TYPE_CHECKING:
    import scipy.sparse as sp

SITE_METHODS = ("fps", "random")
#: The initial graphs the augmentation starts from (see the module docstring).
INITIAL_GRAPHS = ("voronoi", "delaunay")


# --------------------------------------------------------------------------- sites

def farthest_point_sites(mesh, domain, m: int) -> NDArray[np.int64]:
    """m interior vertices spread evenly (farthest-point sampling, deterministic)."""
    V = mesh.vertices
    cand = np.flatnonzero(~mesh.is_boundary)
    spacing = np.sqrt(domain.area / m)
    far = ~domain.near_boundary(V[cand], 0.25 * spacing)
    if far.sum() >= m:
        cand = cand[far]
    if len(cand) < m:
        raise ParameterError(f"sites: {m} sites need at least {m} interior mesh vertices, the "
                             f"mesh has {len(cand)}")
    P = V[cand]
    c = np.asarray(domain.to_shapely().centroid.coords)[0]
    first = int(np.argmin(np.linalg.norm(P - c, axis=1)))
    chosen = np.empty(m, dtype=np.int64)
    chosen[0] = first
    dmin = np.linalg.norm(P - P[first], axis=1)
    # Strategy: the new site is the farthest point, at distance r = dmin[nxt] from the others;
    # only points within r of it can get closer, so a KD-tree ball of radius r bounds each
    # update. Balls shrink as sites fill the domain: ~k/m points each instead of k, with
    # exactly the values (hence the sites) of the update over all points.
    from scipy.spatial import cKDTree

    tree = cKDTree(P)
    for i in range(1, m):
        nxt = int(np.argmax(dmin))
        chosen[i] = nxt
        near = np.asarray(tree.query_ball_point(P[nxt], r=float(dmin[nxt])), dtype=np.int64)
        dmin[near] = np.minimum(dmin[near], np.linalg.norm(P[near] - P[nxt], axis=1))
    return cand[chosen]


def random_sites(mesh, m: int, seed: int = 0) -> NDArray[np.int64]:
    cand = np.flatnonzero(~mesh.is_boundary)
    if len(cand) < m:
        raise ParameterError(f"sites: {m} sites need at least {m} interior mesh vertices, the "
                             f"mesh has {len(cand)}")
    return np.sort(np.random.default_rng(seed).choice(cand, size=m, replace=False))


# --------------------------------------------------------------------------- the graph

@dataclass
class SiteGraph:
    """A greedy routing graph on m sites.

    Attributes
    ----------
    points : (m, 2) site positions
    coords : (m, n) float32 coordinates (with ``points``, the values every decision uses)
    D : (m, m) float64, ``D[t, s] = d_f(t, s)`` (target first, eq. 7)
    R : (m, m) float64, the order every routing decision compares (:func:`routing_order`:
        ``D`` with its ties broken), made from ``D`` and ``points``
    indptr, indices : CSR adjacency (symmetric)
    edge_index : per CSR entry, the index of its undirected edge in ``edges``
    edges : (e, 2) site pairs, smaller first
    augmented : (e,) bool, added by augmentation (not Delaunay)
    polylines : list of (p_i, 2) arrays, the path each edge follows (2 points if straight)
    divergence : Divergence
    stats : dict of timings and counts
    segment_lengths : (n,) or None, the partition's segment lengths that ``D`` was computed
        with (they weigh ``"l2"``; None: equal weights)
    catchment : :class:`divroute.graphroute.Catchment` or None, every mesh vertex's site
        along the mesh graph (how graph routes enter and leave it), made on first use
    """

    points: NDArray[np.float64]
    coords: NDArray[np.float32]
    D: NDArray[np.float64]
    edges: NDArray[np.int64]
    augmented: NDArray[np.bool_]
    polylines: list
    divergence: Divergence
    vertices: NDArray[np.int64] | None = None
    stats: dict = field(default_factory=dict)
    segment_lengths: NDArray[np.float64] | None = None
    catchment: object | None = None
    R: NDArray[np.float64] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self._build_csr()
        if self.R is None:
            self.R = routing_order(self.D, self.points)

    def __getstate__(self) -> dict:
        # R is made from D and the points (milliseconds): not shipped to other processes.
        state = dict(self.__dict__)
        state["R"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.__dict__.get("R") is None:  # also a graph pickled before R existed
            self.R = routing_order(self.D, self.points)

    def _build_csr(self) -> None:
        self.indptr, self.indices, self.edge_index = edge_csr(self.edges, len(self.points))

    @property
    def m(self) -> int:
        return len(self.points)

    def neighbours(self, s: int) -> NDArray[np.int64]:
        return self.indices[self.indptr[s]:self.indptr[s + 1]]

    @property
    def degree(self) -> NDArray[np.int64]:
        """Each site's number of neighbours (cached with the CSR it is read from)."""
        hit = self.__dict__.get("_degree")
        if hit is None or hit[0] is not self.indptr:
            hit = self.__dict__["_degree"] = (self.indptr, np.diff(self.indptr))
        return hit[1]

    def adjacency(self) -> sp.csr_matrix:
        """(m, m) CSR matrix of edge lengths (the polylines' lengths)."""
        import scipy.sparse as sp

        lengths = np.array([_polyline_length(p) for p in self.polylines])
        return sp.csr_matrix((lengths[self.edge_index], self.indices, self.indptr),
                             shape=(self.m, self.m))

    def edge_polyline(self, a: int, b: int) -> NDArray[np.float64]:
        """The polyline of edge ab, oriented from a to b."""
        nb = self.neighbours(a)
        pos = np.searchsorted(nb, b)
        if pos >= len(nb) or nb[pos] != b:
            raise ParameterError(f"sites {a} and {b} are not joined")
        e = int(self.edge_index[self.indptr[a] + pos])
        P = self.polylines[e]
        return P if self.edges[e, 0] == a else P[::-1]

    # -- the property ---------------------------------------------------------------------
    def violations(self) -> NDArray[np.int64]:
        """All ordered pairs (s, t), t != s, where no neighbour of s is closer to t than s:
        property (7) fails there (in the order ``R``).  Vectorised over t for each s."""
        bad = []
        D = self.R
        for s in range(self.m):
            nb = self.neighbours(s)
            best = D[:, nb].min(axis=1) if len(nb) else np.full(self.m, np.inf)
            v = np.flatnonzero(best >= D[:, s])
            v = v[v != s]
            if len(v):
                bad.append(np.stack([np.full(len(v), s), v], axis=1))
        return np.concatenate(bad) if bad else np.zeros((0, 2), dtype=np.int64)

    def next_hops(self, t: int) -> NDArray[np.int64]:
        """The routing tree of target t (Fig. 9): every site's greedy next hop (-1 at t)."""
        Dt = self.R[t]
        vals = Dt[self.indices]
        # Strategy: segment-wise argmin over the CSR rows.
        m = self.m
        rows = np.repeat(np.arange(m), self.degree)
        order = np.lexsort((vals, rows))
        first = self.indptr[:-1]
        has = self.degree > 0
        nxt = np.full(m, -1, dtype=np.int64)
        nxt[has] = self.indices[order[first[has]]]
        ok = Dt[np.maximum(nxt, 0)] < Dt
        nxt[~ok | ~has] = -1
        nxt[t] = -1
        return nxt

    def greedy_route(self, s: int, t: int) -> NDArray[np.int64]:
        """Sites visited from s to t: always to the neighbour closest to t in d_f (ties
        broken as :func:`routing_order` breaks them), with no priority queue and no visited
        set.  Raises NoPathError if a site has no closer neighbour (impossible once the
        graph is greedy)."""
        return _route(self.indptr, self.indices, self.R, int(s), int(t))

    def __repr__(self) -> str:
        return (f"SiteGraph(m={self.m}, edges={len(self.edges)}, augmented="
                f"{int(self.augmented.sum())}, max degree={int(self.degree.max(initial=0))})")


def edge_csr(edges, m: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """``(indptr, indices, edge_index)``: the symmetric CSR adjacency of undirected edges
    (e, 2) on m nodes, neighbours sorted, and per entry the index of its edge."""
    E = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    rows = np.r_[E[:, 0], E[:, 1]]
    cols = np.r_[E[:, 1], E[:, 0]]
    eid = np.r_[np.arange(len(E)), np.arange(len(E))]
    order = np.lexsort((cols, rows))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=m))]).astype(np.int64)
    return indptr, cols[order].astype(np.int64), eid[order].astype(np.int64)


def routing_order(D, points) -> NDArray[np.float64]:
    """The matrix every greedy decision compares: row t orders the sites by ``d_f(t, .)``
    (``D[t]``), equal values by their squared Euclidean distance to site t, and then by
    index, with site t itself first.

    A row whose values are all distinct (the diagonal's 0 included) is ``D[t]`` itself, bit
    for bit; a row with a tie is replaced by the ranks 0 .. m-1 of that order
    (:func:`order_row`).  Either way every strict inequality of the row holds in its order,
    no two sites compare equal, and only site t has 0.  Ranks compare within a row only,
    which is all greedy routing and the augmentation do.  The distances are plain IEEE
    products and sums (no ``hypot``, whose last bit depends on the maths library), so a
    routing table decides the same way on any machine.  Cost at m = 400: one sort per row
    (about 2 ms in all), and a lexicographic sort for each row with a tie (0.3-0.5 s in all
    at m = 2000 when every row has one)."""
    return _routing_order(D, points)[0]


def _routing_order(D, points):
    """(:func:`routing_order`, the number of rows with a tie)."""
    D = np.asarray(D, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64)
    S = np.sort(D, axis=1)
    tied = np.flatnonzero((S[:, 1:] == S[:, :-1]).any(axis=1))
    if not len(tied):  # the common case: D itself (read-only, like every graph array)
        return D, 0
    R = D.copy()
    for t in tied.tolist():
        R[t] = _ranks(D[t], P, t)
    return R, len(tied)


def order_row(d, points, t: int) -> NDArray[np.float64]:
    """Row t of :func:`routing_order` from the row ``d = d_f(t, .)`` alone (how the routing
    table decides without the m x m matrix): the same bits as the matrix's row."""
    d = np.asarray(d, dtype=np.float64)
    S = np.sort(d)
    if not (S[1:] == S[:-1]).any():
        return d
    return _ranks(d, np.asarray(points, dtype=np.float64), int(t))


def _ranks(d, P, t):
    dx, dy = P[:, 0] - P[t, 0], P[:, 1] - P[t, 1]
    e2 = dx * dx + dy * dy
    m = len(d)
    others = np.ones(m, np.int8)
    others[t] = 0
    order = np.lexsort((np.arange(m), e2, d, others))
    r = np.empty(m)
    r[order] = np.arange(m, dtype=np.float64)
    return r


#: Site distances below this are recomputed term by term (see :func:`site_distances`).
REFINE_BELOW = 1e-9


class SiteDistances:
    """Rows ``d_f(t, .)`` of the site distance matrix, one target at a time (m x n work).

    The routing graph's matrix (:func:`site_distances`) is made of these rows, and a routing
    table computes the row of its current target with the same object, so both hold the
    same bits: a robot makes exactly the decisions that :func:`divroute.routing.check_greedy`
    verified, without the m x m matrix.

    Parameters
    ----------
    div : Divergence
    coords : (m, n) site coordinates, rounded to float32
    segment_lengths : (n,) optional, the partition's segment lengths (``"l2"`` weighs by them
        as the mesh methods do)

    Notes
    -----
    The float32 values are cast to float64 and renormalised to sum to one: float32 rounding
    leaves row sums off by ~1e-8, and KL between vectors whose sums differ can come out
    negative (-1.6e-8 was seen between two nearby sites).  A built-in divergence is affine in
    a transform of the coordinates (:func:`divroute.divergence.affine_transform`), so a row is
    ``a + r + sum_j w_j T[:, j]``, summed over j in order by :func:`_add_columns` (one
    rounding per product and per sum, no reassociation, no BLAS: the bits do not depend on
    the BLAS library, its threads or the memory layout).  A target with a zero coordinate,
    or a custom f, takes the elementwise formula.
    Entries below :data:`REFINE_BELOW` are recomputed from non-negative terms, rounding
    residues below zero are set to 0 and the diagonal is exactly 0.
    """

    def __init__(self, div: Divergence, coords, segment_lengths=None) -> None:
        C = np.asarray(coords, dtype=np.float32).astype(np.float64)
        C /= C.sum(axis=1, keepdims=True)
        self.div = div
        self.C = C
        self.segment_lengths = (None if segment_lengths is None
                                else np.asarray(segment_lengths, dtype=np.float64))
        self._TT = self._r = None
        # The affine form needs the target's coordinates all > 0 (its weights take logs and
        # reciprocals); targets with a zero take the elementwise formula.
        self._affine = np.zeros(len(C), bool)
        if div.transform is not None:
            T, r = affine_transform(div, C, self.segment_lengths)
            self._TT = np.ascontiguousarray(T.T)  # (n, m): column j is contiguous
            self._r = r
            self._affine = (C > 0).all(axis=1)

    @property
    def m(self) -> int:
        return len(self.C)

    def row(self, t: int) -> NDArray[np.float64]:
        """``d_f(t, s)`` for every site s, (m,) float64."""
        y = self.C[t]
        if not self._affine[t]:
            d = naive_distance(self.div, y, self.C, self.segment_lengths)
        else:
            a, w = affine_weights(self.div, y, self.segment_lengths)
            d = np.full(self.m, a) if self._r is None else a + self._r
            _add_columns(self._TT, np.ascontiguousarray(w, dtype=np.float64), d)
        # Strategy: the affine form subtracts terms of size ~1 and loses everything below
        # ~1e-16; two sites whose coordinates differ only in components of 1e-25 (neighbours
        # in a long corridor, far from every other segment) then come out at 0 or -1e-16.
        # Entries below REFINE_BELOW are recomputed from non-negative terms, which keeps them.
        d[t] = np.inf
        cols = np.flatnonzero(d < REFINE_BELOW)
        if len(cols):
            d[cols] = termwise_distance(self.div, y, self.C[cols], self.segment_lengths)
        np.maximum(d, 0.0, out=d)
        d[t] = 0.0
        return d

    def matrix(self) -> NDArray[np.float64]:
        """The (m, m) matrix ``D[t, s] = d_f(t, s)``, row by row (compiled: 0.03 s at
        m = 2000, n = 60, where the same sums in numpy, column by column over all rows,
        measured 0.47 s)."""
        D = np.empty((self.m, self.m))
        for t in range(self.m):
            D[t] = self.row(t)
        return D


def site_distances(div: Divergence, coords, segment_lengths=None) -> NDArray[np.float64]:
    """``D[t, s] = d_f(t, s)`` between sites, from their float32 coordinates: the rows of
    :class:`SiteDistances` (see there for the rules), bit for bit.

    Strategy: the affine rows' sums are made all at once, each row summed as
    :func:`_add_columns` sums it (the same bits), not by one call per row: where the file
    is read on a second thread (:func:`divroute.load`), each call a thread makes without
    the GIL may wait up to the 5 ms switch interval to take it back.  Up to
    :data:`NUMPY_SUMS` products they are n numpy operations over all rows (at m = 400,
    n = 30: 5 ms, and no compiled code, which the reading thread would have to wait for
    while numba sets itself up), beyond that one compiled call (:func:`_add_rows`; numpy's
    passes over the whole matrix took 0.47 s at m = 2000, n = 60, compiled 0.03 s)."""
    sd = SiteDistances(div, coords, segment_lengths)
    D = np.empty((sd.m, sd.m))
    rows = np.flatnonzero(sd._affine)
    for t in np.flatnonzero(~sd._affine).tolist():
        D[t] = sd.row(t)
    if len(rows):
        W = np.empty((len(rows), sd.C.shape[1]))
        for q, t in enumerate(rows.tolist()):
            a, W[q] = affine_weights(div, sd.C[t], sd.segment_lengths)
            D[t] = a if sd._r is None else a + sd._r
        if sd._TT.size * len(rows) <= NUMPY_SUMS:
            _add_rows_numpy(sd._TT, W, rows, D)
        else:
            _add_rows(sd._TT, W, rows, D)
        # The rest of SiteDistances.row, for these rows.
        D[rows, rows] = np.inf
        low = D[rows] < REFINE_BELOW
        for q in np.flatnonzero(low.any(axis=1)).tolist():
            t, cols = rows[q], np.flatnonzero(low[q])
            D[t, cols] = termwise_distance(div, sd.C[t], sd.C[cols], sd.segment_lengths)
        np.maximum(D, 0.0, out=D)  # the other rows are >= 0 already
        D[rows, rows] = 0.0
    return D


def _add_columns_plain(TT, w, out):
    """``out += sum_j w[j] TT[j]``, j in order: the reference of the compiled kernel."""
    for j in range(len(w)):
        out += TT[j] * w[j]


@njit
def _add_columns(TT, w, out):
    """``out[i] += TT[j, i] * w[j]`` for j in order: vectorised over i, never reassociated
    (numba without fastmath), so bit-for-bit :func:`_add_columns_plain`."""
    n, m = TT.shape
    for j in range(n):
        wj = w[j]
        for i in range(m):
            out[i] += TT[j, i] * wj


#: The most products (rows x sites x coordinates) that :func:`site_distances` sums in numpy.
NUMPY_SUMS = 1 << 23


def _add_rows_numpy(TT, W, rows, out):
    """:func:`_add_rows` by one numpy product and sum per coordinate j, over all rows."""
    every = len(rows) == len(out) and np.array_equal(rows, np.arange(len(out)))
    S = out if every else out[rows]
    term = np.empty_like(S)
    for j in range(len(TT)):
        np.multiply(W[:, j, None], TT[j], out=term)
        S += term
    if not every:
        out[rows] = S


def _add_rows_plain(TT, W, rows, out):
    """:func:`_add_columns_plain` of each ``W[q]`` into ``out[rows[q]]``: the reference of
    the compiled kernel."""
    for q, t in enumerate(rows):
        _add_columns_plain(TT, W[q], out[t])


@njit
def _add_rows(TT, W, rows, out):
    """``out[rows[q], i] += TT[j, i] * W[q, j]`` for j in order: :func:`_add_columns` of
    each row, so bit-for-bit :func:`_add_rows_plain`."""
    n, m = TT.shape
    for q in range(len(rows)):
        t = rows[q]
        for j in range(n):
            wj = W[q, j]
            for i in range(m):
                out[t, i] += TT[j, i] * wj


if not HAVE_NUMBA:  # pragma: no cover - the plain loop is as exact and nearly as fast
    _add_columns = _add_columns_plain  # noqa: F811
    _add_rows = _add_rows_plain  # noqa: F811


def length_graph(m: int, edges, polylines) -> sp.csr_matrix:
    """The symmetric (m, m) CSR matrix of a graph whose edges (e, 2) follow ``polylines``,
    weighted by the polylines' lengths (at least the smallest normal float: csgraph drops
    explicit zeros)."""
    import scipy.sparse as sp

    E = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    w = np.maximum([_polyline_length(q) for q in polylines], np.finfo(np.float64).tiny)
    return sp.csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                         shape=(m, m))


def _polyline_length(P) -> float:
    P = np.asarray(P, dtype=np.float64)
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum()) if len(P) > 1 else 0.0


def _route(indptr, indices, D, s, t):
    path = [s]
    cur = s
    Dt = D[t]
    limit = len(Dt)
    while cur != t:
        nb = indices[indptr[cur]:indptr[cur + 1]]
        if len(nb) == 0:
            raise NoPathError(f"site {cur} has no neighbours")
        j = nb[int(np.argmin(Dt[nb]))]
        if not Dt[j] < Dt[cur]:
            raise NoPathError(f"greedy routing is stuck at site {cur} on the way to site {t}")
        path.append(int(j))
        cur = int(j)
        if len(path) > limit:  # pragma: no cover - d_f strictly decreases
            raise NoPathError("greedy routing did not terminate")
    return np.asarray(path, dtype=np.int64)


def delaunay_edges(points: NDArray[np.float64], inside) -> NDArray[np.int64]:
    """Edges of the Delaunay triangulation of the points whose segment lies in the domain."""
    from scipy.spatial import Delaunay

    if len(points) == 2:
        E = np.array([[0, 1]])
    elif len(points) == 3:  # Qhull (joggled) needs 4 points: the triangle, or the path
        a, b, c = np.asarray(points, dtype=np.float64)
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        scale = float(np.ptp(points, axis=0).max())
        if abs(cross) > 1e-12 * scale * scale:
            E = np.array([[0, 1], [0, 2], [1, 2]])
        else:  # collinear: consecutive along the line
            order = np.argsort((np.asarray(points) - a) @ (c - a if np.any(c != a) else b - a))
            E = np.sort(np.array([[order[0], order[1]], [order[1], order[2]]]), axis=1)
    else:
        # Qhull's joggle is relative to the coordinates' magnitude: far from the origin (offset
        # 1e8 or more) it fails, so triangulate the points moved to the unit box.
        lo = points.min(axis=0)
        tri = Delaunay((points - lo) / max(float(np.ptp(points, axis=0).max()), 1e-300),
                       qhull_options="QJ")
        F = tri.simplices
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        E.sort(axis=1)
        E = np.unique(E, axis=0)
    keep = inside(points[E[:, 0]], points[E[:, 1]])
    return E[keep]


def build_site_graph(points, coords, div: Divergence, *, inside, geodesics,
                     initial=None, vertices=None, progress=None,
                     segment_lengths=None) -> SiteGraph:
    """Initial graph plus augmentation (module docstring rules).

    Parameters
    ----------
    points : (m, 2) site positions
    coords : (m, n) coordinates (rounded to float32 here)
    div : the divergence
    inside : callable(P, Q) -> bool array, whether segments P[i]Q[i] lie in the domain
    geodesics : callable(pairs) -> list of (p, 2) polylines inside the domain, one from site
        a to site b for each (a, b) in ``pairs`` (the geodesic augmenting edges, all at once)
    initial : (edges (e, 2), polylines) of the initial graph, or None for the Delaunay
        edges of the sites whose straight segment lies inside (:func:`delaunay_edges`)
    segment_lengths : (n,) optional, the partition's segment lengths (weights of ``"l2"``)

    Sites whose float32 coordinates are the same (``d_f = 0`` between them: deep in a maze
    or a pocket of clutter the harmonic measures of far boundaries fall below float32's
    range) are kept: the order :func:`routing_order` tells them apart by distance.
    """
    points = np.asarray(points, dtype=np.float64)
    m = len(points)
    C32 = np.asarray(coords, dtype=np.float32)
    if segment_lengths is not None:
        segment_lengths = np.asarray(segment_lengths, dtype=np.float64)
    t0 = time.perf_counter()
    D = site_distances(div, C32, segment_lengths)
    t_dist = time.perf_counter() - t0
    if m < 2:
        raise ParameterError("a routing graph needs at least 2 sites")
    # Every decision below compares the order R (d_f, ties broken by distance).
    D_f, (D, tied_rows) = D, _routing_order(D, points)
    t0 = time.perf_counter()
    if initial is None:
        E0 = delaunay_edges(points, inside)
        poly0 = {}
    else:
        E0 = np.asarray(initial[0], dtype=np.int64).reshape(-1, 2)
        poly0 = {(int(a), int(b)): q for (a, b), q in zip(E0, initial[1])}
    t_delaunay = time.perf_counter() - t0
    t0 = time.perf_counter()
    nbrs = [set() for _ in range(m)]
    for a, b in E0:
        nbrs[a].add(int(b))
        nbrs[b].add(int(a))
    added: list[tuple[int, int, bool]] = []  # (a, b, straight)
    # Strategy: for each s, the violating targets V and, per candidate r, the targets it
    # mends, D[V, r] < D[V, s]; all vectorised over targets.
    geodesic_edges = 0
    hops = None
    if initial is not None and len(E0):
        # Candidates in order of their path length through the initial (Voronoi) graph:
        # the sites nearest around the obstacles first, joined by that path where they do
        # not see each other (one augmenting edge then mends many targets at once).
        from scipy.sparse.csgraph import dijkstra

        A0 = length_graph(m, E0, initial[1])

        def hops(s):  # only for the sites with violations: most have none
            return dijkstra(A0, indices=s)
    for s in range(m):
        nb = np.fromiter(nbrs[s], dtype=np.int64) if nbrs[s] else np.zeros(0, np.int64)
        best = D[:, nb].min(axis=1) if len(nb) else np.full(m, np.inf)
        V = np.flatnonzero(best >= D[:, s])
        V = V[V != s]
        if not len(V):
            continue
        near = np.linalg.norm(points - points[s], axis=1)
        through = None if hops is None else hops(s)
        order = (np.argsort(near, kind="stable") if through is None
                 else np.lexsort((near, through)))
        order = order[(order != s)]
        order = order[~np.isin(order, nb)]
        # Only candidates that mend some violation now can be added; the set of violations
        # only shrinks, so the others never can.
        order = order[(D[np.ix_(V, order)] < D[V, s][:, None]).any(axis=0)]
        for r in order:
            if not len(V):
                break
            mend = D[V, r] < D[V, s]
            if not mend.any():
                continue
            sees = bool(inside(points[[s]], points[[r]])[0])
            if not sees and (through is None or not np.isfinite(through[r])):
                continue
            nbrs[s].add(int(r))
            nbrs[r].add(int(s))
            added.append((s, int(r), sees))
            geodesic_edges += not sees
            V = V[~mend]
        for t in V:  # no straight candidate mends these: join them along the geodesic
            t = int(t)
            if t in nbrs[s]:
                continue
            nbrs[s].add(t)
            nbrs[t].add(s)
            added.append((s, t, False))
            geodesic_edges += 1
    t_aug = time.perf_counter() - t0
    E_aug = np.array([[min(a, b), max(a, b)] for a, b, _ in added], dtype=np.int64).reshape(-1, 2)
    straight = {(min(a, b), max(a, b)): st for a, b, st in added}
    edges = np.concatenate([E0, E_aug]) if len(E_aug) else E0
    augmented = np.r_[np.zeros(len(E0), bool), np.ones(len(E_aug), bool)]
    edges, first = np.unique(edges, axis=0, return_index=True)
    augmented = augmented[first]
    t0 = time.perf_counter()
    bent = [(int(a), int(b)) for a, b in edges
            if (int(a), int(b)) not in poly0 and not straight.get((int(a), int(b)), True)]
    found = dict(zip(bent, geodesics(bent))) if bent else {}
    t_geo = time.perf_counter() - t0
    polylines = []
    for a, b in edges:
        key = (int(a), int(b))
        if key in poly0:
            polylines.append(np.asarray(poly0[key], dtype=np.float64))
        elif key in found:
            polylines.append(np.asarray(found[key], dtype=np.float64))
        else:
            polylines.append(np.stack([points[a], points[b]]))
    g = SiteGraph(points, C32, D_f, edges, augmented, polylines, div,
                  None if vertices is None else np.asarray(vertices, dtype=np.int64),
                  segment_lengths=segment_lengths, R=D)
    g.stats = {"distance_seconds": t_dist, "delaunay_seconds": t_delaunay,
               "augment_seconds": t_aug, "geodesic_seconds": t_geo,
               "initial_graph": "delaunay" if initial is None else "voronoi",
               "delaunay_edges": int(len(E0)),
               "augmented_edges": int(augmented.sum()), "geodesic_edges": int(geodesic_edges),
               "max_degree": int(g.degree.max(initial=0)), "m": m,
               "tied_rows": tied_rows}
    return g


def edge_crossings(graph: SiteGraph) -> int:
    """Pairs of straight edges that cross (share no endpoint): how far from planar."""
    import shapely

    straight = np.flatnonzero([len(p) == 2 for p in graph.polylines])
    lines = shapely.linestrings([graph.polylines[i] for i in straight])
    tree = shapely.STRtree(lines)
    a, b = tree.query(lines, predicate="crosses")
    keep = a < b
    a, b = a[keep], b[keep]
    Ea, Eb = graph.edges[straight[a]], graph.edges[straight[b]]
    share = (Ea[:, :1] == Eb).any(axis=1) | (Ea[:, 1:] == Eb).any(axis=1)
    return int(np.count_nonzero(~share))


def check_site_count(m) -> int:
    """A number of sites to choose, at least 2."""
    if int(m) < 2:
        raise ParameterError(f"a routing graph needs at least 2 sites, got {int(m)}")
    return int(m)


def check_sites(points, domain) -> NDArray[np.float64]:
    """Validate user-supplied sites: inside, distinct, at least 2."""
    if isinstance(points, (str, bytes)) or (
            not isinstance(points, (list, tuple, np.ndarray)) and np.ndim(points) == 0):
        raise ParameterError(f"sites must be a number of sites (int >= 2) or an (m, 2) array "
                             f"of points, got {points!r:.60}")
    P, _ = as_points(points, "sites", single_ok=False)
    if len(P) < 2:
        raise ParameterError(f"a routing graph needs at least 2 sites, got {len(P)}")
    if not np.all(np.isfinite(P)):
        raise ParameterError("sites must be finite numbers")
    inside = domain.contains(P)
    if not np.all(inside):
        i = int(np.flatnonzero(~inside)[0])
        raise OutsideDomainError(f"site {i} {point_text(P[i, 0], P[i, 1])} is outside the "
                                 "domain, in a hole or on the boundary")
    u, inv, cnt = np.unique(P, axis=0, return_inverse=True, return_counts=True)
    if np.any(cnt > 1):
        dup = np.flatnonzero(cnt[inv.ravel()] > 1)[:2]
        raise ParameterError(f"sites {dup[0]} and {dup[1]} are the same point "
                             f"{point_text(P[dup[0], 0], P[dup[0], 1])}")
    return P
