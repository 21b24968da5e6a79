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

/// An `--out` that is a file, or lies below one, is refused by name before any work.
#[test]
fn a_file_as_the_output_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "mine").unwrap();
    for (out, want) in [
        (file.clone(), "this is a file, not a folder"),
        (
            file.join("cal"),
            "is a file, so the folder cannot be created",
        ),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_twr"))
            .args(["calibrate", "span", "--rig", "C", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(want) && err.contains("--out"), "{err}");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
