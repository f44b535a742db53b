"""Occupancy grids to domains (divroute.maps.raster) and maps with many obstacles."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import divroute
from divroute.errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError
from divroute.maps import CORNER_CUT, free_space, grid_to_domain, read_domain
from divroute.planner import default_coords


def room(h=20, w=30):
    G = np.zeros((h, w), dtype=bool)
    G[1:-1, 1:-1] = True
    return G


def cells_union(G):
    """The plain reference: one box per free cell, united."""
    r, c = np.nonzero(G)
    return shapely.union_all(shapely.box(c, r, c + 1, r + 1))


def test_free_space_equals_plain_union_of_cells(rng):
    G = rng.random((40, 50)) > 0.25
    fast, plain = free_space(G), cells_union(G)
    pinches = int(_count_pinches(G))
    # Every pinch corner loses CORNER_CUT**2 of free area; elsewhere the two are identical.
    assert fast.area == pytest.approx(plain.area - pinches * CORNER_CUT**2, abs=1e-9)
    assert shapely.symmetric_difference(fast, plain).area == pytest.approx(
        pinches * CORNER_CUT**2, abs=1e-9)


def _plain_free_space(G):
    """The plain reference of free_space: GEOS's union of the cells minus the corner
    diamonds, collinear vertices dropped by the topology-preserving simplification."""
    r, c = np.nonzero(_pinch_mask(G))
    ring = np.array([[CORNER_CUT, 0], [0, CORNER_CUT], [-CORNER_CUT, 0], [0, -CORNER_CUT]])
    diamonds = shapely.polygons(np.column_stack([c, r])[:, None, :] + ring[None])
    return shapely.simplify(shapely.difference(cells_union(G), shapely.union_all(diamonds)),
                            1e-9, preserve_topology=True)


def _assert_same_polygon(fast, plain):
    assert shapely.get_num_coordinates(fast) == shapely.get_num_coordinates(plain)
    assert shapely.equals_exact(shapely.normalize(fast), shapely.normalize(plain), 1e-12)
    for poly in getattr(fast, "geoms", [fast]):
        for lr in [poly.exterior, *poly.interiors]:
            P = np.asarray(lr.coords)[:-1]
            a, b = P - np.roll(P, 1, axis=0), np.roll(P, -1, axis=0) - P
            assert np.all(np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) > 1e-6)


@pytest.mark.parametrize("blocked, shape", [(0.3, (40, 50)), (0.1, (60, 45)),
                                            (0.5, (50, 50)), (0.7, (30, 70))])
def test_free_space_keeps_only_corners(rng, blocked, shape):
    """The collinear vertices of the union are dropped, and only they: the same polygon,
    vertex for vertex, as GEOS's topology-preserving simplification of the plain union of
    the cells minus the corner diamonds. Dense clutter makes many components (at 50 % and
    70 % blocked) and holes that meet other holes or the border at corners."""
    G = rng.random(shape) > blocked
    _assert_same_polygon(free_space(G), _plain_free_space(G))


@pytest.mark.parametrize("name", ["checkerboard", "checkerboard-odd", "row", "column", "cell",
                                  "full", "frame", "diagonal", "maze", "rooms"])
def test_free_space_of_structured_grids(name):
    """Grids at the extremes: every corner a pinch (checkerboards), one cell wide, one cell,
    no blocked cell, a frame around one hole, cells touching only diagonally, a maze with
    corridors 1 wide (one long ring), rooms behind 1-cell walls."""
    i, j = np.indices((9, 9))
    G = {"checkerboard": (i + j) % 2 == 0, "checkerboard-odd": (i[:8] + j[:8]) % 2 == 1,
         "row": np.ones((1, 7), bool), "column": np.ones((5, 1), bool),
         "cell": np.ones((1, 1), bool), "full": np.ones((6, 4), bool),
         "frame": np.pad(np.zeros((3, 3), bool), 1, constant_values=True),
         "diagonal": np.eye(6, dtype=bool),
         "maze": None, "rooms": None}[name]
    if name == "maze":
        G = np.zeros((21, 21), bool)
        G[1::2, 1:-1] = True  # a serpentine: rows joined alternately at the right and left
        G[2::4, -2] = G[4::4, 1] = True
        G[-1] = False
    elif name == "rooms":
        G = np.ones((25, 25), bool)
        G[::8], G[:, ::8] = False, False
        G[4::8, ::8] = G[::8, 4::8] = True  # a door in the middle of every wall
        G[0], G[-1], G[:, 0], G[:, -1] = False, False, False, False
    _assert_same_polygon(free_space(G), _plain_free_space(G))


def _pinch_mask(G):
    P = np.pad(G, 1)
    a, b, c, d = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
    return ((a & d) & ~(b | c)) | ((b & c) & ~(a | d))


def _count_pinches(G):
    P = np.pad(G, 1)
    a, b, c, d = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
    return (((a & d) & ~(b | c)) | ((b & c) & ~(a | d))).sum()


def test_world_mapping_y_down_and_y_up():
    G = room(4, 6)  # free cells: rows 1-2, columns 1-4
    G[1, 1] = False  # one notch at row 1 (the second line of a file)
    down = grid_to_domain(G, cell=1.0, y_down=True)
    assert down.bounds == (1.0, 1.0, 5.0, 3.0)
    assert not down.contains((1.5, 1.5)) and down.contains((1.5, 2.5))
    up = grid_to_domain(G, cell=0.5, origin=(-2.0, 10.0), y_down=False)
    # Row 1 of 4 covers y in [y0 + 2 h, y0 + 3 h]: the notch is at the top-left.
    assert up.bounds == (-1.5, 10.5, 0.5, 11.5)
    assert not up.contains((-1.25, 11.25)) and up.contains((-1.25, 10.75))
    assert up.area == pytest.approx(7 * 0.25)


def test_yaw_rotates_about_the_origin():
    G = room(4, 6)
    d0 = grid_to_domain(G, cell=1.0, origin=(1.0, 2.0))
    d90 = grid_to_domain(G, cell=1.0, origin=(1.0, 2.0), yaw=np.pi / 2)
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    expect = shapely.transform(d0.to_shapely(), lambda P: (P - [1, 2]) @ R.T + [1, 2])
    assert shapely.symmetric_difference(expect, d90.to_shapely()).area < 1e-9
    assert d90.area == pytest.approx(d0.area)


def test_corner_touching_cells_are_separated():
    G = np.zeros((4, 4), dtype=bool)
    G[1, 1] = G[2, 2] = True
    geom = free_space(G)
    assert geom.geom_type == "MultiPolygon" and len(geom.geoms) == 2
    assert geom.area == pytest.approx(2 - CORNER_CUT**2)  # two quarter-diamonds
    # Two obstacles meeting at a corner inside a room make one hole with a simple ring.
    G = room(8, 8)
    G[3, 3] = G[4, 4] = False
    d = grid_to_domain(G, y_down=True)
    assert d.n_holes == 1 and not d.contains((4.0, 4.0))
    assert d.contains((3.5, 4.5)) and d.contains((4.5, 3.5))


def test_small_holes_filled_and_large_kept():
    G = room(30, 30)
    G[5, 5] = False  # a speck: 1 cell
    G[10:14, 10:14] = False  # a pillar: 16 cells
    assert grid_to_domain(G).n_holes == 2
    d = grid_to_domain(G, min_hole_area=4.0)
    assert d.n_holes == 1 and d.area == pytest.approx(28 * 28 - 16)


def test_inflate_shrinks_free_space_by_the_radius():
    G = room(22, 32)  # a 30 x 20 room in cells
    d = grid_to_domain(G, cell=0.1, inflate=0.25)
    assert d.area == pytest.approx((3.0 - 0.5) * (2.0 - 0.5))
    with pytest.raises(InvalidDomainError, match="no free space is left after inflating"):
        grid_to_domain(G, cell=0.1, inflate=1.5)


def test_component_largest_or_by_point():
    G = room(10, 21)
    G[:, 10] = False  # two rooms: columns 1-9 and 11-19; make the right one smaller
    G[1:4, 11:20] = False
    with pytest.warns(DivrouteWarning, match="kept the largest of 2 separate free areas"):
        big = grid_to_domain(G, y_down=True)
    assert grid_to_domain(G, y_down=True, component="largest") == big  # quietly
    assert big.contains((5.0, 5.0)) and not big.contains((15.0, 6.0))
    small = grid_to_domain(G, y_down=True, component=(15.0, 6.0))
    assert small.contains((15.0, 6.0)) and small.area == pytest.approx(9 * 5)
    with pytest.raises(InvalidDomainError, match=r"point \(10.5, 5\) is in no free component"):
        grid_to_domain(G, y_down=True, component=(10.5, 5.0))


def test_simplify_staircase():
    n = 40
    G = np.tril(np.ones((n, n), dtype=bool))  # a staircase diagonal
    exact = grid_to_domain(G, y_down=True)
    simple = grid_to_domain(G, y_down=True, simplify=1.0)
    assert len(simple.outer) < 10 < len(exact.outer)
    # Shrinking only (divroute.simplify): the line through the blocked corners, the triangle
    # of area n^2 / 2 of the n (n + 1) / 2 free cells; half a cell lost per step.
    assert exact.area == n * (n + 1) / 2
    assert simple.area == pytest.approx(n * n / 2, rel=1e-12)
    assert exact.to_shapely().buffer(1e-9).covers(simple.to_shapely())


@pytest.mark.parametrize("kwargs, exc, needle", [
    ({"cell": 0.0}, ParameterError, "cell size must be positive"),
    ({"inflate": -1.0}, ParameterError, "inflate must be >= 0"),
    ({"simplify": float("nan")}, ParameterError, "simplify must be a finite number"),
    ({"origin": (0, 0, 0)}, ParameterError, "origin must be a finite"),
    ({"component": "smallest"}, ParameterError, "component must be 'largest'"),
])
def test_bad_options(kwargs, exc, needle):
    with pytest.raises(exc, match=needle):
        grid_to_domain(room(), source="room.pgm", **kwargs)


def test_bad_grids():
    with pytest.raises(InvalidDomainError, match="m.map: no free space"):
        grid_to_domain(np.zeros((5, 5), dtype=bool), source="m.map")
    with pytest.raises(InvalidDomainError, match="must be 2-D"):
        grid_to_domain(np.ones(5, dtype=bool))
    with pytest.raises(ParameterError, match="boolean grid"):
        grid_to_domain(np.ones((5, 5)))


def warehouse(rows=9, cols=10):
    """A warehouse: rows x cols pillars of 2 x 2 cells in a walled hall."""
    G = room(4 * rows + 3, 4 * cols + 3)
    for i in range(rows):
        for j in range(cols):
            G[3 + 4 * i: 5 + 4 * i, 3 + 4 * j: 5 + 4 * j] = False
    return G


def test_default_coords_cover_every_loop_on_a_map_with_90_obstacles():
    dom = grid_to_domain(warehouse(), cell=0.1)
    assert dom.n_holes == 90
    # 91 loops: 100 coordinates (the most the default gives), a segment of its own for each.
    assert default_coords(dom) == 100
    assert default_coords(grid_to_domain(warehouse(rows=6), cell=0.1)) == 6 * 10 + 1 + 20
    assert default_coords(divroute.gallery.get("office")) == 30
    p = divroute.build(dom, vertices=12000)
    assert p.n_coords == 100 and p.partition.rule == "uniform"
    assert set(p.partition.loop.tolist()) == set(range(91))  # a segment on every loop
    assert np.abs(p.coordinates.sum(axis=1) - 1).max() < 1e-9
    a, b = (0.15, 0.15), (3.8, 3.5)  # corners of the hall, between pillars
    for method in ("mesh", "descent"):
        path = p.route(a, b, method=method)
        assert path.reached and dom.contains(path.raw_points, tol=1e-9).all()
        # Taut, it bends at pillar corners: on the boundary, never through a pillar.
        assert dom.to_shapely().buffer(1e-9).covers(shapely.LineString(path.points))
        assert path.length <= path.raw_length
    with pytest.raises(ParameterError, match="at least the number of boundary loops"):
        divroute.build(dom, vertices=12000, coords=30, partition="uniform")


def test_read_domain_polygon_files_inflate_and_suffixes(tmp_path):
    path = tmp_path / "hall.wkt"
    path.write_text("POLYGON ((0 0, 10 0, 10 6, 0 6, 0 0), (4 2, 6 2, 6 4, 4 4, 4 2))")
    d = read_domain(path)
    assert d.n_holes == 1 and d.name == "hall" and d.area == pytest.approx(56)
    grown = read_domain(path, inflate=0.5)
    assert grown.area == pytest.approx(9 * 5 - 3 * 3)
    with pytest.raises(InvalidDomainError, match="no free space is left"):
        read_domain(path, inflate=4.0)
    with pytest.raises(ModelFileError, match="unsupported map suffix '.txt'"):
        read_domain(tmp_path / "hall.txt")
    with pytest.raises(ParameterError, match="inflate must be a finite number >= 0"):
        read_domain(path, inflate=-1)


def test_grid_to_domains_one_union_for_many_points():
    from divroute.maps import raster

    G = room(10, 21)
    G[:, 10] = False  # two rooms
    pts = [(5.0, 5.0), (15.0, 5.0), (3.0, 3.0), (10.5, 5.0)]
    a, b, c, none = raster.grid_to_domains(G, pts, y_down=True)
    assert a is c and a is not b and none is None
    assert a.contains((5.0, 5.0)) and b.contains((15.0, 5.0)) and not a.contains((15.0, 5.0))
    assert a == grid_to_domain(G, y_down=True, component=(5.0, 5.0))
