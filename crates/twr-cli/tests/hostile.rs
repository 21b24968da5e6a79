//! A hostile user's inputs, through the `twr` binary: malformed and nonsensical
//! configurations, targets, rig files, responses and hand-edited session state. Every
//! case asserts the exit code (DESIGN.md: 1 an error, 2 a usage error, 3 an input
//! refused on purpose), that the message names the key or value at fault, and that no
//! file was created or changed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use twr_core::Signals;

fn twr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .expect("twr runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` (hidden ones included) with its bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(d: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.insert(p.clone(), Vec::new());
                walk(&p, out);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

/// Runs `args` in a state where `watch` holds `before`; asserts the exit code, that
/// stderr names every one of `want`, and that `watch` is unchanged.
fn refused(watch: &Path, args: &[&str], code: i32, want: &[&str]) {
    if let Err(e) = try_refused(watch, args, code, want) {
        panic!("{e}");
    }
}

/// [`refused`], returning the failure instead of panicking (to report every case).
fn try_refused(watch: &Path, args: &[&str], code: i32, want: &[&str]) -> Result<(), String> {
    let before = tree(watch);
    let o = twr(args);
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.code() != Some(code) {
        return Err(format!(
            "twr {}: expected exit {code}, got {:?}; stderr: {err}",
            args.join(" "),
            o.status.code()
        ));
    }
    for w in want {
        if !err.contains(w) {
            return Err(format!("twr {}: expected '{w}' in: {err}", args.join(" ")));
        }
    }
    let after = tree(watch);
    let created: Vec<&PathBuf> = after.keys().filter(|k| !before.contains_key(*k)).collect();
    let changed: Vec<&PathBuf> = before
        .iter()
        .filter(|(k, v)| after.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    if !(created.is_empty() && changed.is_empty()) {
        return Err(format!(
            "twr {}: created {created:?}, changed or removed {changed:?}",
            args.join(" ")
        ));
    }
    Ok(())
}

/// The base configuration's sections, with `overrides` (section, `key = value` line)
/// replacing a line of the same key or added. Section "" is the top level.
fn config(overrides: &[(&str, &str)]) -> String {
    let mut sections: Vec<(String, Vec<String>)> = vec![
        (
            "".into(),
            vec!["strategy = \"modal\"".into(), "seed = 3".into()],
        ),
        ("target".into(), vec!["builtin = \"sine\"".into()]),
        ("si".into(), vec!["averages = 12".into()]),
        ("iteration".into(), vec!["updates = 2".into()]),
    ];
    for (sec, line) in overrides {
        let key = line.split('=').next().unwrap().trim().to_string();
        let i = match sections.iter().position(|(n, _)| n == sec) {
            Some(i) => i,
            None => {
                sections.push((sec.to_string(), Vec::new()));
                sections.len() - 1
            }
        };
        let lines = &mut sections[i].1;
        lines.retain(|l| l.split('=').next().unwrap().trim() != key);
        lines.push(line.to_string());
    }
    let mut text = String::new();
    for (name, lines) in sections {
        if !name.is_empty() {
            text.push_str(&format!("[{name}]\n"));
        }
        for l in lines {
            text.push_str(&l);
            text.push('\n');
        }
    }
    text
}

/// A 10 s, 5 Hz sine target on Z at 1024 Hz in `unit`, of `n` samples.
fn sine_target(path: &Path, unit: &str, n: usize, amp: f64) {
    let fs = 1024.0;
    let z: Vec<f64> = (0..n)
        .map(|i| amp * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / fs).sin())
        .collect();
    let t = Signals::new(fs, vec!["Z".into()], vec![unit.into()], vec![z]).unwrap();
    twr_formats::write_signals(path, &t).unwrap();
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
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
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
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("t.csv").count(), 1, "{err}");
}

/// `dir/c.toml`: the test configuration with the target file `file` instead of the
/// built-in sine.
fn target_file_config(dir: &Path, file: &str) -> PathBuf {
    let cfg = dir.join("c.toml");
    let target = format!("file = \"{file}\"");
    std::fs::write(
        &cfg,
        config(&[("target", target.as_str())]).replace("builtin = \"sine\"\n", ""),
    )
    .unwrap();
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
    let o = twr(&["-q", "run", s(&cfg), "--out", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        o.stdout.is_empty() && o.stderr.is_empty(),
        "-q printed: {}",
        String::from_utf8_lossy(&o.stdout)
    );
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
    std::fs::write(
        &cfg,
        format!("{}[files]\ndrive_format = \"{format}\"\n", config(&[])),
    )
    .unwrap();
    let dir = tmp.join("sess");
    let o = twr(&["-q", "session", "init", s(&cfg), s(&dir)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty(), "-q printed on success");
    let resp = tmp.join("good.csv");
    let drive = if format == "csv" {
        "si/drive.csv"
    } else {
        "si/drive.drv"
    };
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&dir.join(drive)),
        "--out",
        s(&resp),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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

#[test]
fn refused_responses_leave_the_session_unchanged() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, good) = offline_session(tmp.path(), "csv");
    let n = good.len();
    let a2 = good.index_of("a2").unwrap();
    let cases: Vec<(&str, Signals, Vec<&str>)> = vec![
        (
            "zero",
            edited(&good, |d, _| d.iter_mut().for_each(|c| c.fill(0.0))),
            vec!["dead channel", "'a1'"],
        ),
        (
            "a2_zero",
            edited(&good, |d, _| d[a2].fill(0.0)),
            vec!["dead channel", "'a2'"],
        ),
        (
            "a2_const",
            edited(&good, |d, _| d[a2].fill(0.003)),
            vec!["dead channel", "'a2'", "3e-3"],
        ),
        (
            "furlong",
            edited(&good, |_, u| u[a2] = "furlong".into()),
            vec!["'a2'", "'furlong'"],
        ),
        (
            "newton",
            edited(&good, |_, u| u[a2] = "N".into()),
            vec!["'a2'", "'N'"],
        ),
        (
            "clipped",
            edited(&good, |d, _| {
                let peak = d[a2].iter().fold(0.0f64, |m, v| m.max(v.abs())) * 1.5;
                d[a2][2000..2008].fill(peak);
            }),
            vec!["clipped", "'a2'", "8 consecutive samples"],
        ),
        (
            "short",
            Signals::new(
                good.fs(),
                good.names().to_vec(),
                good.units().to_vec(),
                good.data().iter().map(|c| c[..n - 10].to_vec()).collect(),
            )
            .unwrap(),
            vec![
                &*Box::leak(format!("{} samples", n - 10).into_boxed_str()),
                "has",
            ],
        ),
        (
            "rate",
            Signals::new(
                good.fs() / 2.0,
                good.names().to_vec(),
                good.units().to_vec(),
                good.data().to_vec(),
            )
            .unwrap(),
            vec!["sample rate 512 Hz", "1024 Hz"],
        ),
        (
            "no_a2",
            good.select(&["a1"]).unwrap(),
            vec!["no channel 'a2'"],
        ),
    ];
    let mut failures = Vec::new();
    for (name, sig, want) in &cases {
        let f = tmp.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&f, sig).unwrap();
        let args = ["-q", "session", "next", s(&dir), "--response", s(&f)];
        failures.extend(try_refused(&dir, &args, 3, want).err());
    }
    // A non-finite sample (the CSV text "NaN" in channel a2 at sample 100).
    let f = tmp.path().join("nan.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let text = std::fs::read_to_string(&f).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let row = &mut lines[101];
    let cut = row.rfind(',').unwrap();
    row.truncate(cut + 1);
    row.push_str("NaN");
    std::fs::write(&f, lines.join("\n") + "\n").unwrap();
    let args = ["-q", "session", "next", s(&dir), "--response", s(&f)];
    failures.extend(try_refused(&dir, &args, 3, &["nan.csv", "NaN"]).err());
    // Files that are not responses at all.
    let raw: &[(&str, &[u8], &[&str])] = &[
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
        let f = tmp.path().join(name);
        std::fs::write(&f, bytes).unwrap();
        let args = ["-q", "session", "next", s(&dir), "--response", s(&f)];
        failures.extend(try_refused(&dir, &args, 3, want).err());
    }
    // A missing file, and the drive file given as its own response.
    let missing = tmp.path().join("missing.csv");
    let args = ["-q", "session", "next", s(&dir), "--response", s(&missing)];
    failures.extend(try_refused(&dir, &args, 3, &["missing.csv", "cannot read"]).err());
    let own = dir.join("si/drive.csv");
    let copy = tmp.path().join("drive_copy.csv");
    std::fs::copy(&own, &copy).unwrap();
    let args = ["-q", "session", "next", s(&dir), "--response", s(&copy)];
    failures.extend(try_refused(&dir, &args, 3, &["exactly the drive", "'a1'"]).err());
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The good response is accepted; given again it does not answer the next drive.
    let f = tmp.path().join("good.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let o = twr(&["-q", "session", "next", s(&dir), "--response", s(&f)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty(), "-q printed on success");
    refused(
        &dir,
        &["-q", "session", "next", s(&dir), "--response", s(&f)],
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
        &["-q", "session", "next", s(&dir), "--response", s(&copy)],
        3,
        &["TIME_TYPE = DRIVE", "played.rsp"],
    );
    // A drive file edited after twr wrote it.
    let good = tmp.path().join("good.csv");
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&dir.join("si/drive.drv")),
        "--out",
        s(&good),
    ]);
    assert!(o.status.success());
    let mut bytes = std::fs::read(dir.join("si/drive.drv")).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x55;
    std::fs::write(dir.join("si/drive.drv"), &bytes).unwrap();
    refused(
        &dir,
        &["-q", "session", "next", s(&dir), "--response", s(&good)],
        3,
        &["si/drive.drv", "was changed"],
    );
}

#[test]
fn edited_session_state_is_refused_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, good) = offline_session(tmp.path(), "csv");
    let f = tmp.path().join("si.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let o = twr(&["-q", "session", "next", s(&dir), "--response", s(&f)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The response to update 1.
    let r1 = tmp.path().join("r1.csv");
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&dir.join("update_001/drive.csv")),
        "--out",
        s(&r1),
    ]);
    assert!(o.status.success());
    let next = ["-q", "session", "next", s(&dir), "--response", s(&r1)];

    let status = ["session", "status", s(&dir)];
    let changed = "was changed since twr wrote it";

    // update_001/state.json claiming to be update 5: the index names it, for `next`
    // and for `status`.
    let sp = dir.join("update_001/state.json");
    let orig = std::fs::read_to_string(&sp).unwrap();
    std::fs::write(&sp, orig.replacen("\"update\": 1", "\"update\": 5", 1)).unwrap();
    let want = ["update_001/state.json", changed, "restore the file"];
    refused(&dir, &next, 3, &want);
    refused(&dir, &status, 3, &want);
    std::fs::write(&sp, &orig).unwrap();

    // The drive awaiting its response, one byte changed; a file of the session removed.
    let dp = dir.join("update_001/drive.csv");
    let drive = std::fs::read(&dp).unwrap();
    let written = std::fs::metadata(&dp).unwrap().modified().unwrap();
    let mut edited = drive.clone();
    let k = edited.len() - 2;
    edited[k] = if edited[k] == b'1' { b'2' } else { b'1' };
    std::fs::write(&dp, &edited).unwrap();
    let want = ["update_001/drive.csv", changed, "restore the file"];
    refused(&dir, &next, 3, &want);
    refused(&dir, &status, 3, &want);
    // Restored with its time too (else the response would be older than the drive).
    std::fs::write(&dp, &drive).unwrap();
    let f = std::fs::File::options().write(true).open(&dp).unwrap();
    f.set_modified(written).unwrap();
    for rel in ["update_001/drive_dofs.csv", "si/response.csv", "space.json"] {
        let p = dir.join(rel);
        let keep = std::fs::read(&p).unwrap();
        std::fs::remove_file(&p).unwrap();
        let want = [rel, "missing", "restore the file"];
        refused(&dir, &next, 3, &want);
        refused(&dir, &status, 3, &want);
        std::fs::write(&p, &keep).unwrap();
    }
    // A file of the same length with other bytes (not only appended or cut).
    let rp = dir.join("si/recorded.csv");
    let keep = std::fs::read(&rp).unwrap();
    std::fs::write(&rp, keep.iter().rev().copied().collect::<Vec<u8>>()).unwrap();
    refused(&dir, &next, 3, &["si/recorded.csv", changed]);
    std::fs::write(&rp, &keep).unwrap();

    // frf.json with every H zero, and with a NaN.
    let fp = dir.join("frf.json");
    let frf = std::fs::read(&fp).unwrap();
    let mut v: serde_json::Value = serde_json::from_slice(&frf).unwrap();
    let zero = |x: &mut serde_json::Value| {
        for o in x.as_array_mut().unwrap() {
            for i in o.as_array_mut().unwrap() {
                for h in i.as_array_mut().unwrap() {
                    *h = serde_json::json!(0.0);
                }
            }
        }
    };
    zero(&mut v["h_re"]);
    zero(&mut v["h_im"]);
    std::fs::write(&fp, serde_json::to_vec(&v).unwrap()).unwrap();
    refused(&dir, &next, 3, &["frf.json", changed, "restore the file"]);
    refused(&dir, &status, 3, &["frf.json", changed]);
    std::fs::write(&fp, &frf).unwrap();

    // A junk commit list of an interrupted step.
    std::fs::create_dir(dir.join(".step")).unwrap();
    std::fs::write(dir.join(".step/COMMIT"), "{ not json").unwrap();
    refused(&dir, &next, 3, &["COMMIT", "delete the folder", ".step"]);
    std::fs::remove_dir_all(dir.join(".step")).unwrap();

    // offline.json edited into other valid JSON: its seal no longer matches.
    let st = dir.join("offline.json");
    let state = std::fs::read_to_string(&st).unwrap();
    assert!(state.contains("\"strategy\": \"modal\""), "{state}");
    std::fs::write(
        &st,
        state.replace("\"strategy\": \"modal\"", "\"strategy\": \"two-stage\""),
    )
    .unwrap();
    let want = ["offline.json", changed, "restore the file"];
    refused(&dir, &next, 3, &want);
    refused(&dir, &status, 3, &want);
    std::fs::write(&st, &state).unwrap();

    // offline.json that is not JSON; no offline.json at all.
    let st = dir.join("offline.json");
    let state = std::fs::read(&st).unwrap();
    std::fs::write(&st, "garbage").unwrap();
    refused(&dir, &next, 1, &["offline.json"]);
    std::fs::remove_file(&st).unwrap();
    refused(
        &dir,
        &next,
        1,
        &["not an offline session folder", "twr session init"],
    );
    std::fs::write(&st, &state).unwrap();

    // target.csv removed.
    let t = dir.join("target.csv");
    let target = std::fs::read(&t).unwrap();
    std::fs::remove_file(&t).unwrap();
    refused(
        &dir,
        &next,
        3,
        &["target.csv", "missing", "restore the file"],
    );
    std::fs::write(&t, &target).unwrap();
    // Restored, the session is whole again.
    let o = twr(&status);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // config.toml edited mid-session: refused with the key named; accepted on request
    // (and recorded), but still held to the ranges.
    let cp = dir.join("config.toml");
    let text = std::fs::read_to_string(&cp).unwrap();
    assert!(text.contains("c2 = 0.8"), "{text}");
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 2.5")).unwrap();
    refused(
        &dir,
        &next,
        3,
        &[
            "config.toml",
            "iteration.c2 = 2.5 (was 0.8)",
            "--accept-config-change",
        ],
    );
    let mut accept = next.to_vec();
    accept.push("--accept-config-change");
    refused(&dir, &accept, 1, &["iteration.c2 = 2.5", "(0, 2)"]);
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 0.5")).unwrap();
    refused(&dir, &next, 3, &["iteration.c2 = 0.5 (was 0.8)"]);
    let st = twr(&["session", "status", s(&dir)]);
    assert!(String::from_utf8_lossy(&st.stdout).contains("config.toml was changed"));
    let o = twr(&accept);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("update_002/drive.csv").is_file());
    let state = std::fs::read_to_string(dir.join("offline.json")).unwrap();
    assert!(
        state.contains("before update 1: iteration.c2 = 0.5 (was 0.8)"),
        "{state}"
    );
    // The accepted text is the session's configuration from now on.
    let r2 = tmp.path().join("r2.csv");
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&dir.join("update_002/drive.csv")),
        "--out",
        s(&r2),
    ]);
    assert!(o.status.success());
    let o = twr(&["-q", "session", "next", s(&dir), "--response", s(&r2)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn edited_run_state_is_refused_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(&cfg, config(&[])).unwrap();
    let out = tmp.path().join("out");
    let o = twr(&["-q", "run", s(&cfg), "--out", s(&out), "--stop-after", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resume = ["-q", "run", "--resume", s(&out)];
    // Every file the run wrote once is in its sealed index: an edited state, a
    // response with one byte changed, a drive removed, the index edited to match.
    let sp = out.join("update_001/state.json");
    let orig = std::fs::read_to_string(&sp).unwrap();
    let before = tree(&out);
    std::fs::write(&sp, orig.replacen("\"update\": 1", "\"update\": 5", 1)).unwrap();
    refused(
        tmp.path(),
        &resume,
        3,
        &["update_001/state.json", "was changed since twr wrote it"],
    );
    std::fs::write(&sp, &orig).unwrap();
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
        &[
            "update_001/response.csv",
            "was changed since twr wrote it",
            "restore",
        ],
    );
    let ip = out.join("index.json");
    let index = std::fs::read_to_string(&ip).unwrap();
    let sum = |b: &[u8]| twr_session::integrity::checksum(b);
    std::fs::write(&ip, index.replace(&sum(&resp), &sum(&one))).unwrap();
    refused(tmp.path(), &resume, 3, &["index.json", "its seal"]);
    std::fs::write(&ip, &index).unwrap();
    std::fs::write(&rp, &resp).unwrap();
    let dp = out.join("si/drive.csv");
    let drive = std::fs::read(&dp).unwrap();
    std::fs::remove_file(&dp).unwrap();
    refused(tmp.path(), &resume, 3, &["si/drive.csv", "missing"]);
    std::fs::write(&dp, &drive).unwrap();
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
    let o = twr(&["-q", "run", "--resume", s(&out), "--stop-after", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("update_002/metrics.json").is_file());
    assert_eq!(
        std::fs::read_to_string(out.join("session.json")).unwrap(),
        record
    );
    // A change accepted is recorded, and the configuration from then on.
    std::fs::write(&cp, text.replace("c2 = 0.8", "c2 = 0.5")).unwrap();
    let o = twr(&accept);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let record = std::fs::read_to_string(out.join("session.json")).unwrap();
    assert!(
        record.contains("on resume after update 2: iteration.c2 = 0.5 (was 0.8)"),
        "{record}"
    );
    let o = twr(&resume);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn simulate_refuses_unknown_units_unstable_rigs_and_bad_rig_files() {
    let tmp = tempfile::tempdir().unwrap();
    let fs = 1024.0;
    let x: Vec<f64> = (0..2048)
        .map(|i| 1e-3 * (2.0 * std::f64::consts::PI * 3.0 * i as f64 / fs).sin())
        .collect();
    let drive = |unit: &str, name: &str| {
        let p = tmp.path().join(name);
        let d = Signals::new(
            fs,
            vec!["a1".into(), "a2".into()],
            vec![unit.into(), unit.into()],
            vec![x.clone(), x.clone()],
        )
        .unwrap();
        twr_formats::write_signals(&p, &d).unwrap();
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
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&metres),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A 20 s target with road profiles on Z and, half as large and independent, on P:
/// the two actuators move differently, so swapped channels are not the same response.
fn road_target(path: &Path, seed: u64) {
    let z = twr_engine::targets::road(1024.0, 20.0, seed);
    let p = twr_engine::targets::road(1024.0, 20.0, seed + 1);
    let t = Signals::new(
        1024.0,
        vec!["Z".into(), "P".into()],
        vec!["m".into(), "m".into()],
        vec![
            z.channel(0).to_vec(),
            p.channel(0).iter().map(|v| 0.5 * v).collect(),
        ],
    )
    .unwrap();
    twr_formats::write_signals(path, &t).unwrap();
}

/// `twr simulate --rig F` of the drive `drive` into `out`.
fn simulate_f(drive: &Path, out: &Path) -> Signals {
    let o = twr(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(drive),
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    twr_formats::read_signals(out, None).unwrap()
}

/// An offline CSV session on the road target of `seed` (in `tmp/NAME`), past its
/// identification: awaiting the response to update 1.
fn session_at_update_1(tmp: &Path, name: &str, seed: u64) -> PathBuf {
    let target = tmp.join(format!("{name}-target.csv"));
    road_target(&target, seed);
    let cfg = tmp.join(format!("{name}.toml"));
    let text = config(&[("target", "file = \"TARGET\"")])
        .replace("builtin = \"sine\"\n", "")
        .replace("TARGET", s(&target));
    std::fs::write(&cfg, format!("{text}[files]\ndrive_format = \"csv\"\n")).unwrap();
    let dir = tmp.join(name);
    let o = twr(&["-q", "session", "init", s(&cfg), s(&dir)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let si = tmp.join(format!("{name}-si.csv"));
    simulate_f(&dir.join("si/drive.csv"), &si);
    let o = twr(&["-q", "session", "next", s(&dir), "--response", s(&si)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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
    for (name, sig) in &cases {
        let f = tmp.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&f, sig).unwrap();
        let args = ["-q", "session", "next", s(&dir), "--response", s(&f)];
        let want = [
            "channel 'a",
            "correlates",
            "update_001/drive.csv",
            "record the response to",
        ];
        failures.extend(try_refused(&dir, &args, 3, &want).err());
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
        let args = ["-q", "session", "next", s(&dir), "--response", s(&f)];
        let want = [*says, "the identified FRF predicts", "0.333-3x", "unit"];
        failures.extend(try_refused(&dir, &args, 3, &want).err());
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Swapping the channels is refused on a2, whose prediction a1 does not match.
    let f = tmp.path().join("swapped.csv");
    let o = twr(&["-q", "session", "next", s(&dir), "--response", s(&f)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("correlates 0.6"), "{err}");
    // The genuine response is accepted, and the values it reached are shown.
    let f = tmp.path().join("good.csv");
    twr_formats::write_signals(&f, &good).unwrap();
    let o = twr(&["session", "next", s(&dir), "--response", s(&f)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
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

/// The `summary.json` of session folder `dir`.
fn summary_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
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
    let child = Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(["-q", "run", s(&cfg), "--out", s(&out)])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once update 2 is on disk, the run is iterating.
    let started = std::time::Instant::now();
    while !out.join("update_002").join("metrics.json").exists() {
        assert!(
            started.elapsed().as_secs() < 120,
            "the run never reached update 2"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = Command::new("kill")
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
    let summary = summary_json(&out);
    assert_eq!(summary["status"], "running");
    let stopped_at = summary["updates"].as_u64().unwrap();
    assert!((2..60).contains(&stopped_at), "{stopped_at}");
    // The resume goes on from there (one more update, to keep the test short).
    let next = (stopped_at + 1).to_string();
    let o = twr(&["-q", "run", "--resume", s(&out), "--stop-after", &next]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = summary_json(&out);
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
    let o = twr(&["-q", "run", s(&cfg), "--out", s(&out), "--stop-after", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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
    let o = twr(&["-q", "run", "--resume", s(&out), "--accept-config-change"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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
