"""numba decorators for the inherently sequential loops (walks, searches), with a plain
Python fallback where numba is missing."""

from __future__ import annotations

try:
    import numba

    #: Compiled, cached on disk, GIL released.
    njit = numba.njit(cache=True, nogil=True)
    #: The same, letting the length-n dot products vectorise by reassociation (2-3x measured);
    #: no nnan / ninf flags, since +inf distances and NaN guards are meaningful here.
    njit_dot = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(f):
        return f

    njit_dot = njit
