"""volcast: convert scans into sparse bricked stores and render them, from Python.

Arrays are indexed [z, y, x] (C order, x fastest: a raw file's layout, as SimpleITK's
GetArrayFromImage and napari). Geometry triples (spacing, origin, index boxes) are (x, y, z),
as on the command line and in the manifest. Keyword options are the options of the
`volcast convert` and `volcast render` commands with '-' written '_'. See docs/python.md.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _volcast
from ._volcast import Error

__version__ = _volcast.version()
__all__ = ["Error", "Store", "TransferFunction", "Camera", "Renderer", "convert", "open", "render"]

PathLike = Union[str, "os.PathLike[str]"]


def _options(command: str, function: str, options: Mapping[str, Any],
             reserved: Sequence[str] = ()) -> dict:
    """Keyword options as the command line's: flags True (absent when False), lists joined."""
    names = _volcast.option_names(command)
    out = {}
    for key, value in options.items():
        name = key.replace("_", "-")
        if name not in names or name in reserved:
            raise TypeError(f"{function}() got an unexpected keyword argument '{key}'")
        if not names[name]:
            if not isinstance(value, bool):
                raise TypeError(f"{function}(): {key} is a flag: True or False, not {value!r}")
            if value:
                out[name] = ""
            continue
        if value is None:
            continue
        if isinstance(value, (list, tuple, np.ndarray)):
            value = ("x" if name == "dims" else ",").join(str(v) for v in value)
        out[name] = str(value)
    return out


class Store:
    """A volcast store opened for reading (volcast.open)."""

    def __init__(self, path: PathLike):
        self._store = _volcast.Store(os.fspath(path))
        self._info: Optional[dict] = None

    @property
    def path(self) -> str:
        return self._store.path

    @property
    def info(self) -> dict:
        """The manifest as a dict (manifest.json: geometry, levels, channels, statistics)."""
        if self._info is None:
            self._info = json.loads(self._store.manifest_json())
        return self._info

    @property
    def levels(self) -> int:
        return self._store.levels

    @property
    def brick_size(self) -> int:
        return self._store.brick_size

    def shape(self, level: int = 0) -> Tuple[int, int, int]:
        """The (z, y, x) shape of a level's arrays."""
        x, y, z = self._store.dims(level)
        return (z, y, x)

    def level(self, level: int = 0) -> np.ndarray:
        """A whole level's density as float32 [z, y, x] (one copy; small volumes)."""
        return self._store.level(level)

    def region(self, level: int, lo: Sequence[int], hi: Sequence[int]) -> np.ndarray:
        """The density of the half-open index box lo..hi, each (x, y, z), as float32 [z, y, x]."""
        return self._store.region(level, tuple(int(v) for v in lo), tuple(int(v) for v in hi))

    def bricks(self, level: int = 0) -> list:
        """Per brick: index (bx, by, bz), empty, density_range, gradient_magnitude_range."""
        return self._store.bricks(level)

    def __repr__(self) -> str:
        return f"volcast.Store({self.path!r}, shape={self.shape()}, levels={self.levels})"


def open(path: PathLike) -> Store:  # noqa: A001 - the natural name, as h5py.File / zarr.open
    """Opens a store; raises volcast.Error naming the file when it is missing or damaged."""
    return Store(path)


class TransferFunction:
    """A transfer function from a dict (the JSON schema of --tf) or a path to such a file."""

    def __init__(self, spec: Union[Mapping[str, Any], PathLike, "TransferFunction"]):
        if isinstance(spec, TransferFunction):
            self._tf = spec._tf
        elif isinstance(spec, Mapping):
            self._tf = _volcast.TransferFunction.parse(json.dumps(spec), "transfer function dict")
        else:
            self._tf = _volcast.TransferFunction.load(os.fspath(spec))

    @property
    def kind(self) -> str:
        return self._tf.kind

    @property
    def json(self) -> str:
        return self._tf.json

    def to_dict(self) -> dict:
        return json.loads(self._tf.json)

    def __repr__(self) -> str:
        return f"volcast.TransferFunction(kind={self.kind!r})"


def _tf(tf: Any) -> Optional[TransferFunction]:
    return None if tf is None else TransferFunction(tf)


class Camera:
    """A pinhole (fov_y_deg) or orthographic (orthographic_width > 0, mm) camera in world mm."""

    def __init__(self, eye: Sequence[float], target: Sequence[float],
                 up: Sequence[float] = (0.0, 0.0, 1.0), fov_y_deg: float = 30.0,
                 orthographic_width: float = 0.0):
        self._camera = _volcast.Camera(tuple(map(float, eye)), tuple(map(float, target)),
                                       tuple(map(float, up)), float(fov_y_deg),
                                       float(orthographic_width))

    @classmethod
    def _wrap(cls, camera: Any) -> "Camera":
        self = cls.__new__(cls)
        self._camera = camera
        return self

    @classmethod
    def orbit(cls, store: Union[Store, PathLike], azimuth: float = 0.0, elevation: float = 0.0,
              zoom: float = 1.0) -> "Camera":
        """The view of `volcast render --azimuth A --elevation E --zoom Z` on this store."""
        s = store if isinstance(store, Store) else Store(store)
        return cls._wrap(_volcast.Camera.orbit(s._store, float(azimuth), float(elevation), float(zoom)))

    @classmethod
    def from_json(cls, text_or_path: Union[str, "os.PathLike[str]"]) -> "Camera":
        """From the JSON form of --camera: the text itself, or a path to it."""
        text = str(text_or_path)
        if not text.lstrip().startswith("{"):
            with builtins_open(text) as f:
                return cls._wrap(_volcast.Camera.parse(f.read(), text))
        return cls._wrap(_volcast.Camera.parse(text, "camera JSON"))

    eye = property(lambda self: self._camera.eye)
    target = property(lambda self: self._camera.target)
    up = property(lambda self: self._camera.up)
    fov_y_deg = property(lambda self: self._camera.fov_y_deg)
    orthographic_width = property(lambda self: self._camera.orthographic_width)
    json = property(lambda self: self._camera.json)

    def __repr__(self) -> str:
        return f"volcast.Camera({self.json})"


builtins_open = __builtins__["open"] if isinstance(__builtins__, dict) else __builtins__.open


class Renderer:
    """A renderer for one store, TF and scene options that keeps its GPU atlas between frames:
    camera changes render from resident bricks, TF changes keep them."""

    _RESERVED = ("output", "force", "stats", "tf", "camera", "width", "height", "backend", "quiet",
                 "verbose", "lod-error")

    def __init__(self, store: Union[Store, PathLike], tf: Any = None, width: int = 512,
                 height: Optional[int] = None, backend: str = "vulkan", **settings: Any):
        self._setup(store, tf, width, height, backend, settings, "Renderer")

    def _setup(self, store: Any, tf: Any, width: int, height: Optional[int], backend: str,
               settings: Mapping[str, Any], function: str) -> None:
        self.store = store if isinstance(store, Store) else Store(store)
        options = _options("render", function, settings, self._RESERVED)
        options["width"] = str(int(width))
        options["height"] = str(int(height if height is not None else width))
        options["backend"] = backend
        tfo = _tf(tf)  # None: the command line's built-in CT TF
        self._renderer = _volcast.Renderer(self.store._store, None if tfo is None else tfo._tf, options)

    def render(self, camera: Optional[Camera] = None) -> Tuple[np.ndarray, dict]:
        """(image, stats): float32 (H, W, 4) premultiplied linear RGBA, rows top to bottom, and
        what `volcast render --stats` writes. camera None: the orbit camera of the settings."""
        image, stats = self._renderer.render(None if camera is None else camera._camera)
        return image, json.loads(stats)

    def set_transfer_function(self, tf: Any) -> None:
        self._renderer.set_transfer_function(TransferFunction(tf)._tf)


def render(store: Union[Store, PathLike], camera: Optional[Camera] = None, tf: Any = None,
           width: int = 512, height: Optional[int] = None, backend: str = "vulkan",
           **settings: Any) -> Tuple[np.ndarray, dict]:
    """One image as `volcast render` makes it with the same options: (image, stats)."""
    renderer = Renderer.__new__(Renderer)
    renderer._setup(store, tf, width, height, backend, settings, "render")
    return renderer.render(camera)


def _geometry(spacing: Any, origin: Any, affine: Any):
    if affine is not None:
        if spacing is not None or origin is not None:
            raise _usage_error("convert(): give affine, or spacing and origin, not both")
        a = np.asarray(affine, dtype=np.float64)
        if a.shape != (4, 4):
            raise _usage_error(f"convert(): affine of shape {a.shape}: expected 4x4")
        columns = a[:3, :3]
        spacing = np.linalg.norm(columns, axis=0)
        if not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
            raise _usage_error("convert(): affine has a zero or non-finite column")
        direction = columns / spacing
        return tuple(spacing), tuple(a[:3, 3]), tuple(direction.reshape(9))
    spacing = (1.0, 1.0, 1.0) if spacing is None else tuple(float(v) for v in spacing)
    origin = (0.0, 0.0, 0.0) if origin is None else tuple(float(v) for v in origin)
    if len(spacing) != 3 or len(origin) != 3:
        raise _usage_error("convert(): spacing and origin are (x, y, z) triples")
    return spacing, origin, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def _usage_error(message: str) -> Exception:
    e = Error(message)
    e.category = "usage"
    return e


_PROMOTED = {np.dtype(np.bool_): np.uint8, np.dtype(np.float16): np.float32,
             np.dtype(np.int64): np.float64, np.dtype(np.uint64): np.float64}


def convert(source: Union[PathLike, Sequence[PathLike], np.ndarray], output: PathLike, *,
            spacing: Optional[Sequence[float]] = None, origin: Optional[Sequence[float]] = None,
            affine: Optional[Any] = None, progress: Optional[Callable[[float], None]] = None,
            **options: Any) -> Store:
    """Converts a scan (anything `volcast convert` takes: a path, a list of slice paths,
    "synthetic:shepp-logan:N") or a 3D numpy array [z, y, x] into a store at output.

    For arrays: spacing and origin (x, y, z) in mm, or a 4x4 index-to-world affine (its first
    column maps the x index). bool converts as uint8, float16 as float32, 64-bit integers as
    float64. progress(fraction) is called as the voxels are written. On any error, or Ctrl-C
    (KeyboardInterrupt), nothing is left at output."""
    output = os.fspath(output)
    if isinstance(source, np.ndarray):
        opts = _options("convert", "convert", options, ("output", "spacing", "quiet", "verbose", "json"))
        array = source
        if array.ndim != 3:
            raise _usage_error(f"array of {array.ndim} dimensions: expected 3, indexed [z, y, x]")
        if array.dtype in _PROMOTED:
            array = array.astype(_PROMOTED[array.dtype])
        elif array.dtype.kind not in "uif":
            raise _usage_error(f"convert(): array of dtype {array.dtype}: expected a numeric dtype")
        geometry = _geometry(spacing, origin, affine)
        _volcast.convert_array(np.ascontiguousarray(array), output, *geometry, opts, progress)
    else:
        if affine is not None or origin is not None:
            raise _usage_error("convert(): origin and affine are for arrays; a file brings its own")
        if spacing is not None:
            options["spacing"] = spacing
        opts = _options("convert", "convert", options, ("output", "quiet", "verbose", "json"))
        inputs = [os.fspath(p) for p in source] if isinstance(source, (list, tuple)) else [os.fspath(source)]
        _volcast.convert_paths(inputs, output, opts, progress)
    return Store(output)
