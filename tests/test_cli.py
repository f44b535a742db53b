import json
import re
import subprocess
import sys

import numpy as np
import pytest
from _cli import run

from divroute import cli
from divroute.analytic import disk_harmonic_measure


@pytest.fixture(scope="module")
def disk_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "disk.npz"
    assert cli.main(["build", "disk", "--vertices", "8000", "--coords", "12", "-o", str(path),
                     "--quiet"]) == 0
    return path


def test_build_then_inspect_matches_eq8(disk_model, capsys):
    code, out, _ = run(["inspect", str(disk_model), "--at", "0.3", "0.2", "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    for key in ("vertices", "coords", "boundary_vertices", "memory_bytes", "partition_points",
                "coordinates"):
        assert key in info
    P = np.array(info["partition_points"])
    th = np.arctan2(P[:, 1], P[:, 0])
    order = np.argsort(th)
    exact = disk_harmonic_measure(np.array([0.3 + 0.2j]), th[order])[0]
    got = np.array(info["coordinates"])[order]
    assert np.abs(got - exact).max() < 5e-3  # 8k vertices; 2e-3 holds at 50k (test_coordinates)
    assert info["coords"] == 12 and abs(info["vertices"] - 8000) < 1200


def test_inspect_text(disk_model, capsys):
    code, out, _ = run(["inspect", str(disk_model)], capsys)
    assert code == 0 and "boundary_vertices" in out and "MiB" in out


def test_gallery_lists_domains(capsys):
    code, out, _ = run(["gallery"], capsys)
    assert code == 0
    for name in ("disk", "office", "spiral"):
        assert name in out
    code, out, _ = run(["gallery", "--json"], capsys)
    assert {d["name"] for d in json.loads(out)} >= {"disk", "office"}


def test_errors_are_one_line_exit_1(tmp_path, capsys):
    code, out, err = run(["inspect", str(tmp_path / "nope.npz")], capsys)
    assert code == 1 and err.count("\n") == 1 and "no such file" in err
    assert "Traceback" not in err
    code, _, err = run(["build", "nosuch", "-o", str(tmp_path / "x.npz"), "--quiet"], capsys)
    assert code == 1 and "gallery" in err and err.count("\n") == 1
    code, _, err = run(["build", "disk", "--coords", "2", "--vertices", "1000", "-o",
                        str(tmp_path / "x.npz"), "--quiet"], capsys)
    assert code == 1 and "at least 3" in err
    assert not (tmp_path / "x.npz").exists()


def test_outside_point_is_an_error(disk_model, capsys):
    code, _, err = run(["inspect", str(disk_model), "--at", "3", "3"], capsys)
    assert code == 1 and "outside" in err and "(3, 3)" in err


def test_usage_error_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["build"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        cli.main(["frobnicate"])
    assert e.value.code == 2


def test_debug_shows_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "divroute.cli", "inspect", "--debug",
                        str(tmp_path / "nope.npz")], capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" in r.stderr and "ModelFileError" in r.stderr


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    assert "divroute" in capsys.readouterr().out
    for sub in ("build", "inspect", "gallery", "demo"):
        with pytest.raises(SystemExit):
            cli.main([sub, "--help"])
        assert "examples:" in capsys.readouterr().out


def test_demo_small(tmp_path, capsys):
    code, out, _ = run(["demo", "--vertices", "3000", "--sites", "60", "--out",
                        str(tmp_path / "d"), "--quiet"], capsys)
    assert code == 0
    for name in ("field.png", "paths.png", "graph.png", "tree.png"):
        png = tmp_path / "d" / name
        assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert str(png) in out
    report = (tmp_path / "d" / "report.md").read_text()
    assert "| descent |" in report and "| mesh |" in report and "| graph |" in report
    assert "0 violations" in report
    assert "reached=True" in out and "reached=False" not in out


def test_route_json_has_path_fields(disk_model, capsys):
    code, out, _ = run(["route", str(disk_model), "--from", "-0.5", "0.1", "--to", "0.4", "-0.3",
                        "--method", "descent", "--json"], capsys)
    assert code == 0
    info = json.loads(out)
    for key in ("points", "length", "hops", "evaluated", "stuck", "seconds", "reached",
                "method"):
        assert key in info
    P = np.array(info["points"])
    assert info["reached"] and info["method"] == "descent"
    np.testing.assert_allclose(P[0], [-0.5, 0.1])
    np.testing.assert_allclose(P[-1], [0.4, -0.3])
    assert info["length"] == pytest.approx(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
    code, out, _ = run(["route", str(disk_model), "--from", "-0.5", "0.1", "--to", "0.4", "-0.3",
                        "--format", "geojson"], capsys)
    gj = json.loads(out)
    assert gj["type"] == "FeatureCollection" and len(gj["features"]) == 1
    f = gj["features"][0]
    assert f["geometry"]["type"] == "LineString" and f["properties"]["method"] == "mesh"
    assert f["properties"]["start"] == [-0.5, 0.1] and f["properties"]["goal"] == [0.4, -0.3]


def test_route_several_paths_geojson_csv_and_file(disk_model, tmp_path, capsys):
    import csv
    import io

    pairs = tmp_path / "pairs.txt"
    pairs.write_text("# x0 y0 x1 y1\n-0.5 0.1 0.4 -0.3\n\n0.2, 0.6, -0.1, -0.7  # second\n")
    code, out, _ = run(["route", str(disk_model), "--pairs", str(pairs), "--format", "csv"],
                       capsys)
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert {r["path"] for r in rows} == {"0", "1"}
    for k, (s, g) in enumerate([((-0.5, 0.1), (0.4, -0.3)), ((0.2, 0.6), (-0.1, -0.7))]):
        mine = [r for r in rows if r["path"] == str(k)]
        P = np.array([[float(r["x"]), float(r["y"])] for r in mine])
        assert [int(r["vertex"]) for r in mine] == list(range(len(mine)))
        np.testing.assert_allclose(P[0], s)
        np.testing.assert_allclose(P[-1], g)
        assert float(mine[0]["length"]) == pytest.approx(
            np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
    dest = tmp_path / "paths.geojson"
    code, out, err = run(["route", str(disk_model), "--from", "-0.5", "0.1", "--from", "0.2",
                          "0.6", "--to", "0", "0", "--method", "descent", "--format", "geojson",
                          "-o", str(dest)], capsys)
    assert code == 0 and out == "" and str(dest) in err
    gj = json.loads(dest.read_text())
    assert [f["properties"]["path"] for f in gj["features"]] == [0, 1]
    assert all(f["properties"]["reached"] and f["properties"]["goal"] == [0, 0]
               for f in gj["features"])
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("argv, needle", [
    (["--to", "0", "0"], "needs --from"),
    (["--from", "0", "0"], "needs --from"),
    (["--pairs", "P", "--from", "0", "0", "--to", "1", "1"], "either --pairs"),
])
def test_route_usage_errors_exit_2(disk_model, capsys, argv, needle):
    code, _, err = run(["route", str(disk_model), *argv], capsys)
    assert code == 2 and needle in err and err.count("\n") == 1


@pytest.mark.parametrize("content, needle", [
    ("1 2 3\n", ":1: expected four numbers"),
    ("1 2 3 x\n", ":1: expected four numbers"),
    ("0 0 1 1\n1 nan 2 2\n", ":2: expected four numbers"),
    ("# nothing\n", "holds no route"),
])
def test_route_bad_pairs_file(disk_model, tmp_path, capsys, content, needle):
    pairs = tmp_path / "p.txt"
    pairs.write_text(content)
    code, _, err = run(["route", str(disk_model), "--pairs", str(pairs)], capsys)
    assert code == 1 and needle in err and err.count("\n") == 1


def test_route_outside_point_exit_1(disk_model, capsys):
    code, _, err = run(["route", str(disk_model), "--from", "5", "5", "--to", "0", "0"], capsys)
    assert code == 1 and "start (5, 5) is outside" in err and err.count("\n") == 1


@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_plot_writes_figure(disk_model, tmp_path, capsys, suffix):
    out = tmp_path / f"fig.{suffix}"
    code, text, _ = run(["plot", str(disk_model), "--to", "0.3", "0.2", "--from", "-0.5", "0",
                         "--from", "0", "-0.6", "-o", str(out)], capsys)
    assert code == 0 and "2 paths" in text
    data = out.read_bytes()
    if suffix == "png":
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert b"<svg" in data[:1000] and b"</svg>" in data[-100:]
    assert not list(tmp_path.glob("*.part"))


def test_plot_bad_suffix(disk_model, tmp_path, capsys):
    code, _, err = run(["plot", str(disk_model), "--to", "0.3", "0.2", "-o",
                        str(tmp_path / "fig.bmp")], capsys)
    assert code == 1 and ".png, .svg or .pdf" in err
    assert not (tmp_path / "fig.bmp").exists()


@pytest.fixture(scope="module")
def graph_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli-graph") / "holes.npz"
    assert cli.main(["build", "holes3", "--vertices", "5000", "--coords", "20", "--sites", "120",
                     "-o", str(path), "--quiet"]) == 0
    return path


def test_check_export_and_graph_route(graph_model, tmp_path, capsys):
    code, out, _ = run(["check", str(graph_model)], capsys)
    assert code == 0 and "0 violations" in out and "0 failures" in out
    code, out, _ = run(["check", str(graph_model), "--json"], capsys)
    rep = json.loads(out)
    assert rep["ok"] and rep["pairs_checked"] == 120 * 119
    table = tmp_path / "t.npz"
    code, out, _ = run(["export", str(graph_model), "-o", str(table)], capsys)
    assert code == 0 and table.exists() and "120 sites" in out
    from divroute.routing import load_table

    assert load_table(table).m == 120
    code, out, _ = run(["route", str(graph_model), "--from", "1", "1", "--to", "10", "7",
                        "--method", "graph", "--json"], capsys)
    assert code == 0 and json.loads(out)["method"] == "graph"


def test_check_fails_with_exit_1_on_a_broken_graph(graph_model, tmp_path, capsys):
    import divroute

    p = divroute.load(graph_model)
    keep = ~p.graph.augmented
    from divroute.sitegraph import SiteGraph

    g = p.graph
    p.graph = SiteGraph(g.points, g.coords, g.D, g.edges[keep], g.augmented[keep],
                        [q for q, k in zip(g.polylines, keep) if k], g.divergence, g.vertices)
    if not len(p.graph.violations()):
        pytest.skip("this Delaunay graph happens to be greedy already")
    broken = p.save(tmp_path / "broken.npz")
    code, out, _ = run(["check", str(broken)], capsys)
    assert code == 1 and "site" in out and "-> target" in out


def test_check_without_graph_is_an_error(disk_model, capsys):
    code, _, err = run(["check", str(disk_model)], capsys)
    assert code == 1 and "no routing graph" in err


def test_plot_graph_and_tree(graph_model, tmp_path, capsys):
    for args, what in ((["--graph"], "graph"), (["--graph", "--to", "10", "7"], "routing tree")):
        out_png = tmp_path / f"{what.replace(' ', '_')}.png"
        code, out, _ = run(["plot", str(graph_model), *args, "-o", str(out_png)], capsys)
        assert code == 0 and what in out
        assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The graph's figures draw no paths and no mesh: options for those are refused.
    code, _, err = run(["plot", str(graph_model), "--graph", "--to", "10", "7", "--from", "1",
                        "1", "--method", "mesh", "-o", str(tmp_path / "x.png")], capsys)
    assert code == 2 and "--from, --method apply to the field and paths figure" in err
    assert not (tmp_path / "x.png").exists()


def test_bench_compare_quick(tmp_path, capsys):
    code, out, _ = run(["bench", "compare", "--quick", "--out", str(tmp_path)], capsys)
    assert code == 0 and "| optimal |" in out
    result = json.loads((tmp_path / "compare_quick.json").read_text())
    methods = result["domains"][0]["methods"]
    assert set(methods) >= {"graph", "mesh", "descent", "astar", "dijkstra", "harmonic",
                            "diffusion", "full", "optimal"}
    for name, r in methods.items():
        assert r["success"] == 1.0, name
        assert r["ratio_to_optimal_median"] >= 1 - 1e-9, name
    assert methods["optimal"]["ratio_to_optimal_median"] == pytest.approx(1.0)
    assert methods["astar"]["N_median"] <= methods["dijkstra"]["N_median"]
    assert (tmp_path / "compare_quick.md").exists()
    assert (tmp_path / "compare_quick.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# -- every `build` option reaches the build: its effect is in the saved model ---------------


def _cli_build(tmp_path, domain, *options, vertices=1500, coords=8):
    import divroute

    out = tmp_path / f"m{len(list(tmp_path.glob('m*.npz')))}.npz"
    assert cli.main(["build", str(domain), "--vertices", str(vertices), "--coords", str(coords),
                     *options, "-o", str(out), "--quiet"]) == 0
    return divroute.load(out)


def _same_model(a, b):
    return (np.array_equal(a.mesh.vertices, b.mesh.vertices)
            and np.array_equal(a.coordinates, b.coordinates))


def test_build_forwards_partition_and_max_segment_length(tmp_path):
    import divroute

    default = _cli_build(tmp_path, "nonconvex")
    edges = _cli_build(tmp_path, "nonconvex", "--partition", "edges")
    short = _cli_build(tmp_path, "nonconvex", "--partition", "edges",
                       "--max-segment-length", "0.5")
    assert default.params["partition"] == "uniform" and default.n_coords == 8
    # one segment per polygon edge at least (22 edges), the polygon's vertices among the points
    assert edges.params["partition"] == edges.partition.rule == "edges"
    assert edges.n_coords == 22
    outer = edges.domain.outer
    d = np.linalg.norm(edges.partition_points[:, None] - outer[None], axis=2).min(axis=0)
    assert d.max() < 1e-12
    assert short.params["max_segment_length"] == 0.5
    assert short.partition.segment_lengths.max() < 0.5 < edges.partition.segment_lengths.max()
    assert _same_model(short, divroute.build("nonconvex", vertices=1500, coords=8,
                                             partition="edges", max_segment_length=0.5))


def test_build_forwards_basis_and_width(tmp_path):
    import divroute

    box = _cli_build(tmp_path, "disk")
    tent = _cli_build(tmp_path, "disk", "--basis", "tent")
    wide = _cli_build(tmp_path, "disk", "--basis", "tent", "--width", "2")
    gauss = _cli_build(tmp_path, "disk", "--basis", "gaussian", "--width", "0.25")
    assert [m.params["basis"] for m in (box, tent, wide, gauss)] == ["box", "tent", "tent",
                                                                      "gaussian"]
    assert (tent.params["width"], wide.params["width"], gauss.params["width"]) == (None, 2, 0.25)
    for model, kw in ((tent, {"basis": "tent"}), (wide, {"basis": "tent", "width": 2.0}),
                      (gauss, {"basis": "gaussian", "width": 0.25})):
        assert _same_model(model, divroute.build("disk", vertices=1500, coords=8, **kw)), kw
    # and the basis shows: box boundary values are 0 or 1, the others are not; width changes
    # the tent's values
    B = {k: m.coordinates[m.mesh.boundary] for k, m in
         (("box", box), ("tent", tent), ("wide", wide), ("gauss", gauss))}
    assert set(np.unique(B["box"])) <= {0.0, 1.0}
    for k in ("tent", "wide", "gauss"):
        assert ((B[k] > 0) & (B[k] < 1)).any(axis=1).mean() > 0.9, k
    assert np.count_nonzero(B["tent"], axis=1).max() == 2
    assert np.count_nonzero(B["wide"], axis=1).max() == 4


def test_build_forwards_divergence(tmp_path):
    kl = _cli_build(tmp_path, "disk")
    hel = _cli_build(tmp_path, "disk", "--divergence", "hellinger")
    assert kl.params["divergence"] == "kl" and hel.params["divergence"] == "hellinger"
    goal = (0.3, -0.2)
    field = hel.distance_field(goal)  # the model's default divergence
    np.testing.assert_array_equal(field, hel.distance_field(goal, divergence="hellinger"))
    assert not np.allclose(field, hel.distance_field(goal, divergence="kl"))
    np.testing.assert_array_equal(kl.distance_field(goal), kl.distance_field(goal,
                                                                            divergence="kl"))


def test_build_forwards_sites_site_method_and_seed(tmp_path):
    import divroute

    fps = _cli_build(tmp_path, "holes3", "--sites", "30")
    rnd = _cli_build(tmp_path, "holes3", "--sites", "30", "--site-method", "random",
                     "--seed", "5")
    rnd6 = _cli_build(tmp_path, "holes3", "--sites", "30", "--site-method", "random",
                      "--seed", "6")
    assert fps.graph.m == rnd.graph.m == 30
    assert fps.params["site_method"] == "fps" and rnd.params["site_method"] == "random"
    assert rnd.params["seed"] == 5
    ref = divroute.build("holes3", vertices=1500, coords=8, sites=30, site_method="random",
                         seed=5)
    np.testing.assert_array_equal(rnd.graph.points, ref.graph.points)
    assert not np.array_equal(rnd.graph.points, fps.graph.points)
    assert not np.array_equal(rnd.graph.points, rnd6.graph.points)


def _write_geojson(path, geometry):
    path.write_text(json.dumps(geometry))
    return path


def test_build_forwards_inflate_free_point_and_simplify(tmp_path):
    square = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]
    room = _write_geojson(tmp_path / "room.geojson", {"type": "Polygon", "coordinates": [
        square, [[4, 4], [4, 6], [6, 6], [6, 4], [4, 4]]]})
    # mitred offsets: the outer ring shrinks to 9 x 9, the hole grows to 3 x 3
    assert _cli_build(tmp_path, room).domain.area == pytest.approx(96.0, abs=1e-9)
    grown = _cli_build(tmp_path, room, "--inflate", "0.5").domain
    assert grown.area == pytest.approx(72.0, abs=1e-9)
    assert grown.bounds == pytest.approx((0.5, 0.5, 9.5, 9.5), abs=1e-12)

    two = _write_geojson(tmp_path / "two.geojson", {"type": "MultiPolygon", "coordinates": [
        [[[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]], [[[5, 0], [7, 0], [7, 2], [5, 2], [5, 0]]]]})
    assert _cli_build(tmp_path, two).domain.area == pytest.approx(16.0, abs=1e-12)
    small = _cli_build(tmp_path, two, "--free-point", "6", "1").domain
    assert small.area == pytest.approx(4.0, abs=1e-12) and small.bounds == (5, 0, 7, 2)

    bump = _write_geojson(tmp_path / "bump.geojson", {"type": "Polygon", "coordinates": [
        [[0, 0], [5, -0.01], [10, 0], [10, 10], [0, 10], [0, 0]]]})
    exact = _cli_build(tmp_path, bump).domain
    simple = _cli_build(tmp_path, bump, "--simplify", "0.1").domain
    assert len(exact.outer) == 5 and exact.area == pytest.approx(100.05, abs=1e-9)
    assert len(simple.outer) == 4 and simple.area == pytest.approx(100.0, abs=1e-9)


def _write_ros_map(tmp_path, A, res=0.1):
    h, w = A.shape
    (tmp_path / "lab.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + A.tobytes())
    path = tmp_path / "lab.yaml"
    path.write_text(f"image: lab.pgm\nresolution: {res}\norigin: [0.0, 0.0, 0.0]\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n")
    return path


def test_build_forwards_unknown_and_min_hole_area(tmp_path):
    A = np.zeros((20, 20), np.uint8)  # occupied walls, 2 px thick
    A[2:-2, 2:-2] = 254  # 16 x 16 free cells of 0.1 m: 2.56 m^2
    A[8:12, 8:12] = 205  # an unknown 4 x 4 patch (16 cells, above the default 4 of a speck)
    A[4:7, 13:16] = 0  # a 3 x 3 obstacle (9 cells)
    path = _write_ros_map(tmp_path, A)
    base = _cli_build(tmp_path, path).domain
    assert base.n_holes == 2 and base.area == pytest.approx(2.56 - 0.16 - 0.09, abs=1e-9)
    opened = _cli_build(tmp_path, path, "--unknown", "free").domain
    assert opened.n_holes == 1 and opened.area == pytest.approx(2.56 - 0.09, abs=1e-9)
    assert opened.contains((1.0, 1.0)) and not base.contains((1.0, 1.0))
    dropped = _cli_build(tmp_path, path, "--min-hole-area", "0.1").domain  # 10 cells
    assert dropped.n_holes == 1 and dropped.area == pytest.approx(2.56 - 0.16, abs=1e-9)


def test_build_forwards_water(tmp_path):
    rows = ["........", "........", "...WW...", "...WW...", "........", "........",
            "........", "........"]
    path = tmp_path / "lake.map"
    path.write_text("type octile\nheight 8\nwidth 8\nmap\n" + "\n".join(rows) + "\n")
    blocked = _cli_build(tmp_path, path).domain
    passable = _cli_build(tmp_path, path, "--water", "passable").domain
    assert blocked.n_holes == 1 and blocked.area == pytest.approx(60.0, abs=1e-12)
    assert passable.n_holes == 0 and passable.area == pytest.approx(64.0, abs=1e-12)
    assert passable.contains((4.0, 3.0)) and not blocked.contains((4.0, 3.0))


def test_route_reports_load_set_up_and_route_times_apart(disk_model, tmp_path, capsys,
                                                        monkeypatch):
    """divroute route times the file's read, the method's set-up (Planner.prepare of that
    method, here made 0.25 s slower) and each route apart; the set-up is the first route's,
    and the parts add up to no more than the command's wall time."""
    import time

    from divroute.planner import Planner

    real = Planner.prepare
    seen = []

    def slow(self, methods=("mesh", "descent", "graph")):
        seen.append(tuple(methods))
        time.sleep(0.25)
        return real(self, methods)

    monkeypatch.setattr(Planner, "prepare", slow)
    pairs = tmp_path / "p.txt"
    pairs.write_text("-0.5 0.1 0.4 -0.3\n0.1 0.1 -0.2 0.3\n")
    t0 = time.perf_counter()
    code, out, _ = run(["route", str(disk_model), "--pairs", str(pairs), "--method", "descent",
                        "--json"], capsys)
    wall = time.perf_counter() - t0
    first, second = json.loads(out)
    assert code == 0 and seen == [("descent",)]
    assert first["load_seconds"] == second["load_seconds"] and first["load_seconds"] < 0.25
    assert first["setup_seconds"] >= 0.25 > second["setup_seconds"]
    assert first["load_seconds"] + sum(d["setup_seconds"] + d["seconds"]
                                       for d in (first, second)) <= wall
    code, out, _ = run(["route", str(disk_model), "--pairs", str(pairs)], capsys)
    assert code == 0 and re.search(r"model loaded in \d+ ms; set-up on first use .* "
                                   r"(2[5-9]\d|[3-9]\d\d|\d{4,}) ms", out)


def test_route_of_a_model_that_fails_while_preparing(disk_model, capsys, monkeypatch):
    """The route command's set-up (Planner.prepare of its method) failing on the file's
    arrays is a corrupt model, named, with no traceback."""
    from divroute.topology import Topology

    real = Topology.from_triangles

    def broken(cls, V, F):
        if len(F) > 1:
            raise ValueError("an edge in three triangles")
        return real(V, F)

    monkeypatch.setattr(Topology, "from_triangles", classmethod(broken))
    code, out, err = run(["route", str(disk_model), "--from", "-0.5", "0.1", "--to", "0.4",
                          "-0.3"], capsys)
    assert code != 0 and "Traceback" not in err + out
    assert re.search(r"disk\.npz: corrupt model \(ValueError while preparing it: an edge in "
                     r"three triangles\)", err)


def test_interrupted_demo_leaves_the_previous_set(tmp_path, capsys, monkeypatch):
    """The set is written apart and moved into place at the end: a run stopped midway (a
    QA sweep: Ctrl-C after the first figure) leaves the previous run's files, not a mix."""
    import divroute.plotting
    from divroute.demo import run_demo

    out = tmp_path / "d"
    assert run(["demo", "--vertices", "2000", "--sites", "30", "--out", str(out), "--quiet"],
               capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    save = divroute.plotting.save_figure

    def stop_at_paths(fig, path, *a, **kw):
        if str(path).endswith("paths.png"):
            raise KeyboardInterrupt
        return save(fig, path, *a, **kw)

    monkeypatch.setattr(divroute.plotting, "save_figure", stop_at_paths)
    with pytest.raises(KeyboardInterrupt):
        run_demo("holes3", out, vertices=2500, sites=30)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no stage left either
