//! The reader: header records, checked sizes, demultiplexed groups, one group at a
//! time from any byte source ([`Rpc3Reader`]); [`parse_rpc3`] is its in-memory user.

use std::collections::HashMap;
use std::io::Read;

use super::error::Rpc3Error;
use super::file::{DataType, Rpc3Channel, Rpc3Data, Rpc3File, Rpc3Header};
use super::layout::{
    channel_key_number, BLOCK_BYTES, FILE_KEYS, KEY_BYTES, MAX_CHANNELS, RECORDS_PER_BLOCK,
    RECORD_BYTES,
};
use super::text::{decode_cp1252, parse_int, parse_real};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Endian {
    Little,
    Big,
}

struct Record {
    key: String,
    value: String,
    offset: u64,
}

/// The header records of a file, indexed by key, with what the errors about them name.
struct Header<'a> {
    file: &'a str,
    records: Vec<Record>,
    index: HashMap<String, usize>,
    /// `NUM_HEADER_BLOCKS`.
    blocks: u64,
    /// Byte offset of the end of the header (the start of the data).
    header_end: u64,
}

/// The error of a record whose value is not what its key needs.
fn bad_value(file: &str, r: &Record, reason: impl Into<String>) -> Rpc3Error {
    Rpc3Error::BadValue {
        file: file.to_string(),
        key: r.key.clone(),
        value: r.value.clone(),
        offset: r.offset,
        reason: reason.into(),
    }
}

/// The header's sizes and storage, as read and checked from its interpreted keys.
struct Geometry {
    data_type: DataType,
    /// `CHANNELS`.
    channels: usize,
    /// `DELTA_T`, s.
    delta_t: f64,
    /// `PTS_PER_FRAME`.
    ppf: u64,
    /// `PTS_PER_GROUP`.
    ppg: u64,
    /// `FRAMES`, and the byte offset of its record.
    frames: u64,
    frames_offset: u64,
    /// Points stored per channel, `FRAMES x PTS_PER_FRAME`.
    stored: u64,
    /// Valid points per channel (`SAMPLES`, else `stored`).
    valid: u64,
    int_full_scale: Option<i32>,
}

/// Where the samples lie: the number of groups, and whether the last one is whole
/// (the standard) or cut after its last frame.
struct DataExtent {
    groups: u64,
    whole_groups: bool,
}

impl Header<'_> {
    fn get(&self, key: &str) -> Option<&Record> {
        self.index.get(key).map(|&i| &self.records[i])
    }

    fn bad(&self, r: &Record, reason: impl Into<String>) -> Rpc3Error {
        bad_value(self.file, r, reason)
    }

    fn missing(&self, key: &str, reason: &str) -> Rpc3Error {
        Rpc3Error::MissingKey {
            file: self.file.to_string(),
            key: key.to_string(),
            num_params: self.records.len(),
            header_end: self.header_end,
            reason: reason.to_string(),
        }
    }

    fn required(&self, key: &str, reason: &str) -> Result<&Record, Rpc3Error> {
        self.get(key).ok_or_else(|| self.missing(key, reason))
    }

    /// An integer in `lo..=hi`.
    fn int_in(&self, r: &Record, lo: i64, hi: i64) -> Result<i64, Rpc3Error> {
        let v = parse_int(&r.value).ok_or_else(|| self.bad(r, "not an integer"))?;
        if v < lo || v > hi {
            return Err(self.bad(r, format!("must be between {lo} and {hi}")));
        }
        Ok(v)
    }

    fn real(&self, r: &Record) -> Result<f64, Rpc3Error> {
        parse_real(&r.value).ok_or_else(|| self.bad(r, "not a finite number"))
    }

    fn opt_real(&self, key: &str) -> Result<Option<f64>, Rpc3Error> {
        self.get(key).map(|r| self.real(r)).transpose()
    }

    /// Adds record `r` at `i`, refusing a key that is there already.
    fn insert(&mut self, i: usize, r: Record) -> Result<(), Rpc3Error> {
        if let Some(&j) = self.index.get(&r.key) {
            let f = &self.records[j];
            return Err(Rpc3Error::DuplicateKey {
                file: self.file.to_string(),
                key: r.key,
                first: f.offset,
                first_value: f.value.clone(),
                second: r.offset,
                second_value: r.value,
            });
        }
        self.index.insert(r.key.clone(), i);
        self.records.push(r);
        Ok(())
    }

    /// `FILE_TYPE`, when given, must be `TIME_HISTORY`.
    fn check_file_type(&self) -> Result<(), Rpc3Error> {
        match self.get("FILE_TYPE") {
            Some(r) if r.value != "TIME_HISTORY" => {
                Err(self.bad(r, "only TIME_HISTORY files are read"))
            }
            _ => Ok(()),
        }
    }

    /// `DATA_TYPE` (`SHORT_INTEGER` when absent).
    fn data_type(&self) -> Result<DataType, Rpc3Error> {
        match self.get("DATA_TYPE") {
            None => Ok(DataType::ShortInteger),
            Some(r) => match r.value.as_str() {
                "SHORT_INTEGER" => Ok(DataType::ShortInteger),
                "FLOATING_POINT" => Ok(DataType::FloatingPoint),
                _ => Err(self.bad(
                    r,
                    "unknown DATA_TYPE (known: SHORT_INTEGER, FLOATING_POINT)",
                )),
            },
        }
    }

    /// `CHANNELS`: 1 to [`MAX_CHANNELS`].
    fn channel_count(&self) -> Result<usize, Rpc3Error> {
        let r = self.required("CHANNELS", "the number of channels")?;
        let channels = parse_int(&r.value).ok_or_else(|| self.bad(r, "not an integer"))?;
        if channels < 1 {
            return Err(self.bad(r, "a file needs at least one channel"));
        }
        if channels > MAX_CHANNELS as i64 {
            return Err(self.bad(r, format!("more than {MAX_CHANNELS} channels")));
        }
        Ok(channels as usize)
    }

    /// `DELTA_T`, s: positive.
    fn delta_t(&self) -> Result<f64, Rpc3Error> {
        let r = self.required("DELTA_T", "the sample interval")?;
        let delta_t = self.real(r)?;
        if delta_t <= 0.0 {
            return Err(self.bad(r, "the sample interval must be positive"));
        }
        Ok(delta_t)
    }

    /// `PTS_PER_FRAME` and `PTS_PER_GROUP`, a group being a whole number of frames.
    fn framing(&self) -> Result<(u64, u64), Rpc3Error> {
        let r = self.required("PTS_PER_FRAME", "the frame size")?;
        let ppf = self.int_in(r, 1, i64::from(u32::MAX))? as u64;
        let r = self.required("PTS_PER_GROUP", "the group size of the demultiplexed data")?;
        let ppg = self.int_in(r, 1, i64::from(u32::MAX))? as u64;
        if ppg < ppf || ppg.checked_rem(ppf) != Some(0) {
            return Err(self.bad(
                r,
                format!("must be a whole number of frames of PTS_PER_FRAME = {ppf} points"),
            ));
        }
        Ok((ppf, ppg))
    }

    /// `FRAMES`, the byte offset of its record and the points it stores per channel
    /// (`FRAMES x PTS_PER_FRAME`, checked not to overflow).
    fn frames(&self, ppf: u64) -> Result<(u64, u64, u64), Rpc3Error> {
        let r = self.required("FRAMES", "the number of frames of data")?;
        let frames = self.int_in(r, 0, i64::MAX)? as u64;
        let stored = frames.checked_mul(ppf).ok_or_else(|| {
            self.bad(
                r,
                format!("FRAMES x PTS_PER_FRAME ({ppf}) overflows 64 bits"),
            )
        })?;
        Ok((frames, r.offset, stored))
    }

    /// The valid points per channel: `SAMPLES`, at most the `stored` ones, else all.
    fn valid_samples(&self, frames: u64, ppf: u64, stored: u64) -> Result<u64, Rpc3Error> {
        let Some(r) = self.get("SAMPLES") else {
            return Ok(stored);
        };
        let v = parse_int(&r.value).ok_or_else(|| self.bad(r, "not an integer"))?;
        if v < 0 || v as u64 > stored {
            return Err(self.bad(
                r,
                format!(
                    "must be between 0 and FRAMES x PTS_PER_FRAME = {frames} x {ppf} = {stored}"
                ),
            ));
        }
        Ok(v as u64)
    }

    /// The interpreted keys of the whole file, read and checked in this order.
    fn geometry(&self) -> Result<Geometry, Rpc3Error> {
        self.check_file_type()?;
        let data_type = self.data_type()?;
        let channels = self.channel_count()?;
        let delta_t = self.delta_t()?;
        let (ppf, ppg) = self.framing()?;
        let (frames, frames_offset, stored) = self.frames(ppf)?;
        let valid = self.valid_samples(frames, ppf, stored)?;
        let int_full_scale = self
            .get("INT_FULL_SCALE")
            .map(|r| self.int_in(r, 1, 32767).map(|v| v as i32))
            .transpose()?;
        Ok(Geometry {
            data_type,
            channels,
            delta_t,
            ppf,
            ppg,
            frames,
            frames_offset,
            stored,
            valid,
            int_full_scale,
        })
    }

    /// The entries of channel `n` (1-based).
    fn channel(&self, n: usize, data_type: DataType) -> Result<Rpc3Channel, Rpc3Error> {
        let name = self
            .get(&format!("DESC.CHAN_{n}"))
            .map(|r| r.value.clone())
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| format!("CHAN_{n}"));
        let units = self
            .get(&format!("UNITS.CHAN_{n}"))
            .map(|r| r.value.clone())
            .unwrap_or_default();
        Ok(Rpc3Channel {
            name,
            units,
            scale: self.scale(n, data_type)?,
            lower_limit: self.opt_real(&format!("LOWER_LIMIT.CHAN_{n}"))?,
            upper_limit: self.opt_real(&format!("UPPER_LIMIT.CHAN_{n}"))?,
        })
    }

    /// `SCALE.CHAN_n`: needed for `SHORT_INTEGER` data, 1 when absent for floats.
    fn scale(&self, n: usize, data_type: DataType) -> Result<f64, Rpc3Error> {
        let scale_key = format!("SCALE.CHAN_{n}");
        match (self.get(&scale_key), data_type) {
            (Some(r), _) => {
                let s = self.real(r)?;
                if s == 0.0 {
                    return Err(self.bad(r, "a scale of zero would make every value 0"));
                }
                // Counts reach 32768 in magnitude: a scale whose product overflows
                // would read them as infinities (only SHORT_INTEGER data use it).
                if data_type == DataType::ShortInteger && !(32768.0 * s).is_finite() {
                    return Err(self.bad(
                        r,
                        "its largest counts (32768) times it overflow to infinity",
                    ));
                }
                Ok(s)
            }
            (None, DataType::ShortInteger) => Err(self.missing(
                &scale_key,
                "SHORT_INTEGER data are counts that need a scale",
            )),
            (None, DataType::FloatingPoint) => Ok(1.0),
        }
    }

    /// The groups of data that `g` implies in a file of `len` bytes: whole groups (the
    /// standard), or the last group cut after its last frame; any other size is refused.
    fn data_extent(&self, g: &Geometry, len: u64) -> Result<DataExtent, Rpc3Error> {
        let (file, header_end, blocks) = (self.file, self.header_end, self.blocks);
        let bpp = g.data_type.bytes() as u64;
        let frames_per_group = g.ppg / g.ppf;
        let groups = g.frames.div_ceil(frames_per_group);
        let geometry = format!(
            "CHANNELS = {}, FRAMES = {}, PTS_PER_FRAME = {}, PTS_PER_GROUP = {}, DATA_TYPE = {}",
            g.channels,
            g.frames,
            g.ppf,
            g.ppg,
            g.data_type.keyword()
        );
        let over = || Rpc3Error::BadValue {
            file: file.to_string(),
            key: "FRAMES".into(),
            value: g.frames.to_string(),
            offset: g.frames_offset,
            reason: format!("the data size it implies ({geometry}) overflows 64 bits"),
        };
        let full = groups
            .checked_mul(g.ppg)
            .and_then(|p| p.checked_mul(g.channels as u64))
            .and_then(|p| p.checked_mul(bpp))
            .ok_or_else(over)?;
        let exact = g
            .stored
            .checked_mul(g.channels as u64)
            .and_then(|p| p.checked_mul(bpp))
            .ok_or_else(over)?;
        let actual = len - header_end;
        if actual == full || actual == exact {
            return Ok(DataExtent {
                groups,
                whole_groups: actual == full,
            });
        }
        let reason = if actual < full {
            format!(
                "file is truncated: the header ({geometry}) implies {full} bytes of data from byte offset {header_end} (end of the NUM_HEADER_BLOCKS = {blocks} header), but the file has {actual} bytes there (file size {len})"
            )
        } else {
            format!(
                "the header ({geometry}) implies {full} bytes of data from byte offset {header_end} (end of the NUM_HEADER_BLOCKS = {blocks} header){}, but the file has {actual} bytes there (file size {len})",
                if exact != full { format!(", or {exact} if the last group stops after its last frame") } else { String::new() }
            )
        };
        Err(Rpc3Error::SizeMismatch {
            file: file.to_string(),
            data_offset: header_end,
            expected: full,
            actual,
            reason,
        })
    }

    /// Every record the reader does not interpret, in file order (the channel keys of
    /// channels beyond `channels` included).
    fn extra(&self, channels: usize) -> Vec<(String, String)> {
        self.records
            .iter()
            .filter(|r| {
                !FILE_KEYS.contains(&r.key.as_str())
                    && channel_key_number(&r.key).is_none_or(|n| n > channels)
            })
            .map(|r| (r.key.clone(), r.value.clone()))
            .collect()
    }
}

/// Decodes record `index` of `bytes` (which must hold it).
fn record(bytes: &[u8], index: usize, file: &str) -> Result<Record, Rpc3Error> {
    let offset = index * RECORD_BYTES;
    let raw = &bytes[offset..offset + RECORD_BYTES];
    let (k, v) = raw.split_at(KEY_BYTES);
    let k = &k[..k.iter().position(|&b| b == 0).unwrap_or(k.len())];
    let v = &v[..v.iter().position(|&b| b == 0).unwrap_or(v.len())];
    let bad = |reason: String| Rpc3Error::BadRecord {
        file: file.to_string(),
        index,
        offset: offset as u64,
        reason,
    };
    let k_trim = k.trim_ascii();
    if let Some(p) = k_trim.iter().position(|b| !b.is_ascii_graphic()) {
        return Err(bad(format!(
            "its key '{}' holds byte 0x{:02X} at byte offset {}, not a printable ASCII character",
            decode_cp1252(k_trim).escape_debug(),
            k_trim[p],
            offset + (k.len() - k.trim_ascii_start().len()) + p
        )));
    }
    let key = decode_cp1252(k_trim);
    let value = decode_cp1252(v).trim().to_string();
    if key.is_empty() {
        return Err(bad(format!(
            "its key is empty (value '{}'), yet it is within NUM_PARAMS",
            value.escape_debug()
        )));
    }
    Ok(Record {
        key,
        value,
        offset: offset as u64,
    })
}

fn truncated(file: &str, what: String, needed: u64, len: u64) -> Rpc3Error {
    Rpc3Error::Truncated {
        file: file.to_string(),
        what,
        needed,
        len,
    }
}

/// The names of the three records whose place is fixed, in order.
const FIXED_KEYS: [&str; 3] = ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"];

/// Reads the three position-fixed records (`FORMAT`, `NUM_HEADER_BLOCKS`,
/// `NUM_PARAMS`) of a file of `len` bytes into `bytes`, checking their keys.
fn read_fixed_records<R: Read>(
    reader: &mut R,
    len: u64,
    file: &str,
    bytes: &mut Vec<u8>,
) -> Result<Vec<Record>, Rpc3Error> {
    let fixed = FIXED_KEYS.len() * RECORD_BYTES;
    if len < fixed as u64 {
        return Err(truncated(
            file,
            "the first three header records (FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS)".into(),
            fixed as u64,
            len,
        ));
    }
    bytes.resize(fixed, 0);
    reader.read_exact(bytes).map_err(|e| read_error(file, e))?;
    let mut first = Vec::with_capacity(FIXED_KEYS.len());
    for (i, expected) in FIXED_KEYS.iter().enumerate() {
        let r = record(bytes, i, file)?;
        if r.key != *expected {
            return Err(Rpc3Error::WrongKey {
                file: file.to_string(),
                index: i,
                offset: r.offset,
                expected,
                found: r.key,
                value: r.value,
            });
        }
        first.push(r);
    }
    Ok(first)
}

/// The byte order that `FORMAT` names.
fn endian_of(format: &Record, file: &str) -> Result<Endian, Rpc3Error> {
    match format.value.as_str() {
        "BINARY" | "BINARY_IEEE_LITTLE_END" => Ok(Endian::Little),
        "BINARY_IEEE_BIG_END" => Ok(Endian::Big),
        _ => Err(bad_value(
            file,
            format,
            "unsupported FORMAT (supported: BINARY, BINARY_IEEE_LITTLE_END, BINARY_IEEE_BIG_END)",
        )),
    }
}

/// `NUM_HEADER_BLOCKS` and the byte offset of the header's end, which must be within
/// the file of `len` bytes.
fn header_blocks(r: &Record, len: u64, file: &str) -> Result<(u64, u64), Rpc3Error> {
    let blocks = parse_int(&r.value).ok_or_else(|| bad_value(file, r, "not an integer"))?;
    if blocks < 1 {
        return Err(bad_value(file, r, "must be at least 1"));
    }
    let header_end = (blocks as u64)
        .checked_mul(BLOCK_BYTES as u64)
        .filter(|&e| e <= len)
        .ok_or_else(|| {
            truncated(
                file,
                format!(
                    "NUM_HEADER_BLOCKS = {blocks} (record at byte offset {}) gives a header of {blocks} x {BLOCK_BYTES} bytes",
                    r.offset
                ),
                (blocks as u64).saturating_mul(BLOCK_BYTES as u64),
                len,
            )
        })?;
    Ok((blocks as u64, header_end))
}

/// `NUM_PARAMS`: the records in use, from 3 to what `blocks` header blocks hold.
fn num_params(r: &Record, blocks: u64, file: &str) -> Result<usize, Rpc3Error> {
    let max_params = blocks * RECORDS_PER_BLOCK as u64;
    let num_params = parse_int(&r.value).ok_or_else(|| bad_value(file, r, "not an integer"))?;
    if num_params < 3 || num_params as u64 > max_params {
        return Err(bad_value(
            file,
            r,
            format!(
                "must be between 3 and {max_params}, the records that NUM_HEADER_BLOCKS = {blocks} holds ({RECORDS_PER_BLOCK} per block)"
            ),
        ));
    }
    Ok(num_params as usize)
}

/// Reads the whole header of a file of `len` bytes from `reader` (at its start): its
/// records, indexed and checked for duplicates, and the byte order.
fn read_header<'a, R: Read>(
    reader: &mut R,
    len: u64,
    file: &'a str,
) -> Result<(Header<'a>, Endian), Rpc3Error> {
    let mut bytes = Vec::new();
    let first = read_fixed_records(reader, len, file, &mut bytes)?;
    let endian = endian_of(&first[0], file)?;
    let (blocks, header_end) = header_blocks(&first[1], len, file)?;
    let num_params = num_params(&first[2], blocks, file)?;
    // The header is within the file (checked above): read the rest of it.
    let fixed = bytes.len();
    bytes.resize(header_end as usize, 0);
    reader
        .read_exact(&mut bytes[fixed..])
        .map_err(|e| read_error(file, e))?;
    let mut h = Header {
        file,
        records: Vec::with_capacity(num_params),
        index: HashMap::with_capacity(num_params),
        blocks,
        header_end,
    };
    for (i, r) in first.into_iter().enumerate() {
        h.insert(i, r)?;
    }
    for i in FIXED_KEYS.len()..num_params {
        h.insert(i, record(&bytes, i, file)?)?;
    }
    Ok((h, endian))
}

/// The error of reading the file `file`.
fn read_error(file: &str, cause: std::io::Error) -> Rpc3Error {
    Rpc3Error::Io {
        op: "reading",
        path: file.into(),
        cause,
    }
}

/// Parses an RPC III time-history file held in memory; `source` names it in errors.
pub fn parse_rpc3(bytes: &[u8], source: &str) -> Result<Rpc3File, Rpc3Error> {
    read_all(Rpc3Reader::new(bytes, bytes.len() as u64, source)?)
}

/// Every group of a reader, as an [`Rpc3File`].
pub(crate) fn read_all<R: Read>(mut r: Rpc3Reader<R>) -> Result<Rpc3File, Rpc3Error> {
    let n = r.header.channels.len();
    // The size check bounds these allocations by the file's real size.
    let valid = r.header.len;
    let mut data = Rpc3Data::empty(r.header.data_type, n, valid);
    while r.append_group(&mut data)? {}
    let h = r.header;
    Ok(Rpc3File {
        source: h.source,
        delta_t: h.delta_t,
        pts_per_frame: h.pts_per_frame,
        pts_per_group: h.pts_per_group,
        int_full_scale: h.int_full_scale,
        clipped: vec![0; n],
        channels: h.channels,
        data,
        extra: h.extra,
    })
}

/// A streaming RPC III reader: the header is read and every size checked when it is
/// made; then the samples come one group at a time ([`Rpc3Reader::append_group`]), so a
/// file of any length is read in the memory of one group.
pub struct Rpc3Reader<R> {
    header: Rpc3Header,
    reader: R,
    endian: Endian,
    /// Groups in the file.
    groups: usize,
    /// Points stored per channel (FRAMES x PTS_PER_FRAME).
    stored: usize,
    whole_groups: bool,
    /// Next group to read.
    group: usize,
    /// Byte offset of the next group in the file.
    offset: u64,
    bytes: Vec<u8>,
}

impl<R: Read> Rpc3Reader<R> {
    /// Reads and checks the header from `reader`, positioned at the start of a file of
    /// `file_len` bytes (the sizes the header implies are checked against it before
    /// anything is allocated); `source` names the file in errors.
    pub fn new(mut reader: R, file_len: u64, source: &str) -> Result<Self, Rpc3Error> {
        let (h, endian) = read_header(&mut reader, file_len, source)?;
        let g = h.geometry()?;
        let channels = (1..=g.channels)
            .map(|n| h.channel(n, g.data_type))
            .collect::<Result<Vec<_>, _>>()?;
        let extent = h.data_extent(&g, file_len)?;
        // The size check bounds every count below by the file's real size.
        Ok(Rpc3Reader {
            header: Rpc3Header {
                source: source.to_string(),
                data_type: g.data_type,
                delta_t: g.delta_t,
                pts_per_frame: g.ppf as usize,
                pts_per_group: g.ppg as usize,
                int_full_scale: g.int_full_scale,
                channels,
                extra: h.extra(g.channels),
                len: g.valid as usize,
            },
            reader,
            endian,
            groups: extent.groups as usize,
            stored: g.stored as usize,
            whole_groups: extent.whole_groups,
            group: 0,
            offset: h.header_end,
            bytes: Vec::new(),
        })
    }

    /// The header: channels, rate, framing, storage, other keys, valid length.
    pub fn header(&self) -> &Rpc3Header {
        &self.header
    }

    /// Reads the next group and appends its valid samples (the padding of the last
    /// frame beyond `SAMPLES` is dropped) to each channel of `out`, which must be of
    /// the file's storage type and channel count. Returns false, appending nothing,
    /// when every group has been read. A `FLOATING_POINT` sample that is NaN or
    /// infinite is an error naming the channel, the sample and its byte offset.
    pub fn append_group(&mut self, out: &mut Rpc3Data) -> Result<bool, Rpc3Error> {
        if self.group >= self.groups {
            return Ok(false);
        }
        let h = &self.header;
        let n = h.channels.len();
        assert!(
            out.data_type() == h.data_type && out.n_channels() == n,
            "append_group: the buffer must match the file's storage and channels"
        );
        let ppg = h.pts_per_group;
        let start = self.group * ppg;
        let pts = if self.whole_groups {
            ppg
        } else {
            ppg.min(self.stored - start)
        };
        let keep = h.len.saturating_sub(start).min(pts);
        let bpp = h.data_type.bytes();
        self.bytes.resize(n * pts * bpp, 0);
        self.reader
            .read_exact(&mut self.bytes)
            .map_err(|e| read_error(&h.source, e))?;
        let endian = self.endian;
        match out {
            Rpc3Data::Short(d) => {
                for (c, ch) in d.iter_mut().enumerate() {
                    let s = &self.bytes[c * pts * 2..(c + 1) * pts * 2];
                    ch.extend(s.chunks_exact(2).take(keep).map(|b| match endian {
                        Endian::Little => i16::from_le_bytes([b[0], b[1]]),
                        Endian::Big => i16::from_be_bytes([b[0], b[1]]),
                    }));
                }
            }
            Rpc3Data::Float(d) => {
                for (c, ch) in d.iter_mut().enumerate() {
                    let at = self.offset + (c * pts * 4) as u64;
                    let s = &self.bytes[c * pts * 4..(c + 1) * pts * 4];
                    let before = ch.len();
                    ch.extend(s.chunks_exact(4).take(keep).map(|b| {
                        let b = [b[0], b[1], b[2], b[3]];
                        match endian {
                            Endian::Little => f32::from_le_bytes(b),
                            Endian::Big => f32::from_be_bytes(b),
                        }
                    }));
                    if let Some(i) = ch[before..].iter().position(|v| !v.is_finite()) {
                        return Err(Rpc3Error::NonFiniteSample {
                            file: h.source.clone(),
                            channel: c + 1,
                            name: h.channels[c].name.clone(),
                            index: start + i,
                            offset: at + 4 * i as u64,
                            value: ch[before + i],
                        });
                    }
                }
            }
        }
        self.offset += self.bytes.len() as u64;
        self.group += 1;
        Ok(true)
    }
}
