"""Reduced f-divergence distances d_f(y, z) of eq. (4), one-to-all fields and site matrices.

``d_f(y, z) = sum_j phi_j(y) f(phi_j(z) / phi_j(y))`` with ``y`` the *target*; the argument
order matters because the reduced distance is not symmetric.

Zeros, deliberately
-------------------
Boundary vertices have exactly-zero coordinates (the box basis gives them a single 1).  A term
with ``phi_j(y) > 0`` and ``phi_j(z) = 0`` is ``phi_j(y) f(0)``; one with ``phi_j(y) = 0`` and
``phi_j(z) > 0`` is ``phi_j(z) f*(0)`` where ``f*(0) = lim_{t->inf} f(t) / t``; one with both
zero is 0.  So KL (``f(0) = +inf``) is ``+inf`` at boundary vertices for every interior target:
the walker is never drawn onto the boundary.  No numpy warning is raised on the way.  Interior
coordinates are floored at :data:`divroute.coordinates.COORD_FLOOR` (1e-300) by the coordinate
solver, so their logarithms stay finite (>= -690.8).

Pickling and saving, by name
----------------------------
A built-in divergence pickles as its name (unpickling calls :func:`get_divergence`), since
its lambdas cannot be pickled.  A custom divergence pickles as a dataclass whose ``f``
follows pickle's rule for functions: a module-level function by reference, anything else
not at all (cloudpickle, which Dask uses, pickles lambdas by value).

A model file stores a divergence as JSON (:func:`describe`): a built-in by its name, a
custom one by the importable name ``"module:qualname"`` of its function plus ``name``,
``f0`` and ``fstar0``.  Saving refuses, with :class:`ParameterError`, a function that cannot
be named: a lambda, a function defined inside another, a callable object, a builtin.
Loading (:func:`from_description`) imports the module with :mod:`importlib` and accepts only
a plain Python function (``types.FunctionType``) whose ``__module__`` and ``__qualname__``
are those stored, so a file cannot name ``os.system`` or ``builtins.eval``; anything else is
refused with an error naming the function.  Importing a module runs its code: load models
only from sources you would take the named module from.
"""

from __future__ import annotations

import collections
import importlib
import sys
import threading
import types
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ParameterError

NAMES = ("kl", "rkl", "hellinger", "chi2", "l2")


@dataclass(frozen=True)
class Divergence:
    """A strictly convex f with f(1) = 0, and how to evaluate its reduced divergence.

    Attributes
    ----------
    name : str
    f : callable, vectorised on positive float64 arrays
    f0 : float, ``f(0)`` (the term's value per unit ``phi_j(y)`` when ``phi_j(z) = 0``)
    fstar0 : float, ``lim_{t->inf} f(t)/t`` (per unit ``phi_j(z)`` when ``phi_j(y) = 0``)
    transform : str or None, the stored per-vertex transform of the fast one-to-all field
        (``"log"``, ``"sqrt"``, ``"square"``, ``"phi"``, ``"l2"``) or None for elementwise.
    """

    name: str
    f: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    f0: float
    fstar0: float
    transform: str | None = None
    fprime: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
    #: ``term(y, z, z / y) = y f(z / y)`` in a form that does not overflow (chi2 squares the
    #: ratio, which overflows for y at the 1e-300 floor although z^2 / y may be finite).
    term: Callable | None = None
    #: A custom f that takes complex arguments (numpy's log, sqrt, powers ...): its derivative
    #: by the complex step (:meth:`derivative`), found by :func:`custom`.
    complex_step: bool = False

    def derivative(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``f'(x)`` for x >= 0: analytic for the built-ins; for a custom f, by the complex
        step ``Im f(x + ih) / h`` where f takes complex numbers (no cancellation, so exact
        to rounding down to x = 1e-300, the floor of the coordinates: the ratios phi(z) / y
        of a descent reach 1e-261 in narrow corridors), else (and below that) by
        :func:`_difference`: central differences with the relative step 1e-6 x, which never
        crosses 0, where f may be undefined; forward ones where that step is below f's
        resolution and at x = 0."""
        if self.fprime is not None:
            return self.fprime(x)
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(all="ignore"):
            if not self.complex_step:
                return _difference(self.f, x, _REAL_STEP)
            h = _COMPLEX_STEP * x
            ok = h >= _MIN_COMPLEX_STEP
            d = np.imag(np.asarray(self.f(x + 1j * np.where(ok, h, 1.0)))) / np.where(ok, h, 1.0)
            if not np.all(ok):
                d = np.where(ok, d, _difference(self.f, x, _REAL_STEP))
            return d

    @property
    def is_divergence(self) -> bool:
        return self.name != "l2"

    def __repr__(self) -> str:
        return f"Divergence({self.name!r})"

    def __reduce_ex__(self, protocol):
        # A built-in's lambdas cannot be pickled: it travels as its name.
        if _BUILTIN.get(self.name) == self:
            return (get_divergence, (self.name,))
        return super().__reduce_ex__(protocol)

    @property
    def is_builtin(self) -> bool:
        return _BUILTIN.get(self.name) == self


#: Relative steps of a custom f's derivative (:meth:`Divergence.derivative`).
_COMPLEX_STEP = 1e-8
_REAL_STEP = 1e-6
#: The smallest complex step (that of x = 1e-300): below, h loses bits as a subnormal.
_MIN_COMPLEX_STEP = 1e-308


def _difference(f, x, rel):
    """f'(x) by central differences with the step ``rel * x``, which never leaves (0, inf);
    forward, with the step ``rel``, where that step is below f's resolution (x near 0 with
    f(0) finite: both values round to f(0)) and at x = 0."""
    h = rel * x
    fr = np.asarray(f(x + h), dtype=np.float64)
    fl = np.asarray(f(x - h), dtype=np.float64)
    d = (fr - fl) / (2 * h)
    lost = (x < 1) & ~(np.abs(fr - fl) > 8 * np.finfo(np.float64).eps * np.maximum(
        np.abs(fr), np.abs(fl)))
    if np.any(lost):
        xs = x[lost] if np.ndim(x) else x
        d_fwd = (np.asarray(f(xs + rel), dtype=np.float64)
                 - np.asarray(f(xs), dtype=np.float64)) / rel
        if np.ndim(d):
            d[lost] = d_fwd
        else:
            d = d_fwd
    return d


def _takes_complex(f) -> bool:
    """Whether the complex step gives f's derivative: f takes complex arguments, its real
    part is f and its derivative agrees with central differences on a grid (a function
    using abs, maximum or a cast to float does not)."""
    x = np.geomspace(1e-3, 1e3, 13)
    try:
        # (No warnings.catch_warnings: it changes the process's filters, which other threads
        # share.  A function that casts complex to float warns once, as numpy does.)
        with np.errstate(all="ignore"):
            z = np.asarray(f(x + 1j * (_COMPLEX_STEP * x)))
            fx = np.asarray(f(x), dtype=np.float64)
            slope = _difference(f, x, 1e-4)
    except Exception:  # noqa: BLE001 - a user's function may raise anything on complex input
        return False
    if not np.iscomplexobj(z) or z.shape != x.shape:
        return False
    d = z.imag / (_COMPLEX_STEP * x)
    return bool(np.isfinite(d).all() and np.allclose(z.real, fx, rtol=1e-9, atol=1e-12)
                and np.allclose(d, slope, rtol=1e-5, atol=1e-6))


def _kl(x):
    return -np.log(x)


def _rkl(x):
    return x * np.log(x)


def _hellinger(x):
    return 2.0 * (1.0 - np.sqrt(x))


def _chi2(x):
    return x * x - 1.0


KL = Divergence("kl", _kl, np.inf, 0.0, "log", lambda x: -1.0 / x)
RKL = Divergence("rkl", _rkl, 0.0, np.inf, "phi", lambda x: np.log(x) + 1.0)
HELLINGER = Divergence("hellinger", _hellinger, 2.0, 0.0, "sqrt", lambda x: -1.0 / np.sqrt(x))
CHI2 = Divergence("chi2", _chi2, -1.0, np.inf, "square", lambda x: 2.0 * x,
                  lambda y, z, r: z * r - y)
#: The L2 distance between the (reduced) Poisson kernels, Fig. 1 left; not a divergence, and
#: trapped in local minima on complex domains.  See :func:`l2_distance`.
L2 = Divergence("l2", lambda x: (x - 1.0) ** 2, 1.0, np.inf, "l2", lambda x: 2.0 * (x - 1.0))
_BUILTIN = {d.name: d for d in (KL, RKL, HELLINGER, CHI2, L2)}
ALIASES = {
    "kullback-leibler": "kl",
    "reverse-kl": "rkl",
    "h": "hellinger",
    "chi-squared": "chi2",
    "chisq": "chi2",
}


def custom(
    f: Callable,
    *,
    name: str = "custom",
    f0: float | None = None,
    fstar0: float | None = None,
    check: bool = True,
) -> Divergence:
    """A user-supplied strictly convex ``f`` with ``f(1) = 0``.

    ``f0`` defaults to ``f(0)``; where that is NaN (``0 log 0``) to the limit from the right
    when ``f(1e-200)`` and ``f(1e-300)`` agree, and to ``+inf`` otherwise.  ``fstar0``
    (``lim f(t)/t``) defaults to ``f(t)/t`` at t = 1e16 when it agrees with t = 1e12 (values
    below 1e-9 are taken as 0), and to ``+inf`` otherwise.  Pass them for exact values.
    With ``check`` the function is probed on a grid: ``f(1) = 0`` and strict midpoint
    convexity must hold, otherwise :class:`ParameterError` says which failed.

    The descent's gradient needs ``f'``: by the complex step where f takes complex numbers
    as numpy's functions do (probed here; exact to rounding), else by central differences
    (:meth:`Divergence.derivative`).  Values are ``y f(z / y)`` evaluated as written: where
    ``f(z / y)`` overflows (a super-linear f at ratios beyond about 1e154, which a target's
    coordinate at the 1e-300 floor gives) the value is +inf; the built-in chi2 has an
    overflow-free form for that reason.  :func:`get_divergence` makes one Divergence per
    function (the last :data:`CUSTOM_MEMO`), so a function passed with every query is
    probed once.
    """
    if not callable(f):
        raise ParameterError(f"divergence must be a name or a callable, got {type(f).__name__}")
    with np.errstate(all="ignore"):
        try:
            one = float(np.asarray(f(np.array([1.0])), dtype=np.float64).ravel()[0])
        except Exception as exc:  # noqa: BLE001 - a user's function may raise anything
            raise ParameterError(f"the divergence function failed on x = 1: {exc}") from exc
        if check:
            if not abs(one) <= 1e-9:
                raise ParameterError(f"a divergence needs f(1) = 0, got f(1) = {one:.6g}")
            x = np.geomspace(1e-6, 1e6, 241)
            h = 1e-3 * x
            try:
                fx = np.asarray(f(x), dtype=np.float64)
                fl = np.asarray(f(x - h), dtype=np.float64)
                fr = np.asarray(f(x + h), dtype=np.float64)
            except Exception as exc:  # noqa: BLE001
                raise ParameterError(
                    f"the divergence function failed on a test grid: {exc}"
                ) from exc
            second = fl + fr - 2 * fx
            ok = np.isfinite(second)
            tol = 1e-12 * (np.abs(fl) + np.abs(fr) + 2 * np.abs(fx))
            if (
                not np.any(ok)
                or np.any(second[ok] <= -tol[ok])
                or np.count_nonzero(second[ok] > tol[ok]) < 0.5 * ok.sum()
            ):
                bad = x[ok][np.argmin(second[ok])] if np.any(ok) else float("nan")
                raise ParameterError(
                    f"the divergence function must be strictly convex; it is not near x = {bad:.3g}"
                )
        if f0 is None:
            v = float(np.asarray(f(np.array([0.0])), dtype=np.float64).ravel()[0])
            if np.isnan(v):
                # 0 log 0 and the like: take the limit from the right when it has settled.
                u1, u2 = (float(np.asarray(f(np.array([t])), dtype=np.float64).ravel()[0])
                          for t in (1e-200, 1e-300))
                v = u2 if np.isfinite(u2) and abs(u1 - u2) <= 1e-6 * (1 + abs(u2)) else np.inf
            f0 = v if np.isfinite(v) else np.inf
        if fstar0 is None:
            a, b = (float(np.asarray(f(np.array([t])), dtype=np.float64).ravel()[0]) / t
                    for t in (1e12, 1e16))
            if np.isfinite(a) and np.isfinite(b) and abs(a - b) <= 1e-4 * (1 + abs(b)):
                fstar0 = 0.0 if abs(b) < 1e-9 else b
            else:
                fstar0 = np.inf
    return Divergence(name, f, float(f0), float(fstar0), None,
                      complex_step=_takes_complex(f))


def get_divergence(spec: str | Callable | Divergence) -> Divergence:
    """A :class:`Divergence` from a name (``kl, rkl, hellinger, chi2, l2``) or a callable f."""
    if isinstance(spec, Divergence):
        return spec
    if isinstance(spec, str):
        key = ALIASES.get(spec.lower(), spec.lower())
        if key in _BUILTIN:
            return _BUILTIN[key]
        raise ParameterError(
            f"divergence must be one of {', '.join(NAMES)} or a callable f, got {spec!r}"
        )
    # One Divergence per function: each route that passes the same f gets the same object,
    # so its probes run once and the caches keyed by it (a planner's field evaluators) hold
    # one entry, not one per call (a QA sweep: 200 after 200 calls).  The last
    # CUSTOM_MEMO functions are kept (each Divergence holds its f, so a weak mapping would
    # keep them all).
    try:
        with _CUSTOM_LOCK:
            hit = _CUSTOM.get(spec)
            if hit is not None:
                _CUSTOM.move_to_end(spec)
                return hit
    except TypeError:  # an unhashable callable: made each time
        return custom(spec)
    hit = custom(spec)
    with _CUSTOM_LOCK:
        hit = _CUSTOM.setdefault(spec, hit)
        while len(_CUSTOM) > CUSTOM_MEMO:
            _CUSTOM.popitem(last=False)
    return hit


#: How many custom functions :func:`get_divergence` remembers the Divergence of.
CUSTOM_MEMO = 64
_CUSTOM: collections.OrderedDict = collections.OrderedDict()
_CUSTOM_LOCK = threading.Lock()


def function_name(f) -> str:
    """The importable name ``"module:qualname"`` of a plain module-level function.

    Raises
    ------
    ParameterError
        For a lambda, a function defined inside another, a callable object or a builtin,
        or a function that its module no longer holds under its name: none could be found
        again by name.
    """
    what = getattr(f, "__qualname__", None) or type(f).__name__
    if not isinstance(f, types.FunctionType):
        raise ParameterError(
            f"the divergence function {what!r} is a {type(f).__name__}, not a plain Python "
            "function, so it cannot be saved by name: define f with def at module level")
    mod, qual = f.__module__, f.__qualname__
    if f.__name__ == "<lambda>":
        raise ParameterError(
            f"the divergence function {qual!r} is a lambda, which has no importable name: "
            "define f with def at module level to save it")
    if "<locals>" in qual.split("."):
        raise ParameterError(
            f"the divergence function {qual!r} is defined inside another function, so it "
            "cannot be imported by name: define it at module level to save it")
    obj = sys.modules.get(mod) if isinstance(mod, str) else None
    for part in qual.split(".") if obj is not None else ():
        obj = getattr(obj, part, None)
    if obj is not f:
        raise ParameterError(
            f"the divergence function {mod}:{qual} is not what its module holds under that "
            "name (redefined or decorated?), so it cannot be saved by name")
    return f"{mod}:{qual}"


def import_function(name: str) -> types.FunctionType:
    """The function that :func:`function_name` named: imported, and checked to be a plain
    Python function whose ``__module__`` and ``__qualname__`` are exactly ``name``'s.

    Raises
    ------
    ParameterError
        A malformed name, a module that does not import, or an object that is not such a
        function (``os:system``, ``builtins:eval``, a class, ...); the message names it.
    """
    if not isinstance(name, str) or name.count(":") != 1:
        raise ParameterError(f"divergence function {name!r} is not a 'module:qualname' name")
    mod, qual = name.split(":")
    if not all(p.isidentifier() for p in mod.split(".") + qual.split(".")):
        raise ParameterError(f"divergence function {name!r} is not a 'module:qualname' name")
    try:
        obj = importlib.import_module(mod)
    except Exception as exc:  # noqa: BLE001 - importing runs the module's code
        raise ParameterError(f"divergence function {name}: cannot import module {mod!r} "
                             f"({type(exc).__name__}: {exc})") from None
    for part in qual.split("."):
        obj = getattr(obj, part, None)
    if (not isinstance(obj, types.FunctionType) or obj.__module__ != mod
            or obj.__qualname__ != qual):
        got = "nothing" if obj is None else f"a {type(obj).__name__}"
        if isinstance(obj, types.FunctionType):
            got = f"the function {obj.__module__}:{obj.__qualname__}"
        raise ParameterError(f"divergence function {name}: the name gives {got}, not a plain "
                             "Python function of that module and name")
    return obj


def describe(div: Divergence) -> str | dict:
    """A JSON-ready description of a divergence: a built-in's name, or for one made by
    :func:`custom` ``{"function": "module:qualname", "name", "f0", "fstar0"}``.

    Raises ParameterError when it cannot be described (see :func:`function_name`).
    """
    if div.is_builtin:
        return div.name
    if div.transform is not None or div.fprime is not None or div.term is not None:
        raise ParameterError(f"divergence {div.name!r} was assembled by hand: only the "
                             f"built-ins ({', '.join(NAMES)}) and divergences made by custom(f) "
                             "can be saved")
    return {"function": function_name(div.f), "name": div.name, "f0": float(div.f0),
            "fstar0": float(div.fstar0)}


def from_description(desc) -> Divergence:
    """The divergence :func:`describe` described (a custom f is imported by
    :func:`import_function` and checked again by :func:`custom`).  Raises ParameterError."""
    if isinstance(desc, str):
        if desc in _BUILTIN:
            return _BUILTIN[desc]
        raise ParameterError(f"divergence {desc!r} is not one of {', '.join(NAMES)}")
    if not isinstance(desc, dict) or set(desc) != {"function", "name", "f0", "fstar0"}:
        raise ParameterError(f"divergence description {desc!r:.80} is neither a name nor a "
                             "{function, name, f0, fstar0} mapping")
    name, f0, fstar0 = desc["name"], desc["f0"], desc["fstar0"]
    if (not isinstance(name, str) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in (f0, fstar0))):
        raise ParameterError(f"divergence description {desc!r:.80} has a bad name, f0 or fstar0")
    f = import_function(desc["function"])
    try:
        return custom(f, name=name, f0=float(f0), fstar0=float(fstar0))
    except ParameterError as exc:
        raise ParameterError(f"divergence function {desc['function']}: {exc}") from None


def _terms(div: Divergence, y: NDArray[np.float64], Z: NDArray[np.float64]):
    """Elementwise ``y_j f(z_j / y_j)`` with the zero conventions of the module docstring."""
    with np.errstate(all="ignore"):
        yb = np.broadcast_to(y, Z.shape)
        both = (yb > 0) & (Z > 0)
        ratio = np.where(both, Z / np.where(yb > 0, yb, 1.0), 1.0)
        T = np.where(both, div.term(yb, Z, ratio) if div.term is not None else
                     yb * div.f(ratio), 0.0)
        zy = (Z == 0) & (yb > 0)
        if np.any(zy):
            T = np.where(zy, yb * div.f0 if np.isfinite(div.f0) else np.inf, T)
        yz = (yb == 0) & (Z > 0)
        if np.any(yz):
            T = np.where(yz, Z * div.fstar0 if np.isfinite(div.fstar0) else np.inf, T)
    return T


def termwise_distance(div: Divergence | str, y: ArrayLike, Z: ArrayLike,
                      segment_lengths: ArrayLike | None = None) -> NDArray[np.float64]:
    """``d_f(y, z)`` for every row z of Z, summed from terms that are each >= 0.

    For coordinate vectors that both sum to one, adding ``c (z_j - y_j)`` to every term leaves
    the sum unchanged; with ``c = -f'(1)`` each term ``y_j f(z_j / y_j) - f'(1) (z_j - y_j)``
    is non-negative (f is convex with f(1) = 0).  So no cancellation happens, and two vectors
    that differ only in components far below the float64 resolution of the large ones (1e-25
    against 0.5) still get a positive distance, accurate to rounding of the small terms.
    ``segment_lengths`` weigh ``"l2"`` (:func:`l2_distance`), whose terms are all >= 0.
    """
    div = get_divergence(div)
    y = np.asarray(y, dtype=np.float64)
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    if not div.is_divergence:
        return naive_distance(div, y, Z, segment_lengths)
    slope = float(div.derivative(np.array([1.0]))[0])
    with np.errstate(all="ignore"):
        T = _terms(div, y, Z) - slope * (Z - y)
    return np.maximum(T, 0.0).sum(axis=1)


def naive_distance(
    div: Divergence | str,
    y: ArrayLike,
    Z: ArrayLike,
    segment_lengths: ArrayLike | None = None,
    chunk: int = 65536,
) -> NDArray[np.float64]:
    """The plain double-precision formula (4): ``d_f(y, z)`` for every row z of Z.

    Parameters
    ----------
    div : Divergence or name
    y : (n,) coordinates of the target
    Z : (N, n) coordinates of the points
    segment_lengths : (n,), only for ``"l2"`` (see :func:`l2_distance`)

    Returns
    -------
    d : (N,) float64 (``+inf`` where a zero coordinate makes it so)
    """
    div = get_divergence(div)
    y = np.asarray(y, dtype=np.float64)
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    if div.name == "l2":
        return l2_distance(y, Z, segment_lengths)
    out = np.empty(len(Z))
    for a in range(0, len(Z), chunk):
        with np.errstate(all="ignore"):
            out[a : a + chunk] = _terms(div, y, Z[a : a + chunk]).sum(axis=1)
    return out


def l2_distance(y, Z, segment_lengths=None) -> NDArray[np.float64]:
    """Squared L2 distance between reduced Poisson kernels, ``sum_j (z_j - y_j)^2 / w_j``.

    The kernel's density on segment j is ``phi_j / |E_j|``, so integrating the squared
    difference gives weights ``w_j = |E_j| / perimeter`` (default: all equal to 1/n).
    """
    y = np.asarray(y, dtype=np.float64)
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    w = _l2_weights(segment_lengths, y.shape[-1])
    return (((Z - y) ** 2) / w).sum(axis=1)


def _l2_weights(segment_lengths, n):
    if segment_lengths is None:
        return np.full(n, 1.0 / n)
    s = np.asarray(segment_lengths, dtype=np.float64)
    return s / s.sum()


def affine_transform(div: Divergence, Phi: ArrayLike, segment_lengths: ArrayLike | None = None
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """The per-vertex transform ``T`` and row term ``r`` with ``d_f(y, x_i) = a + r_i + T_i . w``.

    Strategy: every built-in divergence is affine in one transform of the coordinates:

    ===========  ===========  ====================  ================  ===============
    divergence   T            r_i                   w (from y)        a (from y)
    ===========  ===========  ====================  ================  ===============
    KL           log Phi      --                    -y                sum y log y
    Hellinger    sqrt Phi     --                    -2 sqrt y         2 sum y
    chi2         Phi^2        --                    1 / y             -sum y
    reverse KL   Phi          sum_j Phi log Phi     -log y            0
    L2           Phi/sqrt(s)  sum_j T_ij^2          -2 y / sqrt(s)    sum (y_j^2 / s_j)
    ===========  ===========  ====================  ================  ===============

    (s: the normalised segment lengths of :func:`l2_distance`.)  Exact zeros of Phi give
    ``log 0 = -inf`` for KL, so those rows come out ``+inf`` (the ``f(0)`` term) whenever the
    target's weight there is positive.  Returns float64 arrays; ``r`` is None where unused.
    Raises ParameterError for a generic f, which has no such form.
    """
    Phi = np.asarray(Phi, dtype=np.float64)
    kind = div.transform
    row = None
    with np.errstate(all="ignore"):
        if kind == "log":
            T = np.log(Phi)
        elif kind == "sqrt":
            T = np.sqrt(np.clip(Phi, 0, None))
        elif kind == "square":
            T = Phi * Phi
        elif kind == "phi":
            T = Phi
            zero = Phi <= 0
            row = np.where(zero, 0.0, Phi * np.log(np.where(zero, 1.0, Phi))).sum(axis=1)
        elif kind == "l2":
            T = Phi / np.sqrt(_l2_weights(segment_lengths, Phi.shape[1]))
            row = (T * T).sum(axis=1)
        else:
            raise ParameterError(f"divergence {div.name!r} has no affine transform")
    return T, row


def affine_weights(div: Divergence, y: ArrayLike, segment_lengths: ArrayLike | None = None
                   ) -> tuple[float, NDArray[np.float64]]:
    """``(a, w)`` of :func:`affine_transform` for the target coordinates ``y`` (all > 0)."""
    y = np.asarray(y, dtype=np.float64)
    kind = div.transform
    with np.errstate(all="ignore"):
        if kind == "log":
            return float(np.sum(y * np.log(y))), -y
        if kind == "sqrt":
            return 2.0 * float(y.sum()), -2.0 * np.sqrt(y)
        if kind == "square":
            return -float(y.sum()), 1.0 / y
        if kind == "phi":
            return 0.0, -np.log(y)
        if kind == "l2":
            ys = y / np.sqrt(_l2_weights(segment_lengths, y.shape[0]))
            return float(ys @ ys), -2.0 * ys
    raise ParameterError(f"divergence {div.name!r} has no affine transform")


#: A chi2 target with a coordinate below this is evaluated in float64 (FieldEvaluator.field):
#: a phi^2 lost to float32's underflow (below 1.2e-38) would have been a term of at most
#: 1.2e-38 / 1e-20, about 1e-18.
CHI2_SMALL_TARGET = 1e-20


class FieldEvaluator:
    """Fast one-to-all distance fields from transformed coordinates stored once as float32.

    Parameters
    ----------
    Phi : (k, n) float64, the coordinates of all vertices
    div : Divergence or name
    segment_lengths : (n,), used by ``"l2"``

    Notes
    -----
    A field is ``a + r + T @ w`` (:func:`affine_transform`), one float32 matrix-vector
    product.  T is stored column-major: BLAS sgemv then streams the k x n matrix once,
    measured 5-10x faster than row-major for n ~ 30.  ``w`` is scaled by its largest entry
    before the cast to float32 (chi2's ``1 / y`` can exceed the float32 range) and positive
    entries are kept at least the smallest normal float32 (1.2e-38) so that ``0 * -inf``
    cannot occur.  A generic f, a target with zero coordinates (a boundary vertex), and a chi2
    target with a coordinate below :data:`CHI2_SMALL_TARGET` are evaluated elementwise in
    float64 (slower: a few tens of milliseconds at k = 200k).  Float32 cannot separate
    neighbouring values next to the target; use :func:`naive_distance` on the float64
    coordinates for decisions there.
    """

    def __init__(self, Phi: ArrayLike, div: Divergence | str = "kl", *,
                 segment_lengths: ArrayLike | None = None) -> None:
        self.div = get_divergence(div)
        self.Phi = np.asarray(Phi, dtype=np.float64)
        self.shape = self.Phi.shape
        self.segment_lengths = None if segment_lengths is None else np.asarray(segment_lengths)
        self.T: NDArray[np.float32] | None = None
        self.row: NDArray[np.float64] | None = None
        if self.div.transform is not None:
            T, self.row = affine_transform(self.div, self.Phi, self.segment_lengths)
            self.T = np.asfortranarray(T, dtype=np.float32)

    @property
    def nbytes(self) -> int:
        """Memory of the stored transform: 4 bytes x k x n (plus k floats for rkl and l2)."""
        total = 0 if self.T is None else self.T.nbytes
        total += 0 if self.row is None else self.row.nbytes
        return total

    def field(self, y: ArrayLike) -> NDArray[np.float64]:
        """``d_f(y, x_i)`` for every vertex i, as float64 (computed in float32 for the
        built-in divergences)."""
        y = np.asarray(y, dtype=np.float64).ravel()
        if y.shape[0] != self.shape[1]:
            raise ParameterError(f"target coordinates must have length {self.shape[1]}, "
                                 f"got {y.shape[0]}")
        if (self.T is None or np.any(y <= 0)
                or (self.div.transform == "square" and y.min() < CHI2_SMALL_TARGET)):
            # A generic f, or a target with zero coordinates (a boundary vertex): the product
            # forms would meet 0 * inf, so use the elementwise formula.  And chi2 for a
            # target with a tiny coordinate (deep in a corridor): its stored phi^2 is 0 in
            # float32 below phi = 1e-19, where the weight 1 / y makes phi^2 / y the largest
            # term of the row (a QA sweep: 4.9e79 where the value is 1.6e87).
            return naive_distance(self.div, y, self.Phi, self.segment_lengths)
        a, w = affine_weights(self.div, y, self.segment_lengths)
        # The product's output is allocated per call: several threads share one evaluator
        # (np.matmul releases the GIL), so a buffer kept on self would be overwritten.
        out = np.empty(self.shape[0], dtype=np.float32)
        aw = np.abs(w)
        # One product: weights are scaled by the largest and kept at least the smallest
        # normal float32, so no positive weight vanishes (KL's log 0 = -inf rows stay +inf,
        # never NaN).  A weight raised to that floor contributes at most 1.2e-38 x max|w| x
        # |T| <= 1e-35 max|w|: far below float32 resolution.  chi2's weights 1 / y span at
        # most 20 orders of magnitude here (a target below CHI2_SMALL_TARGET went to the
        # float64 formula above), within float32's range once scaled, so the one product
        # serves it too.
        M = float(aw.max()) or 1.0
        v = w / M
        v = np.where(v > 0, np.maximum(v, _F32_TINY), np.where(v < 0, np.minimum(
            v, -_F32_TINY), 0.0))
        with _single_threaded_blas():
            np.matmul(self.T, v.astype(np.float32), out=out)
        # (M x out) + a in place: the bits of a + M x out, with one k-sized temporary fewer
        # than the per-call output costs.
        d = out.astype(np.float64)
        d *= M
        d += a
        if self.row is not None:
            d += self.row
        # Every divergence (and l2) is >= 0: float32 rounding leaves values near the target
        # at -1e-7 x the largest term, which are clipped to 0.
        np.maximum(d, 0.0, out=d)
        return d

    def __repr__(self) -> str:
        k, n = self.shape
        return f"FieldEvaluator({self.div.name}, k={k}, n={n}, {self.nbytes / 1e6:.1f} MB)"


class _SingleThreadedBlas:
    """One BLAS thread for the field's sgemv, as a counted context shared by all threads.

    Measured on this 2-core machine at k = 200k: a single-threaded sgemv takes 0.35-0.94 ms
    whatever else runs, while OpenBLAS's two threads swing from 0.5 to 8 ms as soon as the
    other core is busy (a waiting thread spins).  A memory-bound product gains little from a
    second thread, so predictability wins.  The limit costs about 10 microseconds.

    BLAS thread limits are process-wide: when several threads compute fields at once, the
    first to enter sets the limit and the last to leave restores it.
    """

    def __init__(self) -> None:
        from threadpoolctl import ThreadpoolController

        self._lock = threading.Lock()
        self._users = 0
        self._limit = None
        # Made at import, in the importing thread: a controller first made in a worker thread
        # (while other threads ran fields) restored the wrong limits, leaving BLAS at one
        # thread for the rest of the process (tests/test_sharing.py).
        self._controller = ThreadpoolController()

    def __enter__(self):
        with self._lock:
            if self._users == 0:
                self._limit = self._controller.limit(limits=1, user_api="blas")
            self._users += 1
        return self

    def __exit__(self, *exc) -> None:
        with self._lock:
            self._users -= 1
            if self._users == 0:
                self._limit.restore_original_limits()
                self._limit = None


_BLAS_ONE_THREAD = _SingleThreadedBlas()


def _single_threaded_blas() -> _SingleThreadedBlas:
    return _BLAS_ONE_THREAD


# The smallest normal float32: safe even where BLAS flushes subnormals to zero.
_F32_TINY = float(np.finfo(np.float32).tiny)


def distance_matrix(
    div: Divergence | str,
    Y: ArrayLike,
    Z: ArrayLike | None = None,
    *,
    segment_lengths: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Many-to-many ``D[a, b] = d_f(Y[a], Z[b])`` (Y are targets), float64.

    For the built-in divergences this is one dense matrix product (``Y @ log(Z).T`` for KL);
    a generic f is evaluated row by row.
    """
    div = get_divergence(div)
    Y = np.atleast_2d(np.asarray(Y, dtype=np.float64))
    Z = Y if Z is None else np.atleast_2d(np.asarray(Z, dtype=np.float64))
    with np.errstate(all="ignore"):
        if div.transform == "log" and np.all(Y > 0):
            zero = Z <= 0
            logZ = np.where(zero, 0.0, np.log(np.where(zero, 1.0, Z)))
            D = (Y * np.log(Y)).sum(axis=1)[:, None] - Y @ logZ.T
            if np.any(zero):
                D[:, zero.any(axis=1)] = np.inf
            return D
        if div.transform == "sqrt":
            return 2.0 * Y.sum(axis=1)[:, None] - 2.0 * np.sqrt(Y) @ np.sqrt(np.clip(Z, 0, None)).T
        if div.transform == "square" and np.all(Y > 0):
            return (1.0 / Y) @ (Z * Z).T - Y.sum(axis=1)[:, None]
        if div.transform == "phi" and np.all(Y > 0):
            zero = Z <= 0
            plogp = np.where(zero, 0.0, Z * np.log(np.where(zero, 1.0, Z))).sum(axis=1)
            return plogp[None, :] - np.log(Y) @ Z.T
        if div.transform == "l2":
            w = _l2_weights(segment_lengths, Y.shape[1])
            A, B = Y / np.sqrt(w), Z / np.sqrt(w)
            D = (A * A).sum(1)[:, None] - 2 * A @ B.T + (B * B).sum(1)[None, :]
            return np.maximum(D, 0.0)
    return np.stack([naive_distance(div, y, Z) for y in Y])
