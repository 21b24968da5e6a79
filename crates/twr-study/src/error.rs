//! Why a study, a case or a merge could not be done.
//!
//! Two kinds of message:
//! - a failure (a case that could not run, a file that could not be read or written)
//!   says what was being done, and its cause is the error's [`source`]: the CLI prints
//!   the chain joined by `: ` (`case road/F/modal: rig: ...`), which is the sentence
//!   the user reads;
//! - a refusal ([`StudyError::Settings`], [`StudyError::Refused`]) is one sentence that
//!   names the setting or the file, its value and what is allowed, whole in its own
//!   `Display`; so is a cause that stands inside a sentence ([`StudyError::NotACaseFile`]),
//!   kept typed in its variant.
//!
//! [`source`]: std::error::Error::source

use std::num::ParseIntError;
use std::path::PathBuf;
use thiserror::Error;
use twr_calib::CalibError;
use twr_core::spectra::SpectraError;
use twr_core::{RigError, SignalError};
use twr_engine::EngineError;
use twr_rig::cube6::Cube6Error;
use twr_rig::{RigParamError, SpecError};
use twr_session::SessionError;

/// Why a study, a case or a merge could not be done.
#[derive(Debug, Error)]
pub enum StudyError {
    /// A study setting is wrong (the message names it, its value and what is allowed).
    #[error("study settings: {0}")]
    Settings(String),
    /// A setting the virtual rig refuses (`setting` names it: `condition`,
    /// `environments`, `virtual rig`); the rig's reason is the source.
    #[error("study settings: {setting}")]
    Rig {
        /// The setting.
        setting: &'static str,
        /// The rig's refusal.
        #[source]
        source: Box<RigParamError>,
    },
    /// The rig preset a study is built on does not exist (preset `B` of the hydraulics
    /// study).
    #[error("study settings")]
    Preset(#[source] Box<RigParamError>),
    /// The study's settings or its study file could not be written as JSON (`what`:
    /// `settings`, `study file`).
    #[error("study settings: cannot encode the {what}")]
    Encode {
        /// What was encoded.
        what: &'static str,
        /// The encoder's error.
        #[source]
        source: serde_json::Error,
    },
    /// The settings recorded in a case file are not the study's.
    #[error("study settings: {}: the settings of study '{study}' cannot be read", path.display())]
    RecordedSettings {
        /// The case file.
        path: PathBuf,
        /// The study.
        study: &'static str,
        /// Why they cannot be read.
        #[source]
        source: serde_json::Error,
    },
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
    #[error("case {id}")]
    Case {
        /// The case.
        id: String,
        /// What went wrong.
        #[source]
        source: CaseError,
    },
    /// An input refused on purpose, nothing written: a case file holding another case
    /// or other settings, a merge with missing, duplicated or mixed cases.
    #[error("{0}")]
    Refused(String),
    /// A file or folder could not be read.
    #[error("{}", path.display())]
    Read {
        /// The file or folder.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// A case file could not be written.
    #[error("{}: cannot write the case file", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// A file is not a case file. The decoder's reason stands inside the sentence
    /// (kept typed in `error`, not as the source, which the CLI would print twice).
    #[error(
        "{}: not a twr study case file ({error}); case files are written by `twr study NAME --case ID --json FILE`",
        path.display()
    )]
    NotACaseFile {
        /// The file.
        path: PathBuf,
        /// Why it is not one.
        error: serde_json::Error,
    },
}

impl StudyError {
    /// A failure of case `id` (a [`CaseId`](crate::CaseId)).
    pub fn case(id: &impl std::fmt::Display, e: impl Into<CaseError>) -> StudyError {
        StudyError::Case {
            id: id.to_string(),
            source: e.into(),
        }
    }

    /// The refusal of `setting` by the virtual rig.
    pub(crate) fn rig(setting: &'static str, source: RigParamError) -> StudyError {
        StudyError::Rig {
            setting,
            source: Box::new(source),
        }
    }

    /// The error and its causes as one sentence, joined by `: ` as the CLI prints
    /// them (for a refusal that tells why a file is refused).
    pub(crate) fn sentence(&self) -> String {
        let mut s = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            s.push_str(": ");
            s.push_str(&c.to_string());
            cause = c.source();
        }
        s
    }
}

/// Why a case could not run.
#[derive(Debug, Error)]
pub enum CaseError {
    /// The engine refused or failed (configuration, identification, iteration).
    #[error(transparent)]
    Engine(Box<EngineError>),
    /// A configuration could not be resolved into a session's engine.
    #[error(transparent)]
    Session(Box<SessionError>),
    /// The 2-DOF table's parameters.
    #[error(transparent)]
    Rig(Box<RigParamError>),
    /// The 6-DOF table's parameters.
    #[error(transparent)]
    Cube6(Box<Cube6Error>),
    /// A virtual rig could not be loaded or built.
    #[error(transparent)]
    Spec(Box<SpecError>),
    /// A rig could not play a drive.
    #[error(transparent)]
    Play(#[from] RigError),
    /// A channel is missing or the signals do not fit together.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// A spectrum could not be estimated.
    #[error(transparent)]
    Spectra(#[from] SpectraError),
    /// The calibration procedures' table could not be set up.
    #[error(transparent)]
    Table(Box<CalibError>),
    /// The calibration procedures failed.
    #[error("calibration")]
    Calibration(#[source] Box<CalibError>),
    /// A TWR run of the calibration study (`when`: `before`, `after`) failed.
    #[error("TWR {when} calibration")]
    Calibrated {
        /// Before or after the procedures.
        when: &'static str,
        /// What went wrong.
        #[source]
        source: Box<CaseError>,
    },
    /// A case result could not pass through its JSON text.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// The id is not made of the study's parts (`expected` names them, e.g.
    /// `TARGET/CONDITION/STRATEGY`).
    #[error("not {expected}")]
    NotAnId {
        /// The parts the study's ids have.
        expected: &'static str,
    },
    /// The id's parts name no case of the study (`what`: `case`, `environment`).
    #[error("no such {what}")]
    NoSuch {
        /// What was looked for.
        what: &'static str,
    },
    /// The seed part of an id is not a number.
    #[error("seed '{seed}'")]
    Seed {
        /// The part.
        seed: String,
        /// Why it is not a seed.
        #[source]
        source: ParseIntError,
    },
    /// The rig of a 6-DOF case is not a 6-DOF table.
    #[error("rig {rig}: not a 6-DOF table")]
    NotCube6 {
        /// The rig's name.
        rig: String,
    },
    /// The 6-DOF table's Jacobian has no inverse.
    #[error("the table's Jacobian is singular")]
    SingularJacobian,
    /// The table's accelerometers do not see every rotation.
    #[error("the table accelerometers are collinear: a rotation is unseen")]
    CollinearAccelerometers,
    /// The quarter-car preset carries no quarter car.
    #[error("preset cube6-qc has no quarter car")]
    NoQuarterCar,
    /// The quarter car's road could not be scaled to the target peak.
    #[error("the quarter car's spindle peak did not settle on the road's scale")]
    PeakUnsettled,
    /// The run played no update, so there is no response to evaluate.
    #[error("no update was played")]
    NoUpdatePlayed,
}

/// The engine's, the rig's, the spec's and the 6-DOF parameters' errors are large: a
/// case error boxes them, so that a `Result` of it stays small.
macro_rules! boxed_from {
    ($($t:ty => $v:ident),* $(,)?) => {
        $(impl From<$t> for CaseError {
            fn from(e: $t) -> Self {
                CaseError::$v(Box::new(e))
            }
        })*
    };
}

boxed_from!(
    EngineError => Engine,
    SessionError => Session,
    RigParamError => Rig,
    Cube6Error => Cube6,
    SpecError => Spec,
);

#[cfg(test)]
mod tests {
    use super::{CaseError, StudyError};
    use crate::framework::CaseId;
    use twr_engine::Strategy;
    use twr_rig::RigParams;

    /// A failure says what was being done; its causes follow as its sources, typed,
    /// and read as one sentence the way the CLI prints them.
    #[test]
    fn a_case_failure_reads_as_its_chain_of_causes() {
        let id = CaseId::from_parts(&["sine", "F", "zigzag"]).unwrap();
        let engine = "zigzag".parse::<Strategy>().unwrap_err();
        let want = format!("case sine/F/zigzag: {engine}");
        let e = StudyError::case(&id, engine);
        assert_eq!(e.to_string(), "case sine/F/zigzag");
        assert_eq!(e.sentence(), want);
        let cause = std::error::Error::source(&e).expect("the case's cause");
        assert!(matches!(
            cause.downcast_ref::<CaseError>(),
            Some(CaseError::Engine(_))
        ));
        let nested = StudyError::case(
            &id,
            CaseError::Calibrated {
                when: "before",
                source: Box::new(CaseError::NoUpdatePlayed),
            },
        );
        assert_eq!(
            nested.sentence(),
            "case sine/F/zigzag: TWR before calibration: no update was played"
        );
    }

    /// A setting the rig refuses names the setting, then the rig's reason.
    #[test]
    fn a_refused_condition_names_the_setting_and_the_rigs_reason() {
        let rig = RigParams::preset("G").unwrap_err();
        let reason = rig.to_string();
        let e = StudyError::rig("condition", rig);
        assert_eq!(e.to_string(), "study settings: condition");
        assert_eq!(e.sentence(), format!("study settings: condition: {reason}"));
        assert!(reason.contains("'G'"), "{reason}");
    }
}
