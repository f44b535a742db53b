"""The route methods: one registry of strategies, looked up by name (as
``scipy.optimize.minimize(method=...)`` keeps one table).

A strategy (:class:`RouteMethod`) has a ``name``, a frozen ``Options`` dataclass that checks
its own fields, ``prepare(model, opts, divergence)`` that builds what the method needs once
per model (idempotent; the facade times it as preprocessing, not as query time),
``solve(model, q, ws, opts)`` that returns the raw path of one
:class:`~divroute.query.Query` using the calling thread's
:class:`~divroute.query.Workspace` (``solve_taut``, where the method can pull its path taut
in the same pass), and ``evaluated_vertices`` for figures.

Everything shared by all methods -- checking and locating the points, the clock, checking
that the path stays inside, the result's method name -- is done once around ``solve`` by
:meth:`divroute.planner.Planner.route`.  The command line's ``--method`` choices and the
benchmark lists are read from :data:`METHODS`, so a new method is one file here.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ..errors import ParameterError

#: name -> strategy, in the order the methods are listed to users.
METHODS: dict[str, RouteMethod] = {}


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """A method without options."""


class RouteMethod:
    """A route method (see the module docstring)."""

    name: ClassVar[str]
    summary: ClassVar[str] = ""
    Options: ClassVar[type] = NoOptions
    #: Whether the method's path depends on the divergence (the baselines ignore it).
    uses_divergence: ClassVar[bool] = True
    #: Whether ``route(..., taut=True)`` pulls its path taut (the exact method's already is).
    tautens: ClassVar[bool] = True

    def options(self, given: dict):
        """The method's Options from keyword arguments; unknown names are refused (an option
        the method would ignore is a mistake)."""
        if not given and self.Options.__dataclass_params__.frozen:
            default = type(self).__dict__.get("_default_options")
            if default is None or type(default) is not self.Options:
                default = self.Options()  # frozen: one instance serves every call
                type(self)._default_options = default
            return default
        known = [f.name for f in dataclasses.fields(self.Options)]
        unknown = sorted(set(given) - set(known))
        if unknown:
            takes = ", ".join(known) or "no options"
            raise ParameterError(f"method {self.name!r} takes {takes}, got "
                                 f"{', '.join(map(repr, unknown))}")
        return self.Options(**given)

    def check(self, model, divergence) -> None:
        """Refuse a query this model cannot answer with this method (before any work)."""

    def prepare(self, model, opts, divergence) -> None:
        """Build what the method needs for ``model`` and this divergence (once; later calls
        return at once)."""

    def solve(self, model, q, ws, opts):
        raise NotImplementedError

    def solve_taut(self, model, q, ws, opts, nav):
        """``solve``, with the path pulled taut through the navmesh ``nav`` in the same pass
        where the method can (a compiled route that hands its path straight to the pull):
        (result, pulled).  Where ``pulled`` is False the facade checks and pulls the raw
        path itself, as it does after ``solve``."""
        return self.solve(model, q, ws, opts), False

    def evaluated_vertices(self, model, ws, result) -> np.ndarray | None:
        """The mesh vertices (or sites) whose distance the latest query in this thread
        computed, for figures; None where a method evaluates something else."""
        return None

    def __repr__(self) -> str:
        return f"<route method {self.name!r}>"


def register(cls: type[RouteMethod]) -> type[RouteMethod]:
    """Class decorator: add one instance of the strategy to :data:`METHODS`."""
    if cls.name in METHODS:
        raise ValueError(f"route method {cls.name!r} is registered twice")
    METHODS[cls.name] = cls()
    return cls


def get_method(name) -> RouteMethod:
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"method must be one of {', '.join(METHODS)}, got "
                             f"{name!r}") from None


def check_memory_limit(value) -> float | None:
    """A method's ``memory_limit`` option: None (no limit) or a finite number of bytes > 0,
    as a float."""
    from .._validate import check_real

    limit = check_real(value, "memory_limit", what="a number of bytes (finite, > 0)",
                       allow_none=True, finite=True)
    if limit is not None and not limit > 0:
        raise ParameterError(f"memory_limit must be None or a number of bytes (finite, > 0), "
                             f"got {value!r}")
    return limit


def names() -> tuple[str, ...]:
    return tuple(METHODS)


# The built-in methods register themselves on import, in this order.
from . import walks, graph, search, optimal, harmonic, full, diffusion  # noqa: E402, F401, I001

__all__ = ["METHODS", "NoOptions", "RouteMethod", "get_method", "names", "register"]
