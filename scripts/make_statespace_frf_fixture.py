#!/usr/bin/env python3
"""Make the scipy reference fixture for the exact FRF of twr's state-space rigs.

Writes crates/twr-rig/tests/fixtures/statespace_frf_scipy.json: a fixed, seeded
continuous model with 3 inputs, 4 outputs and 6 states (three lightly damped modes
coupled by a seeded random perturbation, a random B, C and a feed-through D; entries
rounded to 6 decimals so that the text is short and the doubles are exact), its
zero-order-hold discretisation at fs by scipy.signal.cont2discrete(method="zoh"),
and at a set of frequencies (0 Hz, lines through the three resonances, Nyquist) the
discrete FRF

    H(z) = C (z I - A_d)^-1 B_d + D,  z = exp(j 2 pi f / fs),

by numpy.linalg.solve on scipy's A_d, B_d. Each SISO entry is cross-checked here
against scipy.signal.dfreqresp of the SISO dlti (a transfer-function path) before the
fixture is written.

The Rust test crates/twr-rig/tests/statespace_frf.rs loads the continuous model as a
rig file and compares its discretisation and StateSpaceRig::frf with these values.

Usage: python3 scripts/make_statespace_frf_fixture.py   (needs numpy and scipy)
"""

import json
import os

import numpy as np
import scipy
import scipy.signal as sig

FS = 256.0
SEED = 20261226
MODES = [(7.0, 0.02), (23.0, 0.01), (61.0, 0.05)]  # Hz, damping ratio


def model():
    rng = np.random.default_rng(SEED)
    n = 2 * len(MODES)
    a = np.zeros((n, n))
    for k, (f, z) in enumerate(MODES):
        w = 2 * np.pi * f
        a[2 * k, 2 * k + 1] = w
        a[2 * k + 1, 2 * k] = -w
        a[2 * k + 1, 2 * k + 1] = -2 * z * w
    a += 0.5 * rng.standard_normal((n, n))  # couples the modes: a full, non-normal A
    b = rng.standard_normal((n, 3)) * 50.0
    c = rng.standard_normal((4, n))
    d = rng.standard_normal((4, 3)) * 0.1
    r = lambda x: np.round(x, 6)
    return r(a), r(b), r(c), r(d)


def frequencies(a):
    poles = np.linalg.eigvals(a)
    res = sorted({abs(p.imag) / (2 * np.pi) for p in poles})
    f = [0.0, 0.5, 3.0, 40.0, 100.0, FS / 2]
    for fr in res:
        f += [fr - 0.05, fr, fr + 0.05]
    return sorted(f)


def main():
    a, b, c, d = model()
    assert np.all(np.linalg.eigvals(a).real < 0), "the model must be stable"
    ad, bd, _, _, _ = sig.cont2discrete((a, b, c, d), 1.0 / FS, method="zoh")
    freqs = frequencies(a)
    n = a.shape[0]
    lines = []
    for f in freqs:
        z = np.exp(2j * np.pi * f / FS)
        h = c @ np.linalg.solve(z * np.eye(n) - ad, bd) + d
        lines.append(h)
    # independent check through scipy's transfer-function path, entry by entry
    w = 2 * np.pi * np.array(freqs) / FS
    for i in range(c.shape[0]):
        for j in range(b.shape[1]):
            siso = sig.dlti(ad, bd[:, [j]], c[[i], :], d[[i], [j]], dt=1.0 / FS)
            _, hij = sig.dfreqresp(siso, w=w)
            ref = np.array([h[i, j] for h in lines])
            err = np.max(np.abs(hij - ref) / np.maximum(np.abs(ref), 1e-3))
            assert err < 1e-7, (i, j, err)
    out = {
        "source": "scripts/make_statespace_frf_fixture.py",
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "fs": FS,
        "a": a.tolist(),
        "b": b.tolist(),
        "c": c.tolist(),
        "d": d.tolist(),
        "ad": ad.tolist(),
        "bd": bd.tolist(),
        "freqs_hz": freqs,
        "h_re": [h.real.tolist() for h in lines],
        "h_im": [h.imag.tolist() for h in lines],
    }
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "..", "crates", "twr-rig", "tests", "fixtures",
                        "statespace_frf_scipy.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    print(f"wrote {os.path.normpath(path)}: {len(freqs)} lines")


if __name__ == "__main__":
    main()
