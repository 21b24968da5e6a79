//! The calibration study runs cases through the TWR engine before and after.

use twr_calib::study::{calibration_study, CalibrationStudyConfig};
use twr_iter::Strategy;

#[test]
fn calibration_study_measures_before_and_after() {
    let mut cfg = CalibrationStudyConfig {
        conditions: vec!["E".into()],
        targets: vec!["sine".into()],
        strategies: vec![Strategy::ModalZ],
        tune_pid: false,
        ..CalibrationStudyConfig::default()
    };
    cfg.study.sine_s = 4.0;
    cfg.study.engine.iteration.updates = 3;
    let r = calibration_study(&cfg, |_| {}).unwrap();
    assert_eq!(r.cases.len(), 1);
    let c = &r.cases[0];
    println!("{c:?}");
    // E with Z-only TWR: the miscalibrated LVDTs make the pitch loop tilt the table
    // (P = eps Z, 2.5 %); after the LVDT calibration it is gone
    assert!(c.before.p_error > 0.01, "{:?}", c.before);
    assert!(c.after.p_error < 0.1 * c.before.p_error, "{:?}", c.after);
    assert!((r.corrections[0].lvdt_mismatch_pct - 5.0).abs() < 0.1);
    let j = serde_json::to_value(&r).unwrap();
    for k in ["target", "condition", "strategy"] {
        assert!(j["cases"][0][k].is_string(), "{k}");
    }
    for side in ["before", "after"] {
        for k in ["z_error", "p_error"] {
            assert!(j["cases"][0][side][k].is_number(), "{side}.{k}");
        }
    }
}
