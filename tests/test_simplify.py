"""divroute.simplify: Douglas-Peucker that never grows the free space."""

import numpy as np
import pytest
import shapely
from _grids import perfect_maze

from divroute.maps.raster import _polygons, free_space
from divroute.simplify import restore_covered, ring_arrays, simplify_inside


def _free_spaces():
    """Seeded grid free spaces: random blocked cells (with the corner diamonds of the
    raster rules, so many small holes) and mazes of 1-cell corridors."""
    out = []
    for seed in range(8):
        G = np.random.default_rng(seed).random((40, 40)) > 0.25
        out += [p for p in _polygons(free_space(G)) if p.area >= 20]
    for seed in range(4):
        maze = perfect_maze(np.random.default_rng(seed), 41)
        out.append(max(_polygons(free_space(maze)), key=lambda p: p.area))
    return out


FREE_SPACES = _free_spaces()


@pytest.mark.parametrize("tol", [0.5, 1.0, 2.0])
def test_simplified_free_space_lies_within_the_given_one(tol):
    """On random grids and mazes: valid, the same rings, no point outside the given free
    space (a plain simplification hands obstacle slivers to it: checked below), fewer
    vertices, and its boundary within 2 tolerances of the given one (measured: 1.9)."""
    fewer = 0
    for p in FREE_SPACES:
        q = simplify_inside(p, tol)
        assert q.is_valid and len(q.interiors) == len(p.interiors)
        assert q.difference(p).area < 1e-9
        n_p, n_q = shapely.get_num_coordinates(p), shapely.get_num_coordinates(q)
        assert n_q <= n_p
        fewer += n_q < n_p
        assert shapely.hausdorff_distance(p.boundary, q.boundary) <= 2 * tol
    assert fewer >= len(FREE_SPACES) // 2
    # The plain simplification of the same free spaces does reach outside them: what the
    # test above would catch.
    outside = [shapely.simplify(p, tol, preserve_topology=True).difference(p).area
               for p in FREE_SPACES]
    assert max(outside) > 0.1


def test_restore_covered_refuses_rings_it_cannot_match():
    """A 'simplified' ring with a vertex not in its given ring: None (the callers then keep
    the exact rings)."""
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [1.0, 2.5], [0.0, 2.0]])
    assert restore_covered([square], [square[[0, 1, 2, 4]] + 0.5]) is None
    # Matched: the dropped corner (1, 2.5) is not covered by the square, so it stays out.
    kept = restore_covered([square], [square[[0, 1, 2, 4]]])
    assert kept is not None and len(kept[0]) == 4


def test_ring_arrays_round_trip():
    p = FREE_SPACES[0]
    rings = ring_arrays(p)
    assert len(rings) == 1 + len(p.interiors)
    assert shapely.Polygon(rings[0], rings[1:]).equals(p)
