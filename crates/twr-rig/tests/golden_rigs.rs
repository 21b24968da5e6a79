//! Bit-exact regression of the 6-DOF CUBE, of a state-space rig file and of what
//! `twr rig info` reports for every kind of rig (modes, closed-loop poles, square-wave
//! tests), as `golden.rs` is for the 2-DOF table's plays.
//!
//! The checksums below were produced by this very file (`cargo test -p twr-rig --test
//! golden_rigs -- --nocapture` prints the table) before the crate was restructured into
//! `table/`, `cube6/` and their shared modules (issue 25): the cube study's numbers rest
//! on the CUBE's bytes. A change here is a change of results, never a refactoring.

mod common;

use common::{assert_golden, checksum, cube6_road_like, fnv, text_checksum};
use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::cube6::{Payload, QuarterCar};
use twr_rig::{Cube6Params, Cube6Rig, Overrides, Physics, RigModel, RigParams};

fn play6(p: Cube6Params, seed: u64, play: u64, d: &Signals) -> u64 {
    let mut rig = Cube6Rig::new(p, seed).unwrap();
    rig.set_plays(play);
    checksum(&rig.play(d).unwrap())
}

fn preset6(name: &str) -> Cube6Params {
    Cube6Params::preset(name).unwrap()
}

fn noisy6(name: &str) -> Cube6Params {
    Cube6Params {
        noise: true,
        ..preset6(name)
    }
}

/// Every setting the presets leave at its default, changed at once.
fn tuned6() -> Cube6Params {
    let mut p = noisy6("cube6-F");
    p.delta_p_feedback_v_per_pa = 5e-8;
    p.velocity_ff_v_per_m_s = 10.0;
    p.pid_pitch.kd = 0.5;
    p.pid_roll.kd = 0.3;
    p.pid_x.ki = 2000.0;
    p.lvdt_zero_m = [1e-5, -2e-5, 0.0, 3e-6, -1e-6, 0.0];
    p.lvdt_gain = [1.01, 0.99, 1.0, 1.002, 0.998, 1.0];
    p.lvdt_offset_m = [0.0, 1e-6, -1e-6, 0.0, 2e-6, 0.0];
    p.cg_offset_correction_m = [-0.005, 0.002, 0.0];
    p.stroke_limit = true;
    p.plant_steps_per_sample = 3;
    p.oil_temperature_c = 50.0;
    p.oil_cleanliness = "18/16/13".into();
    p.hydraulic_noise_band_hz = [2.0, 300.0];
    p.anti_alias_hz = 300.0;
    p.anti_alias_order = 6;
    p
}

/// The quarter car with its bump stop engaged by the drive.
fn bumping_qc() -> Cube6Params {
    let mut p = preset6("cube6-qc");
    if let Payload::QuarterCar(q) = &mut p.payload {
        q.bump_stop_clearance_m = 1e-4;
        q.contact_m = [0.05, -0.03, 0.0];
    }
    p
}

/// Controller-rate references: at rest, then a step on every actuator and a sine.
fn refs6(fc: f64) -> Vec<[f64; 6]> {
    (0..4000)
        .map(|k| {
            let t = k as f64 / fc;
            if k < 10 {
                [0.0; 6]
            } else {
                let s = 2e-4 * (2.0 * PI * 40.0 * t).sin();
                [1e-3, 6e-4, -5e-4 + s, -5e-4, 8e-4, 8e-4 - s]
            }
        })
        .collect()
}

fn cube6_cases(v: &mut Vec<(String, u64)>) {
    let d = cube6_road_like(1024.0, 2.0);
    for name in twr_rig::cube6::PRESETS {
        v.push((name.to_string(), play6(preset6(name), 0, 0, &d)));
    }
    for (name, seed, play) in [("cube6", 7, 0), ("cube6", 7, 1), ("cube6", 7, 105)] {
        let c = play6(noisy6(name), seed, play, &d);
        v.push((format!("{name} noise seed {seed} play {play}"), c));
    }
    for name in ["cube6-C", "cube6-qc", "cube6-450"] {
        v.push((
            format!("{name} noise seed 3 play 2"),
            play6(noisy6(name), 3, 2, &d),
        ));
    }
    v.push(("cube6 tuned, noise".into(), play6(tuned6(), 11, 4, &d)));
    v.push(("cube6-qc bump stop".into(), play6(bumping_qc(), 0, 0, &d)));
    v.push((
        "cube6-E noise at 2048 Hz".into(),
        play6(noisy6("cube6-E"), 9, 3, &cube6_road_like(2048.0, 1.0)),
    ));
    v.push((
        "cube6-D at 300 Hz".into(),
        play6(preset6("cube6-D"), 0, 0, &cube6_road_like(300.0, 2.0)),
    ));
    v.push((
        "cube6-qc noise 60 s bench drive".into(),
        play6(noisy6("cube6-qc"), 1, 0, &cube6_road_like(1024.0, 60.0)),
    ));
    for (name, p) in [("cube6-qc", noisy6("cube6-qc")), ("cube6 tuned", tuned6())] {
        let fc = p.controller_rate_hz;
        let mut rig = Cube6Rig::new(p, 2).unwrap();
        let obs = rig.run_at_controller_rate(&refs6(fc)).unwrap();
        let c = fnv(obs.iter().flatten().map(|x| x.to_bits()));
        v.push((format!("{name} noise at the controller rate"), c));
    }
    let q = QuarterCar::default();
    let road: Vec<f64> = (0..2048)
        .map(|i| 2e-3 * (2.0 * PI * 3.0 * i as f64 / 512.0).sin().powi(3))
        .collect();
    let [spindle, body] = q.road_response(&road, 512.0, 8);
    let c = fnv(spindle.iter().chain(&body).map(|x| x.to_bits()));
    v.push(("quarter car on a road".into(), c));
    let rows = preset6("cube6").angular_acceleration_rows().unwrap();
    let c = fnv(rows.iter().flatten().map(|x| x.to_bits()));
    v.push(("cube6 angular acceleration rows".into(), c));
}

/// A continuous state-space rig file: two inputs, three outputs, four states (two
/// lightly damped modes), with feed-through.
const CONTINUOUS: &str = "kind = \"statespace\"
name = \"two modes\"
time = \"continuous\"
fs = 1024.0
inputs = [\"d1\", \"d2\"]
outputs = [\"y1\", \"y2\", \"f\"]
units_in = [\"m\", \"m\"]
units_out = [\"m\", \"m\", \"N\"]
a = [[0.0, 1.0, 0.0, 0.0], [-39478.4, -25.1, 1000.0, 0.0], [0.0, 0.0, 0.0, 1.0], [2000.0, 0.0, -157913.7, -50.3]]
b = [[0.0, 0.0], [39478.4, 0.0], [0.0, 0.0], [0.0, 157913.7]]
c = [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [100.0, 0.5, -100.0, 0.0]]
d = [[0.0, 0.0], [0.0, 0.0], [0.0, 1.0e3]]
";

/// A discrete rig file (a damped oscillator and a first-order lag).
const DISCRETE: &str = "kind = \"statespace\"
time = \"discrete\"
fs = 512.0
inputs = [\"u\"]
outputs = [\"y\", \"z\"]
units_in = [\"V\"]
units_out = [\"m\", \"m/s\"]
a = [[1.8, -0.9, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.7]]
b = [[1.0], [0.0], [0.3]]
c = [[0.01, 0.02, 0.0], [0.0, 0.0, 1.0]]
";

fn statespace_cases(v: &mut Vec<(String, u64)>) {
    let fs = 1024.0;
    let n = 3000;
    let drive = Signals::from_channels(
        fs,
        &["d1", "d2"],
        vec![
            (0..n)
                .map(|i| 1e-3 * (2.0 * PI * 17.0 * i as f64 / fs).sin())
                .collect(),
            (0..n)
                .map(|i| 5e-4 * (2.0 * PI * (5.0 + 0.02 * i as f64) * i as f64 / fs).cos())
                .collect(),
        ],
    )
    .unwrap();
    let model = RigModel::from_toml_str(CONTINUOUS, "continuous.toml").unwrap();
    let mut rig = model.build(0).unwrap();
    v.push((
        "statespace continuous".into(),
        checksum(&rig.play(&drive).unwrap()),
    ));
    let u: Vec<f64> = (0..2000)
        .map(|i| if i % 300 < 150 { 1.0 } else { -0.5 })
        .collect();
    let model = RigModel::from_toml_str(DISCRETE, "discrete.toml").unwrap();
    let mut rig = model.build(0).unwrap();
    let d = Signals::from_channels(512.0, &["u"], vec![u]).unwrap();
    v.push((
        "statespace discrete".into(),
        checksum(&rig.play(&d).unwrap()),
    ));
}

/// `twr rig info --json` of a rig, as its checksum.
fn report(model: &RigModel) -> u64 {
    text_checksum(&serde_json::to_string(&model.report().unwrap()).unwrap())
}

fn report_cases(v: &mut Vec<(String, u64)>) {
    let none = Overrides::default();
    for name in [
        "B",
        "D",
        "E",
        "F",
        "cube6",
        "cube6-F",
        "cube6-qc",
        "cube6-450",
    ] {
        let m = RigModel::load(name, &none).unwrap();
        v.push((format!("report {name}"), report(&m)));
    }
    let lab = Overrides {
        physics: Some(Physics::Lab),
        ..Overrides::default()
    };
    v.push((
        "report F lab".into(),
        report(&RigModel::load("F", &lab).unwrap()),
    ));
    let mut p = RigParams::preset("F").unwrap();
    p.pid_pitch.kd = 0.5;
    p.delta_p_feedback_v_per_pa = 5e-8;
    p.payload_kg = 200.0;
    v.push(("report F tuned".into(), report(&RigModel::Table(p))));
    for (name, text) in [("continuous", CONTINUOUS), ("discrete", DISCRETE)] {
        let m = RigModel::from_toml_str(text, name).unwrap();
        v.push((format!("report statespace {name}"), report(&m)));
    }
    // the refusals of an unstable closed loop, in each modal loop
    let mut z = RigParams::preset("F").unwrap();
    z.pid_z.kp = 3000.0;
    let mut pitch = RigParams::preset("B").unwrap();
    pitch.payload_kg = 450.0;
    pitch.pid_pitch.kp = 2500.0;
    for (name, p) in [("Z", z), ("pitch", pitch)] {
        let e = p.check_closed_loop_stable().unwrap_err().to_string();
        v.push((format!("unstable {name} loop refusal"), text_checksum(&e)));
    }
}

/// (case, checksum) of every case; the expected values are in [`GOLDEN`].
fn cases() -> Vec<(String, u64)> {
    let mut v = Vec::new();
    cube6_cases(&mut v);
    statespace_cases(&mut v);
    report_cases(&mut v);
    v
}

/// Made before the restructuring of issue 25 (see the module doc).
const GOLDEN: &[(&str, u64)] = &[
    ("cube6", 0xbc87358444967e0b),
    ("cube6-C", 0x9f31204b9c280281),
    ("cube6-D", 0xb1af16063c98290a),
    ("cube6-E", 0xf6961e4856e52a8b),
    ("cube6-E-prime", 0xf6961e4856e52a8b),
    ("cube6-F", 0x310191a1c5f9594f),
    ("cube6-qc", 0x5cef5d5dd258434c),
    ("cube6-450", 0x482c6be30bec34b9),
    ("cube6 noise seed 7 play 0", 0xf4e47e4ba1804aa3),
    ("cube6 noise seed 7 play 1", 0x636c5c5a27b13952),
    ("cube6 noise seed 7 play 105", 0x30edf33d9c9dc01c),
    ("cube6-C noise seed 3 play 2", 0xbcfb3d05401b3f64),
    ("cube6-qc noise seed 3 play 2", 0x90cdd9c183f4e6e6),
    ("cube6-450 noise seed 3 play 2", 0x5f66e6dc5bf96812),
    ("cube6 tuned, noise", 0xa05bea82b6b43ca6),
    ("cube6-qc bump stop", 0xfbc693388e224a22),
    ("cube6-E noise at 2048 Hz", 0xcb5cfd951ce2d47b),
    ("cube6-D at 300 Hz", 0x834e213a1af1fa15),
    ("cube6-qc noise 60 s bench drive", 0x519253d68bc2037b),
    ("cube6-qc noise at the controller rate", 0x9f75c865fac57572),
    (
        "cube6 tuned noise at the controller rate",
        0xac8f4c0745e272b9,
    ),
    ("quarter car on a road", 0x0af8a15aa4fedb73),
    ("cube6 angular acceleration rows", 0xe20277e919e568ae),
    ("statespace continuous", 0x45f538a9a7971592),
    ("statespace discrete", 0x757d8d7f9fef06a3),
    ("report B", 0x74e73505833357f0),
    ("report D", 0x16d257023fd01136),
    ("report E", 0xc26254e389111a1b),
    ("report F", 0x8bccd0750d9fb2a8),
    ("report cube6", 0x4bab76a90903281f),
    ("report cube6-F", 0x39e9ed3e7cb871af),
    ("report cube6-qc", 0x9e394c43b52a2158),
    ("report cube6-450", 0xd80d8f1aa5caf085),
    ("report F lab", 0x30e0b310b07c5801),
    ("report F tuned", 0x80b362c01d10f392),
    ("report statespace continuous", 0xa31ecce80ff96169),
    ("report statespace discrete", 0x8a7703bd374e6e59),
    ("unstable Z loop refusal", 0x39a9285faf9ad966),
    ("unstable pitch loop refusal", 0xf0e3f12487ccd856),
];

#[test]
fn cube6_statespace_and_reports_are_bit_identical_to_before_the_restructuring() {
    assert_golden(&cases(), GOLDEN);
}
