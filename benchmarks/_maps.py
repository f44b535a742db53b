"""Maps of our own making for the benchmarks: domains and files the tests do not contain.

* ``warehouse`` - a 40 x 24 m hall with 6 long shelves (a polygon with 6 holes);
* ``comb`` - a 30 x 12 m comb: 5 teeth hanging from the top wall (simply connected);
* ``depot`` - a ROS map_server map (YAML + PGM, 0.05 m cells, 30 x 20 m) of a depot: outer
  walls, an office block with doors, two rows of shelves, round pillars and pallets, and
  unknown grey outside the walls, as a SLAM map leaves it;
* ``arena`` - a Moving AI ``.map`` (128 x 128 cells) with walls from the borders, tree
  clumps (``T``), rock blocks (``@``) and a pond of water (``W``);
* ``clutter`` - a square with ``holes`` random disjoint obstacles (boxes and triangles).

``make(name, folder)`` returns what ``divroute.build`` takes: a Domain or a file's path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from divroute import Domain


def _box(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def warehouse(shelves: int = 6) -> Domain:
    holes = []
    for i in range(shelves):
        x = 5.0 + i * 30.0 / max(shelves - 1, 1)
        y0 = 4.0 if i % 2 == 0 else 6.0
        holes.append(_box(x - 0.6, y0, x + 0.6, y0 + 14.0))
    return Domain(_box(0.0, 0.0, 40.0, 24.0), holes, name=f"warehouse{shelves}")


def comb(teeth: int = 5) -> Domain:
    W, H, t = 30.0, 12.0, 0.8
    pts = [(0.0, 0.0), (W, 0.0), (W, H)]
    for i in range(teeth, 0, -1):  # from the right, along the top wall
        x = i * W / (teeth + 1)
        pts += [(x + t / 2, H), (x + t / 2, 3.0), (x - t / 2, 3.0), (x - t / 2, H)]
    pts.append((0.0, H))
    return Domain(pts, name=f"comb{teeth}")


def clutter(holes: int = 1000, seed: int = 0) -> Domain:
    """A 100 x 100 square with ``holes`` disjoint random boxes and triangles (rejection
    sampling on a grid of cells, so obstacles never touch)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(holes * 1.6)))
    cell = 100.0 / (side + 2)
    cells = rng.permutation(side * side)[:holes]
    out = []
    for c in cells:
        cx, cy = (c % side + 1.5) * cell, (c // side + 1.5) * cell
        r = cell * rng.uniform(0.15, 0.35)
        if rng.random() < 0.5:
            out.append(_box(cx - r, cy - r * 0.6, cx + r, cy + r * 0.6))
        else:
            a = rng.uniform(0, 2 * np.pi)
            out.append([(cx + r * np.cos(a + k * 2 * np.pi / 3),
                         cy + r * np.sin(a + k * 2 * np.pi / 3)) for k in range(3)])
    return Domain(_box(0.0, 0.0, 100.0, 100.0), out, name=f"clutter{holes}")


def depot_pixels(seed: int = 1) -> np.ndarray:
    """The depot as map_server pixels: 254 free, 0 occupied, 205 unknown."""
    res = 0.05
    h, w = int(20 / res), int(30 / res)
    A = np.full((h + 40, w + 40), 205, np.uint8)  # unknown margin outside the walls
    A[20:20 + h, 20:20 + w] = 254

    def fill(x0, y0, x1, y1, v=0):  # metres, y up from the bottom wall
        r0, r1 = 20 + h - int(round(y1 / res)), 20 + h - int(round(y0 / res))
        A[r0:r1, 20 + int(round(x0 / res)):20 + int(round(x1 / res))] = v

    for x0, y0, x1, y1 in ((0, 0, 30, 0.2), (0, 19.8, 30, 20), (0, 0, 0.2, 20),
                           (29.8, 0, 30, 20)):
        fill(x0, y0, x1, y1)
    fill(0, 14, 5, 14.15)   # office block: wall with a door at 5-6 m
    fill(6, 14, 9, 14.15)
    fill(9, 14, 9.15, 20)
    fill(3, 14, 3.15, 17)  # a partition inside the office
    for row_y in (3.0, 8.0):  # two rows of shelves, 1 m deep, gaps between
        for x in np.arange(11.0, 28.0, 4.5):
            fill(x, row_y, x + 3.5, row_y + 1.0)
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:A.shape[0], 0:A.shape[1]]
    for cx, cy in ((12.0, 14.0), (18.0, 14.0), (24.0, 14.0), (12.0, 17.5), (24.0, 17.5)):
        r = 0.25 / res
        px, py = 20 + cx / res, 20 + h - cy / res
        A[(xx - px) ** 2 + (yy - py) ** 2 <= r * r] = 0
    for _ in range(8):  # pallets on the floor
        x, y = rng.uniform(1.0, 8.0), rng.uniform(1.0, 12.0)
        fill(x, y, x + 1.2, y + 0.8)
    return A


def depot(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    A = depot_pixels()
    pgm = folder / "depot.pgm"
    pgm.write_bytes(f"P5\n{A.shape[1]} {A.shape[0]}\n255\n".encode() + A.tobytes())
    yaml = folder / "depot.yaml"
    yaml.write_text("image: depot.pgm\nmode: trinary\nresolution: 0.05\n"
                    "origin: [-1.0, -1.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
                    "free_thresh: 0.196\n")
    return yaml


def arena_rows(size: int = 128, seed: int = 2) -> list[str]:
    rng = np.random.default_rng(seed)
    g = np.full((size, size), ".", dtype="<U1")
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = "@"
    q = size // 4
    g[0:int(2.5 * q), q:q + 2] = "@"          # a wall from the top border
    g[int(1.5 * q):, 2 * q:2 * q + 2] = "@"   # one from the bottom border
    g[q:q + 2, 3 * q:size - 8] = "@"          # one from the right
    g[int(2.6 * q):int(3.1 * q), 8:int(0.7 * q)] = "W"  # a pond
    for _ in range(40):  # tree clumps and rocks, not touching the border
        r, c = rng.integers(4, size - 10, 2)
        hh, ww = rng.integers(2, 7, 2)
        g[r:r + hh, c:c + ww] = "T" if rng.random() < 0.6 else "@"
    return ["".join(row) for row in g]


def arena(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    rows = arena_rows()
    p = folder / "arena.map"
    p.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n"
                 + "\n".join(rows) + "\n")
    return p


def make(name: str, folder: Path):
    """A Domain or a map file's path for ``name``."""
    if name == "warehouse":
        return warehouse()
    if name == "comb":
        return comb()
    if name == "depot":
        return depot(Path(folder))
    if name == "arena":
        return arena(Path(folder))
    if name.startswith("clutter"):
        return clutter(int(name[len("clutter"):] or 1000))
    return name  # a gallery name


OWN = ("warehouse", "comb", "depot", "arena")
