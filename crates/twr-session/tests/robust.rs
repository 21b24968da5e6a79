//! The robust iteration (issue 10) on the linear test rig: configuration, the effect of
//! each mechanism where it must show, and resume equivalence with robust state.

#[path = "../../twr-engine/tests/common/mod.rs"]
mod common;

use common::LinearRig;
use twr_core::{Rig, Signals};
use twr_engine::robust::RobustConfig;
use twr_engine::run::{self, FnPlayer, Quiet};
use twr_engine::{targets, EngineConfig, PlayId, Strategy};
use twr_session::run as session;
use twr_session::SessionError;
use twr_session::{RunConfig, SessionOptions};

const FS: f64 = targets::FS;

/// A linear rig with sensor noise of `noise_rms` (m), drawn per play id.
fn player(
    noise_rms: f64,
) -> FnPlayer<impl FnMut(PlayId, &Signals) -> Result<Signals, SessionError>> {
    FnPlayer(move |id: PlayId, d: &Signals| {
        let mut r = LinearRig::coupled();
        r.noise_rms = noise_rms;
        r.eps = [0.01, -0.01];
        r.plays = id.index() as usize;
        Ok(r.play(d)?)
    })
}

fn engine_config(robust: RobustConfig, c2: f64, updates: usize) -> EngineConfig {
    let mut cfg = EngineConfig::default();
    cfg.si.averages = 16;
    cfg.iteration.c2 = c2;
    cfg.iteration.updates = updates;
    cfg.iteration.stop_on_divergence = false;
    cfg.seed = 5;
    cfg.robust = robust;
    cfg
}

/// Z errors per update of `strategy` on the sine target (8 s) with `cfg`.
fn z_errors(strategy: Strategy, cfg: EngineConfig, noise_rms: f64) -> (Vec<f64>, run::Outcome) {
    let target = targets::sine(FS, 8.0);
    let e = strategy
        .engine(cfg, ["a1", "a2"], ["a1", "a2"], &target, &[])
        .unwrap();
    let out = run::run(&e, &mut player(noise_rms), &mut Quiet).unwrap();
    let z = out
        .state
        .progress
        .history
        .iter()
        .map(|r| r.errors["Z"])
        .collect();
    (z, out)
}

#[test]
fn robust_is_the_run_default_and_plain_stays_selectable() {
    assert_eq!(RunConfig::default().robust, RobustConfig::robust());
    let plain = RunConfig::from_toml_str("robust = \"plain\"\n", "t.toml").unwrap();
    assert!(plain.robust.is_plain());
    let table =
        RunConfig::from_toml_str("[robust]\nbackoff = { factor = 0.25 }\n", "t.toml").unwrap();
    assert_eq!(table.robust.backoff.unwrap().factor, 0.25);
    assert!(table.robust.si.is_none() && table.robust.line_gain.is_none());
    let e = RunConfig::from_toml_str("robust = \"fast\"\n", "t.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("t.toml") && e.contains("'fast'") && e.contains("plain"),
        "{e}"
    );
    let bad =
        RunConfig::from_toml_str("[robust]\nline_gain = { kappa = -1.0 }\n", "t.toml").unwrap();
    let e = bad
        .engine(&targets::sine(FS, 4.0), Some(&common::pair_description()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("robust.line_gain.kappa = -1"), "{e}");
}

/// Where the error is sensor noise, the plain update adds last play's noise to the
/// drive (steady state sqrt(2 / (2 - C2)) = 1.29 x the noise for C2 = 0.8); the
/// per-line gains leave noise-only lines alone, so the error stays near the noise.
#[test]
fn line_gains_do_not_feed_noise_back() {
    let noise = 3e-5; // white, 4 % of the sine's 0.71 mm rms
    let (plain, _) = z_errors(
        Strategy::ModalZ,
        engine_config(RobustConfig::plain(), 0.8, 6),
        noise,
    );
    let gain = RobustConfig::variant("gain").unwrap();
    let (robust, out) = z_errors(Strategy::ModalZ, engine_config(gain, 0.8, 6), noise);
    // The sensed noise is in every response whatever the drive: compare the error
    // power above it.
    let t = targets::sine(FS, 8.0);
    let n = noise / twr_core::rms(t.channel(0));
    let excess = |e: f64| e * e - n * n;
    let (p, r) = (*plain.last().unwrap(), *robust.last().unwrap());
    assert!(
        excess(r) < 0.8 * excess(p),
        "last Z error: gains {r}, plain {p}, noise alone {n}"
    );
    // The trust record: gains near 1 at the sine's 5 Hz line on the first update (its
    // error is 20 % of the target), near 0 on lines with noise only.
    let t = out.state.progress.history[0].trust.as_ref().unwrap();
    let at = |f: f64| t.freq.iter().position(|&x| (x - f).abs() < 1e-9).unwrap();
    assert!(
        t.gain[0][at(5.0)] > 0.95,
        "gain at 5 Hz {}",
        t.gain[0][at(5.0)]
    );
    let quiet: Vec<f64> = t
        .freq
        .iter()
        .zip(&t.gain[0])
        .filter(|(f, _)| **f > 20.0)
        .map(|(_, g)| *g)
        .collect();
    let mean = quiet.iter().sum::<f64>() / quiet.len() as f64;
    assert!(mean < 0.1, "mean gain above 20 Hz {mean}");
}

/// The untracked gain (kappa = 2) freezes a line once its error is under twice the
/// noise (a residual under the noise's power), for good; tracking keeps measuring the frozen lines, averages their plays and corrects
/// them once the average shows a residual. The last drive, played on the rig without
/// its noise, shows the repeatable error that is left.
#[test]
fn tracking_corrects_what_the_untracked_gain_freezes() {
    let noise = 3e-5;
    let gain = RobustConfig::variant("gain").unwrap();
    assert!(
        gain.line_gain.unwrap().track,
        "the gains are tracked by default"
    );
    let mut untracked = gain;
    untracked.line_gain.as_mut().unwrap().track = false;
    let true_z = |robust: RobustConfig| {
        let target = targets::sine(FS, 8.0);
        let e = Strategy::ModalZ
            .engine(
                engine_config(robust, 0.8, 16),
                ["a1", "a2"],
                ["a1", "a2"],
                &target,
                &[],
            )
            .unwrap();
        let out = run::run(&e, &mut player(noise), &mut Quiet).unwrap();
        let drive = e.space().to_drive(FS, &out.state.drive).unwrap();
        let mut quiet = LinearRig::coupled();
        quiet.noise_rms = 0.0;
        quiet.eps = [0.01, -0.01];
        let resp = e.space().to_dofs(&quiet.play(&drive).unwrap()).unwrap();
        let t = e.target().channel(0);
        let err: Vec<f64> = t.iter().zip(resp.channel(0)).map(|(a, b)| a - b).collect();
        (twr_core::rms(&err) / twr_core::rms(t), out)
    };
    let (a, out) = true_z(gain);
    let (b, _) = true_z(untracked);
    // Measured: 0.25 % against 0.38 % (the noise alone is 4.6 %); the untracked drive
    // also gathers the noise its open lines let through, and drifts up with more updates.
    assert!(
        a < 0.8 * b,
        "repeatable Z error: tracked {a}, untracked {b}"
    );
    // The variance is the progress's own; without back-off there is no back-off state
    // (the report reads its presence as back-off being on).
    let p = &out.state.progress;
    assert!(p.robust.is_none(), "{:?}", p.robust);
    // (the state still holds the prediction for the last drive played)
    assert!(p.tracked_var.is_some() && out.state.tracked.is_some());
    // The trust record shows the estimate's variance falling below the noise floor.
    let h = &out.state.progress.history;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (t0, t12) = (h[0].trust.as_ref().unwrap(), h[12].trust.as_ref().unwrap());
    let v = |t: &twr_engine::record::LineTrust| mean(&t.estimate_var.as_ref().unwrap()[0]);
    assert_eq!(
        v(t0),
        mean(&t0.noise_psd[0]),
        "first update: one measurement"
    );
    assert!(
        v(t12) < 0.5 * v(t0),
        "variance of the estimate {} then {}",
        v(t0),
        v(t12)
    );
}

/// With C2 = 2.3 every plain update overshoots (the error after an update is 1.3 times
/// the one before, sign flipped): the plain iteration diverges. The back-off rejects
/// the update that grew the error and goes on with a smaller gain, and converges.
#[test]
fn backoff_recovers_from_an_overshooting_gain() {
    let noise = 2e-6;
    let (plain, _) = z_errors(
        Strategy::ModalZ,
        engine_config(RobustConfig::plain(), 2.3, 8),
        noise,
    );
    let b = RobustConfig::variant("backoff").unwrap();
    let (backed, out) = z_errors(Strategy::ModalZ, engine_config(b, 2.3, 8), noise);
    let rp = out.state.progress.robust.as_ref().unwrap();
    assert!(!rp.retreats.is_empty(), "no retreat taken");
    assert!(rp.gain_scale < 1.0);
    let best = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        best(&backed) < 0.5 * best(&plain),
        "best Z error: back-off {}, plain {}",
        best(&backed),
        best(&plain)
    );
}

/// A robust session interrupted and resumed equals the uninterrupted one bit for bit,
/// per-line trust and back-off state included.
#[test]
fn robust_resume_equals_an_uninterrupted_run() {
    let text = r#"
strategy = "two-stage"
seed = 3
robust = "robust"
[target]
builtin = "sine"
[si]
averages = 12
[iteration]
c2 = 2.3
[iteration.two_stage]
z_updates = 4
p_updates = 2
"#;
    let cfg = RunConfig::from_toml_str(text, "test.toml").unwrap();
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let (full_out, full) = session::run_session(
        &cfg,
        a.path(),
        a.path(),
        Some(&common::pair_description()),
        &mut player(2e-6),
        &SessionOptions::default(),
    )
    .unwrap();
    let rp = full_out.state.progress.robust.clone().unwrap();
    assert!(
        !rp.retreats.is_empty(),
        "the test should exercise a retreat"
    );
    assert!(full.history.iter().any(|r| r.trust.is_some()));
    let stop = |k| SessionOptions {
        stop_after: Some(k),
        ..Default::default()
    };
    session::run_session(
        &cfg,
        b.path(),
        b.path(),
        Some(&common::pair_description()),
        &mut player(2e-6),
        &stop(2),
    )
    .unwrap();
    session::resume_session(b.path(), &mut player(2e-6), &stop(4)).unwrap();
    let (res_out, resumed) =
        session::resume_session(b.path(), &mut player(2e-6), &SessionOptions::default()).unwrap();
    assert_eq!(resumed.history, full.history);
    assert_eq!(res_out.state.progress, full_out.state.progress);
    assert_eq!(res_out.state.drive, full_out.state.drive);
}
