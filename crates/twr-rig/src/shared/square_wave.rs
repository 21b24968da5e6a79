//! The square-wave tuning test of paper section 3.6, for every rig's modal loops: the
//! wave itself and what its steps say about a loop (overshoot, rise time, tracking
//! error, oscillation).

use serde::{Deserialize, Serialize};

/// Settings of the square-wave tuning test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SquareWaveOptions {
    /// Amplitude of the modal square wave, m (it steps between -A and +A).
    pub amplitude_m: f64,
    /// Frequency of the square wave, Hz.
    pub freq_hz: f64,
    /// Number of full periods simulated (after a first half period at -A).
    pub periods: usize,
}

impl Default for SquareWaveOptions {
    fn default() -> Self {
        Self {
            amplitude_m: 1.0e-3,
            freq_hz: 1.0,
            periods: 2,
        }
    }
}

/// The square wave of a test at the controller rate: a first half period at -A, then
/// `2 periods` half periods alternating between +A and -A.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SquareWave {
    /// Controller samples per half period (at least 2).
    pub half: usize,
    /// Number of half periods.
    pub nhalf: usize,
    /// Amplitude A, m.
    pub amp: f64,
}

impl SquareWave {
    /// The wave of `o` at the controller rate `fc` Hz.
    pub fn new(o: &SquareWaveOptions, fc: f64) -> SquareWave {
        SquareWave {
            half: ((fc / (2.0 * o.freq_hz)).round() as usize).max(2),
            nhalf: 1 + 2 * o.periods.max(1),
            amp: o.amplitude_m,
        }
    }

    /// Number of controller samples of the test.
    pub fn len(&self) -> usize {
        self.half * self.nhalf
    }

    /// The level at controller sample `k`, m.
    pub fn level(&self, k: usize) -> f64 {
        if (k / self.half).is_multiple_of(2) {
            -self.amp
        } else {
            self.amp
        }
    }
}

/// What the steps of a square wave say about the loop that followed it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepMetrics {
    /// Largest overshoot over all steps, % of the step height (2A).
    pub overshoot_pct: f64,
    /// Longest 10-90 % rise time over all steps, s (infinite when a step never rose).
    pub rise_time_s: f64,
    /// rms of (level - response) over the record, m.
    pub tracking_error_rms_m: f64,
    /// Largest number of alternating excursions outside a +/-1 % band around the new
    /// level after a step reached 90 % (1 = a single overshoot that settles).
    pub oscillation_lobes: usize,
}

impl StepMetrics {
    /// The metrics of a loop that ran away (the play stopped).
    pub fn runaway() -> StepMetrics {
        StepMetrics {
            overshoot_pct: f64::INFINITY,
            rise_time_s: f64::INFINITY,
            tracking_error_rms_m: f64::INFINITY,
            oscillation_lobes: usize::MAX,
        }
    }

    /// An undershoot follows the overshoot.
    pub fn oscillates(&self) -> bool {
        self.oscillation_lobes >= 2
    }

    /// The paper's rule: at most 5 % overshoot and no oscillation.
    pub fn meets_5pct_rule(&self) -> bool {
        self.overshoot_pct <= 5.0 && !self.oscillates()
    }

    /// The metrics of the response `y` (one value per controller sample) to `wave`;
    /// `seconds(n)` is the duration of `n` controller samples (each rig keeps its own
    /// rounding of it).
    pub fn of(y: &[f64], wave: &SquareWave, seconds: impl Fn(usize) -> f64) -> StepMetrics {
        let err: Vec<f64> = (0..y.len()).map(|k| wave.level(k) - y[k]).collect();
        let mut m = StepMetrics {
            overshoot_pct: 0.0,
            rise_time_s: 0.0,
            tracking_error_rms_m: twr_core::rms(&err),
            oscillation_lobes: 0,
        };
        // steps at the start of every half period after the first (the first one
        // starts from rest)
        for h in 1..wave.nhalf {
            let s = h * wave.half;
            let e = (s + wave.half).min(y.len());
            m.add_step(&y[s..e], wave.level(s - 1), wave.level(s), &seconds);
        }
        m
    }

    /// Takes in one step from `l0` to `l1` and the response `w` after it.
    fn add_step(&mut self, w: &[f64], l0: f64, l1: f64, seconds: &impl Fn(usize) -> f64) {
        let dl = l1 - l0;
        let sg = dl.signum();
        let peak = w
            .iter()
            .map(|v| (v - l1) * sg)
            .fold(f64::NEG_INFINITY, f64::max);
        self.overshoot_pct = self.overshoot_pct.max(peak.max(0.0) / dl.abs() * 100.0);
        let t10 = w.iter().position(|v| (v - l0) * sg >= 0.1 * dl.abs());
        let t90 = w.iter().position(|v| (v - l0) * sg >= 0.9 * dl.abs());
        match (t10, t90) {
            (Some(a), Some(b)) => self.rise_time_s = self.rise_time_s.max(seconds(b - a)),
            _ => self.rise_time_s = f64::INFINITY,
        }
        if let Some(b) = t90 {
            let lobes = lobes(&w[b..], l1, sg, 0.01 * dl.abs());
            self.oscillation_lobes = self.oscillation_lobes.max(lobes);
        }
    }
}

/// Alternating excursions of `w` outside `band` around `level`, approached from below
/// in the step's sense `sg`.
fn lobes(w: &[f64], level: f64, sg: f64, band: f64) -> usize {
    let mut lobes = 0usize;
    let mut side = -1i32;
    for v in w {
        let d = (v - level) * sg;
        let now = if d > band {
            1
        } else if d < -band {
            -1
        } else {
            0
        };
        if now != 0 && now != side {
            lobes += 1;
            side = now;
        }
    }
    lobes
}
