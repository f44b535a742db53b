"""The model and routing-table files: members, dtypes, header, versions, checks on read and
the migration of older versions (the ``.npz`` container itself is :mod:`divroute.modelfile`).

Both files are ``.npz`` archives of plain arrays (never pickles) plus a JSON ``__header__``
``{"kind", "version", ...}``, written atomically and byte-for-byte reproducibly: every member
is cast to the dtype listed here, so equal content gives equal bytes.  Members are stored
(not deflated), each one's array data at a multiple of 64 bytes of the file, so that a
read uses the arrays where they lie in the bytes read (:func:`divroute.modelfile.load_npz`);
files written before deflated their integer members and aligned nothing, which changes no
member and no version: they read as before.

Model file (kind ``"model"``), version 5
----------------------------------------
Header: ``params`` (the build parameters), ``domain_name``, ``partition_rule``,
``mesh_info``, ``divroute_version``, ``divergence`` (the planner's divergence, see below) and,
with a routing graph, ``graph = {"divergence", "stats"}``.  Members:

==========================  ============  =============================================
member                      dtype         content
==========================  ============  =============================================
domain_outer                float64       (h, 2) outer ring
domain_holes                float64       (sum h_i, 2) holes, concatenated
domain_hole_offsets         int64         (holes + 1,) where each hole starts
vertices                    float64       (k, 2) mesh vertices
triangles                   int64         (t, 3)
loop_vertices / _offsets    int64         boundary vertices of each loop, concatenated
loop_arclength              float64       their arclength positions
mesh_loops / _offsets       float64/int64 the polylines that were meshed
partition_loop              int64         (s,) loop of each partition point (s segments)
partition_arclength         float64       (s,)
partition_points            float64       (s, 2)
partition_loop_lengths      float64       (loops,)
partition_coordinate        int64         (s,) coordinate of each segment, or (0,) when
                                          segment j is coordinate j (s = n)
coordinates                 float64       (k, n) reduced coordinates
graph_points                float64       (m, 2) sites            (with a graph)
graph_coords                float32       (m, n) their coordinates
graph_edges                 int64         (e, 2)
graph_augmented             bool          (e,)
graph_polylines / _offsets  float64/int64 edge polylines, concatenated
graph_vertices              int64         (m,) mesh vertex of each site, or (0,)
graph_segment_lengths       float64       (n,) the segment lengths the graph's distances
                                          weigh "l2" by, or (0,) for equal weights
graph_catchment_site        int64         (k,) the site each mesh vertex joins, or (0,)
graph_catchment_parent      int64         (k,) its next vertex towards it (-1 at a site)
==========================  ============  =============================================

New in version 3: the graph's catchment (:mod:`divroute.graphroute`), how graph routes
enter and leave the graph; a version-2 graph gets it computed on its first route.
New in version 4: ``partition_coordinate`` (partition rule "clusters", where groups of small
holes share a coordinate); older files have a coordinate per segment.
New in version 5, with no new member: the routing graph's decisions break ties of d_f by the
distance to the target site (:func:`divroute.sitegraph.routing_order`), and its graph may
hold sites whose float32 coordinates coincide, which only that rule routes between; so a
divroute that reads at most version 4 refuses the file.  Older graphs, verified on d_f
alone, read as they are: every strict inequality of d_f holds in the new order, so they
stay verified (routes may differ where a neighbour ties another in d_f).

A divergence is stored as :func:`divroute.divergence.describe` gives it: a built-in's name,
or ``{"function": "module:qualname", "name", "f0", "fstar0"}`` for a custom f.  Saving
refuses (ParameterError) a custom f that has no importable name; loading imports it and
accepts only a plain Python function of exactly that module and name (see
:mod:`divroute.divergence`), so a file cannot make divroute call ``os.system``.

Routing-table file (kind ``"routing-table"``), version 3
--------------------------------------------------------
Header: ``divergence``.  Members ``points`` (m, 2) float64, ``coords`` (m, n) float32,
``indptr`` (m + 1,) / ``indices`` int64 (the CSR adjacency, checked against the edges),
``edges`` (e, 2) int64, ``augmented`` (e,) bool, ``polylines`` / ``polyline_offsets``, and
new in version 2: ``segment_lengths`` (n,) float64 (or (0,)), and the domain
(``domain_outer``, ``domain_holes``, ``domain_hole_offsets``, as in the model), so that a
route between points checks its straight legs and refuses points outside.  No m x m matrix:
the table computes the row of distances of each route's target.  New in version 3, with no
new member: a route decides by that row with its ties broken by the distance to the target
site (:func:`divroute.sitegraph.order_row`), the rule the model's graph was verified with.

Migration of version 1 (read, never written)
--------------------------------------------
* A model's divergence was only named in ``params["divergence"]``, and ``"custom"`` recorded
  no function (such a model silently came back as KL): a version-1 model or graph with a
  custom divergence is refused with a message saying to rebuild it.
* There was no ``graph_segment_lengths``: version 1 built "l2" graphs with equal weights, so
  they are read with equal weights (and stay the graphs that were verified).
* A version-1 table holds no domain and no segment lengths: it routes between sites; a route
  between points refuses, saying how to export the table again.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ._validate import check_path
from .divergence import NAMES, Divergence, describe, from_description
from .domain import Domain
from .errors import DivrouteError, DivrouteWarning, ModelFileError, ParameterError
from .mesh import BoundaryLoops, Mesh
from .modelfile import load_npz, pack_list, require, save_npz, unpack_list
from .partition import Partition
from .sitegraph import SiteGraph, site_distances

MODEL_KIND = "model"
MODEL_VERSION = 5
#: The model file versions this divroute reads (older ones are migrated on read).
MODEL_VERSIONS = (1, 2, 3, 4, 5)
TABLE_KIND = "routing-table"
TABLE_VERSION = 3
TABLE_VERSIONS = (1, 2, 3)

_MODEL_MEMBERS = {
    "domain_outer": np.float64, "domain_holes": np.float64, "domain_hole_offsets": np.int64,
    "vertices": np.float64, "triangles": np.int64, "loop_vertices": np.int64,
    "loop_offsets": np.int64, "loop_arclength": np.float64, "mesh_loops": np.float64,
    "mesh_loop_offsets": np.int64, "partition_loop": np.int64,
    "partition_arclength": np.float64, "partition_points": np.float64,
    "partition_loop_lengths": np.float64, "coordinates": np.float64,
    "partition_coordinate": np.int64,
}
_GRAPH_MEMBERS = {
    "graph_points": np.float64, "graph_coords": np.float32, "graph_edges": np.int64,
    "graph_augmented": np.bool_, "graph_polylines": np.float64,
    "graph_polyline_offsets": np.int64, "graph_vertices": np.int64,
    "graph_segment_lengths": np.float64, "graph_catchment_site": np.int64,
    "graph_catchment_parent": np.int64,
}
_TABLE_MEMBERS = {
    "points": np.float64, "coords": np.float32, "indptr": np.int64, "indices": np.int64,
    "edges": np.int64, "augmented": np.bool_, "polylines": np.float64,
    "polyline_offsets": np.int64, "segment_lengths": np.float64,
    "domain_outer": np.float64, "domain_holes": np.float64, "domain_hole_offsets": np.int64,
}
#: Members a version-1 file may lack (added in version 2).
_NEW_IN_2 = ("graph_segment_lengths", "segment_lengths", "domain_outer", "domain_holes",
             "domain_hole_offsets")
#: Members a version-1 or -2 model may lack (added in version 3).
_NEW_IN_3 = ("graph_catchment_site", "graph_catchment_parent")
#: Members a model of version 1 to 3 may lack (added in version 4).
_NEW_IN_4 = ("partition_coordinate",)


@dataclass
class ModelParts:
    """What a model file holds, checked: the pieces :class:`divroute.planner.Planner` is
    made of."""

    domain: Domain
    mesh: Mesh
    partition: Partition
    coordinates: NDArray[np.float64]
    params: dict
    divergence: Divergence
    graph: SiteGraph | None = None
    version: int = MODEL_VERSION  # of the file read (older ones were migrated)


@dataclass
class TableParts:
    """What a routing-table file holds, checked (see :class:`divroute.routing.RoutingTable`)."""

    points: NDArray[np.float64]
    coords: NDArray[np.float32]
    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    edges: NDArray[np.int64]
    augmented: NDArray[np.bool_]
    polylines: list
    divergence: Divergence
    segment_lengths: NDArray[np.float64] | None = None
    domain: Domain | None = None
    version: int = TABLE_VERSION


def _cast(arrays: dict, dtypes: dict) -> dict:
    return {k: np.ascontiguousarray(v, dtype=dtypes[k]) for k, v in arrays.items()}


def _describe(div: Divergence, what: str) -> str | dict:
    try:
        desc = describe(div)
    except ParameterError as exc:
        raise ParameterError(f"cannot save the {what}: {exc}") from None
    if isinstance(desc, dict) and desc["function"].startswith("__main__:"):
        # Saved by name like any other; but another program's __main__ is another module.
        warnings.warn(f"the {what}'s divergence function {desc['function']} is defined in the "
                      "running script: the file loads only in a program whose __main__ defines "
                      "it too; define it in an importable module to load it anywhere",
                      DivrouteWarning, stacklevel=4)
    return desc


def _domain_arrays(d: Domain) -> dict:
    holes, off = (pack_list(list(d.holes)) if d.holes
                  else (np.zeros((0, 2)), np.zeros(1, np.int64)))
    return {"domain_outer": d.outer, "domain_holes": np.asarray(holes, float).reshape(-1, 2),
            "domain_hole_offsets": off}


def _split(data, offsets, what: str) -> list:
    """``unpack_list`` with offsets checked: 0 first, non-decreasing, the data's length last
    (slices past the end would silently come out short)."""
    off = np.asarray(offsets)
    if (off.ndim != 1 or len(off) < 1 or off[0] != 0 or np.any(np.diff(off) < 0)
            or off[-1] != len(data)):
        raise ValueError(f"the offsets of {what} do not split its data")
    return unpack_list(data, off.astype(np.int64))


def _read_domain(a: dict, name) -> Domain:
    holes = _split(a["domain_holes"], a["domain_hole_offsets"], "domain_holes")
    return Domain(a["domain_outer"], holes, name=name if isinstance(name, str) else None)


def _real_arrays(a: dict, path, what: str) -> None:
    # A member that is not .npy data arrives as bytes; complex or string arrays would be cast
    # (with a numpy warning) into nonsense.  Every array here is real: bool, int or float.
    odd = [n for n, v in a.items() if not isinstance(v, np.ndarray) or v.dtype.kind not in "biuf"]
    if odd:
        raise ModelFileError(f"{path}: corrupt {what} ({odd[0]} is not an array of real numbers)")


def _read_divergence(desc, path, what: str) -> Divergence:
    try:
        return from_description(desc)
    except ParameterError as exc:
        raise ModelFileError(f"{path}: cannot load the {what}: {exc}") from None


def _v1_divergence(name, path, what: str) -> Divergence:
    """Version 1 named a built-in, or said "custom" (or a custom f's name) and lost f."""
    if isinstance(name, str) and name in NAMES:
        return from_description(name)
    raise ModelFileError(
        f"{path}: this version-1 file's {what} uses a custom divergence ({name!r}) whose "
        "function version 1 did not record; build the model again and save it with this "
        "divroute, which stores the function's importable name")


# --------------------------------------------------------------------------- models

def save_model(planner, path) -> Path:
    """Write ``planner`` (domain, mesh, partition, coordinates, params, divergence, graph) as
    a model file of version :data:`MODEL_VERSION`, atomically.

    Raises
    ------
    ParameterError
        A path that is not a str or os.PathLike, or a custom divergence whose function has
        no importable name (a lambda, a local function, a callable object).
    ModelFileError
        The file cannot be written (missing directory, a directory in the way).
    """
    check_path(path)
    d, mesh, p = planner.domain, planner.mesh, planner.partition
    meta = {
        "params": planner.params,  # no timings: equal models give equal bytes
        "domain_name": d.name,
        "partition_rule": p.rule,
        "mesh_info": jsonable(mesh.info),
        "divroute_version": _version(),
        "divergence": _describe(planner.divergence, "model"),
    }
    lv, lv_off = pack_list(list(mesh.loop_vertices))
    la, _ = pack_list(list(mesh.loop_arclength))
    ml, ml_off = pack_list(list(mesh.loops.loops))
    arrays = _cast({
        **_domain_arrays(d),
        "vertices": mesh.vertices, "triangles": mesh.triangles, "loop_vertices": lv,
        "loop_offsets": lv_off, "loop_arclength": la,
        "mesh_loops": np.asarray(ml, float).reshape(-1, 2), "mesh_loop_offsets": ml_off,
        "partition_loop": p.loop, "partition_arclength": p.arclength,
        "partition_points": p.points, "partition_loop_lengths": p.loop_lengths,
        "partition_coordinate": (np.zeros(0, np.int64) if p.coordinate is None
                                 else p.coordinate),
        "coordinates": planner.coordinates,
    }, _MODEL_MEMBERS)
    g = planner.graph
    if g is not None:
        from .graphroute import catchment_of

        catch = catchment_of(g, mesh)
        poly, poly_off = pack_list([np.asarray(q) for q in g.polylines])
        arrays.update(_cast({
            "graph_points": g.points, "graph_coords": g.coords, "graph_edges": g.edges,
            "graph_augmented": g.augmented,
            "graph_polylines": np.asarray(poly, float).reshape(-1, 2),
            "graph_polyline_offsets": poly_off,
            "graph_vertices": g.vertices if g.vertices is not None else np.zeros(0),
            "graph_segment_lengths": g.segment_lengths if g.segment_lengths is not None
            else np.zeros(0),
            "graph_catchment_site": catch.site if catch is not None else np.zeros(0),
            "graph_catchment_parent": catch.parent if catch is not None else np.zeros(0),
        }, _GRAPH_MEMBERS))
        # Build times are a run's, not the model's: leaving them out keeps equal models
        # byte-identical.
        stats = {k: v for k, v in g.stats.items() if not k.endswith("_seconds")}
        meta["graph"] = {"divergence": _describe(g.divergence, "routing graph"),
                         "stats": jsonable(stats)}
    return save_npz(path, MODEL_KIND, MODEL_VERSION, meta, arrays)


def read_model(path) -> ModelParts:
    """Read and check a model file of any version in :data:`MODEL_VERSIONS`.

    Raises
    ------
    ModelFileError
        Missing, empty, truncated, corrupt or foreign files, another version, or a custom
        divergence that cannot be imported; the message names the file and the problem.
    ParameterError
        A path that is not a str or os.PathLike.
    """
    check_path(path)
    header, a = load_npz(path, MODEL_KIND, MODEL_VERSIONS)
    version = header["version"]
    for key in ("params", "timings", "mesh_info", "graph"):
        if not isinstance(header.get(key, {}), dict):
            raise ModelFileError(f"{path}: corrupt model header ({key} is not a mapping)")
    require(a, path, [n for n in _MODEL_MEMBERS if n not in _NEW_IN_4 or version >= 4])
    _real_arrays(a, path, "model")
    for name in ("vertices", "mesh_loops", "domain_outer", "domain_holes",
                 "partition_arclength", "partition_points", "partition_loop_lengths"):
        if not np.isfinite(a[name]).all():  # Triangle and the walks would crash on them
            raise ModelFileError(f"{path}: corrupt model ({name} holds values that are not "
                                 "finite)")
    params = dict(header.get("params", {}))
    if version == 1:
        div = _v1_divergence(params.get("divergence", "kl"), path, "model")
    else:
        if "divergence" not in header:
            raise ModelFileError(f"{path}: corrupt model header (no divergence)")
        div = _read_divergence(header["divergence"], path, "model")
        named = params.get("divergence", div.name if div.is_builtin else "custom")
        if named != (div.name if div.is_builtin else "custom"):
            raise ModelFileError(f"{path}: corrupt model header (params name divergence "
                                 f"{named!r}, the header {div.name!r})")
    try:
        domain = _read_domain(a, header.get("domain_name"))
        loops = BoundaryLoops(tuple(_split(a["mesh_loops"], a["mesh_loop_offsets"],
                                           "mesh_loops")))
        lv = _split(a["loop_vertices"].astype(np.int64), a["loop_offsets"], "loop_vertices")
        la = _split(a["loop_arclength"], a["loop_offsets"], "loop_arclength")
        info = dict(header.get("mesh_info", {}))
        if "sharp_corners" in info:
            sharp = info["sharp_corners"]
            if not isinstance(sharp, list) or not all(type(v) is int for v in sharp):
                raise ModelFileError(f"{path}: corrupt model (sharp_corners is not a list of "
                                     "vertex indices)")
            info["sharp_corners"] = np.asarray(sharp, dtype=np.int64)
        mesh = Mesh(np.asarray(a["vertices"], np.float64), np.asarray(a["triangles"], np.int64),
                    tuple(lv), tuple(la), loops, info)
        pc = a.get("partition_coordinate", np.zeros(0, np.int64)).astype(np.int64)
        seg = len(a["partition_loop"])
        if pc.size and (pc.shape != (seg,) or pc.min() < 0
                        or not np.array_equal(np.unique(pc), np.arange(pc.max() + 1))):
            raise ModelFileError(f"{path}: corrupt model (partition_coordinate does not map "
                                 f"the {seg} segments onto coordinates 0..n-1)")
        part = Partition(a["partition_loop"].astype(np.int64), a["partition_arclength"],
                         a["partition_points"], a["partition_loop_lengths"],
                         header.get("partition_rule", "uniform"), pc if pc.size else None)
        Phi = np.asarray(a["coordinates"], np.float64)
        k = len(mesh.vertices)
        F = mesh.triangles
        if (Phi.shape != (k, part.n) or F.ndim != 2 or F.shape[1] != 3
                or F.size and (F.min() < 0 or F.max() >= k)):
            raise ModelFileError(f"{path}: corrupt model (inconsistent array shapes)")
        # NaN or inf anywhere makes the sum non-finite (coordinates are in [0, 1], so finite
        # values cannot overflow it): 3 ms at k = 200k.  (Vertices are checked above.)
        if not np.isfinite(Phi.sum()):
            raise ModelFileError(f"{path}: corrupt model (coordinates hold values that are "
                                 "not finite)")
    except ModelFileError:
        raise
    except (DivrouteError, ValueError, IndexError, TypeError, KeyError, OverflowError) as exc:
        raise ModelFileError(f"{path}: corrupt model ({exc})") from exc
    graph = None
    if "graph_points" in a:
        graph = _read_graph(a, header.get("graph", {}), path, version, part, k, div)
    return ModelParts(domain, mesh, part, Phi, params, div, graph, version)


def _read_graph(a: dict, meta: dict, path, version: int, part: Partition, k: int,
                model_div: Divergence):
    require(a, path, [n for n in _GRAPH_MEMBERS if (n not in _NEW_IN_2 or version >= 2)
                      and (n not in _NEW_IN_3 or version >= 3)])
    desc = meta.get("divergence", "kl" if version == 1 else None)
    if version == 1:
        gdiv = _v1_divergence(desc, path, "routing graph")
        seglen = None  # version 1 weighed "l2" site distances equally: keep what was verified
    else:
        if desc is None:
            raise ModelFileError(f"{path}: corrupt model header (the routing graph names no "
                                 "divergence)")
        gdiv = _read_divergence(desc, path, "routing graph")
        s = a["graph_segment_lengths"]
        seglen = None if s.size == 0 else np.asarray(s, np.float64)
    if gdiv == model_div:
        gdiv = model_div  # one object, as built: the graph serves the planner's divergence
    try:
        C = np.asarray(a["graph_coords"], np.float32)
        verts = a["graph_vertices"].astype(np.int64)
        P, E = np.asarray(a["graph_points"], np.float64), a["graph_edges"].astype(np.int64)
        aug = a["graph_augmented"].astype(bool)
        polylines = _split(a["graph_polylines"], a["graph_polyline_offsets"], "graph_polylines")
        m = len(P)
        # Edges to sites that do not exist would only fail later, inside a route.
        if (P.shape != (m, 2) or C.shape != (m, part.n) or E.ndim != 2
                or E.shape[1] != 2 or E.size and (E.min() < 0 or E.max() >= m)
                or len(aug) != len(E) or len(polylines) != len(E)
                or len(verts) and (len(verts) != m or verts.min() < 0 or verts.max() >= k)
                or seglen is not None and (seglen.shape != (part.n,)
                                           or not np.all(np.isfinite(seglen) & (seglen > 0)))
                or not (np.isfinite(C).all() and (C >= 0).all() and (C.sum(axis=1) > 0).all())):
            raise ModelFileError(f"{path}: corrupt routing graph (inconsistent arrays)")
        for name in ("graph_points", "graph_polylines"):
            if not np.isfinite(a[name]).all():  # a route would blame the query's points
                raise ModelFileError(f"{path}: corrupt routing graph ({name} holds values "
                                     "that are not finite)")
        catch = _read_catchment(a, path, k, m) if version >= 3 and len(verts) else None
        stats = meta.get("stats", {})
        return SiteGraph(P, C, site_distances(gdiv, C, seglen), E, aug, polylines, gdiv,
                         verts if len(verts) else None,
                         dict(stats) if isinstance(stats, dict) else {},
                         segment_lengths=seglen, catchment=catch)
    except ModelFileError:
        raise
    except (DivrouteError, ValueError, IndexError, KeyError, TypeError) as exc:
        raise ModelFileError(f"{path}: corrupt routing graph ({exc})") from exc


def _read_catchment(a: dict, path, k: int, m: int):
    """The stored catchment, range-checked (a cycle in a corrupt parent array is caught by
    the route's step limit, and the route then enters by sight)."""
    from .graphroute import Catchment

    site = a["graph_catchment_site"].astype(np.int64)
    parent = a["graph_catchment_parent"].astype(np.int64)
    if (site.shape != (k,) or parent.shape != (k,) or site.min(initial=-1) < -1
            or site.max(initial=-1) >= m or parent.min(initial=-1) < -1
            or parent.max(initial=-1) >= k):
        raise ModelFileError(f"{path}: corrupt routing graph (inconsistent catchment)")
    return Catchment(site, parent)


# --------------------------------------------------------------------------- tables

def save_table(table, path) -> Path:
    """Write a :class:`divroute.routing.RoutingTable` as a table file of version
    :data:`TABLE_VERSION` (atomic, reproducible).  Raises ParameterError for a custom
    divergence without an importable name, or a table without a domain (an old file's:
    export it again from its model)."""
    check_path(path)
    if table.domain is None:
        raise ParameterError("this routing table holds no domain (it was read from a "
                             "version-1 file), and version 2 needs one: export the table again "
                             "from its model (planner.export_table or `divroute export`)")
    poly, poly_off = pack_list([np.asarray(q) for q in table.polylines])
    arrays = _cast({
        "points": table.points, "coords": table.coords, "indptr": table.indptr,
        "indices": table.indices, "edges": table.edges, "augmented": table.augmented,
        "polylines": np.asarray(poly, float).reshape(-1, 2), "polyline_offsets": poly_off,
        "segment_lengths": table.segment_lengths if table.segment_lengths is not None
        else np.zeros(0),
        **_domain_arrays(table.domain),
    }, _TABLE_MEMBERS)
    meta = {"divergence": _describe(table.divergence, "routing table"),
            "domain_name": table.domain.name}
    return save_npz(path, TABLE_KIND, TABLE_VERSION, meta, arrays)


def read_table(path) -> TableParts:
    """Read and check a routing-table file of any version in :data:`TABLE_VERSIONS`.

    Raises ModelFileError (naming the file and the problem) or ParameterError (a path of
    the wrong type)."""
    check_path(path)
    header, a = load_npz(path, TABLE_KIND, TABLE_VERSIONS)
    version = header["version"]
    require(a, path, [n for n in _TABLE_MEMBERS
                      if n != "augmented" and (n not in _NEW_IN_2 or version >= 2)])
    _real_arrays(a, path, "routing table")
    if version == 1:
        div = _v1_divergence(header.get("divergence", "kl"), path, "routing table")
    else:
        div = _read_divergence(header.get("divergence"), path, "routing table")
    try:
        P = np.asarray(a["points"], np.float64)
        C = np.asarray(a["coords"], np.float32)
        E = np.asarray(a["edges"]).astype(np.int64)
        m = len(P)
        aug = (np.asarray(a["augmented"], bool) if "augmented" in a
               else np.zeros(len(E), bool))
        polylines = _split(a["polylines"], a["polyline_offsets"], "polylines")
        seglen = domain = None
        if version >= 2:
            s = np.asarray(a["segment_lengths"], np.float64)
            seglen = None if s.size == 0 else s
            domain = _read_domain(a, header.get("domain_name"))
        if (P.ndim != 2 or P.shape[1] != 2 or m < 1 or not np.isfinite(P).all()
                or C.ndim != 2 or len(C) != m or not np.isfinite(C).all()
                or not (C >= 0).all() or not (C.sum(axis=1) > 0).all()
                or E.ndim != 2 or E.shape[1] != 2 or E.size and (E.min() < 0 or E.max() >= m)
                or len(aug) != len(E) or len(polylines) != len(E)
                or seglen is not None and (seglen.shape != (C.shape[1],)
                                           or not np.all(np.isfinite(seglen) & (seglen > 0)))):
            raise ValueError("inconsistent arrays")
        # Every edge's polyline must join its two sites (either way round).
        if len(E):
            off = np.asarray(a["polyline_offsets"], np.int64)
            if np.any(np.diff(off) < 2):
                raise ValueError("an edge polyline has fewer than 2 points")
            first, last = a["polylines"][off[:-1]], a["polylines"][off[1:] - 1]
            fwd = np.all(first == P[E[:, 0]], axis=1) & np.all(last == P[E[:, 1]], axis=1)
            bwd = np.all(first == P[E[:, 1]], axis=1) & np.all(last == P[E[:, 0]], axis=1)
            if not np.all(fwd | bwd):
                raise ValueError(f"the polyline of edge {int(np.flatnonzero(~(fwd | bwd))[0])} "
                                 "does not join its sites")
    except ModelFileError:
        raise
    except (DivrouteError, ValueError, IndexError, TypeError, KeyError) as exc:
        raise ModelFileError(f"{path}: corrupt routing table ({exc})") from exc
    return TableParts(P, C, np.asarray(a["indptr"]), np.asarray(a["indices"]), E, aug,
                      polylines, div, seglen, domain, version)


# --------------------------------------------------------------------------- helpers

def jsonable(info: dict) -> dict:
    """``info`` with numpy arrays and scalars made JSON values."""
    out = {}
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, (np.integer, np.floating, np.bool_)):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def _version() -> str:
    from . import __version__

    return __version__
