"""Fig. 10: every planner on the same mesh and the same query pairs (see divroute.bench).

Default: the office floor plan at k = 200,000 with 200 seeded pairs, then the gallery's
multiply-connected domains; ``--quick`` runs a small mesh in seconds (CI runs it through
``divroute bench compare --quick``).  Prints markdown and writes
``results/compare.{md,json}`` (``compare_quick`` with --quick).

Usage::

    python benchmarks/compare.py [--vertices 200000] [--pairs 200] [--quick]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from divroute import bench  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--coords", type=int, default=30)
    ap.add_argument("--sites", type=int, default=400)
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--domains", nargs="+", default=["office", "holes3", "holes5"])
    ap.add_argument("--methods", nargs="+", default=list(bench.METHODS))
    ap.add_argument("--quick", action="store_true", help="a small mesh, for CI and a first look")
    args = ap.parse_args(argv)
    result = bench.run(vertices=args.vertices, coords=args.coords, sites=args.sites,
                       pairs=args.pairs, domains=args.domains, methods=args.methods,
                       quick=args.quick, out_dir=HERE / "results",
                       suffix="_quick" if args.quick else "")
    print(result["markdown"])


if __name__ == "__main__":
    main()
