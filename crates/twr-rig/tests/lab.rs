//! Lab physics: the flow-corrected ZOH integrator against fine RK4, the physics
//! bundle in rig files, and the physical plausibility of the nonlinear valve.
#![allow(clippy::field_reassign_with_default)]

use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::*;

/// Controller-rate references that drive the lab rig hard: a step of 11 mm (the PID's
/// command passes the 10 V rated command, so the spools sit on their stops), then a
/// 16 Hz sine of 6 mm in Z with 1 mm of pitch, the step ramping out (load pressures
/// reach and pass the supply pressure).
fn hard_refs(fc: f64) -> Vec<[f64; 2]> {
    (0..3000)
        .map(|k| {
            let t = k as f64 / fc;
            if t < 0.01 {
                [0.0, 0.0]
            } else if t < 0.06 {
                [11e-3, 11e-3]
            } else {
                let s = (2.0 * PI * 16.0 * (t - 0.06)).sin();
                let ramp = (1.0 - (t - 0.06) / 0.24).max(0.0);
                let z = 11e-3 * ramp + 6e-3 * s;
                let pch = 1e-3 * (2.0 * PI * 16.0 * (t - 0.06)).cos();
                [z + pch, z - pch]
            }
        })
        .collect()
}

fn lab(preset: &str) -> RigParams {
    let mut p = RigParams::preset(preset).unwrap();
    p.apply_physics(Physics::Lab);
    p
}

fn worst(a: &[[f64; NOBS]], b: &[[f64; NOBS]], c: usize) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x[c] - y[c]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn flow_corrected_zoh_matches_fine_rk4() {
    // Lab physics on preset F (450 kg, CG offset), noise off so that only the
    // integration differs. RK4 at 10 steps per 50 us plant step is the reference: it
    // agrees with 50 steps to 4e-9 m, so the differences below are the fast method's.
    let mut p = lab("F");
    p.noise = false;
    let refs = hard_refs(p.controller_rate_hz);
    let fast = VirtualRig::new(p.clone(), 0)
        .unwrap()
        .run_at_controller_rate(&refs)
        .unwrap();
    let mut q = p.clone();
    q.integrator = Integrator::Rk4;
    q.rk4_substeps = 10;
    let fine = VirtualRig::new(q, 0)
        .unwrap()
        .run_at_controller_rate(&refs)
        .unwrap();
    // the case exercises both nonlinearities: spools on their stops, load pressure
    // past the supply pressure (the orifice law's guarded end)
    let stop = p.spool_stop_m();
    let on_stop = fine
        .iter()
        .filter(|o| o[4].abs() >= stop * (1.0 - 1e-9))
        .count();
    let peak_dp = fine
        .iter()
        .map(|o| o[6].abs().max(o[7].abs()))
        .fold(0.0, f64::max);
    assert!(on_stop >= 30, "spool 1 on its stop for {on_stop} samples");
    assert!(
        peak_dp > p.supply_pressure_pa,
        "peak load pressure {peak_dp:e} Pa"
    );
    // Tolerances, about 3x the measured worst differences (0.66 um, 0.6 um, 0.14 MPa,
    // 0.5 mV): the instant errors of the fast method on this extreme case are 1e-4 of
    // the 11 mm motion, 20x below the table's 5 um noise and two orders below the TWR
    // errors of the paper (1-2 % rms); the pressure error is largest on the steepest
    // rise (5 MPa per controller sample), a timing error of about 3 us. Holding the
    // correction over the step without the midpoint extrapolation gives 5 um.
    let (da1, da2) = (worst(&fast, &fine, 2), worst(&fast, &fine, 3));
    let (ds, ddp, du) = (
        worst(&fast, &fine, 4),
        worst(&fast, &fine, 6),
        worst(&fast, &fine, 8),
    );
    assert!(
        da1 < 2e-6 && da2 < 2e-6,
        "a1_true {da1:e} m, a2_true {da2:e} m"
    );
    assert!(ds < 2e-6, "spool1 {ds:e} m");
    assert!(ddp < 5e5, "dp1 {ddp:e} Pa");
    assert!(du < 2e-3, "u1 {du:e} V");
}

/// A road-like drive at 1024 Hz, `seconds` long, about 1.6 mm rms in Z with pitch.
fn road(seconds: f64) -> Signals {
    let fs = 1024.0;
    let n = (seconds * fs) as usize;
    let f = [2.3, 5.1, 9.7, 17.3, 31.0, 47.0];
    let amp = [1.4e-3, 1.0e-3, 5e-4, 2.5e-4, 1e-4, 5e-5];
    let z: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            let fade = (t / 0.5).min(1.0);
            fade * f
                .iter()
                .zip(&amp)
                .enumerate()
                .map(|(j, (fj, aj))| aj * (2.0 * PI * fj * t + j as f64).sin())
                .sum::<f64>()
        })
        .collect();
    let a2: Vec<f64> = (0..n).map(|i| 0.8 * z[(i + 40).min(n - 1)]).collect();
    Signals::from_channels(fs, &["a1", "a2"], vec![z, a2]).unwrap()
}

#[test]
fn lab_play_at_a_road_level_agrees_with_rk4() {
    // What a TWR run sees: the response of a play at 1024 Hz, noise on (the same noise
    // enters both integrators).
    let p = lab("C");
    let d = road(3.0);
    let fast = VirtualRig::new(p.clone(), 5).unwrap().play(&d).unwrap();
    let mut q = p;
    q.integrator = Integrator::Rk4;
    q.rk4_substeps = 4;
    let fine = VirtualRig::new(q, 5).unwrap().play(&d).unwrap();
    for ch in ["a1", "a2", "a1_true", "dp1"] {
        let a = fast.by_name(ch).unwrap();
        let b = fine.by_name(ch).unwrap();
        let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
        let rel = twr_core::rms(&diff) / twr_core::rms(b);
        // 1e-4: a hundredth of the smallest TWR error worth reporting (1 %)
        assert!(rel < 1e-4, "{ch}: relative rms difference {rel:e}");
    }
}

#[test]
fn spool_stops_at_the_rated_flow_and_does_not_wind_up() {
    // The empty table with kp = 2 V/mm and a 12 mm step: the PID asks for 24 V, 2.4
    // times the rated command, i.e. 2.4 m/s of table velocity on the linear valve; the
    // spool stops at rated_flow / K_q and the table moves at most at rated_flow / A.
    let mut p = lab("B");
    p.noise = false;
    p.payload_kg = 0.0;
    p.orifice_nonlinearity = false; // the stop alone: the velocity limit is exact
    p.pid_z.kp = 2000.0;
    let fc = p.controller_rate_hz;
    let refs: Vec<[f64; 2]> = (0..2000)
        .map(|k| if k < 10 { [0.0; 2] } else { [12e-3; 2] })
        .collect();
    let out = VirtualRig::new(p.clone(), 0)
        .unwrap()
        .run_at_controller_rate(&refs)
        .unwrap();
    let stop = p.spool_stop_m();
    assert!((stop - 1e-3).abs() < 1e-15);
    let spool_max = out.iter().map(|o| o[4].abs()).fold(0.0, f64::max);
    assert!(spool_max <= stop * (1.0 + 1e-12), "spool {spool_max:e} m");
    // while the spool sits on its stop the mean table velocity is the rated flow over
    // the piston area (less what compresses the oil column); the instantaneous velocity
    // rings above it at the oil-column frequency, the stop limits the flow, not the speed
    let held = out
        .iter()
        .position(|o| o[4] >= stop * (1.0 - 1e-9))
        .unwrap();
    let left = held
        + out[held..]
            .iter()
            .position(|o| o[4] < stop * 0.999)
            .unwrap();
    let mean_v = |o: &[[f64; NOBS]]| (o[left][2] - o[held][2]) * fc / (left - held) as f64;
    let v_rated = p.rated_flow_m3_per_s / p.piston_area_m2;
    let v_sat = mean_v(&out);
    assert!(
        left - held > 50 && v_sat <= v_rated && v_sat > 0.95 * v_rated,
        "mean table velocity {v_sat} m/s on the stop ({held}..{left}) against {v_rated} m/s"
    );
    // no windup: once the command falls below the rated 10 V the spool leaves the stop
    // within a controller sample or two (the valve loop's own lag, 1/w_v = 0.27 ms)
    let below = held + out[held..].iter().position(|o| o[8] < 9.9).unwrap();
    assert!(
        left + 1 >= below && left <= below + 5,
        "command below rated at sample {below}, spool off the stop at {left}"
    );
    // the 90 % point of the step: no sooner than at the rated velocity; the linear
    // valve, for contrast, gets there much sooner
    let t90 = |o: &[[f64; NOBS]]| o.iter().position(|v| v[2] >= 0.9 * 12e-3).unwrap();
    let t_sat = t90(&out);
    assert!(t_sat as f64 >= 10.0 + 0.9 * 12e-3 / v_rated * fc, "{t_sat}");
    let mut lin = p.clone();
    lin.spool_saturation = false;
    let out = VirtualRig::new(lin, 0)
        .unwrap()
        .run_at_controller_rate(&refs)
        .unwrap();
    let t_lin = t90(&out);
    assert!(
        (t_lin as f64) < 0.8 * t_sat as f64,
        "linear {t_lin}, saturated {t_sat}"
    );
}

#[test]
fn orifice_law_stays_finite_when_the_load_pressure_passes_the_supply() {
    // 450 kg accelerated at ~100 m/s^2 asks for more force than P_s A: the load
    // pressure runs into the supply pressure, where the guarded orifice law reverses
    // the flow instead of taking the square root of a negative number.
    let mut p = lab("F");
    p.noise = false;
    let refs: Vec<[f64; 2]> = (0..4000)
        .map(|k| {
            let t = k as f64 / 1e4;
            let z = 8e-3 * (2.0 * PI * 18.0 * t).sin() * (t / 0.1).min(1.0);
            [z, z]
        })
        .collect();
    let out = VirtualRig::new(p.clone(), 0)
        .unwrap()
        .run_at_controller_rate(&refs)
        .unwrap();
    assert!(out.iter().flatten().all(|v| v.is_finite()));
    // the drive asks for more than the rig can give (the table lags by millimetres), so
    // the load pressure runs past P_s, where the flow reverses into the supply; the
    // pumping of the decelerating mass still pushes it above P_s for a while, which the
    // symmetric-valve model allows (no cavitation or relief valves are modelled)
    let ps = p.supply_pressure_pa;
    let peak = out
        .iter()
        .map(|o| o[6].abs().max(o[7].abs()))
        .fold(0.0, f64::max);
    assert!(peak > ps && peak < 2.0 * ps, "peak {peak:e} Pa");
}

#[test]
fn physics_bundle_keys_and_precedence() {
    // preset -> bundle -> the file's own keys
    let p = RigParams::from_toml_str("preset = \"F\"\nphysics = \"lab\"\n", "lab.toml").unwrap();
    assert_eq!(p.physics, Physics::Lab);
    assert!(p.orifice_nonlinearity && p.spool_saturation && p.noise);
    assert_eq!(p.rated_flow_m3_per_s, 1.5e-3);
    assert_eq!((p.payload_kg, p.total_pitch_inertia()), (450.0, 105.0));
    assert!(
        (p.cg_offset_m - 0.01375).abs() < 1e-15,
        "F's offset is kept"
    );
    let q = RigParams::from_toml_str(
        "preset = \"F\"\nphysics = \"lab\"\npayload_kg = 0.0\nnoise = false\n",
        "lab0.toml",
    )
    .unwrap();
    assert_eq!((q.payload_kg, q.total_pitch_inertia()), (0.0, 36.0));
    assert!(!q.noise && q.orifice_nonlinearity && q.spool_saturation);
    // a bundle from outside (a command line's --physics) replaces the file's and
    // still yields to the file's own keys
    let text = "preset = \"F\"\nphysics = \"linear\"\npayload_kg = 100.0\n";
    let c = RigParams::from_toml_str_with(text, "cli.toml", Some(Physics::Lab)).unwrap();
    assert_eq!(c.physics, Physics::Lab);
    assert!(c.orifice_nonlinearity && c.noise && c.payload_kg == 100.0);
    let c = RigParams::from_toml_str_with(&p.to_toml_string(), "l.toml", Some(Physics::Linear))
        .unwrap();
    assert_eq!(c.physics, Physics::Linear);
    assert!(c.noise, "the complete file writes noise = true itself");
    // linear leaves every preset as it is
    for name in PRESETS {
        let text = format!("preset = \"{name}\"\nphysics = \"linear\"\n");
        let r = RigParams::from_toml_str(&text, "lin.toml").unwrap();
        assert_eq!(r, RigParams::preset(name).unwrap(), "{name}");
    }
    // apply_physics in the API, and back
    let mut b = RigParams::preset("B").unwrap();
    b.apply_physics(Physics::Lab);
    assert_eq!(b, lab("B"));
    b.apply_physics(Physics::Linear);
    assert_eq!(b, RigParams::preset("B").unwrap());
    // a complete lab rig file loads back as itself
    let back = RigParams::from_toml_str(&p.to_toml_string(), "round.toml").unwrap();
    assert_eq!(back, p);
    // names, display, serde
    assert_eq!("lab".parse::<Physics>().unwrap(), Physics::Lab);
    assert_eq!(Physics::Linear.to_string(), "linear");
    assert_eq!(serde_json::to_string(&Physics::Lab).unwrap(), "\"lab\"");
    // rig info states the physics and how it is integrated
    let info = rig_info(&p);
    assert_eq!(info.physics, Physics::Lab);
    assert!(info.nonlinear);
    assert_eq!(info.derived.integrator, "zoh-flow-correction");
    assert_eq!(info.derived.spool_stop_m, Some(1e-3));
    let json = serde_json::to_value(&info).unwrap();
    assert_eq!(json["physics"], "lab");
    assert_eq!(json["params"]["physics"], "lab");
    let lin = rig_info(&RigParams::preset("B").unwrap());
    assert_eq!(
        (lin.physics, lin.derived.integrator.as_str()),
        (Physics::Linear, "zoh")
    );
}

#[test]
fn nonsense_physics_is_refused_naming_file_key_value_and_what_is_allowed() {
    let cases: [(&str, &[&str]); 6] = [
        (
            "physics = \"labb\"\n",
            &["r.toml", "`physics`", "\"labb\"", "linear, lab"],
        ),
        (
            "physics = 3\n",
            &["r.toml", "`physics`", "3", "linear, lab"],
        ),
        (
            "physics = \"lab\"\nrated_flow_m3_per_s = 0.0\n",
            &["r.toml", "rated_flow_m3_per_s", "= 0", "positive"],
        ),
        (
            "rated_flow_m3_per_s = -1.5e-3\n",
            &["r.toml", "rated_flow_m3_per_s", "-0.0015", "positive"],
        ),
        (
            "physics = \"lab\"\npayload_kg = -450.0\n",
            &["r.toml", "payload_kg", "-450", "not negative"],
        ),
        (
            "spool_saturation = \"yes\"\n",
            &["r.toml", "spool_saturation"],
        ),
    ];
    for (text, needles) in cases {
        let e = RigParams::from_toml_str(text, "r.toml")
            .unwrap_err()
            .to_string();
        for n in needles {
            assert!(e.contains(n), "{text:?}: {e}");
        }
    }
    let e = "Lab".parse::<Physics>().unwrap_err().to_string();
    assert!(e.contains("\"Lab\"") && e.contains("linear, lab"), "{e}");
}

#[test]
fn stiff_gains_report_the_rigs_divergence_not_the_drive() {
    let mut p = RigParams::preset("B").unwrap();
    p.pid_z.kp = 1.0e6;
    assert!(p.check_closed_loop_stable().is_err());
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let e = rig.play(&road(1.0)).unwrap_err().to_string();
    assert!(
        e.contains("closed loop diverged at t = 0.0")
            && e.contains("a1_true")
            && e.contains("gains may be unstable")
            && e.contains("kp 1000000"),
        "{e}"
    );
    // kp = -1000 (issue 11): the loop runs away instead of reaching -8.6e153 m
    let mut p = RigParams::preset("B").unwrap();
    p.pid_z.kp = -1000.0;
    let e = p.check_closed_loop_stable().unwrap_err().to_string();
    assert!(
        e.contains("Z loop") && e.contains("pid_z.kp = -1000"),
        "{e}"
    );
    let e = VirtualRig::new(p, 0)
        .unwrap()
        .play(&road(2.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("diverged"), "{e}");
    // a big but stable drive is not a divergence (the bound follows the drive)
    let mut rig = VirtualRig::preset("B", 0).unwrap();
    let n = 1024;
    let big: Vec<f64> = (0..n)
        .map(|i| 2.0 * (2.0 * PI * 1.0 * i as f64 / 1024.0).sin())
        .collect();
    let d = Signals::from_channels(1024.0, &["a1", "a2"], vec![big.clone(), big]).unwrap();
    rig.play(&d).unwrap();
}

#[test]
fn drives_in_a_unit_that_is_not_metres_are_refused() {
    let mut rig = VirtualRig::preset("B", 0).unwrap();
    let d = road(0.5);
    let with_units = |u: [&str; 2]| {
        Signals::new(
            d.fs(),
            d.names().to_vec(),
            u.iter().map(|s| s.to_string()).collect(),
            d.data().to_vec(),
        )
        .unwrap()
    };
    let e = rig
        .play(&with_units(["m", "furlong"]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("'a2'") && e.contains("'furlong'") && e.contains("in m"),
        "{e}"
    );
    let e = rig.play(&with_units(["mm", "mm"])).unwrap_err().to_string();
    assert!(e.contains("'a1'") && e.contains("'mm'"), "{e}");
    let a = rig.play(&with_units(["m", "m"])).unwrap();
    let b = rig.play(&with_units(["", ""])).unwrap();
    assert_eq!(a, b, "SI metres and unlabelled channels play alike");
    let mut valve = ValveTestRig::new(RigParams::preset("B").unwrap(), 0).unwrap();
    let v = Signals::new(
        1000.0,
        vec!["u1".into(), "u2".into()],
        vec!["V".into(), "mA".into()],
        vec![vec![0.0; 10], vec![0.0; 10]],
    )
    .unwrap();
    let e = valve.play(&v).unwrap_err().to_string();
    assert!(
        e.contains("'u2'") && e.contains("'mA'") && e.contains("in V"),
        "{e}"
    );
}

#[test]
fn cached_noise_generators_give_the_bits_of_a_fresh_rig() {
    // Plays of two lengths interleaved on one rig (the generators are reused) against
    // each play on a rig of its own (generators made afresh).
    let p = lab("F");
    let (short, long) = (road(1.0), road(1.7));
    let mut shared = VirtualRig::new(p.clone(), 9).unwrap();
    for (k, d) in [&short, &long, &short, &long, &short].iter().enumerate() {
        let a = shared.play(d).unwrap();
        let mut fresh = VirtualRig::new(p.clone(), 9).unwrap();
        fresh.set_plays(k as u64);
        assert_eq!(a, fresh.play(d).unwrap(), "play {k}");
    }
}
