//! The report of a real 6-drive, 12-response session (issue 12): a linear state-space
//! rig iterated by the engine's own session writer on the identity space (M > N, the
//! least-squares inverse). The FRF matrix is a grid of one magnitude and one phase
//! panel per (response, drive) pair; the per-channel figures are folded one per DOF.

mod common;

use std::path::Path;
use twr_core::noise::{noise, NoiseSpec, Shape};
use twr_core::Signals;
use twr_engine::run::FnPlayer;
use twr_engine::PlayId;
use twr_report::{load_session, FigureKind, Panel, ReportData, SessionOptions};
use twr_rig::RigModel;
use twr_session::run::{run_session, SessionOptions as RunOptions};
use twr_session::RunConfig;
use twr_session::SessionError;

const N: usize = 6;
const M: usize = 12;
const FS: f64 = 512.0;

/// Mode k (unit static gain, `MODES[k]` Hz, 4 % damping) driven by input k and 0.3 of
/// input k+1; outputs 1-6 the mode displacements, 7-12 `x_k + 0.5 x_(k+1)`.
fn rig_toml() -> String {
    const MODES: [f64; N] = [12.0, 19.0, 27.0, 36.0, 48.0, 63.0];
    let n = 2 * N;
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![vec![0.0; N]; n];
    for (k, f) in MODES.iter().enumerate() {
        let w = 2.0 * std::f64::consts::PI * f;
        a[2 * k][2 * k + 1] = 1.0;
        a[2 * k + 1][2 * k] = -w * w;
        a[2 * k + 1][2 * k + 1] = -2.0 * 0.04 * w;
        b[2 * k + 1][k] = w * w;
        b[2 * k + 1][(k + 1) % N] = 0.3 * w * w;
    }
    let mut c = vec![vec![0.0; n]; M];
    for k in 0..N {
        c[k][2 * k] = 1.0;
        c[N + k][2 * k] = 1.0;
        c[N + k][2 * ((k + 1) % N)] = 0.5;
    }
    let d = vec![vec![0.0; N]; M];
    let m = |x: &[Vec<f64>]| {
        let rows: Vec<String> = x
            .iter()
            .map(|r| {
                let v: Vec<String> = r.iter().map(|v| format!("{v:e}")).collect();
                format!("[{}]", v.join(", "))
            })
            .collect();
        format!("[{}]", rows.join(", "))
    };
    let names = |p: &str, k: usize| -> String {
        let v: Vec<String> = (1..=k).map(|i| format!("\"{p}{i}\"")).collect();
        format!("[{}]", v.join(", "))
    };
    let units = |k: usize| format!("[{}]", vec!["\"m\""; k].join(", "));
    format!(
        "kind = \"statespace\"\nname = \"ss6x12\"\ntime = \"continuous\"\nfs = {FS:?}\n\
         inputs = {}\noutputs = {}\nunits_in = {}\nunits_out = {}\na = {}\nb = {}\nc = {}\nd = {}\n",
        names("d", N),
        names("y", M),
        units(N),
        units(M),
        m(&a),
        m(&b),
        m(&c),
        m(&d)
    )
}

const CONFIG: &str = r#"
strategy = "nonmodal"
seed = 3
[rig]
file = "ss.toml"
[space]
kind = "identity"
[target]
file = "target.csv"
[si]
level = 1.0e-3
[iteration]
updates = 3
"#;

/// Writes the rig and the target (the rig's response to a known band-limited drive)
/// into `w` and runs the session into `w/session`.
fn make_session(w: &Path) -> std::path::PathBuf {
    std::fs::write(w.join("ss.toml"), rig_toml()).unwrap();
    let model = RigModel::from_file(&w.join("ss.toml")).unwrap();
    let len = 8 * FS as usize;
    let drive: Vec<Vec<f64>> = (0..N)
        .map(|k| {
            let spec = NoiseSpec {
                shape: Shape::Pink,
                f_lo: 3.0,
                f_hi: 60.0,
                rms: 1e-3,
                taper_s: 0.5,
            };
            noise(len, FS, &spec, 5, k as u64)
        })
        .collect();
    let names: Vec<String> = (1..=N).map(|i| format!("d{i}")).collect();
    let drive = Signals::new(FS, names, vec!["m".into(); N], drive).unwrap();
    let mut rig = model.build(3).unwrap();
    let target = rig.play(&drive).unwrap();
    assert_eq!(target.names().len(), M);
    twr_formats::write_signals(&w.join("target.csv"), &target).unwrap();
    let cfg = RunConfig::from_toml_str(CONFIG, "test config").unwrap();
    let mut player = FnPlayer(
        move |_: PlayId, d: &Signals| -> Result<Signals, SessionError> { Ok(rig.play(d)?) },
    );
    let sdir = w.join("session");
    run_session(
        &cfg,
        w,
        &sdir,
        Some(&model.describe()),
        &mut player,
        &RunOptions::default(),
    )
    .unwrap();
    sdir
}

/// `<polyline>` elements of an SVG with at least `min` points.
fn long_polylines(svg: &str, min: usize) -> usize {
    common::polyline_points(svg)
        .iter()
        .filter(|&&n| n >= min)
        .count()
}

#[test]
fn a_6_by_12_session_reports_its_frf_matrix_as_a_grid_and_folds_the_channels() {
    let tmp = tempfile::tempdir().unwrap();
    let sdir = make_session(tmp.path());
    let rep = load_session(&sdir, &SessionOptions::default()).unwrap();
    assert!(
        rep.warnings
            .iter()
            .all(|w| !w.contains("space.json") && !w.contains("frf.json")),
        "{:?}",
        rep.warnings
    );
    assert_frf_grid(&rep);
    assert_coherence(&rep, &sdir);
    assert_per_update_tables(&rep, &sdir);
    assert_channels_fold(&rep);
    let html = common::keep(&rep, "report_6x12.html", "png_6x12");
    let folded = rep.figures().filter(|f| f.collapsed).count();
    assert_eq!(html.matches("<details class=\"figure\">").count(), folded);
    assert!(html.contains("data-panels=\"144\" data-columns=\"6\" data-layout=\"grid\""));
    assert!(!html.contains("<script"), "no script");
    assert_eq!(html.matches("<svg").count(), rep.figures().count());
}

/// The drives' names `d1` .. `d6`.
fn drives() -> Vec<String> {
    (1..=N).map(|i| format!("d{i}")).collect()
}

/// The FRF grid: per response a magnitude and a phase row, a column per drive, the
/// matrix's structure in its panels, and an SVG with one long curve per panel and
/// tick labels on the outer panels only.
fn assert_frf_grid(rep: &ReportData) {
    let frf = rep
        .figures()
        .find(|f| f.kind == FigureKind::Frf)
        .expect("an FRF figure");
    let grid = frf.grid.as_ref().expect("the FRF matrix is a grid");
    assert_eq!(frf.panels.len(), 2 * N * M);
    assert_eq!(frf.columns, N);
    let drives = drives();
    assert_eq!(grid.col_labels, drives);
    assert_eq!(grid.row_labels.len(), 2 * M);
    assert_eq!(grid.row_labels[22], "y12");
    assert_eq!(grid.row_labels[23], "y12 phase");
    // Every panel one curve of the identified H over the lines up to 1.5 x the band.
    for p in &frf.panels {
        let Panel::Line(lp) = p else {
            panic!("bars in the FRF grid")
        };
        assert_eq!(lp.series.len(), 1);
        assert!(
            lp.series[0].n_finite() >= 100,
            "{}",
            lp.series[0].n_finite()
        );
    }
    // |H| at mode 1 (12 Hz, 4 % damping: a static gain of 1 amplified 12.5 times) of
    // y1 from d1 (directly), d2 (by 0.3) and d3 (no path): the grid panels carry the
    // matrix's structure.
    let at_12hz = |k: usize| -> f64 {
        let Panel::Line(lp) = &frf.panels[k] else {
            unreachable!()
        };
        let s = &lp.series[0];
        let l = s.x.iter().position(|&f| f >= 12.0).expect("a 12 Hz line");
        s.y[l]
    };
    let (h11, h12, h13) = (at_12hz(0), at_12hz(1), at_12hz(2));
    assert!(
        (8.0..14.0).contains(&h11) && (h12 / h11 - 0.3).abs() < 0.05 && h13 < 0.05 * h11,
        "{h11} {h12} {h13}"
    );
    // The SVG: one long curve per panel, the drive names above the columns and the
    // response names at the rows.
    let svg = twr_report::figure_svg(frf).unwrap();
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::write(keep.join("frf_6x12.svg"), &svg).unwrap();
    assert!(
        long_polylines(&svg, 100) >= 2 * N * M,
        "{} long curves",
        long_polylines(&svg, 100)
    );
    let texts: Vec<&str> = svg
        .split("<text")
        .skip(1)
        .filter_map(|t| Some(t[t.find('>')? + 1..t.find("</text>")?].trim()))
        .collect();
    for d in &drives {
        assert!(texts.contains(&d.as_str()), "column label {d}");
    }
    assert!(texts.contains(&"y12 phase"), "row label");
    // Tick labels on the outer panels only: not one set per panel (144 panels).
    assert!(texts.len() < 200, "{} texts", texts.len());
    let (w, h) = frf.size();
    assert_eq!(w, 1200);
    assert!((2000..3200).contains(&h), "height {h}");
}

/// Coherence: one small panel per response, and the median ordinary coherence per
/// pair of the session in `sdir`.
fn assert_coherence(rep: &ReportData, sdir: &Path) {
    let coh = rep.figures().find(|f| f.id == "coherence").unwrap();
    assert!(coh.grid.is_some());
    assert_eq!(coh.panels.len(), M);

    // Per pair: y1 takes d1 directly and d2 by 0.3 (equal, uncorrelated SI drives: a
    // power share of 1/1.09 and 0.09/1.09) and nothing from d3. The estimate of a
    // coherence g from n Welch averages is biased up to about g + (1 - g) / n.
    let pairs = common::table(rep, "Median ordinary coherence");
    assert_eq!(pairs.header[1..], drives()[..]);
    assert_eq!(pairs.rows.len(), M);
    let frf_file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sdir.join("frf.json")).unwrap()).unwrap();
    let n = frf_file["averages"].as_f64().unwrap();
    let y1: Vec<f64> = pairs.rows[0][1..4]
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    for (got, g) in y1.iter().zip([1.0 / 1.09, 0.09 / 1.09, 0.0]) {
        let want = g + (1.0 - g) / n;
        assert!(
            (got - want).abs() < 0.02,
            "{y1:?}: {got} vs {want} ({n} averages)"
        );
    }
}

/// Every response is corrected (the identity space's outputs), so "controlled"; per
/// update a row per quantity and a column per update (not 16 columns), with the
/// engine's own errors (summary.json's history of the session in `sdir`).
fn assert_per_update_tables(rep: &ReportData, sdir: &Path) {
    let fin = common::table(rep, "Errors of the last update");
    assert_eq!(fin.rows.len(), M);
    assert!(fin.rows.iter().all(|r| r[1] == "yes"), "{:?}", fin.rows);
    let hist = common::history(sdir);
    let per = common::table(rep, "Errors per update");
    assert_eq!(per.header.len(), 1 + hist.len());
    let y12 = per
        .rows
        .iter()
        .find(|r| r[0].starts_with("y12 rel"))
        .expect("a y12 row");
    for (k, rec) in hist.iter().enumerate() {
        let want = 100.0 * rec["errors"]["y12"].as_f64().unwrap();
        let got: f64 = y12[1 + k].parse().unwrap();
        assert!(
            (got - want).abs() <= 5e-4 * want,
            "update {}: {got} vs {want}",
            k + 1
        );
    }
    let dmg = common::table(rep, "Damage ratio");
    assert_eq!(
        dmg.rows.len(),
        M * twr_core::durability::DEFAULT_SLOPES.len()
    );
    assert_eq!(dmg.header.len(), 1 + hist.len());
}

/// Per channel: one folded figure per DOF of spectra, spectral error, traces and the
/// robust iteration's trust, after an unfolded overview of every DOF's spectral error.
fn assert_channels_fold(rep: &ReportData) {
    let over = rep
        .figures()
        .find(|f| f.id == "spectral_error_overview")
        .expect("an overview");
    assert_eq!(over.panels.len(), M);
    assert!(!over.collapsed);
    for id in ["spectra", "spectral_error", "traces"] {
        let per: Vec<_> = rep
            .figures()
            .filter(|f| f.id.starts_with(&format!("{id}-")))
            .collect();
        assert_eq!(per.len(), M, "{id}");
        assert!(per.iter().all(|f| f.collapsed), "{id}");
        assert_eq!(per[11].id, format!("{id}-y12"));
        assert!(per[11].title.starts_with("y12: "), "{}", per[11].title);
    }
    // The robust iteration's per-line trust (the default): folded per DOF as well.
    let trust: Vec<_> = rep
        .figures()
        .filter(|f| f.id.starts_with("trust-"))
        .collect();
    assert_eq!(trust.len(), M);
    assert!(trust.iter().all(|f| f.collapsed && f.panels.len() == 2));
}
