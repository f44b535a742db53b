"""Arguments of the Python API as users pass them (a QA sweep of the API): shapes that were
silently re-read, options that were silently ignored, and errors that escaped the family."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest

import divroute
from divroute import Domain, OutsideDomainError, ParameterError, plotting
from divroute.errors import ModelFileError
from divroute.maps import read_domain
from divroute.path import paths_to_csv, paths_to_geojson

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
HOLE = [(4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)]
A, B = (1.0, 1.0), (9.0, 9.0)


@pytest.fixture(scope="module")
def planner():
    return divroute.build(Domain(np.array(SQUARE), [np.array(HOLE)]), vertices=1500, coords=8,
                          sites=30)


# -- points are never reshaped -----------------------------------------------------------------

def test_poses_are_refused_not_read_as_other_points(planner):
    poses = np.array([[1.0, 1.0, 1.1], [7.0, 6.0, 0.1]])  # (x, y, yaw): (7, 6) is inside
    for call in (lambda: planner.check_inside(poses),
                 lambda: planner.segments_inside(poses, poses),
                 lambda: planner.coordinates_at(poses)):
        with pytest.raises(ParameterError, match=r"got shape \(2, 3\)"):
            call()


def test_transposed_points_are_refused(planner):
    P = np.array([[1.0, 1.0], [5.0, 5.0], [9.0, 9.0]])  # the middle one is in the hole
    with pytest.raises(OutsideDomainError, match=r"\(5, 5\)"):
        planner.check_inside(P)
    with pytest.raises(ParameterError, match=r"got shape \(2, 3\)"):
        planner.check_inside(P.T)


def test_segments_need_one_end_each(planner):
    with pytest.raises(ParameterError, match="one point per segment, got 2 and 1"):
        planner.segments_inside([A, B], [A])
    with pytest.raises(ParameterError, match=r"^p must be an .* got shape \(3,\)"):
        planner.segment_inside((1.0, 1.0, 0.0), B)
    # Answers one per segment, the right way round.
    got = planner.segments_inside([A, A], [(1.0, 9.0), B])
    assert got.tolist() == [True, False]


@pytest.mark.parametrize(("points", "match"), [
    ([(1.0, 2.0), (True, 3.0)], r"\(True is not a number\)"),  # a mistake, not 1
    ([("1", "2")], r"\('1' is not a number\)"),
    ([[1.0, 1.0], [2.0]], "rows of unequal length"),
    ([[1 + 5j, 1.0]], r"\(\(1\+5j\) is not a number\)"),
    (np.array([[1 + 5j, 1.0]]), "complex values"),
    (np.ma.masked_array([[1.0, 1.0], [2.0, 2.0]], mask=[[0, 0], [1, 0]]), "masked entries"),
])
def test_points_are_numbers_only(planner, points, match):
    with pytest.raises(ParameterError, match=match):
        planner.coordinates_at(points)
    with pytest.raises(ParameterError, match=match):
        planner.distance(A, points)


def test_points_in_any_number_type_are_the_same_points(planner):
    want = planner.coordinates_at(np.array([[1.0, 2.0], [3.0, 1.5]]))
    for same in ([(1, 2), (3, 1.5)], [(np.float32(1), np.int64(2)), (3, 1.5)],
                 np.ma.masked_array([[1.0, 2.0], [3.0, 1.5]])):
        np.testing.assert_array_equal(planner.coordinates_at(same), want)


# -- targets and tables ------------------------------------------------------------------------

def test_boundary_vertex_target_is_refused_as_a_boundary_point_is(planner):
    b = int(np.flatnonzero(planner.mesh.is_boundary)[0])
    i = int(np.flatnonzero(~planner.mesh.is_boundary)[0])
    for call in (planner.distance_field, lambda t: planner.distance(t, [A]),
                 planner.critical_points):
        with pytest.raises(OutsideDomainError, match=f"vertex {b} .* is a boundary vertex"):
            call(b)
        call(i)  # an interior vertex is a target


def test_table_route_from_a_point_to_itself_stays_put(planner, tmp_path):
    table = divroute.load_table(planner.export_table(tmp_path / "t.npz"))
    for taut in (False, True):
        r = table.route((3.0, 8.5), (3.0, 8.5), taut=taut)
        assert r.reached and r.length == 0.0 and r.points.tolist() == [[3.0, 8.5]]
    # and as the planner does it
    assert planner.route((3.0, 8.5), (3.0, 8.5), method="graph").length == 0.0


@pytest.mark.parametrize("end", [("1", "1"), (True, True), (np.nan, 1.0)])
def test_table_takes_route_ends_as_the_planner_does(planner, tmp_path, end):
    table = divroute.load_table(planner.export_table(tmp_path / "t.npz"))
    with pytest.raises(divroute.DivrouteError) as want:
        planner.route(end, B, method="graph")
    with pytest.raises(type(want.value), match="^start ") as got:
        table.route(end, B)
    assert str(got.value) == str(want.value)


# -- options ---------------------------------------------------------------------------------

def test_optimal_with_a_huge_memory_limit_is_no_limit(planner):
    want = planner.route(A, B, method="optimal", memory_limit=None)
    got = planner.route(A, B, method="optimal", memory_limit=1e30)
    np.testing.assert_array_equal(got.points, want.points)
    for method in ("optimal", "full"):
        with pytest.raises(ParameterError, match="memory_limit .* integer beyond float64"):
            planner.route(A, B, method=method, memory_limit=10**400)


@pytest.mark.parametrize(("kw", "match"), [
    ({"partition": "edges", "max_segment_length": "1"}, "max_segment_length must be > 0, got '1'"),
    ({"basis": "gaussian", "width": 10**400}, "basis width .* integer beyond float64"),
    ({"map_options": [("inflate", 1.0)]}, "map_options must be a dict"),
    ({"progress": 1}, "progress must be a bool, got 1"),
    ({"progress": "yes"}, "progress must be a bool"),
    ({"sites": [(1.0, 1.0), (9.0, 9.0)], "site_method": "random"},
     "^site_method chooses sites by number; given the sites themselves, leave it out"),
])
def test_build_refuses_before_the_build(kw, match):
    with pytest.raises(ParameterError, match=match):
        divroute.build("disk", vertices=1000, coords=8, **kw)


def test_build_graph_with_sites_refuses_a_site_choice(planner):
    for kw, match in (({"method": "random"}, "^method chooses .* leave it out"),
                      ({"seed": 3}, "^seed chooses"),
                      ({"method": "random", "seed": 3}, "^method and seed choose .* them out")):
        with pytest.raises(ParameterError, match=match):
            planner.build_graph([(1.0, 1.0), (9.0, 9.0)], **kw)


def test_prepare_takes_one_method_by_name(planner):
    planner.prepare("mesh")  # one name, not the letters m, e, s, h
    with pytest.raises(ParameterError, match="method must be one of .* got 'bfs'"):
        planner.prepare(("mesh", "bfs"))
    with pytest.raises(ParameterError, match="methods must be method names"):
        planner.prepare(3)


def test_map_options_for_another_kind_of_file_are_refused(tmp_path):
    (tmp_path / "m.map").write_text("type octile\nheight 3\nwidth 3\nmap\n...\n...\n...\n")
    (tmp_path / "d.geojson").write_text(json.dumps(
        {"type": "Polygon", "coordinates": [[[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]]}))
    read_domain(tmp_path / "m.map", water="passable")
    with pytest.raises(ParameterError, match=r"unknown applies only to ROS .* not to m\.map"):
        read_domain(tmp_path / "m.map", unknown="free")
    with pytest.raises(ParameterError, match=r"water applies only to Moving AI .* d\.geojson"):
        read_domain(tmp_path / "d.geojson", water="passable")
    (tmp_path / "folder.map").mkdir()
    with pytest.raises(ModelFileError, match=r"folder\.map is a folder, not a map file"):
        read_domain(tmp_path / "folder.map")


# -- export and figures ------------------------------------------------------------------------

def test_exports_take_one_result_or_any_iterable(planner):
    r = planner.route(A, B)
    one = paths_to_geojson(r)
    assert len(one["features"]) == 1
    assert paths_to_geojson(x for x in [r, r])["features"][1]["properties"]["path"] == 1
    assert paths_to_csv(r) == paths_to_csv([r])
    with pytest.raises(ParameterError, match="one dict per path: 1 for 2 paths"):
        paths_to_geojson([r, r], properties=[{}])
    with pytest.raises(ParameterError, match=r"properties\[1\] must be a dict, got str"):
        paths_to_geojson([r, r], properties=[{}, "x"])
    with pytest.raises(ParameterError, match=r"paths\[0\] must be a PathResult, got tuple"):
        paths_to_csv([(1, 2)])


def test_figure_arguments_are_checked(planner, tmp_path):
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    field = planner.distance_field(A)
    for kw, match in (({"scale": "bogus"}, "scale must be one of rank, log, linear"),
                      ({"isolines": -1}, "isolines must be an integer >= 0"),
                      ({"isolines": 2.5}, "isolines must be an integer")):
        with pytest.raises(ParameterError, match=match):
            plotting.plot_field(planner.mesh, field, ax, **kw)
    with pytest.raises(ParameterError, match=r"one number per mesh vertex \(\d+\), got shape"):
        plotting.plot_field(planner.mesh, field[:-1], ax)
    plotting.plot_field(planner.mesh, field, ax, isolines=False)
    m = planner.graph.m
    for site in (m, -1, 1.0):
        with pytest.raises(ParameterError, match=f"site must be a site index 0..{m - 1}"):
            plotting.plot_local_voronoi(planner, site, ax)
    with pytest.raises(ParameterError, match="graph must be a routing graph"):
        plotting.plot_graph(None, ax)
    paths = plotting.plot_paths(planner, B, A, ax, method="mesh", show_field=False)
    assert len(paths) == 1 and paths[0].reached  # one source alone is one source
    out = tmp_path / "f.png"
    for dpi in (0, 1e6, float("nan")):
        with pytest.raises(ParameterError, match="dpi must be a positive number"):
            plotting.save_figure(fig, out, dpi=dpi)
    assert not out.exists() and not list(tmp_path.iterdir())
    with pytest.raises(ParameterError, match="fig must be a matplotlib Figure, got NoneType"):
        plotting.save_figure(None, out)
    plt.close(fig)


# -- results ---------------------------------------------------------------------------------

def test_raw_path_is_the_path_when_not_pulled_taut_near_the_boundary():
    p = divroute.build("disk", vertices=3000)
    ring = np.asarray(p.domain.loops[0])
    rng = np.random.default_rng(0)
    in_sliver = 0
    for k in range(0, len(ring), 3):
        a = ring[k] + (ring[(k + 1) % len(ring)] - ring[k]) * rng.uniform(0.2, 0.8)
        start = a * (1 - 2e-6)  # between the domain's ring and the meshed ring, mostly
        in_sliver += int(p.mesh.locator.find(start[None])[0] < 0)
        for method in ("mesh", "descent", "astar"):
            r = p.route(start, (0.1, -0.2), method=method, taut=False)
            np.testing.assert_array_equal(r.raw_points, r.points)
            assert r.raw_length == r.length
    assert in_sliver > 5


def test_options_are_kept_in_plain_types(planner):
    r = planner.route(A, B, method="harmonic", log_space=np.True_)
    assert r.info["log_space"] is True and r.stats()["log_space"] is True
    assert planner.route(A, B, method="descent", max_steps=np.int64(5000)).reached


def test_map_option_beyond_float64_is_a_parameter_error(tmp_path):
    (tmp_path / "m.map").write_text("type octile\nheight 3\nwidth 3\nmap\n...\n...\n...\n")
    with pytest.raises(ParameterError, match="inflate must be a finite number >= 0, got an "
                                             "integer beyond float64"):
        read_domain(tmp_path / "m.map", inflate=10**400)
    with pytest.raises(ParameterError, match="inflate must be a finite number >= 0, got -1"):
        read_domain(tmp_path / "m.map", inflate=-1)


def test_a_tiny_gaussian_width_is_quiet_and_gives_each_vertex_its_segment():
    # Narrower than any vertex spacing, each boundary vertex falls back to its own segment,
    # as at a width where nothing overflows yet (filterwarnings=error: no overflow warning).
    narrow = divroute.build("disk", vertices=1000, coords=8, basis="gaussian", width=1e-6)
    tiny = divroute.build("disk", vertices=1000, coords=8, basis="gaussian", width=1e-300)
    np.testing.assert_array_equal(tiny.mesh.vertices, narrow.mesh.vertices)
    np.testing.assert_allclose(tiny.coordinates, narrow.coordinates, atol=1e-12)
    assert np.isfinite(tiny.coordinates).all()


def test_targets_are_numbers_only_as_route_ends_are(planner):
    for bad in (("1", "2"), (True, 2.0)):
        with pytest.raises(ParameterError, match="target must be a vertex index or an"):
            planner.distance_field(bad)
        with pytest.raises(ParameterError):
            planner.route(A, bad)


def test_a_custom_field_is_cached_once_per_function(planner, tmp_path):
    from divroute.divergence import custom

    def f(x):
        return -np.log(x)

    a = planner.field_evaluator(f)
    assert planner.field_evaluator(custom(f)) is a  # another Divergence of the same f


def test_empty_point_lists_and_iterators(planner):
    assert planner.coordinates_at([]).shape == (0, planner.n_coords)
    assert planner.segments_inside([], []).shape == (0,)
    planner.check_inside([])
    got = planner.coordinates_at(zip([1.0, 2.0], [1.0, 1.5]))
    np.testing.assert_array_equal(got, planner.coordinates_at([(1.0, 1.0), (2.0, 1.5)]))
    with pytest.raises(ParameterError, match=r"got 3\.0 \(one value, not points\)"):
        planner.coordinates_at(3.0)


def test_a_routing_table_is_drawn_as_a_graph(planner, tmp_path):
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    table = divroute.load_table(planner.export_table(tmp_path / "t.npz"))
    plotting.plot_graph(table, ax)
    plotting.save_figure(fig, tmp_path / "g.png", dpi="figure")
    assert (tmp_path / "g.png").stat().st_size > 0
