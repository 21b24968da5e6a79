//! Parameter studies of twr: the virtual rig (twr-rig) and the TWR engine (twr-iter)
//! composed, as lists of independent cases.
//!
//! A study ([`Study`]) is a named list of cases, each with a stable, human-readable id
//! ([`CaseId`], e.g. `road/F/two-stage`), run by a pure function of (study settings,
//! case id) that returns the case's result, and an assembly that puts the results in
//! the study's canonical order. A whole run is literally "run every case (in parallel),
//! merge" ([`run_whole`]); one case can be run on its own into a case file
//! ([`run_case_file`], idempotent) and case files merged ([`merge_files`]) into exactly
//! the bytes a whole run writes. That is the contract of DESIGN.md "Beyond one machine":
//! Slurm job arrays or HyperQueue run the cases unchanged.
//!
//! - [`framework`]: the [`Study`] trait, case files, whole runs, merging;
//! - [`twr`]: the one place that builds engines and runs a TWR case on the virtual
//!   table (settings shared by every study, targets, the per-case result);
//! - [`paper`]: the paper's section 5 study (conditions x strategies x targets);
//! - [`calibration`]: TWR before and after the paper's section 3 calibration;
//! - [`hydraulics`]: the TWR error floor against the hydraulic environment (3.1);
//! - [`robust`]: the paper's cases on `lab` physics, plain and robust, over seeds;
//! - [`registry`]: the studies by name (what `twr study merge` dispatches on).

pub mod calibration;
pub mod cube;
pub mod framework;
pub mod hydraulics;
mod json;
mod memo;
pub mod paper;
pub mod registry;
pub mod robust;
pub mod twr;

pub use framework::{
    find_case, list_cases, merge_as, read_case_file, run_case_file, run_whole, CaseFile, CaseId,
    CaseOutcome, RawCaseFile, Study, Whole, TWR_VERSION,
};
pub use registry::{merge_files, MergeOutcome, STUDIES};

use thiserror::Error;

/// Why a study, a case or a merge could not be done.
#[derive(Debug, Error)]
pub enum StudyError {
    /// A study setting is wrong (the message names it, its value and what is allowed).
    #[error("study settings: {0}")]
    Settings(String),
    /// A case id the study does not have.
    #[error("study '{study}' has no case '{id}' ({hint})")]
    UnknownCase {
        /// The study.
        study: String,
        /// The id asked for.
        id: String,
        /// What is allowed (a few ids, or how to list them).
        hint: String,
    },
    /// A case failed while running.
    #[error("case {id}: {message}")]
    Case {
        /// The case.
        id: String,
        /// What went wrong.
        message: String,
    },
    /// An input refused on purpose, nothing written: a case file holding another case
    /// or other settings, a merge with missing, duplicated or mixed cases.
    #[error("{0}")]
    Refused(String),
    /// A file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl StudyError {
    /// A failure of case `id`.
    pub fn case(id: &CaseId, e: impl std::fmt::Display) -> StudyError {
        StudyError::Case {
            id: id.to_string(),
            message: e.to_string(),
        }
    }
}
