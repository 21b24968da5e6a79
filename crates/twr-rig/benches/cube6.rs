//! 60 s of drive at 1024 Hz through the virtual 6-DOF CUBE with the quarter car
//! (`cube6-qc`: 44 plant states, six valves, the quarter car's nonlinear force per
//! controller sample), the real-time factor being 60 s over the time per play. Issue 12
//! item 4 aims at 300x real time on one core with noise off (under 200 ms) and 150x
//! with the sensor and flow noise on (under 400 ms).

// the drive of the golden test's "cube6-qc noise 60 s bench drive" case
#[path = "../tests/common/mod.rs"]
mod common;

use twr_core::Rig;
use twr_rig::{Cube6Params, Cube6Rig};

fn main() {
    divan::main();
}

fn bench_cube(bencher: divan::Bencher, noise: bool) {
    let drive = common::cube6_road_like(1024.0, 60.0);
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
