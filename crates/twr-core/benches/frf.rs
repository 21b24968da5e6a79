//! Benchmark of the FRF estimate of issue 2: 6 inputs x 12 outputs, 300 s at 1024 Hz,
//! block 2048, 50 % overlap, Hann, H1 (plus the cross spectra alone and Hv).
//!
//! `cargo bench -p twr-core --bench frf`. The side-by-side comparison with scipy and
//! numpy is `python3 scripts/bench_frf_scipy.py` (it runs `examples/frf_timing.rs`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::spectra::{cross_spectra_with, SyyMode, WelchConfig};
use twr_core::Signals;

const FS: f64 = 1024.0;
const SECONDS: usize = 300;
const N_IN: usize = 6;
const N_OUT: usize = 12;

fn main() {
    divan::main();
}

/// Seeded drives (white noise) and responses (short FIR mixes of the drives plus
/// noise), the same construction as `examples/frf_timing.rs`.
fn data() -> (Signals, Signals) {
    let n = SECONDS * FS as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(2048);
    let mut white =
        |n: usize| -> Vec<f64> { (0..n).map(|_| StandardNormal.sample(&mut rng)).collect() };
    let x: Vec<Vec<f64>> = (0..N_IN).map(|_| white(n)).collect();
    let mut y = Vec::with_capacity(N_OUT);
    for o in 0..N_OUT {
        let mut v = white(n);
        v.iter_mut().for_each(|s| *s *= 0.1);
        for (i, xi) in x.iter().enumerate() {
            let g = 1.0 / (1.0 + ((o + 2 * i) % 5) as f64);
            let d = (o + i) % 4;
            for t in d..n {
                v[t] += g * (xi[t] - 0.5 * xi[t - d]);
            }
        }
        y.push(v);
    }
    let names = |p: &str, k: usize| (0..k).map(|i| format!("{p}{i}")).collect::<Vec<_>>();
    (
        Signals::new(FS, names("drive", N_IN), vec![String::new(); N_IN], x).unwrap(),
        Signals::new(FS, names("resp", N_OUT), vec![String::new(); N_OUT], y).unwrap(),
    )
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
    let x: Vec<&[f64]> = d.data().iter().map(Vec::as_slice).collect();
    let y: Vec<&[f64]> = r.data().iter().map(Vec::as_slice).collect();
    let cfg = WelchConfig::default();
    bencher.bench_local(|| cross_spectra_with(&x, &y, FS, &cfg, SyyMode::Diagonal).unwrap());
}
