"""Helpers that several test modules share for writing damaged files."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np


def rewrite_member(src: Path, dst: Path, member: str, change) -> Path:
    """Copy the zip ``src`` to ``dst`` with one ``.npy`` member replaced by ``change(array)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == f"{member}.npy":
                buf = io.BytesIO()
                np.save(buf, change(np.load(io.BytesIO(data))))
                data = buf.getvalue()
            zout.writestr(info.filename, data)
    return dst
