//! A reader that closes the pipe early (`twr ... | head -1`) ends twr as it ends any
//! Unix filter (by SIGPIPE), not by a panic on the next print.

#![cfg(unix)]

mod common;

use common::{s, spawn};
use std::io::{BufRead, BufReader};
use std::os::unix::process::ExitStatusExt;

#[test]
fn a_closed_pipe_ends_twr_quietly_by_sigpipe() {
    // The demo prints its header, then a line per update as the iteration goes, so its
    // later lines meet the closed pipe.
    let tmp = tempfile::tempdir().unwrap();
    let mut child = spawn(&["demo", "--out", s(&tmp.path().join("demo"))]);
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(first.starts_with("twr demo: strategy two-stage"), "{first}");
    // The reader is gone (stdout dropped); twr's next writes meet a broken pipe.
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(SIGPIPE), "{:?}", out.status);
}

/// SIGPIPE's number on Linux and the BSDs.
const SIGPIPE: i32 = 13;
