//! An error is one sentence, its cause told once: the libraries' errors keep their cause
//! as their source and tell it in their own words, and `twr` prints the chain without
//! saying a cause again.

mod common;

use common::{s, stderr, twr};

/// The operating system's words for a missing file, once, in the one line `twr` prints,
/// with the file named and exit code 1.
fn says_once(args: &[&str], file: &str) {
    let o = twr(args);
    assert_eq!(o.status.code(), Some(1), "{args:?}");
    let e = stderr(&o);
    assert_eq!(e.lines().count(), 1, "one line: {e}");
    assert!(e.starts_with("error: "), "{e}");
    assert!(e.contains(file), "names the file: {e}");
    assert_eq!(e.matches("os error 2").count(), 1, "the cause once: {e}");
}

#[test]
fn a_missing_input_is_named_with_its_cause_once() {
    let tmp = tempfile::tempdir().unwrap();
    for ext in ["csv", "rsp", "uff"] {
        let f = tmp.path().join(format!("missing.{ext}"));
        says_once(&["info", s(&f)], &format!("missing.{ext}"));
    }
    // A missing configuration of a run, through the session's error.
    let cfg = tmp.path().join("none.toml");
    says_once(&["run", s(&cfg)], "none.toml");
}
