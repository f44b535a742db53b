"""Benchmark suites: Moving AI scenarios over many maps, in this process or on a Dask cluster,
into a results file that an interrupted run continues, and summaries of it.

The pipeline per map is that of ``divroute scen MAP SCEN`` (:func:`map_planners`, then
:func:`divroute.scenarios.run_scenarios`'s routing), run as one task:

* :func:`pair_maps` expands the inputs (``.map`` files, directories, globs) and pairs each map
  with its ``.scen`` (``MAP.scen`` beside it, or ``DIR/NAME.map.scen``), reading every pair
  up front so that a missing or mismatched file fails before any map is built;
* :func:`run_map` is the task: pure, importable by Dask workers, it builds the map's planners
  and returns one row per scenario (:data:`ROW_FIELDS`);
* :func:`run_batch` runs the tasks (here one after the other, or one per map on a Dask
  ``LocalCluster`` of worker processes or an existing cluster) and appends each finished
  map's rows to a JSON-lines file: one writer, in this process, one ``write`` call and an
  ``fsync`` per map, so lines never interleave and every line is whole.  A map is complete
  when the file holds each of its scenario indices once (per method); ``resume=True`` skips
  the complete maps, drops the lines of partial ones (an atomic rewrite) and runs those
  again.  A worker process that dies takes its task with it, and Dask runs it elsewhere; the
  writer keeps every (map, index, method) key once;
* :func:`summarize` / :func:`summary_markdown`: per map and overall, from rows or a results
  file (:func:`read_results`).

Dask (``dask[distributed]``, the extra ``divroute[batch]``) is imported only when workers or
a scheduler are asked for.  The workers import divroute and read the map and ``.scen`` files
themselves, at the absolute paths the client resolved: a cluster on other machines needs
divroute installed and the files at those paths.
"""

from __future__ import annotations

import contextlib
import glob as globmod
import hashlib
import json
import math
import os
import sys
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DivrouteError, DivrouteWarning, ModelFileError, ParameterError

#: The fields of a results line, in the order they are written.
ROW_FIELDS = ("map", "index", "line", "bucket", "method", "success", "length_raw",
              "length_taut", "optimal", "ratio", "ratio_raw", "ms", "reason", "setup")
#: Build options of the per-map task and their defaults (those of ``divroute scen``).
BUILD_DEFAULTS = {"vertices": 100_000, "coords": None, "sites": 400, "water": "blocked"}
#: Seconds to wait for an existing Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0
#: How often Dask runs a task again after it raised (a worker that dies mid-task does not use
#: these up: the scheduler moves its tasks to the other workers, up to its allowed-failures).
RETRIES = 2


@dataclass(frozen=True)
class ScenPair:
    """A map and its scenario file, checked against each other.

    Attributes
    ----------
    name : str
        The map's file name (``arena.map``): its key in the results.
    map, scen : pathlib.Path
        Absolute paths.
    scenarios : int
        How many scenarios the ``.scen`` holds (indices ``0 .. scenarios - 1``).
    digest : str
        SHA-256 (hex) of the two files' bytes.
    """

    name: str
    map: Path
    scen: Path
    scenarios: int
    digest: str


# -- pairing maps with their scenario files ---------------------------------------------------


def _expand(inputs: Iterable[Any]) -> list[tuple[Path, Path | None]]:
    """(map, explicit .scen or None) in input order; a ``.scen`` right after a ``.map`` file
    pairs with it."""
    out: list[tuple[Path, Path | None]] = []
    explicit_ok = False  # whether the previous input was one .map file still without a .scen
    for item in inputs:
        text = os.fspath(item)
        p = Path(text)
        if p.suffix.lower() == ".scen" and not p.is_dir():
            if not explicit_ok:
                raise ParameterError(f"{p}: a .scen file must follow its .map file (MAP SCEN); "
                                     f"maps from directories and globs find theirs by name")
            out[-1] = (out[-1][0], p)
            explicit_ok = False
            continue
        explicit_ok = False
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() == ".map" and f.is_file())
            if not found:
                raise ModelFileError(f"{p}: the directory holds no .map file")
            out += [(f, None) for f in found]
        elif p.exists():
            if p.suffix.lower() != ".map":
                hint = (" (a model .npz runs alone: divroute scen MODEL SCEN)"
                        if p.suffix.lower() == ".npz" else "")
                raise ParameterError(f"{p}: expected a Moving AI .map file, a directory or a "
                                     f"glob of them{hint}")
            out.append((p, None))
            explicit_ok = True
        elif globmod.has_magic(text):
            found = sorted(Path(f) for f in globmod.glob(text)
                           if f.lower().endswith(".map") and Path(f).is_file())
            if not found:
                raise ModelFileError(f"{text}: no .map file matches the pattern")
            out += [(f, None) for f in found]
        else:
            raise ModelFileError(f"{p}: map file not found")
    return out


def _scen_for(map_path: Path, scen_dir: Path | None) -> Path:
    tried = []
    if scen_dir is not None:
        tried.append(scen_dir / f"{map_path.name}.scen")
    tried.append(map_path.with_name(f"{map_path.name}.scen"))
    for c in tried:
        if c.is_file():
            return c
    which = (f"neither {tried[0]} nor {tried[1]} exists" if len(tried) > 1
             else f"{tried[0]} does not exist")
    raise ModelFileError(f"{map_path}: no scenario file ({which})")


def pair_maps(inputs: Iterable[str | os.PathLike[str]], *,
              scen_dir: str | os.PathLike[str] | None = None, water: str = "blocked",
              ) -> list[ScenPair]:
    """Expand and pair the maps of a benchmark run, checking every pair before any work.

    Parameters
    ----------
    inputs : iterable of str or os.PathLike
        ``.map`` files, directories (their ``*.map`` files, sorted) and glob patterns (for
        patterns the shell did not expand); a ``.scen`` file right after a ``.map`` file
        is that map's scenario file.
    scen_dir : str or os.PathLike, optional
        Where to look first for ``NAME.map.scen`` (Moving AI keeps the scenarios of a suite
        in a folder of their own); otherwise, and as the fallback, ``MAP.scen`` beside the map.
    water : {"blocked", "passable"}
        As :func:`divroute.maps.movingai.read_movingai_grid` (the start and goal cells are
        checked against the grid).

    Returns
    -------
    list of ScenPair
        In input order, each map once (the same file named twice counts once).

    Raises
    ------
    ModelFileError
        A map, directory or pattern that finds nothing, or a map without a scenario file.
    ParameterError
        Two different maps with the same file name (the name is the key of the results),
        a file that is not a ``.map``, or no map at all.
    InvalidDomainError
        A map or ``.scen`` that does not parse, or scenarios made for another map size or
        with a blocked start or goal (``scen path: scenario on line N ...``).

    Warns
    -----
    DivrouteWarning
        Text after the last scenario of a ``.scen`` file, as
        :func:`divroute.maps.movingai.read_scenarios`.
    """
    from .maps.movingai import check_scenarios_fit, read_movingai_grid, read_scenarios

    sd = None
    if scen_dir is not None:
        sd = Path(scen_dir)
        if not sd.is_dir():
            raise ParameterError(f"--scen-dir {sd}: not a directory")
    pairs: list[ScenPair] = []
    seen: dict[str, Path] = {}
    for map_path, scen in _expand(inputs):
        m = map_path.resolve()
        if m.name in seen:
            if seen[m.name] == m:
                continue
            raise ParameterError(f"two maps are named {m.name} ({seen[m.name]} and {m}); the "
                                 f"name keys the results, so give them distinct names")
        seen[m.name] = m
        s = (scen if scen is not None else _scen_for(map_path, sd)).resolve()
        scenarios = read_scenarios(s)
        grid = read_movingai_grid(m, water=water)
        check_scenarios_fit(scenarios, grid, str(s), map_name=map_path.name)
        digest = hashlib.sha256(m.read_bytes() + b"\0" + s.read_bytes()).hexdigest()
        pairs.append(ScenPair(m.name, m, s, len(scenarios), digest))
    if not pairs:
        raise ParameterError("no map to run: give .map files, directories or globs")
    return pairs


# -- the per-map task ---------------------------------------------------------------------------


def map_planners(grid, scenarios, *, method: str = "graph", vertices: int = 100_000,
                 coords: int | None = None, sites: int = 400, progress: Any = False,
                 source: Any = None) -> list:
    """The planners ``divroute scen`` builds on a Moving AI map: one per free component that
    holds a start, the vertices (and for ``method="graph"`` the routing-graph sites) shared
    by area, at least 2,000 vertices and 10 sites each.

    Parameters
    ----------
    grid : MovingAIGrid
    scenarios : sequence of Scenario
    method : str
        ``"graph"`` builds routing graphs too.
    vertices, coords, sites
        As :func:`divroute.build` (``vertices`` and ``sites`` in total).
    progress : bool or Progress
    source : optional
        Named in the error when no scenario starts in a free component (the ``.scen``).

    Returns
    -------
    list of Planner
    """
    from ._validate import check_int
    from .maps.movingai import scenario_domains
    from .mesh import MAX_VERTICES, MIN_VERTICES
    from .planner import build

    # Checked as build checks them, before they are shared out (and clamped per component).
    vertices = check_int(vertices, "vertices", minimum=MIN_VERTICES)
    if vertices > MAX_VERTICES:
        raise ParameterError(f"vertices must be between {MIN_VERTICES} and {MAX_VERTICES:,}, "
                             f"got {vertices:,}")
    if method == "graph":
        check_int(sites, "sites", minimum=2)
    domains = scenario_domains(grid, scenarios)
    if not domains:
        raise ParameterError(f"{source if source is not None else grid.path}: no scenario "
                             f"starts in a free component")
    area = sum(d.area for d in domains)
    planners = []
    for d in domains:
        share = d.area / area
        graph = max(10, round(sites * share)) if method == "graph" else None
        planners.append(build(d, vertices=max(2000, round(vertices * share)), coords=coords,
                              sites=graph, progress=progress))
    return planners


def _finite(v: Any) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def run_map(map_path: str | os.PathLike[str], scen_path: str | os.PathLike[str], *,
            method: str = "graph", divergence: Any = None, vertices: int = 100_000,
            coords: int | None = None, sites: int = 400, water: str = "blocked",
            setup: str = "", delay: float = 0.0) -> dict[str, Any]:
    """Build one map and route all its scenarios: the task of a batch run.

    Pure (files in, rows out; nothing written), so a task that is run again, after its
    worker died, gives the same rows.

    Parameters
    ----------
    map_path, scen_path : str or os.PathLike
        The ``.map`` and its ``.scen``.
    method, divergence
        As :func:`divroute.scenarios.run_scenarios`.
    vertices, coords, sites, water
        As ``divroute scen`` (see :func:`map_planners`).
    setup : str
        Copied into every row (:func:`run_batch` passes a digest of the files and options).
    delay : float
        Seconds to wait before the build (tests use it to interrupt runs mid-task).

    Returns
    -------
    dict
        ``map`` (the file name), ``rows`` (one dict per scenario, in file order, with the
        keys of :data:`ROW_FIELDS`), ``error`` (None, or ``"Type: message"`` of the
        divroute error that stopped the map; no rows then), ``pid`` (of the process that
        ran it), ``build_seconds``, ``seconds`` and ``cpu_seconds`` (of this process, the
        delay excluded).
    """
    from .maps.movingai import check_scenarios_fit, read_movingai_grid, read_scenarios
    from .scenarios import _planner_for, _route_one

    t0, c0 = time.perf_counter(), time.process_time()
    name = Path(map_path).name
    out: dict[str, Any] = {"map": name, "rows": [], "error": None, "pid": os.getpid(),
                           "build_seconds": 0.0, "seconds": 0.0, "cpu_seconds": 0.0}
    if delay > 0:
        time.sleep(delay)
    try:
        with warnings.catch_warnings():
            # The client read this file first and showed its warnings there.
            warnings.simplefilter("ignore", DivrouteWarning)
            scenarios = read_scenarios(scen_path)
            grid = read_movingai_grid(map_path, water=water)
            check_scenarios_fit(scenarios, grid)
        if scenarios:
            planners = map_planners(grid, scenarios, method=method, vertices=vertices,
                                    coords=coords, sites=sites, source=scen_path)
            out["build_seconds"] = time.perf_counter() - t0
            # Untimed and uncounted, as run_scenarios' warm-up: one-off costs stay out.
            _route_one(_planner_for(planners, scenarios[0]), scenarios[0], method, divergence)
        for i, s in enumerate(scenarios):
            r = _route_one(_planner_for(planners, s), s, method, divergence)
            out["rows"].append({
                "map": name, "index": i, "line": s.line, "bucket": s.bucket, "method": method,
                "success": bool(r["ok"]), "length_raw": _finite(r.get("raw_length")),
                "length_taut": _finite(r.get("length")), "optimal": float(s.optimal),
                "ratio": _finite(r.get("ratio")), "ratio_raw": _finite(r.get("raw_ratio")),
                "ms": float(r["ms"]), "reason": r.get("reason"), "setup": setup})
    except DivrouteError as err:
        out["rows"] = []
        out["error"] = f"{type(err).__name__}: {err}"
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out


# -- the results file ---------------------------------------------------------------------------


def _encode(rows: Sequence[dict[str, Any]]) -> bytes:
    """Whole lines, one per row, in the order of :data:`ROW_FIELDS`."""
    return "".join(json.dumps({k: r.get(k) for k in ROW_FIELDS}, allow_nan=False,
                              separators=(",", ":")) + "\n" for r in rows).encode()


def _parse_lines(path: Path, data: bytes) -> tuple[list[bytes], list[dict[str, Any]], bool]:
    """The whole lines of a results file and their rows; whether a torn last line (no line
    end: the write of an interrupted run) was dropped."""
    parts = data.split(b"\n")
    torn = parts[-1] != b""
    lines, rows = [], []
    for no, raw in enumerate(parts[:-1], 1):
        if not raw.strip():
            continue
        try:
            row = json.loads(raw)
        except ValueError:
            row = None
        if not (isinstance(row, dict) and isinstance(row.get("map"), str)
                and isinstance(row.get("index"), int) and isinstance(row.get("method"), str)):
            raise ModelFileError(f"{path}:{no}: not a divroute results line (a JSON object "
                                 f"with map, index and method): {raw[:60]!r}")
        lines.append(raw + b"\n")
        rows.append(row)
    return lines, rows, torn


def read_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a results file (JSON lines, as :func:`run_batch` writes them).

    A torn last line (no line end, from a run killed while writing) is left out; any other
    line that is not a results line raises :class:`ModelFileError` naming ``path:line``.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise ModelFileError(f"{p}: results file not found") from None
    except OSError as err:
        raise ModelFileError(f"{p}: cannot read the results file ({err.strerror})") from None
    return _parse_lines(p, data)[1]


class _ResultsFile:
    """The single writer of a results file: whole lines appended per map, fsync'ed."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.fd: int | None = None

    def check(self, *, resume: bool) -> bytes:
        """Fail now, before any work, if the file cannot be written (or holds results and
        ``resume`` is off); its current bytes (empty when it does not exist)."""
        p = self.path
        parent = p.parent if str(p.parent) else Path(".")
        if p.is_dir():
            raise ParameterError(f"cannot write {p}: it is a directory")
        if not parent.is_dir():
            raise ParameterError(f"cannot write {p}: directory {parent} does not exist")
        try:
            if p.exists():
                with open(p, "ab"):
                    pass
                data = p.read_bytes()
            else:  # probe the directory without leaving the file behind
                fd, probe = _mkstemp(parent, p.name)
                os.close(fd)
                os.unlink(probe)
                data = b""
        except OSError as err:
            raise ParameterError(f"cannot write {p}: {err.strerror or err}") from None
        if data.strip() and not resume:
            raise ParameterError(f"{p} already holds results: --resume continues that run "
                                 f"(or write to another file)")
        return data

    def start(self, rewrite: bytes | None) -> None:
        """Replace the content by ``rewrite`` (atomically) if given, then open for appending."""
        from .modelfile import atomic_write

        if rewrite is not None:
            atomic_write(self.path, lambda fh: fh.write(rewrite))
        self.fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no second-run guard
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.close()
            raise ParameterError(f"{self.path} is being written by another run") from None

    def append(self, data: bytes) -> None:
        """Append whole lines: one write (repeated only if the system wrote part), then
        fsync. A write that stops part-way (a full disk, an interrupt between two parts) is
        cut back, so the file never ends in a torn line; once every byte is written the
        lines stay, even if the fsync is interrupted."""
        assert self.fd is not None
        size = os.fstat(self.fd).st_size
        done = 0
        try:
            while done < len(data):
                done += os.write(self.fd, data[done:])
        except BaseException:
            if os.fstat(self.fd).st_size != size + len(data):
                with contextlib.suppress(OSError):
                    os.ftruncate(self.fd, size)
            raise
        os.fsync(self.fd)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _mkstemp(directory: Path, name: str) -> tuple[int, str]:
    import tempfile

    return tempfile.mkstemp(prefix=f".{name}.", suffix=".probe", dir=directory)


@dataclass
class _Plan:
    done: dict[str, list[dict[str, Any]]]  # name -> its rows, for the complete maps
    keep: list[bytes]  # the lines that stay in the file
    dropped: int  # lines of partial maps (and a torn last line) that go
    torn: bool


def _plan(path: Path, data: bytes, pairs: Sequence[ScenPair], method: str,
          setups: dict[str, str]) -> _Plan:
    """Which maps the file already completes for ``method``, and the lines to keep."""
    lines, rows, torn = _parse_lines(path, data)
    names = {p.name: p for p in pairs}
    mine: dict[str, list[int]] = {}
    for k, r in enumerate(rows):
        if r["method"] == method and r["map"] in names:
            mine.setdefault(r["map"], []).append(k)
    done: dict[str, list[dict[str, Any]]] = {}
    drop: set[int] = set()
    for name, ks in mine.items():
        other = {rows[k].get("setup") for k in ks} - {setups[name]}
        if other:
            raise ParameterError(
                f"{path} holds {method} results of {name} made with other options or files "
                f"(setup {sorted(map(str, other))[0]}, now {setups[name]}): resume with the "
                f"same options, or write to another file")
        indices = sorted(rows[k]["index"] for k in ks)
        if indices == list(range(names[name].scenarios)):
            done[name] = [rows[k] for k in ks]
        else:
            drop.update(ks)
    keep = [line for k, line in enumerate(lines) if k not in drop]
    return _Plan(done, keep, len(drop), torn)


# -- executors: here, or on Dask ------------------------------------------------------------


#: ``run(todo, options)``: each pair with its task's result (or the exception that ended it),
#: in the order they finish; ``options(pair)`` gives the task's keyword arguments.
Runner = Callable[[Sequence[ScenPair], Callable[[ScenPair], dict[str, Any]]],
                  Iterator[tuple[ScenPair, Any]]]


@contextlib.contextmanager
def _serial() -> Iterator[Runner]:
    def run(todo, options):
        for p in todo:
            yield p, run_map(str(p.map), str(p.scen), **options(p))

    yield run


@contextlib.contextmanager
def _dask(workers: int | None, scheduler: str | None, *, retries: int,
          timeout: float) -> Iterator[Runner]:
    try:
        import distributed
    except ImportError:
        raise ParameterError("--workers and --scheduler need dask.distributed: pip install "
                             "'divroute[batch]'") from None
    import logging

    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            try:
                # A Client whose connection fails is left half-built, and its __del__ prints
                # a traceback at exit: so connect once without one first.
                _probe(scheduler, timeout)
                client = distributed.Client(scheduler, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as err:
                msg = " ".join(str(err).split()) or type(err).__name__
                raise ParameterError(f"cannot reach the Dask scheduler at {scheduler}: "
                                     f"{msg}") from None
        else:
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=workers, processes=True, threads_per_worker=1, host="127.0.0.1",
                dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR))
            client = distributed.Client(cluster, set_as_default=False)
        stack.enter_context(client)

        def run(todo, options):
            token = uuid.uuid4().hex[:8]
            futures = {client.submit(run_map, str(p.map), str(p.scen), key=f"{p.name}-{token}",
                                     pure=False, retries=retries, **options(p)): p
                       for p in todo}
            try:
                for fut in distributed.as_completed(list(futures), loop=client.loop):
                    try:
                        res = fut.result()
                    except distributed.KilledWorker as err:
                        res = err  # the worker died on it every time: out of memory?
                    yield futures[fut], res
            finally:
                client.cancel(list(futures))

        yield run


def _probe(address: str, timeout: float) -> None:
    """Connect to a Dask scheduler (with distributed's handshake) and hang up, in a loop of
    its own; raises OSError (or ValueError for a malformed address) if that fails."""
    import asyncio

    from distributed.comm import connect

    async def knock() -> None:
        comm = await connect(address, timeout=timeout)
        await comm.close()

    try:  # connect() has no time limit on the handshake: a silent server would hang it
        asyncio.run(asyncio.wait_for(knock(), 2 * timeout))
    except asyncio.TimeoutError:
        raise OSError(f"no Dask handshake within {2 * timeout:g} s") from None


# -- the runner ---------------------------------------------------------------------------------


def _options(build_options: dict[str, Any] | None) -> dict[str, Any]:
    opts = dict(BUILD_DEFAULTS)
    unknown = sorted(set(build_options or {}) - set(BUILD_DEFAULTS))
    if unknown:
        raise ParameterError(f"build_options takes {', '.join(BUILD_DEFAULTS)}, got "
                             f"{', '.join(map(repr, unknown))}")
    opts.update(build_options or {})
    return opts


def _setup(pair: ScenPair, method: str, divergence: Any, opts: dict[str, Any]) -> str:
    text = json.dumps([pair.digest, method, str(divergence), opts], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _check_rows(rows: list[dict[str, Any]], pair: ScenPair, method: str) -> str | None:
    if sorted(r["index"] for r in rows) != list(range(pair.scenarios)):
        return (f"the task returned {len(rows)} rows for {pair.scenarios} scenarios (did "
                f"{pair.scen} change during the run?)")
    if any(r["map"] != pair.name or r["method"] != method for r in rows):
        return "the task returned rows of another map or method"
    return None


def run_batch(
    pairs: Sequence[ScenPair],
    out: str | os.PathLike[str] | None = None,
    *,
    method: str = "graph",
    divergence: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: Any = False,
    build_options: dict[str, Any] | None = None,
    retries: int = RETRIES,
    delay: float = 0.0,
) -> dict[str, Any]:
    """Run the scenarios of many maps, one task per map, into a resumable results file.

    Parameters
    ----------
    pairs : sequence of ScenPair
        From :func:`pair_maps`.
    out : str or os.PathLike, optional
        The results file (JSON lines, :data:`ROW_FIELDS`); without it the rows are only
        returned.
    method, divergence
        As :func:`divroute.scenarios.run_scenarios`.
    workers : int, optional
        Run on a Dask ``LocalCluster`` of this many worker processes (one thread each) on
        127.0.0.1.
    scheduler : str, optional
        Run on the existing Dask cluster whose scheduler listens here (``tcp://host:port``),
        by the same code as ``workers``.  Neither: one map after the other in this process.
    resume : bool
        Continue the run that wrote ``out``: maps it completed (every scenario index, for
        this method and these options) are skipped, lines of partial ones dropped and the
        maps run again.  Without it, a file that holds results is refused.
    progress : bool or Progress
        Bars over maps and scenarios on stderr.
    build_options : dict, optional
        ``vertices``, ``coords``, ``sites``, ``water`` (:data:`BUILD_DEFAULTS`).
    retries : int
        Dask runs a task that raised this many more times.
    delay : float
        Seconds each task waits before its build (for tests that interrupt a run).

    Returns
    -------
    dict
        ``rows`` (every row of these maps and this method: the ones the file held and the
        new ones), ``ran`` / ``skipped`` (map names run now / complete before),
        ``failed`` (name -> reason of the maps that stopped with an error; their rows are
        not written, and a resumed run tries them again), ``duplicates`` (results of a map
        already written, ignored), ``pids`` (name -> the pid of the process that ran it),
        ``task_seconds`` / ``task_cpu_seconds`` (name -> the wall / CPU seconds its task
        took there: build and routes), ``dropped`` (partial lines removed on resume),
        ``seconds`` (wall time, a cluster's start and stop included) and ``workers``.

    Raises
    ------
    ParameterError
        Before any work: both ``workers`` and ``scheduler``, ``workers < 1``, ``resume``
        without ``out``, an unknown method or build option, an ``out`` that cannot be
        written or that holds results without ``resume`` (or results of these maps made
        with other options), a scheduler that does not answer within
        :data:`CONNECT_TIMEOUT` seconds, or dask missing.
    ModelFileError
        ``out`` holds a line that is not a results line (other than a torn last line).

    Notes
    -----
    A ``KeyboardInterrupt`` stops the run and closes the cluster; every line already in
    ``out`` is whole, and ``resume=True`` continues.  The file is locked (``flock``) while
    a run writes it.  The local cluster's workers are spawned processes, so a script that
    calls this with ``workers`` needs the ``if __name__ == "__main__":`` guard.
    """
    from .methods import names as method_names
    from .progress import as_progress

    if method not in method_names():
        raise ParameterError(f"method must be one of {', '.join(method_names())}, got "
                             f"{method!r}")
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers (a local cluster) or a scheduler address, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    if resume and out is None:
        raise ParameterError("resume needs the results file (--out) to continue")
    opts = _options(build_options)
    pairs = list(pairs)
    setups = {p.name: _setup(p, method, divergence, opts) for p in pairs}
    results = None
    plan = _Plan({}, [], 0, False)
    if out is not None:
        results = _ResultsFile(out)
        data = results.check(resume=resume)
        plan = _plan(results.path, data, pairs, method, setups)
    todo = [p for p in pairs if p.name not in plan.done and p.scenarios > 0]
    skipped = [p.name for p in pairs if p.name in plan.done or p.scenarios == 0]
    report: dict[str, Any] = {
        "rows": [r for p in pairs for r in plan.done.get(p.name, [])], "ran": [],
        "skipped": skipped, "failed": {}, "duplicates": 0, "pids": {}, "task_seconds": {},
        "task_cpu_seconds": {},
        "dropped": plan.dropped + plan.torn, "seconds": 0.0,
        "workers": workers if scheduler is None else None}
    prog = as_progress(progress)
    t0 = time.perf_counter()
    if workers is None and scheduler is None:
        executor = _serial()
    else:
        executor = _dask(workers, scheduler, retries=retries, timeout=CONNECT_TIMEOUT)

    def options(p: ScenPair) -> dict[str, Any]:
        return {"method": method, "divergence": divergence, "delay": delay,
                "setup": setups[p.name], **opts}

    written = {(r["map"], r["index"], r["method"]) for r in report["rows"]}
    with contextlib.ExitStack() as stack:
        run = stack.enter_context(executor) if todo else None
        if results is not None:
            stack.callback(results.close)
            rewrite = b"".join(plan.keep) if plan.dropped or plan.torn else None
            results.start(rewrite)
        n_scen = sum(p.scenarios for p in todo)
        with prog.loop(f"maps ({len(skipped)} complete before)", len(todo),
                       unit="map") as adv_maps, \
                prog.loop("scenarios", n_scen, unit="scenario") as adv_scen:
            for pair, res in (run(todo, options) if run else ()):
                if isinstance(res, BaseException):
                    problem = f"{type(res).__name__}: {res}"
                elif res["error"] is not None:
                    problem = res["error"]
                else:
                    problem = _check_rows(res["rows"], pair, method)
                if problem is not None:
                    report["failed"][pair.name] = problem
                    prog.message(f"{pair.name}: {problem}")
                    adv_maps(1)
                    continue
                rows = sorted(res["rows"], key=lambda r: r["index"])
                keys = {(r["map"], r["index"], r["method"]) for r in rows}
                if keys & written:  # exactly once, whatever a cluster delivers
                    report["duplicates"] += 1
                    continue
                if results is not None:
                    results.append(_encode(rows))
                written |= keys
                report["rows"].extend(rows)
                report["ran"].append(pair.name)
                report["pids"][pair.name] = res["pid"]
                report["task_seconds"][pair.name] = res["seconds"]
                report["task_cpu_seconds"][pair.name] = res["cpu_seconds"]
                adv_maps(1)
                adv_scen(len(rows))
    report["seconds"] = time.perf_counter() - t0
    return report


# -- summaries ----------------------------------------------------------------------------------


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if values else None


def _stats(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r.get("success")]
    taut = [r["ratio"] for r in ok if r.get("ratio") is not None]
    raw = [r["ratio_raw"] for r in ok if r.get("ratio_raw") is not None]
    ms = [r["ms"] for r in rows if r.get("ms") is not None]
    return {
        "scenarios": len(rows), "successes": len(ok),
        "success_rate": len(ok) / len(rows) if rows else None,
        "ratio_median": _pct(taut, 50), "ratio_p95": _pct(taut, 95),
        "ratio_raw_median": _pct(raw, 50), "ratio_raw_p95": _pct(raw, 95),
        "ms_median": _pct(ms, 50), "ms_p95": _pct(ms, 95),
    }


def summarize(rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Success, length ratios (taut and raw) and query times per map and overall.

    Parameters
    ----------
    rows : iterable of dict
        Results rows (:func:`run_batch`, :func:`read_results`).

    Returns
    -------
    dict
        JSON-ready: ``maps`` (one entry per map and method, sorted: ``map``, ``method`` and
        the statistics) and ``overall`` (one per method: ``method``, ``maps`` and the
        statistics over all its scenarios).  The statistics are ``scenarios``,
        ``successes``, ``success_rate``, ``ratio_median`` / ``ratio_p95`` (taut path length
        over the ``.scen``'s octile optimum, over the successes), ``ratio_raw_median`` /
        ``ratio_raw_p95`` (the method's own path, before it was pulled taut) and
        ``ms_median`` / ``ms_p95`` (per query, over every query); None where there is no
        value.

    Examples
    --------
    >>> rows = [{"map": "a.map", "index": i, "method": "graph", "success": True,
    ...          "ratio": 1.0 + i / 10, "ratio_raw": 1.5, "ms": 2.0} for i in range(3)]
    >>> s = summarize(rows)
    >>> s["overall"][0]["maps"], s["maps"][0]["ratio_median"], s["maps"][0]["success_rate"]
    (1, 1.1, 1.0)
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["map"]), []).append(r)
    maps = [{"map": m, "method": meth, **_stats(g)} for (meth, m), g in sorted(groups.items())]
    overall = []
    for meth in sorted({meth for meth, _ in groups}):
        mine = [r for (g_meth, _), g in groups.items() if g_meth == meth for r in g]
        overall.append({"method": meth, "maps": sum(1 for g_meth, _ in groups if g_meth == meth),
                        **_stats(mine)})
    return {"maps": maps, "overall": overall}


def _cell(v: Any, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def _md_row(label: str, method: str, st: dict[str, Any]) -> str:
    rate = None if st["success_rate"] is None else 100 * st["success_rate"]
    return (f"| {label} | {method} | {st['scenarios']} | {_cell(rate, '.1f')} | "
            f"{_cell(st['ratio_median'], '.4f')} | {_cell(st['ratio_p95'], '.4f')} | "
            f"{_cell(st['ratio_raw_median'], '.4f')} | {_cell(st['ratio_raw_p95'], '.4f')} | "
            f"{_cell(st['ms_median'], '.3f')} | {_cell(st['ms_p95'], '.3f')} |")


def summary_markdown(summary: dict[str, Any]) -> str:
    """A markdown table of a :func:`summarize` result: a row per map, a total per method.

    Ratios are path length over the ``.scen``'s octile optimum (below 1: shorter than the
    best grid path), over the successes; raw is the method's path before it was pulled
    taut; times are per query."""
    lines = ["| map | method | scenarios | success % | ratio median | ratio p95 | raw median "
             "| raw p95 | ms median | ms p95 |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [_md_row(m["map"], m["method"], m) for m in summary["maps"]]
    lines += [_md_row(f"**all {o['maps']} maps**" if o["maps"] != 1 else "**the 1 map**",
                      o["method"], o) for o in summary["overall"]]
    return "\n".join(lines) + "\n"


# -- the command ``divroute scen`` over many maps -----------------------------------------------


def single_pair(inputs: Sequence[str], *, batch_options: bool) -> tuple[str, str] | None:
    """``(MAP_OR_MODEL, SCEN)`` when ``divroute scen`` runs one map its old way (two inputs,
    the second a ``.scen``, and no batch option): the per-bucket report."""
    if batch_options or len(inputs) != 2:
        return None
    a, b = (os.fspath(v) for v in inputs)
    return (a, b) if Path(b).suffix.lower() == ".scen" else None


def scen_command(
    inputs: Sequence[str],
    *,
    scen_dir: str | None = None,
    out: str | None = None,
    resume: bool = False,
    workers: int | None = None,
    scheduler: str | None = None,
    summarize_path: str | None = None,
    as_json: bool = False,
    output: str | None = None,
    method: str = "graph",
    divergence: Any = None,
    build_options: dict[str, Any] | None = None,
    progress: bool = False,
) -> int:
    """``divroute scen MAP [MAP ...]`` (and ``--summarize RESULTS``): run, then print the
    summary (markdown, or JSON with ``as_json``) or write it to ``output``; the exit code.

    Every check that can fail does before any map is built, and nothing is written then.
    A map that fails stops nothing else; the command then raises :class:`DivrouteError`
    after the summary, naming it (the results file holds every other map, and a resumed
    run tries it again).
    """
    from .modelfile import atomic_write

    if output is not None:
        _check_report_path(output)
    if summarize_path is not None:
        if inputs or out is not None or resume or workers is not None or scheduler is not None:
            raise ParameterError("--summarize reads a results file: give no MAP, --out, "
                                 "--resume, --workers or --scheduler with it")
        summary = summarize(read_results(summarize_path))
        _emit(json.dumps(summary, indent=2) if as_json else summary_markdown(summary), output,
              atomic_write)
        return 0
    if not inputs:
        raise ParameterError("scen needs MAP [MAP ...] (files, directories or globs), or "
                             "--summarize RESULTS")
    opts = _options(build_options)
    pairs = pair_maps(inputs, scen_dir=scen_dir, water=opts["water"])
    try:
        rep = run_batch(pairs, out, method=method, divergence=divergence, workers=workers,
                        scheduler=scheduler, resume=resume, progress=progress,
                        build_options=opts)
    except KeyboardInterrupt:
        if out is not None:
            print(f"divroute scen: interrupted; {out} holds whole lines, --resume continues",
                  file=sys.stderr)
        raise
    summary = summarize(rep["rows"])
    if as_json:
        summary["run"] = {k: rep[k] for k in ("ran", "skipped", "failed", "duplicates",
                                              "dropped", "seconds", "workers")}
        text = json.dumps(summary, indent=2)
    else:
        text = summary_markdown(summary)
    _emit(text, output, atomic_write)
    if out is not None:
        maps = len(pairs) - len(rep["failed"])
        print(f"{out}: {len(rep['rows'])} scenarios of {maps} map{'s' if maps != 1 else ''} "
              f"({len(rep['ran'])} run now in {rep['seconds']:.1f} s, "
              f"{len(rep['skipped'])} complete before)", file=sys.stderr)
    if rep["failed"]:
        name, why = next(iter(rep["failed"].items()))
        more = f" and {len(rep['failed']) - 1} more" if len(rep["failed"]) > 1 else ""
        raise DivrouteError(f"map {name} failed ({why}){more}; the other maps' results are "
                            f"complete" + (", and --resume runs it again" if out else ""))
    return 0


def _check_report_path(path: str) -> None:
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise ParameterError(f"cannot write {p}: directory {parent} does not exist")
    if p.is_dir():
        raise ParameterError(f"cannot write {p}: it is a directory")


def _emit(text: str, output: str | None, atomic_write) -> None:
    if output is None:
        print(text, end="" if text.endswith("\n") else "\n")
        return
    atomic_write(output, lambda fh: fh.write(text.encode()))
    print(f"wrote {output}", file=sys.stderr)


__all__ = ["BUILD_DEFAULTS", "ROW_FIELDS", "ScenPair", "map_planners", "pair_maps",
           "read_results", "run_batch", "run_map", "scen_command", "single_pair", "summarize",
           "summary_markdown"]
