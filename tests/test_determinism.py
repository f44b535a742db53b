"""Determinism: the same inputs and seed give byte-identical files and identical paths."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import divroute

METHODS = ("mesh", "descent", "graph", "dijkstra", "astar", "optimal", "harmonic")

SCRIPT = textwrap.dedent("""
    import json, sys
    import divroute
    out, seed = sys.argv[1], int(sys.argv[2])
    p = divroute.build("holes3", vertices=4000, coords=14, sites=60, site_method="random",
                       seed=seed)
    p.save(out)
    p.export_table(out + ".table.npz")
    paths = {m: p.route((0.15, 0.2), (0.85, 0.8), method=m).points.tolist()
             for m in ("mesh", "descent", "graph")}
    print(json.dumps(paths))
""")


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(tmp_path, name, seed):
    out = tmp_path / f"{name}.npz"
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(out), str(seed)],
                          capture_output=True, text=True, check=True)
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_processes_write_identical_bytes_and_paths(tmp_path):
    a, paths_a = _run(tmp_path, "a", seed=3)
    b, paths_b = _run(tmp_path, "b", seed=3)
    assert _digest(a) == _digest(b)
    assert _digest(a.with_name("a.npz.table.npz")) == _digest(b.with_name("b.npz.table.npz"))
    assert paths_a == paths_b  # exact floats, every method
    c, _ = _run(tmp_path, "c", seed=4)  # another seed picks other random sites
    # The seed changes the content, not only the seed stored in the header: the sites and
    # their graph differ; the mesh and the coordinates, which draw nothing, do not.
    with np.load(a) as za, np.load(c) as zc:
        differ = {k for k in za.files if not np.array_equal(za[k], zc[k])}
    assert {"graph_points", "graph_edges", "graph_coords"} <= differ, differ
    assert not differ & {"vertices", "triangles", "coordinates"}, differ


def test_same_process_builds_save_identically(tmp_path):
    kw = dict(vertices=3000, coords=12, sites=40, site_method="random", seed=7)
    p, q = divroute.build("nonconvex", **kw), divroute.build("nonconvex", **kw)
    p.save(tmp_path / "p.npz")
    q.save(tmp_path / "q.npz")
    assert _digest(tmp_path / "p.npz") == _digest(tmp_path / "q.npz")
    r = divroute.build("nonconvex", **{**kw, "seed": 8})
    assert not np.array_equal(r.graph.points, p.graph.points)  # the seed matters


def test_load_save_round_trip_is_byte_identical(tmp_path, disk_planner):
    disk_planner.save(tmp_path / "one.npz")
    divroute.load(tmp_path / "one.npz").save(tmp_path / "two.npz")
    assert _digest(tmp_path / "one.npz") == _digest(tmp_path / "two.npz")


@pytest.fixture(scope="module")
def holes5():
    return divroute.build("holes5", vertices=3000, coords=14, sites=40)


@pytest.mark.parametrize("method", METHODS)
def test_repeated_routes_are_identical(holes5, method):
    p = holes5
    a, b = divroute.gallery.points_inside(p.domain, 2, seed=5)
    first = p.route(a, b, method=method)
    for _ in range(2):
        again = p.route(a, b, method=method)
        assert np.array_equal(first.points, again.points)
        assert (first.evaluated, first.hops, first.stuck) == (again.evaluated, again.hops,
                                                              again.stuck)


def test_round_trip_with_a_graph_is_byte_identical(tmp_path):
    p = divroute.build("disk", vertices=1500, coords=8, sites=30)
    p.save(tmp_path / "one.npz")
    divroute.load(tmp_path / "one.npz").save(tmp_path / "two.npz")
    assert _digest(tmp_path / "one.npz") == _digest(tmp_path / "two.npz")
