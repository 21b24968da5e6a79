//! 60 s of drive at 1024 Hz through the virtual 6-DOF CUBE with the quarter car
//! (`cube6-qc`: 44 plant states, six valves, the quarter car's nonlinear force per
//! controller sample), the real-time factor being 60 s over the time per play. Issue 12
//! item 4 aims at 300x real time on one core with noise off (under 200 ms) and 150x
//! with the sensor and flow noise on (under 400 ms).

use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::{Cube6Params, Cube6Rig};

fn main() {
    divan::main();
}

/// A road-like drive on all six actuators (m): a few mm at 5 Hz and a smaller 23.7 Hz
/// component, each pair moving a little apart (a rotation) as well as together.
fn road_like_drive() -> Signals {
    let fs = 1024.0;
    let n = 60 * 1024;
    let names = ["x1", "x2", "y1", "y2", "z1", "z2"];
    let data: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            let (amp, rot) = (
                1e-3 / (1.0 + (k / 2) as f64),
                if k % 2 == 0 { 1.0 } else { 0.9 },
            );
            (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    rot * (amp * (2.0 * PI * 5.0 * t).sin() + 3e-4 * (2.0 * PI * 23.7 * t).sin())
                })
                .collect()
        })
        .collect();
    Signals::from_channels(fs, &names, data).unwrap()
}

fn bench_cube(bencher: divan::Bencher, noise: bool) {
    let drive = road_like_drive();
    let mut p = Cube6Params::preset("cube6-qc").unwrap();
    p.noise = noise;
    let mut rig = Cube6Rig::new(p, 1).unwrap();
    bencher.bench_local(|| rig.play(divan::black_box(&drive)).unwrap());
}

#[divan::bench(sample_count = 5)]
fn cube6_qc_60s_at_1024hz(bencher: divan::Bencher) {
    bench_cube(bencher, false);
}

#[divan::bench(sample_count = 5)]
fn cube6_qc_with_noise_60s_at_1024hz(bencher: divan::Bencher) {
    bench_cube(bencher, true);
}
