//! Building a file from a time history: the writer's choices (storage, framing, scales,
//! what to do with a value that does not fit) and its one quantiser.

use twr_core::Signals;

use super::error::Rpc3Error;
use super::file::{DataType, Rpc3Channel, Rpc3Data, Rpc3File};

/// The 16-bit count the writer maps the largest |value| of a channel to, and writes as
/// `INT_FULL_SCALE` (2^15 − 16, the MTS default; it leaves headroom below 32767).
pub const DEFAULT_INT_FULL_SCALE: i32 = 32752;
/// Largest count magnitude the writer stores (−32768 is never written, so the integer
/// range is symmetric).
pub const MAX_COUNT: i32 = 32767;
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

impl Rpc3File {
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
        let mut data = Rpc3Data::empty(opts.data_type, n, s.len());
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
pub(crate) fn check_framing(ppf: usize, ppg: usize) -> Result<(), Rpc3Error> {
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
