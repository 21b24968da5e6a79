//! Time histories of any length, block by block: one reader for every kind of file,
//! with the header (names, units, sample rate, and the length when the file says it)
//! known before the first sample, and the samples in channel-major blocks of a chosen
//! length. Memory does not grow with the record, except for a universal file (`.uff`),
//! which is parsed whole and handed out from memory.
//!
//! [`crate::read_signals`] is this reader's in-memory user: the values a stream yields
//! are bit for bit those of the whole record read at once, SI conversion included.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use twr_core::{SignalError, Signals};

use crate::csv::{open_csv, CsvReader};
use crate::error::FormatError;
use crate::kind::{kind_of, Kind};
use crate::rpc3::{open_rpc3, Rpc3Data, Rpc3Error, Rpc3Header, Rpc3Reader};
use crate::uff::{self, TimeRecord};
use crate::units;

/// The units a stream yields values in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// Known engineering units converted to SI (mm -> m, deg -> rad, ...; see
    /// [`crate::units`]), as [`crate::read_signals`] does.
    Si,
    /// The units the file names, values as written (RPC III: count x scale).
    AsWritten,
}

/// What a stream knows before its first sample.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamHeader {
    /// Sample rate, Hz.
    pub fs: f64,
    /// Channel names, in file order.
    pub names: Vec<String>,
    /// Channel units (SI names after conversion with [`Units::Si`]).
    pub units: Vec<String>,
    /// Samples per channel, when the file's header says it (RPC III); `None` for CSV,
    /// whose length is known only at its end.
    pub len: Option<usize>,
}

impl StreamHeader {
    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.names.len()
    }

    /// Index of each channel named in `wanted` (all channels, in order, when `None`),
    /// or the error [`Signals::select`] gives for a name that is not there.
    pub fn indices(&self, wanted: Option<&[&str]>) -> Result<Vec<usize>, SignalError> {
        match wanted {
            None => Ok((0..self.names.len()).collect()),
            Some(w) => w
                .iter()
                .map(|n| {
                    self.names.iter().position(|m| m == n).ok_or_else(|| {
                        SignalError::MissingChannel {
                            wanted: n.to_string(),
                            available: self.names.join(", "),
                        }
                    })
                })
                .collect(),
        }
    }
}

/// One block of samples, channel-major: `channel(c)[k]` is sample `start() + k` of
/// channel `c`. Reused from block to block (no allocation once grown).
#[derive(Debug, Clone, Default)]
pub struct Block {
    data: Vec<Vec<f64>>,
    start: usize,
}

impl Block {
    /// An empty block.
    pub fn new() -> Self {
        Self::default()
    }

    /// Samples per channel in this block.
    pub fn len(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    /// True when the block holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index of the block's first sample in the record.
    pub fn start(&self) -> usize {
        self.start
    }

    /// Samples of channel `c`.
    pub fn channel(&self, c: usize) -> &[f64] {
        &self.data[c]
    }

    /// Every channel's samples, in order.
    pub fn channels(&self) -> Vec<&[f64]> {
        self.data.iter().map(Vec::as_slice).collect()
    }

    /// The channels at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> Vec<&[f64]> {
        idx.iter().map(|&c| self.data[c].as_slice()).collect()
    }

    fn reset(&mut self, n: usize, start: usize) {
        self.data.resize_with(n, Vec::new);
        self.data.iter_mut().for_each(Vec::clear);
        self.start = start;
    }
}

/// The format-specific part of a [`TimeHistoryReader`].
enum Source {
    Csv(CsvReader<BufReader<File>>),
    Rpc3 {
        reader: Rpc3Reader<BufReader<File>>,
        /// The group read last, and how much of it was handed out.
        group: Rpc3Data,
        used: usize,
    },
    /// A record read whole (a universal file), handed out from memory; `binary` when a
    /// time response of it was a dataset 58b.
    Memory {
        data: Vec<Vec<f64>>,
        binary: bool,
    },
}

/// Reads a time-history file (CSV, RPC III or a universal file, by extension) block by
/// block.
///
/// ```no_run
/// use twr_formats::stream::{Block, TimeHistoryReader, Units};
/// let mut r = TimeHistoryReader::open("run.rsp".as_ref(), None, Units::Si)?;
/// let mut block = Block::new();
/// while r.read_block(65536, &mut block)? > 0 {
///     // block.channel(c): the next samples of channel c
/// }
/// # Ok::<(), twr_formats::FormatError>(())
/// ```
pub struct TimeHistoryReader {
    path: PathBuf,
    source: Source,
    header: StreamHeader,
    /// Per channel, the factor to SI (None: kept as it is).
    factors: Vec<Option<f64>>,
    /// Samples handed out so far.
    index: usize,
}

/// The sample rates a time history may have, Hz: far around any servo-hydraulic
/// acquisition (hundreds of Hz to tens of kHz), so that only a rate that cannot make
/// sense is refused (`--fs 1e-300`, a time column in the wrong unit by 1e6 or more).
pub const PLAUSIBLE_FS: (f64, f64) = (1e-3, 1e7);

/// Refuses a sample rate outside [`PLAUSIBLE_FS`], naming where it came from: `--fs`
/// for a CSV without a time column, the file's own otherwise.
fn check_plausible_rate(path: &Path, fs: f64, given: Option<f64>) -> Result<(), FormatError> {
    let (lo, hi) = PLAUSIBLE_FS;
    if fs >= lo && fs <= hi {
        return Ok(());
    }
    let from = match given {
        Some(g) if g == fs => "--fs gives",
        _ => "the file's time base gives",
    };
    Err(FormatError::Invalid {
        path: path.to_path_buf(),
        message: format!(
            "{from} a sample rate of {fs:e} Hz, outside the {lo}-{hi:e} Hz a time history \
             can have (a time column in ms or us read as s? a mistyped --fs?)"
        ),
    })
}

/// Refuses a file whose own sample rate `file_fs` (Hz) is not `given` (`--fs`) to 1 ppm.
fn check_rate(path: &Path, file_fs: f64, given: f64) -> Result<(), FormatError> {
    if ((file_fs - given) / given).abs() > 1e-6 {
        return Err(FormatError::Invalid {
            path: path.to_path_buf(),
            message: format!("the file's sample rate is {file_fs} Hz but --fs says {given} Hz"),
        });
    }
    Ok(())
}

/// Reads the time responses of a universal file (`.uff`, `.unv`) whole.
fn read_uff(path: &Path) -> Result<TimeRecord, FormatError> {
    let malformed = |cause| FormatError::Uff {
        path: path.to_path_buf(),
        cause,
    };
    let bytes = std::fs::read(path).map_err(|cause| FormatError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    let parsed = uff::parse_bytes(&bytes).map_err(malformed)?;
    drop(bytes);
    let binary = parsed
        .iter()
        .any(|(f, e)| f.function_type == uff::TIME_RESPONSE && *e == uff::Encoding::Binary);
    let mut record =
        uff::time_record(parsed.into_iter().map(|(f, _)| f).collect()).map_err(malformed)?;
    record.binary = binary;
    Ok(record)
}

/// A CSV file's reader and its header (units as written).
fn open_csv_source(path: &Path, fs: Option<f64>) -> Result<(Source, StreamHeader), FormatError> {
    let r = open_csv(path, fs)?;
    let header = StreamHeader {
        fs: r.fs(),
        names: r.names().to_vec(),
        units: r.units().to_vec(),
        len: None,
    };
    Ok((Source::Csv(r), header))
}

/// An RPC III file's reader and its header (units as written), its rate checked
/// against `fs` and its channels against what a record needs.
fn open_rpc3_source(path: &Path, fs: Option<f64>) -> Result<(Source, StreamHeader), FormatError> {
    let reader = open_rpc3(path)?;
    let h = reader.header();
    let f = h.sample_rate();
    if let Some(fs) = fs {
        check_rate(path, f, fs)?;
    }
    let names: Vec<String> = h.channels.iter().map(|c| c.name.clone()).collect();
    let u: Vec<String> = h.channels.iter().map(|c| c.units.clone()).collect();
    // The checks a record must pass (unique, non-empty names), made once.
    Signals::new(f, names.clone(), u.clone(), vec![Vec::new(); names.len()]).map_err(|cause| {
        Rpc3Error::Signals {
            file: h.source.clone(),
            cause,
        }
    })?;
    let header = StreamHeader {
        fs: f,
        names,
        units: u,
        len: Some(h.len),
    };
    let group = Rpc3Data::empty(h.data_type, h.channels.len(), h.pts_per_group);
    let source = Source::Rpc3 {
        reader,
        group,
        used: 0,
    };
    Ok((source, header))
}

/// A universal file read whole and its header (units as written), its rate checked
/// against `fs` and its channels against what a record needs.
fn open_uff_source(path: &Path, fs: Option<f64>) -> Result<(Source, StreamHeader), FormatError> {
    let r = read_uff(path)?;
    if let Some(fs) = fs {
        check_rate(path, r.fs, fs)?;
    }
    Signals::new(
        r.fs,
        r.names.clone(),
        r.units.clone(),
        vec![Vec::new(); r.names.len()],
    )
    .map_err(|cause| FormatError::Signals {
        path: path.to_path_buf(),
        cause,
    })?;
    let header = StreamHeader {
        fs: r.fs,
        len: r.data.first().map(Vec::len),
        names: r.names,
        units: r.units,
    };
    let source = Source::Memory {
        data: r.data,
        binary: r.binary,
    };
    Ok((source, header))
}

impl TimeHistoryReader {
    /// Opens `path` and reads its header. `fs` (Hz) is needed for a CSV without a `time`
    /// column and must agree with the file's own rate where it has one (1 ppm).
    pub fn open(path: &Path, fs: Option<f64>, units: Units) -> Result<Self, FormatError> {
        let (source, written) = match kind_of(path)? {
            Kind::Csv => open_csv_source(path, fs)?,
            Kind::Rpc3 => open_rpc3_source(path, fs)?,
            Kind::Uff => open_uff_source(path, fs)?,
        };
        check_plausible_rate(path, written.fs, fs)?;
        let factors: Vec<Option<f64>> = match units {
            Units::AsWritten => vec![None; written.names.len()],
            Units::Si => written
                .units
                .iter()
                .map(|u| units::si_factor(u).map(|(f, _)| f))
                .collect(),
        };
        let si_units = written
            .units
            .iter()
            .zip(&factors)
            .map(|(u, f)| match f {
                Some(_) => units::si_factor(u).map_or(u.clone(), |(_, si)| si.to_string()),
                None => u.clone(),
            })
            .collect();
        Ok(TimeHistoryReader {
            path: path.to_path_buf(),
            source,
            header: StreamHeader {
                units: si_units,
                ..written
            },
            factors,
            index: 0,
        })
    }

    /// What the file says before its samples.
    pub fn header(&self) -> &StreamHeader {
        &self.header
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The RPC III header, for an RPC III file.
    pub fn rpc3_header(&self) -> Option<&Rpc3Header> {
        match &self.source {
            Source::Rpc3 { reader, .. } => Some(reader.header()),
            Source::Csv(_) | Source::Memory { .. } => None,
        }
    }

    /// For a universal file, whether its time responses were binary (58b); `None` for
    /// other kinds.
    pub fn uff_binary(&self) -> Option<bool> {
        match &self.source {
            Source::Memory { binary, .. } => Some(*binary),
            Source::Csv(_) | Source::Rpc3 { .. } => None,
        }
    }

    /// Samples per channel handed out so far.
    pub fn position(&self) -> usize {
        self.index
    }

    /// Reads the next up to `max` samples of every channel into `block` (replacing what
    /// it held); returns how many, 0 at the end of the record. Fewer than `max` only at
    /// the end.
    pub fn read_block(&mut self, max: usize, block: &mut Block) -> Result<usize, FormatError> {
        let n = self.header.names.len();
        block.reset(n, self.index);
        let got = match &mut self.source {
            Source::Csv(r) => r.read_block(max, &mut block.data)?,
            Source::Memory { data, .. } => {
                let from = self.index;
                let take = data
                    .first()
                    .map_or(0, |c| c.len().saturating_sub(from).min(max));
                for (out, c) in block.data.iter_mut().zip(data.iter()) {
                    out.extend_from_slice(&c[from..from + take]);
                }
                take
            }
            Source::Rpc3 {
                reader,
                group,
                used,
            } => read_rpc3_values(reader, group, used, max, block)?,
        };
        self.to_si(block)?;
        self.index += got;
        Ok(got)
    }

    /// Converts a block to SI in place, exactly as [`units::to_si`] converts a record
    /// (one multiplication per value), refusing a value that overflows.
    fn to_si(&self, block: &mut Block) -> Result<(), FormatError> {
        for (c, (ch, f)) in block.data.iter_mut().zip(&self.factors).enumerate() {
            let Some(f) = *f else { continue };
            ch.iter_mut().for_each(|v| *v *= f);
            if let Some(i) = ch.iter().position(|v| !v.is_finite()) {
                let e = SignalError::NonFinite {
                    channel: self.header.names[c].clone(),
                    index: block.start + i,
                    value: ch[i],
                };
                return Err(FormatError::Signals {
                    path: self.path.clone(),
                    cause: e,
                });
            }
        }
        Ok(())
    }

    /// Reads the rest of the record into memory.
    pub fn read_all(mut self) -> Result<Signals, FormatError> {
        let n = self.header.n_channels();
        let cap = self.header.len.unwrap_or(0);
        let mut data: Vec<Vec<f64>> = (0..n).map(|_| Vec::with_capacity(cap)).collect();
        let mut block = Block::new();
        while self.read_block(1 << 16, &mut block)? > 0 {
            for (d, b) in data.iter_mut().zip(&block.data) {
                d.extend_from_slice(b);
            }
        }
        let h = self.header;
        Signals::new(h.fs, h.names, h.units, data).map_err(|cause| FormatError::Signals {
            path: self.path,
            cause,
        })
    }
}

/// Appends up to `max` values (count x scale, or the stored float) of every channel to
/// `block`, from the RPC III group read last (`used` of it handed out already) and the
/// groups after it; returns how many, fewer only at the end of the file.
fn read_rpc3_values(
    reader: &mut Rpc3Reader<BufReader<File>>,
    group: &mut Rpc3Data,
    used: &mut usize,
    max: usize,
    block: &mut Block,
) -> Result<usize, Rpc3Error> {
    let mut got = 0;
    while got < max {
        let have = group.channel_len(0).unwrap_or(0);
        if *used == have {
            group.clear();
            *used = 0;
            if !reader.append_group(group)? {
                break;
            }
            continue;
        }
        let take = (have - *used).min(max - got);
        let h = reader.header();
        let span = *used..*used + take;
        match group {
            Rpc3Data::Short(d) => {
                for ((out, q), ch) in block.data.iter_mut().zip(d.iter()).zip(&h.channels) {
                    let s = ch.scale;
                    out.extend(q[span.clone()].iter().map(|&q| f64::from(q) * s));
                }
            }
            Rpc3Data::Float(d) => {
                for (out, q) in block.data.iter_mut().zip(d.iter()) {
                    out.extend(q[span.clone()].iter().map(|&v| f64::from(v)));
                }
            }
        }
        *used += take;
        got += take;
    }
    Ok(got)
}

/// Streaming statistics (min, max, mean, rms, std per channel, without overflow): one
/// home, in twr-core; re-exported for the readers' users.
pub use twr_core::stats::{ChannelStats, Stats};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_in_blocks_match_the_whole_record() {
        // An offset far above the spread: a naive sum-of-squares variance would lose
        // every digit here.
        let x: Vec<f64> = (0..10_007)
            .map(|i| 1e6 + ((i * 7919) % 1000) as f64 * 1e-3 - 0.5)
            .collect();
        let y: Vec<f64> = (0..10_007).map(|i| -((i % 13) as f64)).collect();
        let mut st = Stats::new(2);
        let mut i = 0;
        for len in [0usize, 1, 999, 4096, 3, 10_000].iter().cycle() {
            if i >= x.len() {
                break;
            }
            let e = (i + len).min(x.len());
            st.add(&[&x[i..e], &y[i..e]]);
            i = e;
        }
        let s = st.finish();
        for (c, v) in [&x, &y].iter().enumerate() {
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let var = v.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / n;
            assert_eq!(s[c].count, v.len());
            assert_eq!(
                s[c].rms,
                twr_core::rms(v),
                "rms is the in-memory one exactly"
            );
            assert!(
                (s[c].mean - mean).abs() <= 1e-14 * mean.abs().max(1.0),
                "{c}"
            );
            assert!(
                (s[c].std - var.sqrt()).abs() <= 1e-9 * var.sqrt(),
                "{c}: {} vs {}",
                s[c].std,
                var.sqrt()
            );
            assert_eq!(s[c].min, v.iter().copied().reduce(f64::min));
            assert_eq!(s[c].max, v.iter().copied().reduce(f64::max));
        }
        // Spread of x: uniform over a grid of 1000 steps of 1e-3, std about 0.2887.
        assert!((s[0].std - 0.2887).abs() < 1e-3, "{}", s[0].std);
        let empty = Stats::new(1).finish();
        assert_eq!((empty[0].min, empty[0].rms, empty[0].count), (None, 0.0, 0));
    }
}
