//! The hydraulic environment study: dirtier oil raises the noise floor that TWR
//! cannot iterate away; merged case files equal the whole run.

use twr_study::hydraulics::{HydraulicSetting, HydraulicsSettings, HydraulicsStudy};
use twr_study::twr::TwrSettings;
use twr_study::{merge_files, run_case_file, run_whole, Study};

fn small() -> HydraulicsSettings {
    let d = HydraulicsSettings::default();
    let env = |oil: &str| HydraulicSetting {
        oil_cleanliness: oil.into(),
        ..d.environments[0].clone()
    };
    HydraulicsSettings {
        twr: TwrSettings {
            sine_s: 3.0,
            updates: 2,
            ..TwrSettings::default()
        },
        environments: vec![env("13/11/8"), env("21/19/16")],
        ..d
    }
}

#[test]
fn default_environments_have_distinct_readable_ids() {
    let s = HydraulicsStudy::new(HydraulicsSettings::default()).unwrap();
    let ids: Vec<String> = s.case_ids().iter().map(|c| c.to_string()).collect();
    assert_eq!(ids.len(), 14);
    assert_eq!(ids[0], "p20.7MPa/t40C/band2C/oil13-11-8");
    assert_eq!(ids[4], "p20.7MPa/t40C/band2C/oil21-19-16");
    assert_eq!(ids[6], "p17.5MPa/t40C/band2C/oil15-13-10");
    assert_eq!(ids[13], "p20.7MPa/t55C/band5C/oil15-13-10");
    let twice = HydraulicsSettings {
        environments: vec![s.settings().environments[0].clone(); 2],
        ..HydraulicsSettings::default()
    };
    let e = HydraulicsStudy::new(twice).unwrap_err().to_string();
    assert!(e.contains("given twice"), "{e}");
}

#[test]
fn dirty_oil_raises_the_floor_and_shards_merge() {
    let study = HydraulicsStudy::new(small()).unwrap();
    let w = run_whole(&study, &|_| {}).unwrap();
    let [clean, dirty] = &w.output.cases[..] else {
        panic!("two cases")
    };
    assert!(
        dirty.noise_factor > clean.noise_factor,
        "{} {}",
        dirty.noise_factor,
        clean.noise_factor
    );
    assert!(dirty.position_noise_rms_m > clean.position_noise_rms_m);
    assert!(dirty.non_repeatability > clean.non_repeatability);
    assert!(clean.position_noise_rms_m > 0.0 && clean.non_repeatability > 0.0);
    let dir = tempfile::tempdir().unwrap();
    let files: Vec<_> = study
        .case_ids()
        .iter()
        .map(|id| {
            let f = dir
                .path()
                .join(format!("{}.json", id.as_str().replace('/', "_")));
            run_case_file(&study, id.as_str(), &f, false).unwrap();
            f
        })
        .collect();
    assert_eq!(merge_files(&files).unwrap().json, w.json);
}
