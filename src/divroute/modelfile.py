"""Versioned, pickle-free ``.npz`` files written atomically (temporary file, then rename)."""

from __future__ import annotations

import json
import os
import stat
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .errors import ModelFileError

#: What to do with a file of the other kind, by (kind wanted, kind found).
_OTHER_KIND = {
    ("model", "routing-table"): (": a routing table, made by `divroute export`, which routes "
                                 "from Python: divroute.load_table(path).route(a, b); the "
                                 "command line takes the model it was exported from"),
    ("routing-table", "model"): (": a model; divroute.load(path) reads it, and "
                                 "`divroute export MODEL -o TABLE` makes its routing table"),
}


def output_target(path: str | os.PathLike) -> Path:
    """The file an output named ``path`` is written to: ``path``, or the file a symbolic
    link there points to (the link stays).  Raises ModelFileError, naming the path, when its
    folder does not exist, or when it exists and is not a regular file: a directory, a
    device such as /dev/full or /dev/stdout, a pipe (a rename over it replaced the device
    with a file)."""
    path = Path(path)
    if str(path) == "-":
        raise ModelFileError("cannot write '-': it names no file here (text outputs go to "
                             "standard output without -o); name a file")
    # What the path is, links followed (/dev/stdout into a pipe is a link to the pipe, whose
    # resolved name, /proc/<pid>/fd/pipe:[...], is no file to write beside).
    try:
        mode = os.stat(path).st_mode
    except OSError:
        mode = None
    if mode is not None and stat.S_ISDIR(mode):
        raise ModelFileError(f"cannot write {path}: it is a directory")
    if mode is not None and not stat.S_ISREG(mode):
        raise ModelFileError(f"cannot write {path}: it exists and is not a regular file (a "
                             "device, pipe or socket); name a file")
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise ModelFileError(f"cannot write {path}: directory {directory} does not exist")
    return target


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call ``write(fileobj)`` on a temporary file beside ``path`` (beside the file a link
    at ``path`` points to: that file is replaced, the link stays), then rename it into
    place; returns ``path`` as given.

    An interrupted or failing write leaves no partial file behind (and an existing file at
    ``path`` untouched).
    """
    given = Path(path)
    path = output_target(given)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        mode = os.stat(path).st_mode & 0o7777  # an existing file keeps its permissions
    except OSError:
        mode = 0o666 & ~_umask()  # mkstemp makes 0600; give what open() would
    else:
        if not os.access(path, os.W_OK):  # a rename would replace what a write may not
            raise ModelFileError(f"cannot write {given}: permission denied (it is "
                                 "read-only; nothing written there)")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=directory)
    except OSError as err:
        raise ModelFileError(f"cannot write {given}: {err.strerror or err} in "
                             f"{directory} (nothing written there)") from err
    try:
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(err, OSError) and not isinstance(err, BrokenPipeError):
            # ENOSPC, EFBIG (a file-size limit), EIO: say which output failed.
            raise ModelFileError(f"cannot write {given}: {err.strerror or err} (nothing "
                                 "written there)") from err
        raise
    return given


#: Map and polygon files (divroute.maps.SUFFIXES; not imported: a lower stage).
_MAP_SUFFIXES = (".yaml", ".yml", ".map", ".geojson", ".json", ".wkt", ".pgm", ".png")

#: Every archive member carries this timestamp, so equal content gives equal bytes.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def _write_npz(fh, payload: dict) -> None:
    """An ``.npz`` that `numpy.load` reads, byte-for-byte reproducible: members in the given
    order, a fixed timestamp and permissions (``numpy.savez`` stamps the current time).

    Every member is stored, not deflated, with its array data at a multiple of
    :data:`ALIGN` bytes from the start of the file, so that :func:`load_npz` hands out the
    arrays where they lie in the bytes it read, with no copy.  (Files written before
    deflated their integer members, a fifth of a 200k-vertex model's bytes, which took
    longer to inflate than the whole file to read; readers take either kind.)"""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in payload.items():
            arr = np.asanyarray(arr)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            info.extra = _alignment_field(fh.tell(), len(info.filename.encode("utf-8")))
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, arr, allow_pickle=False)


#: Array data in the files :func:`save_npz` writes starts at a multiple of this many bytes
#: (numpy pads each ``.npy`` header to 64 bytes; the member's local header is padded too).
ALIGN = 64
# The extra field that pads a local header (the id apksigner gives its alignment field:
# the alignment as a 2-byte number, then zeros); other readers skip unknown fields.
_ALIGN_FIELD_ID = 0xD935


def _alignment_field(offset: int, name_length: int) -> bytes:
    """The extra field that puts the data of a member whose local header starts at
    ``offset`` (with the 20-byte zip64 field ``force_zip64`` adds) at a multiple of
    :data:`ALIGN`."""
    gap = -(offset + 30 + name_length + 20) % ALIGN
    if gap == 0:
        return b""
    if gap < 6:  # the field's own id, size and alignment take 6 bytes
        gap += ALIGN
    return struct.pack("<HHH", _ALIGN_FIELD_ID, gap - 4, ALIGN) + bytes(gap - 6)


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
        if path.suffix.lower() in _MAP_SUFFIXES:  # a map where a model was wanted
            raise ModelFileError(f"{path}: a map, not a {kind} file; build a model from it "
                                 f"first: divroute build {path} -o {path.stem}.npz")
        raise ModelFileError(f"{path}: unreadable or truncated {kind} file (not an .npz "
                             "archive)")
    try:
        with open(path, "rb") as fh, zipfile.ZipFile(fh) as zf:
            members = {}
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise ModelFileError(f"{path}: not a divroute {kind} file (member "
                                         f"{info.filename[:40]!r} is not an array)")
                members[info.filename[:-4]] = info
            if "__header__" not in members:
                raise ModelFileError(f"{path}: not a divroute {kind} file (no header)")
            data = _read_all(fh, members.values())
            arrays = {name: _member_array(zf, data, info) for name, info in members.items()}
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
        NotImplementedError,  # zipfile: a flipped version, flag or compression field
        RuntimeError,  # zipfile: "is encrypted, password required"
    ) as exc:
        raise ModelFileError(f"{path}: unreadable or truncated {kind} file (corrupt: {exc})"
                             ) from exc
    if not isinstance(header, dict) or header.get("kind") != kind:
        got = header.get("kind") if isinstance(header, dict) else None
        hint = _OTHER_KIND.get((kind, got), "")
        raise ModelFileError(f"{path}: not a divroute {kind} file (it holds {got!r}){hint}")
    if header.get("version") not in versions:
        raise ModelFileError(
            f"{path}: {kind} file version {header.get('version')!r} is not "
            f"supported (this divroute reads {', '.join(map(str, versions))})"
        )
    return header, arrays


def _read_all(fh, members) -> np.ndarray:
    """The whole file in one buffer (uint8), placed so that the array data of the largest
    stored member lies at a multiple of :data:`ALIGN` bytes (all of them, in the files
    :func:`save_npz` writes), which can then be used where it lies.

    One read (as few as the system needs), not pieces: where :func:`divroute.load` reads
    on a second thread beside one that holds the GIL most of the time, each call that
    releases it may wait up to the 5 ms switch interval to take it back (1 MB pieces, with
    their CRCs, made the thread's reading several times slower)."""
    size = os.fstat(fh.fileno()).st_size
    stored = [i for i in members if i.compress_type == zipfile.ZIP_STORED]
    at = _array_start(fh, max(stored, key=lambda i: i.file_size, default=None))
    block = np.empty(size + ALIGN, np.uint8)
    skip = -(block.__array_interface__["data"][0] + at) % ALIGN
    buf = block[skip:skip + size]
    fh.seek(0)
    view, got = memoryview(buf), 0
    while got < size:
        n = fh.readinto(view[got:])
        if not n:
            break
        got += n
    return buf[:got]


def _data_start(fh, info) -> int | None:
    """Where the bytes of member ``info`` start in the file, by its local header; None when
    it says nothing sensible (the member is checked when it is read)."""
    fh.seek(info.header_offset)
    head = fh.read(zipfile.sizeFileHeader)
    if len(head) != zipfile.sizeFileHeader:
        return None
    fields = struct.unpack(zipfile.structFileHeader, head)
    return info.header_offset + zipfile.sizeFileHeader + fields[10] + fields[11]


def _array_start(fh, info) -> int:
    """Where the array data of the stored ``.npy`` member ``info`` starts in the file, read
    from its local and ``.npy`` headers; 0 when they say nothing sensible (the member is
    checked when it is read)."""
    start = None if info is None else _data_start(fh, info)
    if start is None:
        return 0
    fh.seek(start)
    prefix = fh.read(12)
    if prefix[:8] == b"\x93NUMPY\x01\x00":
        return start + 10 + int.from_bytes(prefix[8:10], "little")
    if prefix[:8] == b"\x93NUMPY\x02\x00":
        return start + 12 + int.from_bytes(prefix[8:12], "little")
    return 0


# Flag bits of a member that only zipfile's own reader handles (or refuses): encryption,
# compressed patched data, strong encryption.
_SPECIAL_FLAGS = 0x01 | 0x20 | 0x40


def _member_array(zf: zipfile.ZipFile, data: np.ndarray, info: zipfile.ZipInfo
                  ) -> np.ndarray:
    """One ``.npy`` member of the archive whose bytes are ``data`` (:func:`_read_all`),
    with zipfile's checks (local header, name, CRC) and those of :func:`_read_member`.

    A stored member's array is a view of ``data`` (writable), unless it lies unaligned
    (files written before :data:`ALIGN`), when it is copied; a deflated member's is
    inflated and copied once.  Other kinds of members go through zipfile
    (:func:`_read_member`)."""
    if (info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
            or info.flag_bits & _SPECIAL_FLAGS):
        return _read_member(zf, info)
    start = info.header_offset
    head = data[start:start + zipfile.sizeFileHeader].tobytes()
    if len(head) != zipfile.sizeFileHeader:
        raise zipfile.BadZipFile("Truncated file header")
    fields = struct.unpack(zipfile.structFileHeader, head)
    if fields[0] != zipfile.stringFileHeader:
        raise zipfile.BadZipFile("Bad magic number for file header")
    name_length, extra_length = fields[10], fields[11]
    start += zipfile.sizeFileHeader
    name = data[start:start + name_length].tobytes()
    encoding = "utf-8" if fields[3] & 0x800 else (zf.metadata_encoding or "cp437")
    if name.decode(encoding) != info.orig_filename:
        raise zipfile.BadZipFile(f"File name in directory {info.orig_filename!r} and header "
                                 f"{name!r} differ.")
    start += name_length + extra_length
    raw = data[start:start + info.compress_size]
    if len(raw) != info.compress_size:
        raise EOFError(f"member {info.filename} is cut short")
    if info.compress_type == zipfile.ZIP_DEFLATED:
        raw = _inflate(raw, info)
    if len(raw) != info.file_size:
        raise zipfile.BadZipFile(f"member {info.filename} holds {len(raw):,} bytes, not the "
                                 f"{info.file_size:,} its entry says")
    if zlib.crc32(raw) != info.CRC:
        raise zipfile.BadZipFile(f"Bad CRC-32 for file {info.filename!r}")
    return _npy_array(raw, info)


def _inflate(raw: np.ndarray, info: zipfile.ZipInfo) -> np.ndarray:
    """The raw deflate stream ``raw`` of member ``info`` inflated, in a new writable array
    (by one call, as :func:`_read_all` reads)."""
    inflater = zlib.decompressobj(-15)
    out = inflater.decompress(raw, max(info.file_size, 1))
    if (len(out) != info.file_size or not inflater.eof
            and inflater.decompress(inflater.unconsumed_tail, 1) or not inflater.eof):
        raise zipfile.BadZipFile(f"member {info.filename} does not inflate to the "
                                 f"{info.file_size:,} bytes its entry says")
    return np.frombuffer(out, np.uint8).copy()


def _npy_array(raw: np.ndarray, info: zipfile.ZipInfo) -> np.ndarray:
    """The array in the ``.npy`` bytes ``raw`` (uint8), its header parsed once: a view of
    ``raw`` where they are writable and the array aligned, else a copy."""
    import io

    fmt = np.lib.format
    prefix = raw[:fmt.MAGIC_LEN + 4].tobytes()
    if prefix[:len(fmt.MAGIC_PREFIX)] != fmt.MAGIC_PREFIX or prefix[6:8] not in (
            b"\x01\x00", b"\x02\x00"):
        # Not an .npy member of version 1 or 2: numpy's reader says what it is, or reads it.
        return _read_npy(lambda: io.BytesIO(raw.tobytes()), info)
    width = 2 if prefix[6] == 1 else 4
    size = int.from_bytes(prefix[fmt.MAGIC_LEN:fmt.MAGIC_LEN + width], "little")
    fp = io.BytesIO(raw[:fmt.MAGIC_LEN + width + size].tobytes())
    shape, fortran, dtype = _npy_header(fp, info)
    count = int(np.prod(shape, dtype=object))
    offset = fp.tell()
    if count * dtype.itemsize > len(raw) - offset:
        raise ValueError(f"member {info.filename} claims {count * dtype.itemsize:,} bytes "
                         f"but holds {len(raw) - offset:,}")
    if count * dtype.itemsize == 0:
        return np.zeros(shape, dtype, order="F" if fortran else "C")
    arr = np.frombuffer(raw, dtype, count, offset)
    arr = arr.reshape(shape[::-1]).transpose() if fortran else arr.reshape(shape)
    if not (arr.flags.writeable and arr.flags.aligned):
        arr = arr.copy(order="K")
    return arr


def _npy_header(fp, info: zipfile.ZipInfo) -> tuple:
    """(shape, fortran_order, dtype) of the ``.npy`` member ``info`` open as ``fp``,
    refusing object arrays (never unpickled), negative dimensions and headers that claim
    more data than the member holds (which numpy would try to allocate up front)."""
    import tokenize
    import warnings

    fmt = np.lib.format
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's Python 2 header fallback warns: refuse
        try:
            version = fmt.read_magic(fp)
            read_header = (fmt.read_array_header_1_0 if version == (1, 0)
                           else fmt.read_array_header_2_0)
            shape, fortran, dtype = read_header(fp)
        except tokenize.TokenError as exc:
            raise ValueError(f"member {info.filename}: garbled array header ({exc})") from None
    if dtype.hasobject:
        raise ValueError(f"member {info.filename} holds Python objects: Object arrays "
                         "cannot be loaded, since divroute never unpickles")
    if any(n < 0 for n in shape):
        raise ValueError(f"member {info.filename}: negative dimensions {shape}")
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if need > info.file_size:
        raise ValueError(f"member {info.filename} claims {need:,} bytes but holds "
                         f"{info.file_size:,}")
    return shape, fortran, dtype


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One ``.npy`` member read through zipfile, with the checks of :func:`_npy_header`."""
    return _read_npy(lambda: zf.open(info), info)


def _read_npy(open_member, info: zipfile.ZipInfo) -> np.ndarray:
    """The ``.npy`` member that ``open_member()`` opens, by numpy's reader, once
    :func:`_npy_header` has checked it."""
    import warnings

    with open_member() as fh:
        _npy_header(fh, info)
    with warnings.catch_warnings(), open_member() as fh:
        warnings.simplefilter("error")
        return np.lib.format.read_array(fh, allow_pickle=False)


def zlib_error():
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
