"""Plateaus of the distance field: ties of d_f broken by the distance to the goal (issue 14).

Dense clutter floors most coordinates at 1e-300 far from their obstacles, so d_f takes one
value on whole regions.  Here a plateau field is made on a small mesh by rounding the
coordinates to multiples of 1/4 (whole regions then share one coordinate vector): the
compiled walk and descent must equal their plain twins with the tie-break, and the
tie-break must cross the plateaus towards the goal.
"""

import functools

import numpy as np
import pytest

import divroute
from divroute import gallery
from divroute.descent import MeshDescent, greedy_walk_reference
from divroute.divergence import get_divergence, naive_distance
from divroute.path import polyline_length
from divroute.query import Query, Workspace


@functools.cache
def _plateau(name="holes3"):
    p = divroute.build(name, vertices=5000, coords=20)
    Phi = p.coordinates
    Q = np.where(Phi > 0, np.maximum(np.round(Phi * 4) / 4, 1e-300), 0.0)
    return p, Q, MeshDescent(p.mesh, Q, p.partition.segment_lengths)


def _pairs(p, count, seed):
    pts = gallery.points_inside(p.domain, 2 * count, seed=seed)
    return pts[0::2], pts[1::2]


def test_the_field_has_plateaus():
    p, Q, _ = _plateau()
    # The rounded field is flat: most interior edges join equal coordinate vectors.
    E, inner = p.mesh.edges, ~p.mesh.is_boundary
    E = E[inner[E[:, 0]] & inner[E[:, 1]]]
    assert (Q[E[:, 0]] == Q[E[:, 1]]).all(axis=1).mean() > 0.5


@pytest.mark.parametrize("divergence", ["kl", "hellinger"])
def test_walk_kernel_matches_reference_on_plateaus(divergence):
    """With and without the tie-break, the compiled walk takes the plain twin's vertices,
    evaluations and escapes.  The twin is given the kernel's own distances (its workspace
    cache): the affine form and formula (4) round differently, which would move the ties."""
    p, Q, engine = _plateau()
    div = get_divergence(divergence)
    mesh = p.mesh
    starts, goals = _pairs(p, 25, seed=3)
    tri, W = mesh.locate(np.concatenate([starts, goals]))
    F = mesh.triangles
    ties = 0
    for i in range(25):
        y = np.maximum(W[25 + i] @ Q[F[tri[25 + i]]], 1e-300)
        s_cand = mesh.interior_corners(tri[i])
        g_set = mesh.interior_corners(tri[25 + i], ring=True)

        for toward in (None, goals[i]):
            ws = Workspace(p.n_vertices)
            path, ev, stuck = engine.walk(div, y, s_cand, g_set, ws, toward=toward)
            evaluated = set(ws.touched("mesh").tolist())

            def dist(v, ws=ws, evaluated=evaluated):
                assert v in evaluated, "the twin evaluates a vertex the kernel did not"
                return ws.dist[v]

            ref = greedy_walk_reference(
                lambda v: engine.neighbours(v).tolist(), dist, s_cand, g_set,
                None if toward is None else engine._tiebreak(toward))
            assert (path.tolist(), ev, stuck) == ref, (i, toward)
        d = naive_distance(div, y, Q[path], p.partition.segment_lengths)
        ties += int(np.count_nonzero(np.diff(d) == 0))
    assert ties > 0  # the tie-break was exercised


def test_tie_break_crosses_plateaus_towards_the_goal():
    """On the plateau field every walk arrives, each greedy step lowers (d_f, distance to
    the goal) strictly, and the walks are far shorter than in vertex-number order."""
    p, Q, engine = _plateau()
    div = get_divergence("kl")
    mesh = p.mesh
    V = mesh.vertices
    starts, goals = _pairs(p, 40, seed=8)
    with_tie, without = [], []
    for s, g in zip(starts, goals):
        q = Query.locate(mesh, Q, s, g, div)
        s_cand = mesh.interior_corners(q.start_tri)
        g_set = mesh.interior_corners(q.goal_tri, ring=True)
        for toward, out in ((g, with_tie), (None, without)):
            ws = Workspace(p.n_vertices)
            path, _, stuck = engine.walk(div, q.target, s_cand, g_set, ws, toward=toward)
            assert int(path[-1]) in set(g_set.tolist())
            out.append(polyline_length(V[path]))
            if toward is not None and stuck == 0:
                d = ws.dist[path]  # the walk's own values (the affine form)
                e = np.hypot(*(V[path] - g).T)
                assert np.all((np.diff(d) < 0) | ((np.diff(d) == 0) & (np.diff(e) < 0)))
    assert np.median(with_tie) < 0.8 * np.median(without)


def test_descent_kernel_matches_reference_on_plateaus():
    """The continuous descent ends its trace on a plateau alike in the kernel and the twin,
    and the mesh walk takes it to the goal."""
    p, Q, engine = _plateau()
    div = get_divergence("kl")
    starts, goals = _pairs(p, 20, seed=5)
    flat = 0
    for s, g in zip(starts, goals):
        q = Query.locate(p.mesh, Q, s, g, div)
        a = engine.route_descent(q, Workspace(p.n_vertices))
        b = engine.route_descent_reference(q, Workspace(p.n_vertices))
        assert a.points.shape == b.points.shape
        assert (a.stuck, a.evaluated, a.reached, a.info) == (b.stuck, b.evaluated, b.reached,
                                                             b.info)
        assert np.abs(a.points - b.points).max() <= 1e-9
        assert a.reached
        flat += a.info["fallback"] == "plateau"
    assert flat > 0  # the plateau rule was exercised


def test_mesh_route_matches_its_twin_on_plateaus():
    """The compiled mesh route (walk and legs in one call) breaks ties by the goal point as
    its plain twin does."""
    p, Q, engine = _plateau()
    div = get_divergence("kl")
    starts, goals = _pairs(p, 30, seed=13)
    for s, g in zip(starts, goals):
        q = Query.locate(p.mesh, Q, s, g, div)
        a = engine.route_mesh(q, Workspace(p.n_vertices))
        b = engine.route_mesh_reference(q, Workspace(p.n_vertices))
        assert a.vertices.tolist() == b.vertices.tolist()
        assert (a.evaluated, a.stuck) == (b.evaluated, b.stuck)
        np.testing.assert_array_equal(a.points, b.points)
