//! The virtual 6-DOF CUBE through the `twr` binary: the demo converges and writes its
//! session and report, and an offline session (drive and response files, CSV and RPC
//! III) gives what `twr run` gives.

mod common;

use common::fixtures::{fade, write_record, Config};
use common::session::{awaiting, simulate};
use common::{json, ok_in as ok};
use std::path::Path;

const DOFS: [&str; 6] = ["X", "Y", "Z", "Roll", "Pitch", "Yaw"];

#[test]
fn the_cube6_demo_converges_and_writes_its_session_and_report() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let out = ok(w, &["demo", "--rig", "cube6", "--out", "demo"]);
    let s = json(&w.join("demo/summary.json"));
    assert_eq!(s["status"], "stopped", "{out}");
    assert_eq!(s["stop"]["reason"], "complete", "{}", s["stop"]);
    assert!(
        s["diverged_at"].is_null(),
        "diverged at {}",
        s["diverged_at"]
    );
    let h = s["history"].as_array().unwrap();
    let best = s["best"].as_u64().unwrap() as usize;
    let e = &h[best - 1]["errors"];
    let z = e["Z"].as_f64().unwrap();
    let z1 = h[0]["errors"]["Z"].as_f64().unwrap();
    assert!(
        z < 0.003,
        "Z error {:.3} % at the best update {best}",
        100.0 * z
    );
    assert!(z < 0.1 * z1, "Z error {z1} -> {z}");
    // The zero-target DOFs stay small relative to the Z target.
    for d in DOFS.iter().filter(|d| **d != "Z") {
        let v = e[*d].as_f64().unwrap();
        assert!(v < 0.01, "{d}: {:.3} % of the Z target", 100.0 * v);
    }
    // Session files in the DOFs of the space, and the report.
    let space = json(&w.join("demo/space.json"));
    assert_eq!(space["dofs"].as_array().unwrap().len(), 6);
    let target = twr_formats::read_signals(&w.join("demo/target.csv"), None).unwrap();
    assert_eq!(target.names(), &DOFS.map(String::from));
    let html = std::fs::read_to_string(w.join("demo/report.html")).unwrap();
    assert!(
        html.contains("<svg") && html.contains("Pitch"),
        "{} bytes",
        html.len()
    );
}

/// A 12 s target on Z: 5 Hz and 23 Hz sines, 1 mm and 0.3 mm, with 1 s fades.
fn write_target(path: &Path) {
    let fs = 1024.0;
    let n = 12 * 1024;
    let pi = std::f64::consts::PI;
    let z: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            fade(i, n, 1024)
                * (1e-3 * (2.0 * pi * 5.0 * t).sin() + 0.3e-3 * (2.0 * pi * 23.0 * t + 0.4).sin())
        })
        .collect();
    write_record(path, fs, &["Z"], &["m"], vec![z]);
}

/// The modal run on cube6 of the target file, from the usual small run.
fn config() -> Config {
    Config::base()
        .set("", "seed = 4")
        .set("rig", "preset = \"cube6\"")
        .target_file("target.csv")
        .set("si", "averages = 20")
        .set("iteration", "updates = 5")
}

/// Runs `twr session init` with `config` in `w`, then plays every drive it asks for on
/// the virtual cube6 (`twr simulate`) into responses with extension `ext`, until it
/// stops; returns the number of responses given.
fn offline(w: &Path, config: &str, dir: &str, ext: &str) -> usize {
    ok(w, &["session", "init", config, dir]);
    let d = w.join(dir);
    let mut k = 0;
    while let Some(file) = awaiting(&d) {
        let resp = format!("{dir}_resp_{k}.{ext}");
        simulate("cube6", &d.join(file), &w.join(&resp));
        ok(w, &["session", "next", dir, "--response", &resp]);
        k += 1;
        assert!(k < 20, "the session does not stop");
    }
    k
}

#[test]
fn an_offline_cube6_session_gives_what_twr_run_gives() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    config().write(&w.join("twr.toml"));
    ok(w, &["run", "twr.toml", "--out", "run"]);
    let run = json(&w.join("run/summary.json"));
    let n = run["history"].as_array().unwrap().len();
    assert_eq!(n, 5, "{}", run["stop"]);

    // CSV files carry the full f64: bit for bit.
    config()
        .set("files", "drive_format = \"csv\"")
        .write(&w.join("csv.toml"));
    assert_eq!(offline(w, "csv.toml", "csv", "csv"), 1 + n);
    let csv = json(&w.join("csv/summary.json"));
    assert_eq!(run["history"], csv["history"]);
    assert_eq!(run["best"], csv["best"]);
    assert_eq!(run["stop"], csv["stop"]);
    for u in 1..=n {
        for f in ["drive.csv", "drive_dofs.csv", "state.json"] {
            let f = format!("update_{u:03}/{f}");
            assert!(
                std::fs::read(w.join("run").join(&f)).unwrap()
                    == std::fs::read(w.join("csv").join(&f)).unwrap(),
                "{f} differs"
            );
        }
    }

    // RPC III drive (.drv) and response (.rsp) files in mm: the rig plays the 16-bit
    // drive, so the errors agree to the quantisation, not bit for bit.
    config()
        .set("files", "drive_format = \"drv\"")
        .set("files", "drive_units = \"mm\"")
        .write(&w.join("rpc.toml"));
    assert_eq!(offline(w, "rpc.toml", "rpc", "rsp"), 1 + n);
    let rpc = json(&w.join("rpc/summary.json"));
    assert_eq!(run["best"], rpc["best"]);
    assert_eq!(run["stop"], rpc["stop"]);
    for u in 0..n {
        let (a, b) = (&run["history"][u], &rpc["history"][u]);
        assert_eq!(a["updated"], b["updated"], "update {}", u + 1);
        assert_eq!(a["updated"].as_array().unwrap().len(), 6);
        for d in DOFS {
            let (x, y) = (
                a["errors"][d].as_f64().unwrap(),
                b["errors"][d].as_f64().unwrap(),
            );
            assert!(
                // 16-bit counts of drive and response: about 2e-5 of the target rms.
                (x - y).abs() <= 1e-2 * x.abs() + 5e-5,
                "update {} {d}: run {x}, RPC III session {y}",
                u + 1
            );
        }
    }
    let z = rpc["history"][n - 1]["errors"]["Z"].as_f64().unwrap();
    let z1 = rpc["history"][0]["errors"]["Z"].as_f64().unwrap();
    assert!(z < z1, "Z {z1} -> {z}");
}

#[test]
fn twr_study_cube_lists_its_cases_and_runs_one_into_a_case_file() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let list = ok(w, &["study", "cube", "--list"]);
    let ids: Vec<&str> = list.lines().collect();
    assert_eq!(
        ids,
        [
            "sdof/translations",
            "sdof/modal",
            "sdof/staged",
            "mdof/translations",
            "mdof/modal",
            "mdof/staged",
            "mdof-table/translations",
            "mdof-table/modal",
            "mdof-table/staged"
        ]
    );
    ok(
        w,
        &[
            "study",
            "cube",
            "--target-s",
            "10",
            "--case",
            "mdof/modal",
            "--json",
            "c.json",
        ],
    );
    let c = json(&w.join("c.json"));
    assert_eq!(c["study"], "cube");
    let r = &c["result"];
    assert_eq!(r["name"], "mdof");
    assert_eq!(r["strategy"], "modal");
    assert_eq!(r["condition"], "cube6-qc");
    assert_eq!(r["diverged"], false);
    assert_eq!(r["iterations"], 8);
    // The MDOF row is remote parameter control: X, Y, Z are the spindle's
    // accelerations, with the body's and the table's rotations.
    for d in ["X", "Y", "Z", "body_az", "Roll", "Pitch", "Yaw"] {
        let e = r["dofs"][d]["rms_error"].as_f64().unwrap();
        assert!(e < 0.01, "{d}: {:.3} %", 100.0 * e);
    }
    let asd = r["dofs"]["Z"]["max_asd_db"].as_f64().unwrap();
    assert!(asd < 0.5, "spindle Z max ASD error {asd} dB");
    assert!(r["dofs"]["Roll"]["max_asd_db"].is_null());
}

/// Every cube6 preset is described (`twr rig info` once never returned on
/// `cube6-450`: nalgebra's QR iteration without a bound) and is stable, with its six
/// oil-column modes.
#[test]
fn rig_info_describes_every_cube6_preset() {
    let tmp = tempfile::tempdir().unwrap();
    for name in twr_rig::cube6::PRESETS {
        let v: serde_json::Value =
            serde_json::from_str(&ok(tmp.path(), &["rig", "info", name, "--json"])).unwrap();
        assert_eq!(v["stable"], true, "{name}");
        let r = v["spectral_radius"].as_f64().unwrap();
        assert!(r > 0.9 && r < 1.0, "{name}: {r}");
        assert_eq!(v["oil_column_modes"].as_array().unwrap().len(), 6, "{name}");
    }
}
