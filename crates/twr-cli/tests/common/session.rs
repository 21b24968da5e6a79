//! Offline sessions through the binary: `twr session init | next`, with the virtual rig
//! playing each drive file in between (`twr simulate`).

use super::{json, ok, s, succeeded, twr};
use std::path::{Path, PathBuf};
use twr_core::Signals;

/// `twr simulate --rig RIG --drive DRIVE --out OUT EXTRA...`, asserting that it
/// succeeded.
pub fn simulate_with(rig: &str, drive: &Path, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "simulate",
        "--rig",
        rig,
        "--drive",
        s(drive),
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    ok(&args);
}

/// The virtual rig `rig` (a preset or a rig file) plays `drive` into `out`.
pub fn simulate(rig: &str, drive: &Path, out: &Path) {
    simulate_with(rig, drive, out, &[]);
}

/// [`simulate`] on rig F, returning what it recorded.
pub fn simulate_f(drive: &Path, out: &Path) -> Signals {
    simulate("F", drive, out);
    twr_formats::read_signals(out, None).unwrap()
}

/// The arguments of a quiet `twr -q session next DIR --response RESPONSE`.
pub fn next<'a>(dir: &'a Path, response: &'a Path) -> [&'a str; 6] {
    ["-q", "session", "next", s(dir), "--response", s(response)]
}

/// `twr -q session init CFG DIR`, asserting that it succeeded and printed nothing.
pub fn init(cfg: &Path, dir: &Path) {
    let args = ["-q", "session", "init", s(cfg), s(dir)];
    let out = succeeded(&args, &twr(&args));
    assert!(out.is_empty(), "-q printed on success: {out}");
}

/// The file (relative to the session folder `dir`) the session awaits a response to,
/// if it awaits one.
pub fn awaiting(dir: &Path) -> Option<String> {
    json(&dir.join("offline.json"))["awaiting"]["file"]
        .as_str()
        .map(str::to_string)
}

/// The drive the session `dir` awaits a response to, as rig F plays it, into `out`.
pub fn respond_f(dir: &Path, out: &Path) -> Signals {
    let drive = awaiting(dir).expect("the session awaits a response");
    simulate_f(&dir.join(drive), out)
}

/// A new session `dir` of the configuration file `cfg`, awaiting its identification
/// response; returns that response as the virtual rig F plays it, written beside the
/// folder (`<dir>-si.csv`).
pub fn started(cfg: &Path, dir: &Path) -> PathBuf {
    init(cfg, dir);
    let name = dir.file_name().unwrap().to_string_lossy();
    let si = dir.with_file_name(format!("{name}-si.csv"));
    respond_f(dir, &si);
    si
}
