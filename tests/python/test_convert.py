"""volcast.convert of numpy arrays: the same store as `volcast convert` of the same bytes."""

import os

import numpy as np
import pytest

import volcast
from conftest import CONTENT_KEYS, same_content, sample_volume, write_metaimage

SHAPE = (13, 18, 21)  # [z, y, x]: 3 x 3 x 2 bricks of 8^3, the last ones partial
DIMS = "21x18x13"
SPACING = (0.5, 0.8, 2.0)
ORIGIN = (10.0, -20.0, 30.5)
DTYPES = ["int16", "float32", "uint8"]
GEOMETRY = ["dims", "spacingMm", "originMm", "direction"]


def rotation(z_deg, x_deg):
    cz, sz = np.cos(np.radians(z_deg)), np.sin(np.radians(z_deg))
    cx, sx = np.cos(np.radians(x_deg)), np.sin(np.radians(x_deg))
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ rx


@pytest.mark.parametrize("dtype", DTYPES)
def test_array_equals_the_raw_file_of_its_bytes(tmp_path, cli, dtype):
    arr = sample_volume(dtype, SHAPE)
    raw = tmp_path / "v.raw"
    raw.write_bytes(arr.tobytes())
    cli("convert", raw, "--dims", DIMS, "--dtype", dtype, "--spacing", "0.5,0.8,2",
        "--brick-size", "8", "-o", tmp_path / "raw.volcast", "-q")
    from_raw = volcast.open(tmp_path / "raw.volcast")
    from_array = volcast.convert(arr, tmp_path / "array.volcast", spacing=SPACING, brick_size=8)

    assert from_array.info["dims"] == [21, 18, 13]
    assert from_array.info["spacingMm"] == list(SPACING)
    assert from_array.info["originMm"] == [0.0, 0.0, 0.0]
    assert from_array.info["sourceDType"] == dtype
    assert from_array.shape() == SHAPE
    same_content(from_array, from_raw)
    # The density as stored: the source voxels cast to float32, [z, y, x].
    level0 = from_array.level(0)
    assert level0.dtype == np.float32 and level0.shape == SHAPE
    assert np.array_equal(level0, arr.astype(np.float32))


@pytest.mark.parametrize("dtype", DTYPES)
def test_spacing_and_origin_equal_a_metaimage_header(tmp_path, cli, dtype):
    arr = sample_volume(dtype, SHAPE, seed=1)
    header = write_metaimage(tmp_path, "v", arr, SPACING, ORIGIN)
    cli("convert", header, "--brick-size", "8", "-o", tmp_path / "mhd.volcast", "-q")
    from_header = volcast.open(tmp_path / "mhd.volcast")
    from_array = volcast.convert(arr, tmp_path / "array.volcast", spacing=SPACING,
                                 origin=ORIGIN, brick_size=8)
    assert from_array.info["originMm"] == list(ORIGIN)
    assert from_array.info["direction"] == [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
    same_content(from_array, from_header)
    # indexToWorld (row-major 4x4, voxel centres) = diag(spacing) * index + origin
    expected = np.eye(4)
    expected[:3, :3] = np.diag(SPACING)
    expected[:3, 3] = ORIGIN
    assert from_array.info["levels"][0]["indexToWorld"] == list(expected.ravel())


def test_affine_with_a_rotation_equals_the_same_geometry(tmp_path, cli):
    arr = sample_volume("int16", SHAPE, seed=2)
    r = rotation(30, 20)
    affine = np.eye(4)
    affine[:3, :3] = r @ np.diag(SPACING)  # column i maps index axis i (x, y, z)
    affine[:3, 3] = ORIGIN
    header = write_metaimage(tmp_path, "v", arr, SPACING, ORIGIN, direction=r)
    cli("convert", header, "--brick-size", "8", "-o", tmp_path / "mhd.volcast", "-q")
    from_header = volcast.open(tmp_path / "mhd.volcast")
    from_array = volcast.convert(arr, tmp_path / "array.volcast", affine=affine, brick_size=8)

    # The spacing and the axes are recovered from the affine's columns (norms, then unit
    # vectors): equal up to rounding, /*atol=*/1e-12 mm.
    info, ref = from_array.info, from_header.info
    np.testing.assert_allclose(info["spacingMm"], SPACING, rtol=0, atol=1e-12)
    np.testing.assert_allclose(info["originMm"], ORIGIN, rtol=0, atol=0)
    np.testing.assert_allclose(np.reshape(info["direction"], (3, 3)), r, rtol=0, atol=1e-12)
    for key in ["spacingMm", "originMm", "direction"]:
        np.testing.assert_allclose(info[key], ref[key], rtol=0, atol=1e-12, err_msg=key)
    np.testing.assert_allclose(info["levels"][0]["indexToWorld"], affine.ravel(), rtol=0,
                               atol=1e-12)
    # What follows from the voxels alone is exact; the gradient magnitudes (per mm) see the
    # spacing's rounding: /*rtol=*/1e-9.
    same_content(from_array, from_header,
                 keys=[k for k in CONTENT_KEYS if k not in GEOMETRY + ["levels"]])
    assert len(info["levels"]) == len(ref["levels"])
    for mine, theirs in zip(info["levels"], ref["levels"]):
        for key in ["level", "dims", "bricks", "chunks", "activeVoxels", "nonEmptyBricks",
                    "chunkFiles"]:
            assert mine.get(key) == theirs.get(key), key
        for key in ["spacingMm", "indexToWorld"]:
            np.testing.assert_allclose(mine[key], theirs[key], rtol=0, atol=1e-12, err_msg=key)
        np.testing.assert_allclose(mine["gradientMagnitudeRange"],
                                   theirs["gradientMagnitudeRange"], rtol=1e-9)


def test_layout_of_the_array_does_not_matter(tmp_path):
    base = sample_volume("int16", (13, 18, 42), seed=3)
    strided = base[::-1, :, ::2]  # negative and non-unit strides
    fortran = np.asfortranarray(strided)
    contiguous = np.ascontiguousarray(strided)
    stores = [volcast.convert(a, tmp_path / f"{name}.volcast", brick_size=8)
              for name, a in [("c", contiguous), ("strided", strided), ("f", fortran)]]
    for s in stores:
        assert s.info["dims"] == [21, 18, 13]
        assert np.array_equal(s.level(0), contiguous.astype(np.float32))
    same_content(stores[1], stores[0])
    same_content(stores[2], stores[0])


@pytest.mark.parametrize("source, stored", [
    (np.bool_, "uint8"), (np.float16, "float32"), (np.int64, "float64"), (np.uint64, "float64"),
    (np.int8, "int8"), (np.uint16, "uint16"), (np.int32, "int32"), (np.uint32, "uint32"),
    (np.float64, "float64")])
def test_dtypes_without_a_raw_type_are_widened(tmp_path, source, stored):
    rng = np.random.default_rng(4)
    arr = rng.integers(0, 100, size=(5, 6, 7)).astype(source)
    if source is np.float16:
        arr = (arr / 8).astype(np.float16)  # fractions a float16 holds exactly
    store = volcast.convert(arr, tmp_path / "s.volcast")
    assert store.info["sourceDType"] == stored
    assert np.array_equal(store.level(0), arr.astype(np.float32))


def test_convert_returns_the_opened_store(tmp_path):
    out = tmp_path / "s.volcast"
    arr = sample_volume("uint8", (9, 10, 11))
    store = volcast.convert(arr, str(out))  # a str works as well as a Path
    reopened = volcast.open(out)
    assert isinstance(store, volcast.Store)
    assert store.info == reopened.info
    assert isinstance(store.path, str) and os.path.samefile(store.path, out)
    assert np.array_equal(store.level(0), reopened.level(0))


def test_store_accessors_follow_the_manifest(tmp_path):
    arr = sample_volume("int16", (20, 30, 40), seed=5)
    store = volcast.convert(arr, tmp_path / "s.volcast", brick_size=16)
    info = store.info
    assert store.brick_size == info["brickSize"] == 16
    assert store.levels == len(info["levels"]) > 1
    for level, entry in enumerate(info["levels"]):
        x, y, z = entry["dims"]
        assert store.shape(level) == (z, y, x)
        assert store.level(level).shape == (z, y, x)
    assert store.shape() == (20, 30, 40)
    assert info["levels"][1]["dims"] == [20, 15, 10]  # halved, rounding up


def test_options_reach_the_converter(tmp_path):
    arr = sample_volume("int16", (16, 16, 16), seed=6)
    store = volcast.convert(arr, tmp_path / "a.volcast", brick_size=8, compression="zip",
                            gradient="cd27", store_gradient=True, no_pyramid=True,
                            modality="MR", chunk_bricks=(2, 2, 2))
    info = store.info
    assert info["brickSize"] == 8
    assert info["compression"] == "zip"
    assert info["gradientEstimator"] == "cd27"
    assert "gradient" in info["channels"]
    assert store.levels == 1
    assert info["modality"] == "MR"
    assert info["chunkBricks"] == [2, 2, 2]
    # A flag given False is absent.
    plain = volcast.convert(arr, tmp_path / "b.volcast", brick_size=8, no_pyramid=False,
                            store_gradient=False)
    assert plain.levels > 1 and "gradient" not in plain.info["channels"]


def test_background_options(tmp_path):
    arr = np.arange(4 * 5 * 6, dtype=np.int16).reshape(4, 5, 6) - 20
    # Values <= -5 become the background, -5 (lossy, by request).
    clipped = volcast.convert(arr, tmp_path / "a.volcast", background_below=-5)
    assert clipped.info["background"] == -5.0
    assert np.array_equal(clipped.level(0), np.maximum(arr, -5).astype(np.float32))
    # An exact background: the voxels equal to it are inactive, and read as it.
    exact = volcast.convert(arr, tmp_path / "b.volcast", background=7)
    assert exact.info["background"] == 7.0
    assert exact.info["levels"][0]["activeVoxels"] == arr.size - 1
    assert np.array_equal(exact.level(0), arr.astype(np.float32))
    dense = volcast.convert(arr, tmp_path / "c.volcast", background="none")
    assert dense.info["background"] is None
    assert dense.info["levels"][0]["activeVoxels"] == arr.size


def test_nan_policy(tmp_path):
    arr = sample_volume("float32", (6, 7, 8), seed=7)
    arr[3, 4, 5] = np.nan
    arr[0, 0, 1] = np.inf
    store = volcast.convert(arr, tmp_path / "s.volcast", nan="background")
    assert store.info["nanVoxelsReplaced"] == 2
    expected = arr.copy()
    expected[3, 4, 5] = expected[0, 0, 1] = 0.0
    assert np.array_equal(store.level(0), expected)


def test_bricks_summarise_their_voxels(tmp_path):
    arr = np.zeros((13, 18, 21), np.int16)  # background 0
    # Two bricks wholly active (the second one partial at the far corner), the rest zero.
    content = {(1, 1, 0), (2, 2, 1)}
    arr[0:8, 8:16, 8:16] = np.arange(8 ** 3, dtype=np.int16).reshape(8, 8, 8) + 1
    arr[8:13, 16:18, 16:21] = -np.arange(5 * 2 * 5, dtype=np.int16).reshape(5, 2, 5) - 3
    # A brick is empty when all its voxels are background and their gradients zero: the
    # bricks that share a face with content hold background voxels next to it (gradient > 0).
    touching = {(x + dx, y + dy, z + dz) for x, y, z in content
                for dx, dy, dz in [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1),
                                   (0, 0, -1)]
                if 0 <= x + dx < 3 and 0 <= y + dy < 3 and 0 <= z + dz < 2} - content
    store = volcast.convert(arr, tmp_path / "s.volcast", brick_size=8)
    bricks = store.bricks(0)
    assert len(bricks) == 3 * 3 * 2
    assert sorted(tuple(b["index"]) for b in bricks) == sorted(
        (bx, by, bz) for bx in range(3) for by in range(3) for bz in range(2))
    for b in bricks:
        index = tuple(b["index"])
        bx, by, bz = index
        block = arr[8 * bz:8 * bz + 8, 8 * by:8 * by + 8, 8 * bx:8 * bx + 8]
        lo, hi = b["gradient_magnitude_range"]
        if index in content:
            assert not b["empty"], b
            assert tuple(b["density_range"]) == (block.min(), block.max()), b
            assert 0 <= lo <= hi and hi > 0, b
        elif index in touching:
            assert not b["empty"], b
            assert tuple(b["density_range"]) == (0, 0), b
            assert lo == 0 and hi > 0, b
        else:
            assert b["empty"], b
    non_empty = sum(not b["empty"] for b in bricks)
    assert non_empty == len(content | touching) == 10
    assert store.info["levels"][0]["nonEmptyBricks"] == non_empty
    assert len(store.bricks(1)) == int(np.prod(store.info["levels"][1]["bricks"])) == 4
