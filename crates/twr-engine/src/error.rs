//! The engine's errors: typed, each keeping the error it comes from as its source.
//!
//! The engine does no I/O, so none of these is about a file: the sessions crate wraps
//! them in its own error, beside its I/O and parse errors.

use thiserror::Error;
use twr_core::{RigError, SignalError};

use crate::limits::Violation;

/// A configuration value that cannot make sense, or that does not fit the rig, the
/// target or another value.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("configuration: {message}")]
pub struct ConfigError {
    /// The configuration key at fault, as a TOML path (`si.band`, `iteration.pad_s`,
    /// `strategy`, `space.normalise`, ...); empty where no one key is (e.g. a target
    /// with no samples).
    pub key: String,
    /// The whole sentence: the key, its value, and what is allowed.
    pub message: String,
}

impl ConfigError {
    /// The error of `key` (see [`ConfigError::key`]), told by `message`.
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            message: message.into(),
        }
    }
}

/// Why the engine could not go on.
#[derive(Debug, Error)]
pub enum EngineError {
    /// A configuration value is wrong (the message names it and what is allowed).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The rig refused a drive or failed to play it.
    #[error("rig: {0}")]
    Rig(#[from] RigError),
    /// The rig's response is not of the length the engine played.
    #[error("rig: the response has {response} samples, the target {target}")]
    ResponseLength {
        /// Samples of the response.
        response: usize,
        /// Samples of the (padded) target, which every drive has.
        target: usize,
    },
    /// The rig's response lacks a channel the control space observes.
    #[error("rig: response lacks an observed channel: {0}")]
    ResponseChannel(#[source] SignalError),
    /// A numerical step failed (`what` names it: "target PSD", "FRF estimate", ...).
    #[error("numerics: {what}: {source}")]
    Numerics {
        /// The step that failed.
        what: String,
        /// The error of the numerical routine.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A time history was malformed.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// An identification drive exceeds the drive limits and was not played: a refusal
    /// (the command line exits with code 3).
    #[error("the SI drive was not played: {} (lower si.level or raise the limits)", list(.violations))]
    SiOverLimits {
        /// Each channel over its limit.
        violations: Vec<Violation>,
    },
    /// The engine was asked for a step out of order (a caller's mistake, not the
    /// user's: "step needs a state that has proposed a drive").
    #[error("configuration: {0}")]
    OutOfOrder(&'static str),
}

fn list(violations: &[Violation]) -> String {
    let items: Vec<String> = violations.iter().map(ToString::to_string).collect();
    items.join("; ")
}

impl EngineError {
    /// A failed numerical step `what`, keeping the routine's error as the source.
    pub fn numerics(
        what: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        EngineError::Numerics {
            what: what.into(),
            source: source.into(),
        }
    }

    /// True for an input refused on purpose with nothing played (exit code 3).
    pub fn is_refusal(&self) -> bool {
        matches!(self, EngineError::SiOverLimits { .. })
    }
}

/// A player or observer that cannot fail.
impl From<std::convert::Infallible> for EngineError {
    fn from(e: std::convert::Infallible) -> Self {
        match e {}
    }
}

/// [`ConfigError`] of `key` as an [`EngineError`], for `return Err(config(..))`.
pub fn config(key: impl Into<String>, message: impl Into<String>) -> EngineError {
    EngineError::Config(ConfigError::new(key, message))
}
