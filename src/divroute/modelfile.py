"""Versioned, pickle-free ``.npz`` files written atomically (temporary file, then rename)."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from .errors import ModelFileError


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call ``write(fileobj)`` on a temporary file beside ``path``, then rename it into place.

    An interrupted or failing write leaves no partial file behind (and an existing file at
    ``path`` untouched).
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ModelFileError(f"cannot write {path}: directory {directory} does not exist")
    if path.is_dir():
        raise ModelFileError(f"cannot write {path}: it is a directory")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give what open() would
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


#: Every archive member carries this timestamp, so equal content gives equal bytes.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def _write_npz(fh, payload: dict) -> None:
    """An ``.npz`` that `numpy.load` reads, byte-for-byte reproducible: members in the given
    order, a fixed timestamp and permissions (``numpy.savez`` stamps the current time).

    Floating-point members are stored, the others deflated: reduced coordinates deflate to
    93 % of their size (a 200k-vertex model's 49 MB to 46 MB) at 0.3 s of inflating on every
    load, while index arrays deflate to a quarter.  Readers take either member kind."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in payload.items():
            arr = np.asanyarray(arr)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            info.compress_type = (zipfile.ZIP_STORED if arr.dtype.kind in "fc"
                                  else zipfile.ZIP_DEFLATED)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arr, allow_pickle=False)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def save_npz(path, kind: str, version: int, meta: dict, arrays: dict) -> Path:
    """Write arrays plus a JSON header ``{"kind", "version", **meta}``, atomically and
    deterministically (the same content gives the same bytes)."""
    header = json.dumps({"kind": kind, "version": version, **meta}, sort_keys=True)
    payload = {"__header__": np.array(header), **arrays}
    return atomic_write(path, lambda fh: _write_npz(fh, payload))


def load_npz(path, kind: str, versions: tuple[int, ...]) -> tuple[dict, dict]:
    """Read a file written by :func:`save_npz`; never unpickles.

    Raises
    ------
    ModelFileError
        Missing, empty, truncated or corrupt file, a file of another program or kind, or an
        unsupported version; the message names the file and the problem.
    """
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"{path}: no such file")
    if path.is_dir():
        raise ModelFileError(f"{path}: is a directory, not a {kind} file")
    if path.stat().st_size == 0:
        raise ModelFileError(f"{path}: the file is empty")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{path}: unreadable or truncated {kind} file (not an .npz "
                             "archive)")
    try:
        with zipfile.ZipFile(path) as zf:
            members = {}
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise ModelFileError(f"{path}: not a divroute {kind} file (member "
                                         f"{info.filename[:40]!r} is not an array)")
                members[info.filename[:-4]] = info
            if "__header__" not in members:
                raise ModelFileError(f"{path}: not a divroute {kind} file (no header)")
            arrays = {name: _read_member(zf, info) for name, info in members.items()}
        head = arrays.pop("__header__")
        if head.shape != () or head.dtype.kind != "U":
            raise ValueError("the header is not a text scalar")
        header = json.loads(str(head[()]))
    except ModelFileError:
        raise
    except (
        zipfile.BadZipFile,
        OSError,
        EOFError,
        ValueError,
        KeyError,
        TypeError,
        SyntaxError,
        Warning,
        json.JSONDecodeError,
        zlib_error(),
    ) as exc:
        raise ModelFileError(f"{path}: unreadable or truncated {kind} file (corrupt: {exc})"
                             ) from exc
    if not isinstance(header, dict) or header.get("kind") != kind:
        got = header.get("kind") if isinstance(header, dict) else None
        raise ModelFileError(f"{path}: not a divroute {kind} file (it holds {got!r})")
    if header.get("version") not in versions:
        raise ModelFileError(
            f"{path}: {kind} file version {header.get('version')!r} is not "
            f"supported (this divroute reads {', '.join(map(str, versions))})"
        )
    return header, arrays


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One ``.npy`` member, refusing object arrays (never unpickled) and headers that claim
    more data than the member holds (which numpy would try to allocate up front)."""
    import tokenize
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's Python 2 header fallback warns: refuse
        try:
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(fh)
        except tokenize.TokenError as exc:
            raise ValueError(f"member {info.filename}: garbled array header ({exc})") from None
        if dtype.hasobject:
            raise ValueError(f"member {info.filename} holds Python objects: Object arrays "
                             "cannot be loaded, since divroute never unpickles")
        need = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if need > info.file_size:
            raise ValueError(f"member {info.filename} claims {need:,} bytes but holds "
                             f"{info.file_size:,}")
        with zf.open(info) as fh:
            return np.lib.format.read_array(fh, allow_pickle=False)


def zlib_error():
    import zlib

    return zlib.error


def require(arrays: dict, path, names: list[str]) -> None:
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ModelFileError(f"{path}: corrupt file, missing {', '.join(missing)}")


def pack_list(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate a list of arrays, with offsets (len + 1) to split them again."""
    sizes = [len(a) for a in arrays]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    if arrays:
        data = np.concatenate([np.asarray(a) for a in arrays])
    else:
        data = np.zeros(0)
    return data, offsets


def unpack_list(data: np.ndarray, offsets: np.ndarray) -> list[np.ndarray]:
    return [data[offsets[i] : offsets[i + 1]] for i in range(len(offsets) - 1)]
