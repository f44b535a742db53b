"""A sampling-based peer a robotics user would pick instead: OMPL's RRT* and PRM.

Optional (``pip install divroute[peers]``, the ``ompl`` wheel).  The state space is the
domain's bounding box; a state is valid when the point lies inside the domain (shapely), and
motions are checked at a resolution of ``resolution`` (a fraction of the box's extent;
default 2e-4, 4 mm on the 20 m office, well below its 0.15 m walls).  Two figures per
query: the time to the first solution (a run that stops at the first path found) and the
path length after a fixed time budget (a second run).  OMPL checks motions by sampling, so a
path is verified against the domain afterwards and reported as not reached if it cuts a
wall.
"""

from __future__ import annotations

import time

import numpy as np
import shapely

from ..errors import ParameterError
from ..path import PathResult, polyline_length

PLANNERS = ("rrtstar", "prm")
_SEEDED = False


def available() -> bool:
    try:
        import ompl  # noqa: F401
    except ImportError:
        return False
    return True


def plan(domain, start, goal, *, planner: str = "rrtstar", budget: float = 1.0, seed: int = 0,
         resolution: float = 2e-4) -> PathResult:
    """Plan with OMPL; ``info`` holds ``first_solution_seconds`` and ``budget_seconds``."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:
        raise ParameterError("the OMPL peer needs the optional extra: pip install "
                             "'divroute[peers]'") from exc
    if planner not in PLANNERS:
        raise ParameterError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    global _SEEDED
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    if not _SEEDED:  # OMPL takes its seed once per process, before any sampling
        ou.RNG.setSeed(int(seed) + 1)
        _SEEDED = True
    poly = domain.to_shapely()
    shapely.prepare(poly)
    xmin, ymin, xmax, ymax = domain.bounds

    def setup(first: bool):
        space = ob.RealVectorStateSpace(2)
        b = ob.RealVectorBounds(2)
        b.setLow(0, xmin)
        b.setLow(1, ymin)
        b.setHigh(0, xmax)
        b.setHigh(1, ymax)
        space.setBounds(b)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(lambda s: bool(shapely.contains_xy(poly, s[0], s[1])))
        ss.getSpaceInformation().setStateValidityCheckingResolution(resolution)
        s, g = space.allocState(), space.allocState()
        s[0], s[1] = float(start[0]), float(start[1])
        g[0], g[1] = float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(s, g)
        si = ss.getSpaceInformation()
        ss.setPlanner(og.RRTstar(si) if planner == "rrtstar" else og.PRM(si))
        obj = ob.PathLengthOptimizationObjective(si)
        if first:  # any path satisfies the objective: the planner stops at the first one
            obj.setCostThreshold(ob.Cost(float("inf")))
        ss.setOptimizationObjective(obj)
        return ss

    # Time to the first solution: stop as soon as an exact solution exists.
    ss = setup(True)
    t0 = time.perf_counter()
    first_ok = bool(ss.solve(budget)) and ss.haveExactSolutionPath()
    first = time.perf_counter() - t0
    # Length after the fixed budget.
    ss = setup(False)
    t0 = time.perf_counter()
    ok = bool(ss.solve(budget)) and ss.haveExactSolutionPath()
    seconds = time.perf_counter() - t0
    if ok:
        path = ss.getSolutionPath()
        P = np.array([[path.getState(i)[0], path.getState(i)[1]]
                      for i in range(path.getStateCount())])
    else:
        P = np.asarray([start], dtype=float)
    inside = ok and bool(poly.buffer(1e-9 * domain.diameter).covers(shapely.LineString(P)))
    return PathResult(P, polyline_length(P), len(P) - 1, 0, 0, seconds, bool(ok and inside),
                      f"ompl-{planner}",
                      info={"first_solution_seconds": first if first_ok else float("nan"),
                            "budget_seconds": budget, "cuts_a_wall": bool(ok and not inside)})
