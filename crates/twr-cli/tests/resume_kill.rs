//! `twr run --resume` after the process was killed mid-run gives the result of an
//! uninterrupted run.

mod common;

use common::fixtures::config;
use common::kill::{spawn_quiet, wait_for};
use common::{json, ok, s};
use std::path::Path;

fn history(dir: &Path) -> serde_json::Value {
    json(&dir.join("summary.json"))["history"].clone()
}

#[test]
fn resume_after_a_kill_equals_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("run.toml");
    let text = config(&[("rig", "preset = \"F\""), ("iteration", "updates = 6")]);
    std::fs::write(&cfg, text).unwrap();
    let whole = tmp.path().join("whole");
    ok(&["-q", "run", s(&cfg), "--out", s(&whole)]);

    let killed = tmp.path().join("killed");
    let mut child = spawn_quiet(&["-q", "run", s(&cfg), "--out", s(&killed)]);
    // Kill it as soon as update 2 is complete, long before update 6.
    wait_for(&killed.join("update_002").join("response.csv"), &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("update_006").join("response.csv").exists(),
        "killed too late to test anything"
    );

    ok(&["-q", "run", "--resume", s(&killed)]);
    assert_eq!(history(&killed), history(&whole));
    assert_eq!(history(&whole).as_array().unwrap().len(), 6);
    for n in 1..=6 {
        let f = format!("update_{n:03}/drive.csv");
        assert_eq!(
            std::fs::read(killed.join(&f)).unwrap(),
            std::fs::read(whole.join(&f)).unwrap(),
            "{f} differs"
        );
    }
}
