//! The record of one played update: what an update did and how well its response
//! matched (`metrics.json` of a session), and the per-line trust behind it.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The record of one played update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdateRecord {
    /// Update number (1 = first drive).
    pub number: usize,
    /// Stage name of the schedule.
    pub stage: String,
    /// DOFs whose drive this update changed.
    pub updated: Vec<String>,
    /// Relative rms error per DOF as TWR observes it (zero-target DOFs normalised by the
    /// largest target rms of the space), fraction.
    pub errors: BTreeMap<String, f64>,
    /// rms(response) / rms(target) per DOF (zero-target DOFs: by the same reference).
    pub levels: BTreeMap<String, f64>,
    /// rms over the controlled DOFs of `errors`.
    pub error: f64,
    /// Errors in other spaces (e.g. `true`: the true positions), per DOF.
    pub monitors: BTreeMap<String, BTreeMap<String, f64>>,
    /// Factor the limits scaled this drive by (1 if not scaled).
    pub drive_scale: f64,
    /// Robust per-line gains: the trust behind the update computed from this one's
    /// error (absent without `robust.line_gain`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trust: Option<LineTrust>,
    /// Pseudo-damage ratio response/target per controlled DOF, one per slope of
    /// `iteration.damage_slopes` (absent without `iteration.damage_band`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage: Option<BTreeMap<String, Vec<f64>>>,
}

/// The per-line trust behind one update: noise floor, error PSD and the gain applied,
/// per controlled DOF, on the FRF lines inside the inverse band (for the report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineTrust {
    /// DOF names (controlled DOFs).
    pub dofs: Vec<String>,
    /// Line frequencies, Hz.
    pub freq: Vec<f64>,
    /// Multiple coherence of the identification per DOF and line (0-1).
    pub coherence: Vec<Vec<f64>>,
    /// Noise floor (what does not repeat in the SI response) per DOF and line,
    /// unit^2/Hz.
    pub noise_psd: Vec<Vec<f64>>,
    /// PSD of the error the update corrected, per DOF and line, unit^2/Hz: the play's
    /// error or, with [`LineGain::track`](crate::robust::LineGain::track), the tracked estimate of its repeatable part.
    pub error_psd: Vec<Vec<f64>>,
    /// With [`LineGain::track`](crate::robust::LineGain::track), the variance of the tracked estimate per DOF and line
    /// (unit^2/Hz), the `N` of its gains: the noise floor on a line just re-measured,
    /// falling towards `N/n` over `n` plays on a line the updates leave alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate_var: Option<Vec<Vec<f64>>>,
    /// Gain applied to that error per DOF and line (0-1), before `C2` and the back-off
    /// scale.
    pub gain: Vec<Vec<f64>>,
}
