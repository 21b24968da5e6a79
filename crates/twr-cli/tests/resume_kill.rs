//! `twr run --resume` after the process was killed mid-run gives the result of an
//! uninterrupted run.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
strategy = "modal"
seed = 3

[rig]
preset = "F"

[target]
builtin = "sine"

[si]
averages = 12

[iteration]
updates = 6
"#;

fn twr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .expect("twr runs")
}

fn history(dir: &Path) -> serde_json::Value {
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    s["history"].clone()
}

#[test]
fn resume_after_a_kill_equals_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("run.toml");
    std::fs::write(&cfg, CONFIG).unwrap();
    let whole = tmp.path().join("whole");
    let o = twr(&[
        "-q",
        "run",
        cfg.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let killed = tmp.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_twr"))
        .args([
            "-q",
            "run",
            cfg.to_str().unwrap(),
            "--out",
            killed.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it as soon as update 2 is complete, long before update 6.
    let mark = killed.join("update_002").join("response.csv");
    let t0 = Instant::now();
    while !mark.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the run never reached update 2"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !killed.join("update_006").join("response.csv").exists(),
        "killed too late to test anything"
    );

    let o = twr(&["-q", "run", "--resume", killed.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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
