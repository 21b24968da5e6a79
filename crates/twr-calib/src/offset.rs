//! Offset removal (paper 3.5): the CG / force-centre offset estimated from the pitch
//! the external reference sees under a pure Z (translation) drive, and its correction.
//!
//! The pitch/Z ratio R(f) the reference measures grows with the effective offset: at
//! the drive's frequencies it is c + G(f) e, with c a frequency-independent part from
//! any LVDT mismatch left and G(f) the table's (unknown) coupling per metre of offset.
//! The procedure measures G(f) itself by moving the correction (a re-centring of the
//! outer shell, or a trim) by a known amount, fits e by least squares on the complex
//! ratios, applies the correction and repeats once with the same G (the coupling is
//! only nearly linear in e). It needs no model of the table.

use crate::util::{channel, phasor, play2, ramp};
use crate::{CalibError, Table};
use num_complex::Complex64;
use serde::Serialize;

/// Settings of the offset measurement.
#[derive(Debug, Clone, Serialize)]
pub struct OffsetOptions {
    /// Frequencies of the pure-Z multi-sine, Hz.
    pub freqs_hz: Vec<f64>,
    /// Amplitude of each sine, m.
    pub amplitude_m: f64,
    /// Record length, s.
    pub duration_s: f64,
    /// Start of the analysis window (after the fade-in and transients), s.
    pub analysis_start_s: f64,
    /// Drive sample rate, Hz.
    pub fs_hz: f64,
    /// Known change of the offset correction used to measure the coupling, m.
    pub probe_m: f64,
    /// Repeated measurements at the first corrected setting, averaged into the final
    /// correction.
    pub refinements: usize,
}

impl Default for OffsetOptions {
    fn default() -> Self {
        Self {
            freqs_hz: vec![25.0, 35.0, 45.0],
            amplitude_m: 1.0e-3,
            duration_s: 60.0,
            analysis_start_s: 4.0,
            fs_hz: 1024.0,
            probe_m: 0.01,
            refinements: 4,
        }
    }
}

/// Pitch/Z ratio seen by the reference at each drive frequency.
#[derive(Debug, Clone, Serialize)]
pub struct PitchRatio {
    /// Offset correction setting during the measurement, m.
    pub correction_m: f64,
    /// |P/Z| per frequency.
    pub magnitude: Vec<f64>,
    /// Phase of P/Z per frequency, deg.
    pub phase_deg: Vec<f64>,
    #[serde(skip)]
    ratio: Vec<Complex64>,
}

/// Result of offset removal.
#[derive(Debug, Clone, Serialize)]
pub struct OffsetReport {
    /// Drive frequencies, Hz.
    pub freqs_hz: Vec<f64>,
    /// Every measurement, in order.
    pub measurements: Vec<PitchRatio>,
    /// Coupling per metre of offset |G(f)|, 1/m.
    pub coupling_per_m: Vec<f64>,
    /// Estimated effective offset before the correction, m.
    pub offset_m: f64,
    /// The same in % of d/2 (nominal d).
    pub offset_pct_of_half_spacing: f64,
    /// Frequency-independent pitch/Z part (an LVDT mismatch left), dimensionless.
    pub static_pitch_ratio: f64,
    /// Offset correction setting before, m.
    pub correction_before_m: f64,
    /// Proposed offset correction setting, m.
    pub correction_after_m: f64,
    /// Remaining |P/Z| at the proposed setting (largest over the frequencies).
    pub residual_pitch_ratio: f64,
}

fn measure(table: &mut dyn Table, o: &OffsetOptions) -> Result<PitchRatio, CalibError> {
    let fs = o.fs_hz;
    let n = (o.duration_s * fs).round() as usize;
    let fade = fs as usize;
    let z: Vec<f64> = (0..n)
        .map(|k| {
            let t = k as f64 / fs;
            ramp(k, fade)
                * o.freqs_hz
                    .iter()
                    .map(|f| o.amplitude_m * (2.0 * std::f64::consts::PI * f * t).sin())
                    .sum::<f64>()
        })
        .collect();
    let r = play2(table.position_loop(), ["a1", "a2"], fs, z.clone(), z)?;
    let r1 = channel(&r, "ref_a1")?;
    let r2 = channel(&r, "ref_a2")?;
    let zz: Vec<f64> = r1.iter().zip(r2).map(|(a, b)| 0.5 * (a + b)).collect();
    let pp: Vec<f64> = r1.iter().zip(r2).map(|(a, b)| 0.5 * (a - b)).collect();
    let a = (o.analysis_start_s * fs).round() as usize;
    let ratio: Vec<Complex64> = o
        .freqs_hz
        .iter()
        .map(|&f| phasor(&pp, fs, f, a, n) / phasor(&zz, fs, f, a, n))
        .collect();
    Ok(PitchRatio {
        correction_m: table.settings().cg_offset_correction_m,
        magnitude: ratio.iter().map(|c| c.norm()).collect(),
        phase_deg: ratio.iter().map(|c| c.arg().to_degrees()).collect(),
        ratio,
    })
}

/// Least squares of R = c + G e over the lines (real c and e).
fn fit(r: &[Complex64], g: &[Complex64]) -> (f64, f64) {
    // rows: Re: [1, Re G] [c e]' = Re R ; Im: [0, Im G] [c e]' = Im R
    let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (ri, gi) in r.iter().zip(g) {
        a11 += 1.0;
        a12 += gi.re;
        a22 += gi.re * gi.re + gi.im * gi.im;
        b1 += ri.re;
        b2 += ri.re * gi.re + ri.im * gi.im;
    }
    let det = a11 * a22 - a12 * a12;
    let c = (b1 * a22 - a12 * b2) / det;
    let e = (a11 * b2 - a12 * b1) / det;
    (c, e)
}

fn set_correction(table: &mut dyn Table, t: f64) -> Result<(), CalibError> {
    let mut s = table.settings();
    s.cg_offset_correction_m = t;
    table.set_settings(&s)
}

/// Offset removal: estimates the effective offset and the correction that removes it;
/// with `apply` the correction is left set, otherwise the setting is restored.
pub fn remove_offset(
    table: &mut dyn Table,
    o: &OffsetOptions,
    apply: bool,
) -> Result<OffsetReport, CalibError> {
    let t0 = table.settings().cg_offset_correction_m;
    let mut meas = Vec::new();
    let m0 = measure(table, o)?;
    set_correction(table, t0 + o.probe_m)?;
    let m1 = measure(table, o)?;
    let g: Vec<Complex64> = m0
        .ratio
        .iter()
        .zip(&m1.ratio)
        .map(|(a, b)| (b - a) / o.probe_m)
        .collect();
    if g.iter().any(|x| !x.norm().is_finite()) || g.iter().all(|x| x.norm() == 0.0) {
        set_correction(table, t0)?;
        return Err(CalibError::Measurement(
            "moving the offset correction does not change the pitch the reference sees".into(),
        ));
    }
    let (mut c, e0) = fit(&m0.ratio, &g);
    meas.push(m0);
    meas.push(m1);
    let mut t = t0 - e0;
    // refinement: measure again at the corrected setting and move by the mean residual
    // offset of `refinements` repeated measurements (noise averages down)
    set_correction(table, t)?;
    let mut es = Vec::new();
    for _ in 0..o.refinements.max(1) {
        let m = measure(table, o)?;
        let (c2, e) = fit(&m.ratio, &g);
        c = c2;
        es.push(e);
        meas.push(m);
    }
    t -= es.iter().sum::<f64>() / es.len() as f64;
    set_correction(table, t)?;
    let check = measure(table, o)?;
    let residual = check.magnitude.iter().cloned().fold(0.0, f64::max);
    meas.push(check);
    if !apply {
        set_correction(table, t0)?;
    }
    let e = t0 - t;
    let half_d = table.nominal_spacing_m() / 2.0;
    Ok(OffsetReport {
        freqs_hz: o.freqs_hz.clone(),
        measurements: meas,
        coupling_per_m: g.iter().map(|x| x.norm()).collect(),
        offset_m: e,
        offset_pct_of_half_spacing: 100.0 * e / half_d,
        static_pitch_ratio: c,
        correction_before_m: t0,
        correction_after_m: t,
        residual_pitch_ratio: residual,
    })
}
