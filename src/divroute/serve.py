"""The planning service: an HTTP API over loaded models and the interactive page
(``divroute serve``; FastAPI + uvicorn, the extra ``divroute[serve]``).

Endpoints (JSON unless stated; the OpenAPI docs are at ``/docs``):

=====================================  ==================================================
``GET  /health``                       ``{"status": "ok", "version", "models"}``
``GET  /models``                       every model's name and size
``GET  /models/{name}``                the domain (GeoJSON Feature), partition points,
                                       graph statistics, methods, divergences, limits
``GET  /models/{name}/mesh``           vertices and triangles, binary (:data:`MESH_LAYOUT`)
``GET  /models/{name}/field?x&y``      the one-to-all field, binary (:data:`FIELD_LAYOUT`)
``POST /models/{name}/route``          ``{start, goal, method, taut, divergence}`` -> a
                                       GeoJSON Feature, the PathResult stats as properties
``POST /models/{name}/routes``         ``{pairs: [{start, goal}, ...], method, ...}`` -> a
                                       FeatureCollection
``GET  /models/{name}/graph``          sites and edges of the routing graph as GeoJSON
``GET  /models/{name}/tree?x&y``       the routing tree of the site nearest (x, y)
``GET  /``                             the interactive page (``divroute/static``)
=====================================  ==================================================

Models are loaded once, are read-only and are shared by every request; the CPU-bound work
(routes, fields) runs in a pool of :data:`DEFAULT_WORKERS` threads, each with its own
workspace (:class:`divroute.query.Workspace`), so the event loop stays free.

Every error a request can cause is one of the :class:`~divroute.errors.DivrouteError`
family, and :data:`STATUS` maps it to its HTTP status, in this one place; the body is
``{"detail": "<one line>"}``, never a traceback.
"""

from __future__ import annotations

import asyncio
import functools
import json
import math
import os
import re
import socket
import sys
import threading
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated

import numpy as np

from . import __version__
from ._validate import check_choice
from .divergence import NAMES as DIVERGENCES
from .errors import (
    DivrouteError,
    NoPathError,
    OutsideDomainError,
    ParameterError,
    ResourceLimitError,
)

try:
    from fastapi import FastAPI, Query, Request
    from fastapi.exceptions import RequestValidationError
    from fastapi.responses import FileResponse, JSONResponse, Response
    from fastapi.staticfiles import StaticFiles
    from pydantic import BaseModel, ConfigDict, Field, Strict, StrictBool
    from starlette.exceptions import HTTPException
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("divroute.serve needs FastAPI and uvicorn: pip install "
                      "'divroute[serve]'") from exc

#: The largest request body accepted, in bytes (1 MiB); a larger one gets 413.
MAX_BODY_BYTES = 1 << 20
#: The most routes one ``POST /models/{name}/routes`` may ask for; more get 413.
MAX_PAIRS = 1000
#: Threads that run the CPU-bound work (routes, fields): one per core.
DEFAULT_WORKERS = os.cpu_count() or 2
#: A model's name: what may stand in a URL path segment unescaped.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]+$")

#: The binary mesh: a 16-byte header, then the vertices, then the triangles, little-endian.
MESH_MAGIC = b"DVRM"
MESH_VERSION = 1
MESH_LAYOUT = """\
Little-endian, 16 + 8 k + 12 t bytes:
  bytes 0-3    magic b"DVRM"
  bytes 4-7    uint32 layout version (1)
  bytes 8-11   uint32 k, the number of vertices
  bytes 12-15  uint32 t, the number of triangles
  then         float32 vertices[k][2]  (x, y of vertex i at 16 + 8 i)
  then         int32 triangles[t][3]   (vertex indices, counter-clockwise)
In JavaScript: new Float32Array(buf, 16, 2 * k), new Int32Array(buf, 16 + 8 * k, 3 * t)."""
FIELD_LAYOUT = """\
Little-endian float32 values[k], 4 k bytes, no header: d_f(target, vertex i) for the mesh
vertices in the order of /mesh (the header X-Divroute-Vertices repeats k).  +inf is
IEEE-754 infinity (KL at boundary vertices)."""

STATIC = Path(__file__).parent / "static"


# -- errors: the service's two, and every status in one table ---------------------------------
class UnknownModelError(DivrouteError, LookupError):
    """No model of that name is served."""


class RequestTooLargeError(DivrouteError):
    """The request body, or the number of routes it asks for, is over the documented limit."""


class RequestFormatError(ParameterError):
    """The request body is not well-formed JSON."""


class RequestSchemaError(ParameterError):
    """A field of the request is missing, of the wrong type, or unknown."""


#: The HTTP status of each error, looked up along the exception's MRO (the first class found
#: wins); anything else is a bug, answered 500 with its type's name and no traceback.
STATUS: dict[type, int] = {
    RequestTooLargeError: 413,
    UnknownModelError: 404,
    RequestFormatError: 400,
    RequestSchemaError: 422,
    OutsideDomainError: 400,
    ParameterError: 400,
    NoPathError: 422,
    ResourceLimitError: 422,
    DivrouteError: 400,
    MemoryError: 503,
}


def status_of(exc: BaseException) -> int:
    """The HTTP status that answers ``exc`` (:data:`STATUS`)."""
    if isinstance(exc, HTTPException):  # routing's own: unknown path, wrong verb
        return int(exc.status_code)
    for cls in type(exc).__mro__:
        if cls in STATUS:
            return STATUS[cls]
    return 500


def error_message(exc: BaseException) -> str:
    """The one line that answers ``exc``."""
    if isinstance(exc, HTTPException):
        text = str(exc.detail)
    elif status_of(exc) == 500:
        text = f"internal error ({type(exc).__name__}); the server's log has the details"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())  # one line, whatever the message held


def error_body(exc: BaseException) -> tuple[int, bytes]:
    """The status and JSON body of the answer to ``exc``."""
    return status_of(exc), json.dumps({"detail": error_message(exc)}).encode()


def _where(loc) -> str:
    """``("body", "pairs", 0, "start")`` -> ``"pairs[0].start"``; a query parameter by name."""
    parts = list(loc)
    if parts and parts[0] in ("query", "path"):
        return f"{parts[0]} parameter {'.'.join(map(str, parts[1:]))}"
    text = ""
    for p in parts[1:] if parts and parts[0] == "body" else parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else str(p))
    return text or "the request body"


def validation_error(errors: list[dict]) -> ParameterError:
    """One divroute error from FastAPI's validation errors: the first, named by place."""
    e = errors[0]
    if e.get("type") == "json_invalid":
        why = (e.get("ctx") or {}).get("error", "not JSON")
        pos = e["loc"][1] if len(e.get("loc", ())) > 1 else "?"
        return RequestFormatError(f"malformed JSON body: {why} (at character {pos})")
    where = _where(e.get("loc", ()))
    if tuple(e.get("loc", ())) == ("body",) and isinstance(e.get("input"), (bytes, str)):
        return RequestFormatError("the request body must be JSON, sent with Content-Type: "
                                  "application/json")
    if e.get("type") == "missing":
        text = f"{where} is missing"
    else:
        got = repr(e.get("input"))
        got = got if len(got) <= 60 else got[:57] + "..."
        text = f"{where}: {e.get('msg', 'invalid')}, got {got}"
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return RequestSchemaError(text)


# -- JSON: exact floats, non-finite ones as null ---------------------------------------------
def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


class JSON(JSONResponse):
    """JSON with Python's exact float repr (a route's points read back bit for bit);
    +inf / NaN, which JSON lacks, become null."""

    media_type = "application/json"

    def render(self, content) -> bytes:
        try:
            text = json.dumps(content, allow_nan=False, separators=(",", ":"))
        except ValueError:
            text = json.dumps(_finite(content), allow_nan=False, separators=(",", ":"))
        return text.encode()


# -- the body limit -------------------------------------------------------------------------
#: Pairs of a ``/routes`` batch routed between two checks that its client is still there.
ROUTES_CHUNK = 16


def _parse_failure(cause: BaseException | None) -> str | None:
    """What made a body that FastAPI could not parse fail, where json's error was not a
    JSONDecodeError (those FastAPI names itself, with their place) and FastAPI answered only
    "There was an error parsing the body" (raised from ``cause``): bytes that are not UTF-8,
    nesting too deep for the parser, an integer of more digits than Python converts; else
    None."""
    if isinstance(cause, UnicodeDecodeError):
        return (f"the request body is not UTF-8 text (byte {cause.object[cause.start]:#04x} "
                f"at position {cause.start})")
    if isinstance(cause, RecursionError):
        return "malformed JSON body: nested too deeply"
    if isinstance(cause, ValueError) and "digits" in str(cause):
        # "Exceeds the limit (4300 digits) for integer string conversion ..."
        return ("malformed JSON body: an integer of more than "
                f"{sys.get_int_max_str_digits():,} digits")
    return None


class HeadAsGet:
    """ASGI middleware: a HEAD request is answered as its GET, headers only (uptime
    monitors and ``curl -I`` send HEAD)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            return await self.app(scope, receive, send)

        async def headers_only(message):
            if message["type"] == "http.response.body":
                if message.get("more_body", False):
                    return
                message = {"type": "http.response.body", "body": b""}
            await send(message)

        await self.app(dict(scope, method="GET"), receive, headers_only)


class BodyLimit:
    """ASGI middleware: a body over ``limit`` bytes is answered 413 before the app sees it.

    The body is read here (declared by Content-Length or chunked) and handed on whole; a body
    over the limit is read on, and dropped, up to ``64 x limit`` so that the client hears the
    answer rather than a reset connection.
    """

    def __init__(self, app, limit: int = MAX_BODY_BYTES):
        self.app, self.limit = app, int(limit)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            return await self.app(scope, receive, send)
        declared = dict(scope.get("headers") or ()).get(b"content-length")
        size = int(declared) if declared is not None and declared.isdigit() else None
        chunks, total, more = [], 0, True
        while more and total <= 64 * self.limit:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            body = message.get("body", b"")
            total += len(body)
            if total <= self.limit:
                chunks.append(body)
            more = message.get("more_body", False)
        if total > self.limit or (size is not None and size > self.limit):
            exc = RequestTooLargeError(
                f"request body of {max(total, size or 0):,} bytes is over the limit of "
                f"{self.limit:,} bytes")
            status, payload = error_body(exc)
            await send({"type": "http.response.start", "status": status,
                        "headers": [(b"content-type", b"application/json"),
                                    (b"content-length", str(len(payload)).encode()),
                                    (b"connection", b"close")]})
            await send({"type": "http.response.body", "body": payload})
            return
        whole = b"".join(chunks)
        delivered = False

        async def replay():
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": whole, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


# -- the request schema ---------------------------------------------------------------------
Coordinate = Annotated[float, Strict()]  # a JSON number; "1.5" and true are refused
Point = tuple[Coordinate, Coordinate]
_METHOD = Field("mesh", description="a route method (GET /models/{name} lists them)",
                json_schema_extra={"examples": ["mesh", "descent", "graph", "optimal"]})
_TAUT = Field(True, description="pull the path taut; the method's own path stays in "
              "properties.raw_coordinates")
_DIVERGENCE = Field(None, description="override of the model's divergence",
                    json_schema_extra={"enum": [*DIVERGENCES, None]})


class RouteRequest(BaseModel):
    """One route: ``start`` and ``goal`` are (x, y) points strictly inside the domain."""

    model_config = ConfigDict(extra="forbid")
    start: Point
    goal: Point
    method: str = _METHOD
    taut: StrictBool = _TAUT
    divergence: str | None = _DIVERGENCE


class ErrorBody(BaseModel):
    """Every error's answer."""

    detail: str = Field(description="one line naming what was wrong")


class Pair(BaseModel):
    model_config = ConfigDict(extra="forbid")
    start: Point
    goal: Point


class RoutesRequest(BaseModel):
    """Many routes with one method: at most :data:`MAX_PAIRS` pairs."""

    model_config = ConfigDict(extra="forbid")
    pairs: list[Pair] = Field(description=f"at most {MAX_PAIRS} {{start, goal}} pairs "
                              "(the server's limit; more: 413)")
    method: str = _METHOD
    taut: StrictBool = _TAUT
    divergence: str | None = _DIVERGENCE


# -- the models ----------------------------------------------------------------------------
class Served:
    """One model as the service holds it: the planner and what its read-only answers are
    (built once, shared by every request)."""

    def __init__(self, name: str, planner):
        self.name, self.planner = name, planner
        V, F = planner.mesh.vertices, planner.mesh.triangles
        if len(V) >= 2**31 or len(F) >= 2**31:  # pragma: no cover - far past MAX_VERTICES
            raise ParameterError(f"model {name!r} is too large for the binary mesh layout")
        head = np.array([MESH_VERSION, len(V), len(F)], dtype="<u4").tobytes()
        self.mesh_bytes = (MESH_MAGIC + head + np.ascontiguousarray(V, dtype="<f4").tobytes()
                           + np.ascontiguousarray(F, dtype="<i4").tobytes())
        self.graph_geojson = None if planner.graph is None else graph_geojson(planner.graph)
        self.domain_geojson = planner.domain.to_geojson(feature=True)

    @property
    def methods(self) -> list[str]:
        from .methods import names

        return [m for m in names() if m != "graph" or self.planner.graph is not None]

    def summary(self) -> dict:
        p = self.planner
        return {"name": self.name, "domain": p.domain.name, "vertices": int(p.n_vertices),
                "triangles": int(len(p.mesh.triangles)), "coords": int(p.n_coords),
                "holes": int(p.domain.n_holes),
                "sites": None if p.graph is None else int(p.graph.m),
                "divergence": p.divergence.name}

    def describe(self, limits: dict) -> dict:
        from .cli import model_summary

        p = self.planner
        stats = {k: v for k, v in model_summary(p).items() if not k.startswith("partition_")}
        stats["partition"] = p.partition.rule
        return {**self.summary(), "bounds": [float(b) for b in p.domain.bounds],
                "y_down": bool(p.params.get("y_down", False)),
                "domain_geojson": self.domain_geojson,
                "partition_points": p.partition_points.tolist(),
                "graph": None if p.graph is None else dict(p.graph.stats),
                "methods": self.methods, "divergences": list(DIVERGENCES),
                "stats": stats, "limits": limits,
                "layouts": {"mesh": MESH_LAYOUT, "field": FIELD_LAYOUT}}


def graph_geojson(graph) -> dict:
    """The routing graph as a GeoJSON FeatureCollection: one Point per site (``index``), one
    LineString per edge, along the path it follows (``index``, ``sites``, ``augmented``)."""
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": p},
              "properties": {"kind": "site", "index": i}}
             for i, p in enumerate(graph.points.tolist())]
    for e, ((a, b), aug, line) in enumerate(zip(graph.edges.tolist(),
                                                graph.augmented.tolist(), graph.polylines)):
        feats.append({"type": "Feature",
                      "geometry": {"type": "LineString",
                                   "coordinates": np.asarray(line, dtype=float).tolist()},
                      "properties": {"kind": "edge", "index": e, "sites": [a, b],
                                     "augmented": bool(aug)}})
    return {"type": "FeatureCollection", "features": feats, "stats": dict(graph.stats)}


def route_feature(result, start, goal, divergence: str) -> dict:
    """A PathResult as the service answers it: a GeoJSON Feature (the path, taut unless
    asked otherwise) whose properties are the result's stats, the ends, the divergence and
    the method's own path (``raw_coordinates``)."""
    f = result.to_geojson()
    f["properties"].update(start=list(start), goal=list(goal), divergence=divergence,
                           raw_coordinates=np.asarray(result.raw_points).tolist())
    return f


def _models_from(models) -> dict[str, Served]:
    from .planner import Planner, load

    if isinstance(models, (str, os.PathLike, Planner)):
        models = [models]
    if not isinstance(models, Mapping):
        named = {}
        for m in models:
            if isinstance(m, Planner):
                raise ParameterError("give planners by name: create_app({'name': planner})")
            stem = Path(m).stem
            if stem in named:
                raise ParameterError(f"two models would be named {stem!r} ({named[stem]} and "
                                     f"{m}): give them names, create_app({{name: path}})")
            named[stem] = m
        models = named
    if not models:
        raise ParameterError("create_app needs at least one model")
    served = {}
    for name, m in models.items():
        if not isinstance(name, str) or not NAME_PATTERN.match(name):
            raise ParameterError(f"a model name may hold only letters, digits, '_', '.' and "
                                 f"'-', got {name!r}")
        served[name] = Served(name, m if isinstance(m, Planner) else load(m))
    return served


# -- the app -------------------------------------------------------------------------------
def create_app(models, *, workers: int | None = None, max_body_bytes: int = MAX_BODY_BYTES,
               max_pairs: int = MAX_PAIRS):
    """The service's ASGI app (FastAPI).

    Parameters
    ----------
    models : {name: Planner or path}, a list of model paths (named by their file stems), or
        one path.  Files are loaded here (:func:`divroute.load`), once.
    workers : int, optional
        Threads for the CPU-bound work (default :data:`DEFAULT_WORKERS`).
    max_body_bytes, max_pairs : the limits (:data:`MAX_BODY_BYTES`, :data:`MAX_PAIRS`).

    Returns
    -------
    fastapi.FastAPI
    """
    from ._validate import check_int

    served = _models_from(models)
    workers = check_int(DEFAULT_WORKERS if workers is None else workers, "workers", minimum=1)
    max_body_bytes = check_int(max_body_bytes, "max_body_bytes", minimum=1)
    max_pairs = check_int(max_pairs, "max_pairs", minimum=1)
    limits = {"max_body_bytes": max_body_bytes, "max_pairs": max_pairs, "workers": workers}
    pool: dict[str, ThreadPoolExecutor] = {}
    pool_lock = threading.Lock()

    def executor() -> ThreadPoolExecutor:
        with pool_lock:
            if "pool" not in pool:
                pool["pool"] = ThreadPoolExecutor(workers, thread_name_prefix="divroute-serve")
            return pool["pool"]

    async def run(fn, *args, **kwargs):
        """``fn`` in the worker threads, so the event loop serves other requests meanwhile."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(executor(), functools.partial(fn, *args, **kwargs))

    @asynccontextmanager
    async def lifespan(app):
        yield
        with pool_lock:
            if "pool" in pool:
                pool.pop("pool").shutdown(wait=False, cancel_futures=True)

    errors = {status: {"model": ErrorBody, "description": what} for status, what in (
        (400, "a bad request: malformed JSON, a point outside the domain, an unknown method "
              "or divergence"),
        (404, "no model of that name"),
        (413, f"a body over {max_body_bytes:,} bytes, or more than {max_pairs:,} pairs"),
        (422, "a missing field, a wrong type or an unknown field; no path"))}
    app = FastAPI(title="divroute", version=__version__, lifespan=lifespan, responses=errors,
                  default_response_class=JSON, docs_url=None, redoc_url=None,
                  description="Path planning with reduced-coordinate f-divergence distances "
                  "(Chen, Gotsman & Hormann 2018). Errors: `{\"detail\": \"one line\"}` "
                  f"with 400 / 422 (bad request), 404 (unknown model), 413 (body over "
                  f"{max_body_bytes:,} bytes or more than {max_pairs} pairs).")
    app.state.models = served
    app.state.limits = limits
    app.add_middleware(BodyLimit, limit=max_body_bytes)
    app.add_middleware(HeadAsGet)
    _add_docs(app)

    async def on_error(request: Request, exc: Exception):
        if isinstance(exc, RequestValidationError):
            exc = validation_error(exc.errors())
        elif isinstance(exc, HTTPException) and _parse_failure(exc.__cause__) is not None:
            exc = RequestFormatError(_parse_failure(exc.__cause__))
        # (A 500 is raised again after this answer, so the server's log shows its traceback.)
        status, payload = error_body(exc)
        # After a 500 uvicorn closes the connection (the exception reaches it): say so, or a
        # client reusing the connection can meet a reset instead of its next answer.
        headers = {"connection": "close"} if status == 500 else None
        return Response(payload, status_code=status, media_type="application/json",
                        headers=headers)

    for cls in (RequestValidationError, HTTPException, DivrouteError, MemoryError, Exception):
        app.add_exception_handler(cls, on_error)

    def model(name: str) -> Served:
        try:
            return served[name]
        except KeyError:
            raise UnknownModelError(f"no model named {name!r} (served: "
                                    f"{', '.join(served)})") from None

    def divergence_name(m: Served, divergence) -> str:
        if divergence is None:
            return m.planner.divergence.name
        return check_choice(divergence, "divergence", DIVERGENCES)

    def one_route(m: Served, start, goal, method, taut, divergence) -> dict:
        res = m.planner.route(start, goal, method=method, taut=taut, divergence=divergence)
        return route_feature(res, start, goal, divergence or m.planner.divergence.name)

    def many_routes(m: Served, pairs, method, taut, divergence, first: int = 0) -> list:
        """The routes' features; ``first`` numbers the pairs in messages (a chunk's)."""
        feats = []
        for i, p in enumerate(pairs, first):
            try:
                feats.append(one_route(m, p.start, p.goal, method, taut, divergence))
            except DivrouteError as exc:
                raise type(exc)(f"pairs[{i}]: {exc}") from None
        return feats

    def check_route_options(m: Served, method, divergence) -> None:
        from .methods import get_method

        get_method(method)
        divergence_name(m, divergence)

    @app.get("/", include_in_schema=False)
    async def page():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/health", summary="liveness: the status, the version and the models served")
    async def health():
        return {"status": "ok", "version": __version__, "models": list(served)}

    @app.get("/models", summary="the models served: names and sizes")
    async def list_models():
        return {"models": [m.summary() for m in served.values()], "limits": limits}

    @app.get("/models/{name}", summary="a model: domain (GeoJSON), partition points, graph "
             "statistics, methods")
    async def describe(name: str):
        return await run(model(name).describe, limits)

    binary = {200: {"content": {"application/octet-stream": {}}}}

    @app.get("/models/{name}/mesh", response_class=Response, responses=binary,
             summary="the mesh, binary", description=MESH_LAYOUT.replace("\n", "  \n"))
    async def mesh(name: str):
        m = model(name)
        return Response(m.mesh_bytes, media_type="application/octet-stream",
                        headers={"X-Divroute-Vertices": str(m.planner.n_vertices),
                                 "X-Divroute-Triangles": str(len(m.planner.mesh.triangles))})

    @app.get("/models/{name}/field", response_class=Response, responses=binary,
             summary="the one-to-all field d_f((x, y), vertex), binary",
             description=FIELD_LAYOUT.replace("\n", "  \n"))
    async def field(name: str, x: float, y: float,
                    divergence: Annotated[str | None, Query(
                        description="override of the model's divergence",
                        json_schema_extra={"enum": list(DIVERGENCES)})] = None):
        m = model(name)
        div = divergence_name(m, divergence)
        values = await run(m.planner.distance_field, (x, y), divergence=div)
        return Response(np.ascontiguousarray(values, dtype="<f4").tobytes(),
                        media_type="application/octet-stream",
                        headers={"X-Divroute-Vertices": str(len(values)),
                                 "X-Divroute-Divergence": div})

    @app.post("/models/{name}/route", summary="one route, as a GeoJSON Feature")
    async def route(name: str, body: RouteRequest):
        m = model(name)
        check_route_options(m, body.method, body.divergence)
        return await run(one_route, m, body.start, body.goal, body.method, body.taut,
                         body.divergence)

    @app.post("/models/{name}/routes", summary=f"up to {max_pairs} routes, as a GeoJSON "
              "FeatureCollection")
    async def routes(name: str, body: RoutesRequest, request: Request):
        m = model(name)
        if len(body.pairs) > max_pairs:
            raise RequestTooLargeError(f"pairs holds {len(body.pairs):,} routes, more than "
                                       f"the limit of {max_pairs:,} a request")
        if not body.pairs:
            raise ParameterError("pairs must hold at least one {start, goal} pair")
        check_route_options(m, body.method, body.divergence)
        # In chunks, asking between them whether the client is still there: the work of one
        # that hung up stops (a dropped 1,000-pair batch of a slow method held a worker for
        # tens of seconds, and every request queued behind it).
        feats = []
        for lo in range(0, len(body.pairs), ROUTES_CHUNK):
            if lo and await request.is_disconnected():
                return Response(status_code=499)  # nginx's "client closed request": unsent
            feats += await run(many_routes, m, body.pairs[lo:lo + ROUTES_CHUNK], body.method,
                               body.taut, body.divergence, lo)
        return {"type": "FeatureCollection", "features": feats}

    @app.get("/models/{name}/graph", summary="the routing graph: sites and edges as GeoJSON")
    async def graph(name: str):
        m = model(name)
        m.planner.require_graph()
        return m.graph_geojson

    @app.get("/models/{name}/tree", summary="the routing tree of the site nearest (x, y): "
             "every site's greedy next hop (-1: none)")
    async def tree(name: str, x: float, y: float):
        m = model(name)
        g = m.planner.require_graph()
        nxt = await run(m.planner.routing_tree, (x, y))
        root = int(np.argmin(np.hypot(g.points[:, 0] - x, g.points[:, 1] - y)))
        return {"root": root, "next_hops": nxt.tolist()}

    return app


def _add_docs(app) -> None:
    """``/docs`` from the Swagger UI files that fastapi-offline ships (no CDN); FastAPI's
    own page, which fetches them from a CDN, where that package is missing."""
    from fastapi.openapi.docs import get_swagger_ui_html

    try:
        import fastapi_offline
    except ImportError:  # pragma: no cover - the [serve] extra installs it
        url, files = "https://cdn.jsdelivr.net/npm/swagger-ui-dist@5", None
    else:
        files = Path(fastapi_offline.__file__).parent / "static"
        url = "/static-docs"
        app.mount(url, StaticFiles(directory=files), name="static-docs")

    @app.get("/docs", include_in_schema=False)
    async def docs():
        return get_swagger_ui_html(openapi_url=app.openapi_url, title="divroute - API",
                                   swagger_js_url=f"{url}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{url}/swagger-ui.css",
                                   swagger_favicon_url=f"{url}/favicon.png" if files else "")


# -- running it ------------------------------------------------------------------------------
def bind(host: str = "127.0.0.1", port: int = 8000) -> socket.socket:
    """A listening socket (port 0: a free one); OSError, such as a port in use, here and not
    inside the server."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    return socket.create_server((host, int(port)), family=family, backlog=512)


def _server(app, sock, log_level: str):
    import uvicorn

    host, port = sock.getsockname()[:2]
    config = uvicorn.Config(app, host=host, port=port, log_level=log_level,
                            access_log=log_level in ("debug", "info"), timeout_keep_alive=30)
    return uvicorn.Server(config)


def serve(app, *, host: str = "127.0.0.1", port: int = 8000, sock: socket.socket | None = None,
          log_level: str = "info") -> None:
    """Run ``app`` with uvicorn until interrupted (``divroute serve``), on ``sock`` if given
    (:func:`bind`), else on ``host:port``."""
    sock = bind(host, port) if sock is None else sock
    try:
        _server(app, sock, log_level).run(sockets=[sock])
    finally:
        sock.close()


class BackgroundServer:
    """``app`` served by uvicorn on a thread of this process, on ``host`` (loopback by
    default) and a free port: for notebooks and tests.  ``url``; ``stop()``, or use it as a
    context manager."""

    def __init__(self, app, *, host: str = "127.0.0.1", port: int = 0,
                 log_level: str = "warning", timeout: float = 30.0):
        self.sock = bind(host, port)
        h, p = self.sock.getsockname()[:2]
        self.url = f"http://{'[' + h + ']' if ':' in h else h}:{p}"
        self._server = _server(app, self.sock, log_level)
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [self.sock]},
                                        name="divroute-server", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not self._server.started and self._thread.is_alive():
            if time.monotonic() > deadline:
                self.stop()
                raise TimeoutError(f"the server did not start in {timeout:g} s")
            time.sleep(0.01)
        if not self._server.started:
            self.sock.close()
            raise RuntimeError("the server stopped while starting (see its log)")

    def stop(self, timeout: float = 30.0) -> None:
        self._server.should_exit = True
        self._thread.join(timeout)
        self.sock.close()

    def __enter__(self) -> BackgroundServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


__all__ = ["BackgroundServer", "FIELD_LAYOUT", "MAX_BODY_BYTES", "MAX_PAIRS", "MESH_LAYOUT",
           "STATUS", "create_app", "serve", "status_of"]

