//! `-q` ("print only errors"): a command that succeeds prints nothing on stdout or
//! stderr, and still writes what it was asked to write; without `-q` the same command
//! prints its tables.

use std::process::{Command, Output};

fn twr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_quiet_study_prints_nothing_and_writes_its_file() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("paper.json");
    let json_s = json.to_str().unwrap();
    let study = [
        "study",
        "paper",
        "--target",
        "sine",
        "--conditions",
        "B",
        "--strategies",
        "modal-z",
        "--sine-s",
        "3",
        "--json",
    ];
    let mut args = vec!["-q"];
    args.extend(study);
    args.push(json_s);
    let o = twr(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), "");
    assert_eq!(String::from_utf8_lossy(&o.stderr), "");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["cases"].as_array().unwrap().len(), 1);

    // The same study, not quiet, prints its table and where the file went.
    let loud = tmp.path().join("loud.json");
    let mut args: Vec<&str> = study.to_vec();
    args.push(loud.to_str().unwrap());
    let o = twr(&args);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(out.contains("results written to"), "{out}");
    assert!(out.contains("modal-z"), "{out}");
}

#[test]
fn a_quiet_convert_prints_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("x.csv");
    std::fs::write(&csv, "time,a1 [m]\n0,0.001\n0.001,0.002\n0.002,0.0\n").unwrap();
    let rsp = tmp.path().join("x.rsp");
    let o = twr(&[
        "-q",
        "convert",
        csv.to_str().unwrap(),
        rsp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), "");
    assert!(rsp.is_file());
}

#[test]
fn a_quiet_demo_prints_nothing_and_writes_its_session() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = twr(&["-q", "demo", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout), "");
    assert_eq!(String::from_utf8_lossy(&o.stderr), "");
    assert!(out.join("summary.json").is_file());
    assert!(out.join("report.html").is_file());
}
