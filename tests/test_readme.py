"""The README's Python examples run as written (in a folder holding the lab map they read)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def write_lab_map(folder: Path) -> None:
    """A 30 m x 20 m ROS map at 0.05 m (origin (-5, -3)): walls around, 12 shelves."""
    res, W, H = 0.05, 600, 400
    img = np.full((H, W), 255, np.uint8)  # white: free
    img[:4], img[-4:], img[:, :4], img[:, -4:] = 0, 0, 0, 0
    for x0 in np.arange(0.0, 20.0, 3.0):
        for y0 in (1.0, 6.0):  # shelves 0.6 m x 3 m, clear of the README's points
            c0, c1 = int((x0 + 5) / res), int((x0 + 5.6) / res)
            r1, r0 = H - int((y0 + 3) / res), H - int((y0 + 6) / res)
            img[r0:r1, c0:c1] = 0
    (folder / "lab.pgm").write_bytes(b"P5\n%d %d\n255\n" % (W, H) + img.tobytes())
    (folder / "lab.yaml").write_text(
        "image: lab.pgm\nresolution: 0.05\norigin: [-5.0, -3.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")


@pytest.mark.slow
def test_readme_python_examples_run_as_written(tmp_path, monkeypatch):
    blocks = python_blocks()
    assert len(blocks) >= 2
    write_lab_map(tmp_path)
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for code in blocks:
        exec(compile(code, str(README), "exec"), ns)  # noqa: S102 - our own documentation
    # What the examples promise, checked.
    assert ns["path"].reached
    assert all(p.reached for p in ns["paths"])
    fc = json.loads((tmp_path / "paths.geojson").read_text())
    assert fc["type"] == "FeatureCollection" and len(fc["features"]) == 2
    assert (tmp_path / "office.npz").exists() and (tmp_path / "office-table.npz").exists()
    assert ns["field"].shape == (ns["planner"].n_vertices,)
