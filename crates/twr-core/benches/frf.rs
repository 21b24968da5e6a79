//! Benchmark of the FRF estimate of issue 2: 6 inputs x 12 outputs, 300 s at 1024 Hz,
//! block 2048, 50 % overlap, Hann, H1 (plus the cross spectra alone and Hv).
//!
//! `cargo bench -p twr-core --bench frf`. The side-by-side comparison with scipy and
//! numpy is `python3 scripts/bench_frf_scipy.py` (it runs `examples/frf_timing.rs`).

#[path = "common/frf_case.rs"]
mod frf_case;
use frf_case::{data, slices, FS};
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::spectra::{cross_spectra_with, SyyMode, WelchConfig};

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 10)]
fn frf_h1_6x12_300s(bencher: divan::Bencher) {
    let (d, r) = data();
    let cfg = WelchConfig::default();
    bencher.bench_local(|| estimate_frf(&d, &r, &cfg, Estimator::H1).unwrap());
}

#[divan::bench(sample_count = 10)]
fn frf_hv_6x12_300s(bencher: divan::Bencher) {
    let (d, r) = data();
    let cfg = WelchConfig::default();
    bencher.bench_local(|| estimate_frf(&d, &r, &cfg, Estimator::Hv).unwrap());
}

#[divan::bench(sample_count = 10)]
fn cross_spectra_6x12_300s(bencher: divan::Bencher) {
    let (d, r) = data();
    let (x, y) = (slices(&d), slices(&r));
    let cfg = WelchConfig::default();
    bencher.bench_local(|| cross_spectra_with(&x, &y, FS, &cfg, SyyMode::Diagonal).unwrap());
}
