//! Benchmark of locating a drive in a longer recording (`twr session next` with
//! `[files].align`): a 60 s drive at 2048 Hz in a 10 min recording (the copy starts
//! at 4 min); then its sub-sample lag, and reading one channel of the cut 0.3 samples
//! later, without and with a drift of 50 ppm (`align.resample`, per recorded channel).
//!
//! `cargo bench -p twr-core --bench align`.

use twr_core::align::{drifting_shift, fractional_shift, locate, subsample_delay};

fn main() {
    divan::main();
}

const FS: usize = 2048;

fn signals() -> (Vec<f64>, Vec<f64>) {
    let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut draw = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let t: Vec<f64> = (0..60 * FS).map(|_| draw()).collect();
    let mut x: Vec<f64> = (0..240 * FS).map(|_| 1e-3 * draw()).collect();
    x.extend(&t);
    x.extend((0..300 * FS).map(|_| 1e-3 * draw()));
    (x, t)
}

#[divan::bench(sample_count = 10)]
fn locate_60s_in_10min_2048hz(bencher: divan::Bencher) {
    let (x, t) = signals();
    bencher.bench_local(|| {
        let m = locate(&x, &t).unwrap();
        assert_eq!(m.offset, 240 * FS);
        m
    });
}

#[divan::bench(sample_count = 10)]
fn subsample_delay_of_60s_2048hz(bencher: divan::Bencher) {
    let (x, t) = signals();
    let cut = &x[240 * FS..300 * FS];
    bencher.bench_local(|| subsample_delay(&t, cut).unwrap());
}

#[divan::bench(sample_count = 10)]
fn fractional_shift_of_60s_2048hz(bencher: divan::Bencher) {
    let (x, _) = signals();
    bencher.bench_local(|| fractional_shift(&x, 240 * FS, 60 * FS, 0.3));
}

#[divan::bench(sample_count = 10)]
fn drifting_shift_of_60s_2048hz(bencher: divan::Bencher) {
    let (x, _) = signals();
    bencher.bench_local(|| drifting_shift(&x, 240 * FS, 60 * FS, 0.3, 5e-5));
}
