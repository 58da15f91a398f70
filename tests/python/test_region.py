"""Store.region and Store.level: the voxels converted, read back by index box."""

import numpy as np
import pytest

import volcast
from conftest import sample_volume

SHAPE = (19, 26, 37)  # [z, y, x]: 5 x 4 x 3 bricks of 8^3, partial at the far faces


@pytest.fixture(scope="module")
def volume(tmp_path_factory):
    arr = sample_volume("int16", SHAPE, seed=11)
    arr[arr % 5 == 0] = 0  # some inactive voxels (background 0) among the active ones
    arr[:, :8, :8] = 0  # and whole empty bricks
    store = volcast.convert(arr, tmp_path_factory.mktemp("region") / "s.volcast", brick_size=8)
    return arr, store


BOXES = [  # (lo, hi) as (x, y, z), half open
    ((0, 0, 0), (37, 26, 19)),  # the whole volume
    ((7, 7, 7), (9, 9, 9)),  # 2^3 voxels on the corner of 8 bricks
    ((3, 5, 1), (30, 17, 15)),  # across several bricks on every axis
    ((31, 20, 15), (37, 26, 19)),  # the partial bricks of the far corner
    ((0, 0, 0), (8, 8, 19)),  # a column of empty bricks
    ((12, 0, 4), (13, 26, 5)),  # one voxel thick in x and z
    ((36, 25, 18), (37, 26, 19)),  # the last voxel
]


@pytest.mark.parametrize("lo, hi", BOXES)
def test_region_returns_the_original_voxels(volume, lo, hi):
    arr, store = volume
    region = store.region(0, lo, hi)
    expected = arr[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]].astype(np.float32)
    assert region.dtype == np.float32
    assert region.shape == (hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0])
    assert np.array_equal(region, expected)


def test_level_and_region_of_coarser_levels_agree(volume):
    _, store = volume
    for level in range(1, store.levels):
        whole = store.level(level)
        z, y, x = whole.shape
        assert store.shape(level) == (z, y, x)
        lo, hi = (1, 0, 1), (x, y - 1 if y > 1 else y, z)
        assert np.array_equal(store.region(level, lo, hi),
                              whole[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]])
        assert np.array_equal(store.region(level, (0, 0, 0), (x, y, z)), whole)


def test_level_one_is_the_box_filter_of_level_zero(volume):
    arr, store = volume
    # 2x2x2 means, the last plane, row and column replicated at odd sizes (store-format.md).
    a = arr.astype(np.float64)
    pad = [(0, n % 2) for n in a.shape]
    a = np.pad(a, pad, mode="edge")
    z, y, x = (n // 2 for n in a.shape)
    expected = a.reshape(z, 2, y, 2, x, 2).mean(axis=(1, 3, 5))
    level1 = store.level(1)
    assert level1.shape == (z, y, x)
    # Exact: sums of integers in double, divided by 8, rounded to float32 once.
    assert np.array_equal(level1, expected.astype(np.float32))


@pytest.mark.parametrize("level, lo, hi", [
    (0, (0, 0, 0), (38, 26, 19)),  # past the end in x
    (0, (0, 0, 0), (37, 26, 20)),  # past the end in z
    (0, (-1, 0, 0), (4, 4, 4)),  # before the start
    (0, (4, 4, 4), (4, 8, 8)),  # empty in x
    (0, (5, 5, 5), (4, 8, 8)),  # lo > hi
    (1, (0, 0, 0), (37, 26, 19)),  # level 0's dims at level 1
])
def test_region_out_of_range_raises(volume, level, lo, hi):
    _, store = volume
    with pytest.raises(volcast.Error) as e:
        store.region(level, lo, hi)
    assert e.value.category == "usage"
    assert str(e.value)


def test_level_out_of_range_raises(volume):
    _, store = volume
    with pytest.raises(volcast.Error):
        store.level(store.levels)
    with pytest.raises(volcast.Error):
        store.region(store.levels, (0, 0, 0), (1, 1, 1))
