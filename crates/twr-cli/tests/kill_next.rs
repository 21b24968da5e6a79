//! `twr session next` and `twr session undo` SIGKILLed at moments spread over their
//! step: the folder is always before or after the whole step. `session status`
//! completes or discards what the kill left, and stepping again gives exactly the files
//! of an undisturbed step.

mod common;

use common::fixtures::{config, moments};
use common::folders::{files, Tree};
use common::kill::killed_after;
use common::session::{next, started};
use common::{json, ok, s};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The files of the identification step whose bytes must not depend on a kill.
const RESULTS: &[&str] = &[
    "frf.json",
    "si/report.json",
    "si/response.csv",
    "update_001/drive.csv",
    "update_001/drive_dofs.csv",
    "update_001/state.json",
    "summary.json",
];

/// A new session `name` in `tmp` awaiting its identification response, and that
/// response (the virtual rig F's).
fn fresh(tmp: &Path, name: &str) -> (PathBuf, PathBuf) {
    let cfg = tmp.join("off.toml");
    std::fs::write(&cfg, config(&[("files", "drive_format = \"csv\"")])).unwrap();
    let dir = tmp.join(name);
    let resp = started(&cfg, &dir);
    (dir, resp)
}

/// Runs twr with `args` and SIGKILLs it `at` seconds after its start (or lets it end
/// first), then lets `session status` complete or discard what the kill left.
fn kill_after(args: &[&str], at: f64, dir: &Path) {
    killed_after(args, Duration::from_secs_f64(at));
    ok(&["session", "status", s(dir)]);
    assert!(
        !dir.join(".step").exists(),
        "killed at {at:.4} s: staging left"
    );
}

#[test]
fn a_kill_during_session_next_leaves_the_step_whole_or_undone() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, resp) = fresh(tmp.path(), "whole");
    let t0 = Instant::now();
    ok(&next(&whole, &resp));
    let span = t0.elapsed().as_secs_f64();
    let moments = moments(
        &[0.0, 0.001, 0.003, 0.006, 0.01],
        9,
        span,
        0x2545_f491_4f6c_dd1d,
    );
    let (mut before, mut after) = (0, 0);
    for (k, at) in moments.iter().enumerate() {
        let (dir, resp) = fresh(tmp.path(), &format!("k{k}"));
        kill_after(&next(&dir, &resp), *at, &dir);
        let state = json(&dir.join("offline.json"));
        match state["accepted"].as_array().unwrap().len() {
            0 => {
                before += 1;
                assert!(!dir.join("frf.json").exists(), "trial {k}: half a step");
                ok(&next(&dir, &resp));
            }
            1 => after += 1,
            n => panic!("trial {k}: {n} accepted responses"),
        }
        for f in RESULTS {
            assert_eq!(
                std::fs::read(dir.join(f)).unwrap(),
                std::fs::read(whole.join(f)).unwrap(),
                "trial {k} (killed at {at:.4} s): {f} differs from an undisturbed step"
            );
        }
    }
    // Every trial is one or the other by the match above. What can fail is that no
    // kill came before the commit (the moments would then test nothing of the
    // staging); all before is possible on a slow machine and still tests each moment.
    assert!(before >= 1, "no kill came before the step was committed");
    eprintln!("{before} kills before the commit, {after} after");
}

/// Every file under `dir` (relative path -> bytes), the report aside (each command
/// rewrites it).
fn snapshot(dir: &Path) -> Tree {
    let mut out = files(dir);
    out.retain(|p, _| p.file_name().unwrap() != "report.html");
    out
}

#[test]
fn a_kill_during_session_undo_leaves_the_folder_before_or_after_it() {
    let tmp = tempfile::tempdir().unwrap();
    // A session and the folder before and after its identification step.
    let stepped = |name: &str| {
        let (dir, resp) = fresh(tmp.path(), name);
        let before = snapshot(&dir);
        ok(&next(&dir, &resp));
        let after = snapshot(&dir);
        (dir, before, after)
    };
    let (whole, before, _) = stepped("whole");
    let t0 = Instant::now();
    ok(&["-q", "session", "undo", s(&whole)]);
    let span = t0.elapsed().as_secs_f64();
    assert!(snapshot(&whole) == before, "an undisturbed undo");
    let moments = moments(
        &[0.0, 0.0005, 0.001, 0.002, 0.004],
        7,
        span,
        0x9e37_79b9_7f4a_7c15,
    );
    let (mut undone, mut not) = (0, 0);
    for (k, at) in moments.iter().enumerate() {
        let (dir, before, after) = stepped(&format!("u{k}"));
        kill_after(&["-q", "session", "undo", s(&dir)], *at, &dir);
        let now = snapshot(&dir);
        if now == before {
            undone += 1;
        } else {
            assert!(
                now == after,
                "trial {k} (killed at {at:.4} s): neither before nor after the undo"
            );
            not += 1;
        }
    }
    assert!(not >= 1, "no kill came before the undo was committed");
    println!(
        "undo killed: {undone} completed, {not} before it (of {})",
        moments.len()
    );
}
