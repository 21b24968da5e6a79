//! Why an RPC III file could not be read or written: every variant names the file (or
//! the channel being written) and what was found.

use std::path::PathBuf;

use thiserror::Error;
use twr_core::SignalError;

/// Why an RPC III file could not be read or written.
#[derive(Debug, Error)]
pub enum Rpc3Error {
    /// The file system refused.
    #[error("{op} {}: {cause}", path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        #[source]
        cause: std::io::Error,
    },
    /// The file ends before something the header says is there.
    #[error("{file}: file is truncated: {what}: {needed} bytes needed, but the file has {len}")]
    Truncated {
        file: String,
        what: String,
        needed: u64,
        len: u64,
    },
    /// One of the three position-fixed records holds another key.
    #[error("{file}: header record {index} at byte offset {offset} must be {expected}, found key '{found}' = '{value}'")]
    WrongKey {
        file: String,
        index: usize,
        offset: u64,
        expected: &'static str,
        found: String,
        value: String,
    },
    /// A header value is not what its key needs.
    #[error("{file}: {key} = '{value}' (record at byte offset {offset}): {reason}")]
    BadValue {
        file: String,
        key: String,
        value: String,
        offset: u64,
        reason: String,
    },
    /// A key the data cannot be read without is absent.
    #[error("{file}: required key {key} is missing from the header ({num_params} records at byte offsets 0..{header_end}): {reason}")]
    MissingKey {
        file: String,
        key: String,
        num_params: usize,
        header_end: u64,
        reason: String,
    },
    /// A key appears twice.
    #[error("{file}: key {key} appears twice, at byte offsets {first} ('{first_value}') and {second} ('{second_value}')")]
    DuplicateKey {
        file: String,
        key: String,
        first: u64,
        first_value: String,
        second: u64,
        second_value: String,
    },
    /// A header record that is not a key/value pair.
    #[error("{file}: header record {index} at byte offset {offset} is malformed: {reason}")]
    BadRecord {
        file: String,
        index: usize,
        offset: u64,
        reason: String,
    },
    /// The data part of the file is not as large as the header says.
    #[error("{file}: {reason}")]
    SizeMismatch {
        file: String,
        data_offset: u64,
        expected: u64,
        actual: u64,
        reason: String,
    },
    /// A `FLOATING_POINT` sample is NaN or infinite.
    #[error("{file}: channel {channel} ('{name}') sample {index} at byte offset {offset} is {value}, not a finite number")]
    NonFiniteSample {
        file: String,
        channel: usize,
        name: String,
        index: usize,
        offset: u64,
        value: f32,
    },
    /// A value the storage cannot hold, with [`OverflowPolicy::Refuse`](crate::rpc3::OverflowPolicy::Refuse).
    #[error("channel '{channel}' sample {index} = {value} {units} overflows {data_type} storage (largest magnitude {limit} {units} at SCALE {scale}); clip it with the clip option or choose a larger scale")]
    Overflow {
        channel: String,
        units: String,
        index: usize,
        value: f64,
        limit: f64,
        scale: f64,
        data_type: &'static str,
    },
    /// Writer options or file contents that cannot make a valid file.
    #[error("cannot write RPC III: {0}")]
    Unwritable(String),
    /// A header entry that does not fit a record or the code page.
    #[error("cannot write RPC III header entry {key} = '{value}': {reason}")]
    Encode {
        key: String,
        value: String,
        reason: String,
    },
    /// The file's channels do not make a valid [`Signals`](twr_core::Signals) (e.g. two channels share a name).
    #[error("{file}: {cause}")]
    Signals {
        file: String,
        #[source]
        cause: SignalError,
    },
}
