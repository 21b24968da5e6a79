//! System identification (SI): random drives on the controlled DOFs, the FRF matrix by
//! H1 with coherence, and an SI report.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::frf::{estimate_frf, Estimator, Frf};
use twr_core::noise::{noise, NoiseSpec, Shape};
use twr_core::spectra::WelchConfig;
use twr_core::Signals;

use crate::error::{config, EngineError};

/// Samples per channel the SI record may hold (8 bytes each: 1 GiB per channel), so
/// that a huge `si.block` or `si.averages` is refused instead of exhausting memory.
pub const MAX_RECORD_SAMPLES: usize = 1 << 27;

/// Settings of the identification run.
///
/// Defaults follow MODEL.md "FRF and iteration practice": 1024 Hz acquisition, Hann
/// blocks of 2048 samples (0.5 Hz lines) with 50 % overlap, 30 averages, band-limited
/// white noise over the iteration band 0.5-100 Hz (above the road target's 50 Hz and
/// the sine's 5 Hz, below the oil-column resonances of 113-174 Hz where the drive would
/// only excite the pitch mode), mutually uncorrelated across DOFs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SiConfig {
    /// Noise band `[f_lo, f_hi]`, Hz.
    pub band: (f64, f64),
    /// Welch block, samples (the FRF has `block/2 + 1` lines at `fs/block` spacing).
    pub block: usize,
    /// Number of Welch averages (50 % overlap); sets the record length.
    pub averages: usize,
    /// Drive rms per controlled DOF, in the DOF's unit; `None`: the DOF's target rms,
    /// or for a DOF whose target is zero, `zero_target_level` times the largest target
    /// rms of the space (with the roughly unit static gain of a position-controlled
    /// table, this puts the response level near the target's).
    pub level: Option<f64>,
    /// Drive rms of individual controlled drive DOFs (overrides `level`), in each DOF's
    /// unit: needed where a drive DOF has no response DOF of its name and unit to take a
    /// level from (e.g. displacement drives for acceleration targets).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub levels: BTreeMap<String, f64>,
    /// Level of a zero-target DOF relative to the largest target rms (see `level`).
    pub zero_target_level: f64,
    /// Raised-cosine fade-in and fade-out of the SI drive, s.
    pub taper_s: f64,
    /// Warn where the multiple coherence of an output is below this (in band).
    pub coherence_warn: f64,
    /// Warn where the condition number of `S_xx` is above this (in band).
    pub condition_warn: f64,
    /// One refinement pass (paper 4.1): a second SI run whose drive is the first model's
    /// inverse applied to noise shaped like the targets (so the response spectra are
    /// near the target spectra); the FRF is re-estimated from it. Zero-target DOFs get
    /// white noise at `zero_target_level`.
    pub refine: bool,
    /// Level of zero-target DOFs in the refinement pass, relative to the largest target
    /// rms; `None`: `zero_target_level`. The paper's refinement plays a zero pitch drive
    /// (level 0), which leaves the pitch column of the FRF unidentified.
    pub refine_zero_target_level: Option<f64>,
}

impl Default for SiConfig {
    fn default() -> Self {
        Self {
            band: (0.5, 100.0),
            block: 2048,
            averages: 30,
            level: None,
            levels: BTreeMap::new(),
            zero_target_level: 1.0,
            taper_s: 0.5,
            coherence_warn: 0.9,
            condition_warn: 100.0,
            refine: false,
            refine_zero_target_level: None,
        }
    }
}

impl SiConfig {
    /// Welch settings (Hann, 50 % overlap).
    pub fn welch(&self) -> WelchConfig {
        WelchConfig::with_block(self.block)
    }

    /// Record length, samples: `averages` half-overlapping blocks plus the tapers.
    pub fn record_len(&self, fs: f64) -> usize {
        let step = self.block / 2;
        self.block
            + self.averages.saturating_sub(1) * step
            + 2 * (self.taper_s * fs).round() as usize
    }

    /// Checks the settings.
    pub fn validate(&self, fs: f64) -> Result<(), EngineError> {
        let (lo, hi) = self.band;
        if !(lo >= 0.0 && hi > lo && hi <= fs / 2.0) {
            return Err(config(
                "si.band",
                format!(
                    "si.band = [{lo}, {hi}] Hz must satisfy 0 <= f_lo < f_hi <= fs/2 = {} Hz",
                    fs / 2.0
                ),
            ));
        }
        if self.block < 16 || !self.block.is_multiple_of(2) {
            return Err(config(
                "si.block",
                format!("si.block = {} must be even and at least 16", self.block),
            ));
        }
        if self.averages < 2 {
            return Err(config(
                "si.averages",
                format!("si.averages = {} must be at least 2", self.averages),
            ));
        }
        self.check_memory(fs)
    }

    /// Refuses an SI record longer than [`MAX_RECORD_SAMPLES`] per
    /// channel (a huge `si.block` or `si.averages`), before anything is allocated.
    fn check_memory(&self, fs: f64) -> Result<(), EngineError> {
        let max = MAX_RECORD_SAMPLES;
        let taper = self.taper_s * fs;
        let len = (self.averages - 1)
            .checked_mul(self.block / 2)
            .and_then(|n| n.checked_add(self.block))
            .filter(|_| taper.is_finite() && taper >= 0.0 && 2.0 * taper < max as f64)
            .and_then(|n| n.checked_add(2 * taper.round() as usize));
        match len {
            Some(n) if n <= max => Ok(()),
            _ => Err(config("si.block", format!(
                "si.block = {}, si.averages = {}, si.taper_s = {}: the SI record would exceed the memory budget of {max} samples per channel (1 GiB); lower si.block or si.averages",
                self.block, self.averages, self.taper_s
            ))),
        }
    }
}

/// Band-limited white SI noise for `n_dof` channels (DOF `i` from stream `i` of `seed`),
/// each at `levels[i]` rms (zero for a level of 0).
pub fn si_noise(cfg: &SiConfig, fs: f64, levels: &[f64], seed: u64) -> Vec<Vec<f64>> {
    let len = cfg.record_len(fs);
    levels
        .iter()
        .enumerate()
        .map(|(i, &rms)| {
            if rms == 0.0 {
                return vec![0.0; len];
            }
            let spec = NoiseSpec {
                shape: Shape::White,
                f_lo: cfg.band.0,
                f_hi: cfg.band.1,
                rms,
                taper_s: cfg.taper_s,
            };
            noise(len, fs, &spec, seed, i as u64)
        })
        .collect()
}

/// Noise shaped like `target` (its Welch PSD inside `band`, as breakpoints), at `rms`.
pub fn shaped_noise(
    target: &[f64],
    fs: f64,
    len: usize,
    cfg: &SiConfig,
    rms: f64,
    seed: u64,
    stream: u64,
) -> Result<Vec<f64>, EngineError> {
    let welch = WelchConfig::with_block(cfg.block.min(target.len().max(16)) & !1);
    let (f, p) = twr_core::spectra::psd(target, fs, &welch)
        .map_err(|e| EngineError::numerics("target PSD", e))?;
    let floor = p.iter().cloned().fold(0.0, f64::max) * 1e-8;
    let pts: Vec<(f64, f64)> = f
        .iter()
        .zip(&p)
        .filter(|(fk, _)| **fk >= cfg.band.0 && **fk <= cfg.band.1 && **fk > 0.0)
        .map(|(fk, pk)| (*fk, pk.max(floor).max(1e-300)))
        .collect();
    let shape = if pts.len() >= 2 {
        Shape::Asd(pts)
    } else {
        Shape::White
    };
    let spec = NoiseSpec {
        shape,
        f_lo: cfg.band.0,
        f_hi: cfg.band.1,
        rms,
        taper_s: cfg.taper_s,
    };
    Ok(noise(len, fs, &spec, seed, stream))
}

/// H1 FRF of `response` (`n_out` DOFs) to `drive` (`n_in` DOFs).
pub fn estimate(drive: &Signals, response: &Signals, cfg: &SiConfig) -> Result<Frf, EngineError> {
    estimate_frf(drive, response, &cfg.welch(), Estimator::H1)
        .map_err(|e| EngineError::numerics("FRF estimate", e))
}

/// The FRF restricted to `outputs` and `inputs` (indices).
pub fn sub_frf(frf: &Frf, outputs: &[usize], inputs: &[usize]) -> Frf {
    let blocks: Vec<DMatrix<Complex64>> = (0..frf.n_lines())
        .map(|l| {
            DMatrix::from_fn(outputs.len(), inputs.len(), |o, i| {
                frf.h(outputs[o], inputs[i], l)
            })
        })
        .collect();
    let mut out = Frf::from_parts(
        frf.freq.clone(),
        inputs.iter().map(|&i| frf.inputs[i].clone()).collect(),
        outputs.iter().map(|&o| frf.outputs[o].clone()).collect(),
        blocks,
    );
    out.coherence = outputs.iter().map(|&o| frf.coherence[o].clone()).collect();
    out.ordinary_coherence = outputs
        .iter()
        .map(|&o| {
            inputs
                .iter()
                .map(|&i| frf.ordinary_coherence[o][i].clone())
                .collect()
        })
        .collect();
    out.condition = frf.condition.clone();
    out.averages = frf.averages;
    out.estimator = frf.estimator;
    out
}

/// Noise floor per controlled output DOF on the FRF lines (part of the SI report).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseFloor {
    /// Line frequencies, Hz (the FRF's).
    pub freq: Vec<f64>,
    /// Multiple coherence per DOF and line.
    pub coherence: Vec<Vec<f64>>,
    /// PSD of the non-repeatable part of the SI response per DOF and line,
    /// unit^2/Hz.
    pub psd: Vec<Vec<f64>>,
}

/// Coherence summary of one output DOF over the SI band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofCoherence {
    /// DOF name.
    pub dof: String,
    /// Mean multiple coherence over the band's lines.
    pub mean: f64,
    /// Smallest multiple coherence in the band.
    pub min: f64,
    /// Frequency of the smallest coherence, Hz.
    pub min_at_hz: f64,
}

/// What the identification found, with warnings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiReport {
    /// Coherence per output DOF.
    pub coherence: Vec<DofCoherence>,
    /// Largest condition number of `S_xx` in the band (`None`: singular somewhere).
    pub condition_max: Option<f64>,
    /// Median condition number of `S_xx` in the band (`None`: singular).
    pub condition_median: Option<f64>,
    /// Number of Welch averages.
    pub averages: usize,
    /// Human-readable warnings naming frequency ranges (Hz).
    pub warnings: Vec<String>,
    /// Noise floor per DOF (non-repeatable response PSD), with `robust.line_gain`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseFloor>,
}

/// Contiguous ranges of `freq` (restricted to `band`) where `bad` holds, as `(lo, hi)`.
fn ranges(freq: &[f64], band: (f64, f64), bad: impl Fn(usize) -> bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    let mut last = 0.0;
    for (k, &f) in freq.iter().enumerate() {
        if f < band.0 || f > band.1 {
            continue;
        }
        if bad(k) {
            if start.is_none() {
                start = Some(f);
            }
            last = f;
        } else if let Some(s) = start.take() {
            out.push((s, last));
        }
    }
    if let Some(s) = start {
        out.push((s, last));
    }
    out
}

fn fmt_ranges(r: &[(f64, f64)]) -> String {
    let shown: Vec<String> = r
        .iter()
        .take(8)
        .map(|(a, b)| {
            if a == b {
                format!("{a} Hz")
            } else {
                format!("{a}-{b} Hz")
            }
        })
        .collect();
    let more = if r.len() > 8 {
        format!(" and {} more", r.len() - 8)
    } else {
        String::new()
    };
    format!("{}{more}", shown.join(", "))
}

/// The SI report of `frf` over `cfg.band`.
pub fn report(frf: &Frf, cfg: &SiConfig) -> SiReport {
    let band = cfg.band;
    let in_band: Vec<usize> = (0..frf.n_lines())
        .filter(|&k| frf.freq[k] >= band.0 && frf.freq[k] <= band.1 && frf.freq[k] > 0.0)
        .collect();
    let mut warnings = Vec::new();
    let coherence = frf
        .outputs
        .iter()
        .enumerate()
        .map(|(o, name)| {
            let c = &frf.coherence[o];
            let mean = in_band.iter().map(|&k| c[k]).sum::<f64>() / in_band.len().max(1) as f64;
            let (min, min_at) = in_band
                .iter()
                .map(|&k| (c[k], frf.freq[k]))
                .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
            let low = ranges(&frf.freq, band, |k| c[k] < cfg.coherence_warn);
            if !low.is_empty() {
                warnings.push(format!(
                    "coherence of {name} below {} at {}",
                    cfg.coherence_warn,
                    fmt_ranges(&low)
                ));
            }
            DofCoherence {
                dof: name.clone(),
                mean,
                min: if min.is_finite() { min } else { 0.0 },
                min_at_hz: min_at,
            }
        })
        .collect();
    let mut conds: Vec<f64> = in_band.iter().map(|&k| frf.condition[k]).collect();
    conds.sort_by(f64::total_cmp);
    let fin = |c: f64| c.is_finite().then_some(c);
    let condition_max = fin(conds.last().copied().unwrap_or(1.0));
    let condition_median = fin(conds.get(conds.len() / 2).copied().unwrap_or(1.0));
    let bad = ranges(&frf.freq, band, |k| {
        frf.condition[k].is_nan() || frf.condition[k] > cfg.condition_warn
    });
    if !bad.is_empty() {
        warnings.push(format!(
            "S_xx near singular (condition > {}) at {}",
            cfg.condition_warn,
            fmt_ranges(&bad)
        ));
    }
    SiReport {
        coherence,
        condition_max,
        condition_median,
        averages: frf.averages,
        warnings,
        noise: None,
    }
}
