//! The best linear approximation (BLA) of a MIMO rig from periodic excitation, with its
//! noise and nonlinear-distortion variances per line (Pintelon and Schoukens, *System
//! Identification: A Frequency Domain Approach*, 2nd ed., ch. 3 and 4: the "robust
//! method" with `R` realizations of `P` periods each, in its MIMO form).
//!
//! # Why not H1
//!
//! A Welch H1 estimate from random noise cuts a record that is not periodic in the
//! block: a resonance narrower than a few lines leaks, and the FRF is biased there even
//! without noise (issue 26: 36 % at an 8 Hz mode of 3 % damping with 0.5 Hz lines,
//! coherence 0.71). With a periodic excitation in steady state each kept period holds a
//! whole number of periods of every line, so its FFT at an excited line is exact: no
//! window, no leakage, no bias, whatever the damping.
//!
//! # What is computed
//!
//! The record is read with its [`PeriodicLayout`]: realizations `r = 0..R`, each of `E`
//! experiments (`E >= N` inputs), each `transient` discarded periods then `P` kept ones.
//! For experiment `e` of realization `r`, channel `c` and kept period `p`, `Z_c^(p)(k)`
//! is the unnormalised FFT of that period at excited line `k` (no window). Per line:
//!
//! 1. **Period means.** `U(k)` (`N x E`) and `Y(k)` (`M x E`) are the means over the
//!    `P` kept periods of the inputs' and outputs' spectra of the realization's
//!    experiments.
//! 2. **FRF per realization**, least squares over its experiments: `G_r = Y W`, `W =
//!    U^H (U U^H)^-1` (`E x N`; `U^-1` for the orthogonal design, `E = N`). Where `U
//!    U^H` is numerically singular (condition above [`COND_LIMIT`]) `W` is the
//!    truncated-SVD pseudo-inverse of `U`.
//! 3. **The BLA** is the mean over realizations, `G = (1/R) sum_r G_r`, in output unit
//!    per input unit.
//! 4. **Noise variance.** The period-to-period residual of experiment `e`, `res^(p) =
//!    (Y^(p) - Y) - G_r (U^(p) - U)` (`M`-vector: output noise, and input noise seen
//!    through `G_r`), gives the variance of its period mean, `s2_eo = sum_p |res_o^(p)|^2
//!    / (P (P - 1))`. Propagated to `G_r` (the experiments' noise is independent):
//!    `var_n(G_r[o][i]) = sum_e |W[e][i]|^2 s2_eo`, and to the mean: `var_n(G[o][i]) =
//!    (1/R^2) sum_r var_n(G_r[o][i])`. It is the variance of the BLA's entry (a complex
//!    number: the expected `|G_est - G_true|^2`) due to noise, in `(output unit / input
//!    unit)^2`; first order in the noise, with `2 E R (P - 1)` real degrees of freedom
//!    when the weights are equal (orthogonal design). Needs `P >= 2`.
//! 5. **Total variance** from the realization-to-realization scatter, `var_t(G[o][i]) =
//!    sum_r |G_r[o][i] - G[o][i]|^2 / (R (R - 1))` (same unit; `2 (R - 1)` real degrees of
//!    freedom): noise plus the stochastic nonlinear distortions, which change with the
//!    random phases while the noise changes with time. Needs `R >= 2`.
//! 6. **Nonlinear distortion variance** `var_d = max(var_t - var_n, 0)` (the variance of
//!    the BLA due to the distortions; that of one realization is `R` times it).
//!
//! For a linear rig without noise `G` is the exact FRF at every excited line (once the
//! transient has died out), with both variances at rounding level.
//!
//! # Coherence, conditioning
//!
//! Every kept period of every experiment is one "segment" of pooled cross spectra
//! (sums of `conj(Z_a) Z_b` over periods, experiments and realizations; no window:
//! the periods are exact): the multiple coherence `s_yx S_xx^-1 s_xy / S_yy` per output
//! and line of [`crate::frf`], the ordinary coherences, and the condition number of the
//! normalised `S_xx` (1 for orthogonal multisines). The coherence is 1 (to rounding) for
//! a linear rig without noise, and falls like the H1 coherence as the noise of a period,
//! or the nonlinear distortion, grows against the linear response: the same figure and
//! thresholds as a Welch identification, so an SI report can warn on it alike.
//!
//! # The transient check
//!
//! A response still settling drifts from one period to the next, while noise only
//! scatters. Per output, summed over experiments, realizations and lines:
//!
//! - `level = sqrt(sum |res^(P-1) - res^(0)|^2 / sum |Y|^2)`: the change from the first
//!   to the last kept period relative to the response (dimensionless; of the order of
//!   the transient's share of the response, or of the noise's);
//! - for `P >= 3`, `ratio = sum |res^(P-1) - res^(0)|^2 / sum |res^(P-1) -
//!   res^(P-2)|^2`: the change over the kept periods against the change over the last
//!   one, the closest to steady state. In steady state both are twice the noise variance
//!   of a period, so the ratio is 1, with a standard deviation of `sqrt(1.5 / n_eff)`
//!   (`n_eff` the effective number of terms, estimated from the terms' spread). A
//!   transient that decays by `lambda` per period makes it about `lambda^(-2 (P - 2))`,
//!   and a slow drift up to `(P - 1)^2`. [`TransientCheck::limit`] is 1 plus 5 standard
//!   deviations: above it the transient shows above the noise, and more transient
//!   periods are needed. With `P = 2` both differences are the same and only `level` is
//!   informative.
//!
//! # Reproducibility and memory
//!
//! The lines are solved in parallel (rayon), each from its own data, and every sum over
//! lines, experiments or realizations runs in a fixed order, so the result is the same
//! to the bit for any number of threads. [`BlaStream`] takes one realization at a time
//! (what a rig plays in one go): its memory is the spectra of one realization (`E (N +
//! M) P` lines' worth of complex numbers) plus the per-line sums, whatever `R`.

use nalgebra::{DMatrix, DMatrixView};
use num_complex::Complex64;
use rayon::iter::{IntoParallelIterator, ParallelIterator};
use serde::Serialize;
use thiserror::Error;

use crate::excitation::{ExcitationError, PeriodicLayout};
use crate::frf::{frf_from_spectra, Estimator, Frf, COND_LIMIT};
use crate::linalg;
use crate::signals::Signals;
use crate::spectra::{CrossSpectra, SpectraError};

/// Why a BLA could not be estimated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BlaError {
    #[error("periodic layout: {0}")]
    Layout(#[from] ExcitationError),
    #[error("drive sample rate {drive} Hz differs from response sample rate {response} Hz")]
    SampleRateMismatch { drive: f64, response: f64 },
    #[error("the records are sampled at {record} Hz but the layout at {layout} Hz")]
    LayoutRate { layout: f64, record: f64 },
    #[error("{what}: {given} channels, expected {expected}")]
    ChannelCount {
        what: &'static str,
        given: usize,
        expected: usize,
    },
    #[error("no response channel was given")]
    NoOutputs,
    #[error("{what} channel {channel} has {len} samples, expected {expected} ({context})")]
    Length {
        what: &'static str,
        channel: usize,
        len: usize,
        expected: usize,
        context: &'static str,
    },
    #[error("the BLA needs at least 2 kept periods per experiment for its noise variance, the layout has {periods}")]
    TooFewPeriods { periods: usize },
    #[error("no realization was pushed")]
    NoRealizations,
    #[error("{0}")]
    Spectra(#[from] SpectraError),
}

/// The variances of a BLA per entry and excited line, in `(output unit / input unit)^2`:
/// the expected `|G_est - G|^2` of the complex entry (see the module documentation).
/// Stored like [`Frf`]'s blocks: one `n_out x n_in` column-major block per line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlaVariances {
    /// Line frequencies, Hz (those of the [`Frf`]).
    pub freq: Vec<f64>,
    n_in: usize,
    n_out: usize,
    noise: Vec<f64>,
    total: Option<Vec<f64>>,
    /// Kept periods per experiment `P`.
    pub periods: usize,
    /// Experiments per realization `E`.
    pub experiments: usize,
    /// Realizations averaged `R`.
    pub realizations: usize,
}

impl BlaVariances {
    /// Number of lines.
    pub fn n_lines(&self) -> usize {
        self.freq.len()
    }

    fn at(&self, out: usize, inp: usize, line: usize) -> usize {
        line * self.n_in * self.n_out + inp * self.n_out + out
    }

    /// Noise variance of `G[out][inp]` at `line` (from the period-to-period scatter).
    pub fn noise(&self, out: usize, inp: usize, line: usize) -> f64 {
        self.noise[self.at(out, inp, line)]
    }

    /// Total variance of `G[out][inp]` at `line` (from the scatter over realizations:
    /// noise plus nonlinear distortions); `None` with a single realization.
    pub fn total(&self, out: usize, inp: usize, line: usize) -> Option<f64> {
        let i = self.at(out, inp, line);
        self.total.as_ref().map(|t| t[i])
    }

    /// Nonlinear distortion variance of `G[out][inp]` at `line`, `max(total - noise,
    /// 0)`; `None` with a single realization.
    pub fn distortion(&self, out: usize, inp: usize, line: usize) -> Option<f64> {
        self.total(out, inp, line)
            .map(|t| (t - self.noise(out, inp, line)).max(0.0))
    }

    /// The `n_out x n_in` noise variances at `line`.
    pub fn noise_block(&self, line: usize) -> DMatrixView<'_, f64> {
        let n = self.n_in * self.n_out;
        DMatrixView::from_slice(&self.noise[line * n..(line + 1) * n], self.n_out, self.n_in)
    }

    /// The `n_out x n_in` total variances at `line` (`None` with a single realization).
    pub fn total_block(&self, line: usize) -> Option<DMatrixView<'_, f64>> {
        let n = self.n_in * self.n_out;
        self.total
            .as_ref()
            .map(|t| DMatrixView::from_slice(&t[line * n..(line + 1) * n], self.n_out, self.n_in))
    }

    /// Real degrees of freedom of each noise variance, `2 E R (P - 1)` (exact for equal
    /// weights, as the orthogonal design has).
    pub fn noise_dof(&self) -> usize {
        2 * self.experiments * self.realizations * (self.periods - 1)
    }

    /// Real degrees of freedom of each total variance, `2 (R - 1)`.
    pub fn total_dof(&self) -> usize {
        2 * (self.realizations - 1)
    }
}

/// Whether the kept periods were in steady state, per output (module documentation).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransientCheck {
    /// `sqrt(sum |res_last - res_first|^2 / sum |Y|^2)` per output: the change over the
    /// kept periods relative to the response (dimensionless).
    pub level: Vec<f64>,
    /// `sum |res_last - res_first|^2 / sum |res_last - res_before_last|^2` per output,
    /// 1 in steady state; `None` for `P < 3` (it is then 1 by construction).
    pub ratio: Option<Vec<f64>>,
    /// The largest steady-state ratio per output, `1 + 5 sqrt(1.5 / n_eff)`; `None` for
    /// `P < 3`.
    pub limit: Option<Vec<f64>>,
}

impl TransientCheck {
    /// Per output: does the transient show above the noise (`ratio > limit`)? All
    /// false for `P < 3`.
    pub fn visible(&self) -> Vec<bool> {
        match (&self.ratio, &self.limit) {
            (Some(r), Some(l)) => r.iter().zip(l).map(|(r, l)| r > l).collect(),
            _ => vec![false; self.level.len()],
        }
    }

    /// True when any output's transient shows above its noise: play more transient
    /// periods.
    pub fn any_visible(&self) -> bool {
        self.visible().iter().any(|&v| v)
    }
}

/// A BLA: the FRF on the excited lines, its variances and the transient check.
#[derive(Debug, Clone, PartialEq)]
pub struct Bla {
    /// `G` per excited line ([`Estimator::Bla`]): `coherence`, `ordinary_coherence` and
    /// `condition` from the pooled period spectra, `averages` the kept periods used
    /// (`R E P`).
    pub frf: Frf,
    /// Noise, total and distortion variances of `G`.
    pub variances: BlaVariances,
    /// Was the response in steady state over the kept periods?
    pub transient: TransientCheck,
}

/// The BLA of `response` to `drive`, recorded with the periodic excitation `layout`
/// (all its realizations, `layout.record_len()` samples; channel names from the
/// records).
pub fn estimate_bla(
    drive: &Signals,
    response: &Signals,
    layout: &PeriodicLayout,
) -> Result<Bla, BlaError> {
    if drive.fs() != response.fs() {
        return Err(BlaError::SampleRateMismatch {
            drive: drive.fs(),
            response: response.fs(),
        });
    }
    check_lengths(
        "drive",
        drive.data(),
        layout.record_len(),
        "the layout's record",
    )?;
    check_lengths(
        "response",
        response.data(),
        layout.record_len(),
        "the layout's record",
    )?;
    if drive.fs() != layout.fs {
        return Err(BlaError::LayoutRate {
            layout: layout.fs,
            record: drive.fs(),
        });
    }
    let mut stream = BlaStream::new(layout, drive.names().to_vec(), response.names().to_vec())?;
    let n = layout.realization_len();
    for r in 0..layout.realizations {
        stream.push_realization(
            &realization_part(drive, r, n),
            &realization_part(response, r, n),
        )?;
    }
    stream.finish()
}

/// Samples `r n .. (r + 1) n` of every channel of `s`.
fn realization_part(s: &Signals, r: usize, n: usize) -> Vec<&[f64]> {
    s.data().iter().map(|c| &c[r * n..(r + 1) * n]).collect()
}

fn check_lengths<T: AsRef<[f64]>>(
    what: &'static str,
    channels: &[T],
    expected: usize,
    context: &'static str,
) -> Result<(), BlaError> {
    for (channel, c) in channels.iter().enumerate() {
        let len = c.as_ref().len();
        if len != expected {
            return Err(BlaError::Length {
                what,
                channel,
                len,
                expected,
                context,
            });
        }
    }
    Ok(())
}

/// Per-output sums of the transient check.
#[derive(Debug, Clone, Copy, Default)]
struct TransientSums {
    /// `sum |res_last - res_first|^2`.
    drift: f64,
    /// `sum |res_last - res_before_last|^2`.
    step: f64,
    /// `sum` of its terms squared (for the effective number of terms).
    step2: f64,
    /// `sum |Y|^2` of the period means.
    signal: f64,
}

impl TransientSums {
    fn add(&mut self, o: &TransientSums) {
        self.drift += o.drift;
        self.step += o.step;
        self.step2 += o.step2;
        self.signal += o.signal;
    }
}

/// A BLA estimated one realization at a time (module documentation: memory).
#[derive(Debug, Clone)]
pub struct BlaStream {
    layout: PeriodicLayout,
    inputs: Vec<String>,
    outputs: Vec<String>,
    pushed: usize,
    /// Running mean of `G_r`, blocks as in [`Frf`].
    mean: Vec<Complex64>,
    /// `sum_r |G_r - mean|^2` (Welford).
    scatter: Vec<f64>,
    /// `sum_r var_n(G_r)`.
    noise: Vec<f64>,
    /// Pooled `sum conj(U_i) U_j` (`N x N` per line), `sum conj(U_i) Y_o` (`N x M`) and
    /// `sum |Y_o|^2` (`M`).
    sxx: Vec<Complex64>,
    sxy: Vec<Complex64>,
    syy: Vec<f64>,
    transient: Vec<TransientSums>,
}

impl BlaStream {
    /// A stream for records of `layout` (sampled at `layout.fs`), with the input and
    /// output channel names (their counts are the numbers of inputs and outputs).
    pub fn new(
        layout: &PeriodicLayout,
        inputs: Vec<String>,
        outputs: Vec<String>,
    ) -> Result<BlaStream, BlaError> {
        layout.validate()?;
        if inputs.len() != layout.n_inputs {
            return Err(BlaError::ChannelCount {
                what: "drive",
                given: inputs.len(),
                expected: layout.n_inputs,
            });
        }
        if outputs.is_empty() {
            return Err(BlaError::NoOutputs);
        }
        if layout.periods < 2 {
            return Err(BlaError::TooFewPeriods {
                periods: layout.periods,
            });
        }
        let (n, m, nl) = (inputs.len(), outputs.len(), layout.lines.len());
        let zero = Complex64::new(0.0, 0.0);
        Ok(BlaStream {
            layout: layout.clone(),
            pushed: 0,
            mean: vec![zero; nl * n * m],
            scatter: vec![0.0; nl * n * m],
            noise: vec![0.0; nl * n * m],
            sxx: vec![zero; nl * n * n],
            sxy: vec![zero; nl * n * m],
            syy: vec![0.0; nl * m],
            transient: vec![TransientSums::default(); m],
            inputs,
            outputs,
        })
    }

    /// Realizations pushed so far.
    pub fn realizations(&self) -> usize {
        self.pushed
    }

    /// Adds one realization: every drive (`N`) and response (`M`) channel over its `E`
    /// experiments, `layout.realization_len()` samples each.
    pub fn push_realization(
        &mut self,
        drive: &[&[f64]],
        response: &[&[f64]],
    ) -> Result<(), BlaError> {
        let (n, m) = (self.inputs.len(), self.outputs.len());
        for (what, given, expected) in [("drive", drive.len(), n), ("response", response.len(), m)]
        {
            if given != expected {
                return Err(BlaError::ChannelCount {
                    what,
                    given,
                    expected,
                });
            }
        }
        let len = self.layout.realization_len();
        check_lengths("drive", drive, len, "one realization")?;
        check_lengths("response", response, len, "one realization")?;
        let channels: Vec<&[f64]> = drive.iter().chain(response).copied().collect();
        let spectra = PeriodSpectra::of(&self.layout, &channels);
        let lines: Vec<LineStats> = (0..self.layout.lines.len())
            .into_par_iter()
            .map(|l| line_stats(&spectra, n, m, l))
            .collect();
        self.pushed += 1;
        for (l, s) in lines.iter().enumerate() {
            self.merge(l, s);
        }
        Ok(())
    }

    /// Adds one realization's line into the sums (Welford's update of the mean and
    /// scatter of `G_r`).
    fn merge(&mut self, l: usize, s: &LineStats) {
        let (n, m) = (self.inputs.len(), self.outputs.len());
        let count = self.pushed as f64;
        let base = l * n * m;
        for (k, (g, v)) in s.g.iter().zip(s.var_g.iter()).enumerate() {
            let delta = g - self.mean[base + k];
            self.mean[base + k] += delta / count;
            self.scatter[base + k] += delta.norm_sqr() * (count - 1.0) / count;
            self.noise[base + k] += v;
        }
        for (acc, v) in self.sxx[l * n * n..(l + 1) * n * n]
            .iter_mut()
            .zip(s.sxx.iter())
        {
            *acc += v;
        }
        for (acc, v) in self.sxy[base..base + n * m].iter_mut().zip(s.sxy.iter()) {
            *acc += v;
        }
        for (acc, v) in self.syy[l * m..(l + 1) * m].iter_mut().zip(&s.syy) {
            *acc += v;
        }
        for (acc, t) in self.transient.iter_mut().zip(&s.transient) {
            acc.add(t);
        }
    }

    /// The BLA of the realizations pushed (at least one).
    pub fn finish(self) -> Result<Bla, BlaError> {
        if self.pushed == 0 {
            return Err(BlaError::NoRealizations);
        }
        let (n, m) = (self.inputs.len(), self.outputs.len());
        let l = &self.layout;
        let freq = l.frequencies();
        let r = self.pushed as f64;
        let averages = self.pushed * l.experiments * l.periods;
        let cs = CrossSpectra::from_blocks(
            freq.clone(),
            (n, m),
            averages,
            self.sxx,
            self.sxy,
            &self.syy,
        );
        let pooled = frf_from_spectra(
            &cs,
            Estimator::H1,
            self.inputs.clone(),
            self.outputs.clone(),
        )?;
        let blocks = self
            .mean
            .chunks(n * m)
            .map(|b| DMatrix::from_column_slice(m, n, b))
            .collect();
        let mut frf = Frf::from_parts(freq.clone(), self.inputs, self.outputs, blocks);
        frf.coherence = pooled.coherence;
        frf.ordinary_coherence = pooled.ordinary_coherence;
        frf.condition = pooled.condition;
        frf.averages = averages;
        frf.estimator = Estimator::Bla;
        let total =
            (self.pushed >= 2).then(|| self.scatter.iter().map(|s| s / (r * (r - 1.0))).collect());
        let variances = BlaVariances {
            freq,
            n_in: n,
            n_out: m,
            noise: self.noise.iter().map(|v| v / (r * r)).collect(),
            total,
            periods: l.periods,
            experiments: l.experiments,
            realizations: self.pushed,
        };
        let transient = transient_check(&self.transient, l.periods);
        Ok(Bla {
            frf,
            variances,
            transient,
        })
    }
}

/// The transient check from its per-output sums, for `periods` kept periods.
fn transient_check(sums: &[TransientSums], periods: usize) -> TransientCheck {
    let level = sums
        .iter()
        .map(|s| {
            if s.signal > 0.0 {
                (s.drift / s.signal).sqrt()
            } else {
                0.0
            }
        })
        .collect();
    if periods < 3 {
        return TransientCheck {
            level,
            ratio: None,
            limit: None,
        };
    }
    let ratio = sums
        .iter()
        .map(|s| {
            if s.step > 0.0 {
                s.drift / s.step
            } else if s.drift > 0.0 {
                f64::INFINITY
            } else {
                1.0 // nothing moved at all
            }
        })
        .collect();
    // For exponential terms (|complex Gaussian|^2) E[x^2] = 2 E[x]^2, hence the 2.
    let limit = sums
        .iter()
        .map(|s| {
            let n_eff = if s.step2 > 0.0 {
                (2.0 * s.step * s.step / s.step2).max(1.0)
            } else {
                1.0
            };
            1.0 + 5.0 * (1.5 / n_eff).sqrt()
        })
        .collect();
    TransientCheck {
        level,
        ratio: Some(ratio),
        limit: Some(limit),
    }
}

/// The FFT of every kept period of every channel of one realization at the excited
/// lines: `data[e * channels + c][p * lines + l]`.
struct PeriodSpectra {
    channels: usize,
    experiments: usize,
    periods: usize,
    lines: usize,
    data: Vec<Vec<Complex64>>,
}

impl PeriodSpectra {
    /// The spectra of `channels` (inputs then outputs, one realization each).
    fn of(layout: &PeriodicLayout, channels: &[&[f64]]) -> PeriodSpectra {
        let nc = channels.len();
        let data = (0..layout.experiments * nc)
            .into_par_iter()
            .map(|task| {
                let (e, c) = (task / nc, task % nc);
                kept_period_lines(channels[c], layout.kept_start(e), layout)
            })
            .collect();
        PeriodSpectra {
            channels: nc,
            experiments: layout.experiments,
            periods: layout.periods,
            lines: layout.lines.len(),
            data,
        }
    }

    /// `Z_c^(p)` of experiment `e` at line `l`.
    fn at(&self, e: usize, c: usize, p: usize, l: usize) -> Complex64 {
        self.data[e * self.channels + c][p * self.lines + l]
    }
}

/// The excited lines of the FFT of each kept period starting at `start` of `x`.
fn kept_period_lines(x: &[f64], start: usize, layout: &PeriodicLayout) -> Vec<Complex64> {
    let n = layout.period;
    let fwd = crate::fftplan::forward(n);
    let mut buf = vec![0.0; n];
    let mut out = fwd.make_output_vec();
    let mut scratch = fwd.make_scratch_vec();
    let mut lines = Vec::with_capacity(layout.periods * layout.lines.len());
    for p in 0..layout.periods {
        let s = start + p * n;
        buf.copy_from_slice(&x[s..s + n]);
        fwd.process_with_scratch(&mut buf, &mut out, &mut scratch)
            .expect("buffer sizes come from the plan");
        lines.extend(layout.lines.iter().map(|&k| out[k]));
    }
    lines
}

/// One realization's results at one line.
struct LineStats {
    /// `G_r`, `M x N`.
    g: DMatrix<Complex64>,
    /// `var_n(G_r)`, `M x N`.
    var_g: DMatrix<f64>,
    /// Pooled sums of this realization (`N x N`, `N x M`, `M`).
    sxx: DMatrix<Complex64>,
    sxy: DMatrix<Complex64>,
    syy: Vec<f64>,
    transient: Vec<TransientSums>,
}

/// Steps 1, 2 and 4 of the module documentation at line `l`, with the pooled sums.
fn line_stats(s: &PeriodSpectra, n: usize, m: usize, l: usize) -> LineStats {
    let (ne, np) = (s.experiments, s.periods);
    // per-period spectra, columns (e, p): inputs N x (E P), outputs M x (E P)
    let up = DMatrix::from_fn(n, ne * np, |i, q| s.at(q / np, i, q % np, l));
    let yp = DMatrix::from_fn(m, ne * np, |o, q| s.at(q / np, n + o, q % np, l));
    let u = period_means(&up, ne, np);
    let y = period_means(&yp, ne, np);
    let w = pseudo_inverse(&u);
    let g = &y * &w;
    let (var_mean, transient) = residual_stats(&up, &yp, &u, &y, &g, np);
    // var_n(G_r[o][i]) = sum_e |W[e][i]|^2 var_mean[o][e]
    let w2 = w.map(|v| v.norm_sqr());
    let var_g = &var_mean * &w2;
    let syy = (0..m)
        .map(|o| yp.row(o).iter().map(|v| v.norm_sqr()).sum())
        .collect();
    LineStats {
        g,
        var_g,
        sxx: up.conjugate() * up.transpose(),
        sxy: up.conjugate() * yp.transpose(),
        syy,
        transient,
    }
}

/// The mean over each experiment's `np` period columns: `rows x ne`.
fn period_means(zp: &DMatrix<Complex64>, ne: usize, np: usize) -> DMatrix<Complex64> {
    let scale = 1.0 / np as f64;
    DMatrix::from_fn(zp.nrows(), ne, |r, e| {
        let sum: Complex64 = (0..np).map(|p| zp[(r, e * np + p)]).sum();
        sum * scale
    })
}

/// `W = U^H (U U^H)^-1` (`E x N`) by Cholesky of the Gram matrix, or the truncated-SVD
/// pseudo-inverse of `U` where the Gram matrix is singular or its condition (estimated
/// from the Cholesky pivots, a lower bound) exceeds [`COND_LIMIT`].
fn pseudo_inverse(u: &DMatrix<Complex64>) -> DMatrix<Complex64> {
    let gram = u * u.adjoint();
    if let Some(ch) = gram.clone().cholesky() {
        let d: Vec<f64> = ch.l_dirty().diagonal().iter().map(|v| v.re).collect();
        let max = d.iter().fold(0.0f64, |a, &v| a.max(v));
        let min = d.iter().fold(f64::INFINITY, |a, &v| a.min(v));
        if min > 0.0 && (max / min).powi(2) <= COND_LIMIT {
            return ch.solve(u).adjoint();
        }
    }
    linalg::pinv_truncated(u.as_view(), 1.0 / COND_LIMIT.sqrt())
}

/// The variances of the period means `var_mean[o][e]` (`M x E`) and the per-output
/// sums of the transient check, from the period-to-period residuals `res^(p) = (Y^(p) -
/// Y) - G (U^(p) - U)`.
fn residual_stats(
    up: &DMatrix<Complex64>,
    yp: &DMatrix<Complex64>,
    u: &DMatrix<Complex64>,
    y: &DMatrix<Complex64>,
    g: &DMatrix<Complex64>,
    np: usize,
) -> (DMatrix<f64>, Vec<TransientSums>) {
    let (m, ne) = (y.nrows(), y.ncols());
    let pf = np as f64;
    let mut var_mean = DMatrix::zeros(m, ne);
    let mut sums = vec![TransientSums::default(); m];
    for e in 0..ne {
        let res: Vec<nalgebra::DVector<Complex64>> = (0..np)
            .map(|p| {
                let q = e * np + p;
                (yp.column(q) - y.column(e)) - g * (up.column(q) - u.column(e))
            })
            .collect();
        for (o, t) in sums.iter_mut().enumerate() {
            let ss: f64 = res.iter().map(|r| r[o].norm_sqr()).sum();
            let var = ss / (pf - 1.0);
            var_mean[(o, e)] = var / pf;
            let step = (res[np - 1][o] - res[np - 2][o]).norm_sqr();
            t.drift += (res[np - 1][o] - res[0][o]).norm_sqr();
            t.step += step;
            t.step2 += step * step;
            t.signal += y[(o, e)].norm_sqr();
        }
    }
    (var_mean, sums)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::excitation::{Multisine, MultisineSpec};

    /// `y_o = sum_i b_oi * u_i`, FIR filters from rest: their transient is over after
    /// their taps, well inside the one transient period.
    fn fir_rig(u: &[&[f64]], taps: &[Vec<Vec<f64>>]) -> Vec<Vec<f64>> {
        let n = u[0].len();
        taps.iter()
            .map(|row| {
                (0..n)
                    .map(|t| {
                        row.iter()
                            .zip(u)
                            .map(|(b, x)| {
                                (0..b.len().min(t + 1))
                                    .map(|k| b[k] * x[t - k])
                                    .sum::<f64>()
                            })
                            .sum()
                    })
                    .collect()
            })
            .collect()
    }

    fn fir_response(b: &[f64], f: f64, fs: f64) -> Complex64 {
        b.iter()
            .enumerate()
            .map(|(k, v)| {
                Complex64::from_polar(*v, -2.0 * std::f64::consts::PI * f * k as f64 / fs)
            })
            .sum()
    }

    fn design(n: usize) -> Multisine {
        Multisine::new(&MultisineSpec {
            fs: 100.0,
            period: 64,
            f_lo: 1.0,
            f_hi: 40.0,
            rms: vec![1.0; n],
            shape: None,
            transient: 1,
            periods: 2,
            realizations: 2,
            fade: 0,
            seed: 5,
        })
        .unwrap()
    }

    fn run(layout: &PeriodicLayout, u: &[Vec<f64>], y: &[Vec<f64>]) -> Bla {
        let names = |p: &str, k: usize| (0..k).map(|i| format!("{p}{i}")).collect::<Vec<_>>();
        let mut st = BlaStream::new(layout, names("u", u.len()), names("y", y.len())).unwrap();
        let n = layout.realization_len();
        for r in 0..layout.realizations {
            let pu: Vec<&[f64]> = u.iter().map(|c| &c[r * n..(r + 1) * n]).collect();
            let py: Vec<&[f64]> = y.iter().map(|c| &c[r * n..(r + 1) * n]).collect();
            st.push_realization(&pu, &py).unwrap();
        }
        st.finish().unwrap()
    }

    fn record(ms: &Multisine) -> Vec<Vec<f64>> {
        let mut u = vec![Vec::new(); ms.n_inputs()];
        for r in 0..ms.layout().realizations {
            for (c, part) in u.iter_mut().zip(ms.realization_record(r)) {
                c.extend(part);
            }
        }
        u
    }

    #[test]
    fn more_experiments_than_inputs_are_solved_by_least_squares() {
        // Three experiments of a 3-input design drive a 2-input rig with drives u0 and
        // u1 + 0.5 u0: U is 2 x 3 and its rows are not orthogonal; least squares still
        // gives the exact FRF.
        let ms = design(3);
        let all = record(&ms);
        let mixed = all[1]
            .iter()
            .zip(&all[0])
            .map(|(a, b)| a + 0.5 * b)
            .collect();
        let u = vec![all[0].clone(), mixed];
        let mut layout = ms.layout().clone();
        layout.n_inputs = 2;
        let taps = vec![vec![vec![1.0, 0.5, -0.2], vec![0.0, 0.3, 0.1]]];
        let us: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
        let y = fir_rig(&us, &taps);
        let bla = run(&layout, &u, &y);
        for l in 0..bla.frf.n_lines() {
            for (i, b) in taps[0].iter().enumerate() {
                let want = fir_response(b, bla.frf.freq[l], 100.0);
                assert!((bla.frf.h(0, i, l) - want).norm() < 1e-12, "line {l}");
            }
        }
        assert!(bla.frf.condition.iter().all(|&c| c > 1.0 + 1e-6 && c < 1e3));
        assert_eq!(bla.frf.averages, 2 * 3 * 2);
    }

    #[test]
    fn inputs_that_cannot_be_separated_give_a_finite_minimum_norm_answer() {
        // Both drives the same signal: U U^H singular at every line; the pseudo-inverse
        // splits the gain equally, and the condition number says so.
        let ms = design(2);
        let u0 = record(&ms).swap_remove(0);
        let u = vec![u0.clone(), u0.clone()];
        let y = vec![u0.iter().map(|v| 0.5 * v).collect::<Vec<f64>>()];
        let bla = run(ms.layout(), &u, &y);
        for l in 0..bla.frf.n_lines() {
            assert!(
                bla.frf.condition[l] > COND_LIMIT,
                "line {l}: {}",
                bla.frf.condition[l]
            );
            for i in 0..2 {
                let h = bla.frf.h(0, i, l);
                assert!(
                    (h - Complex64::new(0.25, 0.0)).norm() < 1e-9,
                    "line {l}: {h}"
                );
            }
            assert!(bla.variances.noise(0, 0, l).is_finite());
        }
    }

    #[test]
    fn one_realization_has_no_total_variance() {
        let ms = design(1);
        let mut layout = ms.layout().clone();
        layout.realizations = 1;
        let u: Vec<Vec<f64>> = record(&ms)
            .into_iter()
            .map(|c| c[..layout.record_len()].to_vec())
            .collect();
        let y = vec![u[0].iter().map(|v| -v).collect()];
        let bla = run(&layout, &u, &y);
        assert!(bla.variances.total(0, 0, 0).is_none());
        assert!(bla.variances.distortion(0, 0, 0).is_none());
        assert!(bla.variances.total_block(0).is_none());
        assert_eq!(bla.variances.noise_block(0).shape(), (1, 1));
        assert!((bla.frf.h(0, 0, 3) + 1.0).norm() < 1e-12);
        assert!(bla.transient.ratio.is_none() && !bla.transient.any_visible());
    }

    #[test]
    fn a_layout_round_trips_through_json() {
        let layout = design(2).layout().clone();
        let text = serde_json::to_string(&layout).unwrap();
        let back: PeriodicLayout = serde_json::from_str(&text).unwrap();
        assert_eq!(back, layout);
    }
}
