//! Signal helpers shared by the procedures.

use crate::CalibError;
use num_complex::Complex64;
use std::f64::consts::PI;
use twr_core::{Rig, Signals};

/// Plays a two-channel drive (`names`) at `fs` Hz and returns the response.
pub fn play2(
    rig: &mut dyn Rig,
    names: [&str; 2],
    fs: f64,
    d1: Vec<f64>,
    d2: Vec<f64>,
) -> Result<Signals, CalibError> {
    let d = Signals::from_channels(fs, &names, vec![d1, d2])
        .map_err(|e| CalibError::Measurement(e.to_string()))?;
    Ok(rig.play(&d)?)
}

/// A channel of a response by name, or an error naming it.
pub fn channel<'a>(s: &'a Signals, name: &str) -> Result<&'a [f64], CalibError> {
    s.by_name(name)
        .map_err(|e| CalibError::Measurement(format!("the table's response: {e}")))
}

/// Mean of a slice.
pub fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// Standard deviation about the mean.
pub fn std_dev(x: &[f64]) -> f64 {
    let m = mean(x);
    (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// Complex amplitude of `x` (sampled at `fs`) at `f` Hz over `x[start..end]`
/// (choose an integer number of periods).
pub fn phasor(x: &[f64], fs: f64, f: f64, start: usize, end: usize) -> Complex64 {
    let mut acc = Complex64::new(0.0, 0.0);
    for (i, v) in x[start..end].iter().enumerate() {
        let t = (start + i) as f64 / fs;
        acc += v * Complex64::from_polar(1.0, -2.0 * PI * f * t);
    }
    acc * (2.0 / (end - start) as f64)
}

/// Raised-cosine ramp from 0 to 1 over `n` samples, value at sample `i`.
pub fn ramp(i: usize, n: usize) -> f64 {
    if i >= n {
        1.0
    } else {
        0.5 * (1.0 - (PI * i as f64 / n as f64).cos())
    }
}

/// Least-squares line y = g x + c; returns (g, c, residual rms).
pub fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let mx = mean(x);
    let my = mean(y);
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let g = sxy / sxx;
    let c = my - g * mx;
    let r = (x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - g * a - c).powi(2))
        .sum::<f64>()
        / x.len().max(1) as f64)
        .sqrt();
    (g, c, r)
}

/// Step-response figures of a normalised step (0 -> 1) sampled at `fs`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepFigures {
    /// Overshoot, % of the step.
    pub overshoot_pct: f64,
    /// 10-90 % rise time, s (infinite when 90 % is never reached).
    pub rise_time_s: f64,
    /// Number of extrema with a swing larger than the band after the 10 % point
    /// (0 = monotonic, 1 = a single overshoot that settles; 2 or more = oscillation).
    pub oscillation_lobes: usize,
    /// rms of (1 - y) over the step, relative to the step.
    pub tracking_error_rel: f64,
}

/// Figures of a normalised step response `y` (0 -> 1), with an oscillation band of
/// `band` (relative to the step).
pub fn step_figures(y: &[f64], fs: f64, band: f64) -> StepFigures {
    let peak = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let t10 = y.iter().position(|v| *v >= 0.1);
    let t90 = y.iter().position(|v| *v >= 0.9);
    let rise = match (t10, t90) {
        (Some(a), Some(b)) => (b - a) as f64 / fs,
        _ => f64::INFINITY,
    };
    // extrema with a swing larger than `band` (hysteresis), from the 10 % point on
    let mut lobes = 0;
    if let (Some(a), Some(_)) = (t10, t90) {
        let mut rising = true;
        let mut ext = y[a];
        for &v in &y[a..] {
            if rising {
                if v > ext {
                    ext = v;
                } else if v < ext - band {
                    lobes += 1;
                    rising = false;
                    ext = v;
                }
            } else if v < ext {
                ext = v;
            } else if v > ext + band {
                lobes += 1;
                rising = true;
                ext = v;
            }
        }
    } else {
        lobes = usize::MAX;
    }
    let tracking =
        (y.iter().map(|v| (1.0 - v).powi(2)).sum::<f64>() / y.len().max(1) as f64).sqrt();
    StepFigures {
        overshoot_pct: ((peak - 1.0) * 100.0).max(0.0),
        rise_time_s: rise,
        oscillation_lobes: lobes,
        tracking_error_rel: tracking,
    }
}

/// A square wave between -a and +a: `half` samples per level, `nhalf` levels, starting
/// at -a, with a raised-cosine fade-in of the first level from 0.
pub fn square(a: f64, half: usize, nhalf: usize) -> Vec<f64> {
    (0..half * nhalf)
        .map(|k| {
            let lvl = if (k / half).is_multiple_of(2) { -a } else { a };
            if k < half {
                lvl * ramp(k, half / 2)
            } else {
                lvl
            }
        })
        .collect()
}

/// The mean normalised step response of a square wave's steps: for each step from
/// level l0 to l1 at sample `s` (every `half` samples after the first level), the
/// response `(y - l0)/(l1 - l0)` over the following `half` samples, averaged over the
/// steps (noise falls with the square root of their number).
pub fn mean_step(y: &[f64], a: f64, half: usize, nhalf: usize) -> Vec<f64> {
    let mut acc = vec![0.0; half];
    let mut n = 0.0;
    for h in 1..nhalf {
        let s = h * half;
        let l1 = if h.is_multiple_of(2) { -a } else { a };
        let l0 = -l1;
        for (i, v) in y[s..(s + half).min(y.len())].iter().enumerate() {
            acc[i] += (v - l0) / (l1 - l0);
        }
        n += 1.0;
    }
    acc.iter().map(|v| v / n).collect()
}

/// Moving average over `w` samples (causal, shortened at the start).
pub fn moving_average(x: &[f64], w: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut out = Vec::with_capacity(x.len());
    let mut s = 0.0;
    for i in 0..x.len() {
        s += x[i];
        if i >= w {
            s -= x[i - w];
        }
        out.push(s / (i + 1).min(w) as f64);
    }
    out
}
