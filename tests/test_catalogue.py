"""The bad-input catalogue: every public entry point, every CLI command, each bad input.

Each case asserts the documented exception class (or exit code) and a distinctive part of
the message; on the command line also that stderr is exactly one line without a traceback.
Sizes are small (meshes of 1,000-1,500 vertices, built once per module).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import shapely
from _files import rewrite_member

import divroute
from divroute import (
    DivrouteError,
    Domain,
    InvalidDomainError,
    ModelFileError,
    OutsideDomainError,
    ParameterError,
    ResourceLimitError,
    cli,
)
from divroute.maps import read_domain
from divroute.maps.movingai import read_movingai_map, read_scenarios
from divroute.maps.ros import read_ros_map

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
HOLE = [(4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0)]
A, B = (1.0, 1.0), (9.0, 9.0)  # inside, on opposite sides of the hole
METHODS = ("mesh", "descent", "graph", "dijkstra", "astar", "optimal", "harmonic", "diffusion",
           "full")


def square_domain(offset=0.0, scale=1.0) -> Domain:
    return Domain(offset + scale * np.array(SQUARE), [offset + scale * np.array(HOLE)])


@pytest.fixture(scope="module")
def planner():
    """The 10 x 10 square with a 2 x 2 square hole: boundaries exactly representable."""
    return divroute.build(square_domain(), vertices=1500, coords=8, sites=30)


@pytest.fixture(scope="module")
def bare():
    """The same domain without a routing graph."""
    return divroute.build(square_domain(), vertices=1000, coords=8)


# -- helpers ---------------------------------------------------------------------------------

def rewrite_header(src: Path, dst: Path, **fields) -> Path:
    def change(a):
        return np.array(json.dumps({**json.loads(str(a[()])), **fields}))

    return rewrite_member(src, dst, "__header__", change)


class _Unpickled:
    """Unpickling this creates ``marker``: a witness that a loader did unpickle."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


@pytest.fixture(scope="module")
def files(planner, bare, tmp_path_factory):
    """Good and bad model / table files, made once."""
    d = tmp_path_factory.mktemp("files")
    f = {"model": planner.save(d / "model.npz"), "nograph": bare.save(d / "nograph.npz"),
         "table": planner.export_table(d / "table.npz"), "dir": d / "folder.npz"}
    f["dir"].mkdir()
    (d / "empty.npz").write_bytes(b"")
    f["empty"] = d / "empty.npz"
    for kind in ("model", "table"):
        data = f[kind].read_bytes()
        f[f"half_{kind}"] = d / f"half_{kind}.npz"
        f[f"half_{kind}"].write_bytes(data[: len(data) // 2])
    f["text"] = d / "text.npz"
    f["text"].write_text("this is a text file, not a zip archive\n")
    f["foreign"] = d / "foreign.npz"
    np.savez(f["foreign"], a=np.random.default_rng(0).random(5), b=np.arange(4))
    f["npy"] = d / "array.npz"
    with open(f["npy"], "wb") as fh:  # an .npy file under an .npz name
        np.save(fh, np.arange(3))
    f["v_next"] = rewrite_header(f["model"], d / "v6.npz", version=6)
    f["vstr"] = rewrite_header(f["model"], d / "vstr.npz", version="1")
    f["table_v9"] = rewrite_header(f["table"], d / "table_v9.npz", version=9)
    f["shape"] = rewrite_member(f["model"], d / "shape.npz", "coordinates",
                                lambda a: np.zeros((5, 3)))
    f["tri"] = rewrite_member(f["model"], d / "tri.npz", "triangles",
                              lambda a: np.where(np.arange(a.size).reshape(a.shape) == 0,
                                                 10**6, a))
    f["edges"] = rewrite_member(f["model"], d / "edges.npz", "graph_edges",
                                lambda a: np.array([[0, 10**6]]))
    with zipfile.ZipFile(f["model"]) as zin, zipfile.ZipFile(d / "nocoords.npz", "w") as zout:
        for info in zin.infolist():
            if info.filename != "coordinates.npy":
                zout.writestr(info.filename, zin.read(info.filename))
    f["nocoords"] = d / "nocoords.npz"
    f["marker"] = d / "unpickled.marker"
    boom = np.array([_Unpickled(f["marker"])], dtype=object)
    for kind, name in (("model", "coordinates"), ("routing-table", "coords")):
        key = "object_model" if kind == "model" else "object_table"
        f[key] = d / f"{key}.npz"
        np.savez(f[key], __header__=np.array(json.dumps({"kind": kind, "version": 1})),
                 **{name: boom})
    with np.load(f["object_model"], allow_pickle=True) as z:  # the witness works ...
        z["coordinates"]
    assert f["marker"].exists()
    f["marker"].unlink()  # ... and is reset
    f["object_header"] = d / "object_header.npz"
    np.savez(f["object_header"], __header__=boom)
    return f


def run(argv, capsys):
    """``(exit code, stdout, stderr)`` of the CLI, argparse's SystemExit included."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def assert_cli_error(code, err, want, match):
    assert code == want, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    assert ("usage error" in err) if want == 2 else err.startswith("divroute: error: ")
    assert match in err, err


# -- domains ---------------------------------------------------------------------------------

BAD_DOMAINS = [
    ("bow-tie", [(0, 0), (1, 1), (1, 0), (0, 1)], (),
     r"outer ring self-intersects at \(0\.5, 0\.5\)"),
    ("collinear", [(0, 0), (1, 0), (2, 0)], (), "zero area: all 3 vertices lie on one line"),
    ("two vertices", [(0, 0), (1, 0)], (), "fewer than 3 distinct vertices"),
    ("one vertex", [(0, 0)], (), "fewer than 3 distinct vertices"),
    ("no vertices", [], (), r"must be a \(n, 2\) array of numbers, got shape \(0,\)"),
    ("repeated vertex", [(0, 0), (1, 0), (1, 1e-13), (1, 1), (0, 1)], (),
     r"vertex 2 \(1, 1e-13\) repeats vertex 1"),
    ("pinch: repeated non-adjacent vertex", [(0, 0), (2, 0), (1, 1), (2, 2), (0, 2), (1, 1)], (),
     "vertex 5 .* repeats vertex 2"),
    ("hole outside", SQUARE, [[(20, 20), (21, 20), (21, 21)]], "hole 0 lies outside the outer"),
    ("hole crossing outer", SQUARE, [[(9, 5), (11, 5), (11, 6), (9, 6)]],
     "hole 0 crosses the outer ring"),
    ("hole equal to outer", SQUARE, [SQUARE], "hole 0 touches the outer ring"),
    ("overlapping holes", SQUARE,
     [[(2, 2), (5, 2), (5, 5), (2, 5)], [(4, 4), (7, 4), (7, 7), (4, 7)]], "holes 0 and 1 cross"),
    ("nested holes", SQUARE, [[(1, 1), (9, 1), (9, 9), (1, 9)], [(3, 3), (5, 3), (5, 5), (3, 5)]],
     "hole 0 contains hole 1"),
    ("identical holes", SQUARE, [[(1, 1), (2, 1), (2, 2)], [(1, 1), (2, 1), (2, 2)]],
     "hole 0 contains hole 1"),
    ("NaN vertex", [(0, 0), (1, np.nan), (1, 1)], (), r"vertex 1 \[1\.0, nan\] is not finite"),
    ("inf vertex", [(0, 0), (1, np.inf), (1, 1)], (), "vertex 1 .* is not finite"),
    ("NaN in a hole", SQUARE, [[(1, 1), (2, np.nan), (2, 2)]], "hole 0: vertex 1 .* not finite"),
    ("beyond 1e150", [(0, 0), (1e200, 0), (0, 1e200)], (), "exceeds 1e\\+150"),
    ("extent below 1e-150", list(1e-160 * np.array(SQUARE)), (), "too small to compute with"),
    ("string", "hello", (), r"must be a \(n, 2\) array of numbers"),
    ("dict", {"type": "Polygon"}, (), r"must be a \(n, 2\) array of numbers"),
    ("None", None, (), r"must be a \(n, 2\) array of numbers"),
    ("3 columns", [(0, 0, 0), (1, 0, 0), (1, 1, 0)], (), r"got shape \(3, 3\)"),
    ("ragged", [(0, 0), (1, 0, 0), (1, 1)], (), r"is not a \(n, 2\) array of numbers"),
    ("strings as numbers", [("a", "b"), (1, 0), (1, 1)], (),
     r"array of numbers, got shape \(3, 2\)"),
    ("complex", np.array([1 + 1j, 2, 3j]), (), "complex128"),
    ("bools", np.array([[True, False], [False, True], [True, True]]), (), r"\(bool\)"),
    ("holes a string", SQUARE, "abc", "holes must be an iterable of .* got str"),
    ("holes an int", SQUARE, 5, "holes must be an iterable of .* got int"),
    ("holes one ring, not a list of rings", SQUARE, [(1, 1), (2, 1), (2, 2)],
     r"hole 0 must be a \(n, 2\) array"),
]


@pytest.mark.parametrize(("outer", "holes", "match"), [c[1:] for c in BAD_DOMAINS],
                         ids=[c[0] for c in BAD_DOMAINS])
def test_bad_domain(outer, holes, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain(outer, holes)


def test_domain_name_must_be_a_string():
    with pytest.raises(ParameterError, match="name must be a str or None, got int"):
        Domain(SQUARE, name=5)


def test_build_rejects_an_invalid_domain_before_meshing():
    with pytest.raises(InvalidDomainError, match="holes 0 and 1 cross"):
        divroute.build({"type": "Polygon", "coordinates": [
            [*SQUARE, SQUARE[0]], [(2, 2), (5, 2), (5, 5), (2, 5), (2, 2)],
            [(4, 4), (7, 4), (7, 7), (4, 7), (4, 4)]]}, vertices=1000, coords=8)


BAD_GEOJSON = [
    ("text not JSON", "not json", r"not valid JSON: Expecting value \(line 1, column 1\)"),
    ("dict without type", {"a": 1}, "expected a GeoJSON Polygon, MultiPolygon, .* got None"),
    ("Point", {"type": "Point", "coordinates": [0, 0]}, "got 'Point'"),
    ("Polygon without coordinates", {"type": "Polygon"}, "must be a non-empty list of rings"),
    ("coordinates a string", {"type": "Polygon", "coordinates": "abc"}, "non-empty list of rings"),
    ("ring of numbers", {"type": "Polygon", "coordinates": [[0, 0], [1, 1], [1, 0]]},
     r"outer ring must be a \(n, 2\) array"),
    ("bow-tie", {"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]},
     "self-intersects"),
    ("NaN in JSON text", '{"type":"Polygon","coordinates":[[[0,0],[1,NaN],[1,1]]]}', "not finite"),
    ("None", None, r"expected a GeoJSON object \(dict\), got NoneType"),
    ("list", [1, 2], r"expected a GeoJSON object \(dict\), got list"),
    ("JSON list text", "[1, 2]", r"expected a GeoJSON object \(dict\), got list"),
    ("Feature without geometry", {"type": "Feature"}, "Feature has no geometry object"),
    ("empty FeatureCollection", {"type": "FeatureCollection", "features": []},
     r"no polygonal feature \(no features\)"),
    ("FeatureCollection of points", {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [0, 0]}}]},
     r"no polygonal feature \(Point\)"),
    ("two parts, no component", {"type": "MultiPolygon", "coordinates": [
        [[[0, 0], [1, 0], [1, 1]]], [[[5, 5], [6, 5], [6, 6]]]]},
     "makes 2 separate free areas; pass component="),
]


@pytest.mark.parametrize(("obj", "match"), [c[1:] for c in BAD_GEOJSON],
                         ids=[c[0] for c in BAD_GEOJSON])
def test_bad_geojson(obj, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain.from_geojson(obj)


def test_bad_component():
    with pytest.raises(ParameterError, match="component must be None, 'largest' or"):
        Domain.from_geojson({"type": "Polygon", "coordinates": [SQUARE]}, component="smallest")


BAD_WKT = [
    ("truncated", "POLYGON ((0 0, 1", "cannot parse WKT 'POLYGON \\(\\(0 0, 1'"),
    ("not WKT", "hello world", "cannot parse WKT 'hello world'"),
    ("empty", "", "WKT text is empty"),
    ("None", None, r"expected WKT text \(str\), got NoneType"),
    ("a Point", "POINT (0 0)", "expected a Polygon or MultiPolygon, got a Point"),
    ("a LineString", "LINESTRING (0 0, 1 1)", "got a LineString"),
    ("a GeometryCollection", "GEOMETRYCOLLECTION (POLYGON ((0 0, 1 0, 1 1, 0 0)))",
     "got a GeometryCollection"),
    ("POLYGON EMPTY", "POLYGON EMPTY", "the Polygon is empty"),
    ("unclosed ring", "POLYGON ((0 0, 1 0, 1 1))", "do not form a closed linestring"),
    ("bow-tie", "POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))", "self-intersects"),
    ("NaN", "POLYGON ((0 0, 1 nan, 1 1, 0 0))", "vertex 1 .* is not finite"),
]


@pytest.mark.parametrize(("text", "match"), [c[1:] for c in BAD_WKT], ids=[c[0] for c in BAD_WKT])
def test_bad_wkt(text, match):
    with pytest.raises(InvalidDomainError, match=match):
        Domain.from_wkt(text)


@pytest.fixture
def domain_files(tmp_path):
    f = {"garbage": tmp_path / "g.geojson", "empty": tmp_path / "e.geojson",
         "wkt": tmp_path / "w.wkt", "txt": tmp_path / "x.txt", "binary": tmp_path / "b.geojson",
         "dir": tmp_path / "dir.geojson", "missing": tmp_path / "missing.geojson"}
    f["garbage"].write_text("{not json")
    f["empty"].write_text("  \n")
    f["wkt"].write_text("POLYGON ((0 0")
    f["txt"].write_text("POLYGON ((0 0, 1 0, 1 1, 0 0))")
    f["binary"].write_bytes(b"\xff\xfe\x00\x01garbage")
    f["dir"].mkdir()
    return f


@pytest.mark.parametrize(("key", "exc", "match"), [
    ("garbage", InvalidDomainError, r"g\.geojson: GeoJSON text is not valid JSON"),
    ("empty", InvalidDomainError, r"e\.geojson: domain file is empty"),
    ("wkt", InvalidDomainError, r"w\.wkt: cannot parse WKT"),
    ("binary", InvalidDomainError, "domain file is not UTF-8 text"),
    ("txt", ModelFileError, r"unsupported suffix '\.txt' \(use \.geojson, \.json, \.wkt\)"),
    ("dir", ModelFileError, r"dir\.geojson is a folder, not a map file"),
    ("missing", ModelFileError, r"missing\.geojson: domain file not found"),
])
def test_bad_domain_file(domain_files, key, exc, match):
    with pytest.raises(exc, match=match):
        Domain.from_file(domain_files[key])
    if key == "txt":  # build takes map files too (as `divroute build` does) and says so
        match = (r"x\.txt: unsupported map suffix '\.txt' \(use \.yaml, \.yml, \.map, "
                 r"\.geojson, \.json, \.wkt\)")
    with pytest.raises(exc, match=match):  # build reads files the same way
        divroute.build(domain_files[key], vertices=1000, coords=8)


@pytest.mark.parametrize("path", [None, 5])
def test_domain_file_path_of_wrong_type(path):
    with pytest.raises(InvalidDomainError, match="expected a file path, got"):
        Domain.from_file(path)


@pytest.mark.parametrize(("domain", "exc", "match"), [
    ("no such thing", ParameterError, "neither a gallery domain .* nor an existing file"),
    ("   ", ParameterError, "neither a gallery domain"),
    ("", InvalidDomainError, "cannot make a Domain from an empty string"),
    ("missing.yaml", ModelFileError, "ROS map YAML file not found"),
    ("missing.map", ModelFileError, "map file not found"),
    (Path("missing.wkt"), ModelFileError, "domain file not found"),
    ({"a": 1}, InvalidDomainError, "expected a GeoJSON Polygon"),
    (None, InvalidDomainError, "cannot make a Domain from type NoneType"),
    (5, InvalidDomainError, "cannot make a Domain from type int"),
    ([(0, 0), (1, 0), (1, 1)], InvalidDomainError, "cannot make a Domain from type list"),
    ("POLYGON ((0 0, 1", InvalidDomainError, "cannot parse WKT"),
    ("POINT (0 0)", InvalidDomainError, "expected a Polygon or MultiPolygon, got a Point"),
    ("{not json", InvalidDomainError, "GeoJSON text is not valid JSON"),
    ("[1, 2]", InvalidDomainError, r"expected a GeoJSON object \(dict\), got list"),
])
def test_build_bad_domain_argument(domain, exc, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(exc, match=match):
        divroute.build(domain, vertices=1000, coords=8)


# -- scale: huge and tiny coordinates work ----------------------------------------------------

@pytest.fixture(scope="module")
def unit_optimal(planner):
    return planner.route(A, B, method="optimal").length


@pytest.mark.parametrize(("offset", "scale"), [(1e12, 1.0), (0.0, 1e12), (0.0, 1e-12),
                                               (1e6, 1e-3), (1e12, 1e3)],
                         ids=["offset 1e12", "scale 1e12", "scale 1e-12", "offset 1e6 x 1e-3",
                              "offset 1e12 x 1e3"])
def test_huge_and_tiny_coordinates_route_correctly(offset, scale, unit_optimal):
    # Far from the origin the inside test once buffered to an empty polygon (every segment
    # "outside", optimal: NoPathError) and Qhull failed on the sites (QhullError).
    p = divroute.build(square_domain(offset, scale), vertices=1000, coords=8, sites=20)
    assert abs(p.coordinates.sum(axis=1) - 1).max() < 1e-9
    a, b = offset + scale * np.array(A), offset + scale * np.array(B)
    unit = shapely.Polygon(SQUARE, [HOLE]).buffer(1e-6)
    for method in METHODS:
        r = p.route(a, b, method=method)
        assert r.reached, method
        assert np.array_equal(r.points[0], a) and np.array_equal(r.points[-1], b), method
        assert p.segments_inside(r.points[:-1], r.points[1:]).all(), method
        # independently, back in unit coordinates
        assert unit.covers(shapely.LineString((r.points - offset) / scale)), method
        # Within what each method gives on this 1000-vertex mesh (measured over the five
        # cases and the unit one: dijkstra/astar <= 1.063 x the optimum, diffusion 1.158,
        # descent 1.184, full 1.214, harmonic 1.228, mesh 1.278, graph 1.558), not 2 x.
        bound = {"optimal": 1 + 1e-6, "dijkstra": 1.1, "astar": 1.1, "diffusion": 1.25,
                 "descent": 1.25, "full": 1.3, "harmonic": 1.3, "mesh": 1.35,
                 "graph": 1.7}[method]  # fmt: skip
        assert unit_optimal * (1 - 1e-6) <= r.length / scale <= bound * unit_optimal, method
    assert p.route(a, b, method="optimal").length / scale == pytest.approx(unit_optimal, rel=1e-6)
    assert p.check_greedy()["ok"]
    with pytest.raises(OutsideDomainError, match="outside the domain"):
        p.route(a, offset + scale * np.array([5.0, 5.0]))  # in the hole


def test_polygon_far_finer_than_the_mesh_is_simplified():
    th = np.linspace(0, 2 * np.pi, 50_000, endpoint=False)
    p = divroute.build(Domain(np.c_[np.cos(th), np.sin(th)]), vertices=1000, coords=8)
    assert abs(p.n_vertices - 1000) <= 150
    assert p.route((0.1, 0.1), (-0.5, 0.3), method="descent").reached


def test_jagged_polygon_beyond_the_mesh_size_is_refused():
    th = np.linspace(0, 2 * np.pi, 20_000, endpoint=False)
    r = 1 + 0.05 * (np.arange(20_000) % 2)  # a zigzag no simplification removes
    with pytest.raises(ParameterError, match="boundary alone needs .* more than vertices=1,000"):
        divroute.build(Domain(np.c_[r * np.cos(th), r * np.sin(th)]), vertices=1000, coords=8)


# -- queries ---------------------------------------------------------------------------------

BAD_POINTS = [
    ("outside", (20.0, 20.0), OutsideDomainError, r"\(20, 20\) is outside the domain"),
    ("on the outer edge", (0.0, 5.0), OutsideDomainError, r"\(0, 5\) is on the boundary"),
    ("on an outer vertex", (0.0, 0.0), OutsideDomainError, r"\(0, 0\) is on the boundary"),
    ("on the hole's edge", (4.0, 5.0), OutsideDomainError, r"\(4, 5\) is on the boundary"),
    ("on a hole vertex", (6.0, 6.0), OutsideDomainError, r"\(6, 6\) is on the boundary"),
    ("in the hole", (5.0, 5.0), OutsideDomainError, r"\(5, 5\) is outside .*in a hole"),
    ("NaN", (np.nan, 1.0), OutsideDomainError, r"\(nan, 1\.0\) is not a finite point"),
    ("NaN in a list", [1.0, np.nan], OutsideDomainError, r"\(1\.0, nan\) is not a finite point"),
    ("three numbers in a list", [1.0, 1.0, 1.0], ParameterError, r"got shape \(3,\)"),
    ("inf", (1.0, np.inf), OutsideDomainError, r"\(1\.0, inf\) is not a finite point"),
    ("three numbers", (1.0, 1.0, 1.0), ParameterError, r"got shape \(3,\)"),
    ("a scalar", 1.0, ParameterError, r"got 1\.0"),
    ("a (1, 2) array", np.array([[1.0, 1.0]]), ParameterError, r"got shape \(1, 2\)"),
    ("empty", (), ParameterError, r"got shape \(0,\)"),
    ("a string", "ab", ParameterError, "got 'ab'"),
    ("strings", ("a", "b"), ParameterError, r"got \('a', 'b'\)"),
    ("None", None, ParameterError, r"got None"),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("point", "exc", "match"), [c[1:] for c in BAD_POINTS],
                         ids=[c[0] for c in BAD_POINTS])
def test_route_bad_start_and_goal(planner, method, point, exc, match):
    tail = "" if exc is OutsideDomainError else r"must be an \(x, y\) point, "
    with pytest.raises(exc, match=f"start {tail}{match}"):
        planner.route(point, B, method=method)
    with pytest.raises(exc, match=f"goal {tail}{match}"):
        planner.route(A, point, method=method)


@pytest.mark.parametrize(("point", "exc", "match"), [c[1:] for c in BAD_POINTS],
                         ids=[c[0] for c in BAD_POINTS])
def test_distance_field_bad_target(planner, point, exc, match):
    if exc is ParameterError:
        match = "target must be a vertex index or an \\(x, y\\) point, " + match
    with pytest.raises(exc, match=match):
        planner.distance_field(point)


@pytest.mark.parametrize(("target", "match"), [
    (-1, "vertex index -1 is out of range 0.."), (10**9, "vertex index 1000000000 is out of"),
    (True, r"got True"), (3.0, r"got 3\.0")])
def test_distance_field_bad_vertex_index(planner, target, match):
    with pytest.raises(ParameterError, match=match):
        planner.distance_field(target)


@pytest.mark.parametrize(("points", "exc", "match"), [
    ([10**6], ParameterError, "vertex index 1000000 is out of range"),  # was an IndexError
    ([-1], ParameterError, "vertex index -1 is out of range"),  # was the last vertex, silently
    ([(20.0, 20.0)], OutsideDomainError, r"point \(20, 20\) is outside the domain"),
    ([(np.nan, 1.0)], OutsideDomainError, "is not finite"),
    ("ab", ParameterError, r"points must be an \(N, 2\) array of numbers"),
])
def test_distance_bad_points(planner, points, exc, match):
    with pytest.raises(exc, match=match):
        planner.distance(A, points)


@pytest.mark.parametrize(("points", "exc", "match"), [
    ((20.0, 20.0), OutsideDomainError, r"point \(20, 20\) is outside the domain"),
    ((5.0, 5.0), OutsideDomainError, r"point \(5, 5\) is outside the domain"),
    ([A, (20.0, 20.0)], OutsideDomainError, r"point \(20, 20\) is outside"),
    ((np.nan, 1.0), OutsideDomainError, r"\(nan, 1\.0\) is not finite"),
    ((1.0, 1.0, 1.0), ParameterError,
     r"points must be an \(N, 2\) array of \(x, y\) points or one \(x, y\) point, got shape "
     r"\(3,\)"),
    (np.zeros((3, 3)), ParameterError, r"got shape \(3, 3\)"),
    (None, ParameterError, r"points must be an \(N, 2\) array of numbers, got None"),
    ([(1.0, 2.0), (True, 3.0)], ParameterError, r"array of numbers"),  # True is no number
    ("ab", ParameterError, r"points must be an \(N, 2\) array of numbers"),
    ([(1, 2), (3,)], ParameterError, r"points must be an \(N, 2\) array of numbers"),
])
def test_coordinates_at_bad_points(planner, points, exc, match):
    with pytest.raises(exc, match=match):
        planner.coordinates_at(points)


def test_coordinates_at_on_the_boundary_is_the_boundary_data(planner):
    # Documented: only points outside the mesh raise; the boundary has its basis values.
    y = planner.coordinates_at((0.0, 5.0))
    assert np.count_nonzero(y) == 1 and y.max() == 1.0


@pytest.mark.parametrize(("method", "match"), [
    ("bfs", "method must be one of mesh, descent, .* got 'bfs'"),
    (None, "method must be one of .* got None"), (["mesh"], r"got \['mesh'\]")])
def test_route_unknown_method(planner, method, match):
    with pytest.raises(ParameterError, match=match):
        planner.route(A, B, method=method)


@pytest.mark.parametrize("method", ("mesh", "descent", "harmonic", "diffusion"))
@pytest.mark.parametrize(("divergence", "match"), [
    ("js", "divergence must be one of kl, rkl, hellinger, chi2, l2 or a callable f, got 'js'"),
    (5, "divergence must be a name or a callable, got int"),
    (lambda x: x * x, r"a divergence needs f\(1\) = 0, got f\(1\) = 1"),
    (lambda x: 1 - x * x, "must be strictly convex"),
])
def test_route_unknown_divergence(planner, method, divergence, match):
    with pytest.raises(ParameterError, match=match):
        planner.route(A, B, method=method, divergence=divergence)
    with pytest.raises(ParameterError, match=match):
        planner.distance_field(A, divergence=divergence)


def test_graph_route_refuses_another_divergence(planner):
    # The graph's greedy property holds for the divergence it was built with only.
    with pytest.raises(ParameterError, match="routing graph was built for divergence 'kl', not"):
        planner.route(A, B, method="graph", divergence="chi2")
    assert planner.route(A, B, method="graph", divergence="kl").reached


@pytest.mark.parametrize(("method", "options", "match"), [
    ("mesh", {"foo": 1}, "method 'mesh' takes no options, got 'foo'"),
    ("graph", {"max_steps": 10}, "method 'graph' takes no options"),
    ("descent", {"foo": 1}, "method 'descent' takes max_steps, got 'foo'"),
    ("descent", {"max_steps": 0}, "max_steps must be None or an integer >= 1, got 0"),
    ("descent", {"max_steps": "a"}, "max_steps must be None or an integer >= 1, got 'a'"),
    ("harmonic", {"variant": "x"}, "variant must be one of green, fresh, got 'x'"),
    ("harmonic", {"log_space": "yes"}, "log_space must be a bool, got 'yes'"),
    ("full", {"memory_limit": "8G"}, "memory_limit must be None or a number of bytes"),
])
def test_route_bad_options(planner, method, options, match):
    with pytest.raises(ParameterError, match=match):
        planner.route(A, B, method=method, **options)


def test_route_full_over_the_memory_limit(bare):
    with pytest.raises(ResourceLimitError, match="full coordinates need about .* over the limit"):
        bare.route(A, B, method="full", memory_limit=1000)


def test_route_graph_without_a_graph(bare):
    with pytest.raises(ParameterError, match="this model has no routing graph"):
        bare.route(A, B, method="graph")
    for call in (bare.check_greedy, lambda: bare.routing_tree(0),
                 lambda: bare.export_table("x.npz")):
        with pytest.raises(ParameterError, match="no routing graph"):
            call()


@pytest.mark.parametrize(("target", "exc", "match"), [
    ((np.nan, np.nan), OutsideDomainError, r"target \(nan, nan\) is not a finite point"),
    ((100.0, 100.0), OutsideDomainError, r"target \(100, 100\) is outside the domain"),
    ("ab", ParameterError, "target must be an \\(x, y\\) point, got 'ab'"),
    (-1, ParameterError, r"site index -1 is out of range 0\.\.29"),
    (30, ParameterError, "site index 30 is out of range"),
])
def test_routing_tree_bad_target(planner, target, exc, match):
    # NaN once silently chose site 0, a point outside its nearest site.
    with pytest.raises(exc, match=match):
        planner.routing_tree(target)


# -- build parameters ------------------------------------------------------------------------

BAD_PARAMETERS = [
    ({"coords": 2}, "coords must be at least 3 \\(Theorem 1 needs n >= 3\\), got 2"),
    ({"coords": 0}, "coords must be at least 3"),
    ({"coords": -5}, "coords must be at least 3 .* got -5"),
    ({"coords": 3.0}, "coords must be an integer, got 3.0"),
    ({"coords": True}, "coords must be an integer, got True"),
    ({"coords": "8"}, "coords must be an integer, got '8'"),
    ({"coords": 600}, "600 coordinates need a mesh far larger than vertices=1000"),
    ({"vertices": 99}, "vertices must be between 100 and 5,000,000, got 99"),
    ({"vertices": 0}, "vertices must be between 100"),
    ({"vertices": -1}, "vertices must be between 100 .* got -1"),
    ({"vertices": 10**7}, "got 10,000,000"),
    ({"vertices": 10**12}, "got 1,000,000,000,000"),
    ({"vertices": 1e4}, "vertices must be an integer, got 10000.0"),
    ({"vertices": True}, "vertices must be an integer, got True"),
    ({"vertices": "many"}, "vertices must be an integer, got 'many'"),
    ({"vertices": "1000"}, "vertices must be an integer, got '1000'"),
    ({"partition": "random"}, "partition must be one of auto, uniform, edges, clusters, got "
                              "'random'"),
    ({"partition": None}, "partition must be one of auto, uniform, edges, clusters, got None"),
    ({"basis": "hat"}, "basis must be one of box, tent, gaussian, got 'hat'"),
    ({"basis": ["box"]}, r"basis must be one of .* got \['box'\]"),
    ({"basis": "tent", "width": 0}, "basis width must be a positive number, got 0"),
    ({"basis": "gaussian", "width": -1}, "basis width must be a positive number, got -1"),
    ({"basis": "gaussian", "width": float("nan")}, "basis width must be a positive number"),
    ({"basis": "gaussian", "width": "a"}, "basis width must be a positive number, got 'a'"),
    ({"divergence": "js"}, "divergence must be one of kl, rkl, hellinger, chi2, l2"),
    ({"divergence": None}, "divergence must be a name or a callable, got NoneType"),
    ({"divergence": 5}, "divergence must be a name or a callable, got int"),
    ({"divergence": lambda x: 1 - x * x}, "must be strictly convex"),
    ({"divergence": lambda x: x - 1}, "must be strictly convex"),
    ({"divergence": lambda x: (x - 1) ** 2 * (1 + 0.9 * np.sin(10 * np.log(x)))},
     "must be strictly convex"),
    ({"divergence": lambda x: x * x}, r"needs f\(1\) = 0, got f\(1\) = 1"),
    ({"divergence": lambda x: 1 / 0}, r"the divergence function failed on x = 1: division"),
    ({"divergence": lambda x: "a"}, "the divergence function failed on x = 1"),
    ({"divergence": lambda x: None}, r"needs f\(1\) = 0, got f\(1\) = nan"),
    ({"partition": "edges", "max_segment_length": 0}, "max_segment_length must be > 0, got 0"),
    ({"partition": "edges", "max_segment_length": float("nan")}, "max_segment_length must be > 0"),
    ({"min_angle": 40}, r"min_angle must be in \(0, 33\] degrees, got 40"),
    ({"min_angle": 0}, "min_angle must be in"),
    ({"min_angle": float("nan")}, "min_angle must be in"),
    ({"min_angle": "a"}, "min_angle must be in .* got 'a'"),
    ({"backend": "magic"}, "backend must be 'auto' or one of .* got 'magic'"),
    ({"seed": "a"}, "seed must be an integer >= 0, got 'a'"),
    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
    ({"seed": 1.5}, "seed must be an integer >= 0, got 1.5"),
    ({"sites": 1}, "a routing graph needs at least 2 sites, got 1"),
    ({"sites": 0}, "needs at least 2 sites, got 0"),
    ({"sites": -3}, "needs at least 2 sites, got -3"),
    ({"sites": 5000}, "sites: 5,000 sites exceed the mesh.s .* vertices"),
    ({"sites": True}, r"sites must be a number of sites \(int >= 2\) or .* got True"),
    ({"sites": 10.0}, "sites must be a number of sites .* got 10.0"),
    ({"sites": "a"}, r"sites must be a number of sites \(int >= 2\) or an \(m, 2\) array"),
    ({"sites": 10, "site_method": "grid"}, "site method must be one of fps, random, got 'grid'"),
    ({"sites": [(0.5, 0.5)]}, "a routing graph needs at least 2 sites, got 1"),
    ({"sites": [(0.5, 0.5), (0.5, 0.5), (0.2, 0.2)]}, r"sites 0 and 1 are the same point \(0.5"),
    ({"sites": [(0.5, np.nan), (1, 1)]}, "sites must be finite numbers"),
    ({"sites": np.zeros((3, 3))}, r"sites must be an \(N, 2\) array of \(x, y\) points, got "
                                  r"shape \(3, 3\)"),
]


def _param_id(kwargs: dict) -> str:
    return ", ".join(f"{k}={'callable' if callable(v) else repr(v)[:20]}"
                     for k, v in kwargs.items())


@pytest.mark.parametrize(("kwargs", "match"), BAD_PARAMETERS,
                         ids=[f"{i}: {_param_id(c[0])}" for i, c in enumerate(BAD_PARAMETERS)])
def test_build_bad_parameter(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        divroute.build("disk", **{"vertices": 1000, "coords": 8, **kwargs})


def test_coords_below_the_number_of_loops():
    with pytest.raises(ParameterError, match=r"coords must be at least the number of boundary "
                                             r"loops \(6: the outer ring and 5 holes\) with "
                                             r"partition 'uniform', got 3; use partition "
                                             r"'clusters'"):
        divroute.build("holes5", vertices=1000, coords=3, partition="uniform")
    # The default groups the holes instead.
    p = divroute.build("holes5", vertices=1000, coords=3)
    assert p.partition.rule == "clusters" and p.n_coords == 3


def test_user_sites_outside_the_domain():
    with pytest.raises(OutsideDomainError, match=r"site 1 \(5, 5\) is outside the domain"):
        divroute.build(square_domain(), vertices=1000, coords=8, sites=[(1, 1), (5, 5)])


@pytest.mark.parametrize(("sites", "kwargs", "exc", "match"), [
    (1, {}, ParameterError, "needs at least 2 sites, got 1"),
    (10, {"method": "random", "seed": -1}, ParameterError, "seed must be an integer >= 0"),
    (10, {"divergence": "js"}, ParameterError, "divergence must be one of"),
    (10, {"method": "grid"}, ParameterError, "site method must be one of fps, random"),
    ([(1, 1), (4.0, 5.0)], {}, OutsideDomainError, r"site 1 \(4, 5\) is outside the domain"),
])
def test_build_graph_bad_input(bare, sites, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        bare.build_graph(sites, **kwargs)
    assert bare.graph is None


# -- model and table files -------------------------------------------------------------------

BAD_MODEL_FILES = [
    ("missing", lambda f: f["dir"].parent / "missing.npz", "missing.npz: no such file"),
    ("empty", lambda f: f["empty"], "empty.npz: the file is empty"),
    ("directory", lambda f: f["dir"], "folder.npz: is a directory, not a model file"),
    ("truncated (cut in half)", lambda f: f["half_model"],
     "half_model.npz: unreadable or truncated model file"),
    ("not a zip file", lambda f: f["text"], "text.npz: unreadable or truncated model file"),
    ("another program's .npz", lambda f: f["foreign"], r"not a divroute model file \(no header\)"),
    ("version 6", lambda f: f["v_next"], r"model file version 6 is not supported \(this "
                                        r"divroute reads 1, 2, 3, 4, 5\)"),
    ("version as a string", lambda f: f["vstr"], "model file version '1' is not supported"),
    ("a routing table", lambda f: f["table"], "not a divroute model file .*'routing-table'"),
    ("object array", lambda f: f["object_model"], "Object arrays cannot be loaded"),
    ("object header", lambda f: f["object_header"], "Object arrays cannot be loaded"),
    ("member missing", lambda f: f["nocoords"], "corrupt file, missing coordinates"),
    ("coordinates of another shape", lambda f: f["shape"], "corrupt model .inconsistent array"),
    ("triangle index out of range", lambda f: f["tri"], "corrupt model .inconsistent array"),
    ("graph edge to no site", lambda f: f["edges"], "corrupt routing graph .inconsistent array"),
]


@pytest.mark.parametrize(("get", "match"), [c[1:] for c in BAD_MODEL_FILES],
                         ids=[c[0] for c in BAD_MODEL_FILES])
def test_load_bad_model_file(files, get, match):
    with pytest.raises(ModelFileError, match=match):
        divroute.load(get(files))
    assert not files["marker"].exists()  # nothing was unpickled


BAD_TABLE_FILES = [
    ("missing", lambda f: f["dir"].parent / "missing.npz", "missing.npz: no such file"),
    ("empty", lambda f: f["empty"], "the file is empty"),
    ("directory", lambda f: f["dir"], "is a directory, not a routing-table file"),
    ("truncated (cut in half)", lambda f: f["half_table"],
     "unreadable or truncated routing-table file"),
    ("not a zip file", lambda f: f["text"], "unreadable or truncated routing-table file"),
    ("another program's .npz", lambda f: f["foreign"], r"not a divroute routing-table file \(no"),
    ("version 9", lambda f: f["table_v9"], "routing-table file version 9 is not supported"),
    ("a model", lambda f: f["model"], "not a divroute routing-table file .*'model'"),
    ("object array", lambda f: f["object_table"], "Object arrays cannot be loaded"),
]


@pytest.mark.parametrize(("get", "match"), [c[1:] for c in BAD_TABLE_FILES],
                         ids=[c[0] for c in BAD_TABLE_FILES])
def test_load_bad_table_file(files, get, match):
    with pytest.raises(ModelFileError, match=match):
        divroute.load_table(get(files))
    assert not files["marker"].exists()


@pytest.mark.parametrize("path", [None, 5])
def test_load_path_of_wrong_type(path):
    for load in (divroute.load, divroute.load_table):
        with pytest.raises(ParameterError, match="expected a file path, got"):
            load(path)


def test_load_npy_content_under_an_npz_name(files):
    with pytest.raises(ModelFileError, match="not an .npz archive"):
        divroute.load(files["npy"])


def test_non_zip_file_message_does_not_mention_pickles(files):
    with pytest.raises(ModelFileError) as info:
        divroute.load(files["text"])
    assert "pickled" not in str(info.value)


def test_save_onto_a_directory(planner, files):
    for write in (planner.save, planner.export_table):
        with pytest.raises(ModelFileError, match="cannot write .*folder.npz: it is a directory"):
            write(files["dir"])
    assert files["dir"].is_dir() and not list(files["dir"].parent.glob(".*.part"))


def test_save_and_export_into_a_missing_directory(planner, tmp_path):
    for write in (planner.save, planner.export_table):
        with pytest.raises(ModelFileError, match="directory .*nodir does not exist"):
            write(tmp_path / "nodir" / "x.npz")
    assert not (tmp_path / "nodir").exists()


@pytest.mark.parametrize(("end", "match"), [
    (-1, "site index -1 is out of range 0..29"), (30, "site index 30 is out of range"),
    (True, "a route end is a site index or an \\(x, y\\) point, got True"),
    ((1, 2, 3), r"start must be an \(x, y\) point, got shape \(3,\)"), ("ab", "got 'ab'"),
    (("1", "2"), r"start must be an \(x, y\) point, got \('1', '2'\)"),  # as Planner.route
])
def test_table_route_bad_end(files, end, match):
    table = divroute.load_table(files["table"])
    with pytest.raises(ParameterError, match=match):
        table.route(end, 3)


def test_table_route_nan_end_is_outside_as_in_planner_route(files):
    table = divroute.load_table(files["table"])
    with pytest.raises(OutsideDomainError, match=r"start \(nan, 1\.0\) is not a finite point"):
        table.route((np.nan, 1.0), 3)


# -- map files -------------------------------------------------------------------------------

@pytest.fixture
def maps(tmp_path):
    m = {}

    def put(name, text):
        m[name] = tmp_path / name
        m[name].write_text(text)

    put("open.map", "type octile\nheight 4\nwidth 4\nmap\n....\n....\n....\n....\n")
    put("short.map", "type octile\nheight 2\nwidth 3\nmap\n...\n")
    put("hello.map", "hello\n")
    put("hex.map", "type hex\nheight 1\nwidth 1\nmap\n.\n")
    put("blocked.map", "type octile\nheight 2\nwidth 2\nmap\n@@\n@@\n")
    put("v2.scen", "version 2\n")
    put("fields.scen", "version 1\n1 2 3\n")
    put("ok.scen", "version 1\n0\topen.map\t4\t4\t0\t0\t3\t3\t4.24\n")
    put("wrongsize.scen", "version 1\n0\topen.map\t8\t8\t0\t0\t3\t3\t4.24\n")
    put("keys.yaml", "image: nothere.pgm\nresolution: 0.05\n")
    put("syntax.yaml", ": : :\n  - [\n")
    put("noimage.yaml", "image: nothere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"
                        "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n")
    put("garbage.geojson", "{not json")
    put("garbage.wkt", "POLYGON ((0 0, 1")
    put("ok.wkt", "POLYGON ((0 0, 10 0, 10 10, 0 10, 0 0))")
    put("bowtie.wkt", "POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))")
    put("x.txt", "POLYGON ((0 0, 1 0, 1 1, 0 0))")
    put("notmap.npz", "")
    return m


@pytest.mark.parametrize(("name", "kwargs", "exc", "match"), [
    ("short.map", {}, InvalidDomainError, r"short\.map:6: end of file after 1 grid rows"),
    ("hello.map", {}, InvalidDomainError, r"hello\.map:1: expected a header line 'type octile'"),
    ("hex.map", {}, InvalidDomainError, "unknown map type 'hex'"),
    ("blocked.map", {}, InvalidDomainError, "the map has no passable cell"),
    ("missing.map", {}, ModelFileError, "map file not found"),
    ("open.map", {"water": "deep"}, ParameterError, "water must be one of blocked, passable"),
    ("open.map", {"inflate": 100.0}, InvalidDomainError,
     "no free space is left after inflating the obstacles by 100"),
    ("keys.yaml", {}, InvalidDomainError, "missing required keys origin, occupied_thresh"),
    ("syntax.yaml", {}, InvalidDomainError, r"syntax\.yaml: not valid YAML at line 1"),
    ("noimage.yaml", {}, ModelFileError, "nothere.pgm"),
    ("missing.yaml", {}, ModelFileError, "ROS map YAML file not found"),
    ("keys.yaml", {"unknown": "maybe"}, ParameterError, "unknown must be 'obstacle' or 'free'"),
    ("garbage.geojson", {}, InvalidDomainError, "GeoJSON text is not valid JSON"),
    ("garbage.wkt", {}, InvalidDomainError, "cannot parse WKT"),
    ("ok.wkt", {"inflate": -1.0}, ParameterError, "inflate must be a finite number >= 0"),
    ("ok.wkt", {"inflate": "1"}, ParameterError, "inflate must be a finite number >= 0, got '1'"),
    ("ok.wkt", {"inflate": 100.0}, InvalidDomainError, "no free space is left after inflating"),
    ("ok.wkt", {"simplify": float("inf")}, ParameterError, "simplify must be a finite number"),
    ("ok.wkt", {"min_hole_area": float("nan")}, ParameterError, "min_hole_area must be a finite"),
    ("ok.wkt", {"component": (50.0, 50.0)}, InvalidDomainError, "no part of the Polygon contains"),
    ("x.txt", {}, ModelFileError, r"unsupported map suffix '\.txt' \(use \.yaml, \.yml, \.map"),
    ("notmap.npz", {}, ModelFileError, r"unsupported map suffix '\.npz'"),
])
def test_read_domain_bad_map(maps, tmp_path, name, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        read_domain(maps.get(name, tmp_path / name), **kwargs)


def test_read_domain_path_of_wrong_type():
    with pytest.raises(ParameterError, match="expected a file path, got NoneType"):
        read_domain(None)


def test_map_readers_directly(maps):
    with pytest.raises(InvalidDomainError, match="end of file after 1 grid rows"):
        read_movingai_map(maps["short.map"])
    with pytest.raises(InvalidDomainError, match="missing required keys"):
        read_ros_map(maps["keys.yaml"])
    with pytest.raises(InvalidDomainError, match=r"v2\.scen:1: unsupported scenario version '2'"):
        read_scenarios(maps["v2.scen"])
    with pytest.raises(InvalidDomainError, match=r"fields\.scen:2: expected 9 tab-separated"):
        read_scenarios(maps["fields.scen"])


# -- the command line ------------------------------------------------------------------------

def test_version(capsys):
    code, out, _ = run(["--version"], capsys)
    assert code == 0 and out.strip() == f"divroute {divroute.__version__}"


CLI_USAGE = [
    ([], "the following arguments are required: COMMAND"),
    (["frob"], "invalid choice: 'frob'"),
    (["build"], "the following arguments are required: DOMAIN, -o/--output"),
    (["build", "disk"], "required: -o/--output"),
    (["build", "disk", "-o", "x.npz", "--vertices", "abc"], "--vertices: invalid int value"),
    (["build", "disk", "-o", "x.npz", "--basis", "hat"], "--basis: invalid choice: 'hat'"),
    (["build", "disk", "-o", "x.npz", "--divergence", "js"], "--divergence: invalid choice"),
    (["build", "disk", "-o", "x.npz", "--inflate", "0.2"],
     "--inflate applies only to map files, not to the gallery domain 'disk'"),
    (["build", "disk", "-o", "x.npz", "--free-point", "1"], "--free-point: expected 2 arguments"),
    (["inspect"], "required: MODEL"),
    (["inspect", "{model}", "--at", "1"], "--at: expected 2 arguments"),
    (["inspect", "{model}", "--at", "a", "b"], "--at: invalid float value: 'a'"),
    (["gallery", "extra"], "unrecognized arguments: extra"),
    (["gallery", "--bogus"], "unrecognized arguments: --bogus"),
    (["route"], "required: MODEL"),
    (["route", "{model}"], "route needs --from X Y and --to X Y (or --pairs FILE)"),
    (["route", "{model}", "--from", "1", "1"], "route needs --from X Y and --to X Y"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "--method", "bfs"],
     "--method: invalid choice: 'bfs'"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "--divergence", "js"],
     "--divergence: invalid choice: 'js'"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "--format", "xml"],
     "--format: invalid choice: 'xml'"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "--pairs", "p.txt"],
     "give either --pairs or --from/--to, not both"),
    (["plot", "{model}"], "required: -o/--output"),
    (["plot", "{model}", "-o", "{tmp}/f.png"], "plot needs --to X Y (a field and paths) or"),
    (["plot", "{model}", "-o", "f.png", "--to", "9", "9", "--method", "bfs"], "invalid choice"),
    (["check"], "required: MODEL"),
    (["check", "{model}", "extra"], "unrecognized arguments: extra"),
    (["export", "{model}"], "required: -o/--output"),
    (["bench"], "required: which"),
    (["bench", "frob"], "argument which: invalid choice: 'frob'"),
    (["bench", "compare", "--vertices", "abc"], "--vertices: invalid int value"),
    (["demo", "--vertices", "abc"], "--vertices: invalid int value"),
    (["demo", "--bogus"], "unrecognized arguments: --bogus"),
    (["scen"], "scen needs MAP [MAP ...]"),
    (["scen", "{maps}/open.map", "{maps}/ok.scen", "--method", "bfs"], "invalid choice: 'bfs'"),
]


def _fill(argv, files, maps, tmp_path):
    where = {"model": files["model"], "nograph": files["nograph"], "tmp": tmp_path,
             "maps": maps["open.map"].parent, "dir": files["dir"], "text": files["text"],
             "half": files["half_model"], "v_next": files["v_next"], "foreign": files["foreign"],
             "object": files["object_model"], "table": files["table"]}
    return [a.format(**where) for a in argv]


@pytest.mark.parametrize(("argv", "match"), CLI_USAGE, ids=[" ".join(c[0]) or "(none)"
                                                            for c in CLI_USAGE])
def test_cli_usage_error_exits_2(files, maps, tmp_path, capsys, argv, match):
    code, _, err = run(_fill(argv, files, maps, tmp_path), capsys)
    assert_cli_error(code, err, 2, match)


CLI_FAILURES = [
    (["build", "nosuch", "-o", "{tmp}/x.npz"], "domain 'nosuch' is neither a gallery domain"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "50"],
     "vertices must be between 100 and 5,000,000, got 50"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--coords", "2"],
     "coords must be at least 3 (Theorem 1 needs n >= 3), got 2"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--sites", "1"],
     "a routing graph needs at least 2 sites, got 1"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--sites", "99999"],
     "sites: 99,999 sites exceed the"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--seed", "-1"],
     "seed must be an integer >= 0, got -1"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--basis", "tent", "--width",
      "-1"], "basis width must be a positive number, got -1.0"),
    (["build", "disk", "-o", "{tmp}/x.npz", "--vertices", "1000", "--partition", "edges",
      "--max-segment-length", "0"], "--max-segment-length must be > 0"),
    (["build", "disk", "-o", "{dir}"], "cannot write {dir}: it is a directory"),
    (["build", "{maps}/bowtie.wkt", "-o", "{tmp}/x.npz"], "bowtie.wkt: outer ring self-intersects"),
    (["build", "{maps}/garbage.geojson", "-o", "{tmp}/x.npz"], "GeoJSON text is not valid JSON"),
    (["build", "{tmp}/missing.geojson", "-o", "{tmp}/x.npz"], "domain file not found"),
    (["build", "{tmp}/missing.yaml", "-o", "{tmp}/x.npz"], "ROS map YAML file not found"),
    (["build", "{maps}/short.map", "-o", "{tmp}/x.npz"], "short.map:6: end of file after 1 grid"),
    (["build", "{maps}/hello.map", "-o", "{tmp}/x.npz"], "expected a header line 'type octile'"),
    (["build", "{maps}/keys.yaml", "-o", "{tmp}/x.npz"], "missing required keys origin"),
    (["build", "{maps}/syntax.yaml", "-o", "{tmp}/x.npz"], "not valid YAML at line 1"),
    (["build", "{text}", "-o", "{tmp}/x.npz"], "unsupported map suffix '.npz'"),
    (["build", "{maps}/x.txt", "-o", "{tmp}/x.npz"], "unsupported map suffix '.txt'"),
    (["build", "{maps}/ok.wkt", "-o", "{tmp}/x.npz", "--inflate", "-1"],
     "inflate must be a finite number >= 0, got -1.0"),
    (["build", "{maps}/ok.wkt", "-o", "{tmp}/x.npz", "--inflate", "100"],
     "no free space is left after inflating the obstacles by 100"),
    (["build", "{maps}/open.map", "-o", "{tmp}/x.npz", "--inflate", "100"],
     "no free space is left after inflating the obstacles by 100"),
    (["build", "{maps}/ok.wkt", "-o", "{tmp}/x.npz", "--free-point", "50", "50"],
     "no part of the Polygon contains the point (50, 50)"),
    (["build", "{maps}/ok.wkt", "-o", "{tmp}/x.npz", "--free-point", "nan", "nan"],
     "component must be None, 'largest' or (x, y)"),
    (["build", "{maps}/ok.wkt", "-o", "{tmp}/x.npz", "--simplify", "-1"],
     "simplify must be a finite number >= 0"),
    (["inspect", "{tmp}/missing.npz"], "missing.npz: no such file"),
    (["inspect", "{dir}"], "is a directory, not a model file"),
    (["inspect", "{text}"], "unreadable or truncated model file"),
    (["inspect", "{half}"], "unreadable or truncated model file"),
    (["inspect", "{v_next}"], "model file version 6 is not supported"),
    (["inspect", "{foreign}"], "not a divroute model file (no header)"),
    (["inspect", "{object}"], "Object arrays cannot be loaded"),
    (["inspect", "{table}"], "not a divroute model file (it holds 'routing-table')"),
    (["inspect", "{model}", "--at", "100", "100"], "point (100, 100) is outside the domain"),
    (["inspect", "{model}", "--at", "5", "5"], "point (5, 5) is outside the domain (or in a hole)"),
    (["inspect", "{model}", "--at", "0", "0"], "point (0, 0) is on the boundary"),
    (["inspect", "{model}", "--at", "nan", "1"], "point (nan, 1.0) is not a finite point"),
    (["route", "{model}", "--pairs", "{tmp}/nopairs.txt"], "nopairs.txt: pairs file not found"),
    (["route", "{model}", "--pairs", "{tmp}/bad_pairs.txt"],
     "bad_pairs.txt:1: expected four numbers 'x0 y0 x1 y1', got '1 2 3'"),
    (["route", "{model}", "--pairs", "{tmp}/empty_pairs.txt"], "the pairs file holds no route"),
    (["route", "{model}", "--from", "100", "1", "--to", "9", "9"],
     "start (100, 1) is outside the domain"),
    (["route", "{model}", "--from", "1", "1", "--to", "5", "5"],
     "goal (5, 5) is outside the domain (or in a hole)"),
    (["route", "{model}", "--from", "0", "5", "--to", "9", "9"], "start (0, 5) is on the boundary"),
    (["route", "{model}", "--from", "nan", "1", "--to", "9", "9"], "start (nan, 1.0) is not a"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "--method", "graph",
      "--divergence", "chi2"], "routing graph was built for divergence 'kl', not 'chi2'"),
    (["route", "{nograph}", "--from", "1", "1", "--to", "9", "9", "--method", "graph"],
     "this model has no routing graph"),
    (["route", "{tmp}/missing.npz", "--from", "1", "1", "--to", "9", "9"], "no such file"),
    (["route", "{half}", "--from", "1", "1", "--to", "9", "9"], "unreadable or truncated"),
    (["route", "{model}", "--from", "1", "1", "--to", "9", "9", "-o", "{dir}"],
     "cannot write {dir}: it is a directory"),
    (["plot", "{model}", "-o", "{tmp}/f.gif", "--to", "9", "9"],
     "figure file must end in .png, .svg or .pdf"),
    (["plot", "{tmp}/missing.npz", "-o", "{tmp}/f.png", "--to", "9", "9"], "no such file"),
    (["plot", "{model}", "-o", "{tmp}/f.png", "--to", "100", "9"],
     "point (100, 9) is outside the domain"),
    (["plot", "{model}", "-o", "{tmp}/f.png", "--to", "9", "9", "--from", "5", "5"],
     "start (5, 5) is outside the domain"),
    (["plot", "{model}", "-o", "{tmp}/f.png", "--graph", "--to", "100", "100"],
     "target (100, 100) is outside the domain"),
    (["plot", "{nograph}", "-o", "{tmp}/f.png", "--graph"], "this model has no routing graph"),
    (["check", "{tmp}/missing.npz"], "no such file"),
    (["check", "{nograph}"], "this model has no routing graph"),
    (["check", "{text}"], "unreadable or truncated model file"),
    (["export", "{nograph}", "-o", "{tmp}/t.npz"], "this model has no routing graph"),
    (["export", "{tmp}/missing.npz", "-o", "{tmp}/t.npz"], "no such file"),
    (["export", "{model}", "-o", "{dir}"], "cannot write {dir}: it is a directory"),
    (["bench", "compare", "--vertices", "10", "--out", "{tmp}/bench"],
     "vertices must be between 100 and 5,000,000, got 10"),
    (["bench", "compare", "--pairs", "0", "--out", "{tmp}/bench"],
     "pairs must be an integer >= 1, got 0"),
    (["bench", "compare", "--quick", "--out", "{text}"], "it is a file, not a folder"),
    (["demo", "--domain", "nosuch", "--out", "{tmp}/demo"], "--domain must be a gallery domain"),
    (["demo", "--vertices", "10", "--out", "{tmp}/demo"], "vertices must be between 100"),
    (["demo", "--out", "{text}"], "it is a file, not a folder"),
    (["scen", "{maps}/open.map", "{tmp}/missing.scen"], "scenario file not found"),
    (["scen", "{maps}/open.map"], "open.map: no scenario file"),
    (["scen", "{maps}/open.map", "{maps}/v2.scen"], "unsupported scenario version '2'"),
    (["scen", "{maps}/open.map", "{maps}/fields.scen"], "expected 9 tab-separated fields"),
    (["scen", "{maps}/open.map", "{maps}/wrongsize.scen"],
     "wrongsize.scen:2: the scenario is for a 8x8 map (width x height), but"),
    (["scen", "{tmp}/missing.map", "{maps}/ok.scen"], "map file not found"),
    (["scen", "{maps}/short.map", "{maps}/ok.scen"], "end of file after 1 grid rows"),
    (["scen", "{maps}/ok.wkt", "{maps}/ok.scen"],
     "MAP_OR_MODEL must be a Moving AI .map or a model .npz"),
    (["scen", "{tmp}/missing.npz", "{maps}/ok.scen"], "missing.npz: no such file"),
    (["scen", "{text}", "{maps}/ok.scen"], "unreadable or truncated model file"),
]


@pytest.mark.parametrize(("argv", "match"), CLI_FAILURES,
                         ids=[" ".join(c[0]) for c in CLI_FAILURES])
def test_cli_failure_exits_1(files, maps, tmp_path, capsys, argv, match):
    (tmp_path / "bad_pairs.txt").write_text("1 2 3\n")
    (tmp_path / "empty_pairs.txt").write_text("# nothing\n\n")
    argv = _fill(argv, files, maps, tmp_path)
    code, _, err = run([*argv, "--quiet"], capsys)
    assert_cli_error(code, err, 1, match.format(dir=files["dir"]))
    for name in ("x.npz", "t.npz", "f.png", "f.gif", "bench", "demo"):  # nothing, not even partial
        assert not (tmp_path / name).exists(), name


@pytest.fixture
def no_work(monkeypatch):
    """Make any build or load fail the test: the command should have stopped before."""
    import divroute.maps.movingai
    import divroute.planner

    def forbidden(*args, **kwargs):
        raise AssertionError("the command did work before checking its output")

    for mod, name in ((divroute.planner, "build"), (divroute.planner, "load"),
                      (divroute.maps.movingai, "read_scenarios")):
        monkeypatch.setattr(mod, name, forbidden)


@pytest.mark.parametrize("argv", [
    ["build", "office", "-o", "{tmp}/nodir/x.npz"],
    ["route", "{model}", "--from", "1", "1", "--to", "9", "9", "-o", "{tmp}/nodir/p.json"],
    ["route", "{tmp}/missing.npz", "--from", "1", "1", "--to", "9", "9", "-o", "{tmp}/nodir/p"],
    ["plot", "{model}", "--to", "9", "9", "-o", "{tmp}/nodir/f.png"],
    ["export", "{model}", "-o", "{tmp}/nodir/t.npz"],
    ["scen", "{maps}/open.map", "{maps}/ok.scen", "-o", "{tmp}/nodir/r.md"],
], ids=["build", "route", "route (missing model)", "plot", "export", "scen"])
def test_cli_output_to_a_missing_directory_fails_before_any_work(files, maps, tmp_path, capsys,
                                                                 no_work, argv):
    code, _, err = run([*_fill(argv, files, maps, tmp_path), "--quiet"], capsys)
    assert_cli_error(code, err, 1, "directory")
    assert "nodir does not exist" in err
    assert not (tmp_path / "nodir").exists()


@pytest.mark.parametrize("argv", [["demo", "--out", "{text}"],
                                  ["bench", "compare", "--out", "{text}"]],
                         ids=["demo", "bench"])
def test_cli_output_folder_that_is_a_file_fails_before_any_work(files, maps, tmp_path, capsys,
                                                                monkeypatch, argv):
    import divroute.bench
    import divroute.demo
    import divroute.planner

    def forbidden(*args, **kwargs):
        raise AssertionError("the command did work before checking its output")

    # Every name the commands build through (demo imports build: patched there too, and
    # imported before, or its first import in this process would keep the patched one).
    monkeypatch.setattr(divroute.planner, "build", forbidden)
    monkeypatch.setattr(divroute.demo, "build", forbidden)
    monkeypatch.setattr(divroute.bench, "compare_domain", forbidden)
    code, _, err = run([*_fill(argv, files, maps, tmp_path), "--quiet"], capsys)
    assert_cli_error(code, err, 1, "it is a file, not a folder")


def test_every_error_is_a_divroute_error():
    for exc in (InvalidDomainError, OutsideDomainError, ParameterError, ModelFileError,
                ResourceLimitError):
        assert issubclass(exc, DivrouteError)
