//! The robust study (issue 10) on `lab` physics: case ids and settings, the per-case
//! fields, and the mechanism at work on a short road target: the paper's 2-stage
//! diverges on the nonlinear, noisy table, twr's robust variant of it does not and ends
//! lower.

use twr_engine::Strategy;
use twr_rig::Physics;
use twr_study::robust::{RobustSettings, RobustStudy};
use twr_study::twr::TwrSettings;
use twr_study::{find_case, Study};

fn short(variants: &[&str], seeds: &[u64]) -> RobustSettings {
    RobustSettings {
        twr: TwrSettings {
            road_s: 20.0,
            ..TwrSettings::default()
        },
        targets: vec!["road".into()],
        conditions: vec!["F".into()],
        strategies: vec![Strategy::TwoStage],
        variants: variants.iter().map(|v| v.to_string()).collect(),
        seeds: seeds.to_vec(),
        ..RobustSettings::default()
    }
}

#[test]
fn case_ids_span_variants_and_seeds_and_bad_settings_are_refused() {
    let s = RobustStudy::new(short(&["plain", "robust"], &[1, 2, 3])).unwrap();
    let ids: Vec<String> = s.case_ids().iter().map(|c| c.to_string()).collect();
    assert_eq!(ids.len(), 6);
    assert_eq!(ids[0], "road/F/two-stage/plain/1");
    assert_eq!(ids[5], "road/F/two-stage/robust/3");
    let e = RobustStudy::new(short(&["plain", "fast"], &[1]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("'fast'") && e.contains("backoff"), "{e}");
    let e = RobustStudy::new(short(&["plain"], &[1, 1]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("seeds") && e.contains("twice"), "{e}");
    assert_eq!(RobustSettings::default().physics, Physics::Lab);
    assert_eq!(RobustSettings::default().seeds, [1, 2, 3]);
}

#[test]
fn on_lab_physics_the_robust_two_stage_converges_where_the_plain_one_diverges() {
    let s = RobustStudy::new(short(&["plain", "robust"], &[2])).unwrap();
    let run = |id: &str| {
        let id = find_case(&s, id).unwrap();
        s.run_case(&id).unwrap()
    };
    let plain = run("road/F/two-stage/plain/2");
    let robust = run("road/F/two-stage/robust/2");
    for r in [&plain, &robust] {
        assert_eq!(r.case.physics.as_deref(), Some("lab"));
        assert_eq!(r.case.iterations.len(), 13, "8 Z + 5 P updates");
        assert_eq!(r.seed, 2);
    }
    assert!(plain.case.diverged, "the paper's 2-stage on lab physics");
    assert!(!robust.case.diverged);
    // Robust ends at least 2x lower in Z than plain's best update, and its last update
    // is within 5 % of its best (nothing to hand back).
    assert!(
        robust.case.z_error < 0.5 * plain.z_error_best,
        "robust Z {} vs plain best {}",
        robust.case.z_error,
        plain.z_error_best
    );
    assert!(robust.case.z_error <= 1.05 * robust.z_error_best);
    assert!(robust.case.p_error < plain.p_error_best);
    // Typed round trip of the case JSON (the study file's fields).
    let v = serde_json::to_value(&robust).unwrap();
    for k in [
        "target",
        "condition",
        "strategy",
        "variant",
        "seed",
        "z_error",
        "p_error",
        "physics",
        "best_update",
        "diverged",
        "iterations",
    ] {
        assert!(v.get(k).is_some(), "{k}");
    }
}

#[test]
fn the_last_drive_played_again_moves_only_with_the_noise() {
    let settings = |physics: Physics| RobustSettings {
        twr: TwrSettings {
            sine_s: 5.0,
            ..TwrSettings::default()
        },
        physics,
        targets: vec!["sine".into()],
        conditions: vec!["B".into()],
        strategies: vec![Strategy::ModalZ],
        variants: vec!["robust".into()],
        seeds: vec![1],
        ..RobustSettings::default()
    };
    let run = |physics| {
        let s = RobustStudy::new(settings(physics)).unwrap();
        let id = find_case(&s, "sine/B/modal-z/robust/1").unwrap();
        s.run_case(&id).unwrap()
    };
    // Noise-free linear table: the same drive gives the same errors, to the bit.
    let lin = run(Physics::Linear);
    assert_eq!(lin.z_error_repeat, lin.case.z_error);
    assert_eq!(lin.p_error_repeat, lin.case.p_error);
    // Lab physics: the next update's noise moves the pitch (all noise on B) by a few
    // per cent of itself, and Z by a little.
    let lab = run(Physics::Lab);
    let moved = |a: f64, b: f64| (a - b).abs() / b;
    let p = moved(lab.p_error_repeat, lab.case.p_error);
    assert!(p > 1e-4 && p < 0.1, "P moved by {p}");
    let z = moved(lab.z_error_repeat, lab.case.z_error);
    assert!(z > 1e-4 && z < 0.2, "Z moved by {z}");
    let v = serde_json::to_value(&lab).unwrap();
    assert!(v.get("p_error_repeat").is_some() && v.get("z_error_repeat").is_some());
}
