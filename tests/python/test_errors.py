"""Bad arguments raise, with messages that say what was wrong, and convert nothing."""

import math
import re

import numpy as np
import pytest

import volcast
from conftest import TF_BONE, entries, write_json

CATEGORIES = {"usage", "input", "format", "io", "vulkan", "interrupted", "internal"}


def test_error_is_a_runtime_error_with_a_category(tmp_path):
    assert issubclass(volcast.Error, RuntimeError)
    with pytest.raises(volcast.Error) as e:
        volcast.open(tmp_path / "missing.volcast")
    assert e.value.category in CATEGORIES


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4, 5), (7,), ()])
def test_arrays_must_be_3d(tmp_path, shape):
    out = tmp_path / "out" / "s.volcast"
    out.parent.mkdir()
    with pytest.raises(volcast.Error) as e:
        volcast.convert(np.zeros(shape, np.int16), out)
    message = str(e.value)
    assert e.value.category == "usage"
    # It says what is expected (3 dimensions) and what it got.
    assert re.search(r"\b3\b|3-?D|three", message, re.IGNORECASE), message
    assert str(len(shape)) in message or str(shape) in message, message
    assert entries(out.parent) == []


def test_arrays_must_be_numeric(tmp_path):
    for arr in [np.zeros((2, 3, 4), np.complex64), np.array([[["a"]]]),
                np.empty((2, 2, 2), object)]:
        with pytest.raises((volcast.Error, TypeError)) as e:
            volcast.convert(arr, tmp_path / "s.volcast")
        assert str(arr.dtype) in str(e.value) or "dtype" in str(e.value), str(e.value)
    assert not (tmp_path / "s.volcast").exists()


def test_empty_arrays_raise(tmp_path):
    with pytest.raises(volcast.Error) as e:
        volcast.convert(np.zeros((0, 4, 4), np.uint8), tmp_path / "s.volcast")
    assert e.value.category == "usage"


@pytest.mark.parametrize("spacing", [(1, math.nan, 1), (1, 0, 1), (1, 1, -2), (math.inf, 1, 1)])
def test_bad_spacing_raises_naming_it(tmp_path, spacing):
    with pytest.raises(volcast.Error) as e:
        volcast.convert(np.zeros((4, 4, 4), np.uint8), tmp_path / "s.volcast", spacing=spacing)
    # The argument (usage) or the volume's geometry (input, as `volcast convert` says it).
    assert e.value.category in ("usage", "input")
    assert "spacing" in str(e.value), str(e.value)
    assert not (tmp_path / "s.volcast").exists()


@pytest.mark.parametrize("spacing", [(1, 1), (1, 1, 1, 1)])
def test_spacing_is_three_numbers(tmp_path, spacing):
    with pytest.raises((volcast.Error, TypeError, ValueError)) as e:
        volcast.convert(np.zeros((4, 4, 4), np.uint8), tmp_path / "s.volcast", spacing=spacing)
    assert "spacing" in str(e.value), str(e.value)
    assert not (tmp_path / "s.volcast").exists()


@pytest.mark.parametrize("origin", [(0, math.nan, 0), (0, 0)])
def test_bad_origin_raises_naming_it(tmp_path, origin):
    with pytest.raises((volcast.Error, TypeError, ValueError)) as e:
        volcast.convert(np.zeros((4, 4, 4), np.uint8), tmp_path / "s.volcast", origin=origin)
    assert "origin" in str(e.value), str(e.value)
    assert not (tmp_path / "s.volcast").exists()


def test_affine_checks(tmp_path):
    arr = np.zeros((4, 4, 4), np.uint8)
    with pytest.raises(volcast.Error) as e:  # one geometry, not two
        volcast.convert(arr, tmp_path / "s.volcast", affine=np.eye(4), spacing=(1, 1, 1))
    assert e.value.category == "usage"
    with pytest.raises(volcast.Error) as e:
        volcast.convert(arr, tmp_path / "s.volcast", affine=np.eye(4), origin=(1, 2, 3))
    assert e.value.category == "usage"
    for bad in [np.eye(3), np.zeros((4, 4)), np.full((4, 4), math.nan)]:
        with pytest.raises(volcast.Error) as e:
            volcast.convert(arr, tmp_path / "s.volcast", affine=bad)
        assert e.value.category == "usage"
        assert "affine" in str(e.value), str(e.value)
    assert not (tmp_path / "s.volcast").exists()


def test_unknown_options_raise_type_error_naming_them(tmp_path, phantom):
    arr = np.zeros((4, 4, 4), np.uint8)
    with pytest.raises(TypeError, match="foo"):
        volcast.convert(arr, tmp_path / "s.volcast", foo=1)
    assert not (tmp_path / "s.volcast").exists()
    with pytest.raises(TypeError, match="bogus_option"):
        volcast.render(phantom, backend="reference", width=8, bogus_option=True)
    with pytest.raises(TypeError, match="foo"):
        volcast.Renderer(phantom, backend="reference", width=8, foo=2)
    # A render option is not a convert option, nor the other way round.
    with pytest.raises(TypeError, match="azimuth"):
        volcast.convert(arr, tmp_path / "s.volcast", azimuth=3)
    with pytest.raises(TypeError, match="brick_size"):
        volcast.render(phantom, backend="reference", width=8, brick_size=8)


def test_bad_option_values_name_the_option(tmp_path, phantom):
    arr = np.zeros((4, 4, 4), np.uint8)
    with pytest.raises(volcast.Error) as e:
        volcast.convert(arr, tmp_path / "s.volcast", brick_size=12)  # not a multiple of 8
    assert e.value.category == "usage" and "brick" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.convert(arr, tmp_path / "s.volcast", compression="lz4")
    assert e.value.category == "usage" and "lz4" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.render(phantom, backend="reference", width=8, step=-1)
    assert e.value.category == "usage" and "step" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.render(phantom, backend="nope", width=8)
    assert e.value.category == "usage" and "nope" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.render(phantom, backend="reference", width=0)
    assert e.value.category == "usage"
    assert not (tmp_path / "s.volcast").exists()


def test_missing_store_names_the_path(tmp_path):
    missing = tmp_path / "nowhere" / "missing.volcast"
    with pytest.raises(volcast.Error) as e:
        volcast.open(missing)
    assert str(missing) in str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.render(str(missing), backend="reference", width=8)
    assert str(missing) in str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.Renderer(missing, backend="reference", width=8)
    assert str(missing) in str(e.value)


def test_missing_source_names_the_path(tmp_path):
    missing = tmp_path / "scan.raw"
    with pytest.raises(volcast.Error) as e:
        volcast.convert(missing, tmp_path / "s.volcast", dims=(4, 4, 4), dtype="uint8")
    assert str(missing) in str(e.value)
    assert not (tmp_path / "s.volcast").exists()


@pytest.mark.parametrize("spec, key", [
    ({"type": "data", "data": {"points": [{"x": 1, "rgbaa": [1, 1, 1, 1]}]}}, "rgbaa"),
    ({"type": "data", "data": {"points": [{"x": 1, "rgba": [1, 1, 1]}]}}, "rgba"),
    ({"type": "nope"}, "nope"),
    ({"type": "data"}, "data"),
    (dict(TF_BONE, bogus=1), "bogus"),
])
def test_bad_transfer_function_names_the_key(phantom, spec, key):
    with pytest.raises(volcast.Error) as e:
        volcast.TransferFunction(spec)
    assert key in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.render(phantom, tf=spec, backend="reference", width=8)
    assert key in str(e.value), str(e.value)


def test_bad_transfer_function_file_names_the_file(tmp_path):
    path = write_json(tmp_path / "tf.json", {"type": "data", "data": {"pointz": []}})
    with pytest.raises(volcast.Error) as e:
        volcast.TransferFunction(path)
    assert str(path) in str(e.value) and "pointz" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:
        volcast.TransferFunction(tmp_path / "missing.json")
    assert str(tmp_path / "missing.json") in str(e.value)


def test_bad_camera_json_names_the_key():
    with pytest.raises(volcast.Error) as e:
        volcast.Camera.from_json('{"eye": [0, -500, 0], "target": [0, 0, 0], "upp": [0, 0, 1]}')
    assert "upp" in str(e.value), str(e.value)
    with pytest.raises(volcast.Error) as e:  # eye == target: no view direction
        volcast.Camera.from_json('{"eye": [1, 2, 3], "target": [1, 2, 3], "up": [0, 0, 1]}')
    assert e.value.category == "usage"
