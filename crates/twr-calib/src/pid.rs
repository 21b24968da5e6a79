//! PID tuning (paper 3.6): square-wave tuning of each modal loop (Z, pitch) to the
//! paper's rule — at most 5 % overshoot, minimal rise time, low tracking error, no
//! oscillation — with a stability margin: gains whose doubled values make the loop
//! unstable are refused. Run it in the neutral position (after offset removal) with
//! the payload the tests will use.

use crate::util::{channel, mean_step, moving_average, play2, square, step_figures, StepFigures};
use crate::{CalibError, Table};
use serde::Serialize;
use twr_rig::PidGains;

/// Which modal loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Loop {
    /// Z: a1 = a2.
    Z,
    /// Pitch: a1 = -a2.
    Pitch,
}

impl Loop {
    fn name(self) -> &'static str {
        match self {
            Loop::Z => "pid_z",
            Loop::Pitch => "pid_pitch",
        }
    }
}

/// Settings of the square-wave tuning.
#[derive(Debug, Clone, Serialize)]
pub struct PidOptions {
    /// Amplitude of the modal square wave, m (steps of twice this).
    pub amplitude_m: f64,
    /// Square-wave frequency, Hz.
    pub freq_hz: f64,
    /// Full periods after the first half period.
    pub periods: usize,
    /// Drive sample rate, Hz (at most half the controller rate).
    pub fs_hz: f64,
    /// Gain factor the loop must survive (stable) for gains to be accepted: the
    /// required gain margin (2 = 6 dB) [est].
    pub margin: f64,
    /// Proportional gains tried, as factors of the current K_p.
    pub kp_factors: Vec<f64>,
    /// Integral-to-proportional ratios tried, 1/s.
    pub ki_ratios: Vec<f64>,
    /// Smoothing of the measured response before evaluation, s.
    pub smoothing_s: f64,
}

impl Default for PidOptions {
    fn default() -> Self {
        Self {
            amplitude_m: 1.0e-3,
            freq_hz: 1.0,
            periods: 2,
            fs_hz: 5000.0,
            margin: 2.0,
            kp_factors: (-8..=6).map(|k| 2f64.powf(k as f64 / 4.0)).collect(),
            ki_ratios: vec![3.0, 5.0, 8.0],
            smoothing_s: 0.002,
        }
    }
}

/// One square-wave test of one loop.
#[derive(Debug, Clone, Serialize)]
pub struct LoopTest {
    /// Gains tested.
    pub gains: PidGains,
    /// Figures of the mean step.
    pub figures: StepFigures,
    /// True when the loop is stable (settles within 5 % by the end of each level).
    pub stable: bool,
    /// True when the paper's rule is met: <= 5 % overshoot and no oscillation.
    pub meets_rule: bool,
}

/// Result of tuning one loop.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// The loop.
    pub modal_loop: Loop,
    /// Gains before.
    pub before: LoopTest,
    /// Every test of the search.
    pub search: Vec<LoopTest>,
    /// Chosen gains and their test.
    pub chosen: LoopTest,
    /// Test of the chosen gains times the margin (must be stable).
    pub margin_test: LoopTest,
    /// Mean normalised step response of the chosen gains (first 0.1 s), at `fs_hz`.
    pub step_response: Vec<f64>,
    /// Sample rate of the step response, Hz.
    pub fs_hz: f64,
}

/// Result of PID tuning.
#[derive(Debug, Clone, Serialize)]
pub struct PidReport {
    /// Z loop.
    pub z: LoopReport,
    /// Pitch loop.
    pub pitch: LoopReport,
}

fn with_gains(table: &mut dyn Table, lp: Loop, g: PidGains) -> Result<(), CalibError> {
    let mut s = table.settings();
    match lp {
        Loop::Z => s.pid_z = g,
        Loop::Pitch => s.pid_pitch = g,
    }
    table.set_settings(&s)
}

fn gains_of(table: &dyn Table, lp: Loop) -> PidGains {
    let s = table.settings();
    match lp {
        Loop::Z => s.pid_z,
        Loop::Pitch => s.pid_pitch,
    }
}

/// Square-wave test of loop `lp` with gains `g` (the table's gains restored after);
/// returns the test and the mean step response.
pub fn test_gains(
    table: &mut dyn Table,
    lp: Loop,
    g: PidGains,
    o: &PidOptions,
) -> Result<(LoopTest, Vec<f64>), CalibError> {
    let saved = gains_of(table, lp);
    with_gains(table, lp, g)?;
    let res = square_test(table, lp, g, o);
    with_gains(table, lp, saved)?;
    res
}

fn square_test(
    table: &mut dyn Table,
    lp: Loop,
    g: PidGains,
    o: &PidOptions,
) -> Result<(LoopTest, Vec<f64>), CalibError> {
    let fs = o.fs_hz;
    let half = (fs / (2.0 * o.freq_hz)).round() as usize;
    let nhalf = 1 + 2 * o.periods.max(1);
    let a = o.amplitude_m;
    let sq = square(a, half, nhalf);
    let other: Vec<f64> = match lp {
        Loop::Z => sq.clone(),
        Loop::Pitch => sq.iter().map(|v| -v).collect(),
    };
    let unstable = LoopTest {
        gains: g,
        figures: StepFigures {
            overshoot_pct: f64::INFINITY,
            rise_time_s: f64::INFINITY,
            oscillation_lobes: usize::MAX,
            tracking_error_rel: f64::INFINITY,
        },
        stable: false,
        meets_rule: false,
    };
    let r = match play2(table.position_loop(), ["a1", "a2"], fs, sq, other) {
        Ok(r) => r,
        // the table tripped (stroke limit): the loop ran away
        Err(CalibError::Rig(_)) => return Ok((unstable, Vec::new())),
        Err(e) => return Err(e),
    };
    let y1 = channel(&r, "a1")?;
    let y2 = channel(&r, "a2")?;
    let m: Vec<f64> = y1
        .iter()
        .zip(y2)
        .map(|(p, q)| match lp {
            Loop::Z => 0.5 * (p + q),
            Loop::Pitch => 0.5 * (p - q),
        })
        .collect();
    if m.iter().any(|v| !v.is_finite() || v.abs() > 100.0 * a) {
        return Ok((unstable, Vec::new()));
    }
    let m = moving_average(&m, (o.smoothing_s * fs).round() as usize);
    let st = mean_step(&m, a, half, nhalf);
    let tail = &st[st.len() - st.len() / 4..];
    let stable = tail.iter().all(|v| (v - 1.0).abs() < 0.05);
    let f = step_figures(&st, fs, 0.01);
    let meets = stable && f.overshoot_pct <= 5.0 && f.oscillation_lobes < 2;
    let n = ((0.1 * fs) as usize).min(st.len());
    Ok((
        LoopTest {
            gains: g,
            figures: f,
            stable,
            meets_rule: meets,
        },
        st[..n].to_vec(),
    ))
}

fn scaled(g: PidGains, k: f64) -> PidGains {
    PidGains {
        kp: g.kp * k,
        ki: g.ki * k,
        kd: g.kd * k,
        ..g
    }
}

/// Checks gains for loop `lp`: they must meet the paper's rule and keep the loop
/// stable at `margin` times the gains. Refused with the reason otherwise.
pub fn check_gains(
    table: &mut dyn Table,
    lp: Loop,
    g: PidGains,
    o: &PidOptions,
) -> Result<(LoopTest, LoopTest), CalibError> {
    let refuse = |reason: String| CalibError::Refused {
        setting: lp.name().to_string(),
        value: format!(
            "kp = {} V/m, ki = {} V/(m s), kd = {} V s/m",
            g.kp, g.ki, g.kd
        ),
        reason,
    };
    let (t, _) = test_gains(table, lp, g, o)?;
    if !t.stable {
        return Err(refuse(
            "the loop is unstable in the square-wave test".into(),
        ));
    }
    if !t.meets_rule {
        return Err(refuse(format!(
            "the square-wave response breaks the 5 % rule: {:.1} % overshoot, {} oscillation lobes",
            t.figures.overshoot_pct, t.figures.oscillation_lobes
        )));
    }
    let (m, _) = test_gains(table, lp, scaled(g, o.margin), o)?;
    if !m.stable {
        return Err(refuse(format!(
            "past the stability margin: at {} x these gains the loop is unstable (gain margin below {})",
            o.margin, o.margin
        )));
    }
    Ok((t, m))
}

/// Tunes one loop: the K_p (at the current K_i/K_p) with the shortest rise time that
/// meets the rule and keeps the margin, then the largest K_i/K_p ratio (of
/// `ki_ratios`, above the current one) that still meets the rule and keeps the margin.
pub fn tune_loop(
    table: &mut dyn Table,
    lp: Loop,
    o: &PidOptions,
) -> Result<LoopReport, CalibError> {
    let g0 = gains_of(table, lp);
    let (before, _) = test_gains(table, lp, g0, o)?;
    let ratio0 = if g0.kp > 0.0 { g0.ki / g0.kp } else { 3.0 };
    let kp0 = if g0.kp > 0.0 { g0.kp } else { 1000.0 };
    let mut search = Vec::new();
    let mut best: Option<LoopTest> = None;
    let mut kps: Vec<f64> = o.kp_factors.iter().map(|f| kp0 * f).collect();
    kps.sort_by(|a, b| a.total_cmp(b));
    // shortest rise among the rule-abiding K_p, from the top down (margin checked)
    let mut ok: Vec<LoopTest> = Vec::new();
    for &kp in &kps {
        let g = PidGains {
            kp,
            ki: ratio0 * kp,
            ..g0
        };
        let (t, _) = test_gains(table, lp, g, o)?;
        search.push(t.clone());
        if t.meets_rule {
            ok.push(t);
        } else if !t.stable {
            break;
        }
    }
    ok.sort_by(|a, b| a.figures.rise_time_s.total_cmp(&b.figures.rise_time_s));
    for t in ok {
        let (m, _) = test_gains(table, lp, scaled(t.gains, o.margin), o)?;
        search.push(m.clone());
        if m.stable {
            best = Some(t);
            break;
        }
    }
    let mut best = best.ok_or_else(|| CalibError::Refused {
        setting: lp.name().into(),
        value: format!("kp from {} to {} V/m", kps[0], kps[kps.len() - 1]),
        reason: "no proportional gain meets the 5 % rule with the stability margin".into(),
    })?;
    // integral gain: the largest K_i/K_p above the current one that keeps the rule and
    // the margin (more integral action, lower low-frequency tracking error)
    let kp = best.gains.kp;
    let mut ratios: Vec<f64> = o
        .ki_ratios
        .iter()
        .cloned()
        .filter(|r| *r > ratio0 + 1e-12)
        .collect();
    ratios.sort_by(|a, b| b.total_cmp(a));
    for r in ratios {
        let g = PidGains {
            kp,
            ki: r * kp,
            ..best.gains
        };
        let (t, _) = test_gains(table, lp, g, o)?;
        search.push(t.clone());
        if t.meets_rule {
            let (m, _) = test_gains(table, lp, scaled(g, o.margin), o)?;
            search.push(m.clone());
            if m.stable {
                best = t;
                break;
            }
        }
    }
    let (chosen, resp) = test_gains(table, lp, best.gains, o)?;
    let (margin_test, _) = test_gains(table, lp, scaled(best.gains, o.margin), o)?;
    Ok(LoopReport {
        modal_loop: lp,
        before,
        search,
        chosen,
        margin_test,
        step_response: resp,
        fs_hz: o.fs_hz,
    })
}

/// Tunes both loops (Z first); with `apply` the chosen gains are set.
pub fn tune(table: &mut dyn Table, o: &PidOptions, apply: bool) -> Result<PidReport, CalibError> {
    let saved = table.settings();
    let z = tune_loop(table, Loop::Z, o)?;
    with_gains(table, Loop::Z, z.chosen.gains)?;
    let pitch = tune_loop(table, Loop::Pitch, o)?;
    if apply {
        with_gains(table, Loop::Pitch, pitch.chosen.gains)?;
    } else {
        table.set_settings(&saved)?;
    }
    Ok(PidReport { z, pitch })
}
