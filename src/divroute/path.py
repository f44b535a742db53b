"""The result of a route query, shared by every method."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ._jit import njit
from .errors import ParameterError


@njit
def _length(P):
    s = 0.0
    for i in range(len(P) - 1):
        s += math.hypot(P[i + 1, 0] - P[i, 0], P[i + 1, 1] - P[i, 1])
    return s


def polyline_length(points: NDArray[np.float64]) -> float:
    """The Euclidean length of a polyline (p, d): its segments' lengths summed in order
    (compiled for planar ones, about 0.3 us for a route's path)."""
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 2:
        return 0.0
    if P.ndim == 2 and P.shape[1] == 2:
        return float(_length(P if P.flags.c_contiguous else np.ascontiguousarray(P)))
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


@dataclass
class PathResult:
    """A path from start to goal and what it cost to find.

    Attributes
    ----------
    points : (p, 2) float64, the polyline from the start point to the goal point
    length : float, its Euclidean length
    hops : int, the number of graph edges (mesh or site graph) followed
    evaluated : int, N: how many distinct vertices or sites had their distance computed
    stuck : int, how often a greedy walk met a local minimum and escaped
    seconds : float, planning time
    reached : bool, whether the path ends at the goal
    method : str
    vertices : (h,) int64, the mesh vertices or sites visited, in order (may be empty)
    info : dict, method-specific extras
    raw_points : (q, 2) float64, the method's own path before it was pulled taut (the same
        as ``points`` when it was not: ``taut=False``, or the exact method)
    raw_length : float, its length

    ``hops``, ``evaluated`` and ``stuck`` are the raw route's; ``seconds`` includes the
    tautening.
    """

    points: NDArray[np.float64]
    length: float
    hops: int
    evaluated: int
    stuck: int
    seconds: float
    reached: bool
    method: str
    vertices: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    info: dict = field(default_factory=dict)
    raw_points: NDArray[np.float64] | None = None
    raw_length: float | None = None

    def __post_init__(self) -> None:
        if self.raw_points is None:
            self.raw_points = self.points
        if self.raw_length is None:
            self.raw_length = self.length

    def stats(self) -> dict:
        """The scalar fields, JSON-ready."""
        return {"method": self.method, "length": float(self.length),
                "raw_length": float(self.raw_length), "hops": int(self.hops),
                "evaluated": int(self.evaluated), "stuck": int(self.stuck),
                "seconds": float(self.seconds), "reached": bool(self.reached),
                **{k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool))}}

    def to_dict(self) -> dict:
        return {**self.stats(), "points": self.points.tolist()}

    def to_geojson(self) -> dict:
        """A GeoJSON Feature with a LineString geometry and the stats as properties (a path
        of one point, from a point to itself, gives it twice: a LineString needs two)."""
        coords = self.points.tolist()
        if len(coords) == 1:
            coords = coords * 2
        return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
                "properties": self.stats()}

    def __repr__(self) -> str:
        return (f"PathResult({self.method}: length={self.length:.4g}, hops={self.hops}, "
                f"evaluated={self.evaluated}, stuck={self.stuck}, reached={self.reached}, "
                f"{self.seconds * 1e3:.2f} ms)")


#: The per-path columns of :func:`paths_to_csv`, after ``path, vertex, x, y``.
CSV_STATS = ("method", "length", "raw_length", "reached", "hops", "evaluated", "stuck",
             "seconds")


def paths_to_geojson(paths: Sequence[PathResult], *, properties: Sequence[dict] | None = None
                     ) -> dict:
    """A GeoJSON FeatureCollection: one LineString Feature per path, its stats (plus
    ``properties[i]``, such as the start and goal) as the Feature's properties.  ``paths``
    is any iterable of PathResult (one PathResult alone counts as one path)."""
    paths = _as_results(paths)
    if properties is None:
        extra = [{}] * len(paths)
    else:
        extra = list(properties) if not isinstance(properties, dict) else [properties]
        if len(extra) != len(paths):
            raise ParameterError(f"properties must hold one dict per path: {len(extra)} for "
                                 f"{len(paths)} paths")
        bad = next((i for i, d in enumerate(extra) if not isinstance(d, dict)), None)
        if bad is not None:
            raise ParameterError(f"properties[{bad}] must be a dict, got "
                                 f"{type(extra[bad]).__name__}")
    feats = []
    for i, (p, more) in enumerate(zip(paths, extra, strict=True)):
        f = p.to_geojson()
        f["properties"] = {"path": i, **f["properties"], **more}
        feats.append(f)
    return {"type": "FeatureCollection", "features": feats}


def paths_to_csv(paths: Sequence[PathResult]) -> str:
    """Paths as CSV in long form: a header, then one row per path vertex with the columns
    ``path, vertex, x, y`` and the path's stats (:data:`CSV_STATS`) repeated on each row.
    ``paths`` is any iterable of PathResult (one PathResult alone counts as one path)."""
    paths = _as_results(paths)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["path", "vertex", "x", "y", *CSV_STATS])
    for i, p in enumerate(paths):
        st = p.stats()
        row = [st[k] for k in CSV_STATS]
        for j, (x, y) in enumerate(np.asarray(p.points, dtype=np.float64)):
            w.writerow([i, j, repr(float(x)), repr(float(y)), *row])
    return buf.getvalue()


def _as_results(paths) -> list:
    """``paths`` as a list of PathResult: a PathResult alone is one path; anything else that
    is not a PathResult is named."""
    if isinstance(paths, PathResult):
        return [paths]
    try:
        out = list(paths)
    except TypeError:
        raise ParameterError(f"paths must be PathResults, got {type(paths).__name__}") from None
    bad = next((i for i, p in enumerate(out) if not isinstance(p, PathResult)), None)
    if bad is not None:
        raise ParameterError(f"paths[{bad}] must be a PathResult, got {type(out[bad]).__name__}")
    return out
