//! The cases of a study file of the paper's cases, as a report reads them: per case
//! its target, condition and strategy, its errors after the last update, whether it
//! diverged, how many updates it played and its pitch trace.
//!
//! The paper study ([`TwrResult`] cases) and the robust study (the same fields
//! flattened, plus its own) write these fields; a study file of an older twr (no
//! `stop`, `iterations` a count) has them too. A field a file leaves out, or writes as
//! `null` (a non-finite error), reads as `None`: the report shows it as missing. The
//! study's own types stay the schema; this is the part of it a reader needs, kept
//! beside [`TwrResult`] so that the two cannot drift apart (the tests read one as the
//! other).

use serde::Deserialize;
use serde_json::Value;
use thiserror::Error;

use crate::json::count_or_list;
use crate::twr::PitchTrace;
#[cfg(doc)]
use crate::twr::TwrResult;

/// One case of the study file (a [`TwrResult`] as read back).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CaseSummary {
    /// Target name (`sine`, `road`).
    pub target: String,
    /// Shaker condition (a virtual-rig preset: `B`, `C`, `D`, `E`, `E-prime`, `F`).
    pub condition: String,
    /// Strategy (`nonmodal`, `modal`, `modal-z`, `two-stage`).
    pub strategy: String,
    /// Relative rms error of Z as TWR observes it (fraction).
    pub z_error: Option<f64>,
    /// Relative rms error of P, relative to the Z target level (fraction).
    pub p_error: Option<f64>,
    /// Z error of the true positions (fraction).
    #[serde(default)]
    pub z_error_true: Option<f64>,
    /// P error of the true positions (fraction).
    #[serde(default)]
    pub p_error_true: Option<f64>,
    /// The iteration diverged.
    #[serde(default)]
    pub diverged: bool,
    /// Updates played: the study writes `iterations` as the list of its updates; a
    /// plain count is read too.
    #[serde(default, deserialize_with = "count_or_list")]
    pub iterations: Option<usize>,
    /// The pitch of the last update over a short window (paper figure 13), where the
    /// study recorded it.
    #[serde(default)]
    pub pitch_trace: Option<PitchTrace>,
}

/// The cases of a study file (its other fields are the reader's to show as they are).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StudySummary {
    /// The cases, in the file's order.
    pub cases: Vec<CaseSummary>,
}

/// Why a JSON value is not a study file of the paper's cases.
#[derive(Debug, Error)]
pub enum SummaryError {
    /// The value lacks a field of the cases, or has one of the wrong type (the
    /// decoder's message names it).
    #[error("not a study file: {0}")]
    NotAStudyFile(serde_json::Error),
    /// The file has no case to report.
    #[error("the study has no cases")]
    NoCases,
}

impl StudySummary {
    /// The cases of the study file `v` (as `twr study paper --json` writes it, or
    /// `serde_json::to_value` of a study's output in memory); refused when it has none.
    pub fn from_value(v: &Value) -> Result<StudySummary, SummaryError> {
        let s = StudySummary::deserialize(v).map_err(SummaryError::NotAStudyFile)?;
        if s.cases.is_empty() {
            return Err(SummaryError::NoCases);
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::{StudySummary, SummaryError};
    use crate::robust::RobustResult;
    use crate::twr::{Iteration, PitchTrace, TwrResult};
    use serde_json::json;

    fn case() -> TwrResult {
        TwrResult {
            target: "sine".into(),
            condition: "F".into(),
            strategy: "modal-z".into(),
            z_error: 1.25e-4,
            p_error: 7.75e-3,
            z_error_true: 1.5e-4,
            // not finite: written as null
            p_error_true: f64::NAN,
            diverged: true,
            stop: "complete".into(),
            iterations: (1..=3)
                .map(|number| Iteration {
                    number,
                    dof: "Z".into(),
                    z_error: 1e-3,
                    p_error: 1e-2,
                })
                .collect(),
            pitch_trace: Some(PitchTrace {
                fs_hz: 1024.0,
                start_s: 9.5,
                p_m: vec![1e-6, -2e-6],
            }),
            physics: Some("lab".into()),
            best_update: Some(2),
        }
    }

    /// The summary reads the study's own case as it writes it, field for field, so
    /// the two types cannot drift apart.
    #[test]
    fn a_study_case_reads_as_its_summary() {
        let file = json!({ "study": "paper", "cases": [case()] });
        let s = StudySummary::from_value(&file).unwrap();
        let c = &s.cases[0];
        let want = case();
        assert_eq!(
            (c.target.as_str(), c.condition.as_str(), c.strategy.as_str()),
            ("sine", "F", "modal-z")
        );
        assert_eq!(c.z_error, Some(want.z_error));
        assert_eq!(c.p_error, Some(want.p_error));
        assert_eq!(c.z_error_true, Some(want.z_error_true));
        assert_eq!(c.p_error_true, None, "NaN is written as null");
        assert!(c.diverged);
        assert_eq!(c.iterations, Some(3));
        assert_eq!(c.pitch_trace, want.pitch_trace);
        // The robust study's cases carry the same fields, flattened.
        let robust = RobustResult {
            case: case(),
            variant: "robust".into(),
            seed: 2,
            z_error_best: 1e-4,
            p_error_best: 1e-3,
            z_error_repeat: 1e-4,
            p_error_repeat: 1e-3,
        };
        let s = StudySummary::from_value(&json!({ "cases": [robust] })).unwrap();
        assert_eq!(s.cases[0].p_error, Some(7.75e-3));
        assert_eq!(s.cases[0].iterations, Some(3));
    }

    #[test]
    fn a_file_without_cases_or_of_other_cases_is_refused() {
        let e = StudySummary::from_value(&json!({ "cases": [] })).unwrap_err();
        assert!(matches!(e, SummaryError::NoCases), "{e}");
        assert_eq!(e.to_string(), "the study has no cases");
        let e = StudySummary::from_value(&json!({ "cases": [{ "name": "sdof" }] })).unwrap_err();
        assert!(matches!(e, SummaryError::NotAStudyFile(_)), "{e}");
        assert!(
            e.to_string()
                .starts_with("not a study file: missing field `target`"),
            "{e}"
        );
    }
}
