//! Time-history file formats of twr, chosen by extension: CSV (`.csv`), MTS RPC III
//! (`.rsp`, `.drv`, `.tim`) and universal files (`.uff`, `.unv`).
//!
//! This is the edge of the program: files may carry engineering units (mm, deg, g,
//! kN, bar), which are converted to SI on reading ([`units`]); writes go to a temporary
//! file in the target's folder, fsynced, renamed into place and the folder fsynced
//! ([`atomic`]), so a failed write never leaves a partial file and a finished one
//! survives a power cut.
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
mod error;
mod kind;
pub mod rpc3;
pub mod stream;
pub mod uff;
pub mod units;

use std::path::Path;

use twr_core::Signals;

pub use error::FormatError;
pub use kind::{kind_of, Kind};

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
        Kind::Csv => Ok(csv::write_csv(path, s)?),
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
    let unwritable = |cause| FormatError::Uff {
        path: path.to_path_buf(),
        cause,
    };
    let functions = uff::from_signals(s).map_err(unwritable)?;
    let bytes = uff::encode_as(&functions, encoding).map_err(unwritable)?;
    atomic::write_bytes_atomic(path, &bytes).map_err(|cause| FormatError::Io {
        path: path.to_path_buf(),
        cause,
    })
}
