"""Harmonic potential planning (Connolly & Grupen 1993; log-space: Wray et al. 2016).

For a target vertex y the potential is harmonic in the interior, 1 on the boundary and 0 at
y; the robot descends it greedily on the mesh graph.  Two ways to get it per query:

* ``variant="fresh"``: factor and solve the Dirichlet problem with y as an extra sink, the
  work the paper times (its 0.544 s is included online);
* ``variant="green"``: one back-substitution on the domain's pre-factored Laplacian gives the
  Green's function ``G = L_II^{-1} e_y``, and ``u = 1 - G / G(y)``.

Numerics: far from the target ``u`` is 1 to within 1e-16 and rounds to exactly 1, so the
plain double-precision potential has plateaus where the walk gets stuck (counted and
reported, ``reached=False``).  The documented remedy (``log_space=True``, the default) descends
``-log G`` instead: the same ordering, and G keeps its relative precision however small it
is, because the Laplacian is an M-matrix and both triangular solves with a non-negative
right-hand side add only terms of one sign -- until it underflows: G decays exponentially
along a narrow passage (a factor per cell of a 1-cell corridor) and below the smallest
double (about 1e-308; 5e-324 subnormal) it is 0, so ``-log G`` is +inf on a plateau there
too.  The walk then stops (``reached=False``) and its reason says which of the two happened.
"""

from __future__ import annotations

import threading

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from ..laplacian import cotangent_laplacian
from ..path import PathResult, polyline_length
from ..solvers import CholeskyFactor

VARIANTS = ("green", "fresh")


class HarmonicPlanner:
    """Harmonic potential descent on a mesh, with the build's factor of ``L_II``.

    Read-only after construction (the factor serialises its own solves; the Laplacian of
    the ``"fresh"`` variant is built on first use, under a lock).
    """

    def __init__(self, mesh, solver) -> None:
        self.mesh = mesh
        self.solver = solver  # divroute.coordinates.HarmonicSolver (pre-factored L_II)
        self._pos = np.full(mesh.n_vertices, -1, dtype=np.int64)
        self._pos[solver.interior] = np.arange(len(solver.interior))
        self._L = None
        self._lock = threading.Lock()

    @property
    def nbytes(self) -> int:
        L = self._L
        extra = 0 if L is None else L.data.nbytes + L.indices.nbytes + L.indptr.nbytes
        return int(self._pos.nbytes + extra)

    def _laplacian(self):
        with self._lock:
            if self._L is None:
                self._L = cotangent_laplacian(self.mesh.vertices, self.mesh.triangles).tocsr()
            return self._L

    def potential(self, y: int, *, variant: str = "green", log_space: bool = True):
        """The descent key per vertex (lower is closer): ``-log G`` or ``u``."""
        m = self.mesh
        k = m.n_vertices
        if variant == "green":
            e = np.zeros(len(self.solver.interior))
            e[self._pos[y]] = 1.0
            G_int = self.solver.factor.solve(e)
            G = np.zeros(k)
            G[self.solver.interior] = np.maximum(G_int, 0.0)
        elif variant == "fresh":
            L = self._laplacian()
            inner = self.solver.interior[self.solver.interior != y]
            L_II = L[inner][:, inner]
            # u = 1 on the boundary, 0 at y: G-form with the sink at y.
            boundary = self.solver.boundary
            rhs = -(L[inner][:, boundary] @ np.ones(len(boundary)))
            u_int = CholeskyFactor(sp.csc_matrix(L_II)).solve(rhs)
            u = np.ones(k)
            u[inner] = u_int
            u[y] = 0.0
            if log_space:
                # 1 - u as computed here has already lost what a log could keep.
                with np.errstate(divide="ignore"):
                    return -np.log(np.clip(1.0 - u, 0.0, None)), u
            return u, u
        else:
            raise ParameterError(f"variant must be one of {', '.join(VARIANTS)}, got "
                                 f"{variant!r}")
        if log_space:
            with np.errstate(divide="ignore"):
                return -np.log(G), G
        with np.errstate(divide="ignore", invalid="ignore"):  # G[y] > 0 for an interior y
            return 1.0 - G / G[y], G

    def route(self, q, *, variant: str = "green", log_space: bool = True) -> PathResult:
        """Descend the potential of the goal's nearest interior corner from the start's
        triangle (:class:`divroute.query.Query` q)."""
        m = self.mesh
        V = m.vertices
        start_point, goal_point = q.start, q.goal
        y = _interior_near(m, q.goal_tri, q.goal)
        if self._pos[y] < 0:  # a corridor with no interior vertex near the goal at all
            return self._unreached(q, variant, log_space, "no interior mesh vertex near the "
                                   "goal to put the potential's sink at")
        key, G = self.potential(y, variant=variant, log_space=log_space)
        s_cand = m.interior_corners(q.start_tri)  # widened to the ring only where needed
        cur = int(s_cand[np.argmin(key[s_cand])])
        path = [cur]
        A = m.adjacency
        stuck = 0
        while cur != y:
            nb = A.indices[A.indptr[cur]:A.indptr[cur + 1]]
            j = int(nb[np.argmin(key[nb])])
            if not key[j] < key[cur]:
                stuck = 1
                break
            cur = j
            path.append(cur)
        reached = cur == y
        verts = np.asarray(path, dtype=np.int64)
        pts = [np.asarray(start_point, float)[None], V[verts]]
        if reached:
            pts.append(np.asarray(goal_point, float)[None])
        P = np.concatenate(pts)
        info = {"variant": variant, "log_space": log_space}
        if not reached:
            info["reason"] = (f"the descent stopped at vertex {cur}, where no neighbour has a "
                              f"lower potential ({_plateau(variant, log_space, G[cur])})")
        return PathResult(P, polyline_length(P), len(verts) - 1, m.n_vertices, stuck,
                          0.0, bool(reached), "harmonic", verts, info=info)

    def _unreached(self, q, variant, log_space, reason) -> PathResult:
        P = np.asarray(q.start, float)[None]
        return PathResult(P, 0.0, 0, 0, 0, 0.0, False, "harmonic", np.zeros(0, np.int64),
                          info={"variant": variant, "log_space": log_space, "reason": reason})


def _interior_near(mesh, tri: int, point) -> int:
    """The interior corner of ``point``'s triangle ``tri`` nearest it; where all three are on
    the boundary (next to a notch, a closed contact or a narrow corridor), the nearest
    interior vertex among their neighbours; a boundary corner only where none is interior."""
    cand = mesh.interior_corners(tri)
    d = np.hypot(*(mesh.vertices[cand] - np.asarray(point, float)).T)
    return int(cand[np.argmin(d)])


def _plateau(variant: str, log_space: bool, value: float) -> str:
    """Why the descent found no lower neighbour: ``value`` is G (green) or u (fresh) where it
    stopped."""
    if variant == "green" and value == 0.0:
        return ("the Green's function underflows to 0 there: a long narrow passage damps it "
                "below the smallest double, 1e-308, which no log space recovers")
    if variant == "green" and not log_space:
        return ("a plateau: the double-precision potential rounds to 1 far from the goal; "
                "log_space=True avoids it")
    if variant == "fresh":
        where = ", in log space too (1 - u has lost it)" if log_space else ""
        return (f"a plateau: the solved potential rounds to 1 far from the goal{where}; "
                "variant='green' keeps G's relative precision down to 1e-308")
    return "a plateau of the potential"
