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

mod encode;
mod parse;
mod text;

use std::io::BufReader;
use std::path::{Path, PathBuf};

use thiserror::Error;
use twr_core::{SignalError, Signals};

pub use encode::{encode_rpc3, Rpc3Writer};
pub use parse::{parse_rpc3, Rpc3Reader};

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
/// The 16-bit count the writer maps the largest |value| of a channel to, and writes as
/// `INT_FULL_SCALE` (2^15 − 16, the MTS default; it leaves headroom below 32767).
pub const DEFAULT_INT_FULL_SCALE: i32 = 32752;
/// Largest count magnitude the writer stores (−32768 is never written, so the integer
/// range is symmetric).
pub const MAX_COUNT: i32 = 32767;
/// Largest channel count the reader accepts (the format documents up to 256).
pub const MAX_CHANNELS: usize = 65_536;

/// How samples are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DataType {
    /// `SHORT_INTEGER`: 16-bit two's-complement counts, scaled per channel.
    #[default]
    ShortInteger,
    /// `FLOATING_POINT`: 32-bit IEEE values.
    FloatingPoint,
}

impl DataType {
    /// The header keyword (`SHORT_INTEGER` or `FLOATING_POINT`).
    pub fn keyword(self) -> &'static str {
        match self {
            DataType::ShortInteger => "SHORT_INTEGER",
            DataType::FloatingPoint => "FLOATING_POINT",
        }
    }

    /// Bytes per sample.
    pub fn bytes(self) -> usize {
        match self {
            DataType::ShortInteger => 2,
            DataType::FloatingPoint => 4,
        }
    }
}

/// What the writer does with a value that the storage cannot represent: a count beyond
/// ±[`MAX_COUNT`] at the channel's scale, or a magnitude beyond `f32::MAX`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OverflowPolicy {
    /// Refuse with [`Rpc3Error::Overflow`], naming the channel, sample and value.
    #[default]
    Refuse,
    /// Clip to the largest representable magnitude and count the clipped samples per
    /// channel in [`Rpc3File::clipped`].
    Clip,
}

/// Choices of the writer ([`Rpc3File::from_signals`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Rpc3WriteOptions {
    /// Storage of the samples (default `SHORT_INTEGER`, what every RPC III program reads).
    pub data_type: DataType,
    /// Points per frame, a power of two (default 1024).
    pub pts_per_frame: usize,
    /// Points per group, `pts_per_frame` times a power of two (default 2048).
    pub pts_per_group: usize,
    /// Values that do not fit (default: refuse).
    pub overflow: OverflowPolicy,
    /// Per-channel `SCALE` (units per count) fixed by the caller, e.g. to match a
    /// controller's full scale; `None` chooses each channel's scale so that its largest
    /// |value| maps to [`DEFAULT_INT_FULL_SCALE`] counts. Ignored for `FLOATING_POINT`.
    pub scales: Option<Vec<f64>>,
    /// `TIME_TYPE` written to the header (default `RESPONSE`; `DRIVE` for drive files).
    pub time_type: String,
}

impl Default for Rpc3WriteOptions {
    fn default() -> Self {
        Self {
            data_type: DataType::ShortInteger,
            pts_per_frame: 1024,
            pts_per_group: 2048,
            overflow: OverflowPolicy::Refuse,
            scales: None,
            time_type: "RESPONSE".to_string(),
        }
    }
}

/// One channel's header entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Rpc3Channel {
    /// `DESC.CHAN_n` (`CHAN_n` when the file has none or an empty one).
    pub name: String,
    /// `UNITS.CHAN_n` as written (empty when absent).
    pub units: String,
    /// `SCALE.CHAN_n`, channel units per count (1 when absent in a `FLOATING_POINT` file).
    pub scale: f64,
    /// `LOWER_LIMIT.CHAN_n`, as written (RPC III programs write it as a fraction of full
    /// scale, typically −1).
    pub lower_limit: Option<f64>,
    /// `UPPER_LIMIT.CHAN_n`, as written (typically 1).
    pub upper_limit: Option<f64>,
}

/// Stored samples, channel-major, before scaling.
#[derive(Debug, Clone, PartialEq)]
pub enum Rpc3Data {
    /// `SHORT_INTEGER` counts.
    Short(Vec<Vec<i16>>),
    /// `FLOATING_POINT` values.
    Float(Vec<Vec<f32>>),
}

impl Rpc3Data {
    /// The storage type.
    pub fn data_type(&self) -> DataType {
        match self {
            Rpc3Data::Short(_) => DataType::ShortInteger,
            Rpc3Data::Float(_) => DataType::FloatingPoint,
        }
    }

    /// Number of channels stored.
    pub fn n_channels(&self) -> usize {
        match self {
            Rpc3Data::Short(d) => d.len(),
            Rpc3Data::Float(d) => d.len(),
        }
    }

    /// Length of channel `c` in samples, `None` when there is no such channel.
    pub fn channel_len(&self, c: usize) -> Option<usize> {
        match self {
            Rpc3Data::Short(d) => d.get(c).map(Vec::len),
            Rpc3Data::Float(d) => d.get(c).map(Vec::len),
        }
    }
}

/// Everything of an RPC III file but its samples: what [`Rpc3Reader`] reads up front
/// and what [`Rpc3Writer`] needs to start.
#[derive(Debug, Clone, PartialEq)]
pub struct Rpc3Header {
    /// Where the file came from (path or label), for error messages.
    pub source: String,
    /// Storage of the samples.
    pub data_type: DataType,
    /// `DELTA_T`, sample interval in s.
    pub delta_t: f64,
    /// `PTS_PER_FRAME`.
    pub pts_per_frame: usize,
    /// `PTS_PER_GROUP`.
    pub pts_per_group: usize,
    /// `INT_FULL_SCALE` when the file has one.
    pub int_full_scale: Option<i32>,
    /// One entry per channel, in file order.
    pub channels: Vec<Rpc3Channel>,
    /// Every other header record, in file order (see [`Rpc3File::extra`]).
    pub extra: Vec<(String, String)>,
    /// Valid samples per channel (`SAMPLES`, else `FRAMES x PTS_PER_FRAME`).
    pub len: usize,
}

impl Rpc3Header {
    /// Sample rate, Hz, as [`Rpc3File::sample_rate`].
    pub fn sample_rate(&self) -> f64 {
        rate_of(self.delta_t)
    }
}

/// 1/`delta_t`, rounded to the nearest whole Hz when within 1 ppm of it.
fn rate_of(delta_t: f64) -> f64 {
    let fs = 1.0 / delta_t;
    let whole = fs.round();
    if whole >= 1.0 && (fs - whole).abs() <= 1e-6 * fs {
        whole
    } else {
        fs
    }
}

/// An RPC III time history as stored: header entries, unknown header keys and raw samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Rpc3File {
    /// Where the file came from (path or label), for error messages; empty for a built one.
    pub source: String,
    /// `DELTA_T`, sample interval in s.
    pub delta_t: f64,
    /// `PTS_PER_FRAME`.
    pub pts_per_frame: usize,
    /// `PTS_PER_GROUP`.
    pub pts_per_group: usize,
    /// `INT_FULL_SCALE` when the file has one (informational: values are count × scale).
    pub int_full_scale: Option<i32>,
    /// One entry per channel, in file order.
    pub channels: Vec<Rpc3Channel>,
    /// The samples (the valid ones: padding of the last frame beyond `SAMPLES` is dropped).
    pub data: Rpc3Data,
    /// Every other header record, in file order, kept through a read-write round trip
    /// (`TIME_TYPE`, `DATE`, `OPERATION`, `MAP.CHAN_n`, vendors' statistics, ...). They are
    /// written back verbatim: a caller who changes the data is responsible for entries
    /// that describe it.
    pub extra: Vec<(String, String)>,
    /// Samples clipped per channel when this file was built with [`OverflowPolicy::Clip`]
    /// (empty or all zero otherwise, and for files read).
    pub clipped: Vec<usize>,
}

/// Why an RPC III file could not be read or written.
#[derive(Debug, Error)]
pub enum Rpc3Error {
    /// The file system refused.
    #[error("{op} {}: {cause}", path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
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
    /// A value the storage cannot hold, with [`OverflowPolicy::Refuse`].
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
    /// The file's channels do not make a valid [`Signals`] (e.g. two channels share a name).
    #[error("{file}: {cause}")]
    Signals { file: String, cause: SignalError },
}

impl Rpc3File {
    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.channels.len()
    }

    /// Number of samples per channel.
    pub fn len(&self) -> usize {
        self.data.channel_len(0).unwrap_or(0)
    }

    /// True when the file holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Storage type of the samples.
    pub fn data_type(&self) -> DataType {
        self.data.data_type()
    }

    /// Sample rate, Hz: 1/`DELTA_T`, rounded to the nearest whole Hz when within 1 ppm of
    /// it (headers hold `DELTA_T` to about 7 digits: `3.333333E-04` is 3000 Hz).
    pub fn sample_rate(&self) -> f64 {
        rate_of(self.delta_t)
    }

    /// Values of channel `c` in its units: count × scale, or the stored float.
    /// Panics if `c` is not a channel index.
    pub fn values(&self, c: usize) -> Vec<f64> {
        match &self.data {
            Rpc3Data::Short(d) => {
                let s = self.channels[c].scale;
                d[c].iter().map(|&q| f64::from(q) * s).collect()
            }
            Rpc3Data::Float(d) => d[c].iter().map(|&v| f64::from(v)).collect(),
        }
    }

    /// The time history as [`Signals`]: names from `DESC.CHAN_n`, units as written,
    /// values as stored × scale, sample rate from [`Rpc3File::sample_rate`].
    pub fn to_signals(&self) -> Result<Signals, Rpc3Error> {
        let data = (0..self.n_channels()).map(|c| self.values(c)).collect();
        Signals::new(
            self.sample_rate(),
            self.channels.iter().map(|c| c.name.clone()).collect(),
            self.channels.iter().map(|c| c.units.clone()).collect(),
            data,
        )
        .map_err(|cause| Rpc3Error::Signals {
            file: self.source.clone(),
            cause,
        })
    }

    /// Builds a file from a time history: names to `DESC.CHAN_n`, units to `UNITS.CHAN_n`
    /// (as they are), `DELTA_T` = 1/fs, limits ±1 (fraction of full scale, as RPC III
    /// programs write them). For `SHORT_INTEGER` each channel's scale maps its largest
    /// |value| to [`DEFAULT_INT_FULL_SCALE`] counts unless `opts.scales` fixes it; samples
    /// are rounded to the nearest count (error at most scale/2).
    pub fn from_signals(s: &Signals, opts: &Rpc3WriteOptions) -> Result<Rpc3File, Rpc3Error> {
        check_framing(opts.pts_per_frame, opts.pts_per_group)?;
        let n = s.n_channels();
        if n == 0 {
            return Err(Rpc3Error::Unwritable(
                "the record has no channels (CHANNELS must be at least 1)".into(),
            ));
        }
        if let Some(scales) = &opts.scales {
            if scales.len() != n {
                return Err(Rpc3Error::Unwritable(format!(
                    "{} scales were given for {n} channels",
                    scales.len()
                )));
            }
            if let Some((c, &bad)) = scales
                .iter()
                .enumerate()
                .find(|(_, x)| !(x.is_finite() && **x > 0.0))
            {
                return Err(Rpc3Error::Unwritable(format!(
                    "scale {bad} for channel '{}' must be finite and positive",
                    s.names()[c]
                )));
            }
        }
        let mut clipped = vec![0usize; n];
        let channels: Vec<Rpc3Channel> = (0..n)
            .map(|c| {
                let scale = match (opts.data_type, &opts.scales) {
                    (DataType::FloatingPoint, _) => 1.0,
                    (DataType::ShortInteger, Some(sc)) => sc[c],
                    (DataType::ShortInteger, None) => auto_scale(peak(s.channel(c))),
                };
                channel_entry(&s.names()[c], &s.units()[c], scale)
            })
            .collect();
        let mut data = match opts.data_type {
            DataType::ShortInteger => {
                Rpc3Data::Short((0..n).map(|_| Vec::with_capacity(s.len())).collect())
            }
            DataType::FloatingPoint => {
                Rpc3Data::Float((0..n).map(|_| Vec::with_capacity(s.len())).collect())
            }
        };
        for (c, ch) in channels.iter().enumerate() {
            quantize(
                s.channel(c),
                0,
                ch,
                opts.overflow,
                &mut clipped[c],
                &mut data,
                c,
            )?;
        }
        let extra = default_extra(&opts.time_type);
        Ok(Rpc3File {
            source: String::new(),
            delta_t: s.dt(),
            pts_per_frame: opts.pts_per_frame,
            pts_per_group: opts.pts_per_group,
            int_full_scale: (opts.data_type == DataType::ShortInteger)
                .then_some(DEFAULT_INT_FULL_SCALE),
            channels,
            data,
            extra,
            clipped,
        })
    }
}

/// Largest |value| of `x` (0 for none), the fold a streamed peak repeats chunk by chunk:
/// `peak(b, peak(a, 0))` over consecutive chunks is `peak` of the whole.
pub fn peak_from(x: &[f64], start: f64) -> f64 {
    x.iter().fold(start, |m, v| m.max(v.abs()))
}

fn peak(x: &[f64]) -> f64 {
    peak_from(x, 0.0)
}

/// The `SHORT_INTEGER` scale mapping a channel's largest |value| `peak` to
/// [`DEFAULT_INT_FULL_SCALE`] counts (1 for an all-zero channel), units per count.
pub fn auto_scale(peak: f64) -> f64 {
    let scale = peak / f64::from(DEFAULT_INT_FULL_SCALE);
    if scale > 0.0 && scale.is_finite() {
        scale
    } else {
        1.0
    }
}

/// The header entry the writer makes for a channel: limits ±1 (fraction of full scale).
pub fn channel_entry(name: &str, units: &str, scale: f64) -> Rpc3Channel {
    Rpc3Channel {
        name: name.to_string(),
        units: units.to_string(),
        scale,
        lower_limit: Some(-1.0),
        upper_limit: Some(1.0),
    }
}

/// The header entries (other than the interpreted ones) the writer adds to a new file:
/// `TIME_TYPE` (`RESPONSE`, `DRIVE`, ...), `OPERATION` (this program), `BYPASS_FILTER`,
/// `HALF_FRAMES`.
pub fn default_extra(time_type: &str) -> Vec<(String, String)> {
    vec![
        ("TIME_TYPE".to_string(), time_type.to_string()),
        (
            "OPERATION".to_string(),
            format!("twr {}", env!("CARGO_PKG_VERSION")),
        ),
        ("BYPASS_FILTER".to_string(), "0".to_string()),
        ("HALF_FRAMES".to_string(), "0".to_string()),
    ]
}

/// Stores the values `x` of channel `c` (`first` is the index of `x[0]` in the record,
/// for errors) into `out`: the nearest count at `ch.scale` for `SHORT_INTEGER` (error at
/// most scale/2), the nearest `f32` for `FLOATING_POINT`; what does not fit is refused or
/// clipped and counted, as `policy` says. The one quantiser of the writer.
pub(crate) fn quantize(
    x: &[f64],
    first: usize,
    ch: &Rpc3Channel,
    policy: OverflowPolicy,
    clipped: &mut usize,
    out: &mut Rpc3Data,
    c: usize,
) -> Result<(), Rpc3Error> {
    let overflow = |i: usize, v: f64, limit: f64, scale: f64, dt: DataType| Rpc3Error::Overflow {
        channel: ch.name.clone(),
        units: ch.units.clone(),
        index: first + i,
        value: v,
        limit,
        scale,
        data_type: dt.keyword(),
    };
    match out {
        Rpc3Data::Short(d) => {
            let q = &mut d[c];
            let scale = ch.scale;
            let m = f64::from(MAX_COUNT);
            for (i, &v) in x.iter().enumerate() {
                let r = (v / scale).round();
                let r = if r.abs() > m {
                    if policy == OverflowPolicy::Refuse {
                        return Err(overflow(i, v, m * scale, scale, DataType::ShortInteger));
                    }
                    *clipped += 1;
                    m.copysign(r)
                } else {
                    r
                };
                q.push(r as i16);
            }
        }
        Rpc3Data::Float(d) => {
            let q = &mut d[c];
            for (i, &v) in x.iter().enumerate() {
                let f = v as f32;
                let f = if f.is_finite() {
                    f
                } else {
                    if policy == OverflowPolicy::Refuse {
                        return Err(overflow(
                            i,
                            v,
                            f64::from(f32::MAX),
                            1.0,
                            DataType::FloatingPoint,
                        ));
                    }
                    *clipped += 1;
                    f32::MAX.copysign(f)
                };
                q.push(f);
            }
        }
    }
    Ok(())
}

/// Checks a writer's frame and group sizes: a power-of-two frame, a group of a power of
/// two frames.
fn check_framing(ppf: usize, ppg: usize) -> Result<(), Rpc3Error> {
    if ppf == 0 || !ppf.is_power_of_two() {
        return Err(Rpc3Error::Unwritable(format!(
            "points per frame must be a power of two, got {ppf}"
        )));
    }
    if ppg < ppf || ppg.checked_rem(ppf) != Some(0) || !(ppg / ppf).is_power_of_two() {
        return Err(Rpc3Error::Unwritable(format!(
            "points per group must be points per frame ({ppf}) times a power of two, got {ppg}"
        )));
    }
    Ok(())
}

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
    crate::atomic::write_bytes_atomic(path, &bytes).map_err(|cause| Rpc3Error::Io {
        op: "writing",
        path: path.to_path_buf(),
        cause,
    })
}
