"""Benchmark the CholeskyFactor backends on a ~200k-vertex Dirichlet cotangent Laplacian.

Builds a constrained Delaunay quality mesh of the unit square with four square holes
(``triangle.triangulate``, flags ``pq25a<area>``), its cotangent Laplacian and the interior
block ``L_II``, then times every installed backend of :mod:`divroute.solvers`, each in a
separate subprocess (the cholespy and sksparse_minimal wheels cannot be imported in one
process): factorization, and solves for 1, 30 and 64 right-hand sides (medians of several
repeats) and for 700 (once).  Prints a markdown table and writes
``results/cholesky_backends.{json,md}``.

Usage::

    PYTHONPATH=src python benchmarks/cholesky_backends.py [--area 3e-6] [--repeats 5]

The 10^6-row check quoted in ``divroute.solvers`` (about 4 minutes)::

    PYTHONPATH=src python benchmarks/cholesky_backends.py --area 6e-7 --repeats 1 \
        --skip-many --only-main --stem cholesky_backends_1M
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
RESULTS = HERE / "results"
N_RHS = (30, 64)
# The paper's 200k-vertex example has ~700 boundary vertices: the full Poisson kernel
# needs that many right-hand sides.  Timed once per backend (it takes seconds).
N_MANY = 700

# Each entry: label, backend name, extra environment.  The scipy variants (which skip the
# 700-RHS solve) show whether BLAS threads matter: without threadpoolctl the scipy backend
# solves its column blocks one after the other, unless OPENBLAS_NUM_THREADS=1 says BLAS
# threads are off.
_NO_TPC = {"BENCH_HIDE_THREADPOOLCTL": "1"}
RUNS = (
    ("sksparse", "sksparse", {}),
    ("cholespy", "cholespy", {}),
    ("scipy", "scipy", {}),
    ("scipy, no threadpoolctl", "scipy", _NO_TPC),
    (
        "scipy, no threadpoolctl, OPENBLAS_NUM_THREADS=1",
        "scipy",
        {**_NO_TPC, "OPENBLAS_NUM_THREADS": "1"},
    ),
)


# ----------------------------------------------------------------------------- the matrix


def square_with_holes(area: float) -> dict:
    """triangle's quality CDT of the unit square minus four axis-aligned square holes."""
    import triangle

    holes = [(0.2, 0.2, 0.15), (0.6, 0.25, 0.1), (0.3, 0.65, 0.12), (0.7, 0.7, 0.08)]
    V = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    S = [(0, 1), (1, 2), (2, 3), (3, 0)]
    for cx, cy, h in holes:
        b = len(V)
        V += [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
        S += [(b, b + 1), (b + 1, b + 2), (b + 2, b + 3), (b + 3, b)]
    pslg = {
        "vertices": np.array(V),
        "segments": np.array(S),
        "holes": np.array([(cx, cy) for cx, cy, _ in holes]),
    }
    return triangle.triangulate(pslg, f"pq25a{area:.12f}")


def interior_laplacian(area: float) -> tuple[sp.csc_matrix, dict]:
    """``L_II`` of the benchmark mesh, and a description of the mesh."""
    from divroute.laplacian import cotangent_laplacian, dirichlet_split

    t0 = time.perf_counter()
    mesh = square_with_holes(area)
    V, F = mesh["vertices"], mesh["triangles"]
    # triangle marks every vertex on an input segment (Steiner points included).
    boundary = np.flatnonzero(mesh["vertex_markers"].ravel() != 0)
    L = cotangent_laplacian(V, F)
    L_II, _, _, _ = dirichlet_split(L, boundary)
    info = {
        "domain": "unit square minus 4 square holes",
        "triangle_flags": f"pq25a{area:g}",
        "vertices": int(len(V)),
        "triangles": int(len(F)),
        "boundary_vertices": int(len(boundary)),
        "rows": int(L_II.shape[0]),
        "nnz": int(L_II.nnz),
        "build_seconds": round(time.perf_counter() - t0, 3),
    }
    return L_II, info


# ----------------------------------------------------------------------------- worker side


def worker(backend: str, matrix: str, repeats: int, many: bool = False) -> dict:
    """Time one backend in this (fresh) process; the result as a JSON-able dict."""
    from divroute.solvers import CholeskyFactor

    A = sp.load_npz(matrix).tocsc()
    n = A.shape[0]
    B = np.random.default_rng(0).standard_normal((n, N_MANY))
    factor, solve = [], {r: [] for r in (1, *N_RHS, *((N_MANY,) if many else ()))}
    residual = 0.0
    for rep in range(repeats):
        t0 = time.perf_counter()
        chol = CholeskyFactor(A, backend=backend)
        factor.append(time.perf_counter() - t0)
        for r in solve:
            if r == N_MANY and rep > 0:
                continue
            rhs = B[:, 0] if r == 1 else B[:, :r]
            t0 = time.perf_counter()
            X = chol.solve(rhs)
            solve[r].append(time.perf_counter() - t0)
            R = A @ X - rhs
            res = np.linalg.norm(R, axis=0) / np.linalg.norm(rhs, axis=0)
            residual = max(residual, float(np.max(res)))
        del chol, X
    return {
        "backend": backend,
        "factor_seconds": statistics.median(factor),
        "factor_seconds_all": factor,
        "solve_seconds": {str(r): statistics.median(v) for r, v in solve.items()},
        "solve_seconds_all": {str(r): v for r, v in solve.items()},
        "max_relative_residual": residual,
    }


def probe_auto() -> dict:
    """What a fresh process lists and what ``backend="auto"`` picks there."""
    from divroute.solvers import CholeskyFactor, available_backends

    listed = available_backends()
    chosen = CholeskyFactor(sp.eye(4, format="csc") * 2.0).backend
    return {"available_backends": list(listed), "auto_picks": chosen}


_CONFLICT_SNIPPET = """
import warnings, json
caught = []
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    import {first}
    try:
        import {second}
        from {second_class_home} import {second_class}
        outcome = "second import worked"
    except Exception as exc:
        outcome = f"{{type(exc).__name__}}: {{exc}}"
    caught = [f"{{x.category.__name__}}: {{str(x.message).strip()}}" for x in w]
print(json.dumps({{"outcome": outcome, "warnings": caught}}))
"""


def probe_conflict(first: str, second: str) -> dict:
    """Import the two CHOLMOD wheels in one fresh process, in the given order."""
    classes = {
        "cholespy": ("cholespy", "CholeskySolverD"),
        "sksparse_minimal": ("sksparse_minimal", "SparseCholesky"),
    }
    home, cls = classes[second]
    code = _CONFLICT_SNIPPET.format(
        first=first, second=second, second_class_home=home, second_class=cls
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    if out.returncode != 0:
        return {"outcome": f"process failed: {out.stderr.strip()[-300:]}", "warnings": []}
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- driver side


def _child_env(extra: dict) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SRC), env.get("PYTHONPATH")]))
    env.update(extra)
    return env


def run_child(args: list[str], extra_env: dict, timeout: float = 300) -> dict:
    """Run this script in a subprocess and parse the JSON line it prints last."""
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        capture_output=True,
        text=True,
        env=_child_env(extra_env),
        timeout=timeout,
    )
    if out.returncode != 0:
        raise RuntimeError(f"worker {args} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if "model name" in line)
    except (OSError, StopIteration):
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {
        "cores": cores,
        "cpu": cpu,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
        "versions": {
            d: _version(d)
            for d in ("numpy", "scipy", "triangle", "cholespy", "sksparse-minimal", "threadpoolctl")
        },
    }


def table(rows: list[dict]) -> str:
    best = min(r["factor_seconds"] + r["solve_seconds"]["64"] for r in rows)
    lines = [
        "| backend | factor s | solve 1 RHS s | solve 30 RHS s | solve 64 RHS s "
        f"| ms / RHS (64) | factor + 64 RHS s | vs fastest | solve {N_MANY} RHS s (once) "
        f"| factor + {N_MANY} RHS s | max rel. residual |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        s = r["solve_seconds"]
        total = r["factor_seconds"] + s["64"]
        many, many_total = "-", "-"
        if str(N_MANY) in s:
            many = f"{s[str(N_MANY)]:.2f}"
            many_total = f"{r['factor_seconds'] + s[str(N_MANY)]:.2f}"
        lines.append(
            f"| {r['label']} | {r['factor_seconds']:.3f} | {s['1']:.4f} | {s['30']:.3f} "
            f"| {s['64']:.3f} | {1000 * s['64'] / 64:.1f} | {total:.3f} | {total / best:.2f} "
            f"| {many} | {many_total} "
            f"| {r['max_relative_residual']:.1e} |"
        )
    return "\n".join(lines)


def markdown_report(result: dict) -> str:
    m, mesh = result["machine"], result["mesh"]
    timed_many = any(str(N_MANY) in r["solve_seconds"] for r in result["rows"])
    once = f", except the {N_MANY}-RHS solve, timed once" if timed_many else ""
    versions = ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    conflict = "\n".join(
        f"- import `{order}`: {c['outcome']}"
        + (f" (warnings: {'; '.join(c['warnings'])})" if c["warnings"] else "")
        for order, c in result["import_conflict"].items()
    )
    return f"""# CholeskyFactor backends

Matrix: `L_II` of the cotangent Laplacian of a quality CDT of the {mesh["domain"]}
(triangle `{mesh["triangle_flags"]}`): {mesh["vertices"]} vertices, {mesh["boundary_vertices"]}
on the boundary, {mesh["rows"]} rows, {mesh["nnz"]} stored entries.  Each backend runs in
its own process; times are medians of {result["repeats"]} repeat(s){once} (factor time
includes the input checks and the condition estimate of `CholeskyFactor`).

Machine: {m["cores"]} cores ({m["cpu"]}), {m["platform"]}, Python {m["python"]};
{versions}.  Load average at start: {m["load_average_at_start"]}.  The machine is shared
and noisy: compare rows of one run, not runs.

{table(result["rows"])}

A fresh process lists `{result["auto"]["available_backends"]}` and `backend="auto"` picks
`{result["auto"]["auto_picks"]}`.

CHOLMOD wheels in one process:
{conflict}

Total benchmark time: {result["total_seconds"]:.0f} s.
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--area", type=float, default=3e-6, help="triangle max area")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--matrix", help=argparse.SUPPRESS)
    parser.add_argument("--probe-auto", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--many", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument(
        "--skip-many", action="store_true", help=f"skip the {N_MANY}-RHS solve everywhere"
    )
    parser.add_argument(
        "--only-main", action="store_true", help="only the three backends, no scipy variants"
    )
    parser.add_argument(
        "--stem", default="cholesky_backends", help="results file name, without suffix"
    )
    args = parser.parse_args(argv)

    if args.worker:
        if os.environ.get("BENCH_HIDE_THREADPOOLCTL"):
            sys.modules["threadpoolctl"] = None  # makes "import threadpoolctl" fail
        print(json.dumps(worker(args.worker, args.matrix, args.repeats, args.many)))
        return
    if args.probe_auto:
        print(json.dumps(probe_auto()))
        return

    start = time.perf_counter()
    info = machine()
    sys.path.insert(0, str(SRC))
    L_II, mesh = interior_laplacian(args.area)
    print(f"mesh: {mesh}", flush=True)
    installed = {
        "sksparse": info["versions"]["sksparse-minimal"],
        "cholespy": info["versions"]["cholespy"],
        "scipy": info["versions"]["scipy"],
    }
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "L_II.npz")
        sp.save_npz(path, L_II)
        for label, backend, env in RUNS:
            if args.only_main and env:
                continue
            if not installed[backend]:
                print(f"{label}: not installed, skipped", flush=True)
                continue
            child = ["--worker", backend, "--matrix", path, "--repeats", str(args.repeats)]
            # The worker times N_MANY right-hand sides only when asked (table1.py reuses it).
            row = run_child(child + ([] if env or args.skip_many else ["--many"]), env)
            row["label"] = label
            row["environment"] = env
            rows.append(row)
            print(
                f"{label}: factor {row['factor_seconds']:.3f} s, "
                f"64 RHS {row['solve_seconds']['64']:.3f} s",
                flush=True,
            )
    auto = run_child(["--probe-auto"], {})
    conflict = {}
    if installed["cholespy"] and installed["sksparse"]:
        for first, second in (("cholespy", "sksparse_minimal"), ("sksparse_minimal", "cholespy")):
            conflict[f"{first}, then {second}"] = probe_conflict(first, second)
    result = {
        "machine": info,
        "mesh": mesh,
        "repeats": args.repeats,
        "n_rhs": list(N_RHS),
        "rows": rows,
        "auto": auto,
        "import_conflict": conflict,
        "total_seconds": time.perf_counter() - start,
    }
    report = markdown_report(result)
    print()
    print(report)
    result["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.stem}.json").write_text(json.dumps(result, indent=2) + "\n")
    (RESULTS / f"{args.stem}.md").write_text(report)


if __name__ == "__main__":
    main()
