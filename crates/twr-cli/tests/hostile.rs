//! A hostile user's inputs, through the `twr` binary: malformed and nonsensical
//! configurations, targets, rig files, responses and hand-edited session state. Every
//! case asserts the exit code (DESIGN.md: 1 an error, 2 a usage error, 3 an input
//! refused on purpose), that the message names the key or value at fault, and that no
//! file was created or changed.

mod common;

use common::fixtures::{config, sine, write_record, Config};
use common::folders::{assert_none, refused, tree, try_refused};
use common::kill::wait_for;
use common::session::{next, simulate_f, started};
use common::{json, ok, s, silent, spawn, twr};
use std::path::{Path, PathBuf};
use twr_core::Signals;

/// A 10 s, 5 Hz sine target on Z at 1024 Hz in `unit`, of `n` samples.
fn sine_target(path: &Path, unit: &str, n: usize, amp: f64) {
    let z = sine(n, 1024.0, 5.0, amp, 0.0);
    write_record(path, 1024.0, &["Z"], &[unit], vec![z]);
}

/// Configuration cases: (overrides, words the message must hold).
type Case = (
    &'static [(&'static str, &'static str)],
    &'static [&'static str],
);

const CONFIG_CASES: &[Case] = &[
    (
        &[("iteration", "c1 = 0.0")],
        &["iteration.c1 = 0", "(0, 2)"],
    ),
    (
        &[("iteration", "c1 = 2.0")],
        &["iteration.c1 = 2", "(0, 2)"],
    ),
    (
        &[("iteration", "c2 = 2.5")],
        &["iteration.c2 = 2.5", "(0, 2)"],
    ),
    (&[("iteration", "c2 = -0.5")], &["iteration.c2 = -0.5"]),
    (&[("iteration", "c2 = nan")], &["iteration.c2 = NaN"]),
    (&[("iteration", "c1 = inf")], &["iteration.c1 = inf"]),
    (
        &[("iteration", "divergence_tolerance = -1.0")],
        &["iteration.divergence_tolerance = -1", "[0, inf)"],
    ),
    (
        &[("iteration", "max_updates = 0")],
        &["iteration.max_updates = 0", "at least 1"],
    ),
    (
        &[("iteration", "updates = 0")],
        &["iteration.updates = 0", "at least 1"],
    ),
    (
        &[("iteration", "divergence_updates = 0")],
        &["iteration.divergence_updates = 0"],
    ),
    (
        &[("iteration", "error_goal = 1.5")],
        &["iteration.error_goal = 1.5", "(0, 1)"],
    ),
    (
        &[("iteration", "error_goal = 0.0")],
        &["iteration.error_goal = 0"],
    ),
    (
        &[("iteration", "pad_s = [-1.0, 2.0]")],
        &["iteration.pad_s[0] = -1"],
    ),
    (
        &[("iteration", "pad_s = [1.0, 2.0, 3.0]")],
        &["iteration.pad_s", "exactly two numbers"],
    ),
    (
        &[("iteration.two_stage", "level = 0.0")],
        &["iteration.two_stage.level = 0", "(0, 1]"],
    ),
    (
        &[("iteration.two_stage", "level = 3.0")],
        &["iteration.two_stage.level = 3"],
    ),
    (&[("iteration", "colour = 1")], &["colour"]),
    (
        &[(
            "inverse",
            "regularisation = { method = \"truncated-svd\", rel_threshold = 5.0 }",
        )],
        &["inverse.regularisation.rel_threshold = 5", "(0, 1)"],
    ),
    (
        &[(
            "inverse",
            "regularisation = { method = \"truncated-svd\", rel_threshold = 0.0 }",
        )],
        &["inverse.regularisation.rel_threshold = 0"],
    ),
    (
        &[(
            "inverse",
            "regularisation = { method = \"tikhonov\", rel = -1.0 }",
        )],
        &["inverse.regularisation.rel = -1"],
    ),
    (
        &[("inverse", "regularisation = { method = \"magic\" }")],
        &["magic"],
    ),
    (
        &[("inverse", "band = [0.5, 50.0, 100.0]")],
        &["inverse.band", "exactly two numbers"],
    ),
    (
        &[("inverse", "band = [50.0, 10.0]")],
        &["inverse.band = [50, 10]", "0 < low < high <= fs/2 = 512"],
    ),
    (
        &[("inverse", "band = [1.0, 900.0]")],
        &["inverse.band = [1, 900]", "fs/2 = 512"],
    ),
    (
        &[("inverse", "rolloff = [-1.0, 2.0]")],
        &["inverse.rolloff[0] = -1"],
    ),
    (
        &[("inverse", "rolloff = [60.0, 60.0]")],
        &["inverse.rolloff (sum) = 120"],
    ),
    (
        &[("inverse", "oversample = 0")],
        &["inverse.oversample = 0", "[1, 64]"],
    ),
    (
        &[("inverse", "kernel_taper = 0.9")],
        &["inverse.kernel_taper = 0.9", "[0, 0.5]"],
    ),
    (
        &[("inverse", "coherence_gain = 1.5")],
        &["inverse.coherence_gain = 1.5", "(0, 1]"],
    ),
    (
        &[("si", "band = [0.5, 50.0, 100.0]")],
        &["si.band", "exactly two numbers"],
    ),
    (
        &[("si", "band = [0.5]")],
        &["si.band", "exactly two numbers"],
    ),
    (&[("si", "band = [100.0, 10.0]")], &["si.band = [100, 10]"]),
    (
        &[("si", "band = [0.0, 10.0]")],
        &["si.band = [0, 10]", "0 < low"],
    ),
    (
        &[("si", "band = [1.0, 600.0]")],
        &["si.band = [1, 600]", "fs/2 = 512"],
    ),
    (
        &[("si", "block = 1073741824")],
        &["si.block = 1073741824", "memory budget"],
    ),
    (
        &[("si", "averages = 1000000000")],
        &["si.averages = 1000000000", "memory budget"],
    ),
    (&[("si", "block = 15")], &["si.block = 15"]),
    (&[("si", "block = 2047")], &["si.block = 2047", "even"]),
    (
        &[("si", "block = 65536")],
        &["si.block = 65536", "at most the record"],
    ),
    (
        &[("si", "averages = 1")],
        &["si.averages = 1", "at least 2"],
    ),
    (&[("si", "level = -1.0")], &["si.level = -1", "(0, inf)"]),
    (&[("si", "taper_s = -0.5")], &["si.taper_s"]),
    (
        &[("si", "coherence_warn = 2.0")],
        &["si.coherence_warn = 2", "[0, 1]"],
    ),
    (
        &[("si", "condition_warn = 0.5")],
        &["si.condition_warn = 0.5", "[1, inf)"],
    ),
    (
        &[("si", "zero_target_level = -1.0")],
        &["si.zero_target_level = -1"],
    ),
    (
        &[("limits", "displacement = 0.0")],
        &["limits.displacement = 0", "(0, inf)"],
    ),
    (
        &[("limits", "displacement = -0.01")],
        &["limits.displacement = -0.01"],
    ),
    (&[("limits", "velocity = 0.0")], &["limits.velocity = 0"]),
    (
        &[("limits", "acceleration = -5.0")],
        &["limits.acceleration = -5"],
    ),
    (&[("limits", "action = \"explode\"")], &["explode"]),
    (&[("", "strategy = \"bogus\"")], &["bogus"]),
    (&[("", "observe = \"camera\"")], &["observe = \"camera\""]),
    (&[("", "seed = -1")], &["seed"]),
    (&[("", "colour = \"red\"")], &["colour"]),
    (&[("rig", "preset = \"Q\"")], &["Q"]),
    (
        &[("rig", "physics = \"quantum\"")],
        &["physics = \"quantum\""],
    ),
    (&[("rig", "file = \"nope.toml\"")], &["nope.toml"]),
    (&[("target", "builtin = \"square\"")], &["square"]),
    // Beside the base's builtin target: the conflict is named, not the missing file.
    (
        &[("target", "file = \"t.csv\"")],
        &["give either `builtin` or `file`, not both"],
    ),
    (
        &[
            ("space", "kind = \"pair\""),
            ("space", "weights = { Z = -1.0 }"),
        ],
        &["space.weights.Z = -1"],
    ),
    (
        &[
            ("space", "kind = \"pair\""),
            ("space", "bands = { Z = [0.5, 50.0, 80.0] }"),
        ],
        &["space.bands.Z", "exactly two numbers"],
    ),
    (
        // 8 hours of lead-in: it would write gigabytes into every drive and response.
        &[("iteration", "pad_s = [30000.0, 2.0]")],
        &["iteration.pad_s = [30000, 2]", "at most 60 s"],
    ),
    (
        &[("rig", "preset = \"F\""), ("rig", "file = \"x.toml\"")],
        &["[rig]: give either `preset` or `file`, not both"],
    ),
];

#[test]
fn refused_configurations_leave_nothing_behind() {
    let mut failures = Vec::new();
    for (k, (over, want)) in CONFIG_CASES.iter().enumerate() {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = tmp.path().join("c.toml");
        std::fs::write(&cfg, config(over)).unwrap();
        let out = tmp.path().join("out");
        let run = ["-q", "run", s(&cfg), "--out", s(&out)];
        failures.extend(try_refused(tmp.path(), &run, 1, want).err());
        // A value the ranges refuse is named with its file.
        if over.iter().any(|(_, l)| l.contains(" = nan")) {
            failures.extend(try_refused(tmp.path(), &run, 1, &["c.toml: configuration"]).err());
        }
        // The same configuration is refused by `session init` too (the numeric
        // checks are the same function; `session init` does not build the rig).
        if k % 5 == 0 && !over.iter().any(|(sec, _)| *sec == "rig") {
            let dir = tmp.path().join("sess");
            let init = ["-q", "session", "init", s(&cfg), s(&dir)];
            failures.extend(try_refused(tmp.path(), &init, 1, want).err());
        }
    }
    assert_none(&failures);
    assert!(CONFIG_CASES.len() >= 55);
}

#[test]
fn refused_targets_leave_nothing_behind() {
    // (unit, samples, amplitude, words)
    let cases: &[(&str, usize, f64, &[&str])] = &[
        ("N", 10240, 1.0, &["t.csv", "'N'", "'m'"]),
        ("furlong", 10240, 1.0, &["t.csv", "'furlong'"]),
        ("m/s^2", 10240, 1.0, &["t.csv", "'m/s^2'"]),
        ("mm", 2, 1.0, &["2 samples", "si.block = 2048"]),
        (
            "mm",
            2000,
            1.0,
            &["2000 samples", "shorter than one SI block"],
        ),
        ("mm", 10240, 0.0, &["all zero"]),
    ];
    for (unit, n, amp, want) in cases {
        let tmp = tempfile::tempdir().unwrap();
        sine_target(&tmp.path().join("t.csv"), unit, *n, *amp);
        refused_by_run_and_init(tmp.path(), "t.csv", 1, want);
    }
    // A target whose identification drive would leave the stroke (a 200 mm sine):
    // refused as a drive over its limits, before any folder exists, by run and init.
    let tmp = tempfile::tempdir().unwrap();
    sine_target(&tmp.path().join("t.csv"), "mm", 10240, 200.0);
    let want = [
        "the SI drive was not played",
        "displacement",
        "exceeds its limit",
    ];
    refused_by_run_and_init(tmp.path(), "t.csv", 3, &want);
    // A target file that does not exist.
    let tmp = tempfile::tempdir().unwrap();
    let cfg = target_file_config(tmp.path(), "missing.csv");
    refused_by_run(tmp.path(), &cfg, 1, &["missing.csv", "no such file"]);
    // A target with a non-number.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("t.csv"), "time,Z [mm]\n0,1\n0.001,abc\n").unwrap();
    let cfg = target_file_config(tmp.path(), "t.csv");
    refused_by_run(tmp.path(), &cfg, 1, &["t.csv", "abc"]);
    // ... naming the file once (it used to read "t.csv: t.csv: line 3, ...").
    let o = twr(&["-q", "run", s(&cfg), "--out", s(&tmp.path().join("out"))]);
    let err = common::stderr(&o);
    assert_eq!(err.matches("t.csv").count(), 1, "{err}");
}

/// `dir/c.toml`: the test configuration with the target file `file` instead of the
/// built-in sine.
fn target_file_config(dir: &Path, file: &str) -> PathBuf {
    let cfg = dir.join("c.toml");
    Config::base().target_file(file).write(&cfg);
    cfg
}

/// `twr run CFG --out dir/out` is refused with exit `code`, naming `want`, and leaves
/// `dir` as it was.
fn refused_by_run(dir: &Path, cfg: &Path, code: i32, want: &[&str]) {
    let out = dir.join("out");
    refused(dir, &["-q", "run", s(cfg), "--out", s(&out)], code, want);
}

/// [`refused_by_run`] and `twr session init` alike, for the target file `file` in `dir`.
fn refused_by_run_and_init(dir: &Path, file: &str, code: i32, want: &[&str]) {
    let cfg = target_file_config(dir, file);
    refused_by_run(dir, &cfg, code, want);
    let sess = dir.join("sess");
    refused(
        dir,
        &["-q", "session", "init", s(&cfg), s(&sess)],
        code,
        want,
    );
}

#[test]
fn usage_errors_exit_2_and_quiet_success_prints_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    refused(tmp.path(), &["frobnicate"], 2, &["frobnicate"]);
    refused(
        tmp.path(),
        &["run", "--stop-after", "x"],
        2,
        &["--stop-after"],
    );
    refused(tmp.path(), &["session", "next"], 2, &["--response"]);
    refused(tmp.path(), &["run"], 1, &["configuration file"]);
    // A play number whose noise streams would wrap around onto another play's.
    refused(
        tmp.path(),
        &[
            "simulate",
            "--drive",
            "d.csv",
            "--out",
            "r.csv",
            "--play",
            "18446744073709551615",
        ],
        2,
        &["--play", "0..=1152921504606846976"],
    );
    // More threads than any machine runs (the OS would give out first).
    refused(
        tmp.path(),
        &["--threads", "20000", "run"],
        2,
        &["20000", "1..=1024"],
    );
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, config(&[])).unwrap();
    let out = tmp.path().join("out");
    silent(&["-q", "run", s(&cfg), "--out", s(&out)]);
    // A second run into the same folder is refused (3) and changes nothing.
    refused(
        tmp.path(),
        &["-q", "run", s(&cfg), "--out", s(&out)],
        3,
        &["already holds files", "--force"],
    );
    // A configuration (or --out, --force) beside --resume would be ignored: refused.
    for extra in [&[s(&cfg)][..], &["--out", s(&out)], &["--force"]] {
        let mut args = vec!["-q", "run", "--resume", s(&out)];
        args.extend_from_slice(extra);
        refused(tmp.path(), &args, 2, &["cannot be used with"]);
    }
    // Resuming a folder that is not a session.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    refused(
        tmp.path(),
        &["-q", "run", "--resume", s(&empty)],
        1,
        &["not a session folder"],
    );
}

/// An offline session (CSV or RPC drive files) awaiting its identification response,
/// and that response as the virtual rig F plays it.
fn offline_session(tmp: &Path, format: &str) -> (PathBuf, Signals) {
    let cfg = tmp.join("off.toml");
    let drive_format = format!("drive_format = \"{format}\"");
    Config::base().set("files", &drive_format).write(&cfg);
    let dir = tmp.join("sess");
    let resp = started(&cfg, &dir);
    let good = twr_formats::read_signals(&resp, None).unwrap();
    std::fs::remove_file(&resp).unwrap();
    (dir, good)
}

/// `good` with `edit` applied to its data and units.
fn edited(good: &Signals, edit: impl Fn(&mut Vec<Vec<f64>>, &mut Vec<String>)) -> Signals {
    let mut data = good.data().to_vec();
    let mut units = good.units().to_vec();
    edit(&mut data, &mut units);
    Signals::new(good.fs(), good.names().to_vec(), units, data).unwrap()
}

/// The genuine response `good` made wrong in each way a recorder or a user can make it,
/// by name, with the words its refusal must hold.
fn wrong_responses(good: &Signals) -> Vec<(&'static str, Signals, Vec<String>)> {
    let n = good.len();
    let a2 = good.index_of("a2").unwrap();
    let with = |fs: f64, data: Vec<Vec<f64>>| {
        Signals::new(fs, good.names().to_vec(), good.units().to_vec(), data).unwrap()
    };
    let words = |w: &[&str]| w.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        (
            "zero",
            edited(good, |d, _| d.iter_mut().for_each(|c| c.fill(0.0))),
            words(&["dead channel", "'a1'"]),
        ),
        (
            "a2_zero",
            edited(good, |d, _| d[a2].fill(0.0)),
            words(&["dead channel", "'a2'"]),
        ),
        (
            "a2_const",
            edited(good, |d, _| d[a2].fill(0.003)),
            words(&["dead channel", "'a2'", "3e-3"]),
        ),
        (
            "furlong",
            edited(good, |_, u| u[a2] = "furlong".into()),
            words(&["'a2'", "'furlong'"]),
        ),
        (
            "newton",
            edited(good, |_, u| u[a2] = "N".into()),
            words(&["'a2'", "'N'"]),
        ),
        (
            "clipped",
            edited(good, |d, _| {
                let peak = d[a2].iter().fold(0.0f64, |m, v| m.max(v.abs())) * 1.5;
                d[a2][2000..2008].fill(peak);
            }),
            words(&["clipped", "'a2'", "8 consecutive samples"]),
        ),
        (
            "short",
            with(
                good.fs(),
                good.data().iter().map(|c| c[..n - 10].to_vec()).collect(),
            ),
            vec![format!("{} samples", n - 10), "has".into()],
        ),
        (
            "rate",
            with(good.fs() / 2.0, good.data().to_vec()),
            words(&["sample rate 512 Hz", "1024 Hz"]),
        ),
        (
            "no_a2",
            good.select(&["a1"]).unwrap(),
            words(&["no channel 'a2'"]),
        ),
    ]
}

/// Files in `tmp` that are no response to the session `dir` (which awaits the response
/// `good` to its CSV drive), with the words the refusal of each must hold.
fn not_responses(
    tmp: &Path,
    dir: &Path,
    good: &Signals,
) -> Vec<(PathBuf, &'static [&'static str])> {
    // A non-finite sample (the CSV text "NaN" in channel a2 at sample 100).
    let nan = tmp.join("nan.csv");
    twr_formats::write_signals(&nan, good).unwrap();
    let text = std::fs::read_to_string(&nan).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let row = &mut lines[101];
    let cut = row.rfind(',').unwrap();
    row.truncate(cut + 1);
    row.push_str("NaN");
    std::fs::write(&nan, lines.join("\n") + "\n").unwrap();
    let mut cases: Vec<(PathBuf, &'static [&'static str])> = vec![(nan, &["nan.csv", "NaN"])];
    // Files that are not responses at all.
    let raw: &[(&str, &[u8], &'static [&'static str])] = &[
        ("empty.csv", b"", &["empty.csv", "refused"]),
        (
            "garbage.csv",
            b"\x00\x01\x02 not a csv\n\xff",
            &["garbage.csv", "refused"],
        ),
        ("words.csv", b"time,a1,a2\n0,x,y\n", &["words.csv", "'x'"]),
        ("notes.txt", b"a1,a2\n1,2\n", &["notes.txt", "txt"]),
        (
            "junk.rsp",
            b"FORMAT  BINARY  junk",
            &["junk.rsp", "refused"],
        ),
    ];
    for (name, bytes, want) in raw {
        let f = tmp.join(name);
        std::fs::write(&f, bytes).unwrap();
        cases.push((f, want));
    }
    // A missing file, and the drive file given as its own response.
    cases.push((tmp.join("missing.csv"), &["missing.csv", "cannot read"]));
    let copy = tmp.join("drive_copy.csv");
    std::fs::copy(dir.join("si/drive.csv"), &copy).unwrap();
    cases.push((copy, &["exactly the drive", "'a1'"]));
    cases
}

#[test]
fn refused_responses_leave_the_session_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, good) = offline_session(tmp.path(), "csv");
    let mut failures = Vec::new();
    for (name, sig, want) in wrong_responses(&good) {
        let f = tmp.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&f, &sig).unwrap();
        let want: Vec<&str> = want.iter().map(String::as_str).collect();
        failures.extend(try_refused(&dir, &next(&dir, &f), 3, &want).err());
    }
    for (f, want) in not_responses(tmp.path(), &dir, &good) {
        failures.extend(try_refused(&dir, &next(&dir, &f), 3, want).err());
    }
    assert_none(&failures);
    // The good response is accepted; given again it does not answer the next drive.
    let f = tmp.path().join("good.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let out = ok(&next(&dir, &f));
    assert!(out.is_empty(), "-q printed on success: {out}");
    refused(
        &dir,
        &next(&dir, &f),
        3,
        &["refused", "update_001/drive.csv"],
    );
}

#[test]
fn an_rpc_drive_given_as_its_response_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _) = offline_session(tmp.path(), "drv");
    let copy = tmp.path().join("played.rsp");
    std::fs::copy(dir.join("si/drive.drv"), &copy).unwrap();
    refused(
        &dir,
        &next(&dir, &copy),
        3,
        &["TIME_TYPE = DRIVE", "played.rsp"],
    );
    // A drive file edited after twr wrote it.
    let good = tmp.path().join("good.csv");
    simulate_f(&dir.join("si/drive.drv"), &good);
    let mut bytes = std::fs::read(dir.join("si/drive.drv")).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(dir.join("si/drive.drv"), &bytes).unwrap();
    refused(
        &dir,
        &next(&dir, &good),
        3,
        &["si/drive.drv", "was changed"],
    );
}

/// What a refusal of a hand-edited session file says.
const CHANGED: &str = "was changed since twr wrote it";

/// A hand edit of a file of a session: the file's new bytes from its old ones, or none
/// (removed).
type Edit = fn(&[u8]) -> Option<Vec<u8>>;

/// `text` with `from` replaced by `to` once, asserting that it holds `from`.
fn replaced(text: &[u8], from: &str, to: &str) -> Vec<u8> {
    let text = String::from_utf8(text.to_vec()).unwrap();
    assert!(text.contains(from), "'{from}' not in: {text}");
    text.replacen(from, to, 1).into_bytes()
}

/// `frf.json` with every H zero.
fn zero_frf(frf: &[u8]) -> Vec<u8> {
    let mut v: serde_json::Value = serde_json::from_slice(frf).unwrap();
    for part in ["h_re", "h_im"] {
        for o in v[part].as_array_mut().unwrap() {
            for i in o.as_array_mut().unwrap() {
                for h in i.as_array_mut().unwrap() {
                    *h = serde_json::json!(0.0);
                }
            }
        }
    }
    serde_json::to_vec(&v).unwrap()
}

/// A hand edit of a session's file, and how `session next` refuses it: the file, the
/// edit, the exit code and words of `session next`, and the words of `session status`
/// where it refuses too (exit 3).
type EditCase = (
    &'static str,
    Edit,
    i32,
    Vec<&'static str>,
    Option<Vec<&'static str>>,
);

/// Hand edits of the files of an offline session awaiting the response to update 1.
fn session_edits() -> Vec<EditCase> {
    fn case(
        file: &'static str,
        edit: Edit,
        code: i32,
        next: Vec<&'static str>,
        status: Option<Vec<&'static str>>,
    ) -> EditCase {
        (file, edit, code, next, status)
    }
    let restore = |file: &'static str, why: &'static str| vec![file, why, "restore the file"];
    let mut cases = vec![
        // update_001/state.json claiming to be update 5: the index names it, for
        // `next` and for `status`.
        case(
            "update_001/state.json",
            |b| Some(replaced(b, "\"update\": 1", "\"update\": 5")),
            3,
            restore("update_001/state.json", CHANGED),
            Some(restore("update_001/state.json", CHANGED)),
        ),
        // The drive awaiting its response, one byte changed.
        case(
            "update_001/drive.csv",
            |b| {
                let mut e = b.to_vec();
                let k = e.len() - 2;
                e[k] = if e[k] == b'1' { b'2' } else { b'1' };
                Some(e)
            },
            3,
            restore("update_001/drive.csv", CHANGED),
            Some(restore("update_001/drive.csv", CHANGED)),
        ),
    ];
    // A file of the session removed.
    for rel in ["update_001/drive_dofs.csv", "si/response.csv", "space.json"] {
        let want = restore(rel, "missing");
        cases.push(case(rel, |_| None, 3, want.clone(), Some(want)));
    }
    cases.extend([
        // A file of the same length with other bytes (not only appended or cut).
        case(
            "si/recorded.csv",
            |b| Some(b.iter().rev().copied().collect()),
            3,
            vec!["si/recorded.csv", CHANGED],
            None,
        ),
        // frf.json with every H zero.
        case(
            "frf.json",
            |b| Some(zero_frf(b)),
            3,
            restore("frf.json", CHANGED),
            Some(vec!["frf.json", CHANGED]),
        ),
        // offline.json edited into other valid JSON: its seal no longer matches.
        case(
            "offline.json",
            |b| {
                let to = "\"strategy\": \"two-stage\"";
                Some(replaced(b, "\"strategy\": \"modal\"", to))
            },
            3,
            restore("offline.json", CHANGED),
            Some(restore("offline.json", CHANGED)),
        ),
        // offline.json that is not JSON; no offline.json at all.
        case(
            "offline.json",
            |_| Some(b"garbage".to_vec()),
            1,
            vec!["offline.json"],
            None,
        ),
        case(
            "offline.json",
            |_| None,
            1,
            vec!["not an offline session folder", "twr session init"],
            None,
        ),
        // target.csv removed.
        case(
            "target.csv",
            |_| None,
            3,
            restore("target.csv", "missing"),
            None,
        ),
    ]);
    cases
}

/// Applies `edit` to `path`, runs `check`, then puts the file back as it was, with its
/// modification time (a drive put back newer than its response would be refused).
fn while_edited(path: &Path, edit: Edit, check: impl FnOnce()) {
    let keep = std::fs::read(path).unwrap();
    let written = std::fs::metadata(path).unwrap().modified().unwrap();
    match edit(&keep) {
        Some(bytes) => std::fs::write(path, bytes).unwrap(),
        None => std::fs::remove_file(path).unwrap(),
    }
    check();
    std::fs::write(path, &keep).unwrap();
    let f = std::fs::File::options().write(true).open(path).unwrap();
    f.set_modified(written).unwrap();
}

/// An offline session past its identification, and the response to its update 1 (the
/// virtual rig F's).
fn session_and_update_1(tmp: &Path) -> (PathBuf, PathBuf) {
    let (dir, good) = offline_session(tmp, "csv");
    let si = tmp.join("si.csv");
    twr_formats::write_signals(&si, &good).unwrap();
    ok(&next(&dir, &si));
    let r1 = tmp.join("r1.csv");
    simulate_f(&dir.join("update_001/drive.csv"), &r1);
    (dir, r1)
}

#[test]
fn edited_session_state_is_refused_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, r1) = session_and_update_1(tmp.path());
    let step = next(&dir, &r1);
    let status = ["session", "status", s(&dir)];
    let mut failures = Vec::new();
    for (file, edit, code, want, status_want) in session_edits() {
        while_edited(&dir.join(file), edit, || {
            let on = |e: String| format!("{file} edited: {e}");
            failures.extend(try_refused(&dir, &step, code, &want).map_err(on).err());
            if let Some(want) = &status_want {
                failures.extend(try_refused(&dir, &status, 3, want).map_err(on).err());
            }
        });
    }
    // A junk commit list of an interrupted step.
    std::fs::create_dir(dir.join(".step")).unwrap();
    std::fs::write(dir.join(".step/COMMIT"), "{ not json").unwrap();
    let want = ["COMMIT", "delete the folder", ".step"];
    failures.extend(try_refused(&dir, &step, 3, &want).err());
    std::fs::remove_dir_all(dir.join(".step")).unwrap();
    assert_none(&failures);
    // Restored, the session is whole again.
    ok(&status);
    refuses_a_config_change_unless_accepted(tmp.path(), &dir, &step);
}

/// config.toml of the session `dir` (awaiting the response of `step`) edited
/// mid-session: refused with the key named; accepted on request (and recorded), but
/// still held to the ranges; the accepted text is the configuration from then on.
fn refuses_a_config_change_unless_accepted(tmp: &Path, dir: &Path, step: &[&str]) {
    let cp = dir.join("config.toml");
    let text = std::fs::read_to_string(&cp).unwrap();
    assert!(text.contains("c2 = 0.8"), "{text}");
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 2.5")).unwrap();
    refused(
        dir,
        step,
        3,
        &[
            "config.toml",
            "iteration.c2 = 2.5 (was 0.8)",
            "--accept-config-change",
        ],
    );
    let mut accept = step.to_vec();
    accept.push("--accept-config-change");
    refused(dir, &accept, 1, &["iteration.c2 = 2.5", "(0, 2)"]);
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 0.5")).unwrap();
    refused(dir, step, 3, &["iteration.c2 = 0.5 (was 0.8)"]);
    let st = twr(&["session", "status", s(dir)]);
    assert!(String::from_utf8_lossy(&st.stdout).contains("config.toml was changed"));
    ok(&accept);
    assert!(dir.join("update_002/drive.csv").is_file());
    let state = std::fs::read_to_string(dir.join("offline.json")).unwrap();
    assert!(
        state.contains("before update 1: iteration.c2 = 0.5 (was 0.8)"),
        "{state}"
    );
    // The accepted text is the session's configuration from now on.
    let r2 = tmp.join("r2.csv");
    simulate_f(&dir.join("update_002/drive.csv"), &r2);
    ok(&next(dir, &r2));
}

#[test]
fn edited_run_state_is_refused_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, config(&[])).unwrap();
    let out = tmp.path().join("out");
    ok(&["-q", "run", s(&cfg), "--out", s(&out), "--stop-after", "1"]);
    let resume = ["-q", "run", "--resume", s(&out)];
    // Every file the run wrote once is in its sealed index: an edited state, a
    // response with one byte changed, a drive removed, the index edited to match.
    let before = tree(&out);
    let edit: Edit = |b| Some(replaced(b, "\"update\": 1", "\"update\": 5"));
    while_edited(&out.join("update_001/state.json"), edit, || {
        let want = ["update_001/state.json", CHANGED];
        refused(tmp.path(), &resume, 3, &want);
    });
    let rp = out.join("update_001/response.csv");
    let resp = std::fs::read(&rp).unwrap();
    let mut one = resp.clone();
    let k = one.len() - 3;
    one[k] = if one[k] == b'1' { b'2' } else { b'1' };
    std::fs::write(&rp, &one).unwrap();
    refused(
        tmp.path(),
        &resume,
        3,
        &["update_001/response.csv", CHANGED, "restore"],
    );
    let ip = out.join("index.json");
    let index = std::fs::read_to_string(&ip).unwrap();
    let sum = |b: &[u8]| twr_session::integrity::checksum(b);
    std::fs::write(&ip, index.replace(&sum(&resp), &sum(&one))).unwrap();
    refused(tmp.path(), &resume, 3, &["index.json", "its seal"]);
    std::fs::write(&ip, &index).unwrap();
    std::fs::write(&rp, &resp).unwrap();
    while_edited(
        &out.join("si/drive.csv"),
        |_| None,
        || {
            refused(tmp.path(), &resume, 3, &["si/drive.csv", "missing"]);
        },
    );
    // Refused, nothing changed; restored, the folder is as the run left it.
    assert_eq!(tree(&out), before);
    // config.toml edited since the run started: refused naming the key (as offline
    // sessions do); accepted on request, but still held to the ranges.
    let cp = out.join("config.toml");
    let text = std::fs::read_to_string(&cp).unwrap();
    let accept = ["-q", "run", "--resume", s(&out), "--accept-config-change"];
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 2.5")).unwrap();
    refused(
        tmp.path(),
        &resume,
        3,
        &[
            "config.toml",
            "iteration.c2 = 2.5 (was 0.8)",
            "--accept-config-change",
        ],
    );
    refused(
        tmp.path(),
        &accept,
        1,
        &["config.toml", "iteration.c2 = 2.5", "(0, 2)"],
    );
    std::fs::write(&cp, text.replace("seed = 3", "seed = 4")).unwrap();
    refused(tmp.path(), &resume, 3, &["seed = 4 (was 3)"]);
    // Restored, the resume is accepted without a word.
    std::fs::write(&cp, &text).unwrap();
    let record = std::fs::read_to_string(out.join("session.json")).unwrap();
    ok(&["-q", "run", "--resume", s(&out), "--stop-after", "2"]);
    assert!(out.join("update_002/metrics.json").is_file());
    assert_eq!(
        std::fs::read_to_string(out.join("session.json")).unwrap(),
        record
    );
    // A change accepted is recorded, and the configuration from then on.
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 0.5")).unwrap();
    ok(&accept);
    let record = std::fs::read_to_string(out.join("session.json")).unwrap();
    assert!(
        record.contains("on resume after update 2: iteration.c2 = 0.5 (was 0.8)"),
        "{record}"
    );
    ok(&resume);
}

#[test]
fn simulate_refuses_unknown_units_unstable_rigs_and_bad_rig_files() {
    let tmp = tempfile::tempdir().unwrap();
    let fs = 1024.0;
    let x = sine(2048, fs, 3.0, 1e-3, 0.0);
    let drive = |unit: &str, name: &str| {
        let p = tmp.path().join(name);
        write_record(
            &p,
            fs,
            &["a1", "a2"],
            &[unit, unit],
            vec![x.clone(), x.clone()],
        );
        p
    };
    let furlong = drive("furlong", "furlong.csv");
    let newton = drive("N", "newton.csv");
    let metres = drive("m", "m.csv");
    let out = tmp.path().join("resp.csv");
    let sim = |rig: &str, d: &Path| -> Vec<String> {
        ["simulate", "--rig", rig, "--drive", s(d), "--out", s(&out)]
            .iter()
            .map(|a| a.to_string())
            .collect()
    };
    let call = |v: &[String], code: i32, want: &[&str]| {
        let a: Vec<&str> = v.iter().map(String::as_str).collect();
        refused(tmp.path(), &a, code, want);
    };
    call(&sim("F", &furlong), 1, &["'a1'", "'furlong'", "takes 'm'"]);
    call(&sim("F", &newton), 1, &["'a1'", "'N'"]);
    let unstable = tmp.path().join("unstable.toml");
    std::fs::write(&unstable, "preset = \"F\"\n[pid_z]\nkp = -1000.0\n").unwrap();
    call(
        &sim(s(&unstable), &metres),
        1,
        &["UNSTABLE", "--allow-unstable"],
    );
    let unknown = tmp.path().join("unknown.toml");
    std::fs::write(&unknown, "preset = \"F\"\nwobble = 3\n").unwrap();
    call(&sim(s(&unknown), &metres), 1, &["wobble"]);
    call(&sim("Q", &metres), 1, &["'Q'", "preset"]);
    call(&sim("F", &tmp.path().join("none.csv")), 1, &["none.csv"]);
    // The unstable rig plays with the override, and the stable one without.
    simulate_f(&metres, &out);
}

/// A 20 s target with road profiles on Z and, half as large and independent, on P:
/// the two actuators move differently, so swapped channels are not the same response.
fn road_target(path: &Path, seed: u64) {
    let road = |seed| {
        twr_engine::targets::road(1024.0, 20.0, seed)
            .channel(0)
            .to_vec()
    };
    let p: Vec<f64> = road(seed + 1).iter().map(|v| 0.5 * v).collect();
    write_record(path, 1024.0, &["Z", "P"], &["m", "m"], vec![road(seed), p]);
}

/// An offline CSV session on the road target of `seed` (in `tmp/NAME`), past its
/// identification: awaiting the response to update 1.
fn session_at_update_1(tmp: &Path, name: &str, seed: u64) -> PathBuf {
    let target = tmp.join(format!("{name}-target.csv"));
    road_target(&target, seed);
    let cfg = tmp.join(format!("{name}.toml"));
    Config::base()
        .target_file(s(&target))
        .set("files", "drive_format = \"csv\"")
        .write(&cfg);
    let dir = tmp.join(name);
    let si = started(&cfg, &dir);
    ok(&next(&dir, &si));
    dir
}

#[test]
fn responses_the_frf_does_not_predict_are_refused_naming_the_channel() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = session_at_update_1(tmp.path(), "sess", 5);
    let good = simulate_f(
        &dir.join("update_001/drive.csv"),
        &tmp.path().join("r1.csv"),
    );
    std::fs::remove_file(tmp.path().join("r1.csv")).unwrap();
    // The response to update 1 of a session on another target (the same length).
    let other = session_at_update_1(tmp.path(), "other", 9);
    let foreign = simulate_f(
        &other.join("update_001/drive.csv"),
        &tmp.path().join("foreign.csv"),
    );
    let (a1, a2) = (good.index_of("a1").unwrap(), good.index_of("a2").unwrap());
    let shift = (0.25 * good.fs()) as usize;
    let cases: Vec<(&str, Signals)> = vec![
        ("swapped", edited(&good, |d, _| d.swap(a1, a2))),
        (
            "reversed",
            edited(&good, |d, _| d.iter_mut().for_each(|c| c.reverse())),
        ),
        (
            "shifted",
            edited(&good, |d, _| {
                d.iter_mut().for_each(|c| c.rotate_right(shift))
            }),
        ),
        ("foreign", foreign),
    ];
    let mut failures = Vec::new();
    let want = [
        "channel 'a",
        "correlates",
        "update_001/drive.csv",
        "record the response to",
    ];
    for (name, sig) in &cases {
        let f = tmp.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&f, sig).unwrap();
        failures.extend(try_refused(&dir, &next(&dir, &f), 3, &want).err());
    }
    // The right shape at the wrong scale: a response in mm under its `[m]` header, or
    // one channel divided by g. Both correlate 1.0 with the prediction.
    let scaled: Vec<(&str, Signals, &str)> = vec![
        (
            "mm-as-m",
            edited(&good, |d, _| {
                d.iter_mut().flatten().for_each(|v| *v *= 1000.0)
            }),
            "is 998.",
        ),
        (
            "a2-in-g",
            edited(&good, |d, _| d[a2].iter_mut().for_each(|v| *v /= 9.81)),
            "channel 'a2' is 0.10",
        ),
    ];
    for (name, sig, says) in &scaled {
        let f = tmp.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&f, sig).unwrap();
        let want = [*says, "the identified FRF predicts", "0.333-3x", "unit"];
        failures.extend(try_refused(&dir, &next(&dir, &f), 3, &want).err());
    }
    assert_none(&failures);
    // Swapping the channels is refused on a2, whose prediction a1 does not match.
    let f = tmp.path().join("swapped.csv");
    let err = common::stderr(&twr(&next(&dir, &f)));
    assert!(err.contains("correlates 0.6"), "{err}");
    // The genuine response is accepted, and the values it reached are shown.
    let f = tmp.path().join("good.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let out = ok(&["session", "next", s(&dir), "--response", s(&f)]);
    assert!(
        out.contains("correlation with the FRF's prediction (at least 0.85): a1 0.99"),
        "{out}"
    );
    assert!(dir.join("update_002/drive.csv").is_file());
}

/// `twr --help` opens with what twr is (the doc comment of the command line; a constant
/// placed between the two once took it over and the help lost its description).
#[test]
fn help_says_what_twr_is() {
    let o = twr(&["--help"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.starts_with("Time Waveform Replication (drive-file iteration)"),
        "{out}"
    );
}

/// Ctrl-C during `twr run` stops after the update being played: exit 130, a message
/// naming the way on, a resumable folder that `--resume` continues.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_run_resumably_after_the_current_update() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, config(&[("iteration", "updates = 60")])).unwrap();
    let out = tmp.path().join("out");
    let mut child = spawn(&["-q", "run", s(&cfg), "--out", s(&out)]);
    // Once update 2 is on disk, the run is iterating.
    wait_for(&out.join("update_002").join("metrics.json"), &mut child);
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted (Ctrl-C) after update") && err.contains("--resume"),
        "{err}"
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["status"], "running");
    let stopped_at = summary["updates"].as_u64().unwrap();
    assert!((2..60).contains(&stopped_at), "{stopped_at}");
    // The resume goes on from there (one more update, to keep the test short).
    let next = (stopped_at + 1).to_string();
    ok(&["-q", "run", "--resume", s(&out), "--stop-after", &next]);
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["updates"].as_u64().unwrap(), stopped_at + 1);
}

/// A rig file edited between `twr run --stop-after` and `--resume` is a configuration
/// change: refused (exit 3, naming the file and the key), or accepted and recorded.
#[test]
fn an_edited_rig_file_is_refused_on_resume_unless_accepted() {
    let tmp = tempfile::tempdir().unwrap();
    let rig = tmp.path().join("rig.toml");
    std::fs::write(&rig, "preset = \"C\"\n").unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, config(&[("rig", "file = \"rig.toml\"")])).unwrap();
    let out = tmp.path().join("out");
    ok(&["-q", "run", s(&cfg), "--out", s(&out), "--stop-after", "1"]);
    std::fs::write(&rig, "preset = \"D\"\n").unwrap();
    refused(
        &out,
        &["-q", "run", "--resume", s(&out)],
        3,
        &[
            "rig.toml, changed: preset = \"D\" (was \"C\")",
            "--accept-config-change",
        ],
    );
    ok(&["-q", "run", "--resume", s(&out), "--accept-config-change"]);
    let record = std::fs::read_to_string(out.join("session.json")).unwrap();
    assert!(record.contains("the rig file it names"), "{record}");
}

/// `--out` the folder of the run's own config.toml (or target.csv), even with
/// `--force`: refused, the user's files untouched (the session would write its own
/// files of these names there).
#[test]
fn a_session_never_overwrites_its_own_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("config.toml");
    std::fs::write(&cfg, config(&[])).unwrap();
    refused(
        tmp.path(),
        &["-q", "run", s(&cfg), "--out", s(tmp.path()), "--force"],
        3,
        &["would write its own config.toml over this run's input"],
    );
    let other = tempfile::tempdir().unwrap();
    sine_target(&other.path().join("target.csv"), "mm", 10240, 1.0);
    let cfg = target_file_config(other.path(), "target.csv");
    refused(
        other.path(),
        &["-q", "run", s(&cfg), "--out", s(other.path()), "--force"],
        3,
        &["would write its own target.csv over this run's input"],
    );
}
