//! Issue 7: the measurement channels (external reference, valve test mode), the
//! controller's settings and the hydraulic environment.
#![allow(clippy::field_reassign_with_default)]

use std::f64::consts::PI;
use twr_core::{Rig, Signals};
use twr_rig::*;

const FS: f64 = 1024.0;

fn sine_drive(f: f64, amp: f64, n: usize) -> Signals {
    let z: Vec<f64> = (0..n)
        .map(|i| amp * (2.0 * PI * f * i as f64 / FS).sin())
        .collect();
    Signals::from_channels(FS, &["a1", "a2"], vec![z.clone(), z]).unwrap()
}

#[test]
fn reference_is_the_true_pose_sampled_and_held_at_its_own_rate() {
    let mut p = RigParams::preset("E").unwrap();
    p.reference_rate_hz = 128.0; // 8 drive samples per reference sample
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let r = rig.play(&sine_drive(3.0, 1e-3, 2048)).unwrap();
    assert_eq!(r.names().len(), N_OBSERVED);
    let rf = r.by_name("ref_a1").unwrap();
    let tr = r.by_name("a1_true").unwrap();
    let sensed = r.by_name("a1").unwrap();
    // held: constant within each block of 8 drive samples
    for b in 10..200 {
        let blk = &rf[8 * b..8 * b + 8];
        assert!(blk.iter().all(|v| *v == blk[0]), "block {b}");
    }
    // it follows the true position (not the miscalibrated LVDT)
    let amp = |x: &[f64]| {
        x[1024..]
            .iter()
            .cloned()
            .fold(0.0f64, |m, v| m.max(v.abs()))
    };
    assert!(
        (amp(rf) / amp(tr) - 1.0).abs() < 0.01,
        "{} {}",
        amp(rf),
        amp(tr)
    );
    assert!((amp(sensed) / amp(tr) - 1.025).abs() < 0.005);
    // with noise on, it carries its own noise (5 um per sample)
    let mut p = RigParams::default();
    p.noise = true;
    let mut rig = VirtualRig::new(p, 3).unwrap();
    let n = 10 * 1024;
    let r = rig
        .play(&Signals::from_channels(FS, &["a1", "a2"], vec![vec![0.0; n]; 2]).unwrap())
        .unwrap();
    let d: Vec<f64> = r.by_name("ref_a1").unwrap()[1024..]
        .iter()
        .zip(&r.by_name("a1_true").unwrap()[1024..])
        .map(|(a, b)| a - b)
        .collect();
    let dn = twr_core::rms(&d);
    assert!((4e-6..9e-6).contains(&dn), "reference noise {dn:e}");
}

#[test]
fn lvdt_settings_scale_and_shift_the_reading() {
    let mut p = RigParams::default();
    p.lvdt_gain = [1.1, 1.0];
    p.lvdt_offset_m = [2e-4, 0.0];
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let n = 4096;
    let r = rig
        .play(
            &Signals::from_channels(FS, &["a1", "a2"], vec![vec![1e-3; n], vec![1e-3; n]]).unwrap(),
        )
        .unwrap();
    // the loop regulates the reading to 1 mm: true = (1 mm - 0.2 mm) / 1.1
    let t = r.by_name("a1_true").unwrap()[n - 1];
    assert!((t - 0.8e-3 / 1.1).abs() < 2e-6, "{t}");
    assert!((r.by_name("a1").unwrap()[n - 1] - 1e-3).abs() < 2e-6);
}

#[test]
fn cg_offset_correction_cancels_the_offset() {
    let mut p = RigParams::preset("F").unwrap();
    p.cg_offset_correction_m = -p.cg_offset_m;
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let r = rig.play(&sine_drive(20.0, 1e-3, 4096)).unwrap();
    let a1 = r.by_name("a1_true").unwrap();
    let a2 = r.by_name("a2_true").unwrap();
    let pr: Vec<f64> = a1.iter().zip(a2).map(|(x, y)| 0.5 * (x - y)).collect();
    assert!(twr_core::rms(&pr) < 1e-12, "{}", twr_core::rms(&pr));
    let mut bad = RigParams::default();
    bad.cg_offset_correction_m = 0.3;
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("cg_offset_correction_m"), "{e}");
}

#[test]
fn valve_loop_gain_past_the_pilot_limit_is_refused() {
    let mut p = RigParams::default();
    // w_v = 3.4 x 2 pi 600 > 2 zeta_p w_p = 2 pi 2000
    p.valve_loop_gain_a_per_v = [1.0, 3.4];
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("valve_loop_gain_a_per_v[1]") && e.contains("unstable"),
        "{e}"
    );
    p.valve_loop_gain_a_per_v = [1.0, 3.2];
    p.validate().unwrap();
    // the valve test mode refuses drives faster than the plant rate
    let mut v = ValveTestRig::new(RigParams::default(), 0).unwrap();
    let d = Signals::from_channels(40_000.0, &["u1", "u2"], vec![vec![0.0; 8]; 2]).unwrap();
    assert!(v.play(&d).is_err());
}

#[test]
fn hydraulic_environment_sets_the_noise_level() {
    let p = RigParams::default();
    assert_eq!(p.hydraulic_noise_factor(40.0).unwrap(), 1.0);
    let mut dirty = p.clone();
    dirty.oil_cleanliness = "19/17/14".into();
    assert!((dirty.hydraulic_noise_factor(40.0).unwrap() - 4.0).abs() < 1e-9);
    let mut nas = p.clone();
    nas.oil_cleanliness = "NAS 4".into();
    assert_eq!(nas.cleanliness_noise_factor().unwrap(), 1.0);
    let mut bad = p.clone();
    bad.oil_cleanliness = "very clean".into();
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("oil_cleanliness") && e.contains("very clean"),
        "{e}"
    );
    // hot oil: thinner, the bearing turns turbulent below the supply pressure
    assert!(p.bearing_transition_pressure(40.0) > p.supply_pressure_pa);
    assert!(p.bearing_transition_pressure(50.0) < p.supply_pressure_pa);
    assert!(p.hydraulic_noise_factor(50.0).unwrap() > 3.0);
    // too high a pressure does the same at 40 degC
    let mut hp = p.clone();
    hp.supply_pressure_pa = 32e6;
    assert!(hp.hydraulic_noise_factor(40.0).unwrap() > 3.0);
    // measured: dirtier oil, more table noise (about 4x)
    let rest = |q: RigParams| -> f64 {
        let mut q = q;
        q.noise = true;
        let mut rig = VirtualRig::new(q, 5).unwrap();
        let n = 10 * 1024;
        let r = rig
            .play(&Signals::from_channels(FS, &["a1", "a2"], vec![vec![0.0; n]; 2]).unwrap())
            .unwrap();
        twr_core::rms(&r.by_name("a1_true").unwrap()[1024..])
    };
    let ratio = rest(dirty) / rest(p);
    assert!((3.0..5.0).contains(&ratio), "{ratio}");
}

#[test]
fn temperature_band_makes_plays_non_repeatable() {
    let mut p = RigParams::default();
    p.noise = true;
    p.hydraulic_noise_flow_rms_m3_per_s = 0.0;
    p.lvdt_noise_rms_m = 0.0;
    p.reference_noise_rms_m = 0.0;
    let d = sine_drive(60.0, 0.5e-3, 4096);
    let diff = |band: f64| -> f64 {
        let mut q = p.clone();
        q.oil_temperature_band_c = band;
        let mut rig = VirtualRig::new(q, 9).unwrap();
        let a = rig.play(&d).unwrap();
        let b = rig.play(&d).unwrap();
        let x: Vec<f64> = a
            .by_name("a1_true")
            .unwrap()
            .iter()
            .zip(b.by_name("a1_true").unwrap())
            .map(|(u, v)| u - v)
            .collect();
        twr_core::rms(&x)
    };
    assert_eq!(diff(0.0), 0.0);
    assert!(diff(10.0) > 1e-8, "{}", diff(10.0));
}
