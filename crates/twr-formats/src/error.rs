//! The error of reading or writing a time history, whatever its kind.
//!
//! Every message names the file. An error that has a cause keeps it as its
//! [`source`](std::error::Error::source) (an [`std::io::Error`] with its
//! [`kind`](std::io::Error::kind), a [`UffError`], a [`SignalError`]) and also says it in
//! its own message, so that `to_string` is the whole sentence; a printer of the source
//! chain skips a cause whose text the message already ends with.

use std::path::PathBuf;

use thiserror::Error;
use twr_core::SignalError;

use crate::csv::CsvError;
use crate::rpc3::Rpc3Error;
use crate::uff::UffError;

/// Why a time-history file could not be read or written.
#[derive(Debug, Error)]
pub enum FormatError {
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error(transparent)]
    Rpc3(#[from] Rpc3Error),
    /// The file system refused reading or writing `path`.
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    #[error(
        "{path}: unknown time-history extension '{ext}' (use .csv, .rsp, .drv, .tim, .uff or .unv)"
    )]
    Extension { path: PathBuf, ext: String },
    /// A file that twr reads but whose content cannot be used (a sample rate out of
    /// range, or against `--fs`).
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// A universal file that is malformed, holds no record twr can read, or a record
    /// that a universal file cannot hold.
    #[error("{path}: {cause}")]
    Uff {
        path: PathBuf,
        #[source]
        cause: UffError,
    },
    /// The file's channels do not make a sound record (two share a name, a value
    /// overflows once converted to SI, ...).
    #[error("{path}: {cause}")]
    Signals {
        path: PathBuf,
        #[source]
        cause: SignalError,
    },
    /// A folder given where a time history was expected (read as a file, it fails deep
    /// in the CSV reader as "line 0: Is a directory").
    #[error("{path} is a directory, not a time-history file")]
    Directory { path: PathBuf },
}
