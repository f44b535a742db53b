"""Run Moving AI benchmark scenarios on a planner and summarise them per bucket.

The ``.scen`` optimal length is the octile grid distance (8-connected moves, diagonals cost
sqrt 2, no corner cutting). The planners here move at any angle in the continuous domain, so
a path can be *shorter* than the file's optimum: a length ratio below 1 is expected, not an
error. The octile distance exceeds the Euclidean geodesic by at most a factor
1 / cos(22.5 deg) ~ 1.082 on open ground.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ._validate import point_text
from .errors import DivrouteError, ParameterError, ResourceLimitError
from .maps.movingai import Scenario
from .path import PathResult
from .planner import Planner
from .progress import as_progress

#: Path endpoints within this fraction of the domain's diameter of the query count as exact.
ENDPOINT_TOL = 1e-9


def path_problem(planner: Planner, path: PathResult, start: Sequence[float],
                 goal: Sequence[float]) -> str | None:
    """Why ``path`` does not solve the query, or None when it does.

    A solution is reached, starts at ``start``, ends at ``goal``, and every one of its
    segments stays inside the domain (:meth:`Planner.segments_inside`, to 1e-9 of the
    diameter).
    """
    if not path.reached:
        return "not reached"
    P = np.asarray(path.points, dtype=np.float64)
    tol = ENDPOINT_TOL * planner.domain.diameter
    if len(P) == 0:
        return "empty path"
    for what, end, want in (("start", P[0], start), ("goal", P[-1], goal)):
        gap = float(np.hypot(*(end - np.asarray(want, dtype=np.float64))))
        if gap > tol:
            return f"path {what} is {gap:.3g} away from the query's {what}"
    if len(P) > 1:
        inside = planner.segments_inside(P[:-1], P[1:])
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            return f"segment {i} ({P[i, 0]:.6g}, {P[i, 1]:.6g}) -> " \
                   f"({P[i + 1, 0]:.6g}, {P[i + 1, 1]:.6g}) leaves the domain"
    return None


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts, length ratios over the successes and times over every query, of some rows."""
    ok = [r for r in rows if r["ok"]]
    ratios = np.array([r["ratio"] for r in ok if r["ratio"] is not None], dtype=np.float64)
    ms = np.array([r["ms"] for r in rows], dtype=np.float64)
    raw = np.array([r["raw_ratio"] for r in ok if r.get("raw_ratio") is not None],
                   dtype=np.float64)

    def num(values: np.ndarray, how) -> float | None:
        return float(how(values)) if len(values) else None

    return {
        "scenarios": len(rows),
        "successes": len(ok),
        "success_rate": len(ok) / len(rows) if rows else None,
        "ratio_median": num(ratios, np.median),
        "ratio_mean": num(ratios, np.mean),
        "ratio_min": num(ratios, np.min),
        "ratio_max": num(ratios, np.max),
        "raw_ratio_median": num(raw, np.median),
        "raw_ratio_max": num(raw, np.max),
        "ms_median": num(ms, np.median),
        "ms_p95": num(ms, lambda v: np.percentile(v, 95)),
    }


def _route_one(planner: Planner, s: Scenario, method: str, divergence: Any) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        path = planner.route(s.start, s.goal, method=method, divergence=divergence)
    except (ParameterError, ResourceLimitError):
        raise  # the caller's settings are wrong, not this scenario
    except DivrouteError as err:
        ms = (time.perf_counter() - t0) * 1e3
        return {"ok": False, "ratio": None, "ms": ms, "length": None,
                "reason": f"{type(err).__name__}: {err}"}
    wall = time.perf_counter() - t0
    seconds = getattr(path, "seconds", None)
    ms = 1e3 * (seconds if isinstance(seconds, float) and np.isfinite(seconds) else wall)
    problem = path_problem(planner, path, s.start, s.goal)
    ok = problem is None and s.optimal > 0
    ratio = path.length / s.optimal if ok else None
    raw = path.raw_length / s.optimal if ok else None
    return {"ok": problem is None, "ratio": ratio, "raw_ratio": raw, "ms": ms,
            "length": float(path.length), "raw_length": float(path.raw_length),
            "reason": problem}


def _apart(planners: Sequence[Planner], here: Planner, goal) -> str:
    """Why a goal outside the start's planner has no path, in words."""
    if any(p.domain.contains(goal) for p in planners if p is not here):
        return (f"the goal {point_text(*goal)} lies in another free area of the map than the "
                "start")
    return (f"the goal {point_text(*goal)} is not in the start's free area (a separate part "
            "of the map's free space, or an obstacle)")


def _planner_for(planners: Sequence[Planner], s: Scenario) -> Planner:
    """The planner whose domain holds the scenario's start (the first one otherwise, where
    the query then fails with the reason)."""
    for p in planners:
        if p.domain.contains(s.start):
            return p
    return planners[0]


#: The scenarios run_scenarios tries, in order, for its untimed warm-up route.
WARMUP_TRIES = 5


def run_scenarios(
    planner: Planner | Sequence[Planner],
    scenarios: Iterable[Scenario],
    *,
    method: str = "graph",
    divergence: Any = None,
    progress: bool = False,
    warmup: bool = True,
) -> dict[str, Any]:
    """Route every scenario and report success, length ratio and time, overall and per bucket.

    Parameters
    ----------
    planner : Planner, or a sequence of them
        Built on the scenarios' map (for example from
        :func:`divroute.maps.movingai.read_movingai_map`), with a routing graph for
        ``method="graph"``; or one planner per free component of the map
        (:func:`divroute.maps.movingai.scenario_domains`), each scenario then routed on the
        one whose domain holds its start.
    scenarios : iterable of Scenario
    method : str
        Any method of :meth:`Planner.route`.
    divergence : optional
        Override of the planner's divergence (``"graph"`` uses the graph's own).
    progress : bool
        A progress bar on stderr.
    warmup : bool
        Route the first scenario once, untimed and uncounted, before the run, so one-off
        costs (numba compilation, lazily built search structures) stay out of the times.

    Returns
    -------
    dict
        JSON-ready: ``map``, ``method``, ``divergence``, ``vertices``, ``coords``, ``sites``,
        ``warmup``, ``total`` and ``buckets`` (a list, by bucket number) of statistics, and
        ``failures`` (``line``, ``bucket``, ``reason``). Each statistics dict has ``scenarios``,
        ``successes``, ``success_rate``, ``ratio_median`` / ``ratio_mean`` / ``ratio_min`` /
        ``ratio_max`` (path length over the file's optimal length, over the successes; None
        without one), and ``ms_median`` / ``ms_p95`` (milliseconds per query over every
        query: the path's own ``seconds``, or the wall time of a query that raised).

    Raises
    ------
    ParameterError
        For an unknown method, a ``"graph"`` query on a planner without a routing graph, or
        another invalid setting (these are not counted as scenario failures).

    Notes
    -----
    A scenario succeeds when the path is reached, its ends are the start and goal cell
    centres, and every segment stays inside the domain. A query that raises a divroute error
    (a start or goal outside the domain's kept component, :class:`~divroute.errors.NoPathError`,
    ...) is a failure with that error as its reason. The file's optimal length is the octile
    grid distance, so a ratio below 1 is an any-angle path shorter than the best grid path.
    """
    scenarios = list(scenarios)
    planners = [planner] if isinstance(planner, Planner) else list(planner)
    if not planners:
        raise ParameterError("run_scenarios needs at least one planner")
    planner = planners[0]
    prog = as_progress(progress)
    if warmup and scenarios:
        # On a scenario that does the work a query does: the first one may be start == goal
        # or blocked, which left the first real query paying 13-23 ms of first use, the p95
        # of a small bucket (a QA sweep).  The first of the next few that routes.
        real = [x for x in scenarios if x.start != x.goal][:WARMUP_TRIES] or scenarios[:1]
        for s in real:
            here = _planner_for(planners, s)
            if (here.domain.contains(s.start) and here.domain.contains(s.goal)
                    and _route_one(here, s, method, divergence)["ok"]):
                break
    rows = []
    with prog.loop(f"routing {len(scenarios)} scenarios ({method})", len(scenarios),
                   unit="query") as advance:
        for s in scenarios:
            here = _planner_for(planners, s)
            if here.domain.contains(s.start) and not here.domain.contains(s.goal):
                # Not "the goal is outside the domain": it is outside the start's free area.
                row = {"ok": False, "ratio": None, "ms": 0.0, "length": None,
                       "reason": f"NoPathError: {_apart(planners, here, s.goal)}: no path"}
            else:
                row = _route_one(here, s, method, divergence)
            rows.append({"bucket": s.bucket, "line": s.line, **row})
            advance(1)
    if method == "graph" and planner.graph is not None:
        div_name = planner.graph.divergence.name
    elif divergence is not None:
        div_name = divergence if isinstance(divergence, str) else "custom"
    else:
        div_name = planner.divergence.name
    buckets = sorted({r["bucket"] for r in rows})
    return {
        "map": planner.domain.name,
        "method": method,
        "divergence": div_name,
        "components": len(planners),
        "vertices": int(sum(p.n_vertices for p in planners)),
        "coords": int(max(p.n_coords for p in planners)),
        "sites": (int(sum(p.graph.m for p in planners))
                  if all(p.graph is not None for p in planners) else None),
        "warmup": bool(warmup and scenarios),
        "total": _stats(rows),
        "buckets": [{"bucket": b, **_stats([r for r in rows if r["bucket"] == b])}
                    for b in buckets],
        "failures": [{"line": r["line"], "bucket": r["bucket"], "reason": r["reason"]}
                     for r in rows if not r["ok"]],
    }


def _cell(value: Any, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def _row(label: str, st: dict[str, Any]) -> str:
    rate = _cell(None if st["success_rate"] is None else 100 * st["success_rate"], ".1f")
    return (f"| {label} | {st['scenarios']} | {st['successes']} | {rate} | "
            f"{_cell(st['ratio_median'], '.4f')} | {_cell(st['ratio_mean'], '.4f')} | "
            f"{_cell(st['ratio_min'], '.4f')} | {_cell(st['ratio_max'], '.4f')} | "
            f"{_cell(st.get('raw_ratio_median'), '.4f')} | "
            f"{_cell(st['ms_median'], '.3f')} | {_cell(st['ms_p95'], '.3f')} |")


def scenarios_markdown(report: dict[str, Any], *, max_failures: int = 10) -> str:
    """A markdown summary of a :func:`run_scenarios` report: one row per bucket and a total.

    Parameters
    ----------
    report : dict
        As returned by :func:`run_scenarios`.
    max_failures : int
        How many failure reasons to list below the table.

    Returns
    -------
    str
        A heading line, the table (ratio = path length / the file's octile optimum; below 1
        means shorter than the best grid path; "raw": the method's path before it was
        pulled taut) and the first failures, newline-terminated.
    """
    sites = f", {report['sites']} sites" if report.get("sites") else ""
    parts = report.get("components", 1)
    sites += f", {parts} free components" if parts > 1 else ""
    lines = [
        f"**{report.get('map') or 'map'}**: method {report['method']} ({report['divergence']}), "
        f"{report['vertices']:,} vertices, {report['coords']} coords{sites}",
        "",
        "| bucket | scenarios | successes | success % | ratio median | ratio mean | ratio min "
        "| ratio max | raw ratio median | ms median | ms p95 |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        *(_row(str(b["bucket"]), b) for b in report["buckets"]),
        _row("**total**", report["total"]),
    ]
    failures = report.get("failures", [])
    if failures:
        lines += ["", f"{len(failures)} failures" + (f" (first {max_failures})"
                                                    if len(failures) > max_failures else "")
                  + ":"]
        lines += [f"- line {f['line']} (bucket {f['bucket']}): {f['reason']}"
                  for f in failures[:max_failures]]
    return "\n".join(lines) + "\n"


__all__ = ["run_scenarios", "scenarios_markdown", "path_problem"]
