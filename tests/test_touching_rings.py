"""Rings that touch at isolated points (issue 14): accepted, closed there as documented (the
rings join: no path passes where they touched), meshed and routed round; real crossings and
overlaps still refused with their messages; the vectorised validation agrees with the plain
per-ring check."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import shapely

import divroute
from divroute.domain import (
    CLOSE_FACTOR,
    SEPARATION,
    Domain,
    _as_ring,
    _check_ring,
    as_domain,
)
from divroute.errors import InvalidDomainError
from divroute.maps import free_space, grid_to_domain

SQUARE = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
DIAMETER = float(np.hypot(4, 4))
DELTA = SEPARATION * DIAMETER  # every edge at these contacts is longer than 10 x DELTA
ULPS = 8 * np.finfo(float).eps * 4  # rounding of coordinates up to 4

#: name: (outer, holes, contact point, a start and a goal on either side of the contact).
CASES = {
    # a hole's vertex on the outer ring's vertex (the corner)
    "hole vertex on outer vertex": (SQUARE, [[(0, 0), (1.5, 0.5), (0.5, 1.5)]], (0, 0),
                                    (0.3, 0.1), (0.1, 0.3)),
    # a hole's vertex in the middle of an outer edge
    "hole vertex on outer edge": (SQUARE, [[(2, 0), (3, 1), (1, 1)]], (2, 0),
                                  (1.2, 0.2), (2.8, 0.2)),
    # two holes corner to corner
    "holes vertex to vertex": (SQUARE, [[(1, 1), (2, 1), (2, 2), (1, 2)],
                                        [(2, 2), (3, 2), (3, 3), (2, 3)]], (2, 2),
                               (2.2, 1.8), (1.8, 2.2)),
    # an outer ring through (2, 0) twice: a pocket of the exterior pinched off inside it
    # (GEOS: "Ring Self-intersection"; common in GeoJSON made from grids)
    "pinched outer ring": ([(0, 0), (2, 0), (1, 1), (2, 2), (3, 1), (2, 0), (4, 0), (4, 4),
                            (0, 4)], [], (2, 0), (1.2, 0.2), (2.8, 0.2)),
}
IDS = list(CASES)

def _closed(ring):
    ring = [tuple(map(float, p)) for p in ring]
    return [*ring, ring[0]]


def _sources(outer, holes):
    """The same rings as a Domain call, a shapely Polygon, GeoJSON (dict and text) and WKT."""
    polygon = shapely.Polygon(outer, holes)  # GEOS builds it, valid or not
    geojson = {"type": "Polygon", "coordinates": [_closed(r) for r in (outer, *holes)]}
    wkt = "POLYGON (" + ", ".join(
        "(" + ", ".join(f"{x!r} {y!r}" for x, y in _closed(r)) + ")" for r in (outer, *holes)
    ) + ")"
    return {
        "Domain": lambda: Domain(outer, holes),
        "shapely": lambda: Domain.from_shapely(polygon),
        "GeoJSON": lambda: Domain.from_geojson(geojson),
        "GeoJSON text": lambda: as_domain(json.dumps(geojson)),
        "WKT": lambda: Domain.from_wkt(wkt),
    }


@pytest.fixture(scope="module")
def planners():
    return {name: divroute.build(Domain(*CASES[name][:2]), vertices=5000, coords=8)
            for name in IDS}


# ---- accepted, from every source, and closed as documented ---------------------------------

#: Rings left after closing: a hole that touched the outer ring became part of it (a notch),
#: holes that touched each other one hole.
HOLES_AFTER = {"hole vertex on outer vertex": 0, "hole vertex on outer edge": 0,
               "holes vertex to vertex": 1, "pinched outer ring": 0}
REACH = CLOSE_FACTOR * DELTA  # the diamond's half-diagonal at these contacts


def _given(outer, holes):
    """The polygon as given, the contact included (GEOS builds it, valid or not)."""
    if holes:
        return shapely.Polygon(outer, holes)
    return shapely.Polygon(SQUARE).difference(  # the pinched ring: the square less its pocket
        shapely.Polygon([(2, 0), (1, 1), (2, 2), (3, 1)]))


@pytest.mark.parametrize("name", IDS)
def test_every_source_gives_the_same_closed_domain(name):
    outer, holes = CASES[name][:2]
    domains = {src: make() for src, make in _sources(outer, holes).items()}
    first = domains["Domain"]
    for src, d in domains.items():
        assert d == first, src


@pytest.mark.parametrize("name", IDS)
def test_a_contact_is_closed_the_rings_join_there(name):
    """The touching rings become one (a notch in the outer ring, or one hole), the contact
    point and a neighbourhood of it are outside the domain, and the rings left are apart."""
    outer, holes, contact = CASES[name][:3]
    d = Domain(outer, holes)
    assert d.to_shapely().is_valid, shapely.is_valid_reason(d.to_shapely())
    assert d.n_holes == HOLES_AFTER[name]
    assert not d.contains(np.array([contact], dtype=float))[0]
    assert d.to_shapely().distance(shapely.Point(contact)) >= 0.5 * DELTA
    rings = [shapely.LinearRing(L) for L in d.loops]
    for i in range(len(rings)):
        for j in range(i):
            assert shapely.distance(rings[i], rings[j]) > 0.1


@pytest.mark.parametrize("name", IDS)
def test_the_domain_differs_from_the_given_one_only_at_the_contact(name):
    """Every boundary point lies within the diamond's reach of the given boundary and back
    (Hausdorff), and the free area changes by at most the diamond plus the moves' slivers."""
    outer, holes, contact = CASES[name][:3]
    d = Domain(outer, holes)
    given = _given(outer, holes)
    assert shapely.hausdorff_distance(d.to_shapely().boundary, given.boundary) <= 1.01 * REACH
    change = shapely.symmetric_difference(d.to_shapely(), given)
    assert change.area <= 2 * REACH**2 + 4 * DELTA * 4  # the diamond, the slivers
    # Away from the contact, nothing changed at all.
    far = shapely.Point(contact).buffer(0.5)
    assert shapely.equals_exact(d.to_shapely().difference(far), given.difference(far), 1e-12) \
        or shapely.symmetric_difference(d.to_shapely().difference(far),
                                        given.difference(far)).area < 4 * DELTA


def test_a_short_edge_at_the_contact_closes_it_within_its_reach():
    e = 1e-6 * DIAMETER  # the hole's edges at the contact: sqrt(2) e < 10 x DELTA
    hole = [(2, 0), (2 + e, e), (2, 1), (2 - e, e)]
    assert 0.1 * np.hypot(e, e) < DELTA
    d = Domain(SQUARE, [hole])
    assert d.n_holes == 0 and d.to_shapely().is_valid
    given = shapely.Polygon(SQUARE, [hole])
    reach = CLOSE_FACTOR * 0.1 * np.hypot(e, e)  # the move was capped at a tenth of an edge
    assert shapely.hausdorff_distance(d.to_shapely().boundary, given.boundary) <= 1.01 * reach


def test_rebuilding_a_closed_domain_changes_nothing():
    for name in IDS:
        d = Domain(*CASES[name][:2])
        again = Domain(d.outer, d.holes)
        assert again == d and again.area == d.area
        assert pickle.loads(pickle.dumps(d)) == d


def test_a_near_touch_within_the_tolerance_is_a_touch():
    s = 1e-12
    outer = np.array(SQUARE) * s
    hole = np.array([(1e-13, 1.0), (1.0, 1.0), (1.0, 2.0)]) * s  # 1e-25 from x = 0
    d = Domain(outer, [hole])
    assert d.n_holes == 0 and d.to_shapely().is_valid  # joined to the outer ring
    assert d.area == pytest.approx((16 - 0.5) * s * s, rel=1e-4)


def test_grid_like_contacts_a_chain_of_squares_corner_to_corner():
    """200 squares corner to corner along the diagonal: one obstacle, not 200 with 199
    passages between them; a route from one side of the chain to the other goes round."""
    n = 200
    sq = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], dtype=float)
    outer = [(-1, -1), (n + 1, -1), (n + 1, n + 1), (-1, n + 1)]
    d = Domain(outer, [sq + (k, k) for k in range(n)])
    assert d.n_holes == 1 and d.to_shapely().is_valid
    assert not d.contains(np.array([[k, k] for k in range(1, n)], dtype=float)).any()
    # The squares shrank by the moves' slivers, delta |next - previous| / 2 per moved vertex.
    delta = SEPARATION * np.hypot(n + 2, n + 2)
    slivers = 2 * (n - 1) * delta * np.sqrt(2) / 2
    assert 0 <= d.area - ((n + 2) ** 2 - n) <= 1.01 * slivers


def test_three_rings_at_one_point():
    holes = [[(2, 0), (3, 1), (2, 1)], [(2, 0), (2, 1), (1, 1)]]  # both on the outer edge
    with pytest.raises(InvalidDomainError, match="touch"):  # they share the edge x = 2
        Domain(SQUARE, holes)
    holes = [[(2, 0), (3, 1), (2.2, 1)], [(2, 0), (1.8, 1), (1, 1)]]
    d = Domain(SQUARE, holes)
    assert d.n_holes == 0 and d.to_shapely().is_valid  # both joined to the outer ring
    assert d.to_shapely().distance(shapely.Point(2, 0)) >= 0.5 * SEPARATION * DIAMETER


def test_grids_keep_their_own_rule_corners_are_cut_not_separated():
    # An obstacle cell meeting the wall only at a corner: the grid reader cuts a diamond of
    # CORNER_CUT there (free cells meeting at a corner do not join), so the Domain it makes
    # has no contact left and nothing is moved: free space is exactly the reader's.
    G = np.zeros((8, 8), dtype=bool)
    G[1:-1, 1:-1] = True
    G[1, 1] = False  # part of the wall now
    G[2, 2] = False  # meets (1, 1) only at a corner
    d = grid_to_domain(G, y_down=True)
    exact = free_space(G)  # cell units, y down: the world coordinates here
    assert d.n_holes == 0
    assert shapely.equals(d.to_shapely(), exact)
    assert not d.contains((2.0, 2.0))


# ---- built and routed: round the contact, every method alike ---------------------------------


@pytest.mark.parametrize("method", ["mesh", "descent", "optimal", "astar", "dijkstra"])
@pytest.mark.parametrize("name", IDS)
def test_routes_round_a_contact_arrive_stay_inside_and_agree(planners, name, method):
    """No method passes where the rings touched (the exact method, A* and Dijkstra did, by
    the gap the separation opened, while the walks went round): every method's taut path
    is the exact one's."""
    planner = planners[name]
    start, goal = CASES[name][3:]
    r = planner.route(start, goal, method=method)
    assert r.reached
    np.testing.assert_array_equal(r.points[0], start)
    np.testing.assert_array_equal(r.points[-1], goal)
    assert planner.path_inside(r.points)
    best = planner.route(start, goal, method="optimal").length
    assert r.length == pytest.approx(best, rel=1e-6)
    contact = shapely.Point(CASES[name][2])
    assert shapely.LineString(r.points).distance(contact) > 0.1


def test_the_optimal_route_goes_round_the_obstacle_that_touches_the_wall(planners):
    # A triangle (0, 0), (1.5, 0.5), (0.5, 1.5) with its corner in the room's corner: the
    # shortest path from one side to the other bends at its two far corners.
    name = "hole vertex on outer vertex"
    start, goal = CASES[name][3:]
    r = planners[name].route(start, goal, method="optimal")
    a, b = np.array([1.5, 0.5]), np.array([0.5, 1.5])
    around = np.hypot(*(a - start)) + np.hypot(*(b - a)) + np.hypot(*(goal - b))
    assert r.length == pytest.approx(around, abs=4 * DELTA)


# ---- really invalid: today's messages --------------------------------------------------------

INVALID = [
    ("crossing hole", SQUARE, [[(3, 1), (5, 1), (5, 2), (3, 2)]],
     r"^hole 0 crosses the outer ring at \(4, 1\)$"),
    ("hole vertex on an edge, poking out", SQUARE, [[(4, 2), (4.5, 3), (3, 3)]],
     r"^hole 0 crosses the outer ring at \(4, 2\)$"),
    ("overlapping holes", SQUARE,
     [[(1, 1), (2, 1), (2, 2), (1, 2)], [(1.5, 1.5), (3, 1.5), (3, 3)]],
     r"^holes 0 and 1 cross at \(2, 2\)$"),
    ("hole outside", SQUARE, [[(5, 5), (6, 5), (6, 6)]], r"^hole 0 lies outside the outer ring$"),
    ("hole outside, touching the corner", SQUARE, [[(4, 4), (5, 4), (5, 5)]],
     r"^hole 0 touches the outer ring at \(4, 4\)$"),
    ("hole containing a hole", SQUARE,
     [[(0.5, 0.5), (3.5, 0.5), (3.5, 3.5), (0.5, 3.5)], [(1, 1), (2, 1), (2, 2)]],
     r"^hole 0 contains hole 1$"),
    ("hole containing a hole it touches", SQUARE,
     [[(0.5, 0.5), (3.5, 0.5), (3.5, 3.5), (0.5, 3.5)], [(0.5, 0.5), (2, 1), (1, 2)]],
     r"^hole 0 contains hole 1 \(touching at \(0\.5, 0\.5\)\)$"),
    ("self-crossing outer ring", [(0, 0), (4, 4), (4, 0), (0, 4)], [],
     r"^outer ring self-intersects at \(2, 2\)"),
    ("self-crossing hole", SQUARE, [[(1, 1), (3, 3), (3, 1), (1, 3)]],
     r"^hole 0 self-intersects at \(2, 2\)"),
    ("hole sharing an edge with the outer ring", SQUARE, [[(0, 1), (1, 1), (1, 2), (0, 2)]],
     r"^hole 0 shares an edge with the outer ring, from \(0, 2\) to \(0, 1\); rings may "
     r"touch only at isolated points: a hole on the outer ring is a notch in it: cut it out "
     r"of the outer ring \(shapely: outer.difference\(hole\)\)$"),
    ("hole sharing part of an edge", SQUARE, [[(0, 1), (1, 1.5), (0, 2)]],
     r"^hole 0 shares an edge with the outer ring, from \(0, 2\) to \(0, 1\); "),
    ("hole outside, sharing an edge with the outer ring", [(0, 0), (4, 0), (4, 4), (0, 4)],
     [[(4, 1), (5, 1), (5, 2), (4, 2)]], r"^hole 0 touches the outer ring at \(4, 1\)$"),
    ("holes sharing an edge", SQUARE,
     [[(1, 1), (2, 1), (2, 2), (1, 2)], [(2, 1), (3, 1), (3, 2), (2, 2)]],
     r"^holes 0 and 1 share an edge, from \(2, 2\) to \(2, 1\); rings may touch only at "
     r"isolated points: merge them into one hole \(shapely: union\)$"),
    ("lobes side by side (outer ring pinched into two)", [(0, 0), (2, 0), (1, 1), (2, 2), (0, 2),
                                                          (1, 1)], [],
     r"^outer ring: vertex 5 \(1, 1\) repeats vertex 2$"),
    ("an island in a hole", SQUARE, [[(1, 1), (3, 1), (2, 2), (2.5, 1.5), (1.5, 1.5), (2, 2),
                                      (1, 3)]],
     r"^hole 0: vertex 5 \(2, 2\) repeats vertex 2$"),
    ("vertex on its own edge, two lobes", [(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)], [],
     r"^outer ring self-intersects at \(1, 0\)"),
    # Contacts that close a cycle of rings cut the interior apart (GEOS: "Interior is
    # disconnected"): refused as touches, saying why.
    ("hole touching the outer ring twice", SQUARE, [[(0, 2), (2, 1), (4, 2), (2, 3)]],
     r"^hole 0 touches the outer ring at \(4, 2\), and the contacts cut the domain's "
     r"interior apart$"),
    ("holes touching twice", SQUARE,
     [[(1, 1), (2, 1), (2, 3), (1, 3)], [(2, 1), (3, 2), (2, 3), (2.5, 2)]],
     r"^holes 0 and 1 touch at \(2, 1\), and the contacts cut the domain's interior apart$"),
    ("outer ring, hole, hole, outer ring", SQUARE,
     [[(0, 2), (1, 1.5), (2, 2), (1, 2.5)], [(2, 2), (3, 1.5), (4, 2), (3, 2.5)]],
     r"^hole 1 touches the outer ring at \(4, 2\), and the contacts cut"),
    ("a hole crossing a pinched-off pocket",
     [(0, 0), (2, 0), (1, 1), (2, 2), (3, 1), (2, 0), (4, 0), (4, 4), (0, 4)],
     [[(1.5, 1.5), (3, 1.5), (3, 3)]], r"^hole 0 crosses the outer ring at \(1\.5, 1\.5\)$"),
]


@pytest.mark.parametrize(("outer", "holes", "match"), [c[1:] for c in INVALID],
                         ids=[c[0] for c in INVALID])
def test_really_invalid_input_is_refused_with_todays_message(outer, holes, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain(outer, holes)


def test_a_rounding_hair_across_the_outer_ring_is_a_crossing_as_for_geos():
    # A hole's vertex 1e-13 outside the outer edge x = 4: within the tolerance, but GEOS
    # calls the polygon invalid, and so does the domain.
    hole = [(4 + 1e-13, 2), (3, 3), (3, 1)]
    assert not shapely.Polygon(SQUARE, [hole]).is_valid
    with pytest.raises(InvalidDomainError, match=r"^hole 0 crosses the outer ring at \(4"):
        Domain(SQUARE, [hole])
    hole = [(4 - 1e-13, 2), (3, 3), (3, 1)]  # 1e-13 inside: a touch, separated
    assert Domain(SQUARE, [hole]).to_shapely().is_valid


def test_a_contact_next_to_a_feature_narrower_than_the_offset_is_refused():
    # The hole's far vertex lies 2e-6 above its contact vertex (2, 0), less than DELTA: the
    # move would turn the hole inside out, so the touch is refused as before.
    hole = [(2, 0), (3, 1), (2, 2e-6), (1, 1)]
    assert shapely.Polygon(SQUARE, [hole]).is_valid and 2e-6 < DELTA
    with pytest.raises(InvalidDomainError, match=r"^hole 0 touches the outer ring at \(2, 0\)$"):
        Domain(SQUARE, [hole])
    hole = [(2, 0), (3, 1), (2, 2e-5), (1, 1)]  # 2e-5 > DELTA: closed
    d = Domain(SQUARE, [hole])
    assert d.to_shapely().is_valid and d.n_holes == 0


# ---- the vectorised validation, at scale and against the plain per-ring check ---------------


def test_two_thousand_small_holes_validate():
    m = 45  # 45 x 45 > 2000 cells, one hole in each of the first 2000
    ij = np.array([(i, j) for i in range(m) for j in range(m)][:2000], dtype=float)
    sq = np.array([(0.2, 0.2), (0.8, 0.2), (0.8, 0.8), (0.2, 0.8)])  # counter-clockwise
    holes = [sq + p for p in ij]
    d = Domain([(-1, -1), (m + 1, -1), (m + 1, m + 1), (-1, m + 1)], holes)
    assert d.n_holes == 2000
    assert d.area == pytest.approx((m + 2) ** 2 - 2000 * 0.36, rel=1e-12)
    # Stored clockwise, from the smallest vertex, sorted by it: the input reordered.
    want = sorted(tuple(map(tuple, (sq + p)[[0, 3, 2, 1]])) for p in ij)
    assert [tuple(map(tuple, h)) for h in d.holes] == want
    assert d.to_shapely().is_valid


def _random_ring(rng, centre, r):
    """3 or 4 vertices, often degenerate: repeated, collinear, crossing, or within the
    tolerance of each other (rings too short to be pinched, so the plain check decides)."""
    n = int(rng.choice([3, 3, 4]))
    P = centre + r * rng.uniform(-1, 1, (n, 2))
    kind = rng.integers(0, 16)  # one in four degenerate on purpose
    if kind == 0:
        P[-1] = P[0] + r * 1e-12 * rng.standard_normal(2)  # a repeat within the tolerance
    elif kind == 1:
        P[1] = P[0] + rng.uniform(0, 2) * (P[2] - P[0])  # collinear
    elif kind == 2:
        P[1] = P[0]  # an exact repeat
    elif kind == 3:
        P = np.round(P / r * 2) * r / 2  # a coarse grid: zero areas, repeats, crossings
    return P


@pytest.mark.parametrize("seed", range(4))
def test_ring_checks_match_the_plain_check_ring(seed):
    """Each ring on its own (holes far apart inside a big square): the Domain's error is the
    first ring's error of `_check_ring`, in input order, and none at all if it has none."""
    rng = np.random.default_rng(seed)
    outer = [(-100, -100), (100, -100), (100, 100), (-100, 100)]
    for _ in range(150):
        holes = [_random_ring(rng, (-80 + 40 * k, 0), 5) for k in range(5)]
        expected = None
        for k, h in enumerate(holes):
            try:
                _check_ring(_as_ring(h, f"hole {k}"), f"hole {k}")
            except InvalidDomainError as err:
                expected = str(err)
                break
        try:
            Domain(outer, holes)
            got = None
        except InvalidDomainError as err:
            got = str(err)
        assert got == expected
