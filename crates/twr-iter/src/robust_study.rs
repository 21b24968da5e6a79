//! One case of the robust study (issue 10, `twr study robust`): a paper-study case with
//! a robust variant and a seed. The rig (its physics and noise) is the caller's: it
//! hands a [`Player`] on the case's condition, built with the case's seed.

use serde::{Deserialize, Serialize};
use twr_core::Signals;

use crate::robust::RobustConfig;
use crate::run::Player;
use crate::strategy::Strategy;
use crate::study::{self, Case, CaseResult, StudyConfig};
use crate::IterError;

/// One case: condition, target, strategy, robust variant, seed.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobustCase {
    /// `sine` or `road`.
    pub target: String,
    /// Shaker condition (B, C, D, E, E-prime, F).
    pub condition: String,
    /// Strategy.
    pub strategy: Strategy,
    /// A name of [`crate::robust::VARIANTS`] (`plain`: the paper's algorithm).
    pub variant: String,
    /// Seed of the SI noise (the rig's noise should be seeded with it too).
    pub seed: u64,
}

/// The result: the paper study's case fields plus `variant`, `seed` and the best
/// update (the drive a robust run hands over).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustCaseResult {
    /// The paper study's fields (errors after the last update, per-update errors).
    #[serde(flatten)]
    pub case: CaseResult,
    /// Robust variant.
    pub variant: String,
    /// Seed.
    pub seed: u64,
    /// Update with the lowest combined error.
    pub best_update: Option<usize>,
    /// Z error of the best update as TWR observes (fraction).
    pub z_error_best: f64,
    /// P error of the best update (by the Z target rms, fraction).
    pub p_error_best: f64,
}

/// Runs `case` with the study settings `cfg` (its engine's robust and seed replaced by
/// the case's) on `player`, for `target_zp` (channels Z, P).
pub fn run_robust_case(
    case: &RobustCase,
    cfg: &StudyConfig,
    target_zp: &Signals,
    player: &mut dyn Player,
) -> Result<RobustCaseResult, IterError> {
    let mut cfg = cfg.clone();
    cfg.engine.robust = RobustConfig::variant(&case.variant)?;
    cfg.engine.seed = case.seed;
    let pc = Case {
        target: case.target.clone(),
        condition: case.condition.clone(),
        strategy: case.strategy,
    };
    let r = study::run_case(&pc, &cfg, target_zp, player)?;
    // The best update by the engine's combined error over the controlled DOFs, reported
    // in Z, P as the study's other fields are.
    let best = best_by_combined(&r, case.strategy);
    let (zb, pb) = best
        .and_then(|b| r.iterations.iter().find(|i| i.number == b))
        .map_or((f64::NAN, f64::NAN), |i| (i.z_error, i.p_error));
    Ok(RobustCaseResult {
        case: r,
        variant: case.variant.clone(),
        seed: case.seed,
        best_update: best,
        z_error_best: zb,
        p_error_best: pb,
    })
}

/// The update with the lowest rms of the controlled DOFs' errors (Z alone for
/// `modal-z`; Z and P otherwise, which for `nonmodal` stands in for its actuator DOFs).
fn best_by_combined(r: &CaseResult, strategy: Strategy) -> Option<usize> {
    let comb = |z: f64, p: f64| match strategy {
        Strategy::ModalZ => z,
        _ => (z * z + p * p).sqrt(),
    };
    r.iterations
        .iter()
        .min_by(|a, b| comb(a.z_error, a.p_error).total_cmp(&comb(b.z_error, b.p_error)))
        .map(|i| i.number)
}
