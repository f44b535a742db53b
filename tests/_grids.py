"""Grids shared by the tests."""

from __future__ import annotations

import numpy as np


def perfect_maze(rng, size=24):
    """A perfect maze of 1-cell corridors behind 1-cell walls on a size x size grid (True:
    free), by randomised depth-first search with ``rng``."""
    c = (size - 1) // 2
    free = np.zeros((size, size), dtype=bool)
    free[1:2 * c:2, 1:2 * c:2] = True
    seen = np.zeros((c, c), dtype=bool)
    stack, seen[0, 0] = [(0, 0)], True
    while stack:
        i, j = stack[-1]
        nb = [(i + a, j + b) for a, b in ((0, 1), (1, 0), (0, -1), (-1, 0))
              if 0 <= i + a < c and 0 <= j + b < c and not seen[i + a, j + b]]
        if not nb:
            stack.pop()
            continue
        a, b = nb[rng.integers(len(nb))]
        seen[a, b] = True
        free[1 + i + a, 1 + j + b] = True  # the wall between the two cells
        stack.append((a, b))
    return free
