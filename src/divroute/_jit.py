"""numba decorators for the inherently sequential loops (walks, searches), with a plain
Python fallback where numba is missing."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

try:
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False


def _cached_jit(**options):
    """numba.njit(cache=True, **options), for a user who can write no cache too.

    numba caches compiled code next to the source (``__pycache__``) or under the user's home,
    and refuses ``cache=True`` at decoration, at import, where it can write neither (a
    service account, a container's user, systemd's DynamicUser: a QA sweep found every
    command, ``--version`` too, ending in its traceback).  The cache then goes to a folder
    of this user's own in the temporary directory (:func:`_private_cache_dir`), with one
    warning; where even that fails, the kernels compile on first use, uncached."""
    cached = numba.njit(cache=True, **options)
    plain = numba.njit(**options)

    def decorate(f):
        try:
            return cached(f)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            with _FALLBACK_LOCK:  # modules import on two threads while a model loads
                if _FALLBACK["dir"] is None:
                    _FALLBACK["dir"] = _private_cache_dir() or ""
                    _warn_cache(_FALLBACK["dir"])
            if _FALLBACK["dir"]:
                try:
                    return cached(f)
                except RuntimeError:
                    pass
            return plain(f)

    return decorate


#: The cache folder taken where numba's own were not writable ("" where none was).
_FALLBACK: dict = {"dir": None}
_FALLBACK_LOCK = threading.Lock()


def _private_cache_dir() -> str | None:
    """``<tmp>/divroute-numba-<uid>``, made private (mode 0700) and checked to be this user's
    and writable by no one else (compiled code is loaded from it), set as numba's cache
    folder; None where it cannot be."""
    import stat
    import tempfile

    uid = os.getuid() if hasattr(os, "getuid") else None
    path = os.path.join(tempfile.gettempdir(),
                        f"divroute-numba-{uid if uid is not None else 'user'}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        st = os.lstat(path)
        if (not stat.S_ISDIR(st.st_mode) or (uid is not None and st.st_uid != uid)
                or st.st_mode & 0o022 or not os.access(path, os.W_OK)):
            return None
    except OSError:
        return None
    numba.config.CACHE_DIR = path
    return path


def _warn_cache(path: str) -> None:
    import warnings

    from .errors import DivrouteWarning

    where = (f"caching it in {path}" if path else "compiling it on first use in every process")
    # At import: no line of a caller to show, only the message.
    warnings.warn_explicit(f"numba can write its compiled code neither next to divroute nor in "
                           f"the home folder; {where} (set NUMBA_CACHE_DIR to choose a folder)",
                           DivrouteWarning, "divroute", 0, module="divroute._jit")


class _CompileTime(threading.local):
    """Seconds each thread spends holding numba's compiler lock: compiling a kernel, or
    loading its compiled code from the cache, as the first call of a kernel in a process
    does (10-30 ms each).  numba's event API (``numba:compiler_lock``; its
    ``numba:compile`` event does not cover cache loads) reports the hold in the thread that
    holds the lock; nested holds count once.  ``total`` is a plain attribute (class defaults,
    per-thread values), read in a few tens of nanoseconds by every route."""

    total = 0.0
    depth = 0
    since = 0.0

    def start(self) -> None:
        if self.depth == 0:
            self.since = time.perf_counter()
        self.depth += 1

    def end(self) -> None:
        self.depth -= 1
        if self.depth == 0:
            self.total += time.perf_counter() - self.since


#: This thread's seconds in numba's compiler so far (``COMPILE_TIME.total``).
COMPILE_TIME = _CompileTime()


def compile_seconds() -> float:
    """The seconds the calling thread has spent in numba's compiler so far (compiling, or
    loading compiled code from the cache): one-off set-up that a route's clock leaves out
    (:meth:`divroute.planner.Planner.route`).  0 where numba or its event API is missing."""
    return COMPILE_TIME.total


def _listen() -> None:
    try:
        from numba.core import event

        listener = type("_Listener", (event.Listener,), {
            "on_start": lambda self, e: COMPILE_TIME.start(),
            "on_end": lambda self, e: COMPILE_TIME.end()})()
        event.register("numba:compiler_lock", listener)
    except Exception:  # noqa: BLE001 - an older or newer numba without this API: no clock
        pass


if HAVE_NUMBA:
    _listen()
    #: Compiled, cached on disk, GIL released.
    njit = _cached_jit(nogil=True)
    #: The same, letting the length-n dot products vectorise by reassociation (2-3x measured);
    #: no nnan / ninf flags, since +inf distances and NaN guards are meaningful here.
    njit_dot = _cached_jit(nogil=True, fastmath={"reassoc", "contract"})
else:  # pragma: no cover - exercised only without numba

    def njit(f):
        return f

    njit_dot = njit


_BLAS_MODULE = "scipy.linalg.cython_blas"


#: Guards the entry light_blas_check puts in sys.modules: (the module, contexts open).
_BLAS_LOCK = threading.Lock()
_BLAS_STATE: dict = {"module": None, "open": 0}


@contextlib.contextmanager
def light_blas_check():
    """Around numba's first compilation or cache load of a process: let it check for scipy's
    BLAS without importing all of :mod:`scipy.linalg`.

    numba sets up its typing registries on first use, and one of them (its array maths)
    checks that BLAS is there by importing ``scipy.linalg.cython_blas``.  That import runs
    ``scipy/linalg/__init__.py`` first, which pulls in numpy.f2py, numpy.testing and
    unittest: 80-120 ms of a model's load here, for a module no kernel of divroute uses.  In
    this context the extension module alone is loaded and put in ``sys.modules``, which is
    all the check needs.  When the last context open in the process closes, the entry is
    removed again, so a later ``import scipy.linalg`` runs as usual (and finds the same,
    already loaded, extension module); if scipy.linalg was imported meanwhile (it found the
    entry, so nothing bound it to the package), the module is bound to it as an import of
    the submodule would have.  Where anything is unexpected (scipy.linalg or numba's array
    maths already imported, the file not found, a failed load) it does nothing and numba
    imports scipy.linalg itself."""
    with _BLAS_LOCK:
        if (_BLAS_STATE["open"] == 0 and HAVE_NUMBA and _BLAS_MODULE not in sys.modules
                and "scipy.linalg" not in sys.modules
                and "numba.np.arraymath" not in sys.modules):
            module = _load_alone(_BLAS_MODULE)
            if module is not None:
                sys.modules[_BLAS_MODULE] = module
                _BLAS_STATE["module"] = module
        _BLAS_STATE["open"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_STATE["open"] -= 1
            module = _BLAS_STATE["module"]
            if _BLAS_STATE["open"] == 0 and module is not None:
                _BLAS_STATE["module"] = None
                linalg = sys.modules.get("scipy.linalg")
                if linalg is None:
                    if sys.modules.get(_BLAS_MODULE) is module:
                        del sys.modules[_BLAS_MODULE]
                elif not hasattr(linalg, "cython_blas"):
                    linalg.cython_blas = module


def _load_alone(name: str):
    """The extension module ``name`` (a submodule of a package's subpackage) loaded without
    importing its subpackage, or None."""
    import importlib.machinery
    import importlib.util

    top, *middle, leaf = name.split(".")
    try:
        package = importlib.import_module(top)
        base = os.path.join(os.path.dirname(package.__file__), *middle)
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(base, leaf + suffix)
            if os.path.isfile(path):
                loader = importlib.machinery.ExtensionFileLoader(name, path)
                spec = importlib.util.spec_from_file_location(name, path, loader=loader)
                module = importlib.util.module_from_spec(spec)
                loader.exec_module(module)
                return module
    except Exception:  # noqa: BLE001 - numba then imports scipy.linalg, as without this
        return None
    return None
