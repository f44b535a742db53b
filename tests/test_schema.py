"""Model and routing-table files (divroute.schema): the format, the migration of version 1,
custom divergences saved by name, divergences pickled by name, and table routes that check
their straight legs against the domain."""

from __future__ import annotations

import copy
import io
import json
import pickle
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
import shapely
from _files import rewrite_member

import divroute
from divroute import gallery, schema
from divroute.divergence import NAMES, custom, get_divergence, l2_distance, naive_distance
from divroute.domain import Domain
from divroute.errors import ModelFileError, OutsideDomainError, ParameterError
from divroute.modelfile import load_npz
from divroute.planner import Planner
from divroute.routing import RoutingTable, _greedy_row, load_table, table_from_graph
from divroute.sitegraph import SiteDistances, site_distances

#: Files written by divroute before the format's version 2 (by the code of that time):
#: holes3 at k = 281, n = 6, Hellinger, with a 12-site graph, and its exported table; the
#: disk at k ~ 200, n = 5, "l2", without a graph.
DATA = Path(__file__).parent / "data"


# -- module-level functions: what a custom divergence can be saved with -------------------

def squared_hellinger(x):
    return (np.sqrt(x) - 1.0) ** 2


class NotAFunction:
    def __call__(self, x):
        return -np.log(x)


SQH = custom(squared_hellinger, name="sqh", fstar0=1.0)


def rewrite_header(src: Path, dst: Path, change) -> Path:
    """Copy the model or table ``src`` to ``dst`` with its JSON header passed through
    ``change(dict) -> dict``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "__header__.npy":
                head = json.loads(str(np.load(io.BytesIO(data))[()]))
                buf = io.BytesIO()
                np.save(buf, np.array(json.dumps(change(head))))
                data = buf.getvalue()
            zout.writestr(info.filename, data)
    return dst


@pytest.fixture(scope="module")
def small():
    return divroute.build("holes3", vertices=3000, coords=10, sites=40)


def _inside(domain):
    return domain.to_shapely().buffer(1e-9 * domain.diameter)


# -- the format -------------------------------------------------------------------------------

def test_model_file_members_dtypes_and_header(small, tmp_path):
    path = small.save(tmp_path / "m.npz")
    header, a = load_npz(path, "model", (schema.MODEL_VERSION,))
    assert header["version"] == schema.MODEL_VERSION == 5
    assert header["divergence"] == "kl" and header["graph"]["divergence"] == "kl"
    members = {**schema._MODEL_MEMBERS, **schema._GRAPH_MEMBERS}
    assert set(a) == set(members)
    for name, dtype in members.items():
        assert a[name].dtype == np.dtype(dtype), name
    np.testing.assert_array_equal(a["graph_segment_lengths"], small.partition.segment_lengths)


def test_table_file_members_dtypes_and_domain(small, tmp_path):
    path = small.export_table(tmp_path / "t.npz")
    header, a = load_npz(path, "routing-table", (schema.TABLE_VERSION,))
    assert header["version"] == 3 and header["divergence"] == "kl"
    assert set(a) == set(schema._TABLE_MEMBERS)
    for name, dtype in schema._TABLE_MEMBERS.items():
        assert a[name].dtype == np.dtype(dtype), name
    table = load_table(path)
    assert table.domain == small.domain
    np.testing.assert_array_equal(table.segment_lengths, small.partition.segment_lengths)
    # Equal content, equal bytes: a loaded table saves to the same file.
    assert table.save(tmp_path / "again.npz").read_bytes() == path.read_bytes()


# -- version 2: the catchment is computed on load ---------------------------------------------

def _as_version_2(src: Path, dst: Path) -> Path:
    """A version-3 model rewritten as version 2 wrote it: no catchment members."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename.startswith("graph_catchment_"):
                continue
            data = zin.read(info.filename)
            if info.filename == "__header__.npy":
                head = json.loads(str(np.load(io.BytesIO(data))[()]))
                buf = io.BytesIO()
                np.save(buf, np.array(json.dumps({**head, "version": 2})))
                data = buf.getvalue()
            zout.writestr(info.filename, data)
    return dst


def test_version_2_model_gets_the_catchment_on_its_first_graph_route(small, tmp_path):
    v3 = small.save(tmp_path / "m3.npz")
    v2 = _as_version_2(v3, tmp_path / "m2.npz")
    old, new = divroute.load(v2, prepare=False), divroute.load(v3, prepare=False)
    assert old.graph.catchment is None and new.graph.catchment is not None
    pts = gallery.points_inside(small.domain, 40, seed=5)
    for a, b in zip(pts[0::2], pts[1::2]):
        r2, r3 = old.route(a, b, method="graph"), new.route(a, b, method="graph")
        assert r2.reached and np.array_equal(r2.points, r3.points)
    np.testing.assert_array_equal(old.graph.catchment.site, new.graph.catchment.site)
    np.testing.assert_array_equal(old.graph.catchment.parent, new.graph.catchment.parent)
    # Saved again, it is the version-3 file, byte for byte.
    assert old.save(tmp_path / "again.npz").read_bytes() == v3.read_bytes()


@pytest.mark.parametrize("member, change", [
    ("graph_catchment_site", lambda a: a[:-1]),
    ("graph_catchment_site", lambda a: np.where(a == a.max(), 10**6, a)),
    ("graph_catchment_parent", lambda a: np.where(a == a.max(), -5, a)),
])
def test_a_corrupt_catchment_is_refused(small, tmp_path, member, change):
    path = small.save(tmp_path / "m.npz")
    bad = rewrite_member(path, tmp_path / "bad.npz", member, change)
    with pytest.raises(ModelFileError, match="inconsistent catchment"):
        divroute.load(bad)



@pytest.mark.parametrize("member", ["graph_points", "graph_polylines"])
def test_a_routing_graph_with_values_that_are_not_finite_is_refused(small, tmp_path, member):
    """NaN sites loaded, passed check_greedy and exported a table that load_table refused;
    a graph route blamed the query's own (finite) points."""
    path = small.save(tmp_path / "m.npz")
    bad = rewrite_member(path, tmp_path / "bad.npz", member,
                         lambda a: np.where(np.arange(a.size).reshape(a.shape) == 3, np.nan, a))
    with pytest.raises(ModelFileError, match=f"corrupt routing graph \\({member} holds values "
                                             "that are not finite\\)"):
        divroute.load(bad)


@pytest.mark.parametrize("offset, value", [(6, 0xFF), (8, 0x01), (8, 0x20), (10, 0xFF)])
def test_a_flipped_field_of_the_zip_directory_is_a_model_file_error(small, tmp_path, offset,
                                                                    value):
    """A flipped "version needed", "encrypted" or "patched" flag, or compression method in the
    archive's central directory: zipfile raises NotImplementedError or RuntimeError, which
    escaped as a traceback; now the file is named unreadable, for models and tables."""
    for name, save, load in (("m", small.save, divroute.load),
                             ("t", small.export_table, divroute.load_table)):
        raw = bytearray(save(tmp_path / f"{name}.npz").read_bytes())
        raw[raw.find(b"PK\x01\x02") + offset] ^= value
        bad = tmp_path / f"{name}-bad.npz"
        bad.write_bytes(bytes(raw))
        with pytest.raises(ModelFileError, match=r"bad\.npz: unreadable or truncated "):
            load(bad)

def test_a_catchment_with_a_cycle_routes_by_sight(small, tmp_path):
    from divroute.query import Query
    from divroute.routing import _route_by_sight

    p = divroute.load(small.save(tmp_path / "m.npz"))
    g = p.graph
    a, b = gallery.points_inside(small.domain, 2, seed=3)
    parent = g.catchment.parent.copy()
    ring = np.flatnonzero(parent >= 0)
    parent[ring] = np.roll(ring, 1)  # every tree path now runs in one big circle
    g.catchment = type(g.catchment)(g.catchment.site, parent)
    r = p.route(a, b, method="graph", taut=False)
    q = Query.locate(p.mesh, p.coordinates, np.asarray(a, float), np.asarray(b, float),
                     p.divergence)
    pts, sites, s0, s1 = _route_by_sight(g, p.mesh, q)
    assert r.reached and np.array_equal(r.points, pts) and (r.info["entry_site"],
                                                            r.info["exit_site"]) == (s0, s1)


# -- version 1: read and migrated -------------------------------------------------------------

def test_the_fixtures_are_version_1_files():
    for name, kind in (("model_v1.npz", "model"), ("model_v1_nograph.npz", "model"),
                       ("table_v1.npz", "routing-table")):
        header, _ = load_npz(DATA / name, kind, (1,))
        assert header["version"] == 1


def test_version_1_model_with_a_graph_loads_and_resaves_as_version_5(tmp_path):
    p = divroute.load(DATA / "model_v1.npz")
    assert p.divergence is get_divergence("hellinger") and p.n_coords == 6
    g = p.graph
    assert g.m == 12 and g.divergence is p.divergence
    # Version 1 weighed "l2" site distances equally: the migrated graph keeps its distances.
    assert g.segment_lengths is None
    np.testing.assert_array_equal(g.D, site_distances(g.divergence, g.coords))
    assert p.check_greedy()["ok"]
    out = p.save(tmp_path / "v5.npz")
    header, _ = load_npz(out, "model", (5,))
    assert header["version"] == 5 and header["divergence"] == "hellinger"
    q = divroute.load(out)
    np.testing.assert_array_equal(q.coordinates, p.coordinates)
    np.testing.assert_array_equal(q.graph.D, g.D)
    np.testing.assert_array_equal(q.graph.edges, g.edges)
    assert q.graph.segment_lengths is None  # what was verified, still
    assert q.save(tmp_path / "v2b.npz").read_bytes() == out.read_bytes()


def test_version_1_model_without_a_graph_keeps_its_divergence():
    p = divroute.load(DATA / "model_v1_nograph.npz")
    assert p.divergence is get_divergence("l2") and p.graph is None


def test_version_1_model_with_a_custom_divergence_is_refused(tmp_path):
    # Version 1 wrote "custom" and no function; it used to come back as KL, silently.
    def custom_params(h):
        return {**h, "params": {**h["params"], "divergence": "custom"}}

    bad = rewrite_header(DATA / "model_v1_nograph.npz", tmp_path / "c.npz", custom_params)
    with pytest.raises(ModelFileError, match=r"c\.npz: this version-1 file's model uses a "
                                             r"custom divergence .* did not record"):
        divroute.load(bad)

    def custom_graph(h):
        return {**h, "graph": {**h["graph"], "divergence": "mine"}}

    bad = rewrite_header(DATA / "model_v1.npz", tmp_path / "g.npz", custom_graph)
    with pytest.raises(ModelFileError, match="routing graph uses a custom divergence .'mine'"):
        divroute.load(bad)


def test_version_1_table_routes_between_sites_and_says_it_has_no_domain(tmp_path):
    table = load_table(DATA / "table_v1.npz")
    p = divroute.load(DATA / "model_v1.npz")
    assert table.domain is None and "no domain" in repr(table)
    for t in range(table.m):
        np.testing.assert_array_equal(table.row(t), p.graph.D[t])
    for s in range(table.m):
        for t in range(table.m):
            r = table.route(s, t)
            assert r.reached and r.vertices.tolist() == p.graph.greedy_route(s, t).tolist()
    with pytest.raises(ParameterError, match=r"holds no domain .* export the table again"):
        table.route((1.0, 1.0), 3)
    with pytest.raises(ParameterError, match="export the table again from its model"):
        table.save(tmp_path / "t.npz")
    # Exported again from the (migrated) model, it routes between points.
    again = load_table(p.export_table(tmp_path / "t2.npz"))
    pts = gallery.points_inside(p.domain, 2, seed=1)
    assert again.route(pts[0], pts[1]).reached


def test_unsupported_versions_name_the_versions_read(small, tmp_path):
    model = small.save(tmp_path / "m.npz")
    bad = rewrite_header(model, tmp_path / "v6.npz", lambda h: {**h, "version": 6})
    with pytest.raises(ModelFileError, match=r"version 6 is not supported \(this divroute "
                                             r"reads 1, 2, 3, 4, 5\)"):
        divroute.load(bad)
    table = small.export_table(tmp_path / "t.npz")
    bad = rewrite_header(table, tmp_path / "t4.npz", lambda h: {**h, "version": 4})
    with pytest.raises(ModelFileError, match=r"routing-table file version 4 .*reads 1, 2, 3"):
        load_table(bad)


def test_corrupt_table_members_are_refused(small, tmp_path):
    table = small.export_table(tmp_path / "t.npz")

    def swap(member, change, name):
        return rewrite_member(table, tmp_path / name, member, change)

    cases = [
        ("edges", lambda a: np.where(a == a.max(), 10**6, a), "inconsistent arrays"),
        ("polylines", lambda a: a + 1.0, "does not join its sites"),
        ("polyline_offsets", lambda a: a[::-1], "offsets of polylines"),
        ("indices", lambda a: a[::-1], "adjacency does not match its edges"),
        ("segment_lengths", lambda a: -a, "inconsistent arrays"),
        ("domain_outer", lambda a: a[:2], "corrupt routing table"),
    ]
    for member, change, match in cases:
        with pytest.raises(ModelFileError, match=match):
            load_table(swap(member, change, f"{member}.npz"))


# -- custom divergences, saved by name --------------------------------------------------------

@pytest.mark.parametrize("sites", [None, 30])
def test_custom_divergence_saves_and_loads(tmp_path, sites):
    p = divroute.build("holes3", vertices=2000, coords=8, divergence=SQH, sites=sites)
    path = p.save(tmp_path / "m.npz")
    header, _ = load_npz(path, "model", (schema.MODEL_VERSION,))
    stored = {"function": "test_schema:squared_hellinger", "name": "sqh", "f0": 1.0,
              "fstar0": 1.0}
    assert header["divergence"] == stored
    q = divroute.load(path)
    d = q.divergence
    assert d.f is squared_hellinger and (d.name, d.f0, d.fstar0) == ("sqh", 1.0, 1.0)
    assert d == SQH  # not KL, as version 1 gave
    target = gallery.points_inside(p.domain, 1, seed=2)[0]
    np.testing.assert_array_equal(q.distance_field(target), p.distance_field(target))
    if sites:
        assert header["graph"]["divergence"] == stored
        assert q.graph.divergence is q.divergence  # one object: graph routes accept it
        np.testing.assert_array_equal(q.graph.D, p.graph.D)
        assert q.check_greedy()["ok"]
        table = load_table(q.export_table(tmp_path / "t.npz"))
        assert table.divergence == SQH
        np.testing.assert_array_equal(table.row(3), p.graph.D[3])
    else:
        assert q.graph is None
    assert q.save(tmp_path / "again.npz").read_bytes() == path.read_bytes()


def _local():
    def inner(x):
        return -np.log(x)

    return inner


@pytest.mark.parametrize(("f", "match"), [
    (lambda x: -np.log(x), "is a lambda, which has no importable name"),
    (_local(), "is defined inside another function"),
    (NotAFunction(), "is a NotAFunction, not a plain Python function"),
])
def test_saving_refuses_a_function_without_a_name(small, tmp_path, f, match):
    div = custom(f)
    p = Planner(small.domain, small.mesh, small.partition, small.coordinates,
                params={**small.params, "divergence": "custom"}, divergence=div)
    with pytest.raises(ParameterError, match=f"cannot save the model: .*{match}"):
        p.save(tmp_path / "m.npz")
    p.build_graph(20, divergence="hellinger")
    with pytest.raises(ParameterError, match=match):
        p.save(tmp_path / "m.npz")
    assert list(tmp_path.iterdir()) == []


def test_saving_refuses_a_graph_with_an_unnamed_divergence(small, tmp_path):
    p = Planner(small.domain, small.mesh, small.partition, small.coordinates,
                params=small.params)
    p.build_graph(20, divergence=custom(lambda x: x * np.log(x)))
    with pytest.raises(ParameterError, match="cannot save the routing graph: .*lambda"):
        p.save(tmp_path / "m.npz")
    with pytest.raises(ParameterError, match="cannot save the routing table: .*lambda"):
        p.export_table(tmp_path / "t.npz")
    assert list(tmp_path.iterdir()) == []


def test_params_saying_custom_need_the_function(small):
    with pytest.raises(ParameterError, match="pass its function as divergence="):
        Planner(small.domain, small.mesh, small.partition, small.coordinates,
                params={**small.params, "divergence": "custom"})


@pytest.mark.parametrize(("name", "match"), [
    ("os:system", r"os:system: the name gives a builtin_function_or_method"),
    ("builtins:eval", r"builtins:eval: the name gives a builtin_function_or_method"),
    ("os.path:join", r"os.path:join: the name gives the function posixpath:join"),
    ("test_schema:NotAFunction", "test_schema:NotAFunction: the name gives a type"),
    ("test_schema:SQH", "test_schema:SQH: the name gives a Divergence"),
    ("test_schema:nothing_here", "the name gives nothing"),
    ("no_such_module_xyz:f", "cannot import module 'no_such_module_xyz'"),
    ("os.system", "is not a 'module:qualname' name"),
    ("os:__import__('x')", "is not a 'module:qualname' name"),
    ("json:loads", "json:loads: the divergence function failed on x = 1"),
])
def test_loading_accepts_only_the_named_plain_function(tmp_path, name, match):
    p = divroute.build("disk", vertices=500, coords=5, divergence=SQH)
    path = p.save(tmp_path / "m.npz")

    def change(h):
        return {**h, "divergence": {**h["divergence"], "function": name}}

    bad = rewrite_header(path, tmp_path / "bad.npz", change)
    with pytest.raises(ModelFileError, match=rf"bad\.npz: cannot load the model: .*{match}"):
        divroute.load(bad)


# -- divergences pickle by name ---------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_builtin_divergences_pickle_by_name(name):
    d = get_divergence(name)
    data = pickle.dumps(d)
    assert pickle.loads(data) is d and b"get_divergence" in data and len(data) < 120
    assert copy.deepcopy(d) is d and copy.copy(d) is d


def test_custom_divergences_pickle_by_function_reference():
    back = pickle.loads(pickle.dumps(SQH))
    assert back == SQH and back.f is squared_hellinger and back is not SQH
    y, Z = np.array([0.2, 0.3, 0.5]), np.array([[0.1, 0.6, 0.3], [0.3, 0.3, 0.4]])
    np.testing.assert_array_equal(naive_distance(back, y, Z), naive_distance(SQH, y, Z))
    with pytest.raises((pickle.PicklingError, AttributeError)):  # pickle's own rule
        pickle.dumps(custom(lambda x: -np.log(x)))


def test_a_graph_pickles_with_its_divergence(small):
    g = pickle.loads(pickle.dumps(small.graph))
    assert g.divergence is small.graph.divergence
    np.testing.assert_array_equal(g.D, small.graph.D)


# -- the table: rows, legs, threads -----------------------------------------------------------

@pytest.fixture(scope="module", params=gallery.names())
def gallery_table(request, tmp_path_factory):
    p = divroute.build(request.param, vertices=5000, coords=16, sites=100)
    path = p.export_table(tmp_path_factory.mktemp("tables") / f"{request.param}.npz")
    return p, load_table(path)


def test_table_rows_are_the_verified_rows_bit_for_bit(gallery_table):
    p, table = gallery_table
    for t in range(table.m):
        np.testing.assert_array_equal(table.row(t), p.graph.D[t])


@pytest.mark.parametrize("div", ["rkl", "hellinger", "chi2", "l2", SQH], ids=str)
def test_table_rows_for_every_divergence(small, tmp_path, div):
    g = small.build_graph(40, divergence=div)
    table = table_from_graph(g, small.domain)
    D = np.stack([table.row(t) for t in range(table.m)])
    np.testing.assert_array_equal(D, g.D)
    again = load_table(table.save(tmp_path / "t.npz"))
    np.testing.assert_array_equal(np.stack([again.row(t) for t in range(again.m)]), g.D)
    small.build_graph(40)


def test_table_routes_between_points_stay_inside(gallery_table):
    """The acceptance test: 500 random point pairs (some within 1e-3 of a wall), each path
    inside the domain (1e-9 slack) with exact endpoints, or reached=False with a reason."""
    p, table = gallery_table
    poly = _inside(p.domain)
    rng = np.random.default_rng(11)
    pts = np.concatenate([_near_walls(p.domain, 500, rng),
                          gallery.points_inside(p.domain, 500, seed=rng, margin=1e-3)])
    pts = pts[rng.permutation(len(pts))]
    reached = 0
    for s, t in zip(pts[0::2], pts[1::2]):
        r = table.route(s, t)
        if r.reached:
            reached += 1
            np.testing.assert_array_equal(r.points[0], s)
            np.testing.assert_array_equal(r.points[-1], t)
            assert poly.covers(shapely.LineString(r.points))
            assert abs(r.length - np.linalg.norm(np.diff(r.points, axis=0), axis=1).sum()) \
                <= 1e-9 * r.length
    assert reached == len(pts) // 2  # a point seeing no near site enters another way


def _near_walls(domain, count, rng):
    """Points 1e-4 to 1e-2 of the domain's width inside its boundary (holes included), where
    the nearest site is most often behind a wall."""
    rings = domain.loops
    seg = np.concatenate([np.stack([r, np.roll(r, -1, axis=0)], axis=1) for r in rings])
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    out = []
    while sum(map(len, out)) < count:
        i = rng.choice(len(seg), size=4 * count, p=length / length.sum())
        u = rng.random((4 * count, 1))
        a, b = seg[i, 0], seg[i, 1]
        base = a + u * (b - a)
        normal = (b - a)[:, ::-1] * [-1.0, 1.0] / length[i, None]
        step = domain.width * 10 ** rng.uniform(-4, -2, (4 * count, 1))
        sign = rng.choice([-1.0, 1.0], size=(4 * count, 1))
        cand = base + sign * step * normal
        out.append(cand[domain.contains(cand)])
    return np.concatenate(out)[:count]


def _walled_square():
    """A 10 x 10 room cut by a wall (a hole) from x = 0.5 to 9.5 at y = 4.9..5.1."""
    return Domain([(0, 0), (10, 0), (10, 10), (0, 10)],
                  [[(0.5, 4.9), (9.5, 4.9), (9.5, 5.1), (0.5, 5.1)]])


@pytest.fixture(scope="module")
def walled():
    return divroute.build(_walled_square(), vertices=4000, coords=10)


def test_a_point_enters_through_a_site_it_sees(walled):
    bottom = [(x, y) for x in (2.0, 5.0, 8.0) for y in (1.0, 3.0, 4.7)]
    top = [(x, y) for x in (2.0, 5.0, 8.0) for y in (6.5, 8.5)]
    g = walled.build_graph(np.array(bottom + top, float))
    table = table_from_graph(g, walled.domain)
    start = (5.0, 5.25)  # just above the wall: its nearest site (5, 4.7) is behind it
    nearest = int(np.argmin(np.linalg.norm(g.points - start, axis=1)))
    assert tuple(g.points[nearest]) == (5.0, 4.7)
    r = table.route(start, (5.0, 1.2))
    assert r.reached and r.info["entry_site"] != nearest
    assert tuple(g.points[r.info["entry_site"]]) == (5.0, 6.5)
    assert _inside(walled.domain).covers(shapely.LineString(r.points))
    r = table.route((5.0, 1.2), start)  # and the goal leaves through one it sees
    assert r.reached and tuple(g.points[r.info["exit_site"]]) == (5.0, 6.5)
    assert _inside(walled.domain).covers(shapely.LineString(r.points))


def test_a_point_that_sees_no_site_enters_along_the_shortest_path(walled):
    """A point that sees none of the sites enters along the exact shortest path to its
    nearest site (and the goal leaves along one); one whose nearest sites are all behind
    walls enters through the nearest site it sees, however far down the list."""
    from divroute.baselines.polyanya import Polyanya

    bottom = [(x, y) for x in (1.0, 3.0, 5.0, 7.0, 9.0) for y in (0.5, 2.0, 4.0)]
    g = walled.build_graph(np.array(bottom, float))
    table = table_from_graph(g, walled.domain)
    nearest = int(np.argmin(np.linalg.norm(g.points - (5.0, 8.0), axis=1)))
    leg = Polyanya(walled.domain).route((5.0, 8.0), g.points[nearest]).points
    assert len(leg) > 2  # it bends round the wall: (5, 8) sees no site
    poly = _inside(walled.domain)
    for a, b, key in (((5.0, 8.0), (2.0, 1.0), "entry_site"),
                      ((2.0, 1.0), (5.0, 8.0), "exit_site")):
        r = table.route(a, b)
        assert r.reached and r.info[key] == nearest
        assert poly.covers(shapely.LineString(r.points))
        np.testing.assert_array_equal(r.points[0], a)
        np.testing.assert_array_equal(r.points[-1], b)
        ends = r.points[:len(leg)] if key == "entry_site" else r.points[::-1][:len(leg)]
        np.testing.assert_array_equal(ends, leg)
        t = table.route(a, b, taut=True)
        assert t.reached and t.length <= r.length
    # Only the nearest site is a candidate here, and it lies behind the wall.
    bottom = [(x, y) for x in (2.0, 5.0, 8.0) for y in (1.0, 3.0, 4.7)]
    top = [(x, y) for x in (2.0, 5.0, 8.0) for y in (6.5, 8.5)]
    table = table_from_graph(walled.build_graph(np.array(bottom + top, float)), walled.domain)
    table.CANDIDATES = 1
    assert table.visible_site((5.0, 5.25)) < 0
    r = table.route((5.0, 5.25), (5.0, 1.2))
    assert r.reached and tuple(table.points[r.info["entry_site"]]) == (5.0, 6.5)
    assert len(r.points) > 2 and poly.covers(shapely.LineString(r.points))
    assert np.array_equal(r.points[1], (5.0, 6.5))  # a straight leg to it


@pytest.mark.parametrize(("point", "match"), [
    ((11.0, 5.0), r"start \(11, 5\) is outside the domain"),
    ((5.0, 5.0), r"start \(5, 5\) is outside the domain \(or in a hole\)"),
    ((0.0, 3.0), r"start \(0, 3\) is on the boundary of the domain"),
])
def test_a_point_outside_the_domain_is_refused(walled, point, match):
    pts = [(x, y) for x in (2.0, 5.0, 8.0) for y in (1.0, 3.0, 7.0, 9.0)]
    table = table_from_graph(walled.build_graph(np.array(pts, float)), walled.domain)
    with pytest.raises(OutsideDomainError, match=match):
        table.route(point, 3)


def test_a_stuck_table_route_says_why_and_the_hop_guard_holds(small):
    g = small.graph
    t = 5
    # Drop every edge of one site that leads closer to t: greedy routing gets stuck there.
    s = int(np.argmax(g.D[t]))
    row = g.D[t]
    keep = ~(((g.edges[:, 0] == s) & (row[g.edges[:, 1]] < row[s]))
             | ((g.edges[:, 1] == s) & (row[g.edges[:, 0]] < row[s])))
    from divroute.sitegraph import edge_csr

    E = g.edges[keep]
    indptr, indices, _ = edge_csr(E, g.m)
    table = RoutingTable(g.points, g.coords, indptr, indices, E,
                         [q for q, k in zip(g.polylines, keep) if k], g.divergence,
                         g.augmented[keep], domain=small.domain)
    r = table.route(s, t)
    assert not r.reached and r.info["reason"] == (f"greedy routing is stuck at site {s} on "
                                                  f"the way to site {t}")
    assert r.vertices.tolist() == [s]
    # The kernel's guard: a buffer too short for the route stops it (status 2), never a loop.
    path = g.greedy_route(int(np.argmax(row)), t)
    full = load_table_like(small).route(int(path[0]), t)
    assert full.reached and full.vertices.tolist() == path.tolist()
    buf = np.empty(2, np.int64)
    n, status = _greedy_row(g.indptr, g.indices, row, int(path[0]), t, buf)
    assert (n, status) == (2, 2) and buf.tolist() == path[:2].tolist()


def load_table_like(planner):
    return table_from_graph(planner.graph, planner.domain)


def test_loading_a_table_builds_no_matrix(small, tmp_path, monkeypatch):
    path = small.export_table(tmp_path / "t.npz")

    def forbidden(*args, **kwargs):
        raise AssertionError("the m x m matrix was computed")

    monkeypatch.setattr(SiteDistances, "matrix", forbidden)
    monkeypatch.setattr("divroute.sitegraph.SiteGraph.__post_init__", forbidden)
    table = load_table(path)
    r = table.route(0, 7)
    assert r.reached and r.vertices.tolist() == small.graph.greedy_route(0, 7).tolist()


def test_table_routes_from_threads_match_the_sequential_ones(small, tmp_path):
    table = load_table(small.export_table(tmp_path / "t.npz"))
    pts = gallery.points_inside(small.domain, 400, seed=3, margin=1e-3)
    pairs = list(zip(pts[0::2], pts[1::2]))
    expect = [table.route(s, t) for s, t in pairs]
    got = [None] * len(pairs)

    def work(k):
        for i in range(k, len(pairs), 4):
            got[i] = table.route(*pairs[i])

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for a, b in zip(expect, got):
        assert a.reached == b.reached and np.array_equal(a.points, b.points)


# -- "l2" weighs by the segment lengths, as the mesh methods do -------------------------------

def test_l2_site_distances_use_the_segment_lengths(tmp_path):
    # A 4 x 1 rectangle cut at its corners: segments of lengths 4, 1, 4, 1.
    rect = Domain([(0, 0), (4, 0), (4, 1), (0, 1)])
    p = divroute.build(rect, vertices=2000, coords=4, partition="edges", divergence="l2",
                       sites=20)
    seglen = p.partition.segment_lengths
    assert np.ptp(seglen) > 2
    g = p.graph
    np.testing.assert_array_equal(g.segment_lengths, seglen)
    C = g.coords.astype(np.float64)
    C /= C.sum(axis=1, keepdims=True)
    for t in (0, 7, 19):
        np.testing.assert_allclose(g.D[t], l2_distance(C[t], C, seglen), rtol=1e-9,
                                   atol=1e-15)
        # ... which the mesh methods' distance agrees with, and equal weights do not.
        np.testing.assert_allclose(g.D[t], naive_distance("l2", C[t], C, seglen), rtol=1e-9,
                                   atol=1e-15)
        assert not np.allclose(g.D[t], l2_distance(C[t], C), rtol=1e-3)
    q = divroute.load(p.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(q.graph.segment_lengths, seglen)
    np.testing.assert_array_equal(q.graph.D, g.D)
    table = load_table(p.export_table(tmp_path / "t.npz"))
    np.testing.assert_array_equal(table.row(7), g.D[7])


def test_site_distance_kernel_is_its_plain_twin():
    from divroute.sitegraph import _add_columns, _add_columns_plain

    rng = np.random.default_rng(4)
    TT, w = rng.standard_normal((37, 301)), rng.standard_normal(37)
    a, b = np.full(301, 0.5), np.full(301, 0.5)
    _add_columns(TT, w, a)
    _add_columns_plain(TT, w, b)
    np.testing.assert_array_equal(a, b)  # bit for bit: no reassociation, no fused multiply-add


@pytest.mark.parametrize("div", [*NAMES, SQH], ids=str)
def test_site_distance_rows_against_the_plain_formula(div):
    rng = np.random.default_rng(9)
    C = rng.dirichlet(np.ones(7), size=40).astype(np.float32)
    C[3, 2] = 0.0  # a target and a site with a zero coordinate take the elementwise path
    seglen = rng.uniform(0.5, 2.0, 7)
    sd = SiteDistances(get_divergence(div), C, seglen)
    D = sd.matrix()
    C64 = C.astype(np.float64)
    C64 /= C64.sum(axis=1, keepdims=True)
    for t in range(40):
        np.testing.assert_array_equal(sd.row(t), D[t])
        ref = np.maximum(naive_distance(get_divergence(div), C64[t], C64, seglen), 0.0)
        ref[t] = 0.0
        fin = np.isfinite(ref)
        np.testing.assert_array_equal(np.isfinite(D[t]), fin)
        np.testing.assert_allclose(D[t][fin], ref[fin], rtol=1e-9, atol=1e-13)
    assert np.all(np.diag(D) == 0) and D.min() >= 0


@pytest.mark.parametrize("div", [*NAMES, SQH], ids=str)
@pytest.mark.parametrize("numpy_sums", [True, False], ids=["numpy", "compiled"])
def test_the_site_distance_matrix_is_its_rows_bit_for_bit(div, numpy_sums, monkeypatch):
    """site_distances makes the affine rows all at once (numpy up to NUMPY_SUMS products,
    else one compiled call): the bits of SiteDistances.row, which routing tables use."""
    from divroute import sitegraph

    monkeypatch.setattr(sitegraph, "NUMPY_SUMS", 1 << 40 if numpy_sums else 0)
    rng = np.random.default_rng(21)
    C = rng.dirichlet(np.ones(9), size=60).astype(np.float32)
    C[5, 3] = C[17, 0] = 0.0  # targets with a zero coordinate: the elementwise formula
    C[30] = C[31]  # two equal sites: the refined entries below REFINE_BELOW
    C[40] = C[41] * np.float32(1 + 1e-7)
    C[40] /= C[40].sum()
    seglen = rng.uniform(0.5, 2.0, 9)
    sd = SiteDistances(get_divergence(div), C, seglen)
    D = site_distances(get_divergence(div), C, seglen)
    assert D.tobytes() == sd.matrix().tobytes()
    assert np.all(np.diag(D) == 0) and D.min() >= 0


def test_all_rows_kernel_is_its_plain_twin():
    from divroute.sitegraph import _add_rows, _add_rows_numpy, _add_rows_plain

    rng = np.random.default_rng(5)
    TT, W = rng.standard_normal((23, 97)), rng.standard_normal((11, 23))
    rows = np.array([0, 3, 4, 8, 9, 10, 12, 13, 14, 15, 16])
    outs = [np.full((17, 97), 0.25) for _ in range(3)]
    _add_rows(TT, W, rows, outs[0])
    _add_rows_plain(TT, W, rows, outs[1])
    _add_rows_numpy(TT, W, rows, outs[2])
    assert outs[0].tobytes() == outs[1].tobytes() == outs[2].tobytes()
    assert np.all(outs[0][[1, 2, 5, 6, 7, 11]] == 0.25)  # the other rows untouched


def test_descriptions_that_cannot_be_read_or_written():
    import dataclasses

    from divroute.divergence import describe, from_description

    by_hand = dataclasses.replace(get_divergence("kl"), name="my-kl")
    with pytest.raises(ParameterError, match="assembled by hand"):
        describe(by_hand)
    assert describe(SQH)["function"] == "test_schema:squared_hellinger"
    assert from_description(describe(SQH)) == SQH
    for bad, match in [("custom", "is not one of kl, rkl"), (["kl"], "neither a name nor"),
                       ({"function": "test_schema:squared_hellinger"}, "neither a name nor"),
                       ({**describe(SQH), "f0": "1"}, "bad name, f0 or fstar0")]:
        with pytest.raises(ParameterError, match=match):
            from_description(bad)


def test_a_model_header_without_its_divergence_is_corrupt(small, tmp_path):
    path = small.save(tmp_path / "m.npz")
    bad = rewrite_header(path, tmp_path / "bad.npz",
                         lambda h: {k: v for k, v in h.items() if k != "divergence"})
    with pytest.raises(ModelFileError, match=r"corrupt model header \(no divergence\)"):
        divroute.load(bad)
    assert small.graph is not None
    bad = rewrite_header(path, tmp_path / "bad-graph.npz", lambda h: {
        **h, "graph": {k: v for k, v in h["graph"].items() if k != "divergence"}})
    with pytest.raises(ModelFileError, match="the routing graph names no divergence"):
        divroute.load(bad)


def test_a_point_on_a_site_and_the_table_helpers(small):
    table = table_from_graph(small.graph, small.domain)
    site = small.graph.points[4]
    r = table.route(site, 9)  # a zero-length entry leg: the point is its site
    assert r.reached and r.info["entry_site"] == 4 and len(r.points) == len(
        table.path_points(r.vertices))
    a = int(small.graph.edges[0, 0])
    b = int(small.graph.edges[0, 1])
    np.testing.assert_array_equal(table.edge_polyline(a, b), small.graph.edge_polyline(a, b))
    np.testing.assert_array_equal(table.edge_polyline(b, a), small.graph.edge_polyline(b, a))
    far = int(np.setdiff1d(np.arange(table.m), [a, *table.neighbours(a)])[0])
    with pytest.raises(ParameterError, match=f"sites {a} and {far} are not joined"):
        table.edge_polyline(a, far)
    g = small.graph
    with pytest.raises(ParameterError, match="inconsistent points, coordinates, edges"):
        RoutingTable(g.points, g.coords[:-1], g.indptr, g.indices, g.edges, g.polylines,
                     g.divergence)


@pytest.mark.parametrize("member", ["vertices", "mesh_loops", "domain_outer"])
def test_non_finite_geometry_in_a_model_is_refused(small, tmp_path, member):
    path = small.save(tmp_path / "m.npz")

    def poison(a):
        a = a.copy()
        a.flat[1] = np.nan
        return a

    bad = rewrite_member(path, tmp_path / "bad.npz", member, poison)
    with pytest.raises(ModelFileError, match=f"{member} holds values that are not finite"):
        divroute.load(bad)


@pytest.mark.parametrize("member, value", [("coordinates", np.nan), ("coordinates", np.inf),
                                           ("vertices", np.nan)])
def test_non_finite_coordinates_or_vertices_are_a_corrupt_model(small, tmp_path, member,
                                                                 value):
    """A hand-tampered file with NaN in its coordinates loaded and routed without a word."""
    path = small.save(tmp_path / "m.npz")

    def spoil(a):
        a = a.copy()
        a.flat[len(a.flat) // 2] = value
        return a

    bad = rewrite_member(path, tmp_path / "bad.npz", member, spoil)
    with pytest.raises(ModelFileError, match=rf"corrupt model \({member} hold(s)? values "
                                             r"that are not finite\)"):
        divroute.load(bad)
