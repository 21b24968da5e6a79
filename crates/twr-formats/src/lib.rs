//! Time-history file formats of twr, chosen by extension: CSV (`.csv`), MTS RPC III
//! (`.rsp`, `.drv`, `.tim`) and universal files (`.uff`, `.unv`).
//!
//! This is the edge of the program: files may carry engineering units (mm, deg, g,
//! kN, bar), which are converted to SI on reading ([`units`]); writes go to a temporary
//! file in the target's folder and are renamed into place, so a failed write never
//! leaves a partial file.
//!
//! FRFs and time responses go to and from Universal File Format dataset 58 ([`uff`]), the
//! exchange format of modal and test software (`.uff`, `.unv`: time histories read and
//! written whole, in memory).
//!
//! Records of any length are read block by block with [`stream::TimeHistoryReader`]
//! (and written with [`csv::CsvWriter`] and [`rpc3::Rpc3Writer`]); the in-memory
//! [`read_signals`] is its user, so each format has one parser.

pub mod atomic;
pub mod csv;
pub mod rpc3;
pub mod stream;
pub mod uff;
pub mod units;

use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::Signals;

/// Why a time-history file could not be read or written.
#[derive(Debug, Error)]
pub enum FormatError {
    #[error(transparent)]
    Csv(#[from] csv::CsvError),
    #[error(transparent)]
    Rpc3(#[from] rpc3::Rpc3Error),
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error(
        "{path}: unknown time-history extension '{ext}' (use .csv, .rsp, .drv, .tim, .uff or .unv)"
    )]
    Extension { path: PathBuf, ext: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    /// A folder given where a time history was expected (read as a file, it fails deep
    /// in the CSV reader as "line 0: Is a directory").
    #[error("{path} is a directory, not a time-history file")]
    Directory { path: PathBuf },
}

/// The file kinds twr reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Csv,
    Rpc3,
    /// Universal File Format dataset 58 time responses (`.uff`, `.unv`; read and written
    /// whole, in memory).
    Uff,
}

/// The kind of a time-history file, from its extension (a folder is refused as one,
/// whatever its name).
pub fn kind_of(path: &Path) -> Result<Kind, FormatError> {
    if path.is_dir() {
        return Err(FormatError::Directory {
            path: path.to_path_buf(),
        });
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "csv" => Ok(Kind::Csv),
        "rsp" | "drv" | "tim" => Ok(Kind::Rpc3),
        "uff" | "unv" => Ok(Kind::Uff),
        _ => Err(FormatError::Extension {
            path: path.to_path_buf(),
            ext,
        }),
    }
}

/// Reads a time history (any supported kind), converting known units to SI.
/// `fs` (Hz) is needed for a CSV without a `time` column, and must agree with the
/// file's own rate where it has one.
pub fn read_signals(path: &Path, fs: Option<f64>) -> Result<Signals, FormatError> {
    stream::TimeHistoryReader::open(path, fs, stream::Units::Si)?.read_all()
}

/// The sample rate (Hz) of a time history, from its header alone (a CSV's first rows):
/// what [`read_signals`] would give, without reading the record.
pub fn sample_rate(path: &Path, fs: Option<f64>) -> Result<f64, FormatError> {
    Ok(
        stream::TimeHistoryReader::open(path, fs, stream::Units::Si)?
            .header()
            .fs,
    )
}

/// Writes a time history (kind by extension) atomically. Values are written in the SI
/// units `Signals` carries.
pub fn write_signals(path: &Path, s: &Signals) -> Result<(), FormatError> {
    match kind_of(path)? {
        Kind::Csv => csv::write_csv(path, s),
        Kind::Rpc3 => {
            let file = rpc3::Rpc3File::from_signals(s, &rpc3::Rpc3WriteOptions::default())?;
            rpc3::write_rpc3(path, &file)?;
            Ok(())
        }
        Kind::Uff => write_uff(path, s, uff::Encoding::Ascii),
    }
}

/// Writes a time history as a universal file atomically, one dataset 58 time response
/// per channel, as text or binary (58b: little-endian doubles, 8 bytes a value against
/// the text's 20.25, and every bit of each value).
pub fn write_uff(path: &Path, s: &Signals, encoding: uff::Encoding) -> Result<(), FormatError> {
    let invalid = |e: uff::UffError| FormatError::Invalid {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let functions = uff::from_signals(s).map_err(invalid)?;
    let bytes = uff::encode_as(&functions, encoding).map_err(invalid)?;
    atomic::write_bytes_atomic(path, &bytes).map_err(|cause| FormatError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// Reads the time responses of a universal file (`.uff`, `.unv`) whole.
pub(crate) fn read_uff(path: &Path) -> Result<uff::TimeRecord, FormatError> {
    let invalid = |message: String| FormatError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|cause| FormatError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let parsed = uff::parse_bytes(&bytes).map_err(|e| invalid(e.to_string()))?;
    drop(bytes);
    let binary = parsed
        .iter()
        .any(|(f, e)| f.function_type == uff::TIME_RESPONSE && *e == uff::Encoding::Binary);
    let mut record =
        uff::time_record(parsed.into_iter().map(|(f, _)| f).collect()).map_err(invalid)?;
    record.binary = binary;
    Ok(record)
}

fn check_rate(path: &Path, file_fs: f64, given: f64) -> Result<(), FormatError> {
    if ((file_fs - given) / given).abs() > 1e-6 {
        return Err(FormatError::Invalid {
            path: path.to_path_buf(),
            message: format!("the file's sample rate is {file_fs} Hz but --fs says {given} Hz"),
        });
    }
    Ok(())
}
