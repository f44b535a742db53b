"""Files and outputs as users meet them (a QA sweep of circulating files found these):
outputs that are not regular files, a closed pipe, warnings in the command's voice, quoted
ROS flags, Moving AI headers that disagree with the grid, scenario files that do not fit
the model."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from _cli import run

from divroute import cli
from divroute.errors import DivrouteWarning, InvalidDomainError
from divroute.maps.movingai import read_movingai_map, read_scenarios
from divroute.maps.ros import read_ros_map

PLAIN = """type octile
height 6
width 10
map
@@@@@@@@@@
@........@
@..@@....@
@..@@....@
@........@
@@@@@@@@@@
"""


@pytest.fixture
def plain(tmp_path):
    path = tmp_path / "plain.map"
    path.write_text(PLAIN)
    return path


def _scen(path, rows, size=(10, 6)):
    lines = ["version 1"] + [f"0\tplain.map\t{size[0]}\t{size[1]}\t{a}\t{b}\t{c}\t{d}\t5.0"
                             for a, b, c, d in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


# ---- outputs ------------------------------------------------------------------------------

def test_an_output_that_is_a_pipe_is_refused_before_any_work(plain, tmp_path, capsys):
    fifo = tmp_path / "model.npz"
    os.mkfifo(fifo)
    code, _, err = run(["build", str(plain), "--vertices", "2000", "-o", str(fifo),
                        "--quiet"], capsys)
    assert code == 1
    assert "is not a regular file" in err and str(fifo) in err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # still the pipe, not replaced by a file


def test_an_output_through_a_link_writes_the_target_and_keeps_the_link(plain, tmp_path,
                                                                       capsys):
    target = tmp_path / "models" / "m.npz"
    target.parent.mkdir()
    target.write_bytes(b"old")
    link = tmp_path / "latest.npz"
    link.symlink_to(target)
    code, out, _ = run(["build", str(plain), "--vertices", "2000", "-o", str(link)], capsys)
    assert code == 0 and f"wrote {link}:" in out  # the name the user gave
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes()[:2] == b"PK"  # the model, in the link's target
    assert not list(target.parent.glob(".*.part"))


def test_a_closed_pipe_ends_the_command_quietly(plain, tmp_path):
    model = tmp_path / "m.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # as users run it
    proc = subprocess.Popen([sys.executable, "-m", "divroute.cli", "inspect", str(model)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    proc.stdout.close()  # the reader is gone before the first line (| head -0)
    with proc.stderr:
        err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert "Broken pipe" not in err and "Traceback" not in err


# ---- warnings -----------------------------------------------------------------------------

def test_warnings_speak_as_the_command(plain, tmp_path):
    scen = _scen(tmp_path / "plain.map.scen", [(1, 1, 8, 4)])
    scen.write_text(scen.read_text() + "\nCite: Sturtevant, 2012.\n")
    r = subprocess.run([sys.executable, "-m", "divroute.cli", "scen", str(plain), str(scen),
                        "--quiet", "--vertices", "2000"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "divroute: warning: " in r.stderr and "text after the last scenario" in r.stderr
    assert "warnings.warn" not in r.stderr and ".py:" not in r.stderr


# ---- ROS ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("value", "negated"), [("0", False), ("1", True), (" 1 ", True),
                                                ("true", True), ("False", False)])
def test_a_quoted_negate_reads_as_map_server_reads_it(tmp_path, value, negated):
    A = np.full((20, 20), 254, dtype=np.uint8)
    A[:2], A[-2:], A[:, :2], A[:, -2:] = 0, 0, 0, 0
    (tmp_path / "m.pgm").write_bytes(b"P5\n20 20\n255\n" + A.tobytes())
    meta = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0],
            "occupied_thresh": 0.65, "free_thresh": 0.196, "negate": value}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(meta))
    if negated:  # white is occupied: only the (black) walls are free, in pieces
        with pytest.raises(InvalidDomainError):
            read_ros_map(tmp_path / "m.yaml", simplify=0.0, min_hole_area=0.0,
                         component=(0.5, 0.5))
    else:
        dom = read_ros_map(tmp_path / "m.yaml", simplify=0.0, min_hole_area=0.0)
        assert dom.area == pytest.approx((1.6) ** 2)
    meta["negate"] = "2"
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(InvalidDomainError, match="negate must be 0, 1, false or true"):
        read_ros_map(tmp_path / "m.yaml")


# ---- Moving AI ----------------------------------------------------------------------------

def test_a_height_short_of_the_grid_rows_is_told(tmp_path):
    path = tmp_path / "short.map"
    path.write_text(PLAIN.replace("height 6", "height 4"))
    with pytest.warns(DivrouteWarning, match=r"short.map:9: a row of 10 map characters after "
                                             r"the 4 grid rows.*is the height right"):
        dom = read_movingai_map(path)
    assert dom.area == pytest.approx(8 + 6 + 6)  # the 4 rows the header gives
    notes = tmp_path / "notes.map"
    notes.write_text(PLAIN + "converted by hand\n")
    read_movingai_map(notes)  # prose after the grid: read without a word (pytest: no warning)


def test_a_scenario_file_with_no_scenarios_says_so(plain, tmp_path, capsys):
    path = tmp_path / "empty.scen"
    path.write_text("version 1\n\n")
    assert read_scenarios(path) == []  # a batch skips such a map
    code, _, err = run(["scen", str(plain), str(path), "--quiet"], capsys)
    assert code == 1 and "empty.scen: no scenarios after its version line" in err


def test_a_model_must_fit_the_scenarios(plain, tmp_path, capsys):
    model = tmp_path / "plain.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    good = _scen(tmp_path / "good.scen", [(1, 1, 8, 4), (5, 1, 1, 4)])
    code, out, _ = run(["scen", str(model), str(good), "--quiet", "--json"], capsys)
    assert code == 0 and '"failures": []' in out
    wrong = _scen(tmp_path / "wrong.scen", [(1, 1, 8, 4)], size=(12, 6))
    code, _, err = run(["scen", str(model), str(wrong), "--quiet"], capsys)
    assert code == 1
    assert "wrong.scen:2: the scenario is for a 12x6 map" in err and "built from a 10x6 map" in err
    # A metric map (a ROS map's origin is often negative) is not a model of the grid.
    poly = tmp_path / "room.wkt"
    poly.write_text("POLYGON ((-2 -1, 8 -1, 8 5, -2 5, -2 -1))")
    other = tmp_path / "room.npz"
    assert cli.main(["build", str(poly), "--vertices", "2000", "-o", str(other),
                     "--quiet"]) == 0
    code, _, err = run(["scen", str(other), str(good), "--quiet"], capsys)
    assert code == 1 and "spans x -2..8, y -1..5: not a model of that map" in err
    assert Path(model).exists()
    # A model of another map that fits in the grid's box, where no scenario has its start
    # and goal in the free space: refused before routing (it ran, every route failing,
    # exit 0).
    poly.write_text("POLYGON ((0 0, 4 0, 4 0.9, 0 0.9, 0 0))")
    assert cli.main(["build", str(poly), "--vertices", "2000", "-o", str(other),
                     "--quiet"]) == 0
    code, _, err = run(["scen", str(other), str(good), "--quiet"], capsys)
    assert code == 1 and "none of the 2 scenarios has its start and goal in the free" in err


# ---- the command itself -------------------------------------------------------------------

def test_python_m_divroute_is_the_command():
    r = subprocess.run([sys.executable, "-m", "divroute", "--version"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("divroute ")


def test_a_ctrl_c_while_the_command_loads_ends_without_a_traceback():
    code = ("import sys, types\n"
            "class Slow(types.ModuleType):\n"
            "    def __getattr__(self, name):\n"
            "        raise KeyboardInterrupt\n"
            "sys.modules['divroute.cli'] = Slow('divroute.cli')\n"
            "from divroute._console import main\n"
            "sys.exit(main())\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 130
    assert r.stderr.strip() == "divroute: interrupted"


# ---- the Python API, used as engineers use it (a second sweep) -----------------------------

@pytest.fixture(scope="module")
def disk():
    import divroute

    return divroute.build("disk", vertices=2000, coords=8, sites=30)


def test_distance_reads_integer_points_as_points(disk):
    """(3, 4) is a point, as route and distance_field read it (it was vertices 3 and 4)."""
    p = disk
    y = (0.1, 0.1)
    for pts in ((0, 0), [(0, 0)], np.array([[0, 0]])):
        np.testing.assert_array_equal(p.distance(y, pts), p.distance(y, [(0.0, 0.0)]))
    field = p.distance_field(y, exact=True)
    np.testing.assert_array_equal(p.distance(y, np.array([5, 100, 200])), field[[5, 100, 200]])
    np.testing.assert_array_equal(p.distance(y, np.array([[5], [100]])), field[[5, 100]])


def test_a_tiny_max_segment_length_is_refused_before_any_allocation():
    import divroute
    from divroute.errors import ParameterError

    for length in (1e-9, 1e-5):
        with pytest.raises(ParameterError, match=r"would split the boundary .* into about "
                                                 r"[0-9.e+]+ segments"):
            divroute.build("disk", vertices=3000, partition="edges", max_segment_length=length)


@pytest.mark.parametrize("value", [float("inf"), float("nan"), -1.0, 0])
@pytest.mark.parametrize("method", ["optimal", "full"])
def test_memory_limits_must_be_finite_and_positive(disk, method, value):
    from divroute.errors import ParameterError

    with pytest.raises(ParameterError, match="memory_limit must be None or a number of bytes"):
        disk.route((0.1, 0.1), (0.5, 0.2), method=method, memory_limit=value)


def test_descent_steps_beyond_64_bits_are_refused(disk):
    from divroute.errors import ParameterError

    with pytest.raises(ParameterError, match="max_steps must be at most"):
        disk.route((0.1, 0.1), (0.5, 0.2), method="descent", max_steps=10**30)
    assert disk.route((0.1, 0.1), (0.5, 0.2), method="descent", max_steps=10**6).reached


def test_a_table_route_takes_a_bool_taut(disk):
    from divroute.errors import ParameterError
    from divroute.routing import table_from_graph

    table = table_from_graph(disk.graph, disk.domain)
    with pytest.raises(ParameterError, match="taut must be a bool"):
        table.route((0.1, 0.1), (0.5, 0.2), taut="no")
    assert table.route((0.1, 0.1), (0.5, 0.2), taut=True).reached


def test_a_path_from_a_point_to_itself_is_a_valid_geojson_line(disk):
    import shapely.geometry

    for method in ("descent", "mesh", "optimal"):
        g = disk.route((0.1, 0.1), (0.1, 0.1), method=method).to_geojson()["geometry"]
        assert len(g["coordinates"]) >= 2
        assert shapely.geometry.shape(g).length == 0.0


def test_scen_refuses_bad_vertices_and_sites(plain, tmp_path, capsys):
    scen = _scen(tmp_path / "plain.map.scen", [(1, 1, 8, 4)])
    for extra, message in ((["--vertices", "-5"], "vertices must be an integer >= 100"),
                           (["--vertices", "10"], "vertices must be an integer >= 100"),
                           (["--method", "graph", "--sites", "0"],
                            "sites must be an integer >= 2")):
        code, _, err = run(["scen", str(plain), str(scen), "--quiet", *extra], capsys)
        assert code == 1 and message in err, (extra, err)


def test_check_greedy_checks_its_options(disk):
    from divroute.errors import ParameterError

    with pytest.raises(ParameterError, match="samples must be an integer >= 0"):
        disk.check_greedy(samples=-1)
    with pytest.raises(TypeError):
        disk.check_greedy(foo=1)
    assert disk.check_greedy()["violations"] == []


def test_points_of_strings_or_bools_are_refused_as_the_service_refuses_them(disk):
    from divroute.errors import OutsideDomainError, ParameterError

    for far in ((10**400, 0), [10**20, 1]):  # ints beyond float64 / int64: numbers, outside
        with pytest.raises(OutsideDomainError, match="start .* is outside the domain"):
            disk.route(far, (0.5, 0.2))
    for bad in (("0.1", "0.1"), (True, True), [np.True_, np.False_], (True, 0.5)):
        with pytest.raises(ParameterError, match="start must be an .x, y. point, got"):
            disk.route(bad, (0.5, 0.2))
    assert disk.route(np.array([0.1, 0.1], dtype=np.float32), (0.5, 0.2)).reached
    assert disk.route([0, 0], (0.5, 0.2)).reached  # integers are numbers


def test_distance_field_takes_a_bool_exact(disk):
    from divroute.errors import ParameterError

    with pytest.raises(ParameterError, match="exact must be a bool"):
        disk.distance_field((0.1, 0.1), exact="yes")


# ---- options that would be ignored are refused (a second sweep) ----------------------------

def test_build_refuses_options_it_would_ignore_before_meshing(monkeypatch):
    import divroute
    from divroute import planner as planner_module
    from divroute.errors import OutsideDomainError, ParameterError

    def no_mesh(*args, **kwargs):
        raise AssertionError("meshed before the options were checked")

    monkeypatch.setattr(planner_module, "triangulate", no_mesh)
    cases = [
        (dict(width=2.0), ParameterError, "width applies to the tent and gaussian bases"),
        (dict(basis="box", width=0.5), ParameterError, "the box basis has none"),
        (dict(max_segment_length=0.1), ParameterError,
         "max_segment_length applies to partition='edges' only, got partition='auto'"),
        (dict(partition="uniform", max_segment_length=0.1), ParameterError,
         "got partition='uniform'"),
        (dict(site_method="grid"), ParameterError, "site method must be one of fps, random"),
        (dict(sites=1), ParameterError, "a routing graph needs at least 2 sites, got 1"),
        (dict(sites=[[0.0, 0.0], [5.0, 5.0]]), OutsideDomainError, r"site 1 \(5, 5\) is outside"),
        (dict(sites="many"), ParameterError, "sites must"),
    ]
    for kwargs, exc, match in cases:
        with pytest.raises(exc, match=match):
            divroute.build("disk", vertices=2000, coords=8, **kwargs)
    with pytest.raises(AssertionError, match="meshed before"):  # the valid ones go on
        divroute.build("disk", vertices=2000, coords=8, basis="tent", width=0.5, sites=10)
    with pytest.raises(AssertionError, match="meshed before"):
        divroute.build("disk", vertices=2000, coords=8, partition="edges",
                       max_segment_length=0.5)


def test_the_cli_refuses_contradictory_options(plain, tmp_path, capsys):
    model = tmp_path / "plain.npz"
    code, _, err = run(["build", "disk", "--vertices", "2000", "--site-method", "random",
                        "-o", str(model), "--quiet"], capsys)
    assert code == 2 and "--site-method chooses the sites of --sites M" in err
    code, _, err = run(["build", "disk", "--vertices", "2000", "--width", "2",
                        "-o", str(model), "--quiet"], capsys)
    assert code == 2 and "width applies to the tent and gaussian bases" in err
    assert not model.exists()
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    code, _, err = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "--json", "--format", "csv"], capsys)
    assert code == 2 and "--json and --format csv contradict each other" in err
    code, out, _ = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "--json", "--format", "json"], capsys)
    assert code == 0 and out.lstrip().startswith("{")
    scen = _scen(tmp_path / "good.scen", [(1, 1, 8, 4)])
    for flags, named in ((["--vertices", "5000"], "--vertices applies"),
                         (["--coords", "9", "--water", "passable"], "--coords, --water apply")):
        code, _, err = run(["scen", str(model), str(scen), "--quiet", *flags], capsys)
        assert code == 2 and named in err and "not to the model" in err
    code, _, err = run(["scen", str(model), str(scen), "--quiet", "--method", "mesh",
                        "--sites", "50"], capsys)
    assert code == 2 and "--method is mesh" in err
    code, out, _ = run(["scen", str(model), str(scen), "--quiet", "--method", "mesh", "--json"],
                       capsys)
    assert code == 0 and '"failures": []' in out


def test_a_route_from_a_point_to_itself_is_that_point_for_every_method_raw_or_taut(disk):
    """The raw graph route went to the entry site and back (0.59 on holes3), the raw mesh
    walk to a vertex and back; now every method answers with the one point."""
    from divroute.methods import METHODS

    p = disk.route((0.1, 0.1), (0.1, 0.1)).points  # a warm planner either way
    assert p.tolist() == [[0.1, 0.1]]
    for method in METHODS:
        if method == "graph" and disk.graph is None:
            continue
        for taut in (True, False):
            r = disk.route((0.3, -0.2), (0.3, -0.2), method=method, taut=taut)
            assert r.reached and r.length == r.raw_length == 0.0 and r.hops == 0, method
            assert r.points.tolist() == r.raw_points.tolist() == [[0.3, -0.2]], method
            assert r.method == method
    with pytest.raises(Exception, match="outside"):  # the checks still come first
        disk.route((5.0, 5.0), (5.0, 5.0))


def test_saving_a_divergence_defined_in_the_running_script_warns(tmp_path):
    """A script's function is saved as __main__:name, which another program cannot import:
    the save says so (the load elsewhere would be refused, naming the function)."""
    script = tmp_path / "plan.py"
    model = tmp_path / "m.npz"
    script.write_text("import numpy as np, divroute\n"
                      "def kl2(x):\n"
                      "    return x * np.log(x) - x + 1\n"
                      "p = divroute.build('disk', vertices=2000, coords=8, divergence=kl2)\n"
                      f"p.save({str(model)!r})\n"
                      f"assert divroute.load({str(model)!r}).divergence.f is kl2\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "plan.py:5: DivrouteWarning: the model's divergence function __main__:kl2" in r.stderr
    assert "define it in an importable module" in r.stderr
    load = f"import divroute; divroute.load({str(model)!r})"
    elsewhere = subprocess.run([sys.executable, "-c", load], capture_output=True, text=True,
                               timeout=300, cwd=tmp_path)
    assert elsewhere.returncode != 0 and "divergence function __main__:kl2" in elsewhere.stderr


# ---- a third sweep: files as users name them, and free areas that are dropped -------------

def test_an_output_naming_an_input_is_refused_and_the_input_kept(plain, tmp_path, capsys):
    model = tmp_path / "plain.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    before = model.read_bytes()
    code, _, err = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "--json", "-o", str(model)], capsys)
    assert code == 1 and f"cannot write {model}: it is the input" in err
    code, _, err = run(["plot", str(model), "--to", "8.5", "4.5", "-o", str(model)], capsys)
    assert code == 1  # (a model is no figure either)
    link = tmp_path / "again.npz"
    link.symlink_to(model)  # the same file by another name
    code, _, err = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "-o", str(link)], capsys)
    assert code == 1 and "it is the input" in err
    assert model.read_bytes() == before


def test_a_build_writes_npz_models_only_and_never_over_its_map(tmp_path, capsys):
    from PIL import Image

    image = tmp_path / "room.pgm"
    A = np.full((20, 30), 254, np.uint8)
    A[0] = A[-1] = 0
    A[:, 0] = A[:, -1] = 0
    Image.fromarray(A).save(image)
    (tmp_path / "room.yaml").write_text("image: room.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n")
    before = image.read_bytes()
    for out, say in ((image, "MODEL must end in .npz"), (tmp_path / "m.txt", "must end in .npz")):
        code, _, err = run(["build", str(tmp_path / "room.yaml"), "--vertices", "2000", "-o",
                            str(out), "--quiet"], capsys)
        assert code == 1 and say in err
    # An image named like a model is the input all the same.
    (tmp_path / "img.npz").write_bytes(before)
    (tmp_path / "r2.yaml").write_text((tmp_path / "room.yaml").read_text()
                                      .replace("room.pgm", "img.npz"))
    code, _, err = run(["build", str(tmp_path / "r2.yaml"), "--vertices", "2000", "-o",
                        str(tmp_path / "img.npz"), "--quiet"], capsys)
    assert code == 1 and "it is the input" in err
    assert image.read_bytes() == before == (tmp_path / "img.npz").read_bytes()


def test_dash_is_standard_output_for_text_and_no_file_for_models(plain, tmp_path, capsys,
                                                                  monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "plain.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    capsys.readouterr()
    code, out, _ = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "--json", "-o", "-"], capsys)
    assert code == 0 and out.lstrip().startswith("{") and not (tmp_path / "-").exists()
    code, _, err = run(["export", str(model), "-o", "-"], capsys)
    assert code == 1 and "cannot write '-'" in err and not (tmp_path / "-").exists()


def test_dev_stdout_into_a_pipe_is_refused_before_any_work(plain, tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    model = tmp_path / "plain.npz"
    r = subprocess.run(
        f"{sys.executable} -m divroute build {plain} --vertices 2000 -q -o {model} && "
        f"{sys.executable} -m divroute route {model} --from 1.5 1.5 --to 8.5 4.5 --json "
        f"-o /dev/stdout | cat", shell=True, capture_output=True, text=True, timeout=300,
        env=env)
    assert "cannot write /dev/stdout: it exists and is not a regular file" in r.stderr
    assert "/proc/" not in r.stderr and ".part" not in r.stderr


def test_dropping_a_second_free_area_warns_and_says_how_to_keep_it(tmp_path, capsys):
    from divroute.domain import Domain
    from divroute.maps import grid_to_domain

    rooms = np.zeros((10, 21), dtype=bool)
    rooms[1:9, 1:10] = True
    rooms[1:9, 11:18] = True  # a second room, 56 of 128 free cells
    with pytest.warns(DivrouteWarning, match=r"kept the largest of 2 separate free areas "
                      r"\(72 of 128, 56\.2 %\); the largest dropped one \(56\) holds"):
        d = grid_to_domain(rooms)
    assert d.area == 72
    held = grid_to_domain(rooms, component=(14.0, 5.0))  # the one asked for: no warning
    assert held.area == 56
    specks = np.zeros((40, 40), dtype=bool)
    specks[6:39, 1:39] = True  # 1,254 cells
    specks[2, 2] = specks[2, 30] = True  # single free cells walled in: no word
    specks[1:4, 10:18] = True  # a pocket of 24 cells, 1.9 % of the rest: no word either
    grid_to_domain(specks)  # (warnings are errors in the tests)
    specks[1:4, 10:36] = True  # 78 cells, 6.2 %: a warning
    with pytest.warns(DivrouteWarning, match="kept the largest of 3 separate free areas"):
        grid_to_domain(specks)
    two = {"type": "MultiPolygon", "coordinates": [
        [[[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]],
        [[[20, 0], [29, 0], [29, 9], [20, 9], [20, 0]]]]}
    path = tmp_path / "two.geojson"
    path.write_text(json.dumps(two))
    from divroute.maps import read_domain

    with pytest.warns(DivrouteWarning, match=r"kept the largest of 2 .* holds \(2\d"):
        d = read_domain(path)
    assert d.area == 100
    assert Domain.from_file(path, component="largest") == d  # asked for: quietly
    code, _, err = run(["build", str(path), "--vertices", "2000", "-q", "-o",
                        str(tmp_path / "two.npz")], capsys)  # the command's own voice
    assert code == 0 and "divroute: warning: MultiPolygon: kept the largest of 2" in err
    code, _, err = run(["build", str(path), "--vertices", "2000", "-q", "--free-point", "25",
                        "5", "-o", str(tmp_path / "small.npz")], capsys)
    assert code == 0 and "warning" not in err


def test_a_scenario_across_two_free_components_says_so(tmp_path, capsys):
    """Both cells free, in two rooms with no door: 'different free components', not 'goal
    outside the domain' (when each room holds a start, each has its planner)."""
    rooms = tmp_path / "rooms.map"
    rooms.write_text("type octile\nheight 6\nwidth 12\nmap\n@@@@@@@@@@@@\n@....@@....@\n"
                     "@....@@....@\n@....@@....@\n@....@@....@\n@@@@@@@@@@@@\n")
    scen = tmp_path / "rooms.map.scen"
    scen.write_text("version 1\n0\trooms.map\t12\t6\t1\t1\t3\t3\t2.82842712\n"
                    "0\trooms.map\t12\t6\t8\t1\t10\t3\t2.82842712\n"
                    "0\trooms.map\t12\t6\t1\t1\t9\t3\t8.0\n")
    code, out, _ = run(["scen", str(rooms), str(scen), "--vertices", "3000", "-q", "--method",
                        "optimal", "--json"], capsys)
    report = json.loads(out)
    assert code == 0 and report["total"]["successes"] == 2
    (failure,) = report["failures"]
    assert failure["line"] == 4
    assert "the goal (9.5, 3.5) lies in another free area of the map than the start" in \
        failure["reason"]


def test_small_messages_name_what_was_wrong(plain, tmp_path, capsys):
    import errno

    from divroute.errors import ModelFileError
    from divroute.modelfile import atomic_write

    def full(fh):
        fh.write(b"x" * 10)
        raise OSError(errno.EFBIG, "File too large")

    out = tmp_path / "big.npz"
    with pytest.raises(ModelFileError, match=r"cannot write .*big.npz: File too large"):
        atomic_write(out, full)
    assert [f.name for f in tmp_path.iterdir()] == ["plain.map"]  # no output, no temporary
    code, _, err = run(["route", str(plain), "--from", "1.5", "1.5", "--to", "8.5", "4.5"],
                       capsys)
    assert code == 1 and "plain.map: a map, not a model file; build a model from it" in err
    code, _, err = run(["build", str(plain), "--unknown", "free", "-o", str(out)], capsys)
    assert code == 2 and "--unknown applies only to ROS map_server maps" in err
    model = tmp_path / "plain.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    pairs = tmp_path / "pairs.txt"
    pairs.write_text("# start goal\n1.5 1.5 8.5 4.5\n\n1.5 1.5 50 50\n")
    code, _, err = run(["route", str(model), "--pairs", str(pairs)], capsys)
    assert code == 1 and "pairs.txt:4: goal (50, 50) is outside the domain" in err


def test_a_second_to_is_a_usage_error_not_the_goal(plain, tmp_path, capsys):
    model = tmp_path / "plain.npz"
    assert cli.main(["build", str(plain), "--vertices", "2000", "-o", str(model),
                     "--quiet"]) == 0
    for command in (["route", str(model), "--from", "1.5", "1.5"],
                    ["plot", str(model), "-o", str(tmp_path / "f.png")]):
        with pytest.raises(SystemExit) as exc:
            cli.main([*command, "--to", "8.5", "4.5", "--to", "2.5", "4.5"])
        assert exc.value.code == 2
        assert "--to given twice; give it once" in capsys.readouterr().err
    code, out, _ = run(["route", str(model), "--from", "1.5", "1.5", "--from", "2.5", "1.5",
                        "--to", "8.5", "4.5", "--json"], capsys)  # --from repeats by design
    assert code == 0 and out.count('"reached": true') == 2


def test_harmonic_sinks_at_an_interior_vertex_and_says_why_it_stops():
    """A goal whose triangle has three boundary corners (beside a closed contact) made the
    baseline use the last interior vertex's potential (index -1): it walked away to (9.9,
    0.1). A plateau of the double-precision potential stops it with a reason now."""
    import warnings

    import divroute

    d = divroute.Domain([(0, 0), (10, 0), (10, 10), (0, 10)], [[(4, 3), (6, 3), (5, 0)]])
    p = divroute.build(d, vertices=4000, coords=8)
    a, b = (4.9, 0.05), (5.1, 0.05)
    best = p.route(a, b, method="optimal").length
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning either (G[y] was 0)
        for kw in ({}, {"variant": "fresh"}, {"log_space": False}):
            r = p.route(a, b, method="harmonic", **kw)
            assert r.reached and r.length == pytest.approx(best, rel=1e-9), kw
    corridor = divroute.build(divroute.Domain([(0, 0), (40, 0), (40, 1), (0, 1)]),
                              vertices=3000, coords=8)
    r = corridor.route((38.5, 0.5), (1.5, 0.5), method="harmonic", log_space=False)
    assert not r.reached and "no neighbour has a lower potential (a plateau" in r.info["reason"]
    assert corridor.route((38.5, 0.5), (1.5, 0.5), method="harmonic").reached


def test_a_mesh_far_larger_than_asked_warns_and_a_geometry_in_memory_takes_a_component():
    import shapely

    import divroute

    rooms = shapely.union_all([shapely.box(0, 0, 4, 4), shapely.box(4, 2 - 1e-4, 5, 2 + 1e-4),
                               shapely.box(5, 0, 9, 4)])  # joined by a channel 2e-4 wide
    with pytest.warns(DivrouteWarning, match=r"the mesh has [\d,]+ vertices, [\d.]+x "
                      r"vertices=4,000: features narrower than its spacing"):
        p = divroute.build(rooms, vertices=4000, coords=8)
    assert p.n_vertices > 3 * 4000
    two = shapely.MultiPolygon([shapely.box(0, 0, 4, 4), shapely.box(5, 0, 7, 2)])
    with pytest.raises(InvalidDomainError, match=r"map_options=\{'component': \.\.\.\}"):
        divroute.build(two, vertices=2000, coords=8)
    small = divroute.build(two, vertices=2000, coords=8, map_options={"component": (6, 1)})
    assert small.domain.area == 4.0
    with pytest.raises(Exception, match="inflate applies only to map files"):
        divroute.build(two, vertices=2000, map_options={"inflate": 0.1})


# -- a fifth sweep: files as they circulate -------------------------------------------------

def _ros_files(tmp_path, header: bytes, A=None):
    from PIL import Image

    A = np.full((20, 30), 254, np.uint8) if A is None else A
    A[:2], A[-2:], A[:, :2], A[:, -2:] = 0, 0, 0, 0
    Image.fromarray(A).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_bytes(header)
    return tmp_path / "m.yaml"


def test_ros_yaml_with_tabs_reads_as_map_server_does(tmp_path):
    """Tabs after a colon, before a comment and in a flow list (YAML 1.2 and yaml-cpp take
    them; PyYAML refused the file)."""
    tabs = _ros_files(tmp_path, b"image:\tm.pgm\nresolution: 0.1\t# metres per pixel\n"
                      b"origin: [1.0,\t2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
                      b"free_thresh: 0.196\n")
    dom = read_ros_map(tabs)
    assert dom.bounds == pytest.approx((1.2, 2.2, 3.8, 3.8))


def test_ros_yaml_repeating_a_key_is_refused(tmp_path):
    """PyYAML keeps the last of two 'resolution:' lines silently (the map came out twice as
    large); YAML forbids it, and the message names both lines."""
    dup = _ros_files(tmp_path, b"image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
                     b"occupied_thresh: 0.65\nfree_thresh: 0.196\nresolution: 0.2\n")
    with pytest.raises(InvalidDomainError, match=r"line 7, column 1: the key 'resolution' "
                                                 r"repeats the one on line 2"):
        read_ros_map(dup)


def test_ros_grey_lookup_matches_the_pixel_formula():
    """Large grey images are classified through a table of their values: the same classes
    as the per-pixel formula, which small images (and each chunk here) still take."""
    from divroute.maps.ros import classify_pixels

    rng = np.random.default_rng(5)
    for dtype, top in ((np.uint8, 256), (np.uint16, 65536)):
        A = rng.integers(0, top, size=(300, 400), dtype=dtype)
        for opts in ({}, {"negate": True}, {"mode": "scale"}, {"mode": "raw"},
                     {"occupied_thresh": 0.5, "free_thresh": 0.4}):
            big = classify_pixels(A, **opts)
            small = [classify_pixels(A[:, c:c + 1], **opts) for c in range(0, 400, 1)]
            for k in range(3):
                assert np.array_equal(big[k], np.hstack([s[k] for s in small]))


def test_ros_image_beyond_the_limit_is_refused_before_decoding(tmp_path, monkeypatch):
    """Pillow's decompression-bomb guard is lifted for map images (a 13,500 px square was
    refused), and divroute's own limit names the size."""
    from PIL import Image

    from divroute.maps import ros

    path = _ros_files(tmp_path, b"image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n"
                      b"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    before = Image.MAX_IMAGE_PIXELS
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)  # Pillow would refuse 600 pixels
    assert read_ros_map(path).area == pytest.approx(26 * 16 * 0.01)
    assert Image.MAX_IMAGE_PIXELS == 100  # restored
    monkeypatch.setattr(ros, "MAX_PIXELS", 599)
    with pytest.raises(InvalidDomainError, match=r"30 x 20 pixels, more than divroute reads"):
        read_ros_map(path)
    assert before is not None


def test_pairs_file_with_bom_and_header(tmp_path):
    from divroute.cli import read_pairs

    path = tmp_path / "pairs.csv"
    path.write_bytes("\ufeffx0,y0,x1,y1\n1,2,3,4\n# c\n5 6 7 8\n".encode())
    assert list(read_pairs(path)) == [((1, 2), (3, 4)), ((5, 6), (7, 8))]
    path.write_text("1,2,3,4\nx0,y0,x1,y1\n")  # a header is only the first line
    with pytest.raises(Exception, match=r"pairs.csv:2: expected four numbers"):
        read_pairs(path)


@pytest.mark.parametrize("text", ["SRID=4326;POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0))",
                                  "POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0));",
                                  "srid=3857; POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0)) ;\n"])
def test_ewkt_and_sql_semicolons(tmp_path, text):
    from divroute.maps import read_domain, resolve_domain

    assert resolve_domain(text).area == 16
    (tmp_path / "d.wkt").write_text(text)
    assert read_domain(tmp_path / "d.wkt").area == 16


def test_movingai_type_value_is_case_insensitive(tmp_path):
    (tmp_path / "m.map").write_text(PLAIN.replace("type octile", "Type Octile"))
    assert read_movingai_map(tmp_path / "m.map").area == read_movingai_map(
        _write(tmp_path / "n.map", PLAIN)).area


def _write(path, text):
    path.write_text(text)
    return path


def test_polygon_file_min_hole_area_and_warning_source(tmp_path):
    """--min-hole-area drops small obstacles of polygon files too (it was ignored), and a
    warning about dropped free areas names the file (it said 'MultiPolygon')."""
    from divroute.errors import DivrouteWarning
    from divroute.maps import read_domain

    rooms = {"type": "Polygon", "coordinates": [
        [[0, 0], [10, 0], [10, 6], [0, 6], [0, 0]],
        [[1, 1], [2, 1], [2, 2], [1, 2], [1, 1]],      # 1 m^2
        [[4, 1], [6, 1], [6, 3], [4, 3], [4, 1]]]}     # 4 m^2
    path = tmp_path / "rooms.geojson"
    path.write_text(json.dumps(rooms))
    assert len(read_domain(path).holes) == 2
    assert len(read_domain(path, min_hole_area=2).holes) == 1
    assert len(read_domain(path, min_hole_area=5).holes) == 0
    narrow = {"type": "Polygon", "coordinates": [
        [[0, 0], [10, 0], [10, 4], [0, 4], [0, 0]],
        [[4.8, -0.0], [5.2, 0], [5.2, 3.9], [4.8, 3.9], [4.8, 0]]]}
    narrow["coordinates"][1] = [[4.8, 0.5], [5.2, 0.5], [5.2, 4.0 - 0.2], [4.8, 3.8], [4.8, 0.5]]
    narrow["coordinates"][0] = [[0, 0], [10, 0], [10, 4], [0, 4], [0, 0]]
    path = tmp_path / "narrow.geojson"
    path.write_text(json.dumps(narrow))
    with pytest.warns(DivrouteWarning, match=r"^.*narrow\.geojson: kept the largest of 2"):
        read_domain(path, inflate=0.3)


def test_ros_maze_reads_with_the_default_simplification(tmp_path):
    """A maze of 1-pixel corridors off the origin: a simplified chord came within rounding
    of another ring's corner, and the domain refused the outline (a verification sweep);
    such chords are made exact again."""
    from PIL import Image

    sys.path.insert(0, str(Path(__file__).parent))
    from _grids import perfect_maze

    free = perfect_maze(np.random.default_rng(0), 41)
    Image.fromarray(np.where(free, 254, 0).astype(np.uint8)).save(tmp_path / "maze.pgm")
    (tmp_path / "maze.yaml").write_text("image: maze.pgm\nresolution: 0.05\n"
                                        "origin: [-10.0, -10.0, 0.0]\nnegate: 0\n"
                                        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    dom = read_ros_map(tmp_path / "maze.yaml")
    exact = read_ros_map(tmp_path / "maze.yaml", simplify=0)
    assert exact.to_shapely().buffer(1e-9).covers(dom.to_shapely())
    assert dom.area > 0.9 * exact.area


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_random_grids_read_simplified_and_inside(yaw):
    """Random 50 x 50 grids at 20 % blocked, ROS-like (5 cm, off the origin, one-cell
    simplification): every one reads, with the same holes as the exact outline, inside it
    (1 in 24 was refused, as rings within rounding of each other)."""
    from divroute.maps.raster import grid_to_domain

    h = 0.05
    for seed in range(12):
        G = np.random.default_rng(seed).random((50, 50)) > 0.2
        opts = dict(cell=h, origin=(-10.0, -10.0), yaw=yaw, min_hole_area=4 * h * h,
                    component="largest")
        dom = grid_to_domain(G, simplify=h, **opts)
        exact = grid_to_domain(G, **opts)
        assert exact.to_shapely().buffer(1e-9).covers(dom.to_shapely())


def test_inflated_rotated_exact_outline_reads():
    """The buffer of a rotated outline left vertices a rounding apart ('vertex 58 repeats
    vertex 57'); those are dropped, inward only."""
    from divroute.maps.raster import grid_to_domain

    G = np.random.default_rng(0).random((50, 50)) > 0.15
    dom = grid_to_domain(G, cell=0.05, origin=(-1.3, 2.7), yaw=0.3, simplify=0.0,
                         inflate=0.065, component="largest")
    assert dom.area > 0


def test_pairs_header_quoted():
    from divroute.cli import _is_name

    assert _is_name('"x0"') and _is_name("'y1'") and not _is_name('"1.5"')


def test_svg_figures_rasterise_the_field(tmp_path, capsys):
    """The field's triangles were vector shapes: an SVG of 33 MB at k = 10.7k. They are an
    embedded image now (the isolines and paths stay vector), the file some 30x smaller."""
    model = tmp_path / "m.npz"
    assert cli.main(["build", "holes3", "--vertices", "3000", "-o", str(model),
                     "--quiet"]) == 0
    svg = tmp_path / "f.svg"
    code, _, _ = run(["plot", str(model), "--to", "0.9", "0.9", "--from", "0.1", "0.1",
                      "-o", str(svg)], capsys)
    text = svg.read_text()
    assert code == 0 and "<image" in text
    assert text.count("<path") < 2000  # 6,000 triangles were one path each


def test_movingai_map_takes_a_robot_radius_in_cells(plain, tmp_path):
    """--inflate was listed for .map files but refused: it grows the obstacles by R cells."""
    exact = read_movingai_map(plain)
    grown = read_movingai_map(plain, inflate=0.5, component="largest")
    assert grown.area < exact.area
    assert exact.to_shapely().buffer(-0.5 + 1e-9, join_style="mitre").covers(
        grown.to_shapely().buffer(-1e-9))
    from divroute.maps import read_domain

    assert read_domain(plain, inflate=0.5, component="largest").area == pytest.approx(grown.area)


def test_free_point_on_a_gallery_domain_names_its_flag(tmp_path, capsys):
    code, _, err = run(["build", "office", "--free-point", "1", "1", "-o",
                        str(tmp_path / "z.npz")], capsys)
    assert code == 2 and "--free-point applies only to map files" in err  # not --component


@pytest.mark.parametrize("args, said", [
    (["--max-segment-length", "2"],
     "--max-segment-length applies to --partition edges only, got --partition auto"),
    (["--width", "0.5"], "(give --basis tent or gaussian, or no --width)"),
])
def test_cli_messages_name_flags_not_parameters(tmp_path, capsys, args, said):
    """The library's messages said max_segment_length, partition='edges', basis='tent';
    the command line shows its own flags."""
    code, _, err = run(["build", "office", "-o", str(tmp_path / "q.npz"), *args], capsys)
    assert code == 2 and said in err  # a usage error, refused before the map is read


def test_simplify_that_cannot_shrink_says_so(tmp_path):
    """A polygon file's --simplify only drops vertices whose removal shrinks the free space:
    on convex obstacles it drops none, and says so (a QA sweep saw it do nothing quietly)."""
    from divroute.errors import DivrouteWarning
    from divroute.maps import read_domain

    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    disc = [[5 + np.cos(t), 5 + np.sin(t)] for t in a]
    path = tmp_path / "disc.geojson"
    path.write_text(json.dumps({"type": "Polygon", "coordinates": [
        [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], disc + [disc[0]]]}))
    with pytest.warns(DivrouteWarning, match=r"simplify=0.3 kept 18 of 18 vertices.*convex "
                                             r"obstacles keep their corners"):
        dom = read_domain(path, simplify=0.3)
    assert len(dom.holes[0]) == 12
