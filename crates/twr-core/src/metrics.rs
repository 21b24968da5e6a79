//! Error metrics of a replication: how well a response matches its target.
//!
//! Definitions follow the paper and DESIGN.md:
//! - relative rms error = rms(target - response) / rms(target) (paper figures 12, 14);
//!   for a rotation whose target is zero, the denominator may be the rms of the
//!   translation target of the same pair ("relative to the Z target level");
//! - signal rms error = (rms(target) - rms(response)) / rms(target) (paper eq. 1);
//! - ASD error in dB per line = 10 log10(ASD(response) / ASD(target)) (paper eq. 2),
//!   summarised as the maximum |dB| over a band;
//! - peak error = (peak|response| - peak|target|) / peak|target|.

use crate::fftfilt::band_pass;
use crate::signals::{by_name_pairs, rms, Signals};
use crate::spectra::{psd, SpectraError, WelchConfig};
use crate::stats::ratio;
use serde::Serialize;
use thiserror::Error;

/// Why metrics could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MetricsError {
    #[error("target and response have different sample rates ({target} Hz and {response} Hz)")]
    SampleRate { target: f64, response: f64 },
    #[error("target and response have different lengths ({target} and {response} samples)")]
    Length { target: usize, response: usize },
    #[error("target channel '{0}' is missing from the response (response channels: {1})")]
    MissingChannel(String, String),
    #[error("normalisation reference channel '{0}' is not a target channel")]
    MissingReference(String),
    #[error("channel '{channel}' is in '{response}' in the response but '{target}' in the target (units compared after conversion to SI)")]
    Unit {
        channel: String,
        target: String,
        response: String,
    },
    #[error("band {lo}-{hi} Hz is empty or reaches above the Nyquist frequency {nyquist} Hz (fs/2); give 0 <= LO < HI <= {nyquist}")]
    Band { lo: f64, hi: f64, nyquist: f64 },
    #[error("band {lo}-{hi} Hz holds no frequency line above 0 Hz: the lines are {spacing} Hz apart ({what}); widen the band to at least {spacing} Hz")]
    BandWithoutLine {
        lo: f64,
        hi: f64,
        /// Line spacing that leaves the band empty, Hz.
        spacing: f64,
        /// Which resolution: the Welch block's or the whole record's.
        what: String,
    },
    #[error("Welch block of {block} samples is longer than the record of {len} samples; give a block of 2 to {len} samples")]
    BlockLongerThanRecord { block: usize, len: usize },
    // Not `#[from]`: a source would make anyhow print the spectral message twice.
    #[error("spectral estimate failed: {0}")]
    Spectra(SpectraError),
}

impl From<SpectraError> for MetricsError {
    fn from(e: SpectraError) -> Self {
        MetricsError::Spectra(e)
    }
}

/// rms(target - response) / rms(target). Infinite if the target is zero and the
/// response is not; 0 if both are zero.
pub fn relative_rms_error(target: &[f64], response: &[f64]) -> f64 {
    relative_rms_error_ref(target, response, rms(target))
}

/// rms(target - response) / `reference_rms`: the paper's normalisation of a
/// zero-target rotation by the rms of its pair's translation target.
pub fn relative_rms_error_ref(target: &[f64], response: &[f64], reference_rms: f64) -> f64 {
    ratio(rms_of_difference(target, response), reference_rms)
}

/// (rms(target) - rms(response)) / rms(target) (paper eq. 1): positive when the
/// response is too small.
pub fn signal_rms_error(target: &[f64], response: &[f64]) -> f64 {
    let t = rms(target);
    ratio(t - rms(response), t)
}

/// (peak|response| - peak|target|) / peak|target|.
pub fn peak_error(target: &[f64], response: &[f64]) -> f64 {
    let t = peak(target);
    ratio(peak(response) - t, t)
}

/// Largest absolute value of a slice.
pub fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

/// rms of the sample-wise difference (over the shorter length; accurate to rounding
/// over the range of `f64`, as [`crate::rms`]).
pub fn rms_of_difference(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    crate::signals::rms_of(n, || a.iter().zip(b).map(|(x, y)| x - y))
}

/// ASD error per frequency line (paper eq. 2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AsdError {
    /// Line frequencies, Hz.
    pub freq_hz: Vec<f64>,
    /// 10 log10(ASD(response) / ASD(target)) per line; `None` where the target ASD is
    /// below the floor (60 dB under its peak) and the ratio means nothing.
    pub db: Vec<Option<f64>>,
}

impl AsdError {
    /// Largest |dB| over the lines inside `[lo, hi]` Hz that carry target energy.
    pub fn max_abs_db(&self, lo: f64, hi: f64) -> Option<f64> {
        self.freq_hz
            .iter()
            .zip(&self.db)
            .filter(|(f, _)| **f >= lo && **f <= hi)
            .filter_map(|(_, d)| d.map(f64::abs))
            .fold(None, |m, d| Some(m.map_or(d, |m: f64| m.max(d))))
    }
}

/// Lines whose target PSD is this far (as a ratio) under the target's peak PSD are
/// left out of the ASD error: a ratio of two near-zero estimates is noise.
const ASD_FLOOR: f64 = 1e-6;

/// ASD error of `response` against `target` per Welch line.
pub fn asd_error_db(
    target: &[f64],
    response: &[f64],
    fs: f64,
    cfg: &WelchConfig,
) -> Result<AsdError, SpectraError> {
    let (freq, pt) = psd(target, fs, cfg)?;
    let (_, pr) = psd(response, fs, cfg)?;
    let floor = pt.iter().cloned().fold(0.0, f64::max) * ASD_FLOOR;
    let db = pt
        .iter()
        .zip(&pr)
        .map(|(&t, &r)| {
            if t > floor && t > 0.0 && r > 0.0 {
                Some(10.0 * (r / t).log10())
            } else {
                None
            }
        })
        .collect();
    Ok(AsdError { freq_hz: freq, db })
}

/// How [`compare`] computes its metrics (default: whole record, default Welch).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MetricOptions {
    /// Restrict every metric to this band, Hz (brick-wall over the whole record for the
    /// time-domain metrics; the line range for the ASD error). `None`: whole record.
    pub band: Option<(f64, f64)>,
    /// Welch settings of the ASD error.
    pub welch: WelchConfig,
    /// `(channel, reference)`: normalise the relative rms error of `channel` by the rms
    /// of the `reference` target channel (the paper's Pitch-by-Z normalisation).
    pub normalise_by: Vec<(String, String)>,
}

/// Every metric of one channel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelMetrics {
    /// Channel name (shared by target and response).
    pub channel: String,
    /// rms of the target, channel unit.
    pub target_rms: f64,
    /// rms of the response, channel unit.
    pub response_rms: f64,
    /// rms(target - response) / normaliser (fraction).
    pub relative_rms_error: f64,
    /// Target channel whose rms normalised the relative error (itself by default).
    pub normalised_by: String,
    /// (rms(target) - rms(response)) / rms(target) (fraction; paper eq. 1).
    pub signal_rms_error: f64,
    /// Peak error (fraction).
    pub peak_error: f64,
    /// Largest |ASD error| over the band, dB; `None` if the target has no energy in
    /// the band (a record shorter than a Welch block is refused by [`compare`]).
    pub max_asd_error_db: Option<f64>,
}

/// Refuses a pair of records whose sample rates or lengths differ.
fn check_records(target: &Signals, response: &Signals) -> Result<(), MetricsError> {
    if target.fs() != response.fs() {
        return Err(MetricsError::SampleRate {
            target: target.fs(),
            response: response.fs(),
        });
    }
    if target.len() != response.len() {
        return Err(MetricsError::Length {
            target: target.len(),
            response: response.len(),
        });
    }
    Ok(())
}

/// Index in `response` of every target channel (matched by name), refusing a missing
/// channel and a unit that differs. Units are compared as read, i.e. after the readers'
/// conversion to SI (mm against m is the same quantity); an empty unit says nothing
/// and matches any, as in the session's response check.
fn match_channels(target: &Signals, response: &Signals) -> Result<Vec<usize>, MetricsError> {
    by_name_pairs(target, response, MetricsError::MissingChannel, |i, r| {
        let (tu, ru) = (&target.units()[i], &response.units()[r]);
        if !tu.is_empty() && !ru.is_empty() && tu != ru {
            return Err(MetricsError::Unit {
                channel: target.names()[i].clone(),
                target: tu.clone(),
                response: ru.clone(),
            });
        }
        Ok(r)
    })
}

/// True when some line `k * spacing` with `k >= 1` lies in `[lo, hi]` (the lines'
/// frequencies computed as the FFT and `band_pass` compute them, `k * (fs / n)`).
fn has_line_above_dc(lo: f64, hi: f64, spacing: f64) -> bool {
    let k = (lo / spacing).ceil().max(1.0);
    // The line just below the rounded-up index may still be >= lo by rounding.
    [k - 1.0, k]
        .iter()
        .any(|&k| k >= 1.0 && k * spacing >= lo && k * spacing <= hi)
}

/// Refuses a band above fs/2, and a band with no line above DC at the resolution of
/// the Welch block (the ASD error) or of the whole record (the brick-wall band-pass of
/// the time-domain metrics): such a band leaves only DC or nothing, and the metrics of
/// it would be rounding noise.
fn check_band(lo: f64, hi: f64, fs: f64, len: usize, block: usize) -> Result<(), MetricsError> {
    let nyquist = fs / 2.0;
    if !(lo >= 0.0 && lo < hi && hi <= nyquist) {
        return Err(MetricsError::Band { lo, hi, nyquist });
    }
    for (n, what) in [
        (block, format!("fs {fs} Hz / Welch block {block} samples")),
        (len, format!("fs {fs} Hz / record {len} samples")),
    ] {
        let spacing = fs / n as f64;
        if !has_line_above_dc(lo, hi, spacing) {
            return Err(MetricsError::BandWithoutLine {
                lo,
                hi,
                spacing,
                what,
            });
        }
    }
    Ok(())
}

/// Computes [`ChannelMetrics`] for every target channel against the response channel
/// of the same name (the response may carry more channels). Everything is checked
/// before anything is computed: equal rates and lengths, every channel present in the
/// same unit, a Welch block of 2 samples up to the record's length, and a band (if
/// any) below fs/2 holding at least one line above DC.
pub fn compare(
    target: &Signals,
    response: &Signals,
    opts: &MetricOptions,
) -> Result<Vec<ChannelMetrics>, MetricsError> {
    check_records(target, response)?;
    let r_idx = match_channels(target, response)?;
    opts.welch.validate()?;
    if opts.welch.block > target.len() {
        return Err(MetricsError::BlockLongerThanRecord {
            block: opts.welch.block,
            len: target.len(),
        });
    }
    let fs = target.fs();
    let nyquist = fs / 2.0;
    if let Some((lo, hi)) = opts.band {
        check_band(lo, hi, fs, target.len(), opts.welch.block)?;
    }
    let mut ref_idx = Vec::with_capacity(target.n_channels());
    for name in target.names() {
        let reference = opts
            .normalise_by
            .iter()
            .find(|(c, _)| c == name)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| name.clone());
        let i = target
            .index_of(&reference)
            .ok_or_else(|| MetricsError::MissingReference(reference.clone()))?;
        ref_idx.push((reference, i));
    }
    let limit = |x: &[f64]| -> Vec<f64> {
        match opts.band {
            Some((lo, hi)) => band_pass(x, fs, lo, hi),
            None => x.to_vec(),
        }
    };
    let targets: Vec<Vec<f64>> = target.data().iter().map(|c| limit(c)).collect();
    let (lo, hi) = opts.band.unwrap_or((0.0, nyquist));
    let mut out = Vec::with_capacity(target.n_channels());
    for (i, name) in target.names().iter().enumerate() {
        let t = &targets[i];
        let r = limit(response.channel(r_idx[i]));
        let (reference, ref_i) = &ref_idx[i];
        let asd = asd_error_db(t, &r, fs, &opts.welch)?.max_abs_db(lo, hi);
        out.push(ChannelMetrics {
            channel: name.clone(),
            target_rms: rms(t),
            response_rms: rms(&r),
            relative_rms_error: relative_rms_error_ref(t, &r, rms(&targets[*ref_i])),
            normalised_by: reference.clone(),
            signal_rms_error: signal_rms_error(t, &r),
            peak_error: peak_error(t, &r),
            max_asd_error_db: asd,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn sine(n: usize, fs: f64, f: f64, a: f64, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| a * (2.0 * PI * f * i as f64 / fs + phase).sin())
            .collect()
    }

    #[test]
    fn hand_computed_cases() {
        let t = [1.0, -1.0, 1.0, -1.0];
        let r = [0.9, -0.9, 0.9, -0.9];
        // rms(t - r) = 0.1, rms(t) = 1.
        assert!((relative_rms_error(&t, &r) - 0.1).abs() < 1e-15);
        assert!((signal_rms_error(&t, &r) - 0.1).abs() < 1e-15);
        assert!((peak_error(&t, &r) + 0.1).abs() < 1e-15);
        // Normalised by another level: 0.1 / 2.
        assert!((relative_rms_error_ref(&t, &r, 2.0) - 0.05).abs() < 1e-15);
        assert_eq!(relative_rms_error(&[0.0; 3], &[0.0; 3]), 0.0);
        assert_eq!(relative_rms_error(&[0.0; 3], &[1.0; 3]), f64::INFINITY);
    }

    #[test]
    fn a_phase_error_shows_in_rms_error_not_in_signal_rms() {
        // Same amplitude, phase off by phi: rms error = 2 sin(phi/2), signal rms = 0.
        let (n, fs) = (1000, 1000.0);
        let phi = 0.1;
        let t = sine(n, fs, 5.0, 1.0, 0.0);
        let r = sine(n, fs, 5.0, 1.0, phi);
        assert!((relative_rms_error(&t, &r) - 2.0 * (phi / 2.0).sin()).abs() < 1e-12);
        assert!(signal_rms_error(&t, &r).abs() < 1e-12);
    }

    #[test]
    fn asd_error_of_a_scaled_signal_is_twenty_log_of_the_scale() {
        let (n, fs) = (16384, 1024.0);
        let t: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0 - 0.5)
            .collect();
        let r: Vec<f64> = t.iter().map(|v| 1.1 * v).collect();
        let cfg = WelchConfig {
            block: 1024,
            ..WelchConfig::default()
        };
        let e = asd_error_db(&t, &r, fs, &cfg).unwrap();
        let want = 20.0 * 1.1f64.log10();
        for d in e.db.iter().flatten() {
            assert!((d - want).abs() < 1e-9);
        }
        assert!((e.max_abs_db(0.0, 512.0).unwrap() - want).abs() < 1e-9);
    }

    #[test]
    fn compare_normalises_pitch_by_z_and_limits_to_a_band() {
        let (n, fs) = (4096, 1024.0);
        let z = sine(n, fs, 5.0, 1e-3, 0.0);
        let p = vec![0.0; n];
        let target = Signals::from_channels(fs, &["Z", "P"], vec![z.clone(), p]).unwrap();
        // Response: Z exact plus a 200 Hz ripple; P a 1 % pitch at 5 Hz.
        let ripple = sine(n, fs, 200.0, 1e-4, 0.0);
        let zr: Vec<f64> = z.iter().zip(&ripple).map(|(a, b)| a + b).collect();
        let pr = sine(n, fs, 5.0, 1e-5, 0.3);
        let resp =
            Signals::from_channels(fs, &["P", "Z", "extra"], vec![pr, zr, vec![0.0; n]]).unwrap();
        let opts = MetricOptions {
            normalise_by: vec![("P".into(), "Z".into())],
            welch: WelchConfig {
                block: 1024,
                ..WelchConfig::default()
            },
            ..MetricOptions::default()
        };
        let m = compare(&target, &resp, &opts).unwrap();
        assert_eq!(m[0].channel, "Z");
        assert!((m[0].relative_rms_error - 0.1).abs() < 1e-9);
        assert_eq!(m[1].normalised_by, "Z");
        assert!((m[1].relative_rms_error - 0.01).abs() < 1e-9);
        // In 0-50 Hz the ripple is gone.
        let banded = compare(
            &target,
            &resp,
            &MetricOptions {
                band: Some((0.0, 50.0)),
                ..opts
            },
        )
        .unwrap();
        assert!(banded[0].relative_rms_error < 1e-9);
    }

    #[test]
    fn compare_refuses_mismatched_records() {
        let a = Signals::from_channels(10.0, &["Z"], vec![vec![1.0; 4]]).unwrap();
        let b = Signals::from_channels(20.0, &["Z"], vec![vec![1.0; 4]]).unwrap();
        let c = Signals::from_channels(10.0, &["X"], vec![vec![1.0; 4]]).unwrap();
        assert!(matches!(
            compare(&a, &b, &MetricOptions::default()),
            Err(MetricsError::SampleRate { .. })
        ));
        let e = compare(&a, &c, &MetricOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "target channel 'Z' is missing from the response (response channels: X)"
        );
    }

    fn with_unit(name: &str, unit: &str, x: Vec<f64>) -> Signals {
        Signals::new(1024.0, vec![name.into()], vec![unit.into()], vec![x]).unwrap()
    }

    #[test]
    fn compare_refuses_a_unit_mismatch_naming_channel_and_units() {
        let x = sine(4096, 1024.0, 5.0, 1.0, 0.0);
        let t = with_unit("Z", "m", x.clone());
        let opts = MetricOptions::default();
        let e = compare(&t, &with_unit("Z", "N", x.clone()), &opts).unwrap_err();
        assert_eq!(
            e.to_string(),
            "channel 'Z' is in 'N' in the response but 'm' in the target \
             (units compared after conversion to SI)"
        );
        // The same unit, or a file that names none, compares.
        assert!(compare(&t, &with_unit("Z", "m", x.clone()), &opts).is_ok());
        assert!(compare(&t, &with_unit("Z", "", x), &opts).is_ok());
    }

    #[test]
    fn compare_refuses_bands_and_blocks_that_cannot_make_sense() {
        // 8192 samples at 1024 Hz: record lines 0.125 Hz apart, Welch lines 0.5 Hz.
        let x = sine(8192, 1024.0, 5.0, 1.0, 0.0);
        let t = with_unit("Z", "m", x.clone());
        let band = |lo, hi| MetricOptions {
            band: Some((lo, hi)),
            ..MetricOptions::default()
        };
        let e = compare(&t, &t, &band(0.0, 0.0001)).unwrap_err();
        assert!(
            matches!(e, MetricsError::BandWithoutLine { spacing, .. } if spacing == 0.5),
            "{e}"
        );
        // 0.2-0.4 Hz holds no Welch line (0.5 Hz apart) though it holds record lines.
        assert!(compare(&t, &t, &band(0.2, 0.4)).is_err());
        // 0.5 Hz itself is a line: the band [0.5, 0.6] is fine.
        assert!(compare(&t, &t, &band(0.5, 0.6)).is_ok());
        let e = compare(&t, &t, &band(0.0, 1e9)).unwrap_err();
        assert_eq!(
            e,
            MetricsError::Band {
                lo: 0.0,
                hi: 1e9,
                nyquist: 512.0
            }
        );
        assert!(compare(&t, &t, &band(0.0, 512.0)).is_ok());
        let long = MetricOptions {
            welch: WelchConfig::with_block(100_000),
            ..MetricOptions::default()
        };
        assert_eq!(
            compare(&t, &t, &long).unwrap_err().to_string(),
            "Welch block of 100000 samples is longer than the record of 8192 samples; \
             give a block of 2 to 8192 samples"
        );
        // A bad block is said once (no repeated source text).
        let zero = MetricOptions {
            welch: WelchConfig::with_block(0),
            ..MetricOptions::default()
        };
        let e = compare(&t, &t, &zero).unwrap_err();
        assert!(std::error::Error::source(&e).is_none());
        assert_eq!(
            e.to_string(),
            "spectral estimate failed: block length must be at least 2 samples, got 0"
        );
    }
}
