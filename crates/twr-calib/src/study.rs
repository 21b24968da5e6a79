//! Studies: the paper's dual approach measured (conditions C, D, E, F through the four
//! TWR strategies before and after calibration), and the hydraulic environment's error
//! floor (paper 3.1). Cases run through `twr_iter::study::run_case`.

use crate::all::{calibrate_all, AllOptions};
use crate::{CalibError, VirtualTable};
use serde::Serialize;
use twr_core::Rig;
use twr_iter::run::RigPlayer;
use twr_iter::study::{self, Case, CaseResult, StudyConfig};
use twr_iter::Strategy;
use twr_rig::{ControllerSettings, RigParams, VirtualRig};

/// Settings of the calibration study.
#[derive(Debug, Clone)]
pub struct CalibrationStudyConfig {
    /// TWR settings (as `twr study paper`).
    pub study: StudyConfig,
    /// Conditions (presets).
    pub conditions: Vec<String>,
    /// Targets (`sine`, `road`).
    pub targets: Vec<String>,
    /// Strategies.
    pub strategies: Vec<Strategy>,
    /// Measurement noise on during the calibration (the TWR runs use the preset's, off).
    pub calibration_noise: bool,
    /// Tune the PID loops too (paper 3.6).
    pub tune_pid: bool,
    /// Seed of the calibration's noise.
    pub seed: u64,
}

impl Default for CalibrationStudyConfig {
    fn default() -> Self {
        Self {
            study: StudyConfig::default(),
            conditions: ["C", "D", "E", "F"].map(String::from).to_vec(),
            targets: study::TARGETS.map(String::from).to_vec(),
            strategies: Strategy::ALL.to_vec(),
            calibration_noise: true,
            tune_pid: true,
            seed: 1,
        }
    }
}

/// TWR errors of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Errors {
    /// Relative rms error of Z as TWR observes it.
    pub z_error: f64,
    /// Relative rms error of P as TWR observes it.
    pub p_error: f64,
    /// The same on the true positions.
    pub z_error_true: f64,
    /// The same on the true positions.
    pub p_error_true: f64,
    /// True when the iteration diverged.
    pub diverged: bool,
}

impl From<&CaseResult> for Errors {
    fn from(c: &CaseResult) -> Self {
        Errors {
            z_error: c.z_error,
            p_error: c.p_error,
            z_error_true: c.z_error_true,
            p_error_true: c.p_error_true,
            diverged: c.diverged,
        }
    }
}

/// One case: a target, a condition, a strategy, before and after calibration.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationCase {
    /// Target.
    pub target: String,
    /// Condition.
    pub condition: String,
    /// Strategy.
    pub strategy: String,
    /// TWR with the condition as it is.
    pub before: Errors,
    /// TWR after the procedures.
    pub after: Errors,
}

/// The settings the procedures found per condition.
#[derive(Debug, Clone, Serialize)]
pub struct Correction {
    /// Condition.
    pub condition: String,
    /// Settings before.
    pub before: ControllerSettings,
    /// Settings after.
    pub after: ControllerSettings,
    /// Span mismatch measured, %.
    pub span_mismatch_pct: f64,
    /// Valve-loop mismatch measured, %.
    pub valve_mismatch_pct: f64,
    /// LVDT mismatch measured, %.
    pub lvdt_mismatch_pct: f64,
    /// Offset measured, % of d/2.
    pub offset_pct_of_half_spacing: f64,
}

/// Result of the calibration study.
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationStudy {
    /// Corrections per condition.
    pub corrections: Vec<Correction>,
    /// Cases.
    pub cases: Vec<CalibrationCase>,
}

fn run_one(
    case: &Case,
    cfg: &StudyConfig,
    target: &twr_core::Signals,
    p: &RigParams,
    seed: u64,
) -> Result<CaseResult, CalibError> {
    let mut rig = VirtualRig::new(p.clone(), seed).map_err(CalibError::from_params)?;
    study::run_case(case, cfg, target, &mut RigPlayer(&mut rig as &mut dyn Rig))
        .map_err(|e| CalibError::Measurement(format!("TWR case {case:?}: {e}")))
}

/// Runs the calibration study: each condition calibrated (all procedures, paper
/// order) on a table with measurement noise, then every target and strategy run by
/// TWR before and after. `progress` is called after each case.
pub fn calibration_study(
    cfg: &CalibrationStudyConfig,
    mut progress: impl FnMut(&CalibrationCase),
) -> Result<CalibrationStudy, CalibError> {
    let mut corrections = Vec::new();
    let mut cases = Vec::new();
    let mut targets = Vec::new();
    for t in &cfg.targets {
        targets.push((
            t.clone(),
            study::target(t, &cfg.study).map_err(|e| CalibError::Measurement(e.to_string()))?,
        ));
    }
    for cond in &cfg.conditions {
        let p = RigParams::preset(cond).map_err(|e| CalibError::Measurement(e.to_string()))?;
        let mut calib = p.clone();
        calib.noise = cfg.calibration_noise;
        let mut table = VirtualTable::new(calib, cfg.seed)?;
        let rep = calibrate_all(&mut table, &AllOptions::default(), cfg.tune_pid)?;
        let after_p = p.with_settings(&rep.settings_after);
        corrections.push(Correction {
            condition: cond.clone(),
            before: rep.settings_before,
            after: rep.settings_after,
            span_mismatch_pct: rep.span.before.mismatch_pct,
            valve_mismatch_pct: rep.valve.before.mismatch_pct,
            lvdt_mismatch_pct: rep.lvdt.mismatch_pct,
            offset_pct_of_half_spacing: rep.offset.offset_pct_of_half_spacing,
        });
        for (tname, target) in &targets {
            for &s in &cfg.strategies {
                let case = Case {
                    target: tname.clone(),
                    condition: cond.clone(),
                    strategy: s,
                };
                let b = run_one(&case, &cfg.study, target, &p, cfg.study.engine.seed)?;
                let a = run_one(&case, &cfg.study, target, &after_p, cfg.study.engine.seed)?;
                let c = CalibrationCase {
                    target: tname.clone(),
                    condition: cond.clone(),
                    strategy: s.name().to_string(),
                    before: Errors::from(&b),
                    after: Errors::from(&a),
                };
                progress(&c);
                cases.push(c);
            }
        }
    }
    Ok(CalibrationStudy { corrections, cases })
}

/// One hydraulic setting of the environment study.
#[derive(Debug, Clone, Serialize)]
pub struct HydraulicSetting {
    /// Supply pressure, Pa.
    pub supply_pressure_pa: f64,
    /// Oil temperature, degC.
    pub oil_temperature_c: f64,
    /// Run-to-run temperature variation, +/- degC.
    pub oil_temperature_band_c: f64,
    /// Oil cleanliness (ISO 4406 or NAS).
    pub oil_cleanliness: String,
}

/// The error floor of one setting.
#[derive(Debug, Clone, Serialize)]
pub struct HydraulicResult {
    /// The setting.
    pub setting: HydraulicSetting,
    /// Hydraulic noise factor at the nominal temperature (1 at the defaults).
    pub noise_factor: f64,
    /// Bearing transition pressure at the oil temperature, Pa.
    pub bearing_transition_pressure_pa: f64,
    /// Table position noise at rest, m rms (true position of actuator 1).
    pub position_noise_rms_m: f64,
    /// Non-repeatability: rms difference of Z between two plays of the same drive,
    /// relative to the target's rms.
    pub non_repeatability: f64,
    /// TWR errors after the last update (the error floor).
    pub twr: Errors,
}

/// Settings of the hydraulic environment study.
#[derive(Debug, Clone)]
pub struct HydraulicsStudyConfig {
    /// TWR settings.
    pub study: StudyConfig,
    /// Target.
    pub target: String,
    /// Strategy.
    pub strategy: Strategy,
    /// Settings to run.
    pub settings: Vec<HydraulicSetting>,
    /// Seed of the rig noise.
    pub seed: u64,
}

impl Default for HydraulicsStudyConfig {
    fn default() -> Self {
        let nominal = RigParams::default();
        let base = HydraulicSetting {
            supply_pressure_pa: nominal.supply_pressure_pa,
            oil_temperature_c: nominal.oil_temperature_c,
            oil_temperature_band_c: 2.0,
            oil_cleanliness: nominal.oil_cleanliness.clone(),
        };
        let mut settings = Vec::new();
        for c in ["13/11/8", "15/13/10", "17/15/12", "19/17/14", "21/19/16"] {
            settings.push(HydraulicSetting {
                oil_cleanliness: c.into(),
                ..base.clone()
            });
        }
        for p in [14e6, 17.5e6, 24e6, 28e6] {
            settings.push(HydraulicSetting {
                supply_pressure_pa: p,
                ..base.clone()
            });
        }
        for (t, band) in [
            (40.0, 0.0),
            (40.0, 5.0),
            (40.0, 10.0),
            (50.0, 2.0),
            (55.0, 5.0),
        ] {
            settings.push(HydraulicSetting {
                oil_temperature_c: t,
                oil_temperature_band_c: band,
                ..base.clone()
            });
        }
        Self {
            study: StudyConfig::default(),
            target: "sine".into(),
            strategy: Strategy::Modal,
            settings,
            seed: 1,
        }
    }
}

/// The TWR error floor against the hydraulic environment: for each setting, preset B
/// with noise on, the position noise at rest, the run-to-run non-repeatability and the
/// TWR errors after the last update.
pub fn hydraulics_study(
    cfg: &HydraulicsStudyConfig,
    mut progress: impl FnMut(&HydraulicResult),
) -> Result<Vec<HydraulicResult>, CalibError> {
    let target = study::target(&cfg.target, &cfg.study)
        .map_err(|e| CalibError::Measurement(e.to_string()))?;
    let mut out = Vec::new();
    for s in &cfg.settings {
        let mut p = RigParams::preset("B").map_err(|e| CalibError::Measurement(e.to_string()))?;
        p.noise = true;
        p.supply_pressure_pa = s.supply_pressure_pa;
        p.oil_temperature_c = s.oil_temperature_c;
        p.oil_temperature_band_c = s.oil_temperature_band_c;
        p.oil_cleanliness = s.oil_cleanliness.clone();
        p.validate().map_err(CalibError::from_params)?;
        let factor = p
            .hydraulic_noise_factor(p.oil_temperature_c)
            .map_err(CalibError::from_params)?;
        let mut rig = VirtualRig::new(p.clone(), cfg.seed).map_err(CalibError::from_params)?;
        // noise at rest
        let fs = target.fs();
        let n = (10.0 * fs) as usize;
        let zero = twr_core::Signals::from_channels(fs, &["a1", "a2"], vec![vec![0.0; n]; 2])
            .map_err(|e| CalibError::Measurement(e.to_string()))?;
        let r = rig.play(&zero)?;
        let a1 = r
            .by_name("a1_true")
            .map_err(|e| CalibError::Measurement(e.to_string()))?;
        let noise_rms = twr_core::rms(&a1[n / 10..]);
        // repeatability: the target's Z as a drive, played twice
        let z = target.channel(0).to_vec();
        let p_t = target.channel(1).to_vec();
        let d1: Vec<f64> = z.iter().zip(&p_t).map(|(a, b)| a + b).collect();
        let d2: Vec<f64> = z.iter().zip(&p_t).map(|(a, b)| a - b).collect();
        let drive = twr_core::Signals::from_channels(fs, &["a1", "a2"], vec![d1, d2])
            .map_err(|e| CalibError::Measurement(e.to_string()))?;
        let ra = rig.play(&drive)?;
        let rb = rig.play(&drive)?;
        let zz = |r: &twr_core::Signals| -> Vec<f64> {
            let a = r.by_name("a1").unwrap_or(&[]);
            let b = r.by_name("a2").unwrap_or(&[]);
            a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
        };
        let (za, zb) = (zz(&ra), zz(&rb));
        let diff: Vec<f64> = za.iter().zip(&zb).map(|(a, b)| a - b).collect();
        let nonrep = twr_core::rms(&diff) / twr_core::rms(&z).max(1e-300);
        let case = Case {
            target: cfg.target.clone(),
            condition: "B".into(),
            strategy: cfg.strategy,
        };
        let c = run_one(&case, &cfg.study, &target, &p, cfg.seed)?;
        let res = HydraulicResult {
            setting: s.clone(),
            noise_factor: factor,
            bearing_transition_pressure_pa: p.bearing_transition_pressure(p.oil_temperature_c),
            position_noise_rms_m: noise_rms,
            non_repeatability: nonrep,
            twr: Errors::from(&c),
        };
        progress(&res);
        out.push(res);
    }
    Ok(out)
}
