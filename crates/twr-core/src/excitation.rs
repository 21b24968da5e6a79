//! Leakage-free excitation: random-phase multisines in orthogonal MIMO blocks, played as
//! whole periods after a transient, for the best linear approximation ([`crate::bla`]).
//!
//! # The signal
//!
//! One **period** is `period` samples at `fs` Hz; its FFT lines are `df = fs / period`
//! Hz apart and line `k` is at `k df`. The **excited lines** are every line of the band
//! `[f_lo, f_hi]` except DC and Nyquist (a real signal has no phase there). Input `i` of
//! experiment `e` in realization `r` is, over one period (`t` in samples),
//!
//! ```text
//! u_i(t) = sum_k a_i(k) cos(2 pi k t / period + phi_ri(k) + theta_ie),   theta_ie = -2 pi i e / N
//! ```
//!
//! with `a_i(k)` its cosine amplitude per line (input unit), `phi_ri(k)` uniform in
//! `[0, 2 pi)` and independent, and `N` the number of inputs. Because the signal is
//! exactly periodic with a whole number of periods per FFT frame, each line's FFT is one
//! number with no leakage, however lightly damped the rig: `U_i(k) = (period / 2) a_i(k)
//! exp(j (phi + theta))` for the unnormalised FFT `U(k) = sum_t u(t) exp(-2 pi j k t /
//! period)`, and exactly zero (to rounding) off the excited lines.
//!
//! # Levels
//!
//! The amplitudes are flat over the band, or follow a given relative shape per line
//! ([`MultisineSpec::shape`], the same for every input), scaled so the stationary signal
//! of input `i` has rms `rms_i` exactly: `rms_i^2 = sum_k a_i(k)^2 / 2`.
//!
//! # MIMO: orthogonal multisines (the design choice)
//!
//! A MIMO FRF needs the inputs separable at every line: the `N x E` matrix `U(k)` of the
//! input spectra of `E` experiments must have full row rank, and its conditioning sets
//! how much noise the solve `G = Y U^-1` amplifies. Two designs do it (Pintelon and
//! Schoukens, *System Identification: A Frequency Domain Approach*, 2nd ed., sec. 3.7
//! and 3.8; Dobrowiecki, Schoukens and Guillaume, "Optimized excitation signals for MIMO
//! frequency response function measurements", IEEE TIM 55(6), 2006):
//!
//! - `E >= N` independent random-phase realizations, solved by least squares: the
//!   condition number of `U(k)` is random, and with `E = N` it has a heavy tail, so
//!   some lines of a 12-input rig are badly conditioned in every draw;
//! - **orthogonal multisines** (used here): each realization is a block of `E = N`
//!   experiments whose input spectra at every line are `U(k) = diag(U_i(k)) T`, with
//!   `T[i][e] = exp(-2 pi j i e / N)` the `N x N` DFT matrix (a phase rotation per
//!   input and experiment, so every experiment has the same amplitude spectrum and
//!   rms). `T T^H = N I` makes the inputs exactly orthogonal at every line: `U U^H = N
//!   diag(|U_i|^2)`, the normalised input matrix has condition number 1, and the noise
//!   variance of `G` is the smallest a given input power allows (the optimum of
//!   Dobrowiecki et al.). The DFT matrix exists for every `N` (Hadamard only for powers
//!   of 2). Several realizations (new random phases, same `T`) average the
//!   nonlinear distortions and measure them ([`crate::bla`]).
//!
//! # The record
//!
//! Each experiment is played as `transient` periods (discarded: the rig reaches its
//! periodic steady state), then `periods` kept periods, optionally with a raised-cosine
//! fade-in over the first `fade` samples (inside the transient periods) and a fade-out
//! over `fade` more samples after the kept periods (the signal continued periodically),
//! so a rig starts and stops smoothly and the kept periods are untouched. Experiments
//! follow one another: experiment `e` of realization `r` starts at sample `(r N + e)
//! experiment_len` ([`PeriodicLayout`]).
//!
//! # Randomness
//!
//! The phases of input `i` in realization `r` are drawn line by line (increasing
//! frequency) from ChaCha8 stream `r N + i` of the seed `seed ^` [`PHASE_SEED_SALT`]
//! (the salt keeps them apart from the noise streams of [`crate::noise`] with the same
//! seed). Same spec, same bits; a realization does not depend on how many there are.

use num_complex::Complex64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::iter::{IntoParallelIterator, ParallelIterator};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::signals::{SignalError, Signals};

/// XOR-ed into the caller's seed before drawing multisine phases, so a multisine and a
/// noise drive of the same seed ([`crate::noise`]) do not share random numbers.
pub const PHASE_SEED_SALT: u64 = 0x6d75_6c74_6973_696e; // "multisin"

/// Why an excitation design or a periodic layout is not sound.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ExcitationError {
    #[error("sample rate must be finite and positive, got {0} Hz")]
    BadSampleRate(f64),
    #[error("a multisine needs at least one input (no rms was given)")]
    NoInputs,
    #[error("period must be at least 4 samples, got {period}")]
    PeriodTooShort { period: usize },
    #[error("band [{f_lo}, {f_hi}] Hz is not a finite interval with f_lo <= f_hi")]
    BadBand { f_lo: f64, f_hi: f64 },
    #[error("band [{f_lo}, {f_hi}] Hz holds no line of the {df} Hz grid strictly between 0 and Nyquist ({nyquist} Hz)")]
    NoLinesInBand {
        f_lo: f64,
        f_hi: f64,
        df: f64,
        nyquist: f64,
    },
    #[error("input {input}: rms must be finite and positive, got {rms}")]
    BadRms { input: usize, rms: f64 },
    #[error("amplitude shape has {given} values for the {lines} excited lines of the band")]
    ShapeCount { given: usize, lines: usize },
    #[error("amplitude shape at excited line {line} ({freq} Hz) must be finite and positive, got {value}")]
    BadShape { line: usize, freq: f64, value: f64 },
    #[error("at least one kept period is needed, got {periods}")]
    NoKeptPeriods { periods: usize },
    #[error("at least one realization is needed, got {realizations}")]
    NoRealizations { realizations: usize },
    #[error("fade of {fade} samples is longer than the {transient_samples} samples of the transient periods (the fade-in must end before the kept periods)")]
    FadeTooLong {
        fade: usize,
        transient_samples: usize,
    },
    #[error("{experiments} experiments per realization cannot separate {inputs} inputs (at least as many experiments as inputs are needed)")]
    TooFewExperiments { experiments: usize, inputs: usize },
    #[error("excited line {line} is not strictly between DC and Nyquist (line {nyquist}) of a {period}-sample period, or the lines are not increasing")]
    BadLine {
        line: usize,
        nyquist: usize,
        period: usize,
    },
    #[error("the layout excites no line")]
    NoLines,
    #[error("{0}")]
    Signals(#[from] SignalError),
}

/// What a multisine excitation looks like (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct MultisineSpec {
    /// Sample rate, Hz.
    pub fs: f64,
    /// Period, samples (at least 4); the line spacing is `fs / period` Hz.
    pub period: usize,
    /// Lower band edge, Hz (inclusive).
    pub f_lo: f64,
    /// Upper band edge, Hz (inclusive).
    pub f_hi: f64,
    /// Rms of the stationary signal of each input, in its unit; its length is the
    /// number of inputs `N`.
    pub rms: Vec<f64>,
    /// Relative amplitude of each excited line, in increasing frequency (one value per
    /// line of the band, all positive; the same shape for every input), or `None` for a
    /// flat amplitude spectrum. Only the shape matters: the level comes from `rms`.
    pub shape: Option<Vec<f64>>,
    /// Periods played before the kept ones in every experiment and discarded, so the rig
    /// reaches steady state ([`transient_periods`] for a mode of known damping).
    pub transient: usize,
    /// Periods kept per experiment (at least 1; at least 2 for the BLA's noise variance,
    /// at least 3 for its transient check).
    pub periods: usize,
    /// Realizations `R` of the random phases (orthogonal blocks of `N` experiments).
    pub realizations: usize,
    /// Raised-cosine fade length, samples: fade-in over the first `fade` samples of each
    /// experiment (at most `transient * period`) and a fade-out tail of `fade` samples
    /// after its kept periods. 0 for none: experiments then follow with no gap.
    pub fade: usize,
    /// Seed of the random phases.
    pub seed: u64,
}

/// Where the periods of a periodic excitation record lie: what [`crate::bla`] needs to
/// read a drive and response recorded with it. Made by [`Multisine::layout`]; a
/// recording made by other means with the same structure can describe itself with one
/// (it serializes, so it can travel with a recording; the estimator validates it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeriodicLayout {
    /// Sample rate, Hz.
    pub fs: f64,
    /// Period, samples.
    pub period: usize,
    /// Number of inputs `N`.
    pub n_inputs: usize,
    /// Experiments per realization `E` (`N` for orthogonal multisines; at least `N`).
    pub experiments: usize,
    /// Realizations `R` in the record.
    pub realizations: usize,
    /// Transient periods at the start of every experiment (discarded).
    pub transient: usize,
    /// Kept periods per experiment `P`.
    pub periods: usize,
    /// Fade-out tail after the kept periods of every experiment, samples (the fade-in
    /// lies inside the transient periods and takes no samples of its own).
    pub fade: usize,
    /// The excited FFT lines `k` (frequency `k fs / period`), increasing, each strictly
    /// between DC and Nyquist.
    pub lines: Vec<usize>,
}

impl PeriodicLayout {
    /// Checks the layout: positive finite rate, period at least 4, `N >= 1`, `E >= N`,
    /// `R >= 1`, `P >= 1`, `fade <= transient * period`, lines increasing and strictly
    /// inside `(0, period / 2)`, at least one line.
    pub fn validate(&self) -> Result<(), ExcitationError> {
        check_rate_and_period(self.fs, self.period)?;
        if self.n_inputs == 0 {
            return Err(ExcitationError::NoInputs);
        }
        if self.experiments < self.n_inputs {
            return Err(ExcitationError::TooFewExperiments {
                experiments: self.experiments,
                inputs: self.n_inputs,
            });
        }
        check_counts(self.periods, self.realizations)?;
        check_fade(self.fade, self.transient, self.period)?;
        let nyquist = self.period / 2;
        let mut last = 0;
        for &k in &self.lines {
            if k <= last || 2 * k >= self.period {
                return Err(ExcitationError::BadLine {
                    line: k,
                    nyquist,
                    period: self.period,
                });
            }
            last = k;
        }
        if self.lines.is_empty() {
            return Err(ExcitationError::NoLines);
        }
        Ok(())
    }

    /// Line spacing `fs / period`, Hz.
    pub fn df(&self) -> f64 {
        self.fs / self.period as f64
    }

    /// Frequencies of the excited lines, Hz.
    pub fn frequencies(&self) -> Vec<f64> {
        let df = self.df();
        self.lines.iter().map(|&k| k as f64 * df).collect()
    }

    /// Samples of one experiment: `(transient + periods) period + fade`.
    pub fn experiment_len(&self) -> usize {
        (self.transient + self.periods) * self.period + self.fade
    }

    /// Samples of one realization: `experiments * experiment_len`.
    pub fn realization_len(&self) -> usize {
        self.experiments * self.experiment_len()
    }

    /// Samples of the whole record: `realizations * realization_len`.
    pub fn record_len(&self) -> usize {
        self.realizations * self.realization_len()
    }

    /// First sample of the first kept period of `experiment`, counted from the start of
    /// its realization's record.
    pub fn kept_start(&self, experiment: usize) -> usize {
        experiment * self.experiment_len() + self.transient * self.period
    }

    /// Record length in seconds, `record_len / fs`.
    pub fn duration(&self) -> f64 {
        self.record_len() as f64 / self.fs
    }
}

fn check_rate_and_period(fs: f64, period: usize) -> Result<(), ExcitationError> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(ExcitationError::BadSampleRate(fs));
    }
    if period < 4 {
        return Err(ExcitationError::PeriodTooShort { period });
    }
    Ok(())
}

fn check_counts(periods: usize, realizations: usize) -> Result<(), ExcitationError> {
    if periods == 0 {
        return Err(ExcitationError::NoKeptPeriods { periods });
    }
    if realizations == 0 {
        return Err(ExcitationError::NoRealizations { realizations });
    }
    Ok(())
}

fn check_fade(fade: usize, transient: usize, period: usize) -> Result<(), ExcitationError> {
    let transient_samples = transient * period;
    if fade > transient_samples {
        return Err(ExcitationError::FadeTooLong {
            fade,
            transient_samples,
        });
    }
    Ok(())
}

/// The FFT lines `k` of a `period`-sample frame at `fs` Hz with `f_lo <= k fs / period
/// <= f_hi`, excluding DC and Nyquist.
pub fn band_lines(fs: f64, period: usize, f_lo: f64, f_hi: f64) -> Vec<usize> {
    let df = fs / period as f64;
    (1..period.div_ceil(2))
        .filter(|&k| {
            let f = k as f64 * df;
            f >= f_lo && f <= f_hi
        })
        .collect()
}

/// Transient periods after which a mode of damping ratio `damping` at `f_n` Hz has
/// decayed to `rel` of its start, for periods of `period_s` seconds: the free response
/// decays as `exp(-damping 2 pi f_n t)`, so `ceil(ln(1 / rel) / (2 pi damping f_n
/// period_s))`. Use the lowest `damping f_n` of the rig's modes, and a `rel` below the
/// accuracy wanted (the start of the transient is of the order of the steady response
/// at resonance). `usize::MAX` when the mode does not decay (`damping f_n <= 0`).
pub fn transient_periods(damping: f64, f_n: f64, period_s: f64, rel: f64) -> usize {
    let rate = 2.0 * std::f64::consts::PI * damping * f_n * period_s;
    if !(rate > 0.0 && rel > 0.0) {
        return usize::MAX;
    }
    if rel >= 1.0 {
        return 0;
    }
    ((1.0 / rel).ln() / rate).ceil() as usize
}

/// A random-phase orthogonal multisine design: its amplitudes, phases and record.
#[derive(Debug, Clone, PartialEq)]
pub struct Multisine {
    spec: MultisineSpec,
    layout: PeriodicLayout,
    /// Cosine amplitude per input per excited line, input unit: `[input][line]`.
    amplitudes: Vec<Vec<f64>>,
}

impl Multisine {
    /// Checks `spec` and computes the excited lines and amplitudes.
    pub fn new(spec: &MultisineSpec) -> Result<Multisine, ExcitationError> {
        check_rate_and_period(spec.fs, spec.period)?;
        if spec.rms.is_empty() {
            return Err(ExcitationError::NoInputs);
        }
        if !(spec.f_lo.is_finite() && spec.f_hi.is_finite() && spec.f_lo <= spec.f_hi) {
            return Err(ExcitationError::BadBand {
                f_lo: spec.f_lo,
                f_hi: spec.f_hi,
            });
        }
        for (input, &rms) in spec.rms.iter().enumerate() {
            if !(rms.is_finite() && rms > 0.0) {
                return Err(ExcitationError::BadRms { input, rms });
            }
        }
        check_counts(spec.periods, spec.realizations)?;
        check_fade(spec.fade, spec.transient, spec.period)?;
        let lines = band_lines(spec.fs, spec.period, spec.f_lo, spec.f_hi);
        if lines.is_empty() {
            return Err(ExcitationError::NoLinesInBand {
                f_lo: spec.f_lo,
                f_hi: spec.f_hi,
                df: spec.fs / spec.period as f64,
                nyquist: spec.fs / 2.0,
            });
        }
        let unit = unit_shape(spec, &lines)?;
        let amplitudes = spec
            .rms
            .iter()
            .map(|&r| unit.iter().map(|s| s * r).collect())
            .collect();
        let n = spec.rms.len();
        let layout = PeriodicLayout {
            fs: spec.fs,
            period: spec.period,
            n_inputs: n,
            experiments: n,
            realizations: spec.realizations,
            transient: spec.transient,
            periods: spec.periods,
            fade: spec.fade,
            lines,
        };
        Ok(Multisine {
            spec: spec.clone(),
            layout,
            amplitudes,
        })
    }

    /// The spec it was made from.
    pub fn spec(&self) -> &MultisineSpec {
        &self.spec
    }

    /// Where its periods lie in its record (what [`crate::bla`] reads it with).
    pub fn layout(&self) -> &PeriodicLayout {
        &self.layout
    }

    /// Number of inputs `N`.
    pub fn n_inputs(&self) -> usize {
        self.layout.n_inputs
    }

    /// Cosine amplitude `a_i(k)` of `input` at each excited line, in the input's unit.
    pub fn amplitudes(&self, input: usize) -> &[f64] {
        &self.amplitudes[input]
    }

    /// The random phases `phi_ri(k)` of `input` in `realization`, rad in `[0, 2 pi)`,
    /// one per excited line.
    pub fn phases(&self, realization: usize, input: usize) -> Vec<f64> {
        let stream = (realization as u64)
            .wrapping_mul(self.n_inputs() as u64)
            .wrapping_add(input as u64);
        let mut rng = ChaCha8Rng::seed_from_u64(self.spec.seed ^ PHASE_SEED_SALT);
        rng.set_stream(stream);
        let tau = 2.0 * std::f64::consts::PI;
        self.layout
            .lines
            .iter()
            .map(|_| tau * rng.random::<f64>())
            .collect()
    }

    /// The complex amplitude `a_i(k) exp(j (phi_ri(k) + theta_ie))` of `input` at each
    /// excited line in `experiment` of `realization` (input unit): the one-period FFT
    /// there is `period / 2` times it.
    pub fn line_amplitudes(
        &self,
        realization: usize,
        experiment: usize,
        input: usize,
    ) -> Vec<Complex64> {
        let n = self.n_inputs();
        // theta = -2 pi i e / N, reduced mod N first so it stays exact for any N.
        let theta = -2.0 * std::f64::consts::PI * ((input * experiment) % n) as f64 / n as f64;
        self.phases(realization, input)
            .iter()
            .zip(&self.amplitudes[input])
            .map(|(&phi, &a)| Complex64::from_polar(a, phi + theta))
            .collect()
    }

    /// One period (`period` samples) of `input` in `experiment` of `realization`, by an
    /// inverse real FFT of its line amplitudes.
    pub fn period_signal(&self, realization: usize, experiment: usize, input: usize) -> Vec<f64> {
        let n = self.layout.period;
        let inv = crate::fftplan::inverse(n);
        let mut spectrum = vec![Complex64::new(0.0, 0.0); n / 2 + 1];
        let lines = self.line_amplitudes(realization, experiment, input);
        for (&k, c) in self.layout.lines.iter().zip(&lines) {
            // the unnormalised inverse of X[k] = c / 2 (and its mirror) is a cos(...)
            spectrum[k] = c * 0.5;
        }
        let mut out = vec![0.0; n];
        inv.process(&mut spectrum, &mut out)
            .expect("buffer sizes come from the plan");
        out
    }

    /// The drive of one experiment (`experiment_len` samples of `input`): its period
    /// repeated `transient + periods` times, faded in over the first `fade` samples,
    /// then the fade-out tail.
    pub fn experiment_signal(
        &self,
        realization: usize,
        experiment: usize,
        input: usize,
    ) -> Vec<f64> {
        let l = &self.layout;
        let one = self.period_signal(realization, experiment, input);
        let mut x = Vec::with_capacity(l.experiment_len());
        for _ in 0..l.transient + l.periods {
            x.extend_from_slice(&one);
        }
        let tail_start = x.len();
        x.extend((0..l.fade).map(|j| one[j % l.period]));
        apply_fades(&mut x, l.fade, tail_start);
        x
    }

    /// The drive of one realization: `N` channels of `realization_len` samples, its
    /// `E = N` experiments one after the other.
    pub fn realization_record(&self, realization: usize) -> Vec<Vec<f64>> {
        let l = &self.layout;
        (0..l.n_inputs)
            .into_par_iter()
            .map(|i| {
                let mut x = Vec::with_capacity(l.realization_len());
                for e in 0..l.experiments {
                    x.extend(self.experiment_signal(realization, e, i));
                }
                x
            })
            .collect()
    }

    /// The whole drive record (all realizations, `record_len` samples) with the given
    /// channel names and units (one per input).
    pub fn record(
        &self,
        names: Vec<String>,
        units: Vec<String>,
    ) -> Result<Signals, ExcitationError> {
        let l = &self.layout;
        let mut data = vec![Vec::with_capacity(l.record_len()); l.n_inputs];
        for r in 0..l.realizations {
            for (ch, part) in data.iter_mut().zip(self.realization_record(r)) {
                ch.extend(part);
            }
        }
        Ok(Signals::new(l.fs, names, units, data)?)
    }
}

/// The amplitude per excited line for an rms of 1: the shape (flat or given) scaled so
/// that `sum a^2 / 2 = 1`.
fn unit_shape(spec: &MultisineSpec, lines: &[usize]) -> Result<Vec<f64>, ExcitationError> {
    let df = spec.fs / spec.period as f64;
    let shape = match &spec.shape {
        None => vec![1.0; lines.len()],
        Some(s) => {
            if s.len() != lines.len() {
                return Err(ExcitationError::ShapeCount {
                    given: s.len(),
                    lines: lines.len(),
                });
            }
            if let Some(line) = s.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(ExcitationError::BadShape {
                    line,
                    freq: lines[line] as f64 * df,
                    value: s[line],
                });
            }
            s.clone()
        }
    };
    let power: f64 = shape.iter().map(|a| a * a / 2.0).sum();
    let g = 1.0 / power.sqrt();
    Ok(shape.iter().map(|a| a * g).collect())
}

/// Raised-cosine fade-in over `x[..fade]` (from 0) and fade-out over `x[tail..]` (to
/// near 0), where `x[tail..]` holds `fade` samples.
fn apply_fades(x: &mut [f64], fade: usize, tail: usize) {
    if fade == 0 {
        return;
    }
    let pi = std::f64::consts::PI;
    for (i, v) in x[..fade].iter_mut().enumerate() {
        *v *= 0.5 * (1.0 - (pi * i as f64 / fade as f64).cos());
    }
    for (j, v) in x[tail..].iter_mut().enumerate() {
        *v *= 0.5 * (1.0 + (pi * (j + 1) as f64 / fade as f64).cos());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(n: usize) -> MultisineSpec {
        MultisineSpec {
            fs: 256.0,
            period: 512,
            f_lo: 2.0,
            f_hi: 60.0,
            rms: (0..n).map(|i| 0.5 + i as f64).collect(),
            shape: None,
            transient: 2,
            periods: 3,
            realizations: 2,
            fade: 0,
            seed: 11,
        }
    }

    /// The unnormalised FFT of one period.
    fn fft(x: &[f64]) -> Vec<Complex64> {
        let fwd = crate::fftplan::forward(x.len());
        let mut buf = x.to_vec();
        let mut out = fwd.make_output_vec();
        fwd.process(&mut buf, &mut out).unwrap();
        out
    }

    fn rms(x: &[f64]) -> f64 {
        crate::signals::rms(x)
    }

    #[test]
    fn amplitude_spectrum_is_flat_on_the_band_and_zero_off_it_with_the_rms_asked() {
        let ms = Multisine::new(&spec(3)).unwrap();
        let l = ms.layout();
        // 0.5 Hz lines, 2..=60 Hz: lines 4..=120
        assert_eq!(l.lines, (4..=120).collect::<Vec<_>>());
        assert_eq!(l.frequencies()[0], 2.0);
        for i in 0..3 {
            let want = ms.spec().rms[i];
            let a = ms.amplitudes(i);
            let flat = (want * want * 2.0 / a.len() as f64).sqrt();
            assert!(a.iter().all(|v| (v / flat - 1.0).abs() < 1e-12));
            for (r, e) in [(0, 0), (1, 2)] {
                let x = ms.period_signal(r, e, i);
                assert_eq!(x.len(), 512);
                assert!((rms(&x) / want - 1.0).abs() < 1e-12, "rms {}", rms(&x));
                let s = fft(&x);
                let peak = 256.0 * flat; // period / 2 times the cosine amplitude
                for (k, c) in s.iter().enumerate() {
                    if l.lines.contains(&k) {
                        assert!(
                            (c.norm() / peak - 1.0).abs() < 1e-12,
                            "line {k}: {}",
                            c.norm()
                        );
                    } else {
                        assert!(c.norm() < 1e-12 * peak, "off line {k}: {}", c.norm());
                    }
                }
                // and the FFT is the line amplitude times period / 2, phase included
                let c = ms.line_amplitudes(r, e, i);
                for (j, &k) in l.lines.iter().enumerate() {
                    assert!((s[k] - c[j] * 256.0).norm() < 1e-12 * peak);
                }
            }
        }
    }

    #[test]
    fn a_given_shape_is_followed_and_the_rms_kept() {
        let mut sp = spec(1);
        let n = band_lines(sp.fs, sp.period, sp.f_lo, sp.f_hi).len();
        let shape: Vec<f64> = (0..n).map(|j| 1.0 / (1.0 + j as f64)).collect();
        sp.shape = Some(shape.clone());
        let ms = Multisine::new(&sp).unwrap();
        let a = ms.amplitudes(0);
        for j in 0..n {
            assert!((a[j] / a[0] - shape[j]).abs() < 1e-12 * shape[j]);
        }
        assert!((rms(&ms.period_signal(1, 0, 0)) / 0.5 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_inputs_of_a_realization_are_orthogonal_at_every_line() {
        let n = 3;
        let ms = Multisine::new(&spec(n)).unwrap();
        for r in 0..2 {
            let u: Vec<Vec<Vec<Complex64>>> = (0..n)
                .map(|i| (0..n).map(|e| fft(&ms.period_signal(r, e, i))).collect())
                .collect();
            for &k in &ms.layout().lines {
                for i in 0..n {
                    for j in 0..n {
                        let g: Complex64 = (0..n).map(|e| u[i][e][k] * u[j][e][k].conj()).sum();
                        let scale = u[i][0][k].norm() * u[j][0][k].norm() * n as f64;
                        if i == j {
                            assert!((g.re / scale - 1.0).abs() < 1e-12);
                        } else {
                            assert!(g.norm() < 1e-12 * scale, "line {k}, {i} {j}: {g}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_record_is_whole_periods_with_fades_outside_the_kept_ones() {
        let mut sp = spec(2);
        sp.fade = 700; // more than one period, less than the two transient ones
        let ms = Multisine::new(&sp).unwrap();
        let l = ms.layout().clone();
        assert_eq!(l.experiment_len(), 5 * 512 + 700);
        assert_eq!(l.realization_len(), 2 * l.experiment_len());
        assert_eq!(l.record_len(), 2 * l.realization_len());
        let rec = ms
            .record(vec!["a".into(), "b".into()], vec!["m".into(), "N".into()])
            .unwrap();
        assert_eq!(rec.len(), l.record_len());
        assert_eq!(rec.fs(), 256.0);
        for i in 0..2 {
            for r in 0..2 {
                for e in 0..2 {
                    let start = r * l.realization_len() + e * l.experiment_len();
                    let x = &rec.channel(i)[start..start + l.experiment_len()];
                    let one = ms.period_signal(r, e, i);
                    // fade-in from exactly 0 over 700 samples, then untouched periods
                    assert_eq!(x[0], 0.0);
                    for t in 700..5 * 512 {
                        assert_eq!(x[t].to_bits(), one[t % 512].to_bits(), "sample {t}");
                    }
                    // kept periods are the same bits
                    let k = l.kept_start(e) - e * l.experiment_len();
                    assert_eq!(k, 1024);
                    assert_eq!(&x[k..k + 512], &x[k + 1024..k + 1536]);
                    // the tail continues the period and fades out to 0
                    let tail = &x[5 * 512..];
                    assert_eq!(tail.len(), 700);
                    assert!((tail[0] - one[0]).abs() <= 1e-4 * one[0].abs().max(1e-3));
                    assert_eq!(tail[699], 0.0);
                }
            }
        }
        // no fade: experiments follow each other, each a whole number of periods
        let plain = Multisine::new(&spec(1)).unwrap();
        let x = plain.experiment_signal(0, 0, 0);
        assert_eq!(x.len(), 5 * 512);
        assert_eq!(&x[..512], &plain.period_signal(0, 0, 0)[..]);
    }

    #[test]
    fn same_seed_same_bits_and_realizations_do_not_depend_on_their_count() {
        let a = Multisine::new(&spec(2)).unwrap();
        let b = Multisine::new(&spec(2)).unwrap();
        assert_eq!(a.realization_record(1), b.realization_record(1));
        let mut more = spec(2);
        more.realizations = 5;
        let c = Multisine::new(&more).unwrap();
        assert_eq!(a.realization_record(1), c.realization_record(1));
        let mut other = spec(2);
        other.seed = 12;
        let d = Multisine::new(&other).unwrap();
        assert_ne!(a.phases(0, 0), d.phases(0, 0));
        // inputs and realizations have their own streams
        assert_ne!(a.phases(0, 0), a.phases(0, 1));
        assert_ne!(a.phases(0, 0), a.phases(1, 0));
        let tau = 2.0 * std::f64::consts::PI;
        assert!(a.phases(1, 1).iter().all(|p| (0.0..tau).contains(p)));
    }

    #[test]
    fn transient_periods_follow_the_decay_of_the_mode() {
        // zeta 1 %, 13.25 Hz, 2 s periods: exp(-1.665) per period; 1e-13 after 18
        assert_eq!(transient_periods(0.01, 13.25, 2.0, 1e-13), 18);
        assert_eq!(transient_periods(0.03, 8.0, 2.0, 1.0), 0);
        assert_eq!(transient_periods(0.0, 8.0, 2.0, 1e-6), usize::MAX);
        let n = transient_periods(0.05, 10.0, 1.0, 1e-6);
        let decay = |p: usize| (-0.05 * 2.0 * std::f64::consts::PI * 10.0 * p as f64).exp();
        assert!(decay(n) <= 1e-6 && decay(n - 1) > 1e-6);
    }

    #[test]
    fn band_edges_are_inclusive_and_dc_and_nyquist_never_excited() {
        assert_eq!(band_lines(8.0, 8, 0.0, 4.0), vec![1, 2, 3]);
        assert_eq!(band_lines(8.0, 9, 0.0, 4.0), vec![1, 2, 3, 4]);
        assert_eq!(band_lines(8.0, 8, 2.0, 3.0), vec![2, 3]);
    }

    #[test]
    fn unsound_designs_are_refused_naming_the_value() {
        let bad = |f: &dyn Fn(&mut MultisineSpec)| {
            let mut s = spec(2);
            f(&mut s);
            Multisine::new(&s).unwrap_err()
        };
        assert_eq!(bad(&|s| s.fs = 0.0), ExcitationError::BadSampleRate(0.0));
        assert_eq!(
            bad(&|s| s.period = 3),
            ExcitationError::PeriodTooShort { period: 3 }
        );
        assert_eq!(bad(&|s| s.rms.clear()), ExcitationError::NoInputs);
        assert_eq!(
            bad(&|s| s.rms[1] = -1.0),
            ExcitationError::BadRms {
                input: 1,
                rms: -1.0
            }
        );
        assert!(matches!(
            bad(&|s| s.f_hi = 1.0),
            ExcitationError::BadBand { .. }
        ));
        let e = bad(&|s| {
            s.f_lo = 200.0;
            s.f_hi = 300.0;
        });
        assert_eq!(
            e.to_string(),
            "band [200, 300] Hz holds no line of the 0.5 Hz grid strictly between 0 and Nyquist (128 Hz)"
        );
        assert_eq!(
            bad(&|s| s.shape = Some(vec![1.0; 3])),
            ExcitationError::ShapeCount {
                given: 3,
                lines: 117
            }
        );
        let e = bad(&|s| {
            let mut v = vec![1.0; 117];
            v[2] = 0.0;
            s.shape = Some(v);
        });
        assert_eq!(
            e,
            ExcitationError::BadShape {
                line: 2,
                freq: 3.0,
                value: 0.0
            }
        );
        assert_eq!(
            bad(&|s| s.periods = 0),
            ExcitationError::NoKeptPeriods { periods: 0 }
        );
        assert_eq!(
            bad(&|s| s.realizations = 0),
            ExcitationError::NoRealizations { realizations: 0 }
        );
        assert_eq!(
            bad(&|s| s.fade = 1025),
            ExcitationError::FadeTooLong {
                fade: 1025,
                transient_samples: 1024
            }
        );
        let ms = Multisine::new(&spec(2)).unwrap();
        let e = ms
            .record(vec!["a".into()], vec![String::new()])
            .unwrap_err();
        assert!(
            matches!(e, ExcitationError::Signals(SignalError::NameCount { .. })),
            "{e}"
        );
        let mut l = ms.layout().clone();
        assert_eq!(l.validate(), Ok(()));
        l.experiments = 1;
        assert_eq!(
            l.validate(),
            Err(ExcitationError::TooFewExperiments {
                experiments: 1,
                inputs: 2
            })
        );
        l.experiments = 2;
        l.lines = vec![4, 3];
        assert!(matches!(
            l.validate(),
            Err(ExcitationError::BadLine { line: 3, .. })
        ));
        l.lines.clear();
        assert_eq!(l.validate(), Err(ExcitationError::NoLines));
    }
}
