import os
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str
__all__: list[str]

PathLike = Union[str, os.PathLike[str]]
Triple = Tuple[float, float, float]
Index3 = Tuple[int, int, int]
TransferFunctionSpec = Union["TransferFunction", Mapping[str, Any], PathLike]

class Error(RuntimeError):
    category: str

class Store:
    def __init__(self, path: PathLike) -> None: ...
    @property
    def path(self) -> str: ...
    @property
    def info(self) -> dict[str, Any]: ...
    @property
    def levels(self) -> int: ...
    @property
    def brick_size(self) -> int: ...
    def shape(self, level: int = 0) -> Index3: ...
    def level(self, level: int = 0) -> npt.NDArray[np.float32]: ...
    def region(
        self, level: int, lo: Sequence[int], hi: Sequence[int]
    ) -> npt.NDArray[np.float32]: ...
    def bricks(self, level: int = 0) -> list[dict[str, Any]]: ...

def open(path: PathLike) -> Store: ...

class TransferFunction:
    def __init__(self, spec: TransferFunctionSpec) -> None: ...
    @property
    def kind(self) -> str: ...
    @property
    def json(self) -> str: ...
    def to_dict(self) -> dict[str, Any]: ...

class Camera:
    def __init__(
        self,
        eye: Sequence[float],
        target: Sequence[float],
        up: Sequence[float] = (0.0, 0.0, 1.0),
        fov_y_deg: float = 30.0,
        orthographic_width: float = 0.0,
    ) -> None: ...
    @classmethod
    def orbit(
        cls,
        store: Union[Store, PathLike],
        azimuth: float = 0.0,
        elevation: float = 0.0,
        zoom: float = 1.0,
    ) -> Camera: ...
    @classmethod
    def from_json(cls, text_or_path: PathLike) -> Camera: ...
    @property
    def eye(self) -> list[float]: ...
    @property
    def target(self) -> list[float]: ...
    @property
    def up(self) -> list[float]: ...
    @property
    def fov_y_deg(self) -> float: ...
    @property
    def orthographic_width(self) -> float: ...
    @property
    def json(self) -> str: ...

class Renderer:
    store: Store
    def __init__(
        self,
        store: Union[Store, PathLike],
        tf: Optional[TransferFunctionSpec] = None,
        width: int = 512,
        height: Optional[int] = None,
        backend: str = "vulkan",
        **settings: Any,
    ) -> None: ...
    def render(
        self, camera: Optional[Camera] = None
    ) -> Tuple[npt.NDArray[np.float32], dict[str, Any]]: ...
    def set_transfer_function(self, tf: TransferFunctionSpec) -> None: ...

def render(
    store: Union[Store, PathLike],
    camera: Optional[Camera] = None,
    tf: Optional[TransferFunctionSpec] = None,
    width: int = 512,
    height: Optional[int] = None,
    backend: str = "vulkan",
    **settings: Any,
) -> Tuple[npt.NDArray[np.float32], dict[str, Any]]: ...

def convert(
    source: Union[PathLike, Sequence[PathLike], npt.NDArray[Any]],
    output: PathLike,
    *,
    spacing: Optional[Union[Sequence[float], str]] = None,
    origin: Optional[Sequence[float]] = None,
    affine: Optional[Union[npt.ArrayLike, Sequence[Sequence[float]]]] = None,
    progress: Optional[Callable[[float], None]] = None,
    **options: Any,
) -> Store: ...
