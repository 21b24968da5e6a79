//! A report of a real session: the engine's own session writer (twr-iter) on the
//! virtual rig (preset F, the 5 % force-centre offset), a short sine target.

mod common;

use std::path::Path;
use twr_core::Signals;
use twr_engine::run::FnPlayer;
use twr_engine::PlayId;
use twr_report::{load_session, FigureKind, Panel, ReportData, SessionOptions};
use twr_rig::{RigParams, VirtualRig};
use twr_session::run::{run_session, SessionOptions as RunOptions};
use twr_session::RunConfig;
use twr_session::SessionError;

const CONFIG: &str = r#"
strategy = "two-stage"
seed = 3

[rig]
preset = "F"

[target]
builtin = "sine"

[si]
averages = 16

[iteration.two_stage]
z_updates = 3
p_updates = 2
max_first = 2
"#;

/// Runs the engine's own session writer on the virtual rig (preset F) into `sdir`.
fn run_engine_session(sdir: &Path) {
    let cfg = RunConfig::from_toml_str(CONFIG, "test config").unwrap();
    let mut rig = VirtualRig::new(RigParams::preset("F").unwrap(), cfg.seed).unwrap();
    let mut player = FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, SessionError> {
            rig.set_plays(id.index());
            Ok(twr_core::Rig::play(&mut rig, d)?)
        },
    );
    run_session(
        &cfg,
        Path::new("."),
        sdir,
        Some(&twr_rig::table_description("preset F")),
        &mut player,
        &RunOptions::default(),
    )
    .unwrap();
}

#[test]
fn report_of_an_engine_session_agrees_with_its_json() {
    let dir = tempfile::tempdir().unwrap();
    let sdir = dir.path().join("session");
    run_engine_session(&sdir);

    // The engine plays the target with a quiet lead-in and lead-out: the report must
    // line the responses up with the target to get the engine's errors.
    let t = twr_formats::read_signals(&sdir.join("target.csv"), None).unwrap();
    let r = twr_formats::read_signals(&sdir.join("update_001/response.csv"), None).unwrap();
    assert!(
        r.len() > t.len(),
        "responses carry the lead-in and lead-out ({} vs {})",
        r.len(),
        t.len()
    );

    let rep = load_session(&sdir, &SessionOptions::default()).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    assert_figures_carry_data(&rep);
    let hist = common::history(&sdir);
    assert_errors_are_the_engines(&rep, &hist);
    assert_damage_closes_in(&rep, hist.len());
    assert_trust_is_reported(&rep, &hist);
    common::keep(&rep, "engine_report.html", "engine_png");
}

/// Every kind of figure a session has is there, its curves with data.
fn assert_figures_carry_data(rep: &ReportData) {
    for k in [
        FigureKind::Spectra,
        FigureKind::SpectralError,
        FigureKind::Convergence,
        FigureKind::Traces,
        FigureKind::Frf,
        FigureKind::Coherence,
        FigureKind::DrivePeaks,
    ] {
        let f = rep
            .figures()
            .find(|f| f.kind == k)
            .unwrap_or_else(|| panic!("no {k:?}: {:?}", rep.warnings));
        for p in &f.panels {
            if let Panel::Line(lp) = p {
                assert!(
                    lp.series.iter().all(|s| s.n_finite() >= 3),
                    "{k:?} '{}'",
                    lp.title
                );
            }
        }
    }
}

/// The per-update table prints the engine's own errors (metrics.json), and the errors
/// the report computes from the files agree with them.
fn assert_errors_are_the_engines(rep: &ReportData, hist: &[serde_json::Value]) {
    let per = common::table(rep, "Errors per update");
    assert!(per.caption.contains("metrics.json"), "{}", per.caption);
    assert_eq!(per.rows.len(), hist.len());
    for (row, rec) in per.rows.iter().zip(hist) {
        assert_eq!(row[0], rec["number"].to_string());
        for (c, dof) in [(3, "Z"), (4, "P")] {
            let want = 100.0 * rec["errors"][dof].as_f64().unwrap();
            let got: f64 = row[c].parse().unwrap();
            assert!(
                (got - want).abs() <= 5e-4 * want.abs() + 1e-12,
                "update {} {dof}: {got} vs {want}",
                row[0]
            );
        }
    }
    let rel = common::convergence_errors(rep);
    for (k, rec) in hist.iter().enumerate() {
        let want = 100.0 * rec["errors"]["Z"].as_f64().unwrap();
        let got = rel.series[0].y[k];
        assert!(
            (got - want).abs() <= 1e-6 * want,
            "update {}: report {got} %, engine {want} %",
            k + 1
        );
    }
}

/// Damage ratios per update (`updates` of them): the first drive (C1 = 0.8) leaves the
/// response low in damage, the last is close to the target's.
fn assert_damage_closes_in(rep: &ReportData, updates: usize) {
    let dmg = common::table(rep, "Damage ratio per update");
    assert_eq!(dmg.rows.len(), updates);
    assert_eq!(dmg.header[1], "Z m=3");
    let z3 = |row: &Vec<String>| row[1].parse::<f64>().unwrap();
    let (first, last) = (z3(&dmg.rows[0]), z3(dmg.rows.last().unwrap()));
    assert!(first < 0.75, "update 1: {first}");
    assert!((0.9..1.1).contains(&last), "last update: {last}");
}

/// The default run configuration is twr's robust iteration: its per-line trust is in
/// the report, one row per update that recorded it and controlled DOF.
fn assert_trust_is_reported(rep: &ReportData, hist: &[serde_json::Value]) {
    let with_trust = hist.iter().filter(|r| r.get("trust").is_some()).count();
    assert!(with_trust >= 1, "no update recorded trust");
    let trust = common::table(rep, "Trust per update");
    // one row per recording update and corrected DOF (Z and P)
    assert_eq!(trust.rows.len(), 2 * with_trust);
    for row in &trust.rows {
        let coh: f64 = row[2].parse().unwrap();
        let gain: f64 = row[3].parse().unwrap();
        assert!(
            (0.0..=1.0).contains(&coh) && (0.0..=1.0).contains(&gain),
            "{row:?}"
        );
    }
    assert!(rep.figures().any(|f| f.id == "trust"));
}
