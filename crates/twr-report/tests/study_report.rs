//! The study report: grouped bars per condition and strategy (paper figures 12 and 14)
//! whose bars and table cells are the study JSON's numbers.

use serde_json::json;
use twr_report::{load_study, study_report, FigureKind, Panel};

fn study_json() -> serde_json::Value {
    let conds = ["B", "C", "D", "E", "E-prime", "F"];
    let strats = ["nonmodal", "modal", "modal-z", "two-stage"];
    let mut cases = Vec::new();
    for (ti, t) in ["sine", "road"].iter().enumerate() {
        for (ci, c) in conds.iter().enumerate() {
            for (si, s) in strats.iter().enumerate() {
                let z = 0.01 + 0.001 * (ci + si + ti) as f64;
                let p = if *s == "two-stage" {
                    0.001
                } else {
                    0.002 * (1 + ci + si) as f64
                };
                let diverged = *s == "modal" && *c == "F";
                cases.push(json!({
                    "target": t, "condition": c, "strategy": s,
                    "z_error": z, "p_error": if diverged { 3.5 } else { p },
                    "z_error_true": z * 1.01, "p_error_true": p * 1.1,
                    "diverged": diverged, "iterations": if *s == "two-stage" { 13 } else { 8 }
                }));
            }
        }
    }
    json!({"version": "0.1.0", "seed": 1, "elapsed_s": 12.5, "cases": cases})
}

#[test]
fn bars_and_tables_carry_the_study_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("study.json");
    let v = study_json();
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let (study, raw) = load_study(&path).unwrap();
    let rep = study_report(&study, &raw, None);
    let bars: Vec<_> = rep
        .figures()
        .filter(|f| f.kind == FigureKind::StudyBars)
        .collect();
    assert_eq!(bars.len(), 4, "observed and true errors for two targets");
    let sine = bars[0];
    assert!(sine.title.contains("figure 12"), "{}", sine.title);
    assert!(bars[2].title.contains("figure 14"), "{}", bars[2].title);
    let Panel::Bars(z) = &sine.panels[0] else {
        panic!()
    };
    assert_eq!(z.categories, ["B", "C", "D", "E", "E'", "F"]);
    let labels: Vec<&str> = z.series.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(labels, ["nonmodal", "modal", "modal-z", "two-stage"]);
    for case in v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["target"] == "sine")
    {
        let ci = ["B", "C", "D", "E", "E-prime", "F"]
            .iter()
            .position(|c| *c == case["condition"])
            .unwrap();
        let si = labels.iter().position(|s| *s == case["strategy"]).unwrap();
        let got = z.series[si].values[ci].unwrap();
        assert!((got - 100.0 * case["z_error"].as_f64().unwrap()).abs() < 1e-12);
        assert_eq!(z.series[si].marked[ci], case["diverged"].as_bool().unwrap());
    }
    // Table: "Z / P (iterations)" per condition and strategy.
    let t = rep.tables().next().unwrap();
    assert_eq!(
        t.header,
        ["condition", "nonmodal", "modal", "modal-z", "two-stage"]
    );
    assert_eq!(t.rows[0][4], "1.30 / 0.100 (13)"); // sine, B, two-stage: z = 0.013, p = 0.001
    assert!(t.rows[5][2].ends_with("div."), "{}", t.rows[5][2]);
    assert!(
        rep.warnings.iter().any(|w| w.contains("sine/F/modal")),
        "{:?}",
        rep.warnings
    );
    let svg = twr_report::figure_svg(sine).unwrap();
    // 6 conditions x 4 strategies bars per panel, two panels, plus backgrounds.
    assert!(svg.matches("<rect").count() >= 48, "bars drawn");
    assert!(svg.contains("div."), "the diverged bar is noted");
    let html = twr_report::html::render(&rep).unwrap();
    let keep = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("study_report.html");
    std::fs::write(keep, html).unwrap();
}

#[test]
fn a_study_without_cases_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.json");
    std::fs::write(&path, r#"{"cases": []}"#).unwrap();
    let e = load_study(&path).unwrap_err().to_string();
    assert!(e.contains("s.json") && e.contains("no cases"), "{e}");
    std::fs::write(&path, r#"{"rows": []}"#).unwrap();
    let e = load_study(&path).unwrap_err().to_string();
    assert!(e.contains("not a study file"), "{e}");
}

#[test]
fn pitch_traces_of_condition_f_make_the_figure_13_comparison() {
    let mut v = study_json();
    // No traces: no figure, and the report says why.
    let study = twr_report::study::study_from_value(&v).unwrap();
    let rep = study_report(&study, &v, None);
    assert!(!rep.figures().any(|f| f.id == "study_pitch_traces"));
    assert!(rep.warnings.iter().any(|w| w.contains("figure-13")));
    // Traces on the sine F cases: one curve per strategy, in mm, with its time axis.
    for c in v["cases"].as_array_mut().unwrap() {
        if c["target"] == "sine" && c["condition"] == "F" {
            let amp = if c["strategy"] == "modal-z" {
                1e-5
            } else {
                1e-7
            };
            let p: Vec<f64> = (0..1024)
                .map(|k| amp * (2.0 * std::f64::consts::PI * 5.0 * k as f64 / 1024.0).sin())
                .collect();
            c["pitch_trace"] = json!({"fs_hz": 1024.0, "start_s": 10.0, "p_m": p});
        }
    }
    let study = twr_report::study::study_from_value(&v).unwrap();
    let rep = study_report(&study, &v, None);
    let fig = rep
        .figures()
        .find(|f| f.id == "study_pitch_traces")
        .expect("the figure-13 comparison");
    let Panel::Line(panel) = &fig.panels[0] else {
        panic!("a line panel")
    };
    assert_eq!(panel.series.len(), 4);
    let mz = panel
        .series
        .iter()
        .find(|s| s.label.starts_with("modal-z"))
        .unwrap();
    assert_eq!(mz.x.len(), 1024);
    assert!((mz.x[0] - 10.0).abs() < 1e-12);
    let peak = mz.y.iter().cloned().fold(0.0, f64::max);
    assert!((peak - 1e-2).abs() < 1e-4, "peak {peak} mm");
    assert!(!rep.warnings.iter().any(|w| w.contains("figure-13")));
}

#[test]
fn the_study_frameworks_own_study_file_is_read() {
    use twr_study::paper::{PaperOutput, PaperSettings};
    use twr_study::twr::{Iteration, TwrResult};
    let case = |strategy: &str, p: f64| TwrResult {
        target: "sine".into(),
        condition: "C".into(),
        strategy: strategy.into(),
        z_error: 1e-4,
        p_error: p,
        z_error_true: 1e-4,
        p_error_true: p,
        diverged: false,
        stop: "complete".into(),
        iterations: (1..=8)
            .map(|n| Iteration {
                number: n,
                dof: "Z".into(),
                z_error: 1e-4,
                p_error: p,
            })
            .collect(),
        pitch_trace: None,
        physics: None,
        best_update: None,
    };
    let r = PaperOutput {
        cases: vec![case("modal-z", 7.75e-3), case("two-stage", 1e-5)],
    };
    // A study file: its header (study, version, settings), then the study's fields.
    let mut v = serde_json::to_value(&r).unwrap();
    v["study"] = json!("paper");
    v["twr_version"] = json!(twr_study::TWR_VERSION);
    v["settings"] = serde_json::to_value(PaperSettings::default()).unwrap();
    let study = twr_report::study::study_from_value(&v).unwrap();
    assert_eq!(study.cases[0].iterations, Some(8));
    assert_eq!(study.cases[0].p_error, Some(7.75e-3));
    let rep = study_report(&study, &v, None);
    assert!(rep.figures().any(|f| f.kind == FigureKind::StudyBars));
    let fact = |k: &str| {
        rep.facts
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.as_str())
    };
    assert_eq!(fact("study"), Some("paper"));
    assert_eq!(fact("settings.noise"), Some("false"));
    assert_eq!(fact("settings.twr.seed"), Some("1"));
    assert_eq!(fact("settings.targets"), Some("sine, road"));
}
