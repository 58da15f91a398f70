"""A conversion that fails, is refused or is interrupted leaves nothing behind."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import volcast
from conftest import entries, sample_volume, snapshot


@pytest.fixture
def out_dir(tmp_path):
    """An empty folder for the output alone: anything left in it is a stray."""
    folder = tmp_path / "out"
    folder.mkdir()
    return folder


def test_raw_file_too_short_for_its_dims(tmp_path, out_dir):
    raw = tmp_path / "short.raw"
    raw.write_bytes(bytes(1000))
    out = out_dir / "s.volcast"
    with pytest.raises(volcast.Error) as e:
        volcast.convert(raw, out, dims=(96, 96, 96), dtype="float32")
    assert str(raw) in str(e.value), str(e.value)
    assert "1000" in str(e.value), str(e.value)  # what the file holds
    assert not out.exists()
    assert entries(out_dir) == []


def test_nan_in_the_last_plane_fails_after_the_store_was_begun(out_dir):
    arr = sample_volume("float32", (40, 24, 24), seed=21)
    arr[-1, 5, 7] = np.nan  # found while the planes before it are already bricked
    out = out_dir / "s.volcast"
    with pytest.raises(volcast.Error) as e:
        volcast.convert(arr, out, brick_size=8)
    assert "nan" in str(e.value).lower(), str(e.value)
    assert not out.exists()
    assert entries(out_dir) == []


def test_an_existing_store_is_kept_without_force(out_dir):
    out = out_dir / "s.volcast"
    first = sample_volume("int16", (9, 10, 11), seed=22)
    second = sample_volume("int16", (9, 10, 11), seed=23)
    volcast.convert(first, out)
    before = snapshot(out)
    with pytest.raises(volcast.Error) as e:
        volcast.convert(second, out)
    assert str(out) in str(e.value) or out.name in str(e.value), str(e.value)
    assert "exists" in str(e.value), str(e.value)
    assert snapshot(out) == before
    assert np.array_equal(volcast.open(out).level(0), first.astype(np.float32))
    assert entries(out_dir) == ["s.volcast"]
    # force=True replaces it, and leaves nothing else either.
    replaced = volcast.convert(second, out, force=True)
    assert np.array_equal(replaced.level(0), second.astype(np.float32))
    assert entries(out_dir) == ["s.volcast"]


def test_an_existing_file_is_kept_without_force(out_dir):
    out = out_dir / "s.volcast"
    out.write_text("not a store")
    with pytest.raises(volcast.Error):
        volcast.convert(np.zeros((4, 4, 4), np.uint8), out)
    assert out.read_text() == "not a store"
    assert entries(out_dir) == ["s.volcast"]


def test_a_failed_forced_conversion_keeps_the_old_store(out_dir):
    out = out_dir / "s.volcast"
    first = sample_volume("float32", (9, 10, 11), seed=24)
    volcast.convert(first, out)
    before = snapshot(out)
    bad = sample_volume("float32", (30, 10, 11), seed=25)
    bad[-1, 0, 0] = np.inf
    with pytest.raises(volcast.Error):
        volcast.convert(bad, out, force=True)
    assert snapshot(out) == before
    assert entries(out_dir) == ["s.volcast"]


def test_an_exception_in_the_progress_callback_ends_the_conversion(out_dir):
    arr = sample_volume("uint8", (256, 256, 256), seed=26)
    out = out_dir / "s.volcast"
    calls = []

    class Stop(Exception):
        pass

    def progress(fraction):
        calls.append(fraction)
        raise Stop("enough")

    with pytest.raises(Stop, match="enough"):
        volcast.convert(arr, out, progress=progress)
    assert calls and calls[0] < 1.0  # raised while planes were still to come
    assert not out.exists()
    assert entries(out_dir) == []


# In a child interpreter: a KeyboardInterrupt that escaped would end this test session.
INTERRUPT = textwrap.dedent("""
    import os, signal, sys
    import numpy as np
    import volcast

    out = sys.argv[1]
    # 16 Mi voxels: several progress calls (the first one after ~0.1 s), hundreds of planes.
    arr = np.random.default_rng(0).integers(1, 255, size=(256, 256, 256), dtype=np.uint8)
    calls = []

    def progress(fraction):
        calls.append(fraction)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)

    try:
        volcast.convert(arr, out, progress=progress)
        print("returned", calls)
    except KeyboardInterrupt:
        print("KeyboardInterrupt", calls[0])
    print("handler", signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    print("exists", os.path.exists(out))
    # The interrupt does not linger: the next conversion runs to the end.
    volcast.convert(arr[:16, :16, :16], out + ".next")
    print("next", os.path.isdir(out + ".next"))
""")


def test_ctrl_c_raises_keyboard_interrupt_and_leaves_no_store(out_dir):
    out = out_dir / "s.volcast"
    r = subprocess.run([sys.executable, "-c", INTERRUPT, str(out)], capture_output=True,
                       text=True, timeout=120, env=os.environ.copy())
    report = f"exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}"
    assert r.returncode == 0, report
    lines = dict(line.split(" ", 1) for line in r.stdout.splitlines())
    assert "KeyboardInterrupt" in lines, report
    # Interrupted while planes were still to come, not at the final call.
    assert float(lines["KeyboardInterrupt"]) < 1.0, report
    assert lines["exists"] == "False", report
    assert lines["handler"] == "True", report  # Python's own SIGINT handler is back
    assert lines["next"] == "True", report
    assert entries(out_dir) == ["s.volcast.next"]
