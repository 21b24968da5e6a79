//! `twr calibrate` writes its findings, a corrected rig file and the procedure's plots.

mod common;

use common::folders::refuses;
use common::{json, ok, s, twr};

#[test]
fn lvdt_calibration_writes_findings_rig_file_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal");
    ok(&[
        "calibrate",
        "lvdt",
        "--rig",
        "E",
        "--noise",
        "--out",
        s(&out),
    ]);
    let findings = json(&out.join("lvdt.json"));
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
    let again = twr(&["calibrate", "lvdt", "--rig", "E", "--out", s(&out)]);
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
        refuses(
            &["calibrate", "span", "--rig", "C", "--out", s(&out)],
            1,
            &[want, "--out"],
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
