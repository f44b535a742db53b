"""The method registry and the one query path around it (divroute.methods, Planner.route)."""

import dataclasses
import time

import numpy as np
import pytest

import divroute
from divroute import bench, cli
from divroute.errors import ParameterError
from divroute.methods import METHODS, RouteMethod, get_method, names, register
from divroute.path import PathResult, polyline_length


@pytest.fixture(scope="module")
def planner():
    return divroute.build("holes3", vertices=3000, coords=12, sites=40)


@pytest.fixture
def temporary_method():
    """Register test-only methods and remove them afterwards."""
    added = []

    def add(cls):
        register(cls)
        added.append(cls.name)
        return cls

    yield add
    for name in added:
        METHODS.pop(name)


def test_every_list_of_methods_is_the_registry():
    assert names() == ("mesh", "descent", "graph", "dijkstra", "astar", "optimal", "harmonic",
                       "full", "diffusion")
    assert sorted(bench.METHODS) == sorted(names())
    route = cli._parser()._subparsers._group_actions[0].choices["route"]
    choices = next(a.choices for a in route._actions if a.dest == "method")
    assert tuple(choices) == names()


def test_unknown_method_names_the_registered_ones(planner):
    with pytest.raises(ParameterError, match="method must be one of mesh, descent, graph"):
        planner.route((1, 1), (2, 2), method="teleport")
    with pytest.raises(ParameterError, match="method must be one of"):
        get_method(["mesh"])


def test_options_are_checked_per_method(planner):
    with pytest.raises(ParameterError, match="method 'mesh' takes no options, got 'max_steps'"):
        planner.route((0.5, 0.5), (11.0, 8.0), method="mesh", max_steps=3)
    with pytest.raises(ParameterError, match="method 'descent' takes max_steps, got 'x'"):
        planner.route((0.5, 0.5), (11.0, 8.0), method="descent", x=1)
    with pytest.raises(ParameterError, match="variant must be one of green, fresh"):
        planner.route((0.5, 0.5), (11.0, 8.0), method="harmonic", variant="blue")
    opts = get_method("harmonic").options({"log_space": False})
    assert dataclasses.is_dataclass(opts) and opts.log_space is False


def test_a_new_method_is_one_class(planner, temporary_method):
    @temporary_method
    class Straight(RouteMethod):
        name = "straight"

        def solve(self, model, q, ws, opts):
            P = np.stack([q.start, q.goal])
            return PathResult(P, polyline_length(P), 1, 0, 0, 0.0, True, "?")

    assert "straight" in names()
    r = planner.route((0.5, 0.5), (0.6, 0.7), method="straight")
    assert r.reached and r.method == "straight" and r.length == pytest.approx(np.hypot(.1, .2))
    # The facade checks every path: a straight line through a hole is not "reached".
    lo, hi = planner.domain.holes[0].min(axis=0), planner.domain.holes[0].max(axis=0)
    mid = 0.5 * (lo + hi)
    a, b = (lo[0] - 0.05, mid[1]), (hi[0] + 0.05, mid[1])
    assert planner.domain.contains(np.array([a, b])).all()
    assert not planner.domain.contains(mid[None])[0]
    r = planner.route(a, b, method="straight")
    assert not r.reached and r.info["reason"] == "the path leaves the domain"


def test_seconds_include_location_and_checks_for_every_method(planner, monkeypatch):
    for method in names():
        planner.route((0.5, 0.5), (11.0, 8.0), method=method, **(
            {"memory_limit": None} if method == "full" else {}))  # prepared, untimed
    locate = divroute.mesh.Mesh.locate_checked
    calls = []

    def slow_locate(mesh, points, **kw):
        calls.append(1)
        time.sleep(0.02)
        return locate(mesh, points, **kw)

    monkeypatch.setattr(divroute.mesh.Mesh, "locate_checked", slow_locate)
    located = set()
    for method in names():
        before = len(calls)
        r = planner.route((0.5, 0.5), (11.0, 8.0), method=method, **(
            {"memory_limit": None} if method == "full" else {}))
        if len(calls) > before:
            located.add(method)
            assert r.seconds >= 0.02, method
    # Location is lazy: only the exact method, which needs no triangles, skips it; the
    # graph locates its points in the compiled call that routes, timed the same way.
    assert located == set(names()) - {"optimal", "graph"}
    import divroute.graphroute as graphroute

    # The compiled call that routes (and, for a taut route, pulls taut) is timed too.
    def slowed(fused):
        def slow_route(*args):
            calls.append(1)
            time.sleep(0.02)
            return fused(*args)
        return slow_route

    for kernel, taut in (("_route_ends_taut", True), ("_route_ends", False)):
        monkeypatch.setattr(graphroute, kernel, slowed(getattr(graphroute, kernel)))
        before = len(calls)
        r = planner.route((0.5, 0.5), (11.0, 8.0), method="graph", taut=taut)
        assert len(calls) == before + 1 and r.seconds >= 0.02


def test_preparation_is_not_query_time(planner, temporary_method):
    @temporary_method
    class Slow(RouteMethod):
        name = "slow-prepare"

        def prepare(self, model, opts, divergence):
            model.engine("slow", lambda: time.sleep(0.3) or "ready")

        def solve(self, model, q, ws, opts):
            assert model.peek_engine("slow") == "ready"
            P = np.stack([q.start, q.goal])
            return PathResult(P, polyline_length(P), 1, 0, 0, 0.0, True, "?")

    first = planner.route((0.5, 0.5), (0.6, 0.7), method="slow-prepare")
    assert first.seconds < 0.25
    assert planner.timings["prepare_slow-prepare"] >= 0.3


def test_evaluated_vertices_match_the_count(planner):
    for method in ("mesh", "astar", "dijkstra", "diffusion"):
        r = planner.route((0.5, 0.5), (11.0, 8.0), method=method)
        ev = planner.evaluated_vertices(method, r)
        assert len(ev) == r.evaluated, method
        assert set(r.vertices.tolist()) <= set(ev.tolist()), method
    r = planner.route((0.5, 0.5), (11.0, 8.0), method="graph")
    ev = planner.evaluated_vertices("graph", r)
    assert set(r.vertices.tolist()) <= set(ev.tolist())
    assert planner.evaluated_vertices("optimal", r) is None


def test_memory_bytes_counts_what_routes_build():
    p = divroute.build("holes3", vertices=3000, coords=12)
    before = p.memory_bytes
    p.route((0.5, 0.5), (11.0, 8.0), method="mesh")
    # The walk's float64 transform alone is k x n x 8 bytes.
    assert p.memory_bytes - before >= 8 * p.n_vertices * p.n_coords
    p.route((0.5, 0.5), (11.0, 8.0), method="descent")
    after_descent = p.memory_bytes
    p.distance_field((11.0, 8.0))
    assert p.memory_bytes - after_descent >= 4 * p.n_vertices * p.n_coords


def test_a_cold_planners_first_query_costs_what_later_ones_do(planner):
    import pickle

    pairs = [((0.5, 0.5), (11.0, 8.0)), ((11.0, 0.5), (0.5, 8.5))]
    for method in ("mesh", "descent", "astar", "graph", "diffusion", "optimal"):
        planner.route(*pairs[1], method=method)  # numba kernels compiled in this process
    cold = pickle.loads(pickle.dumps(planner))  # engines, transforms, caches not built
    for method in ("mesh", "descent", "astar", "graph", "diffusion", "optimal"):
        first = cold.route(*pairs[0], method=method).seconds
        again = min(cold.route(*pairs[0], method=method).seconds for _ in range(3))
        # Building the engine, the walk's k x n transform, the locator, the topology and the
        # thread's polygons is preparation: none of it is in the first query's seconds.
        assert first < 5 * again + 5e-3, (method, first, again)  # planted: 61 vs 0.2 ms


def test_memory_bytes_counts_the_baselines_engines():
    p = divroute.build("holes3", vertices=2500, coords=10)
    for method, least in (("full", 8 * p.n_vertices * len(p.mesh.boundary)),
                          ("diffusion", 8 * p.n_vertices * 18)):
        before = p.memory_bytes
        p.route((0.5, 0.5), (11.0, 8.0), method=method,
                **({"memory_limit": None} if method == "full" else {}))
        assert p.memory_bytes - before >= least, method
    # Asking does not make a workspace in a thread that has none.
    import threading

    seen = []
    t = threading.Thread(target=lambda: seen.append((p.memory_bytes, repr(p),
                                                     p._workspaces.peek())))
    t.start()
    t.join()
    assert seen[0][2] is None


def test_routes_are_taut_by_default_and_keep_the_raw_route(planner):
    pts = divroute.gallery.points_inside(planner.domain, 24, seed=12)
    for a, b in zip(pts[0::2], pts[1::2]):
        opt = planner.route(a, b, method="optimal")
        assert opt.raw_length == opt.length  # already taut
        for method in ("mesh", "descent", "graph", "astar", "dijkstra", "diffusion"):
            r = planner.route(a, b, method=method)
            raw = planner.route(a, b, method=method, taut=False)
            assert np.array_equal(r.raw_points, raw.points) and r.raw_length == raw.length
            assert raw.raw_points is raw.points
            assert (r.hops, r.evaluated, r.stuck) == (raw.hops, raw.evaluated, raw.stuck)
            assert opt.length * (1 - 1e-9) <= r.length <= raw.length * (1 + 1e-12), method
            np.testing.assert_array_equal(r.points[[0, -1]], [a, b])
            assert r.to_geojson()["properties"]["raw_length"] == raw.length
    with pytest.raises(ParameterError, match="taut must be a bool"):
        planner.route((0.5, 0.5), (11.0, 8.0), taut="yes")


def test_cli_route_raw(planner, tmp_path, capsys):
    import json

    model = planner.save(tmp_path / "m.npz")
    args = ["route", str(model), "--from", "0.5", "0.5", "--to", "11", "8", "--method", "mesh",
            "--json", "-q"]
    assert cli.main(args) == 0
    taut = json.loads(capsys.readouterr().out)
    assert cli.main([*args, "--raw"]) == 0
    raw = json.loads(capsys.readouterr().out)
    assert raw["length"] == raw["raw_length"] == taut["raw_length"] > taut["length"]
    assert len(raw["points"]) > len(taut["points"])


def _drawn_lines(ax):
    """(dashed, solid) polylines drawn on ax, as arrays."""
    dashed = [ln.get_xydata() for ln in ax.lines if ln.get_linestyle() == "--"]
    solid = [ln.get_xydata() for ln in ax.lines if ln.get_linestyle() == "-"]
    return dashed, solid


def test_plot_raw_draws_the_raw_path_dashed_beside_the_taut_one(planner, tmp_path, capsys):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from divroute.plotting import plot_paths

    sources, target = [(0.5, 0.5), (11.0, 8.0)], (6.0, 1.0)
    for raw in (False, True):
        fig, ax = plt.subplots()
        paths = plot_paths(planner, target, sources, ax, method="mesh", show_field=False,
                           show_saddles=False, show_raw=raw)
        dashed, solid = _drawn_lines(ax)
        plt.close(fig)
        assert len(solid) == len(paths) == 2
        for p, line in zip(paths, solid):
            np.testing.assert_array_equal(line, p.points)
        if raw:
            assert len(dashed) == 2
            for p, line in zip(paths, dashed):
                np.testing.assert_array_equal(line, p.raw_points)
                assert len(p.raw_points) > len(p.points)
        else:
            assert dashed == []
    # The command draws the same: its SVG holds two more (dashed) paths with --raw.
    model = planner.save(tmp_path / "m.npz")
    counts = []
    for extra in ([], ["--raw"]):
        out = tmp_path / f"p{len(extra)}.svg"
        assert cli.main(["plot", str(model), "--to", "6", "1", "--from", "0.5", "0.5",
                         "--from", "11", "8", "--method", "mesh", "-o", str(out),
                         *extra]) == 0
        counts.append(out.read_text().count("stroke-dasharray"))
    capsys.readouterr()
    assert counts[1] > counts[0]


def test_path_inside_is_the_routes_own_check(planner):
    lo, hi = planner.domain.holes[0].min(axis=0), planner.domain.holes[0].max(axis=0)
    mid = 0.5 * (lo + hi)
    across = [(lo[0] - 0.05, mid[1]), (hi[0] + 0.05, mid[1])]
    assert not planner.path_inside(across)
    r = planner.route(*across, method="mesh")
    assert r.reached and planner.path_inside(r.points) and planner.path_inside(r.raw_points)
    assert planner.path_inside([across[0]]) and not planner.path_inside([mid])


@pytest.mark.parametrize("base", ["graph", "mesh"])
def test_a_subclass_of_a_fused_method_keeps_its_own_solve(base, planner, temporary_method):
    """The graph and mesh methods pull their route taut in the compiled call that routes; a
    subclass that overrides ``solve`` is routed by that solve, then pulled by the facade,
    taut or raw, and gets the same path as the method it extends."""
    from divroute.methods.graph import GraphRouting
    from divroute.methods.walks import MeshWalk

    if planner.graph is None:
        planner.build_graph(40)
    calls = []

    @temporary_method
    class Logged({"graph": GraphRouting, "mesh": MeshWalk}[base]):
        name = f"logged-{base}"

        def solve(self, model, q, ws, opts):
            calls.append(1)
            r = super().solve(model, q, ws, opts)
            r.info["note"] = "mine"
            return r

    for taut in (True, False):
        r = planner.route((0.5, 0.5), (11.0, 8.0), method=f"logged-{base}", taut=taut)
        want = planner.route((0.5, 0.5), (11.0, 8.0), method=base, taut=taut)
        assert r.info["note"] == "mine" and r.reached
        np.testing.assert_array_equal(r.points, want.points)
        np.testing.assert_array_equal(r.raw_points, want.raw_points)
    assert len(calls) == 2
