"""The result of a route query, shared by every method."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


def polyline_length(points: NDArray[np.float64]) -> float:
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 2:
        return 0.0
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

    def stats(self) -> dict:
        """The scalar fields, JSON-ready."""
        return {"method": self.method, "length": float(self.length), "hops": int(self.hops),
                "evaluated": int(self.evaluated), "stuck": int(self.stuck),
                "seconds": float(self.seconds), "reached": bool(self.reached),
                **{k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool))}}

    def to_dict(self) -> dict:
        return {**self.stats(), "points": self.points.tolist()}

    def to_geojson(self) -> dict:
        """A GeoJSON Feature with a LineString geometry and the stats as properties."""
        return {"type": "Feature",
                "geometry": {"type": "LineString", "coordinates": self.points.tolist()},
                "properties": self.stats()}

    def __repr__(self) -> str:
        return (f"PathResult({self.method}: length={self.length:.4g}, hops={self.hops}, "
                f"evaluated={self.evaluated}, stuck={self.stuck}, reached={self.reached}, "
                f"{self.seconds * 1e3:.2f} ms)")
