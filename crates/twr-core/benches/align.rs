//! Benchmark of locating a drive in a longer recording (`twr session next` with
//! `[files].align`): a 60 s drive at 2048 Hz in a 10 min recording (the copy starts
//! at 4 min).
//!
//! `cargo bench -p twr-core --bench align`.

use twr_core::align::locate;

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
