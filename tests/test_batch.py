"""Benchmark suites over many maps (divroute.batch): pairing, the per-map task, a Dask
LocalCluster on loopback (a worker killed mid-run), interrupted and resumed runs, summaries,
bad inputs, and the tolerant .scen reader; the `divroute scen` command line at the end."""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from _grids import perfect_maze
from scipy.sparse.csgraph import connected_components, dijkstra

from divroute import batch
from divroute.batch import (
    ROW_FIELDS,
    pair_maps,
    read_results,
    run_batch,
    scen_command,
    summarize,
    summary_markdown,
)
from divroute.errors import (
    DivrouteError,
    DivrouteWarning,
    InvalidDomainError,
    ModelFileError,
    ParameterError,
)
from divroute.maps.movingai import octile_graph, read_scenarios

#: Tiny builds, so six maps build and route in about a second.
BUILD = {"vertices": 3000, "coords": 12, "sites": 60}


# -- generated maps and their scenario files ---------------------------------------------------


def random_map(rng, size=24, fraction=0.18):
    free = rng.random((size, size)) > fraction
    return free


maze_map = perfect_maze


def rooms_map(rng, size=24, room=10):
    free = np.zeros((size, size), dtype=bool)
    for i in range(2):
        for j in range(2):
            free[1 + i * (room + 1):1 + i * (room + 1) + room,
                 1 + j * (room + 1):1 + j * (room + 1) + room] = True
    for wall in range(4):  # a door in each of the four inner walls
        d = int(rng.integers(1, room - 2))
        if wall < 2:
            free[room + 1, 1 + wall * (room + 1) + d:3 + wall * (room + 1) + d] = True
        else:
            free[1 + (wall - 2) * (room + 1) + d:3 + (wall - 2) * (room + 1) + d, room + 1] = True
    return free


def write_map(path, free, *, trailer=""):
    H, W = free.shape
    rows = ["".join("." if f else ("T" if (x + y) % 3 == 0 else "@") for x, f in enumerate(r))
            for y, r in enumerate(free)]
    path.write_text(f"type octile\nheight {H}\nwidth {W}\nmap\n" + "\n".join(rows) + "\n"
                    + trailer)
    return path


def scen_lines(name, free, n, rng):
    """``n`` problems between random cells of the largest component, with octile optima."""
    H, W = free.shape
    G = octile_graph(free)
    cells = np.flatnonzero(free.ravel())
    _, labels = connected_components(G, directed=False)
    cells = cells[labels[cells] == np.bincount(labels[cells]).argmax()]
    src, dst = np.array([rng.choice(cells, 2, replace=False) for _ in range(n)]).T
    D = dijkstra(G, directed=False, indices=src)
    out = []
    for k, (s, g) in enumerate(zip(src, dst)):
        d = float(D[k, g])
        out.append(f"{int(d // 8)}\t{name}\t{W}\t{H}\t{s % W}\t{s // W}\t{g % W}\t{g // W}\t"
                   f"{d:.8f}")
    return out


def write_scen(path, lines, *, trailer=""):
    path.write_text("version 1\n" + "\n".join(lines) + "\n" + trailer)
    return path


def make_suite(folder, *, scenarios=10, seed=16):
    """Six 24 x 24 maps (two random, two mazes, two of rooms), each with NAME.map.scen."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    kinds = [("random", random_map), ("maze", maze_map), ("rooms", rooms_map)]
    paths = []
    for k in range(6):
        kind, make = kinds[k % 3]
        free = make(rng)
        name = f"{kind}{k}.map"
        write_map(folder / name, free)
        write_scen(folder / f"{name}.scen", scen_lines(name, free, scenarios, rng))
        paths.append(folder / name)
    return paths


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    folder = tmp_path_factory.mktemp("suite")
    make_suite(folder)
    return folder


@pytest.fixture(scope="module")
def pairs(suite):
    return pair_maps([suite])


@pytest.fixture(scope="module")
def reference(pairs, tmp_path_factory):
    """The single-process run: rows without their times, and the file."""
    out = tmp_path_factory.mktemp("ref") / "reference.jsonl"
    rep = run_batch(pairs, out, build_options=BUILD)
    assert not rep["failed"] and rep["ran"] == [p.name for p in pairs]
    return {"rows": content(out), "report": rep, "path": out}


def content(path):
    """A results file as a sorted list of its rows without the times; asserts every line is
    whole JSON and every (map, index, method) key is there once."""
    text = Path(path).read_text()
    assert text == "" or text.endswith("\n")
    rows = [json.loads(line) for line in text.splitlines()]
    keys = [(r["map"], r["index"], r["method"]) for r in rows]
    assert len(keys) == len(set(keys)), "a scenario is in the file twice"
    return sorted(({k: v for k, v in r.items() if k != "ms"} for r in rows),
                  key=lambda r: (r["map"], r["index"], r["method"]))


def total(pairs):
    return sum(p.scenarios for p in pairs)


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes on 127.0.0.1, closed after the module's tests."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                  silence_logs=logging.ERROR) as cl, \
            distributed.Client(cl, set_as_default=False) as client:
        yield cl, client


# -- the single-process run --------------------------------------------------------------------


def test_reference_run_is_every_scenario_once_with_its_fields(pairs, reference):
    rows = reference["rows"]
    assert len(rows) == total(pairs) == 60
    assert {(r["map"], r["index"]) for r in rows} == {(p.name, i) for p in pairs
                                                      for i in range(p.scenarios)}
    line = json.loads(reference["path"].read_text().splitlines()[0])
    assert list(line) == list(ROW_FIELDS)
    scen = {p.name: read_scenarios(p.scen) for p in pairs}
    for r in rows:
        s = scen[r["map"]][r["index"]]
        assert r["method"] == "graph" and r["line"] == s.line and r["bucket"] == s.bucket
        assert r["optimal"] == pytest.approx(s.optimal)
        assert r["success"], r
        assert r["ratio"] == pytest.approx(r["length_taut"] / r["optimal"])
        assert r["ratio_raw"] == pytest.approx(r["length_raw"] / r["optimal"])
        # below 1 where a segment grazes a corner that an octile step may not cut (mazes)
        assert 0.5 < r["ratio"] <= r["ratio_raw"] + 1e-9
    assert all(isinstance(json.loads(x)["ms"], float)
               for x in reference["path"].read_text().splitlines())


def test_rows_equal_the_single_map_pipeline(pairs):
    """One map's task gives what `divroute scen MAP SCEN` computes (run_scenarios)."""
    from divroute.maps.movingai import read_movingai_grid
    from divroute.scenarios import run_scenarios

    p = pairs[1]
    res = batch.run_map(p.map, p.scen, **BUILD)
    grid = read_movingai_grid(p.map)
    scen = read_scenarios(p.scen)
    planners = batch.map_planners(grid, scen, **BUILD)
    rep = run_scenarios(planners, scen, method="graph")
    ratios = [r["ratio"] for r in res["rows"]]
    assert rep["total"]["successes"] == sum(r["success"] for r in res["rows"]) == p.scenarios
    assert rep["total"]["ratio_median"] == pytest.approx(np.median(ratios), rel=1e-12)
    assert rep["total"]["ratio_max"] == pytest.approx(max(ratios), rel=1e-12)
    assert res["error"] is None and res["pid"] == os.getpid()


def test_the_task_reports_a_map_it_cannot_build(tmp_path):
    free = np.zeros((6, 6), dtype=bool)
    free[1, 1:5] = True
    m = write_map(tmp_path / "line.map", free)
    s = write_scen(tmp_path / "line.map.scen", ["0\tline.map\t6\t6\t1\t1\t4\t1\t3"])
    res = batch.run_map(m, s, coords=2)  # fewer than 3 coordinates: refused
    assert res["rows"] == [] and res["error"].startswith("ParameterError: ")


# -- a Dask LocalCluster on loopback -----------------------------------------------------------


def test_local_cluster_of_two_workers_equals_the_single_process_run(pairs, reference, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "cluster.jsonl"
    rep = run_batch(pairs, out, workers=2, build_options=BUILD)
    assert content(out) == reference["rows"]
    assert sorted(rep["ran"]) == sorted(p.name for p in pairs) and not rep["failed"]
    assert rep["duplicates"] == 0 and rep["workers"] == 2
    # two worker processes did the work, not this one
    assert len(set(rep["pids"].values())) == 2 and os.getpid() not in rep["pids"].values()
    # each map's lines are contiguous: one write per map
    names = [json.loads(x)["map"] for x in out.read_text().splitlines()]
    assert sum(a != b for a, b in zip(names, names[1:])) == len(pairs) - 1


def test_a_worker_killed_mid_run_has_its_map_run_elsewhere(pairs, reference, cluster, tmp_path):
    cl, client = cluster
    out = tmp_path / "killed.jsonl"
    done: dict = {}

    def target():
        try:
            done["report"] = run_batch(pairs, out, scheduler=cl.scheduler_address,
                                       build_options=BUILD, delay=1.0)
        except BaseException as err:  # noqa: BLE001 - handed to the test thread
            done["error"] = err

    pids = client.run(os.getpid)
    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    victim = None
    # Mid-run: some map written, and a worker busy with others (the one it runs, usually
    # one queued behind it); killed at once, so that its tasks have not finished.
    while victim is None and time.monotonic() < deadline and thread.is_alive():
        if out.exists() and out.read_text():
            busy = sorted(((len(k), a, k) for a, k in client.processing().items() if k),
                          reverse=True)
            if busy:
                victim = busy[0][1:]
                killed = pids[victim[0]]
                os.kill(killed, signal.SIGKILL)
                break
        time.sleep(0.02)
    assert victim is not None, done
    written_before = len(out.read_text().splitlines())
    thread.join(timeout=120)
    assert not thread.is_alive() and "error" not in done, done
    rep = done["report"]
    assert written_before < total(pairs)
    assert content(out) == reference["rows"]
    assert not rep["failed"] and rep["duplicates"] == 0
    lost = {str(k).rsplit("-", 1)[0] for k in victim[1]}
    assert lost and lost <= set(rep["pids"])
    # run again elsewhere (a task that had just finished when the signal came may not be)
    assert any(rep["pids"][name] != killed for name in lost)
    assert killed not in client.run(os.getpid).values()


def test_an_existing_cluster_by_its_address(pairs, reference, cluster, tmp_path):
    cl, _ = cluster
    out = tmp_path / "sched.jsonl"
    rep = run_batch(pairs[:2], out, scheduler=cl.scheduler_address, build_options=BUILD)
    want = [r for r in reference["rows"] if r["map"] in {p.name for p in pairs[:2]}]
    assert content(out) == want and rep["workers"] is None


# -- interrupted runs and resume ---------------------------------------------------------------


def test_ctrl_c_then_resume_gives_the_uninterrupted_content(pairs, reference, suite, tmp_path):
    """A real SIGINT to a run on a local cluster, then --resume in this process."""
    pytest.importorskip("distributed")
    out = tmp_path / "interrupted.jsonl"
    src = str(Path(batch.__file__).parents[1])
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {src!r})
        from divroute.batch import pair_maps, run_batch
        if __name__ == "__main__":
            run_batch(pair_maps([{str(suite)!r}]), {str(out)!r}, workers=2,
                      build_options={BUILD!r}, delay=0.8)
        """)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        # Two maps written: the first is surely whole and fsync'ed when the signal lands.
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and len({json.loads(x)["map"] for x in
                                     out.read_text().splitlines() if x.endswith("}")}) >= 2:
                break
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:  # pragma: no cover - only when the run hangs
            proc.kill()
            proc.wait()
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    partial = content(out)  # whole lines, each scenario at most once
    assert 0 < len(partial) < total(pairs)
    assert all(r in reference["rows"] for r in partial)
    rep = run_batch(pairs, out, resume=True, build_options=BUILD)
    assert content(out) == reference["rows"]
    complete_before = {r["map"] for r in partial}
    assert set(rep["skipped"]) <= complete_before and rep["skipped"]
    assert set(rep["ran"]) == {p.name for p in pairs} - set(rep["skipped"])


def test_interrupt_in_process_then_resume(pairs, reference, tmp_path, monkeypatch):
    out = tmp_path / "stopped.jsonl"
    real = batch.run_map
    calls = []

    def stopping(*args, **kwargs):
        calls.append(args[0])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(batch, "run_map", stopping)
    with pytest.raises(KeyboardInterrupt):
        run_batch(pairs, out, build_options=BUILD)
    monkeypatch.setattr(batch, "run_map", real)
    assert {r["map"] for r in content(out)} == {p.name for p in pairs[:2]}
    with pytest.raises(ParameterError, match="already holds results: --resume continues"):
        run_batch(pairs, out, build_options=BUILD)
    rep = run_batch(pairs, out, resume=True, build_options=BUILD)
    assert rep["skipped"] == [p.name for p in pairs[:2]]
    assert rep["ran"] == [p.name for p in pairs[2:]]
    assert content(out) == reference["rows"] and rep["dropped"] == 0
    assert len(rep["rows"]) == total(pairs)
    again = run_batch(pairs, out, resume=True, build_options=BUILD)  # nothing left to do
    assert again["ran"] == [] and len(again["skipped"]) == len(pairs)
    assert content(out) == reference["rows"]


def test_resume_drops_partial_maps_and_a_torn_line(pairs, reference, tmp_path):
    lines = reference["path"].read_text().splitlines(keepends=True)
    by_map: dict[str, list[str]] = {}
    for line in lines:
        by_map.setdefault(json.loads(line)["map"], []).append(line)
    a, b, c = (p.name for p in pairs[:3])
    other = json.dumps({**json.loads(by_map[a][0]), "method": "mesh"}) + "\n"
    out = tmp_path / "partial.jsonl"
    # a complete, b half, c one line torn in the middle; a line of another method stays
    out.write_text("".join(by_map[a] + by_map[b][:5] + [other]) + by_map[c][0][:40])
    rep = run_batch(pairs, out, resume=True, build_options=BUILD)
    assert rep["skipped"] == [a] and rep["dropped"] == 5 + 1
    assert set(rep["ran"]) == {p.name for p in pairs} - {a}
    got = content(out)
    assert [r for r in got if r["method"] == "graph"] == reference["rows"]
    assert [r["map"] for r in got if r["method"] == "mesh"] == [a]


def test_resume_refuses_results_made_with_other_options(pairs, reference, tmp_path):
    out = tmp_path / "other.jsonl"
    out.write_bytes(reference["path"].read_bytes())
    before = out.read_bytes()
    with pytest.raises(ParameterError, match="made with other options or files"):
        run_batch(pairs, out, resume=True, build_options={**BUILD, "vertices": 3500})
    assert out.read_bytes() == before


def test_a_results_file_with_garbage_is_refused_untouched(pairs, tmp_path):
    out = tmp_path / "garbage.jsonl"
    out.write_text('{"map": "x.map", "index": 0, "method": "graph"}\nhello\n')
    with pytest.raises(ModelFileError, match=r"garbage\.jsonl:2: not a divroute results"):
        run_batch(pairs, out, resume=True, build_options=BUILD)
    assert out.read_text().endswith("hello\n")


class _Os:
    """``os`` with one function replaced (the results writer's view of the system)."""

    def __init__(self, **replaced):
        self.replaced = replaced

    def __getattr__(self, name):
        return self.replaced.get(name, getattr(os, name))


def test_a_write_that_stops_part_way_is_cut_back(tmp_path, monkeypatch):
    path = tmp_path / "r.jsonl"
    f = batch._ResultsFile(path)
    f.start(None)
    try:
        f.append(b'{"a":1}\n')

        def half(fd, data):
            os.write(fd, bytes(data[:5]))
            raise OSError(28, "No space left on device")

        def interrupted(fd):
            raise KeyboardInterrupt

        monkeypatch.setattr(batch, "os", _Os(write=half))
        with pytest.raises(OSError, match="No space"):
            f.append(b'{"b":2}\n{"c":3}\n')
        assert path.read_bytes() == b'{"a":1}\n'  # the torn map is gone
        monkeypatch.setattr(batch, "os", _Os(fsync=interrupted))
        with pytest.raises(KeyboardInterrupt):
            f.append(b'{"d":4}\n')
        assert path.read_bytes() == b'{"a":1}\n{"d":4}\n'  # written whole: it stays
    finally:
        monkeypatch.undo()
        f.close()


def test_a_second_run_on_the_same_file_is_refused(tmp_path):
    pytest.importorskip("fcntl")
    first = batch._ResultsFile(tmp_path / "r.jsonl")
    first.start(None)
    try:
        with pytest.raises(ParameterError, match="is being written by another run"):
            batch._ResultsFile(tmp_path / "r.jsonl").start(None)
    finally:
        first.close()


def test_the_writer_keeps_each_scenario_once(pairs, reference, tmp_path, monkeypatch):
    """A cluster that hands a map's result over twice (a retried task whose first result
    also arrived) still leaves each scenario once in the file."""
    real = batch._serial

    @contextlib.contextmanager
    def twice():
        with real() as run:
            def run2(todo, options):
                for p, res in run(todo, options):
                    yield p, res
                    yield p, res
            yield run2

    monkeypatch.setattr(batch, "_serial", twice)
    out = tmp_path / "twice.jsonl"
    rep = run_batch(pairs[:2], out, build_options=BUILD)
    assert rep["duplicates"] == 2
    assert content(out) == [r for r in reference["rows"] if r["map"] in rep["ran"]]


# -- summaries ---------------------------------------------------------------------------------


def test_summary_statistics_by_hand():
    rows = [{"map": "a.map", "index": i, "method": "graph", "success": i < 4,
             "ratio": 1.0 + i / 100 if i < 4 else None, "ratio_raw": 1.2 + i / 10 if i < 4
             else None, "ms": float(i + 1)} for i in range(5)]
    rows += [{"map": "b.map", "index": 0, "method": "graph", "success": True, "ratio": 0.98,
              "ratio_raw": 1.0, "ms": 10.0}]
    rows += [{"map": "b.map", "index": 0, "method": "mesh", "success": False, "ratio": None,
              "ratio_raw": None, "ms": 7.0}]
    s = summarize(rows)
    a = s["maps"][0]
    assert (a["map"], a["method"], a["scenarios"], a["successes"]) == ("a.map", "graph", 5, 4)
    assert a["success_rate"] == 0.8 and a["ratio_median"] == pytest.approx(1.015)
    assert a["ratio_p95"] == pytest.approx(np.percentile([1.0, 1.01, 1.02, 1.03], 95))
    assert a["ratio_raw_median"] == pytest.approx(1.35) and a["ms_median"] == 3.0
    assert a["ms_p95"] == pytest.approx(np.percentile([1, 2, 3, 4, 5], 95))
    graph, mesh = s["overall"]
    assert (graph["method"], graph["maps"], graph["scenarios"]) == ("graph", 2, 6)
    assert graph["ratio_median"] == pytest.approx(1.01)
    assert mesh["success_rate"] == 0.0 and mesh["ratio_median"] is None
    md = summary_markdown(s)
    assert "| a.map | graph | 5 | 80.0 | 1.0150 |" in md
    assert "| **all 2 maps** | graph | 6 |" in md and "| b.map | mesh | 1 | 0.0 | - |" in md
    assert json.loads(json.dumps(s)) == s


def test_summarize_an_existing_results_file(reference, tmp_path, capsys):
    rows = read_results(reference["path"])
    assert len(rows) == 60
    assert scen_command([], summarize_path=str(reference["path"]), as_json=True) == 0
    s = json.loads(capsys.readouterr().out)
    assert s == summarize(rows) and s["overall"][0]["success_rate"] == 1.0
    report = tmp_path / "summary.md"
    assert scen_command([], summarize_path=str(reference["path"]), output=str(report)) == 0
    assert report.read_text() == summary_markdown(summarize(rows))
    torn = tmp_path / "torn.jsonl"
    torn.write_text(reference["path"].read_text()[:-30])
    assert len(read_results(torn)) == 59  # the torn last line is left out


# -- pairing maps with .scen files, and bad inputs ---------------------------------------------


def test_pairing_beside_in_a_scen_dir_by_directory_and_glob(suite, tmp_path):
    names = sorted(p.name for p in suite.glob("*.map"))
    assert [p.name for p in pair_maps([suite])] == names
    assert [p.name for p in pair_maps([str(suite / "maze*.map")])] == ["maze1.map", "maze4.map"]
    one = pair_maps([suite / "rooms2.map", suite / "rooms2.map"])  # the same file once
    assert len(one) == 1 and one[0].scen == (suite / "rooms2.map.scen").resolve()
    # Moving AI layout: maps in one folder, scenarios in another
    maps, scens = tmp_path / "maps", tmp_path / "scen"
    maps.mkdir()
    scens.mkdir()
    for n in names[:2]:
        (maps / n).write_bytes((suite / n).read_bytes())
        (scens / f"{n}.scen").write_bytes((suite / f"{n}.scen").read_bytes())
    got = pair_maps([maps], scen_dir=scens)
    assert [p.scen.parent for p in got] == [scens.resolve()] * 2
    assert got[0].scenarios == 10 and len(got[0].digest) == 64
    # an explicit pair: MAP SCEN
    alt = write_scen(tmp_path / "alt.scen", (suite / f"{names[0]}.scen").read_text()
                     .splitlines()[1:4])
    assert pair_maps([maps / names[0], alt])[0].scenarios == 3


@pytest.mark.parametrize("case", ["no scen", "other size", "scen first", "npz", "no match",
                                  "empty dir", "same name", "missing", "garbage in scen",
                                  "blocked start"])
def test_bad_pairs_fail_before_any_build(case, suite, tmp_path):
    src = suite / "random0.map"
    m = tmp_path / "a.map"
    m.write_bytes(src.read_bytes())
    inputs, kind, match = [m], ModelFileError, "no scenario file"
    if case == "other size":
        lines = [x.replace("\t24\t24\t", "\t24\t32\t", 1) for x in
                 (suite / "random0.map.scen").read_text().splitlines()[1:]]
        write_scen(tmp_path / "a.map.scen", lines)
        kind, match = InvalidDomainError, r"a\.map\.scen:2: the scenario is for a 24x32 map"
    elif case == "scen first":
        inputs, kind, match = [suite / "random0.map.scen", m], ParameterError, "must follow"
    elif case == "npz":
        (tmp_path / "m.npz").write_bytes(b"")
        inputs, kind, match = [tmp_path / "m.npz"], ParameterError, "runs alone"
    elif case == "no match":
        inputs, match = [str(tmp_path / "zz*.map")], "no .map file matches"
    elif case == "empty dir":
        (tmp_path / "empty").mkdir()
        inputs, match = [tmp_path / "empty"], "holds no .map file"
    elif case == "same name":
        (tmp_path / "b").mkdir()
        (tmp_path / "b" / "random0.map").write_bytes(src.read_bytes())
        (tmp_path / "b" / "random0.map.scen").write_bytes((suite / "random0.map.scen")
                                                         .read_bytes())
        inputs, kind, match = [src, tmp_path / "b"], ParameterError, "two maps are named"
    elif case == "missing":
        inputs, match = [tmp_path / "nope.map"], "map file not found"
    elif case == "garbage in scen":
        lines = (suite / "random0.map.scen").read_text().splitlines()[1:]
        write_scen(tmp_path / "a.map.scen", lines[:3] + ["oops"] + lines[3:])
        kind, match = InvalidDomainError, r"a\.map\.scen:5: expected 9 tab-separated"
    elif case == "blocked start":
        free = np.ones((24, 24), dtype=bool)
        free[0, 0] = False
        write_map(m, free)
        write_scen(tmp_path / "a.map.scen", ["0\ta.map\t24\t24\t0\t0\t3\t3\t4.24264069"])
        kind, match = InvalidDomainError, r"start cell \(0, 0\) is 'T'"
    with pytest.raises(kind, match=match) as err:
        pair_maps(inputs)
    assert "\n" not in str(err.value)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bad_runs(suite, tmp_path):
    """(name, scen_command arguments, message) of runs that must fail before any work."""
    lonely = tmp_path / "lonely"
    lonely.mkdir()
    (lonely / "x.map").write_bytes((suite / "random0.map").read_bytes())
    resized = tmp_path / "resized"
    resized.mkdir()
    (resized / "y.map").write_bytes((suite / "random0.map").read_bytes())
    write_scen(resized / "y.map.scen", ["0\ty.map\t32\t32\t1\t1\t2\t2\t1.41421356"])
    (tmp_path / "afile").write_text("")
    out = str(tmp_path / "out.jsonl")
    return [
        ("no scen", {"inputs": [str(lonely / "x.map")], "out": out}, "no scenario file"),
        ("other size", {"inputs": [str(resized)], "out": out}, "is for a 32x32 map"),
        ("unreachable", {"inputs": [str(suite)], "out": out,
                         "scheduler": f"tcp://127.0.0.1:{free_port()}"},
         "cannot reach the Dask scheduler"),
        ("no dir", {"inputs": [str(suite)], "out": str(tmp_path / "nodir" / "r.jsonl")},
         "directory .*nodir does not exist"),
        ("a dir", {"inputs": [str(suite)], "out": str(tmp_path / "lonely")},
         "it is a directory"),
        ("under a file", {"inputs": [str(suite)], "out": str(tmp_path / "afile" / "r.jsonl")},
         "cannot write"),
        ("report dir", {"inputs": [str(suite)], "output": str(tmp_path / "nodir" / "s.md")},
         "directory .*nodir does not exist"),
        ("both", {"inputs": [str(suite)], "workers": 2, "scheduler": "tcp://127.0.0.1:1"},
         "not both"),
        ("zero workers", {"inputs": [str(suite)], "workers": 0}, "positive integer"),
        ("resume without out", {"inputs": [str(suite)], "resume": True}, "needs the results"),
    ]


@pytest.mark.parametrize("index", range(10))
def test_bad_runs_fail_in_one_line_with_no_output(index, suite, tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "CONNECT_TIMEOUT", 1.0)
    built = []
    monkeypatch.setattr(batch, "map_planners", lambda *a, **k: built.append(1))
    name, kwargs, match = bad_runs(suite, tmp_path)[index]
    if name == "unreachable":
        pytest.importorskip("distributed")
    before = sorted(tmp_path.rglob("*"))
    t0 = time.perf_counter()
    with pytest.raises(DivrouteError, match=match) as err:
        scen_command(kwargs.pop("inputs"), build_options=BUILD, **kwargs)
    assert time.perf_counter() - t0 < 8
    assert "\n" not in str(err.value) and not built
    assert sorted(tmp_path.rglob("*")) == before  # nothing written


def test_a_scheduler_that_does_not_answer_fails_cleanly(pairs, tmp_path):
    """A port that accepts but never speaks Dask, and a closed port, in a fresh process: one
    line, nothing written, and no traceback when the interpreter exits."""
    pytest.importorskip("distributed")
    src = str(Path(batch.__file__).parents[1])
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        for address in (f"tcp://127.0.0.1:{silent.getsockname()[1]}",
                        f"tcp://127.0.0.1:{free_port()}"):
            out = tmp_path / "never.jsonl"
            script = textwrap.dedent(f"""
                import sys
                sys.path.insert(0, {src!r})
                from divroute import batch
                from divroute.errors import DivrouteError
                batch.CONNECT_TIMEOUT = 1.0
                if __name__ == "__main__":
                    try:
                        batch.scen_command([{str(pairs[0].map)!r}], out={str(out)!r},
                                           scheduler={address!r})
                    except DivrouteError as err:
                        print(f"error: {{err}}", file=sys.stderr)
                        sys.exit(1)
                """)
            t0 = time.perf_counter()
            run = subprocess.run([sys.executable, "-c", script], capture_output=True,
                                 text=True, timeout=60)
            assert time.perf_counter() - t0 < 20
            assert run.returncode == 1 and run.stderr.count("\n") == 1, run.stderr
            assert run.stderr.startswith(f"error: cannot reach the Dask scheduler at {address}")
            assert not out.exists()


# -- tolerant .scen reading --------------------------------------------------------------------

CITATION = textwrap.dedent("""\
    @inproceedings{sturtevant2012benchmarks,
      title={Benchmarks for Grid-Based Pathfinding},
      author={Sturtevant, N.},
      journal={Transactions on Computational Intelligence and AI in Games},
      volume={4}, number={2}, pages={144 -- 148}, year={2012},
      url = {http://web.cs.du.edu/~sturtevant/papers/benchmarks.pdf},
    }
    """)


def arena_style(tmp_path, trailer, *, n=131):
    free = np.ones((49, 49), dtype=bool)
    free[10:40, 24] = False
    rng = np.random.default_rng(3)
    m = write_map(tmp_path / "arena.map", free, trailer="notes after the grid\n")
    lines = scen_lines("maps/dao/arena.map", free, n, rng)
    return m, write_scen(tmp_path / "arena.map.scen", lines, trailer=trailer)


def test_arena_style_trailing_citation_is_read_with_one_warning(tmp_path):
    _, s = arena_style(tmp_path, "\n" + CITATION)
    with pytest.warns(DivrouteWarning) as seen:
        problems = read_scenarios(s)
    assert len(problems) == 131 and problems[-1].line == 132
    assert len(seen) == 1
    assert str(seen[0].message) == (f"{s}:134: text after the last scenario is not read "
                                    f"(7 lines)")
    with pytest.warns(DivrouteWarning, match=r"arena\.map\.scen:134"):
        assert pair_maps([tmp_path / "arena.map"])[0].scenarios == 131


def test_the_issue_line_133_case_and_non_ascii_trailers(tmp_path):
    """As the issue's copy: 130 problems, a blank line, the citation on line 133 (which
    need not be ASCII)."""
    _, s = arena_style(tmp_path, "\n@misc{x, author={Jürgen}}\n", n=130)
    with pytest.warns(DivrouteWarning, match=r"arena\.map\.scen:133: text after"):
        assert len(read_scenarios(s)) == 130


@pytest.mark.parametrize("trailer, line", [
    (CITATION, 133),  # no blank line before the text: within the problems
    ("\n@misc{x}\n0\tm\t49\t49\t0\t0\t1\t1\t1.41421356\n", 134),  # a problem after it
    ("\n0\tm\t49\t49\t0\t0\t1\n", 134),  # a short problem line is not trailing text
])
def test_garbage_within_the_problems_is_still_an_error(tmp_path, trailer, line):
    _, s = arena_style(tmp_path, trailer)
    with pytest.raises(InvalidDomainError, match=rf"arena\.map\.scen:{line}: "):
        read_scenarios(s)


def test_blank_lines_and_no_trailer_give_no_warning(tmp_path):
    _, s = arena_style(tmp_path, "\n\n\n")
    assert len(read_scenarios(s)) == 131  # filterwarnings = error: a warning would fail


# -- the command line: `divroute scen` over many maps (cli.py patch of issue 16) ---------------


def _cli_has_batch() -> bool:
    from divroute.cli import _parser

    with contextlib.redirect_stderr(io.StringIO()):
        try:
            _parser().parse_args(["scen", "a.map", "--scen-dir", "d", "--workers", "1"])
        except SystemExit:
            return False
    return True


needs_cli = pytest.mark.skipif(not _cli_has_batch(),
                               reason="cli.py does not have the issue-16 options yet")
CLI_BUILD = ["--vertices", "3000", "--coords", "12", "--sites", "60", "-q"]


@needs_cli
def test_cli_runs_a_suite_on_two_workers(suite, reference, tmp_path, capsys):
    from divroute.cli import main

    out = tmp_path / "cli.jsonl"
    code = main(["scen", str(suite), "--workers", "2", "--out", str(out), *CLI_BUILD])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert content(out) == reference["rows"]
    assert "| **all 6 maps** | graph | 60 | 100.0 |" in cap.out
    assert f"{out}: 60 scenarios of 6 maps (6 run now" in cap.err
    # resumed: nothing to do, same summary
    assert main(["scen", str(suite), "--out", str(out), "--resume", *CLI_BUILD]) == 0
    assert "(0 run now" in capsys.readouterr().err
    assert main(["scen", "--summarize", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == summarize(read_results(out))


@needs_cli
def test_cli_old_single_map_form_still_gives_the_bucket_report(suite, capsys):
    from divroute.cli import main

    m = suite / "maze1.map"
    assert main(["scen", str(m), f"{m}.scen", *CLI_BUILD]) == 0
    assert "| **total** | 10 | 10 | 100.0 |" in capsys.readouterr().out
    assert main(["scen", str(m), *CLI_BUILD, "--json"]) == 0  # one map, the batch summary
    assert json.loads(capsys.readouterr().out)["overall"][0]["scenarios"] == 10


@needs_cli
def test_cli_scenarios_of_another_map_on_a_model_get_the_warning(suite, tmp_path, capsys):
    """A model built from a .map remembers the map's file name: scenarios run on the model
    that name another map get the same warning as on the .map itself (printed, not fatal)."""
    import divroute
    from divroute.cli import main

    m = tmp_path / "b.map"
    m.write_bytes((suite / "maze1.map").read_bytes())
    model = tmp_path / "b.npz"
    divroute.build(str(m), vertices=3000, coords=12).save(model)
    assert divroute.load(model).params["map_file"] == "b.map"
    capsys.readouterr()
    assert main(["scen", str(model), str(suite / "maze1.map.scen"), "-q"]) == 0
    out, err = capsys.readouterr()
    assert "| **total** | 10 |" in out
    assert re.fullmatch(r"divroute: warning: the scenarios for .*b\.npz: 10 of 10 scenarios "
                        r"name map 'maze1\.map' \(line 2: 'maze1\.map'\), not b\.map: were "
                        r"they made for another map of the same size\?\n", err), err


@needs_cli
@pytest.mark.parametrize("index", range(10))
def test_cli_bad_runs_exit_1_in_one_line_with_no_output(index, suite, tmp_path, capsys,
                                                        monkeypatch):
    from divroute.cli import main

    monkeypatch.setattr(batch, "CONNECT_TIMEOUT", 1.0)
    name, kwargs, match = bad_runs(suite, tmp_path)[index]
    if name == "unreachable":
        pytest.importorskip("distributed")
    argv = ["scen", *kwargs.pop("inputs"), *CLI_BUILD]
    flags = {"out": "--out", "output": "-o", "scheduler": "--scheduler", "workers": "--workers"}
    for k, v in kwargs.items():
        argv += ["--resume"] if k == "resume" else [flags[k], str(v)]
    before = sorted(tmp_path.rglob("*"))
    code = main(argv)
    err = capsys.readouterr().err
    # --resume without --out is a contradictory option: a usage error (exit 2), found first.
    usage = "resume" in kwargs and "out" not in kwargs
    want = (2, "divroute scen: usage error: ") if usage else (1, "divroute: error: ")
    if usage:
        match = "--resume continues a results file: give it with --out"
    assert code == want[0] and err.count("\n") == 1 and err.startswith(want[1]), err
    import re

    assert re.search(match, err), err
    assert sorted(tmp_path.rglob("*")) == before


@needs_cli
def test_cli_ctrl_c_says_resume_continues(pairs, suite, tmp_path, capsys, monkeypatch):
    from divroute.cli import main

    out = tmp_path / "c.jsonl"
    real = batch.run_map
    calls = []

    def stopping(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(batch, "run_map", stopping)
    assert main(["scen", str(suite), "--out", str(out), *CLI_BUILD]) == 130
    err = capsys.readouterr().err
    assert "holds whole lines, --resume continues" in err and "interrupted" in err
    monkeypatch.setattr(batch, "run_map", real)
    assert main(["scen", str(suite), "--out", str(out), "--resume", *CLI_BUILD]) == 0
    assert len(content(out)) == total(pairs)


def test_a_scenario_file_of_another_map_gets_a_warning(suite, tmp_path):
    """Suites hold many maps of one size: scenarios naming another map (directories and
    case aside) run, with a warning that names both; a scenario file named for its map
    runs without one. The message for a missing scenario file says which file is missing."""
    m = tmp_path / "a.map"
    m.write_bytes((suite / "random0.map").read_bytes())
    lines = (suite / "random0.map.scen").read_text().splitlines()[1:]
    write_scen(tmp_path / "a.map.scen", lines)  # they name random0.map
    with pytest.warns(DivrouteWarning, match=r"a\.map\.scen: 10 of 10 scenarios name map "
                                             r"'random0\.map' \(line 2: 'random0\.map'\), "
                                             r"not a\.map"):
        assert pair_maps([m])[0].scenarios == 10
    write_scen(tmp_path / "a.map.scen", [x.replace("random0.map", "maps/dao/A.MAP")
                                         for x in lines])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pair_maps([m])[0].scenarios == 10
    # A map given by a symbolic link (git-annex, DVC) is named as given, not as its target.
    store = tmp_path / "store"
    store.mkdir()
    (store / "SHA256E-s600--ab12.map").write_bytes(m.read_bytes())
    (tmp_path / "link").mkdir()
    (tmp_path / "link" / "random0.map").symlink_to(store / "SHA256E-s600--ab12.map")
    write_scen(tmp_path / "link" / "random0.map.scen", lines)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pair_maps([tmp_path / "link" / "random0.map"])[0].scenarios == 10
        # The worker's task reads the files again, quietly: the client showed the warning.
        write_scen(tmp_path / "a.map.scen", lines)
        rows = batch.run_map(m, tmp_path / "a.map.scen", vertices=3000, coords=12,
                             sites=60)["rows"]
        assert len(rows) == 10
    (tmp_path / "a.map.scen").unlink()
    with pytest.raises(ModelFileError, match=r"a\.map: no scenario file \(.*a\.map\.scen does "
                                             r"not exist\)$"):
        pair_maps([m])
    (tmp_path / "s").mkdir()
    with pytest.raises(ModelFileError, match=r"no scenario file \(neither .*s/a\.map\.scen nor "
                                             r".*a\.map\.scen exists\)$"):
        pair_maps([m], scen_dir=tmp_path / "s")
