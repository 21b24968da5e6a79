//! Times the FRF estimate of the benchmark case (6 inputs x 12 outputs, 300 s at
//! 1024 Hz, block 2048, 50 % overlap, Hann, H1) and prints one JSON line, for
//! `scripts/bench_frf_scipy.py`, which compares it with scipy and numpy in one run.
//!
//! `cargo run --release -p twr-core --example frf_timing -- [REPS]`

use std::time::Instant;

#[path = "../benches/common/frf_case.rs"]
mod frf_case;
use frf_case::{data, slices, FS};
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::spectra::{cross_spectra_with, SyyMode, WelchConfig};

/// CPU time of the whole process (all threads) in seconds, from /proc/self/stat
/// (Linux; clock ticks of 10 ms), or NaN elsewhere.
fn process_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the command name (which is in parentheses): utime is the 12th,
    // stime the 13th of those.
    let rest = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (ticks(11) + ticks(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(15);
    let (drive, response) = data();
    let cfg = WelchConfig::default();
    let (x, y) = (slices(&drive), slices(&response));
    // Warm up (page in, thread pool).
    let frf = estimate_frf(&drive, &response, &cfg, Estimator::H1).unwrap();
    let mut t_frf = Vec::new();
    let mut t_spec = Vec::new();
    let mut cpu_frf = 0.0;
    for _ in 0..reps {
        let c = process_cpu_seconds();
        let t = Instant::now();
        let f = estimate_frf(&drive, &response, &cfg, Estimator::H1).unwrap();
        t_frf.push(t.elapsed().as_secs_f64());
        cpu_frf += process_cpu_seconds() - c;
        std::hint::black_box(f);
        let t = Instant::now();
        let s = cross_spectra_with(&x, &y, FS, &cfg, SyyMode::Diagonal).unwrap();
        t_spec.push(t.elapsed().as_secs_f64());
        std::hint::black_box(s);
    }
    let pool = rayon::current_num_threads();
    // Single-threaded, for the per-core figure.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut t_one = Vec::new();
    for _ in 0..reps.div_ceil(3) {
        let t = Instant::now();
        let f = one.install(|| estimate_frf(&drive, &response, &cfg, Estimator::H1).unwrap());
        t_one.push(t.elapsed().as_secs_f64());
        std::hint::black_box(f);
    }
    println!(
        "{{\"rust_frf_h1_s\":{},\"rust_frf_h1_cpu_s\":{},\"rust_spectra_s\":{},\"rust_frf_h1_1thread_s\":{},\"threads\":{},\"reps\":{},\"averages\":{},\"lines\":{},\"h_probe\":[{},{}]}}",
        median(t_frf),
        cpu_frf / reps as f64,
        median(t_spec),
        median(t_one),
        pool,
        reps,
        frf.averages,
        frf.n_lines(),
        frf.h(0, 0, 100).re,
        frf.h(0, 0, 100).im
    );
}
