//! The calibration study runs cases through the TWR engine before and after the
//! calibration of their condition; merged case files equal the whole run.

use serde_json::Value;
use twr_engine::Strategy;
use twr_study::calibration::{CalibrationSettings, CalibrationStudy};
use twr_study::twr::TwrSettings;
use twr_study::{merge_files, run_case_file, run_whole, CaseOutcome, Study};

fn small() -> CalibrationSettings {
    CalibrationSettings {
        twr: TwrSettings {
            sine_s: 4.0,
            updates: 3,
            ..TwrSettings::default()
        },
        conditions: vec!["E".into()],
        targets: vec!["sine".into()],
        strategies: vec![Strategy::ModalZ, Strategy::TwoStage],
        tune_pid: false,
        ..CalibrationSettings::default()
    }
}

#[test]
fn calibration_study_measures_before_and_after_and_merges() {
    let study = CalibrationStudy::new(small()).unwrap();
    let ids: Vec<String> = study.case_ids().iter().map(|c| c.to_string()).collect();
    assert_eq!(ids, ["E/sine/modal-z", "E/sine/two-stage"]);
    let w = run_whole(&study, &|_| {}).unwrap();
    let r = &w.output;
    assert_eq!(r.cases.len(), 2);
    assert_eq!(r.corrections.len(), 1, "one correction per condition");
    let c = &r.cases[0];
    // E with Z-only TWR: the miscalibrated LVDTs make the pitch loop tilt the table
    // (P = eps Z, 2.5 %); after the LVDT calibration it is gone
    assert!(c.before.p_error > 0.01, "{:?}", c.before);
    assert!(c.after.p_error < 0.1 * c.before.p_error, "{:?}", c.after);
    assert!((r.corrections[0].lvdt_mismatch_pct - 5.0).abs() < 0.1);
    let j: Value = serde_json::from_str(&w.json).unwrap();
    assert_eq!(j["study"], "calibration");
    assert_eq!(j["settings"]["tune_pid"], false);
    for k in ["target", "condition", "strategy"] {
        assert!(j["cases"][0][k].is_string(), "{k}");
    }
    assert!(j["cases"][0].get("correction").is_none());
    for side in ["before", "after"] {
        for k in ["z_error", "p_error"] {
            assert!(j["cases"][0][side][k].is_number(), "{side}.{k}");
        }
    }
    // one case file per case, merged: the same bytes
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<_> = ids
        .iter()
        .map(|id| {
            let f = dir.path().join(format!("{}.json", id.replace('/', "_")));
            assert_eq!(
                run_case_file(&study, id, &f, false).unwrap(),
                CaseOutcome::Ran
            );
            f
        })
        .collect();
    let m = merge_files(&files).unwrap();
    assert_eq!(m.study, "calibration");
    assert_eq!(m.json, w.json);
}
