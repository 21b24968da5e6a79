//! 60 s of drive at 1024 Hz through preset F (614 401 controller samples), the real-time
//! factor being 60 s over the time per play:
//! - noise off (the paper study's linear rig; issue 14 aims at >= 1000x, < 60 ms);
//! - noise on (issue 14 item 3: the same aim with the sensor and flow noise);
//! - lab physics (issue 10: orifice law, spool stop, noise and 450 kg; at least 300x,
//!   i.e. under 200 ms), with the flow-corrected ZOH integrator and, for contrast, with
//!   RK4 at the plant step (`integrator = "rk4"`).

// the drive of the golden test's "F 60 s bench drive" case
#[path = "../tests/common/mod.rs"]
mod common;

use twr_core::Rig;
use twr_rig::{Integrator, Physics, RigParams, VirtualRig};

fn main() {
    divan::main();
}

fn bench_rig(bencher: divan::Bencher, p: RigParams) {
    let drive = common::bench_drive();
    let mut rig = VirtualRig::new(p, 1).unwrap();
    bencher.bench_local(|| rig.play(divan::black_box(&drive)).unwrap());
}

#[divan::bench(sample_count = 10)]
fn preset_f_60s_at_1024hz(bencher: divan::Bencher) {
    bench_rig(bencher, RigParams::preset("F").unwrap());
}

#[divan::bench(sample_count = 10)]
fn preset_f_with_noise_60s_at_1024hz(bencher: divan::Bencher) {
    let mut p = RigParams::preset("F").unwrap();
    p.noise = true;
    bench_rig(bencher, p);
}

#[divan::bench(sample_count = 10)]
fn preset_f_lab_physics_60s_at_1024hz(bencher: divan::Bencher) {
    let mut p = RigParams::preset("F").unwrap();
    p.apply_physics(Physics::Lab);
    bench_rig(bencher, p);
}

#[divan::bench(sample_count = 3)]
fn preset_f_lab_physics_rk4_60s_at_1024hz(bencher: divan::Bencher) {
    let mut p = RigParams::preset("F").unwrap();
    p.apply_physics(Physics::Lab);
    p.integrator = Integrator::Rk4;
    bench_rig(bencher, p);
}
