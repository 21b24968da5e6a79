#!/usr/bin/env python3
"""Make the scipy reference fixture for twr's Welch spectra.

Writes crates/twr-core/tests/fixtures/spectra_scipy.json: a fixed, seeded 3-channel
data set (5000 samples, inputs stored in the fixture, rounded to 6 decimals so the
text is short and the doubles are exact) and, for a set of windows, block sizes
(even and odd), overlaps and detrend settings, scipy.signal's

  * csd(x_i, x_j, fs, window, nperseg, noverlap, detrend, scaling='density')
    for every pair i <= j (one-sided, complex),
  * welch(x_i, ...) for every channel,
  * coherence(x_i, x_j, ...) for every pair i < j,

and get_window(name, n, fftbins=True) of every window for a few lengths.

The Rust test crates/twr-core/tests/scipy_reference.rs recomputes all of them.

Usage: python3 scripts/make_spectra_fixture.py   (needs numpy and scipy)
"""

import json
import os

import numpy as np
import scipy
import scipy.signal as sig

FS = 512.0
N = 5000
SEED = 20261214

# (twr window name, scipy window spec, nperseg, noverlap, scipy detrend)
CASES = [
    ("hann", "hann", 256, 128, False),
    ("hann", "hann", 256, 128, "constant"),
    ("hamming", "hamming", 255, 100, False),
    ("flattop", "flattop", 400, 200, "constant"),
    ("tukey:0.25", ("tukey", 0.25), 300, 75, False),
    ("tukey", ("tukey", 0.5), 128, 96, "constant"),
    ("rect", "boxcar", 200, 0, False),
    ("rect", "boxcar", 333, 111, "constant"),
    ("hann", "hann", 375, 187, False),
    ("hamming", "hamming", 64, 16, False),
]


def make_inputs():
    rng = np.random.default_rng(SEED)
    e = rng.standard_normal((3, N))
    t = np.arange(N) / FS
    x0 = e[0]
    # x1: x0 through a resonant filter plus noise (coherent with x0, not fully).
    b, a = sig.iirpeak(60.0, 8.0, fs=FS)
    x1 = 3.0 * sig.lfilter(b, a, x0) + 0.5 * e[1]
    # x2: an offset, a sine between lines and noise, partly coherent with x0.
    x2 = 1.5 + 0.8 * np.sin(2 * np.pi * 37.3 * t) + 0.3 * e[2] - 0.2 * np.roll(x0, 3)
    x = np.vstack([x0, x1, x2])
    return np.round(x, 6)


def num(v):
    # 13 significant digits (5e-14 relative): far below the 1e-9 comparison.
    return float(f"{v:.13g}")


def main():
    x = make_inputs()
    cases = []
    for name, spec, nperseg, noverlap, detrend in CASES:
        kw = dict(fs=FS, window=spec, nperseg=nperseg, noverlap=noverlap,
                  detrend=detrend, scaling="density", return_onesided=True)
        case = {
            "window": name,
            "block": nperseg,
            "noverlap": noverlap,
            "detrend": "mean" if detrend else "none",
            "csd": [],
            "welch": [],
            "coherence": [],
        }
        freq = None
        for i in range(3):
            for j in range(i + 1, 3):
                f, p = sig.csd(x[i], x[j], **kw)
                freq = f
                case["csd"].append({"i": i, "j": j,
                                    "re": [num(v) for v in p.real],
                                    "im": [num(v) for v in p.imag]})
        for i in range(3):
            f, p = sig.welch(x[i], **kw)
            case["welch"].append({"i": i, "psd": [num(v) for v in p]})
        ckw = {k: v for k, v in kw.items() if k not in ("scaling", "return_onesided")}
        for i in range(3):
            for j in range(i + 1, 3):
                f, c = sig.coherence(x[i], x[j], **ckw)
                case["coherence"].append({"i": i, "j": j,
                                          "c": [num(v) for v in c]})
        case["freq"] = [num(v) for v in freq]
        cases.append(case)
    windows = []
    specs = {"hann": "hann", "hamming": "hamming", "flattop": "flattop",
             "rect": "boxcar", "tukey": ("tukey", 0.5), "tukey:0.25": ("tukey", 0.25),
             "tukey:0.9": ("tukey", 0.9)}
    for name, spec in specs.items():
        for n in (1, 2, 7, 8, 9, 64, 255):
            w = sig.get_window(spec, n, fftbins=True)
            windows.append({"window": name, "n": n, "w": [float(v) for v in w]})
    out = {
        "about": "scipy.signal csd/welch/coherence reference for twr; made by "
                 "scripts/make_spectra_fixture.py",
        "scipy": scipy.__version__,
        "numpy": np.__version__,
        "fs": FS,
        "seed": SEED,
        "x": [[float(v) for v in ch] for ch in x],
        "windows": windows,
        "cases": cases,
    }
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "..", "crates", "twr-core", "tests", "fixtures",
                        "spectra_scipy.json")
    with open(path, "w") as fh:
        json.dump(out, fh, separators=(",", ":"))
        fh.write("\n")
    print(f"wrote {os.path.normpath(path)} ({os.path.getsize(path)} bytes, "
          f"{len(cases)} cases)")


if __name__ == "__main__":
    main()
