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

mod encode;
mod parse;
mod text;

use std::io::Write;
use std::path::{Path, PathBuf};

use thiserror::Error;
use twr_core::{SignalError, Signals};

pub use encode::encode_rpc3;
pub use parse::parse_rpc3;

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
        let fs = 1.0 / self.delta_t;
        let whole = fs.round();
        if whole >= 1.0 && (fs - whole).abs() <= 1e-6 * fs {
            whole
        } else {
            fs
        }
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
        let mut channels = Vec::with_capacity(n);
        let data = match opts.data_type {
            DataType::ShortInteger => {
                let mut out = Vec::with_capacity(n);
                for c in 0..n {
                    let x = s.channel(c);
                    let scale = match &opts.scales {
                        Some(sc) => sc[c],
                        None => auto_scale(x),
                    };
                    let mut q = Vec::with_capacity(x.len());
                    for (i, &v) in x.iter().enumerate() {
                        let r = (v / scale).round();
                        let m = f64::from(MAX_COUNT);
                        let r = if r.abs() > m {
                            if opts.overflow == OverflowPolicy::Refuse {
                                return Err(Rpc3Error::Overflow {
                                    channel: s.names()[c].clone(),
                                    units: s.units()[c].clone(),
                                    index: i,
                                    value: v,
                                    limit: m * scale,
                                    scale,
                                    data_type: DataType::ShortInteger.keyword(),
                                });
                            }
                            clipped[c] += 1;
                            m.copysign(r)
                        } else {
                            r
                        };
                        q.push(r as i16);
                    }
                    out.push(q);
                    channels.push(channel_entry(s, c, scale));
                }
                Rpc3Data::Short(out)
            }
            DataType::FloatingPoint => {
                let mut out = Vec::with_capacity(n);
                for (c, clip) in clipped.iter_mut().enumerate() {
                    let mut q = Vec::with_capacity(s.len());
                    for (i, &v) in s.channel(c).iter().enumerate() {
                        let f = v as f32;
                        let f = if f.is_finite() {
                            f
                        } else {
                            if opts.overflow == OverflowPolicy::Refuse {
                                return Err(Rpc3Error::Overflow {
                                    channel: s.names()[c].clone(),
                                    units: s.units()[c].clone(),
                                    index: i,
                                    value: v,
                                    limit: f64::from(f32::MAX),
                                    scale: 1.0,
                                    data_type: DataType::FloatingPoint.keyword(),
                                });
                            }
                            *clip += 1;
                            f32::MAX.copysign(f)
                        };
                        q.push(f);
                    }
                    out.push(q);
                    channels.push(channel_entry(s, c, 1.0));
                }
                Rpc3Data::Float(out)
            }
        };
        let extra = vec![
            ("TIME_TYPE".to_string(), opts.time_type.clone()),
            (
                "OPERATION".to_string(),
                format!("twr {}", env!("CARGO_PKG_VERSION")),
            ),
            ("BYPASS_FILTER".to_string(), "0".to_string()),
            ("HALF_FRAMES".to_string(), "0".to_string()),
        ];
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

/// The scale mapping max |x| to [`DEFAULT_INT_FULL_SCALE`] counts (1 for an all-zero
/// channel).
fn auto_scale(x: &[f64]) -> f64 {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let scale = peak / f64::from(DEFAULT_INT_FULL_SCALE);
    if scale > 0.0 && scale.is_finite() {
        scale
    } else {
        1.0
    }
}

fn channel_entry(s: &Signals, c: usize, scale: f64) -> Rpc3Channel {
    Rpc3Channel {
        name: s.names()[c].clone(),
        units: s.units()[c].clone(),
        scale,
        lower_limit: Some(-1.0),
        upper_limit: Some(1.0),
    }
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

/// Reads an RPC III time-history file.
pub fn read_rpc3(path: &Path) -> Result<Rpc3File, Rpc3Error> {
    let bytes = std::fs::read(path).map_err(|cause| Rpc3Error::Io {
        op: "reading",
        path: path.to_path_buf(),
        cause,
    })?;
    parse_rpc3(&bytes, &path.display().to_string())
}

/// Writes an RPC III file atomically: the bytes go to a temporary file in the same
/// directory, which is then renamed over `path` (an existing file is replaced).
pub fn write_rpc3(path: &Path, file: &Rpc3File) -> Result<(), Rpc3Error> {
    let bytes = encode_rpc3(file)?;
    let io = |cause| Rpc3Error::Io {
        op: "writing",
        path: path.to_path_buf(),
        cause,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".twr-rpc3-")
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(io)?;
    tmp.write_all(&bytes).map_err(io)?;
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}
