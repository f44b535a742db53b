"""Nothing half-done: interrupted writes leave no partial file, and loading runs no code."""

from __future__ import annotations

import os
import zipfile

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
