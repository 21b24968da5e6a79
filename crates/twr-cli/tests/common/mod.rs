//! What the integration tests of the `twr` binary share, each piece in one place:
//! running the binary as a user would and reading what it said (here), the files they
//! feed it ([`fixtures`]), offline sessions ([`session`]), the folders it leaves and
//! the refusals that must leave them alone ([`folders`]), and killing it at a moment
//! ([`kill`]).
//!
//! Every test file is a crate of its own and uses only a part of this module, so what
//! one file leaves unused is not dead code.
#![allow(dead_code)]

pub mod fixtures;
pub mod folders;
pub mod kill;
pub mod session;

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

/// The `twr` binary under test, as a user would start it.
pub fn command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_twr"))
}

/// Runs `twr ARGS` to its end and returns what it did, success or not.
pub fn twr(args: &[&str]) -> Output {
    command().args(args).output().expect("twr runs")
}

/// [`twr`] in the working folder `dir` (for relative paths, as a user types them).
pub fn twr_in(dir: &Path, args: &[&str]) -> Output {
    command()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("twr runs")
}

/// Starts `twr ARGS` with its output captured, to be awaited by `wait_with_output`.
pub fn spawn(args: &[&str]) -> Child {
    command()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("twr starts")
}

/// Asserts that `o`, of `twr ARGS`, succeeded, showing what it said if not; returns its
/// stdout.
pub fn succeeded(args: &[&str], o: &Output) -> String {
    success(&format!("twr {}", args.join(" ")), o)
}

/// Asserts that `o` (of twr) succeeded, showing what it said if not; returns its stdout.
pub fn assert_ok(o: &Output) -> String {
    success("twr", o)
}

fn success(what: &str, o: &Output) -> String {
    assert!(
        o.status.success(),
        "{what} failed ({:?})\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Runs `twr ARGS`, asserts that it succeeded and returns its stdout.
pub fn ok(args: &[&str]) -> String {
    succeeded(args, &twr(args))
}

/// Runs `twr ARGS` (a `-q` command), asserting that it succeeded and printed nothing,
/// on stdout or stderr.
pub fn silent(args: &[&str]) {
    let o = twr(args);
    let out = succeeded(args, &o);
    assert!(
        out.is_empty() && o.stderr.is_empty(),
        "twr {} printed on success: {out}{}",
        args.join(" "),
        stderr(&o)
    );
}

/// [`ok`] in the working folder `dir`.
pub fn ok_in(dir: &Path, args: &[&str]) -> String {
    succeeded(args, &twr_in(dir, args))
}

/// What `o` printed on stderr.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `p` as a command-line argument (the tests' temporary paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

/// The JSON file at `path`.
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path:?}: {e}"))
}

/// The numbers of the JSON array `v`.
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// `twr metrics --target TARGET --response RESPONSE EXTRA...`.
pub fn metrics(target: &Path, response: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["metrics", "--target", s(target), "--response", s(response)];
    args.extend_from_slice(extra);
    twr(&args)
}

/// `twr frf --drive DRIVE --response RESPONSE --out OUT EXTRA...`.
pub fn frf(drive: &Path, response: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "frf",
        "--drive",
        s(drive),
        "--response",
        s(response),
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    twr(&args)
}
