"""Cluttered maps (issue 14): what a build costs and how routes fare on maps full of
obstacles, against the exact shortest path.

The maps are made here from seeds (``benchmarks/_clutter.py``, no downloads): random blocked
cells at 10 / 20 / 30 % (the largest 4-connected free component), perfect mazes with
corridors 1, 2, 4 and 8 cells wide, rooms with doors, each at 256^2 and 512^2 cells (1 m a
cell), and a square with 1,000 disjoint convex obstacles.  Grids become domains by
:func:`divroute.maps.raster.grid_to_domain`.

Every map runs in a fresh process (this script with ``--one``), so its peak memory
(``ru_maxrss``) is its own; the parent watches it, and kills it past a time limit or a
resident-memory limit, keeping what it had recorded.  Per map:

* build by stage: domain conversion, mesh, factor, solve, the rest of ``build`` (partition,
  basis), the routing graph (``sites`` sites); k = ``--vertices`` (fewer where the map needs
  fewer: at most 16 a free cell), n and the graph by the library's defaults; peak memory
  after the build and the graph, and over the whole process;
* holes, boundary vertices, n, graph statistics;
* ``--pairs`` seeded pairs of points uniform in the free space (``MARGIN`` from walls), the
  same for every method (each warmed by one untimed route): how many arrive, raw and taut
  length / optimal (the exact Euclidean shortest path, method ``optimal``), query seconds
  (the ``seconds`` routes report), medians and p95.  ``optimal`` runs last, under its own
  time limit; a ResourceLimitError on a method's first route is recorded as a refusal (up
  front), any other error with its message and count; a method that errs on a pair, or a
  routing graph that fails to build, does not stop the other methods.

Prints markdown and writes ``results/cluttered.{md,json}`` (``--out`` elsewhere; ``--quick``
writes ``/tmp/cluttered_quick.*``).

Usage::

    python benchmarks/cluttered.py                      # every map, k = 200k, 200 pairs
    python benchmarks/cluttered.py --maps random20 maze4 --sizes 512
    python benchmarks/cluttered.py --quick              # 64^2 and 128^2, k = 20k, 20 pairs
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import _clutter  # noqa: E402

RESULTS = HERE / "results"
FAMILIES = (*_clutter.FAMILIES, "polygons")
METHODS = ("mesh", "descent", "graph", "astar", "optimal")
TARGET_METHODS = ("mesh", "descent", "graph")
#: Least distance of a query point from the walls, in metres (cells).
MARGIN = 0.1
#: Upper bound on k for small maps: more than 16 vertices a free cell resolves nothing new.
VERTICES_PER_CELL = 16
GB = 1e9


# -- the maps -------------------------------------------------------------------------------

def map_names(families, sizes, holes) -> list[str]:
    names = [f"{f}-{s}" for f in families if f != "polygons" for s in sizes]
    return names + ([f"polygons{holes}"] if "polygons" in families else [])


def describe(name: str) -> str:
    if name.startswith("polygons"):
        return "square 100 m, disjoint convex obstacles"
    family = name.split("-")[0]
    kind, kw = _clutter.FAMILIES[family]
    if kind == "random":
        return f"{kw['fraction']:.0%} cells blocked at random"
    if kind == "maze":
        return f"perfect maze, corridors {kw['width']} wide"
    return "rooms 16^2 behind 1-cell walls, doors 2-4 wide, 25 % of walls closed"


def make_domain(name: str):
    """The Domain of a benchmark map and what its making cost."""
    from divroute.maps.raster import grid_to_domain

    info: dict = {}
    t = time.perf_counter()
    if name.startswith("polygons"):
        dom = _clutter.polygons(int(name[len("polygons"):]))
        info["generate_s"] = time.perf_counter() - t
        info["domain_s"] = 0.0
        info["cells"] = None
        return dom, info
    family, size = name.rsplit("-", 1)
    free = _clutter.grid(family, int(size))
    info["generate_s"] = time.perf_counter() - t
    info["cells"] = int(free.size)
    info["free_cells"] = int(free.sum())
    t = time.perf_counter()
    dom = grid_to_domain(free, cell=1.0, y_down=True, name=name)
    info["domain_s"] = time.perf_counter() - t
    return dom, info


# -- one map, in its own process ------------------------------------------------------------

def peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GB  # KiB on Linux


class State:
    """What a child has recorded so far, rewritten whole (atomically) as it goes, so a
    parent that kills it still reads everything up to the phase it was in."""

    def __init__(self, path: Path, name: str) -> None:
        self.path = path
        self.data: dict = {"map": name, "phase": "start", "phase_t": time.time(),
                           "errors": {}, "methods": {}}
        self._last = 0.0

    def phase(self, phase: str) -> None:
        self.data["phase"], self.data["phase_t"] = phase, time.time()
        self.write()

    def write(self, *, every: float = 0.0) -> None:
        now = time.perf_counter()
        if now - self._last < every:
            return
        self._last = now
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data))
        os.replace(tmp, self.path)


def error_text(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}"


def run_method(p, method: str, starts, goals, budget: float, state: State) -> dict:
    from divroute.errors import ResourceLimitError

    rec = {"status": "ok", "reached": [], "length": [], "raw_length": [], "seconds": [],
           "taut_not_applied": 0, "reasons": {}, "errors": {}}
    state.data["methods"][method] = rec
    t0 = time.perf_counter()
    try:
        p.route(starts[0], goals[0], method=method)  # warm: engines, JIT (untimed)
    except ResourceLimitError as err:
        rec["status"], rec["message"] = "refused", error_text(err)
        rec["refused_s"] = time.perf_counter() - t0
        return rec
    except Exception as err:  # noqa: BLE001 - a library error of any kind is recorded
        rec["warm_error"] = error_text(err)
    rec["warm_s"] = time.perf_counter() - t0
    rec["prepare_s"] = p.timings.get(f"prepare_{method}")
    state.write()
    reasons, errors = Counter(), Counter()
    t0 = time.perf_counter()
    for s, g in zip(starts, goals):
        if time.perf_counter() - t0 > budget:
            rec["status"] = f"stopped after {len(rec['reached'])} pairs ({budget:g} s budget)"
            break
        try:
            r = p.route(s, g, method=method)
        except Exception as err:  # noqa: BLE001 - recorded; not only DivrouteError
            errors[error_text(err)[:300]] += 1
            for key, v in (("reached", False), ("length", None), ("raw_length", None),
                           ("seconds", None)):
                rec[key].append(v)
            continue
        rec["reached"].append(bool(r.reached))
        rec["length"].append(float(r.length) if r.reached else None)
        rec["raw_length"].append(float(r.raw_length) if r.reached else None)
        rec["seconds"].append(float(r.seconds))
        rec["taut_not_applied"] += int(r.reached and "taut" in r.info)
        if not r.reached:
            reasons[str(r.info.get("reason", "not reached"))[:300]] += 1
        rec["reasons"], rec["errors"] = dict(reasons), dict(errors)
        state.write(every=2.0)
    rec["reasons"], rec["errors"] = dict(reasons), dict(errors)
    return rec


def jsonable(v):
    """A graph statistic as JSON: numbers as numbers, anything else as text."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    return v if isinstance(v, str) else repr(v)


def child(name: str, cfg: dict, state_path: Path) -> None:
    """Build one map and route on it, recording into ``state_path`` as it goes."""
    state = State(state_path, name)
    out = state.data
    try:
        import divroute
        from divroute.gallery import points_inside

        state.phase("domain")
        dom, info = make_domain(name)
        out.update(info)
        out["holes"] = len(dom.holes)
        out["boundary_vertices"] = int(sum(len(loop) for loop in dom.loops))
        out["area"] = float(dom.area)
        # 0: the library's default (200,000, more where the boundary needs it).
        k = cfg["vertices"] or None
        if k is not None and out.get("free_cells"):
            k = min(k, VERTICES_PER_CELL * out["free_cells"])
        out["vertices_target"] = int(k) if k is not None else None
        out["peak_domain_gb"] = peak_gb()

        state.phase("build")
        t = time.perf_counter()
        p = divroute.build(dom, vertices=k, sites=None)
        out["vertices_target"] = int(p.params["vertices"])
        out["build_s"] = time.perf_counter() - t
        tm = p.timings
        out["stages"] = {key: float(tm.get(key) or 0.0) for key in ("mesh", "factor", "solve")}
        out["stages"]["other"] = out["build_s"] - sum(out["stages"].values())
        out["k"] = int(p.n_vertices)
        out["n"] = int(p.n_coords)
        out["mesh_boundary_vertices"] = int(len(p.mesh.boundary))
        out["passage_vertices"] = int(p.mesh.info.get("passage_vertices", 0))
        out["peak_build_gb"] = peak_gb()

        state.phase("graph")
        t = time.perf_counter()
        try:
            g = p.build_graph(cfg["sites"])
        except Exception as err:  # noqa: BLE001 - the other methods need no graph
            out["errors"]["graph"] = error_text(err)[:2000]
            out["traceback"] = traceback.format_exc()[-4000:]
            state.write()
        else:
            out["graph_s"] = time.perf_counter() - t
            out["graph"] = {key: jsonable(v) for key, v in g.stats.items()}
            out["peak_graph_gb"] = peak_gb()

        state.phase("pairs")
        pts = points_inside(p.domain, 2 * cfg["pairs"], seed=cfg["seed"], margin=MARGIN)
        starts, goals = pts[0::2], pts[1::2]
        out["pairs"] = int(len(starts))
        for method in cfg["methods"]:
            if method == "graph" and "graph" in out["errors"]:
                out["methods"]["graph"] = {"status": "no routing graph", "reached": []}
                continue
            state.phase(f"route {method}")
            before = peak_gb()
            rec = run_method(p, method, starts, goals, cfg["method_budget"], state)
            rec["peak_before_gb"], rec["peak_after_gb"] = before, peak_gb()
            if method == "optimal":  # the exact engine's own size, whatever its name
                for key in ("polyanya", "visibility"):
                    engine = p.peek_engine(key)
                    if engine is not None and hasattr(engine, "nbytes"):
                        rec["engine"], rec["engine_gb"] = key, engine.nbytes / GB
            state.write()
        out["peak_gb"] = peak_gb()
        state.phase("done")
    except BaseException as err:  # noqa: BLE001 - recorded, and the parent reports it
        out["errors"][out["phase"]] = error_text(err)[:2000]
        out["traceback"] = traceback.format_exc()[-4000:]
        out["peak_gb"] = peak_gb()
        state.write()
        raise SystemExit(1) from None


# -- the parent: one process per map, watched -----------------------------------------------

def rss_gb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024 / GB
    except OSError:
        pass
    return 0.0


def run_map(name: str, cfg: dict, folder: Path) -> dict:
    state_path = folder / f"{name}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", name, "--state",
           str(state_path), "--config", json.dumps(cfg)]
    t0 = time.time()
    proc = subprocess.Popen(cmd)
    killed, max_rss = None, 0.0
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        time.sleep(0.25)
        max_rss = max(max_rss, rss := rss_gb(proc.pid))
        state = read_state(state_path)
        phase = state.get("phase", "start")
        if rss > cfg["mem_limit_gb"]:
            killed = (f"killed in {phase}: resident memory {rss:.2f} GB over the "
                      f"{cfg['mem_limit_gb']:g} GB limit")
        elif time.time() - t0 > cfg["timeout"]:
            killed = f"killed in {phase}: over the {cfg['timeout']:g} s limit for a map"
        elif phase == "route optimal" and time.time() - state["phase_t"] > cfg["optimal_timeout"]:
            killed = f"killed: optimal over its {cfg['optimal_timeout']:g} s limit"
        if killed:
            os.kill(proc.pid, signal.SIGKILL)
            pid, status, usage = os.wait4(proc.pid, 0)
            break
    proc.returncode = os.waitstatus_to_exitcode(status)
    rec = read_state(state_path) or {"map": name, "errors": {}, "methods": {}}
    rec["wall_s"] = time.time() - t0
    rec["peak_process_gb"] = usage.ru_maxrss * 1024 / GB
    rec["max_rss_seen_gb"] = max_rss
    if killed:
        rec["killed"] = killed
        if rec.get("phase") == "route optimal":
            opt = rec["methods"].setdefault("optimal", {"reached": []})
            opt["status"] = "timed out" if "limit for a map" not in killed else killed
            opt["message"] = killed
    elif proc.returncode != 0 and not rec.get("errors"):
        rec["errors"][rec.get("phase", "start")] = f"exit code {proc.returncode}"
    return summarise(rec, cfg["pairs"])


def read_state(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def pct(v, q) -> float | None:
    v = [x for x in v if x is not None and np.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def summarise(rec: dict, pairs: int) -> dict:
    """Per method: arrivals, raw and taut ratios to optimal, query times; per-pair lists
    dropped."""
    opt = rec.get("methods", {}).get("optimal", {})
    ref = [x if ok else None for ok, x in zip(opt.get("reached", []), opt.get("length", []))]
    ref += [None] * (pairs - len(ref))
    for method, q in rec.get("methods", {}).items():
        reached = q.pop("reached", [])
        length, raw = q.pop("length", []), q.pop("raw_length", [])
        secs = q.pop("seconds", [])
        q["attempted"] = len(reached)
        q["arrived"] = int(sum(reached))
        q["arrive_rate"] = q["arrived"] / pairs if pairs else None
        if method != "optimal":
            both = [i for i, ok in enumerate(reached) if ok and ref[i]]
            q["compared"] = len(both)
            q["raw_ratio"] = [raw[i] / ref[i] for i in both]
            q["taut_ratio"] = [length[i] / ref[i] for i in both]
            for key in ("raw_ratio", "taut_ratio"):
                v = q.pop(key)
                q[key + "_median"], q[key + "_p95"] = pct(v, 50), pct(v, 95)
                q[key + "_max"] = max(v) if v else None
        q["seconds_median"], q["seconds_p95"] = pct(secs, 50), pct(secs, 95)
    return rec


# -- the report -----------------------------------------------------------------------------

def f_s(x) -> str:
    if x is None:
        return "-"
    return f"{x * 1e6:.0f} us" if x < 1e-3 else f"{x * 1e3:.1f} ms" if x < 1 else f"{x:.2f} s"


def f_n(x, fmt="{:,}") -> str:
    return "-" if x is None else fmt.format(x)


def build_total(d: dict) -> float | None:
    if "graph_s" not in d:
        return None
    return d.get("domain_s", 0.0) + d["build_s"] + d["graph_s"]


def status(d: dict) -> str:
    if d.get("killed"):
        return d["killed"]
    if d.get("errors"):
        phase, msg = next(iter(d["errors"].items()))
        return f"failed in {phase}: {msg[:160]}"
    return "ok"


def ratio_cell(q, key) -> str:
    med, p95 = q.get(key + "_median"), q.get(key + "_p95")
    return "-" if med is None else f"{med:.3f} ({p95:.3f})"


def notes(q: dict) -> str:
    out = []
    if q.get("status", "ok") != "ok":
        out.append(q["status"])
    if q.get("message"):
        out.append(q["message"][:200])
    if q.get("warm_error"):
        out.append(f"warm route: {q['warm_error'][:120]}")
    for reason, c in (q.get("reasons") or {}).items():
        out.append(f"{c} x {reason[:120]}")
    for err, c in (q.get("errors") or {}).items():
        out.append(f"{c} x {err[:160]}")
    if q.get("taut_not_applied"):
        out.append(f"taut not applied {q['taut_not_applied']}")
    if q.get("engine_gb") is not None:
        out.append(f"engine ({q['engine']}) {q['engine_gb']:.3f} GB")
    grew = (q.get("peak_after_gb") or 0.0) - (q.get("peak_before_gb") or 0.0)
    if grew > 0.05:
        out.append(f"peak memory +{grew:.2f} GB")
    return "; ".join(out).replace("|", "/")


TARGET_BUILD = ("random20-512", 60.0, 8.0)
TARGET_MAZE = ("maze4-512", 30.0)


def targets(result) -> list[tuple[str, str, str]]:
    """(target, figure, verdict) rows of issue 14's targets."""
    maps = {d["map"]: d for d in result["maps"]}
    rows = []
    name, limit_s, limit_gb = TARGET_BUILD
    d = maps.get(name)
    if d is None:
        rows.append((f"{name} builds (coordinates + {result['sites']}-site graph) in <= "
                     f"{limit_s:g} s", "not in this run", "-"))
        rows.append((f"{name} build peak memory <= {limit_gb:g} GB", "not in this run", "-"))
    else:
        t = build_total(d)
        rows.append((f"{name} builds (domain + coordinates + {result['sites']}-site graph) in "
                     f"<= {limit_s:g} s", f_s(t) if t is not None else status(d),
                     "met" if t is not None and t <= limit_s else "MISSED"))
        gb = d.get("peak_graph_gb")
        rows.append((f"{name} build peak memory <= {limit_gb:g} GB",
                     f"{gb:.2f} GB" if gb is not None else status(d),
                     "met" if gb is not None and gb <= limit_gb else "MISSED"))
    name, limit_s = TARGET_MAZE
    d = maps.get(name)
    if d is None:
        rows.append((f"{name} builds its {result['sites']}-site graph in <= {limit_s:g} s",
                     "not in this run", "-"))
    else:
        t = build_total(d)
        fig = (f"{f_s(t)} in all (graph alone {f_s(d['graph_s'])})" if t is not None
               else status(d))
        rows.append((f"{name} builds (domain + coordinates + {result['sites']}-site graph) in "
                     f"<= {limit_s:g} s", fig, "met" if t is not None and t <= limit_s
                     else "MISSED"))
    arrive, ratio, optimal = [], [], []
    for d in result["maps"]:
        methods = d.get("methods", {})
        q = methods.get("optimal")
        if q is None:
            optimal.append(f"{d['map']}: not run")
        elif q.get("status") == "refused":
            pass  # refused up front: allowed
        elif q.get("status", "ok") != "ok" or q["arrived"] < result["pairs"]:
            optimal.append(f"{d['map']}: {q.get('status', 'ok')}, {q['arrived']}/"
                           f"{result['pairs']} answered")
        if not any(m in methods for m in TARGET_METHODS):
            for miss in (arrive, ratio):
                miss.append(f"{d['map']}: not routed")
            continue
        for method in TARGET_METHODS:
            q = methods.get(method)
            if q is None or q.get("status") == "no routing graph":
                for miss in (arrive, ratio):
                    miss.append(f"{d['map']} {method}: not run")
                continue
            if q["arrived"] < result["pairs"]:
                arrive.append(f"{d['map']} {method} {q['arrived']}/{result['pairs']}")
            med = q.get("taut_ratio_median")
            if med is None:
                ratio.append(f"{d['map']} {method}: no reference")
            elif med > 1.02:
                ratio.append(f"{d['map']} {method} {med:.3f}")
    n = len(result["maps"])
    for label, miss in (
            (f"{result['pairs']} seeded routes arrive (100 %) for mesh, descent, graph", arrive),
            ("taut length / optimal <= 1.02 at the median (mesh, descent, graph)", ratio),
            ("optimal answers every pair within its memory limit, or refuses up front",
             optimal)):
        rows.append((label, f"all {n} maps" if not miss else "; ".join(miss),
                     "met" if not miss else "MISSED"))
    return rows


def markdown(result) -> str:
    m = result["machine"]
    out = ["# Cluttered maps: builds, routes and ratios against the exact shortest path", "",
           f"Machine: {m['cores']} cores, {m['memory_gb']:.0f} GB, Python {m['python']}, numpy "
           f"{m['numpy']}. Each map built and routed in a fresh process: k = "
           + (f"{result['vertices']:,} target vertices (at most {VERTICES_PER_CELL} a free "
              "cell), " if result["vertices"] else
              "the library's default target (200,000 vertices, raised where the boundary "
              "would take more than half), ") +
           f"n by the library's default, KL, {result['sites']} sites (the default choice). "
           f"{result['pairs']} seeded pairs uniform in the free space ({MARGIN:g} m from "
           "walls), the same for every method, each method warmed by one untimed route. "
           "Ratios: length / optimal (the exact Euclidean shortest path), median (p95), over "
           "the pairs both arrived on. Times: the `seconds` routes report, median (p95). Peak: "
           "`ru_maxrss` of the map's process after the routing graph (whole process in "
           "brackets), GB = 1e9 bytes. Limits: "
           f"{result['timeout']:g} s a map, {result['optimal_timeout']:g} s for `optimal`, "
           f"{result['mem_limit_gb']:g} GB resident. Grid maps: 1 m cells, free space the "
           "union of the free cells, free cells meeting only at a corner kept apart "
           "(`divroute.maps.raster`).", "",
           "## Maps and builds", "",
           "k includes the passage vertices (added in gaps about one mesh spacing wide, "
           "`divroute.mesh.triangulate`), given after it.", "",
           "| map | made as | free cells | holes | boundary vertices | k (passage) | n | domain "
           "| mesh | factor | solve | rest of build | graph | build in all | peak GB | status |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in result["maps"]:
        st = d.get("stages", {})
        peak = d.get("peak_graph_gb") or d.get("peak_build_gb")
        out.append(
            f"| {d['map']} | {describe(d['map'])} | {f_n(d.get('free_cells'))} | "
            f"{f_n(d.get('holes'))} | {f_n(d.get('boundary_vertices'))} | {f_n(d.get('k'))} "
            f"({f_n(d.get('passage_vertices'))}) | "
            f"{f_n(d.get('n'))} | {f_s(d.get('domain_s'))} | {f_s(st.get('mesh'))} | "
            f"{f_s(st.get('factor'))} | {f_s(st.get('solve'))} | {f_s(st.get('other'))} | "
            f"{f_s(d.get('graph_s'))} | {f_s(build_total(d))} | "
            f"{f_n(peak, '{:.2f}')} [{d['peak_process_gb']:.2f}] | "
            f"{status(d).replace('|', '/')} |")
    out += ["", "## Routing graphs", "",
            "| map | sites | initial graph | initial edges | augmented edges | geodesic edges "
            "| max degree | seconds by stage |", "|---|---|---|---|---|---|---|---|"]
    for d in result["maps"]:
        g = d.get("graph")
        if g:
            secs = ", ".join(f"{key[:-len('_seconds')]} {f_s(v)}" for key, v in g.items()
                             if key.endswith("_seconds") and isinstance(v, (int, float)))
            out.append(f"| {d['map']} | {g.get('m')} | {g.get('initial_graph', 'delaunay')} | "
                       f"{f_n(g.get('delaunay_edges'))} | {f_n(g.get('augmented_edges'))} | "
                       f"{f_n(g.get('geodesic_edges'))} | {g.get('max_degree')} | {secs} |")
    out += ["", "## Routes", "",
            "| map | method | arrive | raw / optimal | taut / optimal | query | first route "
            "(prepare) | notes |", "|---|---|---|---|---|---|---|---|"]
    for d in result["maps"]:
        for method, q in d.get("methods", {}).items():
            arrive = (f"{q['arrived']}/{result['pairs']}" if q.get("status") != "refused"
                      else "refused")
            first = "-" if q.get("warm_s") is None else (
                f_s(q["warm_s"]) + (f" ({f_s(q['prepare_s'])})" if q.get("prepare_s")
                                    else ""))
            out.append(f"| {d['map']} | {method} | {arrive} | {ratio_cell(q, 'raw_ratio')} | "
                       f"{ratio_cell(q, 'taut_ratio')} | {f_s(q.get('seconds_median'))} "
                       f"({f_s(q.get('seconds_p95'))}) | {first} | {notes(q)} |")
    failed = [d for d in result["maps"] if d.get("errors") or d.get("killed")]
    if failed:
        out += ["", "## Failures", ""]
        for d in failed:
            for phase, msg in d.get("errors", {}).items():
                out.append(f"* {d['map']}, {phase}: {msg[:600]}")
            if d.get("killed"):
                out.append(f"* {d['map']}: {d['killed']}")
    out += ["", "## Targets", "", "| target | figure | verdict |", "|---|---|---|"]
    for label, fig, verdict in result["targets"]:
        out.append(f"| {label} | {fig.replace('|', '/')} | {verdict} |")
    out.append("")
    return "\n".join(out)


FULL = {"sizes": [256, 512], "vertices": 0, "pairs": 200, "timeout": 1800.0,
        "optimal_timeout": 600.0, "method_budget": 600.0, "out": RESULTS / "cluttered"}
QUICK = {"sizes": [64, 128], "vertices": 20_000, "pairs": 20, "timeout": 600.0,
         "optimal_timeout": 180.0, "method_budget": 120.0,
         "out": Path(tempfile.gettempdir()) / "cluttered_quick"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="+", default=list(FAMILIES), choices=FAMILIES,
                    metavar="FAMILY", help=f"map families, of {', '.join(FAMILIES)}")
    ap.add_argument("--sizes", nargs="+", type=int,
                    help="cells per side of the grid maps (256 512; quick: 64 128)")
    ap.add_argument("--holes", type=int, default=1000, help="obstacles of the polygon map")
    ap.add_argument("--vertices", type=int,
                    help="target k (0: the library's default, 200,000 or more where the "
                         "boundary needs it; quick: 20000)")
    ap.add_argument("--sites", type=int, default=400)
    ap.add_argument("--pairs", type=int, help="route pairs a map (200; quick: 20)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the route pairs")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--timeout", type=float, help="seconds a map (1800; quick: 600)")
    ap.add_argument("--optimal-timeout", type=float,
                    help="seconds for method optimal on a map, its preparation included "
                         "(600; quick: 180)")
    ap.add_argument("--method-budget", type=float,
                    help="seconds of routes a method may take on a map (600; quick: 120)")
    ap.add_argument("--mem-limit", type=float, default=12.0,
                    help="GB of resident memory at which a map's process is killed")
    ap.add_argument("--out", type=Path, default=None,
                    help="path stem of the .md / .json written (default results/cluttered; "
                         "quick: /tmp/cluttered_quick)")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 64^2 and 128^2, k = 20k, 20 pairs")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--state", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--config", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        child(args.one, json.loads(args.config), args.state)
        return
    for key, value in (QUICK if args.quick else FULL).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    out_stem = args.out
    cfg = {"vertices": args.vertices, "sites": args.sites, "pairs": args.pairs,
           "seed": args.seed, "methods": list(args.methods), "timeout": args.timeout,
           "optimal_timeout": args.optimal_timeout, "method_budget": args.method_budget,
           "mem_limit_gb": args.mem_limit}
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / GB
    result = {"machine": {"cores": os.cpu_count(), "memory_gb": mem,
                          "python": platform.python_version(), "numpy": np.__version__},
              **cfg, "maps": []}
    with tempfile.TemporaryDirectory() as folder:
        for name in map_names(args.maps, args.sizes, args.holes):
            print(f"== {name}", file=sys.stderr, flush=True)
            d = run_map(name, cfg, Path(folder))
            result["maps"].append(d)
            line = [f"{name}: {status(d)[:200]}", f"build {f_s(build_total(d))}",
                    f"peak {d['peak_process_gb']:.2f} GB"]
            for method, q in d.get("methods", {}).items():
                line.append(f"{method} {q.get('arrived')}/{args.pairs} "
                            f"taut {ratio_cell(q, 'taut_ratio')}")
            print(", ".join(line), file=sys.stderr, flush=True)
    result["targets"] = targets(result)
    md = markdown(result)
    print(md)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    Path(f"{out_stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    Path(f"{out_stem}.md").write_text(md)


if __name__ == "__main__":
    main()
