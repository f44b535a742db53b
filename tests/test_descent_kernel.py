"""The compiled continuous descent against its plain-Python twin (issue 13).

Both twins do the same floating-point operations (:mod:`divroute.descent`), so the kernel's
paths must equal the reference's: the same number of points, within 1e-9, and the same
counts.  A planted bug (one flipped sign in the valley rule of the kernel) fails
``test_kernel_matches_reference`` on every domain.
"""

import functools
import pickle

import numpy as np
import pytest

import divroute
from divroute import descent, gallery
from divroute.coordinates import HarmonicSolver, full_poisson_kernel
from divroute.descent import MeshDescent, _ordered_sum, _pairwise_sum
from divroute.divergence import custom, get_divergence
from divroute.maps.raster import grid_to_domain
from divroute.query import Query, Workspace

PAIRS = 50
#: (domain, divergence) cases whose 50 plain-Python routes take more than ~5 s.
SLOW = {("spiral", "kl"), ("spiral", "hellinger"), ("office", "kl"), ("office", "hellinger"),
        ("holes5", "hellinger")}


@functools.cache
def _planner(name):
    return divroute.build(name, vertices=5000, coords=20)


def _engine(p):
    return MeshDescent(p.mesh, p.coordinates, p.partition.segment_lengths)


def _pairs(p, count, seed):
    pts = gallery.points_inside(p.domain, 2 * count, seed=seed)
    return pts[0::2], pts[1::2]


def _compare(engine, mesh, Phi, div, starts, goals):
    """Kernel and reference on each pair, each in a fresh workspace: the largest point
    difference, after checking everything else is equal."""
    worst = 0.0
    for s, g in zip(starts, goals):
        q = Query.locate(mesh, Phi, s, g, div)
        ws_k, ws_r = Workspace(mesh.n_vertices), Workspace(mesh.n_vertices)
        a = engine.route_descent(q, ws_k)
        b = engine.route_descent_reference(q, ws_r)
        where = f"{tuple(s)} -> {tuple(g)}"
        assert a.points.shape == b.points.shape, where
        assert (a.stuck, a.evaluated, a.hops, a.reached, a.method) == (
            b.stuck, b.evaluated, b.hops, b.reached, b.method), where
        assert a.info == b.info, where
        assert a.length == pytest.approx(b.length, rel=1e-12, abs=1e-12), where
        # The fallback walk stamps the workspace alike (one query id, the same vertices).
        assert ws_k.qid == ws_r.qid
        assert np.array_equal(ws_k.touched(engine.engine_name), ws_r.touched(engine.engine_name))
        worst = max(worst, float(np.abs(a.points - b.points).max()))
    return worst


@pytest.mark.parametrize("name, divergence", [
    pytest.param(name, div, marks=[pytest.mark.slow] if (name, div) in SLOW else [])
    for name in gallery.names() for div in ("kl", "hellinger")])
def test_kernel_matches_reference(name, divergence):
    p = _planner(name)
    starts, goals = _pairs(p, PAIRS, seed=21)
    worst = _compare(_engine(p), p.mesh, p.coordinates, get_divergence(divergence), starts,
                     goals)
    assert worst <= 1e-9


@pytest.mark.parametrize("divergence", ["rkl", "chi2", "l2"])
def test_kernel_matches_reference_other_divergences(divergence):
    """The other built-ins, on a domain with holes (saddles, escapes) and a non-convex one."""
    for name in ("holes3", "nonconvex"):
        p = _planner(name)
        starts, goals = _pairs(p, 12, seed=4)
        worst = _compare(_engine(p), p.mesh, p.coordinates, get_divergence(divergence),
                         starts, goals)
        assert worst <= 1e-9


def test_kernel_matches_reference_with_fallbacks():
    """Routes that fall back to the greedy walk (after max_steps moves, with a low limit):
    the compiled fallback's legs and counts are the reference's."""
    p = _planner("office")
    engine = _engine(p)
    starts, goals = _pairs(p, 15, seed=6)
    fallbacks = 0
    for s, g in zip(starts, goals):
        q = Query.locate(p.mesh, p.coordinates, s, g, p.divergence)
        ws_k, ws_r = Workspace(p.n_vertices), Workspace(p.n_vertices)
        a = engine.route_descent(q, ws_k, max_steps=40)
        b = engine.route_descent_reference(q, ws_r, max_steps=40)
        assert a.points.shape == b.points.shape
        assert np.abs(a.points - b.points).max() <= 1e-9
        assert (a.stuck, a.evaluated, a.hops, a.reached, a.info) == (
            b.stuck, b.evaluated, b.hops, b.reached, b.info)
        assert np.array_equal(ws_k.touched("mesh"), ws_r.touched("mesh"))
        fallbacks += a.info["fallback"] == "max-steps"
    assert fallbacks >= 5


def test_kernel_matches_reference_on_full_coordinates():
    """The full Poisson kernel (CGH17), one coordinate per boundary vertex: n = 168 > 128,
    so the divergence values take numpy's pairwise summation in halves."""
    p = divroute.build("disk", vertices=1500, coords=8)
    K = np.ascontiguousarray(full_poisson_kernel(HarmonicSolver(p.mesh)), dtype=np.float64)
    assert K.shape[1] > 128
    engine = MeshDescent(p.mesh, K, engine_name="full")
    starts, goals = _pairs(p, 8, seed=2)
    for name in ("kl", "hellinger"):
        assert _compare(engine, p.mesh, K, get_divergence(name), starts, goals) <= 1e-9


def _kl_custom(x):
    return -np.log(x)


def test_custom_divergence_takes_the_plain_twin(monkeypatch):
    """A custom f is not compiled: route_descent is the reference, and the built-ins never
    touch the plain tracer."""
    p = _planner("holes3")
    engine = _engine(p)
    div = custom(_kl_custom, name="kl-custom")
    (s,), (g,) = _pairs(p, 1, seed=3)
    q = Query.locate(p.mesh, p.coordinates, s, g, div)
    a = engine.route_descent(q, Workspace(p.n_vertices))
    b = engine.route_descent_reference(q, Workspace(p.n_vertices))
    assert a.reached and np.array_equal(a.points, b.points) and a.evaluated == b.evaluated

    class Refused:
        def __init__(self, *args, **kwargs):
            raise AssertionError("the plain tracer ran")

    monkeypatch.setattr(descent, "_Tracer", Refused)
    q = Query.locate(p.mesh, p.coordinates, s, g, get_divergence("kl"))
    assert engine.route_descent(q, Workspace(p.n_vertices)).reached
    with pytest.raises(AssertionError, match="plain tracer"):
        engine.route_descent(Query.locate(p.mesh, p.coordinates, s, g, div),
                             Workspace(p.n_vertices))


def test_kernel_releases_the_gil_and_engine_pickles():
    assert descent._trace_kernel.targetoptions.get("nogil")
    assert descent._walk_route.targetoptions.get("nogil")
    p = _planner("holes5")
    engine = _engine(p)
    (s,), (g,) = _pairs(p, 1, seed=8)
    q = Query.locate(p.mesh, p.coordinates, s, g, p.divergence)
    r = engine.route_descent(q, Workspace(p.n_vertices))
    copy = pickle.loads(pickle.dumps(engine))
    assert copy._kernel_arrays is None
    assert np.array_equal(copy.route_descent(q, Workspace(p.n_vertices)).points, r.points)


@pytest.mark.parametrize("n", [1, 3, 7, 8, 9, 16, 30, 127, 128, 129, 136, 300, 1000, 4097])
def test_sums_repeat_numpy_bit_for_bit(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-8, 8, n)
    assert _pairwise_sum(x, n) == np.sum(x)
    loop = x[0]
    for v in x[1:]:
        loop += v
    assert _ordered_sum(x) == loop
    X = np.stack([x, x[::-1]])
    assert np.array_equal(_ordered_sum(X), [_ordered_sum(x), _ordered_sum(x[::-1])])


@functools.cache
def _cluttered(fraction):
    """A 48 x 48 grid with a share of its cells blocked at random (the reachable part)."""
    free = np.random.default_rng(1).random((48, 48)) >= fraction
    return divroute.build(grid_to_domain(free, cell=1.0, name=f"random{fraction}"),
                          vertices=15000)


@pytest.mark.parametrize("divergence", ["kl", "hellinger"])
def test_descent_ends_without_the_walk(divergence):
    """The cycles rule and the escapes to the goal's corners (module docstring) end every
    trace at the goal, or on a plateau: no route falls back to the mesh walk for another
    reason, and none floods the mesh.  Before them, the 600 routes here on the gallery at
    k = 5000 had 39 such fallbacks (37 after max_steps moves at one point, 2 escapes that
    searched the whole mesh below a stall near the goal) and the 200 on the grids 30; a
    fallback cost up to 40 k evaluations."""
    cases = [(_planner(name), 21) for name in gallery.names()]
    cases += [(_cluttered(f), 2) for f in (0.1, 0.3)]
    for p, seed in cases:
        starts, goals = _pairs(p, PAIRS, seed=seed)
        for s, g in zip(starts, goals):
            r = p.route(s, g, method="descent", divergence=divergence)
            where = f"{p.domain.name}: {tuple(s)} -> {tuple(g)}"
            assert r.reached and r.info["fallback"] in ("", "plateau"), where
            assert r.evaluated < 4 * p.n_vertices, where


def test_an_escape_gives_up_at_its_budget_and_the_walk_arrives(monkeypatch):
    """With a budget of 40 evaluations, escapes give up (``"escape-limit"``) in both twins
    alike and the mesh walk finishes the route; each escape that gives up has spent its
    budget, and less than one vertex's neighbours more."""
    p = _cluttered(0.3)
    starts, goals = _pairs(p, 30, seed=2)
    eng, div = _engine(p), get_divergence("hellinger")
    budget, spent, real = 40, [], descent._Tracer.escape

    def escape(self, z, t, goals=frozenset()):
        e0 = self.evaluated
        out = real(self, z, t, goals)
        spent.append((self.evaluated - e0, out))
        return out

    monkeypatch.setattr(descent, "escape_budget", lambda k: budget)
    monkeypatch.setattr(descent._Tracer, "escape", escape)
    assert _compare(eng, p.mesh, p.coordinates, div, starts, goals) <= 1e-9
    limited = [n for n, out in spent if isinstance(out, str) and out == "escape-limit"]
    assert len(limited) >= 3
    degree = int(np.diff(p.mesh.topology.vt_ptr).max()) + 2
    assert all(budget <= n < budget + degree for n in limited)
    routes = [p.route(s, g, method="descent", divergence="hellinger")
              for s, g in zip(starts, goals)]
    assert all(r.reached for r in routes)
    assert sum(r.info["fallback"] == "escape-limit" for r in routes) >= 3


def test_wide_cycles_stall_and_too_many_end_the_trace(monkeypatch):
    """The wide cycles rule and the cap on cycle stalls (module docstring, *cycles*), made to
    bite with 3 moves and 1 stall: both twins stall, escape and end alike, and the mesh walk
    finishes every route."""
    p = _cluttered(0.3)
    starts, goals = _pairs(p, 20, seed=3)
    eng, div = _engine(p), get_divergence("hellinger")
    monkeypatch.setattr(descent, "_CRAWL", 3)
    monkeypatch.setattr(descent, "_CYCLES", 1)
    assert _compare(eng, p.mesh, p.coordinates, div, starts, goals) <= 1e-9
    routes = [p.route(s, g, method="descent", divergence="hellinger")
              for s, g in zip(starts, goals)]
    assert all(r.reached for r in routes)
    assert sum(r.info["fallback"] == "cycle" for r in routes) >= 3
    assert sum(r.info["escapes"] for r in routes) >= 3


def test_traces_that_stop_lowering_d_f_stall(monkeypatch):
    """The progress rule (module docstring, *progress*), made to bite with a check after
    every move: a move that leaves d_f as it was (a line search never raises it) stalls
    the trace, in both twins alike; many more escapes than without the rule, traces that
    end by the cap on cycle stalls, and every route arrives. With checks every 2 moves or
    more this map's traces stall 0-2 times more than without (measured): normal moves
    lower d_f."""
    p = _cluttered(0.3)
    starts, goals = _pairs(p, 20, seed=4)
    eng, div = _engine(p), get_divergence("kl")

    def routes():
        out = [p.route(s, g, method="descent") for s, g in zip(starts, goals)]
        assert all(r.reached for r in out)
        return out

    monkeypatch.setattr(descent, "_PROGRESS", 10**9)
    without = sum(r.info["escapes"] for r in routes())
    monkeypatch.setattr(descent, "_PROGRESS", 1)
    assert _compare(eng, p.mesh, p.coordinates, div, starts, goals) <= 1e-9
    checked = routes()
    assert sum(r.info["escapes"] for r in checked) >= without + 30
    assert sum(r.info["fallback"] == "cycle" for r in checked) >= 3


def test_kernel_matches_reference_on_clutter():
    """The compiled trace takes its twin's cycles and escapes on a cluttered grid, where
    they are common."""
    p = _cluttered(0.3)
    starts, goals = _pairs(p, 10, seed=2)
    assert _compare(_engine(p), p.mesh, p.coordinates, get_divergence("hellinger"), starts,
                    goals) <= 1e-9
