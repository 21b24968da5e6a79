//! Acceptance of the general rig (issue 12): a user's own linear state-space rig with
//! 4 drives and 8 responses (M > N, remote parameter control through the least-squares
//! inverse), iterated by `twr run` with `strategy = "nonmodal"` on the identity space,
//! and configurations that are wrong refused with the key and the shape.

use std::path::Path;
use std::process::{Command, Output};
use twr_core::Signals;

fn twr(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("twr runs")
}

fn ok(args: &[&str], dir: &Path) -> String {
    let o = twr(args, dir);
    assert!(
        o.status.success(),
        "twr {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn err(args: &[&str], dir: &Path) -> String {
    let o = twr(args, dir);
    assert!(!o.status.success(), "twr {} was accepted", args.join(" "));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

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

/// The known drive: per channel a sum of 40 sines between 2 and 60 Hz with seeded
/// phases (a 64-bit LCG), 1 mm rms, 16 s at 1024 Hz with 1 s raised-cosine fades.
fn known_drive() -> Signals {
    let fs = 1024.0;
    let n = 16 * 1024;
    let fade = 1024;
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut data = Vec::new();
    for _ in 0..4 {
        let comps: Vec<(f64, f64)> = (0..40)
            .map(|i| {
                (
                    2.0 + 58.0 * i as f64 / 39.0,
                    2.0 * std::f64::consts::PI * next(),
                )
            })
            .collect();
        let amp = 1e-3 * (2.0f64 / 40.0).sqrt();
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                let w = if i < fade {
                    0.5 - 0.5 * (std::f64::consts::PI * i as f64 / fade as f64).cos()
                } else if i >= n - fade {
                    0.5 - 0.5 * (std::f64::consts::PI * (n - 1 - i) as f64 / fade as f64).cos()
                } else {
                    1.0
                };
                w * comps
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

const CONFIG: &str = r#"
strategy = "nonmodal"
seed = 3
[rig]
file = "ss.toml"
[space]
kind = "identity"
[target]
file = "target.csv"
# The drives d1..d4 have no response of their name to take a level from, and the
# default (the largest response target rms) would be ~3x the known drive's 1 mm rms on
# this resonant rig, beyond the 12.7 mm stroke at its peaks: the SI level is given.
[si]
level = 1.0e-3
[iteration]
updates = 8
"#;

/// The workspace: the rig file and the target made by playing the known drive on it.
fn setup(w: &Path) {
    std::fs::write(w.join("ss.toml"), rig_toml()).unwrap();
    twr_formats::write_signals(&w.join("known.csv"), &known_drive()).unwrap();
    ok(
        &[
            "simulate",
            "--rig",
            "ss.toml",
            "--drive",
            "known.csv",
            "--out",
            "target.csv",
        ],
        w,
    );
}

#[test]
fn a_4_drive_8_response_statespace_rig_converges_nonmodal_in_8_updates() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    setup(w);
    let target = twr_formats::read_signals(&w.join("target.csv"), None).unwrap();
    assert_eq!(target.names().len(), 8, "{:?}", target.names());
    std::fs::write(w.join("run.toml"), CONFIG).unwrap();
    ok(&["run", "run.toml", "--out", "out"], w);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(w.join("out/summary.json")).unwrap())
            .unwrap();
    let h = s["history"].as_array().unwrap();
    assert_eq!(h.len(), 8, "{}", s["stop"]);
    assert!(s["diverged_at"].is_null(), "diverged: {}", s["diverged_at"]);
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
    let frf: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(w.join("out/frf.json")).unwrap()).unwrap();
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
        let e = err(&["run", &f, "--out", &format!("{name}-out")], w);
        for s in want {
            assert!(e.contains(s), "{name}: expected '{s}' in: {e}");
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
        CONFIG.replace(
            "file = \"target.csv\"",
            "file = \"target.csv\"\nchannels = { y3 = \"acc3\" }",
        ),
        &["target.channels.y3", "acc3"],
    );
}
