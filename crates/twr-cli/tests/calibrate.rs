//! `twr calibrate` writes its findings, a corrected rig file and the procedure's plots.

use std::process::Command;

#[test]
fn lvdt_calibration_writes_findings_rig_file_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal");
    let o = Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(["calibrate", "lvdt", "--rig", "E", "--noise", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let findings: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("lvdt.json")).unwrap()).unwrap();
    // E injects +2.5 % and -2.5 %: the fit finds them to well under 0.1 point.
    let e = findings["report"]["calibration_error"].as_array().unwrap();
    assert!((e[0].as_f64().unwrap() - 0.025).abs() < 1e-3, "{e:?}");
    assert!((e[1].as_f64().unwrap() + 0.025).abs() < 1e-3, "{e:?}");
    assert!(out.join("rig_corrected.toml").is_file());
    let html = std::fs::read_to_string(out.join("calibration.html")).unwrap();
    assert!(
        html.contains("id=\"fig-calib_lvdt\""),
        "the LVDT figure is missing"
    );
    assert!(html.contains("Actuator 1") && html.contains("Actuator 2"));
    assert!(
        html.matches("<polyline").count() >= 6,
        "both panels carry data"
    );
    // A second run into the same folder is refused without --force.
    let again = Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(["calibrate", "lvdt", "--rig", "E", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}
