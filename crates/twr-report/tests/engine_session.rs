//! A report of a real session: the engine's own session writer (twr-iter) on the
//! virtual rig (preset F, the 5 % force-centre offset), a short sine target.

use std::path::Path;
use twr_core::Signals;
use twr_engine::run::FnPlayer;
use twr_engine::PlayId;
use twr_report::{load_session, FigureKind, Panel, SessionOptions};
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

#[test]
fn report_of_an_engine_session_agrees_with_its_json() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = RunConfig::from_toml_str(CONFIG, "test config").unwrap();
    let mut rig = VirtualRig::new(RigParams::preset("F").unwrap(), cfg.seed).unwrap();
    let mut player = FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, SessionError> {
            rig.set_plays(id.index());
            Ok(twr_core::Rig::play(&mut rig, d)?)
        },
    );
    let sdir = dir.path().join("session");
    run_session(
        &cfg,
        Path::new("."),
        &sdir,
        Some(&twr_rig::table_description("preset F")),
        &mut player,
        &RunOptions::default(),
    )
    .unwrap();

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
    // The per-update table prints the engine's own errors (metrics.json).
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sdir.join("summary.json")).unwrap()).unwrap();
    let hist = summary["history"].as_array().unwrap();
    let per = rep
        .tables()
        .find(|t| t.caption.starts_with("Errors per update"))
        .unwrap();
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
    // The errors computed by the report from the files agree with the engine's.
    let conv = rep
        .figures()
        .find(|f| f.kind == FigureKind::Convergence)
        .unwrap();
    let Panel::Line(rel) = &conv.panels[0] else {
        panic!()
    };
    for (k, rec) in hist.iter().enumerate() {
        let want = 100.0 * rec["errors"]["Z"].as_f64().unwrap();
        let got = rel.series[0].y[k];
        assert!(
            (got - want).abs() <= 1e-6 * want,
            "update {}: report {got} %, engine {want} %",
            k + 1
        );
    }
    // Damage ratios per update: the first drive (C1 = 0.8) leaves the response low in
    // damage, the last is close to the target's.
    let dmg = rep
        .tables()
        .find(|t| t.caption.starts_with("Damage ratio per update"))
        .expect("a damage table");
    assert_eq!(dmg.rows.len(), hist.len());
    assert_eq!(dmg.header[1], "Z m=3");
    let z3 = |row: &Vec<String>| row[1].parse::<f64>().unwrap();
    let (first, last) = (z3(&dmg.rows[0]), z3(dmg.rows.last().unwrap()));
    assert!(first < 0.75, "update 1: {first}");
    assert!((0.9..1.1).contains(&last), "last update: {last}");
    // The default run configuration is twr's robust iteration: its per-line trust is
    // in the report, one row per update that recorded it and controlled DOF.
    let with_trust = hist.iter().filter(|r| r.get("trust").is_some()).count();
    assert!(with_trust >= 1, "no update recorded trust");
    let trust = rep
        .tables()
        .find(|t| t.caption.starts_with("Trust per update"))
        .expect("a trust table");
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
    let html = twr_report::html::render(&rep).unwrap();
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("engine_report.html");
    std::fs::write(keep, html).unwrap();
    twr_report::write_pngs(
        &rep,
        &Path::new(env!("CARGO_TARGET_TMPDIR")).join("engine_png"),
    )
    .unwrap();
}
