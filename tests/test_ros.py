"""ROS map_server maps: header and pixel rules, world coordinates, options and every error."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import yaml
from PIL import Image

import divroute
from divroute.errors import DivrouteWarning, InvalidDomainError, ModelFileError, ParameterError
from divroute.maps.ros import RosGrid, classify_pixels, read_ros_grid, read_ros_map

OCC, FREE, UNK = 0, 254, 205  # map_saver's black, white and grey
RES = 0.05
ORIGIN = (-2.0, -1.5, 0.0)
H, W = 40, 60  # the room image: 2 m x 3 m
PILLAR = (8, 14, 10, 16)  # rows 8..13, columns 10..15: upper left, so a y flip would show


def write_pgm(path, A):
    h, w = A.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + np.ascontiguousarray(A, np.uint8).tobytes())


def write_map(tmp_path, A, *, fmt="pgm", stem="map", header=None, **keys):
    """Write the image and its YAML; ``keys`` override (None drops) the default header."""
    image = tmp_path / f"{stem}.{fmt}"
    if fmt == "pgm":
        write_pgm(image, A)
    else:
        Image.fromarray(A).save(image)
    meta = {"image": image.name, "resolution": RES, "origin": list(ORIGIN),
            "occupied_thresh": 0.65, "free_thresh": 0.196, "negate": 0}  # fmt: skip
    meta.update(keys)
    meta = {k: v for k, v in meta.items() if v is not None}
    path = tmp_path / f"{stem}.yaml"
    path.write_text(header if header is not None else yaml.safe_dump(meta))
    return path


def room(*, pillar=PILLAR, h=H, w=W, wall=2):
    A = np.full((h, w), OCC, dtype=np.uint8)
    A[wall:-wall, wall:-wall] = FREE
    if pillar is not None:
        r0, r1, c0, c1 = pillar
        A[r0:r1, c0:c1] = OCC
    return A


def centre(r, c, *, h=H, res=RES, origin=ORIGIN):
    """World centre of image pixel (r, c) with yaw 0."""
    return (origin[0] + (c + 0.5) * res, origin[1] + (h - r - 0.5) * res)


ROOM_AREA = ((H - 4) * (W - 4) - 36) * RES**2  # 2 px walls, a 6 x 6 px pillar
PILLAR_AT = centre(10.5, 12.5)
MIRROR_AT = centre(H - 1 - 10.5, 12.5)  # where the pillar would be if rows were not flipped


# --- pixel rules ----------------------------------------------------------------------


def test_trinary_defaults_match_map_saver_values():
    x = np.array([[0, 89, 90, 204, 205, 206, 254, 255]], dtype=np.uint8)
    free, occupied, unknown = classify_pixels(x)
    # p = (255 - x) / 255: 89 -> 0.651 > 0.65; 90 -> 0.647; 205 -> 0.19608 > 0.196
    assert occupied.tolist() == [[True, True, False, False, False, False, False, False]]
    assert free.tolist() == [[False, False, False, False, False, True, True, True]]
    assert unknown.tolist() == [[False, False, True, True, True, False, False, False]]


def test_threshold_ties_follow_the_wiki_formula():
    # free_thresh 0.2 and x = 204 give p = 51 / 255 = 0.2 exactly: not below, so unknown
    x = np.array([[204, 205]], dtype=np.uint8)
    free, _, unknown = classify_pixels(x, free_thresh=0.2)
    assert unknown.tolist() == [[True, False]] and free.tolist() == [[False, True]]


def test_negate_swaps_black_and_white():
    x = np.array([[0, 254, 100, 205]], dtype=np.uint8)
    free, occupied, unknown = classify_pixels(x, negate=True)  # p = x / 255
    assert free.tolist() == [[True, False, False, False]]
    assert occupied.tolist() == [[False, True, False, True]]  # 205: p = 0.80
    assert unknown.tolist() == [[False, False, True, False]]


def test_rgb_is_the_channel_mean():
    # (255, 255, 0) has mean 170 -> p = 0.333: unknown; (30, 0, 0) mean 10 -> occupied
    x = np.array([[[255, 255, 0], [30, 0, 0], [250, 254, 255]]], dtype=np.uint8)
    free, occupied, unknown = classify_pixels(x)
    assert unknown[0].tolist() == [True, False, False]
    assert occupied[0].tolist() == [False, True, False]
    assert free[0].tolist() == [False, False, True]


def test_alpha_in_trinary_is_averaged_in_and_in_scale_means_unknown():
    rgba = np.array([[[0, 0, 0, 0],            # transparent black
                      [255, 255, 255, 128],    # half-transparent white
                      [255, 255, 255, 255],    # opaque white
                      [0, 0, 0, 255],          # opaque black
                      [255, 255, 255, 0],      # transparent white
                      [60, 60, 60, 255]]],     # opaque dark grey
                    dtype=np.uint8)  # fmt: skip
    free, occupied, unknown = classify_pixels(rgba, mode="trinary")
    # trinary: x = (r + g + b + a) / 4 -> 0, 223.25, 255, 63.75, 191.25, 108.75
    assert occupied[0].tolist() == [True, False, False, True, False, False]
    assert free[0].tolist() == [False, True, True, False, False, False]
    assert unknown[0].tolist() == [False, False, False, False, True, True]
    free, occupied, unknown = classify_pixels(rgba, mode="scale")
    # scale: x = (r + g + b) / 3, any transparency is unknown; 60 -> p = 0.765
    assert unknown[0].tolist() == [True, True, False, False, True, False]
    assert free[0].tolist() == [False, False, True, False, False, False]
    assert occupied[0].tolist() == [False, False, False, True, False, True]


def test_grey_alpha_behaves_as_rgba():
    la = np.array([[[200, 0], [200, 255]]], dtype=np.uint8)
    rgba = np.array([[[200, 200, 200, 0], [200, 200, 200, 255]]], dtype=np.uint8)
    for mode in ("trinary", "scale", "raw"):
        for a, b in zip(classify_pixels(la, mode=mode), classify_pixels(rgba, mode=mode)):
            assert a.tolist() == b.tolist()


def test_scale_grades_between_thresholds_are_unknown():
    x = np.array([[128, 0, 254]], dtype=np.uint8)
    free, occupied, unknown = classify_pixels(x, mode="scale")
    assert unknown.tolist() == [[True, False, False]]
    assert occupied.tolist() == [[False, True, False]] and free.tolist() == [[False, False, True]]


def test_raw_values_are_percent_and_ignore_negate():
    x = np.array([[0, 19, 20, 65, 66, 100, 101, 254, 255]], dtype=np.uint8)
    for negate in (False, True):
        free, occupied, unknown = classify_pixels(x, mode="raw", negate=negate)
        assert free.tolist() == [[True, True] + [False] * 7]
        assert occupied.tolist() == [[False] * 4 + [True, True] + [False] * 3]
        assert unknown.tolist() == [[False, False, True, True, False, False, True, True, True]]


def test_sixteen_bit_scales_to_eight():
    x8 = np.arange(256, dtype=np.uint8).reshape(16, 16)
    x16 = x8.astype(np.uint16) * 257
    for mode in ("trinary", "raw"):
        for a, b in zip(classify_pixels(x8, mode=mode), classify_pixels(x16, mode=mode)):
            assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pixels": np.zeros((2, 2), np.float32)}, "uint8 or uint16"),
        ({"pixels": np.zeros((2, 2, 5), np.uint8)}, r"\(2, 2, 5\)"),
        ({"mode": "fancy"}, "fancy"),
        ({"occupied_thresh": 0.1}, r"free_thresh \(0.196\).*occupied_thresh \(0.1\)"),
        ({"free_thresh": -0.5}, "-0.5"),
        ({"occupied_thresh": True}, "occupied_thresh"),
        ({"negate": 1}, "negate must be a bool, got 1"),
    ],
)
def test_classify_pixels_rejects_bad_input(kwargs, match):
    pixels = kwargs.pop("pixels", np.zeros((2, 2), np.uint8))
    with pytest.raises(ParameterError, match=match):
        classify_pixels(pixels, **kwargs)


# --- the grid ----------------------------------------------------------------------------


def test_read_ros_grid_pgm(tmp_path):
    A = np.array([[0, 205, 254], [254, 254, 80]], dtype=np.uint8)  # 80: p = 0.686
    grid = read_ros_grid(write_map(tmp_path, A, mode="trinary"))
    assert isinstance(grid, RosGrid) and grid.shape == (2, 3)
    assert grid.free.tolist() == [[False, False, True], [True, True, False]]
    assert grid.occupied.tolist() == [[True, False, False], [False, False, True]]
    assert grid.unknown.tolist() == [[False, True, False], [False, False, False]]
    assert grid.resolution == RES and grid.origin == ORIGIN
    assert grid.image == tmp_path / "map.pgm"
    assert (grid.mode, grid.negate, grid.occupied_thresh, grid.free_thresh) == (
        "trinary", False, 0.65, 0.196)  # fmt: skip
    assert not grid.free.flags.writeable
    assert "shape=(2, 3)" in repr(grid)


def test_ascii_pgm_and_png_read_alike(tmp_path):
    A = np.array([[0, 205], [254, 254]], dtype=np.uint8)
    (tmp_path / "a.pgm").write_text("P2\n2 2\n255\n0 205\n254 254\n")
    ascii_map = write_map(tmp_path, A, stem="b", image="a.pgm")
    png_map = write_map(tmp_path, A, fmt="png", stem="c")
    g1, g2 = read_ros_grid(ascii_map), read_ros_grid(png_map)
    for k in ("free", "occupied", "unknown"):
        assert np.array_equal(getattr(g1, k), getattr(g2, k))


def test_image_path_relative_to_yaml_folder_or_absolute(tmp_path, monkeypatch):
    sub = tmp_path / "maps"
    (sub / "img").mkdir(parents=True)
    write_pgm(sub / "img" / "room.pgm", room())
    rel = write_map(sub, room(), stem="rel", image="img/room.pgm")
    absolute = write_map(tmp_path, room(), stem="abs", image=str(sub / "img" / "room.pgm"))
    monkeypatch.chdir(tmp_path)  # a relative image must not be looked up in the cwd
    assert read_ros_grid("maps/rel.yaml").image.resolve() == sub / "img" / "room.pgm"
    assert read_ros_grid(absolute).image == sub / "img" / "room.pgm"
    assert read_ros_map(rel).area == pytest.approx(read_ros_map(absolute).area)


def test_header_values_as_yaml_cpp_reads_them(tmp_path):
    A = room()
    write_pgm(tmp_path / "map.pgm", A)
    text = ("image: map.pgm\nresolution: 5e-2\norigin: [-2, '-1.5', 0]\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: false\nmode: Trinary\n"
            "extra_key: ignored\n")  # fmt: skip
    grid = read_ros_grid(write_map(tmp_path, A, header=text))
    assert grid.resolution == 0.05 and grid.origin == ORIGIN
    assert grid.mode == "trinary" and grid.negate is False


# --- the domain ----------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_room_with_pillar(tmp_path, fmt):
    dom = read_ros_map(write_map(tmp_path, room(), fmt=fmt, stem="lab"))
    assert dom.name == "lab"
    assert dom.n_holes == 1
    assert dom.area == pytest.approx(ROOM_AREA, rel=1e-12)
    # free cells: columns 2..57, rows 2..37 -> x in [-1.9, 0.9], y in [-1.4, 0.4]
    assert dom.bounds == pytest.approx((-1.9, -1.4, 0.9, 0.4), abs=1e-9)
    assert not dom.contains(PILLAR_AT)
    assert dom.contains(MIRROR_AT)
    assert dom.contains(centre(30, 45))
    assert not dom.contains((-1.95, 0.0))  # in the wall
    hole = np.asarray(dom.holes[0])
    assert hole.min(axis=0) == pytest.approx((-1.5, -0.2), abs=1e-9)
    assert hole.max(axis=0) == pytest.approx((-1.2, 0.1), abs=1e-9)


def test_exact_outline_without_simplification(tmp_path):
    # a diagonal wall: staircase outline exactly with simplify=0, fewer vertices by default
    A = room(pillar=None)
    for k in range(20):
        A[10 + k, 20 + k: 24 + k] = OCC
    path = write_map(tmp_path, A)
    exact = read_ros_map(path, simplify=0)
    free_cells = int((A == FREE).sum())
    assert exact.area == pytest.approx(free_cells * RES**2, rel=1e-12)
    simple = read_ros_map(path)
    count = lambda d: sum(len(L) for L in d.loops)  # noqa: E731
    assert count(simple) < count(exact) / 4
    # Douglas-Peucker within one cell, shrinking only (divroute.simplify): the free space
    # stays within the free cells, and each of the wall's 2 x 20 steps loses at most half a
    # cell (the triangle beside its corner).
    assert exact.to_shapely().buffer(1e-9).covers(simple.to_shapely())
    assert exact.area - 2 * 20 * 0.5 * RES**2 * (1 + 1e-9) <= simple.area < exact.area


def test_read_domain_dispatches_yaml_here(tmp_path):
    from divroute.maps import read_domain

    path = write_map(tmp_path, room())
    assert read_domain(path, inflate=0.05) == read_ros_map(path, inflate=0.05)


def test_name_override(tmp_path):
    assert read_ros_map(write_map(tmp_path, room()), name="lab 2").name == "lab 2"


def test_negate_reads_the_inverted_image_alike(tmp_path):
    plain = read_ros_map(write_map(tmp_path, room(), stem="plain"))
    inverted = read_ros_map(write_map(tmp_path, 255 - room(), stem="inv", negate=1))
    assert inverted == plain
    assert read_ros_map(write_map(tmp_path, 255 - room(), stem="inv2", negate=True)) == plain
    # without negate, the inverted image's "free" is the walls
    walls = read_ros_map(write_map(tmp_path, 255 - room(), stem="walls"), component="largest")
    assert walls.area < plain.area / 2


def test_trinary_vs_scale_on_a_transparent_pillar(tmp_path):
    A = np.zeros((H, W, 4), dtype=np.uint8)
    A[..., 3] = 255
    A[2:-2, 2:-2, :3] = 255
    r0, r1, c0, c1 = PILLAR
    A[r0:r1, c0:c1] = 0  # transparent black
    tri = read_ros_map(write_map(tmp_path, A, fmt="png", stem="t"))
    assert tri.n_holes == 1 and not tri.contains(PILLAR_AT)
    scale = write_map(tmp_path, A, fmt="png", stem="s", mode="scale")
    assert read_ros_map(scale).n_holes == 1  # unknown -> obstacle
    opened = read_ros_map(scale, unknown="free")
    assert opened.n_holes == 0 and opened.contains(PILLAR_AT)
    assert opened.area == pytest.approx(ROOM_AREA + 36 * RES**2, rel=1e-12)


def test_unknown_region_as_obstacle_or_free(tmp_path):
    A = room()
    A[25:33, 35:45] = UNK  # an unseen 8 x 10 px patch in the room
    path = write_map(tmp_path, A)
    blocked = read_ros_map(path)
    opened = read_ros_map(path, unknown="free")
    assert blocked.n_holes == 2 and opened.n_holes == 1
    assert opened.area - blocked.area == pytest.approx(80 * RES**2, rel=1e-12)
    assert not blocked.contains(centre(29, 40)) and opened.contains(centre(29, 40))


def test_unknown_outside_the_walls_stays_out(tmp_path):
    # map_saver's grey border around a room: a component of its own with unknown="free"
    A = np.full((H + 10, W + 10), UNK, dtype=np.uint8)
    A[5:-5, 5:-5] = room()
    path = write_map(tmp_path, A)
    assert read_ros_map(path).area == pytest.approx(ROOM_AREA, rel=1e-12)
    with pytest.warns(DivrouteWarning, match="kept the largest of 2 separate free areas"):
        assert read_ros_map(path, unknown="free").area == pytest.approx(ROOM_AREA, rel=1e-12)
    border = read_ros_map(path, unknown="free", component=centre(2, 2, h=H + 10))
    assert border.n_holes == 1
    assert border.area == pytest.approx((A == UNK).sum() * RES**2, rel=1e-12)


def test_inflate_shrinks_by_perimeter_times_radius(tmp_path):
    path = write_map(tmp_path, room())
    base = read_ros_map(path, simplify=0)
    R = 0.1
    grown = read_ros_map(path, simplify=0, inflate=R)
    # mitred offsets of rectangles: the area drops by exactly perimeter * R
    assert grown.area == pytest.approx(base.area - base.perimeter * R, rel=1e-12)
    assert grown.n_holes == 1
    assert grown.bounds == pytest.approx((-1.8, -1.3, 0.8, 0.3), abs=1e-9)
    assert base.contains(centre(10.5, 9)) and not grown.contains(centre(10.5, 9))


def test_inflate_too_much_leaves_no_free_space(tmp_path):
    with pytest.raises(InvalidDomainError, match=r"map\.yaml.*no free space.*inflat"):
        read_ros_map(write_map(tmp_path, room()), inflate=1.5)


def test_specks_are_dropped_big_obstacles_kept(tmp_path):
    A = room(pillar=None)
    for r, c in [(5, 5), (5, 40), (30, 8), (33, 50)]:
        A[r, c] = OCC  # single-pixel specks
    A[20, 30:32] = OCC  # a 2-pixel speck
    A[25:28, 20:23] = OCC  # a 3 x 3 obstacle: 9 cells > 4
    A[8:14, 45:51] = OCC  # a 6 x 6 pillar
    path = write_map(tmp_path, A)
    dom = read_ros_map(path)
    assert dom.n_holes == 2
    assert dom.contains(centre(5, 5)) and not dom.contains(centre(26, 21))
    assert read_ros_map(path, min_hole_area=0, simplify=0).n_holes == 7
    assert read_ros_map(path, min_hole_area=10 * RES**2).n_holes == 1


def test_two_by_two_obstacles_are_kept_wherever_they_lie(tmp_path):
    # 4 cells is the default threshold; float rounding must not decide which survive
    A = room(pillar=None)
    spots = [(r, c) for r in range(4, 34, 6) for c in range(4, 54, 6)]
    for r, c in spots:
        A[r: r + 2, c: c + 2] = OCC
    A[36, 10:13] = OCC  # a 3-pixel speck (row 36: inside, clear of the wall at 38)
    assert read_ros_map(write_map(tmp_path, A)).n_holes == len(spots)


def test_component_largest_or_by_point(tmp_path):
    A = room(pillar=None)
    A[:, 38:40] = OCC  # a full wall: left room 36 x 36 px, right room 36 x 18 px
    path = write_map(tmp_path, A)
    with pytest.warns(DivrouteWarning, match="kept the largest of 2 separate free areas"):
        largest = read_ros_map(path)
    assert largest.area == pytest.approx(36 * 36 * RES**2, rel=1e-12)
    right = read_ros_map(path, component=centre(20, 48))
    assert right.area == pytest.approx(36 * 18 * RES**2, rel=1e-12)
    assert right.contains(centre(20, 48)) and not right.contains(centre(20, 10))
    with pytest.raises(InvalidDomainError, match=r"map\.yaml.*no free component"):
        read_ros_map(path, component=centre(20, 38.5))  # in the wall between


def test_yaw_rotates_about_the_origin(tmp_path):
    yaw = math.pi / 2
    x0, y0, _ = ORIGIN
    dom = read_ros_map(write_map(tmp_path, room(), origin=[x0, y0, yaw]))

    def rot(p):
        u, v = p[0] - x0, p[1] - y0
        return (x0 - v, y0 + u)

    # unrotated: x - x0 in [0.1, 2.9], y - y0 in [0.1, 1.9]; a quarter turn maps (u, v) to (-v, u)
    assert dom.bounds == pytest.approx((x0 - 1.9, y0 + 0.1, x0 - 0.1, y0 + 2.9), abs=1e-9)
    assert dom.n_holes == 1 and dom.area == pytest.approx(ROOM_AREA, rel=1e-12)
    assert not dom.contains(rot(PILLAR_AT)) and dom.contains(rot(MIRROR_AT))


def warehouse(n=9, *, pillar=3, aisle=4, margin=4):
    side = 2 + 2 * margin + n * pillar + (n - 1) * aisle
    A = np.full((side, side), OCC, dtype=np.uint8)
    A[1:-1, 1:-1] = FREE
    for i in range(n):
        for j in range(n):
            r = 1 + margin + i * (pillar + aisle)
            c = 1 + margin + j * (pillar + aisle)
            A[r: r + pillar, c: c + pillar] = OCC
    return A


def test_warehouse_with_81_pillars(tmp_path):
    A = warehouse()
    dom = read_ros_map(write_map(tmp_path, A, resolution=0.1, origin=[0, 0, 0]))
    assert dom.n_holes == 81
    assert dom.area == pytest.approx((A == FREE).sum() * 0.01, rel=1e-12)


def test_warehouse_builds_a_planner(tmp_path):
    dom = read_ros_map(write_map(tmp_path, warehouse(), resolution=0.1, origin=[0, 0, 0]))
    planner = divroute.build(dom, vertices=8000)
    assert planner.domain.n_holes >= 80


# --- errors ------------------------------------------------------------------------------


def test_missing_yaml(tmp_path):
    with pytest.raises(ModelFileError, match=r"nope\.yaml.*not found"):
        read_ros_map(tmp_path / "nope.yaml")


def test_yaml_is_a_directory(tmp_path):
    (tmp_path / "d.yaml").mkdir()
    with pytest.raises(ModelFileError, match=r"d\.yaml.*not a regular file"):
        read_ros_grid(tmp_path / "d.yaml")


@pytest.mark.parametrize(
    "text, match",
    [
        ("image: [map.pgm\n", r"not valid YAML at line \d+, column \d+"),
        ("", "empty"),
        ("- image\n- resolution\n", "expected a YAML mapping.*got a list"),
        ("when: 2020-13-01\n", "cannot read the YAML"),
        ("\xff\xfe\x00garbage", "YAML"),
    ],
)
def test_yaml_content_errors(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_bytes(text.encode("latin-1"))
    with pytest.raises(InvalidDomainError, match=match) as info:
        read_ros_grid(path)
    assert str(info.value).startswith(str(path))


def test_passing_the_image_hints_at_the_yaml(tmp_path):
    write_pgm(tmp_path / "map.pgm", room())
    with pytest.raises(InvalidDomainError, match=r"map\.pgm.*not its image"):
        read_ros_map(tmp_path / "map.pgm")


@pytest.mark.parametrize("key", ["image", "resolution", "origin", "occupied_thresh",
                                 "free_thresh", "negate"])  # fmt: skip
def test_missing_key(tmp_path, key):
    path = write_map(tmp_path, room(), **{key: None})
    with pytest.raises(InvalidDomainError, match=f"map.yaml: missing required key {key}"):
        read_ros_grid(path)


@pytest.mark.parametrize(
    "keys, match",
    [
        ({"image": 5}, "image must be a non-empty file name, got 5"),
        ({"image": ""}, "image must be a non-empty file name"),
        ({"resolution": "fine"}, "resolution must be a number, got 'fine'"),
        ({"resolution": 0}, "resolution must be > 0.*got 0"),
        ({"resolution": -0.05}, "resolution must be > 0.*got -0.05"),
        ({"resolution": float("nan")}, "resolution must be finite"),
        ({"origin": [1.0, 2.0]}, r"origin must be 3 finite numbers.*\[1.0, 2.0\]"),
        ({"origin": "0 0 0"}, "origin must be 3 finite numbers"),
        ({"origin": [0, "x", 0]}, "origin must be 3 finite numbers"),
        ({"occupied_thresh": 1.5}, r"occupied_thresh must be a number in \[0, 1\], got 1.5"),
        ({"free_thresh": -0.1}, r"free_thresh must be a number in \[0, 1\], got -0.1"),
        ({"free_thresh": 0.7}, r"free_thresh \(0.7\) must be smaller than occupied_thresh "
                               r"\(0.65\)"),
        ({"free_thresh": 0.65}, r"free_thresh \(0.65\) must be smaller"),
        ({"occupied_thresh": [0.65]}, "occupied_thresh must be a number"),
        ({"negate": 2}, "negate must be 0, 1, false or true, got 2"),
        ({"negate": "no way"}, "negate must be"),
        ({"mode": "fancy"}, "mode must be one of trinary, scale, raw, got 'fancy'"),
        ({"mode": 3}, "mode must be one of"),
    ],
)
def test_bad_header_values(tmp_path, keys, match):
    path = write_map(tmp_path, room(), **keys)
    with pytest.raises(InvalidDomainError, match=match) as info:
        read_ros_map(path)
    assert str(info.value).startswith(str(path))


def test_missing_image(tmp_path):
    path = write_map(tmp_path, room(), image="elsewhere/gone.pgm")
    with pytest.raises(ModelFileError, match=r"map\.yaml: map image .*elsewhere.gone\.pgm "
                                             r"not found"):  # fmt: skip
        read_ros_map(path)


def test_image_is_a_directory(tmp_path):
    (tmp_path / "img.png").mkdir()
    with pytest.raises(ModelFileError, match=r"img\.png is not a regular file"):
        read_ros_map(write_map(tmp_path, room(), image="img.png"))


@pytest.mark.parametrize(
    "data",
    [
        b"this is not an image at all",
        b"P5\n10 10\n255\n" + bytes(5),  # truncated
        b"P5\n10 ten\n255\n" + bytes(100),  # garbled header
        b"\x89PNG\r\n\x1a\n" + bytes(40),  # a PNG signature and nothing valid
    ],
)
def test_corrupt_image(tmp_path, data):
    path = write_map(tmp_path, room(), image="broken.pgm")
    (tmp_path / "broken.pgm").write_bytes(data)
    with pytest.raises(InvalidDomainError, match=r"map\.yaml: .*broken\.pgm") as info:
        read_ros_map(path)
    assert isinstance(info.value, InvalidDomainError)


def test_float_image_is_rejected(tmp_path):
    Image.fromarray(np.ones((4, 4), np.float32)).save(tmp_path / "f.tif")
    with pytest.raises(InvalidDomainError, match=r"f\.tif.*unsupported pixel format 'F'"):
        read_ros_grid(write_map(tmp_path, room(), image="f.tif"))


def test_sixteen_bit_png(tmp_path):
    A = room().astype(np.uint16) * 257
    Image.fromarray(A).save(tmp_path / "deep.png")
    dom = read_ros_map(write_map(tmp_path, room(), image="deep.png"))
    assert dom.n_holes == 1 and dom.area == pytest.approx(ROOM_AREA, rel=1e-12)


def test_palette_and_bilevel_images(tmp_path):
    A = room()
    Image.fromarray(A).convert("P").save(tmp_path / "pal.png")
    Image.fromarray(A > 128).save(tmp_path / "bw.png")
    for image in ("pal.png", "bw.png"):
        dom = read_ros_map(write_map(tmp_path, A, stem=image[:-4] + "_m", image=image))
        assert dom.n_holes == 1 and dom.area == pytest.approx(ROOM_AREA, rel=1e-12)


def test_no_free_space(tmp_path):
    A = np.full((10, 10), OCC, np.uint8)
    A[3:7, 3:7] = UNK
    path = write_map(tmp_path, A)
    with pytest.raises(InvalidDomainError,
                       match=r"map\.yaml: no free space.* 84 are occupied and 16 unknown"):
        read_ros_map(path)
    dom = read_ros_map(path, unknown="free", min_hole_area=0)
    assert dom.area == pytest.approx(16 * RES**2)
    with pytest.raises(InvalidDomainError, match="no free space"):
        read_ros_map(write_map(tmp_path, np.zeros((5, 5), np.uint8), stem="black"))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"unknown": "maybe"}, "unknown must be 'obstacle' or 'free', got 'maybe'"),
        ({"unknown": None}, "unknown must be"),
        ({"inflate": -0.1}, "inflate must be a finite number >= 0, got -0.1"),
        ({"inflate": float("nan")}, "inflate must be"),
        ({"inflate": "0.2"}, "inflate must be"),
        ({"inflate": True}, "inflate must be"),
        ({"simplify": -1}, "simplify must be None or a finite number >= 0"),
        ({"min_hole_area": float("inf")}, "min_hole_area must be"),
        ({"component": "smallest"}, "component must be 'largest' or a world point"),
        ({"component": (1.0, 2.0, 3.0)}, "component must be"),
        ({"name": 7}, "name must be a str or None, got int"),
    ],
)
def test_bad_options(tmp_path, kwargs, match):
    # checked before the file is opened: this one does not exist
    with pytest.raises(ParameterError, match=match):
        read_ros_map(tmp_path / "absent.yaml", **kwargs)


def test_path_must_be_a_path():
    with pytest.raises(ParameterError, match="expected the path of a ROS map YAML file, got int"):
        read_ros_grid(42)


def _occupied_cells(A, *, h=H, res=RES, origin=ORIGIN):
    """The union of the occupied pixels' squares, in world coordinates (yaw 0)."""
    r, c = np.nonzero(A == OCC)
    x0, y0 = origin[0] + c * res, origin[1] + (h - 1 - r) * res
    return shapely.union_all(shapely.box(x0, y0, x0 + res, y0 + res))


@pytest.mark.parametrize("inflate", [0.0, 0.15])
def test_simplified_map_keeps_out_of_occupied_pixels(tmp_path, inflate):
    """The default one-cell simplification only shrinks the free space: none of it lies in
    an occupied pixel, and a robot radius keeps all of its clearance (a QA sweep: a round
    pillar of 15 px, whose plain simplification left 0.113 m of the 0.15 m asked, and the
    optimal route passed that close)."""
    n = 100
    A = np.full((n, n), FREE, np.uint8)
    A[:2], A[-2:], A[:, :2], A[:, -2:] = OCC, OCC, OCC, OCC
    yy, xx = np.mgrid[:n, :n]
    A[(yy - 50) ** 2 + (xx - 50) ** 2 < 15**2] = OCC
    dom = read_ros_map(write_map(tmp_path, A), inflate=inflate).to_shapely()
    occupied = _occupied_cells(A, h=n)
    assert dom.intersection(occupied).area < 1e-12
    edge = shapely.points(shapely.get_coordinates(shapely.segmentize(dom.boundary, RES / 20)))
    assert shapely.distance(occupied, edge).min() >= inflate - 1e-9
    # ... and it did simplify: the pillar's staircase is not kept cell by cell.
    exact = read_ros_map(write_map(tmp_path, A), inflate=inflate, simplify=0).to_shapely()
    assert shapely.get_num_coordinates(dom) < shapely.get_num_coordinates(exact)
