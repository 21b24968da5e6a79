"""twr: Time Waveform Replication for servo-hydraulic test rigs, from Python.

A thin layer over twr's Rust libraries (the same code as the ``twr`` command):

* :class:`Signals`, :func:`read`, :func:`write` -- multi-channel time histories, CSV
  and MTS RPC III files, SI units inside;
* :func:`psd`, :func:`csd`, :func:`frf` -- Welch spectra and FRF matrices (H1, H2, Hv)
  with coherences, agreeing with ``scipy.signal`` to rounding;
* :func:`metrics`, :func:`rainflow`, :func:`damage`, :func:`damage_ratio`,
  :func:`level_crossings` -- replication error and durability metrics;
* :class:`VirtualRig` -- the virtual servo-hydraulic table.

Arrays come in as anything numpy can read (lists, float32, non-contiguous views) and
are converted to contiguous float64; time histories are ``(channels, samples)``.
Errors are :class:`TwrError` subclasses that also derive from ``ValueError`` (bad
input, the message names the argument) or ``OSError`` (files).
"""

from __future__ import annotations

import json
import math
import numbers
import os
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _twr
from ._errors import (
    RigError,
    TwrError,
    TwrFileError,
    TwrFileNotFoundError,
    TwrInternalError,
    TwrValueError,
)

__version__ = _twr.__version__

__all__ = [
    "Signals",
    "read",
    "write",
    "psd",
    "csd",
    "frf",
    "Frf",
    "metrics",
    "rainflow",
    "Cycles",
    "damage",
    "damage_ratio",
    "level_crossings",
    "VirtualRig",
    "Engine",
    "run",
    "OfflineSession",
    "DEFAULT_SLOPES",
    "MAX_PLAY",
    "MAX_SLOPE",
    "PLAUSIBLE_FS",
    "TwrError",
    "TwrValueError",
    "TwrFileError",
    "TwrFileNotFoundError",
    "RigError",
    "TwrInternalError",
]

#: Basquin slopes reported side by side when none are given.
DEFAULT_SLOPES: Tuple[float, ...] = (3.0, 5.0, 8.0)

# ------------------------------------------------------------------ argument checks


def _as_float_array(x: Any, name: str, ndims: Tuple[int, ...]) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of one of ``ndims`` dimensions, finite."""
    if isinstance(x, Signals):
        x = x.data
    try:
        a = np.asarray(x)
    except (ValueError, TypeError) as e:
        raise TwrValueError(f"{name}: cannot be read as a numeric array ({e})") from None
    if a.dtype.kind not in "fiu":
        raise TwrValueError(
            f"{name}: must hold real numbers, got an array of dtype {a.dtype}"
        )
    if a.ndim not in ndims:
        want = " or ".join(f"{d}-D" for d in ndims)
        raise TwrValueError(f"{name}: must be a {want} array, got shape {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        at = where[0] if len(where) == 1 else where
        raise TwrValueError(f"{name}: non-finite value {a[where]} at index {at}")
    return a


def _as_2d(x: Any, name: str) -> np.ndarray:
    """``(channels, samples)``: a 1-D array is one channel."""
    a = _as_float_array(x, name, (1, 2))
    return a.reshape(1, -1) if a.ndim == 1 else a


def _as_1d(x: Any, name: str) -> np.ndarray:
    if isinstance(x, Signals):
        if x.n_channels != 1:
            raise TwrValueError(
                f"{name}: a Signals with {x.n_channels} channels was given where one "
                "channel is needed (pass signals[name])"
            )
        x = x.data[0]
    return _as_float_array(x, name, (1,))


def _positive(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TwrValueError(f"{name}: must be a number, got {v!r}")
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise TwrValueError(f"{name}: must be finite and positive, got {v}")
    return v


def _count(v: Any, name: str, least: int) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise TwrValueError(f"{name}: must be an integer, got {v!r}")
    if v < least:
        raise TwrValueError(f"{name}: must be at least {least}, got {v}")
    return int(v)


def _fraction(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TwrValueError(f"{name}: must be a number, got {v!r}")
    v = float(v)
    if not (0.0 <= v < 1.0):
        raise TwrValueError(f"{name}: must be a fraction in [0, 1), got {v}")
    return v


def _window(w: Any) -> str:
    """A window name, or a scipy-style ``("tukey", alpha)`` tuple."""
    if isinstance(w, str):
        return w
    if isinstance(w, tuple) and len(w) == 2 and w[0] == "tukey":
        return f"tukey:{float(w[1])}"
    raise TwrValueError(
        f"window: must be a name (hann, hamming, flattop, rect, tukey, tukey:ALPHA) "
        f"or ('tukey', alpha), got {w!r}"
    )


def _detrend(d: Any) -> str:
    if d is False or d is None:
        return "none"
    if isinstance(d, str):
        return d
    raise TwrValueError(f"detrend: must be 'none', 'mean' (or 'constant') or False, got {d!r}")


#: The largest Basquin slope accepted (twr's Rust core: ``durability::MAX_SLOPE``).
MAX_SLOPE: float = _twr.MAX_SLOPE


#: The sample rates a time history can have, Hz (twr's readers:
#: ``twr_formats::PLAUSIBLE_FS``): far around any servo-hydraulic acquisition.
PLAUSIBLE_FS: Tuple[float, float] = tuple(_twr.PLAUSIBLE_FS)

#: The largest play number of a :class:`VirtualRig` (``twr_rig::MAX_PLAY``): play k
#: draws noise streams 5 k + j, which must not wrap onto another play's.
MAX_PLAY: int = _twr.MAX_PLAY


def _sample_rate(v: Any, name: str = "fs") -> float:
    """A sample rate, Hz: finite, positive and within :data:`PLAUSIBLE_FS`."""
    fs = _positive(v, name)
    lo, hi = PLAUSIBLE_FS
    if not lo <= fs <= hi:
        raise TwrValueError(
            f"{name}: a sample rate of {fs:g} Hz is outside the {lo:g}-{hi:g} Hz a time "
            "history can have (a time base in ms or us read as s? a mistyped rate?)"
        )
    return fs


def _slopes(slope: Any) -> List[float]:
    vals = [slope] if isinstance(slope, numbers.Real) else list(slope)
    if not vals:
        raise TwrValueError("slope: at least one Basquin slope is needed")
    ms = [_positive(m, "slope") for m in vals]
    for m in ms:
        if m > MAX_SLOPE:
            raise TwrValueError(
                f"slope: must be at most {MAX_SLOPE:g} (S-N curves have slopes of about 3 to 15), got {m}"
            )
    return ms


def _same_length(a: np.ndarray, b: np.ndarray, an: str, bn: str) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise TwrValueError(f"{bn}: has {b.shape[-1]} samples but {an} has {a.shape[-1]}")


def _fs_of(x: Any, fs: Any, name: str) -> float:
    """The sample rate: ``fs`` if given, else the ``Signals``' own."""
    if fs is None:
        if isinstance(x, Signals):
            return x.fs
        raise TwrValueError(f"fs: the sample rate is needed when {name} is not a twr.Signals")
    fs = _sample_rate(fs)
    if isinstance(x, Signals) and fs != x.fs:
        raise TwrValueError(f"fs: {fs} Hz given but {name} is sampled at {x.fs} Hz")
    return fs


# ------------------------------------------------------------------ time histories


class Signals:
    """A multi-channel time history sampled at one rate, in SI units.

    Parameters
    ----------
    data : array_like, shape (channels, samples) or (samples,)
        Samples; converted to a contiguous float64 copy (a 1-D array is one channel).
    fs : float
        Sample rate, Hz.
    names : sequence of str, optional
        One unique, non-empty name per channel (default ``ch0``, ``ch1``, ...).
    units : sequence of str, optional
        One unit per channel (default empty: unitless or unknown).

    Attributes
    ----------
    data : numpy.ndarray
        ``(channels, samples)`` float64, read-only (copy it to modify).
    fs : float
        Sample rate, Hz.
    names, units : list of str
    """

    __slots__ = ("_data", "_fs", "_names", "_units")

    def __init__(
        self,
        data: Any,
        fs: float,
        names: Optional[Sequence[str]] = None,
        units: Optional[Sequence[str]] = None,
    ) -> None:
        a = np.array(_as_2d(data, "data"), dtype=np.float64, order="C", copy=True)
        fs = _sample_rate(fs)
        n = a.shape[0]
        names = [f"ch{i}" for i in range(n)] if names is None else list(names)
        units = [""] * n if units is None else list(units)
        if isinstance(names, str) or len(names) != n:
            raise TwrValueError(f"names: {len(names)} names were given for {n} channels")
        if len(units) != n:
            raise TwrValueError(f"units: {len(units)} units were given for {n} channels")
        for what, seq in (("names", names), ("units", units)):
            for v in seq:
                if not isinstance(v, str):
                    raise TwrValueError(f"{what}: must be strings, got {v!r}")
        for i, nm in enumerate(names):
            if not nm.strip():
                raise TwrValueError(f"names: the name of channel {i} is empty")
        dup = sorted({nm for nm in names if names.count(nm) > 1})
        if dup:
            raise TwrValueError(f"names: channel name '{dup[0]}' appears more than once")
        a.setflags(write=False)
        self._data, self._fs, self._names, self._units = a, fs, names, units

    @classmethod
    def _from_parts(cls, parts: Tuple[np.ndarray, float, List[str], List[str]]) -> "Signals":
        data, fs, names, units = parts
        s = cls.__new__(cls)
        data.setflags(write=False)
        s._data, s._fs, s._names, s._units = data, float(fs), list(names), list(units)
        return s

    def _parts(self) -> Tuple[np.ndarray, float, List[str], List[str]]:
        return self._data, self._fs, self._names, self._units

    @property
    def data(self) -> np.ndarray:
        """Samples, ``(channels, samples)`` float64, read-only."""
        return self._data

    @property
    def fs(self) -> float:
        """Sample rate, Hz."""
        return self._fs

    @property
    def names(self) -> List[str]:
        """Channel names (a copy)."""
        return list(self._names)

    @property
    def units(self) -> List[str]:
        """Channel units (a copy)."""
        return list(self._units)

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return self._data.shape[0]

    @property
    def n_samples(self) -> int:
        """Number of samples per channel."""
        return self._data.shape[1]

    @property
    def duration(self) -> float:
        """Duration, s (samples / fs)."""
        return self.n_samples / self._fs

    def __len__(self) -> int:
        """Number of samples per channel."""
        return self.n_samples

    def __getitem__(self, name: str) -> np.ndarray:
        """The samples of the channel called ``name`` (read-only 1-D view)."""
        try:
            return self._data[self._names.index(name)]
        except ValueError:
            raise KeyError(
                f"no channel named {name!r} (channels are: {', '.join(self._names)})"
            ) from None

    def select(self, names: Sequence[str]) -> "Signals":
        """The channels ``names``, in that order."""
        rows = []
        for nm in names:
            if nm not in self._names:
                raise TwrValueError(
                    f"names: no channel named {nm!r} (channels are: {', '.join(self._names)})"
                )
            rows.append(self._names.index(nm))
        return Signals(
            self._data[rows], self._fs, list(names), [self._units[i] for i in rows]
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Signals):
            return NotImplemented
        return (
            self._fs == other._fs
            and self._names == other._names
            and self._units == other._units
            and np.array_equal(self._data, other._data)
        )

    def __repr__(self) -> str:
        chans = ", ".join(
            f"{n} [{u}]" if u else n for n, u in zip(self._names, self._units)
        )
        return (
            f"Signals({self.n_channels} channels x {self.n_samples} samples at "
            f"{self._fs:g} Hz: {chans})"
        )


def read(path: Union[str, "os.PathLike[str]"], fs: Optional[float] = None) -> Signals:
    """Reads a time history: CSV, MTS RPC III (``.rsp``, ``.drv``, ``.tim``) or a
    universal file (``.uff``, ``.unv``: dataset 58 time responses, ASCII or binary 58b) by
    extension. Known engineering units are converted to SI (mm -> m, deg -> rad,
    g -> m/s^2, kN -> N, bar -> Pa, ...).

    ``fs`` (Hz) is needed for a CSV file without a ``time`` column.
    Raises :class:`TwrFileNotFoundError` / :class:`TwrFileError` (``OSError``).
    """
    fs = None if fs is None else _sample_rate(fs)
    return Signals._from_parts(_twr.read(os.fspath(path), fs))


def write(path: Union[str, "os.PathLike[str]"], signals: Signals, binary: bool = False) -> None:
    """Writes ``signals`` to ``path`` (CSV, RPC III or UFF 58 by extension) atomically: a
    temporary file renamed into place, so a failure leaves no partial file.
    Values are written in the SI units the Signals carry. ``binary=True`` writes a
    universal file as binary dataset 58b (little-endian doubles: every bit of each
    value); for another kind it raises :class:`TwrValueError` and writes nothing."""
    if not isinstance(signals, Signals):
        raise TwrValueError(f"signals: must be a twr.Signals, got {type(signals).__name__}")
    _twr.write(os.fspath(path), *signals._parts(), _bool(binary, "binary"))


# ------------------------------------------------------------------ spectra and FRF


def psd(
    x: Any,
    fs: Optional[float] = None,
    block: int = 2048,
    overlap: float = 0.5,
    window: Any = "hann",
    detrend: Any = "none",
) -> Tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density by Welch's method (``scipy.signal.welch``
    with ``scaling='density'``): ``(freq, Pxx)``.

    ``x`` is ``(samples,)``, ``(channels, samples)`` or a :class:`Signals` (then ``fs``
    may be left out). ``Pxx`` is ``(lines,)`` or ``(channels, lines)`` in unit^2/Hz;
    ``freq`` in Hz, ``block // 2 + 1`` lines. ``overlap`` is a fraction of ``block``.
    Note the default ``detrend='none'`` (scipy's default is ``'constant'``).
    """
    fs = _fs_of(x, fs, "x")
    one = not isinstance(x, Signals) and np.ndim(x) == 1
    a = _as_2d(x, "x")
    f, p = _twr.psd(
        a, fs, _count(block, "block", 2), _fraction(overlap, "overlap"),
        _window(window), _detrend(detrend),
    )
    return f, (p[0] if one else p)


def csd(
    x: Any,
    y: Any,
    fs: Optional[float] = None,
    block: int = 2048,
    overlap: float = 0.5,
    window: Any = "hann",
    detrend: Any = "none",
) -> Tuple[np.ndarray, np.ndarray]:
    """Cross spectral density by Welch's method, scipy's convention
    (``scipy.signal.csd(x, y)``: conj(X) Y, density scaling): ``(freq, Pxy)``.

    With 1-D ``x`` and ``y``, ``Pxy`` is ``(lines,)``; otherwise ``x`` is
    ``(nx, samples)``, ``y`` is ``(ny, samples)`` and ``Pxy[line, j, i] = csd(x_i,
    y_j)``, shape ``(lines, ny, nx)`` (the FRF's ``(outputs, inputs)`` layout).
    """
    fs = _fs_of(x, fs, "x")
    one = (
        not isinstance(x, Signals) and not isinstance(y, Signals)
        and np.ndim(x) == 1 and np.ndim(y) == 1
    )
    a, b = _as_2d(x, "x"), _as_2d(y, "y")
    _same_length(a, b, "x", "y")
    f, s = _twr.csd(
        a, b, fs, _count(block, "block", 2), _fraction(overlap, "overlap"),
        _window(window), _detrend(detrend),
    )
    return f, (s[:, 0, 0] if one else s)


class Frf:
    """An FRF matrix estimate; unpacks as ``freq, H, coherence = twr.frf(...)``.

    Attributes
    ----------
    freq : ndarray (lines,)
        Line frequencies, Hz.
    H : ndarray (lines, outputs, inputs), complex128
        Response unit per drive unit.
    coherence : ndarray (lines, outputs)
        Multiple coherence of each output on all inputs, in [0, 1].
    ordinary_coherence : ndarray (lines, outputs, inputs)
        ``|S_xy|^2 / (S_xx S_yy)`` per pair.
    condition : ndarray (lines,)
        2-norm condition number of the input spectral matrix S_xx (inf if singular).
    averages : int
        Number of Welch segments averaged.
    estimator : str
        ``"H1"``, ``"H2"`` or ``"Hv"``.
    inputs, outputs : list of str
        Channel names (from Signals, else ``u0.., y0..``).
    """

    __slots__ = (
        "freq", "H", "coherence", "ordinary_coherence", "condition", "averages",
        "estimator", "inputs", "outputs",
    )

    def __init__(self, parts: tuple, estimator: str, inputs: List[str], outputs: List[str]):
        (self.freq, self.H, self.coherence, self.ordinary_coherence, self.condition,
         self.averages) = parts
        self.estimator, self.inputs, self.outputs = estimator, inputs, outputs

    def __iter__(self) -> Iterator[np.ndarray]:
        """``freq, H, coherence``."""
        return iter((self.freq, self.H, self.coherence))

    def __repr__(self) -> str:
        lines, no, ni = self.H.shape
        return (
            f"Frf({self.estimator}, {no} outputs x {ni} inputs, {lines} lines, "
            f"{self.averages} averages)"
        )


def frf(
    drive: Any,
    response: Any,
    fs: Optional[float] = None,
    block: int = 2048,
    overlap: float = 0.5,
    window: Any = "hann",
    estimator: str = "H1",
    detrend: Any = "none",
) -> Frf:
    """FRF matrix of ``response`` to ``drive`` from Welch cross spectra.

    ``drive`` is ``(inputs, samples)``, ``response`` ``(outputs, samples)`` (1-D: one
    channel) or :class:`Signals`. ``estimator`` is ``"H1"`` (S_yx S_xx^-1, noise on the
    outputs), ``"H2"`` (square systems, noise on the inputs) or ``"Hv"``. Returns an
    :class:`Frf`; ``H1 = Pxy / Pxx`` of :func:`csd`/:func:`psd` for one input.
    """
    fs = _fs_of(drive, fs, "drive")
    if isinstance(response, Signals) and response.fs != fs:
        raise TwrValueError(
            f"response: sampled at {response.fs} Hz but the drive at {fs} Hz"
        )
    d, r = _as_2d(drive, "drive"), _as_2d(response, "response")
    _same_length(d, r, "drive", "response")
    if not isinstance(estimator, str):
        raise TwrValueError(f"estimator: must be 'H1', 'H2' or 'Hv', got {estimator!r}")
    names = lambda s, p, n: s.names if isinstance(s, Signals) else [f"{p}{k}" for k in range(n)]  # noqa: E731
    inputs = names(drive, "u", d.shape[0])
    # The core refuses an input that is never excited, by the name the Frf would give.
    parts = _twr.frf(
        d, r, fs, _count(block, "block", 2), _fraction(overlap, "overlap"),
        _window(window), _detrend(detrend), estimator, inputs,
    )
    est = {"h1": "H1", "h2": "H2", "hv": "Hv"}[estimator.strip().lower()]
    return Frf(parts, est, inputs, names(response, "y", r.shape[0]))


# ------------------------------------------------------------------ metrics, durability


def _signals_arg(s: Any, name: str) -> Signals:
    if not isinstance(s, Signals):
        raise TwrValueError(f"{name}: must be a twr.Signals (channels are matched by name)")
    return s


def metrics(
    target: Signals,
    response: Signals,
    band: Optional[Tuple[float, float]] = None,
    normalise: Optional[Dict[str, str]] = None,
    block: int = 2048,
    damage: bool = False,
    slopes: Optional[Sequence[float]] = None,
) -> List[Dict[str, Any]]:
    """Error metrics of ``response`` against ``target`` per target channel (matched by
    name; the response may carry more channels), as ``twr metrics`` prints them.

    Each entry: ``channel``, ``target_rms``, ``response_rms``, ``relative_rms_error``
    (rms(t - r) / rms of the normalising channel), ``normalised_by``,
    ``signal_rms_error`` (paper eq. 1), ``peak_error``, ``max_asd_error_db`` (None if
    the record is shorter than ``block``); fractions, not percent. With ``damage=True``
    (or ``slopes``) also ``damage``: one ``{slope, damage_target, damage_response,
    damage_ratio}`` per Basquin slope (default 3, 5, 8; an infinite ratio is None).

    ``band=(lo, hi)`` Hz limits every metric; ``normalise={"P": "Z"}`` normalises P's
    relative rms error by Z's target rms (the paper's pitch-by-Z).
    """
    t, r = _signals_arg(target, "target"), _signals_arg(response, "response")
    if band is not None:
        lo, hi = band
        band = (float(lo), float(hi))
    norm = [] if normalise is None else [(str(k), str(v)) for k, v in dict(normalise).items()]
    sl = None
    if damage or slopes is not None:
        sl = _slopes(DEFAULT_SLOPES if slopes is None else slopes)
    text = _twr.metrics_json(
        t.data, t.fs, t.names, r.data, r.fs, r.names, band, norm,
        _count(block, "block", 2), sl,
    )
    return json.loads(text)


class Cycles:
    """Rainflow cycles, in the order ``rainflow.extract_cycles`` yields them.

    Iterating gives ``(range, mean, count, start, end)`` tuples like
    ``rainflow.extract_cycles``. Attributes are numpy arrays of one entry per cycle:
    ``range`` (peak to valley), ``mean``, ``count`` (1.0 full, 0.5 half), ``start`` and
    ``end`` (sample indices of the two reversals).
    """

    __slots__ = ("range", "mean", "count", "start", "end")

    def __init__(self, parts: tuple) -> None:
        self.range, self.mean, self.count, self.start, self.end = parts

    def __len__(self) -> int:
        return len(self.range)

    def __iter__(self) -> Iterator[Tuple[float, float, float, int, int]]:
        for k in range(len(self.range)):
            yield (
                float(self.range[k]), float(self.mean[k]), float(self.count[k]),
                int(self.start[k]), int(self.end[k]),
            )

    def damage(self, slope: Union[float, Sequence[float]] = 3.0) -> Union[float, np.ndarray]:
        """Pseudo-damage ``sum count * range**slope`` of these cycles."""
        ms = _slopes(slope)
        d = np.array([np.sum(self.count * self.range**m) for m in ms])
        return float(d[0]) if isinstance(slope, numbers.Real) else d

    def __repr__(self) -> str:
        full = int(np.sum(self.count == 1.0))
        return f"Cycles({full} full, {len(self) - full} half)"


def rainflow(x: Any) -> Cycles:
    """Rainflow cycles of a 1-D history (ASTM E1049-85 section 5.4.4; the residue
    counted as half cycles), cycle for cycle those of ``rainflow.extract_cycles``."""
    return Cycles(_twr.rainflow(_as_1d(x, "x")))


def damage(x: Any, slope: Union[float, Sequence[float]] = 3.0) -> Union[float, np.ndarray]:
    """Pseudo-damage ``D = sum n_i S_i**m`` of a 1-D history over its rainflow cycles:
    ``S_i`` the cycle's range (peak to valley, not amplitude), ``n_i`` 1 or 0.5, ``m``
    the Basquin slope. A float for one slope, an array for a sequence of slopes."""
    d = np.array(_twr.damage(_as_1d(x, "x"), _slopes(slope)))
    return float(d[0]) if isinstance(slope, numbers.Real) else d


def damage_ratio(
    target: Signals, response: Signals, slopes: Sequence[float] = DEFAULT_SLOPES
) -> List[Dict[str, Any]]:
    """Pseudo-damage ratio response/target per target channel (matched by name) and
    Basquin slope: ``[{channel, slopes: [{slope, damage_target, damage_response,
    damage_ratio}]}]``. A ratio of 0/0 is 0; x/0 is infinite (None)."""
    t, r = _signals_arg(target, "target"), _signals_arg(response, "response")
    _same_length(t.data, r.data, "target", "response")
    return json.loads(_twr.damage_ratio_json(t.data, t.names, r.data, r.names, _slopes(slopes)))


def level_crossings(
    x: Any, levels: Optional[Sequence[float]] = None, n: int = 32
) -> Tuple[np.ndarray, np.ndarray]:
    """Up-crossing counts of a 1-D history: ``(levels, counts)``, ``counts[k]`` the
    number of sample pairs with ``x[i] < levels[k] <= x[i+1]``.

    Default grid: ``n`` levels at the centres of ``n`` equal bins over ``[min, max]``
    of ``x``; to compare a response with its target, pass the target's levels."""
    a = _as_1d(x, "x")
    if levels is None:
        lv = _twr.level_grid(a, _count(n, "n", 1))
    else:
        lv = [float(v) for v in _as_float_array(levels, "levels", (1,))]
    return np.array(lv), np.array(_twr.level_crossings(a, lv), dtype=np.int64)


# ------------------------------------------------------------------ the virtual rig


class VirtualRig:
    """The virtual 2-DOF servo-hydraulic table (MODEL.md): drives ``a1``, ``a2``
    (actuator position references), responses its measured channels.

    Make one with :meth:`preset` or :meth:`from_file`; :meth:`play` a drive
    :class:`Signals` to get the response. Noise (when on) is seeded: play ``k`` of a
    rig made with ``seed`` draws from stream ``k``, as in ``twr simulate``.
    """

    __slots__ = ("_rig",)

    def __init__(self, _native: Any) -> None:
        self._rig = _native

    @classmethod
    def preset(cls, name: str = "F", seed: int = 0, noise: bool = False) -> "VirtualRig":
        """A preset condition of the paper: ``B`` (perfect), ``C`` (valve span
        mismatch), ``D`` (valve gain mismatch), ``E``, ``E-prime`` (LVDT calibration
        error), ``F`` (5 % force-centre offset). ``noise=True`` switches the sensor and
        hydraulic noise on."""
        return cls(_twr._VirtualRig.preset(str(name), _count(seed, "seed", 0), bool(noise)))

    @classmethod
    def from_file(
        cls, path: Union[str, "os.PathLike[str]"], seed: int = 0, noise: bool = False
    ) -> "VirtualRig":
        """A rig from a TOML rig file (``crates/twr-rig/RIG_FILE.md``)."""
        p = os.fspath(path)
        try:
            with open(p, encoding="utf-8") as f:
                text = f.read()
        except FileNotFoundError:
            raise TwrFileNotFoundError(f"{p}: no such rig file") from None
        except OSError as e:
            raise TwrFileError(f"{p}: cannot read the rig file ({e})") from None
        return cls(_twr._VirtualRig.from_toml(text, p, _count(seed, "seed", 0), bool(noise)))

    @property
    def drive_channels(self) -> List[str]:
        """Names of the drive channels, in the order a drive carries them."""
        return self._rig.drive_channels()

    @property
    def observed_channels(self) -> List[str]:
        """Names of the channels a response carries."""
        return self._rig.observed_channels()

    @property
    def plays(self) -> int:
        """Number of plays so far (the noise stream of the next play)."""
        return self._rig.plays

    @plays.setter
    def plays(self, n: int) -> None:
        n = _count(n, "plays", 0)
        if n > MAX_PLAY:
            raise TwrValueError(
                f"plays: must be at most MAX_PLAY = 2**{MAX_PLAY.bit_length() - 1}, got {n}"
            )
        self._rig.plays = n

    def play(self, drive: Signals) -> Signals:
        """Plays ``drive`` (channels exactly :attr:`drive_channels`, in metres) and
        returns the response, same rate and length. Raises :class:`RigError` if the rig
        refuses the drive."""
        if not isinstance(drive, Signals):
            raise TwrValueError(f"drive: must be a twr.Signals, got {type(drive).__name__}")
        return Signals._from_parts(self._rig.play(*drive._parts()))

    def __call__(self, drive: Signals) -> Signals:
        """Same as :meth:`play`: a rig is a callable from drive to response."""
        return self.play(drive)

    def __repr__(self) -> str:
        return (
            f"VirtualRig(drives {self.drive_channels}, observes {self.observed_channels}, "
            f"{self.plays} plays)"
        )


# ------------------------------------------------------------------ the TWR engine


class Engine:
    """The TWR engine step by step, for any rig driven from Python.

    >>> eng = twr.Engine.from_config(toml_text)          # or target=Signals
    >>> while not eng.done:
    ...     drive = eng.next_drive()
    ...     eng.submit(my_rig(drive))
    >>> eng.history[-1]["errors"]

    The configuration is a ``twr run`` configuration (TOML text): strategy, ``[space]``
    (or the ``[rig]`` preset whose channels it describes), ``[target]``, ``[si]``,
    ``[iteration]``, ``[limits]``, ``robust``. :attr:`play` is the number of the pending
    play (0 the identification, 100 + n update n), what ``twr run`` seeds the virtual
    rig's noise with: set ``VirtualRig.plays`` to it to reproduce ``twr run`` bit for bit.
    """

    __slots__ = ("_eng", "_play")

    def __init__(self, _native: Any) -> None:
        self._eng = _native
        self._play: Optional[int] = None

    @classmethod
    def from_config(
        cls,
        toml_text: str,
        target: Optional[Signals] = None,
        base: Union[str, "os.PathLike[str]"] = ".",
        source: str = "configuration",
    ) -> "Engine":
        """An engine from the text of a run configuration. ``target`` replaces the
        configuration's ``[target]``; relative paths in the configuration are taken from
        ``base``. Raises :class:`TwrValueError` naming the key for a bad configuration."""
        if not isinstance(toml_text, str):
            raise TwrValueError(f"toml_text: must be a str, got {type(toml_text).__name__}")
        if target is not None and not isinstance(target, Signals):
            raise TwrValueError(f"target: must be a twr.Signals, got {type(target).__name__}")
        parts = None if target is None else target._parts()
        return cls(_twr._Engine.from_config(toml_text, str(source), os.fspath(base), parts))

    @property
    def done(self) -> bool:
        """Whether the iteration has stopped (no drive awaits a response)."""
        return bool(self._eng.done)

    @property
    def play(self) -> Optional[int]:
        """Number of the pending play (see the class documentation), ``None`` when done."""
        nd = self._eng.next_drive()
        return None if nd is None else int(nd[1])

    def next_drive(self) -> Optional[Signals]:
        """The drive to play next (the rig's drive channels), ``None`` when done."""
        nd = self._eng.next_drive()
        return None if nd is None else Signals._from_parts(nd[0])

    def submit(self, response: Signals) -> str:
        """Gives the engine the rig's response to :meth:`next_drive`; returns what
        happened (``"refining"``, ``"identified"``, ``"updated"``)."""
        if not isinstance(response, Signals):
            raise TwrValueError(f"response: must be a twr.Signals, got {type(response).__name__}")
        return str(self._eng.submit(*response._parts()))

    @property
    def history(self) -> List[Dict[str, Any]]:
        """One record per update: ``number``, ``updated`` DOFs, ``errors`` (relative rms
        per DOF), ``monitors``, ``error`` (combined), ..."""
        return json.loads(self._eng.history_json())

    @property
    def stop(self) -> Optional[Dict[str, Any]]:
        """Why the iteration stopped (``{"reason": "complete"}``, ...), ``None`` while
        it runs."""
        return json.loads(self._eng.stop_json())

    def __repr__(self) -> str:
        return f"Engine({len(self.history)} updates, done={self.done})"


def run(config_path: Union[str, "os.PathLike[str]"], rig: Any) -> Engine:
    """Runs the whole iteration of the configuration file ``config_path`` with ``rig``,
    a callable from drive :class:`Signals` to response :class:`Signals` (for example a
    :class:`VirtualRig`); a callable that takes a second argument gets the play number.
    Returns the finished :class:`Engine` (its :attr:`Engine.history`)."""
    p = os.fspath(config_path)
    try:
        with open(p, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise TwrFileNotFoundError(f"{p}: no such configuration file") from None
    eng = Engine.from_config(text, base=os.path.dirname(os.path.abspath(p)), source=p)
    if not callable(rig):
        raise TwrValueError(f"rig: must be callable (drive -> response), got {type(rig).__name__}")
    takes_play = _takes_two_args(rig)
    while not eng.done:
        play = eng.play
        drive = eng.next_drive()
        assert drive is not None and play is not None
        if isinstance(rig, VirtualRig):
            # the virtual rig's noise of play k, as `twr run` plays it
            rig.plays = play
        response = rig(drive, play) if takes_play else rig(drive)
        eng.submit(response)
    return eng


def _takes_two_args(f: Any) -> bool:
    import inspect

    try:
        params = [
            q
            for q in inspect.signature(f).parameters.values()
            if q.kind in (q.POSITIONAL_ONLY, q.POSITIONAL_OR_KEYWORD)
        ]
    except (TypeError, ValueError):
        return False
    return len(params) >= 2


# ------------------------------------------------------------------ offline sessions


def _path(v: Any, name: str) -> "os.PathLike[str]":
    import pathlib

    if isinstance(v, (str, os.PathLike)):
        return pathlib.Path(os.fspath(v))
    raise TwrValueError(f"{name}: must be a path (str or os.PathLike), got {v!r}")


def _str(v: Any, name: str) -> str:
    if isinstance(v, str):
        return v
    raise TwrValueError(f"{name}: must be a string, got {v!r}")


def _bool(v: Any, name: str) -> bool:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    raise TwrValueError(f"{name}: must be True or False, got {v!r}")


class OfflineSession:
    """An offline session: a real rig driven through drive and response files, as
    ``twr session init | next | status | undo`` (the same library, the same folder, so
    the command line and Python can take turns on one session).

    >>> s = twr.OfflineSession.init("lab.toml", "lab/", format="csv")
    >>> while s.awaiting is not None:
    ...     play_on_the_rig(s.folder / s.awaiting["file"], "resp.csv")  # your controller
    ...     out = s.next("resp.csv")
    >>> s.status()["history"][-1]["errors"]

    Each step checks the response against the drive it answers (channels, units, rate,
    length, clipping, duplicates, staleness, the FRF's prediction) and is committed
    crash-safe; a refused response raises :class:`TwrValueError` and changes nothing.
    Results are plain dicts, the JSON of ``twr session status --json``.
    """

    __slots__ = ("_folder",)

    def __init__(self, folder: Union[str, "os.PathLike[str]"]) -> None:
        """Opens the existing session in ``folder`` (see :meth:`init` for a new one)."""
        self._folder = _path(folder, "folder")
        self.status()  # refuses a folder that is not an offline session

    @classmethod
    def init(
        cls,
        config: Union[str, "os.PathLike[str]"],
        folder: Union[str, "os.PathLike[str]"],
        format: Optional[str] = None,
        drive_units: Optional[str] = None,
    ) -> "OfflineSession":
        """Starts a session in ``folder`` (new or empty) from the configuration file
        ``config`` (a ``twr run`` configuration with an optional ``[files]`` section);
        ``format`` (``drv``, ``rsp``, ``tim``, ``csv``) and ``drive_units`` override
        ``[files]``. Keys the strategy does not use are warned of (``UserWarning``)."""
        import warnings

        text, unused = _twr.offline_init(
            os.fspath(_path(config, "config")),
            os.fspath(_path(folder, "folder")),
            None if format is None else _str(format, "format"),
            None if drive_units is None else _str(drive_units, "drive_units"),
        )
        for w in unused:
            warnings.warn(w, UserWarning, stacklevel=2)
        s = cls.__new__(cls)
        s._folder = _path(folder, "folder")
        return s

    @property
    def folder(self) -> "os.PathLike[str]":
        """The session folder (a :class:`pathlib.Path`)."""
        return self._folder

    @property
    def awaiting(self) -> Optional[Dict[str, Any]]:
        """The drive awaiting a response (``file`` relative to :attr:`folder`,
        ``play``, ``channels``, ``record``, ``fs``, ``samples``), or None once stopped."""
        return self.status()["awaiting"]

    def next(
        self,
        response: Union[str, "os.PathLike[str]"],
        ignore_time: bool = False,
        accept_config_change: bool = False,
        accept_si_scale: bool = False,
    ) -> Dict[str, Any]:
        """Takes the measured ``response`` to the drive awaiting one, checks it, runs one
        engine step and writes the next drive; returns what it did (``accepted``,
        ``record``, ``next``, ``stop``, ``correlations``, ``si_scales``,
        ``si_warnings``, ``aligned``: where a recording longer than its drive was
        cut, with ``[files].align``, and how far its copy of the command lags beyond
        the cut, ``fraction`` in samples, ``drift`` and ``rate`` of that lag within
        the play, and ``shifted`` / ``corrected_rate``: how it was read with
        ``[files].align.resample``; and ``timing_warning``: set when that lag moved
        since the first cut response, or drifts within the play, and ``resample`` did
        not correct it, as a recorder on a clock of its own does). The flags are those
        of ``twr session next``."""
        return json.loads(
            _twr.offline_next(
                os.fspath(self._folder),
                os.fspath(_path(response, "response")),
                _bool(ignore_time, "ignore_time"),
                _bool(accept_config_change, "accept_config_change"),
                _bool(accept_si_scale, "accept_si_scale"),
            )
        )

    def undo(self) -> Dict[str, Any]:
        """Takes back the last accepted response (``twr session undo``); returns what it
        took back (``undone``, ``awaiting``, ``accepted``, ``config_changes``)."""
        return json.loads(_twr.offline_undo(os.fspath(self._folder)))

    def status(self) -> Dict[str, Any]:
        """The phase, the drive awaiting a response, the error per update, the drive
        margins, what :meth:`undo` would take back and the responses accepted, with
        where each recording was cut under ``[files].align`` (``twr session status
        --json``)."""
        return json.loads(_twr.offline_status(os.fspath(self._folder)))

    def __repr__(self) -> str:
        return f"OfflineSession({os.fspath(self._folder)!r})"
