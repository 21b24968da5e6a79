//! The FRF benchmark case of issue 2, shared by `benches/frf.rs` and
//! `examples/frf_timing.rs` (which `scripts/bench_frf_scipy.py` runs beside scipy), so
//! both time exactly the same data: 6 inputs x 12 outputs, 300 s at 1024 Hz.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use twr_core::Signals;

pub const FS: f64 = 1024.0;
pub const SECONDS: usize = 300;
pub const N_IN: usize = 6;
pub const N_OUT: usize = 12;

/// Seeded drives (white noise) and responses (short FIR mixes of the drives plus
/// noise).
pub fn data() -> (Signals, Signals) {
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

/// The channels of a record as slices, as the cross-spectra calls take them.
pub fn slices(s: &Signals) -> Vec<&[f64]> {
    s.data().iter().map(Vec::as_slice).collect()
}
