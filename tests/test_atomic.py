"""Nothing half-done: interrupted writes leave no partial file, and loading runs no code."""

from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

import divroute
from divroute import modelfile
from divroute.cli import main
from divroute.errors import ModelFileError


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".part"))


class Boom(BaseException):
    """Stands for a KeyboardInterrupt or a killed process half-way through a write."""


def _interrupt_after(monkeypatch, calls):
    real = np.lib.format.write_array
    seen = []

    def flaky(*args, **kwargs):
        seen.append(1)
        if len(seen) > calls:
            raise Boom()
        return real(*args, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", flaky)


def test_interrupted_save_leaves_nothing(disk_planner, tmp_path, monkeypatch):
    _interrupt_after(monkeypatch, calls=3)
    with pytest.raises(Boom):
        disk_planner.save(tmp_path / "m.npz")
    assert not (tmp_path / "m.npz").exists() and _leftovers(tmp_path) == []


def test_interrupted_save_keeps_the_old_file(disk_planner, tmp_path, monkeypatch):
    target = tmp_path / "m.npz"
    disk_planner.save(target)
    before = target.read_bytes()
    _interrupt_after(monkeypatch, calls=5)
    with pytest.raises(Boom):
        disk_planner.save(target)
    assert target.read_bytes() == before and _leftovers(tmp_path) == []
    assert divroute.load(target).n_vertices == disk_planner.n_vertices


def test_interrupted_table_export_leaves_nothing(tmp_path, monkeypatch):
    p = divroute.build("disk", vertices=1500, coords=8, sites=30)
    _interrupt_after(monkeypatch, calls=1)
    with pytest.raises(Boom):
        p.export_table(tmp_path / "t.npz")
    assert list(tmp_path.iterdir()) == []


def test_interrupted_cli_build_exits_130_without_a_file(tmp_path, monkeypatch, capsys):
    import divroute.planner as planner_mod

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(planner_mod.HarmonicSolver, "extend", interrupted)
    out = tmp_path / "m.npz"
    code = main(["build", "disk", "--vertices", "1000", "-q", "-o", str(out)])
    assert code == 130 and "interrupted" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_interrupted_figure_leaves_nothing(disk_planner, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from divroute.plotting import plot_domain, save_figure

    fig, ax = plt.subplots()
    plot_domain(disk_planner.domain, ax)

    def broken(self, *args, **kwargs):
        args[0].write(b"\x89PNG half")
        raise Boom()

    monkeypatch.setattr(type(fig), "savefig", broken)
    with pytest.raises(Boom):
        save_figure(fig, tmp_path / "f.png")
    assert list(tmp_path.iterdir()) == []


def test_saved_files_get_normal_permissions(disk_planner, tmp_path):
    old = os.umask(0o022)
    try:
        disk_planner.save(tmp_path / "m.npz")
    finally:
        os.umask(old)
    assert (tmp_path / "m.npz").stat().st_mode & 0o777 == 0o644



def test_replacing_a_file_keeps_its_permissions_and_a_read_only_one_is_refused(
        disk_planner, tmp_path, monkeypatch):
    """The rename that makes a write atomic would give a replaced file new permissions, and
    would replace a file its owner made read-only: the old mode is kept, and a file the
    user may not write is refused, untouched (as root every file is writable, so the
    check is faked here)."""
    path = disk_planner.save(tmp_path / "m.npz")
    os.chmod(path, 0o640)
    disk_planner.save(path)
    assert path.stat().st_mode & 0o777 == 0o640
    before = path.read_bytes()
    monkeypatch.setattr(modelfile.os, "access", lambda p, mode: False)
    with pytest.raises(ModelFileError, match=r"cannot write .*m\.npz: permission denied \(it "
                                             r"is read-only; nothing written there\)"):
        disk_planner.save(path)
    assert path.read_bytes() == before


def test_a_folder_that_refuses_new_files_is_a_model_file_error(disk_planner, tmp_path,
                                                                monkeypatch):
    """The temporary file beside the output could not be made (a read-only or immutable
    folder): one line naming the output, not a PermissionError about a hidden .part file."""
    def refuse(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(modelfile.tempfile, "mkstemp", refuse)
    with pytest.raises(ModelFileError, match=r"cannot write .*new\.npz: Operation not "
                                             r"permitted in .* \(nothing written there\)"):
        disk_planner.save(tmp_path / "new.npz")
    assert not list(tmp_path.iterdir())

def test_saving_onto_a_directory_is_refused(disk_planner, tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(ModelFileError, match="is a directory"):
        disk_planner.save(tmp_path / "d.npz")


def test_loading_never_unpickles(disk_planner, tmp_path):
    """A model file whose arrays were swapped for pickled objects is refused, and the
    pickle's code never runs."""
    good = tmp_path / "good.npz"
    disk_planner.save(good)
    bad = tmp_path / "bad.npz"
    ran = tmp_path / "ran"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "coordinates.npy":
                import io

                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.array([_Trap(str(ran))], dtype=object),
                                          allow_pickle=True)
                data = buf.getvalue()
            zout.writestr(info, data)
    with pytest.raises(ModelFileError, match="bad.npz"):
        divroute.load(bad)
    assert not ran.exists()


class _Trap:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_npz_writer_matches_numpy_reader(tmp_path):
    arrays = {"a": np.arange(5.0), "b": np.zeros((2, 3), np.float32), "c": np.array("text")}
    modelfile.save_npz(tmp_path / "x.npz", "test", 1, {"k": 1}, arrays)
    header, got = modelfile.load_npz(tmp_path / "x.npz", "test", (1,))
    assert header["k"] == 1 and set(got) == set(arrays)
    for k, v in arrays.items():
        assert got[k].dtype == v.dtype and np.array_equal(got[k], v)
    with zipfile.ZipFile(tmp_path / "x.npz") as z:
        assert {i.date_time for i in z.infolist()} == {modelfile.ZIP_EPOCH}


def _data_offsets(path):
    """Where each member's array data starts in the file (its local header, then numpy's)."""
    out = {}
    with zipfile.ZipFile(path) as z, open(path, "rb") as fh:
        for info in z.infolist():
            fh.seek(info.header_offset + 26)
            n, m = np.frombuffer(fh.read(4), "<u2")
            start = info.header_offset + 30 + int(n) + int(m)
            fh.seek(start)
            prefix = fh.read(12)
            width = 2 if prefix[6] == 1 else 4
            out[info.filename] = (start + 8 + width
                                  + int.from_bytes(prefix[8:8 + width], "little"), info)
    return out


ODD_ARRAYS = {
    "f": np.arange(7.0), "i": np.arange(12, dtype=np.int64).reshape(3, 4),
    "fortran": np.asfortranarray(np.arange(12.0).reshape(3, 4)),
    "empty": np.zeros((0, 3), np.int64), "scalar": np.array(2.5),
    "flags": np.array([1, 0, 1], bool),
    "f32": np.ones((5, 2), np.float32), "u8": np.arange(3, dtype=np.uint8),
}


def test_npz_members_are_stored_aligned_and_read_in_place(tmp_path):
    """Every member is stored (no deflate) with its array data at a multiple of ALIGN bytes
    of the file; the reader hands the arrays out where they lie in the bytes it read:
    writable, aligned, no copies; numpy reads the same file the same."""
    path = modelfile.save_npz(tmp_path / "x.npz", "test", 1, {}, ODD_ARRAYS)
    for name, (offset, info) in _data_offsets(path).items():
        assert info.compress_type == zipfile.ZIP_STORED, name
        assert offset % modelfile.ALIGN == 0, name
    _, got = modelfile.load_npz(path, "test", (1,))
    ref = np.load(path)
    for k, v in ODD_ARRAYS.items():
        assert got[k].dtype == v.dtype and got[k].shape == v.shape and np.array_equal(got[k], v)
        assert np.array_equal(ref[k], v)
        assert got[k].flags.writeable and got[k].flags.aligned, k
        assert got[k].flags.f_contiguous if k == "fortran" else got[k].flags.c_contiguous
        if v.size:
            assert got[k].base is not None, k  # a view of the bytes read
    # The padding follows the offset: every remainder of the local header's end.
    for offset in range(2 * modelfile.ALIGN):
        pad = modelfile._alignment_field(offset, 11)
        assert (offset + 30 + 11 + 20 + len(pad)) % modelfile.ALIGN == 0
        assert not pad or len(pad) >= 6


def _old_style(src, dst, *, first=None):
    """``src`` as files were written before members were stored and aligned: integers
    deflated, and (with ``first``, a member put first) every member's data off the grid."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        if first is not None:
            buf = io.BytesIO()
            np.save(buf, first)
            zout.writestr("first.npy", buf.getvalue())
        for info in zin.infolist():
            data = zin.read(info.filename)
            arr = np.load(io.BytesIO(data))
            kind = zipfile.ZIP_STORED if arr.dtype.kind in "fcU" else zipfile.ZIP_DEFLATED
            zout.writestr(info.filename, data, compress_type=kind)
    return dst


@pytest.mark.parametrize("first", [None, np.zeros(3, np.uint8)], ids=["as-is", "shifted"])
def test_older_files_deflated_and_unaligned_read_the_same(tmp_path, first):
    """Deflated members are inflated, and stored ones that lie off the grid are copied
    (the reader aligns only the largest stored member, by where it puts the bytes)."""
    path = modelfile.save_npz(tmp_path / "x.npz", "test", 1, {}, ODD_ARRAYS)
    old = _old_style(path, tmp_path / "old.npz", first=first)
    members = _data_offsets(old)
    assert any(info.compress_type == zipfile.ZIP_DEFLATED for _, info in members.values())
    if first is not None:
        assert len({off % 8 for off, info in members.values()
                    if info.compress_type == zipfile.ZIP_STORED}) > 1
    _, got = modelfile.load_npz(old, "test", (1,))
    for k, v in ODD_ARRAYS.items():
        assert got[k].dtype == v.dtype and got[k].shape == v.shape and np.array_equal(got[k], v)
        assert got[k].flags.writeable and got[k].flags.aligned, k
    stored = [k for k, v in ODD_ARRAYS.items()
              if v.size and members[f"{k}.npy"][1].compress_type == zipfile.ZIP_STORED]
    copied = {k for k in stored if got[k].base is None}
    assert copied or first is None  # the members off the grid were copied


def test_the_model_files_of_the_data_folder_read_as_numpy_reads_them():
    data = Path(__file__).parent / "data"
    for name in ("model_v1.npz", "model_v1_nograph.npz", "table_v1.npz"):
        kind = "routing-table" if name.startswith("table") else "model"
        _, got = modelfile.load_npz(data / name, kind, (1,))
        ref = np.load(data / name)
        for k, v in got.items():
            assert v.dtype == ref[k].dtype and np.array_equal(v, ref[k]), (name, k)
            assert v.flags.writeable and v.flags.aligned


@pytest.mark.parametrize("damage", ["crc", "crc-large", "name", "magic", "claim", "deflate"])
def test_damaged_members_are_refused(tmp_path, damage):
    size = 300_000 if damage == "crc-large" else 100  # 2.4 MB: its CRC comes as it is read
    path = modelfile.save_npz(tmp_path / "x.npz", "test", 1, {}, {"a": np.arange(size * 1.0),
                                                                  "b": np.arange(size)})
    if damage == "deflate":
        path = _old_style(path, tmp_path / "old.npz")
    raw = bytearray(path.read_bytes())
    offset, info = _data_offsets(path)["a.npy"]
    if damage.startswith("crc"):
        raw[offset + 8 * size - 9] ^= 0x40
        match = "Bad CRC-32"
    elif damage == "deflate":
        _, info = _data_offsets(path)["b.npy"]
        start = info.header_offset + 30 + len("b.npy")
        raw[start + info.compress_size // 2] ^= 0xFF
        match = "corrupt"
    elif damage == "name":
        start = info.header_offset + 30
        raw[start:start + 1] = b"b"
        match = "File name in directory"
    elif damage == "magic":
        raw[info.header_offset:info.header_offset + 4] = b"PK\x05\x06"
        match = "Bad magic number"
    else:  # a central directory claiming more bytes than the archive holds
        raw = raw[:offset + 100] + raw[offset + 800:]
        match = "unreadable or truncated"
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(ModelFileError, match=match):
        modelfile.load_npz(bad, "test", (1,))
