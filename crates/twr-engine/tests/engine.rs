//! The TWR engine on a linear test rig whose FRF is exactly known.

mod common;

use common::LinearRig;
use std::f64::consts::PI;
use twr_core::Signals;
use twr_engine::engine::{Action, EngineConfig, StopReason};
use twr_engine::limits::{DriveLimits, LimitAction};
use twr_engine::run::{self, FnPlayer, Quiet, RigPlayer};
use twr_engine::{targets, Engine, EngineError, Strategy};

const FS: f64 = 1024.0;

fn engine(strategy: Strategy, cfg: EngineConfig, target: &Signals) -> Engine {
    strategy
        .engine(
            cfg,
            ["a1", "a2"],
            ["a1", "a2"],
            target,
            &[("sensed", ["a1", "a2"]), ("true", ["a1_true", "a2_true"])],
        )
        .unwrap()
}

fn exact_frf(rig: &LinearRig, strategy: Strategy) -> twr_core::frf::Frf {
    match strategy {
        Strategy::Nonmodal => rig.frf(FS, 2048, false, &[0, 1]),
        Strategy::ModalZ => rig.frf(FS, 2048, true, &[0]),
        _ => rig.frf(FS, 2048, true, &[0, 1]),
    }
}

/// Plays the engine's first drive with an exact FRF and returns the record of update 1.
fn first_update(strategy: Strategy, target: &Signals, c1: f64) -> twr_engine::UpdateRecord {
    let mut rig = LinearRig::coupled();
    let mut cfg = EngineConfig::default();
    cfg.iteration.c1 = c1;
    let e = engine(strategy, cfg, target);
    let inv = e.inverse(&exact_frf(&rig, strategy)).unwrap();
    let (state, action) = e.start(&inv).unwrap();
    let Action::Play { update: 1, drive } = action else {
        panic!("{action:?}")
    };
    let resp = twr_core::Rig::play(&mut rig, &drive).unwrap();
    let (state, _) = e.step(&inv, &state, &resp).unwrap();
    state.progress.history[0].clone()
}

#[test]
fn with_the_exact_frf_the_first_drive_meets_the_target() {
    let sine = targets::sine(FS, 20.0);
    let road = targets::road(FS, 30.0, 3);
    for s in [Strategy::Nonmodal, Strategy::Modal] {
        let r = first_update(s, &sine, 1.0);
        assert!(
            r.monitors["sensed"]["Z"] < 2e-3,
            "{s} sine Z {:?}",
            r.monitors
        );
        assert!(
            r.monitors["sensed"]["P"] < 2e-3,
            "{s} sine P {:?}",
            r.monitors
        );
        // The road has content down to 1 Hz where the 2048-tap inverse is still exact.
        let r = first_update(s, &road, 1.0);
        assert!(
            r.monitors["sensed"]["Z"] < 1e-2,
            "{s} road Z {:?}",
            r.monitors
        );
    }
    // With C1 = 0.8 the response is 80 % of the target: error 0.2.
    let r = first_update(Strategy::Modal, &sine, 0.8);
    assert!((r.errors["Z"] - 0.2).abs() < 3e-3, "{:?}", r.errors);
    assert!((r.levels["Z"] - 0.8).abs() < 3e-3, "{:?}", r.levels);
}

#[test]
fn modal_z_leaves_the_pitch_the_coupling_makes() {
    // Only Z is controlled: the unequal actuators and the coupling leave a pitch error
    // that TWR does not see, while Z is met.
    let r = first_update(Strategy::ModalZ, &targets::sine(FS, 20.0), 1.0);
    assert!(r.errors["Z"] < 2e-3, "{:?}", r.errors);
    assert!(r.errors["P"] > 5e-3, "{:?}", r.errors);
}

fn run_identified(strategy: Strategy, c2: f64, updates: usize, noise: f64) -> Vec<f64> {
    let mut rig = LinearRig::coupled();
    rig.noise_rms = noise;
    let mut cfg = EngineConfig::default();
    cfg.iteration.c1 = c2;
    cfg.iteration.c2 = c2;
    cfg.iteration.updates = updates;
    cfg.seed = 11;
    let e = engine(strategy, cfg, &targets::road(FS, 30.0, 5));
    let out = run::run(&e, &mut RigPlayer(&mut rig), &mut Quiet).unwrap();
    assert_eq!(out.stop(), Some(&StopReason::Complete));
    assert_eq!(out.state.progress.history.len(), updates);
    out.state.progress.history.iter().map(|r| r.error).collect()
}

#[test]
fn iteration_converges_monotonically_on_a_well_identified_rig() {
    for c2 in [0.3, 0.8, 1.0] {
        let e = run_identified(Strategy::Modal, c2, 6, 0.0);
        for w in e.windows(2) {
            assert!(w[1] <= w[0] * 1.0001 || w[1] < 1e-4, "C2 {c2}: {e:?}");
        }
        // Each update multiplies the error by about 1 - C2.
        let expect = 0.02f64.max(1.2 * (1.0 - c2).powi(6));
        assert!(*e.last().unwrap() < expect, "C2 {c2}: {e:?}");
    }
    // With 1 um sensor noise on a 1.6 mm record the floor is about 1e-3.
    let e = run_identified(Strategy::Nonmodal, 0.8, 6, 1e-6);
    assert!(e[5] < e[0] && e[5] < 0.02, "{e:?}");
}

#[test]
fn si_report_flags_low_coherence_ranges() {
    let mut rig = LinearRig::coupled();
    rig.noise_rms = 2e-4;
    let mut cfg = EngineConfig::default();
    cfg.si.level = Some(1e-4); // noise swamps the response above the resonance
    let e = engine(Strategy::Modal, cfg, &targets::sine(FS, 20.0));
    let drive = e.si_drive().unwrap();
    let resp = twr_core::Rig::play(&mut rig, &drive).unwrap();
    let (frf, rep) = e.identify(&drive, &resp).unwrap();
    assert_eq!(frf.inputs, ["Z", "P"]);
    assert!(!rep.warnings.is_empty());
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("coherence of Z below 0.9 at") && w.contains("Hz")),
        "{:?}",
        rep.warnings
    );
    assert!(rep.coherence[0].min < 0.9);
    // A clean identification has no warning and a near-exact FRF.
    let mut rig = LinearRig::coupled();
    let e = engine(
        Strategy::Modal,
        EngineConfig::default(),
        &targets::sine(FS, 20.0),
    );
    let drive = e.si_drive().unwrap();
    let resp = twr_core::Rig::play(&mut rig, &drive).unwrap();
    let (frf, rep) = e.identify(&drive, &resp).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    let exact = exact_frf(&rig, Strategy::Modal);
    for l in [20, 40, 100, 150] {
        let d = (frf.block(l) - exact.block(l)).norm() / exact.block(l).norm();
        assert!(d < 0.02, "line {l}: {d}");
    }
}

#[test]
fn records_of_any_length_iterate() {
    for len in [1001usize, 1009, 1500, 2047] {
        let z: Vec<f64> = (0..len)
            .map(|i| {
                let t = i as f64 / FS;
                let w = (PI * i as f64 / (len - 1) as f64).sin().powi(2);
                1e-3 * w * ((2.0 * PI * 7.0 * t).sin() + 0.3 * (2.0 * PI * 23.0 * t).sin())
            })
            .collect();
        let target = Signals::from_channels(FS, &["Z", "P"], vec![z, vec![0.0; len]]).unwrap();
        let rig = LinearRig::coupled();
        let mut cfg = EngineConfig::default();
        cfg.iteration.updates = 5;
        let e = engine(Strategy::Modal, cfg, &target);
        let inv = e.inverse(&exact_frf(&rig, Strategy::Modal)).unwrap();
        let (mut state, mut action) = e.start(&inv).unwrap();
        let mut rig = rig;
        while let Action::Play { drive, .. } = action {
            assert_eq!(
                drive.len(),
                len + 1024 + 2048,
                "target plus the default 1 s + 2 s pads"
            );
            let resp = twr_core::Rig::play(&mut rig, &drive).unwrap();
            (state, action) = e.step(&inv, &state, &resp).unwrap();
        }
        let h = &state.progress.history;
        assert_eq!(h.len(), 5);
        assert!(
            h[4].errors["Z"] < 0.01,
            "len {len}: {:?}",
            h.iter().map(|r| r.errors["Z"]).collect::<Vec<_>>()
        );
    }
}

#[test]
fn a_drive_over_a_limit_is_not_played() {
    let target = targets::sine(FS, 20.0);
    let mut cfg = EngineConfig {
        limits: DriveLimits {
            displacement: Some(0.5e-3),
            ..DriveLimits::none()
        },
        ..Default::default()
    };
    // A low-level identification (5 um rms) stays within the limits.
    cfg.si.level = Some(5e-6);
    let e = engine(Strategy::Modal, cfg.clone(), &target);
    let mut plays = Vec::new();
    let mut rig = LinearRig::coupled();
    let mut player = FnPlayer(|id, d: &Signals| {
        plays.push(id);
        Ok::<_, EngineError>(twr_core::Rig::play(&mut rig, d)?)
    });
    let out = run::run(&e, &mut player, &mut Quiet).unwrap();
    // SI was played, the first drive (about 0.8 mm peak) was refused.
    assert_eq!(plays, [twr_engine::PlayId::Si { pass: 0 }]);
    match out.stop() {
        Some(StopReason::Limit {
            update: 1,
            violations,
        }) => {
            assert_eq!(violations[0].quantity, "displacement");
            assert!(violations[0].value > 0.5e-3);
        }
        other => panic!("{other:?}"),
    }
    assert!(out.state.progress.history.is_empty());
    // Velocity limits work the same way; with `scale` the drive is scaled and played.
    cfg.limits = DriveLimits {
        velocity: Some(0.02),
        action: LimitAction::Scale,
        ..DriveLimits::none()
    };
    cfg.iteration.updates = 2;
    let e = engine(Strategy::Modal, cfg.clone(), &target);
    let mut rig = LinearRig::coupled();
    let out = run::run(&e, &mut RigPlayer(&mut rig), &mut Quiet).unwrap();
    let h = &out.state.progress.history;
    assert_eq!(h.len(), 2);
    assert!(
        h[0].drive_scale < 1.0 && h[0].drive_scale > 0.5,
        "{}",
        h[0].drive_scale
    );
    let drive = e.space().to_drive(FS, &out.state.drive).unwrap();
    assert!(cfg.limits.check(&drive).is_empty());
}

#[test]
fn divergence_is_detected_and_the_best_drive_kept() {
    // The FRF is biased (half the true gain: the inverse doubles the update), C2 = 1.9:
    // each update multiplies the error by about |1 - 3.8| = 2.8.
    let rig = LinearRig::coupled();
    let mut biased = exact_frf(&rig, Strategy::Modal);
    let blocks: Vec<_> = (0..biased.n_lines())
        .map(|l| biased.block(l) * num_complex::Complex64::new(0.5, 0.0))
        .collect();
    biased = twr_core::frf::Frf::from_parts(
        biased.freq.clone(),
        biased.inputs.clone(),
        biased.outputs.clone(),
        blocks,
    );
    let target = targets::sine(FS, 20.0);
    for stop in [true, false] {
        let mut cfg = EngineConfig::default();
        cfg.iteration.c1 = 0.4;
        cfg.iteration.c2 = 1.9;
        cfg.iteration.updates = 8;
        cfg.iteration.stop_on_divergence = stop;
        cfg.limits = DriveLimits::none();
        let e = engine(Strategy::Modal, cfg, &target);
        let inv = e.inverse(&biased).unwrap();
        let (mut state, mut action) = e.start(&inv).unwrap();
        let mut rig = rig.clone();
        let mut drives = Vec::new();
        while let Action::Play { drive, .. } = action {
            drives.push(state.drive.clone());
            let resp = twr_core::Rig::play(&mut rig, &drive).unwrap();
            (state, action) = e.step(&inv, &state, &resp).unwrap();
        }
        let p = &state.progress;
        let errs: Vec<f64> = p.history.iter().map(|r| r.error).collect();
        assert!(p.diverged_at.is_some(), "{errs:?}");
        let best = p.best.unwrap();
        let min = errs.iter().cloned().fold(f64::INFINITY, f64::min);
        assert_eq!(errs[best - 1], min);
        assert_eq!(state.best_drive.as_ref().unwrap(), &drives[best - 1]);
        if stop {
            assert!(
                matches!(p.stop, Some(StopReason::Diverged { .. })),
                "{:?}",
                p.stop
            );
            assert!(errs.len() < 8);
        } else {
            assert_eq!(p.stop, Some(StopReason::Complete));
            assert_eq!(errs.len(), 8);
            assert!(errs[7] > 10.0 * min, "{errs:?}");
        }
    }
}

#[test]
fn two_stage_follows_the_paper_schedule_and_beats_modal_z_on_pitch() {
    let target = targets::sine(FS, 20.0);
    let mut rig = LinearRig::coupled();
    let e = engine(Strategy::TwoStage, EngineConfig::default(), &target);
    let out = run::run(&e, &mut RigPlayer(&mut rig), &mut Quiet).unwrap();
    let h = &out.state.progress.history;
    assert_eq!(h.len(), 13);
    let z = h.iter().filter(|r| r.updated == ["Z"]).count();
    let p = h.iter().filter(|r| r.updated == ["P"]).count();
    assert_eq!((z, p), (8, 5));
    assert_eq!(h[0].updated, ["Z"]);
    assert_eq!(h[12].updated, ["P"]);
    let mut rig = LinearRig::coupled();
    let mz = engine(Strategy::ModalZ, EngineConfig::default(), &target);
    let out_z = run::run(&mz, &mut RigPlayer(&mut rig), &mut Quiet).unwrap();
    let last_z = out_z.state.progress.history.last().unwrap();
    let last_t = h.last().unwrap();
    assert!(
        last_t.errors["P"] < 0.2 * last_z.errors["P"],
        "{:?} vs {:?}",
        last_t.errors,
        last_z.errors
    );
    assert!(last_t.errors["Z"] < 0.01, "{:?}", last_t.errors);
}

#[test]
fn refinement_re_identifies_from_target_shaped_drives() {
    let mut cfg = EngineConfig::default();
    cfg.si.refine = true;
    cfg.iteration.updates = 4;
    let e = engine(Strategy::Modal, cfg, &targets::road(FS, 30.0, 5));
    let mut plays = Vec::new();
    let mut rig = LinearRig::coupled();
    rig.noise_rms = 1e-6;
    let mut player = FnPlayer(|id, d: &Signals| {
        plays.push(id);
        Ok::<_, EngineError>(twr_core::Rig::play(&mut rig, d)?)
    });
    let out = run::run(&e, &mut player, &mut Quiet).unwrap();
    assert_eq!(
        &plays[..2],
        &[
            twr_engine::PlayId::Si { pass: 0 },
            twr_engine::PlayId::Si { pass: 1 }
        ]
    );
    // The refined FRF is still close to the exact one where the road has energy.
    let exact = exact_frf(&LinearRig::coupled(), Strategy::Modal);
    for l in [4, 10, 40] {
        let d = (out.frf.h(0, 0, l) - exact.h(0, 0, l)).norm() / exact.h(0, 0, l).norm();
        assert!(d < 0.02, "line {l}: {d}");
    }
    assert!(
        out.state.progress.history[3].errors["Z"] < 0.02,
        "{:?}",
        out.state.progress.history[3].errors
    );
}

#[test]
fn an_si_drive_over_a_limit_is_not_played() {
    let cfg = EngineConfig {
        limits: DriveLimits {
            displacement: Some(1e-3),
            ..DriveLimits::none()
        },
        ..Default::default()
    };
    let e = engine(Strategy::Modal, cfg, &targets::road(FS, 10.0, 1));
    let mut played = 0;
    let mut player = FnPlayer(|_, d: &Signals| {
        played += 1;
        Ok::<_, EngineError>(d.clone())
    });
    let err = run::run(&e, &mut player, &mut Quiet)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("SI drive was not played") && err.contains("displacement"),
        "{err}"
    );
    assert_eq!(played, 0);
}

/// The damage-band stop rule: with the exact FRF, C1 = 0.5 and C2 = 0.8 the response
/// level goes 0.5, 0.9, 0.98, 0.996: the pseudo-damage ratio of slope m is the level to
/// the m-th power, so [0.9, 1.1] is first met by every slope (3, 5, 8) at update 4.
#[test]
fn the_damage_band_stops_the_iteration_once_every_ratio_is_inside() {
    let sine = targets::sine(FS, 20.0);
    let mut rig = LinearRig::coupled();
    let mut cfg = EngineConfig::default();
    cfg.iteration.c1 = 0.5;
    cfg.iteration.damage_band = Some([0.9, 1.1]);
    let e = engine(Strategy::Modal, cfg.clone(), &sine);
    let inv = e.inverse(&exact_frf(&rig, Strategy::Modal)).unwrap();
    let (mut state, mut action) = e.start(&inv).unwrap();
    while let Action::Play { drive, .. } = &action {
        let resp = twr_core::Rig::play(&mut rig, drive).unwrap();
        (state, action) = e.step(&inv, &state, &resp).unwrap();
    }
    let h = &state.progress.history;
    assert!(
        matches!(action, Action::Stop(StopReason::Goal { update: 4, .. })),
        "{action:?}"
    );
    assert_eq!(h.len(), 4);
    let z1 = &h[0].damage.as_ref().unwrap()["Z"];
    for (m, r) in [3.0, 5.0, 8.0].iter().zip(z1) {
        let want = 0.5f64.powf(*m);
        assert!((r / want - 1.0).abs() < 0.05, "slope {m}: {r} vs {want}");
    }
    let z3 = &h[2].damage.as_ref().unwrap()["Z"];
    assert!(z3[2] < 0.9, "update 3, slope 8: {}", z3[2]);
    let z4 = &h[3].damage.as_ref().unwrap()["Z"];
    assert!(z4.iter().all(|r| (0.9..=1.1).contains(r)), "{z4:?}");
    // A band that cannot make sense is refused with its key.
    cfg.iteration.damage_band = Some([1.2, 1.5]);
    let err = Strategy::Modal
        .engine(cfg.clone(), ["a1", "a2"], ["a1", "a2"], &sine, &[])
        .unwrap_err()
        .to_string();
    assert!(err.contains("iteration.damage_band"), "{err}");
    // A slope that cannot make sense is refused without a band too (it used to be
    // accepted then: slope 0 counts cycles, not damage).
    cfg.iteration.damage_band = None;
    for slopes in [vec![0.0], vec![3.0, f64::NAN], vec![]] {
        cfg.iteration.damage_slopes = slopes;
        let err = Strategy::Modal
            .engine(cfg.clone(), ["a1", "a2"], ["a1", "a2"], &sine, &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains("iteration.damage_slopes"), "{err}");
    }
}
