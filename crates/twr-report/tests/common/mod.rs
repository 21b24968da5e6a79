//! A small synthetic session folder in the agreed layout (modal-z on an actuator pair:
//! Z controlled, P uncontrolled), with responses in rig channels `a1`, `a2`.

#![allow(dead_code)]

use serde_json::json;
use std::path::Path;
use twr_core::noise::{noise, NoiseSpec, Shape};
use twr_core::{rms, Signals};
use twr_report::{FigureKind, LinePanel, Panel, ReportData, Table};

pub const FS: f64 = 256.0;
pub const LEN: usize = 4096; // 16 s
pub const UPDATES: usize = 4;

fn spec(shape: Shape, lo: f64, hi: f64, rms: f64) -> NoiseSpec {
    NoiseSpec {
        shape,
        f_lo: lo,
        f_hi: hi,
        rms,
        taper_s: 0.25,
    }
}

fn write(path: &Path, names: &[&str], data: Vec<Vec<f64>>) {
    let s = Signals::new(
        FS,
        names.iter().map(|s| s.to_string()).collect(),
        vec!["m".into(); names.len()],
        data,
    )
    .unwrap();
    twr_formats::write_signals(path, &s).unwrap();
}

/// The relative errors written to `update_NNN/metrics.json`: `(Z, P)` per update.
pub struct Written {
    pub errors: Vec<(f64, f64)>,
    pub target_z: Vec<f64>,
    pub responses_z: Vec<Vec<f64>>,
}

/// Writes the session into `dir`.
pub fn write_session(dir: &Path) -> Written {
    std::fs::create_dir_all(dir.join("si")).unwrap();
    std::fs::write(
        dir.join("config.toml"),
        "seed = 7\nstrategy = \"modal-z\"\n\n[rig]\npreset = \"F\"\n\n[si]\nband = [0.5, 50.0]\nblock = 512\n\n[limits]\ndisplacement = 0.0127\n",
    )
    .unwrap();
    let z = noise(LEN, FS, &spec(Shape::Pink, 0.5, 40.0, 1.6e-3), 7, 0);
    write(
        &dir.join("target.csv"),
        &["Z", "P"],
        vec![z.clone(), vec![0.0; LEN]],
    );
    write_json(
        &dir.join("space.json"),
        &json!({
            "dofs": ["Z", "P"], "units": ["m", "m"], "observed": ["a1", "a2"], "drives": ["a1", "a2"],
            "t": [[0.5, 0.5], [0.5, -0.5]], "drive_map": [[1.0, 1.0], [1.0, -1.0]], "controlled": ["Z"]
        }),
    );
    write_si(dir);
    write_frf(dir);
    let written = write_updates(dir, z);
    write_summary_and_run(dir);
    written
}

/// `v` as pretty JSON at `path`.
fn write_json(path: &Path, v: &impl serde::Serialize) {
    std::fs::write(path, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

/// The channels `(a1, a2)` of a pair moving by `(z, p)`: `(z + p, z - p)`, each scaled
/// by `k`.
fn pair(z: &[f64], p: &[f64], k: f64) -> Vec<Vec<f64>> {
    vec![
        z.iter().zip(p).map(|(a, b)| k * (a + b)).collect(),
        z.iter().zip(p).map(|(a, b)| k * (a - b)).collect(),
    ]
}

/// SI: white noise on Z and P drives, response a lightly filtered copy.
fn write_si(dir: &Path) {
    let sz = noise(LEN, FS, &spec(Shape::White, 0.5, 100.0, 1.6e-3), 7, 10);
    let sp = noise(LEN, FS, &spec(Shape::White, 0.5, 100.0, 1.6e-3), 7, 11);
    write(
        &dir.join("si/drive.csv"),
        &["a1", "a2"],
        pair(&sz, &sp, 1.0),
    );
    write(
        &dir.join("si/response.csv"),
        &["a1", "a2"],
        pair(&sz, &sp, 0.9),
    );
}

/// FRF 2x2: a second-order Z/Z and P/P, small cross terms.
fn write_frf(dir: &Path) {
    let nl = 257;
    let freq: Vec<f64> = (0..nl).map(|l| l as f64 * FS / 512.0).collect();
    let h = |f: f64, fn_: f64, z: f64, g: f64| -> (f64, f64) {
        let r = f / fn_;
        let (re, im) = (1.0 - r * r, 2.0 * z * r);
        let d = re * re + im * im;
        (g * re / d, -g * im / d)
    };
    let mut h_re = vec![vec![vec![0.0; nl]; 2]; 2];
    let mut h_im = h_re.clone();
    for (l, &f) in freq.iter().enumerate() {
        for (o, i, fn_, g) in [
            (0, 0, 60.0, 1.0),
            (1, 1, 45.0, 1.0),
            (0, 1, 60.0, 0.02),
            (1, 0, 45.0, 0.03),
        ] {
            let (a, b) = h(f, fn_, 0.3, g);
            h_re[o][i][l] = a;
            h_im[o][i][l] = b;
        }
    }
    let coh: Vec<Vec<f64>> = (0..2)
        .map(|o| {
            freq.iter()
                .map(|f| {
                    if *f < 100.0 {
                        0.99 - 0.001 * o as f64 * f
                    } else {
                        0.5
                    }
                })
                .collect()
        })
        .collect();
    let cond: Vec<Option<f64>> = freq.iter().map(|f| Some(1.2 + f / 50.0)).collect();
    let frf = json!({"freq": freq, "inputs": ["Z", "P"], "outputs": ["Z", "P"], "h_re": h_re, "h_im": h_im,
        "coherence": coh, "condition": cond, "averages": 14});
    std::fs::write(dir.join("frf.json"), serde_json::to_string(&frf).unwrap()).unwrap();
}

/// Updates: the Z response closes in on the target `z`, P (uncontrolled) grows.
fn write_updates(dir: &Path, z: Vec<f64>) -> Written {
    let tz = rms(&z);
    let mut errors = Vec::new();
    let mut responses_z = Vec::new();
    for k in 1..=UPDATES {
        let u = dir.join(format!("update_{k:03}"));
        std::fs::create_dir_all(&u).unwrap();
        let gain = 1.0 - 0.5f64.powi(k as i32);
        let n = noise(
            LEN,
            FS,
            &spec(Shape::White, 0.5, 100.0, 2e-4 / k as f64),
            7,
            100 + k as u64,
        );
        let rz: Vec<f64> = z.iter().zip(&n).map(|(a, b)| gain * a + b).collect();
        let rp: Vec<f64> = noise(
            LEN,
            FS,
            &spec(Shape::White, 0.5, 80.0, 2e-5 * k as f64),
            7,
            200 + k as u64,
        );
        write(&u.join("response.csv"), &["a1", "a2"], pair(&rz, &rp, 1.0));
        let dz: Vec<f64> = rz.iter().map(|v| v * 1.1).collect();
        write(&u.join("drive.csv"), &["a1", "a2"], vec![dz.clone(), dz]);
        let ez = rms(&z.iter().zip(&rz).map(|(a, b)| a - b).collect::<Vec<_>>()) / tz;
        let ep = rms(&rp) / tz;
        write_json(
            &u.join("metrics.json"),
            &json!({"number": k, "stage": "z", "updated": ["Z"], "errors": {"Z": ez, "P": ep},
                "levels": {"Z": rms(&rz) / tz, "P": rms(&rp) / tz}, "error": ez, "monitors": {}, "drive_scale": 1.0}),
        );
        errors.push((ez, ep));
        responses_z.push(rz);
    }
    Written {
        errors,
        target_z: z,
        responses_z,
    }
}

/// The files as twr writes them: the engine's summary (its own type) and the
/// command's run.json (versions and timing).
fn write_summary_and_run(dir: &Path) {
    let summary = twr_session::schema::Summary {
        strategy: "modal-z".into(),
        status: "stopped".into(),
        stop: Some(twr_session::schema::StopReason::Complete),
        updates: UPDATES,
        best: Some(UPDATES),
        diverged_at: None,
        si: twr_session::schema::SiReport {
            coherence: Vec::new(),
            condition_max: None,
            condition_median: None,
            averages: 20,
            warnings: Vec::new(),
            noise: None,
        },
        history: Vec::new(),
    };
    write_json(&dir.join("summary.json"), &summary);
    let run = twr_session::schema::RunInfo::new(
        "0.1.0",
        "twr run",
        1.25,
        std::time::UNIX_EPOCH + std::time::Duration::from_secs(1_797_421_696),
    );
    write_json(&dir.join("run.json"), &run);
}

/// Point counts of the `<polyline points="...">` elements of an SVG.
pub fn polyline_points(svg: &str) -> Vec<usize> {
    svg.match_indices("<polyline")
        .map(|(i, _)| {
            let rest = &svg[i..];
            let end = rest.find("/>").unwrap_or(rest.len());
            let el = &rest[..end];
            let p = el.find("points=\"").map(|j| &el[j + 8..]).unwrap_or("");
            let p = &p[..p.find('"').unwrap_or(0)];
            p.split_whitespace().count()
        })
        .collect()
}

/// The table of `rep` whose caption starts with `caption`.
pub fn table<'a>(rep: &'a ReportData, caption: &str) -> &'a Table {
    rep.tables()
        .find(|t| t.caption.starts_with(caption))
        .unwrap_or_else(|| panic!("no table '{caption}...'"))
}

/// The relative rms error per update of the convergence figure of `rep`, a curve per
/// DOF (and monitor).
pub fn convergence_errors(rep: &ReportData) -> &LinePanel {
    let conv = rep
        .figures()
        .find(|f| f.kind == FigureKind::Convergence)
        .expect("a convergence figure");
    let Panel::Line(rel) = &conv.panels[0] else {
        panic!("the relative errors are a line panel")
    };
    rel
}

/// The engine's update records of the session in `sdir` (`summary.json`'s history).
pub fn history(sdir: &Path) -> Vec<serde_json::Value> {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sdir.join("summary.json")).unwrap()).unwrap();
    summary["history"].as_array().unwrap().clone()
}

/// `rep` as HTML (returned) and PNGs kept in the tests' folder of the target
/// directory (`html` and the folder `png` there) to look at.
pub fn keep(rep: &ReportData, html: &str, png: &str) -> String {
    let text = twr_report::html::render(rep).unwrap();
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::write(keep.join(html), &text).unwrap();
    twr_report::write_pngs(rep, &keep.join(png)).unwrap();
    text
}
