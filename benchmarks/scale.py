"""Scale limits: a build at k = 1,000,000 with n = 50 and a routing graph of m = 5,000 sites.

Reports the seconds and the peak resident memory (``ru_maxrss``, the high-water mark so far)
after every stage: meshing, factorisation, solves, routing graph, the greedy check, saving and
loading the model, and query times; then checks that the full-coordinate mode (CGH17)
refuses up front with its memory estimate. Each configuration runs in a fresh process so its
peak memory is its own.

Prints markdown and writes ``results/scale.{md,json}``.

Usage::

    python benchmarks/scale.py [--vertices 1000000] [--coords 50] [--sites 5000] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
RESULTS = HERE / "results"


def peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def child(domain: str, vertices: int, coords: int, sites: int, queries: int) -> dict:
    import numpy as np

    import divroute
    from divroute.errors import ResourceLimitError
    from divroute.gallery import points_inside

    out: dict = {"domain": domain, "vertices_target": vertices, "coords": coords,
                 "sites": sites, "stages": []}

    def stage(name, seconds, **extra):
        out["stages"].append({"stage": name, "seconds": round(seconds, 3),
                              "peak_gib": round(peak_gib(), 3), **extra})
        print(f"  {name}: {seconds:.2f} s, peak {peak_gib():.2f} GiB", file=sys.stderr,
              flush=True)

    stage("start (imports)", 0.0)
    t = time.perf_counter()
    p = divroute.build(domain, vertices=vertices, coords=coords, progress=True)
    total = time.perf_counter() - t
    out["vertices"] = int(p.n_vertices)
    out["boundary_vertices"] = int(len(p.mesh.boundary))
    for key in ("mesh", "factor", "solve"):
        stage(f"build: {key}", float(p.timings.get(key) or 0.0))
    stage("build: total", total, coordinates_gib=round(p.coordinates.nbytes / 2**30, 3))
    t = time.perf_counter()
    g = p.build_graph(sites)
    stage("routing graph", time.perf_counter() - t, augmented_edges=int(g.stats["augmented_edges"]),
          geodesic_edges=int(g.stats["geodesic_edges"]))
    t = time.perf_counter()
    rep = p.check_greedy()
    stage("greedy check", time.perf_counter() - t, pairs_checked=int(rep["pairs_checked"]),
          pairs_routed=int(rep["pairs_routed"]), violations=len(rep["violations"]),
          routing_failures=len(rep["routing_failures"]), ok=bool(rep["ok"]))
    pts = points_inside(p.domain, 2 * queries, seed=3)
    pairs = list(zip(pts[:queries], pts[queries:]))
    for method in ("mesh", "graph", "descent"):
        p.route(*pairs[0], method=method)  # kernels loaded, untimed
        ms, ok = [], 0
        for a, b in pairs:
            r = p.route(a, b, method=method)
            ms.append(r.seconds * 1e3)
            ok += bool(r.reached)
        stage(f"query: {method}", 0.0, median_ms=round(statistics.median(ms), 3),
              reached=f"{ok}/{len(pairs)}")
    t = time.perf_counter()
    p.distance_field(pairs[0][1])
    stage("one-to-all field (first, includes the transform)", time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.npz"
        t = time.perf_counter()
        p.save(path)
        stage("save model", time.perf_counter() - t,
              file_mib=round(path.stat().st_size / 2**20, 1))
        t = time.perf_counter()
        q = divroute.load(path)
        stage("load model", time.perf_counter() - t)
        del q
    t = time.perf_counter()
    try:
        p.route(*pairs[0], method="full")
        refusal = "NOT REFUSED"
    except ResourceLimitError as err:
        refusal = str(err)
    stage("full coordinates (CGH17)", time.perf_counter() - t, refusal=refusal)
    out["full_refusal"] = refusal
    out["peak_gib"] = round(peak_gib(), 3)
    _ = np  # numpy imported for the gallery helpers
    return out


def markdown(res: dict, machine: str) -> str:
    lines = [f"# Scale: {res['domain']} at k = {res['vertices']:,}, n = {res['coords']}, "
             f"m = {res['sites']:,}", "", f"Machine: {machine}. Peak = resident high-water "
             "mark of the process so far (ru_maxrss).", "",
             f"{res['boundary_vertices']:,} boundary vertices.", "",
             "| stage | seconds | peak GiB | details |", "|---|---|---|---|"]
    for s in res["stages"]:
        extra = ", ".join(f"{k} {v}" for k, v in s.items()
                          if k not in ("stage", "seconds", "peak_gib"))
        lines.append(f"| {s['stage']} | {s['seconds']:.2f} | {s['peak_gib']:.2f} | {extra} |")
    lines += ["", f"Overall peak: {res['peak_gib']:.2f} GiB (limit 24 GB).", "",
              f"Full coordinates: {res['full_refusal']}", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", default="office")
    ap.add_argument("--vertices", type=int, default=1_000_000)
    ap.add_argument("--coords", type=int, default=50)
    ap.add_argument("--sites", type=int, default=5000)
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--quick", action="store_true", help="k = 50k, m = 500 (a smoke run)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.quick:
        args.vertices, args.sites, args.queries = 50_000, 500, 20
    if args.child:
        print(json.dumps(child(args.domain, args.vertices, args.coords, args.sites,
                               args.queries)))
        return
    cmd = [sys.executable, __file__, "--child", "--domain", args.domain, "--vertices",
           str(args.vertices), "--coords", str(args.coords), "--sites", str(args.sites),
           "--queries", str(args.queries)]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, check=True)
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    machine = (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
               f"Python {platform.python_version()}")
    res["machine"] = machine
    md = markdown(res, machine)
    print(md)
    RESULTS.mkdir(exist_ok=True)
    suffix = "_quick" if args.quick else ""
    (RESULTS / f"scale{suffix}.md").write_text(md)
    (RESULTS / f"scale{suffix}.json").write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
