//! Issue 7 "Verified by": each procedure on its own condition, noise on.
#![allow(clippy::field_reassign_with_default)]

use twr_calib::*;
use twr_rig::RigParams;

fn table(preset: &str, noise: bool, seed: u64) -> VirtualTable {
    let mut p = RigParams::preset(preset).unwrap();
    p.noise = noise;
    VirtualTable::new(p, seed).unwrap()
}

#[test]
fn span_matching_recovers_c_and_leaves_b() {
    let mut t = table("C", true, 1);
    let r = span::match_spans(&mut t, &span::SpanOptions::default(), true).unwrap();
    println!(
        "C span: measured {:.4} %, spans {:?}",
        r.before.mismatch_pct, r.span_after_v_per_m
    );
    assert!(
        (r.before.mismatch_pct - 5.0).abs() < 0.05,
        "{}",
        r.before.mismatch_pct
    );
    for s in r.span_after_v_per_m {
        assert!((s / 1e4 - 1.0).abs() < 5e-4, "{s}");
    }
    assert!(r.after.unwrap().mismatch_pct.abs() < 0.05);
    let mut b = table("B", true, 2);
    let r = span::match_spans(&mut b, &span::SpanOptions::default(), false).unwrap();
    assert!(
        r.before.mismatch_pct.abs() < 0.05,
        "{}",
        r.before.mismatch_pct
    );
}

#[test]
fn valve_dynamics_matching_recovers_d_and_leaves_b() {
    let mut t = table("D", true, 3);
    let r = valve::match_dynamics(&mut t, &valve::ValveOptions::default(), true).unwrap();
    println!(
        "D valve: measured {:.4} %, K_vl {:?}, after {:.4} %, f90 {:?}",
        r.before.mismatch_pct,
        r.k_vl_after,
        r.after.as_ref().unwrap().mismatch_pct,
        r.before.f90_hz
    );
    assert!(
        (r.before.mismatch_pct - 5.0).abs() < 0.1,
        "{}",
        r.before.mismatch_pct
    );
    for k in r.k_vl_after {
        assert!((k - 1.0).abs() < 1e-3, "{k}");
    }
    assert!(r.square_check.passes);
    let after = r.after.unwrap();
    assert!(after.mismatch_pct.abs() < 0.1);
    assert!(after.normalised_difference_rms < 0.1 * r.before.normalised_difference_rms);
    let mut b = table("B", true, 4);
    let r = valve::match_dynamics(&mut b, &valve::ValveOptions::default(), false).unwrap();
    assert!(
        r.before.mismatch_pct.abs() < 0.1,
        "{}",
        r.before.mismatch_pct
    );
}

#[test]
fn lvdt_calibration_recovers_e_and_leaves_b() {
    let mut t = table("E", true, 5);
    let r = lvdt::calibrate(&mut t, &lvdt::LvdtOptions::default(), true).unwrap();
    println!(
        "E lvdt: measured {:.4} %, errors {:?}, noise lvdt {:e} ref {:e}",
        r.mismatch_pct,
        r.calibration_error,
        r.fits[0].lvdt_noise_rms_m,
        r.fits[0].reference_noise_rms_m
    );
    assert!((r.mismatch_pct - 5.0).abs() < 0.05, "{}", r.mismatch_pct);
    assert!((r.calibration_error[0] - 0.025).abs() < 5e-4);
    assert!((r.calibration_error[1] + 0.025).abs() < 5e-4);
    for g in r.gain_after_correction.unwrap() {
        assert!((g - 1.0).abs() < 5e-4, "{g}");
    }
    // both see the table's hydraulic motion (~5 um); the reference adds its own 5 um
    let (nl, nr) = (r.fits[0].lvdt_noise_rms_m, r.fits[0].reference_noise_rms_m);
    assert!(
        (2e-6..12e-6).contains(&nl) && nr > nl && nr < 15e-6,
        "{nl:e} {nr:e}"
    );
    let mut b = table("B", true, 6);
    let r = lvdt::calibrate(&mut b, &lvdt::LvdtOptions::default(), false).unwrap();
    assert!(r.mismatch_pct.abs() < 0.05, "{}", r.mismatch_pct);
}

#[test]
fn offset_removal_recovers_f() {
    let mut t = table("F", true, 7);
    let r = offset::remove_offset(&mut t, &offset::OffsetOptions::default(), true).unwrap();
    println!(
        "F offset: {:.4} % of d/2 ({:e} m), residual |P/Z| {:e}, static {:e}",
        r.offset_pct_of_half_spacing, r.offset_m, r.residual_pitch_ratio, r.static_pitch_ratio
    );
    // the hydraulic pitch noise limits the estimate to about +/-0.1 % of d/2
    assert!(
        (r.offset_pct_of_half_spacing - 5.0).abs() < 0.25,
        "{}",
        r.offset_pct_of_half_spacing
    );
    let first = r.measurements[0].magnitude[2];
    assert!(
        r.residual_pitch_ratio < 0.1 * first,
        "{} {first}",
        r.residual_pitch_ratio
    );
}

#[test]
fn offset_removal_leaves_b_near_zero() {
    let mut b = table("B", true, 8);
    let o = offset::OffsetOptions {
        refinements: 2,
        ..offset::OffsetOptions::default()
    };
    let r = offset::remove_offset(&mut b, &o, false).unwrap();
    assert!(
        r.offset_pct_of_half_spacing.abs() < 0.25,
        "{}",
        r.offset_pct_of_half_spacing
    );
}

#[test]
fn bad_settings_are_refused_with_a_reason() {
    let mut t = table("B", false, 0);
    let mut s = t.settings();
    s.valve_span_v_per_m[1] = 0.0;
    let e = t.set_settings(&s).unwrap_err().to_string();
    assert!(
        e.contains("valve_span_v_per_m[1]") && e.contains("positive"),
        "{e}"
    );
    // a valve gain past the pilot's limit makes the spool loop unstable
    let e = valve::square_check(&mut t, [4.0, 1.0], &valve::ValveOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("valve_loop_gain_a_per_v[0]") && e.contains("unstable"),
        "{e}"
    );
    // a stable but ringing valve loop fails the square-wave check
    let e = valve::square_check(&mut t, [1.0, 2.8], &valve::ValveOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("square-wave check") && e.contains("valve 2"),
        "{e}"
    );
    // the settings are untouched by the refusals
    assert_eq!(t.settings().valve_loop_gain_a_per_v, [1.0, 1.0]);
}
