import json
import zipfile

import numpy as np
import pytest

import divroute
from divroute.divergence import naive_distance
from divroute.errors import InvalidDomainError, ModelFileError, OutsideDomainError, ParameterError


def test_build_attributes(disk_planner):
    p = disk_planner
    k, n = p.coordinates.shape
    assert p.mesh.vertices.shape == (k, 2) and p.mesh.triangles.shape[1] == 3
    assert p.partition_points.shape == (n, 2)
    r = repr(p)
    assert f"k={k:,}" in r and f"n={n}" in r and "boundary vertices" in r and "MiB" in r


def test_distance_field_fast_equals_naive(disk_planner):
    p = disk_planner
    for div in ("kl", "hellinger", "chi2", "rkl"):
        fast = p.distance_field((0.2, -0.3), divergence=div)
        exact = p.distance_field((0.2, -0.3), divergence=div, exact=True)
        fin = np.isfinite(exact)
        assert np.array_equal(fin, np.isfinite(fast))
        assert np.abs(fast[fin] - exact[fin]).max() <= 1e-5 * exact[fin].max()


def test_distance_field_vertex_target_and_minimum(disk_planner):
    p = disk_planner
    i = int(np.flatnonzero(~p.mesh.is_boundary)[10])
    d = p.distance_field(i, exact=True)
    assert d[i] == 0.0 and np.all(d[np.arange(len(d)) != i] > 0)
    # KL is +inf at boundary vertices, deliberately.
    assert np.all(np.isinf(d[p.mesh.boundary]))


def test_distance_matches_field(disk_planner):
    p = disk_planner
    idx = np.array([5, 100, 2000])
    np.testing.assert_allclose(p.distance((0.1, 0.1), idx),
                               p.distance_field((0.1, 0.1), exact=True)[idx])


def test_coordinates_at_vertices_and_points(disk_planner):
    p = disk_planner
    V = p.mesh.vertices[:50]
    np.testing.assert_allclose(p.coordinates_at(V), p.coordinates[:50], atol=1e-12)
    one = p.coordinates_at((0.1, 0.2))
    assert one.shape == (p.n_coords,) and abs(one.sum() - 1) < 1e-9


def test_outside_and_boundary_targets(disk_planner):
    with pytest.raises(OutsideDomainError, match=r"\(2, 2\) is outside"):
        disk_planner.distance_field((2.0, 2.0))
    with pytest.raises(OutsideDomainError, match="on the boundary"):
        disk_planner.distance_field((-1.0, 0.0))
    with pytest.raises(ParameterError, match="out of range"):
        disk_planner.distance_field(10**9)


def test_save_load_round_trip_bit_for_bit(disk_planner, tmp_path):
    path = disk_planner.save(tmp_path / "m.npz")
    q = divroute.load(path)
    assert np.array_equal(q.coordinates, disk_planner.coordinates)
    assert np.array_equal(q.mesh.vertices, disk_planner.mesh.vertices)
    assert np.array_equal(q.mesh.triangles, disk_planner.mesh.triangles)
    assert np.array_equal(q.partition_points, disk_planner.partition_points)
    for a, b in zip(q.mesh.loop_vertices, disk_planner.mesh.loop_vertices):
        assert np.array_equal(a, b)
    assert q.domain == disk_planner.domain
    np.testing.assert_array_equal(q.distance_field((0.3, 0.2)),
                                  disk_planner.distance_field((0.3, 0.2)))
    # Same model saved twice gives byte-identical files.
    path2 = disk_planner.save(tmp_path / "m2.npz")
    assert path.read_bytes() == path2.read_bytes()
    assert not list(tmp_path.glob("*.part"))


@pytest.fixture(scope="module")
def graph_model(tmp_path_factory):
    path = tmp_path_factory.mktemp("prepared") / "m.npz"
    return divroute.build("holes3", vertices=3000, coords=10, sites=30).save(path)


def test_load_comes_back_prepared(graph_model):
    """load reads on a second thread and prepares there and here; the planner comes back
    with everything the first routes of mesh, descent and graph would build, and those
    routes give what a planner prepared by hand gives."""
    p = divroute.load(graph_model)
    cached = p.mesh.__dict__
    assert {"topology", "locator", "barycentric_gradients"} <= set(cached)
    assert p.peek_engine("descent")._transforms and p.peek_engine("navmesh") is not None
    assert p.timings["prepare"] > 0
    q = divroute.load(graph_model, prepare=False)
    assert "topology" not in q.mesh.__dict__ and q.peek_engine("descent") is None
    a, b = divroute.gallery.points_inside(p.domain, 2, seed=3)
    for method in ("mesh", "descent", "graph"):
        np.testing.assert_array_equal(p.route(a, b, method=method).points,
                                      q.route(a, b, method=method).points)


@pytest.mark.parametrize("methods", [("graph",), ("mesh",), ("descent", "dijkstra"), ()])
def test_prepare_some_methods(graph_model, methods):
    p = divroute.load(graph_model, prepare=False)
    assert p.prepare(methods) == p.timings["prepare"] > 0
    cached = p.mesh.__dict__
    assert {"topology", "locator"} <= set(cached)  # every method's first route needs them
    assert ("barycentric_gradients" in cached) == ("descent" in methods)
    engine = p.peek_engine("descent")
    assert (engine is not None and bool(engine._transforms)) == bool(
        {"mesh", "descent"} & set(methods))
    a, b = divroute.gallery.points_inside(p.domain, 2, seed=4)
    assert p.route(a, b, method="mesh").reached


def test_load_of_a_model_that_fails_while_preparing(graph_model, tmp_path, monkeypatch):
    """What fails on load's second thread, or in prepare, is a corrupt model."""
    from divroute.topology import Topology

    real = Topology.from_triangles

    def broken(cls, V, F):
        if len(F) > 1:  # the model's mesh, not load_kernels' one triangle
            raise ParameterError("triangles must put each edge in at most two triangles")
        return real(V, F)

    monkeypatch.setattr(Topology, "from_triangles", classmethod(broken))
    with pytest.raises(ModelFileError, match=r"corrupt model \(ParameterError while "
                                             r"preparing it: triangles must"):
        divroute.load(graph_model)


def test_load_bad_files(tmp_path, disk_planner):
    with pytest.raises(ModelFileError, match="no such file"):
        divroute.load(tmp_path / "missing.npz")
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(ModelFileError, match="empty"):
        divroute.load(empty)
    good = disk_planner.save(tmp_path / "good.npz")
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    with pytest.raises(ModelFileError, match="unreadable or truncated"):
        divroute.load(trunc)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.arange(3))
    with pytest.raises(ModelFileError, match="not a divroute model"):
        divroute.load(foreign)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(ModelFileError):
        divroute.load(text)
    # A wrong version.
    wrong = tmp_path / "wrong.npz"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(wrong, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "__header__.npy":
                hdr = np.load(good, allow_pickle=False)["__header__"][()]
                h = json.loads(str(hdr))
                h["version"] = 99
                import io

                buf = io.BytesIO()
                np.save(buf, np.array(json.dumps(h)))
                data = buf.getvalue()
            zout.writestr(item, data)
    with pytest.raises(ModelFileError, match="version 99"):
        divroute.load(wrong)
    # A pickled object array is refused, never executed.
    pick = tmp_path / "pickle.npz"
    np.savez(pick, __header__=np.array([{"kind": "model"}], dtype=object))
    with pytest.raises(ModelFileError):
        divroute.load(pick)


def test_bad_build_parameters():
    with pytest.raises(ParameterError, match="at least 3"):
        divroute.build("disk", vertices=2000, coords=2)
    with pytest.raises(ParameterError, match="partition"):
        divroute.build("disk", vertices=2000, partition="nope")
    with pytest.raises(ParameterError, match="basis"):
        divroute.build("disk", vertices=2000, basis="nope")
    with pytest.raises(ParameterError, match="divergence"):
        divroute.build("disk", vertices=2000, divergence="nope")
    with pytest.raises(ParameterError, match="vertices"):
        divroute.build("disk", vertices=10)
    with pytest.raises(ParameterError, match="gallery|valid"):
        divroute.build("nosuchdomain", vertices=2000)
    with pytest.raises(InvalidDomainError):
        divroute.build("POLYGON ((0 0, 1 1, 1 0, 0 1, 0 0))", vertices=2000)


def test_custom_divergence_field(disk_planner):
    f = lambda x: (np.sqrt(x) - 1) ** 2  # noqa: E731 - squared Hellinger distance
    d = disk_planner.distance_field((0.1, 0.0), divergence=f)
    y = disk_planner.target_coordinates((0.1, 0.0))
    # sum y (sqrt(z/y) - 1)^2 = sum z - 2 sum sqrt(yz) + sum y: Hellinger, as both sum to 1.
    ref = naive_distance("hellinger", y, disk_planner.coordinates)
    fin = np.isfinite(ref)
    np.testing.assert_allclose(d[fin], ref[fin], atol=1e-9)


def test_negative_weight_report_matches_independent_count():
    from divroute.laplacian import cotangent_laplacian

    for name in ("office", "holes5"):
        p = divroute.build(name, vertices=8000, coords=20)
        L = cotangent_laplacian(p.mesh.vertices, p.mesh.triangles).tocoo()
        off = L.row < L.col
        negative = int(np.count_nonzero(L.data[off] > 1e-12))  # L_ij = -w_ij
        assert p.mesh.info["negative_cotangent_weights"] == negative
        if p.mesh.info["conforming_delaunay"]:
            assert negative == 0


@pytest.mark.parametrize("p", [
    (1.5, -2.25), [1.5, -2.25], (np.float64(1.5), -2.25), [np.float64(1.5), np.float64(-2.25)],
    np.array([1.5, -2.25]), (1, 2), [np.float32(1.5), 2.0], [1e308, -1e-308],
])
def test_as_point_fast_path_equals_the_plain_conversion(p):
    """The fast path (tuples and lists of floats) gives what numpy's conversion gives: a
    fresh (2,) float64 array, never a view of the caller's data."""
    from divroute._validate import as_point

    got = as_point(p, "start")
    want = np.asarray(p, dtype=np.float64)
    assert got.dtype == np.float64 and got.shape == (2,)
    assert np.array_equal(got, want)
    assert got.base is None and got.flags.owndata  # never a view of the caller's array



_ENDS = [(1.5, -2.25), [1.5, -2.25], (np.float64(1.5), -2.25), np.array([1.5, -2.25]), (1, 2),
         [np.float32(1.5), 2.0], (1e308, 1e308), (-1e308, 1e308), (np.inf, 0.0), (0.0, np.nan),
         np.array([np.nan, 1.0]), np.array([1, 2]), np.array([1.5, 2.5], np.float32), (True, 1.0),
         ("1", 2.0), (1.0,), (1.0, 2.0, 3.0), np.zeros((1, 2)), 10**400, None, (10**400, 0)]


@pytest.mark.parametrize("b", range(len(_ENDS)))
@pytest.mark.parametrize("a", range(len(_ENDS)))
def test_as_ends_equals_as_point_twice(a, b):
    """The route's check of both ends at once (tuples of floats, rows of float64 arrays:
    the fast paths) gives exactly as_point's two points, or its error, start's first."""
    from divroute._validate import as_ends, as_point

    start, goal = _ENDS[a], _ENDS[b]
    try:
        want = np.stack([as_point(start, "start"), as_point(goal, "goal")])
    except divroute.DivrouteError as exc:
        with pytest.raises(type(exc)) as got:
            as_ends(start, goal)
        assert str(got.value) == str(exc)
    else:
        got = as_ends(start, goal)
        assert got.dtype == np.float64 and got.shape == (2, 2) and got.flags.c_contiguous
        np.testing.assert_array_equal(got, want)
        assert got.base is None  # never a view of the caller's arrays


def test_shapely_points_are_points():
    """A shapely Point is an (x, y) point (for both ends at once too); one with a z, or
    empty, is refused like any other wrong shape."""
    import shapely

    from divroute._validate import as_ends, as_point

    np.testing.assert_array_equal(as_point(shapely.Point(1.5, -2), "start"), [1.5, -2.0])
    np.testing.assert_array_equal(as_ends(shapely.Point(1, 2), (3.0, 4.0)), [[1, 2], [3, 4]])
    for bad in (shapely.Point(1, 2, 3), shapely.Point()):
        with pytest.raises(divroute.ParameterError, match="start must be an \\(x, y\\) point"):
            as_point(bad, "start")

_BLAS_CHILD = r"""
import sys
import numpy as np
import divroute
from divroute import _jit

if sys.argv[2] == "unfound":  # the extension module not found: numba imports scipy.linalg
    _jit._load_alone = lambda name: None
p = divroute.load(sys.argv[1])
a, b = divroute.gallery.points_inside(p.domain, 2, seed=3)
P = p.route(a, b, method="mesh").points
during = "scipy.linalg" in sys.modules
left = "scipy.linalg.cython_blas" in sys.modules
import numba
import scipy.linalg
import scipy.linalg.cython_blas as cb


@numba.njit(cache=False)
def dot(x, y):
    return np.dot(x, y)


print(during, left, scipy.linalg.cython_blas is cb, dot(np.ones(3), np.arange(3.0)),
      float(P.sum()))
"""


def test_scipy_linalg_imported_inside_the_blas_check_keeps_its_submodule():
    """An import of scipy.linalg while light_blas_check holds the entry finds it in
    sys.modules, which binds nothing to the package: the context binds it when it closes."""
    import subprocess
    import sys

    code = ("import sys\nfrom divroute import _jit\nwith _jit.light_blas_check():\n"
            "    seeded = 'scipy.linalg.cython_blas' in sys.modules\n"
            "    import scipy.linalg\n"
            "import scipy.linalg.cython_blas as cb\n"
            "print(seeded, scipy.linalg.cython_blas is cb, hasattr(cb, '__pyx_capi__'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["True", "True", "True"]


@pytest.mark.parametrize("how", ["alone", "unfound"])
def test_load_checks_blas_without_scipy_linalg(graph_model, how):
    """numba's first cache load checks for BLAS by importing scipy.linalg.cython_blas, and
    load gives it that module alone (light_blas_check): scipy.linalg is not imported by
    loading and routing, the entry is gone afterwards, a later import of scipy.linalg and
    numba's own BLAS calls work, and the route is the same either way."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _BLAS_CHILD, str(graph_model), how],
                         capture_output=True, text=True, check=True).stdout.split()
    assert out[:4] == (["False", "False", "True", "3.0"] if how == "alone"
                       else ["True", "True", "True", "3.0"])
    p = divroute.load(graph_model)
    a, b = divroute.gallery.points_inside(p.domain, 2, seed=3)
    assert float(out[4]) == float(p.route(a, b, method="mesh").points.sum())


_IMPORTS_CHILD = r"""
import sys
import divroute

p = divroute.load(sys.argv[1])
a, b = divroute.gallery.points_inside(p.domain, 2, seed=3)
for method in ("mesh", "graph", "descent", "optimal"):
    assert p.route(a, b, method=method).reached
heavy = ("scipy.ndimage", "scipy.sparse", "scipy.linalg", "scipy.spatial", "matplotlib")
print(" ".join(name for name in heavy if name in sys.modules) or "none")
"""


def test_load_and_route_import_no_heavy_module(graph_model):
    """A fresh process that loads a model and routes imports none of the modules only a
    build, a map reader or a figure needs (scipy.ndimage alone took 0.16 s of a load)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _IMPORTS_CHILD, str(graph_model)],
                         capture_output=True, text=True, check=True).stdout.split()
    assert out == ["none"]
