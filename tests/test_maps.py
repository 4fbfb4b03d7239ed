"""ROS occupancy maps: map_server semantics, the real SEAN map, write/read round trips."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import yaml
from PIL import Image

from causalnav.data.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyMap,
    from_occupancy,
    map_files,
    read_map,
    read_map_from_bytes,
    write_map,
)
from causalnav.exceptions import BundleError, ConfigError


def _png(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


def _yaml(**overrides) -> bytes:
    doc = {
        "image": "m.png",
        "resolution": 0.5,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(overrides)
    doc = {k: v for k, v in doc.items() if v is not None}
    return yaml.safe_dump(doc).encode()


def _load(pixels: np.ndarray, **overrides) -> OccupancyMap:
    return read_map_from_bytes(_yaml(**overrides), {"m.png": _png(pixels)}, name="m.yaml")


# --- the real SEAN warehouse map (800 x 800 px, 0.1 m/px, origin (-40, -40), thresholds
# 0.5 / 0.5, negate 0) -------------------------------------------------------------------


@pytest.fixture(scope="module")
def sean(real_map_dir):
    return read_map(real_map_dir / "map.yaml")


def test_real_map_geometry(sean):
    assert sean.shape == (800, 800)
    assert sean.resolution == 0.1
    assert sean.origin == (-40.0, -40.0, 0.0)
    assert sean.image_name == "short_map.png"
    # 800 px * 0.1 m = 80 m in each direction from the origin
    assert sean.extent == pytest.approx((-40.0, 40.0, -40.0, 40.0))
    assert sean.occupancy.dtype == np.int8
    # thresholds 0.5 / 0.5 leave no unknown cells in a greyscale image
    assert set(np.unique(sean.occupancy).tolist()) == {FREE, OCCUPIED}


def test_real_map_shelf_and_aisle_at_world_coordinates(sean):
    # Looking at short_map.png: the top shelf block of the middle column spans image rows
    # 75..126 and columns 345..556 (black, value 0); row 150 is the white aisle below it.
    assert sean.image[100, 450].tolist() == [0, 0, 0]
    assert sean.image[150, 450].tolist() == [255, 255, 255]
    # The centre of pixel (row r, col c) is at
    #   x = origin_x + (c + 0.5) * res           = -40 + 450.5 * 0.1         = 5.05
    #   y = origin_y + (H - 1 - r + 0.5) * res   = -40 + (799 - 100.5 + 1) * 0.1
    # i.e. for row 100: y = -40 + 699.5 * 0.1 = 29.95; for row 150: -40 + 649.5 * 0.1 = 24.95
    shelf = (5.05, 29.95)
    aisle = (5.05, 24.95)
    assert sean.world_to_cell(*shelf) == (100, 450)
    assert sean.world_to_cell(*aisle) == (150, 450)
    assert bool(sean.is_occupied(*shelf)) is True
    assert bool(sean.is_occupied(*aisle)) is False
    # Vectorised, with a point off the map (x = 100 m) and a NaN: neither is occupied.
    got = sean.is_occupied([5.05, 5.05, 100.0, np.nan], [29.95, 24.95, 0.0, 0.0])
    assert got.tolist() == [True, False, False, False]
    # The top-left pixel is the (dark) outer wall: x = -40 + 0.05, y = -40 + 799.5 * 0.1
    assert bool(sean.is_occupied(-39.95, 39.95)) is True
    assert sean.contains([0.0, 40.5], [0.0, 0.0]).tolist() == [True, False]


def test_real_map_round_trips_through_write_map(sean, tmp_path):
    path = write_map(sean, tmp_path / "out")
    assert path == tmp_path / "out" / "map.yaml"
    back = read_map(path)
    assert back.equals(sean)
    assert np.array_equal(back.occupancy, sean.occupancy)
    assert back.image_name == "map.png"
    # deterministic bytes
    assert map_files(sean) == map_files(back)


# --- map_server arithmetic on tiny synthetic images -------------------------------------


def test_trinary_thresholds_by_hand():
    # p = (255 - v) / 255; occupied if p > 0.65 (v <= 89), free if p < 0.196 (v >= 206)
    v = np.array([[0, 89, 90, 205, 206, 255]], dtype=np.uint8)
    m = _load(v)
    assert m.occupancy.tolist() == [[OCCUPIED, OCCUPIED, UNKNOWN, UNKNOWN, FREE, FREE]]


def test_negate_flips_the_probability():
    # negate: p = v / 255, so white is occupied and black is free
    v = np.array([[0, 255, 128]], dtype=np.uint8)
    m = _load(v, negate=1)
    assert m.occupancy.tolist() == [[FREE, OCCUPIED, UNKNOWN]]


def test_colour_pixels_are_averaged_over_channels():
    # (0, 0, 255) averages to 85 -> p = 0.667 > 0.65: occupied; (255, 255, 0) -> 170 -> 0.333
    rgb = np.array([[[0, 0, 255], [255, 255, 0]]], dtype=np.uint8)
    assert _load(rgb).occupancy.tolist() == [[OCCUPIED, UNKNOWN]]


def test_trinary_averages_alpha_in_as_map_server_does():
    # map_server averages the alpha channel in trinary mode: white, fully transparent
    # (255, 255, 255, 0) -> 191.25 -> p = 0.25: unknown. In scale mode alpha is left out of
    # the average (255 -> free).
    rgba = np.array([[[255, 255, 255, 0]]], dtype=np.uint8)
    assert _load(rgba).occupancy.tolist() == [[UNKNOWN]]
    assert _load(rgba, mode="scale").occupancy.tolist() == [[FREE]]


def test_grey_alpha_counts_as_rgba():
    # SDL expands grey+alpha to RGBA: (0, 255) -> (0+0+0+255)/4 = 63.75 -> p = 0.75: occupied
    la = np.array([[[0, 255]]], dtype=np.uint8)
    assert _load(la).occupancy.tolist() == [[OCCUPIED]]


def test_scale_mode_by_hand():
    # v = 150: p = 105/255 = 0.41176; ratio = (p - 0.196) / (0.65 - 0.196) = 0.47525;
    # value = 1 + 98 * ratio = 47.57, truncated to 47
    v = np.array([[150, 0, 255]], dtype=np.uint8)
    m = _load(v, mode="scale")
    assert m.occupancy.tolist() == [[47, OCCUPIED, FREE]]
    assert m.is_occupied([0.25, 0.75], [0.25, 0.25]).tolist() == [False, True]


def test_raw_mode_stores_the_grey_value_as_int8():
    v = np.array([[50, 200]], dtype=np.uint8)
    m = _load(v, mode="raw")
    assert m.occupancy.tolist() == [[50, 200 - 256]]
    # raw values are occupancy percentages: 50 > 65? no
    assert m.is_occupied(0.25, 0.25) == np.False_


def test_pgm_image_is_read(tmp_path):
    v = np.array([[0, 255], [255, 0]], dtype=np.uint8)
    Image.fromarray(v).save(tmp_path / "m.pgm")
    (tmp_path / "map.yaml").write_bytes(_yaml(image="m.pgm"))
    m = read_map(tmp_path / "map.yaml")
    assert m.occupancy.tolist() == [[OCCUPIED, FREE], [FREE, OCCUPIED]]


def test_origin_offset_and_row_zero_is_top():
    # 2 rows x 3 cols at 1 m/px, origin (10, 20): row 1 (bottom) covers y in [20, 21)
    v = np.array([[0, 255, 255], [255, 255, 0]], dtype=np.uint8)
    m = _load(v, resolution=1.0, origin=[10.0, 20.0, 0.0])
    assert m.extent == (10.0, 13.0, 20.0, 22.0)
    assert m.world_to_cell(10.5, 20.5) == (1, 0)
    assert m.world_to_cell(12.5, 21.5) == (0, 2)
    assert m.is_occupied([10.5, 12.5, 10.5, 12.5], [21.5, 20.5, 20.5, 21.5]).tolist() == [
        True,
        True,
        False,
        False,
    ]
    # just left of / below the origin is outside, not cell 0 (floor, not truncation)
    assert m.world_to_cell(9.9, 20.5) == (1, -1)
    assert m.contains(9.9, 20.5) == np.False_


def test_yaw_rotates_the_grid_about_the_origin():
    # yaw = 90 deg: map-frame (u, v) is world (ox - v, oy + u)
    v = np.full((2, 3), 255, dtype=np.uint8)
    m = _load(v, resolution=1.0, origin=[1.0, 2.0, math.pi / 2])
    # map-frame (0.5, 0.5) -> world (0.5, 2.5): column 0, bottom row (row 1)
    assert m.world_to_cell(0.5, 2.5) == (1, 0)
    assert m.extent == pytest.approx((-1.0, 1.0, 2.0, 5.0))


# --- from_occupancy ----------------------------------------------------------------------


def test_from_occupancy_bool_and_int(tmp_path):
    grid = np.array([[True, False], [False, False]])
    m = from_occupancy(grid, 0.25, (-1.0, -2.0))
    assert m.origin == (-1.0, -2.0, 0.0)
    assert m.occupancy.tolist() == [[OCCUPIED, FREE], [FREE, FREE]]
    assert bool(m.is_occupied(-0.9, -1.6)) is True  # top-left cell: x in [-1, -0.75)
    ints = np.array([[100, 0, -1]])
    m2 = OccupancyMap.from_occupancy(ints, 1.0, (0.0, 0.0, 0.0))
    assert m2.occupancy.tolist() == ints.tolist()
    back = read_map(write_map(m2, tmp_path, name="scene"))
    assert back.equals(m2) and back.image_name == "scene.png"


def test_from_occupancy_refuses_other_values():
    with pytest.raises(ConfigError, match="100"):
        from_occupancy(np.array([[50]]), 1.0, (0, 0))
    with pytest.raises(ConfigError):
        from_occupancy(np.zeros(3, bool), 1.0, (0, 0))


def test_map_is_immutable_and_does_not_alias_input():
    pixels = np.zeros((2, 2), np.uint8)
    m = OccupancyMap(image=pixels, resolution=1.0, origin=(0, 0, 0))
    pixels[:] = 255
    assert m.occupancy.tolist() == [[OCCUPIED, OCCUPIED], [OCCUPIED, OCCUPIED]]
    with pytest.raises(ValueError):
        m.image[0, 0] = 1
    with pytest.raises(ValueError):
        m.occupancy[0, 0] = 0


def test_constructor_validates():
    with pytest.raises(ConfigError, match="resolution"):
        OccupancyMap(image=np.zeros((2, 2), np.uint8), resolution=0.0, origin=(0, 0, 0))
    with pytest.raises(ConfigError, match="uint8"):
        OccupancyMap(image=np.zeros((2, 2), float), resolution=1.0, origin=(0, 0, 0))
    with pytest.raises(ConfigError, match="mode"):
        OccupancyMap(
            image=np.zeros((2, 2), np.uint8), resolution=1.0, origin=(0, 0, 0), mode="binary"
        )


# --- yaml / image validation --------------------------------------------------------------


def _problems(yaml_bytes, images, name="maps/w/map.yaml"):
    with pytest.raises(BundleError) as exc:
        read_map_from_bytes(yaml_bytes, images, name=name)
    return exc.value.problems


def test_missing_keys_and_wrong_types_are_all_reported():
    text = yaml.safe_dump(
        {
            "image": "m.png",
            "resolution": "fine",
            "origin": [0, 0],
            "negate": 3,
            "occupied_thresh": 1.5,
            "mode": "binary",
        }
    ).encode()
    probs = _problems(text, {"m.png": _png(np.zeros((1, 1), np.uint8))})
    msgs = " | ".join(p.message for p in probs)
    assert all(p.file == "maps/w/map.yaml" for p in probs)
    for needle in (
        "missing key 'free_thresh'",
        "'resolution'",
        "'origin'",
        "'negate'",
        "'occupied_thresh'",
        "'mode'",
    ):
        assert needle in msgs


def test_invalid_yaml_and_not_a_mapping():
    probs = _problems(b"image: [oops\n", {})
    assert probs[0].file == "maps/w/map.yaml" and "line" in probs[0].message
    probs = _problems(b"- just\n- a list\n", {})
    assert "mapping" in probs[0].message


def test_image_missing_or_unreadable():
    probs = _problems(_yaml(), {})
    assert probs[0].file == "maps/w/m.png" and "not found" in probs[0].message
    probs = _problems(_yaml(), {"m.png": b"definitely not a png"})
    assert probs[0].file == "maps/w/m.png" and "cannot read the map image" in probs[0].message


def test_read_map_missing_files(tmp_path):
    with pytest.raises(BundleError, match="cannot read the map yaml"):
        read_map(tmp_path / "nope.yaml")
    (tmp_path / "map.yaml").write_bytes(_yaml(image="gone.png"))
    with pytest.raises(BundleError) as exc:
        read_map(tmp_path / "map.yaml")
    assert exc.value.problems[0].file.endswith("gone.png")
