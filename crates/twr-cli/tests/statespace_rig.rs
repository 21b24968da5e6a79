//! Acceptance of the general rig (issue 12): a user's own linear state-space rig with
//! 4 drives and 8 responses (M > N, remote parameter control through the least-squares
//! inverse), iterated by `twr run` with `strategy = "nonmodal"` on the identity space,
//! and configurations that are wrong refused with the key and the shape.

mod common;

use common::fixtures::{fade, Config, Lcg};
use common::session::simulate;
use common::{json, ok_in, s, twr_in};
use std::path::Path;
use twr_core::Signals;

/// Natural frequencies (Hz) and damping ratios of the rig's four modes.
const MODES: [(f64, f64); 4] = [(18.0, 0.04), (33.0, 0.03), (51.0, 0.05), (74.0, 0.03)];

/// A continuous 4-input, 8-output rig: mode k (a unit-static-gain oscillator, states
/// displacement and velocity) is driven by input k and by 0.3 of input k+1; outputs 1-4
/// are the mode displacements, outputs 5-8 mixtures of them with some feed-through.
fn rig_toml() -> String {
    let n = 8;
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![vec![0.0; 4]; n];
    for (k, &(f, z)) in MODES.iter().enumerate() {
        let w = 2.0 * std::f64::consts::PI * f;
        a[2 * k][2 * k + 1] = 1.0;
        a[2 * k + 1][2 * k] = -w * w;
        a[2 * k + 1][2 * k + 1] = -2.0 * z * w;
        b[2 * k + 1][k] = w * w;
        b[2 * k + 1][(k + 1) % 4] = 0.3 * w * w;
    }
    let mut c = vec![vec![0.0; n]; 8];
    let mut d = vec![vec![0.0; 4]; 8];
    for k in 0..4 {
        c[k][2 * k] = 1.0;
    }
    c[4][0] = 1.0;
    c[4][2] = 0.5;
    c[5][2] = 1.0;
    c[5][6] = -0.4;
    c[6][4] = 0.8;
    c[6][0] = 0.3;
    d[6][1] = 0.2;
    c[7][6] = 1.0;
    c[7][2] = 0.6;
    d[7][3] = 0.1;
    let m = toml_matrix;
    format!(
        "kind = \"statespace\"\nname = \"ss4x8\"\ntime = \"continuous\"\nfs = 1024.0\n\
         inputs = [\"d1\", \"d2\", \"d3\", \"d4\"]\n\
         outputs = [\"y1\", \"y2\", \"y3\", \"y4\", \"y5\", \"y6\", \"y7\", \"y8\"]\n\
         units_in = [\"m\", \"m\", \"m\", \"m\"]\n\
         units_out = [\"m\", \"m\", \"m\", \"m\", \"m\", \"m\", \"m\", \"m\"]\n\
         a = {}\nb = {}\nc = {}\nd = {}\n",
        m(&a),
        m(&b),
        m(&c),
        m(&d)
    )
}

/// `x` as a TOML array of rows.
fn toml_matrix(x: &[Vec<f64>]) -> String {
    let list = |items: Vec<String>| format!("[{}]", items.join(", "));
    list(
        x.iter()
            .map(|row| list(row.iter().map(|v| format!("{v:e}")).collect()))
            .collect(),
    )
}

/// The known drive: per channel a sum of 40 sines between 2 and 60 Hz with seeded
/// phases (a 64-bit LCG), 1 mm rms, 16 s at 1024 Hz with 1 s raised-cosine fades.
fn known_drive() -> Signals {
    let fs = 1024.0;
    let n = 16 * 1024;
    let mut phases = Lcg(0x9e37_79b9_7f4a_7c15);
    let mut data = Vec::new();
    for _ in 0..4 {
        let comps: Vec<(f64, f64)> = (0..40)
            .map(|i| {
                (
                    2.0 + 58.0 * i as f64 / 39.0,
                    2.0 * std::f64::consts::PI * phases.unit(),
                )
            })
            .collect();
        let amp = 1e-3 * (2.0f64 / 40.0).sqrt();
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                fade(i, n, 1024)
                    * comps
                        .iter()
                        .map(|(f, p)| amp * (2.0 * std::f64::consts::PI * f * t + p).sin())
                        .sum::<f64>()
            })
            .collect();
        data.push(x);
    }
    Signals::new(
        fs,
        ["d1", "d2", "d3", "d4"].map(String::from).to_vec(),
        vec!["m".into(); 4],
        data,
    )
    .unwrap()
}

/// The nonmodal run on the rig, from the usual small run.
fn config() -> Config {
    Config::base()
        .set("", "strategy = \"nonmodal\"")
        .set("rig", "file = \"ss.toml\"")
        .set("space", "kind = \"identity\"")
        .target_file("target.csv")
        // The drives d1..d4 have no response of their name to take a level from, and
        // the default (the largest response target rms) would be ~3x the known drive's
        // 1 mm rms on this resonant rig, beyond the 12.7 mm stroke at its peaks: the SI
        // level is given (and the averages are the default).
        .unset("si", "averages")
        .set("si", "level = 1.0e-3")
        .set("iteration", "updates = 8")
}

/// The workspace: the rig file and the target made by playing the known drive on it.
fn setup(w: &Path) {
    std::fs::write(w.join("ss.toml"), rig_toml()).unwrap();
    twr_formats::write_signals(&w.join("known.csv"), &known_drive()).unwrap();
    let rig = w.join("ss.toml");
    simulate(s(&rig), &w.join("known.csv"), &w.join("target.csv"));
}

#[test]
fn a_4_drive_8_response_statespace_rig_converges_nonmodal_in_8_updates() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    setup(w);
    let target = twr_formats::read_signals(&w.join("target.csv"), None).unwrap();
    assert_eq!(target.names().len(), 8, "{:?}", target.names());
    config().write(&w.join("run.toml"));
    ok_in(w, &["run", "run.toml", "--out", "out"]);
    let summary = json(&w.join("out/summary.json"));
    let h = summary["history"].as_array().unwrap();
    assert_eq!(h.len(), 8, "{}", summary["stop"]);
    assert!(
        summary["diverged_at"].is_null(),
        "diverged: {}",
        summary["diverged_at"]
    );
    let first = &h[0]["errors"];
    let last = &h[7]["errors"];
    for k in 1..=8 {
        let name = format!("y{k}");
        let e = last[&name].as_f64().unwrap();
        let e1 = first[&name].as_f64().unwrap();
        assert!(
            e < 0.005,
            "{name}: relative rms error {:.3} % after 8 updates (first {:.3} %)",
            100.0 * e,
            100.0 * e1
        );
        assert!(e < e1, "{name}: {e1} -> {e}");
        println!("{name}: {:.4} % -> {:.4} %", 100.0 * e1, 100.0 * e);
    }
    // The inverse is 4 x 8 (least squares): the FRF has every response as an output.
    let frf = json(&w.join("out/frf.json"));
    assert_eq!(frf["inputs"].as_array().unwrap().len(), 4);
    assert_eq!(frf["outputs"].as_array().unwrap().len(), 8);
}

/// A `matrix` space on the rig with 4 DOFs from the 8 responses.
fn matrix_config(t: &str, dofs: &str, extra: &str) -> String {
    format!(
        "strategy = \"modal\"\nseed = 3\n[rig]\nfile = \"ss.toml\"\n[target]\nfile = \"target.csv\"\n{extra}\
         [space]\nkind = \"matrix\"\ndofs = {dofs}\n\
         drive_map = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]\n\
         t = {t}\n"
    )
}

const T_OK: &str = "[[1.0, 0, 0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0, 0, 0, 0]]";
const DOFS_OK: &str = "[\"y1\", \"y2\", \"y3\", \"y4\"]";

#[test]
fn wrong_configurations_are_refused_with_the_key_and_the_shape() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    setup(w);
    let check = |name: &str, text: String, want: &[&str]| {
        let f = format!("{name}.toml");
        std::fs::write(w.join(&f), text).unwrap();
        let o = twr_in(w, &["run", &f, "--out", &format!("{name}-out")]);
        assert!(!o.status.success(), "{name}: accepted");
        let e = String::from_utf8_lossy(&o.stderr);
        for word in want {
            assert!(e.contains(word), "{name}: expected '{word}' in: {e}");
        }
        assert!(
            !w.join(format!("{name}-out/frf.json")).exists(),
            "{name}: ran the SI"
        );
    };
    // t with 7 columns for 8 responses.
    check(
        "short_t",
        matrix_config(
            &T_OK.replacen("[1.0, 0, 0, 0, 0, 0, 0, 0]", "[1.0, 0, 0, 0, 0, 0, 0]", 1),
            DOFS_OK,
            "",
        ),
        &["space.t must be 4 x 8", "it is"],
    );
    // t with 3 rows for 4 DOFs.
    check(
        "rows_t",
        matrix_config(
            "[[1.0, 0, 0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0, 0, 0]]",
            DOFS_OK,
            "",
        ),
        &["space.t must be 4 x 8", "it is 3"],
    );
    // A DOF named twice.
    check(
        "twice",
        matrix_config(T_OK, "[\"y1\", \"y2\", \"y2\", \"y4\"]", ""),
        &["space.dofs", "'y2' is named twice"],
    );
    // A singular t: DOF 4 repeats DOF 3.
    check(
        "singular",
        matrix_config(
            &T_OK.replacen(
                "[0, 0, 0, 1.0, 0, 0, 0, 0]",
                "[0, 0, 1.0, 0, 0, 0, 0, 0]",
                1,
            ),
            DOFS_OK,
            "",
        ),
        &["space.t (4 x 8) is singular"],
    );
    // A target channel the target file does not have.
    check(
        "missing",
        config()
            .set("target", "channels = { y3 = \"acc3\" }")
            .text(),
        &["target.channels.y3", "acc3"],
    );
}
