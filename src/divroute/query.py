"""One route query, checked and located once, and the per-thread scratch that answers it.

A :class:`Query` is what every route method receives: the start and goal points (checked to
lie strictly inside the domain), their triangles and barycentric weights, the divergence and
the target's reduced coordinates, all computed once before any method runs.

A :class:`Workspace` holds the per-query scratch (stamp arrays, distances, parents) of the
mesh walks and searches.  The model itself is read-only after build or load; each thread
routes with its own workspace (:class:`PerThread`), so several threads can share one planner.
The numba kernels release the GIL, and k-sized scratch shared between threads would be
overwritten mid-query (a review measured 29 of 80 A* routes silently wrong that way).
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray

from .coordinates import COORD_FLOOR
from .divergence import Divergence


class Query:
    """A route request: two points checked to lie strictly inside the domain, and what the
    methods need about them, each computed at most once, on first use (the exact method
    needs no triangles, so it does not pay for point location).

    Attributes
    ----------
    start, goal : (2,) float64
    divergence : Divergence
    start_tri, goal_tri : int, the mesh triangles holding them
    start_weights, goal_weights : (3,) float64, barycentric weights in those triangles
    target : (n,) float64, the goal's reduced coordinates, floored at ``COORD_FLOOR``
        (interpolated from ``coordinates``, or given)
    """

    __slots__ = ("start", "goal", "divergence", "mesh", "coordinates", "_located", "_target",
                 "_ends", "_sliver")

    def __init__(self, mesh, coordinates, start, goal, divergence: Divergence, *,
                 target=None) -> None:
        self.mesh = mesh
        self.coordinates = coordinates
        self.start = np.asarray(start, np.float64)
        self.goal = np.asarray(goal, np.float64)
        self.divergence = divergence
        self._located = None
        self._target = None if target is None else np.asarray(target, np.float64)
        self._ends = None
        self._sliver = None

    @classmethod
    def locate(cls, mesh, coordinates, start, goal, divergence: Divergence, *,
               ends=None) -> Query:
        """The query of two points already checked to be inside (located on first use);
        ``ends``, if given, is the contiguous (2, 2) float64 array of the two."""
        q = cls(mesh, coordinates, start, goal, divergence)
        q._ends = ends
        return q

    def with_target(self, target) -> Query:
        """The same points and location, with other target coordinates (the full-kernel
        baseline routes on other coordinates)."""
        q = Query(self.mesh, self.coordinates, self.start, self.goal, self.divergence,
                  target=target)
        q._located = self._located
        q._ends = self._ends
        q._sliver = self._sliver
        return q

    @property
    def location(self) -> tuple | None:
        """(start_tri, goal_tri, start_weights, goal_weights) once the points are located,
        else None (a compiled route that locates them itself is then given the ends)."""
        return self._located

    @property
    def ends(self) -> NDArray[np.float64]:
        """The start and goal as one contiguous (2, 2) float64 array."""
        if self._ends is None:
            self._ends = np.ascontiguousarray(np.stack([self.start, self.goal]))
        return self._ends

    def _where(self):
        if self._located is None:
            tri, W, outside = self.mesh.locate_checked(self.ends, sliver=True)
            self._located = (int(tri[0]), int(tri[1]), W[0], W[1])
            self._sliver = outside
        return self._located

    @property
    def in_sliver(self) -> tuple[bool, bool]:
        """Whether the start, and the goal, lie in the domain's thin sliver outside the
        meshed boundary (False where they have not been located: a compiled route that
        locates them itself finds them in triangles, or has the query locate them)."""
        s = self._sliver
        return (False, False) if s is None else (bool(s[0]), bool(s[1]))

    @property
    def start_tri(self) -> int:
        return self._where()[0]

    @property
    def goal_tri(self) -> int:
        return self._where()[1]

    @property
    def start_weights(self) -> NDArray[np.float64]:
        return self._where()[2]

    @property
    def goal_weights(self) -> NDArray[np.float64]:
        return self._where()[3]

    @property
    def target(self) -> NDArray[np.float64]:
        if self._target is None:
            y = self.goal_weights @ self.coordinates[self.mesh.triangles[self.goal_tri]]
            self._target = np.maximum(y, COORD_FLOOR)
        return self._target


class Workspace:
    """Per-thread scratch for queries on a mesh of k vertices.

    ``stamp[v] == qid`` marks the vertices whose ``dist`` (and ``parent``) belong to the
    current query, so nothing k-sized is reset between queries; ``seen`` / ``epoch`` do the
    same for the escapes of the greedy walk.  ``last`` remembers, per engine, the ``qid`` of
    its latest query, so the vertices it evaluated can be read back afterwards
    (:meth:`touched`).
    """

    def __init__(self, k: int) -> None:
        self.dist = np.empty(k)
        self.stamp = np.zeros(k, np.int64)
        self.seen = np.zeros(k, np.int64)
        self.parent = np.zeros(k, np.int64)
        self.qid = 0
        self.epoch = 0
        self.last: dict[str, int] = {}
        self._objects: dict = {}

    @property
    def nbytes(self) -> int:
        return int(self.dist.nbytes + self.stamp.nbytes + self.seen.nbytes + self.parent.nbytes)

    def new_query(self, engine: str) -> int:
        """A fresh query id for ``engine`` (stamps of older queries become stale)."""
        self.qid += 1
        self.last[engine] = self.qid
        return self.qid

    def touched(self, engine: str) -> NDArray[np.int64]:
        """The vertices stamped by ``engine``'s latest query in this workspace (empty when a
        later query of another engine has reused the stamps)."""
        qid = self.last.get(engine)
        if qid is None or qid != self.qid:
            return np.zeros(0, np.int64)
        return np.flatnonzero(self.stamp == qid)

    def cached(self, key, factory):
        """A per-thread object (for example a prepared shapely geometry, which GEOS does not
        let two threads use at once), made by ``factory()`` on first use."""
        obj = self._objects.get(key)
        if obj is None:
            obj = self._objects[key] = factory()
        return obj


class PerThread:
    """One object per thread, made by ``factory()`` on first use in that thread."""

    def __init__(self, factory) -> None:
        self._factory = factory
        self._local = threading.local()

    def get(self):
        obj = getattr(self._local, "obj", None)
        if obj is None:
            obj = self._local.obj = self._factory()
        return obj

    def peek(self):
        """This thread's object, or None when it has not made one."""
        return getattr(self._local, "obj", None)

    def __getstate__(self) -> dict:
        return {"factory": self._factory}  # the per-thread objects are made again

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["factory"])


class LazyCache:
    """Objects built once per key on first use, safely under concurrent first use (one
    thread builds, the others wait for it).  Not pickled with its owner: rebuilt on demand."""

    def __init__(self) -> None:
        self._items: dict = {}
        self._lock = threading.RLock()

    def get(self, key, factory):
        try:
            return self._items[key]
        except KeyError:
            pass
        with self._lock:
            if key not in self._items:
                self._items[key] = factory()
            return self._items[key]

    def peek(self, key):
        return self._items.get(key)

    def values(self):
        return list(self._items.values())
