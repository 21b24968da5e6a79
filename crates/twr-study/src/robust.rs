//! The robust study (issue 10): the paper study's cases on a rig with real hydraulics
//! (`lab` physics by default), each strategy run plain (the paper's algorithm) and with
//! twr's robust mechanisms, alone and together, over several seeds. Case ids are
//! `TARGET/CONDITION/STRATEGY/VARIANT/SEED` (e.g. `road/F/two-stage/robust/2`).
//!
//! A case's seed seeds both the SI noise and the rig's noise, so the three seeds are
//! three independent labs' worth of noise on the same rig.

use serde::{Deserialize, Serialize};
use twr_engine::robust::{RobustConfig, VARIANTS};
use twr_engine::Strategy;
use twr_rig::Physics;

use crate::framework::{CaseId, Study};
use crate::paper::CONDITIONS;
use crate::twr::{self, TwrCase, TwrResult, TwrSettings, TARGETS};
use crate::StudyError;

/// Settings of the robust study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustSettings {
    /// TWR settings (target durations, update count; `seed` is replaced by each case's).
    pub twr: TwrSettings,
    /// The rig's physics (default `lab`).
    pub physics: Physics,
    /// Switch the noise on on top of the physics (`lab` has it on anyway).
    pub noise: bool,
    /// Targets, in study order.
    pub targets: Vec<String>,
    /// Shaker conditions, in study order.
    pub conditions: Vec<String>,
    /// Strategies, in study order.
    pub strategies: Vec<Strategy>,
    /// Robust variants (names of [`VARIANTS`]; `plain` is the paper's algorithm).
    pub variants: Vec<String>,
    /// Seeds of the SI and rig noise, one case each.
    pub seeds: Vec<u64>,
}

impl Default for RobustSettings {
    fn default() -> Self {
        Self {
            twr: TwrSettings::default(),
            physics: Physics::Lab,
            noise: false,
            targets: TARGETS.map(String::from).to_vec(),
            conditions: CONDITIONS.map(String::from).to_vec(),
            strategies: Strategy::ALL.to_vec(),
            variants: VARIANTS.map(String::from).to_vec(),
            seeds: vec![1, 2, 3],
        }
    }
}

/// One case's result: the paper study's case fields plus `variant`, `seed`, the
/// errors of the best update (the drive a session hands over) and of the last update's
/// drive played once more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustResult {
    /// The paper study's fields (errors after the last update, per-update errors,
    /// `physics`, `best_update`).
    #[serde(flatten)]
    pub case: TwrResult,
    /// Robust variant (`plain`: the paper's algorithm).
    pub variant: String,
    /// Seed of the SI and rig noise.
    pub seed: u64,
    /// Z error of the best update as TWR observes (fraction).
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub z_error_best: f64,
    /// P error of the best update (by the Z target rms, fraction).
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub p_error_best: f64,
    /// Z error of the last update's drive played again, on the next update's noise
    /// (fraction): `|z_error - z_error_repeat|` is how far one fixed drive's Z error
    /// moves from play to play, the scale below which two cases' errors do not differ.
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub z_error_repeat: f64,
    /// P error (by the Z target rms) of that repeated play.
    #[serde(deserialize_with = "crate::json::f64_or_nan")]
    pub p_error_repeat: f64,
}

/// The study's fields of the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustOutput {
    /// One per case, in case-id order.
    pub cases: Vec<RobustResult>,
}

/// The robust study.
#[derive(Debug, Clone)]
pub struct RobustStudy {
    settings: RobustSettings,
}

struct Parts<'a> {
    target: &'a str,
    condition: &'a str,
    strategy: Strategy,
    variant: &'a str,
    seed: u64,
}

impl RobustStudy {
    fn parts<'a>(&self, id: &'a CaseId) -> Result<Parts<'a>, StudyError> {
        let p = id.parts();
        let [target, condition, strategy, variant, seed] = p.as_slice() else {
            return Err(StudyError::case(
                id,
                "not TARGET/CONDITION/STRATEGY/VARIANT/SEED",
            ));
        };
        Ok(Parts {
            target,
            condition,
            strategy: strategy.parse().map_err(|e| StudyError::case(id, e))?,
            variant,
            seed: seed
                .parse()
                .map_err(|e| StudyError::case(id, format!("seed '{seed}': {e}")))?,
        })
    }
}

#[allow(clippy::ptr_arg)] // a check_list validator of Vec<String>
fn check_variant(v: &String) -> Result<(), StudyError> {
    RobustConfig::variant(v)
        .map(|_| ())
        .map_err(|e| StudyError::Settings(format!("variants: {e}")))
}

impl Study for RobustStudy {
    const NAME: &'static str = "robust";
    type Settings = RobustSettings;
    type Case = RobustResult;
    type Output = RobustOutput;

    fn new(settings: RobustSettings) -> Result<Self, StudyError> {
        settings.twr.validate()?;
        twr::check_list("targets", &settings.targets, twr::check_target)?;
        twr::check_list("conditions", &settings.conditions, twr::check_condition)?;
        twr::check_list("strategies", &settings.strategies, |_| Ok(()))?;
        twr::check_list("variants", &settings.variants, check_variant)?;
        twr::check_list("seeds", &settings.seeds, |_| Ok(()))?;
        Ok(Self { settings })
    }

    fn settings(&self) -> &RobustSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        let s = &self.settings;
        let mut out = Vec::new();
        for t in &s.targets {
            for c in &s.conditions {
                for k in &s.strategies {
                    for v in &s.variants {
                        for seed in &s.seeds {
                            out.push(
                                CaseId::from_parts(&[t, c, k.name(), v, &seed.to_string()])
                                    .expect("validated names"),
                            );
                        }
                    }
                }
            }
        }
        out
    }

    fn run_case(&self, id: &CaseId) -> Result<RobustResult, StudyError> {
        let p = self.parts(id)?;
        let s = &self.settings;
        let tw = TwrSettings {
            seed: p.seed,
            ..s.twr.clone()
        };
        let target = tw.target(p.target)?;
        let params = twr::condition_params(p.condition, s.physics, s.noise)
            .map_err(|e| StudyError::case(id, e))?;
        let robust = RobustConfig::variant(p.variant).map_err(|e| StudyError::case(id, e))?;
        let mut player = twr::virtual_player(params.clone(), p.seed)?;
        let case = TwrCase {
            target_name: p.target,
            target: &target,
            condition: p.condition,
            strategy: p.strategy,
            params: &params,
            pitch_trace: false,
        };
        let (mut r, repeat) = twr::run_twr_repeat(&case, &tw, robust, player.as_mut(), true)
            .map_err(|e| StudyError::case(id, e))?;
        r.physics = Some(s.physics.to_string());
        let best = r
            .best_update
            .and_then(|b| r.iterations.iter().find(|i| i.number == b));
        let (z_error_best, p_error_best) =
            best.map_or((f64::NAN, f64::NAN), |i| (i.z_error, i.p_error));
        Ok(RobustResult {
            case: r,
            variant: p.variant.to_string(),
            seed: p.seed,
            z_error_best,
            p_error_best,
            z_error_repeat: repeat.map_or(f64::NAN, |r| r.z_error),
            p_error_repeat: repeat.map_or(f64::NAN, |r| r.p_error),
        })
    }

    fn assemble(&self, cases: Vec<RobustResult>) -> Result<RobustOutput, StudyError> {
        Ok(RobustOutput { cases })
    }
}
