"""The ``divroute`` command line: a thin layer over the planner.

Errors print one line (``divroute: error: ...``) and exit 1; usage errors exit 2; ``--debug``
shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
from pathlib import Path

from . import __version__
from .errors import DivrouteError, ParameterError

ROUTE_METHODS = ("mesh", "descent")
DIVERGENCES = ["kl", "rkl", "hellinger", "chi2", "l2"]

EPILOG = textwrap.dedent("""\
    examples:
      divroute gallery
      divroute build office --vertices 200000 --coords 30 -o office.npz
      divroute inspect office.npz --at 3.0 2.5 --json
      divroute route office.npz --from 1 1 --to 18 10 --method descent
      divroute plot office.npz --to 18 10 --from 1 1 -o paths.png
      divroute demo
    """)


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
                           """),
    )
    b.add_argument(
        "domain",
        metavar="DOMAIN",
        help="a gallery name (see `divroute gallery`) or a GeoJSON / WKT file",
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
        default=30,
        metavar="N",
        help="number of reduced coordinates (default 30)",
    )
    b.add_argument("--partition", choices=["uniform", "edges"], default="uniform")
    b.add_argument(
        "--max-segment-length",
        type=float,
        default=None,
        metavar="L",
        help="with --partition edges: split edges longer than L",
    )
    b.add_argument("--basis", choices=["box", "tent", "gaussian"], default="box")
    b.add_argument(
        "--width", type=float, default=None, help="basis width in segment lengths (tent, gaussian)"
    )
    b.add_argument(
        "--divergence",
        choices=["kl", "rkl", "hellinger", "chi2", "l2"],
        default="kl",
        help="default divergence of queries (default kl)",
    )
    b.add_argument("--seed", type=int, default=0)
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
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=cmd_gallery)

    d = sub.add_parser(
        "demo",
        parents=[common],
        formatter_class=_formatter,
        help="build the default domain and draw its distance field",
        epilog=textwrap.dedent("""\
                           examples:
                             divroute demo
                             divroute demo --vertices 20000 --out /tmp/demo
                           """),
    )
    d.add_argument("--domain", default=None, help="gallery name (default: office)")
    d.add_argument("--vertices", type=int, default=200_000, metavar="K")
    d.add_argument("--coords", type=int, default=30, metavar="N")
    d.add_argument("--out", default="divroute-demo", help="output folder (default ./divroute-demo)")
    d.set_defaults(func=cmd_demo)
    return p


def _progress(args) -> bool:
    return not args.quiet and sys.stderr.isatty() or (not args.quiet and _force_progress())


def _force_progress() -> bool:
    import os

    return os.environ.get("DIVROUTE_PROGRESS", "") == "1"


def cmd_build(args) -> int:
    from .planner import build

    domain = args.domain
    planner = build(
        domain,
        vertices=args.vertices,
        coords=args.coords,
        partition=args.partition,
        basis=args.basis,
        width=args.width,
        divergence=args.divergence,
        seed=args.seed,
        max_segment_length=args.max_segment_length,
        progress=not args.quiet,
    )
    planner.save(args.output)
    t = planner.timings
    print(
        f"wrote {args.output}: {planner.n_vertices:,} vertices, {planner.n_coords} coords, "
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
        "min_angle_degrees": round(m.min_angle(), 3),
        "timings": planner.timings,
    }


def cmd_inspect(args) -> int:
    from .planner import load

    planner = load(args.model)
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


def cmd_route(args) -> int:
    from .planner import load

    planner = load(args.model)
    path = planner.route(tuple(args.start), tuple(args.goal), method=args.method,
                         divergence=args.divergence)
    fmt = "json" if args.json else args.format
    if fmt == "json":
        print(json.dumps(path.to_dict(), indent=2))
    elif fmt == "geojson":
        print(json.dumps(path.to_geojson(), indent=2))
    else:
        print(f"{path.method} path: length {path.length:.4g}, {path.hops} hops, "
              f"{path.evaluated} evaluated, stuck {path.stuck}, "
              f"{path.seconds * 1e3:.2f} ms, reached {path.reached}")
    return 0


def _check_figure_path(path: str) -> None:
    if Path(path).suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ParameterError(f"figure file must end in .png, .svg or .pdf, got {path}")


def cmd_plot(args) -> int:
    from .planner import load

    _check_figure_path(args.output)
    planner = load(args.model)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_paths, save_figure

    fig, ax = plt.subplots(figsize=(9, 7))
    paths = plot_paths(planner, tuple(args.goal), [tuple(s) for s in args.sources], ax,
                       method=args.method, divergence=args.divergence, show_mesh=args.mesh)
    save_figure(fig, args.output)
    print(f"wrote {args.output} ({len(paths)} paths)")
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
    from . import gallery
    from .planner import build

    name = args.domain or gallery.DEFAULT
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    planner = build(name, vertices=args.vertices, coords=args.coords, progress=not args.quiet)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_paths, plot_planner_field, save_figure

    pts = gallery.points_inside(planner.domain, 7, seed=1)
    target, sources = pts[0], pts[1:]
    fig, ax = plt.subplots(figsize=(9, 6))
    plot_planner_field(planner, target, ax)
    ax.set_title(f"{name}: KL distance to the red target (n = {planner.n_coords}, "
                 f"k = {planner.n_vertices:,})")
    field_png = out / "field.png"
    save_figure(fig, field_png)
    fig, ax = plt.subplots(figsize=(9, 6))
    paths = plot_paths(planner, target, sources, ax, method="descent")
    ax.set_title("gradient-descent paths (black) from the green sources; saddles in magenta")
    paths_png = out / "paths.png"
    save_figure(fig, paths_png)
    mesh_paths = [planner.route(s, target, method="mesh") for s in sources]
    planner.save(out / "model.npz")
    lines = [f"# divroute demo: {name}", "", f"`{planner!r}`", "",
             "| source | method | length | hops | evaluated | stuck | ms |",
             "|---|---|---|---|---|---|---|"]
    for s, pd, pm in zip(sources, paths, mesh_paths):
        for p in (pd, pm):
            lines.append(f"| ({s[0]:.2f}, {s[1]:.2f}) | {p.method} | {p.length:.3f} | "
                         f"{p.hops} | {p.evaluated} | {p.stuck} | {p.seconds * 1e3:.2f} |")
    lines += ["", "![field](field.png)", "", "![paths](paths.png)", ""]
    report = out / "report.md"
    from .modelfile import atomic_write

    atomic_write(report, lambda fh: fh.write("\n".join(lines).encode()))
    t = planner.timings
    print(f"{planner!r}")
    print(f"  mesh {t.get('mesh', 0):.2f} s, factor {t.get('factor', 0):.2f} s, "
          f"solve {t.get('solve', 0):.2f} s")
    for p in paths + mesh_paths:
        print(f"  {p!r}")
    print(f"wrote {field_png}, {paths_png}, {report} and {out / 'model.npz'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DivrouteError as exc:
        if args.debug:
            raise
        print(f"divroute: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("divroute: interrupted", file=sys.stderr)
        return 130
    except (OSError, MemoryError) as exc:
        if args.debug:
            raise
        print(f"divroute: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
