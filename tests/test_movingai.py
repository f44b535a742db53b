"""Moving AI .map / .scen reading, the map polygon, and scenario runs (with the CLI)."""

from __future__ import annotations

import heapq
import json
import math

import numpy as np
import pytest
import shapely
from scipy.sparse.csgraph import dijkstra

import divroute
from divroute.errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError
from divroute.maps.movingai import (
    Scenario,
    check_scenarios_fit,
    octile_graph,
    read_movingai_grid,
    read_movingai_map,
    read_scenarios,
)
from divroute.maps.raster import CORNER_CUT
from divroute.scenarios import run_scenarios, scenarios_markdown

SQRT2 = math.sqrt(2.0)


# -- helpers: writing files in the published format, and a plain octile reference --------------


def write_map(path, rows, *, eol="\n", trailer=""):
    """A .map file with the four header lines, the rows, and optional trailing text."""
    head = ["type octile", f"height {len(rows)}", f"width {len(rows[0].rstrip())}", "map"]
    path.write_bytes((eol.join(head + list(rows)) + eol + trailer).encode("latin-1"))
    return path


def write_scen(path, name, size, problems, *, version="1"):
    """A .scen file: ``problems`` are (bucket, (sx, sy), (gx, gy), optimal)."""
    w, h = size
    lines = [f"version {version}"]
    for b, (sx, sy), (gx, gy), opt in problems:
        lines.append(f"{b}\t{name}\t{w}\t{h}\t{sx}\t{sy}\t{gx}\t{gy}\t{opt:.8f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def octile_distances(free, source):
    """Dijkstra on the 8-connected grid, diagonals sqrt 2, no corner cutting (Moving AI).

    ``free[y, x]``; ``source`` is (x, y). Returns (dist (H, W), parent dict (x, y) -> (x, y)).
    """
    H, W = free.shape
    dist = np.full((H, W), np.inf)
    parent = {}
    sx, sy = source
    dist[sy, sx] = 0.0
    heap = [(0.0, sx, sy)]
    while heap:
        d, x, y = heapq.heappop(heap)
        if d > dist[y, x]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                u, v = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= u < W and 0 <= v < H) or not free[v, u]:
                    continue
                if dx and dy and not (free[y, u] and free[v, x]):
                    continue  # a diagonal move needs both orthogonal neighbours free
                nd = d + (SQRT2 if dx and dy else 1.0)
                if nd < dist[v, u] - 1e-12:
                    dist[v, u] = nd
                    parent[(u, v)] = (x, y)
                    heapq.heappush(heap, (nd, u, v))
    return dist, parent


def octile_path(parent, source, goal):
    cells = [goal]
    while cells[-1] != source:
        cells.append(parent[cells[-1]])
    return np.array(cells[::-1], dtype=np.float64) + 0.5


def pinch_count(free):
    """2 x 2 windows [[free, blocked], [blocked, free]] or their mirror."""
    a, b, c, d = free[:-1, :-1], free[:-1, 1:], free[1:, :-1], free[1:, 1:]
    return int((((a & d) & ~(b | c)) | ((b & c) & ~(a | d))).sum())


# -- the synthetic benchmark map ------------------------------------------------------------


def arena_rows():
    """32 x 32: two long walls from opposite borders, two free-standing blocks, a water pond
    and a walled pocket with free cells inside (a separate component)."""
    g = np.full((32, 32), ".", dtype="<U1")
    g[0:22, 10:12] = "@"  # wall A from the top border
    g[10:32, 20:22] = "T"  # wall B from the bottom border
    g[4:8, 24:29] = "@"  # hole 1
    g[24:28, 3:7] = "T"  # hole 2
    g[14:16, 2:5] = "W"  # water: hole 3 unless water="passable"
    g[26:31, 25:30] = "@"  # the pocket's walls (hole 4) ...
    g[27:30, 26:29] = "."  # ... around 9 free cells cut off from the rest
    g[2, 2:6] = "S"  # swamp and G are passable
    g[30, 12:16] = "G"
    return ["".join(r) for r in g]


ARENA_HOLES = 4
POCKET = (27, 28)  # a free cell (x, y) inside the pocket


@pytest.fixture(scope="module")
def arena(tmp_path_factory):
    d = tmp_path_factory.mktemp("movingai")
    map_path = write_map(d / "arena.map", arena_rows(), trailer="some trailing notes\n")
    grid = read_movingai_grid(map_path)
    main = grid.free.copy()
    main[27:30, 26:29] = False  # the pocket is not reachable from the rest
    cells = np.argwhere(main)[:, ::-1]  # (x, y)
    rng = np.random.default_rng(7)
    problems = []
    fixed = [((0, 0), (31, 31)), ((0, 31), (31, 0)), ((1, 1), (4, 3)), ((12, 30), (15, 30))]
    pairs = fixed + [tuple(map(tuple, cells[rng.choice(len(cells), 2, replace=False)]))
                     for _ in range(36)]
    for s, g in pairs:
        dist, parent = octile_distances(grid.free, s)
        opt = float(dist[g[1], g[0]])
        problems.append((min(int(opt // 10), 4), s, g, opt, octile_path(parent, s, g)))
    scen_path = write_scen(d / "arena.map.scen", "arena.map", (32, 32),
                           [p[:4] for p in problems])
    return {"dir": d, "map": map_path, "scen": scen_path, "grid": grid, "problems": problems}


@pytest.fixture(scope="module")
def arena_planner(arena):
    domain = read_movingai_map(arena["map"])
    return divroute.build(domain, vertices=5000, coords=16, sites=100)


# -- the octile reference itself, by hand -----------------------------------------------------


def test_octile_reference_by_hand():
    open5 = np.ones((5, 5), dtype=bool)
    dist, _ = octile_distances(open5, (0, 0))
    assert dist[2, 4] == pytest.approx(2 * SQRT2 + 2)  # to (4, 2): two diagonals, two straight
    assert dist[4, 4] == pytest.approx(4 * SQRT2)
    corner = np.array([[True, True], [False, True]])  # (0, 1) blocked: no cut to (1, 1)
    assert octile_distances(corner, (0, 0))[0][1, 1] == pytest.approx(2.0)
    pinch = np.array([[True, False], [False, True]])
    assert np.isinf(octile_distances(pinch, (0, 0))[0][1, 1])


# -- .map parsing ---------------------------------------------------------------------------


def test_header_trailing_text_and_crlf(tmp_path):
    rows = [".@T.", "GSW.", "...."]
    lf = read_movingai_grid(write_map(tmp_path / "lf.map", rows))
    crlf = read_movingai_grid(write_map(tmp_path / "crlf.map", [r + "  " for r in rows],
                                        eol="\r\n", trailer="extra ####\r\n\xff\xfe binary\r\n"))
    for g in (lf, crlf):
        assert (g.height, g.width) == (3, 4) and g.free.shape == (3, 4)
        assert g.letter(1, 0) == "@" and g.letter(3, 2) == "." and g.letter(2, 1) == "W"
        assert "".join(chr(v) for v in g.terrain[1]) == "GSW."
    assert np.array_equal(lf.free, crlf.free) and np.array_equal(lf.terrain, crlf.terrain)
    assert crlf.path.name == "crlf.map" and lf.terrain.dtype == np.uint8
    # header lines in another order are accepted, and the arrays are read-only
    p = tmp_path / "order.map"
    p.write_text("type octile\nwidth 2\nheight 1\nmap\n..\n")
    g = read_movingai_grid(p)
    assert g.free.tolist() == [[True, True]]
    with pytest.raises(ValueError):
        g.free[0, 0] = False


def test_terrain_letters(tmp_path):
    path = write_map(tmp_path / "t.map", [".G@OTSW"])
    assert read_movingai_grid(path).free.tolist() == [[True, True, False, False, False, True,
                                                       False]]
    wet = read_movingai_grid(path, water="passable")
    assert wet.free.tolist() == [[True, True, False, False, False, True, True]]
    with pytest.raises(ParameterError, match="water must be one of blocked, passable, got 'wet'"):
        read_movingai_grid(path, water="wet")


HEADER = "type octile\nheight 2\nwidth 3\nmap\n"


@pytest.mark.parametrize(
    "text, line, problem",
    [
        ("height 2\nwidth 3\nmap\n...\n...\n", 3, "header has no 'type' line"),
        ("type octile\nwidth 3\nmap\n...\n...\n", 3, "header has no 'height' line"),
        ("type octile\nheight 2\nmap\n...\n...\n", 3, "header has no 'width' line"),
        ("type octile\nheight 2\nheight 2\nwidth 3\nmap\n", 3, "duplicate 'height' line "
         "(first on line 2)"),
        ("type octile\nheight two\nwidth 3\nmap\n", 2, "height must be a positive integer, "
         "got 'two'"),
        ("type octile\nheight 2\nwidth 0\nmap\n", 3, "width must be a positive integer, got 0"),
        ("type octile\nheight -2\nwidth 3\nmap\n", 2, "height must be a positive integer"),
        ("type octile\nheight 2.5\nwidth 3\nmap\n", 2, "height must be a positive integer"),
        ("type hex\nheight 2\nwidth 3\nmap\n", 1, "unknown map type 'hex'"),
        ("type octile\nheight 2\nwidth 3\ncolour blue\nmap\n", 4, "expected a header line"),
        ("type octile\nheight 2\nwidth 3\n...\n...\n", 4, "expected a header line"),
        ("type octile\nheight 2\nwidth 3\n", 4, "end of file before the 'map' line"),
        (HEADER + "...\n..\n", 6, "grid row 1 has 2 characters, expected width 3"),
        (HEADER + "....\n...\n", 5, "grid row 0 has 4 characters, expected width 3"),
        (HEADER + "...\n", 6, "end of file after 1 grid rows, expected height 2"),
        (HEADER + "...\n.X.\n", 6, "unknown terrain 'X' at column 1 of grid row 1"),
        ("type octile\nheight 1\nwidth 1\nmap\n@\n", None, "the map has no passable cell"),
    ],
)
def test_map_errors(tmp_path, text, line, problem):
    path = tmp_path / "bad.map"
    path.write_text(text)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    read = read_movingai_grid if line is not None else read_movingai_map
    with pytest.raises(InvalidDomainError) as info:
        read(path)
    assert str(info.value).startswith(where) and problem in str(info.value)


def test_map_file_errors(tmp_path):
    with pytest.raises(ModelFileError, match="nope.map: map file not found"):
        read_movingai_grid(tmp_path / "nope.map")
    with pytest.raises(ModelFileError, match="not a regular file"):
        read_movingai_map(tmp_path)
    (tmp_path / "latin.map").write_bytes(b"type oct\xefle\n")
    with pytest.raises(InvalidDomainError, match=r"latin.map:1: line is not ASCII"):
        read_movingai_grid(tmp_path / "latin.map")
    with pytest.raises(ParameterError, match="path must be a str or os.PathLike, got int"):
        read_movingai_grid(3)


# -- the map polygon ------------------------------------------------------------------------


def _centres(mask):
    return np.argwhere(mask)[:, ::-1] + 0.5  # (x + 0.5, y + 0.5)


def test_arena_polygon(arena):
    grid = arena["grid"]
    dom = read_movingai_map(arena["map"])
    pocket = np.zeros_like(grid.free)
    pocket[27:30, 26:29] = True
    main = grid.free & ~pocket
    assert dom.name == "arena" and dom.bounds == (0.0, 0.0, 32.0, 32.0)
    assert pinch_count(grid.free) == 0
    assert dom.area == pytest.approx(main.sum(), rel=1e-12)
    assert dom.n_holes == ARENA_HOLES
    assert dom.contains(_centres(main)).all()
    assert not dom.contains(_centres(~grid.free)).any()
    assert not dom.contains(_centres(pocket)).any()  # the cut-off pocket is another component
    # y points down: wall A occupies the top rows (small y), wall B the bottom (large y)
    assert not dom.contains((10.5, 0.5)) and dom.contains((10.5, 31.5))
    assert dom.contains((20.5, 0.5)) and not dom.contains((20.5, 31.5))
    # the pocket as the chosen component, and water made passable (the pond is no hole)
    inner = read_movingai_map(arena["map"], component=(POCKET[0] + 0.5, POCKET[1] + 0.5),
                              name="pocket")
    assert inner.name == "pocket" and inner.area == pytest.approx(9) and inner.n_holes == 0
    wet = read_movingai_map(arena["map"], water="passable")
    assert wet.n_holes == ARENA_HOLES - 1 and wet.area == pytest.approx(main.sum() + 6)


def test_corner_touching_cells_are_separated(tmp_path):
    # A 4 x 4 free block (top left) and a 2 x 2 free block (bottom right) meet only at the
    # corner (4, 4); inside the big block the blocked cells (1, 1) and (2, 2) meet at (2, 2).
    rows = ["....@@",
            ".@..@@",
            "..@.@@",
            "....@@",
            "@@@@..",
            "@@@@.."]  # fmt: skip
    path = write_map(tmp_path / "pinch.map", rows)
    free = read_movingai_grid(path).free
    assert pinch_count(free) == 2
    with pytest.warns(DivrouteWarning, match="kept the largest of 2 separate free areas"):
        big = read_movingai_map(path)
    assert read_movingai_map(path, component="largest") == big  # asked for: no warning
    small = read_movingai_map(path, component=(5.0, 5.0))
    # at each pinch the two free cells each lose a corner triangle of area CORNER_CUT**2 / 2
    cut = CORNER_CUT**2 / 2
    assert big.area == pytest.approx(14 - 3 * cut, abs=1e-12)  # (1, 2), (2, 1), (3, 3) lose
    assert small.area == pytest.approx(4 - cut, abs=1e-12)
    assert big.n_holes == 1  # the two diagonal blocked cells join into one hole
    assert small.n_holes == 0
    top_left = free.copy()
    top_left[4:, 4:] = False
    assert big.contains(_centres(top_left)).all() and not big.contains((4.5, 4.5))
    assert small.contains(_centres(free & ~top_left)).all() and not small.contains((3.5, 3.5))
    # no straight move joins the cells of either pinch through its corner
    region = big.to_shapely().buffer(1e-9)
    assert not region.covers(shapely.LineString([(3.5, 3.5), (4.5, 4.5)]))
    assert not region.covers(shapely.LineString([(1.5, 2.5), (2.5, 1.5)]))
    assert region.covers(shapely.LineString([(0.5, 3.5), (3.5, 3.5)]))
    # the diamond of half-diagonal CORNER_CUT around the corner is removed, no more
    assert not big.contains((4 - 0.04, 4 - 0.04)) and big.contains((4 - 0.06, 4 - 0.06))
    assert not small.contains((4 + 0.04, 4 + 0.04)) and small.contains((4 + 0.06, 4 + 0.06))


# -- .scen parsing --------------------------------------------------------------------------


def test_read_scenarios(tmp_path):
    path = tmp_path / "a.scen"
    path.write_bytes(b"version 1.0\r\n"
                     b"0\tmaps/dao/arena.map\t49\t49\t1\t11\t1\t12\t1\r\n"
                     b"\r\n"
                     b"3\tmaps/dao/arena.map\t49\t49\t1\t13\t4\t12\t3.41421   \r\n"
                     b"\n")  # fmt: skip
    a, b = read_scenarios(path)
    assert a == Scenario(0, "maps/dao/arena.map", 49, 49, (1.5, 11.5), (1.5, 12.5), 1.0, 2)
    assert b.bucket == 3 and b.line == 4 and b.optimal == pytest.approx(3.41421)
    assert b.start_cell == (1, 13) and b.goal_cell == (4, 12)
    spaced = tmp_path / "spaced.scen"
    spaced.write_text("version 1\n2 m.map 8 8 0 0 7 7 9.899\n")
    assert read_scenarios(spaced)[0].goal == (7.5, 7.5)
    with pytest.raises(AttributeError):
        a.bucket = 1  # frozen


GOOD = "0\tm.map\t8\t4\t1\t2\t3\t3\t2.5"


@pytest.mark.parametrize(
    "text, line, problem",
    [
        ("", 1, "scenario file is empty"),
        ("\n\n", 1, "scenario file is empty"),
        ("version 2\n" + GOOD, 1, "unsupported scenario version '2'"),
        ("version x\n" + GOOD, 1, "unsupported scenario version 'x'"),
        (GOOD + "\n", 1, "expected 'version 1' on the first line"),
        ("\nversion 1\n" + GOOD, 1, "expected 'version 1' on the first line, got a blank line"),
        ("version 1\n" + GOOD + "\n0\tm.map\t8\t4\t1\t2\t3\t3\n", 3, "expected 9 tab-separated "
         "fields"),
        ("version 1\n" + "x\tm.map\t8\t4\t1\t2\t3\t3\t2.5", 2, "field 1 (bucket) must be an "
         "integer, got 'x'"),
        ("version 1\n" + "0\tm.map\t8\t4\t1.5\t2\t3\t3\t2.5", 2, "field 5 (start x) must be "
         "an integer, got '1.5'"),
        ("version 1\n" + "0\tm.map\t8\t4\t-1\t2\t3\t3\t2.5", 2, "field 5 (start x) must be "
         "finite and >= 0, got '-1'"),
        ("version 1\n" + "0\tm.map\t0\t4\t1\t2\t3\t3\t2.5", 2, "field 3 (map width) must be "
         "finite and >= 1"),
        ("version 1\n" + "0\tm.map\t8\t4\t1\t2\t3\t4\t2.5", 2, "field 8 (goal y) is 4, "
         "outside the map height 4"),
        ("version 1\n" + "0\tm.map\t8\t4\t8\t2\t3\t3\t2.5", 2, "field 5 (start x) is 8, "
         "outside the map width 8"),
        ("version 1\n" + "0\tm.map\t8\t4\t1\t2\t3\t3\tlong", 2, "field 9 (optimal length) "
         "must be a number, got 'long'"),
        ("version 1\n" + "0\tm.map\t8\t4\t1\t2\t3\t3\tnan", 2, "field 9 (optimal length) "
         "must be finite"),
        ("version 1\n" + "0\t\t8\t4\t1\t2\t3\t3\t2.5", 2, "field 2 (map) is empty"),
    ],
)
def test_scenario_errors(tmp_path, text, line, problem):
    path = tmp_path / "bad.scen"
    path.write_text(text)
    with pytest.raises(InvalidDomainError) as info:
        read_scenarios(path)
    assert str(info.value).startswith(f"{path}:{line}: ") and problem in str(info.value)


def test_scenario_file_missing(tmp_path):
    with pytest.raises(ModelFileError, match="x.scen: scenario file not found"):
        read_scenarios(tmp_path / "x.scen")


def test_check_scenarios_fit(tmp_path, arena):
    grid = arena["grid"]
    scen = read_scenarios(arena["scen"])
    check_scenarios_fit(scen, grid)  # all fit
    wrong = write_scen(tmp_path / "w.scen", "arena.map", (32, 30), [(0, (0, 0), (1, 1), 1.4)])
    with pytest.raises(InvalidDomainError, match=r"line 2 is for a 32x30 map .*is 32x32"):
        check_scenarios_fit(read_scenarios(wrong), grid)
    for start, goal, what in (((10, 0), (0, 0), "start cell \\(10, 0\\) is '@'"),
                              ((0, 0), (20, 31), "goal cell \\(20, 31\\) is 'T'")):
        path = write_scen(tmp_path / "b.scen", "arena.map", (32, 32), [(0, start, goal, 1.0)])
        with pytest.raises(InvalidDomainError, match=f"line 2: {what}, blocked in"):
            check_scenarios_fit(read_scenarios(path), grid)
        # Given the file's name, messages start path:line: (the command line gives it).
        with pytest.raises(InvalidDomainError, match=f"^{path}:2: {what}, blocked in"):
            check_scenarios_fit(read_scenarios(path), grid, str(path))


# -- running scenarios ----------------------------------------------------------------------


def test_octile_paths_fit_the_polygon(arena, arena_planner):
    """Every octile move of the reference is a segment inside the domain, and the Euclidean
    geodesic is never longer than the octile optimum."""
    for _, s, g, opt, cells in arena["problems"]:
        assert arena_planner.segments_inside(cells[:-1], cells[1:]).all()
        geo = arena_planner.route(np.add(s, 0.5), np.add(g, 0.5), method="optimal")
        assert np.hypot(*np.subtract(g, s)) - 1e-9 <= geo.length <= opt + 1e-9


@pytest.mark.parametrize("method", ["graph", "mesh"])
def test_run_scenarios_all_succeed(arena, arena_planner, method):
    scen = read_scenarios(arena["scen"])
    report = run_scenarios(arena_planner, scen, method=method)
    total = report["total"]
    assert report["method"] == method and report["map"] == "arena"
    assert report["vertices"] == arena_planner.n_vertices and report["coords"] == 16
    assert total["scenarios"] == len(scen) == 40
    assert total["successes"] == 40 and total["success_rate"] == 1.0 and not report["failures"]
    assert sum(b["scenarios"] for b in report["buckets"]) == 40
    assert [b["bucket"] for b in report["buckets"]] == sorted({s.bucket for s in scen})
    # lengths: never below the Euclidean geodesic, and a sane band around the octile optimum
    geo = {s.line: arena_planner.route(s.start, s.goal, method="optimal").length for s in scen}
    assert total["ratio_min"] >= min(geo[s.line] / s.optimal for s in scen) - 1e-9
    # Measured (ratio to the octile optimum, median and max per bucket 0-4): graph 1.593 /
    # 2.231, then 1.159-1.280 / 1.258-1.613; mesh 1.045-1.198 / 1.232-1.445. Graph routes
    # detour through the entry and exit sites (100 here, about 3 cells apart), which
    # dominates the queries shorter than 10 cells (bucket 0). The bounds add ~0.1-0.15.
    # The bands are for the raw paths; taut ones (the default) are never longer, never below
    # the Euclidean optimum, and the optimum itself when the raw path is in its class.
    for b in report["buckets"]:
        short = method == "graph" and b["bucket"] == 0
        high, worst = (1.75, 2.4) if short else (1.4, 1.75) if method == "graph" else (1.3, 1.55)
        assert 1.0 <= b["raw_ratio_median"] <= high and b["raw_ratio_max"] <= worst, b
        assert b["ratio_median"] <= b["raw_ratio_median"] and b["ratio_max"] <= worst, b
        assert b["ms_median"] > 0 and b["ms_p95"] >= b["ms_median"]
    json.dumps(report)  # JSON-ready
    md = scenarios_markdown(report)
    assert md.count("\n| ") == len(report["buckets"]) + 2  # header row + buckets + total
    assert "| **total** | 40 | 40 | 100.0 |" in md


def test_run_scenarios_counts_failures(arena, arena_planner, tmp_path):
    path = write_scen(tmp_path / "f.scen", "arena.map", (32, 32),
                      [(0, (0, 0), (1, 1), SQRT2), (1, POCKET, (0, 0), 40.0)])
    report = run_scenarios(arena_planner, read_scenarios(path), method="graph")
    assert report["total"]["successes"] == 1 and report["total"]["success_rate"] == 0.5
    (fail,) = report["failures"]
    assert fail["line"] == 3 and fail["bucket"] == 1
    assert fail["reason"].startswith("OutsideDomainError: start (27.5, 28.5) is outside")
    bucket1 = next(b for b in report["buckets"] if b["bucket"] == 1)
    assert bucket1["successes"] == 0 and bucket1["ratio_median"] is None
    md = scenarios_markdown(report)
    assert "| 1 | 1 | 0 | 0.0 | - |" in md and "- line 3 (bucket 1): OutsideDomainError" in md


def test_run_scenarios_refuses_bad_settings(arena, arena_planner):
    scen = read_scenarios(arena["scen"])[:2]
    with pytest.raises(ParameterError, match="method must be one of"):
        run_scenarios(arena_planner, scen, method="teleport")
    bare = divroute.build(arena_planner.domain, vertices=3000, coords=8)
    with pytest.raises(ParameterError, match="no routing graph"):
        run_scenarios(bare, scen, method="graph")


# -- the command line (`divroute scen`, added to cli.py by the lead) ------------------------


def test_cli_scen_markdown_and_json(arena, capsys):
    from divroute.cli import main

    args = ["scen", str(arena["map"]), str(arena["scen"]), "--vertices", "5000", "--coords",
            "16", "--sites", "100"]
    assert main([*args, "--method", "graph"]) == 0
    out = capsys.readouterr().out
    assert "| **total** | 40 | 40 | 100.0 |" in out and "graph" in out
    report_path = arena["dir"] / "report.json"
    assert main([*args, "--method", "mesh", "--json", "-o", str(report_path)]) == 0
    # with -o the report goes to the file only (JSON on stdout: test_cli_scen_with_saved_model)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.endswith(f"wrote {report_path}\n")
    saved = json.loads(report_path.read_text())
    assert saved["total"]["successes"] == 40 and saved["map"] == "arena"
    assert saved["total"]["success_rate"] == 1.0 and saved["method"] == "mesh"


def test_cli_scen_with_saved_model(arena, arena_planner, tmp_path, capsys):
    from divroute.cli import main

    model = arena_planner.save(tmp_path / "arena.npz")
    assert main(["scen", str(model), str(arena["scen"]), "--method", "graph", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["total"]["success_rate"] == 1.0 and report["sites"] == arena_planner.graph.m
    assert main(["scen", str(tmp_path / "none.map"), str(arena["scen"])]) == 1
    assert "none.map: map file not found" in capsys.readouterr().err


def test_cli_scen_routes_every_free_component(tmp_path, capsys):
    """A map of two closed rooms: each scenario is routed in the room that holds it, so every
    one succeeds (the optima from the octile reference)."""
    from divroute.cli import main

    rows = ["@" * 24] + ["@" + "." * 10 + "@" + "." * 11 + "@"] * 10 + ["@" * 24]
    rows[5] = rows[5][:16] + "@.@" + rows[5][19:]  # pillars in the right room
    path = write_map(tmp_path / "rooms.map", rows)
    free = np.array([[c == "." for c in r] for r in rows])
    problems = []
    for (sx, sy), (gx, gy) in [((1, 1), (10, 10)), ((2, 9), (9, 2)), ((12, 1), (22, 10)),
                               ((13, 10), (21, 1)), ((12, 5), (22, 5))]:
        dist, _ = octile_distances(free, (sx, sy))
        assert np.isfinite(dist[gy, gx])
        problems.append((int(dist[gy, gx] // 4), (sx, sy), (gx, gy), float(dist[gy, gx])))
    scen = write_scen(tmp_path / "rooms.map.scen", "rooms.map", (24, 12), problems)
    for method in ("graph", "mesh"):
        code = main(["scen", str(path), str(scen), "--method", method, "--vertices", "6000",
                     "--sites", "60", "--json", "-q"])
        report = json.loads(capsys.readouterr().out)
        assert code == 0 and report["components"] == 2, report
        assert report["total"]["success_rate"] == 1.0 and not report["failures"]
        assert 0.9 < report["total"]["ratio_min"] <= report["total"]["ratio_max"] < 1.6


def test_cli_plot_of_a_moving_ai_model_reads_like_the_file(arena, tmp_path, capsys,
                                                            monkeypatch):
    """A model built from a .map remembers that y points down, and plots invert the y axis."""
    from divroute.cli import main

    model = tmp_path / "arena.npz"
    assert main(["build", str(arena["map"]), "--vertices", "3000", "-q", "-o", str(model)]) == 0
    assert divroute.load(model).params["y_down"] is True
    import matplotlib.axes

    seen = []
    real = matplotlib.axes.Axes.invert_yaxis
    monkeypatch.setattr(matplotlib.axes.Axes, "invert_yaxis",
                        lambda self: (seen.append(1), real(self))[1])
    capsys.readouterr()
    a, b = (0.5, 0.5), (31.5, 31.5)  # cell centres of a scenario known to be free
    code = main(["plot", str(model), "--to", *map(str, b), "--from", *map(str, a), "-o",
                 str(tmp_path / "a.png")])
    assert code == 0 and seen == [1], capsys.readouterr()


def test_the_api_build_of_a_map_remembers_y_down(arena, tmp_path):
    p = divroute.build(str(arena["map"]), vertices=2000, coords=8)
    assert p.params["y_down"] is True
    assert divroute.load(p.save(tmp_path / "m.npz")).params["y_down"] is True
    assert "y_down" not in divroute.build("disk", vertices=1000, coords=8).params


def test_octile_graph_by_hand():
    free = np.ones((3, 3), dtype=bool)
    free[1, 1] = False  # a pillar: diagonals past it cut its corner
    G = octile_graph(free)
    assert (G != G.T).nnz == 0 and G.nnz == 2 * 8  # the ring of 8 cells, both ways
    D = dijkstra(G, directed=False, indices=[0])[0].reshape(3, 3)
    assert D[0, 2] == 2 and D[2, 2] == 4 and D[2, 0] == 2
    free[1, 1] = True
    D = dijkstra(octile_graph(free), directed=False, indices=[0])[0].reshape(3, 3)
    assert D[2, 2] == pytest.approx(2 * np.sqrt(2.0))
    assert D[1, 2] == pytest.approx(1 + np.sqrt(2.0))
