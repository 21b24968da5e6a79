//! The reader: header records, checked sizes, demultiplexed groups, one group at a
//! time from any byte source ([`Rpc3Reader`]); [`parse_rpc3`] is its in-memory user.

use std::collections::HashMap;
use std::io::Read;

use super::text::{decode_cp1252, parse_int, parse_real};
use super::{
    DataType, Rpc3Channel, Rpc3Data, Rpc3Error, Rpc3File, Rpc3Header, BLOCK_BYTES, KEY_BYTES,
    MAX_CHANNELS, RECORDS_PER_BLOCK, RECORD_BYTES,
};

/// Keys the reader interprets for the whole file; every other key (except the channel
/// keys of existing channels) is kept verbatim in [`Rpc3File::extra`].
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
pub(crate) const CHANNEL_KEYS: [&str; 5] = [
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

struct Header<'a> {
    file: &'a str,
    records: Vec<Record>,
    index: HashMap<String, usize>,
    header_end: u64,
}

impl Header<'_> {
    fn get(&self, key: &str) -> Option<&Record> {
        self.index.get(key).map(|&i| &self.records[i])
    }

    fn bad(&self, r: &Record, reason: impl Into<String>) -> Rpc3Error {
        Rpc3Error::BadValue {
            file: self.file.to_string(),
            key: r.key.clone(),
            value: r.value.clone(),
            offset: r.offset,
            reason: reason.into(),
        }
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

/// Parses an RPC III time-history file held in memory; `source` names it in errors.
pub fn parse_rpc3(bytes: &[u8], source: &str) -> Result<Rpc3File, Rpc3Error> {
    read_all(Rpc3Reader::new(bytes, bytes.len() as u64, source)?)
}

/// Every group of a reader, as an [`Rpc3File`].
pub(crate) fn read_all<R: Read>(mut r: Rpc3Reader<R>) -> Result<Rpc3File, Rpc3Error> {
    let n = r.header.channels.len();
    // The size check bounds these allocations by the file's real size.
    let valid = r.header.len;
    let mut data = match r.header.data_type {
        DataType::ShortInteger => {
            Rpc3Data::Short((0..n).map(|_| Vec::with_capacity(valid)).collect())
        }
        DataType::FloatingPoint => {
            Rpc3Data::Float((0..n).map(|_| Vec::with_capacity(valid)).collect())
        }
    };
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
        let file = source;
        let len = file_len;
        let io = |cause: std::io::Error| Rpc3Error::Io {
            op: "reading",
            path: source.into(),
            cause,
        };
        let fixed = 3 * RECORD_BYTES;
        if len < fixed as u64 {
            return Err(truncated(
                file,
                "the first three header records (FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS)".into(),
                fixed as u64,
                len,
            ));
        }
        let mut bytes = vec![0u8; fixed];
        reader.read_exact(&mut bytes).map_err(io)?;
        let mut first = Vec::with_capacity(3);
        for (i, expected) in ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"]
            .iter()
            .enumerate()
        {
            let r = record(&bytes, i, file)?;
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
        let bad = |r: &Record, reason: String| Rpc3Error::BadValue {
            file: file.to_string(),
            key: r.key.clone(),
            value: r.value.clone(),
            offset: r.offset,
            reason,
        };
        let endian = match first[0].value.as_str() {
            "BINARY" | "BINARY_IEEE_LITTLE_END" => Endian::Little,
            "BINARY_IEEE_BIG_END" => Endian::Big,
            _ => return Err(bad(
                &first[0],
                "unsupported FORMAT (supported: BINARY, BINARY_IEEE_LITTLE_END, BINARY_IEEE_BIG_END)"
                    .into(),
            )),
        };
        let blocks =
            parse_int(&first[1].value).ok_or_else(|| bad(&first[1], "not an integer".into()))?;
        if blocks < 1 {
            return Err(bad(&first[1], "must be at least 1".into()));
        }
        let header_end = (blocks as u64)
            .checked_mul(BLOCK_BYTES as u64)
            .filter(|&e| e <= len)
            .ok_or_else(|| {
                truncated(
                    file,
                    format!(
                        "NUM_HEADER_BLOCKS = {blocks} (record at byte offset {}) gives a header of {blocks} x {BLOCK_BYTES} bytes",
                        first[1].offset
                    ),
                    (blocks as u64).saturating_mul(BLOCK_BYTES as u64),
                    len,
                )
            })?;
        let max_params = blocks as u64 * RECORDS_PER_BLOCK as u64;
        let num_params =
            parse_int(&first[2].value).ok_or_else(|| bad(&first[2], "not an integer".into()))?;
        if num_params < 3 || num_params as u64 > max_params {
            return Err(bad(
                &first[2],
                format!(
                    "must be between 3 and {max_params}, the records that NUM_HEADER_BLOCKS = {blocks} holds ({RECORDS_PER_BLOCK} per block)"
                ),
            ));
        }
        let num_params = num_params as usize;
        // The header is within the file (checked above): read the rest of it.
        bytes.resize(header_end as usize, 0);
        reader.read_exact(&mut bytes[fixed..]).map_err(io)?;

        let mut h = Header {
            file,
            records: Vec::with_capacity(num_params),
            index: HashMap::with_capacity(num_params),
            header_end,
        };
        for (i, r) in first.into_iter().enumerate() {
            h.index.insert(r.key.clone(), i);
            h.records.push(r);
        }
        for i in 3..num_params {
            let r = record(&bytes, i, file)?;
            if let Some(&j) = h.index.get(&r.key) {
                let f = &h.records[j];
                return Err(Rpc3Error::DuplicateKey {
                    file: file.to_string(),
                    key: r.key,
                    first: f.offset,
                    first_value: f.value.clone(),
                    second: r.offset,
                    second_value: r.value,
                });
            }
            h.index.insert(r.key.clone(), i);
            h.records.push(r);
        }

        if let Some(r) = h.get("FILE_TYPE") {
            if r.value != "TIME_HISTORY" {
                return Err(h.bad(r, "only TIME_HISTORY files are read"));
            }
        }
        let data_type = match h.get("DATA_TYPE") {
            None => DataType::ShortInteger,
            Some(r) => match r.value.as_str() {
                "SHORT_INTEGER" => DataType::ShortInteger,
                "FLOATING_POINT" => DataType::FloatingPoint,
                _ => {
                    return Err(h.bad(
                        r,
                        "unknown DATA_TYPE (known: SHORT_INTEGER, FLOATING_POINT)",
                    ))
                }
            },
        };
        let r = h.required("CHANNELS", "the number of channels")?;
        let channels = parse_int(&r.value).ok_or_else(|| h.bad(r, "not an integer"))?;
        if channels < 1 {
            return Err(h.bad(r, "a file needs at least one channel"));
        }
        if channels > MAX_CHANNELS as i64 {
            return Err(h.bad(r, format!("more than {MAX_CHANNELS} channels")));
        }
        let channels = channels as usize;
        let r = h.required("DELTA_T", "the sample interval")?;
        let delta_t = h.real(r)?;
        if delta_t <= 0.0 {
            return Err(h.bad(r, "the sample interval must be positive"));
        }
        let r = h.required("PTS_PER_FRAME", "the frame size")?;
        let ppf = h.int_in(r, 1, i64::from(u32::MAX))? as u64;
        let r = h.required("PTS_PER_GROUP", "the group size of the demultiplexed data")?;
        let ppg = h.int_in(r, 1, i64::from(u32::MAX))? as u64;
        if ppg < ppf || ppg.checked_rem(ppf) != Some(0) {
            return Err(h.bad(
                r,
                format!("must be a whole number of frames of PTS_PER_FRAME = {ppf} points"),
            ));
        }
        let r = h.required("FRAMES", "the number of frames of data")?;
        let frames = h.int_in(r, 0, i64::MAX)? as u64;
        let frames_rec_offset = r.offset;
        let stored = frames.checked_mul(ppf).ok_or_else(|| {
            h.bad(
                r,
                format!("FRAMES x PTS_PER_FRAME ({ppf}) overflows 64 bits"),
            )
        })?;
        let valid = match h.get("SAMPLES") {
            None => stored,
            Some(r) => {
                let v = parse_int(&r.value).ok_or_else(|| h.bad(r, "not an integer"))?;
                if v < 0 || v as u64 > stored {
                    return Err(h.bad(
                        r,
                        format!(
                            "must be between 0 and FRAMES x PTS_PER_FRAME = {frames} x {ppf} = {stored}"
                        ),
                    ));
                }
                v as u64
            }
        };
        let int_full_scale = h
            .get("INT_FULL_SCALE")
            .map(|r| h.int_in(r, 1, 32767).map(|v| v as i32))
            .transpose()?;

        // Channel entries.
        let mut chans = Vec::with_capacity(channels);
        for n in 1..=channels {
            let name = h
                .get(&format!("DESC.CHAN_{n}"))
                .map(|r| r.value.clone())
                .filter(|s| !s.is_empty())
                .unwrap_or_else(|| format!("CHAN_{n}"));
            let units = h
                .get(&format!("UNITS.CHAN_{n}"))
                .map(|r| r.value.clone())
                .unwrap_or_default();
            let scale_key = format!("SCALE.CHAN_{n}");
            let scale = match (h.get(&scale_key), data_type) {
                (Some(r), _) => {
                    let s = h.real(r)?;
                    if s == 0.0 {
                        return Err(h.bad(r, "a scale of zero would make every value 0"));
                    }
                    // Counts reach 32768 in magnitude: a scale whose product overflows
                    // would read them as infinities (only SHORT_INTEGER data use it).
                    if data_type == DataType::ShortInteger && !(32768.0 * s).is_finite() {
                        return Err(h.bad(
                            r,
                            "its largest counts (32768) times it overflow to infinity",
                        ));
                    }
                    s
                }
                (None, DataType::ShortInteger) => {
                    return Err(h.missing(
                        &scale_key,
                        "SHORT_INTEGER data are counts that need a scale",
                    ))
                }
                (None, DataType::FloatingPoint) => 1.0,
            };
            chans.push(Rpc3Channel {
                name,
                units,
                scale,
                lower_limit: h.opt_real(&format!("LOWER_LIMIT.CHAN_{n}"))?,
                upper_limit: h.opt_real(&format!("UPPER_LIMIT.CHAN_{n}"))?,
            });
        }

        // Sizes: whole groups (the standard), or the last group cut after its last frame.
        let bpp = data_type.bytes() as u64;
        let frames_per_group = ppg / ppf;
        let groups = frames.div_ceil(frames_per_group);
        let geometry = format!(
            "CHANNELS = {channels}, FRAMES = {frames}, PTS_PER_FRAME = {ppf}, PTS_PER_GROUP = {ppg}, DATA_TYPE = {}",
            data_type.keyword()
        );
        let over = || Rpc3Error::BadValue {
            file: file.to_string(),
            key: "FRAMES".into(),
            value: frames.to_string(),
            offset: frames_rec_offset,
            reason: format!("the data size it implies ({geometry}) overflows 64 bits"),
        };
        let full = groups
            .checked_mul(ppg)
            .and_then(|p| p.checked_mul(channels as u64))
            .and_then(|p| p.checked_mul(bpp))
            .ok_or_else(over)?;
        let exact = stored
            .checked_mul(channels as u64)
            .and_then(|p| p.checked_mul(bpp))
            .ok_or_else(over)?;
        let actual = len - header_end;
        let whole_groups = if actual == full {
            true
        } else if actual == exact {
            false
        } else {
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
            return Err(Rpc3Error::SizeMismatch {
                file: file.to_string(),
                data_offset: header_end,
                expected: full,
                actual,
                reason,
            });
        };

        let extra = h
            .records
            .iter()
            .filter(|r| {
                !FILE_KEYS.contains(&r.key.as_str())
                    && channel_key_number(&r.key).is_none_or(|n| n > channels)
            })
            .map(|r| (r.key.clone(), r.value.clone()))
            .collect();

        // The size check bounds every count below by the file's real size.
        Ok(Rpc3Reader {
            header: Rpc3Header {
                source: file.to_string(),
                data_type,
                delta_t,
                pts_per_frame: ppf as usize,
                pts_per_group: ppg as usize,
                int_full_scale,
                channels: chans,
                extra,
                len: valid as usize,
            },
            reader,
            endian,
            groups: groups as usize,
            stored: stored as usize,
            whole_groups,
            group: 0,
            offset: header_end,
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
            .map_err(|cause| Rpc3Error::Io {
                op: "reading",
                path: h.source.clone().into(),
                cause,
            })?;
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
