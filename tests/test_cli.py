import json
import subprocess
import sys

import numpy as np
import pytest

from divroute import cli
from divroute.analytic import disk_harmonic_measure


def run(args, capsys):
    code = cli.main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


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
