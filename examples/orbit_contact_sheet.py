#!/usr/bin/env python3
"""An orbit of eight views of a numpy volume, as one contact sheet (2 x 4 views, PNG).

    PYTHONPATH=build/release/python /usr/bin/python3 examples/orbit_contact_sheet.py [orbit.png]
        [--size 256] [--backend vulkan|reference]

The volume is an analytic phantom made with numpy; the PNG is written with zlib and struct
alone. See docs/python.md.
"""

import argparse
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

import volcast

# %% A phantom in HU, indexed [z, y, x]: a shell of bone around soft tissue holding two
# denser blobs, in air (the sparse background).


def phantom(n=96):
    c = (np.arange(n) - (n - 1) / 2) / (n / 2)  # -1 .. 1 along each axis
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt((x / 0.75) ** 2 + (y / 0.9) ** 2 + (z / 0.95) ** 2)
    volume = np.full((n, n, n), -1000, np.int16)
    volume[r < 0.9] = 1000  # the shell
    volume[r < 0.8] = 40  # soft tissue inside it
    volume[(x - 0.25) ** 2 + (y - 0.2) ** 2 + (z - 0.3) ** 2 < 0.04] = 300
    volume[(x + 0.3) ** 2 + (y + 0.25) ** 2 + (z + 0.2) ** 2 < 0.06] = 600
    return volume


# %% A transfer function as a dict (the JSON schema of `volcast render --tf`): the shell
# faint ivory, the soft tissue nearly clear, the blobs blue and orange. The blobs' peaks are
# narrow: the shell's edges, which pass through their values, stay clear.
TF = {
    "type": "data",
    "data": {"points": [
        {"x": 0, "rgba": [0.9, 0.6, 0.5, 0.0]},
        {"x": 40, "rgba": [0.9, 0.6, 0.5, 0.003]},
        {"x": 80, "rgba": [0.9, 0.6, 0.5, 0.0]},
        {"x": 260, "rgba": [0.3, 0.55, 1.0, 0.0]},
        {"x": 300, "rgba": [0.3, 0.55, 1.0, 0.6]},
        {"x": 340, "rgba": [0.3, 0.55, 1.0, 0.0]},
        {"x": 560, "rgba": [1.0, 0.6, 0.2, 0.0]},
        {"x": 600, "rgba": [1.0, 0.6, 0.2, 0.8]},
        {"x": 640, "rgba": [1.0, 0.6, 0.2, 0.0]},
        {"x": 900, "rgba": [0.95, 0.92, 0.85, 0.0]},
        {"x": 1000, "rgba": [0.95, 0.92, 0.85, 0.03]},
    ]},
    "shading": {"model": "phong", "ambient": 0.25, "diffuse": 0.7, "specular": 0.3,
                "shininess": 24},
}


# %% From premultiplied linear RGBA to an 8-bit sRGB PNG.


def to_srgb8(rgba):
    """Premultiplied linear RGBA over black is its RGB; encoded as 8-bit sRGB."""
    v = np.clip(rgba[..., :3], 0.0, 1.0)
    v = np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1 / 2.4) - 0.055)
    return np.round(v * 255).astype(np.uint8)


def write_png(path, rgb):
    """An 8-bit RGB image (H, W, 3) as a PNG: signature, IHDR, one IDAT, IEND."""
    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))
    height, width, _ = rgb.shape
    rows = b"".join(b"\0" + row.tobytes() for row in rgb)  # filter type 0 on every row
    Path(path).write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(rows, 9))
        + chunk(b"IEND", b""))


# %% Convert, render the orbit with one renderer (its atlas stays between views), and lay
# the views out in two rows of four.


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="orbit.png", help="the PNG to write")
    parser.add_argument("--size", type=int, default=256, help="pixels per view (square)")
    parser.add_argument("--backend", default="vulkan", choices=["vulkan", "reference"])
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as folder:
        store = volcast.convert(phantom(), Path(folder) / "phantom.volcast",
                                spacing=(1.0, 1.0, 1.0), background=-1000)
        print(f"converted {store.shape()} voxels into {store.levels} levels")
        # jitter: a per-pixel sample offset, no wood-grain rings; zoom: the phantom fills
        # more of each view than its bounding box's sphere.
        renderer = volcast.Renderer(store, tf=TF, width=args.size, backend=args.backend,
                                    jitter=True)
        views = []
        for i in range(8):
            camera = volcast.Camera.orbit(store, azimuth=45 * i, elevation=20, zoom=1.5)
            image, stats = renderer.render(camera)
            views.append(image)
            print(f"view {i}: azimuth {45 * i:3d}, level {stats['level']}, "
                  f"{stats['samples']} samples")

    rows = [np.concatenate(views[r * 4:r * 4 + 4], axis=1) for r in range(2)]
    write_png(args.output, to_srgb8(np.concatenate(rows, axis=0)))
    print(f"wrote {Path(args.output).resolve()}")


if __name__ == "__main__":
    main()
