//! `twr run` SIGKILLed at moments spread from its first millisecond to its end: the
//! folder either does not exist or `twr run --resume` finishes it with exactly the
//! results of an uninterrupted run; temporaries of interrupted writes do not survive
//! the resume; a fresh run into a folder that never came into being just works.

mod common;

use common::fixtures::{config, moments};
use common::folders::files;
use common::kill::killed_after;
use common::{ok, s};
use std::path::Path;
use std::time::{Duration, Instant};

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
    files(dir)
        .into_keys()
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with(".twr-") && n.ends_with(".tmp")
        })
        .map(|p| p.display().to_string())
        .collect()
}

#[test]
fn a_kill_at_any_moment_leaves_no_session_or_a_resumable_one() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("run.toml");
    std::fs::write(&cfg, config(&[("iteration", "updates = 3")])).unwrap();
    let whole = tmp.path().join("whole");
    let t0 = Instant::now();
    ok(&["-q", "run", s(&cfg), "--out", s(&whole)]);
    let span = t0.elapsed().as_secs_f64();
    // Kill moments: the first milliseconds densely, then spread over the whole run by a
    // fixed pseudo-random sequence (reproducible).
    let moments = moments(
        &[0.0, 0.001, 0.002, 0.004, 0.007, 0.012, 0.02, 0.035],
        10,
        span,
        0x9e37_79b9_7f4a_7c15,
    );
    let (mut absent, mut resumed) = (0, 0);
    for (k, at) in moments.iter().enumerate() {
        let out = tmp.path().join(format!("killed{k}"));
        let args = ["-q", "run", s(&cfg), "--out", s(&out)];
        let finished = killed_after(&args, Duration::from_secs_f64(*at));
        // Each trial is said first: a failure of `ok` below is then shown with its name.
        if !out.exists() {
            absent += 1;
            // Nothing to resume; a fresh run into the same folder is not refused.
            eprintln!("trial {k}: killed at {at:.3} s, before the folder existed");
            ok(&args);
        } else {
            resumed += usize::from(!finished);
            eprintln!("trial {k}: killed at {at:.3} s, resumed");
            ok(&["-q", "run", "--resume", s(&out)]);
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
