"""Tests of divroute.domain: normalisation, validation, conversions and point queries."""

from __future__ import annotations

import copy
import json
import pickle
import warnings

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from divroute.domain import Domain, as_domain
from divroute.errors import (
    DivrouteWarning,
    InvalidDomainError,
    ModelFileError,
    ParameterError,
)

SQUARE = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)]
HOLE_A = [(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]  # CCW on purpose
HOLE_B = [(3.0, 3.0), (3.5, 3.0), (3.0, 3.5)]


def signed_area(P):
    x, y = np.asarray(P, dtype=float).T
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def circle(n=32, r=1.0, c=(0.0, 0.0)):
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[c[0] + r * np.cos(t), c[1] + r * np.sin(t)]


@pytest.fixture
def square_with_holes():
    return Domain(SQUARE, [HOLE_B, HOLE_A], name="sq")


# ---- normalisation -------------------------------------------------------------------------


def test_orientation_normalised():
    d = Domain(SQUARE[::-1], [HOLE_A, HOLE_B[::-1]])
    assert signed_area(d.outer) > 0
    assert all(signed_area(h) < 0 for h in d.holes)


def test_start_vertex_is_lexicographic_minimum():
    # Two vertices share the smallest x; the one with smaller y must come first.
    ring = [(2.0, 1.0), (0.0, 3.0), (0.0, 1.0), (1.0, 0.0)]
    d = Domain(ring)
    assert d.outer[0].tolist() == [0.0, 1.0]
    assert d.outer.tolist() == [[0.0, 1.0], [1.0, 0.0], [2.0, 1.0], [0.0, 3.0]]


def test_geojson_positions_of_mixed_dimension_lose_their_altitude():
    gj = {"type": "Polygon", "coordinates": [[[0, 0, 1], [4, 0], [4, 4, 2.5], [0, 4], [0, 0]],
                                             [[1, 1], [2, 1, 7], [2, 2], [1, 2]]]}
    d = Domain.from_geojson(gj)
    assert d == Domain(SQUARE, [HOLE_A])
    with pytest.raises(InvalidDomainError, match="not a .n, 2. array of numbers"):
        Domain.from_geojson({"type": "Polygon", "coordinates": [[[0, 0], [4], [4, 4]]]})


def test_rings_in_the_wrong_order_are_named():
    """A hole listed before the outer ring (GeoJSON's first ring is the exterior)."""
    gj = {"type": "Polygon", "coordinates": [[[2, 2], [4, 2], [4, 4], [2, 4], [2, 2]],
                                             [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]]}
    with pytest.raises(InvalidDomainError, match="hole 0 contains the outer ring: the outer "
                                                 "ring comes first"):
        Domain.from_geojson(gj)
    with pytest.raises(InvalidDomainError, match="hole 1 lies outside the outer ring"):
        Domain(SQUARE, [HOLE_A, [(5, 5), (6, 5), (6, 6)]])


def test_exact_repeats_are_dropped_as_geos_accepts_them():
    """Repeated vertices as exported files carry them: doubled, tripled, a doubled closing
    vertex, in the outer ring and in holes; the domain is the one without them."""
    plain = Domain(SQUARE, [HOLE_A])
    rep = [SQUARE[0], SQUARE[1], SQUARE[1], SQUARE[1], SQUARE[2], SQUARE[3], SQUARE[0],
           SQUARE[0]]
    hole = [HOLE_A[0], HOLE_A[0], *HOLE_A[1:], HOLE_A[0]]
    assert Domain(rep, [hole]) == plain
    gj = {"type": "Polygon", "coordinates": [rep, hole]}
    assert Domain.from_geojson(gj) == plain
    many = [Domain(SQUARE, [hole] + [[(3.5, 0.5), (3.5, 0.5), (3.8, 0.5), (3.8, 0.8)]])]
    assert len(many[0].holes) == 2 and len(many[0].holes[1]) == 3


def test_closing_vertex_dropped():
    d = Domain([*SQUARE, SQUARE[0]])
    assert d.outer.shape == (4, 2)
    assert d == Domain(SQUARE)
    # Only an exactly equal closing vertex is dropped; a nearly equal one is a repeated vertex.
    with pytest.raises(InvalidDomainError, match=r"vertex 4 \(0, 1e-14\) repeats vertex 0"):
        Domain([*SQUARE, (0.0, 1e-14)])


def test_normalisation_is_invariant_to_rotation_reversal_and_hole_order():
    ref = Domain(SQUARE, [HOLE_A, HOLE_B])
    other = Domain(np.roll(SQUARE, 2, axis=0)[::-1], [np.roll(HOLE_B, 1, axis=0), HOLE_A[::-1]])
    assert other == ref
    assert hash(other) == hash(ref)
    assert [h[0].tolist() for h in ref.holes] == [[1.0, 1.0], [3.0, 3.0]]


def test_arrays_are_read_only_and_domain_immutable(square_with_holes):
    d = square_with_holes
    assert d.outer.dtype == np.float64 and not d.outer.flags.writeable
    assert all(not h.flags.writeable for h in d.holes)
    with pytest.raises(ValueError):
        d.outer[0, 0] = 9.0
    with pytest.raises(AttributeError):
        d.name = "other"


def test_input_is_copied():
    ring = np.array(SQUARE)
    d = Domain(ring)
    ring[0, 0] = -100.0
    assert d.outer.min() == 0.0


def test_summaries(square_with_holes):
    d = square_with_holes
    assert d.n_holes == 2 and not d.is_simply_connected
    assert Domain(SQUARE).is_simply_connected
    assert d.area == pytest.approx(16.0 - 1.0 - 0.125)
    np.testing.assert_allclose(d.loop_lengths, [16.0, 4.0, 1.0 + np.sqrt(0.5)])
    assert d.perimeter == pytest.approx(21.0 + np.sqrt(0.5))
    assert d.bounds == (0.0, 0.0, 4.0, 4.0)
    assert Domain([(0, 0), (3, 0), (3, 1), (0, 1)]).width == 3.0
    assert d.diameter == pytest.approx(4.0 * np.sqrt(2.0))
    assert len(d.loops) == 3 and d.loops[0] is d.outer
    assert d.to_shapely().area == pytest.approx(d.area)
    assert repr(d) == "Domain(name='sq', vertices=11, holes=2, area=14.875)"


def test_equality_ignores_name_and_rejects_other_types():
    assert Domain(SQUARE, name="a") == Domain(SQUARE, name="b")
    assert Domain(SQUARE) != Domain([(0, 0), (5, 0), (5, 5), (0, 5)])
    assert Domain(SQUARE) != Domain(SQUARE, [HOLE_A])
    assert Domain(SQUARE) != "square"


def test_pickle_and_deepcopy(square_with_holes):
    for d in (pickle.loads(pickle.dumps(square_with_holes)), copy.deepcopy(square_with_holes)):
        assert d == square_with_holes and d.name == "sq"


# ---- invalid input -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("outer", "holes", "match"),
    [
        ([(0, 0), (1, np.nan), (0, 1)], (), r"outer ring: vertex 1 \[1.0, nan\] is not finite"),
        (SQUARE, [[(1, 1), (2, 1), (np.inf, 2)]], r"hole 0: vertex 2 \[inf, 2.0\] is not finite"),
        ([(0, 0), (1, 1)], (), r"fewer than 3 distinct vertices"),
        ([(0, 0), (1, 1), (0, 0), (1, 1)], (), r"fewer than 3 distinct vertices \(4 given\)"),
        ([(0, 0), (1, 1), (2, 2), (3, 3)], (), r"zero area"),
        ([(0, 0), (1, 1e-14), (2, 0)], (), r"zero area"),
        ([(0, 0), (2, 0), (2, 1e-14), (2, 2)], (), r"vertex 2 \(2, 1e-14\) repeats vertex 1"),
        ([(0, 0), (2, 0), (1, 1), (2, 0), (2, 2), (0, 2)], (), r"vertex 3 \(2, 0\) repeats"),
        ([(0, 0), (2, 2), (2, 0), (0, 2)], (), r"outer ring self-intersects at \(1, 1\)"),
        ([(0, 0), (2, 0), (2, 2), (1, 0), (0, 2)], (), r"self-intersects at \(1, 0\)"),
        ([(0, 0), (2, 0), (2, 2), (1, 1e-13), (0, 2)], (), r"self-intersects at \(1, 1e-13\)"),
        (SQUARE, [[(5, 5), (6, 5), (6, 6)]], r"hole 0 lies outside the outer ring"),
        (SQUARE, [[(3, 1), (5, 1), (5, 2), (3, 2)]], r"hole 0 crosses the outer ring at \(4, "),
        (SQUARE, [HOLE_A, [(1.5, 1.5), (3, 1.5), (3, 3)]], r"holes 0 and 1 cross at"),
        (
            SQUARE,
            [
                [(1.2, 1.2), (1.8, 1.2), (1.8, 1.8)],
                [(0.5, 0.5), (3.5, 0.5), (3.5, 3.5), (0.5, 3.5)],
            ],
            r"^hole 1 contains hole 0$",
        ),
        (SQUARE, [HOLE_A, [(1, 1), (2, 2), (1, 2)]], r"hole 0 contains hole 1 \(touching at"),
        (SQUARE, [HOLE_A, [(2, 1), (3, 1), (3, 2), (2, 2)]],
         r"holes 0 and 1 share an edge, from \(2, 2\) to \(2, 1\); "),
    ],
)
def test_invalid_geometry(outer, holes, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain(outer, holes)


def test_self_intersection_reports_point_at_huge_coordinates():
    x0 = 1e12
    bowtie = [(x0, 0.0), (x0 + 2.0, 2.0), (x0 + 2.0, 0.0), (x0, 2.0)]
    with pytest.raises(InvalidDomainError, match=r"self-intersects at \(1000000000001, 1\)"):
        Domain(bowtie)


@pytest.mark.parametrize(("outer", "holes"), [
    (SQUARE, [[(0, 1), (1, 1), (1, 2)]]),  # a hole vertex on an outer edge
    (SQUARE, [HOLE_A, [(2, 2), (3, 2), (3, 3)]]),  # two holes sharing a vertex
    (np.array(SQUARE) * 1e-12, [np.array([(1e-13, 1.0), (1.0, 1.0), (1.0, 2.0)]) * 1e-12]),
])
def test_point_contacts_are_closed_not_refused(outer, holes):
    """Isolated contacts (within the relative tolerance too) are closed: the rings that
    touched join there, by a diamond within the documented reach of the contact (issue 14;
    tests/test_touching_rings.py has the full rules)."""
    import shapely

    from divroute.domain import CLOSE_FACTOR, SEPARATION

    d = Domain(outer, holes)
    assert d.to_shapely().is_valid and d.n_holes < len(holes)  # joined
    rings = [shapely.LinearRing(r) for r in d.loops]
    for i in range(len(rings)):
        for j in range(i + 1, len(rings)):
            assert rings[i].distance(rings[j]) > 0
    given = shapely.Polygon(outer, holes)
    reach = CLOSE_FACTOR * SEPARATION * d.diameter
    assert shapely.hausdorff_distance(d.to_shapely().boundary, given.boundary) <= 1.01 * reach


@pytest.mark.parametrize(
    ("outer", "match"),
    [
        (np.zeros((3, 3)), r"shape \(3, 3\)"),
        (np.zeros(6), r"shape \(6,\)"),
        (5.0, r"shape \(\)"),
        ([(0, 0), (1,), (0, 1)], r"outer ring is not a \(n, 2\) array of numbers"),
        ([("a", "b"), (1, 0), (0, 1)], r"shape \(3, 2\) \(<U"),
        (np.array([[1j, 0], [1, 0], [0, 1]]), r"\(complex128\)"),
        (np.array([[True, False], [True, True], [False, True]]), r"\(bool\)"),
        ([[object(), 0], [1, 0], [0, 1]], r"is not a \(n, 2\) array of numbers"),
        (
            [(0, 0), (1e200, 0), (0, 1e200)],
            r"outer ring: vertex 1 \[1e\+200, 0.0\] exceeds 1e\+150",
        ),
        ([(0, 0), (1e-300, 0), (0, 1e-300)], r"outer ring is too small"),
    ],
)
def test_not_array_shaped(outer, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain(outer)


@pytest.mark.parametrize(
    ("holes", "match"),
    [
        (np.array(HOLE_A), r"holes must be an iterable of \(q, 2\) arrays, got ndarray of shape"),
        (3, r"holes must be an iterable .* got int"),
        ([[(1, 1), (2, 1)]], r"hole 0 has fewer than 3 distinct vertices"),
        ([HOLE_B, np.zeros((4, 3))], r"hole 1 must be a \(n, 2\) array.*shape \(4, 3\)"),
    ],
)
def test_bad_holes(holes, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain(SQUARE, holes)


def test_bad_name_is_a_parameter_error():
    with pytest.raises(ParameterError, match="name must be a str"):
        Domain(SQUARE, name=3)


def test_invalid_domain_error_is_a_value_error():
    with pytest.raises(ValueError):
        Domain([(0, 0), (1, 1)])


# ---- contains / boundary_distance ----------------------------------------------------------


def test_contains_inside_hole_boundary_outside(square_with_holes):
    d = square_with_holes
    pts = [
        (0.5, 0.5),  # inside
        (1.5, 1.5),  # in hole A
        (3.1, 3.1),  # in hole B
        (0.0, 2.0),  # on the outer boundary
        (4.0, 4.0),  # outer vertex
        (1.0, 1.5),  # on a hole's boundary
        (5.0, 5.0),  # outside
        (-1.0, 2.0),  # outside
    ]
    np.testing.assert_array_equal(d.contains(pts), [True] + [False] * 7)
    assert d.contains((0.5, 0.5)) is True
    assert d.contains(np.empty((0, 2))).shape == (0,)
    assert d.boundary_distance(np.empty((0, 2))).shape == (0,)


def test_contains_with_tolerance(square_with_holes):
    d = square_with_holes
    pts = [(0.05, 2.0), (0.5, 0.5), (2.05, 1.5)]
    np.testing.assert_array_equal(d.contains(pts), [True, True, True])
    np.testing.assert_array_equal(d.contains(pts, tol=0.1), [False, True, False])


def test_boundary_distance(square_with_holes):
    d = square_with_holes
    np.testing.assert_allclose(
        d.boundary_distance([(0.5, 0.5), (2.5, 1.5), (0.0, 3.0)]), [0.5, 0.5, 0]
    )
    assert d.boundary_distance((1.5, 1.5)) == pytest.approx(0.5)  # inside hole A


def _band_points(d, r, count, seed):
    """Points at distances r +- r/4 from random places on the domain's rings (inwards and
    outwards), where the samples of :meth:`Domain.near_boundary` are farthest apart too."""
    rng = np.random.default_rng(seed)
    P = []
    for L in d.loops:
        A, B = L, np.roll(L, -1, axis=0)
        i = rng.integers(0, len(L), count)
        t = rng.random(count)
        E = B[i] - A[i]
        N = np.c_[-E[:, 1], E[:, 0]] / np.linalg.norm(E, axis=1)[:, None]
        s = rng.choice([-1.0, 1.0], count) * (r + rng.uniform(-r / 4, r / 4, count))
        P.append(A[i] + t[:, None] * E + s[:, None] * N)
    return np.concatenate(P)


@pytest.mark.parametrize("r", [0.37, 0.5, 1e-3, 1.1])
def test_near_boundary_is_the_exact_threshold(square_with_holes, r):
    d = square_with_holes
    rng = np.random.default_rng(1)
    P = np.concatenate([_band_points(d, r, 3000, 2), rng.uniform(-1, 5, (3000, 2)),
                        np.concatenate(d.loops),  # on the boundary: distance 0
                        # r above the bottom edge's samples (x = 4j / ceil(16 / r)):
                        # exactly r from it for r = 0.5, and then not near
                        np.c_[4 * np.arange(40) / np.ceil(16 / r), np.full(40, r)]])
    near = d.near_boundary(P, r)
    np.testing.assert_array_equal(near, d.boundary_distance(P) < r)
    # Both sides of the threshold are exercised, in the band where the samples decide least.
    assert 0.1 < near[:6000].mean() < 0.9


def test_near_boundary_on_a_cluttered_grid(monkeypatch):
    from divroute import domain as domain_module
    from divroute.maps.raster import grid_to_domain

    rng = np.random.default_rng(3)
    free = rng.random((40, 40)) > 0.2
    d = grid_to_domain(free, cell=1.0, y_down=True)
    assert len(d.holes) > 20
    P = np.concatenate([_band_points(d, 0.3, 200, 4), rng.uniform(0, 40, (4000, 2))])
    exact = d.boundary_distance(P)
    for r in (0.05, 0.3, 1.7):
        np.testing.assert_array_equal(d.near_boundary(P, r), exact < r)
    # Past the sample budget, the exact query answers alone (same result).
    monkeypatch.setattr(domain_module, "_NEAR_SAMPLES", 0)
    np.testing.assert_array_equal(d.near_boundary(P, 0.3), exact < 0.3)


def test_near_boundary_edge_cases(square_with_holes):
    d = square_with_holes
    assert d.near_boundary(np.empty((0, 2)), 1.0).shape == (0,)
    assert not d.near_boundary([(0.0, 0.0), (0.5, 0.5)], 0.0).any()  # nothing is below 0
    for bad in (-1.0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ParameterError, match="distance must be"):
            d.near_boundary([(0.5, 0.5)], bad)
    with pytest.raises(ParameterError):
        d.near_boundary([(np.nan, 0.5)], 1.0)


@pytest.mark.parametrize(
    ("points", "tol", "exc"),
    [
        ([(0, 0, 0)], 0.0, ParameterError),
        ([(np.nan, 1.0)], 0.0, ParameterError),
        ("ab", 0.0, ParameterError),
        ([(1.0, 1.0)], -1.0, ParameterError),
        ([(1.0, 1.0)], float("nan"), ParameterError),
        ([(1.0, 1.0)], True, ParameterError),
        ([(1.0, 1.0)], 1j, ParameterError),
        ([(1j, 1.0)], 0.0, ParameterError),
        ([(1e200, 1.0)], 0.0, ParameterError),
        ([[1.0], [1.0, 2.0]], 0.0, ParameterError),
    ],
)
def test_contains_bad_input(points, tol, exc):
    with pytest.raises(exc):
        Domain(SQUARE).contains(points, tol=tol)


@pytest.mark.parametrize(
    ("scale", "offset"), [(1e12, 0.0), (1e-12, 0.0), (1.0, 1e12), (1e-9, 1e-3)]
)
def test_huge_and_tiny_coordinates(scale, offset):
    outer = circle(40) * scale + offset
    hole = circle(20, r=0.3) * scale + offset
    d = Domain(outer, [hole])
    ring_area = 40 / 2 * np.sin(2 * np.pi / 40) - 0.09 * 20 / 2 * np.sin(2 * np.pi / 20)
    assert d.area == pytest.approx(ring_area * scale**2, rel=1e-3)
    inside, in_hole, outside = (
        (0.6 * scale + offset, offset),
        (offset, offset),
        (2 * scale + offset, offset),
    )
    np.testing.assert_array_equal(d.contains([inside, in_hole, outside]), [True, False, False])
    assert d.boundary_distance(inside) == pytest.approx(0.3 * scale, rel=1e-3)
    assert d.width == pytest.approx(2 * scale, rel=1e-3)
    assert Domain.from_wkt(d.to_wkt()) == d
    dup = np.insert(outer, 3, outer[0] + [0.0, 1e-14 * scale], axis=0)
    with pytest.raises(InvalidDomainError, match="repeats vertex 0"):
        Domain(dup)


# ---- conversions ---------------------------------------------------------------------------


def test_shapely_round_trip(square_with_holes):
    poly = square_with_holes.to_shapely()
    assert isinstance(poly, shapely.Polygon) and poly.is_valid
    assert len(poly.interiors) == 2
    assert Domain.from_shapely(poly) == square_with_holes
    assert Domain.from_shapely(shapely.MultiPolygon([poly])) == square_with_holes


def test_geojson_round_trip(square_with_holes):
    g = square_with_holes.to_geojson()
    assert g["type"] == "Polygon" and len(g["coordinates"]) == 3
    assert g["coordinates"][0][0] == g["coordinates"][0][-1]  # closed rings
    assert Domain.from_geojson(g) == square_with_holes
    assert Domain.from_geojson(json.dumps(g)) == square_with_holes
    f = square_with_holes.to_geojson(feature=True)
    back = Domain.from_geojson(f)
    assert back == square_with_holes and back.name == "sq"
    assert Domain.from_geojson(f, name="override").name == "override"
    assert shapely.from_geojson(json.dumps(g)).equals(square_with_holes.to_shapely())


def test_wkt_round_trip_is_exact():
    d = Domain(circle(17, r=1 / 3, c=(1e12 / 7, 1e-3)))
    w = d.to_wkt()
    assert w.startswith("POLYGON ((")
    assert Domain.from_wkt(w) == d
    assert shapely.from_wkt(w).equals(d.to_shapely())


def test_geojson_with_altitude_and_feature_collection():
    ring = [[0, 0, 5], [1, 0, 5], [0, 1, 5], [0, 0, 5]]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Point", "coordinates": [0, 0]},
            },
            {
                "type": "Feature",
                "properties": {"name": "tri"},
                "geometry": {"type": "Polygon", "coordinates": [ring]},
            },
        ],
    }
    with pytest.warns(DivrouteWarning, match=r"1 feature not read \(Point; the first is "
                                             r"feature 0\): only polygons make the domain"):
        d = Domain.from_geojson(fc)
    assert d.name == "tri" and d.area == pytest.approx(0.5)


def test_geojson_lines_are_refused_as_walls_that_block_nothing():
    """A FeatureCollection's lines would be walls if read: refused, naming them (read as
    nothing, a route went straight through them); a GeometryCollection and a feature
    without geometry are not read, with the Point's warning."""
    floor = {"type": "Feature", "properties": {},
             "geometry": shapely.geometry.mapping(shapely.box(0, 0, 20, 10))}
    wall = {"type": "Feature", "properties": {},
            "geometry": {"type": "LineString", "coordinates": [[10, 0], [10, 8]]}}
    walls = {"type": "Feature", "properties": {},
             "geometry": {"type": "MultiLineString", "coordinates": [[[5, 10], [5, 2]]]}}
    with pytest.raises(InvalidDomainError, match=r"has 2 line features \(LineString, "
                                                 r"MultiLineString: features 1, 2\): divroute "
                                                 r"reads free space"):
        Domain.from_geojson({"type": "FeatureCollection", "features": [floor, wall, walls]})
    other = [{"type": "Feature", "properties": {}, "geometry": None},
             {"type": "Feature", "properties": {},
              "geometry": {"type": "GeometryCollection", "geometries": []}}]
    with pytest.warns(DivrouteWarning, match=r"2 features not read \(GeometryCollection, "
                                             r"None; the first is feature 1\)"):
        d = Domain.from_geojson({"type": "FeatureCollection", "features": [floor, *other]})
    assert d.area == 200.0


def test_geojson_in_degrees_gets_a_warning_and_metres_do_not():
    def square(x, y, side):
        return {"type": "Polygon", "coordinates": [[[x, y], [x + side, y], [x + side, y + side],
                                                    [x, y + side], [x, y]]]}

    with pytest.warns(DivrouteWarning, match=r"longitude/latitude \(x 2\.34123\.\.2\.36247"):
        Domain.from_geojson(square(2.3412345, 48.8523456, 0.0212345))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for x, y, side in ((0, 0, 20), (100, 50, 20), (0, 0, 0.5), (2.3412345, 48.85, 2.0),
                           (3.0, 12.0, 0.8)):
            Domain.from_geojson(square(x, y, side))  # metres (or a continent): no warning


def test_feature_collection_with_several_polygons_needs_component():
    feats = [
        {
            "type": "Feature",
            "properties": {},
            "geometry": shapely.geometry.mapping(shapely.box(0, 0, 1, 1)),
        },
        {
            "type": "Feature",
            "properties": {},
            "geometry": shapely.geometry.mapping(shapely.box(2, 0, 5, 1)),
        },
    ]
    fc = {"type": "FeatureCollection", "features": feats}
    with pytest.raises(
        InvalidDomainError, match="2 polygonal features makes 2 separate free areas; pass "
    ):
        Domain.from_geojson(fc)
    assert Domain.from_geojson(fc, component="largest").area == pytest.approx(3.0)
    assert Domain.from_geojson(fc, component=(0.5, 0.5)).area == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ({"type": "Point", "coordinates": [0, 0]}, r"got 'Point'"),
        ({"type": "LineString", "coordinates": [[0, 0], [1, 1]]}, r"got 'LineString'"),
        ({"coordinates": []}, r"got None"),
        ({"type": "Polygon", "coordinates": []}, r"Polygon must be a non-empty list of rings"),
        ({"type": "Polygon", "coordinates": [[[0, 0], [1, 1]]]}, r"fewer than 3 distinct"),
        ({"type": "MultiPolygon", "coordinates": 3}, r"MultiPolygon has no coordinates"),
        ({"type": "Feature", "geometry": None}, r"Feature has no geometry"),
        (
            {"type": "FeatureCollection", "features": []},
            r"FeatureCollection has no polygonal feature \(no features\)",
        ),
        ([1, 2], r"got list"),
        ("{not json", r"not valid JSON.*line 1, column 2"),
        ("[]", r"got list"),
    ],
)
def test_from_geojson_invalid(obj, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain.from_geojson(obj)


def _fc(*polys):
    return {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": None, "geometry": shapely.geometry.mapping(g)}
        for g in polys]}


def test_polygons_inside_others_are_obstacles(tmp_path):
    """A room and one polygon per obstacle (the usual layout of a FeatureCollection): the
    obstacles are cut out, by dict, text, WKT and file alike (files kept only the largest
    polygon, so routes crossed the obstacles)."""
    from divroute.maps import read_domain

    room, box = shapely.box(0, 0, 10, 6), shapely.box(2, 2, 4, 4)
    wall = shapely.box(0, 5, 3, 6)  # inside, along the wall: a notch
    fc = _fc(room, box, wall)
    path = tmp_path / "room.geojson"
    path.write_text(json.dumps(fc))
    mp = shapely.MultiPolygon([room, box, wall])  # invalid for GEOS, common in files
    for d in (Domain.from_geojson(fc), Domain.from_geojson(json.dumps(fc)),
              Domain.from_wkt(mp.wkt), Domain.from_shapely(mp), read_domain(path)):
        assert d.area == pytest.approx(60 - 4 - 3)
        assert len(d.holes) == 1
        assert not d.contains((3.0, 3.0)) and d.contains((5.0, 3.0))
        assert not d.contains((1.0, 5.5))
    # Many obstacles, in any order, the room among them; a repeat of the room is dropped.
    rng = np.random.default_rng(0)
    cells = rng.choice(90 * 50, 300, replace=False)
    boxes = [shapely.box(1 + 0.1 * (c % 90) * 1.0, 0.5 + 0.1 * (c // 90), 1.05 + 0.1 * (c % 90),
                         0.55 + 0.1 * (c // 90)) for c in cells]
    polys = boxes[:100] + [room] + boxes[100:] + [room]
    d = Domain.from_geojson(_fc(*polys))
    assert len(d.holes) == 300
    assert d.area == pytest.approx(60 - 300 * 0.05 * 0.05)


def test_polygons_side_by_side_are_joined_and_islands_are_separate():
    left, right = shapely.box(0, 0, 6, 6), shapely.box(6, 0, 10, 6)
    d = Domain.from_geojson(_fc(left, right))  # two rooms sharing a wall's edge
    assert d.area == pytest.approx(60) and not d.holes
    assert d.contains((6.0, 3.0))
    # room > obstacle > island: the island is free again, apart from the room.
    room, obstacle, island = shapely.box(0, 0, 10, 10), shapely.box(2, 2, 8, 8), \
        shapely.box(4, 4, 6, 6)
    fc = _fc(island, room, obstacle)
    with pytest.raises(InvalidDomainError, match="makes 2 separate free areas"):
        Domain.from_geojson(fc)
    big = Domain.from_geojson(fc, component="largest")
    assert big.area == pytest.approx(100 - 36) and len(big.holes) == 1
    assert Domain.from_geojson(fc, component=(5, 5)).area == pytest.approx(4)


def test_polygons_that_overlap_without_nesting_are_refused():
    fc = _fc(shapely.box(0, 0, 6, 6), shapely.box(4, 0, 10, 6))
    with pytest.raises(InvalidDomainError, match="polygons 0 and 1 overlap without one lying "
                                                 "inside the other"):
        Domain.from_geojson(fc, component="largest")


def test_multipolygon_component_selection():
    mp = shapely.MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 0, 5, 1)])
    with pytest.raises(InvalidDomainError,
                       match=r"MultiPolygon makes 2 separate.*component='largest'"):
        Domain.from_shapely(mp)
    assert Domain.from_shapely(mp, component="largest").bounds == (2.0, 0.0, 5.0, 1.0)
    assert Domain.from_shapely(mp, component=(0.5, 0.5)).bounds == (0.0, 0.0, 1.0, 1.0)
    with pytest.raises(InvalidDomainError, match=r"no part .* contains the point \(10, 10\)"):
        Domain.from_shapely(mp, component=(10, 10))
    for bad in ("smallest", (1, 2, 3), (np.nan, 0.0), object()):
        with pytest.raises(ParameterError, match="component must be"):
            Domain.from_shapely(mp, component=bad)
    gj = shapely.geometry.mapping(mp)
    assert Domain.from_geojson(gj, component="largest").area == pytest.approx(3.0)
    assert Domain.from_wkt(mp.wkt, component=(4, 0.5)).area == pytest.approx(3.0)


def test_invalid_multipolygon_part_is_named():
    bowtie = shapely.Polygon([(10, 0), (12, 2), (12, 0), (10, 2)])
    mp = shapely.MultiPolygon([shapely.box(0, 0, 1, 1), bowtie])
    with pytest.raises(
        InvalidDomainError, match=r"MultiPolygon part 1: outer ring self-intersects"
    ):
        Domain.from_shapely(mp, component="largest")


@pytest.mark.parametrize(
    ("geom", "match"),
    [
        (shapely.Point(0, 0), r"got a Point"),
        (shapely.LineString([(0, 0), (1, 1)]), r"got a LineString"),
        (shapely.Polygon(), r"Polygon is empty"),
        ([(0, 0), (1, 0), (0, 1)], r"got list"),
    ],
)
def test_from_shapely_invalid(geom, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain.from_shapely(geom)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"WKT text is empty"),
        ("POLYGON ((0 0, 1 0", r"cannot parse WKT"),
        ("POINT (1 2)", r"got a Point"),
        ("POLYGON ((0 0, 1 1, 0 0))", r"fewer than 3 distinct"),
        ("POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))", r"self-intersects at \(1, 1\)"),
        ("POLYGON ((0 0, 1 nan, 0 1, 0 0))", r"vertex 1 \[1.0, nan\] is not finite"),
        ("POLYGON EMPTY", r"the Polygon is empty"),
        (42, r"expected WKT text \(str\), got int"),
    ],
)
def test_from_wkt_invalid(text, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain.from_wkt(text)


def test_from_wkt_accepts_3d_coordinates():
    d = Domain.from_wkt("POLYGON Z ((0 0 1, 1 0 1, 0 1 1, 0 0 1))")
    assert d.outer.shape == (3, 2)


# ---- files ---------------------------------------------------------------------------------


def test_file_round_trips(tmp_path, square_with_holes):
    gj = tmp_path / "room.geojson"
    gj.write_text(json.dumps(square_with_holes.to_geojson()))
    d = Domain.from_file(gj)
    assert d == square_with_holes and d.name == "room"
    js = tmp_path / "feat.json"
    js.write_text(json.dumps(square_with_holes.to_geojson(feature=True)))
    assert Domain.from_file(str(js)).name == "sq"
    wkt = tmp_path / "room.wkt"
    wkt.write_text(square_with_holes.to_wkt() + "\n")
    assert Domain.from_file(wkt, name="given") == square_with_holes
    assert Domain.from_file(wkt, name="given").name == "given"


def test_file_errors(tmp_path):
    with pytest.raises(ModelFileError, match=r"missing\.wkt: domain file not found"):
        Domain.from_file(tmp_path / "missing.wkt")
    with pytest.raises(ModelFileError, match=r"room\.txt: unsupported suffix '\.txt'"):
        Domain.from_file(tmp_path / "room.txt")
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(ModelFileError, match=r"dir\.json"):
        Domain.from_file(tmp_path / "dir.json")
    (tmp_path / "empty.geojson").write_text("  \n")
    with pytest.raises(InvalidDomainError, match=r"empty\.geojson: domain file is empty"):
        Domain.from_file(tmp_path / "empty.geojson")
    (tmp_path / "garbled.json").write_text('{"type": "Polygon", "coord')
    with pytest.raises(InvalidDomainError, match=r"garbled\.json: GeoJSON text is not valid JSON"):
        Domain.from_file(tmp_path / "garbled.json")
    (tmp_path / "garbled.wkt").write_text("POLYGON ((0 0, 1")
    with pytest.raises(InvalidDomainError, match=r"garbled\.wkt: cannot parse WKT"):
        Domain.from_file(tmp_path / "garbled.wkt")
    (tmp_path / "binary.wkt").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InvalidDomainError, match=r"binary\.wkt: domain file is not UTF-8"):
        Domain.from_file(tmp_path / "binary.wkt")
    (tmp_path / "bad.wkt").write_text("POLYGON ((0 0, 2 2, 2 0, 0 2, 0 0))")
    with pytest.raises(InvalidDomainError, match=r"bad\.wkt: outer ring self-intersects"):
        Domain.from_file(tmp_path / "bad.wkt")
    with pytest.raises(InvalidDomainError, match="expected a file path, got int"):
        Domain.from_file(3)


# ---- as_domain -----------------------------------------------------------------------------


def test_as_domain_dispatch(tmp_path, square_with_holes):
    d = square_with_holes
    assert as_domain(d) is d
    assert as_domain(d.to_shapely()) == d
    assert as_domain(d.to_geojson()) == d
    assert as_domain(json.dumps(d.to_geojson())) == d
    assert as_domain("  " + d.to_wkt().lower()) == d
    path = tmp_path / "room.wkt"
    path.write_text(d.to_wkt())
    assert as_domain(path) == d and as_domain(str(path)).name == "room"
    assert as_domain(d.to_wkt(), name="x").name == "x"


@pytest.mark.parametrize(
    ("obj", "exc", "match"),
    [
        (42, InvalidDomainError, r"cannot make a Domain from type int"),
        (b"POLYGON", InvalidDomainError, r"from type bytes"),
        (None, InvalidDomainError, r"from type NoneType"),
        ("  ", InvalidDomainError, r"from an empty string"),
        (np.array(SQUARE), InvalidDomainError, r"from type ndarray"),
        ("LINESTRING (0 0, 1 1)", InvalidDomainError, r"got a LineString"),
        ("no_such_file.geojson", ModelFileError, r"no_such_file\.geojson"),
    ],
)
def test_as_domain_rejects(obj, exc, match):
    with pytest.raises(exc, match=match):
        as_domain(obj)


# ---- properties ----------------------------------------------------------------------------


@st.composite
def star_polygons(draw):
    """A star-shaped polygon around a centre: angular gaps < pi, radii in [0.3, 1]."""
    n = draw(st.integers(3, 30))
    gaps = np.array(draw(st.lists(st.floats(1.0, 1.5), min_size=n, max_size=n)))
    theta = draw(st.floats(0, 2 * np.pi)) + np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    scale = 10.0 ** draw(st.integers(-12, 12))
    centre = np.array(draw(st.tuples(st.floats(-10, 10), st.floats(-10, 10)))) * scale
    P = centre + scale * np.c_[r * np.cos(theta), r * np.sin(theta)]
    if draw(st.booleans()):
        P = P[::-1]
    return P, centre, scale


@settings(max_examples=150, deadline=None)
@given(star_polygons())
def test_star_polygons_are_valid_and_normalised(data):
    P, centre, scale = data
    d = Domain(P)
    assert signed_area(d.outer - d.outer.min(axis=0)) > 0
    assert d.outer.shape == P.shape
    first = d.outer[0]
    assert all((x, y) >= tuple(first) for x, y in d.outer.tolist())
    assert d.area == pytest.approx(shapely.Polygon(P).area, rel=1e-9)
    assert d.contains(centre)
    assert not d.contains(centre + 3 * scale)
    # Normalisation is canonical: any rotation or reversal of the input gives the same domain.
    assert Domain(np.roll(P, 1, axis=0)[::-1]) == d


@settings(max_examples=50, deadline=None)
@given(star_polygons())
def test_star_polygon_conversions_round_trip(data):
    P, _, _ = data
    d = Domain(P)
    assert Domain.from_wkt(d.to_wkt()) == d
    with warnings.catch_warnings():  # a small star far from (0, 0) may look like degrees
        warnings.filterwarnings("ignore", "GeoJSON coordinates look like", DivrouteWarning)
        assert Domain.from_geojson(json.dumps(d.to_geojson())) == d
    assert Domain.from_shapely(d.to_shapely()) == d


@settings(max_examples=60, deadline=None)
@given(star_polygons(), st.floats(0.05, 0.25))
def test_scaled_copy_is_a_valid_hole(data, shrink):
    P, centre, scale = data
    hole = centre + shrink * (P - centre)
    d = Domain(P, [hole])
    assert d.n_holes == 1 and signed_area(d.holes[0] - d.holes[0].min(axis=0)) < 0
    assert d.area == pytest.approx(shapely.Polygon(P).area * (1 - shrink**2), rel=1e-9)
    assert not d.contains(centre)


def test_near_boundary_with_a_vanishing_distance_takes_the_exact_query(square_with_holes):
    """Distances so small that the samples' count overflows: the exact query, no numpy
    error."""
    d = square_with_holes
    P = [(0.5, 0.5), (0.0, 2.0), (1.0, 1.5)]
    for r in (3e-19, 1e-300, 5e-324):
        np.testing.assert_array_equal(d.near_boundary(P, r), d.boundary_distance(P) < r)


def test_shapely_rings_are_taken_where_rings_are_wanted():
    """A hole (or the outer ring) given as a shapely LinearRing, or a Polygon without holes,
    is its coordinates; other geometries are refused, naming what came."""
    outer = [(0, 0), (10, 0), (10, 10), (0, 10)]
    box = [(2, 2), (4, 2), (4, 4), (2, 4)]
    want = Domain(outer, [box, [(6, 6), (8, 6), (8, 8)]])
    got = Domain(shapely.LinearRing(outer),
                 [shapely.LinearRing(box), shapely.Polygon([(6, 6), (8, 6), (8, 8)])])
    assert got == want
    assert Domain(outer, [shapely.LineString([*box, box[0]])]) == Domain(outer, [box])
    for bad, what in ((shapely.Point(1, 1), "a Point"),
                      (shapely.Polygon(box, [[(2.5, 2.5), (3, 2.5), (3, 3)]]),
                       "a Polygon with holes"),
                      (shapely.LineString(box), "a LineString, not closed")):
        with pytest.raises(InvalidDomainError, match=f"hole 0 must be a ring: .*, got {what}$"):
            Domain(outer, [bad])
