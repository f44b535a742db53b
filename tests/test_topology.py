"""The mesh topology, derived once: a tiny case by hand, plain references on gallery meshes
(a dictionary of half-edges, and the numpy half-edge sort the counting sorts replaced, bit
for bit), and the mesh, descent and critical-point code reading it."""

from collections import defaultdict

import numpy as np
import pytest
import scipy.sparse as sp

from divroute import ParameterError, critical, gallery
from divroute.mesh import Mesh, triangulate
from divroute.navmesh import coarse_triangulation
from divroute.topology import Topology, vertex_graph

FIELDS = ("edges", "indptr", "indices", "lengths", "boundary_edges", "boundary_owner", "nbr",
          "vt_ptr", "vt_idx")


def reference_topology(V, F):
    """The derivation the counting sorts replaced: one numpy sort of the 3 t half-edges by
    undirected edge, scipy's U + U^T for the CSR, and a padded angular sort for the link
    order (a dictionary of the fields)."""
    k, t = len(V), len(F)
    a = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    b = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * np.int64(k) + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    first = np.ones(len(ks), dtype=bool)
    first[1:] = ks[1:] != ks[:-1]
    starts = order[first]
    edges = np.stack([lo[starts], hi[starts]], axis=1)
    pair = np.flatnonzero(~first[1:])
    paired = np.zeros(len(ks), dtype=bool)
    paired[pair] = True
    paired[pair + 1] = True
    single = order[~paired]
    indptr_up = np.concatenate([[0], np.cumsum(np.bincount(edges[:, 0], minlength=k))])
    U = sp.csr_matrix((np.arange(1, len(edges) + 1, dtype=np.int64), edges[:, 1], indptr_up),
                      shape=(k, k))
    A = (U + U.T).tocsr()
    indptr, indices = A.indptr.astype(np.int64), A.indices.astype(np.int64)
    lengths = np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1)[A.data - 1]
    nbr = np.full((t, 3), -1, dtype=np.int64)
    i1, i2 = order[pair], order[pair + 1]
    nbr[i1 % t, i1 // t] = i2 % t
    nbr[i2 % t, i2 // t] = i1 % t
    once = single[np.argsort((single // t + 1) % 3 * t + single % t)]
    vt_ptr = np.concatenate([[0], np.cumsum(np.bincount(F.ravel(), minlength=k))])
    vt_idx = np.argsort(F.ravel(), kind="stable") // 3
    degree = np.diff(indptr)
    rows = np.repeat(np.arange(k), degree)
    d = V[indices] - V[rows]
    angle = np.arctan2(d[:, 1], d[:, 0])
    link = np.lexsort((angle, rows))
    return {"edges": edges, "indptr": indptr, "indices": indices, "lengths": lengths,
            "boundary_edges": np.stack([a[once], b[once]], axis=1), "boundary_owner": once % t,
            "nbr": nbr, "vt_ptr": vt_ptr.astype(np.int64), "vt_idx": vt_idx.astype(np.int64),
            "link_order": (indptr, indices[link], rows[link])}


def assert_same_as_reference(V, F):
    T = Topology.from_triangles(V, F)
    ref = reference_topology(np.asarray(V, float), np.asarray(F, np.int64))
    for name in FIELDS:
        got, want = getattr(T, name), ref[name]
        assert got.dtype == np.int64 or got.dtype == want.dtype == np.float64, name
        assert got.shape == want.shape and np.array_equal(got, want), name
    for got, want in zip(T.link_order, ref["link_order"]):
        assert got.dtype == want.dtype and np.array_equal(got, want)
    return T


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


def test_bit_for_bit_as_the_numpy_sort(mesh):
    assert_same_as_reference(mesh.vertices, mesh.triangles)


def test_bit_for_bit_on_meshes_of_other_shapes():
    # A navmesh (every vertex on the boundary, loop order: far from a banded numbering), a
    # dense mesh renumbered at random, and one with its triangles' corners rotated and some
    # triangles turned clockwise (its edges still pair up, as undirected ones).
    nav = coarse_triangulation(gallery.get("holes5"))
    assert_same_as_reference(nav.vertices, nav.triangles)
    m = triangulate(gallery.get("office"), 3000)
    rng = np.random.default_rng(5)
    perm = rng.permutation(m.n_vertices)
    inv = np.argsort(perm)
    F = inv[m.triangles][rng.permutation(len(m.triangles))]
    assert_same_as_reference(m.vertices[perm], F)
    F = np.roll(m.triangles, 1, axis=1)
    F[::7] = F[::7, ::-1]
    assert_same_as_reference(m.vertices, F)
    # Unreferenced vertices get empty rows.
    V = np.concatenate([m.vertices, [[9.0, 9.0], [10.0, 10.0]]])
    T = assert_same_as_reference(V, m.triangles)
    assert T.indptr[-1] == T.indptr[-3]


def test_empty_and_refused_meshes():
    T = Topology.from_triangles(np.zeros((3, 2)), np.zeros((0, 3), np.int64))
    assert T.edges.shape == (0, 2) and T.indptr.tolist() == [0, 0, 0, 0]
    assert T.nbr.shape == (0, 3) and T.boundary_edges.shape == (0, 2)
    V = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [-1, -1]], float)
    with pytest.raises(ParameterError, match="index the 5 vertices"):
        Topology.from_triangles(V, [[0, 1, 5]])
    with pytest.raises(ParameterError, match=r"distinct corners, got triangle 1"):
        Topology.from_triangles(V, [[0, 1, 2], [1, 1, 3]])
    with pytest.raises(ParameterError, match=r"edge \(1, 2\) in three or more"):
        Topology.from_triangles(V, [[0, 1, 2], [1, 3, 2], [4, 1, 2]])
    with pytest.raises(ParameterError, match="shape"):
        Topology.from_triangles(V, [0, 1, 2])


def test_the_walk_engine_reads_the_topology_on_first_use(mesh):
    """MeshDescent takes the adjacency from mesh.topology when it first needs it, so that
    Planner.prepare can make the engine and its transform on one thread while another
    derives the topology."""
    from divroute.descent import MeshDescent

    fresh = Mesh(mesh.vertices, mesh.triangles, mesh.loop_vertices, mesh.loop_arclength,
                 mesh.loops)
    engine = MeshDescent(fresh, np.full((fresh.n_vertices, 3), 1 / 3))
    assert "topology" not in fresh.__dict__
    assert engine.indptr is fresh.topology.indptr and engine.indices is fresh.topology.indices
    np.testing.assert_array_equal(engine.neighbours(7), mesh.topology.neighbours(7))


def test_one_kernel_loads_the_topology():
    """Every compiled step runs in the one entry point (one kernel to load from numba's
    cache); its checks come back through the status array, with their messages."""
    from divroute import topology

    T = Topology.from_triangles(np.eye(3)[:, :2], [[0, 1, 2]])
    assert T.edges.tolist() == [[0, 1], [0, 2], [1, 2]] and T.boundary_edges.shape == (3, 2)
    if hasattr(topology._derive, "signatures"):  # compiled
        assert len(topology._derive.signatures) >= 1
