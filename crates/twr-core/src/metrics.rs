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
use crate::signals::{rms, Signals};
use crate::spectra::{psd, SpectraError, WelchConfig};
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
    #[error("band {lo}-{hi} Hz is empty or beyond the Nyquist frequency {nyquist} Hz")]
    Band { lo: f64, hi: f64, nyquist: f64 },
    #[error("spectral estimate failed: {0}")]
    Spectra(#[from] SpectraError),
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

/// rms of the sample-wise difference.
pub fn rms_of_difference(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 {
        return 0.0;
    }
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / n as f64).sqrt()
}

fn ratio(num: f64, den: f64) -> f64 {
    if den == 0.0 {
        if num == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        num / den
    }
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
    /// Largest |ASD error| over the band, dB; `None` if the record is shorter than a
    /// Welch block or the target has no energy.
    pub max_asd_error_db: Option<f64>,
}

/// Computes [`ChannelMetrics`] for every target channel against the response channel
/// of the same name (the response may carry more channels).
pub fn compare(
    target: &Signals,
    response: &Signals,
    opts: &MetricOptions,
) -> Result<Vec<ChannelMetrics>, MetricsError> {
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
    let fs = target.fs();
    let nyquist = fs / 2.0;
    if let Some((lo, hi)) = opts.band {
        if !(lo < hi && lo < nyquist && hi > 0.0) {
            return Err(MetricsError::Band { lo, hi, nyquist });
        }
    }
    let limit = |x: &[f64]| -> Vec<f64> {
        match opts.band {
            Some((lo, hi)) => band_pass(x, fs, lo, hi),
            None => x.to_vec(),
        }
    };
    let targets: Vec<Vec<f64>> = target.data().iter().map(|c| limit(c)).collect();
    let mut out = Vec::with_capacity(target.n_channels());
    for (i, name) in target.names().iter().enumerate() {
        let r_idx = response.index_of(name).ok_or_else(|| {
            MetricsError::MissingChannel(name.clone(), response.names().join(", "))
        })?;
        let t = &targets[i];
        let r = limit(response.channel(r_idx));
        let reference = opts
            .normalise_by
            .iter()
            .find(|(c, _)| c == name)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| name.clone());
        let ref_idx = target
            .index_of(&reference)
            .ok_or_else(|| MetricsError::MissingReference(reference.clone()))?;
        let asd = if t.len() >= opts.welch.block {
            let (lo, hi) = opts.band.unwrap_or((0.0, nyquist));
            asd_error_db(t, &r, fs, &opts.welch)?.max_abs_db(lo, hi)
        } else {
            None
        };
        out.push(ChannelMetrics {
            channel: name.clone(),
            target_rms: rms(t),
            response_rms: rms(&r),
            relative_rms_error: relative_rms_error_ref(t, &r, rms(&targets[ref_idx])),
            normalised_by: reference,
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
}
