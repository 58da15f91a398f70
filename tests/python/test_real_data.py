"""Real scans of the shared data, converted from Python and with `volcast convert`."""

import numpy as np
import pytest

import volcast
from conftest import CONTENT_KEYS, require_data, same_content

pytestmark = pytest.mark.data


def test_mr_head_from_numpy_equals_the_cli_store(tmp_path, cli):
    folder = require_data("raw_mr_head_vtk")
    # HeadMRVolume.mhd: 48 x 62 x 42 uint8, 4 mm, no header in the .raw (provenance.txt).
    voxels = np.fromfile(folder / "HeadMRVolume.raw", np.uint8).reshape(42, 62, 48)
    cli("convert", folder / "HeadMRVolume.mhd", "-o", tmp_path / "cli.volcast", "-q")
    from_cli = volcast.open(tmp_path / "cli.volcast")
    from_array = volcast.convert(voxels, tmp_path / "array.volcast", spacing=(4, 4, 4))
    assert from_cli.info["dims"] == [48, 62, 42]
    assert from_cli.info["valueRange"] == [0.0, 255.0]
    same_content(from_array, from_cli)
    assert np.array_equal(from_array.level(0), voxels.astype(np.float32))
    # The header file itself, from Python: the CLI's store, field for field.
    from_path = volcast.convert(folder / "HeadMRVolume.mhd", tmp_path / "path.volcast")
    info = dict(from_path.info)
    ref = dict(from_cli.info)
    for d in (info, ref):
        d.pop("files", None)  # checksums of chunk files, which may carry the store's own name
    assert info == ref
    same_content(from_path, from_cli)


def test_ct_slice_stack_from_numpy_equals_the_cli_store(tmp_path, cli):
    folder = require_data("raw_ct_headsq_vtk") / "headsq"
    # quarter.1 .. quarter.93: 64 x 64 uint16 little-endian slices, 3.2 x 3.2 x 1.5 mm.
    slices = [np.fromfile(folder / f"quarter.{n}", "<u2").reshape(64, 64) for n in range(1, 94)]
    voxels = np.stack(slices)
    pattern = str(folder / "quarter.%d")
    cli("convert", pattern, "--dims", "64x64", "--dtype", "uint16", "--spacing", "3.2,3.2,1.5",
        "-o", tmp_path / "cli.volcast", "-q")
    from_cli = volcast.open(tmp_path / "cli.volcast")
    from_array = volcast.convert(voxels, tmp_path / "array.volcast", spacing=(3.2, 3.2, 1.5))
    assert from_cli.info["dims"] == [64, 64, 93]
    assert from_cli.info["valueRange"] == [0.0, 3926.0]
    assert np.array_equal(from_array.level(0), from_cli.level(0))
    assert np.array_equal(from_cli.level(0), voxels.astype(np.float32))
    same_content(from_array, from_cli)
    # The same pattern and raw options from Python.
    from_pattern = volcast.convert(pattern, tmp_path / "pattern.volcast", dims=(64, 64),
                                   dtype="uint16", spacing=(3.2, 3.2, 1.5))
    same_content(from_pattern, from_cli, keys=CONTENT_KEYS + ["source", "sourceFormat"])
