"""The planning service (divroute.serve): every endpoint against the in-process planner, every
bad request with its status and message, and a bounded load test on loopback.

The server is real: uvicorn on 127.0.0.1, on a free port, on a thread of this process
(:class:`divroute.serve.BackgroundServer`), stopped by the fixture; the clients are httpx.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import shapely

import divroute
from divroute import gallery
from divroute.errors import ParameterError
from divroute.methods import names

pytest.importorskip("fastapi", reason="the [serve] extra is not installed")
httpx = pytest.importorskip("httpx", reason="the [test] extra is not installed")

from divroute import serve  # noqa: E402 - after the skip


def timed(key: str) -> bool:
    """The stats that differ between two runs of one query: the clocks."""
    return key.endswith("seconds")


@pytest.fixture(scope="module")
def model_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve") / "office.npz"
    divroute.build("office", vertices=5000, sites=60).save(path)
    return path


@pytest.fixture(scope="module")
def planner(model_path):
    """The in-process reference: the same file, loaded apart from the server's copy."""
    return divroute.load(model_path)


@pytest.fixture(scope="module")
def models(model_path):
    """What the servers serve: the office (with a routing graph) and a disk without one."""
    disk = divroute.build("disk", vertices=2000, coords=8)
    disk.save(model_path.with_name("disk.npz"))
    return {"office": model_path, "disk": model_path.with_name("disk.npz")}


@pytest.fixture(scope="module")
def app(models):
    return serve.create_app(models)


@pytest.fixture(scope="module")
def server(app):
    with serve.BackgroundServer(app) as srv:
        yield srv


@pytest.fixture(scope="module")
def client(server):
    with httpx.Client(base_url=server.url, timeout=60) as c:
        yield c


def points(planner, count, seed):
    return [tuple(p) for p in gallery.points_inside(planner.domain, count, seed=seed).tolist()]


def expected_feature(planner, start, goal, method="mesh", taut=True, divergence=None):
    r = planner.route(start, goal, method=method, taut=taut, divergence=divergence)
    return {"coordinates": r.points.tolist(), "raw": r.raw_points.tolist(),
            "stats": {k: v for k, v in r.stats().items() if not timed(k)}}


def assert_same_route(feature, expected):
    assert feature["type"] == "Feature" and feature["geometry"]["type"] == "LineString"
    assert feature["geometry"]["coordinates"] == expected["coordinates"]
    props = feature["properties"]
    assert props["raw_coordinates"] == expected["raw"]
    assert {k: props[k] for k in expected["stats"]} == expected["stats"]
    assert props["seconds"] >= 0


def check_error(resp, status, words):
    """A bad request's answer: the status, one line naming what was wrong, no traceback."""
    assert resp.status_code == status, resp.text
    assert resp.headers["content-type"].startswith("application/json")
    detail = resp.json()["detail"]
    assert isinstance(detail, str) and "\n" not in detail and "Traceback" not in resp.text
    for w in words:
        assert w in detail, detail
    return detail


# -- endpoints -------------------------------------------------------------------------------
def test_health_and_models(client, planner):
    assert client.get("/health").json() == {"status": "ok", "version": divroute.__version__,
                                            "models": ["office", "disk"]}
    got = client.get("/models").json()
    office = got["models"][0]
    assert office == {"name": "office", "domain": "office", "vertices": planner.n_vertices,
                      "triangles": len(planner.mesh.triangles), "coords": planner.n_coords,
                      "holes": 5, "sites": planner.graph.m, "divergence": "kl"}
    assert got["models"][1]["sites"] is None
    assert got["limits"]["max_pairs"] == serve.MAX_PAIRS
    assert got["limits"]["max_body_bytes"] == serve.MAX_BODY_BYTES


def test_model_description(client, planner):
    d = client.get("/models/office").json()
    assert d["domain_geojson"] == planner.domain.to_geojson(feature=True)
    assert d["domain_geojson"]["geometry"]["type"] == "Polygon"
    assert np.array_equal(d["partition_points"], planner.partition_points)
    assert d["graph"]["m"] == planner.graph.m
    assert d["graph"]["delaunay_edges"] == planner.graph.stats["delaunay_edges"]
    assert d["methods"] == list(names())
    assert d["bounds"] == list(planner.domain.bounds)
    assert d["stats"]["vertices"] == planner.n_vertices and d["y_down"] is False
    assert d["layouts"]["mesh"] == serve.MESH_LAYOUT
    disk = client.get("/models/disk").json()
    assert disk["graph"] is None and "graph" not in disk["methods"]


def test_mesh_reads_back_equal_to_the_planners_mesh(client, planner):
    resp = client.get("/models/office/mesh")
    assert resp.status_code == 200
    assert resp.headers["content-type"] == "application/octet-stream"
    buf = resp.content
    k, t = len(planner.mesh.vertices), len(planner.mesh.triangles)
    assert buf[:4] == b"DVRM"
    assert np.frombuffer(buf, "<u4", 3, 4).tolist() == [1, k, t]
    assert len(buf) == 16 + 8 * k + 12 * t
    V = np.frombuffer(buf, "<f4", 2 * k, 16).reshape(k, 2)
    F = np.frombuffer(buf, "<i4", 3 * t, 16 + 8 * k).reshape(t, 3)
    assert np.array_equal(V, planner.mesh.vertices.astype(np.float32))
    assert np.array_equal(F, planner.mesh.triangles)
    assert int(resp.headers["x-divroute-vertices"]) == k


@pytest.mark.parametrize("divergence", [None, "hellinger", "chi2"])
def test_field_reads_back_equal_to_distance_field(client, planner, divergence):
    (x, y), = points(planner, 1, seed=5)
    params = {"x": x, "y": y} | ({"divergence": divergence} if divergence else {})
    resp = client.get("/models/office/field", params=params)
    assert resp.status_code == 200, resp.text
    got = np.frombuffer(resp.content, "<f4")
    want = planner.distance_field((x, y), divergence=divergence).astype(np.float32)
    assert got.shape == (planner.n_vertices,)
    assert np.array_equal(got, want)  # +inf at the boundary vertices (KL) included
    assert resp.headers["x-divroute-divergence"] == (divergence or "kl")
    # The layout is (x, y) in that order: the target's own vertex is the minimum.
    near = int(np.argmin(np.hypot(*(planner.mesh.vertices - (x, y)).T)))
    assert got[near] <= np.partition(got, 3)[3]


@pytest.mark.parametrize("method", names())
def test_route_equals_the_in_process_route(client, planner, method):
    a, b = points(planner, 2, seed=11)
    # (The routing graph answers only for the divergence it was built with.)
    other = None if method == "graph" else "hellinger"
    for taut, divergence in ((True, None), (False, other)):
        resp = client.post("/models/office/route", json={
            "start": a, "goal": b, "method": method, "taut": taut, "divergence": divergence})
        assert resp.status_code == 200, resp.text
        f = resp.json()
        assert_same_route(f, expected_feature(planner, a, b, method, taut, divergence))
        props = f["properties"]
        assert props["method"] == method and props["reached"] is True
        assert props["start"] == list(a) and props["goal"] == list(b)
        assert props["divergence"] == (divergence or "kl")


def test_routes_answers_many_pairs_in_order(client, planner):
    pts = points(planner, 12, seed=21)
    pairs = [{"start": pts[2 * i], "goal": pts[2 * i + 1]} for i in range(6)]
    resp = client.post("/models/office/routes", json={"pairs": pairs, "method": "graph"})
    assert resp.status_code == 200, resp.text
    fc = resp.json()
    assert fc["type"] == "FeatureCollection" and len(fc["features"]) == 6
    for f, p in zip(fc["features"], pairs):
        assert_same_route(f, expected_feature(planner, p["start"], p["goal"], "graph"))


def test_graph_as_geojson(client, planner):
    g = planner.graph
    fc = client.get("/models/office/graph").json()
    sites = [f for f in fc["features"] if f["properties"]["kind"] == "site"]
    edges = [f for f in fc["features"] if f["properties"]["kind"] == "edge"]
    assert np.array_equal([f["geometry"]["coordinates"] for f in sites], g.points)
    assert [f["properties"]["sites"] for f in edges] == g.edges.tolist()
    assert [f["properties"]["augmented"] for f in edges] == g.augmented.tolist()
    for f, line in zip(edges, g.polylines):
        assert np.array_equal(f["geometry"]["coordinates"], line)
    assert fc["stats"]["m"] == g.m


def test_routing_tree(client, planner):
    (x, y), = points(planner, 1, seed=3)
    got = client.get("/models/office/tree", params={"x": x, "y": y}).json()
    assert got["next_hops"] == planner.routing_tree((x, y)).tolist()
    assert got["next_hops"][got["root"]] == -1
    assert got["root"] == int(np.argmin(np.hypot(*(planner.graph.points - (x, y)).T)))


def test_page_docs_and_static_files_are_served_without_a_cdn(client):
    page = client.get("/")
    assert page.status_code == 200 and "<canvas" in page.text
    for name in ("app.js", "style.css"):
        resp = client.get(f"/static/{name}")
        assert resp.status_code == 200 and len(resp.text) > 500
        assert "http://" not in resp.text and "https://" not in resp.text  # offline
    assert "http://" not in page.text and "https://" not in page.text
    docs = client.get("/docs")
    assert docs.status_code == 200 and "cdn." not in docs.text
    assert client.get("/static-docs/swagger-ui-bundle.js").status_code == 200
    spec = client.get("/openapi.json").json()
    assert set(spec["paths"]) >= {"/health", "/models", "/models/{name}", "/models/{name}/mesh",
                                  "/models/{name}/field", "/models/{name}/route",
                                  "/models/{name}/routes", "/models/{name}/graph",
                                  "/models/{name}/tree"}


# -- bad requests ----------------------------------------------------------------------------
def _boundary_and_hole(planner):
    outer = planner.domain.outer
    on_boundary = ((outer[0] + outer[1]) / 2).tolist()
    hole = shapely.Polygon(planner.domain.holes[0]).representative_point()
    return on_boundary, [hole.x, hole.y]


GOOD = {"start": [1.0, 1.0], "goal": [17.0, 9.0]}


def bad_requests(planner):
    """(what, request kwargs, status, words the message holds)."""
    edge, hole = _boundary_and_hole(planner)
    route = "/models/office/route"
    jsonct = {"content-type": "application/json"}
    return [
        ("malformed JSON", dict(method="POST", url=route, content=b'{"start": [1, 1',
                                headers=jsonct), 400, ["malformed JSON"]),
        ("not JSON", dict(method="POST", url=route, content=b"start=1,1",
                          headers={"content-type": "text/plain"}), 400, ["must be JSON"]),
        ("a string coordinate", dict(method="POST", url=route,
                                     json={**GOOD, "start": ["1", 1]}), 422, ["start[0]"]),
        ("a bool coordinate", dict(method="POST", url=route,
                                   json={**GOOD, "goal": [True, 1]}), 422, ["goal[0]"]),
        ("three coordinates", dict(method="POST", url=route,
                                   json={**GOOD, "goal": [1, 2, 3]}), 422, ["goal"]),
        ("no goal", dict(method="POST", url=route, json={"start": [1, 1]}), 422,
         ["goal is missing"]),
        ("two wrong fields", dict(method="POST", url=route, json={"start": "a", "goal": "b"}),
         422, ["start: ", "got 'a' (and 1 more problem)"]),
        ("an unknown field", dict(method="POST", url=route, json={**GOOD, "metod": "mesh"}),
         422, ["metod"]),
        ("taut not a bool", dict(method="POST", url=route, json={**GOOD, "taut": "yes"}),
         422, ["taut"]),
        ("not an object", dict(method="POST", url=route, json=[1, 2]), 422,
         ["the request body"]),
        ("goal outside", dict(method="POST", url=route, json={**GOOD, "goal": [30, 5]}),
         400, ["goal (30, 5) is outside the domain"]),
        ("start on the boundary", dict(method="POST", url=route, json={**GOOD, "start": edge}),
         400, ["start", "on the boundary"]),
        ("start in a hole", dict(method="POST", url=route, json={**GOOD, "start": hole}),
         400, ["start", "outside"]),
        ("a NaN", dict(method="POST", url=route, content=b'{"start": [NaN, 1], "goal": [17, 9]}',
                       headers=jsonct), 400, ["start", "not a finite point"]),
        ("unknown method", dict(method="POST", url=route, json={**GOOD, "method": "teleport"}),
         400, ["method must be one of", "teleport"]),
        ("unknown divergence", dict(method="POST", url=route,
                                    json={**GOOD, "divergence": "tv"}),
         400, ["divergence must be one of", "'tv'"]),
        ("graph method without a graph", dict(method="POST", url="/models/disk/route",
                                              json={"start": [0.1, 0.1], "goal": [-0.3, 0.2],
                                                    "method": "graph"}),
         400, ["no routing graph"]),
        ("field: x not a number", dict(method="GET", url="/models/office/field",
                                       params={"x": "abc", "y": 2}), 422, ["query parameter x"]),
        ("field: no y", dict(method="GET", url="/models/office/field", params={"x": 2}), 422,
         ["query parameter y is missing"]),
        ("field: outside", dict(method="GET", url="/models/office/field",
                                params={"x": -1, "y": 2}), 400, ["outside the domain"]),
        ("field: unknown divergence", dict(method="GET", url="/models/office/field",
                                           params={"x": 1, "y": 1, "divergence": "js"}),
         400, ["divergence must be one of"]),
        ("tree: no graph", dict(method="GET", url="/models/disk/tree", params={"x": 0, "y": 0}),
         400, ["no routing graph"]),
        ("graph: no graph", dict(method="GET", url="/models/disk/graph"), 400,
         ["no routing graph"]),
        ("routes: no pairs", dict(method="POST", url="/models/office/routes",
                                  json={"pairs": []}), 400, ["at least one"]),
        ("routes: a pair outside", dict(method="POST", url="/models/office/routes", json={
            "pairs": [GOOD, GOOD, GOOD, {**GOOD, "goal": [25, 25]}]}), 400,
         ["pairs[3]: goal (25, 25) is outside"]),
        ("routes: a bad pair", dict(method="POST", url="/models/office/routes", json={
            "pairs": [GOOD, {"start": [1, 1]}]}), 422, ["pairs[1].goal is missing"]),
        ("too many pairs", dict(method="POST", url="/models/office/routes",
                                json={"pairs": [GOOD] * (serve.MAX_PAIRS + 1)}), 413,
         [f"{serve.MAX_PAIRS + 1:,} routes", f"limit of {serve.MAX_PAIRS:,}"]),
        ("a body over the limit", dict(method="POST", url=route, headers=jsonct,
                                       content=b" " * (serve.MAX_BODY_BYTES + 1) + b"{}"),
         413, [f"limit of {serve.MAX_BODY_BYTES:,} bytes"]),
        ("a chunked body over the limit",
         dict(method="POST", url=route, headers=jsonct,
              content=iter([b"{" + b" " * serve.MAX_BODY_BYTES, b"}"])),
         413, [f"limit of {serve.MAX_BODY_BYTES:,} bytes"]),
        ("an integer of 5000 digits", dict(method="POST", url=route, headers=jsonct,
                                           content=b'{"start": [' + b"9" * 5000 + b', 1], '
                                                   b'"goal": [17, 9]}'),
         400, ["malformed JSON body: an integer of more than", "digits"]),
        ("bytes that are not UTF-8", dict(method="POST", url=route, headers=jsonct,
                                          content=b'{"start": [1, 1], "goal": [17, 9], '
                                                  b'"method": "\xff\xfe"}'),
         400, ["not UTF-8 text (byte 0xff at position"]),
        ("nested 100,000 deep", dict(method="POST", url=route, headers=jsonct,
                                     content=b"[" * 100_000 + b"]" * 100_000),
         400, ["malformed JSON body: nested too deeply"]),
        ("unknown path", dict(method="GET", url="/nowhere"), 404, ["Not Found"]),
        ("wrong verb", dict(method="DELETE", url="/models/office"), 405, ["Method Not Allowed"]),
    ] + [
        (f"unknown model: {verb} {path}", dict(method=verb, url=f"/models/atlantis{path}",
                                              params={"x": 1, "y": 1}, json=body), 404,
         ["no model named 'atlantis'", "office, disk"])
        for verb, path, body in [("GET", "", None), ("GET", "/mesh", None),
                                 ("GET", "/field", None), ("GET", "/graph", None),
                                 ("GET", "/tree", None), ("POST", "/route", GOOD),
                                 ("POST", "/routes", {"pairs": [GOOD]})]
    ]


def test_bad_requests_get_their_status_and_a_one_line_message(client, planner):
    cases = bad_requests(planner)
    for what, req, status, words in cases:
        resp = client.request(**req)
        assert resp.status_code == status, f"{what}: {resp.status_code} {resp.text[:300]}"
        check_error(resp, status, words)
    assert client.get("/health").status_code == 200


def test_head_is_answered_as_get_without_a_body(client):
    """Uptime monitors and curl -I send HEAD: the GET's status and headers, no body; HEAD of
    a POST-only path is refused as GET is."""
    for url in ("/health", "/", "/models", "/models/office", "/models/office/mesh"):
        get, head = client.get(url), client.head(url)
        assert head.status_code == get.status_code == 200, url
        assert head.content == b"" and head.headers["content-type"] == \
            get.headers["content-type"]
        assert head.headers.get("content-length") == get.headers.get("content-length")
    assert client.head("/models/office/route").status_code == 405
    assert client.head("/models/atlantis").status_code == 404


def test_json_is_exact_and_has_no_nan():
    body = serve.JSON({"x": 0.1 + 0.2, "inf": float("inf"), "v": [1.5, float("nan")]}).body
    assert body == b'{"x":0.30000000000000004,"inf":null,"v":[1.5,null]}'
    assert json.loads(body)["x"] == 0.1 + 0.2


def test_status_table_is_the_one_mapping():
    from divroute.errors import NoPathError, OutsideDomainError, ResourceLimitError

    assert serve.status_of(OutsideDomainError("x")) == 400
    assert serve.status_of(ParameterError("x")) == 400
    assert serve.status_of(NoPathError("x")) == 422
    assert serve.status_of(ResourceLimitError("x")) == 422  # before MemoryError's 503
    assert serve.status_of(MemoryError()) == 503
    assert serve.status_of(serve.UnknownModelError("x")) == 404
    assert serve.status_of(serve.RequestTooLargeError("x")) == 413
    assert serve.status_of(KeyError("x")) == 500


def test_a_bug_is_a_500_without_traceback_and_the_server_lives_on(client, app, monkeypatch):
    served = app.state.models["office"].planner

    def broken(*args, **kwargs):
        raise RuntimeError("secret internals\nline two")

    monkeypatch.setattr(served, "route", broken)
    resp = client.post("/models/office/route", json=GOOD)
    detail = check_error(resp, 500, ["internal error (RuntimeError)"])
    assert "secret" not in detail
    # The server drops the connection after a 500: the answer says so, so the client opens
    # a new one for the next request (without it, a reset under load, seen in CI).
    assert resp.headers["connection"] == "close"
    monkeypatch.undo()
    assert client.post("/models/office/route", json=GOOD).status_code == 200


def test_create_app_checks_its_arguments(model_path, planner):
    with pytest.raises(ParameterError, match="two models would be named 'office'"):
        serve.create_app([model_path, model_path])
    with pytest.raises(ParameterError, match="model name"):
        serve.create_app({"my model": planner})
    with pytest.raises(ParameterError, match="by name"):
        serve.create_app([planner])
    with pytest.raises(ParameterError, match="at least one"):
        serve.create_app({})
    with pytest.raises(ParameterError, match="workers"):
        serve.create_app({"office": planner}, workers=0)
    app = serve.create_app(model_path)  # one path, named by its stem
    assert list(app.state.models) == ["office"]


# -- the command line ----------------------------------------------------------------------
def test_serve_command_refuses_in_one_line(model_path, tmp_path, capsys):
    from divroute import cli

    assert cli.main(["serve", str(tmp_path / "missing.npz")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("divroute: error: ") and err.count("\n") == 1
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert cli.main(["serve", str(model_path), "--port", str(port), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("divroute: error: ") and "in use" in err and err.count("\n") == 1
    assert cli.main(["serve", str(model_path), "--port", "70000"]) == 1
    assert "--port must be between 0 and 65535" in capsys.readouterr().err
    assert cli.main(["demo", "--port", "9000"]) == 2  # before any build
    assert "only with --serve" in capsys.readouterr().err


def test_serve_command_runs_a_real_server_until_interrupted(model_path):
    with subprocess.Popen([sys.executable, "-m", "divroute.cli", "serve", str(model_path),
                           "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          text=True) as proc:
        code, out = _serve_until_interrupted(proc, "office")
    assert code == 0 and "stopped" in out


def test_demo_serve_serves_the_demos_model(tmp_path, monkeypatch, capsys):
    """``demo --serve`` hands the planner it built to the server, named "model"; the server
    is the real one, run here on a thread instead of until Ctrl-C."""
    from divroute import cli

    answers = {}

    def serve_briefly(app, *, sock, log_level):
        sock.close()  # the port the command bound and printed; served here on another one
        with serve.BackgroundServer(app) as srv:
            answers["models"] = httpx.get(srv.url + "/health", timeout=30).json()["models"]
            answers["route"] = httpx.post(srv.url + "/models/model/route", json=GOOD,
                                          timeout=30).json()

    monkeypatch.setattr(serve, "serve", serve_briefly)
    assert cli.main(["demo", "--vertices", "2000", "--sites", "20", "--quiet",
                     "--out", str(tmp_path / "demo"), "--serve", "--port", "0"]) == 0
    out = capsys.readouterr().out
    assert "serving model at http://127.0.0.1:" in out and "stopped" in out
    assert answers["models"] == ["model"] and answers["route"]["properties"]["reached"]
    assert (tmp_path / "demo" / "model.npz").exists()


def _serve_until_interrupted(proc, name):
    """Read the URL that ``divroute serve`` prints, route once on model ``name``, stop it
    with Ctrl-C; the exit code and the rest of its output."""
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("serving "):
                url = line.split(" at ")[1].split("/ ")[0]
        assert url is not None and url.startswith("http://127.0.0.1:"), proc.stderr.read()
        assert httpx.get(url + "/health", timeout=30).json()["models"] == [name]
        r = httpx.post(f"{url}/models/{name}/route", json=GOOD, timeout=30)
        assert r.status_code == 200 and r.json()["properties"]["reached"]
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:  # pragma: no cover - reported by the caller
            proc.kill()
            code = None
    return code, proc.stdout.read()


# -- the load test -------------------------------------------------------------------------
CLIENTS = 8
REQUESTS = 250
LOAD_SECONDS = 120  # the whole loop stops by then, whatever is left


def _load_mix(planner):
    """The requests the clients draw from, each with its expected answer (computed here, in
    process): ("route", body, expected), ("routes", body, [expected]), ("field", params,
    bytes) and ("bad", request, (status, words))."""
    pts = points(planner, 40, seed=99)
    methods = ["mesh", "descent", "graph", "astar", "optimal", "dijkstra"]
    mix = []
    for i in range(18):
        a, b, m = pts[2 * i], pts[2 * i + 1], methods[i % len(methods)]
        taut = i % 3 != 0
        div = "hellinger" if i % 4 == 1 and m != "graph" else None
        body = {"start": a, "goal": b, "method": m, "taut": taut, "divergence": div}
        mix.append(("route", body, expected_feature(planner, a, b, m, taut, div)))
    pairs = [{"start": pts[36], "goal": pts[37]}, {"start": pts[38], "goal": pts[39]}]
    mix.append(("routes", {"pairs": pairs, "method": "mesh"},
                [expected_feature(planner, p["start"], p["goal"]) for p in pairs]))
    for i in range(5):
        x, y = pts[i]
        div = "chi2" if i == 2 else None
        mix.append(("field", {"x": x, "y": y} | ({"divergence": div} if div else {}),
                    planner.distance_field((x, y), divergence=div).astype("<f4").tobytes()))
    for _, req, status, words in bad_requests(planner):
        if "chunked" not in _:  # an iterator is spent after one use
            mix.append(("bad", req, (status, words)))
    return mix


def _check(kind, resp, want) -> str | None:
    """None when ``resp`` is the expected answer, else what is wrong."""
    try:
        if kind == "bad":
            status, words = want
            detail = resp.json()["detail"]
            ok = (resp.status_code == status and all(w in detail for w in words)
                  and "\n" not in detail)
            return None if ok else f"{resp.status_code} {detail!r}, expected {status}"
        if resp.status_code != 200:
            return f"{resp.status_code} {resp.text[:200]}"
        if kind == "field":
            return None if resp.content == want else "field differs"
        got = resp.json()
        feats, wants = (got["features"], want) if kind == "routes" else ([got], [want])
        assert len(feats) == len(wants)
        for f, w in zip(feats, wants):
            assert_same_route(f, w)
        return None
    except (AssertionError, KeyError, ValueError, json.JSONDecodeError) as exc:
        return f"{kind}: {type(exc).__name__} {exc}"[:300]


@pytest.mark.slow
def test_load_8_clients_x_250_mixed_requests(models, planner):
    mix = _load_mix(planner)
    kinds = np.array([k for k, _, _ in mix])
    # Draw: 55 % single routes, 10 % batches, 15 % fields, 20 % bad requests.
    weights = np.select([kinds == "route", kinds == "routes", kinds == "field"],
                        [0.55, 0.10, 0.15], 0.20)
    for k in ("route", "routes", "field", "bad"):
        weights[kinds == k] /= (kinds == k).sum()
    weights /= weights.sum()
    app = serve.create_app(models)  # fresh, cold copies of the models
    results: dict[int, dict] = {}
    errors: list = []
    barrier = threading.Barrier(CLIENTS)
    with serve.BackgroundServer(app) as srv:
        deadline = time.monotonic() + LOAD_SECONDS

        def client(c):
            rng = np.random.default_rng(c)
            tally = {"sent": 0, "wrong": [], "5xx": 0, "by_kind": {}}
            try:
                with httpx.Client(base_url=srv.url, timeout=60) as http:
                    barrier.wait(timeout=60)
                    for i in rng.choice(len(mix), REQUESTS, p=weights):
                        if time.monotonic() > deadline:
                            break
                        kind, req, want = mix[i]
                        if kind == "route":
                            resp = http.post("/models/office/route", json=req)
                        elif kind == "routes":
                            resp = http.post("/models/office/routes", json=req)
                        elif kind == "field":
                            resp = http.get("/models/office/field", params=req)
                        else:
                            resp = http.request(**req)
                        tally["sent"] += 1
                        tally["by_kind"][kind] = tally["by_kind"].get(kind, 0) + 1
                        tally["5xx"] += resp.status_code >= 500
                        wrong = _check(kind, resp, want)
                        if wrong:
                            tally["wrong"].append(wrong)
            except Exception as exc:  # noqa: BLE001 - reported below
                errors.append(exc)
            results[c] = tally

        t0 = time.monotonic()
        threads = [threading.Thread(target=client, args=(c,)) for c in range(CLIENTS)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(timeout=LOAD_SECONDS + 60)
        elapsed = time.monotonic() - t0
        assert not errors, errors[:3]
        assert all(not th.is_alive() for th in threads)
        sent = sum(r["sent"] for r in results.values())
        assert sent == CLIENTS * REQUESTS, f"{sent} requests in {elapsed:.0f} s (deadline)"
        assert sum(r["5xx"] for r in results.values()) == 0
        wrong = [w for r in results.values() for w in r["wrong"]]
        assert not wrong, f"{len(wrong)} wrong answers, e.g. {wrong[:3]}"
        kinds_sent = {k for r in results.values() for k in r["by_kind"]}
        assert kinds_sent == {"route", "routes", "field", "bad"}
        health = httpx.get(srv.url + "/health", timeout=30)
        assert health.status_code == 200 and health.json()["status"] == "ok"
        print(f"load: {sent} requests from {CLIENTS} clients in {elapsed:.1f} s "
              f"({sent / elapsed:.0f}/s)")


def test_a_batch_whose_client_hung_up_stops_between_chunks(models, monkeypatch):
    """A /routes batch is routed in chunks of ROUTES_CHUNK pairs, asking between them
    whether the client is still there: the work of one that hung up stops, so the requests
    queued behind it (one worker here) are answered in a chunk's time, not the batch's."""
    from divroute.planner import Planner

    real, calls = Planner.route, []

    def slow(self, *args, **kwargs):
        calls.append(1)
        time.sleep(0.02)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Planner, "route", slow)
    pairs = 400  # 8 s of routes, run to its end
    body = json.dumps({"pairs": [GOOD] * pairs}).encode()
    with serve.BackgroundServer(serve.create_app(models, workers=1)) as srv:
        host, port = srv.url.rsplit("//", 1)[1].rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=10) as sock:
            sock.sendall(b"POST /models/office/routes HTTP/1.1\r\nHost: test\r\n"
                         b"Content-Type: application/json\r\n"
                         b"Content-Length: %d\r\n\r\n" % len(body) + body)
            deadline = time.monotonic() + 10
            while not calls and time.monotonic() < deadline:  # the batch has begun
                time.sleep(0.01)
        time.sleep(0.1)
        t0 = time.perf_counter()
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            r = c.post("/models/office/route", json=GOOD)
        waited = time.perf_counter() - t0
    assert r.status_code == 200 and r.json()["properties"]["reached"]
    assert waited < 3.0, waited
    assert 0 < len(calls) < pairs / 2
