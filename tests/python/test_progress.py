"""The progress callback of convert, and the GIL released during long calls."""

import threading
import time

import numpy as np
import pytest

import volcast
from conftest import sample_volume


def check_fractions(calls):
    assert calls, "the callback was never called"
    assert all(isinstance(f, float) for f in calls), calls
    assert all(0.0 <= f <= 1.0 for f in calls), calls
    assert all(a <= b for a, b in zip(calls, calls[1:])), f"not non-decreasing: {calls}"
    assert calls[-1] == 1.0, calls


def test_fractions_rise_to_one(tmp_path):
    # Enough voxels for calls before the end (they come at most every ~0.1 s).
    arr = sample_volume("uint8", (256, 256, 256), seed=31)
    calls = []
    store = volcast.convert(arr, tmp_path / "s.volcast", progress=calls.append)
    check_fractions(calls)
    assert store.shape() == arr.shape


def test_progress_of_a_path_source(tmp_path):
    calls = []
    volcast.convert("synthetic:shepp-logan:32", tmp_path / "s.volcast", progress=calls.append)
    check_fractions(calls)


def test_progress_must_be_callable(tmp_path):
    with pytest.raises(TypeError):
        volcast.convert(np.zeros((4, 4, 4), np.uint8), tmp_path / "s.volcast", progress=3)
    assert not (tmp_path / "s.volcast").exists()


class Ticker:
    """A Python thread that records the time every 5 ms: it can only run while no other thread
    holds the GIL."""

    def __init__(self):
        self.ticks = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self):
        while not self.stop.is_set():
            self.ticks.append(time.perf_counter())
            time.sleep(0.005)

    def during(self, call):
        self.thread.start()
        time.sleep(0.02)
        start = time.perf_counter()
        result = call()
        end = time.perf_counter()
        self.stop.set()
        self.thread.join()
        inside = [t for t in self.ticks if start + 0.01 < t < end - 0.01]
        return result, end - start, len(inside)


def check_gil_released(call, what):
    _, seconds, ticks = Ticker().during(call)
    if seconds < 0.1:
        pytest.skip(f"{what} took {seconds:.3f} s: too short to tell")
    # Held throughout, the ticker could not tick; released, it ticks every ~5 ms.
    assert ticks >= 0.2 * seconds / 0.005, f"{what}: {ticks} ticks in {seconds:.3f} s"


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    arr = sample_volume("int16", (256, 256, 256), seed=32)
    return arr, tmp_path_factory.mktemp("gil")


def test_gil_is_released_in_convert(big):
    arr, folder = big
    check_gil_released(lambda: volcast.convert(arr, folder / "a.volcast"), "convert")


def test_gil_is_released_in_level_and_region(big):
    arr, folder = big
    store = volcast.convert(arr, folder / "b.volcast")
    check_gil_released(lambda: store.level(0), "level")
    check_gil_released(lambda: store.region(0, (0, 0, 0), (256, 256, 256)), "region")


@pytest.mark.gpu
def test_gil_is_released_in_render(phantom):
    check_gil_released(lambda: volcast.render(phantom, width=160, height=160), "render")
