//! The former `twr-iter` crate, kept as a facade: its paths re-exported from the two
//! crates it became, as ripgrep's `grep` crate re-exports its parts, so that code
//! written against `twr_iter::...` keeps compiling.
//!
//! - [`twr_engine`]: the pure engine (identification, inverse, iteration, strategies,
//!   robust mechanisms, limits, the checks of a response's samples);
//! - [`twr_session`]: configuration, session folders, locks, integrity, the run and
//!   offline workflows, and the schema of every file a session writes.
//!
//! New code uses those crates directly. What moved: `session` (the `twr run`
//! workflow) is [`twr_session::run`]; `IterError` is [`twr_engine::EngineError`] in
//! the engine and [`twr_session::SessionError`] in sessions; `OfflineError` is
//! [`twr_session::SessionError`]; `ident::FrfFile` and `session::{Summary, RunInfo}`
//! are in [`twr_session::schema`]; `engine::UpdateRecord` and `robust::LineTrust` are
//! in [`twr_engine::record`]; `run::PlayId` is [`twr_engine::stepper::PlayId`].

pub use twr_engine;
pub use twr_session;

pub use twr_engine::run;
pub use twr_engine::{
    apply, checks, control, engine, ident, inverse, limits, record, robust, schedule, stepper,
    strategy, targets,
};
/// The `twr run` workflow (the former `twr_iter::session`).
pub use twr_session::run as session;
pub use twr_session::{config, integrity, layout, lock, offline, schema};

pub use twr_engine::{
    Action, ControlSpace, Engine, EngineConfig, EngineError, IterConfig, Outcome, PlayId, Player,
    State, StopReason, Strategy, StrategySpec, UpdateRecord,
};
pub use twr_session::{RunConfig, SessionError};
