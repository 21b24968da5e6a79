//! 60 s of drive at 1024 Hz through preset F (the speed target: at least 1000x
//! real time on one core, i.e. under 60 ms per play).

use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::VirtualRig;

fn main() {
    divan::main();
}

fn road_like_drive() -> Signals {
    let fs = 1024.0;
    let n = 60 * 1024;
    let a1: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            1e-3 * (2.0 * PI * 5.0 * t).sin() + 3e-4 * (2.0 * PI * 23.7 * t).sin()
        })
        .collect();
    let a2: Vec<f64> = a1.iter().map(|v| 0.9 * v).collect();
    Signals::from_channels(fs, &["a1", "a2"], vec![a1, a2]).unwrap()
}

#[divan::bench(sample_count = 10)]
fn preset_f_60s_at_1024hz(bencher: divan::Bencher) {
    let drive = road_like_drive();
    let mut rig = VirtualRig::preset("F", 1).unwrap();
    bencher.bench_local(|| rig.play(divan::black_box(&drive)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn preset_f_with_noise_60s_at_1024hz(bencher: divan::Bencher) {
    let drive = road_like_drive();
    let mut p = twr_rig::RigParams::preset("F").unwrap();
    p.noise = true;
    let mut rig = VirtualRig::new(p, 1).unwrap();
    bencher.bench_local(|| rig.play(divan::black_box(&drive)).unwrap());
}
