"""ROS map_server maps (a YAML header and its PGM / PNG image) to domains.

A map is a pair of files, read as ROS 1 ``map_server`` and ROS 2 ``nav2_map_server`` read
them (wiki.ros.org/map_server, "Map format"):

.. code-block:: yaml

    image: office.pgm            # relative to the YAML file's folder, or absolute
    resolution: 0.05             # metres per pixel, > 0
    origin: [-2.0, -1.5, 0.0]    # x, y, yaw of the lower-left pixel's lower-left corner
    occupied_thresh: 0.65        # 0 <= free_thresh < occupied_thresh <= 1
    free_thresh: 0.196
    negate: 0                    # 0 / 1 or false / true
    mode: trinary                # optional: trinary (default), scale or raw

The six keys other than ``mode`` are required, as in map_server; other keys are ignored.
Every pixel becomes one cell that is *free*, *occupied* or *unknown* by the rules of
:func:`classify_pixels`; the free cells (and, on request, the unknown ones) become the
polygon by the rules of :mod:`divroute.maps.raster`.

Errors: a YAML or image file that is missing, a directory or unreadable raises
`ModelFileError`; any problem with their content (YAML syntax, a missing key, a value of the
wrong type or out of range, an undecodable or unsupported image, no free space) raises
`InvalidDomainError`. Every message starts with the YAML file's path.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import yaml
from numpy.typing import ArrayLike, NDArray

from .._validate import check_bool
from ..domain import Domain
from ..errors import DivrouteError, InvalidDomainError, ModelFileError, ParameterError
from .raster import check_component, grid_to_domain

#: The map modes of map_server, the first is the default.
MODES = ("trinary", "scale", "raw")
#: What ``read_ros_map(..., unknown=)`` may make of unknown cells.
UNKNOWN_AS = ("obstacle", "free")
#: The keys map_server requires in the YAML header.
REQUIRED_KEYS = ("image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate")

#: Default ``min_hole_area`` in cells: obstacles of 1-3 cells are specks, 2 x 2 is kept
#: (raster compares in cell units, where areas are exact).
_SPECK = 4.0
IMAGE_SUFFIXES = (".pgm", ".pbm", ".ppm", ".png", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff")
_TO_RGB = ("CMYK", "YCbCr", "LAB", "HSV", "RGBX")  # colour spaces Pillow converts exactly enough
_UNPREMULTIPLY = {"La": "LA", "RGBa": "RGBA"}


@dataclass(frozen=True, eq=False)
class RosGrid:
    """A parsed ROS map: the three cell classes and the header they came from.

    Attributes
    ----------
    free, occupied, unknown : (H, W) ndarray of bool
        Disjoint masks covering every cell, read-only. Row 0 is the image's first (top)
        row, column 0 its left column, as in the file.
    resolution : float
        Metres per cell.
    origin : tuple of float
        ``(x, y, yaw)``: the world position of the lower-left corner of the lower-left pixel
        and the map's rotation about it (radians, counter-clockwise).
    image : pathlib.Path
        The image file, resolved against the YAML file's folder.
    mode : {"trinary", "scale", "raw"}
    negate : bool
    occupied_thresh, free_thresh : float
    """

    free: NDArray[np.bool_]
    occupied: NDArray[np.bool_]
    unknown: NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float, float]
    image: Path
    mode: str
    negate: bool
    occupied_thresh: float
    free_thresh: float

    @property
    def shape(self) -> tuple[int, int]:
        """tuple of int: ``(H, W)``, the image's height and width in pixels."""
        return self.free.shape  # type: ignore[return-value]

    def __repr__(self) -> str:
        H, W = self.shape
        return (
            f"RosGrid(image={str(self.image)!r}, shape=({H}, {W}), resolution="
            f"{self.resolution:g}, mode={self.mode!r}, free={int(self.free.sum())}, "
            f"occupied={int(self.occupied.sum())}, unknown={int(self.unknown.sum())})"
        )


def classify_pixels(
    pixels: ArrayLike,
    *,
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """Classify image pixels as map_server does: free, occupied or unknown.

    Parameters
    ----------
    pixels : (H, W) or (H, W, C) array_like of uint8 or uint16
        Grey (C = 1), grey + alpha (C = 2), RGB (C = 3) or RGBA (C = 4) values; the full
        scale ``M`` is 255 for uint8 and 65535 for uint16.
    mode : {"trinary", "scale", "raw"}
    negate : bool
    occupied_thresh, free_thresh : float
        With ``0 <= free_thresh < occupied_thresh <= 1``.

    Returns
    -------
    free, occupied, unknown : (H, W) ndarray of bool
        Disjoint, and together every pixel.

    Raises
    ------
    ParameterError
        Pixels of another shape or dtype, an unknown mode, a non-bool ``negate``,
        thresholds out of order.

    Notes
    -----
    A grey pixel counts as three equal colour channels, so grey + alpha behaves as RGBA
    does in map_server. Let ``x`` be the pixel value scaled to 0..255 (``255 v / M``):

    * **trinary** (default): ``x`` is the mean of the colour channels *and of the alpha
      channel* if there is one (both map_servers average alpha in, "to preserve existing
      behaviour"). ``p = (255 - x) / 255``, or ``p = x / 255`` with ``negate``. Then
      ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown.
    * **scale**: as trinary, but ``x`` is the mean of the colour channels only, and a pixel
      that is not fully opaque (alpha below ``M``) is unknown whatever its colour (nav2's
      rule; the wiki: "any transparency will be interpreted as unknown"). map_server gives
      the pixels between the thresholds graded values 1..99; divroute has no grades, so
      they are unknown.
    * **raw**: ``x`` (the mean of the colour channels, rounded; alpha and ``negate`` are
      ignored, as in nav2 and the wiki) is the occupancy in percent, ``p = x / 100``. A
      value above 100 (255 is map_server's "unknown") is unknown; otherwise
      ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown.

    The comparisons are strict and ``p`` is computed as ``(255 - x) / 255``, exactly as
    the ROS wiki writes it, so pixels on a threshold fall where map_server puts them. With
    the map_saver defaults (0.65, 0.196) the values 0 (black) and 254 (white) are occupied
    and free, and map_saver's 205 (grey) is unknown.

    Examples
    --------
    >>> free, occupied, unknown = classify_pixels(np.array([[0, 205, 254]], dtype=np.uint8))
    >>> free.tolist(), occupied.tolist(), unknown.tolist()
    ([[False, False, True]], [[True, False, False]], [[False, True, False]])
    """
    A = _as_pixels(pixels)
    m = _check_mode(mode, ParameterError, "mode")
    check_bool(negate, "negate")
    occ, fre = _check_thresholds(occupied_thresh, free_thresh, ParameterError, "")
    full = float(np.iinfo(A.dtype).max)
    if A.shape[2] == 1 and A.size > full + 1:
        # Grey: every pixel value classified once, then looked up (1 byte per pixel and
        # class; the float64 work below took about 35 bytes per pixel of a large map).
        values = np.arange(int(full) + 1, dtype=A.dtype).reshape(-1, 1, 1)
        lut = classify_pixels(values, mode=m, negate=negate, occupied_thresh=occupied_thresh,
                              free_thresh=free_thresh)
        free, occupied = lut[0][:, 0][A[:, :, 0]], lut[1][:, 0][A[:, :, 0]]
        return free, occupied, ~(free | occupied)
    X = A.astype(np.float64) * (255.0 / full) if full != 255.0 else A.astype(np.float64)
    C = X.shape[2]
    alpha = X[:, :, -1] if C in (2, 4) else None
    colour_sum = X[:, :, 0] * 3 if C <= 2 else X[:, :, :3].sum(axis=2)
    if m == "raw":
        x = np.rint(colour_sum / 3)
        p = x / 100.0
        occupied = (x <= 100) & (p > occ)
        free = (x <= 100) & (p < fre)
    else:
        if m == "trinary" and alpha is not None:
            x = (colour_sum + alpha) / 4
        else:
            x = colour_sum / 3
        p = x / 255.0 if negate else (255.0 - x) / 255.0
        occupied = p > occ
        free = p < fre
        if m == "scale" and alpha is not None:
            opaque = A[:, :, -1] == np.iinfo(A.dtype).max
            occupied &= opaque
            free &= opaque
    return free, occupied, ~(free | occupied)


def read_ros_grid(path: str | os.PathLike[str]) -> RosGrid:
    """Read a ROS map_server map (YAML header and image) as a grid of cell classes.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    RosGrid

    Raises
    ------
    ModelFileError
        The YAML file or the image it names is missing, a directory or unreadable (the
        image's path is named).
    InvalidDomainError
        YAML that does not parse or is not a mapping; a required key (``image``,
        ``resolution``, ``origin``, ``occupied_thresh``, ``free_thresh``, ``negate``)
        missing; a value of the wrong type; ``resolution <= 0``; an ``origin`` that is not
        3 finite numbers; thresholds outside ``0 <= free_thresh < occupied_thresh <= 1``
        (both named); a ``mode`` other than trinary, scale, raw; an image that cannot be
        decoded, is empty or has an unsupported pixel format (16-bit grey is supported,
        floating-point images are not).
    ParameterError
        ``path`` is not a path.

    Notes
    -----
    Each value is checked as map_server (yaml-cpp) reads it: numbers may also be written
    as strings that parse as numbers, so ``resolution: 5e-2`` (a string to PyYAML, which
    wants ``5.0e-2``) is accepted; ``negate`` is 0, 1, false or true; ``mode`` is matched
    case-insensitively. Pixels are classified by :func:`classify_pixels`. Palette images
    are read as their colours, 1-bit images as 0 / 255, multi-frame images by their first
    frame.
    """
    src = _yaml_path(path)
    meta = _load_yaml(src)
    image = _image_path(meta, src)
    resolution = _number(meta, "resolution", src)
    if resolution <= 0:
        raise InvalidDomainError(f"{src}: resolution must be > 0 metres per pixel, got "
                                 f"{resolution!r}")
    origin = _origin(meta, src)
    occ, fre = _check_thresholds(_number(meta, "occupied_thresh", src),
                                 _number(meta, "free_thresh", src), InvalidDomainError,
                                 f"{src}: ")
    negate = _negate(meta, src)
    mode = _check_mode(meta.get("mode", MODES[0]), InvalidDomainError, f"{src}: mode")
    pixels = _read_pixels(image, src)
    free, occupied, unknown = classify_pixels(pixels, mode=mode, negate=negate,
                                              occupied_thresh=occ, free_thresh=fre)
    for mask in (free, occupied, unknown):
        mask.flags.writeable = False
    return RosGrid(free=free, occupied=occupied, unknown=unknown, resolution=resolution,
                   origin=origin, image=image, mode=mode, negate=negate,
                   occupied_thresh=occ, free_thresh=fre)


def read_ros_map(
    path: str | os.PathLike[str],
    *,
    unknown: str = "obstacle",
    inflate: float = 0.0,
    simplify: float | None = None,
    min_hole_area: float | None = None,
    component: Any = None,
    name: str | None = None,
) -> Domain:
    """Read a ROS map_server map as a `Domain` in world coordinates (metres).

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file (see the module docstring for its keys).
    unknown : {"obstacle", "free"}
        What unknown cells count as. The default keeps the robot where the map has been
        seen to be free.
    inflate : float
        Robot radius in metres: every obstacle, the map's edge included, grows by it.
    simplify : float, optional
        Douglas-Peucker tolerance in metres; ``None`` (default) means one cell
        (``resolution``), which removes the staircase of diagonal walls; 0 keeps the cell
        outlines exactly.
    min_hole_area : float, optional
        Obstacles of smaller area (m²) that lie free-standing in free space are dropped;
        ``None`` (default) means 4 cells (``4 * resolution**2``; a 2 x 2 obstacle is
        kept), so specks of sensor noise (1 to 3 pixels) do not become holes; 0 keeps
        every obstacle.
    component : None, "largest" or (x, y)
        The free component to keep: the one of largest area, or the one containing this
        world point.
        None (the default) is the largest, with a warning when it drops others of at
        least 5 % of its area (:func:`divroute.domain.warn_dropped`).
    name : str, optional
        The domain's name; default: the YAML file's stem.

    Returns
    -------
    Domain

    Raises
    ------
    ModelFileError, InvalidDomainError
        As in :func:`read_ros_grid`; also InvalidDomainError when no cell is free ("no free
        space", with the counts of occupied and unknown cells), when nothing is left after
        inflating, or when ``component`` is a point in no free component.
    ParameterError
        ``unknown`` not "obstacle" or "free"; ``inflate``, ``simplify`` or
        ``min_hole_area`` negative or not a finite number; a bad ``component`` or ``name``.

    Notes
    -----
    Cell ``(r, c)`` of an H-row image covers ``x in [x0 + c h, x0 + (c + 1) h]``,
    ``y in [y0 + (H - 1 - r) h, y0 + (H - r) h]`` with ``h = resolution`` and
    ``(x0, y0, yaw) = origin``, rotated by ``yaw`` about ``(x0, y0)``; free space is the
    exact union of the free cells, then specks are dropped, obstacles inflated, a component
    chosen and the outline simplified (:mod:`divroute.maps.raster`).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> room = np.zeros((8, 10), dtype=np.uint8)
    >>> room[1:-1, 1:-1] = 254                                 # free inside a 1-pixel wall
    >>> _ = (d / "room.pgm").write_bytes(b"P5\\n10 8\\n255\\n" + room.tobytes())
    >>> _ = (d / "room.yaml").write_text("image: room.pgm\\nresolution: 0.5\\n"
    ...     "origin: [-1.0, -2.0, 0.0]\\noccupied_thresh: 0.65\\nfree_thresh: 0.196\\nnegate: 0\\n")
    >>> dom = read_ros_map(d / "room.yaml")
    >>> dom.name, dom.bounds, dom.area
    ('room', (-0.5, -1.5, 3.5, 1.5), 12.0)
    """
    if not isinstance(unknown, str) or unknown not in UNKNOWN_AS:
        raise ParameterError(f"unknown must be 'obstacle' or 'free', got {unknown!r}")
    _check_length("inflate", inflate, optional=False)
    _check_length("simplify", simplify, optional=True)
    _check_length("min_hole_area", min_hole_area, optional=True)
    check_component(component)
    if name is not None and not isinstance(name, str):
        raise ParameterError(f"name must be a str or None, got {type(name).__name__}")
    grid = read_ros_grid(path)
    src = _yaml_path(path)
    free = grid.free | grid.unknown if unknown == "free" else grid.free
    if not free.any():
        n_occ, n_unk = int(grid.occupied.sum()), int(grid.unknown.sum())
        hint = " (unknown='free' would count the unknown ones as free)" if n_unk else ""
        raise InvalidDomainError(
            f"{src}: no free space: of the {free.size} cells of {grid.image}, {n_occ} are "
            f"occupied and {n_unk} unknown{hint}"
        )
    h = grid.resolution
    x0, y0, yaw = grid.origin
    try:
        return grid_to_domain(
            free, cell=h, origin=(x0, y0), y_down=False, yaw=yaw,
            simplify=h if simplify is None else float(simplify),
            min_hole_area=_SPECK * h * h if min_hole_area is None else float(min_hole_area),
            inflate=float(inflate), component=component,
            name=src.stem if name is None else name, source=str(src),
        )  # fmt: skip
    except DivrouteError:
        raise
    except (shapely.errors.ShapelyError, ValueError, FloatingPointError) as err:
        # GEOS can fail on degenerate geometry; say so in our terms, not as a traceback.
        raise InvalidDomainError(
            f"{src}: cannot turn the map into a domain ({type(err).__name__}: {_one_line(err)})"
        ) from None


# --- the YAML header -------------------------------------------------------------------


def _yaml_path(path: Any) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"expected the path of a ROS map YAML file, got "
                             f"{type(path).__name__}")
    return Path(path)


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a mapping that repeats a key (YAML forbids it; PyYAML
    keeps the last value silently, so a second ``resolution:`` rescaled the map)."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:  # an unhashable key: PyYAML's own error follows
                    break
                if first is not key_node:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"the key {key!r} repeats the one on line "
                        f"{first.start_mark.line + 1}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _load_yaml(src: Path) -> dict[str, Any]:
    """The YAML file's mapping, or ModelFileError / InvalidDomainError saying what is wrong."""
    if not src.exists():
        raise ModelFileError(f"{src}: ROS map YAML file not found")
    if not src.is_file():
        raise ModelFileError(f"{src}: is not a regular file (expected a ROS map YAML file)")
    try:
        raw = src.read_bytes()
    except OSError as err:
        raise ModelFileError(f"{src}: cannot read the ROS map YAML file ({err.strerror})"
                             ) from None
    hint = ""
    if src.suffix.lower() in IMAGE_SUFFIXES:
        hint = " (pass the map's .yaml file, not its image)"
    try:
        try:
            meta = yaml.load(raw, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader
        except yaml.MarkedYAMLError:
            # PyYAML refuses a tab where YAML 1.2 and map_server's yaml-cpp take it (after a
            # key's colon, before a comment, between flow items): read it as a space there.
            if b"\t" not in raw:
                raise
            meta = yaml.load(raw.replace(b"\t", b" "), Loader=_StrictLoader)  # noqa: S506
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = err.problem or err.context or "syntax error"
        raise InvalidDomainError(f"{src}: not valid YAML{where}: {what}{hint}") from None
    except yaml.reader.ReaderError as err:
        raise InvalidDomainError(f"{src}: not YAML text (byte {err.position}: {err.reason})"
                                 f"{hint}") from None
    except yaml.YAMLError as err:
        raise InvalidDomainError(f"{src}: not valid YAML ({_one_line(err)}){hint}") from None
    except Exception as err:
        # PyYAML's constructors raise plain ValueError (e.g. the date 2020-13-01) or
        # RecursionError (deep nesting); neither may escape as a traceback.
        raise InvalidDomainError(f"{src}: cannot read the YAML ({type(err).__name__}: "
                                 f"{_one_line(err)})") from None
    if meta is None:
        raise InvalidDomainError(f"{src}: the YAML file is empty; expected a mapping with the "
                                 f"keys {', '.join(REQUIRED_KEYS)}")
    if not isinstance(meta, dict):
        raise InvalidDomainError(f"{src}: expected a YAML mapping with the keys "
                                 f"{', '.join(REQUIRED_KEYS)}, got a {type(meta).__name__}"
                                 f"{hint}")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        s = "s" if len(missing) > 1 else ""
        raise InvalidDomainError(f"{src}: missing required key{s} {', '.join(missing)}")
    return meta


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def _image_path(meta: dict[str, Any], src: Path) -> Path:
    value = meta["image"]
    if not isinstance(value, str) or not value.strip():
        raise InvalidDomainError(f"{src}: image must be a non-empty file name, got {value!r}")
    image = Path(value)
    return image if image.is_absolute() else src.parent / image


def image_of(path: str | os.PathLike) -> Path | None:
    """The image file a ROS map's YAML names, resolved as :func:`read_ros_grid` resolves it;
    None when the YAML cannot say (the reader then says what is wrong)."""
    try:
        src = _yaml_path(path)
        return _image_path(_load_yaml(src), src)
    except (DivrouteError, KeyError):
        return None


def _as_number(value: Any) -> float | None:
    """A finite-or-not float from an int, a float or a numeric string; None otherwise."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:  # an int beyond float range
            return math.inf if value > 0 else -math.inf
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            return None
    return None


def _number(meta: dict[str, Any], key: str, src: Path) -> float:
    value = meta[key]
    x = _as_number(value)
    if x is None:
        raise InvalidDomainError(f"{src}: {key} must be a number, got {value!r}")
    if not math.isfinite(x):
        raise InvalidDomainError(f"{src}: {key} must be finite, got {value!r}")
    return x


def _origin(meta: dict[str, Any], src: Path) -> tuple[float, float, float]:
    value = meta["origin"]
    xs = [_as_number(v) for v in value] if isinstance(value, (list, tuple)) else []
    if len(xs) != 3 or any(x is None or not math.isfinite(x) for x in xs):
        raise InvalidDomainError(f"{src}: origin must be 3 finite numbers [x, y, yaw], got "
                                 f"{value!r}")
    return xs[0], xs[1], xs[2]  # type: ignore[return-value]


def _negate(meta: dict[str, Any], src: Path) -> bool:
    value = meta["negate"]
    if isinstance(value, bool):
        return value
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    # Quoted ("0"): map_server reads the scalar as an int all the same (yaml-cpp as<int>);
    # quoted "true" / "false", which it refuses, are read as the unquoted ones here.
    if isinstance(value, str) and value.strip().lower() in ("0", "1", "false", "true"):
        return value.strip().lower() in ("1", "true")
    raise InvalidDomainError(f"{src}: negate must be 0, 1, false or true, got {value!r}")


def _check_mode(value: Any, exc: type[Exception], what: str) -> str:
    mode = value.strip().lower() if isinstance(value, str) else None
    if mode not in MODES:
        raise exc(f"{what} must be one of {', '.join(MODES)}, got {value!r}")
    return mode


def _check_thresholds(occupied: Any, free: Any, exc: type[Exception], prefix: str
                      ) -> tuple[float, float]:
    """``(occupied, free)`` as floats with 0 <= free < occupied <= 1, or ``exc``."""
    for key, value in (("occupied_thresh", occupied), ("free_thresh", free)):
        real = isinstance(value, (int, float, np.integer, np.floating))
        x = float(value) if real and not isinstance(value, bool) else None
        if x is None or not 0.0 <= x <= 1.0:
            raise exc(f"{prefix}{key} must be a number in [0, 1], got {value!r}")
    occupied, free = float(occupied), float(free)
    if free >= occupied:
        raise exc(f"{prefix}free_thresh ({free:g}) must be smaller than occupied_thresh "
                  f"({occupied:g})")
    return occupied, free


# --- the image -----------------------------------------------------------------------


#: The most pixels a map image may have (a 40,000 x 40,000 map: 2 km square at 5 cm).
MAX_PIXELS = 1_600_000_000

_PILLOW_LOCK = threading.Lock()


@contextlib.contextmanager
def _pillow_unlimited(Image):
    """Pillow's MAX_IMAGE_PIXELS lifted while a map image opens (the check runs in
    ``Image.open``), under a lock so that two readers restore it in turn."""
    with _PILLOW_LOCK:
        before = Image.MAX_IMAGE_PIXELS
        Image.MAX_IMAGE_PIXELS = None
        try:
            yield
        finally:
            Image.MAX_IMAGE_PIXELS = before


def _read_pixels(image: Path, src: Path) -> NDArray[Any]:
    """The image as an (H, W, C) uint8 / uint16 array (C: 1 grey, 2 + alpha, 3 RGB, 4 RGBA)."""
    from PIL import Image  # Pillow is only needed when a map is read

    if not image.exists():
        raise ModelFileError(f"{src}: map image {image} not found")
    if not image.is_file():
        raise ModelFileError(f"{src}: map image {image} is not a regular file")
    try:
        with warnings.catch_warnings():
            # A map image is the user's own data, not an upload: Pillow's guard against
            # decompression bombs (a warning past 89 M pixels, an error past 179 M) would
            # refuse a 675 m square at 5 cm.  Its limit is lifted for this read only; what
            # divroute can take is checked (MAX_PIXELS) before the image is decoded.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with _pillow_unlimited(Image):
                opened = Image.open(image)
            with opened as im:
                if im.size[0] * im.size[1] > MAX_PIXELS:
                    raise InvalidDomainError(
                        f"{im.size[0]} x {im.size[1]} pixels, more than divroute reads "
                        f"({MAX_PIXELS:,}); crop or downsample it")
                im.seek(0)
                im.load()
                A = _pixels_of(im)
    except DivrouteError as err:
        raise InvalidDomainError(f"{src}: map image {image}: {err}") from None
    except PermissionError as err:
        raise ModelFileError(f"{src}: cannot read map image {image} ({err.strerror})"
                             ) from None
    except Exception as err:
        # A decoder meeting a corrupt or truncated file may raise almost anything (OSError,
        # SyntaxError, ValueError, EOFError, DecompressionBombError, ...): all mean the same.
        raise InvalidDomainError(
            f"{src}: cannot decode map image {image} ({type(err).__name__}: {_one_line(err)})"
        ) from None
    if A.shape[0] == 0 or A.shape[1] == 0:
        raise InvalidDomainError(f"{src}: map image {image} is empty ({A.shape[1]} x "
                                 f"{A.shape[0]} pixels)")
    return A


def _pixels_of(im: Any) -> NDArray[Any]:
    """Pillow image -> (H, W, C) uint8 / uint16 array; ParameterError for other formats."""
    mode = im.mode
    if mode == "1":
        im = im.convert("L")
    elif mode in ("P", "PA"):
        transparent = mode == "PA" or "transparency" in im.info
        im = im.convert("RGBA" if transparent else "RGB")
    elif mode in _TO_RGB:
        im = im.convert("RGB")
    elif mode in _UNPREMULTIPLY:
        im = im.convert(_UNPREMULTIPLY[mode])
    if im.mode in ("L", "LA", "RGB", "RGBA"):
        A = np.asarray(im, dtype=np.uint8)
    elif im.mode.startswith("I;16") or im.mode == "I":
        A = np.asarray(im)
        if A.size and (A.min() < 0 or A.max() > 65535):
            raise ParameterError(f"{im.mode} pixel values span {A.min()}..{A.max()}, beyond "
                                 "16 bits")
        A = A.astype(np.uint16)
    else:
        raise ParameterError(f"unsupported pixel format {mode!r} (use 8- or 16-bit grey, "
                             "grey + alpha, RGB, RGBA or palette)")
    return A[:, :, None] if A.ndim == 2 else A


def _as_pixels(pixels: ArrayLike) -> NDArray[Any]:
    A = np.asarray(pixels)
    if A.dtype not in (np.uint8, np.uint16):
        raise ParameterError(f"pixels must be uint8 or uint16, got {A.dtype}")
    if A.ndim == 2:
        A = A[:, :, None]
    if A.ndim != 3 or A.shape[2] not in (1, 2, 3, 4):
        raise ParameterError(f"pixels must have shape (H, W) or (H, W, C) with C in 1..4, "
                             f"got {np.shape(pixels)}")
    return A


# --- options -----------------------------------------------------------------------------


def _check_length(key: str, value: Any, *, optional: bool) -> None:
    if value is None and optional:
        return
    numeric = isinstance(value, (int, float, np.integer, np.floating))
    if isinstance(value, (bool, np.bool_)) or not numeric or not 0 <= value < math.inf:
        expected = "None or a finite number >= 0" if optional else "a finite number >= 0"
        raise ParameterError(f"{key} must be {expected}, got {value!r}")


__all__ = ["MODES", "REQUIRED_KEYS", "UNKNOWN_AS", "RosGrid", "classify_pixels",
           "image_of", "read_ros_grid", "read_ros_map"]
