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
    (&[("target", "file = \"missing.csv\"")], &["missing.csv"]),
    (
        &[("target", "file = \"t.csv\"")],
        &["t.csv", "no such file"],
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
        ("N", 10240, 1.0, &["'N'", "'m'"]),
        ("furlong", 10240, 1.0, &["'furlong'"]),
        ("m/s^2", 10240, 1.0, &["'m/s^2'"]),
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
        let cfg = tmp.path().join("c.toml");
        std::fs::write(
            &cfg,
            config(&[("target", "file = \"t.csv\"")]).replace("builtin = \"sine\"\n", ""),
        )
        .unwrap();
        let out = tmp.path().join("out");
        refused(
            tmp.path(),
            &["-q", "run", s(&cfg), "--out", s(&out)],
            1,
            want,
        );
        let dir = tmp.path().join("sess");
        refused(
            tmp.path(),
            &["-q", "session", "init", s(&cfg), s(&dir)],
            1,
            want,
        );
    }
    // A target with a non-number.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("t.csv"), "time,Z [mm]\n0,1\n0.001,abc\n").unwrap();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(
        &cfg,
        config(&[("target", "file = \"t.csv\"")]).replace("builtin = \"sine\"\n", ""),
    )
    .unwrap();
    let out = tmp.path().join("out");
    refused(
        tmp.path(),
        &["-q", "run", s(&cfg), "--out", s(&out)],
        1,
        &["t.csv", "abc"],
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
