//! The TWR engine of twr: system identification, regularised inverse, drive iteration,
//! the strategies of the paper (section 4) and their generalisations, twr's robust
//! mechanisms, drive limits and the checks a response must pass.
//!
//! The engine is pure: it sees a rig only through [`twr_core::Rig`] (wrapped as a
//! [`run::Player`]) and does no file, terminal or network I/O, so it can be tested,
//! benchmarked and embedded anywhere. Sessions (configuration files, folders, locks,
//! checksums) are the `twr-session` crate's.
//!
//! Modules, from the inside out (each uses only those above it in this list):
//! - [`error`]: [`EngineError`], [`ConfigError`];
//! - [`control`]: the control space (DOFs from observed channels, drives from DOF
//!   drives); [`limits`]: drive limits; [`schedule`]: update schedules as data;
//!   [`targets`]: built-in targets; [`apply`]: applying a MIMO kernel to records of
//!   any length; [`record`]: the record of one update;
//! - [`ident`]: SI drives, the FRF, the SI report; [`inverse`]: the per-line
//!   regularised inverse; [`robust`]: twr's robust mechanisms;
//! - [`engine`]: the pure state machine (`start`, `step`: next drive from a response);
//! - [`strategy`]: the paper's strategies and their generalisations, as engines;
//! - [`stepper`]: the whole procedure driven from outside; [`run`]: the loop over a
//!   [`run::Player`] with a [`run::Observer`];
//! - [`checks`]: what a response must pass before a step takes it (plausibility
//!   against the FRF, alignment of a recording, flat tops), without the files.

pub mod apply;
pub mod checks;
pub mod control;
pub mod engine;
pub mod error;
pub mod ident;
pub mod inverse;
pub mod limits;
pub mod record;
pub mod robust;
pub mod run;
pub mod schedule;
pub mod stepper;
pub mod strategy;
pub mod targets;

pub use control::ControlSpace;
pub use engine::{Action, Engine, EngineConfig, IterConfig, State, StopReason};
pub use error::{ConfigError, EngineError};
pub use record::UpdateRecord;
pub use run::{Outcome, Player};
pub use stepper::PlayId;
pub use strategy::{Strategy, StrategySpec};
