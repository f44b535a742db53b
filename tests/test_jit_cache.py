"""numba's cache for a user who can write it neither next to the code nor in the home folder
(a service account, a container's user): divroute still imports, caching in a private folder
of its own, or compiling uncached where that folder is not safe."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

PROBE = """
import json, warnings
import numba.core.caching as caching
# Only NUMBA_CACHE_DIR's locator, and it unset: as where neither the package's __pycache__
# nor the home folder can be written.
caching.CacheImpl._locator_classes = [caching.UserProvidedCacheLocator]
with warnings.catch_warnings(record=True) as seen:
    warnings.simplefilter("always")
    import divroute.planner, divroute.descent, divroute.locate
import numba
from divroute.locate import _find_one
said = [str(w.message) for w in seen if "numba can write" in str(w.message)]
print(json.dumps({"dir": numba.config.CACHE_DIR, "cache": type(_find_one._cache).__name__,
                  "warnings": said}))
"""


def probe(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["TMPDIR"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX users")
def test_no_cache_folder_falls_back_to_a_private_one(tmp_path):
    got = probe(tmp_path)
    private = tmp_path / f"divroute-numba-{os.getuid()}"
    assert got["dir"] == str(private) and got["cache"] == "FunctionCache"
    assert oct(private.stat().st_mode & 0o777) == oct(0o700)
    assert len(got["warnings"]) == 1 and str(private) in got["warnings"][0]


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX users")
def test_a_shared_writable_folder_is_not_trusted(tmp_path):
    private = tmp_path / f"divroute-numba-{os.getuid()}"
    private.mkdir()
    private.chmod(0o777)  # another user could have put compiled code there
    got = probe(tmp_path)
    assert got["cache"] == "NullCache"  # compiled on first use, nothing loaded from there
    assert len(got["warnings"]) == 1 and "compiling it on first use" in got["warnings"][0]


def test_compile_seconds_counts_this_threads_compilation():
    import threading
    import time

    import numba

    from divroute._jit import compile_seconds

    @numba.njit
    def fresh(x):  # compiled at its first call, here
        return x * 2 + 1

    c0, t0 = compile_seconds(), time.perf_counter()
    assert fresh(3) == 7
    spent, wall = compile_seconds() - c0, time.perf_counter() - t0
    assert 0 < spent <= wall
    seen = []
    other = threading.Thread(target=lambda: seen.append(compile_seconds()))
    other.start()
    other.join()
    assert seen == [0.0]  # another thread's clock is its own


FIRST_RAW = """
import json, sys, time
import divroute
from divroute._jit import compile_seconds
p = divroute.load(sys.argv[1])  # prepared: taut routes' kernels loaded, not the raw ones
c0, t0 = compile_seconds(), time.perf_counter()
r = p.route((1.5, 1.5), (8.5, 8.5), method="mesh", taut=False)
wall, loaded = time.perf_counter() - t0, compile_seconds() - c0
r2 = p.route((1.5, 2.5), (8.5, 7.5), method="mesh", taut=False)
print(json.dumps({"wall": wall, "loaded": loaded, "seconds": r.seconds, "next": r2.seconds,
                  "prepare": p.timings.get("prepare_mesh")}))
"""


def test_a_first_raw_route_leaves_loading_its_compiled_code_out(tmp_path):
    import divroute

    model = tmp_path / "m.npz"
    divroute.build(divroute.Domain([(0, 0), (10, 0), (10, 10), (0, 10)]), vertices=1500,
                   coords=8).save(model)
    out = subprocess.run([sys.executable, "-c", FIRST_RAW, str(model)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["loaded"] > 2e-3  # the raw walk's kernel and the path check, from the cache
    assert got["seconds"] <= got["wall"] - got["loaded"] + 1e-4
    assert got["seconds"] < 10 * got["next"] + 2e-3  # about as fast as the next route
