//! The errors of sessions: the engine's and the configuration's, file errors that keep
//! the `io::Error` (or the parser's error) as their source with the path, and
//! [`Refusal`]s: inputs refused on purpose with nothing changed, told apart by type.

use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::SignalError;
use twr_engine::checks::{Rejected, Rejection};
use twr_engine::{ConfigError, EngineError};
use twr_formats::FormatError;

/// Why an input was refused on purpose, with nothing changed (the command line exits
/// with code 3). The message says the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// A response failed one of the engine's checks of its samples (alignment,
    /// clipping, a dead channel, the drive given back, not the rig's answer, off
    /// scale, a mis-scaled identification).
    Response(Rejected),
    /// A response file that cannot be read as a time history.
    Unreadable,
    /// A response without a channel the session needs, or in another unit, at another
    /// rate or of another length than its drive.
    Mismatch,
    /// A response accepted before (byte-identical, or the same data).
    Duplicate,
    /// A response last modified before the drive it should answer was written.
    Stale,
    /// The drive file awaiting a response was changed since twr wrote it.
    DriveChanged,
    /// A file of the session differs from its index (edited, truncated, replaced), or
    /// the index from its seal.
    Edited,
    /// A file the session's index lists is missing.
    Missing,
    /// A session file no twr writes (an FRF with NaN, a state of another update, an
    /// unreadable commit list).
    Corrupt,
    /// The session's `config.toml` changed since it was recorded.
    ConfigChanged,
    /// Another process writes the session folder.
    Locked,
    /// The output folder already holds files, or is a file.
    Occupied,
    /// The folder is another kind of session (an offline one given to `twr run
    /// --resume`).
    WrongKind,
    /// The session has stopped: no drive awaits a response.
    Stopped,
    /// A drive over the drive limits, which was not played.
    OverLimits,
    /// Nothing to take back, or a step that kept no undo record.
    NotUndoable,
}

impl Refusal {
    /// The refusal's name in JSON and in Python (`duplicate`, `stale`,
    /// `response-clipped`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Refusal::Response(r) => match r {
                Rejected::Misaligned => "response-misaligned",
                Rejected::NonFinite => "response-non-finite",
                Rejected::DeadChannel => "response-dead-channel",
                Rejected::Clipped => "response-clipped",
                Rejected::DriveGivenBack => "response-is-the-drive",
                Rejected::NotTheRigsAnswer => "response-implausible",
                Rejected::OffScale => "response-off-scale",
                Rejected::SiScale => "response-si-scale",
            },
            Refusal::Unreadable => "unreadable",
            Refusal::Mismatch => "mismatch",
            Refusal::Duplicate => "duplicate",
            Refusal::Stale => "stale",
            Refusal::DriveChanged => "drive-changed",
            Refusal::Edited => "edited",
            Refusal::Missing => "missing",
            Refusal::Corrupt => "corrupt",
            Refusal::ConfigChanged => "config-changed",
            Refusal::Locked => "locked",
            Refusal::Occupied => "occupied",
            Refusal::WrongKind => "wrong-kind",
            Refusal::Stopped => "stopped",
            Refusal::OverLimits => "over-limits",
            Refusal::NotUndoable => "not-undoable",
        }
    }
}

/// Why a session command could not proceed.
#[derive(Debug, Error)]
pub enum SessionError {
    /// A configuration value is wrong (the message names the key and what is allowed).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The engine could not go on.
    #[error(transparent)]
    Engine(EngineError),
    /// A time history was malformed.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// A time-history file could not be read or written (the message names the file,
    /// and the line or byte offset).
    #[error(transparent)]
    Format(#[from] FormatError),
    /// A session file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A session's JSON file could not be parsed or written.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: serde_json::Error,
    },
    /// A configuration text could not be parsed as TOML, or written as TOML.
    #[error("{}: {source}", path.display())]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's or the writer's error (`toml::de::Error`, `toml::ser::Error`).
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A folder that is not a session of the kind the command works on (no
    /// `config.toml`, no `offline.json`), or a state of another format.
    #[error("{}: {reason}", path.display())]
    NotASession {
        /// The folder or file.
        path: PathBuf,
        /// What is missing and what to do.
        reason: String,
    },
    /// An input refused on purpose, nothing changed (exit code 3).
    #[error("{message}")]
    Refused {
        /// Which refusal.
        refusal: Refusal,
        /// The whole sentence: the file, the value, why, and what to do.
        message: String,
    },
    /// Another process writes the session folder (its lock is held); nothing was
    /// changed (exit code 3).
    #[error("{}: the session is being written by another process ({holder}); wait for it to finish, then try again", dir.display())]
    Locked {
        /// The session folder.
        dir: PathBuf,
        /// The holder as its lock file names it (pid and command line).
        holder: String,
    },
    /// A test hook stopped the step at a chosen point (feature `fault-injection`).
    #[error("{}: simulated failure {at}", path.display())]
    Simulated {
        /// The staging folder.
        path: PathBuf,
        /// Where.
        at: String,
    },
}

impl From<EngineError> for SessionError {
    /// The engine's configuration errors are configuration errors here too.
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Config(c) => SessionError::Config(c),
            other => SessionError::Engine(other),
        }
    }
}

impl From<std::convert::Infallible> for SessionError {
    fn from(e: std::convert::Infallible) -> Self {
        match e {}
    }
}

impl From<twr_core::RigError> for SessionError {
    fn from(e: twr_core::RigError) -> Self {
        SessionError::Engine(EngineError::Rig(e))
    }
}

impl SessionError {
    /// The refusal this is, if it is one: an input refused on purpose with nothing
    /// changed (the command line exits with code 3).
    pub fn refusal(&self) -> Option<Refusal> {
        match self {
            SessionError::Refused { refusal, .. } => Some(*refusal),
            SessionError::Locked { .. } => Some(Refusal::Locked),
            SessionError::Engine(e) if e.is_refusal() => Some(Refusal::OverLimits),
            _ => None,
        }
    }

    /// True for an input refused on purpose with nothing changed (exit code 3).
    pub fn is_refusal(&self) -> bool {
        self.refusal().is_some()
    }

    /// The configuration error this is, if it is one.
    pub fn as_config(&self) -> Option<&ConfigError> {
        match self {
            SessionError::Config(c) | SessionError::Engine(EngineError::Config(c)) => Some(c),
            _ => None,
        }
    }
}

/// A [`SessionError::Refused`] of kind `refusal`, told by `message`.
pub fn refused(refusal: Refusal, message: impl Into<String>) -> SessionError {
    SessionError::Refused {
        refusal,
        message: message.into(),
    }
}

/// The refusal of the response file `file`: `FILE: refused: REASON (the session is
/// unchanged)`.
pub fn refused_response(refusal: Refusal, file: &Path, reason: impl AsRef<str>) -> SessionError {
    refused(
        refusal,
        format!(
            "{}: refused: {} (the session is unchanged)",
            file.display(),
            reason.as_ref()
        ),
    )
}

/// An engine check's rejection of the response file `file`, as a refusal.
pub fn rejected(file: &Path, r: Rejection) -> SessionError {
    refused_response(Refusal::Response(r.kind), file, r.reason)
}

/// The I/O error `source` of `path`.
pub fn io_error(path: &Path, source: std::io::Error) -> SessionError {
    SessionError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// `|e| io_error(path, e)`, for `map_err`.
pub fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> SessionError + '_ {
    move |source| io_error(path, source)
}

/// `|e| SessionError::Json { .. }` of `path`, for `map_err`.
pub fn json_at(path: &Path) -> impl FnOnce(serde_json::Error) -> SessionError + '_ {
    move |source| SessionError::Json {
        path: path.to_path_buf(),
        source,
    }
}

/// `|e| SessionError::Toml { .. }` of `path`, for `map_err`.
pub fn toml_at<E>(path: &Path) -> impl FnOnce(E) -> SessionError + '_
where
    E: std::error::Error + Send + Sync + 'static,
{
    move |source| SessionError::Toml {
        path: path.to_path_buf(),
        source: Box::new(source),
    }
}

/// A [`ConfigError`] of `key`, told by `message`, as a [`SessionError`].
pub fn config(key: impl Into<String>, message: impl Into<String>) -> SessionError {
    SessionError::Config(ConfigError::new(key, message))
}
