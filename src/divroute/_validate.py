"""One set of argument checks for the API, the command line and the service.

Each check raises :class:`ParameterError` (or the exception given) with a message that names
the parameter, what it expected and what it got, and returns the value in its plain Python
type.  ``bool`` is never an integer here (``True`` is a mistake for ``coords``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator

import numpy as np

from .errors import OutsideDomainError, ParameterError


def number_text(v) -> str:
    """A coordinate as messages print it: exact and short (Python's repr, which round-trips;
    ``5`` for 5.0), so a point 10,000,000.5 is not shown as 1e+07."""
    t = repr(float(v))
    return t[:-2] if t.endswith(".0") else t


def point_text(x, y) -> str:
    """``(x, y)`` with :func:`number_text` coordinates."""
    return f"({number_text(x)}, {number_text(y)})"


def is_integer(value) -> bool:
    """An int or numpy integer, but not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_real(value) -> bool:
    """An int, float or numpy number, but not a bool."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def check_int(value, name: str, *, minimum: int | None = None, allow_none: bool = False):
    """``value`` as an int (>= ``minimum``), or None when ``allow_none``."""
    if value is None and allow_none:
        return None
    if not is_integer(value) or (minimum is not None and value < minimum):
        expected = ("None or " if allow_none else "") + "an integer" + (
            f" >= {minimum}" if minimum is not None else "")
        raise ParameterError(f"{name} must be {expected}, got {value!r}")
    return int(value)


def check_real(value, name: str, *, what: str = "a number", allow_none: bool = False,
               finite: bool = False):
    """``value`` as a float, or None when ``allow_none``."""
    if value is None and allow_none:
        return None
    expected = ("None or " if allow_none else "") + what
    try:
        number = float(value) if is_real(value) else None
    except OverflowError:  # an int beyond float64
        raise ParameterError(f"{name} must be {expected}, got an integer beyond float64 "
                             f"({_shown(value)})") from None
    if number is None or (finite and not math.isfinite(number)):
        raise ParameterError(f"{name} must be {expected}, got {_shown(value)}")
    return number


def check_bool(value, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def check_choice(value, name: str, choices: Iterable[str]) -> str:
    choices = list(choices)
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return value


def check_path(path, exc=ParameterError) -> None:
    if not isinstance(path, (str, os.PathLike)):
        raise exc(f"expected a file path, got {type(path).__name__}")


def check_seed(seed) -> int:
    return check_int(seed, "seed", minimum=0)


#: The element types of a point taken on the fast path: Python floats, and numpy's, as a
#: tuple of an array's row gives them.
_FLOATS = (float, np.float64)
#: The containers taken on the fast path: tuples, and lists as JSON gives them.
_PAIRS = (tuple, list)


def as_ends(start, goal) -> np.ndarray:
    """Two (x, y) points as one contiguous (2, 2) float64 array, each checked as
    :func:`as_point` checks it (and named "start" and "goal" in its messages)."""
    ts, tg = type(start), type(goal)
    if ts is tg is np.ndarray:
        if (start.shape == goal.shape == (2,) and start.dtype == goal.dtype == np.float64):
            ends = np.empty((2, 2))  # rows of arrays, in 0.8 us
            ends[0] = start
            ends[1] = goal
            fin = math.isfinite
            if fin(ends[0, 0]) and fin(ends[0, 1]) and fin(ends[1, 0]) and fin(ends[1, 1]):
                return ends
    elif ts in _PAIRS and tg in _PAIRS and len(start) == 2 and len(goal) == 2:
        x0, y0 = start
        x1, y1 = goal
        fin = math.isfinite
        if (type(x0) in _FLOATS and type(y0) in _FLOATS and type(x1) in _FLOATS
                and type(y1) in _FLOATS and fin(x0) and fin(y0) and fin(x1) and fin(y1)):
            return np.array(((x0, y0), (x1, y1)))  # tuples of floats, in 0.9 us
    # The rest point by point, with their messages.
    ends = np.empty((2, 2))
    ends[0] = as_point(start, "start")
    ends[1] = as_point(goal, "goal")
    return ends


def as_points(points, what: str = "points", *, single_ok: bool = True
              ) -> tuple[np.ndarray, bool]:
    """Points as an (N, 2) float64 array, and whether one (x, y) pair was given (read as
    (1, 2); refused unless ``single_ok``).  Numbers only, as :func:`as_point` takes them:
    Python ints of any size, floats and numpy numbers, not text, bools or complex; a masked
    array only without masked entries.  Never reshaped: (x, y, yaw) poses, or an (N, 2) array
    transposed, are refused with their shape rather than read as other points.  Non-finite
    coordinates are left to the caller (a point there is outside the domain)."""
    if type(points) is np.ndarray and points.dtype == np.float64:
        raw = points  # the common case: no copy, no per-item checks
    elif isinstance(points, np.ndarray):
        if isinstance(points, np.ma.MaskedArray) and np.ma.is_masked(points):
            raise ParameterError(f"{what} has masked entries: give only the points to use")
        raw = np.asarray(points)
        if raw.dtype.kind not in "iufO":
            kind = _KINDS.get(raw.dtype.kind, raw.dtype.name)
            raise ParameterError(f"{what} must be an (N, 2) array of numbers, got "
                                 f"{_shown(points)} ({kind} values)")
        if raw.dtype.kind == "O":
            _numbers_only(raw, points, what)
    else:  # lists and tuples, item by item (True is a mistake, not the number 1)
        if isinstance(points, Iterator):  # a generator or zip of pairs: its items
            points = list(points)
        try:
            raw = np.array(points, dtype=object)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{what} must be an (N, 2) array of numbers, got "
                                 f"{_shown(points)} ({type(exc).__name__})") from None
        _numbers_only(raw, points, what)
    if raw.size == 0 and raw.ndim >= 1:  # no points: [] or an empty (0, 2) array
        return np.empty((0, 2)), False
    single = raw.shape == (2,)
    if single and not single_ok:
        raise ParameterError(f"{what} must be an (N, 2) array of points, got one point")
    if not single and (raw.ndim != 2 or raw.shape[1] != 2):
        raise ParameterError(f"{what} must be an (N, 2) array of (x, y) points"
                             f"{' or one (x, y) point' if single_ok else ''}, got shape "
                             f"{raw.shape}")
    try:
        P = np.asarray(raw.reshape(-1, 2), dtype=np.float64)
    except OverflowError:  # an int beyond float64: far outside any domain
        raise OutsideDomainError(f"{what}: a point is outside the domain (a coordinate beyond "
                                 "float64)") from None
    return P, single


def _numbers_only(raw: np.ndarray, points, what: str) -> None:
    """Refuse an object array unless it holds numbers only (rows of unequal length hold
    lists; a scalar is no array of points)."""
    if raw.ndim == 0:
        why = "one value, not points" if is_real(raw.item()) else "not an array of points"
    else:
        bad = next((v for v in raw.ravel().tolist() if not is_real(v)), None)
        if bad is None:
            return
        why = ("rows of unequal length" if isinstance(bad, (list, tuple, np.ndarray)) else
               f"{_shown(bad)} is not a number")
    raise ParameterError(f"{what} must be an (N, 2) array of numbers, got {_shown(points)} "
                         f"({why})")


#: How messages name the kinds of numpy arrays that hold no numbers.
_KINDS = {"U": "text", "S": "bytes", "b": "bool", "c": "complex", "M": "datetime",
          "m": "timedelta", "V": "raw"}


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def as_point(p, what: str, expected: str = "an (x, y) point") -> np.ndarray:
    """An (x, y) point as a (2,) float64 array; a non-finite point is 'outside'.

    Numbers only: Python ints (of any size), floats and numpy numbers, not strings or bools.
    ``expected`` is what the messages say was wanted.
    """
    tp = type(p)
    if tp in _PAIRS and len(p) == 2:
        x, y = p
        if type(x) in _FLOATS and type(y) in _FLOATS and math.isfinite(x) and math.isfinite(y):
            return np.array((x, y))  # the common case, in 0.3 us
    elif tp is np.ndarray and p.shape == (2,) and p.dtype == np.float64:
        if math.isfinite(p[0]) and math.isfinite(p[1]):  # a row of an array, in 0.5 us
            return p.copy()
    if type(p).__name__ == "Point" and type(p).__module__.startswith("shapely"):
        if p.is_empty or p.has_z:
            raise ParameterError(f"{what} must be {expected}, got {p.wkt}")
        # A shapely Point (no import of shapely here).
        return as_point((p.x, p.y), what, expected)
    try:
        raw = np.asarray(p)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{what} must be {expected}, got {p!r}") from exc
    if raw.shape != (2,) and raw.dtype.kind not in "USV":  # text is named below
        got = _shown(p) if raw.ndim == 0 else f"shape {raw.shape}"
        raise ParameterError(f"{what} must be {expected}, got {got}")
    # (True, 0.5) converts to a float array: bools are looked for among the items too.
    items = list(p) if tp in _PAIRS else raw.tolist()
    if raw.ndim == 0 or raw.dtype.kind not in "iufO" or not all(is_real(v) for v in items):
        raise ParameterError(f"{what} must be {expected}, got {p!r}")
    try:
        P = np.array([float(v) for v in items])
    except OverflowError:  # an int beyond float64: far outside any domain
        raise OutsideDomainError(f"{what} {_shown(p)} is outside the domain (a coordinate "
                                 "beyond float64)") from None
    if not (math.isfinite(P[0]) and math.isfinite(P[1])):
        raise OutsideDomainError(f"{what} ({P[0]}, {P[1]}) is not a finite point")
    return P
