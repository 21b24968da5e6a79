//! MTS RPC III time-history files (`.rsp`, `.drv`, `.tim`): reader and writer.
//!
//! # The format
//!
//! A file is a header of 512-byte blocks followed by binary data. Each block holds four
//! 128-byte records; a record is a 32-byte key and a 96-byte value, NUL-padded text
//! (Windows-1252). The first three records are, in this order, `FORMAT`,
//! `NUM_HEADER_BLOCKS` and `NUM_PARAMS` (the number of records in use); the others may come
//! in any order. Data follow the header: `CHANNELS` channels stored *demultiplexed* in
//! groups of `PTS_PER_GROUP` points (one group of channel 1, then the same group of
//! channel 2, ...), a group being a whole number of frames of `PTS_PER_FRAME` points.
//! `FRAMES` frames are stored; the last group is padded to its full size by the writers
//! this module knows (MTS, nCode), though a file that stops right after its last frame is
//! accepted too. `SHORT_INTEGER` data (16-bit) are in counts: a value is `count ×
//! SCALE.CHAN_n`; `FLOATING_POINT` data (32-bit IEEE) are the values themselves (peers
//! ignore `SCALE.CHAN_n` for them, and so does this module).
//!
//! RPC III counts time in whole frames. To carry a record whose length is not a multiple
//! of a frame, the writer pads the last frame with the last value (as peers do) and writes
//! the true length in the key `SAMPLES`, which the Python `rpc3-file` package writes and
//! reads the same way; a reader that does not know it sees the padded frame.
//!
//! # Units
//!
//! Values come back as stored × scale, in the units the file names (`UNITS.CHAN_n`, e.g.
//! `mm`, `N`, `m/s^2`), which are kept as written. Converting them to SI is the caller's
//! decision.
//!
//! # Robustness
//!
//! Everything the reader does not understand is an [`Rpc3Error`] that names the file, the
//! key, its value and the byte offset of its record. Sizes from the header are checked
//! against the real file size before anything is allocated, with checked arithmetic.
//!
//! # Streaming
//!
//! [`Rpc3Reader`] reads the header, then one group at a time, and [`Rpc3Writer`] writes
//! one group at a time and the header's counts last: a file of any length is read or
//! written in the memory of one group. The in-memory [`parse_rpc3`], [`read_rpc3`],
//! [`encode_rpc3`] and [`write_rpc3`] are their users: one parser, one encoder.

mod build;
mod encode;
mod error;
mod file;
mod layout;
mod parse;
mod text;

use std::io::BufReader;
use std::path::Path;

use crate::atomic::write_bytes_atomic;

pub use build::{
    auto_scale, channel_entry, default_extra, peak_from, OverflowPolicy, Rpc3WriteOptions,
    DEFAULT_INT_FULL_SCALE, MAX_COUNT,
};
pub use encode::{encode_rpc3, Rpc3Writer};
pub use error::Rpc3Error;
pub use file::{DataType, Rpc3Channel, Rpc3Data, Rpc3File, Rpc3Header};
pub use layout::{
    BLOCK_BYTES, KEY_BYTES, MAX_CHANNELS, RECORDS_PER_BLOCK, RECORD_BYTES, VALUE_BYTES,
};
pub use parse::{parse_rpc3, Rpc3Reader};

/// Opens an RPC III file for streaming: its header is read and checked, the samples
/// are read group by group ([`Rpc3Reader::append_group`]).
pub fn open_rpc3(path: &Path) -> Result<Rpc3Reader<BufReader<std::fs::File>>, Rpc3Error> {
    let io = |cause| Rpc3Error::Io {
        op: "reading",
        path: path.to_path_buf(),
        cause,
    };
    let f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    Rpc3Reader::new(
        BufReader::with_capacity(1 << 20, f),
        len,
        &path.display().to_string(),
    )
}

/// Reads an RPC III time-history file.
pub fn read_rpc3(path: &Path) -> Result<Rpc3File, Rpc3Error> {
    parse::read_all(open_rpc3(path)?)
}

/// Writes an RPC III file atomically: the file is written to a temporary file in the
/// same directory, which is then renamed over `path` (an existing file is replaced).
pub fn write_rpc3(path: &Path, file: &Rpc3File) -> Result<(), Rpc3Error> {
    // Encoded in memory first: every check passes before the file system is touched.
    let bytes = encode_rpc3(file)?;
    write_bytes_atomic(path, &bytes).map_err(|cause| Rpc3Error::Io {
        op: "writing",
        path: path.to_path_buf(),
        cause,
    })
}
