//! The analysis commands (`metrics`, `frf`, `psd`, `info`, `report`) refuse inputs that
//! cannot make sense, as hostile testing found them: each refusal exits 1, names the
//! file, channel or value, prints nothing on stdout and writes or changes no file.

mod common;

use common::fixtures::{hash_noise, write_csv as csv};
use common::folders::assert_refusal;
use common::{assert_ok, frf, json, metrics, ok, s, twr};
use std::path::{Path, PathBuf};
use std::process::Output;

/// `a sin(2 pi f t + phase)`, `n` samples at 1024 Hz.
fn sine(n: usize, f: f64, a: f64, phase: f64) -> Vec<f64> {
    common::fixtures::sine(n, 1024.0, f, a, phase)
}

/// Asserts a refusal: exit 1, nothing on stdout, every word in `words` on stderr.
fn assert_refused(o: &Output, words: &[&str]) -> String {
    let err = assert_refusal(o, 1, words);
    assert!(
        o.stdout.is_empty(),
        "printed before refusing: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    err
}

/// Target `a.csv` (a 1 mm-unit 5 Hz sine, 8192 samples at 1024 Hz: lines 0.125 Hz apart
/// over the record, 0.5 Hz over the default 2048-sample block) and response `b.csv`
/// (10 % larger, phase 0.1 rad).
fn sine_pair(dir: &Path) -> (PathBuf, PathBuf) {
    let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
    csv(&a, "Z [mm]", 1024.0, &[sine(8192, 5.0, 1.0, 0.0)]);
    csv(&b, "Z [mm]", 1024.0, &[sine(8192, 5.0, 1.1, 0.1)]);
    (a, b)
}

#[test]
fn metrics_refuses_channels_in_different_units() {
    let dir = tempfile::tempdir().unwrap();
    let (t, _) = sine_pair(dir.path());
    let x = sine(8192, 5.0, 1.0, 0.0);
    let r_n = dir.path().join("rN.csv");
    csv(&r_n, "Z [N]", 1024.0, std::slice::from_ref(&x));
    let j = dir.path().join("m.json");
    assert_refused(
        &metrics(&t, &r_n, &["--json", s(&j)]),
        &[
            "rN.csv",
            "channel 'Z'",
            "'N' in the response",
            "'m' in the target",
        ],
    );
    assert!(!j.exists());
    // mm against m is one quantity: the same values in metres compare with 0 error.
    let r_m = dir.path().join("rm.csv");
    let metres: Vec<f64> = x.iter().map(|v| v * 1e-3).collect();
    csv(&r_m, "Z [m]", 1024.0, &[metres]);
    assert_ok(&metrics(&t, &r_m, &["--json", s(&j)]));
    let e = json(&j)["channels"][0]["relative_rms_error"]
        .as_f64()
        .unwrap();
    assert!(e < 1e-12, "{e}");
}

#[test]
fn metrics_refuses_bands_and_blocks_without_meaning() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = sine_pair(dir.path());
    let run = |extra: &[&str]| metrics(&a, &b, extra);
    // No line above DC in 0-0.0001 Hz: the 328 % error of rounding noise is refused.
    assert_refused(
        &run(&["--band", "0:0.0001"]),
        &["band 0-0.0001 Hz", "no frequency line", "0.5 Hz apart"],
    );
    // Between two Welch lines (0.5 Hz apart) though it holds record lines (0.125 Hz).
    assert_refused(
        &run(&["--band", "0.6:0.9"]),
        &["0.6-0.9 Hz", "0.5 Hz apart"],
    );
    assert_refused(
        &run(&["--band", "0:1e9"]),
        &["band 0-1000000000 Hz", "Nyquist frequency 512 Hz"],
    );
    assert_refused(
        &run(&["--block", "100000"]),
        &["block of 100000 samples", "record of 8192 samples"],
    );
    // A bad block is said once, not twice.
    let err = assert_refused(&run(&["--block", "0"]), &["at least 2 samples, got 0"]);
    assert_eq!(err.matches("at least 2 samples").count(), 1, "{err}");
    // The widest legal band and a band on one line still work.
    for band in ["0:512", "4.9:5.1"] {
        let o = run(&["--band", band]);
        assert!(
            o.status.success(),
            "{band}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn metrics_checks_the_slope_before_printing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = sine_pair(dir.path());
    let j = dir.path().join("m.json");
    let o = metrics(&a, &b, &["--damage", "--slope", "0", "--json", s(&j)]);
    assert_refused(&o, &["--slope 0", "must lie in (0, 30]"]);
    assert!(!j.exists());
}

#[test]
fn metrics_checks_the_json_path_before_computing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = sine_pair(dir.path());
    let o = metrics(&a, &b, &["--json", s(dir.path()), "--force"]);
    assert_refused(&o, &["is a directory"]);
}

#[test]
fn psd_checks_its_output_path_before_computing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, _) = sine_pair(dir.path());
    let adir = dir.path().join("adir");
    std::fs::create_dir(&adir).unwrap();
    let o = twr(&["psd", s(&a), "--out", s(&adir), "--force"]);
    assert_refused(&o, &["adir is a directory"]);
    assert_eq!(std::fs::read_dir(&adir).unwrap().count(), 0);
    let missing = dir.path().join("nodir").join("p.json");
    let o = twr(&["psd", s(&a), "--out", s(&missing)]);
    assert_refused(&o, &["p.json", "nodir does not exist"]);
    assert!(!dir.path().join("nodir").exists());
}

#[test]
fn frf_refuses_a_dead_drive_duplicated_and_collinear_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let n = 4096;
    let (r1, r2) = (hash_noise(n, 1), hash_noise(n, 2));
    let res = dir.path().join("res.csv");
    csv(&res, "r1 [mm],r2 [mm]", 1024.0, &[r1.clone(), r2.clone()]);
    let out = dir.path().join("f.json");
    let with = |drive: &Path, extra: &[&str]| frf(drive, &res, &out, extra);
    // One live drive channel and one all zero.
    let drv0 = dir.path().join("drv0.csv");
    csv(&drv0, "d1 [V],d2 [V]", 1024.0, &[r1.clone(), vec![0.0; n]]);
    assert_refused(
        &with(&drv0, &[]),
        &["drv0.csv", "input 'd2' is never excited", "leave it out"],
    );
    assert!(!out.exists());
    // The same channel named twice.
    assert_refused(
        &with(&res, &["--inputs", "r1,r1"]),
        &["--inputs", "channel 'r1' is given twice"],
    );
    assert_refused(
        &with(&res, &["--outputs", "r2, r1,r2"]),
        &["--outputs", "channel 'r2' is given twice"],
    );
    assert!(!out.exists());
    // Two drive channels with the same samples: S_xx is singular on every line.
    let same = dir.path().join("same.csv");
    csv(&same, "d1 [V],d2 [V]", 1024.0, &[r1.clone(), r1.clone()]);
    assert_refused(
        &with(&same, &[]),
        &["same.csv", "d1, d2", "singular", "1025 of 1025 lines"],
    );
    assert!(!out.exists());
    // Two independent drives still give an FRF.
    assert_ok(&with(&res, &[]));
    assert!(out.exists());
}

#[test]
fn info_gives_a_finite_rms_and_std_of_huge_values() {
    let dir = tempfile::tempdir().unwrap();
    let e300 = dir.path().join("e300.csv");
    std::fs::write(&e300, "time,a\n0,1e300\n1,-1e300\n2,3\n").unwrap();
    let v: serde_json::Value = serde_json::from_str(&ok(&["info", s(&e300), "--json"])).unwrap();
    let c = &v["channels"][0];
    // rms^2 = (2e600 + 9) / 3; std^2 = rms^2 - mean^2 with mean 1: both 1e300 sqrt(2/3).
    let want = 1e300 * (2.0f64 / 3.0).sqrt();
    for key in ["rms", "std"] {
        let got = c[key].as_f64().unwrap_or(f64::NAN);
        assert!(((got - want) / want).abs() < 1e-12, "{key} = {got}");
    }
    assert!((c["mean"].as_f64().unwrap() - 1.0).abs() < 1e-12);
}

#[test]
fn a_directory_given_as_input_is_said_to_be_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("dir.csv");
    std::fs::create_dir(&d).unwrap();
    let (a, _) = sine_pair(dir.path());
    let out = dir.path().join("o.json");
    for args in [
        vec!["info", s(&d)],
        vec!["psd", s(&d)],
        vec!["metrics", "--target", s(&d), "--response", s(&a)],
        vec!["metrics", "--target", s(&a), "--response", s(&d)],
        vec!["rainflow", s(&d)],
        vec![
            "frf",
            "--drive",
            s(&a),
            "--response",
            s(&d),
            "--out",
            s(&out),
        ],
    ] {
        let err = assert_refused(
            &twr(&args),
            &["dir.csv is a directory, not a time-history file"],
        );
        assert!(!err.contains("line 0"), "{args:?}: {err}");
    }
    assert!(!out.exists());
    // A folder without an extension (as ../shared/data/rpc3) is one too, not a file of
    // an unknown kind (it was: unknown time-history extension '').
    let plain = dir.path().join("rpc3");
    std::fs::create_dir(&plain).unwrap();
    for args in [
        vec!["info", s(&plain)],
        vec!["convert", s(&plain), s(&dir.path().join("o.csv"))],
    ] {
        assert_refused(
            &twr(&args),
            &["rpc3 is a directory, not a time-history file"],
        );
    }
    // The output check is the one every command shares: simulate too refuses a
    // missing folder before it plays anything.
    let missing = dir.path().join("nodir").join("r.csv");
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&a),
        "--out",
        s(&missing),
    ]);
    assert_refused(&o, &["r.csv", "nodir does not exist"]);
    assert!(!dir.path().join("nodir").exists());
}

#[test]
fn report_checks_the_png_folder_before_rewriting_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("s.toml");
    std::fs::write(
        &cfg,
        "strategy = \"modal-z\"\n[target]\nbuiltin = \"sine\"\n[iteration]\nupdates = 1\n",
    )
    .unwrap();
    let session = dir.path().join("s");
    ok(&["run", s(&cfg), "--out", s(&session), "-q"]);
    let html = session.join("report.html");
    let before = std::fs::read(&html).unwrap();
    let modified = std::fs::metadata(&html).unwrap().modified().unwrap();
    // A file given as the PNG folder, and a folder inside a file.
    let file = session.join("config.toml");
    assert_refused(
        &twr(&["report", s(&session), "--png", s(&file)]),
        &["config.toml: this is a file, not a folder"],
    );
    assert_refused(
        &twr(&["report", s(&session), "--png", s(&file.join("png"))]),
        &["config.toml is a file"],
    );
    // An --out that is a directory.
    assert_refused(
        &twr(&["report", s(&session), "--out", s(dir.path()), "--force"]),
        &["is a directory"],
    );
    assert_eq!(std::fs::read(&html).unwrap(), before);
    assert_eq!(
        std::fs::metadata(&html).unwrap().modified().unwrap(),
        modified
    );
}

#[test]
fn info_refuses_a_rate_that_cannot_make_sense() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("nf.csv");
    std::fs::write(&f, "a\n1\n2\n").unwrap();
    // (it was shown as "2 samples at 1e-300 Hz, 1.9999999999999998e300 s")
    assert_refused(
        &twr(&["info", s(&f), "--fs", "1e-300"]),
        &["nf.csv", "--fs gives a sample rate of 1e-300 Hz"],
    );
    // The ordinary case keeps its plain form.
    let o = twr(&["info", s(&f), "--fs", "1024"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.lines()
            .next()
            .unwrap()
            .ends_with("2 samples at 1024 Hz, 0.001953125 s"),
        "{out}"
    );
}
