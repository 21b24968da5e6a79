//! One writer per session folder: two `twr run` into one folder, and two `twr session
//! next` on one session, started at many offsets. Exactly one succeeds; the other exits
//! 3 (the lock is held: its message names the holder's pid and command; or, when it
//! came after the winner had finished, the folder holds a session / the response is a
//! duplicate), and the session's files are whole.

mod common;

use common::fixtures::config;
use common::folders::names_starting;
use common::session::{init, next, simulate};
use common::{json, ok, s, spawn};
use std::process::Output;
use std::time::Duration;

/// Runs `a` and, `delay` later, `b`; returns both outputs.
fn race(a: &[&str], b: &[&str], delay: Duration) -> (Output, Output) {
    let first = spawn(a);
    std::thread::sleep(delay);
    let second = spawn(b);
    (
        first.wait_with_output().unwrap(),
        second.wait_with_output().unwrap(),
    )
}

/// Exactly one of the two succeeded; the other exited 3 with a message that names the
/// holder (lock) or says why the late one was refused. Returns how many saw the lock.
fn one_winner(x: &Output, y: &Output, late_reason: &str) -> usize {
    let codes = (x.status.code(), y.status.code());
    assert!(
        codes == (Some(0), Some(3)) || codes == (Some(3), Some(0)),
        "exit codes {codes:?}: {} | {}",
        String::from_utf8_lossy(&x.stderr),
        String::from_utf8_lossy(&y.stderr)
    );
    let loser = if x.status.code() == Some(3) { x } else { y };
    let err = String::from_utf8_lossy(&loser.stderr);
    if err.contains("being written by another process") {
        assert!(
            err.contains("pid ") && err.contains("twr ") || err.contains("just starting"),
            "the holder is not named: {err}"
        );
        1
    } else {
        assert!(err.contains(late_reason), "unexpected refusal: {err}");
        0
    }
}

#[test]
fn two_runs_into_one_folder_one_wins() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("run.toml");
    std::fs::write(&cfg, config(&[])).unwrap();
    let reference = tmp.path().join("reference");
    ok(&["-q", "run", s(&cfg), "--out", s(&reference)]);
    let want = std::fs::read(reference.join("summary.json")).unwrap();
    let mut locked = 0;
    for (k, ms) in [0u64, 0, 1, 2, 3, 5, 8, 13, 21, 40].into_iter().enumerate() {
        let out = tmp.path().join(format!("s{k}"));
        let args = ["-q", "run", s(&cfg), "--out", s(&out)];
        let (x, y) = race(&args, &args, Duration::from_millis(ms));
        locked += one_winner(&x, &y, "already holds files");
        assert_eq!(
            std::fs::read(out.join("summary.json")).unwrap(),
            want,
            "trial {k}: the winner's session differs from an undisturbed run"
        );
        let leftovers = names_starting(tmp.path(), ".twr-new-");
        assert!(leftovers.is_empty(), "build folders left: {leftovers:?}");
    }
    assert!(locked >= 5, "only {locked} of 10 trials met the lock");
}

#[test]
fn two_session_next_on_one_folder_one_wins() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("off.toml");
    std::fs::write(&cfg, config(&[("files", "drive_format = \"csv\"")])).unwrap();
    let mut locked = 0;
    for (k, ms) in [0u64, 0, 1, 2, 4, 7, 12, 30].into_iter().enumerate() {
        let dir = tmp.path().join(format!("off{k}"));
        init(&cfg, &dir);
        let resp = tmp.path().join(format!("resp{k}.csv"));
        simulate("F", &dir.join("si/drive.csv"), &resp);
        let args = next(&dir, &resp);
        let (x, y) = race(&args, &args, Duration::from_millis(ms));
        locked += one_winner(&x, &y, "duplicate");
        // Whole: the state lists one accepted response, stored where it says, and
        // status reads the folder without a note of an interrupted step.
        let state = json(&dir.join("offline.json"));
        let accepted = state["accepted"].as_array().unwrap();
        assert_eq!(accepted.len(), 1, "trial {k}");
        assert!(dir.join(accepted[0]["stored"].as_str().unwrap()).is_file());
        assert!(dir.join("frf.json").is_file() && dir.join("update_001/drive.csv").is_file());
        assert!(
            !dir.join(".step").exists(),
            "trial {k}: a staging folder is left"
        );
        let text = ok(&["session", "status", s(&dir)]);
        assert!(
            text.contains("phase: iteration") && !text.contains("note:"),
            "{text}"
        );
    }
    assert!(locked >= 3, "only {locked} of 8 trials met the lock");
}
