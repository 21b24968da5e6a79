//! Reading and writing session files: JSON and CSV bytes, atomic writes, synced files
//! and durable renames. Every write of a session goes through here, so that every
//! error names its file and keeps the operating system's error as its source.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use twr_core::Signals;

use crate::error::{io_at, json_at, SessionError};

/// `v` as the pretty JSON every session file holds (`what`: the file, for the error).
pub fn json_bytes<T: Serialize>(v: &T, what: &str) -> Result<Vec<u8>, SessionError> {
    serde_json::to_vec_pretty(v).map_err(json_at(Path::new(what)))
}

/// `s` as the CSV text [`twr_formats::csv::write_csv`] writes.
pub fn csv_bytes(s: &Signals) -> Vec<u8> {
    let mut v = Vec::new();
    twr_formats::csv::write_csv_to(&mut v, s).expect("writing to memory");
    v
}

/// Reads the JSON file at `path`.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, SessionError> {
    let text = std::fs::read_to_string(path).map_err(io_at(path))?;
    serde_json::from_str(&text).map_err(json_at(path))
}

/// Writes `bytes` to `path` atomically (a temporary file in the same folder, renamed).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SessionError> {
    twr_formats::atomic::write_bytes_atomic(path, bytes).map_err(io_at(path))
}

/// Writes `v` as pretty JSON to `path` atomically.
pub fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), SessionError> {
    let bytes = serde_json::to_vec_pretty(v).map_err(json_at(path))?;
    write_atomic(path, &bytes)
}

/// Reads a time history (units converted to SI).
pub fn read_sig(path: &Path) -> Result<Signals, SessionError> {
    Ok(twr_formats::read_signals(path, None)?)
}

/// Writes a time history atomically, in the format its extension names.
pub fn write_sig(path: &Path, s: &Signals) -> Result<(), SessionError> {
    Ok(twr_formats::write_signals(path, s)?)
}

/// Creates the folder `path` and its parents.
pub fn mkdir(path: &Path) -> Result<(), SessionError> {
    std::fs::create_dir_all(path).map_err(io_at(path))
}

/// Writes `bytes` to a new file at `path` (its folders created) and syncs it to disk:
/// a staged file of a step, renamed into place later.
pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), SessionError> {
    if let Some(p) = path.parent() {
        mkdir(p)?;
    }
    let mut f = std::fs::File::create(path).map_err(io_at(path))?;
    f.write_all(bytes).map_err(io_at(path))?;
    f.sync_all().map_err(io_at(path))
}

/// Renames `from` to `to` and makes the rename durable: the folder that holds `to` (and
/// the one `from` left, when it is another) is synced, so that the rename survives a
/// power cut ([`twr_formats::atomic`] states what is assumed of the file system).
pub fn rename_durably(from: &Path, to: &Path) -> Result<(), SessionError> {
    twr_formats::atomic::rename_durably(from, to).map_err(io_at(to))
}

/// Syncs the folder `dir`, making the entries created, renamed or removed in it
/// durable.
pub fn sync_dir(dir: &Path) -> Result<(), SessionError> {
    twr_formats::atomic::sync_dir(dir).map_err(io_at(dir))
}
