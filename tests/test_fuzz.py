"""Fuzzing the readers (hypothesis): Moving AI .map / .scen, ROS YAML + PGM / PNG, GeoJSON,
WKT, read_domain on any file, and divroute.load on damaged model files.

Inputs are valid files mutated (bytes flipped, inserted, deleted, truncated; numbers swapped
for awkward ones; lines dropped, repeated or swapped; header values replaced by random
YAML / JSON values) and fully random text and bytes. The one property: a reader either
succeeds or raises a documented error, a subclass of DivrouteError; anything else (a
traceback from numpy, shapely, PIL, yaml, zipfile, a bare ValueError) is a bug.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import warnings
import zipfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

import divroute
from divroute.domain import Domain
from divroute.errors import DivrouteError, DivrouteWarning
from divroute.maps import SUFFIXES, read_domain
from divroute.maps.movingai import read_movingai_grid, read_movingai_map, read_scenarios
from divroute.maps.ros import read_ros_grid, read_ros_map

#: DIVROUTE_HYPOTHESIS_SCALE=20 runs 20 times the examples, freshly random (not derandomized):
#: a longer hunt on a developer's machine; CI runs the fixed, reproducible default.
SCALE = float(os.environ.get("DIVROUTE_HYPOTHESIS_SCALE", "1"))


def examples(count: int) -> int:
    return max(1, round(count * SCALE))


FUZZ = settings(max_examples=examples(150), deadline=None, derandomize=SCALE == 1, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])

_NAMES = itertools.count()


def attempt(fn, *args, **kwargs):
    """Call a reader: its result, or None when it raised a DivrouteError (documented).  Its
    DivrouteWarnings (a dropped free area, a simplification that could drop nothing) are
    documented behaviour too."""
    import warnings

    from divroute.errors import DivrouteWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DivrouteWarning)
            return fn(*args, **kwargs)
    except DivrouteError as err:
        assert str(err).strip(), f"{type(err).__name__} without a message"
        return None


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    # Module-scoped: hypothesis runs many examples per test function, each writes new files.
    return tmp_path_factory.mktemp("fuzz")


def write(folder, name, data):
    path = folder / f"{next(_NAMES)}-{name}"
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogatepass"))
    return path


# -- mutations -----------------------------------------------------------------------------

AWKWARD_NUMBERS = ["0", "-1", "1", "-0", "2", "0.5", "-0.5", "1e309", "-1e309", "nan", "inf",
                   "-inf", "1e-320", "99999999999999999999", "4294967297", "2147483648",
                   "65536", "1000000000000", "0x10", "1_0", "", " ", "1e3", "+3", "3.", ".5",
                   "１", "1" * 400]
AWKWARD_BYTES = [b"\x00", b"\xff", b"\r", b"\n", b"\t", b" ", b"\xef\xbb\xbf", b"\r\n", b"#",
                 b":", b"[", b"{", b"'", b'"', b"\\", b"&a", b"*a", b"!!python/object:os.system",
                 b"\xc3", b"\x80"]


@st.composite
def mutated(draw, base: bytes, *, max_ops: int = 4):
    """``base`` after 1..max_ops random edits of its bytes, lines or numbers."""
    data = bytearray(base)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "truncate", "number", "drop",
                                   "repeat", "swap", "line", "awkward"]))
        n = len(data)
        pos = draw(st.integers(0, max(n - 1, 0)))
        if op == "flip" and n:
            data[pos] ^= draw(st.integers(1, 255))
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=8))
        elif op == "awkward":
            data[pos:pos] = draw(st.sampled_from(AWKWARD_BYTES))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 8))]
        elif op == "truncate":
            del data[pos:]
        elif op == "number":
            spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(data))]
            if spans:
                a, b = draw(st.sampled_from(spans))
                new = draw(st.sampled_from(AWKWARD_NUMBERS) | st.integers(-10**6, 10**6).map(
                    str))
                data[a:b] = new.encode()
        else:
            lines = bytes(data).split(b"\n")
            i, j = (draw(st.integers(0, len(lines) - 1)) for _ in range(2))
            if op == "drop":
                del lines[i]
            elif op == "repeat":
                lines.insert(i, lines[j])
            elif op == "swap":
                lines[i], lines[j] = lines[j], lines[i]
            else:
                lines[i] = draw(st.binary(max_size=20))
            data = bytearray(b"\n".join(lines))
    return bytes(data)


def json_values(max_leaves=12):
    """Random JSON-like values (what yaml.safe_load and json.loads can give)."""
    scalars = (st.none() | st.booleans() | st.integers(-(10**30), 10**30)
               | st.sampled_from([10**400, -(10**400), 2**63, -(2**63) - 1])
               | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=10)
               | st.sampled_from(["Polygon", "MultiPolygon", "Feature", "FeatureCollection",
                                  "Point", "coordinates", "geometry", "features"]))
    return st.recursive(scalars, lambda kids: st.lists(kids, max_size=5)
                        | st.dictionaries(st.text(max_size=8) | st.sampled_from(
                            ["type", "coordinates", "geometry", "features", "properties"]),
                            kids, max_size=4), max_leaves=max_leaves)


# -- Moving AI .map and .scen ----------------------------------------------------------------

TERRAIN = ".@TWGSO"


@st.composite
def movingai_maps(draw):
    """A valid .map of at most 12 x 12 cells (any terrain, sometimes a trailer, CRLF ends)."""
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    rows = ["".join(draw(st.lists(st.sampled_from(TERRAIN), min_size=w, max_size=w)))
            for _ in range(h)]
    eol = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    head = ["type octile", f"height {h}", f"width {w}", "map"]
    return (eol.join(head + rows) + eol + draw(st.sampled_from(["", "trailing text\n"]))
            ).encode()


def check_map(folder, data, water="blocked"):
    path = write(folder, "m.map", data)
    grid = attempt(read_movingai_grid, path, water=water)
    if grid is not None:
        assert grid.free.shape == (grid.height, grid.width)
    dom = attempt(read_movingai_map, path, water=water)
    if dom is not None:
        assert dom.area > 0
    attempt(read_domain, path, water=water)


# (A mutated map may fall apart into free areas: the warning says which was kept.)
@pytest.mark.filterwarnings("ignore:.*kept the largest of:divroute.errors.DivrouteWarning")
@FUZZ
@given(movingai_maps().flatmap(lambda b: mutated(b)), st.sampled_from(["blocked", "passable"]))
def test_movingai_map_mutated(folder, data, water):
    check_map(folder, data, water)


@settings(FUZZ, max_examples=examples(60))
@given(st.binary(max_size=200) | st.text(max_size=200).map(lambda t: t.encode("utf-8")),
       st.booleans())
def test_movingai_map_random(folder, data, with_header):
    """Random bytes, alone or after a valid header (so they are read as the grid)."""
    check_map(folder, b"type octile\nheight 3\nwidth 3\nmap\n" + data if with_header
              else data)


@st.composite
def scenario_files(draw):
    lines = ["version " + draw(st.sampled_from(["1", "1.0"]))]
    for _ in range(draw(st.integers(0, 5))):
        w, h = draw(st.integers(1, 20)), draw(st.integers(1, 20))
        sx, gx = (draw(st.integers(0, w - 1)) for _ in range(2))
        sy, gy = (draw(st.integers(0, h - 1)) for _ in range(2))
        lines.append(f"{draw(st.integers(0, 9))}\tmaps/x.map\t{w}\t{h}\t{sx}\t{sy}\t{gx}\t{gy}"
                     f"\t{draw(st.floats(0, 50)):.8f}")
    return ("\n".join(lines) + "\n").encode()


@FUZZ
@given(scenario_files().flatmap(lambda b: mutated(b)) | st.binary(max_size=120))
def test_movingai_scen(folder, data):
    path = write(folder, "s.scen", data)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        scen = attempt(read_scenarios, path)
    # The one documented warning: text after the last scenario, naming its line.
    assert len(seen) <= 1 and all(issubclass(w.category, DivrouteWarning)
                                  and str(w.message).startswith(f"{path}:") for w in seen), seen
    for s in scen or []:
        assert 0 <= s.start[0] < s.width + 1 and 0 <= s.goal[1] < s.height + 1
        assert s.optimal >= 0 and np.isfinite(s.optimal)


# -- ROS map_server YAML + PGM / PNG ---------------------------------------------------------


@st.composite
def ros_maps(draw):
    """``(yaml bytes, image bytes, image suffix, header dict)``: a valid map of at most
    20 x 20 pixels, as 8- or 16-bit PGM or as PNG (grey, grey + alpha, RGBA or palette)."""
    h, w = draw(st.integers(1, 20)), draw(st.integers(1, 20))
    A = np.array(draw(st.lists(st.sampled_from([0, 254, 205, 100, 255]), min_size=h * w,
                               max_size=h * w)), dtype=np.uint8).reshape(h, w)
    A[1:-1, 1:-1] = np.where(A[1:-1, 1:-1] == 0, 0, 254)  # mostly free inside
    fmt = draw(st.sampled_from(["pgm", "pgm", "pgm16", "png"]))
    if fmt == "pgm":
        image = f"P5\n{w} {h}\n255\n".encode() + A.tobytes()
    elif fmt == "pgm16":
        fmt = "pgm"
        image = f"P5\n{w} {h}\n65535\n".encode() + (A.astype(">u2") * 257).tobytes()
    else:
        buf = io.BytesIO()
        Image.fromarray(A).convert(draw(st.sampled_from(["L", "LA", "RGBA", "P"]))).save(
            buf, format="PNG")
        image = buf.getvalue()
    meta = {"image": f"map.{fmt}", "resolution": draw(st.sampled_from([0.05, 1, 0.5])),
            "origin": [draw(st.floats(-10, 10)), draw(st.floats(-10, 10)),
                       draw(st.floats(-4, 4))],
            "occupied_thresh": 0.65, "free_thresh": 0.196, "negate": draw(st.integers(0, 1)),
            "mode": draw(st.sampled_from(["trinary", "scale", "raw"]))}
    return yaml.safe_dump(meta).encode(), image, fmt, meta


def check_ros(folder, header, image, fmt, *, unknown="obstacle"):
    sub = folder / f"ros{next(_NAMES)}"
    sub.mkdir()
    (sub / f"map.{fmt}").write_bytes(image)
    path = sub / "map.yaml"
    path.write_bytes(header)
    grid = attempt(read_ros_grid, path)
    if grid is not None:
        assert (grid.free ^ grid.occupied ^ grid.unknown).all()
    dom = attempt(read_ros_map, path, unknown=unknown)
    if dom is not None:
        assert dom.area > 0
    attempt(read_domain, path, unknown=unknown)


# (A mutated map may fall apart into free areas: the warning says which was kept.)
@pytest.mark.filterwarnings("ignore:.*kept the largest of:divroute.errors.DivrouteWarning")
@FUZZ
@given(ros_maps(), st.data())
def test_ros_yaml_mutated(folder, case, data):
    header, image, fmt, _ = case
    check_ros(folder, data.draw(mutated(header)), image, fmt)


# (A mutated map may fall apart into free areas: the warning says which was kept.)
@pytest.mark.filterwarnings("ignore:.*kept the largest of:divroute.errors.DivrouteWarning")
@FUZZ
@given(ros_maps(), st.data())
def test_ros_yaml_random_values(folder, case, data):
    """One or two header keys get random YAML values (or are dropped, or one is added)."""
    _, image, fmt, meta = case
    meta = dict(meta)
    for _ in range(data.draw(st.integers(1, 2))):
        key = data.draw(st.sampled_from([*meta, "extra"]))
        if data.draw(st.integers(0, 5)) == 0:
            meta.pop(key, None)
        else:
            meta[key] = data.draw(json_values(6))
    header = yaml.safe_dump(meta).encode()
    check_ros(folder, header, image, fmt, unknown=data.draw(st.sampled_from(["obstacle",
                                                                             "free"])))


# (A mutated map may fall apart into free areas: the warning says which was kept.)
@pytest.mark.filterwarnings("ignore:.*kept the largest of:divroute.errors.DivrouteWarning")
@FUZZ
@given(ros_maps(), st.data())
def test_ros_image_mutated(folder, case, data):
    header, image, fmt, _ = case
    check_ros(folder, header, data.draw(mutated(image)), fmt)


@settings(FUZZ, max_examples=examples(50))
@given(st.binary(max_size=300), st.sampled_from(["pgm", "png"]))
def test_ros_image_random(folder, image, fmt):
    header = yaml.safe_dump({"image": f"map.{fmt}", "resolution": 0.1, "origin": [0, 0, 0],
                             "occupied_thresh": 0.65, "free_thresh": 0.196, "negate": 0})
    check_ros(folder, header.encode(), image, fmt)


# -- GeoJSON and WKT -------------------------------------------------------------------------

SQUARE = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]]
HOLE = [[1.0, 1.0], [1.0, 2.0], [2.0, 2.0], [2.0, 1.0], [1.0, 1.0]]
TRI = [[5.0, 0.0], [6.0, 0.0], [5.0, 1.0], [5.0, 0.0]]
GEOJSON = [
    {"type": "Polygon", "coordinates": [SQUARE, HOLE]},
    {"type": "MultiPolygon", "coordinates": [[SQUARE, HOLE], [TRI]]},
    {"type": "Feature", "properties": {"name": "sq"},
     "geometry": {"type": "Polygon", "coordinates": [SQUARE]}},
    {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon",
                                                           "coordinates": [SQUARE, HOLE]}},
        {"type": "Feature", "properties": None, "geometry": {"type": "Point",
                                                             "coordinates": [1, 1]}}]},
]


@st.composite
def mutated_json(draw, obj, depth=0):
    """``obj`` with random subtrees replaced, dropped or duplicated."""
    if depth > 6 or draw(st.integers(0, 3)) == 0:
        return draw(json_values()) if draw(st.integers(0, 2)) == 0 else obj
    if isinstance(obj, dict):
        out = {k: draw(mutated_json(v, depth + 1)) for k, v in obj.items()}
        if out and draw(st.integers(0, 4)) == 0:
            out.pop(draw(st.sampled_from(sorted(out))))
        return out
    if isinstance(obj, list):
        out = [draw(mutated_json(v, depth + 1)) for v in obj]
        if out and draw(st.integers(0, 4)) == 0:
            k = draw(st.integers(0, len(out) - 1))
            out.insert(k, out[k]) if draw(st.booleans()) else out.pop(k)
        return out
    if isinstance(obj, float):
        return draw(st.sampled_from([obj, -obj, obj * 1e300, float("nan"), 10**400, 0, obj]))
    return obj


def check_geojson(obj, component):
    attempt(Domain.from_geojson, obj, component=component)
    try:
        text = json.dumps(obj)
    except (ValueError, TypeError, RecursionError):  # too deep for json.dumps itself
        return
    attempt(Domain.from_geojson, text, component=component)


COMPONENTS = st.sampled_from([None, "largest", (0.5, 0.5), (5.2, 0.2)])


@settings(FUZZ, max_examples=examples(200))
@given(st.sampled_from(GEOJSON).flatmap(mutated_json), COMPONENTS)
def test_geojson_mutated(obj, component):
    check_geojson(obj, component)


def nested_features(depth: int) -> dict:
    """A polygon wrapped in ``depth`` Features (not GeoJSON: a Feature holds a geometry)."""
    obj = {"type": "Polygon", "coordinates": [TRI]}
    for _ in range(depth):
        obj = {"type": "Feature", "geometry": obj}
    return obj


@FUZZ
@given(json_values(20) | st.integers(2, 1500).map(nested_features), COMPONENTS)
def test_geojson_random(obj, component):
    check_geojson(obj, component)


DEEP = st.integers(1, 200_000).map(lambda n: "[" * n + "]" * n) | st.integers(1, 200_000).map(
    lambda n: '{"type": "Polygon", "coordinates": ' + "[" * n + "0" + "]" * n + "}")


@FUZZ
@given(st.sampled_from(GEOJSON).map(lambda o: json.dumps(o).encode()).flatmap(mutated)
       | DEEP.map(str.encode), COMPONENTS)
def test_geojson_text_mutated(folder, data, component):
    text = data.decode("utf-8", "replace")
    attempt(Domain.from_geojson, text, component=component)
    attempt(read_domain, write(folder, "g.geojson", data), component=component or "largest")


WKT = [
    "POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0), (1 1, 1 2, 2 2, 2 1, 1 1))",
    "MULTIPOLYGON (((0 0, 4 0, 4 4, 0 4, 0 0)), ((5 0, 6 0, 5 1, 5 0)))",
    "POLYGON Z ((0 0 1, 4 0 1, 4 4 1, 0 4 1, 0 0 1))",
    Domain([[0, 0], [3, 0.5], [2, 2]], [[[1.4, 0.6], [1.8, 0.8], [1.6, 1.0]]]).to_wkt(),
]
WKT_WORDS = ["POLYGON", "MULTIPOLYGON", "EMPTY", "Z", "M", "ZM", "(", ")", ",", " ", "0", "1.5",
             "-1e400", "nan", "inf", "POINT", "GEOMETRYCOLLECTION", "LINESTRING", "LINEARRING",
             "SRID=4326;", "\x00"]


@settings(FUZZ, max_examples=examples(200))
@given(st.sampled_from(WKT).map(str.encode).flatmap(mutated), COMPONENTS)
def test_wkt_mutated(folder, data, component):
    attempt(Domain.from_wkt, data.decode("utf-8", "replace"), component=component)
    attempt(read_domain, write(folder, "w.wkt", data), component=component or "largest")


@FUZZ
@given(st.text(max_size=80) | st.lists(st.sampled_from(WKT_WORDS), max_size=30).map("".join),
       COMPONENTS)
def test_wkt_random(text, component):
    attempt(Domain.from_wkt, text, component=component)


# -- read_domain on any file -----------------------------------------------------------------


@settings(FUZZ, max_examples=examples(200))
@given(st.sampled_from([*SUFFIXES, ".txt", "", ".MAP", ".Yaml", ".npz"]),
       st.binary(max_size=200) | st.text(max_size=200).map(str.encode)
       | st.sampled_from(["POLYGON ((0 0, 1 0, 0 1, 0 0))", "type octile\nheight 1\nwidth 1"
                          "\nmap\n.\n", '{"type": "Polygon", "coordinates": [[[0, 0], [1, 0],'
                          ' [0, 1]]]}', "image: x.pgm\nresolution: 1\norigin: [0, 0, 0]\n"
                          "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n"]).map(
                              str.encode),
       st.sampled_from([0.0, 0.1]), st.sampled_from([None, 0.0, 0.5]))
def test_read_domain_random_files(folder, suffix, data, inflate, simplify):
    path = write(folder, f"f{suffix}", data)
    if suffix.lower() == ".map":
        inflate = 0.0  # documented ParameterError otherwise
    attempt(read_domain, path, inflate=inflate, simplify=simplify)


def test_read_domain_missing_and_directory(folder):
    for suffix in SUFFIXES:
        assert attempt(read_domain, folder / f"missing{suffix}") is None
        d = folder / f"dir{suffix}"
        d.mkdir()
        assert attempt(read_domain, d) is None


# -- divroute.load on damaged model files ----------------------------------------------------


@pytest.fixture(scope="module")
def model_bytes(tmp_path_factory):
    """A small model with a routing graph, as bytes."""
    path = tmp_path_factory.mktemp("model") / "small.npz"
    divroute.build("holes3", vertices=300, coords=6, sites=12).save(path)
    return path.read_bytes()


def _members(data):
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _zip(members):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, raw in members.items():
            zf.writestr(name, raw)
    return buf.getvalue()


def check_load(folder, data):
    planner = attempt(divroute.load, write(folder, "model.npz", data))
    if planner is not None:
        assert planner.coordinates.shape[0] == planner.n_vertices


@settings(FUZZ, max_examples=examples(150))
@given(st.data())
def test_load_mutated_bytes(folder, model_bytes, data):
    check_load(folder, data.draw(mutated(model_bytes, max_ops=3)))


@settings(FUZZ, max_examples=examples(150))
@given(st.data())
def test_load_mutated_members(folder, model_bytes, data):
    """Valid archives (CRC and all) whose members are damaged, replaced or dropped, so the
    damage reaches the arrays and the header rather than stopping at the zip layer."""
    members = _members(model_bytes)
    for _ in range(data.draw(st.integers(1, 3))):
        name = data.draw(st.sampled_from(sorted(members)))
        how = data.draw(st.sampled_from(["bytes", "array", "drop", "header", "values"]))
        raw = members[name]
        if how == "bytes":
            members[name] = data.draw(mutated(raw, max_ops=2))
        elif how == "drop":
            del members[name]
        elif how == "array" or (how == "values" and name == "__header__.npy"):
            shape = data.draw(st.lists(st.integers(0, 4), max_size=3))
            dtype = data.draw(st.sampled_from(["f8", "i8", "f4", "u1", "bool", "c16", "U3",
                                               "i2"]))
            buf = io.BytesIO()
            np.save(buf, np.ones(shape, dtype=dtype), allow_pickle=False)
            members[name] = buf.getvalue()
        elif how == "values":
            try:
                A = np.load(io.BytesIO(raw), allow_pickle=False)
            except Exception:  # damaged by an earlier edit: nothing to change
                continue
            if A.size and A.dtype.kind in "fiu":
                A = A.copy()
                flat = A.reshape(-1)
                k = data.draw(st.integers(0, flat.size - 1))
                if A.dtype.kind == "f":
                    bad = [np.nan, np.inf, -1.0, float(np.finfo(A.dtype).max), 0.0]
                else:
                    info = np.iinfo(A.dtype)
                    bad = [int(info.min), -1 if info.min < 0 else 0, 0, int(info.max)]
                flat[k] = data.draw(st.sampled_from(bad))
                buf = io.BytesIO()
                np.save(buf, A, allow_pickle=False)
                members[name] = buf.getvalue()
        elif "__header__.npy" in members:
            try:
                header = json.loads(str(np.load(io.BytesIO(members["__header__.npy"]),
                                                allow_pickle=False)[()]))
            except Exception:  # damaged by an earlier edit: nothing to change
                continue
            if isinstance(header, dict) and header:
                path = [data.draw(st.sampled_from([*sorted(header), "timings"]))]
                inner = header.get(path[0])
                if isinstance(inner, dict) and inner and data.draw(st.booleans()):
                    path.append(data.draw(st.sampled_from(sorted(inner))))
                target = header if len(path) == 1 else header[path[0]]
                target[path[-1]] = data.draw(json_values(6))
            buf = io.BytesIO()
            np.save(buf, np.array(json.dumps(header)), allow_pickle=False)
            members["__header__.npy"] = buf.getvalue()
    check_load(folder, _zip(members))


# -- regressions: shrunk inputs the fuzzers found ----------------------------------------------


@pytest.mark.parametrize("width", [10**12, 10**20])
def test_movingai_huge_width_is_an_invalid_domain(folder, width):
    """The grid was allocated from the header's size before the rows were checked: a width
    of 1e12 raised MemoryError, 1e20 numpy's ValueError."""
    path = write(folder, "wide.map", f"type octile\nheight 1\nwidth {width}\nmap\n..\n")
    with pytest.raises(divroute.InvalidDomainError, match="grid row 0 has 2 characters"):
        read_movingai_grid(path)


@pytest.mark.parametrize("field", [0, 2, 4])
def test_movingai_scen_int_beyond_float_range_is_an_invalid_domain(folder, field):
    """A 400-digit integer field: math.isfinite(int) raised OverflowError (and a start x
    below an equally huge width would have overflowed as the cell centre x + 0.5)."""
    fields = ["0", "maps/x.map", "1", "1", "0", "0", "0", "0", "0.0"]
    fields[field] = "1" * 400
    if field == 4:
        fields[2] = "1" * 401
    path = write(folder, "huge.scen", "version 1\n" + "\t".join(fields) + "\n")
    with pytest.raises(divroute.InvalidDomainError, match="below 2\\*\\*53"):
        read_scenarios(path)


@pytest.mark.parametrize("text", ["[" * 100_000, '{"type": "Polygon", "coordinates": '
                                  + "[" * 100_000 + "]" * 100_000 + "}"])
def test_geojson_nested_too_deeply_is_an_invalid_domain(folder, text):
    """json.loads raised RecursionError on 100,000 nested brackets."""
    with pytest.raises(divroute.InvalidDomainError, match="nested too deeply"):
        Domain.from_geojson(text)
    with pytest.raises(divroute.InvalidDomainError, match="nested too deeply"):
        read_domain(write(folder, "deep.geojson", text))


def test_geojson_features_nested_without_bound_are_an_invalid_domain():
    """A Feature whose geometry was a Feature was read recursively: 3,000 of them raised
    RecursionError."""
    with pytest.raises(divroute.InvalidDomainError, match="geometry is a Feature"):
        Domain.from_geojson(nested_features(3000))
    with pytest.raises(divroute.InvalidDomainError, match="geometry is a Feature"):
        Domain.from_geojson(nested_features(2))
    assert Domain.from_geojson(nested_features(1)).area == pytest.approx(0.5)


@pytest.mark.parametrize("obj", [
    {"type": "Polygon", "coordinates": [SQUARE, [*HOLE[:4], [1.0, 10**400]]]},
    {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [0, 10**400]]]},
])
def test_geojson_int_beyond_float_range_is_an_invalid_domain(obj):
    """An integer coordinate beyond float range (JSON allows it) raised OverflowError."""
    with pytest.raises(divroute.InvalidDomainError, match="int too large"):
        Domain.from_geojson(obj)
    with pytest.raises(divroute.InvalidDomainError):
        Domain.from_geojson(json.dumps(obj))


def _npy(array=None, *, header=None, body=b""):
    """An .npy member: of ``array``, or a hand-written (possibly broken) header."""
    if header is None:
        buf = io.BytesIO()
        np.save(buf, array, allow_pickle=False)
        return buf.getvalue()
    header = header.ljust(118) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + body


def _model_with(folder, model_bytes, **members):
    """The model file with some members replaced (``name=bytes``) or dropped (``name=None``)."""
    m = _members(model_bytes)
    for name, raw in members.items():
        if raw is None:
            m.pop(f"{name}.npy")
        else:
            m[f"{name}.npy"] = raw
    return write(folder, "model.npz", _zip(m))


@pytest.mark.parametrize("members", [
    {"coordinates": b"not an npy member"},           # numpy hands such a member back as bytes
    {"loop_vertices": b"\x00" * 7},                  # ... and bytes.astype: AttributeError
    {"vertices": _npy(np.ones((3, 2), complex))},     # ComplexWarning, imaginary parts lost
    {"partition_loop": _npy(np.array(["a", "b"]))},  # strings where ints belong
    {"graph_coords": _npy(np.zeros((12, 6), np.float32))},  # 0/0: RuntimeWarning
    {"graph_coords": _npy(np.full((12, 6), np.nan, np.float32))},  # was loaded: NaN distances
])
def test_load_damaged_members_is_a_model_file_error(folder, model_bytes, members):
    with pytest.raises(divroute.ModelFileError, match="corrupt"):
        divroute.load(_model_with(folder, model_bytes, **members))


@pytest.mark.parametrize("key, value", [
    ("params", None),                          # dict(None) in Planner: TypeError
    ("params", "ab"),                          # ValueError
    ("timings", 5),                            # TypeError
    ("graph", []),                             # [].get: AttributeError
    ("params", {"divergence": "nope"}),        # a ParameterError, not a ModelFileError
    ("mesh_info", {"sharp_corners": 10**30}),  # OverflowError
    ("mesh_info", {"sharp_corners": float("nan")}),  # RuntimeWarning: invalid cast
    ("mesh_info", {"sharp_corners": [10**30]}),
])
def test_load_damaged_header_is_a_model_file_error(folder, model_bytes, key, value):
    members = _members(model_bytes)
    header = json.loads(str(np.load(io.BytesIO(members["__header__.npy"]))[()]))
    if isinstance(value, dict):
        header[key].update(value)
    else:
        header[key] = value
    path = _model_with(folder, model_bytes, __header__=_npy(np.array(json.dumps(header))))
    with pytest.raises(divroute.ModelFileError, match="corrupt model"):
        divroute.load(path)


# Escapes from divroute.modelfile.load_npz that the fuzzers found (fixed there, in aa4058a).


@pytest.mark.parametrize("members", [
    # numpy handed a member without the .npy magic back as bytes: bytes[()], TypeError
    {"__header__": b"garbage"},
    # an unterminated header dict sent numpy to its Python 2 fallback: tokenize.TokenError
    {"vertices": _npy(header=b"{'descr': '<f8', 'fortran_order': False, 'shape': (3,")},
    # a Python 2 style header ("3L") loaded with numpy's UserWarning
    {"vertices": _npy(header=b"{'descr': '<f8', 'fortran_order': False, 'shape': (3L, 2L), }",
                      body=bytes(48))},
    # a header claiming 2**40 float64 values: numpy allocated 8 TiB up front, MemoryError
    {"vertices": _npy(header=b"{'descr': '<f8', 'fortran_order': False, "
                             b"'shape': (1099511627776,), }")},
])
def test_load_damaged_npy_member_is_a_model_file_error(folder, model_bytes, members):
    with pytest.raises(divroute.ModelFileError):
        divroute.load(_model_with(folder, model_bytes, **members))
