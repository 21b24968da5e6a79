//! The contents of an RPC III file: its channels, header and samples as stored.

use twr_core::Signals;

use super::error::Rpc3Error;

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

    /// `n` empty channels of `data_type`, each with room for `cap` samples.
    pub fn empty(data_type: DataType, n: usize, cap: usize) -> Rpc3Data {
        match data_type {
            DataType::ShortInteger => {
                Rpc3Data::Short((0..n).map(|_| Vec::with_capacity(cap)).collect())
            }
            DataType::FloatingPoint => {
                Rpc3Data::Float((0..n).map(|_| Vec::with_capacity(cap)).collect())
            }
        }
    }

    /// Empties every channel, keeping their memory.
    pub fn clear(&mut self) {
        match self {
            Rpc3Data::Short(d) => d.iter_mut().for_each(Vec::clear),
            Rpc3Data::Float(d) => d.iter_mut().for_each(Vec::clear),
        }
    }
}

/// Everything of an RPC III file but its samples: what [`Rpc3Reader`](crate::rpc3::Rpc3Reader) reads up front
/// and what [`Rpc3Writer`](crate::rpc3::Rpc3Writer) needs to start.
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
    /// Samples clipped per channel when this file was built with [`OverflowPolicy::Clip`](crate::rpc3::OverflowPolicy::Clip)
    /// (empty or all zero otherwise, and for files read).
    pub clipped: Vec<usize>,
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
}
