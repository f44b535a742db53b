"""Tests of the built-in example domains and of the query-point sampler."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely
from shapely.geometry import LinearRing, LineString, Point, Polygon

from divroute import gallery
from divroute.domain import Domain
from divroute.errors import ParameterError

EXPECTED_HOLES = {"disk": 0, "nonconvex": 0, "spiral": 0, "holes3": 3, "holes5": 5, "office": 5}


def _vertex_count(domain: Domain) -> int:
    return len(domain.outer) + sum(len(h) for h in domain.holes)


def _keeps_topology(polygon: Polygon, r: float) -> bool:
    """Whether eroding by r leaves one polygon with all its holes (no passage of width < 2r)."""
    eroded = polygon.buffer(-r)
    return (
        isinstance(eroded, Polygon)
        and not eroded.is_empty
        and len(eroded.interiors) == len(polygon.interiors)
    )


def _narrowest_passage(polygon: Polygon, upper: float) -> float:
    """Width of the narrowest corridor, door or gap, by bisection on the erosion radius."""
    lo, hi = 0.0, upper
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _keeps_topology(polygon, mid) else (lo, mid)
    return 2.0 * lo


@pytest.fixture(scope="module", params=gallery.names())
def domain(request: pytest.FixtureRequest) -> Domain:
    return gallery.get(request.param)


# --------------------------------------------------------------------------- registry


def test_names_and_default():
    assert gallery.names() == list(EXPECTED_HOLES)
    assert gallery.DEFAULT == "office"
    assert gallery.DEFAULT in gallery.names()


def test_get_unknown_name_lists_the_valid_ones():
    with pytest.raises(ParameterError) as info:
        gallery.get("no-such-domain")
    message = str(info.value)
    assert "no-such-domain" in message
    for name in gallery.names():
        assert repr(name) in message


@pytest.mark.parametrize("bad", [None, 3, ["disk"], "Disk "])
def test_get_rejects_non_names(bad):
    with pytest.raises(ParameterError):
        gallery.get(bad)


def test_get_builds_a_new_domain_each_call():
    a, b = gallery.get("holes3"), gallery.get("holes3")
    assert a is not b
    np.testing.assert_array_equal(a.outer, b.outer)


def test_describe_matches_the_domains():
    rows = gallery.describe()
    assert [row[0] for row in rows] == gallery.names()
    for name, description, n_holes, n_vertices in rows:
        domain = gallery.get(name)
        assert isinstance(description, str) and description and "\n" not in description
        assert n_holes == domain.n_holes == EXPECTED_HOLES[name]
        assert n_vertices == _vertex_count(domain)


# --------------------------------------------------------------------------- every domain


def test_domain_is_valid_and_connected(domain):
    polygon = domain.to_shapely()
    assert polygon.is_valid, shapely.is_valid_reason(polygon)
    # A valid Polygon (not a MultiPolygon) has a connected interior.
    assert isinstance(polygon, Polygon)
    assert domain.name in gallery.names()
    assert domain.n_holes == len(domain.holes) == len(polygon.interiors)
    assert domain.n_holes == EXPECTED_HOLES[domain.name]
    assert domain.area == pytest.approx(polygon.area)
    assert domain.area > 0


def test_domain_size_and_vertex_budget(domain):
    assert 1.0 <= domain.width <= 100.0
    assert 3 <= _vertex_count(domain) <= 600


def test_holes_are_strictly_inside_and_apart(domain):
    clearance = domain.width / 40
    outer_ring = LinearRing(domain.outer)
    outer_disk = Polygon(domain.outer)
    holes = [Polygon(h) for h in domain.holes]
    for hole in holes:
        assert hole.is_valid
        assert outer_disk.contains(hole)
        assert outer_ring.distance(hole) >= clearance
    for a, b in itertools.combinations(holes, 2):
        assert a.distance(b) >= clearance


def test_passages_are_resolvable(domain):
    # No corridor, door or gap narrower than 1/40 of the domain width, so a mesh of a few
    # thousand vertices still has several triangles across each.
    assert _keeps_topology(domain.to_shapely(), domain.width / 80)


# --------------------------------------------------------------------------- particular domains


def test_disk_vertices_lie_on_the_unit_circle():
    disk = gallery.get("disk")
    assert disk.outer.shape == (512, 2)
    np.testing.assert_allclose(np.hypot(disk.outer[:, 0], disk.outer[:, 1]), 1.0, atol=1e-15)
    angles = np.sort(np.mod(np.arctan2(disk.outer[:, 1], disk.outer[:, 0]), 2 * np.pi))
    np.testing.assert_allclose(angles, 2 * np.pi * np.arange(512) / 512, atol=1e-12)
    for axis_point in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]):
        assert any(np.array_equal(v, axis_point) for v in disk.outer), axis_point
    assert disk.area == pytest.approx(256 * np.sin(2 * np.pi / 512), rel=1e-12)


def test_nonconvex_is_simply_connected_and_notched():
    domain = gallery.get("nonconvex")
    polygon = domain.to_shapely()
    assert domain.n_holes == 0
    assert 15 <= len(domain.outer) <= 30
    assert polygon.area < 0.8 * polygon.convex_hull.area


def test_spiral_defeats_straight_lines():
    domain = gallery.get("spiral")
    polygon = domain.to_shapely()
    # The corridor is long compared with the domain: about 2.5 turns.
    corridor_length = polygon.area / 1.0
    assert corridor_length > 4 * domain.width
    # The straight line from the innermost to the outermost point of the corridor crosses
    # several walls.
    inner, outer = Point(0.2, 0.0), Point(4.5, 4.2)
    assert polygon.contains(inner) and polygon.contains(outer)
    crossing = LineString([inner, outer]).intersection(polygon)
    assert len(getattr(crossing, "geoms", [crossing])) >= 3


def test_office_rooms_are_all_reachable():
    office = gallery.get("office")
    polygon = office.to_shapely()
    minx, miny, maxx, maxy = polygon.bounds
    assert (maxx - minx, maxy - miny) == pytest.approx((20.0, 12.0))
    # One point in each of the nine rooms and one in the corridor.  The free space is one
    # polygon, so every point it contains is reachable from every other.
    rooms = [(2.5, 2.5), (7.0, 2.5), (11.0, 2.5), (16.5, 1.0)]
    rooms += [(2.0, 9.5), (6.0, 9.5), (10.0, 11.0), (14.0, 9.5), (17.0, 9.5)]
    corridor = [(10.0, 6.0)]
    assert office.contains(np.array(rooms + corridor)).all()
    # Doors of 0.9 m and columns with 0.8 m to either side; nothing narrower.
    assert _narrowest_passage(polygon, 2.0) == pytest.approx(0.8, abs=1e-3)
    # Walls attached to the building's wall notch the outer ring; free-standing ones are holes.
    ring = Polygon(office.outer)
    assert len(office.outer) > 40
    assert ring.convex_hull.area - ring.area > 5.0


def test_narrowest_passages_are_as_documented():
    expected = {"nonconvex": 1.44, "spiral": 1.0, "holes3": 1.2, "holes5": 1.2, "office": 0.8}
    for name, width in expected.items():
        domain = gallery.get(name)
        assert _narrowest_passage(domain.to_shapely(), domain.width) == pytest.approx(
            width, abs=0.02
        )


# --------------------------------------------------------------------------- points_inside


def test_points_inside_are_inside_and_away_from_the_boundary(domain):
    margin = 0.02 * domain.width
    P = gallery.points_inside(domain, 500, seed=7, margin=margin)
    assert P.shape == (500, 2) and P.dtype == np.float64
    polygon = domain.to_shapely()
    assert shapely.contains_xy(polygon, P[:, 0], P[:, 1]).all()
    assert domain.contains(P).all()
    assert (shapely.distance(polygon.boundary, shapely.points(P)) >= margin).all()


def test_points_inside_default_margin(domain):
    P = gallery.points_inside(domain, 200)
    distance = shapely.distance(domain.to_shapely().boundary, shapely.points(P))
    assert (distance >= 0.01 * domain.width).all()
    assert domain.contains(P).all()


def test_points_inside_is_deterministic_in_the_seed():
    domain = gallery.get("spiral")
    a = gallery.points_inside(domain, 300, seed=11)
    b = gallery.points_inside(domain, 300, seed=11)
    c = gallery.points_inside(domain, 300, seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    gen = gallery.points_inside(domain, 300, seed=np.random.default_rng(11))
    np.testing.assert_array_equal(a, gen)


def test_points_inside_covers_the_domain():
    # Uniform over the area: in the office about 1/3 of the points are north of the corridor.
    office = gallery.get("office")
    P = gallery.points_inside(office, 4000, seed=0, margin=0.0)
    north = np.mean(P[:, 1] > 7.15)
    expected = office.to_shapely().intersection(shapely.box(0, 7.15, 20, 12)).area / office.area
    assert north == pytest.approx(expected, abs=0.03)


def test_points_inside_zero_count():
    assert gallery.points_inside(gallery.get("disk"), 0).shape == (0, 2)


@pytest.mark.parametrize("count", [-1, 2.5, "3", True])
def test_points_inside_rejects_bad_count(count):
    with pytest.raises(ParameterError, match="count"):
        gallery.points_inside(gallery.get("disk"), count)


@pytest.mark.parametrize("margin", [-0.1, float("nan"), float("inf")])
def test_points_inside_rejects_bad_margin(margin):
    with pytest.raises(ParameterError, match="margin"):
        gallery.points_inside(gallery.get("disk"), 5, margin=margin)


def test_points_inside_margin_too_large():
    # A square, not the 512-gon disk: the refusal comes after 200,000 draws, and testing
    # them against 4 edges takes 0.3 s where the disk's 512 took 9.5 s.
    square = Domain([(0, 0), (1, 0), (1, 1), (0, 1)], name="square")
    with pytest.raises(ParameterError, match=r"margin must leave room inside domain 'square' "
                                             r"\(width 1\); got margin=0.6, and no point of "
                                             r"\d+ drawn qualified"):
        gallery.points_inside(square, 5, margin=0.6)
    assert gallery.points_inside(square, 5, margin=0.45).shape == (5, 2)  # room: it draws
