//! The kind of a time-history file, from its extension.

use std::path::Path;

use crate::error::FormatError;

/// The file kinds twr reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// CSV (`.csv`).
    Csv,
    /// MTS RPC III (`.rsp`, `.drv`, `.tim`).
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
