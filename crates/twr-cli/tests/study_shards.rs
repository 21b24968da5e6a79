//! `twr study` sharding through the binary, as a cluster runs it: the case list, one
//! case per task (through the example task script, as Slurm and as HyperQueue call it),
//! an idempotent rerun, the merge equal to the whole run byte for byte, and refusals.

mod common;

use common::folders::assert_refusal;
use common::{assert_ok, ok, s, twr};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A small paper study: the sine (3 s) on E and F, two strategies, noise on.
const STUDY: &str =
    "--target sine --conditions E,F --strategies modal-z,two-stage --sine-s 3 --noise";

/// `twr study paper` of [`STUDY`] with `extra` arguments.
fn paper<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["study", "paper"];
    args.extend(STUDY.split(' '));
    args.extend_from_slice(extra);
    args
}

/// Runs `examples/cluster/paper_case.sh` as a scheduler would: `env` names the task.
fn cluster_task(out: &Path, env: (&str, &str)) -> Output {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/cluster/paper_case.sh");
    Command::new("bash")
        .arg(script)
        .env("TWR", env!("CARGO_BIN_EXE_twr"))
        .env("OUT", out)
        .env("STUDY_ARGS", STUDY)
        .env_remove("HQ_ENTRY")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env(env.0, env.1)
        .output()
        .unwrap()
}

#[test]
fn cluster_tasks_merged_equal_the_whole_study_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    std::fs::create_dir_all(out.join("cases")).unwrap();

    let ids = ok(&paper(&["--list"]));
    std::fs::write(out.join("cases.txt"), &ids).unwrap();
    let ids: Vec<&str> = ids.lines().collect();
    assert_eq!(
        ids,
        [
            "sine/E/modal-z",
            "sine/E/two-stage",
            "sine/F/modal-z",
            "sine/F/two-stage"
        ]
    );

    // Slurm runs tasks 1 and 2 (by line number), HyperQueue the others (by id).
    for (i, id) in ids.iter().enumerate() {
        let line = (i + 1).to_string();
        let o = if i < 2 {
            cluster_task(out, ("SLURM_ARRAY_TASK_ID", &line))
        } else {
            cluster_task(out, ("HQ_ENTRY", id))
        };
        // The task script runs `twr --quiet`: a case that succeeds prints nothing.
        assert_eq!(assert_ok(&o), "", "{id}");
    }
    let files: Vec<PathBuf> = ids
        .iter()
        .map(|id| {
            out.join("cases")
                .join(format!("{}.json", id.replace('/', "_")))
        })
        .collect();

    // A requeued task finds its case done and leaves the file as it is.
    let before = std::fs::read(&files[1]).unwrap();
    let modified = std::fs::metadata(&files[1]).unwrap().modified().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let again = assert_ok(&cluster_task(out, ("SLURM_ARRAY_TASK_ID", "2")));
    assert_eq!(again, "");
    assert_eq!(std::fs::read(&files[1]).unwrap(), before);
    // not rewritten with the same bytes either: the task did nothing
    let after = std::fs::metadata(&files[1]).unwrap().modified().unwrap();
    assert_eq!(after, modified);
    // without --quiet, the same requeue says so
    let said = ok(&paper(&["--case", ids[1], "--json", s(&files[1])]));
    assert!(said.contains("nothing to do"), "{said}");

    // merge == whole run, byte for byte
    let merged = out.join("merged.json");
    let m = ok(&[
        "study",
        "merge",
        s(&out.join("cases")),
        "--json",
        s(&merged),
    ]);
    assert!(m.contains("4 cases of study paper merged"), "{m}");
    let whole = out.join("whole.json");
    let report = out.join("whole.html");
    let printed = ok(&paper(&["--json", s(&whole), "--report", s(&report)]));
    assert!(printed.contains("Pitch relative rms error"), "{printed}");
    assert_eq!(
        std::fs::read(&merged).unwrap(),
        std::fs::read(&whole).unwrap()
    );
    let html = std::fs::read_to_string(&report).unwrap();
    assert!(
        html.contains("paper") && html.contains("<svg"),
        "the study report"
    );

    refusals_keep_the_case_files(out, &files);
}

/// A merge with a case missing, and a case run with other settings into its file: both
/// refused, writing nothing (the case files of `out`'s whole study are `files`).
fn refusals_keep_the_case_files(out: &Path, files: &[PathBuf]) {
    // A merge with a case missing is refused, naming it; nothing is written.
    let partial = out.join("partial.json");
    let o = twr(&[
        "study",
        "merge",
        s(&files[0]),
        s(&files[1]),
        s(&files[3]),
        "--json",
        s(&partial),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sine/F/modal-z") && err.contains("missing"),
        "{err}"
    );
    assert!(!partial.exists());

    // The same case with other settings into an existing file: refused, kept.
    let mut other = vec![
        "study",
        "paper",
        "--target",
        "sine",
        "--sine-s",
        "3",
        "--case",
        "sine/F/modal-z",
        "--json",
    ];
    other.push(s(&files[2]));
    let kept = std::fs::read(&files[2]).unwrap();
    let o = twr(&other);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("other settings") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(&files[2]).unwrap(), kept);
}

#[test]
fn every_study_lists_its_cases_and_case_needs_json() {
    let paper = ok(&["study", "paper", "--list"]);
    assert_eq!(paper.lines().count(), 48);
    assert_eq!(paper.lines().last(), Some("road/F/two-stage"));
    let cal = ok(&["study", "calibration", "--list", "--target", "road"]);
    assert_eq!(cal.lines().count(), 16);
    assert_eq!(cal.lines().next(), Some("C/road/nonmodal"));
    let hyd = ok(&["study", "hydraulics", "--list"]);
    assert_eq!(hyd.lines().count(), 14);
    assert!(
        hyd.lines()
            .all(|l| l.starts_with('p') && l.contains("/oil")),
        "{hyd}"
    );
    // --case without --json is a usage error
    let o = twr(&["study", "paper", "--case", "sine/B/modal"]);
    assert_eq!(o.status.code(), Some(2));
    // an unknown case is named, with how to list them
    let o = twr(&[
        "study",
        "paper",
        "--case",
        "sine/G/modal",
        "--json",
        "/nonexistent/x.json",
    ]);
    assert_refusal(&o, 1, &["sine/G/modal", "--list"]);
}
