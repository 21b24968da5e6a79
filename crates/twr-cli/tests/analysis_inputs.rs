//! The analysis commands (`metrics`, `frf`, `psd`, `info`, `report`) refuse inputs that
//! cannot make sense, as hostile testing found them: each refusal exits 1, names the
//! file, channel or value, prints nothing on stdout and writes or changes no file.

use std::path::Path;
use std::process::{Command, Output};

fn twr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .expect("twr runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn info_gives_a_finite_rms_and_std_of_huge_values() {
    let dir = tempfile::tempdir().unwrap();
    let e300 = dir.path().join("e300.csv");
    std::fs::write(&e300, "time,a\n0,1e300\n1,-1e300\n2,3\n").unwrap();
    let o = twr(&["info", s(&e300), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = &v["channels"][0];
    // rms^2 = (2e600 + 9) / 3; std^2 = rms^2 - mean^2 with mean 1: both 1e300 sqrt(2/3).
    let want = 1e300 * (2.0f64 / 3.0).sqrt();
    for key in ["rms", "std"] {
        let got = c[key].as_f64().unwrap_or(f64::NAN);
        assert!(((got - want) / want).abs() < 1e-12, "{key} = {got}");
    }
    assert!((c["mean"].as_f64().unwrap() - 1.0).abs() < 1e-12);
}
