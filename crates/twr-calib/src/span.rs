//! Valve span matching (paper 3.2): the static spool gain of each valve of the pair,
//! measured in the valve test mode, and span settings that match them.

use crate::util::{channel, line_fit, mean, play2};
use crate::{CalibError, Table};
use serde::Serialize;

/// Settings of the span measurement.
#[derive(Debug, Clone, Serialize)]
pub struct SpanOptions {
    /// Command levels of the staircase, V (applied to both valves at once).
    pub levels_v: Vec<f64>,
    /// Hold time of each level, s.
    pub hold_s: f64,
    /// Sample rate of the valve test, Hz.
    pub fs_hz: f64,
}

impl Default for SpanOptions {
    fn default() -> Self {
        Self {
            levels_v: vec![0.0, 1.0, 2.0, 3.0, -1.0, -2.0, -3.0, 0.0],
            hold_s: 0.1,
            fs_hz: 5000.0,
        }
    }
}

/// Static gain of both valves.
#[derive(Debug, Clone, Serialize)]
pub struct SpanMeasurement {
    /// Command levels, V.
    pub levels_v: Vec<f64>,
    /// Mean spool position at each level, valve 1 and 2, m.
    pub spool_m: [Vec<f64>; 2],
    /// Least-squares static gain per valve, m/V.
    pub static_gain_m_per_v: [f64; 2],
    /// Spool position at zero command per valve (zero-flow offset), m.
    pub zero_m: [f64; 2],
    /// Residual rms of the straight-line fit per valve, m.
    pub fit_residual_m: [f64; 2],
    /// Span mismatch implied by the gains, % (span_1 - span_2 over their mean:
    /// the static gain is 1/span).
    pub mismatch_pct: f64,
}

/// Result of span matching.
#[derive(Debug, Clone, Serialize)]
pub struct SpanReport {
    /// The measurement with the settings found.
    pub before: SpanMeasurement,
    /// Span settings before, V/m.
    pub span_before_v_per_m: [f64; 2],
    /// Proposed span settings (matched gains, the pair's mean span kept), V/m.
    pub span_after_v_per_m: [f64; 2],
    /// The measurement repeated with the proposed settings (when applied).
    pub after: Option<SpanMeasurement>,
}

/// Measures the static spool gain of both valves.
pub fn measure(table: &mut dyn Table, o: &SpanOptions) -> Result<SpanMeasurement, CalibError> {
    // a whole number of dither periods per averaging window cancels the dither
    let hold = (o.hold_s * o.fs_hz).round() as usize;
    let skip = hold / 5;
    let n = hold * o.levels_v.len();
    let d: Vec<f64> = (0..n).map(|k| o.levels_v[k / hold]).collect();
    let r = play2(table.valve_test(), ["u1", "u2"], o.fs_hz, d.clone(), d)?;
    let mut spool = [Vec::new(), Vec::new()];
    let mut gain = [0.0; 2];
    let mut zero = [0.0; 2];
    let mut resid = [0.0; 2];
    for v in 0..2 {
        let s = channel(&r, ["spool1", "spool2"][v])?;
        let u = channel(&r, ["u1", "u2"][v])?;
        let mut us = Vec::new();
        for l in 0..o.levels_v.len() {
            let a = l * hold + skip;
            let b = (l + 1) * hold;
            spool[v].push(mean(&s[a..b]));
            us.push(mean(&u[a..b]));
        }
        let (g, c, res) = line_fit(&us, &spool[v]);
        if !(g.is_finite() && g > 0.0) {
            return Err(CalibError::Measurement(format!(
                "valve {} does not follow its command: static spool gain {g:e} m/V",
                v + 1
            )));
        }
        gain[v] = g;
        zero[v] = c;
        resid[v] = res;
    }
    Ok(SpanMeasurement {
        levels_v: o.levels_v.clone(),
        spool_m: spool,
        static_gain_m_per_v: gain,
        zero_m: zero,
        fit_residual_m: resid,
        mismatch_pct: 200.0 * (gain[1] - gain[0]) / (gain[0] + gain[1]),
    })
}

/// Span matching: measures, proposes spans whose static gains match (keeping the
/// pair's mean span) and, when `apply`, sets them and measures again.
pub fn match_spans(
    table: &mut dyn Table,
    o: &SpanOptions,
    apply: bool,
) -> Result<SpanReport, CalibError> {
    let before = measure(table, o)?;
    let s = table.settings();
    let sp = s.valve_span_v_per_m;
    let g = before.static_gain_m_per_v;
    // new span_i = span_i g_i / g_t, the target gain chosen so the mean span is kept
    let g_t = (sp[0] * g[0] + sp[1] * g[1]) / (sp[0] + sp[1]);
    let new = [sp[0] * g[0] / g_t, sp[1] * g[1] / g_t];
    let mut after = None;
    if apply {
        let mut s2 = s;
        s2.valve_span_v_per_m = new;
        table.set_settings(&s2)?;
        after = Some(measure(table, o)?);
    }
    Ok(SpanReport {
        before,
        span_before_v_per_m: sp,
        span_after_v_per_m: new,
        after,
    })
}
