"""twr.psd, twr.csd and twr.frf against scipy.signal on the same arrays (1e-9,
norm-relative per spectrum: single lines can be near zero, where a per-line relative
error compares rounding noise with rounding noise)."""

import numpy as np
import pytest
import scipy.signal as sig

import twr

FS = 512.0
TOL = 1e-9


def norm_rel(got, want):
    return np.linalg.norm(np.ravel(got - want)) / np.linalg.norm(np.ravel(want))


@pytest.fixture(scope="module")
def data():
    """Two seeded, correlated inputs and three outputs of a known FIR system plus
    noise, 6000 samples."""
    rng = np.random.default_rng(20261216)
    u = rng.standard_normal((2, 6000))
    u[1] += 0.3 * u[0]
    y = np.empty((3, 6000))
    y[0] = sig.lfilter([0.5, 0.25], [1.0], u[0]) + 0.2 * u[1]
    y[1] = sig.lfilter([1.0, -0.3, 0.1], [1.0], u[1]) - 0.4 * u[0]
    y[2] = sig.lfilter([0.2], [1.0, -0.5], u[0] + u[1])
    y += 0.05 * rng.standard_normal(y.shape)
    return u, y


CASES = [
    ("hann", "hann", 256, 0.5, False),
    ("hamming", "hamming", 255, 0.4, False),
    ("rect", "boxcar", 200, 0.0, "constant"),
    (("tukey", 0.25), ("tukey", 0.25), 300, 0.25, False),
    ("flattop", "flattop", 400, 0.5, "constant"),
]


@pytest.mark.parametrize("window,sp_window,block,overlap,detrend", CASES)
def test_psd_and_csd_match_scipy(data, window, sp_window, block, overlap, detrend):
    u, y = data
    noverlap = int(np.floor(overlap * block))
    kw = dict(fs=FS, window=sp_window, nperseg=block, noverlap=noverlap, detrend=detrend)
    tw = dict(block=block, overlap=overlap, window=window, detrend=detrend or "none")
    f, p = twr.psd(u, FS, **tw)
    for i in range(2):
        fs_, ps = sig.welch(u[i], **kw)
        np.testing.assert_allclose(f, fs_, rtol=1e-14, atol=0)
        assert norm_rel(p[i], ps) < TOL
    f1, p1 = twr.psd(u[0], FS, **tw)
    assert p1.shape == (block // 2 + 1,)
    assert norm_rel(p1, sig.welch(u[0], **kw)[1]) < TOL
    f, s = twr.csd(u, y, FS, **tw)
    assert s.shape == (block // 2 + 1, 3, 2) and s.dtype == np.complex128
    for i in range(2):
        for j in range(3):
            assert norm_rel(s[:, j, i], sig.csd(u[i], y[j], **kw)[1]) < TOL
    _, s1 = twr.csd(u[1], y[2], FS, **tw)
    assert s1.shape == (block // 2 + 1,)
    assert norm_rel(s1, sig.csd(u[1], y[2], **kw)[1]) < TOL


def test_frf_h1_single_input_is_csd_over_welch_and_coherence_matches(data):
    u, y = data
    kw = dict(fs=FS, window="hann", nperseg=512, noverlap=256, detrend=False)
    r = twr.frf(u[0], y, FS, block=512, overlap=0.5, window="hann", estimator="H1")
    freq, H, coh = r
    assert H.shape == (257, 3, 1) and coh.shape == (257, 3)
    _, pxx = sig.welch(u[0], **kw)
    for j in range(3):
        _, pxy = sig.csd(u[0], y[j], **kw)
        assert norm_rel(H[:, j, 0], pxy / pxx) < TOL
        _, c = sig.coherence(u[0], y[j], **kw)
        assert norm_rel(coh[:, j], c) < TOL
        assert norm_rel(r.ordinary_coherence[:, j, 0], c) < TOL
    assert r.averages == (6000 - 512) // 256 + 1


def test_frf_h1_two_inputs_solves_scipy_spectral_matrices(data):
    u, y = data
    kw = dict(fs=FS, window="hann", nperseg=256, noverlap=128, detrend=False)
    r = twr.frf(u, y, FS, block=256)
    sxx = np.empty((129, 2, 2), complex)
    syx = np.empty((129, 3, 2), complex)
    for a in range(2):
        for b in range(2):
            sxx[:, a, b] = sig.csd(u[a], u[b], **kw)[1]
        for j in range(3):
            syx[:, j, a] = sig.csd(u[a], y[j], **kw)[1]
    # H1 = S_yx S_xx^-1 with S_xx[a, b] = csd(u_a, u_b) = E[conj(U_a) U_b]: per line
    # y_j = sum_a H[j, a] u_a gives csd(u_b, y_j) = sum_a H[j, a] csd(u_b, u_a), i.e.
    # S_yx = H S_xx^T, so H^T = solve(S_xx, S_yx^T).
    want = np.empty((129, 3, 2), complex)
    for line in range(129):
        want[line] = np.linalg.solve(sxx[line], syx[line].T).T
    assert norm_rel(r.H, want) < TOL
    # The known FIR part: H[0, 0] = 0.5 + 0.25 e^{-jw}, within the noise.
    w = 2 * np.pi * r.freq / FS
    assert np.max(np.abs(r.H[:, 0, 0] - (0.5 + 0.25 * np.exp(-1j * w)))) < 0.05
    assert np.all((r.coherence >= 0) & (r.coherence <= 1 + 1e-12))


def test_frf_takes_signals_and_names_channels(data):
    u, y = data
    d = twr.Signals(u, FS, ["u1", "u2"])
    s = twr.Signals(y, FS, ["y1", "y2", "y3"])
    r = twr.frf(d, s, block=256, estimator="hv")
    assert r.inputs == ["u1", "u2"] and r.outputs == ["y1", "y2", "y3"]
    assert r.estimator == "Hv"
    r2 = twr.frf(d, s.select(["y1", "y2"]), block=256, estimator="H2")
    assert r2.H.shape == (129, 2, 2)
