"""Map files to domains.

One entry point, :func:`read_domain`, reads every supported file by its suffix:

========================  ==============================================================
``.yaml`` / ``.yml``      ROS map_server map (YAML + PGM/PNG image), :mod:`.ros`
``.map``                  Moving AI grid map, :mod:`.movingai`
``.geojson`` / ``.json``  GeoJSON polygon (:meth:`divroute.domain.Domain.from_file`)
``.wkt``                  WKT polygon
========================  ==============================================================

Grids become polygons by the rules of :mod:`divroute.maps.raster`.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import shapely

from .._validate import check_path, check_real
from ..domain import LARGEST_NOTED, Domain
from ..errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError
from ..simplify import plain_kept, simplify_inside
from .raster import CORNER_CUT, fill_small_holes, free_space, grid_to_domain, inflate_parts

ROS_SUFFIXES = (".yaml", ".yml")
MOVINGAI_SUFFIXES = (".map",)
POLYGON_SUFFIXES = (".geojson", ".json", ".wkt")
MAP_SUFFIXES = ROS_SUFFIXES + MOVINGAI_SUFFIXES
SUFFIXES = MAP_SUFFIXES + POLYGON_SUFFIXES


def _shrink(dom: Domain, inflate: float, simplify: float, min_hole_area: float,
            component: Any, source: str) -> Domain:
    """A polygon domain without its obstacles below ``min_hole_area``, the others grown by
    ``inflate``, then simplified (only shrinking the free space)."""
    geom = dom.to_shapely()
    geom = fill_small_holes(geom, min_hole_area)
    if inflate > 0:
        parts = inflate_parts([geom], inflate, source=source)
        geom = parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)
    before = shapely.get_num_coordinates(geom)
    # What a plain simplification would keep (milliseconds): the warning below is for files
    # where it would drop vertices and the one within the free space cannot.
    plain = plain_kept(geom, simplify) if simplify > 0 else 0
    geom = simplify_inside(geom, simplify)  # within the given free space
    if (simplify > 0 and plain < 0.9 * before
            and shapely.get_num_coordinates(geom) > 0.9 * before):
        warnings.warn(f"{source}: simplify={simplify:g} kept {shapely.get_num_coordinates(geom):,}"
                      f" of {before:,} vertices: a vertex goes only where that shrinks the free "
                      "space, so convex obstacles keep their corners", DivrouteWarning,
                      stacklevel=3)
    multi = isinstance(geom, shapely.MultiPolygon)
    try:
        return Domain.from_shapely(geom, component=(component if multi else None),
                                   name=dom.name, source=source)
    except InvalidDomainError as err:
        text = str(err)
        raise InvalidDomainError(text if text.startswith(source) else f"{source}: {text}"
                                 ) from None


def read_domain(path: str | os.PathLike[str], *, inflate: float = 0.0,
                simplify: float | None = None, min_hole_area: float | None = None,
                component: Any = None, unknown: str | None = None,
                water: str | None = None, name: str | None = None) -> Domain:
    """Read a domain from any supported file (see the table above).

    Parameters
    ----------
    path : file path
    inflate : float
        Robot radius in world units (cells for Moving AI maps): obstacles (and walls) grow
        by it.
    simplify : float, optional
        Douglas-Peucker tolerance in world units. Default: one cell for ROS maps, exact (0)
        for Moving AI maps and polygon files.
    min_hole_area : float, optional
        Obstacles of smaller area that stand free in the free space are dropped. Default:
        4 cells for ROS maps, 0 for Moving AI maps and polygon files.
    component : None, "largest" or (x, y)
        The free component to keep: the largest (None, the default, warns when it drops
        others of at least 5 % of its area, :func:`divroute.domain.warn_dropped`; "largest"
        keeps it quietly), or the one containing this point.
    unknown : {"obstacle", "free"}, optional
        ROS maps only (refused for other files): what unknown cells count as (default
        "obstacle").
    water : {"blocked", "passable"}, optional
        Moving AI maps only (refused for other files): what ``W`` cells count as (default
        "blocked").
    name : str, optional
        Default: the file's stem (or a GeoJSON Feature's name).

    Raises
    ------
    ModelFileError
        A missing or unreadable file, or an unsupported suffix.
    InvalidDomainError
        Content that is not a valid map or domain; the message starts with the path.
    ParameterError
        A bad option.
    """
    check_path(path)
    p = Path(path)
    suffix = p.suffix.lower()
    if p.is_dir():
        raise ModelFileError(f"{p} is a folder, not a map file (use {', '.join(SUFFIXES)})")
    for key, val, suffixes, kind in (
            ("unknown", unknown, ROS_SUFFIXES, "ROS map_server maps (.yaml)"),
            ("water", water, MOVINGAI_SUFFIXES, "Moving AI maps (.map)")):
        if val is not None and suffix not in suffixes:
            raise ParameterError(f"{key} applies only to {kind}, not to {p.name}")
    for key, val in (("inflate", inflate), ("simplify", simplify),
                     ("min_hole_area", min_hole_area)):
        if val is not None:
            number = check_real(val, key, what="a finite number >= 0", finite=True)
            if not number >= 0:
                raise ParameterError(f"{key} must be a finite number >= 0, got {val!r}")
    if suffix in ROS_SUFFIXES:
        from .ros import read_ros_map

        return read_ros_map(p, unknown="obstacle" if unknown is None else unknown,
                            inflate=inflate, simplify=simplify, min_hole_area=min_hole_area,
                            component=component, name=name)
    if suffix in MOVINGAI_SUFFIXES:
        from .movingai import read_movingai_map

        return read_movingai_map(p, water="blocked" if water is None else water,
                                 simplify=simplify or 0.0, min_hole_area=min_hole_area or 0.0,
                                 component=component, name=name, inflate=float(inflate))
    if suffix in POLYGON_SUFFIXES:
        choice = LARGEST_NOTED if component is None else component
        dom = Domain.from_file(p, component=choice, name=name)
        if inflate or simplify or min_hole_area:
            dom = _shrink(dom, float(inflate), float(simplify or 0.0),
                          float(min_hole_area or 0.0), choice, str(p))
        return dom
    from .ros import IMAGE_SUFFIXES

    hint = (": a ROS map is read from its .yaml file, which names this image"
            if suffix in IMAGE_SUFFIXES else "")
    raise ModelFileError(f"{p}: unsupported map suffix {p.suffix!r} (use "
                         f"{', '.join(SUFFIXES)}){hint}")


def resolve_domain(domain, **map_options):
    """A Domain from a Domain, a gallery name, a map or polygon file, WKT or GeoJSON text, a
    shapely geometry or a GeoJSON dict.  ``map_options`` (inflate, simplify, unknown, ...)
    go to :func:`divroute.maps.read_domain` and apply only to files.

    The API (``divroute.build``) and the command line (``divroute build``) both come here, so
    a name means the same to both.
    """
    import inspect

    from .. import gallery
    from ..domain import as_domain, is_geometry_text

    known = [n for n in inspect.signature(read_domain).parameters if n not in ("path", "name")]
    unknown = sorted(set(map_options) - set(known))
    if unknown:
        raise ParameterError(f"unknown map option {', '.join(map(repr, unknown))} (map "
                             f"options: {', '.join(known)})")
    options = {k: v for k, v in map_options.items() if v is not None}
    is_name = (isinstance(domain, Path)
               or (isinstance(domain, str) and domain != "" and not is_geometry_text(domain)))
    if is_name:
        if isinstance(domain, str) and domain in gallery.names():
            if options:
                raise ParameterError(f"{', '.join(sorted(options))} "
                                     f"{'applies' if len(options) == 1 else 'apply'} only to "
                                     f"map files, not to the gallery domain {domain!r}")
            return gallery.get(domain)
        path = Path(domain)
        if path.suffix.lower() not in SUFFIXES and not path.exists():
            raise ParameterError(
                f"domain {str(domain)!r} is neither a gallery domain "
                f"({', '.join(gallery.names())}) nor an existing file")
        # Multi-part polygons: nested, then the largest free area (or the one holding a
        # free point).
        return read_domain(domain, **options)
    # A geometry in memory (shapely, GeoJSON, WKT) may be in several parts: ``component``
    # picks one, as for a polygon file; the other options are the map readers'.
    component = options.pop("component", None)
    if options:
        raise ParameterError(f"{', '.join(sorted(options))} "
                             f"{'applies' if len(options) == 1 else 'apply'} only to map files")
    return as_domain(domain, component=component)


__all__ = ["CORNER_CUT", "MAP_SUFFIXES", "SUFFIXES", "free_space", "grid_to_domain",
           "read_domain", "resolve_domain"]
