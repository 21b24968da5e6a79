//! Killing twr at a moment, as a power cut or an impatient user does.

use super::command;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Starts `twr ARGS` with its output thrown away.
pub fn spawn_quiet(args: &[&str]) -> Child {
    command()
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("twr starts")
}

/// Runs `twr ARGS` and SIGKILLs it `at` after its start, unless it ended first; returns
/// whether it ended first. (`at` is where the kill lands, not a bound the test asserts.)
pub fn killed_after(args: &[&str], at: Duration) -> bool {
    let mut child = spawn_quiet(args);
    let t0 = Instant::now();
    while t0.elapsed() < at {
        if child.try_wait().unwrap().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    child.kill().expect("SIGKILL"); // on unix; the child is not reaped yet
    child.wait().unwrap();
    false
}

/// Waits until `mark` exists, asserting on the way that `child` is still running (a
/// test of what a kill in the middle leaves must kill it in the middle). The bound of
/// two minutes only stops a hung test.
pub fn wait_for(mark: &Path, child: &mut Child) {
    let t0 = Instant::now();
    while !mark.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "{} never appeared",
            mark.display()
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "twr ended before {} appeared",
            mark.display()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}
