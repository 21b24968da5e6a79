//! LVDT calibration against the external reference (paper 3.4): a calibration
//! sequence on each actuator, the LVDT readings against the reference, least-squares
//! gain and offset per LVDT, the noise levels of both measurements, and the corrections.

use crate::util::{channel, line_fit, mean, play2, ramp, std_dev};
use crate::{CalibError, Table};
use serde::Serialize;

/// Settings of the calibration sequence.
#[derive(Debug, Clone, Serialize)]
pub struct LvdtOptions {
    /// Position levels of each actuator's staircase, m (the other actuator held at 0).
    pub levels_m: Vec<f64>,
    /// Hold time per level, s.
    pub hold_s: f64,
    /// Raised-cosine transition between levels, s.
    pub transition_s: f64,
    /// Settling time skipped at the start of each hold, s.
    pub settle_s: f64,
    /// Drive sample rate, Hz.
    pub fs_hz: f64,
}

impl Default for LvdtOptions {
    fn default() -> Self {
        Self {
            levels_m: vec![0.0, 1e-3, 2e-3, 3e-3, -1e-3, -2e-3, -3e-3, 0.0],
            hold_s: 1.0,
            transition_s: 0.1,
            settle_s: 0.3,
            fs_hz: 1024.0,
        }
    }
}

/// One LVDT against the reference.
#[derive(Debug, Clone, Serialize)]
pub struct LvdtFit {
    /// Reference position per level (mean over the hold), m.
    pub reference_m: Vec<f64>,
    /// LVDT reading per level (mean over the hold), m.
    pub lvdt_m: Vec<f64>,
    /// Least-squares gain of the reading against the reference.
    pub gain: f64,
    /// Least-squares offset of the reading, m.
    pub offset_m: f64,
    /// Residual rms of the fit, m.
    pub fit_residual_m: f64,
    /// Noise of the LVDT reading during the holds (rms about each hold's mean), m.
    pub lvdt_noise_rms_m: f64,
    /// Noise of the reference during the holds (its own samples), m.
    pub reference_noise_rms_m: f64,
}

/// Result of the LVDT calibration.
#[derive(Debug, Clone, Serialize)]
pub struct LvdtReport {
    /// Per actuator.
    pub fits: [LvdtFit; 2],
    /// Calibration error per LVDT, gain - 1.
    pub calibration_error: [f64; 2],
    /// Mismatch of the pair 2 (G1 - G2)/(G1 + G2), %.
    pub mismatch_pct: f64,
    /// LVDT gain settings before and after.
    pub lvdt_gain_before: [f64; 2],
    /// Proposed LVDT gain settings.
    pub lvdt_gain_after: [f64; 2],
    /// LVDT offset settings before, m.
    pub lvdt_offset_before_m: [f64; 2],
    /// Proposed LVDT offset settings, m.
    pub lvdt_offset_after_m: [f64; 2],
    /// The fit repeated with the corrections (when applied): gains.
    pub gain_after_correction: Option<[f64; 2]>,
}

/// Runs the calibration sequence on actuator `act` (0 or 1) and fits its LVDT.
pub fn measure_one(
    table: &mut dyn Table,
    act: usize,
    o: &LvdtOptions,
) -> Result<LvdtFit, CalibError> {
    let fs = o.fs_hz;
    let hold = (o.hold_s * fs).round() as usize;
    let tr = (o.transition_s * fs).round() as usize;
    let settle = (o.settle_s * fs).round() as usize;
    let nl = o.levels_m.len();
    let n = hold * nl;
    let d: Vec<f64> = (0..n)
        .map(|k| {
            let l = k / hold;
            let i = k % hold;
            let prev = if l == 0 { 0.0 } else { o.levels_m[l - 1] };
            prev + (o.levels_m[l] - prev) * ramp(i, tr)
        })
        .collect();
    let zeros = vec![0.0; n];
    let (d1, d2) = if act == 0 { (d, zeros) } else { (zeros, d) };
    let r = play2(table.position_loop(), ["a1", "a2"], fs, d1, d2)?;
    let y = channel(&r, ["a1", "a2"][act])?;
    let rf = channel(&r, ["ref_a1", "ref_a2"][act])?;
    // the reference is held between its own samples: take one value per sample
    let step = (fs / table.reference_rate_hz()).max(1.0);
    let mut lv = Vec::new();
    let mut rv = Vec::new();
    let mut lvdt_noise = Vec::new();
    let mut ref_noise = Vec::new();
    for l in 0..nl {
        let a = l * hold + tr + settle;
        let b = (l + 1) * hold;
        let w = &y[a..b];
        lv.push(mean(w));
        lvdt_noise.push(std_dev(w));
        let mut own = Vec::new();
        let mut k = a as f64;
        while (k as usize) < b {
            own.push(rf[k as usize]);
            k += step;
        }
        // distinct samples only (the hold repeats them)
        own.dedup();
        rv.push(mean(&own));
        ref_noise.push(std_dev(&own));
    }
    let (g, c, res) = line_fit(&rv, &lv);
    if !(g.is_finite() && g > 0.0) {
        return Err(CalibError::Measurement(format!(
            "LVDT {} does not follow the reference: gain {g}",
            act + 1
        )));
    }
    let q = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    Ok(LvdtFit {
        reference_m: rv,
        lvdt_m: lv,
        gain: g,
        offset_m: c,
        fit_residual_m: res,
        lvdt_noise_rms_m: q(&lvdt_noise),
        reference_noise_rms_m: q(&ref_noise),
    })
}

/// LVDT calibration of both actuators; with `apply`, sets the corrections
/// (gain' = gain / G, offset' = (offset - O) / G) and repeats the fit.
pub fn calibrate(
    table: &mut dyn Table,
    o: &LvdtOptions,
    apply: bool,
) -> Result<LvdtReport, CalibError> {
    let f1 = measure_one(table, 0, o)?;
    let f2 = measure_one(table, 1, o)?;
    let s = table.settings();
    let g = [f1.gain, f2.gain];
    let off = [f1.offset_m, f2.offset_m];
    let gain_after = [s.lvdt_gain[0] / g[0], s.lvdt_gain[1] / g[1]];
    let off_after = [
        (s.lvdt_offset_m[0] - off[0]) / g[0],
        (s.lvdt_offset_m[1] - off[1]) / g[1],
    ];
    let mut check = None;
    if apply {
        let mut s2 = s;
        s2.lvdt_gain = gain_after;
        s2.lvdt_offset_m = off_after;
        table.set_settings(&s2)?;
        let a = measure_one(table, 0, o)?;
        let b = measure_one(table, 1, o)?;
        check = Some([a.gain, b.gain]);
    }
    Ok(LvdtReport {
        calibration_error: [g[0] - 1.0, g[1] - 1.0],
        mismatch_pct: 200.0 * (g[0] - g[1]) / (g[0] + g[1]),
        lvdt_gain_before: s.lvdt_gain,
        lvdt_gain_after: gain_after,
        lvdt_offset_before_m: s.lvdt_offset_m,
        lvdt_offset_after_m: off_after,
        gain_after_correction: check,
        fits: [f1, f2],
    })
}
