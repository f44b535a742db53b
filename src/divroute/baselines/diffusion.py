"""Diffusion-map best-first search (Chen, Liu, Liu, Miller & How, IROS 2016).

The embedding comes from the 18 leading non-trivial eigenvectors of the mesh graph's
diffusion operator ``P = D^{-1} W`` (W: the mesh edges, unit weights; D: the degrees),
computed from the symmetric ``S = D^{-1/2} W D^{-1/2}`` by shift-invert Lanczos near its top.
Coordinates are ``psi_i(x) = lambda_i^t phi_i(x)`` and the diffusion distance is the
Euclidean distance between embeddings.  The diffusion time is 200 x the domain's width in
mesh steps, ``t = 200 * width / h`` (h: the mean edge length), as the paper uses.  The
distance has local minima, so the search is best-first with a priority queue on the
diffusion distance to the goal; N counts the vertices whose distance was computed.
"""

from __future__ import annotations

import heapq
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh

from ..errors import NoPathError
from ..path import PathResult, polyline_length

EIGENVECTORS = 18
TIME_FACTOR = 200.0


class DiffusionMap:
    def __init__(self, mesh, width: float, *, eigenvectors: int = EIGENVECTORS,
                 time_factor: float = TIME_FACTOR) -> None:
        t0 = time.perf_counter()
        self.mesh = mesh
        A = mesh.adjacency
        W = sp.csr_matrix((np.ones_like(A.data), A.indices, A.indptr), shape=A.shape)
        deg = np.asarray(W.sum(axis=1)).ravel()
        dinv = 1.0 / np.sqrt(deg)
        S = sp.diags(dinv) @ W @ sp.diags(dinv)
        m = min(eigenvectors + 1, mesh.n_vertices - 2)
        # The largest eigenvalues of S sit next to 1: shift-invert just above it.
        vals, vecs = eigsh(S.tocsc(), k=m, sigma=1.0 + 1e-6, which="LM")
        order = np.argsort(vals)[::-1]
        vals, vecs = vals[order], vecs[:, order]
        phi = vecs * dinv[:, None]  # right eigenvectors of P = D^-1 W
        h = float(np.mean(A.data))
        self.t = time_factor * width / h
        lam = np.clip(vals[1:], 0.0, 1.0)
        self.embedding = phi[:, 1:] * lam ** self.t  # drop the constant eigenvector
        self.eigenvalues = vals
        self.preprocessing_seconds = time.perf_counter() - t0

    @property
    def nbytes(self) -> int:
        return int(self.embedding.nbytes)

    def route(self, q) -> PathResult:
        """Best-first search on embedding distances from the start's triangle to the goal's
        nearest corner (:class:`divroute.query.Query` q)."""
        m = self.mesh
        V, F = m.vertices, m.triangles
        start_point, goal_point = q.start, q.goal
        goal_corners = F[q.goal_tri]
        g = int(goal_corners[np.argmin(np.linalg.norm(V[goal_corners] - goal_point, axis=1))])
        E = self.embedding
        Eg = E[g]

        def dist(v):
            d = E[v] - Eg
            return float(d @ d)

        A = m.adjacency
        start_corners = F[q.start_tri]
        parent, heap, counter = {}, [], 0
        for v in start_corners:
            v = int(v)
            parent[v] = -1
            heapq.heappush(heap, (dist(v), counter, v))
            counter += 1
        found = -1
        while heap:
            _, _, v = heapq.heappop(heap)
            if v == g:
                found = v
                break
            for u in A.indices[A.indptr[v]:A.indptr[v + 1]]:
                u = int(u)
                if u not in parent:
                    parent[u] = v
                    heapq.heappush(heap, (dist(u), counter, u))
                    counter += 1
        if found < 0:
            raise NoPathError(f"no path from {tuple(start_point)} to {tuple(goal_point)}")
        chain = [found]
        while parent[chain[-1]] >= 0:
            chain.append(parent[chain[-1]])
        verts = np.asarray(chain[::-1], dtype=np.int64)
        P = np.concatenate([np.asarray(start_point, float)[None], V[verts],
                            np.asarray(goal_point, float)[None]])
        return PathResult(P, polyline_length(P), len(verts) - 1, len(parent), 0,
                          0.0, True, "diffusion", verts,
                          info={"preprocessing_seconds": self.preprocessing_seconds,
                                "diffusion_time": self.t,
                                "evaluated_vertices": np.fromiter(parent, dtype=np.int64)})
