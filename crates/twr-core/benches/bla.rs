//! Benchmark of the BLA of issue 26's large rig: 12 drives x 24 responses, 4096-sample
//! periods at 1024 Hz (0.25 Hz lines; the band 0.5-100 Hz, 399 excited lines), 2
//! transient + 2 kept periods per experiment, orthogonal multisines (12 experiments per
//! realization). The responses come from a seeded modal rig (14 modes, 6-80 Hz, 3 %
//! damping) with a little output noise.
//!
//! - `bla_24_experiments`: 24 records of 4 periods each (2 realizations of 12
//!   experiments, 24 x 4 x 4 s = 384 s of data), from whole `Signals`;
//! - `bla_24_realizations`: 24 realizations of 12 experiments (288 records, 4608 s of
//!   data) streamed one realization at a time through `BlaStream`, as a rig would
//!   play them; two distinct realizations are generated and pushed in turn (the work
//!   per push does not depend on the data), so the data in memory stay at two
//!   realizations.
//!
//! `cargo bench -p twr-core --bench bla`; peak memory with `/usr/bin/time -v` on the
//! bench binary filtered to one benchmark.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal, Uniform};
use twr_core::bla::{estimate_bla, BlaStream};
use twr_core::excitation::{Multisine, MultisineSpec};
use twr_core::Signals;

fn main() {
    divan::main();
}

const FS: f64 = 1024.0;
const N_IN: usize = 12;
const N_OUT: usize = 24;
const MODES: usize = 14;

/// A seeded modal rig: `y = Phi H(Psi u) + noise`, one unit-DC-gain second-order section
/// per mode.
struct Rig {
    /// `[a1, a2, b1]` per mode.
    sections: Vec<[f64; 3]>,
    phi: Vec<[f64; MODES]>,
    psi: Vec<[f64; MODES]>,
}

impl Rig {
    fn new() -> Rig {
        let mut rng = ChaCha8Rng::seed_from_u64(1426);
        let sections = (0..MODES)
            .map(|m| {
                let f = 6.0 * (80.0f64 / 6.0).powf(m as f64 / (MODES - 1) as f64);
                let (zeta, theta) = (0.03, 2.0 * std::f64::consts::PI * f / FS);
                let r = (-zeta * theta / (1.0 - zeta * zeta).sqrt()).exp();
                let (a1, a2) = (-2.0 * r * theta.cos(), r * r);
                [a1, a2, 1.0 + a1 + a2]
            })
            .collect();
        let u = Uniform::new(-1.0, 1.0).unwrap();
        let mut row = |_| -> [f64; MODES] { std::array::from_fn(|_| u.sample(&mut rng)) };
        let phi = (0..N_OUT).map(&mut row).collect();
        let psi = (0..N_IN).map(&mut row).collect();
        Rig { sections, phi, psi }
    }

    fn play(&self, u: &[Vec<f64>], seed: u64) -> Vec<Vec<f64>> {
        let n = u[0].len();
        let modal: Vec<Vec<f64>> = (0..MODES)
            .map(|m| {
                let [a1, a2, b1] = self.sections[m];
                let (mut y1, mut y2, mut x1) = (0.0, 0.0, 0.0);
                (0..n)
                    .map(|t| {
                        let y = b1 * x1 - a1 * y1 - a2 * y2;
                        x1 = (0..N_IN).map(|i| self.psi[i][m] * u[i][t]).sum();
                        (y2, y1) = (y1, y);
                        y
                    })
                    .collect()
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..N_OUT)
            .map(|o| {
                (0..n)
                    .map(|t| {
                        let e: f64 = StandardNormal.sample(&mut rng);
                        (0..MODES)
                            .map(|m| self.phi[o][m] * modal[m][t])
                            .sum::<f64>()
                            + 1e-3 * e
                    })
                    .collect()
            })
            .collect()
    }
}

fn design(realizations: usize) -> Multisine {
    Multisine::new(&MultisineSpec {
        fs: FS,
        period: 4096,
        f_lo: 0.5,
        f_hi: 100.0,
        rms: vec![1.0; N_IN],
        shape: None,
        transient: 2,
        periods: 2,
        realizations,
        fade: 0,
        seed: 26,
    })
    .unwrap()
}

fn names(p: &str, k: usize) -> Vec<String> {
    (0..k).map(|i| format!("{p}{i}")).collect()
}

/// Drive and response of realization `r` of `ms`, channel-major.
fn realization(ms: &Multisine, rig: &Rig, r: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let u = ms.realization_record(r);
    let y = rig.play(&u, 100 + r as u64);
    (u, y)
}

fn slices(v: &[Vec<f64>]) -> Vec<&[f64]> {
    v.iter().map(Vec::as_slice).collect()
}

#[divan::bench(sample_count = 10)]
fn bla_24_experiments(bencher: divan::Bencher) {
    let (ms, rig) = (design(2), Rig::new());
    let d = ms
        .record(names("u", N_IN), vec![String::new(); N_IN])
        .unwrap();
    let y = rig.play(d.data(), 100);
    let r = Signals::new(FS, names("y", N_OUT), vec![String::new(); N_OUT], y).unwrap();
    bencher.bench_local(|| estimate_bla(&d, &r, ms.layout()).unwrap());
}

#[divan::bench(sample_count = 3)]
fn bla_24_realizations(bencher: divan::Bencher) {
    let (ms, rig) = (design(24), Rig::new());
    let parts: Vec<_> = (0..2).map(|r| realization(&ms, &rig, r)).collect();
    bencher.bench_local(|| {
        let mut st = BlaStream::new(ms.layout(), names("u", N_IN), names("y", N_OUT)).unwrap();
        for k in 0..24 {
            let (u, y) = &parts[k % 2];
            st.push_realization(&slices(u), &slices(y)).unwrap();
        }
        st.finish().unwrap()
    });
}
