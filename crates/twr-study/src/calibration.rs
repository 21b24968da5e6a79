//! The paper's dual approach measured: each condition calibrated by the procedures of
//! section 3 (twr-calib, through the table's channels, with measurement noise), then
//! every target and strategy run by TWR before and after. Case ids are
//! `CONDITION/TARGET/STRATEGY` (e.g. `E/sine/modal-z`), in the order conditions,
//! targets, strategies of the settings.
//!
//! A case runs its condition's calibration itself (seeded, so every case of a
//! condition finds the same correction); within one process the calibration is
//! computed once per condition and shared.

use serde::{Deserialize, Serialize};
use twr_calib::all::{calibrate_all, AllOptions};
use twr_calib::VirtualTable;
use twr_engine::Strategy;
use twr_rig::{ControllerSettings, RigParams, VirtualRig};

use crate::error::{CaseError, StudyError};
use crate::framework::{CaseId, Study};
use crate::json::f64_or_nan;
use crate::memo::Memo;
use crate::twr::{self, TwrCase, TwrResult, TwrSettings, TARGETS};

/// Settings of the calibration study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationSettings {
    /// TWR settings (as the paper study's).
    pub twr: TwrSettings,
    /// Conditions (virtual-rig presets), in study order.
    pub conditions: Vec<String>,
    /// Targets (`sine`, `road`), in study order.
    pub targets: Vec<String>,
    /// Strategies, in study order.
    pub strategies: Vec<Strategy>,
    /// Measurement noise on during the calibration (the TWR runs use the preset's, off).
    pub calibration_noise: bool,
    /// Tune the PID loops too (paper 3.6).
    pub tune_pid: bool,
    /// Seed of the calibration's noise.
    pub calibration_seed: u64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            twr: TwrSettings::default(),
            conditions: ["C", "D", "E", "F"].map(String::from).to_vec(),
            targets: TARGETS.map(String::from).to_vec(),
            strategies: Strategy::ALL.to_vec(),
            calibration_noise: true,
            tune_pid: true,
            calibration_seed: 1,
        }
    }
}

/// TWR errors of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Errors {
    /// Relative rms error of Z as TWR observes it.
    #[serde(deserialize_with = "f64_or_nan")]
    pub z_error: f64,
    /// Relative rms error of P (by the Z target rms) as TWR observes it.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_error: f64,
    /// The same on the true positions.
    #[serde(deserialize_with = "f64_or_nan")]
    pub z_error_true: f64,
    /// The same on the true positions.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_error_true: f64,
    /// True when the iteration diverged.
    pub diverged: bool,
}

impl From<&TwrResult> for Errors {
    fn from(c: &TwrResult) -> Self {
        Errors {
            z_error: c.z_error,
            p_error: c.p_error,
            z_error_true: c.z_error_true,
            p_error_true: c.p_error_true,
            diverged: c.diverged,
        }
    }
}

/// The settings the procedures found for a condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correction {
    /// Condition.
    pub condition: String,
    /// Settings before.
    pub before: ControllerSettings,
    /// Settings after.
    pub after: ControllerSettings,
    /// Span mismatch measured, %.
    #[serde(deserialize_with = "f64_or_nan")]
    pub span_mismatch_pct: f64,
    /// Valve-loop mismatch measured, %.
    #[serde(deserialize_with = "f64_or_nan")]
    pub valve_mismatch_pct: f64,
    /// LVDT mismatch measured, %.
    #[serde(deserialize_with = "f64_or_nan")]
    pub lvdt_mismatch_pct: f64,
    /// Offset measured, % of d/2.
    #[serde(deserialize_with = "f64_or_nan")]
    pub offset_pct_of_half_spacing: f64,
}

/// One case of the study file: a target, a condition, a strategy, before and after.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// The result of one case: the case and its condition's correction (the study file
/// lists each condition's correction once).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationCaseResult {
    /// The case.
    pub case: CalibrationCase,
    /// The correction of its condition.
    pub correction: Correction,
}

/// The study's fields of the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOutput {
    /// Corrections per condition, in study order.
    pub corrections: Vec<Correction>,
    /// Cases, in case-id order.
    pub cases: Vec<CalibrationCase>,
}

/// A condition's calibration: the correction and the corrected rig.
#[derive(Debug)]
struct Calibrated {
    correction: Correction,
    after: RigParams,
}

/// The calibration study.
#[derive(Debug)]
pub struct CalibrationStudy {
    settings: CalibrationSettings,
    calibrated: Memo<String, Calibrated>,
}

impl CalibrationStudy {
    /// Calibrates `condition` (all procedures, the paper's order) on a table with the
    /// settings' measurement noise.
    fn calibrate(&self, condition: &str) -> Result<Calibrated, CaseError> {
        let s = &self.settings;
        let p = RigParams::preset(condition)?;
        let mut calib = p.clone();
        calib.noise = s.calibration_noise;
        let mut table = VirtualTable::new(calib, s.calibration_seed)
            .map_err(|e| CaseError::Table(Box::new(e)))?;
        let rep = calibrate_all(&mut table, &AllOptions::default(), s.tune_pid)
            .map_err(|e| CaseError::Calibration(Box::new(e)))?;
        Ok(Calibrated {
            after: p.with_settings(&rep.settings_after),
            correction: Correction {
                condition: condition.into(),
                before: rep.settings_before,
                after: rep.settings_after,
                span_mismatch_pct: rep.span.before.mismatch_pct,
                valve_mismatch_pct: rep.valve.before.mismatch_pct,
                lvdt_mismatch_pct: rep.lvdt.mismatch_pct,
                offset_pct_of_half_spacing: rep.offset.offset_pct_of_half_spacing,
            },
        })
    }

    /// The TWR run of `case` on a fresh rig of its parameters (`when`: before or
    /// after the calibration, for the message of a failure).
    fn twr(&self, case: &TwrCase<'_>, when: &'static str) -> Result<TwrResult, CaseError> {
        let s = &self.settings.twr;
        let run = || -> Result<TwrResult, CaseError> {
            let rig = VirtualRig::new(case.params.clone(), s.seed)?;
            let mut player = twr::sequential_player(rig);
            Ok(twr::run_twr(case, s, player.as_mut())?)
        };
        run().map_err(|e| CaseError::Calibrated {
            when,
            source: Box::new(e),
        })
    }
}

impl Study for CalibrationStudy {
    const NAME: &'static str = "calibration";
    type Settings = CalibrationSettings;
    type Case = CalibrationCaseResult;
    type Output = CalibrationOutput;

    fn new(settings: CalibrationSettings) -> Result<Self, StudyError> {
        settings.twr.validate()?;
        twr::check_list("conditions", &settings.conditions, twr::check_condition)?;
        twr::check_list("targets", &settings.targets, twr::check_target)?;
        twr::check_list("strategies", &settings.strategies, |_| Ok(()))?;
        Ok(Self {
            settings,
            calibrated: Memo::default(),
        })
    }

    fn settings(&self) -> &CalibrationSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        let s = &self.settings;
        let mut out = Vec::new();
        for c in &s.conditions {
            for t in &s.targets {
                for k in &s.strategies {
                    out.push(CaseId::from_parts(&[c, t, k.name()]).expect("validated names"));
                }
            }
        }
        out
    }

    fn run_case(&self, id: &CaseId) -> Result<CalibrationCaseResult, StudyError> {
        let p = id.parts();
        let [condition, target_name, strategy] = p.as_slice() else {
            return Err(StudyError::case(
                id,
                CaseError::NotAnId {
                    expected: "CONDITION/TARGET/STRATEGY",
                },
            ));
        };
        let strategy: Strategy = strategy.parse().map_err(|e| StudyError::case(id, e))?;
        let cal = self
            .calibrated
            .get_or_try(&condition.to_string(), || self.calibrate(condition))
            .map_err(|e| StudyError::case(id, e))?;
        let target = self.settings.twr.target(target_name)?;
        let before_params = RigParams::preset(condition).map_err(|e| StudyError::case(id, e))?;
        let case = |params| TwrCase {
            target_name,
            target: &target,
            condition,
            strategy,
            params,
            pitch_trace: false,
        };
        let before = self
            .twr(&case(&before_params), "before")
            .map_err(|e| StudyError::case(id, e))?;
        let after = self
            .twr(&case(&cal.after), "after")
            .map_err(|e| StudyError::case(id, e))?;
        Ok(CalibrationCaseResult {
            case: CalibrationCase {
                target: target_name.to_string(),
                condition: condition.to_string(),
                strategy: strategy.name().into(),
                before: Errors::from(&before),
                after: Errors::from(&after),
            },
            correction: cal.correction.clone(),
        })
    }

    fn assemble(&self, cases: Vec<CalibrationCaseResult>) -> Result<CalibrationOutput, StudyError> {
        let mut corrections: Vec<Correction> = Vec::new();
        for c in &cases {
            match corrections
                .iter()
                .find(|k| k.condition == c.correction.condition)
            {
                None => corrections.push(c.correction.clone()),
                // Every case of a condition ran the same seeded calibration; different
                // corrections mean the case files did not come from one study.
                // (compared as JSON: a NaN measurement equals itself there)
                Some(k)
                    if serde_json::to_value(k).ok() != serde_json::to_value(&c.correction).ok() =>
                {
                    return Err(StudyError::Refused(format!(
                        "the cases of condition {} carry different corrections",
                        k.condition
                    )))
                }
                Some(_) => {}
            }
        }
        Ok(CalibrationOutput {
            corrections,
            cases: cases.into_iter().map(|c| c.case).collect(),
        })
    }
}
