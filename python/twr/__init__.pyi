"""Type stubs of the twr package (see twr/__init__.py for the documentation)."""

import os
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

from ._errors import (
    RigError as RigError,
    TwrError as TwrError,
    TwrFileError as TwrFileError,
    TwrFileNotFoundError as TwrFileNotFoundError,
    TwrInternalError as TwrInternalError,
    TwrValueError as TwrValueError,
)

__version__: str
DEFAULT_SLOPES: Tuple[float, ...]
MAX_SLOPE: float
PLAUSIBLE_FS: Tuple[float, float]
MAX_PLAY: int

_Path = Union[str, "os.PathLike[str]"]
_Array = Union[npt.ArrayLike, "Signals"]
_Window = Union[str, Tuple[str, float]]
_Detrend = Union[str, bool, None]
_F64 = npt.NDArray[np.float64]
_C128 = npt.NDArray[np.complex128]

class Signals:
    def __init__(
        self,
        data: npt.ArrayLike,
        fs: float,
        names: Optional[Sequence[str]] = ...,
        units: Optional[Sequence[str]] = ...,
    ) -> None: ...
    @property
    def data(self) -> _F64: ...
    @property
    def fs(self) -> float: ...
    @property
    def names(self) -> List[str]: ...
    @property
    def units(self) -> List[str]: ...
    @property
    def n_channels(self) -> int: ...
    @property
    def n_samples(self) -> int: ...
    @property
    def duration(self) -> float: ...
    def __len__(self) -> int: ...
    def __getitem__(self, name: str) -> _F64: ...
    def select(self, names: Sequence[str]) -> Signals: ...
    def __eq__(self, other: object) -> bool: ...

def read(path: _Path, fs: Optional[float] = ...) -> Signals: ...
def write(path: _Path, signals: Signals, binary: bool = False) -> None: ...
def psd(
    x: _Array,
    fs: Optional[float] = ...,
    block: int = ...,
    overlap: float = ...,
    window: _Window = ...,
    detrend: _Detrend = ...,
) -> Tuple[_F64, _F64]: ...
def csd(
    x: _Array,
    y: _Array,
    fs: Optional[float] = ...,
    block: int = ...,
    overlap: float = ...,
    window: _Window = ...,
    detrend: _Detrend = ...,
) -> Tuple[_F64, _C128]: ...

class Frf:
    freq: _F64
    H: _C128
    coherence: _F64
    ordinary_coherence: _F64
    condition: _F64
    averages: int
    estimator: str
    inputs: List[str]
    outputs: List[str]
    def __iter__(self) -> Iterator[np.ndarray]: ...

def frf(
    drive: _Array,
    response: _Array,
    fs: Optional[float] = ...,
    block: int = ...,
    overlap: float = ...,
    window: _Window = ...,
    estimator: str = ...,
    detrend: _Detrend = ...,
) -> Frf: ...
def metrics(
    target: Signals,
    response: Signals,
    band: Optional[Tuple[float, float]] = ...,
    normalise: Optional[Dict[str, str]] = ...,
    block: int = ...,
    damage: bool = ...,
    slopes: Optional[Sequence[float]] = ...,
) -> List[Dict[str, Any]]: ...

class Cycles:
    range: _F64
    mean: _F64
    count: _F64
    start: npt.NDArray[np.int64]
    end: npt.NDArray[np.int64]
    def __len__(self) -> int: ...
    def __iter__(self) -> Iterator[Tuple[float, float, float, int, int]]: ...
    @overload
    def damage(self, slope: float = ...) -> float: ...
    @overload
    def damage(self, slope: Sequence[float]) -> _F64: ...

def rainflow(x: _Array) -> Cycles: ...
@overload
def damage(x: _Array, slope: float = ...) -> float: ...
@overload
def damage(x: _Array, slope: Sequence[float]) -> _F64: ...
def damage_ratio(
    target: Signals, response: Signals, slopes: Sequence[float] = ...
) -> List[Dict[str, Any]]: ...
def level_crossings(
    x: _Array, levels: Optional[Sequence[float]] = ..., n: int = ...
) -> Tuple[_F64, npt.NDArray[np.int64]]: ...

class VirtualRig:
    @classmethod
    def preset(cls, name: str = ..., seed: int = ..., noise: bool = ...) -> VirtualRig: ...
    @classmethod
    def from_file(cls, path: _Path, seed: int = ..., noise: bool = ...) -> VirtualRig: ...
    @property
    def drive_channels(self) -> List[str]: ...
    @property
    def observed_channels(self) -> List[str]: ...
    @property
    def plays(self) -> int: ...
    @plays.setter
    def plays(self, n: int) -> None: ...
    def play(self, drive: Signals) -> Signals: ...
    def __call__(self, drive: Signals) -> Signals: ...

class Engine:
    @classmethod
    def from_config(
        cls,
        toml_text: str,
        target: Optional[Signals] = ...,
        base: _Path = ...,
        source: str = ...,
    ) -> Engine: ...
    @property
    def done(self) -> bool: ...
    @property
    def play(self) -> Optional[int]: ...
    def next_drive(self) -> Optional[Signals]: ...
    def submit(self, response: Signals) -> str: ...
    @property
    def history(self) -> List[Dict[str, Any]]: ...
    @property
    def stop(self) -> Optional[Dict[str, Any]]: ...

def run(config_path: _Path, rig: Any) -> Engine: ...

class OfflineSession:
    def __init__(self, folder: _Path) -> None: ...
    @classmethod
    def init(
        cls,
        config: _Path,
        folder: _Path,
        format: Optional[str] = ...,
        drive_units: Optional[str] = ...,
    ) -> "OfflineSession": ...
    @property
    def folder(self) -> "os.PathLike[str]": ...
    @property
    def awaiting(self) -> Optional[Dict[str, Any]]: ...
    def next(
        self,
        response: _Path,
        ignore_time: bool = ...,
        accept_config_change: bool = ...,
        accept_si_scale: bool = ...,
    ) -> Dict[str, Any]: ...
    def undo(self) -> Dict[str, Any]: ...
    def status(self) -> Dict[str, Any]: ...
