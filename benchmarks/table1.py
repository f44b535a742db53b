"""Reproduce Table 1 of the paper: reduced coordinates against full coordinates (CGH17).

For gallery domains at k = 200,000 and n in {10, 20, 30, 50}: preprocessing (factor + solve)
seconds, the online one-to-all KL field (fast float32 product, and side by side the plain
float64 elementwise formula on the same coordinates, with their ratio), and memory.  For full
coordinates (one per boundary vertex, float32): the same columns.  Finally every sparse
Cholesky backend, each in its own process, on the office domain's Dirichlet Laplacian.

Prints markdown and writes ``results/table1.{md,json}``.

Usage::

    python benchmarks/table1.py [--vertices 200000] [--domains office holes5 ...] [--no-full]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
sys.path.insert(0, str(HERE))

import divroute  # noqa: E402
from divroute.coordinates import HarmonicSolver, full_kernel_bytes, full_poisson_kernel  # noqa: E402
from divroute.laplacian import cotangent_laplacian, dirichlet_split  # noqa: E402

RESULTS = HERE / "results"
DOMAINS = ("nonconvex", "spiral", "holes3", "holes5", "office")
NS = (10, 20, 30, 50)


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def naive_kl(y, Phi):
    """The plain formula (4) for KL, float64, elementwise: what the paper's 61 ms times."""
    with np.errstate(all="ignore"):
        return np.sum(y * -np.log(Phi / y), axis=1)


def targets(planner, count=9, seed=0):
    rng = np.random.default_rng(seed)
    interior = np.flatnonzero(~planner.mesh.is_boundary)
    return rng.choice(interior, size=count, replace=False)


def reduced_row(name, n, k, repeats):
    t0 = time.perf_counter()
    p = divroute.build(name, vertices=k, coords=n)
    total = time.perf_counter() - t0
    fe = p.field_evaluator("kl")
    T = targets(p)
    fast = statistics.median(median_time(lambda t=t: fe.field(p.coordinates[t]), repeats)
                             for t in T)
    naive = statistics.median(median_time(lambda t=t: naive_kl(p.coordinates[t], p.coordinates),
                                          max(3, repeats // 3)) for t in T[:3])
    # Accuracy of the fast field against the naive one (relative to its largest finite value).
    worst = 0.0
    for t in T:
        a, b = fe.field(p.coordinates[t]), naive_kl(p.coordinates[t], p.coordinates)
        fin = np.isfinite(b)
        worst = max(worst, float(np.abs(a[fin] - b[fin]).max() / b[fin].max()))
    return p, {
        "domain": name, "n": p.n_coords, "k": p.n_vertices,
        "boundary_vertices": int(len(p.mesh.boundary)),
        "mesh_s": p.timings["mesh"], "factor_s": p.timings["factor"],
        "solve_s": p.timings["solve"],
        "preprocessing_s": p.timings["factor"] + p.timings["solve"],
        "build_total_s": total,
        "online_fast_s": fast, "online_naive_s": naive, "naive_over_fast": naive / fast,
        "fast_max_rel_error": worst,
        "coords_float64_MB": p.coordinates.nbytes / 1e6,
        "transform_float32_MB": fe.nbytes / 1e6,
        "transform_bytes_per_kn": fe.nbytes / (p.n_vertices * p.n_coords),
        "backend": p.params["backend"],
    }


def full_row(planner, repeats, limit):
    mesh = planner.mesh
    need = full_kernel_bytes(mesh)
    row = {"domain": planner.domain.name, "n": int(len(mesh.boundary)), "k": mesh.n_vertices,
           "estimate_MB": need / 1e6}
    if need > limit:
        row["skipped"] = f"needs {need / 2**30:.1f} GiB > limit {limit / 2**30:.1f} GiB"
        return row
    t0 = time.perf_counter()
    solver = HarmonicSolver(mesh)
    fac = time.perf_counter() - t0
    t0 = time.perf_counter()
    K = full_poisson_kernel(solver, memory_limit=limit)
    solve = time.perf_counter() - t0
    T = targets(planner, 5)
    Y = K[T].astype(np.float64)
    row.update({"factor_s": fac, "solve_s": solve, "preprocessing_s": fac + solve,
                "memory_float32_MB": K.nbytes / 1e6, "memory_float64_MB": 2 * K.nbytes / 1e6})
    # Online: the naive float64-by-row formula would need 2x the memory; time it on the
    # float32 kernel in row chunks (elementwise), then the fast product on log K.
    def naive(y, K=K):
        out = np.empty(len(K))
        with np.errstate(all="ignore"):
            for a in range(0, len(K), 20000):
                Z = K[a:a + 20000].astype(np.float64)
                out[a:a + 20000] = np.sum(y * -np.log(Z / y), axis=1)
        return out

    row["online_naive_s"] = statistics.median(median_time(lambda y=y: naive(y), 1) for y in Y[:2])
    with np.errstate(all="ignore"):
        np.log(K, out=K)
    L = np.asfortranarray(K)
    del K
    with np.errstate(all="ignore"):
        c = [float(np.sum(y[y > 0] * np.log(y[y > 0]))) for y in Y]
    row["online_fast_s"] = statistics.median(
        median_time(lambda y=y, cc=cc, L=L: cc - L @ y.astype(np.float32), repeats)
        for y, cc in zip(Y, c))
    del L
    return row


def backend_rows(planner, repeats):
    import cholesky_backends as cb

    L = cotangent_laplacian(planner.mesh.vertices, planner.mesh.triangles)
    L_II, _, _, _ = dirichlet_split(L, planner.mesh.boundary)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "L_II.npz")
        sp.save_npz(path, L_II.tocsc())
        for label, backend, env in cb.RUNS:
            try:
                row = cb.run_child(["--worker", backend, "--matrix", path, "--repeats",
                                    str(repeats)], env)
            except RuntimeError as exc:
                rows.append({"label": label, "error": str(exc).splitlines()[-1]})
                continue
            row["label"] = label
            rows.append(row)
    return rows


def machine():
    import importlib.metadata as md

    def v(d):
        try:
            return md.version(d)
        except md.PackageNotFoundError:
            return None

    return {"cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__,
            "scipy": v("scipy"), "sksparse-minimal": v("sksparse-minimal"),
            "cholespy": v("cholespy"), "triangle": v("triangle")}


def markdown(result):
    out = ["# Table 1: reduced vs full coordinates", "",
           f"Machine: {result['machine']['cores']} cores, Python {result['machine']['python']}, "
           f"numpy {result['machine']['numpy']}; k = {result['vertices']:,} target vertices; "
           "medians. Online = KL distance from one target to every vertex.", "",
           "| domain | n | k | boundary | preprocessing s (factor + solve) | online fast s | "
           "online naive s | naive / fast | fast max rel. err | coords MB (f64) | "
           "transform MB (f32) | bytes / (k n) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["reduced"]:
        out.append(f"| {r['domain']} | {r['n']} | {r['k']:,} | {r['boundary_vertices']:,} | "
                   f"{r['preprocessing_s']:.3f} ({r['factor_s']:.2f} + {r['solve_s']:.2f}) | "
                   f"{r['online_fast_s'] * 1e3:.2f} ms | {r['online_naive_s'] * 1e3:.1f} ms | "
                   f"{r['naive_over_fast']:.1f}x | {r['fast_max_rel_error']:.1e} | "
                   f"{r['coords_float64_MB']:.1f} | {r['transform_float32_MB']:.1f} | "
                   f"{r['transform_bytes_per_kn']:.2f} |")
    if result.get("full"):
        out += ["", "## Full coordinates (CGH17: one per boundary vertex, float32 storage)", "",
                "| domain | n (= boundary vertices) | k | preprocessing s | online fast s | "
                "online naive s | memory MB (f32) | as float64 MB |",
                "|---|---|---|---|---|---|---|---|"]
        for r in result["full"]:
            if "skipped" in r:
                out.append(f"| {r['domain']} | {r['n']:,} | {r['k']:,} | skipped: "
                           f"{r['skipped']} | | | {r['estimate_MB']:.0f} (estimate) | |")
                continue
            out.append(f"| {r['domain']} | {r['n']:,} | {r['k']:,} | {r['preprocessing_s']:.1f} "
                       f"| {r['online_fast_s']:.3f} | {r['online_naive_s']:.2f} | "
                       f"{r['memory_float32_MB']:.0f} | {r['memory_float64_MB']:.0f} |")
    if result.get("backends"):
        out += ["", f"## Sparse Cholesky backends on {result['backend_domain']}'s L_II "
                "(each in its own process)", "",
                "| backend | factor s | solve 30 RHS s | solve 64 RHS s | factor + 30 RHS s |",
                "|---|---|---|---|---|"]
        for r in result["backends"]:
            if "error" in r:
                out.append(f"| {r['label']} | failed: {r['error']} | | | |")
                continue
            s = r["solve_seconds"]
            out.append(f"| {r['label']} | {r['factor_seconds']:.3f} | {s['30']:.3f} | "
                       f"{s['64']:.3f} | {r['factor_seconds'] + s['30']:.3f} |")
    t = result["targets"]
    out += ["", "## Targets", "",
            f"* one-to-all at k = 200k, n = 30 at least 20x faster than the naive formula: "
            f"{t['ratio_n30']}",
            f"* preprocessing at k = 200k, n = 30 at most 2.5 s: {t['pre_n30']}",
            f"* each stored transform at most 4 bytes x k x n: {t['bytes']}", ""]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=200_000)
    ap.add_argument("--domains", nargs="+", default=list(DOMAINS))
    ap.add_argument("--ns", nargs="+", type=int, default=list(NS))
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--no-full", action="store_true")
    ap.add_argument("--no-backends", action="store_true")
    ap.add_argument("--full-limit-gib", type=float, default=9.0)
    args = ap.parse_args(argv)
    result = {"machine": machine(), "vertices": args.vertices, "reduced": [], "full": [],
              "backends": []}
    planners30 = {}
    for name in args.domains:
        for n in args.ns:
            p, row = reduced_row(name, n, args.vertices, args.repeats)
            result["reduced"].append(row)
            print(f"{name} n={n}: pre {row['preprocessing_s']:.2f} s, fast "
                  f"{row['online_fast_s'] * 1e3:.2f} ms, naive {row['online_naive_s'] * 1e3:.1f}"
                  f" ms ({row['naive_over_fast']:.1f}x)", flush=True)
            if n == 30 or (30 not in args.ns and n == args.ns[-1]):
                planners30[name] = p
    if not args.no_full:
        for name, p in planners30.items():
            row = full_row(p, 5, int(args.full_limit_gib * 2**30))
            result["full"].append(row)
            print(f"{name} full: {row}", flush=True)
    if not args.no_backends and planners30:
        name = "office" if "office" in planners30 else next(iter(planners30))
        result["backend_domain"] = name
        result["backends"] = backend_rows(planners30[name], 3)
    n30 = [r for r in result["reduced"] if r["n"] == 30]
    result["targets"] = {
        "ratio_n30": ", ".join(f"{r['domain']} {r['naive_over_fast']:.0f}x" for r in n30),
        "pre_n30": ", ".join(f"{r['domain']} {r['preprocessing_s']:.2f} s" for r in n30),
        "bytes": f"max {max(r['transform_bytes_per_kn'] for r in result['reduced']):.2f} "
                 "bytes per k n",
    }
    md = markdown(result)
    print()
    print(md)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "table1.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / "table1.md").write_text(md)


if __name__ == "__main__":
    main()
