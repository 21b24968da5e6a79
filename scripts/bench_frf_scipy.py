#!/usr/bin/env python3
"""Time the benchmark FRF estimate in scipy, numpy and twr, side by side, in one run.

The case of issue 2: 6 inputs x 12 outputs, 300 s at 1024 Hz, block 2048, 50 %
overlap, periodic Hann, no detrending, one-sided density, H1 (S_xx h = s_xy per output
and line) plus the multiple coherence. Timed here:

  scipy-pairwise  scipy.signal.csd for every needed pair (S_xx: 21 pairs i <= j,
                  S_xy: 72, S_yy: the 12 auto spectra), then a batched numpy solve;
                  each csd call redoes both channels' FFTs, as user code would.
  numpy-einsum    vectorised: one rfft of all segments of all channels, the spectral
                  matrices by np.einsum, a batched np.linalg.solve.
  numpy-matmul    the same with the products as batched matrix products (BLAS), the
                  fastest plain-numpy formulation we know; reported for honesty.
  twr             `cargo run --release -p twr-core --example frf_timing`: the median of
                  repeated `estimate_frf` calls (data generated in Rust, same sizes).

Every Python variant is checked against the einsum one (the same estimate), then the
medians and the ratios are printed, and written as JSON with --json FILE.

Usage: python3 scripts/bench_frf_scipy.py [--reps N] [--skip-pairwise] [--json FILE]
"""

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import scipy
import scipy.signal as sig

FS = 1024.0
SECONDS = 300
N_IN, N_OUT = 6, 12
BLOCK, NOVERLAP = 2048, 1024


def make_data():
    rng = np.random.default_rng(2048)
    n = int(SECONDS * FS)
    x = rng.standard_normal((N_IN, n))
    y = 0.1 * rng.standard_normal((N_OUT, n))
    for o in range(N_OUT):
        for i in range(N_IN):
            g = 1.0 / (1.0 + (o + 2 * i) % 5)
            d = (o + i) % 4
            y[o, d:] += g * (x[i, d:] - 0.5 * x[i, : n - d])
    return x, y


def h1_from_spectra(sxx, sxy, syy_diag):
    """sxx (L, ni, ni), sxy (L, ni, no), syy_diag (no, L) -> H (no, ni, L), coh (no, L)."""
    sol = np.linalg.solve(sxx, sxy)                        # (L, ni, no) = S_xx^-1 S_xy
    h = np.transpose(sol, (2, 1, 0))                       # [out][in][line]
    num = np.einsum("lio,lio->ol", sxy.conj(), sol).real
    coh = num / syy_diag
    return h, coh


def pairwise_scipy(x, y):
    kw = dict(fs=FS, window="hann", nperseg=BLOCK, noverlap=NOVERLAP, detrend=False,
              scaling="density")
    nl = BLOCK // 2 + 1
    sxx = np.zeros((nl, N_IN, N_IN), complex)
    for i in range(N_IN):
        for j in range(i, N_IN):
            _, p = sig.csd(x[i], x[j], **kw)
            sxx[:, i, j] = p
            sxx[:, j, i] = p.conj()
    sxy = np.zeros((nl, N_IN, N_OUT), complex)
    for i in range(N_IN):
        for o in range(N_OUT):
            _, p = sig.csd(x[i], y[o], **kw)
            sxy[:, i, o] = p
    syy = np.array([sig.welch(y[o], **kw)[1] for o in range(N_OUT)])
    return h1_from_spectra(sxx, sxy, syy)


def segment_spectra(z):
    """rfft of every windowed segment of every channel: (channels, segments, lines)."""
    win = sig.get_window("hann", BLOCK, fftbins=True)
    step = BLOCK - NOVERLAP
    segs = np.lib.stride_tricks.sliding_window_view(z, BLOCK, axis=-1)[:, ::step, :]
    spec = np.fft.rfft(segs * win, axis=-1)
    scale = np.full(spec.shape[-1], 2.0 / (FS * np.sum(win ** 2) * segs.shape[1]))
    scale[0] /= 2.0
    if BLOCK % 2 == 0:
        scale[-1] /= 2.0
    return spec, scale


def vectorised_einsum(x, y):
    X, scale = segment_spectra(x)
    Y, _ = segment_spectra(y)
    sxx = np.einsum("isl,jsl->lij", X.conj(), X) * scale[:, None, None]
    sxy = np.einsum("isl,jsl->lij", X.conj(), Y) * scale[:, None, None]
    syy = np.einsum("osl,osl->ol", Y.conj(), Y).real * scale[None, :]
    return h1_from_spectra(sxx, sxy, syy)


def vectorised_matmul(x, y):
    X, scale = segment_spectra(x)
    Y, _ = segment_spectra(y)
    Xl = np.ascontiguousarray(np.transpose(X, (2, 0, 1)))  # (L, ni, S)
    Yl = np.ascontiguousarray(np.transpose(Y, (2, 0, 1)))  # (L, no, S)
    Xc = Xl.conj()
    sxx = (Xc @ np.transpose(Xl, (0, 2, 1))) * scale[:, None, None]
    sxy = (Xc @ np.transpose(Yl, (0, 2, 1))) * scale[:, None, None]
    syy = (np.abs(Yl) ** 2).sum(axis=-1).T * scale[None, :]
    return h1_from_spectra(sxx, sxy, syy)


def timed(fn, reps, *args):
    """Median wall time and mean process CPU time (all threads) of fn(*args), s."""
    out = fn(*args)
    ts = []
    c0 = time.process_time()
    for _ in range(reps):
        t = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t)
    cpu = (time.process_time() - c0) / reps
    return float(np.median(ts)), cpu, out


def run_rust(reps):
    root = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    cmd = ["cargo", "run", "--quiet", "--release", "-p", "twr-core", "--example",
           "frf_timing", "--", str(reps)]
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5, help="timed repetitions per variant")
    ap.add_argument("--skip-pairwise", action="store_true", help="skip the slow scipy loop")
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args()

    x, y = make_data()
    print(f"case: {N_IN} inputs x {N_OUT} outputs, {SECONDS} s at {FS:g} Hz, block {BLOCK}, "
          f"50 % overlap, Hann, H1; numpy {np.__version__}, scipy {scipy.__version__}, "
          f"{os.cpu_count()} CPUs", flush=True)
    res, cpu = {}, {}
    res["numpy-einsum"], cpu["numpy-einsum"], ref = timed(vectorised_einsum, args.reps, x, y)
    res["numpy-matmul"], cpu["numpy-matmul"], out = timed(vectorised_matmul, args.reps, x, y)
    assert np.allclose(out[0], ref[0], rtol=1e-9, atol=1e-12), "matmul differs"
    if not args.skip_pairwise:
        res["scipy-pairwise"], cpu["scipy-pairwise"], out = timed(
            pairwise_scipy, max(1, args.reps // 3), x, y)
        assert np.allclose(out[0], ref[0], rtol=1e-9, atol=1e-12), "pairwise differs"
    rust = run_rust(max(5, 3 * args.reps))
    res["twr"], cpu["twr"] = rust["rust_frf_h1_s"], rust["rust_frf_h1_cpu_s"]
    res["twr-1-thread"], cpu["twr-1-thread"] = rust["rust_frf_h1_1thread_s"], None
    print(f"{'variant':<16}{'wall s':>9}{'wall ratio':>12}{'cpu s':>9}{'cpu ratio':>11}")
    for k in res:
        c = cpu[k]
        cs = f"{c:>9.4f}{c / cpu['twr']:>10.1f}x" if c is not None else f"{'-':>9}{'-':>11}"
        print(f"{k:<16}{res[k]:>9.4f}{res[k] / res['twr']:>11.1f}x{cs}")
    print(f"(ratios: variant / twr. twr: {rust['threads']} rayon threads, "
          f"{rust['averages']} averages, {rust['lines']} lines; spectra alone "
          f"{rust['rust_spectra_s']:.4f} s wall; cpu = process CPU time of all threads)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"wall_s": res, "cpu_s": cpu, "rust": rust,
                       "wall_ratio_vs_twr": {k: v / res["twr"] for k, v in res.items()}},
                      fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
