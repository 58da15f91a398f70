"""Fixtures and helpers of the Python module's tests (pytest).

Environment (ctest sets it; see docs/python.md):
  VOLCAST_BIN   the `volcast` binary the module is checked against
  VOLCAST_DATA  the shared real data (default ../shared/data beside the repository)
  PYTHONPATH    the folder that holds the built package (build/<preset>/python)
"""

import json
import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

import volcast

REPO = Path(__file__).resolve().parents[2]

# Transfer functions of the Shepp-Logan phantom (HU: air -1000, brain 20, features
# 0..40, skull 1000), in the CLI's JSON schema (tools/tf/*.json).
PHONG = {"model": "phong", "ambient": 0.2, "diffuse": 0.7, "specular": 0.3, "shininess": 32}
TF_SOFT = {
    "type": "data",
    "data": {"points": [
        {"x": -10, "rgba": [0.35, 0.55, 1.0, 0.0]},
        {"x": 20, "rgba": [0.9, 0.55, 0.5, 0.05]},
        {"x": 50, "rgba": [1.0, 0.85, 0.35, 0.2]},
        {"x": 300, "rgba": [0.95, 0.9, 0.8, 0.0]},
        {"x": 1000, "rgba": [1.0, 1.0, 0.95, 0.6]},
    ]},
    "shading": PHONG,
}
TF_BONE = {
    "type": "data",
    "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]},
                        {"x": 1000, "rgba": [1, 1, 0.9, 0.9]}]},
    "shading": PHONG,  # as TF_SOFT's: the same shader, so a renderer keeps its bricks
}
TF_THRESHOLDED = {
    "type": "thresholded",
    "threshold": 300,
    "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 0.8]}]},
    "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0]},
                            {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]},
}


def pytest_configure(config):
    config.addinivalue_line("markers", "gpu: renders on a Vulkan device (lavapipe without a GPU)")
    config.addinivalue_line("markers", "data: reads the shared real data ($VOLCAST_DATA)")


# --- the command line the module is checked against ---------------------------------------------

class Cli:
    """Runs `volcast ARGS...`; a failure fails the test with the command's output."""

    def __init__(self, binary):
        self.binary = binary

    def __call__(self, *args, check=True, timeout=120):
        argv = [self.binary, *map(str, args)]
        r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
        if check and r.returncode != 0:
            pytest.fail(f"{' '.join(argv)} exited {r.returncode}:\n{r.stdout}{r.stderr}")
        return r


@pytest.fixture(scope="session")
def cli():
    binary = os.environ.get("VOLCAST_BIN")
    if not binary:
        pytest.fail("VOLCAST_BIN is not set: the path of the volcast binary (ctest sets it, e.g. "
                    "VOLCAST_BIN=build/ci/volcast)")
    if not os.access(binary, os.X_OK):
        pytest.fail(f"VOLCAST_BIN={binary} is not an executable")
    return Cli(binary)


# --- shared real data ---------------------------------------------------------------------------

def data_dir():
    env = os.environ.get("VOLCAST_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def require_data(name):
    """The folder of shared data set @p name; skips the test, saying why, when it is absent."""
    path = data_dir() / name
    if not path.exists():
        pytest.skip(f"shared data {path} is absent (set VOLCAST_DATA to the folder of shared/data)")
    return path


# --- stores --------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def phantom(tmp_path_factory):
    """The 32^3 Shepp-Logan phantom in one 32^3 brick."""
    return volcast.convert("synthetic:shepp-logan:32",
                           tmp_path_factory.mktemp("phantom") / "phantom.volcast")


@pytest.fixture(scope="session")
def bricked_phantom(tmp_path_factory):
    """The 64^3 phantom in 8^3 bricks (512 of them; rendered with lod=0): which bricks a view
    needs depends on the TF."""
    return volcast.convert("synthetic:shepp-logan:64",
                           tmp_path_factory.mktemp("bricked") / "bricked.volcast", brick_size=8)


def sample_volume(dtype, shape, seed=0):
    """Random voxels over the whole range of an integer @p dtype; normal * 100 for floats."""
    rng = np.random.default_rng(seed)
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return (rng.normal(size=shape) * 100).astype(dtype)
    info = np.iinfo(dtype)
    return rng.integers(info.min, info.max, size=shape, dtype=dtype, endpoint=True)


def entries(folder):
    """Every name in @p folder, hidden ones included (a temporary store is a dot-name)."""
    return sorted(os.listdir(folder))


def snapshot(store_path):
    """Each file of a store folder with its bytes: equal snapshots, untouched store."""
    root = Path(store_path)
    return {str(p.relative_to(root)): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


# Manifest fields that follow from the voxels, the geometry and the options alone (not from
# where the volume came from: source, sourceFormat, modality, metadata and files differ).
CONTENT_KEYS = ["dims", "spacingMm", "originMm", "direction", "brickSize", "chunkBricks",
                "channels", "compression", "background", "backgroundRange", "nanPolicy",
                "densityExactInFloat", "gradientEstimator", "sourceDType", "valueRange",
                "histogram", "levels"]


def same_content(a, b, keys=CONTENT_KEYS):
    """Asserts that two stores hold the same manifest content and the same voxels, level by
    level."""
    for key in keys:
        assert a.info.get(key) == b.info.get(key), f"manifest field {key!r} differs"
    assert a.levels == b.levels
    for level in range(a.levels):
        va, vb = a.level(level), b.level(level)
        assert va.shape == vb.shape
        assert np.array_equal(va, vb), f"level {level}: {np.count_nonzero(va != vb)} voxels differ"


# --- images --------------------------------------------------------------------------------------

def max_abs(a, b):
    assert a.shape == b.shape, f"{a.shape} vs {b.shape}"
    return float(np.max(np.abs(a.astype(np.float64) - b.astype(np.float64))))


def read_exr(path):
    """A single-part scanline OpenEXR file (NONE, RLE, ZIPS or ZIP compression; half, float or
    uint channels) as float32 (H, W, C): rows top to bottom, channels R, G, B, A first.

    Enough for what `volcast render -o X.exr` writes (OpenImageIO: float RGBA, ZIP) without an
    imaging module in Python."""
    data = Path(path).read_bytes()
    if data[:4] != b"\x76\x2f\x31\x01":
        raise ValueError(f"{path}: not an OpenEXR file")
    if data[5] & 0x1E:
        raise ValueError(f"{path}: tiled, deep, multi-part or long-name files are not read here")
    pos, attrs = 8, {}
    while data[pos] != 0:  # the header: name \0 type \0 size value
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        (size,) = struct.unpack_from("<i", data, type_end + 1)
        attrs[data[pos:name_end].decode()] = data[type_end + 5:type_end + 5 + size]
        pos = type_end + 5 + size
    pos += 1
    chlist, c, channels = attrs["channels"], 0, []
    while chlist[c] != 0:  # name \0 pixelType pLinear reserved[3] xSampling ySampling
        end = chlist.index(b"\0", c)
        ptype, _, xs, ys = struct.unpack_from("<iIii", chlist, end + 1)
        if (xs, ys) != (1, 1):
            raise ValueError(f"{path}: subsampled channels are not read here")
        channels.append((chlist[c:end].decode(), np.dtype({0: "<u4", 1: "<f2", 2: "<f4"}[ptype])))
        c = end + 17
    compression = attrs["compression"][0]
    lines = {0: 1, 1: 1, 2: 1, 3: 16}.get(compression)
    if lines is None:
        raise ValueError(f"{path}: EXR compression {compression} is not read here")
    xmin, ymin, xmax, ymax = struct.unpack("<4i", attrs["dataWindow"])
    width, height = xmax - xmin + 1, ymax - ymin + 1
    offsets = struct.unpack_from(f"<{(height + lines - 1) // lines}Q", data, pos)
    planes = {name: np.empty((height, width), np.float32) for name, _ in channels}
    line_bytes = width * sum(t.itemsize for _, t in channels)
    for off in offsets:
        y, size = struct.unpack_from("<ii", data, off)
        block = data[off + 8:off + 8 + size]
        n = min(lines, ymax + 1 - y)
        if compression != 0 and size < n * line_bytes:  # a block that would grow is kept raw
            if compression == 1:
                out, i = bytearray(), 0
                while i < len(block):
                    (count,) = struct.unpack_from("b", block, i)
                    if count < 0:
                        out += block[i + 1:i + 1 - count]
                        i += 1 - count
                    else:
                        out += block[i + 1:i + 2] * (count + 1)
                        i += 2
                t = np.frombuffer(bytes(out), np.uint8)
            else:
                t = np.frombuffer(zlib.decompress(block), np.uint8)
            # Undo the byte predictor, then the split into even and odd bytes.
            t = ((np.cumsum(t.astype(np.int64) - 128) + 128) % 256).astype(np.uint8)
            half = (len(t) + 1) // 2
            u = np.empty_like(t)
            u[0::2], u[1::2] = t[:half], t[half:]
            block = u.tobytes()
        at = 0
        for row in range(n):
            for name, t in channels:
                planes[name][y - ymin + row] = np.frombuffer(block, t, width, at)
                at += width * t.itemsize
    order = [c for c in "RGBA" if c in planes] + sorted(set(planes) - set("RGBA"))
    return np.stack([planes[c] for c in order], axis=-1)


def write_json(path, value):
    Path(path).write_text(json.dumps(value))
    return path


def write_metaimage(folder, name, array, spacing, origin, direction=None):
    """@p array ([z, y, x]) as NAME.raw and a MetaImage header NAME.mhd beside it; @p direction
    a 3x3 matrix whose columns are the index axes (MetaIO writes it column by column)."""
    types = {"uint8": "MET_UCHAR", "int8": "MET_CHAR", "uint16": "MET_USHORT",
             "int16": "MET_SHORT", "uint32": "MET_UINT", "int32": "MET_INT",
             "float32": "MET_FLOAT", "float64": "MET_DOUBLE"}
    folder = Path(folder)
    little = np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<"), copy=False)
    (folder / f"{name}.raw").write_bytes(little.tobytes())
    lines = ["NDims = 3",
             "DimSize = " + " ".join(str(n) for n in array.shape[::-1]),
             "ElementSpacing = " + " ".join(repr(float(v)) for v in spacing),
             "Offset = " + " ".join(repr(float(v)) for v in origin)]
    if direction is not None:
        columns = np.asarray(direction, dtype=np.float64).T.ravel()
        lines.append("TransformMatrix = " + " ".join(repr(float(v)) for v in columns))
    lines += [f"ElementType = {types[array.dtype.name]}", "ElementByteOrderMSB = False",
              f"ElementDataFile = {name}.raw"]
    header = folder / f"{name}.mhd"
    header.write_text("\n".join(lines) + "\n")
    return header
