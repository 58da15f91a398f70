"""TransferFunction, Camera and the module's version."""

import json
import math

import pytest

import volcast
from conftest import REPO, TF_BONE, TF_SOFT, TF_THRESHOLDED, write_json


def test_version_is_the_cli_version(cli):
    assert isinstance(volcast.__version__, str) and volcast.__version__
    assert cli("--version").stdout.split() == ["volcast", volcast.__version__]


@pytest.mark.parametrize("name, kind", [
    ("ct-bone", "data"), ("ct-gradient", "gradient"), ("ct-skin-bone-thresholded", "thresholded"),
    ("ct-brain-2d", "2d-weighted"), ("mr-brain-curvature", "curvature")])
def test_transfer_function_from_a_file_equals_its_dict(name, kind):
    path = REPO / "tools" / "tf" / f"{name}.json"
    from_file = volcast.TransferFunction(path)
    from_str = volcast.TransferFunction(str(path))
    from_dict = volcast.TransferFunction(json.loads(path.read_text()))
    assert from_file.json == from_str.json == from_dict.json
    assert from_file.kind == from_dict.kind == kind == json.loads(path.read_text())["type"]
    # The canonical JSON is a fixed point: parsed again, it prints the same.
    assert volcast.TransferFunction(json.loads(from_file.json)).json == from_file.json


def test_transfer_function_kinds():
    assert volcast.TransferFunction(TF_BONE).kind == "data"
    assert volcast.TransferFunction(TF_SOFT).kind == "data"
    assert volcast.TransferFunction(TF_THRESHOLDED).kind == "thresholded"
    a, b = volcast.TransferFunction(TF_BONE).json, volcast.TransferFunction(TF_SOFT).json
    assert a != b


def test_transfer_function_json_keeps_the_values():
    tf = json.loads(volcast.TransferFunction(TF_BONE).json)
    assert tf["type"] == "data"
    points = tf["data"]["points"]
    assert [p["x"] for p in points] == [300, 1000]
    assert points[1]["rgba"] == [1, 1, 0.9, 0.9]


def test_camera_attributes_and_json_round_trip(tmp_path):
    c = volcast.Camera(eye=(1.5, -400, 20), target=(0, 0, 10), up=(0, 0, 1), fov_y_deg=25)
    assert tuple(c.eye) == (1.5, -400, 20)
    assert tuple(c.target) == (0, 0, 10)
    assert tuple(c.up) == (0, 0, 1)
    assert c.fov_y_deg == 25 and c.orthographic_width == 0
    spec = json.loads(c.json)
    assert spec["eye"] == [1.5, -400, 20] and spec["fovYDeg"] == 25
    again = volcast.Camera.from_json(c.json)
    assert again.json == c.json
    path = tmp_path / "camera.json"
    path.write_text(c.json)
    assert volcast.Camera.from_json(path).json == c.json
    assert volcast.Camera.from_json(str(path)).json == c.json
    ortho = volcast.Camera((300, 0, 0), (0, 0, 0), orthographic_width=220)
    assert tuple(ortho.up) == (0, 0, 1) and ortho.orthographic_width == 220
    assert json.loads(ortho.json)["orthographicWidth"] == 220
    assert volcast.Camera.from_json(ortho.json).orthographic_width == 220


def test_camera_defaults():
    c = volcast.Camera((0, -500, 0), (0, 0, 0))
    assert tuple(c.up) == (0, 0, 1)
    assert c.fov_y_deg == 30.0
    assert c.orthographic_width == 0.0


def test_orbit_camera_looks_at_the_volume_centre(phantom):
    # Level 0 spans voxel centres -100..100 mm on each axis (synthetic phantoms: 200 mm).
    info = phantom.info
    lo = [o - s / 2 for o, s in zip(info["originMm"], info["spacingMm"])]
    hi = [o + (n - 0.5) * s for o, n, s in zip(info["originMm"], info["dims"],
                                              info["spacingMm"])]
    centre = [(a + b) / 2 for a, b in zip(lo, hi)]
    front = volcast.Camera.orbit(phantom)
    for got, want in zip(front.target, centre):
        assert got == pytest.approx(want, abs=1e-9)
    # Azimuth 0 is anterior: the eye on -y of the centre, level with it.
    assert front.eye[1] < centre[1]
    assert front.eye[0] == pytest.approx(centre[0], abs=1e-9)
    assert front.eye[2] == pytest.approx(centre[2], abs=1e-9)
    # zoom > 1 moves closer along the same line; elevation raises the eye.
    def distance(c):
        return sum((e - t) ** 2 for e, t in zip(c.eye, c.target)) ** 0.5
    near = volcast.Camera.orbit(phantom, zoom=2)
    assert distance(near) == pytest.approx(distance(front) / 2)
    assert volcast.Camera.orbit(phantom, elevation=30).eye[2] > centre[2]
    side = volcast.Camera.orbit(phantom, azimuth=90)
    assert distance(side) == pytest.approx(distance(front))
    assert abs(side.eye[1] - centre[1]) < 1e-6 * distance(side)


def test_orbit_camera_keeps_every_digit(phantom):
    # The formula of `volcast render --azimuth A --elevation E --zoom Z` (src/render/Camera.h):
    # the bounding sphere (half the box diagonal) fills the 30 degree view, 1/zoom as far.
    info = phantom.info
    size = [n * s for n, s in zip(info["dims"], info["spacingMm"])]
    centre = [o + (n - 1) * s / 2 for o, n, s in zip(info["originMm"], info["dims"],
                                                  info["spacingMm"])]
    az, el, zoom = 12.3456789, -7.654321, 1.2345678
    distance = math.sqrt(sum(v * v for v in size)) / 2 / math.sin(math.radians(15)) / zoom
    a, e = math.radians(az), math.radians(el)
    direction = [math.sin(a) * math.cos(e), -math.cos(a) * math.cos(e), math.sin(e)]
    c = volcast.Camera.orbit(phantom, azimuth=az, elevation=el, zoom=zoom)
    for got, want in zip(c.eye, [m + d * distance for m, d in zip(centre, direction)]):
        assert got == pytest.approx(want, rel=0, abs=1e-9 * distance)


def test_camera_from_a_file_of_the_cli(tmp_path):
    spec = {"eye": [40, -400, 120], "target": [0, 0, 10], "up": [0, 0, 1], "fovYDeg": 25}
    c = volcast.Camera.from_json(write_json(tmp_path / "c.json", spec))
    assert tuple(c.eye) == (40, -400, 120) and c.fov_y_deg == 25
