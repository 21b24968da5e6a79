//! Valve dynamics matching (paper 3.3): white-noise valve drives 0-300 Hz, the FRFs of
//! the two valves of the pair (spool position over valve command), the valve-loop gain
//! K_vl that best matches them over the band (least squares on the complex FRF), and
//! the valve loop's square-wave check that limits the gain.

use crate::util::{channel, mean, mean_step, play2, square, step_figures, StepFigures};
use crate::{CalibError, Table};
use num_complex::Complex64;
use serde::Serialize;
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::noise::{noise, NoiseSpec};
use twr_core::spectra::WelchConfig;
use twr_core::Signals;

/// Most extrema (swing > 1 %) a passing spool step may show.
pub const MAX_VALVE_LOBES: usize = 2;

/// Settings of the valve FRF measurement.
#[derive(Debug, Clone, Serialize)]
pub struct ValveOptions {
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Band of the white-noise drive, Hz.
    pub band_hz: [f64; 2],
    /// Rms of each valve's drive, V.
    pub rms_v: f64,
    /// Record length, s.
    pub duration_s: f64,
    /// Welch block, samples.
    pub block: usize,
    /// Band of the fit, Hz.
    pub fit_band_hz: [f64; 2],
    /// Seed of the drives.
    pub seed: u64,
    /// Square-wave check: command amplitude, V.
    pub square_amplitude_v: f64,
}

impl Default for ValveOptions {
    fn default() -> Self {
        Self {
            // at the plant rate: the valve test mode then plays the samples as they are
            // (no interpolation between them to bias the FRF)
            fs_hz: 20_000.0,
            band_hz: [0.5, 300.0],
            rms_v: 1.0,
            duration_s: 16.0,
            block: 16384,
            fit_band_hz: [5.0, 300.0],
            seed: 7,
            square_amplitude_v: 1.0,
        }
    }
}

/// The two valve FRFs of a pair.
#[derive(Debug, Clone, Serialize)]
pub struct ValveFrfs {
    /// Frequency lines, Hz (0 to the top of the drive band).
    pub freq_hz: Vec<f64>,
    /// |H| per valve, m/V.
    pub magnitude_m_per_v: [Vec<f64>; 2],
    /// Phase per valve, deg.
    pub phase_deg: [Vec<f64>; 2],
    /// Coherence per valve.
    pub coherence: [Vec<f64>; 2],
    /// Static gain per valve (mean of the FRF over 1-5 Hz), m/V.
    pub static_gain_m_per_v: [f64; 2],
    /// Least-squares ratio rho of the valves' open spool loops L1 = rho L2 (1 when
    /// matched: the loop gain K_vl span of valve 1 over valve 2).
    pub loop_gain_ratio: f64,
    /// Loop-gain mismatch 2 (rho - 1)/(rho + 1), %.
    pub mismatch_pct: f64,
    /// rms over the fit band of |T1 - T2| (normalised FRFs): the residual mismatch.
    pub normalised_difference_rms: f64,
    /// -90 degree frequency per valve, Hz (the standard single-point matching), when
    /// it lies inside the drive band.
    pub f90_hz: [Option<f64>; 2],
}

/// Square-wave check of the valve loops.
#[derive(Debug, Clone, Serialize)]
pub struct ValveSquareCheck {
    /// K_vl checked, A/V.
    pub valve_loop_gain_a_per_v: [f64; 2],
    /// Step figures per valve.
    pub valves: [StepFigures; 2],
    /// Mean normalised step response per valve (first 5 ms), at `fs_hz`.
    pub step_response: [Vec<f64>; 2],
    /// Sample rate of the step responses, Hz.
    pub fs_hz: f64,
    /// True when both valves show at most 5 % overshoot and no oscillation (at most
    /// [`MAX_VALVE_LOBES`] extrema).
    pub passes: bool,
}

/// Result of valve dynamics matching.
#[derive(Debug, Clone, Serialize)]
pub struct ValveReport {
    /// FRFs with the settings found.
    pub before: ValveFrfs,
    /// K_vl before, A/V.
    pub k_vl_before: [f64; 2],
    /// Proposed K_vl (matched loops, the pair's mean K_vl kept), A/V.
    pub k_vl_after: [f64; 2],
    /// Square-wave check of the proposed gains.
    pub square_check: ValveSquareCheck,
    /// FRFs measured again with the proposed gains (when applied).
    pub after: Option<ValveFrfs>,
}

/// Measures both valve FRFs with uncorrelated white-noise drives.
pub fn measure(table: &mut dyn Table, o: &ValveOptions) -> Result<ValveFrfs, CalibError> {
    let n = (o.duration_s * o.fs_hz).round() as usize;
    let spec = NoiseSpec {
        taper_s: 0.05,
        ..NoiseSpec::white(o.band_hz[0], o.band_hz[1], o.rms_v)
    };
    let d1 = noise(n, o.fs_hz, &spec, o.seed, 0);
    let d2 = noise(n, o.fs_hz, &spec, o.seed, 1);
    let r = play2(table.valve_test(), ["u1", "u2"], o.fs_hz, d1, d2)?;
    let mk = |names: [&str; 2]| -> Result<Signals, CalibError> {
        let a = channel(&r, names[0])?.to_vec();
        let b = channel(&r, names[1])?.to_vec();
        Signals::from_channels(o.fs_hz, &names, vec![a, b])
            .map_err(|e| CalibError::Measurement(e.to_string()))
    };
    let u = mk(["u1", "u2"])?;
    let s = mk(["spool1", "spool2"])?;
    let cfg = WelchConfig {
        block: o.block,
        ..WelchConfig::default()
    };
    let frf = estimate_frf(&u, &s, &cfg, Estimator::H1)
        .map_err(|e| CalibError::Measurement(format!("valve FRF: {e}")))?;
    let lines: Vec<usize> = (0..frf.n_lines())
        .filter(|&l| frf.freq[l] <= o.band_hz[1])
        .collect();
    let h: [Vec<Complex64>; 2] = [
        lines.iter().map(|&l| frf.h(0, 0, l)).collect(),
        lines.iter().map(|&l| frf.h(1, 1, l)).collect(),
    ];
    let freq: Vec<f64> = lines.iter().map(|&l| frf.freq[l]).collect();
    let low: Vec<usize> = (0..freq.len())
        .filter(|&i| freq[i] >= 1.0 && freq[i] <= 5.0)
        .collect();
    let g0: [f64; 2] =
        std::array::from_fn(|v| mean(&low.iter().map(|&i| h[v][i].re).collect::<Vec<_>>()));
    let t: [Vec<Complex64>; 2] = std::array::from_fn(|v| h[v].iter().map(|x| x / g0[v]).collect());
    let fit: Vec<usize> = (0..freq.len())
        .filter(|&i| freq[i] >= o.fit_band_hz[0] && freq[i] <= o.fit_band_hz[1])
        .collect();
    let rho = fit_loop_ratio(&t[0], &t[1], &fit);
    let diff = (fit
        .iter()
        .map(|&i| (t[0][i] - t[1][i]).norm_sqr())
        .sum::<f64>()
        / fit.len().max(1) as f64)
        .sqrt();
    let f90: [Option<f64>; 2] = std::array::from_fn(|v| {
        (1..freq.len())
            .find(|&i| t[v][i].arg() <= -std::f64::consts::FRAC_PI_2)
            .map(|i| {
                // interpolate between the lines around -90 deg
                let (a, b) = (t[v][i - 1].arg(), t[v][i].arg());
                let q = (-std::f64::consts::FRAC_PI_2 - a) / (b - a);
                freq[i - 1] + q * (freq[i] - freq[i - 1])
            })
    });
    Ok(ValveFrfs {
        magnitude_m_per_v: std::array::from_fn(|v| h[v].iter().map(|x| x.norm()).collect()),
        phase_deg: std::array::from_fn(|v| h[v].iter().map(|x| x.arg().to_degrees()).collect()),
        coherence: std::array::from_fn(|v| lines.iter().map(|&l| frf.coherence[v][l]).collect()),
        freq_hz: freq,
        static_gain_m_per_v: g0,
        loop_gain_ratio: rho,
        mismatch_pct: 200.0 * (rho - 1.0) / (rho + 1.0),
        normalised_difference_rms: diff,
        f90_hz: f90,
    })
}

/// The real ratio rho minimising sum |T1 - T(rho L2)|^2 over the lines `fit`, with
/// L2 = T2 / (1 - T2) the open loop behind valve 2's closed loop T2 = L2 / (1 + L2):
/// a proportional loop's open loop scales with its gain, so valve 1's loop is rho times
/// valve 2's.
pub fn fit_loop_ratio(t1: &[Complex64], t2: &[Complex64], fit: &[usize]) -> f64 {
    let one = Complex64::new(1.0, 0.0);
    let cost = |lr: f64| -> f64 {
        let r = lr.exp();
        fit.iter()
            .map(|&i| {
                let l2 = t2[i] / (one - t2[i]);
                let m = l2 * r / (one + l2 * r);
                (t1[i] - m).norm_sqr()
            })
            .sum()
    };
    // golden-section search on ln(rho) in [-1, 1]
    let (mut a, mut b) = (-1.0f64, 1.0f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (cost(c), cost(d));
    for _ in 0..80 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = cost(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = cost(d);
        }
    }
    (0.5 * (a + b)).exp()
}

/// Square-wave check of the valve loops with gains `k_vl` (paper 3.3 with the rule of
/// 3.6): each valve's spool step must overshoot at most 5 % and not oscillate. The
/// dither is switched off for the check and the table's settings are restored after.
/// Refused (with the reason) when the valve electronics refuse the gain or the check
/// fails.
pub fn square_check(
    table: &mut dyn Table,
    k_vl: [f64; 2],
    o: &ValveOptions,
) -> Result<ValveSquareCheck, CalibError> {
    let saved = table.settings();
    let mut s = saved;
    s.valve_loop_gain_a_per_v = k_vl;
    s.dither_fraction = 0.0;
    table.set_settings(&s)?;
    let res = square_play(table, k_vl, o);
    table.set_settings(&saved)?;
    let chk = res?;
    if !chk.passes {
        let v = if chk.valves[0].overshoot_pct > 5.0
            || chk.valves[0].oscillation_lobes > MAX_VALVE_LOBES
        {
            0
        } else {
            1
        };
        return Err(CalibError::Refused {
            setting: format!("valve_loop_gain_a_per_v[{v}]"),
            value: k_vl[v].to_string(),
            reason: format!(
                "valve {} fails the square-wave check: {:.1} % overshoot, {} lobes (at most 5 % and no oscillation)",
                v + 1,
                chk.valves[v].overshoot_pct,
                chk.valves[v].oscillation_lobes
            ),
        });
    }
    Ok(chk)
}

fn square_play(
    table: &mut dyn Table,
    k_vl: [f64; 2],
    o: &ValveOptions,
) -> Result<ValveSquareCheck, CalibError> {
    let fs = 20_000.0;
    let half = 400; // 20 ms per level
    let nhalf = 7;
    let a = o.square_amplitude_v;
    let d = square(a, half, nhalf);
    let r = play2(table.valve_test(), ["u1", "u2"], fs, d.clone(), d)?;
    let mut figs = Vec::new();
    let mut resp = Vec::new();
    for v in 0..2 {
        let sp = channel(&r, ["spool1", "spool2"][v])?;
        // static gain from the settled ends of the levels
        // level 1 is +a, level 2 is -a
        let hi = mean(&sp[2 * half - half / 4..2 * half]);
        let lo = mean(&sp[3 * half - half / 4..3 * half]);
        let g = (hi - lo) / (2.0 * a);
        if !(g.is_finite() && g > 0.0) {
            return Err(CalibError::Measurement(format!(
                "valve {} does not settle in the square-wave check",
                v + 1
            )));
        }
        let y: Vec<f64> = sp.iter().map(|x| x / g).collect();
        let st = mean_step(&y, a, half, nhalf);
        figs.push(step_figures(&st, fs, 0.01));
        resp.push(st[..100].to_vec());
    }
    // the pilot stage gives the spool step one shallow dip before it settles (a peak and
    // a trough); a third extremum is an oscillation
    let passes = figs
        .iter()
        .all(|f| f.overshoot_pct <= 5.0 && f.oscillation_lobes <= MAX_VALVE_LOBES);
    Ok(ValveSquareCheck {
        valve_loop_gain_a_per_v: k_vl,
        valves: [figs[0], figs[1]],
        step_response: [resp[0].clone(), resp[1].clone()],
        fs_hz: fs,
        passes,
    })
}

/// Valve dynamics matching: measures both FRFs, proposes K_vl that match the loops
/// (the pair's mean K_vl kept), checks them with square waves (refused if they fail)
/// and, when `apply`, sets them and measures again.
pub fn match_dynamics(
    table: &mut dyn Table,
    o: &ValveOptions,
    apply: bool,
) -> Result<ValveReport, CalibError> {
    let before = measure(table, o)?;
    let s = table.settings();
    let k = s.valve_loop_gain_a_per_v;
    let rho = before.loop_gain_ratio;
    // K1' = K1 x, K2' = K2 rho x with K1' + K2' = K1 + K2
    let x = (k[0] + k[1]) / (k[0] + k[1] * rho);
    let new = [k[0] * x, k[1] * rho * x];
    let square_check = square_check(table, new, o)?;
    let mut after = None;
    if apply {
        let mut s2 = table.settings();
        s2.valve_loop_gain_a_per_v = new;
        table.set_settings(&s2)?;
        after = Some(measure(table, o)?);
    }
    Ok(ValveReport {
        before,
        k_vl_before: k,
        k_vl_after: new,
        square_check,
        after,
    })
}
