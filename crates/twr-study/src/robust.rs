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

use crate::error::{CaseError, StudyError};
use crate::framework::{CaseId, Study};
use crate::paper::PaperSettings;
use crate::twr::{self, Grid, GridParts, TableCase, TwrResult, TwrSettings};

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
        // The paper study's cases, on lab physics.
        let paper = PaperSettings::default();
        Self {
            twr: paper.twr,
            physics: Physics::Lab,
            noise: paper.noise,
            targets: paper.targets,
            conditions: paper.conditions,
            strategies: paper.strategies,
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

impl RobustOutput {
    /// The cases of `target`, `condition`, `strategy` and `variant` (one per seed).
    pub fn cases_of(
        &self,
        target: &str,
        condition: &str,
        strategy: Strategy,
        variant: &str,
    ) -> Vec<&RobustResult> {
        self.cases
            .iter()
            .filter(|r| {
                r.case.target == target
                    && r.case.condition == condition
                    && r.case.strategy == strategy.name()
                    && r.variant == variant
            })
            .collect()
    }
}

/// The robust study.
#[derive(Debug, Clone)]
pub struct RobustStudy {
    settings: RobustSettings,
}

/// The parts of a case id the robust study adds to the grid's.
struct Extra<'a> {
    variant: &'a str,
    seed: u64,
}

/// The shape of the robust study's case ids.
const ID: &str = "TARGET/CONDITION/STRATEGY/VARIANT/SEED";

impl RobustStudy {
    /// The grid of the settings' targets, conditions and strategies.
    fn grid(&self) -> Grid<'_> {
        let s = &self.settings;
        Grid::new(&s.targets, &s.conditions, &s.strategies)
    }

    /// The parts of `id`: the grid's, then the variant and the seed.
    fn parts<'a>(id: &'a [&'a str]) -> Result<(GridParts<'a>, Extra<'a>), CaseError> {
        let grid = Grid::parts(id, ID)?;
        let [.., variant, seed] = *id else {
            return Err(CaseError::NotAnId { expected: ID });
        };
        let seed = seed.parse().map_err(|source| CaseError::Seed {
            seed: seed.to_string(),
            source,
        })?;
        Ok((grid, Extra { variant, seed }))
    }
}

/// Refuses a variant that is not one of [`VARIANTS`]. The engine's refusal is a
/// sentence naming the allowed variants, and the settings' refusal says it whole.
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
        let study = Self { settings };
        let s = &study.settings;
        study.grid().validate(&s.twr)?;
        twr::check_list("variants", &s.variants, check_variant)?;
        twr::check_list("seeds", &s.seeds, |_| Ok(()))?;
        Ok(study)
    }

    fn settings(&self) -> &RobustSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        let s = &self.settings;
        let mut out = Vec::new();
        for [t, c, k] in self.grid().cases() {
            for v in &s.variants {
                for seed in &s.seeds {
                    out.push(
                        CaseId::from_parts(&[t, c, k, v, &seed.to_string()])
                            .expect("validated names"),
                    );
                }
            }
        }
        out
    }

    fn run_case(&self, id: &CaseId) -> Result<RobustResult, StudyError> {
        let parts = id.parts();
        let (p, extra) = Self::parts(&parts).map_err(|e| StudyError::case(id, e))?;
        let s = &self.settings;
        let tw = TwrSettings {
            seed: extra.seed,
            ..s.twr.clone()
        };
        let mut table = TableCase::new(id, &p, &tw, s.physics, s.noise)?;
        let robust = RobustConfig::variant(extra.variant).map_err(|e| StudyError::case(id, e))?;
        let (case, player) = table.case(&p, false);
        let (mut r, repeat) = twr::run_twr_repeat(&case, &tw, robust, player, true)
            .map_err(|e| StudyError::case(id, e))?;
        r.physics = Some(s.physics.to_string());
        let best = r
            .best_update
            .and_then(|b| r.iterations.iter().find(|i| i.number == b));
        let (z_error_best, p_error_best) =
            best.map_or((f64::NAN, f64::NAN), |i| (i.z_error, i.p_error));
        Ok(RobustResult {
            case: r,
            variant: extra.variant.to_string(),
            seed: extra.seed,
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
