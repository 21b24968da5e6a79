//! Why a report could not be made.

use thiserror::Error;
use twr_study::summary::SummaryError;

/// Why a report could not be made.
#[derive(Debug, Error)]
pub enum ReportError {
    /// A file could not be read or written, or its content is wrong.
    #[error("{path}: {message}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A figure could not be drawn.
    #[error("figure '{figure}': {message}")]
    Plot {
        /// Figure id.
        figure: String,
        /// Backend message.
        message: String,
    },
    /// An option is wrong.
    #[error("{0}")]
    Options(String),
    /// The study file at `path` is not one of the paper's cases (the message says
    /// why, whole: the CLI prints it as it is).
    #[error("{path}: {error}")]
    Study {
        /// The file.
        path: String,
        /// Why it is not a study file.
        error: SummaryError,
    },
    /// A study's JSON in memory is not one of the paper's cases.
    #[error(transparent)]
    Summary(#[from] SummaryError),
}
