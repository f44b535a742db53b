"""Moving AI grid benchmarks (Sturtevant 2012): ``.map`` grids and ``.scen`` scenario files.

The formats are those of https://movingai.com/benchmarks/formats.html.

A ``.map`` file opens with the header ``type octile``, ``height H``, ``width W`` and ``map``,
then holds exactly H rows of W characters; text after the H grid rows is not read (real files
carry some). Terrain letters:

========  ===============================================  ===============================
letter    format meaning                                   here
========  ===============================================  ===============================
``.``     passable terrain                                 free
``G``     passable terrain                                 free
``S``     swamp (passable from regular terrain)            free
``@``     out of bounds                                    blocked
``O``     out of bounds                                    blocked
``T``     trees (unpassable)                               blocked
``W``     water (traversable, but not passable from        blocked; free with
          terrain)                                         ``water="passable"``
========  ===============================================  ===============================

Coordinates: cell ``(x, y)`` is column x, row y of the grid (file line y after ``map``); it
covers ``[x, x + 1] x [y, y + 1]`` and its centre is ``(x + 0.5, y + 0.5)``. The y axis points
down, as in the file: (0, 0) is the upper-left corner. Free space is the union of the free
cells, except that cells touching only at a corner are kept apart (the Moving AI rule that no
move cuts a corner; see :func:`divroute.maps.raster.grid_to_domain`). Where only one of the two
cells beside a diagonal move is blocked, Moving AI forbids the move but the continuous domain
lets a straight segment touch that cell's corner, as any-angle paths do.

A ``.scen`` file opens with ``version 1`` (or ``version 1.0``), then holds one problem per line
with 9 tab-separated fields: bucket, map, map width, map height, start x, start y, goal x,
goal y, optimal length. The optimal length is the octile grid distance (diagonal steps cost
sqrt 2, no corner cutting), so an any-angle path in the continuous domain can be shorter.
Copies of real ``.scen`` files sometimes carry text after the last problem (the arena.map.scen
found on GitHub ends with a blank line and a BibTeX citation): a blank line followed by text
that is not a problem ends the problems, with one :class:`~divroute.errors.DivrouteWarning`.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..domain import Domain
from ..errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError
from .raster import grid_to_domain, grid_to_domains

#: Terrain letters that are always free, and always blocked; ``W`` depends on ``water=``.
FREE_TERRAIN = ".GS"
BLOCKED_TERRAIN = "@OT"
WATER = "W"
WATER_RULES = ("blocked", "passable")
SCENARIO_FIELDS = ("bucket", "map", "map width", "map height", "start x", "start y", "goal x",
                   "goal y", "optimal length")  # fmt: skip


@dataclass(frozen=True)
class MovingAIGrid:
    """A parsed ``.map`` grid.

    Attributes
    ----------
    free : (H, W) ndarray of bool
        ``free[y, x]`` for cell (x, y): row y, column x; read-only.
    terrain : (H, W) ndarray of uint8
        The terrain letters as ASCII codes (``chr(terrain[y, x])`` is the letter); read-only.
    height, width : int
        H and W from the header.
    path : pathlib.Path
        The file read.
    """

    free: NDArray[np.bool_]
    terrain: NDArray[np.uint8]
    height: int
    width: int
    path: Path

    def letter(self, x: int, y: int) -> str:
        """The terrain letter of cell (x, y) (column x, row y)."""
        return chr(int(self.terrain[y, x]))

    def __repr__(self) -> str:
        return (f"MovingAIGrid({self.path.name}: {self.height}x{self.width}, "
                f"{int(self.free.sum()):,} free cells)")


@dataclass(frozen=True)
class Scenario:
    """One problem of a ``.scen`` file.

    Attributes
    ----------
    bucket : int
        The file's bucket (problems of similar optimal length share one).
    map : str
        The map named by the file (as written, usually a relative path).
    width, height : int
        The map size the problem was made for.
    start, goal : tuple of float
        The centres ``(x + 0.5, y + 0.5)`` of the start and goal cells.
    optimal : float
        The file's optimal octile length (diagonal steps sqrt 2, no corner cutting).
    line : int
        The 1-based line of the file.
    """

    bucket: int
    map: str
    width: int
    height: int
    start: tuple[float, float]
    goal: tuple[float, float]
    optimal: float
    line: int

    @property
    def start_cell(self) -> tuple[int, int]:
        """(x, y): the start cell's column and row."""
        return int(self.start[0]), int(self.start[1])

    @property
    def goal_cell(self) -> tuple[int, int]:
        """(x, y): the goal cell's column and row."""
        return int(self.goal[0]), int(self.goal[1])


def _read_lines(path: Any, what: str) -> tuple[Path, list[bytes]]:
    """The file's lines (any of \\n, \\r\\n, \\r ends), or ModelFileError if it cannot be read."""
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"{what} path must be a str or os.PathLike, got {type(path).__name__}")
    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{p}: {what} file not found (or not a regular file)")
    try:
        data = p.read_bytes()
    except OSError as err:
        raise ModelFileError(f"{p}: cannot read {what} file ({err.strerror})") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    return p, data.splitlines()


def _text(p: Path, raw: bytes, lineno: int) -> str:
    try:
        return raw.decode("ascii").strip()
    except UnicodeDecodeError:
        raise InvalidDomainError(f"{p}:{lineno}: line is not ASCII text") from None


def _positive_int(p: Path, lineno: int, key: str, value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise InvalidDomainError(
            f"{p}:{lineno}: {key} must be a positive integer, got {value!r}") from None
    if n <= 0:
        raise InvalidDomainError(f"{p}:{lineno}: {key} must be a positive integer, got {n}")
    return n


def _parse_header(p: Path, lines: list[bytes]) -> tuple[int, int, int]:
    """``(height, width, index of the first grid line)`` from the header lines."""
    seen: dict[str, tuple[Any, int]] = {}  # key -> (value, line number)
    for i, raw in enumerate(lines):
        lineno = i + 1
        text = _text(p, raw, lineno)
        if not text:
            continue
        key, value = (text.split(None, 1) + [""])[:2]
        key = key.lower()
        if key == "map" and not value:
            for need in ("type", "height", "width"):
                if need not in seen:
                    raise InvalidDomainError(
                        f"{p}:{lineno}: header has no '{need}' line before 'map'")
            return seen["height"][0], seen["width"][0], i + 1
        if key not in ("type", "height", "width"):
            raise InvalidDomainError(
                f"{p}:{lineno}: expected a header line 'type octile', 'height H', 'width W' "
                f"or 'map', got {text[:40]!r}")
        if key in seen:
            raise InvalidDomainError(
                f"{p}:{lineno}: duplicate '{key}' line (first on line {seen[key][1]})")
        if key == "type" and value.lower() != "octile":
            raise InvalidDomainError(
                f"{p}:{lineno}: unknown map type {value!r} (only 'octile' is supported)")
        seen[key] = (value if key == "type" else _positive_int(p, lineno, key, value), lineno)
    raise InvalidDomainError(
        f"{p}:{len(lines) + 1}: end of file before the 'map' line (not a Moving AI map?)")


def _free_table(water: str) -> NDArray[np.int8]:
    """Lookup from ASCII code to 1 (free), 0 (blocked) or -1 (not a terrain letter)."""
    if water not in WATER_RULES:
        raise ParameterError(f"water must be one of {', '.join(WATER_RULES)}, got {water!r}")
    table = np.full(256, -1, dtype=np.int8)
    table[[ord(c) for c in FREE_TERRAIN]] = 1
    table[[ord(c) for c in BLOCKED_TERRAIN]] = 0
    table[ord(WATER)] = 1 if water == "passable" else 0
    return table


def map_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """``(width, height)`` of a Moving AI map, from its header (the file checked as
    :func:`read_movingai_grid` checks the header)."""
    p, lines = _read_lines(path, "map")
    H, W, _ = _parse_header(p, lines)
    return W, H


def read_movingai_grid(path: str | os.PathLike[str], *, water: str = "blocked") -> MovingAIGrid:
    """Read a Moving AI ``.map`` file into a boolean grid.

    Parameters
    ----------
    path : str or os.PathLike
    water : {"blocked", "passable"}
        Whether water cells ``W`` are free. The format calls them "traversable, but not
        passable from terrain", so by default they are blocked.

    Returns
    -------
    MovingAIGrid

    Raises
    ------
    ModelFileError
        The file is missing, not a regular file or unreadable.
    InvalidDomainError
        A header line is missing, repeated or unknown, ``type`` is not ``octile``, height or
        width is not a positive integer, a grid row has the wrong length or an unknown
        letter, or there are fewer than H rows. The message is ``path:line: problem``.
    ParameterError
        ``water`` is not one of the two rules.

    Notes
    -----
    The three header lines may come in any order before ``map``. Line ends may be ``\\n``,
    ``\\r\\n`` or ``\\r``; whitespace at the ends of lines is ignored; nothing after the H
    grid rows is read.
    """
    table = _free_table(water)
    p, lines = _read_lines(path, "map")
    H, W, first = _parse_header(p, lines)
    rows = lines[first:first + H]
    if len(rows) < H:
        raise InvalidDomainError(
            f"{p}:{len(lines) + 1}: end of file after {len(rows)} grid rows, expected "
            f"height {H}")
    grid = []
    for r, raw in enumerate(rows):
        lineno = first + r + 1
        row = raw.strip()
        if len(row) != W:
            raise InvalidDomainError(
                f"{p}:{lineno}: grid row {r} has {len(row)} characters, expected width {W}")
        grid.append(row)
    # Made from the checked rows: a huge width in the header allocates nothing.
    terrain = np.frombuffer(b"".join(grid), dtype=np.uint8).reshape(H, W).copy()
    free = table[terrain]
    if (free < 0).any():
        r, c = (int(v) for v in np.argwhere(free < 0)[0])
        code = int(terrain[r, c])
        letter = repr(chr(code)) if 32 <= code < 127 else f"byte 0x{code:02x}"
        raise InvalidDomainError(
            f"{p}:{first + r + 1}: unknown terrain {letter} at column {c} of grid row {r} "
            f"(expected one of {FREE_TERRAIN + BLOCKED_TERRAIN + WATER!r})")
    # A row of the grid's width in map letters right after it: the height is likely short
    # (prose after the grid, which real files carry, is not such a row; nor is one letter).
    after = lines[first + H].strip() if len(lines) > first + H else b""
    if W >= 3 and len(after) == W and (table[np.frombuffer(after, dtype=np.uint8)] >= 0).all():
        warnings.warn(f"{p}:{first + H + 1}: a row of {W} map characters after the "
                      f"{H} grid rows that height {H} gives; it and the lines after it are "
                      "not read (is the height right?)", DivrouteWarning, stacklevel=2)
    free = free.astype(bool)
    free.flags.writeable = False
    terrain.flags.writeable = False
    return MovingAIGrid(free, terrain, H, W, p)


def read_movingai_map(
    path: str | os.PathLike[str],
    *,
    water: str = "blocked",
    simplify: float = 0.0,
    min_hole_area: float = 0.0,
    component: Any = None,
    name: str | None = None,
    inflate: float = 0.0,
) -> Domain:
    """Read a Moving AI ``.map`` file as a polygon domain.

    Parameters
    ----------
    path : str or os.PathLike
    water : {"blocked", "passable"}
        See :func:`read_movingai_grid`.
    simplify : float
        Boundary simplification tolerance in cells (0 keeps the cell edges exactly).
    min_hole_area : float
        Obstacles of smaller area (in cells) are filled in as free space.
    component : None, "largest" or (x, y)
        The connected part of free space to keep: the largest, or the one containing the
        point (x, y) (in the map's coordinates, below).
        None (the default) is the largest, with a warning when it drops others of at
        least 5 % of its area (:func:`divroute.domain.warn_dropped`).
    name : str, optional
        The domain's name; by default the file's stem.
    inflate : float
        Robot radius in cells: every obstacle, the map's edge included, grows by it.

    Returns
    -------
    Domain
        Cell ``(x, y)`` (column x, row y) is the square ``[x, x + 1] x [y, y + 1]`` with its
        centre at ``(x + 0.5, y + 0.5)``; y points down, as in the file. Cells touching only
        at a corner are kept apart, so no path cuts a corner.

    Raises
    ------
    ModelFileError, InvalidDomainError, ParameterError
        As :func:`read_movingai_grid`; InvalidDomainError also when no cell is free.
    """
    grid = read_movingai_grid(path, water=water)
    if not grid.free.any():
        raise InvalidDomainError(f"{grid.path}: the map has no passable cell")
    return grid_to_domain(grid.free, cell=1.0, origin=(0.0, 0.0), y_down=True,
                          simplify=simplify, min_hole_area=min_hole_area, component=component,
                          inflate=inflate, name=grid.path.stem if name is None else name,
                          source=str(grid.path))


def scenario_domains(grid: MovingAIGrid, scenarios: Sequence[Scenario], *,
                     simplify: float = 0.0, min_hole_area: float = 0.0) -> list[Domain]:
    """The free components of a read ``.map`` (:func:`read_movingai_grid`) that hold the
    scenarios' starts, one Domain each (in order of first use), from one union of the cells.
    Maps often have several components (islands, closed rooms), and each scenario lies
    within one."""
    if not grid.free.any():
        raise InvalidDomainError(f"{grid.path}: the map has no passable cell")
    found = grid_to_domains(grid.free, [s.start for s in scenarios], cell=1.0,
                            origin=(0.0, 0.0), y_down=True, simplify=simplify,
                            min_hole_area=min_hole_area, name=grid.path.stem,
                            source=str(grid.path))
    out: list[Domain] = []
    for d in found:
        if d is not None and all(d is not e for e in out):
            out.append(d)
    return out


def _parse_version(p: Path, text: str) -> None:
    key, value = (text.split(None, 1) + [""])[:2]
    if key.lower() != "version" or not value:
        raise InvalidDomainError(
            f"{p}:1: expected 'version 1' on the first line, got {text[:40]!r} "
            "(not a Moving AI scenario file, or the old version-0 format)")
    try:
        ok = float(value) == 1.0
    except ValueError:
        ok = False
    if not ok:
        raise InvalidDomainError(
            f"{p}:1: unsupported scenario version {value!r} (only version 1 / 1.0 is read)")


def _scenario_field(p: Path, lineno: int, k: int, value: str, kind: type, low: float) -> Any:
    what = f"{p}:{lineno}: field {k + 1} ({SCENARIO_FIELDS[k]})"
    try:
        v = kind(value)
    except ValueError:
        noun = "an integer" if kind is int else "a number"
        raise InvalidDomainError(f"{what} must be {noun}, got {value!r}") from None
    # An int beyond 2**53 would overflow (or round) as the float cell centre it becomes.
    finite = v < 2**53 if kind is int else math.isfinite(v)
    if not (finite and v >= low):
        bound = " and below 2**53" if kind is int and v >= 2**53 else ""
        raise InvalidDomainError(
            f"{what} must be finite and >= {low:g}{bound}, got {value[:40]!r}")
    return v


def _parse_scenario(p: Path, lineno: int, text: str) -> Scenario:
    fields = [f.strip() for f in text.split("\t")]
    if len(fields) != 9 and len(text.split()) == 9:
        fields = text.split()  # space-separated, as some hand-made files are
    if len(fields) != 9:
        raise InvalidDomainError(
            f"{p}:{lineno}: expected 9 tab-separated fields ({', '.join(SCENARIO_FIELDS)}), "
            f"got {len(fields)}")
    bucket, width, height, sx, sy, gx, gy = (
        _scenario_field(p, lineno, k, fields[k], int, low)
        for k, low in ((0, 0), (2, 1), (3, 1), (4, 0), (5, 0), (6, 0), (7, 0)))
    optimal = _scenario_field(p, lineno, 8, fields[8], float, 0)
    if not fields[1]:
        raise InvalidDomainError(f"{p}:{lineno}: field 2 (map) is empty")
    for k, v, size in ((4, sx, width), (5, sy, height), (6, gx, width), (7, gy, height)):
        if v >= size:
            limit = SCENARIO_FIELDS[2 if k in (4, 6) else 3]
            raise InvalidDomainError(
                f"{p}:{lineno}: field {k + 1} ({SCENARIO_FIELDS[k]}) is {v}, outside the "
                f"{limit} {size}")
    return Scenario(bucket, fields[1], width, height, (sx + 0.5, sy + 0.5), (gx + 0.5, gy + 0.5),
                    float(optimal), lineno)


def read_scenarios(path: str | os.PathLike[str]) -> list[Scenario]:
    """Read a Moving AI ``.scen`` file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    list of Scenario
        In file order; start and goal are cell centres ``(x + 0.5, y + 0.5)``.

    Raises
    ------
    ModelFileError
        The file is missing, not a regular file or unreadable.
    InvalidDomainError
        The first line is not ``version 1`` / ``version 1.0``, or a line does not have 9
        fields, or a field is not a number of the right kind and range (bucket >= 0,
        width and height >= 1, cells inside the stated map size, optimal length >= 0).
        The message is ``path:line: field k (name) ...``.

    Warns
    -----
    DivrouteWarning
        Once, naming ``path:line``, when the problems end in trailing text (below).

    Notes
    -----
    Blank lines, whitespace at the ends of lines and ``\\r\\n`` line ends are accepted; a
    line whose map name has no spaces may also separate its fields by spaces.

    Trailing text: a line that is not a problem, after a blank line and with no problem
    after it, ends the problems (real copies of the files carry citations and notes there);
    it and the lines after it are not read, and one warning names its line. A line that is
    not a problem anywhere else (without a blank line before it, or with a problem after
    it), or that looks like a broken problem (tab-separated fields, or a number first), is
    an error as above: garbage within the problems is never skipped.

    Examples
    --------
    >>> import tempfile, warnings
    >>> from pathlib import Path
    >>> text = "version 1\\n0\\tm.map\\t4\\t4\\t0\\t0\\t3\\t0\\t3\\n\\n@article{cite,\\n}\\n"
    >>> path = Path(tempfile.mkdtemp()) / "m.map.scen"
    >>> _ = path.write_text(text)
    >>> with warnings.catch_warnings(record=True) as seen:
    ...     warnings.simplefilter("always")
    ...     problems = read_scenarios(path)
    >>> len(problems), str(seen[0].message).endswith("m.map.scen:4: text after the last "
    ...                                              "scenario is not read (2 lines)")
    (1, True)
    """
    p, lines = _read_lines(path, "scenario")
    # Decoded leniently to tell blank lines apart; a problem line must still be ASCII (_text),
    # trailing text (a citation with accented names) need not be.
    texts = [raw.decode("ascii", "replace").strip() for raw in lines]
    first = next((i for i, t in enumerate(texts) if t), None)
    if first is None:
        raise InvalidDomainError(f"{p}:1: scenario file is empty")
    if first != 0:
        raise InvalidDomainError(f"{p}:1: expected 'version 1' on the first line, got a blank line")
    _parse_version(p, _text(p, lines[0], 1))
    out: list[Scenario] = []
    for i in range(1, len(texts)):
        if not texts[i]:
            continue
        try:
            out.append(_parse_scenario(p, i + 1, _text(p, lines[i], i + 1)))
        except InvalidDomainError:
            if texts[i - 1] or _looks_like_problem(texts[i]) or _problem_after(p, lines, texts,
                                                                               i + 1):
                raise
            rest = sum(1 for t in texts[i:] if t)
            warnings.warn(f"{p}:{i + 1}: text after the last scenario is not read ({rest} "
                          f"line{'s' if rest != 1 else ''})", DivrouteWarning, stacklevel=2)
            break
    zero = [s for s in out if s.optimal == 0 and s.start != s.goal]
    if zero:
        # Not an error (the problem itself is well posed), but its length has no ratio, and
        # a success counted without one hides a broken line (a QA sweep).
        n = len(zero)
        what = f"{n} scenarios give" if n != 1 else "1 scenario gives"
        warnings.warn(f"{p}:{zero[0].line}: {what} optimal length 0 for a start and a goal in "
                      "different cells (the first here); routed, with no length ratio",
                      DivrouteWarning, stacklevel=2)
    return out


def _looks_like_problem(text: str) -> bool:
    """A broken problem line rather than prose: tab-separated, or opening with a number (a
    bucket)."""
    return "\t" in text or text.split()[0].isdigit()


def _problem_after(p: Path, lines: list[bytes], texts: list[str], start: int) -> bool:
    """Whether any line from index ``start`` on reads as a problem (then the text before it
    is within the problems, not after them)."""
    for j in range(start, len(texts)):
        if texts[j]:
            try:
                _parse_scenario(p, j + 1, _text(p, lines[j], j + 1))
            except InvalidDomainError:
                continue
            return True
    return False


def warn_other_map(scenarios: Sequence[Scenario], map_name: str, source: str) -> None:
    """Warn (:class:`~divroute.errors.DivrouteWarning`) when scenarios name another map
    than ``map_name`` (file names compared, directories and case aside): a suite holds many
    maps of one size (``random512-10-0`` to ``-9``), and a scenario file of another runs
    without error, giving plausible numbers for the wrong map."""
    want = map_name.lower()
    other = [s for s in scenarios if _base_name(s.map).lower() != want]
    if other:
        s = other[0]
        warnings.warn(
            f"{source}: {len(other)} of {len(scenarios)} scenarios name map "
            f"{_base_name(s.map)!r} (line {s.line}: {s.map!r}), not {map_name}: were they "
            "made for another map of the same size?", DivrouteWarning, stacklevel=3)


def _base_name(path: str) -> str:
    """The file name of a scenario's map path, as written with / or \\ separators."""
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def check_scenarios_fit(scenarios: Iterable[Scenario], grid: MovingAIGrid,
                        source: str | None = None, *, map_name: str | None = None) -> None:
    """Raise unless every scenario fits the grid: same size, start and goal cells free; warn
    when they name another map (:func:`warn_other_map`).

    Parameters
    ----------
    scenarios : iterable of Scenario
    grid : MovingAIGrid
    source : str, optional
        The scenario file's path: messages then start ``path:line:``.
    map_name : str, optional
        The map's file name as the user gave it (a symbolic link's, not its target's);
        default the grid's.

    Raises
    ------
    InvalidDomainError
        Naming the scenario's line and the first disagreement: another map size (the format
        would scale the problem; divroute does not), or a start or goal cell that is blocked
        in ``grid`` (with its terrain letter).
    """
    scenarios = list(scenarios)
    for s in scenarios:
        at = f"{source}:{s.line}" if source else f"scenario on line {s.line}"
        if (s.width, s.height) != (grid.width, grid.height):
            raise InvalidDomainError(
                f"{at + ': the scenario' if source else at} is for a {s.width}x{s.height} "
                f"map (width x height), but {grid.path} is {grid.width}x{grid.height}")
        for what, (x, y) in (("start", s.start_cell), ("goal", s.goal_cell)):
            if not grid.free[y, x]:
                letter = grid.letter(x, y)
                hint = " (water; --water passable counts it free)" if letter == "W" else ""
                raise InvalidDomainError(
                    f"{at}: {what} cell ({x}, {y}) is {letter!r}, blocked in {grid.path}{hint}")
    warn_other_map(scenarios, map_name or grid.path.name, source or "the scenarios")


def octile_graph(free: ArrayLike):
    """The grid graph of a ``.scen`` file's optimal lengths: 8-connected free cells of
    ``free`` ((H, W) bool, row y / column x), straight steps cost 1, diagonal ones sqrt 2,
    and no corner cutting (a diagonal step needs both cells beside it free).  A symmetric
    (H W, H W) scipy CSR matrix on the flat cell indices ``y W + x``, for
    :mod:`scipy.sparse.csgraph` (the octile optimum of a scenario is its Dijkstra distance)."""
    from scipy.sparse import coo_matrix

    free = np.asarray(free, dtype=bool)
    H, W = free.shape
    idx = np.arange(H * W).reshape(H, W)
    rows, cols, cost = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, H - dy), slice(max(0, -dx), W - max(0, dx)))
        b = (slice(dy, H), slice(max(0, dx), W + min(0, dx)))
        ok = free[a] & free[b]
        if dx and dy:  # both cells beside a diagonal step must be free
            ok &= free[a[0], b[1]] & free[b[0], a[1]]
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        cost.append(np.full(int(ok.sum()), math.sqrt(2.0) if dx and dy else 1.0))
    r, c, w = (np.concatenate(v) for v in (rows, cols, cost))
    return coo_matrix((np.r_[w, w], (np.r_[r, c], np.r_[c, r])), shape=(H * W, H * W)).tocsr()


__all__ = [
    "MovingAIGrid",
    "Scenario",
    "read_movingai_grid",
    "read_movingai_map",
    "read_scenarios",
    "check_scenarios_fit",
    "octile_graph",
]
