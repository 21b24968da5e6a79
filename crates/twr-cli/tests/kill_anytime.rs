//! `twr run` SIGKILLed at moments spread from its first millisecond to its end: the
//! folder either does not exist or `twr run --resume` finishes it with exactly the
//! results of an uninterrupted run; temporaries of interrupted writes do not survive
//! the resume; a fresh run into a folder that never came into being just works.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
strategy = "modal"
seed = 3
[target]
builtin = "sine"
[si]
averages = 12
[iteration]
updates = 3
"#;

fn twr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .expect("twr runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The files whose bytes must equal an uninterrupted run's.
const RESULTS: &[&str] = &[
    "summary.json",
    "frf.json",
    "target.csv",
    "config.toml",
    "update_001/drive.csv",
    "update_002/drive.csv",
    "update_003/drive.csv",
    "update_003/response.csv",
    "update_003/metrics.json",
];

/// Every `.twr-*.tmp` under `dir`.
fn temporaries(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() {
            out.extend(temporaries(&p));
        } else if n.starts_with(".twr-") && n.ends_with(".tmp") {
            out.push(p.display().to_string());
        }
    }
    out
}

/// Spawns `twr run`, kills it `after` later (SIGKILL), returns whether it had finished.
fn run_killed(cfg: &Path, out: &Path, after: Duration) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(["-q", "run", s(cfg), "--out", s(out)])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while t0.elapsed() < after {
        if child.try_wait().unwrap().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    child.kill().unwrap(); // SIGKILL on unix
    child.wait().unwrap();
    false
}

#[test]
fn a_kill_at_any_moment_leaves_no_session_or_a_resumable_one() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("run.toml");
    std::fs::write(&cfg, CONFIG).unwrap();
    let whole = tmp.path().join("whole");
    let t0 = Instant::now();
    let o = twr(&["-q", "run", s(&cfg), "--out", s(&whole)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let span = t0.elapsed().as_secs_f64();
    // Kill moments: the first milliseconds densely, then spread over the whole run by a
    // fixed pseudo-random sequence (reproducible).
    let mut moments: Vec<f64> = vec![0.0, 0.001, 0.002, 0.004, 0.007, 0.012, 0.02, 0.035];
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    for _ in 0..10 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        moments.push(span * (x % 1000) as f64 / 1000.0);
    }
    let (mut absent, mut resumed) = (0, 0);
    for (k, at) in moments.iter().enumerate() {
        let out = tmp.path().join(format!("killed{k}"));
        let finished = run_killed(&cfg, &out, Duration::from_secs_f64(*at));
        if !out.exists() {
            absent += 1;
            // Nothing to resume; a fresh run into the same folder is not refused.
            let o = twr(&["-q", "run", s(&cfg), "--out", s(&out)]);
            assert!(
                o.status.success(),
                "trial {k} ({at:.3} s): {}",
                String::from_utf8_lossy(&o.stderr)
            );
        } else {
            resumed += usize::from(!finished);
            let o = twr(&["-q", "run", "--resume", s(&out)]);
            assert!(
                o.status.success(),
                "trial {k} (killed at {at:.3} s): resume failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let left = temporaries(&out);
            assert!(
                left.is_empty(),
                "trial {k}: temporaries survive the resume: {left:?}"
            );
        }
        for f in RESULTS {
            assert_eq!(
                std::fs::read(out.join(f)).unwrap(),
                std::fs::read(whole.join(f)).unwrap(),
                "trial {k} (killed at {at:.3} s): {f} differs from the uninterrupted run"
            );
        }
    }
    assert!(absent >= 1, "no kill came before the folder existed");
    assert!(
        resumed >= 3,
        "only {resumed} kills left a session to resume"
    );
}
