//! The TWR engine of twr: system identification, regularised inverse, drive iteration,
//! the four strategies of the paper (section 4) and sessions.
//!
//! The engine sees a rig only through [`twr_core::Rig`] (wrapped as a [`run::Player`]).
//! Layers, from the inside out:
//! - [`control`]: the control space (DOFs from observed channels, drives from DOF drives);
//! - [`ident`]: SI drives, H1 FRF, SI report; [`inverse`]: the per-line regularised
//!   inverse; [`apply`]: applying it to records of any length;
//! - [`schedule`]: update schedules as data; [`limits`]: drive limits;
//! - [`engine`]: the pure state machine (`start`, `step`: next drive from a response);
//! - [`run`]: the loop that plays drives on a rig; [`strategy`]: the paper's strategies;
//! - [`targets`]: built-in targets; [`session`]: folder persistence (the only module
//!   with file I/O) and `twr run`.
//!
//! The paper's section 5 study composes this engine with the virtual rig: crate
//! `twr-study`.

pub mod apply;
pub mod config;
pub mod control;
pub mod engine;
pub mod ident;
pub mod inverse;
pub mod limits;
pub mod offline;
pub mod recorded;
pub mod robust;
pub mod run;
pub mod run_index;
pub mod schedule;
pub mod session;
pub mod stepper;
pub mod strategy;
pub mod targets;

use thiserror::Error;

pub use config::RunConfig;
pub use control::ControlSpace;
pub use engine::{Action, Engine, EngineConfig, IterConfig, State, StopReason, UpdateRecord};
pub use run::{Outcome, PlayId, Player};
pub use strategy::{Strategy, StrategySpec};

/// Why the engine could not proceed.
#[derive(Debug, Error)]
pub enum IterError {
    /// A configuration value is wrong (the message names it and what is allowed).
    #[error("configuration: {0}")]
    Config(String),
    /// The rig refused a drive or returned something unusable.
    #[error("rig: {0}")]
    Rig(String),
    /// A numerical step failed.
    #[error("numerics: {0}")]
    Numerics(String),
    /// A time history was malformed.
    #[error(transparent)]
    Signal(#[from] twr_core::SignalError),
    /// An input refused on purpose, with nothing changed (the message names the file,
    /// key or value and why); the command line exits with code 3.
    #[error("{0}")]
    Refused(String),
    /// Another process writes the session folder (its lock is held); nothing was
    /// changed; the command line exits with code 3.
    #[error("{dir}: the session is being written by another process ({holder}); wait for it to finish, then try again")]
    Locked {
        /// The session folder.
        dir: String,
        /// The holder as its lock file names it (pid and command line).
        holder: String,
    },
    /// A time history could not be read (the message names the file, and the line or
    /// byte offset).
    #[error(transparent)]
    Format(#[from] twr_formats::FormatError),
    /// A session file could not be read or written.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// A session file that could not be read or written: [`IterError::Io`] naming `path`.
pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> IterError {
    IterError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

impl IterError {
    /// True for an input refused on purpose with nothing changed (exit code 3).
    pub fn is_refusal(&self) -> bool {
        matches!(self, IterError::Refused(_) | IterError::Locked { .. })
    }
}

impl From<twr_core::RigError> for IterError {
    fn from(e: twr_core::RigError) -> Self {
        IterError::Rig(e.to_string())
    }
}
