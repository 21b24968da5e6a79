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
//! - [`cube`]: the paper's table 1 on the virtual 6-DOF CUBE;
//! - [`registry`]: the studies by name (what `twr study merge` dispatches on);
//! - [`summary`]: the cases of a study file of the paper's cases as a report reads
//!   them;
//! - `error`: [`StudyError`] and [`CaseError`], why a study, a case or a merge failed.

pub mod calibration;
pub mod cube;
mod error;
pub mod framework;
pub mod hydraulics;
mod json;
mod memo;
pub mod paper;
pub mod registry;
pub mod robust;
pub mod summary;
pub mod twr;

pub use error::{CaseError, StudyError};
pub use framework::{
    find_case, list_cases, merge_as, read_case_file, run_case_file, run_whole, CaseFile, CaseId,
    CaseOutcome, RawCaseFile, Study, Whole, TWR_VERSION,
};
pub use registry::{merge_files, MergeOutcome, STUDIES};
