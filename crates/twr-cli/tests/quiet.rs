//! `-q` ("print only errors"): a command that succeeds prints nothing on stdout or
//! stderr, and still writes what it was asked to write; without `-q` the same command
//! prints its tables.

mod common;

use common::{json, ok, s, silent};

#[test]
fn a_quiet_study_prints_nothing_and_writes_its_file() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("paper.json");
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
    args.push(s(&file));
    silent(&args);
    assert_eq!(json(&file)["cases"].as_array().unwrap().len(), 1);

    // The same study, not quiet, prints its table and where the file went.
    let loud = tmp.path().join("loud.json");
    let mut args: Vec<&str> = study.to_vec();
    args.push(s(&loud));
    let out = ok(&args);
    assert!(out.contains("results written to"), "{out}");
    assert!(out.contains("modal-z"), "{out}");
}

#[test]
fn a_quiet_convert_prints_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("x.csv");
    std::fs::write(&csv, "time,a1 [m]\n0,0.001\n0.001,0.002\n0.002,0.0\n").unwrap();
    let rsp = tmp.path().join("x.rsp");
    silent(&["-q", "convert", s(&csv), s(&rsp)]);
    assert!(rsp.is_file());
}

#[test]
fn a_quiet_demo_prints_nothing_and_writes_its_session() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    silent(&["-q", "demo", "--out", s(&out)]);
    assert!(out.join("summary.json").is_file());
    assert!(out.join("report.html").is_file());
}
