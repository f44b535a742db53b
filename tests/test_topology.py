"""The mesh topology, derived once: a tiny case by hand, plain references on gallery meshes,
and the mesh, descent and critical-point code reading it."""

from collections import defaultdict

import numpy as np
import pytest
import scipy.sparse as sp

from divroute import critical, gallery
from divroute.mesh import Mesh, triangulate
from divroute.topology import Topology, _stable_argsort_int, vertex_graph


def test_two_triangles_by_hand():
    V = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    T = Topology.from_triangles(V, F)
    assert T.edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    assert T.indptr.tolist() == [0, 3, 5, 8, 10]
    assert T.indices.tolist() == [1, 2, 3, 0, 2, 0, 1, 3, 0, 2]
    np.testing.assert_allclose(T.lengths[:3], [1, np.sqrt(2), 1])
    # The diagonal 0-2 is opposite corner 1 in both triangles.
    assert T.nbr.tolist() == [[-1, 1, -1], [-1, -1, 0]]
    # Boundary edges as directed in their triangle, in the blocks (0,1), (1,2), (2,0).
    assert T.boundary_edges.tolist() == [[0, 1], [1, 2], [2, 3], [3, 0]]
    assert T.boundary_owner.tolist() == [0, 0, 1, 1]
    assert T.vt_ptr.tolist() == [0, 2, 3, 5, 6]
    assert T.vt_idx.tolist() == [0, 1, 0, 0, 1, 1]
    ptr, nbr, rows = T.link_order
    # Around vertex 0: east (1), north-east (2), north (3); around 2: west (3), south-west
    # (0), south (1), counter-clockwise from -x.
    assert nbr[ptr[0]:ptr[1]].tolist() == [1, 2, 3]
    assert nbr[ptr[2]:ptr[3]].tolist() == [0, 1, 3]
    assert rows.tolist() == [0, 0, 0, 1, 1, 2, 2, 2, 3, 3]
    assert "edges=5" in repr(T) and T.nbytes > 0


@pytest.fixture(scope="module", params=["disk", "holes5", "office"])
def mesh(request):
    return triangulate(gallery.get(request.param), 4000)


def test_against_plain_references(mesh):
    V, F = mesh.vertices, mesh.triangles
    k = mesh.n_vertices
    T = mesh.topology
    # Edges and CSR against a dictionary of directed edges and scipy's COO conversion.
    owners = defaultdict(list)
    for j, tri in enumerate(F.tolist()):
        for i in range(3):
            a, b = tri[(i + 1) % 3], tri[(i + 2) % 3]
            owners[(min(a, b), max(a, b))].append((j, i, a, b))
    assert T.edges.tolist() == [list(e) for e in sorted(owners)]
    E = np.array(sorted(owners))
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    A = sp.coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                      shape=(k, k)).tocsr()
    A.sort_indices()
    np.testing.assert_array_equal(T.indptr, A.indptr)
    np.testing.assert_array_equal(T.indices, A.indices)
    np.testing.assert_array_equal(T.lengths, A.data)
    # Neighbours across each edge, and boundary edges with the domain on their left.
    bset = {}
    for (j, i, a, b), *rest in ([v[0], *v[1:]] for v in owners.values()):
        if rest:
            (j2, i2, _, _), = rest
            assert T.nbr[j, i] == j2 and T.nbr[j2, i2] == j
        else:
            assert T.nbr[j, i] == -1
            bset[(a, b)] = j
    got = dict(zip(map(tuple, T.boundary_edges.tolist()), T.boundary_owner.tolist()))
    assert got == bset
    a, b = V[T.boundary_edges[:, 0]], V[T.boundary_edges[:, 1]]
    c = V[F[T.boundary_owner]].mean(axis=1)
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    assert np.all(cross > 0)
    assert np.array_equal(np.unique(T.boundary_edges), mesh.boundary)
    # Triangles around each vertex, in increasing order.
    for v in range(0, k, 37):
        np.testing.assert_array_equal(T.vertex_triangles(v), np.flatnonzero((F == v).any(1)))
    # Link order: each row's neighbours by angle.
    ptr, nbr, rows = T.link_order
    for v in range(0, k, 41):
        nb = T.neighbours(v)
        ang = np.arctan2(*(V[nb] - V[v]).T[::-1])
        np.testing.assert_array_equal(nbr[ptr[v]:ptr[v + 1]], nb[np.argsort(ang, kind="stable")])


def test_the_mesh_and_its_readers_share_the_one_topology(mesh):
    T = mesh.topology
    assert mesh.topology is T
    assert mesh.edges is T.edges
    A = mesh.adjacency  # scipy keeps its own int32 indices; the lengths are shared
    np.testing.assert_array_equal(A.indices, T.indices)
    np.testing.assert_array_equal(A.indptr, T.indptr)
    assert np.shares_memory(A.data, T.lengths)
    _, E, owner = mesh._boundary_edges
    assert E is T.boundary_edges and owner is T.boundary_owner
    assert critical.link_order(mesh) is T.link_order
    indptr, indices = vertex_graph(mesh.n_vertices, mesh.triangles)
    np.testing.assert_array_equal(indptr, T.indptr)
    np.testing.assert_array_equal(indices, T.indices)


def test_link_order_of_a_high_degree_vertex():
    """A fan of 40 triangles: too wide to pad, sorted by lexsort instead; same order."""
    n = 40
    ang = 2 * np.pi * np.arange(n) / n
    V = np.concatenate([[[0.0, 0.0]], np.stack([np.cos(ang), np.sin(ang)], 1)])
    F = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    T = Mesh(V, F, (), (), None).topology
    ptr, nbr, _ = T.link_order
    # Counter-clockwise from -x: the vertex just past angle pi first (the one at pi rounds
    # to just below it, last).
    np.testing.assert_array_equal(nbr[ptr[0]:ptr[1]], 1 + (np.arange(n) + n // 2 + 1) % n)
    for v in range(n + 1):
        nb = T.neighbours(v)
        a = np.arctan2(*(V[nb] - V[v]).T[::-1])
        np.testing.assert_array_equal(nbr[ptr[v]:ptr[v + 1]], nb[np.argsort(a, kind="stable")])


@pytest.mark.parametrize("bound", [7, 1 << 16, 70_000, 5_000_000])
def test_stable_integer_argsort(bound):
    x = np.random.default_rng(bound).integers(0, bound, 50_000)
    np.testing.assert_array_equal(_stable_argsort_int(x, bound), np.argsort(x, kind="stable"))
