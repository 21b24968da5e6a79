//! The paper study through the framework: merged case files equal the whole run byte
//! for byte (any file order, any thread count), case files are idempotent and refuse
//! other cases and settings, merges refuse missing, duplicated and mixed cases, and
//! the paper's numbers are those of the committed results.

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use twr_engine::Strategy;
use twr_study::paper::{PaperSettings, PaperStudy};
use twr_study::twr::TwrSettings;
use twr_study::{merge_files, run_case_file, run_whole, CaseId, CaseOutcome, Study, StudyError};

/// A small study: short targets, two conditions (E observes the true positions, F
/// records the pitch trace), two strategies, noise on (seeded per play).
fn small() -> PaperSettings {
    PaperSettings {
        twr: TwrSettings {
            sine_s: 3.0,
            road_s: 5.0,
            updates: 2,
            ..TwrSettings::default()
        },
        physics: twr_rig::Physics::Linear,
        noise: true,
        targets: vec!["sine".into(), "road".into()],
        conditions: vec!["E".into(), "F".into()],
        strategies: vec![Strategy::Nonmodal, Strategy::TwoStage],
    }
}

/// The small study run whole, and as one case file per case.
struct Shards {
    dir: PathBuf,
    files: Vec<PathBuf>,
    whole: String,
}

fn file_name(id: &CaseId) -> String {
    format!("{}.json", id.as_str().replace('/', "_"))
}

fn shards() -> &'static Shards {
    static S: OnceLock<Shards> = OnceLock::new();
    S.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("twr-study-paper-shards-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("cases")).unwrap();
        let study = PaperStudy::new(small()).unwrap();
        let whole = run_whole(&study, &|_| {}).unwrap().json;
        let mut files = Vec::new();
        for id in study.case_ids() {
            let f = dir.join("cases").join(file_name(&id));
            let got = run_case_file(&study, id.as_str(), &f, false).unwrap();
            assert_eq!(got, CaseOutcome::Ran);
            files.push(f);
        }
        Shards { dir, files, whole }
    })
}

fn read_json(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// A copy of case file `src` at `dst` with `edit` applied.
fn edited(src: &Path, dst: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut v = read_json(src);
    edit(&mut v);
    std::fs::write(dst, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    dst.to_path_buf()
}

fn refusal(r: Result<twr_study::MergeOutcome, StudyError>) -> String {
    match r {
        Err(e @ StudyError::Refused(_)) => e.to_string(),
        Err(e) => panic!("expected a refusal, got {e}"),
        Ok(_) => panic!("expected a refusal, the merge succeeded"),
    }
}

#[test]
fn case_ids_follow_targets_conditions_strategies() {
    let all = PaperStudy::new(PaperSettings::default()).unwrap();
    let ids: Vec<String> = all.case_ids().iter().map(|c| c.to_string()).collect();
    assert_eq!(ids.len(), 48);
    assert_eq!(ids[0], "sine/B/nonmodal");
    assert_eq!(ids[1], "sine/B/modal");
    assert_eq!(ids[4], "sine/C/nonmodal");
    assert_eq!(ids[23], "sine/F/two-stage");
    assert_eq!(ids[24], "road/B/nonmodal");
    assert_eq!(ids[47], "road/F/two-stage");
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), 48);
    assert_eq!(twr_study::list_cases(&all).lines().collect::<Vec<_>>(), ids);
}

#[test]
fn merged_case_files_equal_the_whole_run_byte_for_byte() {
    let s = shards();
    let m = merge_files(&s.files).unwrap();
    assert_eq!(m.study, "paper");
    assert_eq!(m.cases, 8);
    assert_eq!(m.json, s.whole);
    // the order of the files does not matter, and a folder stands for its files
    let mut reversed = s.files.clone();
    reversed.reverse();
    assert_eq!(merge_files(&reversed).unwrap().json, s.whole);
    assert_eq!(merge_files(&[s.dir.join("cases")]).unwrap().json, s.whole);
    // the study file records its settings, and the cases are in case-id order
    let v: Value = serde_json::from_str(&s.whole).unwrap();
    assert_eq!(v["study"], "paper");
    assert_eq!(v["settings"]["noise"], true);
    assert_eq!(v["settings"]["twr"]["sine_s"], 3.0);
    let order: Vec<String> = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            format!(
                "{}/{}/{}",
                c["target"].as_str().unwrap(),
                c["condition"].as_str().unwrap(),
                c["strategy"].as_str().unwrap()
            )
        })
        .collect();
    assert_eq!(order[0], "sine/E/nonmodal");
    assert_eq!(order[3], "sine/F/two-stage");
    assert_eq!(order[7], "road/F/two-stage");
    // only sine/F records the pitch trace (paper figure 13), one second of it
    for c in v["cases"].as_array().unwrap() {
        let wanted = c["target"] == "sine" && c["condition"] == "F";
        assert_eq!(c.get("pitch_trace").is_some(), wanted, "{}", c["strategy"]);
        if wanted {
            assert_eq!(c["pitch_trace"]["p_m"].as_array().unwrap().len(), 1024);
        }
    }
    // the errors are real: every case iterated and reached a small Z error with noise
    for c in v["cases"].as_array().unwrap() {
        let z = c["z_error"].as_f64().unwrap();
        assert!(z > 0.0 && z < 0.05, "{c}");
    }
}

#[test]
fn the_whole_run_does_not_depend_on_the_thread_count() {
    let s = shards();
    let study = PaperStudy::new(small()).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool.install(|| run_whole(&study, &|_| {}).unwrap().json);
    assert_eq!(one, s.whole);
}

#[test]
fn merge_refuses_missing_duplicated_and_mixed_cases() {
    let s = shards();
    let n = s.files.len();
    let bad = s.dir.join("bad");
    std::fs::create_dir_all(&bad).unwrap();

    let e = refusal(merge_files(&s.files[..n - 1]));
    assert!(
        e.contains("1 of the 8 cases") && e.contains("road/F/two-stage"),
        "{e}"
    );

    let copy = bad.join("copy.json");
    std::fs::copy(&s.files[2], &copy).unwrap();
    let mut with_copy = s.files.clone();
    with_copy.push(copy.clone());
    let e = refusal(merge_files(&with_copy));
    assert!(
        e.contains("given twice") && e.contains("sine/F/nonmodal"),
        "{e}"
    );
    assert!(e.contains(&copy.display().to_string()), "{e}");

    let seed2 = edited(&s.files[1], &bad.join("seed2.json"), |v| {
        v["settings"]["twr"]["seed"] = json!(2)
    });
    let mut mixed = s.files[..1].to_vec();
    mixed.push(seed2.clone());
    mixed.extend_from_slice(&s.files[2..]);
    let e = refusal(merge_files(&mixed));
    assert!(
        e.contains("mixed settings") && e.contains("settings.twr.seed"),
        "{e}"
    );
    assert!(e.contains(&seed2.display().to_string()), "{e}");

    let version = edited(&s.files[1], &bad.join("version.json"), |v| {
        v["twr_version"] = json!("0.0.1")
    });
    let mut mixed = s.files.clone();
    mixed[1] = version;
    let e = refusal(merge_files(&mixed));
    assert!(
        e.contains("mixed twr versions") && e.contains("0.0.1"),
        "{e}"
    );

    let other = edited(&s.files[1], &bad.join("study.json"), |v| {
        v["study"] = json!("hydraulics")
    });
    let mut mixed = s.files.clone();
    mixed[1] = other;
    let e = refusal(merge_files(&mixed));
    assert!(e.contains("mixed studies"), "{e}");

    let foreign = edited(&s.files[1], &bad.join("foreign.json"), |v| {
        v["case"] = json!("sine/B/modal")
    });
    let mut mixed = s.files.clone();
    mixed[1] = foreign;
    let e = refusal(merge_files(&mixed));
    assert!(e.contains("'sine/B/modal' is not a case"), "{e}");

    let junk = bad.join("junk.json");
    std::fs::write(&junk, "{\"cases\": []}").unwrap();
    let e = merge_files(std::slice::from_ref(&junk))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("junk.json") && e.contains("not a twr study case file"),
        "{e}"
    );
}

#[test]
fn a_case_file_is_skipped_when_it_holds_the_case_and_refused_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("case.json");
    let study = PaperStudy::new(small()).unwrap();
    let id = "sine/F/nonmodal";
    assert_eq!(
        run_case_file(&study, id, &f, false).unwrap(),
        CaseOutcome::Ran
    );
    let computed = read_json(&f)["result"]["z_error"].clone();
    // Mark the stored result: a skip leaves it as it is, so nothing ran.
    edited(&f, &f, |v| v["result"]["z_error"] = json!(0.5));
    let marked = std::fs::read(&f).unwrap();
    assert_eq!(
        run_case_file(&study, id, &f, false).unwrap(),
        CaseOutcome::Skipped
    );
    assert_eq!(std::fs::read(&f).unwrap(), marked);

    // another case, other settings, a file that is not a case file: refused, unchanged
    let e = run_case_file(&study, "sine/F/two-stage", &f, false).unwrap_err();
    assert!(matches!(e, StudyError::Refused(_)), "{e}");
    assert!(
        e.to_string()
            .contains("holds case sine/F/nonmodal, not sine/F/two-stage"),
        "{e}"
    );
    let seed2 = PaperStudy::new(PaperSettings {
        twr: TwrSettings {
            seed: 2,
            ..small().twr
        },
        ..small()
    })
    .unwrap();
    let e = run_case_file(&seed2, id, &f, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("other settings (settings.twr.seed: the file has 1, this run 2)"),
        "{e}"
    );
    let noise_off = PaperStudy::new(PaperSettings {
        noise: false,
        ..small()
    })
    .unwrap();
    let e = run_case_file(&noise_off, id, &f, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("settings.noise"), "{e}");
    assert_eq!(std::fs::read(&f).unwrap(), marked);
    let other = dir.path().join("other.json");
    std::fs::write(&other, "not json").unwrap();
    let e = run_case_file(&study, id, &other, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not a twr study case file") && e.contains("--force"),
        "{e}"
    );
    assert_eq!(std::fs::read(&other).unwrap(), b"not json");

    // an id the study does not have: named, nothing written
    let none = dir.path().join("none.json");
    let e = run_case_file(&study, "sine/B/modal", &none, false).unwrap_err();
    assert!(matches!(e, StudyError::UnknownCase { .. }), "{e}");
    assert!(e.to_string().contains("--list"), "{e}");
    assert!(!none.exists());

    // --force reruns: the computed value is back
    assert_eq!(
        run_case_file(&study, id, &f, true).unwrap(),
        CaseOutcome::Ran
    );
    assert_eq!(read_json(&f)["result"]["z_error"], computed);
}

#[test]
fn settings_are_refused_with_the_key_and_value() {
    let cases: [(PaperSettings, &str); 6] = [
        (
            PaperSettings {
                targets: vec!["step".into()],
                ..PaperSettings::default()
            },
            "unknown target 'step' (allowed: sine, road)",
        ),
        (
            PaperSettings {
                conditions: vec!["B".into(), "G".into()],
                ..PaperSettings::default()
            },
            "condition",
        ),
        (
            PaperSettings {
                conditions: vec!["B".into(), "B".into()],
                ..PaperSettings::default()
            },
            "conditions: 'B' given twice",
        ),
        (
            PaperSettings {
                strategies: vec![],
                ..PaperSettings::default()
            },
            "strategies: give at least one",
        ),
        (
            PaperSettings {
                twr: TwrSettings {
                    road_s: 4.0,
                    ..TwrSettings::default()
                },
                ..PaperSettings::default()
            },
            "twr.road_s = 4: the target duration must be at least 5 s",
        ),
        (
            PaperSettings {
                twr: TwrSettings {
                    sine_s: f64::NAN,
                    ..TwrSettings::default()
                },
                ..PaperSettings::default()
            },
            "twr.sine_s = NaN",
        ),
    ];
    for (s, want) in cases {
        let e = PaperStudy::new(s).unwrap_err().to_string();
        assert!(e.contains(want), "{e} (wanted {want})");
    }
    let e = serde_json::from_value::<PaperSettings>(json!({"nosie": true})).unwrap_err();
    assert!(e.to_string().contains("nosie"), "{e}");
}

/// The committed study file's case `id` (noise off or on).
fn committed_case(noise: bool, id: &CaseId) -> Value {
    let name = if noise {
        "study_paper_noise_on.json"
    } else {
        "study_paper_noise_off.json"
    };
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results")
        .join(name);
    let v = read_json(&path);
    let p = id.parts();
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["target"] == p[0] && c["condition"] == p[1] && c["strategy"] == p[2])
        .unwrap_or_else(|| panic!("{id} not in {name}"))
        .clone()
}

/// Three cases of the paper study give exactly the committed numbers (made by the
/// whole study, `twr study paper --json`, README "Results"): the sine with the pitch
/// trace, the road's two-stage, and a noisy one.
#[test]
fn paper_cases_give_the_committed_numbers() {
    for (noise, id) in [
        (false, "sine/F/two-stage"),
        (false, "road/E/modal-z"),
        (true, "road/C/modal-z"),
    ] {
        let study = PaperStudy::new(PaperSettings {
            noise,
            ..PaperSettings::default()
        })
        .unwrap();
        let id = twr_study::find_case(&study, id).unwrap();
        let got = serde_json::to_value(study.run_case(&id).unwrap()).unwrap();
        // (not assert_eq: a difference would print two 1024-sample traces)
        assert!(
            got == committed_case(noise, &id),
            "{id}, noise {noise}: differs from the committed results"
        );
    }
}

/// The whole paper study equals the committed study file byte for byte (about 30 s of
/// CPU: `cargo test -p twr-study --release -- --ignored`).
#[test]
#[ignore]
fn the_whole_paper_study_equals_the_committed_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/study_paper_noise_off.json");
    let study = PaperStudy::new(PaperSettings::default()).unwrap();
    let w = run_whole(&study, &|_| {}).unwrap();
    assert_eq!(w.json, std::fs::read_to_string(path).unwrap());
}

#[test]
fn two_stage_reduces_pitch_on_the_offset_rig() {
    let study = PaperStudy::new(PaperSettings {
        targets: vec!["sine".into()],
        conditions: vec!["F".into()],
        strategies: vec![Strategy::ModalZ, Strategy::TwoStage],
        ..PaperSettings::default()
    })
    .unwrap();
    let r = run_whole(&study, &|_| {}).unwrap().output;
    let mz = r.get("sine", "F", Strategy::ModalZ).unwrap();
    let ts = r.get("sine", "F", Strategy::TwoStage).unwrap();
    assert!(
        ts.p_error < 0.5 * mz.p_error,
        "{} vs {}",
        ts.p_error,
        mz.p_error
    );
    assert!(ts.z_error < 0.05 && mz.z_error < 0.05);
    assert_eq!(ts.iterations.len(), 13);
    assert_eq!(mz.iterations.len(), 8);
}
