"""The command line as a QA sweep used it: Ctrl-C inside compiled code, progress off a
terminal, the JSON of a pairs file, contradictory options, scenario warm-up and lines, and a
routing table given where a model is wanted."""

from __future__ import annotations

import argparse
import json

import pytest
from _cli import run

import divroute
from divroute import cli, scenarios
from divroute.errors import DivrouteWarning
from divroute.maps.movingai import Scenario, read_scenarios
from divroute.progress import Progress, as_progress

PLAIN = "type octile\nheight 6\nwidth 10\nmap\n" + "\n".join(["." * 10] * 6) + "\n"


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "plain.map").write_text(PLAIN)
    path = d / "plain.npz"
    assert cli.main(["build", str(d / "plain.map"), "--vertices", "2000", "--sites", "20",
                     "-o", str(path), "--quiet"]) == 0
    return path


def _wrapped_interrupt() -> SystemError:
    """What numba raises for Ctrl-C in compiled code: SystemError from SystemError from the
    KeyboardInterrupt (seen: _numba_unpickle, then the kernel's dispatcher)."""
    try:
        try:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as e:
                raise SystemError("<function _numba_unpickle> returned a result with an "
                                  "exception set") from e
        except SystemError as e:
            raise SystemError("CPUDispatcher(<function _trace_kernel>) returned a result "
                              "with an exception set") from e
    except SystemError as e:
        return e


def test_ctrl_c_inside_compiled_code_is_an_interrupt(capsys):
    def interrupted(_args):
        raise _wrapped_interrupt()

    def broken(_args):
        raise SystemError("a real bug")

    args = argparse.Namespace(func=interrupted, command="route", debug=False)
    assert cli._run(args) == 130
    assert capsys.readouterr().err.strip() == "divroute: interrupted"
    args.func = broken
    with pytest.raises(SystemError, match="a real bug"):
        cli._run(args)


def test_progress_off_a_terminal_is_one_line_a_step(capsys):
    prog = Progress(True)  # pytest's captured stderr is no terminal
    assert not prog.bars
    with prog.step("meshing"):
        pass
    with prog.loop("routes", 3, unit="routes") as advance:
        for _ in range(3):
            advance()
    prog.message("re-meshing: 10 vertices")
    err = capsys.readouterr().err
    assert "\r" not in err and "\x1b" not in err
    lines = err.splitlines()
    assert lines[0].startswith("meshing: ") and lines[0].endswith(" ms")
    assert lines[1].startswith("routes: 3 of 3 routes in ")
    assert lines[2] == "re-meshing: 10 vertices"
    Progress(False).message("not shown")
    assert capsys.readouterr().err == ""


def test_a_pairs_file_gives_a_json_list_however_short(model, tmp_path, capsys):
    pairs = tmp_path / "one.txt"
    pairs.write_text("1.5 1.5 8.5 4.5\n")
    code, out, err = run(["route", str(model), "--pairs", str(pairs), "--json"], capsys)
    assert code == 0 and isinstance(json.loads(out), list) and len(json.loads(out)) == 1
    assert "routes: " not in err  # one route: no bar, no line
    pairs.write_text("1.5 1.5 8.5 4.5\n2.5 1.5 8.5 3.5\n")
    code, out, err = run(["route", str(model), "--pairs", str(pairs), "--json"], capsys)
    assert code == 0 and len(json.loads(out)) == 2
    assert "routes: 2 of 2 routes in " in err and "routes:" not in out
    code, out, _ = run(["route", str(model), "--from", "1.5", "1.5", "--to", "8.5", "4.5",
                        "--json"], capsys)
    assert code == 0 and isinstance(json.loads(out), dict)


@pytest.mark.parametrize(("argv", "said"), [
    (["scen", "--summarize", "r.jsonl", "plain.map"], "--summarize reads a results file"),
    (["scen", "{model}"], "a model runs with its scenario file"),
])
def test_contradictory_scen_options_are_usage_errors(model, capsys, argv, said):
    code, _, err = run([a.replace("{model}", str(model)) for a in argv], capsys)
    assert code == 2 and said in err


def test_a_scenario_with_optimal_zero_between_two_cells_is_warned(tmp_path):
    path = tmp_path / "z.scen"
    path.write_text("version 1\n0\tplain.map\t10\t6\t1\t1\t1\t1\t0\n"
                    "0\tplain.map\t10\t6\t2\t2\t5\t5\t0\n0\tplain.map\t10\t6\t2\t2\t5\t2\t3\n")
    with pytest.warns(DivrouteWarning, match=r"z\.scen:3: 1 scenario gives optimal length 0"):
        got = read_scenarios(path)
    assert len(got) == 3


def test_warm_up_runs_a_scenario_that_does_the_work(model, monkeypatch):
    planner = divroute.load(model)
    calls = []
    real = scenarios._route_one

    def spy(p, s, method, divergence):
        calls.append(s.line)
        return real(p, s, method, divergence)

    monkeypatch.setattr(scenarios, "_route_one", spy)
    same = Scenario(0, "plain.map", 10, 6, (1.5, 1.5), (1.5, 1.5), 0.0, 2)
    real_one = Scenario(0, "plain.map", 10, 6, (1.5, 1.5), (8.5, 4.5), 7.9, 3)
    scenarios.run_scenarios(planner, [same, real_one], method="mesh")
    assert calls[0] == 3  # the warm-up: not the start == goal line
    assert calls[1:] == [2, 3]


def test_a_routing_table_where_a_model_is_wanted_says_what_to_do(model, tmp_path, capsys):
    table = tmp_path / "t.npz"
    assert cli.main(["export", str(model), "-o", str(table)]) == 0
    capsys.readouterr()
    code, _, err = run(["route", str(table), "--from", "1.5", "1.5", "--to", "8.5", "4.5"],
                       capsys)
    assert code == 1 and "a routing table, made by `divroute export`" in err
    assert "divroute.load_table(path)" in err
    with pytest.raises(divroute.ModelFileError, match=r"a model; divroute\.load\(path\)"):
        divroute.load_table(model)


def test_progress_none_is_off():
    assert not as_progress(None).enabled


def test_resume_without_out_and_a_table_not_npz_are_refused(model, tmp_path, capsys):
    code, _, err = run(["scen", str(model.with_name("plain.map")), "--resume"], capsys)
    assert code == 2 and "--resume continues a results file: give it with --out" in err
    code, _, err = run(["export", str(model), "-o", str(tmp_path / "t.txt")], capsys)
    assert code == 1 and "TABLE must end in .npz" in err
    assert not (tmp_path / "t.txt").exists()


def test_the_build_names_the_initial_graph_it_made(tmp_path, capsys):
    (tmp_path / "p.map").write_text(PLAIN)
    code, out, _ = run(["build", str(tmp_path / "p.map"), "--vertices", "1500", "--sites",
                        "12", "-o", str(tmp_path / "p.npz"), "--quiet"], capsys)
    assert code == 0 and "12 sites, " in out and " Voronoi + " in out
