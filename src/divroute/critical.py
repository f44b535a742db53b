"""Critical points of a scalar field on a triangle mesh, from sign changes around each link.

For an interior vertex v, walk its neighbours in angular order and count the sign changes of
``f(u) - f(v)`` (ties broken by vertex index, "simulation of simplicity", so every vertex is
classified).  No change with every neighbour higher: a local minimum; every neighbour lower: a
local maximum; 2 changes: a regular vertex; ``2 + 2m`` changes: a saddle of multiplicity m
(Banchoff's discrete critical points).  Boundary vertices are not classified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class CriticalPoints:
    """Vertex indices of the critical points of a field, and their positions.

    Attributes
    ----------
    minima, maxima, saddles : int arrays of vertex indices
    multiplicity : (len(saddles),) int, ``(changes - 2) / 2`` for each saddle
    positions : dict of (N, 2) arrays, keyed "minima", "maxima", "saddles"
    """

    minima: NDArray[np.int64]
    maxima: NDArray[np.int64]
    saddles: NDArray[np.int64]
    multiplicity: NDArray[np.int64]
    positions: dict

    def __repr__(self) -> str:
        return (f"CriticalPoints(minima={len(self.minima)}, saddles={len(self.saddles)}, "
                f"maxima={len(self.maxima)})")


def link_order(mesh) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Neighbours of every vertex in counter-clockwise angular order (CSR: ptr, nbr, row),
    as kept by the mesh's topology (:attr:`divroute.topology.Topology.link_order`)."""
    return mesh.topology.link_order


def critical_points(mesh, values: NDArray[np.float64]) -> CriticalPoints:
    """Classify the interior vertices of ``mesh`` for the field ``values`` (k,).

    ``+inf`` values (KL at boundary vertices) count as higher than any finite value.
    """
    f = np.asarray(values, dtype=np.float64)
    ptr, nbr, rows = link_order(mesh)
    fu, fv = f[nbr], f[rows]
    higher = (fu > fv) | ((fu == fv) & (nbr > rows))
    # Strategy: compare each entry with the next one around the same link (wrapping).
    nxt = np.arange(len(nbr)) + 1
    ends = ptr[1:] - 1
    valid = ptr[1:] > ptr[:-1]
    nxt[ends[valid]] = ptr[:-1][valid]
    change = higher != higher[nxt]
    k = mesh.n_vertices
    changes = np.bincount(rows, weights=change, minlength=k).astype(np.int64)
    n_higher = np.bincount(rows, weights=higher, minlength=k).astype(np.int64)
    degree = np.diff(ptr)
    interior = ~mesh.is_boundary & np.isfinite(f)
    minima = np.flatnonzero(interior & (n_higher == degree))
    maxima = np.flatnonzero(interior & (n_higher == 0))
    saddles = np.flatnonzero(interior & (changes >= 4))
    V = mesh.vertices
    return CriticalPoints(minima, maxima, saddles, (changes[saddles] - 2) // 2,
                          {"minima": V[minima], "maxima": V[maxima], "saddles": V[saddles]})
