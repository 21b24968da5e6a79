//! A report built from a small synthetic session: every figure present and carrying
//! data, numbers agreeing with the session's JSON, HTML self-contained, PNG export.

mod common;

use twr_core::metrics::signal_rms_error;
use twr_report::{load_session, FigureKind, Panel, SessionOptions};

fn cell_number(s: &str) -> f64 {
    s.split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("not a number: {s}"))
}

#[test]
fn every_figure_is_present_and_carries_data() {
    let dir = tempfile::tempdir().unwrap();
    common::write_session(dir.path());
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    let kinds = [
        FigureKind::Spectra,
        FigureKind::SpectralError,
        FigureKind::Convergence,
        FigureKind::Traces,
        FigureKind::Uncontrolled,
        FigureKind::Frf,
        FigureKind::Coherence,
        FigureKind::DrivePeaks,
    ];
    for k in kinds {
        let fig = rep
            .figures()
            .find(|f| f.kind == k)
            .unwrap_or_else(|| panic!("no {k:?} figure"));
        assert!(!fig.panels.is_empty(), "{k:?} has no panel");
        // Each line panel has data in every series; FRF, spectra and traces many points.
        for p in &fig.panels {
            if let Panel::Line(lp) = p {
                assert!(!lp.series.is_empty(), "{k:?} panel '{}' is empty", lp.title);
                for s in &lp.series {
                    let min = match k {
                        FigureKind::Convergence | FigureKind::DrivePeaks => common::UPDATES,
                        // Lines with target energy: 0.5 Hz lines up to the 40 Hz of the target.
                        FigureKind::SpectralError => 70,
                        _ => 100,
                    };
                    assert!(
                        s.n_finite() >= min,
                        "{k:?} '{}' series '{}': {} points",
                        lp.title,
                        s.label,
                        s.n_finite()
                    );
                }
            }
        }
        let svg = twr_report::figure_svg(fig).unwrap();
        let pts = common::polyline_points(&svg);
        let long = pts.iter().filter(|&&n| n >= 100).count();
        match k {
            // Z: target (to 40 Hz), SI, first, last; P: first, last.
            FigureKind::Spectra => assert!(
                pts.iter().filter(|&&n| n >= 80).count() >= 6,
                "{k:?}: {pts:?}"
            ),
            FigureKind::SpectralError => assert!(
                pts.iter().filter(|&&n| n >= 70).count() >= 2,
                "{k:?}: {pts:?}"
            ),
            FigureKind::Traces => assert!(long >= 5, "{k:?}: {pts:?}"),
            FigureKind::Uncontrolled => assert!(long >= 4, "{k:?}: {pts:?}"),
            FigureKind::Frf => assert!(long >= 8, "{k:?}: {pts:?}"),
            FigureKind::Coherence => assert!(long >= 3, "{k:?}: {pts:?}"),
            FigureKind::Convergence => assert!(
                pts.iter().filter(|&&n| n == common::UPDATES).count() >= 4,
                "{k:?}: {pts:?}"
            ),
            FigureKind::DrivePeaks => assert!(svg.matches("<rect").count() >= 6, "{k:?}: bars"),
            _ => {}
        }
        // Axis labels name their units.
        assert!(
            svg.contains("[Hz]")
                || svg.contains("[s]")
                || svg.contains("Update number")
                || svg.contains("Drive channel"),
            "{k:?}"
        );
    }
    let spectra = rep
        .figures()
        .find(|f| f.kind == FigureKind::Spectra)
        .unwrap();
    let svg = twr_report::figure_svg(spectra).unwrap();
    assert!(
        svg.contains("ASD [mm\u{b2}/Hz]"),
        "display unit of the ASD axis"
    );
}

#[test]
fn numbers_agree_with_the_session_json() {
    let dir = tempfile::tempdir().unwrap();
    let w = common::write_session(dir.path());
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    let html = twr_report::html::render(&rep).unwrap();
    let per = rep
        .tables()
        .find(|t| t.caption.starts_with("Errors per update"))
        .expect("per-update table");
    assert_eq!(per.rows.len(), common::UPDATES);
    let zc = per
        .header
        .iter()
        .position(|h| h.starts_with("Z rel"))
        .unwrap();
    let pc = per
        .header
        .iter()
        .position(|h| h.starts_with("P rel"))
        .unwrap();
    for (row, (ez, ep)) in per.rows.iter().zip(&w.errors) {
        for (cell, want) in [(&row[zc], ez), (&row[pc], ep)] {
            let got = cell_number(cell);
            assert!(
                (got - 100.0 * want).abs() <= 5e-4 * 100.0 * want,
                "{got} vs {want}"
            );
            assert!(
                html.contains(&format!("<td>{cell}</td>")),
                "cell {cell} not in the HTML"
            );
        }
    }
    // The final table: the engine's relative error, and the signal rms error (eq. 1)
    // computed from the last response.
    let fin = rep
        .tables()
        .find(|t| t.caption.starts_with("Errors of the last update"))
        .unwrap();
    let z = &fin.rows[0];
    assert_eq!(z[0], "Z");
    let (ez, _) = w.errors[common::UPDATES - 1];
    assert!((cell_number(&z[4]) - 100.0 * ez).abs() <= 5e-4 * 100.0 * ez);
    let sig = signal_rms_error(&w.target_z, &w.responses_z[common::UPDATES - 1]);
    assert!(
        (cell_number(&z[5]) - 100.0 * sig).abs() <= 5e-4 * (100.0 * sig).abs() + 1e-9,
        "{} vs {sig}",
        z[5]
    );
    assert!(
        sig > 0.0,
        "the synthetic response is too small, so eq. 1 is positive"
    );
    let p = &fin.rows[1];
    assert_eq!((p[0].as_str(), p[1].as_str()), ("P", "no"));
    // The convergence figure plots the same relative errors.
    let rel = common::convergence_errors(&rep);
    for (k, (ez, _)) in w.errors.iter().enumerate() {
        assert!(
            (rel.series[0].y[k] - 100.0 * ez).abs() < 1e-9 * 100.0,
            "update {}",
            k + 1
        );
    }
    // Header facts from config.toml and summary.json.
    let fact = |k: &str| {
        rep.facts
            .iter()
            .find(|(a, _)| a == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(fact("Seed").as_deref(), Some("7"));
    assert_eq!(fact("Strategy").as_deref(), Some("modal-z"));
    assert_eq!(fact("Rig").as_deref(), Some("preset F"));
    assert_eq!(
        fact("Robust iteration").as_deref(),
        Some("robust (level-true SI, per-line gains (tracked), back-off)")
    );
    assert_eq!(fact("Written by").as_deref(), Some("twr run (twr 0.1.0)"));
    assert_eq!(fact("Elapsed").as_deref(), Some("1.25 s"));
    // The unix time 1797421696 as a date (date -u -d @1797421696).
    assert_eq!(fact("Finished").as_deref(), Some("2026-12-16 11:48:16 UTC"));
    assert_eq!(
        fact("Status").as_deref(),
        Some("stopped: the schedule is complete")
    );
    assert!(
        rep.warnings.iter().all(|w| !w.contains("config.toml")),
        "{:?}",
        rep.warnings
    );
    assert_eq!(fact("Updates played").as_deref(), Some("4"));
}

#[test]
fn html_is_self_contained_and_png_export_writes_every_figure() {
    let dir = tempfile::tempdir().unwrap();
    common::write_session(&dir.path().join("s"));
    let rep = load_session(&dir.path().join("s"), &SessionOptions::default()).unwrap();
    let out = dir.path().join("report.html");
    twr_report::write_html(&rep, &out).unwrap();
    let html = std::fs::read_to_string(&out).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(!html.contains("<script"), "no script");
    assert!(!html.contains(" src="), "no external resource");
    assert!(!html.contains("href=\"http"), "no link out");
    assert!(html.contains("@media print"));
    let n_fig = rep.figures().count();
    assert_eq!(html.matches("<svg").count(), n_fig);
    for f in rep.figures() {
        assert!(html.contains(&format!("id=\"fig-{}\"", f.id)));
    }
    // Keep a copy for scripts/render_report.sh (look at it).
    let keep = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("session_report.html");
    std::fs::write(&keep, &html).unwrap();

    let pngs = twr_report::write_pngs(&rep, &dir.path().join("png")).unwrap();
    assert_eq!(pngs.len(), n_fig);
    for p in &pngs {
        let b = std::fs::read(p).unwrap();
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
        assert!(b.len() > 20_000, "{}: only {} bytes", p.display(), b.len());
    }
    let keep_png = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("session_png");
    twr_report::write_pngs(&rep, &keep_png).unwrap();
}

#[test]
fn window_option_limits_the_traces() {
    let dir = tempfile::tempdir().unwrap();
    common::write_session(dir.path());
    let opts = SessionOptions {
        window: Some((3.0, 4.5)),
        ..Default::default()
    };
    let rep = load_session(dir.path(), &opts).unwrap();
    let tr = rep
        .figures()
        .find(|f| f.kind == FigureKind::Traces)
        .unwrap();
    let Panel::Line(p) = &tr.panels[0] else {
        panic!()
    };
    let x = &p.series[0].x;
    assert!((x[0] - 3.0).abs() < 1e-9 && (x[x.len() - 1] - (4.5 - 1.0 / common::FS)).abs() < 1e-9);
    assert_eq!(x.len(), (1.5 * common::FS) as usize);
    let bad = SessionOptions {
        window: Some((100.0, 120.0)),
        ..Default::default()
    };
    let e = load_session(dir.path(), &bad).unwrap_err().to_string();
    assert!(e.contains("outside the record"), "{e}");
}

#[test]
fn missing_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = load_session(dir.path(), &SessionOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("target.csv"), "{e}");
    common::write_session(dir.path());
    std::fs::remove_file(dir.path().join("frf.json")).unwrap();
    std::fs::remove_file(dir.path().join("summary.json")).unwrap();
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    assert!(
        rep.warnings.iter().any(|w| w.contains("frf.json")),
        "{:?}",
        rep.warnings
    );
    assert!(
        rep.warnings.iter().any(|w| w.contains("summary.json")),
        "{:?}",
        rep.warnings
    );
    assert!(rep.figures().all(|f| f.kind != FigureKind::Frf));
}

#[test]
fn files_the_current_types_cannot_read_are_named_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    common::write_session(dir.path());
    // An FRF file of another schema (`freq_hz` for `freq`, no `averages`): a warning
    // naming it, the report without its FRF figures.
    let p = dir.path().join("frf.json");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let o = v.as_object_mut().unwrap();
    let freq = o.remove("freq").unwrap();
    o.insert("freq_hz".into(), freq);
    o.remove("averages");
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    let w = rep
        .warnings
        .iter()
        .find(|w| w.contains("frf.json"))
        .unwrap_or_else(|| panic!("{:?}", rep.warnings));
    assert!(w.contains("not an FRF file") && w.contains("freq"), "{w}");
    assert!(rep.figures().all(|f| f.kind != FigureKind::Frf));
    // A summary of another schema (a hand-written one, no SI report): a warning naming
    // it, and no header facts or stop reason taken from it.
    std::fs::write(
        dir.path().join("summary.json"),
        r#"{"strategy": "modal-z", "best_update": 4, "stop": {"reason": "diverged"}}"#,
    )
    .unwrap();
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    let w = rep
        .warnings
        .iter()
        .find(|w| w.contains("summary.json"))
        .unwrap_or_else(|| panic!("{:?}", rep.warnings));
    assert!(w.contains("not a session summary"), "{w}");
    assert!(rep.facts.iter().all(|(k, _)| k != "best_update"));
    assert!(!rep
        .warnings
        .iter()
        .any(|w| w.contains("the iteration stopped")));
    // A hand-edited config.toml (an unknown key, a rig given as a string) and a run.json
    // of another schema: warnings naming them, the engine's defaults, no facts made up.
    std::fs::write(
        dir.path().join("config.toml"),
        "seed = 7\nrig = \"F\"\nwobble = 3\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("run.json"), r#"{"elapsed": "long"}"#).unwrap();
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    let w = rep
        .warnings
        .iter()
        .find(|w| w.contains("config.toml"))
        .unwrap_or_else(|| panic!("{:?}", rep.warnings));
    assert!(w.contains("not a configuration"), "{w}");
    assert!(rep
        .warnings
        .iter()
        .any(|w| w.contains("run.json") && w.contains("not a run record")));
    assert!(rep
        .facts
        .iter()
        .all(|(k, _)| !matches!(k.as_str(), "Seed" | "Rig" | "Elapsed")));
    // The configuration is still shown as it is, in the appendix.
    assert!(rep
        .appendix
        .iter()
        .any(|(t, text)| t.contains("config.toml") && text.contains("wobble")));
    // A control space of an older schema (no drives, no drive map): the responses in
    // rig channels cannot be mapped, and the error says why.
    std::fs::write(
        dir.path().join("space.json"),
        r#"{"dofs": ["Z", "P"], "observed": ["a1", "a2"], "t": [[0.5, 0.5], [0.5, -0.5]]}"#,
    )
    .unwrap();
    let e = load_session(dir.path(), &SessionOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no control space (space.json)") && e.contains("a1, a2"),
        "{e}"
    );
    // A space whose matrices do not fit its names is refused by the engine's check.
    std::fs::write(
        dir.path().join("space.json"),
        r#"{"dofs": ["Z", "P"], "units": ["m", "m"], "observed": ["a1", "a2"], "drives": ["a1", "a2"],
            "t": [[0.5, 0.5, 0.0], [0.5, -0.5, 0.0]], "drive_map": [[1.0, 1.0], [1.0, -1.0]], "controlled": ["Z"]}"#,
    )
    .unwrap();
    let e = load_session(dir.path(), &SessionOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("space.json"), "{e}");
    // An update record of another schema: a warning, the report's own errors instead.
    common::write_session(dir.path());
    std::fs::write(
        dir.path().join("update_002/metrics.json"),
        r#"[{"channel": "Z", "relative_rms_error": 0.5}]"#,
    )
    .unwrap();
    let rep = load_session(dir.path(), &SessionOptions::default()).unwrap();
    assert!(
        rep.warnings
            .iter()
            .any(|w| w.contains("update_002") && w.contains("not an update record")),
        "{:?}",
        rep.warnings
    );
    let per = rep
        .tables()
        .find(|t| t.caption.starts_with("Errors per update"))
        .unwrap();
    assert_eq!(per.rows[1][0], "2");
    assert_ne!(
        per.rows[1][3], "50",
        "the unreadable record's number is not shown"
    );
}
