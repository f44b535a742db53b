"""The ``divroute`` command line: a thin layer over the planner.

Errors print one line (``divroute: error: ...``) and exit 1; usage errors exit 2; ``--debug``
shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import textwrap
import time
import warnings
from pathlib import Path

from . import __version__
from ._jit import light_blas_check
from .divergence import NAMES as DIVERGENCES
from .errors import (
    DivrouteError,
    DivrouteWarning,
    ModelFileError,
    OutsideDomainError,
    ParameterError,
)
from .maps.movingai import WATER_RULES
from .maps.ros import UNKNOWN_AS
from .methods import names as method_names
from .partition import BASES, RULES
from .sitegraph import SITE_METHODS

#: The choices of every option come from the modules that define them.
ROUTE_METHODS = method_names()

EPILOG = textwrap.dedent("""\
    examples:
      divroute demo
      divroute gallery
      divroute build office --vertices 200000 --coords 30 --sites 400 -o office.npz
      divroute build my_map.yaml --inflate 0.2 --sites 400 -o my_map.npz
      divroute inspect office.npz --at 3.0 2.5 --json
      divroute route office.npz --from 1 1 --to 17 9 --method descent
      divroute route office.npz --from 1 1 --from 3 9 --to 17 9 --format geojson -o p.geojson
      divroute plot office.npz --to 17 9 --from 1 1 -o paths.png
      divroute scen arena.map arena.map.scen --method graph
      divroute scen maps/ --scen-dir scen/ --workers 2 --out results.jsonl
      divroute serve office.npz --port 8000          # HTTP API + interactive page

    maps: gallery names, GeoJSON (.geojson/.json), WKT (.wkt), ROS map_server (.yaml with
    its PGM/PNG image), Moving AI (.map). Errors print one line and exit 1 (2 for usage);
    --debug shows the traceback.
    """)


class _Once(argparse.Action):
    """An option that may be given once: a second --to would silently win."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, self.dest, None) is not None:
            parser.error(f"{option_string} given twice; give it once")
        setattr(namespace, self.dest, values)


class UsageError(Exception):
    """Options that argparse accepts one by one but not together: exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"{self.prog}: usage error: {message}\n")


def _formatter(prog):
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="divroute",
        description="Path planning in planar domains with reduced-"
        "coordinate f-divergence distances (Chen, Gotsman & Hormann 2018).",
        epilog=EPILOG,
        formatter_class=_formatter,
    )
    p.add_argument("--version", action="version", version=f"divroute {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", "-q", action="store_true", help="no progress bars")
    common.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    b = sub.add_parser(
        "build",
        parents=[common],
        formatter_class=_formatter,
        help="mesh a domain and compute its reduced coordinates",
        description="Mesh DOMAIN, factor its Laplacian once and solve for the "
        "reduced coordinates; write the model to MODEL (.npz).",
        epilog=textwrap.dedent("""\
                           examples:
                             divroute build disk --vertices 50000 --coords 12 -o disk.npz
                             divroute build my_floor.geojson --partition edges -o floor.npz
                             divroute build spiral --basis tent --divergence hellinger -o s.npz
                             divroute build office --sites 400 -o office.npz
                             divroute build warehouse.yaml --inflate 0.25 --sites 600 -o w.npz
                             divroute build lab.yaml --free-point 1.5 2.0 --unknown free -o l.npz
                             divroute build arena.map --vertices 100000 --sites 400 -o arena.npz
                           """),
    )
    b.add_argument(
        "domain",
        metavar="DOMAIN",
        help="a gallery name (see `divroute gallery`), a GeoJSON / WKT file, a ROS "
        "map_server .yaml or a Moving AI .map",
    )
    b.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write")
    b.add_argument(
        "--vertices",
        type=int,
        default=200_000,
        metavar="K",
        help="target number of mesh vertices (default 200000)",
    )
    b.add_argument(
        "--coords",
        type=int,
        default=None,
        metavar="N",
        help="number of reduced coordinates (default: 30, or loops + 20 on maps with 10 or "
        "more obstacles, at most 100; from 100 loops on, small obstacles share coordinates)",
    )
    b.add_argument("--partition", choices=("auto", *RULES), default="auto",
                   help="boundary partition rule (default auto: uniform, or clusters when "
                        "the map has more loops than coordinates)")
    b.add_argument(
        "--max-segment-length",
        type=float,
        default=None,
        metavar="L",
        help="with --partition edges: split edges longer than L",
    )
    b.add_argument("--basis", choices=BASES, default="box",
                   help="boundary basis of each coordinate (default box: the segment's "
                   "indicator, as in the paper)")
    b.add_argument(
        "--width", type=float, default=None, help="basis width in segment lengths (tent, gaussian)"
    )
    b.add_argument(
        "--divergence",
        choices=DIVERGENCES,
        default="kl",
        help="default divergence of queries (default kl)",
    )
    b.add_argument("--seed", type=int, default=0,
                   help="seed of the random choices (sites with --site-method random)")
    b.add_argument("--sites", type=int, default=None, metavar="M",
                   help="also build the greedy routing graph on M sites")
    b.add_argument("--site-method", choices=SITE_METHODS, default=None,
                   help="site choice: fps (even coverage, default) or random (seeded)")
    mg = b.add_argument_group("map files (ROS .yaml, Moving AI .map, GeoJSON, WKT)")
    mg.add_argument("--inflate", type=float, default=0.0, metavar="R",
                    help="grow the obstacles by the robot radius R (world units)")
    mg.add_argument("--free-point", nargs=2, type=float, default=None, metavar=("X", "Y"),
                    help="keep the free component containing this point (default: largest)")
    mg.add_argument("--simplify", type=float, default=None, metavar="TOL",
                    help="simplification tolerance (default: one cell for ROS maps, exact "
                    "otherwise)")
    mg.add_argument("--min-hole-area", type=float, default=None, metavar="A",
                    help="drop obstacles smaller than A (default: 4 cells for ROS maps, 0 "
                    "otherwise)")
    mg.add_argument("--unknown", choices=UNKNOWN_AS, default=None,
                    help="ROS maps: what unknown cells count as (default obstacle)")
    mg.add_argument("--water", choices=WATER_RULES, default=None,
                    help="Moving AI maps: what W (water) cells count as (default blocked)")
    b.set_defaults(func=cmd_build)

    i = sub.add_parser(
        "inspect",
        parents=[common],
        formatter_class=_formatter,
        help="summarise a model, optionally the coordinates at a point",
        epilog=textwrap.dedent("""\
                           examples:
                             divroute inspect disk.npz
                             divroute inspect disk.npz --at 0.3 0.2 --json
                           """),
    )
    i.add_argument("model", metavar="MODEL")
    i.add_argument(
        "--at",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        help="also report the coordinates at this point",
    )
    i.add_argument("--json", action="store_true", help="machine-readable output")
    i.set_defaults(func=cmd_inspect)

    g = sub.add_parser(
        "gallery",
        parents=[common],
        formatter_class=_formatter,
        help="list the built-in domains",
        epilog="examples:\n  divroute gallery\n  divroute gallery --json\n",
    )
    g.add_argument("--json", action="store_true", help="machine-readable output")
    g.set_defaults(func=cmd_gallery)

    r = sub.add_parser("route", parents=[common], formatter_class=_formatter,
                       help="plan a path between two points",
                       epilog=textwrap.dedent("""\
                           examples:
                             divroute route office.npz --from 1 1 --to 17 9
                             divroute route office.npz --from 1 1 --to 17 9 --method descent --json
                             divroute route office.npz --from 1 1 --to 17 9 --method graph
                             divroute route disk.npz --from -0.5 0 --to 0.5 0.2 --format geojson
                             divroute route office.npz --from 1 1 --from 3 9 --to 17 9 --format csv
                             divroute route office.npz --pairs pairs.txt --format geojson -o p.json
                           PAIRS: one route per line, "x0 y0 x1 y1" (spaces or commas; # comments)
                           """))
    r.add_argument("model", metavar="MODEL")
    r.add_argument("--from", dest="start", nargs=2, type=float, action="append", default=[],
                   metavar=("X", "Y"), help="start point (repeat for several)")
    r.add_argument("--to", dest="goal", nargs=2, type=float, default=None, metavar=("X", "Y"),
                   action=_Once,
                   help="goal point")
    r.add_argument("--pairs", default=None, metavar="PAIRS",
                   help="a file of routes, one 'x0 y0 x1 y1' per line")
    r.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="write the result here (atomically) instead of printing it")
    r.add_argument("--method", choices=ROUTE_METHODS, default="mesh",
                   help="route method (default mesh)")
    r.add_argument("--divergence", choices=DIVERGENCES, default=None,
                   help="override the model's divergence")
    r.add_argument("--raw", action="store_true",
                   help="the method's own path, not pulled taut (default: taut)")
    r.add_argument("--json", action="store_true", help="same as --format json")
    r.add_argument("--format", choices=["text", "json", "geojson", "csv"], default="text",
                   help="text (default), json, geojson (a FeatureCollection of LineStrings "
                   "with their stats) or csv (one row per path vertex)")
    r.set_defaults(func=cmd_route)

    pl = sub.add_parser("plot", parents=[common], formatter_class=_formatter,
                        help="draw the field to a target with paths, or the routing graph",
                        epilog=textwrap.dedent("""\
                            examples:
                              divroute plot office.npz --to 17 9 -o field.png
                              divroute plot office.npz --to 17 9 --from 1 1 --from 3 9 -o p.svg
                              divroute plot office.npz --graph -o graph.png
                              divroute plot office.npz --graph --to 17 9 -o tree.png
                            """))
    pl.add_argument("model", metavar="MODEL")
    pl.add_argument("--to", dest="goal", nargs=2, type=float, metavar=("X", "Y"), action=_Once,
                    help="target point (field and paths)")
    pl.add_argument("--from", dest="sources", nargs=2, type=float, action="append", default=[],
                    metavar=("X", "Y"), help="a source (repeat for several)")
    pl.add_argument("--method", choices=ROUTE_METHODS, default=None,
                    help="the paths' method (default descent)")
    pl.add_argument("--divergence", choices=DIVERGENCES, default=None)
    pl.add_argument("--mesh", action="store_true", help="draw the mesh too")
    pl.add_argument("--raw", action="store_true",
                    help="also draw each method's own path (dashed) beside the taut one")
    pl.add_argument("--graph", action="store_true",
                    help="draw the routing graph (initial edges black, augmented red); with --to, "
                    "the routing tree of the site nearest the target")
    pl.add_argument("-o", "--output", required=True, metavar="FIG",
                    help="figure file (.png, .svg or .pdf)")
    pl.set_defaults(func=cmd_plot)

    c = sub.add_parser("check", parents=[common], formatter_class=_formatter,
                       help="verify the greedy routing property of a model's graph",
                       epilog=textwrap.dedent("""\
                           examples:
                             divroute check office.npz
                             divroute check office.npz --json
                           exits 1, listing the violating pairs, if property (7) fails
                           """))
    c.add_argument("model", metavar="MODEL")
    c.add_argument("--json", action="store_true", help="machine-readable output")
    c.set_defaults(func=cmd_check)

    e = sub.add_parser("export", parents=[common], formatter_class=_formatter,
                       help="write the compact routing table of a model's graph",
                       epilog="examples:\n  divroute export office.npz -o office-table.npz\n")
    e.add_argument("model", metavar="MODEL")
    e.add_argument("-o", "--output", required=True, metavar="TABLE")
    e.set_defaults(func=cmd_export)

    sc = sub.add_parser("scen", parents=[common], formatter_class=_formatter,
                        help="run Moving AI scenario files, one map or a whole suite: "
                        "success, length ratio, time",
                        description="Route every scenario of a Moving AI .scen file on its "
                        ".map (built here) or on a model built from it, and report the "
                        "success rate, the length ratio to the file's optimal (octile) length "
                        "per bucket, and the time per query. With many maps (files, "
                        "directories, globs; each with MAP.scen beside it or "
                        "DIR/NAME.map.scen), one task per map, here or on a Dask cluster, "
                        "one JSON line per scenario in --out, and a summary per map.",
                        epilog=textwrap.dedent("""\
                            examples:
                              divroute scen arena.map arena.map.scen
                              divroute scen arena.map arena.map.scen --method descent --json
                              divroute build arena.map --sites 400 -o arena.npz
                              divroute scen arena.npz arena.map.scen -o arena-report.md
                              divroute scen dao/ --scen-dir dao-scen/ --out dao.jsonl
                              divroute scen 'dao/*.map' --workers 2 --out dao.jsonl --resume
                              divroute scen dao/ --scheduler tcp://scheduler:8786 --out dao.jsonl
                              divroute scen --summarize dao.jsonl --json
                            grid cell (x, y) is the square [x, x+1] x [y, y+1], y pointing down
                            as in the file; a scenario's start and goal are cell centres.
                            One MAP_OR_MODEL and its SCEN: the per-bucket report; otherwise a
                            summary per map. --out is written one whole map at a time, so an
                            interrupted or failed run leaves whole lines that --resume
                            continues (complete maps skipped, partial ones run again).
                            """))
    sc.add_argument("inputs", nargs="*", metavar="MAP",
                    help="Moving AI .map files, directories of them or globs; or one .map or "
                    "model .npz followed by its .scen file")
    sc.add_argument("--method", choices=ROUTE_METHODS, default="graph",
                    help="route method (default graph)")
    sc.add_argument("--divergence", choices=DIVERGENCES, default=None)
    sc.add_argument("--vertices", type=int, default=None, metavar="K",
                    help="mesh size when building from a .map (default 100000)")
    sc.add_argument("--coords", type=int, default=None, metavar="N",
                    help="reduced coordinates of the models built from .map files "
                    "(default: the library's)")
    sc.add_argument("--sites", type=int, default=None, metavar="M",
                    help="routing-graph sites when building, for --method graph (default 400)")
    sc.add_argument("--water", choices=WATER_RULES, default=None,
                    help="what W (water) cells count as when building (default blocked)")
    sc.add_argument("--json", action="store_true", help="JSON instead of markdown")
    sc.add_argument("-o", "--output", default=None, metavar="REPORT",
                    help="write the report here (atomically) instead of printing it")
    sb = sc.add_argument_group("many maps (divroute.batch)")
    sb.add_argument("--scen-dir", default=None, metavar="DIR",
                    help="look for each map's NAME.map.scen here first (default: beside it)")
    sb.add_argument("--out", default=None, metavar="RESULTS",
                    help="append one JSON line per scenario here (map, index, bucket, "
                    "method, success, lengths, optimum, ratios, ms)")
    sb.add_argument("--resume", action="store_true",
                    help="continue RESULTS: skip the complete maps, run partial ones again")
    sb.add_argument("--workers", type=int, default=None, metavar="N",
                    help="run on a local Dask cluster of N worker processes (divroute[batch])")
    sb.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run on an existing Dask cluster (tcp://host:port; its workers need "
                    "divroute and the files at the same paths)")
    sb.add_argument("--summarize", default=None, metavar="RESULTS",
                    help="only summarise an existing results file (no MAP)")
    sc.set_defaults(func=cmd_scen)

    bn = sub.add_parser("bench", parents=[common], formatter_class=_formatter,
                        help="run a benchmark: compare (Fig. 10, every planner side by side)",
                        epilog=textwrap.dedent("""\
                            examples:
                              divroute bench compare --quick
                              divroute bench compare --vertices 200000 --pairs 200 --out results
                            """))
    bn.add_argument("which", choices=["compare"], help="the benchmark")
    bn.add_argument("--quick", action="store_true", help="a small mesh, seconds")
    bn.add_argument("--vertices", type=int, default=200_000, metavar="K",
                    help="mesh vertices of each domain (default 200,000)")
    bn.add_argument("--pairs", type=int, default=200, help="seeded route pairs (default 200)")
    bn.add_argument("--out", default="divroute-bench",
                    help="results folder (default ./divroute-bench)")
    bn.set_defaults(func=cmd_bench)

    d = sub.add_parser(
        "demo",
        parents=[common],
        formatter_class=_formatter,
        help="build the default domain, plan routes and draw them",
        epilog=textwrap.dedent("""\
                           examples:
                             divroute demo
                             divroute demo --vertices 20000 --out /tmp/demo
                             divroute demo --serve --port 8000   # then open the page
                           """),
    )
    d.add_argument("--domain", default=None, help="gallery name (default: office)")
    d.add_argument("--vertices", type=int, default=200_000, metavar="K",
                   help="mesh vertices (default 200,000)")
    d.add_argument("--coords", type=int, default=None, metavar="N",
                   help="reduced coordinates (default 30)")
    d.add_argument("--sites", type=int, default=400, metavar="M",
                   help="sites of the routing graph (default 400)")
    d.add_argument("--out", default="divroute-demo", help="output folder (default ./divroute-demo)")
    d.add_argument("--serve", action="store_true",
                   help="then serve the model and the interactive page (as `divroute serve`)")
    _serve_options(d)
    d.set_defaults(func=cmd_demo)

    sv = sub.add_parser(
        "serve",
        parents=[common],
        formatter_class=_formatter,
        help="serve models over HTTP, with an interactive page",
        description="Serve MODEL files over HTTP (FastAPI + uvicorn, the extra "
        "divroute[serve]): routes, fields, meshes and graphs as JSON and binary, the API "
        "docs at /docs and an interactive page at /. Each model is named by its file stem.",
        epilog=textwrap.dedent("""\
                           examples:
                             divroute serve divroute-demo/model.npz
                             divroute serve office.npz lab.npz --port 8080
                             curl -s localhost:8000/models
                             curl -s localhost:8000/models/office/route \\
                               --json '{"start": [1, 1], "goal": [17, 9], "method": "descent"}'
                           """),
    )
    sv.add_argument("models", nargs="+", metavar="MODEL", help="model files (.npz)")
    _serve_options(sv)
    sv.set_defaults(func=cmd_serve)
    return p


def _serve_options(p) -> None:
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: a free one)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="threads for routes and fields (default: one per core)")


def _map_options(args) -> dict:
    """The map options of `build` that differ from their defaults."""
    opts = {"inflate": args.inflate, "simplify": args.simplify,
            "min_hole_area": args.min_hole_area, "unknown": args.unknown, "water": args.water,
            "component": tuple(args.free_point) if args.free_point else None}
    defaults = {"inflate": 0.0, "simplify": None, "min_hole_area": None,
                "unknown": None, "water": None, "component": None}
    return {k: v for k, v in opts.items() if v != defaults[k]}


def _check_map_options(args) -> dict:
    """The map options of `build`; with a gallery name they are a usage error (exit 2)."""
    from . import gallery

    opts = _map_options(args)
    suffix = Path(args.domain).suffix.lower()
    for key, suffixes, kind in (("unknown", (".yaml", ".yml"), "ROS map_server maps (.yaml)"),
                                ("water", (".map",), "Moving AI maps (.map)")):
        if key in opts and suffix not in suffixes and args.domain not in gallery.names():
            raise UsageError(f"--{key} applies only to {kind}, not to {args.domain}")
    if opts and args.domain in gallery.names():
        flags = ", ".join("--free-point" if k == "component" else "--" + k.replace("_", "-")
                          for k in opts)
        raise UsageError(f"{flags} {'applies' if len(opts) == 1 else 'apply'} only to "
                         f"map files, not to the gallery domain {args.domain!r}")
    return opts


def cmd_build(args) -> int:
    from .planner import build

    if Path(args.output).suffix.lower() != ".npz":
        raise ParameterError(f"MODEL must end in .npz (a model file is a numpy archive), got "
                             f"{args.output}")
    _check_output_dir(args.output, inputs=_map_inputs(args.domain))
    opts = _check_map_options(args)
    if args.site_method is not None and args.sites is None:
        raise UsageError("--site-method chooses the sites of --sites M; give --sites too")
    # Options that contradict each other are usage errors (exit 2), as build would refuse
    # them (exit 1) only after reading the map.
    if args.width is not None and args.basis == "box":
        raise UsageError("--width applies to the tent and gaussian bases; the box basis has "
                         "none (give --basis tent or gaussian, or no --width)")
    if args.max_segment_length is not None and args.partition != "edges":
        raise UsageError(f"--max-segment-length applies to --partition edges only, got "
                         f"--partition {args.partition}")
    planner = build(
        args.domain,
        vertices=args.vertices,
        coords=args.coords,
        partition=args.partition,
        basis=args.basis,
        width=args.width,
        divergence=args.divergence,
        seed=args.seed,
        max_segment_length=args.max_segment_length,
        sites=args.sites,
        site_method=args.site_method or "fps",
        map_options=opts,
        progress=not args.quiet,
    )
    planner.save(args.output)
    if planner.graph is not None:
        st = planner.graph.stats
        initial = "Voronoi" if st.get("initial_graph", "voronoi") == "voronoi" else "Delaunay"
        print(f"routing graph: {st['m']} sites, {st['delaunay_edges']} {initial} + "
              f"{st['augmented_edges']} augmented edges ({st['geodesic_edges']} geodesic), "
              f"max degree {st['max_degree']}")
    t = planner.timings
    print(
        f"wrote {args.output}: {planner.n_vertices:,} vertices, {planner.n_coords} coords, "
        f"{planner.domain.n_holes} hole{'' if planner.domain.n_holes == 1 else 's'}, "
        f"{len(planner.mesh.boundary):,} boundary vertices "
        f"(factor {t.get('factor', 0):.2f} s, solve {t.get('solve', 0):.2f} s)"
    )
    return 0


def model_summary(planner) -> dict:
    """The facts `inspect --json` prints."""
    m = planner.mesh
    return {
        "domain": planner.domain.name,
        "vertices": int(planner.n_vertices),
        "triangles": int(len(m.triangles)),
        "coords": int(planner.n_coords),
        "boundary_vertices": int(len(m.boundary)),
        "holes": int(planner.domain.n_holes),
        "memory_bytes": int(planner.memory_bytes),
        "partition": planner.partition.rule,
        "basis": planner.params.get("basis"),
        "divergence": planner.params.get("divergence"),
        "partition_points": planner.partition_points.tolist(),
        "partition_loops": planner.partition.loop.tolist(),
        "partition_coordinates": (None if planner.partition.coordinate is None
                                  else planner.partition.coordinate.tolist()),
        "min_angle_degrees": round(m.min_angle(), 3),
        "timings": planner.timings,
    }


def cmd_inspect(args) -> int:
    from .planner import load

    planner = load(args.model, prepare=False)
    info = model_summary(planner)
    if args.at is not None:
        planner.check_inside(args.at)
        info["at"] = list(args.at)
        info["coordinates"] = planner.coordinates_at(args.at).tolist()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(repr(planner))
    for key in (
        "domain",
        "vertices",
        "triangles",
        "coords",
        "boundary_vertices",
        "holes",
        "partition",
        "basis",
        "divergence",
        "min_angle_degrees",
    ):
        print(f"  {key:18s} {info[key]}")
    print(f"  {'memory':18s} {info['memory_bytes'] / 2**20:.1f} MiB")
    if args.at is not None:
        vals = " ".join(f"{v:.6f}" for v in info["coordinates"])
        print(f"  coordinates at ({args.at[0]:g}, {args.at[1]:g}): {vals}")
    return 0


class Pairs(list):
    """The routes of a pairs file, with ``where[i]``: "FILE:LINE" of route i."""

    where: list


def _is_name(token: str) -> bool:
    """A header's column name, maybe quoted (R's write.csv quotes them): starts with a
    letter and is no number ('inf', 'nan' are)."""
    token = token.strip("\"'")
    try:
        float(token)
    except ValueError:
        return token[:1].isalpha()
    return False


def read_pairs(path) -> Pairs:
    """Routes from a text file: one ``x0 y0 x1 y1`` per line (spaces or commas); blank lines
    and ``#`` comments are skipped, and so are a byte order mark and a first line of four
    names (a CSV header such as ``x0,y0,x1,y1``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ModelFileError(f"{p}: pairs file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ModelFileError(f"{p}: cannot read the pairs file ({err})") from None
    pairs = Pairs()
    pairs.where = []
    header = True  # until the first line with content
    for no, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].replace(",", " ").split()
        if not body:
            continue
        if header:
            header = False
            if len(body) == 4 and all(_is_name(t) for t in body):
                continue
        try:
            v = [float(t) for t in body]
        except ValueError:
            v = []
        if len(v) != 4 or not all(math.isfinite(t) for t in v):
            raise ParameterError(f"{p}:{no}: expected four numbers 'x0 y0 x1 y1', got "
                                 f"{line.strip()[:60]!r}")
        pairs.append(((v[0], v[1]), (v[2], v[3])))
        pairs.where.append(f"{p}:{no}")
    if not pairs:
        raise ParameterError(f"{p}: the pairs file holds no route")
    return pairs


def _route_pairs(args) -> list:
    if args.pairs is not None:
        if args.start or args.goal is not None:
            raise UsageError("give either --pairs or --from/--to, not both")
        return read_pairs(args.pairs)
    if not args.start or args.goal is None:
        raise UsageError("route needs --from X Y and --to X Y (or --pairs FILE)")
    return [(tuple(s), tuple(args.goal)) for s in args.start]


def _emit(text: str, output) -> None:
    """Print ``text``, or write it atomically to ``output``."""
    if output is None:
        print(text, end="" if text.endswith("\n") else "\n")
        return
    from .modelfile import atomic_write

    atomic_write(output, lambda fh: fh.write(text.encode()))
    print(f"wrote {output}", file=sys.stderr)


def cmd_route(args) -> int:
    from .path import paths_to_csv, paths_to_geojson
    from .planner import load, prepare_read

    if args.json and args.format not in ("text", "json"):
        raise UsageError(f"--json and --format {args.format} contradict each other; give one")
    fmt = "json" if args.json else args.format
    if args.output == "-":  # the convention: standard output
        args.output = None
    if args.output is not None:
        _check_output_dir(args.output, inputs=(args.model, args.pairs))
    pairs = _route_pairs(args)
    with light_blas_check():  # the load (a large graph's distances) or first route sets numba up
        t0 = time.perf_counter()
        planner = load(args.model, prepare=False)
        load_s = time.perf_counter() - t0
        # The set-up of this method alone, on two threads (Planner.prepare): 0.7-0.9 s in
        # all on the office at k = 200k where the first route making it on one thread took
        # 0.8-2.0 s (fresh memory is slow to come on this machine).
        t0 = time.perf_counter()
        prepare_read(planner, args.model, (args.method,))
        prepared = time.perf_counter() - t0
        paths, setup = [], []
        from .progress import Progress

        # A bar for a batch of routes (18,000 descent routes took 6 s with no sign of life).
        prog = Progress(not args.quiet and len(pairs) > 1)
        with prog.loop("routes", len(pairs), unit="routes") as advance:
            for i, (s, g) in enumerate(pairs):
                t0 = time.perf_counter()
                try:
                    paths.append(planner.route(s, g, method=args.method,
                                               divergence=args.divergence, taut=not args.raw))
                except OutsideDomainError as err:
                    if not isinstance(pairs, Pairs):
                        raise
                    raise OutsideDomainError(f"{pairs.where[i]}: {err}") from None
                # The route's own time is its seconds; the rest of the call is the set-up its
                # first use needs (point locator, topology, the method's engines), counted
                # with the preparation for the first route.
                setup.append(max(time.perf_counter() - t0 - paths[-1].seconds, 0.0)
                             + (prepared if not setup else 0.0))
                advance()
    ends = [{"start": list(s), "goal": list(g), "load_seconds": load_s,
             "setup_seconds": u} for (s, g), u in zip(pairs, setup)]
    if fmt == "json":
        docs = [{**e, **p.to_dict()} for e, p in zip(ends, paths)]
        # One object for one --from/--to; a list for a pairs file or several --from, however
        # many routes it holds (a one-line pairs file gave an object, breaking a loop over it).
        single = len(docs) == 1 and not isinstance(pairs, Pairs)
        text = json.dumps(docs[0] if single else docs, indent=2)
    elif fmt == "geojson":
        text = json.dumps(paths_to_geojson(paths, properties=ends))
    elif fmt == "csv":
        text = paths_to_csv(paths)
    else:
        text = "\n".join(
            f"{p.method} path {i}: length {p.length:.4g} (raw {p.raw_length:.4g}), {p.hops} hops, "
            f"{p.evaluated} evaluated, stuck {p.stuck}, {p.seconds * 1e3:.2f} ms, "
            f"reached {p.reached}" for i, p in enumerate(paths))
        text += (f"\nmodel loaded in {load_s * 1e3:.0f} ms; set-up on first use (point "
                 f"locator, topology, the method's engines) {sum(setup) * 1e3:.0f} ms")
    _emit(text, args.output)
    return 0 if all(p.reached for p in paths) else 1


def _map_inputs(domain: str) -> list:
    """The files a build reads: the domain's file, and a ROS map's image (as the reader
    resolves it, :func:`divroute.maps.ros.image_of`)."""
    from .maps import ROS_SUFFIXES
    from .maps.ros import image_of

    return [domain, image_of(domain) if Path(domain).suffix.lower() in ROS_SUFFIXES else None]


def _check_output_dir(path, inputs=()) -> None:
    """Fail before the work, not after it, when the output cannot be written: its folder
    does not exist, or it is a directory, a device or a pipe
    (:func:`divroute.modelfile.output_target`), or it is one of the command's ``inputs``
    (which the write would replace)."""
    from .modelfile import output_target

    try:
        output_target(path)
    except ModelFileError as err:
        raise ParameterError(str(err)) from None
    for source in inputs:
        try:
            same = source is not None and os.path.samefile(path, source)
        except OSError:  # either does not exist (yet)
            same = False
        if same:
            raise ParameterError(f"cannot write {path}: it is the input {source}, which the "
                                 "output would replace; name another file")


def _check_figure_path(path: str) -> None:
    if Path(path).suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ParameterError(f"figure file must end in .png, .svg or .pdf, got {path}")


def cmd_plot(args) -> int:
    from .planner import load

    _check_figure_path(args.output)
    _check_output_dir(args.output, inputs=(args.model,))
    if args.goal is None and not args.graph:
        raise UsageError("plot needs --to X Y (a field and paths) or --graph")
    if args.graph:
        ignored = [flag for flag, given in (("--from", args.sources), ("--method", args.method),
                                            ("--raw", args.raw), ("--mesh", args.mesh))
                   if given]
        if ignored:  # the graph's figures draw no paths and no mesh
            raise UsageError(f"{', '.join(ignored)} {'applies' if len(ignored) == 1 else 'apply'}"
                             " to the field and paths figure, not to --graph")
    planner = load(args.model, prepare=False)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_domain, plot_graph, plot_paths, plot_routing_tree, save_figure

    fig, ax = plt.subplots(figsize=(9, 7))
    what = ""
    if args.graph:
        planner.require_graph()
        if args.goal is not None:
            plot_routing_tree(planner, tuple(args.goal), ax, divergence=args.divergence)
            what = "routing tree"
        else:
            plot_domain(planner.domain, ax)
            plot_graph(planner.graph, ax)
            what = "graph"
    else:
        paths = plot_paths(planner, tuple(args.goal), [tuple(s) for s in args.sources], ax,
                           method=args.method or "descent", divergence=args.divergence,
                           show_mesh=args.mesh, show_raw=args.raw)
        what = f"{len(paths)} path{'' if len(paths) == 1 else 's'}"
    if planner.params.get("y_down"):
        ax.invert_yaxis()  # a Moving AI map, drawn as its file reads
    save_figure(fig, args.output)
    print(f"wrote {args.output} ({what})")
    return 0


def cmd_check(args) -> int:
    from .planner import load

    planner = load(args.model, prepare=False)
    rep = planner.check_greedy()
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print(f"{rep['m']} sites: {rep['pairs_checked']:,} ordered pairs checked for property "
              f"(7), {len(rep['violations'])} violations; {rep['pairs_routed']:,} pairs routed "
              f"greedily, {len(rep['routing_failures'])} failures (max {rep['max_hops']} hops)")
        for s, t in (rep["violations"] + rep["routing_failures"])[:50]:
            print(f"  site {s} -> target {t}")
    return 0 if rep["ok"] else 1


def cmd_export(args) -> int:
    from .planner import load

    _check_output_dir(args.output, inputs=(args.model,))
    if Path(args.output).suffix.lower() != ".npz":
        raise ParameterError(f"TABLE must end in .npz (a routing table is a numpy archive), "
                             f"got {args.output}")
    planner = load(args.model, prepare=False)
    path = planner.export_table(args.output)
    g = planner.graph
    print(f"wrote {path}: {g.m} sites x {g.coords.shape[1]} coords, {len(g.edges)} edges "
          f"({g.coords.size + g.points.size:,} real values)")
    return 0


def cmd_scen(args) -> int:
    from .batch import map_planners, scen_command, single_pair
    from .maps.movingai import check_scenarios_fit, read_movingai_grid, read_scenarios
    from .planner import load
    from .scenarios import run_scenarios, scenarios_markdown

    build_options = {"vertices": 100_000 if args.vertices is None else args.vertices,
                     "coords": args.coords, "sites": 400 if args.sites is None else args.sites,
                     "water": args.water or "blocked"}
    many = args.resume or any(v is not None for v in (args.scen_dir, args.out, args.workers,
                                                      args.scheduler, args.summarize))
    if args.resume and args.out is None:
        raise UsageError("--resume continues a results file: give it with --out")
    if args.summarize is not None and (args.inputs or args.out or args.resume
                                       or args.workers is not None or args.scheduler):
        raise UsageError("--summarize reads a results file: give no MAP, --out, --resume, "
                         "--workers or --scheduler with it")
    if len(args.inputs) == 1 and Path(args.inputs[0]).suffix.lower() == ".npz":
        raise UsageError(f"a model runs with its scenario file: divroute scen {args.inputs[0]} "
                         "SCEN")
    single = single_pair(args.inputs, batch_options=many)
    if single is None:
        if not args.inputs and args.summarize is None:
            raise UsageError("scen needs MAP [MAP ...] (or MAP_OR_MODEL SCEN, or --summarize "
                             "RESULTS)")
        return scen_command(args.inputs, scen_dir=args.scen_dir, out=args.out,
                            resume=args.resume, workers=args.workers, scheduler=args.scheduler,
                            summarize_path=args.summarize, as_json=args.json,
                            output=args.output, method=args.method, divergence=args.divergence,
                            build_options=build_options,
                            progress=not args.quiet)
    map_path, scen_path = single
    if args.output == "-":
        args.output = None
    if args.output is not None:
        _check_output_dir(args.output, inputs=(map_path, scen_path))
    scenarios = read_scenarios(scen_path)
    if not scenarios:  # (a batch skips such a map; one pair has nothing else to do)
        raise ParameterError(f"{scen_path}: no scenarios after its version line")
    suffix = Path(map_path).suffix.lower()
    if suffix == ".npz":
        given = [f for f, v in (("--vertices", args.vertices), ("--coords", args.coords),
                                ("--water", args.water)) if v is not None]
        if given:  # a model is built already: these would be ignored
            raise UsageError(f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} "
                             f"when building from a .map, not to the model {map_path}")
        planner = load(map_path, prepare=False)
        _check_model_fits(planner, map_path, scenarios, scen_path)
        if args.sites is not None and (planner.graph is not None or args.method != "graph"):
            raise UsageError("--sites builds a routing graph for --method graph on a model "
                             "without one; "
                             + (f"{map_path} has one already" if planner.graph is not None
                                else f"--method is {args.method}"))
    elif suffix == ".map":
        grid = read_movingai_grid(map_path, water=build_options["water"])
        check_scenarios_fit(scenarios, grid, str(scen_path), map_name=Path(map_path).name)
        # One planner per component that holds a start, the vertices and sites shared by area
        # (a map's free space is often several islands or closed rooms).
        planner = map_planners(grid, scenarios, method=args.method,
                               vertices=build_options["vertices"], coords=args.coords,
                               sites=build_options["sites"], progress=not args.quiet,
                               source=scen_path)
    else:
        raise ParameterError(f"MAP_OR_MODEL must be a Moving AI .map or a model .npz, got "
                             f"{map_path}")
    if args.method == "graph" and not isinstance(planner, list) and planner.graph is None:
        planner.build_graph(build_options["sites"])
    report = run_scenarios(planner, scenarios, method=args.method,
                           divergence=args.divergence, progress=not args.quiet)
    text = json.dumps(report, indent=2) if args.json else scenarios_markdown(report)
    _emit(text, args.output)
    return 0


def _check_model_fits(planner, path, scenarios, scen_path="scenarios") -> None:
    """A model meets a scenario file only if it was made from a Moving AI map of the
    scenarios' size (scenarios give map cells): the size it recorded when built from the
    .map, or else its domain lying within that map's grid; otherwise every route would fail,
    or go between the wrong points."""
    size = planner.params.get("map_size")
    for s in scenarios:
        if size is not None and (s.width, s.height) != tuple(int(v) for v in size):
            raise ParameterError(
                f"{scen_path}:{s.line}: the scenario is for a {s.width}x{s.height} map (width x "
                f"height), but {path} was built from a {size[0]}x{size[1]} map")
        x0, y0, x1, y1 = planner.domain.bounds
        tol = 1e-9 * max(s.width, s.height)
        if size is None and not (x0 >= -tol and y0 >= -tol and x1 <= s.width + tol
                                 and y1 <= s.height + tol):
            raise ParameterError(
                f"{scen_path}:{s.line}: the scenario is for a {s.width}x{s.height} map (width x "
                f"height), but the domain of {path} spans x {x0:g}..{x1:g}, y {y0:g}..{y1:g}: "
                "not a model of that map (run the .map itself: divroute scen MAP.map SCEN)")
    if size is None and scenarios:
        # A model of another map may fit in the grid's box: where no scenario has both ends
        # in its free space, every route would fail.
        import numpy as np

        ends = np.array([[s.start, s.goal] for s in scenarios], dtype=np.float64)
        inside = planner.domain.contains(ends.reshape(-1, 2)).reshape(-1, 2).all(axis=1)
        if not inside.any():
            raise ParameterError(
                f"none of the {len(scenarios)} scenarios has its start and goal in the free "
                f"space of {path}: not a model of their map (run the .map itself: divroute "
                "scen MAP.map SCEN)")
    if planner.params.get("map_file"):  # built from a .map: the scenarios should name it
        from .maps.movingai import warn_other_map

        warn_other_map(scenarios, planner.params["map_file"], f"the scenarios for {path}")


def cmd_bench(args) -> int:
    from . import bench

    result = bench.run(vertices=args.vertices, pairs=args.pairs, quick=args.quick,
                       out_dir=args.out, suffix="_quick" if args.quick else "")
    print(result["markdown"])
    print(f"wrote {Path(args.out) / ('compare' + ('_quick' if args.quick else '') + '.md')}")
    return 0


def cmd_gallery(args) -> int:
    from . import gallery

    rows = gallery.describe()
    if args.json:
        print(
            json.dumps(
                [{"name": n, "description": d, "holes": h, "vertices": v} for n, d, h, v in rows],
                indent=2,
            )
        )
        return 0
    width = max(len(r[0]) for r in rows)
    for name, desc, holes, nv in rows:
        default = " (default)" if name == gallery.DEFAULT else ""
        print(f"{name:{width}s}  {holes:2d} holes  {nv:4d} vertices  {desc}{default}")
    return 0


def cmd_demo(args) -> int:
    from .demo import run_demo

    if args.serve:
        _check_serve_args(args)
    elif (args.host, args.port, args.workers) != ("127.0.0.1", 8000, None):
        raise UsageError("--host, --port and --workers apply only with --serve")

    planner, written, paths, check = run_demo(args.domain, args.out, vertices=args.vertices,
                                              coords=args.coords, sites=args.sites,
                                              progress=not args.quiet)
    t = planner.timings
    print(f"{planner!r}")
    print(f"  mesh {t.get('mesh', 0):.2f} s, factor {t.get('factor', 0):.2f} s, "
          f"solve {t.get('solve', 0):.2f} s")
    for p in paths:
        print(f"  {p!r}")
    print(f"  greedy check: {check['pairs_checked']:,} pairs, {len(check['violations'])} "
          f"violations")
    print(f"wrote {', '.join(map(str, written[:-1]))} and {written[-1]}")
    if args.serve:
        _serve({Path(written[-1]).stem: planner}, args)
    return 0


def _check_serve_args(args) -> None:
    """Refuse, before any model is built or loaded, what `serve` would refuse later."""
    try:
        import divroute.serve  # noqa: F401 - the [serve] extra
    except ImportError as exc:
        raise ParameterError(f"{exc}") from None
    if not 0 <= args.port <= 65535:
        raise ParameterError(f"--port must be between 0 and 65535, got {args.port}")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be at least 1, got {args.workers}")


def _serve(models: dict, args) -> None:
    """Serve ``models`` (name -> planner or path) until interrupted."""
    from .serve import bind, create_app, serve

    app = create_app(models, workers=args.workers)
    sock = bind(args.host, args.port)  # a port in use fails here, in one line
    host, port = sock.getsockname()[:2]
    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}"
    print(f"serving {', '.join(app.state.models)} at {url}/ (API docs at {url}/docs); "
          f"Ctrl-C stops", flush=True)
    try:
        serve(app, sock=sock, log_level="warning" if args.quiet else "info")
    except KeyboardInterrupt:  # uvicorn stopped gracefully, then passed the Ctrl-C on
        pass
    print("divroute serve: stopped", flush=True)


def cmd_serve(args) -> int:
    from .planner import load

    _check_serve_args(args)
    from .serve import NAME_PATTERN

    names: dict[str, str] = {}
    for path in args.models:
        stem = Path(path).stem
        if stem in names:
            raise UsageError(f"two models would be named {stem!r} ({names[stem]} and {path}); "
                             f"rename one file")
        if not NAME_PATTERN.match(stem):
            raise ParameterError(f"{path}: a model is named by its file stem, which may hold "
                                 f"only letters, digits, '_', '.' and '-'")
        names[stem] = path
    models = {}
    for name, path in names.items():
        t0 = time.perf_counter()
        models[name] = load(path)
        if not args.quiet:
            print(f"loaded {name}: {models[name]!r} in {time.perf_counter() - t0:.1f} s",
                  flush=True)
    _serve(models, args)
    return 0


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line of the command's voice (not Python's file:line and source)."""
    print(f"divroute: warning: {message}", file=sys.stderr if file is None else file)


#: The library's spellings of options in its messages, and the command line's.
_CLI_TERMS = (
    (re.compile(r"\bmax_segment_length\b"), "--max-segment-length"),
    (re.compile(r"\bpartition=(?:'([a-z]+)'|([a-z]+))"), r"--partition \1\2"),
    (re.compile(r"\bbasis=(?:'([a-z]+)'|([a-z]+))"), r"--basis \1\2"),
    (re.compile(r"'gaussian', or no width\)"), "gaussian, or no --width)"),
    (re.compile(r"^width applies"), "--width applies"),
    (re.compile(r"rebuild it with build_graph\(m, divergence=\.\.\.\)"),
     "rebuild it: divroute build ... --sites M --divergence NAME"),
)


def in_cli_terms(message: str) -> str:
    """A library message with its option spellings (``max_segment_length``,
    ``partition='edges'``, ``build_graph(...)``) as the command line's flags."""
    for pattern, repl in _CLI_TERMS:
        message = pattern.sub(repl, message)
    return message


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        if not args.debug:
            # divroute's own warnings are lines of the command's output, whatever filters
            # the caller set (a test runner's "error" among them).
            warnings.simplefilter("default", DivrouteWarning)
            warnings.showwarning = _show_warning
        return _run(args)


def _from_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised from a KeyboardInterrupt, however many times wrapped."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _run(args) -> int:
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a pipe's buffer goes out here, inside the handler, not at exit
        return code
    except BrokenPipeError:
        # The reader went away (divroute inspect ... | head): stop quietly, as a pipeline
        # expects, and keep Python from reporting the pipe again when it flushes at exit.
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141  # 128 + SIGPIPE, what a shell reports for a command killed by the pipe
    except UsageError as exc:
        print(f"divroute {args.command}: usage error: {exc}", file=sys.stderr)
        return 2
    except DivrouteError as exc:
        if args.debug:
            raise
        print(f"divroute: error: {in_cli_terms(str(exc))}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("divroute: interrupted", file=sys.stderr)
        return 130
    except SystemError as exc:
        # Ctrl-C while compiled code called back into Python (numba boxing a result): numba
        # reports the KeyboardInterrupt as "returned a result with an exception set", one
        # SystemError for each call it went through.
        if not _from_interrupt(exc):
            raise
        print("divroute: interrupted", file=sys.stderr)
        return 130
    except (OSError, MemoryError) as exc:
        if args.debug:
            raise
        print(f"divroute: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
