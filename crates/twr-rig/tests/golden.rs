//! Bit-exact regression of the linear rig and of its seeded noise.
//!
//! The checksums below were produced by this very file (`cargo test -p twr-rig --test
//! golden -- --nocapture` prints the table) on main at commit 12baa3d, before the
//! simulation was restructured for the lab physics and the cached noise generators:
//! the paper study's numbers rest on these bytes, and a session resumed with `--play N`
//! must draw the same noise as before. A change here is a change of results, never a
//! refactoring.
#![allow(clippy::field_reassign_with_default)]

mod common;

use common::{assert_golden, bench_drive, checksum, road_like};
use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::{RigParams, ValveTestRig, VirtualRig};

fn play(p: RigParams, seed: u64, play: u64, d: &Signals) -> u64 {
    let mut rig = VirtualRig::new(p, seed).unwrap();
    rig.set_plays(play);
    checksum(&rig.play(d).unwrap())
}

fn noisy(name: &str) -> RigParams {
    let mut p = RigParams::preset(name).unwrap();
    p.noise = true;
    p
}

/// (case, checksum) of every case; the expected values are in [`GOLDEN`].
fn cases() -> Vec<(&'static str, u64)> {
    let d = road_like(1024.0, 4.0);
    let mut v = Vec::new();
    for name in twr_rig::PRESETS {
        let c = play(RigParams::preset(name).unwrap(), 0, 0, &d);
        v.push((name, c));
    }
    v.push((
        "F 60 s bench drive",
        play(RigParams::preset("F").unwrap(), 1, 0, &bench_drive()),
    ));
    v.push((
        "F noise 60 s bench drive",
        play(noisy("F"), 1, 0, &bench_drive()),
    ));
    v.push(("F noise seed 7 play 0", play(noisy("F"), 7, 0, &d)));
    v.push(("F noise seed 7 play 1", play(noisy("F"), 7, 1, &d)));
    v.push(("F noise seed 7 play 105", play(noisy("F"), 7, 105, &d)));
    v.push(("C noise seed 3 play 2", play(noisy("C"), 3, 2, &d)));
    let mut t = noisy("B");
    t.oil_temperature_band_c = 5.0;
    t.oil_cleanliness = "18/16/13".into();
    v.push(("B noise temperature band play 0", play(t.clone(), 5, 0, &d)));
    v.push(("B noise temperature band play 1", play(t, 5, 1, &d)));
    let mut c = RigParams::preset("F").unwrap();
    c.payload_kg = 450.0;
    c.delta_p_feedback_v_per_pa = 5e-8;
    c.velocity_ff_v_per_m_s = 10.0;
    c.pid_pitch.kd = 0.5;
    c.lvdt_zero_m = [1e-5, -2e-5];
    c.lvdt_gain = [1.01, 0.99];
    c.stroke_limit = true;
    v.push(("F payload, dP, FF, kd, LVDT settings", play(c, 0, 0, &d)));
    v.push((
        "E noise at 2048 Hz",
        play(noisy("E"), 9, 3, &road_like(2048.0, 2.0)),
    ));
    v.push((
        "D at 300 Hz",
        play(
            RigParams::preset("D").unwrap(),
            0,
            0,
            &road_like(300.0, 3.0),
        ),
    ));
    let mut rig = VirtualRig::new(noisy("F"), 2).unwrap();
    let refs: Vec<[f64; 2]> = (0..5000)
        .map(|k| if k < 10 { [0.0, 0.0] } else { [1e-3, 6e-4] })
        .collect();
    let obs = rig.run_at_controller_rate(&refs).unwrap();
    let flat: Vec<f64> = obs.iter().flatten().copied().collect();
    let s = Signals::from_channels(1.0, &["x"], vec![flat]).unwrap();
    v.push(("F noise at the controller rate", checksum(&s)));
    let mut valve = ValveTestRig::new(noisy("C"), 4).unwrap();
    let u: Vec<f64> = (0..20_000)
        .map(|i| 2.0 * (2.0 * PI * 50.0 * i as f64 / 20_000.0).sin())
        .collect();
    let vd = Signals::from_channels(20_000.0, &["u1", "u2"], vec![u.clone(), u]).unwrap();
    v.push(("C valve test noise", checksum(&valve.play(&vd).unwrap())));
    v
}

/// Made on main at 12baa3d (see the module doc).
const GOLDEN: &[(&str, u64)] = &[
    ("B", 0xd587a5bc7bb33496),
    ("C", 0xc5d24292296a75f0),
    ("D", 0xd93a14d9fe010ece),
    ("E", 0xd5fe5b64d9225c72),
    ("E-prime", 0xd5fe5b64d9225c72),
    ("F", 0xa4cc6faa05aac1a0),
    ("F 60 s bench drive", 0x407a47793c49311a),
    ("F noise 60 s bench drive", 0x3e7f7a59bfbbbd8d),
    ("F noise seed 7 play 0", 0xb4a506e4d2f60c5d),
    ("F noise seed 7 play 1", 0x56f639b837050346),
    ("F noise seed 7 play 105", 0x4487af294914096d),
    ("C noise seed 3 play 2", 0x57699d2e35cdd70a),
    ("B noise temperature band play 0", 0x00688ec01df3ed1e),
    ("B noise temperature band play 1", 0x9a1d95aa713f4f81),
    ("F payload, dP, FF, kd, LVDT settings", 0x777f12c75386fa55),
    ("E noise at 2048 Hz", 0x902e4b2ec29d85e2),
    ("D at 300 Hz", 0x09c212c04060231d),
    ("F noise at the controller rate", 0xd33651793b9a17e5),
    ("C valve test noise", 0x24acb00c3bdac33c),
];

#[test]
fn linear_plays_and_their_noise_are_bit_identical_to_main() {
    assert_golden(&cases(), GOLDEN);
}

/// The three noise streams of a play are drawn in parallel: one worker thread or two,
/// the bytes are those of the golden table.
#[test]
fn noisy_plays_are_bit_identical_on_one_or_two_threads() {
    let d = road_like(1024.0, 4.0);
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| play(noisy("F"), 7, 1, &d))
    };
    let want = GOLDEN
        .iter()
        .find(|(n, _)| *n == "F noise seed 7 play 1")
        .unwrap()
        .1;
    assert_eq!(on(1), want);
    assert_eq!(on(2), want);
}
