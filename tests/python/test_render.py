"""volcast.render and volcast.Renderer: exactly the pixels `volcast render -o X.exr` writes."""

import json

import numpy as np
import pytest

import volcast
from conftest import TF_BONE, TF_SOFT, TF_THRESHOLDED, max_abs, read_exr, write_json

W, H = 48, 40
BACKENDS = [pytest.param("vulkan", marks=pytest.mark.gpu), "reference"]
# Stats that do not depend on timing: the same in both runs.
STABLE_STATS = ["backend", "device", "gradient", "width", "height", "level", "lod", "stepMm",
                "stepVoxels", "opacityUnitMm", "samples", "filter", "passes"]


def cli_render(cli, tmp_path, store, *args):
    """`volcast render STORE ARGS` as (image, stats)."""
    image, stats = tmp_path / "cli.exr", tmp_path / "cli-stats.json"
    cli("render", store.path, "-o", image, "--stats", stats, "--force", "-q", *args)
    return read_exr(image), json.loads(stats.read_text())


def check_same(py, cli_result):
    image, stats = py
    ref_image, ref_stats = cli_result
    assert image.dtype == np.float32 and image.shape == (H, W, 4)
    assert np.count_nonzero(image[..., 3] > 0) > 0.05 * W * H, "too little in view to compare"
    assert max_abs(image, ref_image) == 0.0
    assert np.array_equal(image, ref_image)
    assert set(stats) == set(ref_stats)
    for key in STABLE_STATS:
        if key in ref_stats:
            assert stats[key] == ref_stats[key], key
    if "bricks" in ref_stats:
        for key in ["volume", "visibleUnderTf", "inFrustum"]:
            assert stats["bricks"][key] == ref_stats["bricks"][key], key


@pytest.mark.parametrize("backend", BACKENDS)
def test_orbit_camera_and_tf_dict_equal_the_cli(tmp_path, cli, phantom, backend):
    camera = volcast.Camera.orbit(phantom, azimuth=30, elevation=15)
    py = volcast.render(phantom, camera, TF_SOFT, width=W, height=H, backend=backend)
    tf = write_json(tmp_path / "tf.json", TF_SOFT)
    check_same(py, cli_render(cli, tmp_path, phantom, "--width", W, "--height", H,
                              "--azimuth", 30, "--elevation", 15, "--tf", tf,
                              "--backend", backend))
    # The same view from the settings, a TransferFunction object and a store path.
    again = volcast.render(phantom.path, tf=volcast.TransferFunction(TF_SOFT), width=W,
                           height=H, backend=backend, azimuth=30, elevation=15)
    assert np.array_equal(again[0], py[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_scene_settings_equal_the_cli(tmp_path, cli, phantom, backend):
    # The built-in TF (tf=None), a zoomed orbit, and settings of every kind: a number, a
    # flag, a choice and a 4-tuple.
    py = volcast.render(phantom, width=W, height=H, backend=backend, azimuth=-60,
                        elevation=20, zoom=1.5, step=0.25, jitter=True, gradient="spherical",
                        sphere_samples=8, ert=0.9, background=(0.1, 0.2, 0.3, 1.0))
    check_same(py, cli_render(cli, tmp_path, phantom, "--width", W, "--height", H,
                              "--backend", backend, "--azimuth", -60, "--elevation", 20,
                              "--zoom", 1.5, "--step", 0.25, "--jitter", "--gradient",
                              "spherical", "--sphere-samples", 8, "--ert", 0.9,
                              "--background", "0.1,0.2,0.3,1"))
    # The background is under every pixel: the corners are it, premultiplied.
    assert np.array_equal(py[0][0, 0], np.float32([0.1, 0.2, 0.3, 1.0]))


CAMERAS = [
    {"eye": [40, -400, 120], "target": [0, 0, 10], "up": [0, 0, 1], "fovYDeg": 25},
    {"eye": [300, 0, 0], "target": [0, 0, 0], "up": [0, 0, 1], "orthographicWidth": 220},
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("spec", CAMERAS, ids=["perspective", "orthographic"])
def test_explicit_camera_equals_the_cli_camera_file(tmp_path, cli, phantom, backend, spec):
    camera = volcast.Camera(eye=spec["eye"], target=spec["target"], up=spec["up"],
                            fov_y_deg=spec.get("fovYDeg", 30.0),
                            orthographic_width=spec.get("orthographicWidth", 0.0))
    tf = write_json(tmp_path / "tf.json", TF_BONE)
    py = volcast.render(phantom, camera, tf, width=W, height=H, backend=backend)
    check_same(py, cli_render(cli, tmp_path, phantom, "--width", W, "--height", H,
                              "--camera", write_json(tmp_path / "camera.json", spec),
                              "--tf", tf, "--backend", backend))


def test_default_height_is_the_width(phantom):
    image, stats = volcast.render(phantom, width=24, backend="reference")
    assert image.shape == (24, 24, 4)
    assert stats["width"] == stats["height"] == 24


def test_rows_run_top_to_bottom(phantom):
    # Looking from anterior with +z up: raising the target moves the volume down the image.
    camera = volcast.Camera.orbit(phantom)
    low = volcast.Camera(camera.eye, (camera.target[0], camera.target[1], camera.target[2] + 60),
                         camera.up, camera.fov_y_deg)
    alpha = volcast.render(phantom, low, TF_BONE, width=W, height=H, backend="reference")[0][..., 3]
    rows = np.flatnonzero(alpha.sum(axis=1) > 0)
    assert rows.size and rows.mean() > H / 2 + 2, rows


# --- Renderer: the atlas and the state between frames --------------------------------------------

def fresh(store, camera, tf, backend, **settings):
    return volcast.render(store, camera, tf, width=W, height=H, backend=backend, **settings)


# The exact filter: a renderer that keeps its atlas puts bricks in other slots than a fresh
# one, and lavapipe's texture unit (what filter="auto" takes there) rounds coordinates
# differently per slot; the shader filter reads texels, wherever they are.
EXACT = {"lod": 0, "filter": "shader"}


@pytest.mark.parametrize("backend", BACKENDS)
def test_renderer_keeps_state_and_matches_fresh_renders(bricked_phantom, backend):
    store = bricked_phantom  # 512 bricks of 8^3 at level 0: the bone TF needs fewer of them
    camera = volcast.Camera.orbit(store, azimuth=30, elevation=15)
    r = volcast.Renderer(store, tf=TF_SOFT, width=W, height=H, backend=backend, **EXACT)
    a, sa = r.render(camera)
    b, sb = r.render(camera)
    assert np.array_equal(a, b)  # same camera, same frame
    assert np.array_equal(a, fresh(store, camera, TF_SOFT, backend, **EXACT)[0])

    # Exact, max abs 0: what the renderer loaded before and where it put it do not change
    # the image (the C++ suite holds VolumeRenderer to the same).
    r.set_transfer_function(TF_BONE)
    c, sc = r.render(camera)
    expected, se = fresh(store, camera, TF_BONE, backend, **EXACT)
    assert max_abs(c, expected) == 0.0
    assert max_abs(c, a) > 0.05  # the TF changed the image
    # Another kind of TF (another shader), from an object.
    r.set_transfer_function(volcast.TransferFunction(TF_THRESHOLDED))
    d, _ = r.render(camera)
    assert max_abs(d, fresh(store, camera, TF_THRESHOLDED, backend, **EXACT)[0]) == 0.0
    # Back to the first TF.
    r.set_transfer_function(TF_SOFT)
    assert np.array_equal(r.render(camera)[0], a)

    if backend == "vulkan":
        assert sa["level"] == sc["level"] == 0
        # The atlas stays between frames: nothing to upload for the same view again, and the
        # bone bricks were already resident after the soft TF.
        assert sa["bricks"]["uploaded"] > 0
        assert sb["bricks"]["uploaded"] == 0
        assert sc["bricks"]["visibleUnderTf"] == se["bricks"]["visibleUnderTf"]
        assert sc["bricks"]["visibleUnderTf"] < sa["bricks"]["visibleUnderTf"]
        assert sc["bricks"]["uploaded"] < se["bricks"]["uploaded"] / 2


@pytest.mark.gpu
def test_renderer_with_the_default_filter_stays_within_the_slot_round_off(bricked_phantom):
    store = bricked_phantom
    camera = volcast.Camera.orbit(store, azimuth=30, elevation=15)
    r = volcast.Renderer(store, tf=TF_SOFT, width=W, height=H, lod=0)
    r.render(camera)
    r.set_transfer_function(TF_BONE)
    image, stats = r.render(camera)
    expected, _ = fresh(store, camera, TF_BONE, "vulkan", lod=0)
    # Where auto is the texture unit (lavapipe, r32f) each differs from the exact filter by
    # up to 4.6e-5 (TestVulkan); 1.5e-5 measured here. Elsewhere auto is the exact filter.
    bound = 1e-4 if stats["filter"] == "hardware" else 0.0
    assert max_abs(image, expected) <= bound  # /*maxAbsError=*/1e-4 on lavapipe, else 0


@pytest.mark.gpu
def test_renderer_follows_the_camera(phantom):
    r = volcast.Renderer(phantom, tf=TF_SOFT, width=W, height=H, azimuth=30, elevation=15)
    default, _ = r.render()  # camera=None: the orbit of the settings
    assert np.array_equal(default, fresh(phantom, volcast.Camera.orbit(phantom, 30, 15),
                                         TF_SOFT, "vulkan")[0])
    side = volcast.Camera.orbit(phantom, azimuth=90)
    moved, _ = r.render(side)
    assert np.array_equal(moved, fresh(phantom, side, TF_SOFT, "vulkan")[0])
    assert max_abs(moved, default) > 0.01
