//! The layout of a header: the sizes of its blocks, records and fields, and the keys
//! the reader interprets.

/// Bytes in a header block.
pub const BLOCK_BYTES: usize = 512;
/// Bytes in a header record (key + value).
pub const RECORD_BYTES: usize = 128;
/// Bytes of a record's key field.
pub const KEY_BYTES: usize = 32;
/// Bytes of a record's value field.
pub const VALUE_BYTES: usize = 96;
/// Records in a header block.
pub const RECORDS_PER_BLOCK: usize = BLOCK_BYTES / RECORD_BYTES;
/// Largest channel count the reader accepts (the format documents up to 256).
pub const MAX_CHANNELS: usize = 65_536;

/// Keys the reader interprets for the whole file; every other key (except the channel
/// keys of existing channels) is kept verbatim in
/// [`Rpc3File::extra`](crate::rpc3::Rpc3File::extra).
pub(crate) const FILE_KEYS: [&str; 12] = [
    "FORMAT",
    "NUM_HEADER_BLOCKS",
    "NUM_PARAMS",
    "FILE_TYPE",
    "DATA_TYPE",
    "DELTA_T",
    "CHANNELS",
    "PTS_PER_FRAME",
    "PTS_PER_GROUP",
    "FRAMES",
    "SAMPLES",
    "INT_FULL_SCALE",
];

/// Per-channel keys the reader interprets (followed by the 1-based channel number).
const CHANNEL_KEYS: [&str; 5] = [
    "DESC.CHAN_",
    "UNITS.CHAN_",
    "SCALE.CHAN_",
    "LOWER_LIMIT.CHAN_",
    "UPPER_LIMIT.CHAN_",
];

/// The channel number `n` of a per-channel key such as `SCALE.CHAN_3`.
pub(crate) fn channel_key_number(key: &str) -> Option<usize> {
    CHANNEL_KEYS.iter().find_map(|p| {
        let rest = key.strip_prefix(p)?;
        if rest.is_empty() || !rest.bytes().all(|b| b.is_ascii_digit()) || rest.starts_with('0') {
            return None;
        }
        rest.parse().ok()
    })
}
