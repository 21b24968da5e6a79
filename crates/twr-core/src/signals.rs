//! Multi-channel time histories: the one data type every part of twr passes around.

use thiserror::Error;

/// Why a [`Signals`] could not be built or transformed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SignalError {
    #[error("sample rate must be finite and positive, got {0} Hz")]
    BadSampleRate(f64),
    #[error("{names} channel names were given for {channels} channels")]
    NameCount { names: usize, channels: usize },
    #[error("{units} units were given for {channels} channels")]
    UnitCount { units: usize, channels: usize },
    #[error("channel '{channel}' has {len} samples but channel '{first}' has {first_len}")]
    UnequalLength {
        channel: String,
        len: usize,
        first: String,
        first_len: usize,
    },
    #[error("channel '{channel}' has a non-finite sample ({value}) at index {index}")]
    NonFinite {
        channel: String,
        index: usize,
        value: f64,
    },
    #[error("channel name '{0}' appears more than once")]
    DuplicateName(String),
    #[error("channel name at position {0} is empty")]
    EmptyName(usize),
    #[error("no channel named '{wanted}' (channels are: {available})")]
    MissingChannel { wanted: String, available: String },
}

/// A multi-channel time history sampled at one uniform rate.
///
/// Samples are stored channel-major (`data[channel][sample]`) in SI units; `units`
/// names the unit of each channel as the user sees it (e.g. `"m"`, `"rad"`).
/// Every constructor checks the invariants, so a `Signals` in hand is always sound:
/// positive finite sample rate, unique non-empty names, equal lengths, finite samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
    data: Vec<Vec<f64>>,
}

impl Signals {
    /// Builds a time history; `fs` in Hz, one name and one unit per channel
    /// (an empty unit string means "unitless or unknown").
    pub fn new(
        fs: f64,
        names: Vec<String>,
        units: Vec<String>,
        data: Vec<Vec<f64>>,
    ) -> Result<Self, SignalError> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(SignalError::BadSampleRate(fs));
        }
        if names.len() != data.len() {
            return Err(SignalError::NameCount {
                names: names.len(),
                channels: data.len(),
            });
        }
        if units.len() != data.len() {
            return Err(SignalError::UnitCount {
                units: units.len(),
                channels: data.len(),
            });
        }
        check_names(&names)?;
        if let Some(first) = data.first() {
            for (c, ch) in data.iter().enumerate() {
                if ch.len() != first.len() {
                    return Err(SignalError::UnequalLength {
                        channel: names[c].clone(),
                        len: ch.len(),
                        first: names[0].clone(),
                        first_len: first.len(),
                    });
                }
            }
        }
        for (c, ch) in data.iter().enumerate() {
            if let Some(index) = ch.iter().position(|v| !v.is_finite()) {
                return Err(SignalError::NonFinite {
                    channel: names[c].clone(),
                    index,
                    value: ch[index],
                });
            }
        }
        Ok(Self {
            fs,
            names,
            units,
            data,
        })
    }

    /// Like [`Signals::new`] with every unit left empty.
    pub fn from_channels(
        fs: f64,
        names: &[&str],
        data: Vec<Vec<f64>>,
    ) -> Result<Self, SignalError> {
        let units = vec![String::new(); names.len()];
        Self::new(
            fs,
            names.iter().map(|s| s.to_string()).collect(),
            units,
            data,
        )
    }

    /// All-zero channels of `len` samples, with the given names and units.
    pub fn zeros(
        fs: f64,
        names: Vec<String>,
        units: Vec<String>,
        len: usize,
    ) -> Result<Self, SignalError> {
        let data = vec![vec![0.0; len]; names.len()];
        Self::new(fs, names, units, data)
    }

    /// Sample rate, Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// Sample interval, s.
    pub fn dt(&self) -> f64 {
        1.0 / self.fs
    }

    /// Number of samples per channel.
    pub fn len(&self) -> usize {
        self.data.first().map_or(0, Vec::len)
    }

    /// True when there are no samples (or no channels).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Duration of the record, s (`len / fs`).
    pub fn duration(&self) -> f64 {
        self.len() as f64 / self.fs
    }

    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.data.len()
    }

    /// Channel names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Channel units, in order.
    pub fn units(&self) -> &[String] {
        &self.units
    }

    /// All samples, channel-major.
    pub fn data(&self) -> &[Vec<f64>] {
        &self.data
    }

    /// Consumes the record, returning its channel-major samples.
    pub fn into_data(self) -> Vec<Vec<f64>> {
        self.data
    }

    /// Samples of channel `i`.
    pub fn channel(&self, i: usize) -> &[f64] {
        &self.data[i]
    }

    /// Position of the channel called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Samples of the channel called `name`, or an error listing the channels there are.
    pub fn by_name(&self, name: &str) -> Result<&[f64], SignalError> {
        self.index_of(name)
            .map(|i| self.data[i].as_slice())
            .ok_or_else(|| self.missing(name))
    }

    /// A new record holding the named channels, in the order given.
    pub fn select(&self, names: &[&str]) -> Result<Signals, SignalError> {
        let mut idx = Vec::with_capacity(names.len());
        for n in names {
            idx.push(self.index_of(n).ok_or_else(|| self.missing(n))?);
        }
        Ok(Signals {
            fs: self.fs,
            names: idx.iter().map(|&i| self.names[i].clone()).collect(),
            units: idx.iter().map(|&i| self.units[i].clone()).collect(),
            data: idx.iter().map(|&i| self.data[i].clone()).collect(),
        })
    }

    /// Samples `start..end` of every channel.
    pub fn slice(&self, start: usize, end: usize) -> Signals {
        let end = end.min(self.len());
        let start = start.min(end);
        Signals {
            fs: self.fs,
            names: self.names.clone(),
            units: self.units.clone(),
            data: self.data.iter().map(|c| c[start..end].to_vec()).collect(),
        }
    }

    /// The same record with other channel names (same count, checked).
    pub fn renamed(self, names: Vec<String>) -> Result<Signals, SignalError> {
        Signals::new(self.fs, names, self.units, self.data)
    }

    /// Time of sample `i`, s, counted from the first sample.
    pub fn time(&self, i: usize) -> f64 {
        i as f64 / self.fs
    }

    fn missing(&self, name: &str) -> SignalError {
        SignalError::MissingChannel {
            wanted: name.to_string(),
            available: self.names.join(", "),
        }
    }
}

/// Each channel of `target` with the channel of the same name in `response` (which may
/// hold more), in target order: `pair(i, r)` for target channel `i` and response
/// channel `r`, stopping at the first error. A target channel that `response` lacks is
/// `missing(its name, the response's names joined by ", ")`, met in its turn. The
/// matching every target/response comparison does (metrics, damage ratios).
pub fn by_name_pairs<T, E>(
    target: &Signals,
    response: &Signals,
    missing: impl Fn(String, String) -> E,
    mut pair: impl FnMut(usize, usize) -> Result<T, E>,
) -> Result<Vec<T>, E> {
    let mut out = Vec::with_capacity(target.n_channels());
    for (i, name) in target.names().iter().enumerate() {
        let Some(r) = response.index_of(name) else {
            return Err(missing(name.clone(), response.names().join(", ")));
        };
        out.push(pair(i, r)?);
    }
    Ok(out)
}

fn check_names(names: &[String]) -> Result<(), SignalError> {
    for (i, n) in names.iter().enumerate() {
        if n.trim().is_empty() {
            return Err(SignalError::EmptyName(i));
        }
        if names[..i].contains(n) {
            return Err(SignalError::DuplicateName(n.clone()));
        }
    }
    Ok(())
}

/// Root-mean-square of a slice (0 for an empty one), accurate to rounding over the whole
/// range of `f64`: where the sum of squares overflows (values above about 1e154) or
/// underflows (a sum below 1e-290), the values are scaled by the largest before
/// squaring.
pub fn rms(x: &[f64]) -> f64 {
    rms_of(x.len(), || x.iter().copied())
}

/// The rms of the `n` values `values()` yields: the plain sum of squares, and only when
/// that overflowed or underflowed the sum of squares scaled by the largest magnitude.
pub(crate) fn rms_of<I: Iterator<Item = f64>>(n: usize, values: impl Fn() -> I) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let sum: f64 = values().map(|v| v * v).sum();
    // Below this the squares of values near 1e-154 have lost precision (subnormal).
    const TINY: f64 = 1e-290;
    if sum.is_finite() && sum > TINY {
        return (sum / n as f64).sqrt();
    }
    let m = values().fold(0.0f64, |m, v| m.max(v.abs()));
    if !m.is_finite() || m == 0.0 {
        // inf or NaN in the data (NaN is dropped by max, so look for it), or all zeros.
        return if values().any(f64::is_nan) {
            f64::NAN
        } else {
            m
        };
    }
    let scaled: f64 = values().map(|v| (v / m) * (v / m)).sum();
    m * (scaled / n as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Vec<String> {
        n.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn channels_pair_by_name_in_target_order_and_stop_at_the_first_error() {
        let t = Signals::from_channels(1.0, &["a", "b"], vec![vec![1.0], vec![2.0]]).unwrap();
        let r = Signals::from_channels(1.0, &["x", "b", "a"], vec![vec![0.0]; 3]).unwrap();
        let missing = |n: String, have: String| format!("no {n} in {have}");
        let pairs = by_name_pairs(&t, &r, missing, |i, j| Ok::<_, String>((i, j)));
        assert_eq!(pairs, Ok(vec![(0, 2), (1, 1)]));
        let short = Signals::from_channels(1.0, &["b"], vec![vec![0.0]]).unwrap();
        let e = by_name_pairs(&t, &short, missing, |i, j| Ok((i, j)));
        assert_eq!(e, Err("no a in b".to_string()));
        // Channel a's own error comes before b is found missing.
        let r2 = Signals::from_channels(1.0, &["a"], vec![vec![0.0]]).unwrap();
        let e = by_name_pairs(&t, &r2, missing, |i, _| Err::<(), _>(format!("pair {i}")));
        assert_eq!(e, Err("pair 0".to_string()));
    }

    #[test]
    fn rms_is_exact_where_squares_overflow_or_underflow() {
        assert_eq!(rms(&[]), 0.0);
        assert_eq!(rms(&[3.0, -3.0, 3.0, -3.0]), 3.0);
        for scale in [1e200, 1e-200, 1e300, 1e-300] {
            let x = [3.0 * scale, -4.0 * scale];
            let want = 12.5f64.sqrt() * scale;
            let got = rms(&x);
            assert!(
                (got / want - 1.0).abs() < 1e-15,
                "scale {scale}: {got} vs {want}"
            );
        }
        assert_eq!(rms(&[0.0, 0.0]), 0.0);
        assert_eq!(rms(&[1.0, f64::INFINITY]), f64::INFINITY);
        assert!(rms(&[1e200, f64::NAN]).is_nan());
        assert!(rms(&[1.0, f64::NAN]).is_nan());
    }

    #[test]
    fn refuses_unequal_lengths_naming_the_channel() {
        let e = Signals::from_channels(10.0, &["a", "b"], vec![vec![0.0; 3], vec![0.0; 2]])
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "channel 'b' has 2 samples but channel 'a' has 3"
        );
    }

    #[test]
    fn refuses_non_finite_naming_channel_and_index() {
        let e = Signals::from_channels(
            10.0,
            &["a", "b"],
            vec![vec![0.0; 3], vec![0.0, 1.0, f64::NAN]],
        )
        .unwrap_err();
        assert!(
            matches!(e, SignalError::NonFinite { ref channel, index: 2, .. } if channel == "b")
        );
        assert!(e.to_string().contains("channel 'b'"));
        assert!(e.to_string().contains("index 2"));
    }

    #[test]
    fn refuses_bad_sample_rates() {
        for fs in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            assert!(matches!(
                Signals::from_channels(fs, &["a"], vec![vec![1.0]]),
                Err(SignalError::BadSampleRate(_))
            ));
        }
    }

    #[test]
    fn refuses_duplicate_and_empty_names() {
        let d = Signals::new(
            1.0,
            names(&["a", "a"]),
            names(&["", ""]),
            vec![vec![], vec![]],
        );
        assert_eq!(d.unwrap_err(), SignalError::DuplicateName("a".into()));
        let e = Signals::new(
            1.0,
            names(&["a", " "]),
            names(&["", ""]),
            vec![vec![], vec![]],
        );
        assert_eq!(e.unwrap_err(), SignalError::EmptyName(1));
    }

    #[test]
    fn select_and_missing_channel() {
        let s =
            Signals::from_channels(2.0, &["x", "y"], vec![vec![1.0, 2.0], vec![3.0, 4.0]]).unwrap();
        let y = s.select(&["y"]).unwrap();
        assert_eq!(y.channel(0), &[3.0, 4.0]);
        assert_eq!(s.duration(), 1.0);
        let err = s.select(&["z"]).unwrap_err().to_string();
        assert_eq!(err, "no channel named 'z' (channels are: x, y)");
    }

    #[test]
    fn rms_of_a_sine_is_amplitude_over_root_two() {
        let n = 1000;
        let x: Vec<f64> = (0..n)
            .map(|i| 3.0 * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / n as f64).sin())
            .collect();
        assert!((rms(&x) - 3.0 / 2f64.sqrt()).abs() < 1e-12);
    }
}
