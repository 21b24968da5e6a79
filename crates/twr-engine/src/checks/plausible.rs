//! Is a response the rig's answer to the drive it is given for? The session knows the
//! identified FRF `H` (`frf.json`) and the drive: the response it predicts is
//! `y_hat = H x` (`x`: the controlled drive DOFs), and a genuine response correlates
//! with it, while a response to another drive, one shifted or reversed in time, one
//! whose channels are swapped, or one of another rig does not.
//!
//! The statistic is the correlation coefficient of `y_hat` and `y` band-limited to the
//! SI band, from Welch spectra of the same blocks as the identification:
//!
//! ```text
//! rho = sum_k Re S_yhat_y(k) / sqrt(sum_k S_yhat_yhat(k) * sum_k S_yy(k))
//! S_yhat_y(k)    = sum_i conj(H_ci(k)) S_x_i y_c(k)
//! S_yhat_yhat(k) = sum_ij conj(H_ci(k)) H_cj(k) S_x_i x_j(k)
//! ```
//!
//! over the lines `k` inside `si.band`. It is the correlation of the two band-passed
//! time signals (Parseval), insensitive to a gain error of the FRF (a nonlinear rig
//! played at another level than the SI), sensitive to the sign (swapped channels of a
//! pair give about -1 on the pitch side) and to time (a shift beyond a block leaves no
//! cross spectrum; a shorter one turns the phase of every line).
//!
//! The correlation is computed per observed rig channel when the corrected DOFs
//! determine them (`t` restricted to them has full column rank: the pair, cube6, an
//! identity space), else per corrected DOF.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::Serialize;
use twr_core::frf::Frf;
use twr_core::spectra::{cross_spectra_with, SyyMode};
use twr_core::Signals;

use crate::checks::{Rejected, Rejection};
use crate::control::ControlSpace;
use crate::engine::Engine;
use crate::error::{config, EngineError};
use crate::ident::SiConfig;

/// The smallest correlation (in band, between the response and the FRF's prediction
/// for its drive) a response must reach on every channel to be taken as the rig's
/// answer to that drive.
///
/// Measured (`tests/plausible.rs`, printed with `--nocapture`; a road target on Z and
/// an independent one half as large on P, modal, 2 updates): genuine responses give
/// 0.9998 on presets B and F (linear) and 0.9995 on preset F with `lab` physics and
/// noise (orifice flow, saturation, 450 kg, played at another level than the SI).
/// Wrong files give at most 0.61: swapped channels 0.61 (it is the correlation of a1
/// with a2, so it rises as the two actuators move alike), a response shifted by 50 ms
/// 0.57, by 0.25 s -0.33, reversed in time -0.09. `rho^2` is the fraction of the
/// response's in-band power the prediction explains: an FRF of coherence 0.9 at every
/// line (the level below which the SI warns) would still give about 0.95, so 0.85
/// leaves a genuine response of a noisier rig than the virtual one a margin of 0.1 and
/// refuses every wrong file above with a margin of 0.24. Not distinguishable by it
/// (nor by any check on the FRF): a shift of a few ms (5 ms: 0.98; 20 ms: 0.83, just
/// refused), a response of another position-controlled table (preset C for F:
/// 0.9994), the previous update's response once the iteration has converged (0.999).
pub const MIN_PREDICTED_CORRELATION: f64 = 0.85;

/// One channel's correlation with the predicted response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelCorrelation {
    /// The rig channel (or corrected DOF, when the DOFs do not determine the channels).
    pub channel: String,
    /// Whether `channel` names a DOF rather than a rig channel.
    pub dof: bool,
    /// Band-limited correlation coefficient, in [-1, 1].
    pub correlation: f64,
    /// The response's in-band amplitude relative to the prediction's: the least-squares
    /// gain of the prediction onto the response (`Re sum S_yhat_y / sum S_yhat_yhat`,
    /// blind to noise that does not correlate with the prediction). About 1 for a
    /// genuine response; a unit slip makes it 1000 (mm recorded as m), 25.4 or 9.81.
    pub gain: f64,
    /// Predicted in-band rms relative to the largest of the compared channels of the
    /// same unit (1 for that one).
    pub level: f64,
    /// Whether the channel is judged: its predicted level is at least
    /// [`MIN_JUDGED_LEVEL`] (a channel the drive hardly moves, e.g. a cross axis, holds
    /// mostly noise and crosstalk, whose correlation means nothing).
    pub judged: bool,
}

/// Channels whose predicted in-band rms is below this fraction of the largest of their
/// unit are not judged (see [`ChannelCorrelation::judged`]). Measured on cube6 with a
/// vertical target (`tests/cube6.rs`): the horizontal actuators' channels are predicted
/// at 0.02-0.03 % of the vertical ones and correlate -0.66 to -0.31 even for a genuine
/// response, while the vertical ones give 0.9999. A swap that moves a large channel's
/// signal elsewhere is still seen on the large channel.
pub const MIN_JUDGED_LEVEL: f64 = 0.1;

/// How the prediction maps to what is compared: per rig channel (`H_ch = pinv(T_out) H`)
/// or per corrected DOF (`H`).
struct Compared {
    names: Vec<String>,
    dof: bool,
    /// The measured signals compared (rig channels or DOFs).
    y: Signals,
    /// `n_compared x n_out` map applied to `H` (identity for DOFs).
    map: DMatrix<f64>,
}

fn compared(engine: &Engine, frf: &Frf, response: &Signals) -> Result<Compared, EngineError> {
    let sp = engine.space();
    let rows: Vec<usize> = frf
        .outputs
        .iter()
        .map(|o| {
            sp.dofs.iter().position(|d| d == o).ok_or_else(|| {
                config(
                    "frf.json",
                    format!("frf.json output '{o}' is not a DOF of the space"),
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let t = sp.t_matrix();
    let t_out = DMatrix::from_fn(rows.len(), sp.observed.len(), |i, j| t[(rows[i], j)]);
    let full_rank = t_out.clone().svd(false, false).rank(1e-9) == sp.observed.len();
    if full_rank {
        let pinv = t_out
            .pseudo_inverse(1e-12)
            .map_err(|e| EngineError::numerics("t pseudo-inverse", e))?;
        let names: Vec<&str> = sp.observed.iter().map(String::as_str).collect();
        Ok(Compared {
            names: sp.observed.clone(),
            dof: false,
            y: response.select(&names)?,
            map: pinv,
        })
    } else {
        let names: Vec<&str> = frf.outputs.iter().map(String::as_str).collect();
        Ok(Compared {
            names: frf.outputs.clone(),
            dof: true,
            y: sp.to_dofs(response)?.select(&names)?,
            map: DMatrix::identity(rows.len(), rows.len()),
        })
    }
}

/// Per compared channel, the band-limited correlation of `response` with the response
/// `frf` predicts for `drive` (rig drive channels, SI, engine names; `response` in
/// engine names, SI). The lines are those of the SI's Welch blocks inside `si.band`.
pub fn predicted_correlation(
    engine: &Engine,
    frf: &Frf,
    drive: &Signals,
    response: &Signals,
) -> Result<Vec<ChannelCorrelation>, EngineError> {
    let si = &engine.config().si;
    let x = engine.controlled_drive_dofs(drive)?;
    if x.names() != frf.inputs.as_slice() {
        return Err(config(
            "frf.json",
            format!(
                "frf.json inputs {:?} are not the controlled drive DOFs {:?}",
                frf.inputs,
                x.names()
            ),
        ));
    }
    let c = compared(engine, frf, response)?;
    let xs: Vec<&[f64]> = x.data().iter().map(Vec::as_slice).collect();
    let ys: Vec<&[f64]> = c.y.data().iter().map(Vec::as_slice).collect();
    let cs = cross_spectra_with(&xs, &ys, x.fs(), &si.welch(), SyyMode::Diagonal)
        .map_err(|e| EngineError::numerics("response check spectra", e))?;
    if cs.n_lines() != frf.n_lines() {
        return Err(config(
            "frf.json",
            format!(
                "frf.json has {} lines, the SI blocks give {}",
                frf.n_lines(),
                cs.n_lines()
            ),
        ));
    }
    let (lo, hi) = si.band;
    let lines: Vec<usize> = (0..cs.n_lines())
        .filter(|&l| cs.freq[l] >= lo && cs.freq[l] <= hi)
        .collect();
    let n_in = frf.n_in();
    let mut sums = Vec::with_capacity(c.names.len());
    for (ci, name) in c.names.iter().enumerate() {
        let (mut cross, mut p_hat, mut p_y) = (0.0, 0.0, 0.0);
        for &l in &lines {
            // The row of H mapped to this channel, at line l.
            let h: Vec<Complex64> = (0..n_in)
                .map(|i| {
                    (0..frf.n_out())
                        .map(|o| frf.h(o, i, l) * c.map[(ci, o)])
                        .sum()
                })
                .collect();
            for i in 0..n_in {
                cross += (h[i].conj() * cs.sxy_at(i, ci, l)).re;
                for j in 0..n_in {
                    p_hat += (h[i].conj() * h[j] * cs.sxx_at(i, j, l)).re;
                }
            }
            p_y += cs.syy_at(ci, ci, l).re;
        }
        sums.push((name, cross, p_hat, p_y));
    }
    // The largest predicted power per unit.
    let units = c.y.units();
    let max_of = |u: &str| {
        sums.iter()
            .zip(units)
            .filter(|(_, v)| v.as_str() == u)
            .fold(0.0f64, |m, ((_, _, p, _), _)| m.max(*p))
    };
    Ok(sums
        .iter()
        .zip(units)
        .map(|(&(name, cross, p_hat, p_y), u)| {
            let den = (p_hat * p_y).sqrt();
            let max = max_of(u);
            let level = if max > 0.0 { (p_hat / max).sqrt() } else { 0.0 };
            ChannelCorrelation {
                channel: name.clone(),
                dof: c.dof,
                correlation: if den > 0.0 && den.is_finite() {
                    cross / den
                } else {
                    0.0
                },
                gain: if p_hat > 0.0 { cross / p_hat } else { 0.0 },
                level,
                judged: level >= MIN_JUDGED_LEVEL,
            }
        })
        .collect())
}

/// The largest factor a judged channel's [`ChannelCorrelation::gain`] may be off 1, in
/// either direction, for the response to be taken as the rig's answer to its drive.
///
/// Measured (`tests/plausible.rs`): genuine responses give 0.999-1.001 on presets B
/// and F and 1.001-1.002 with `lab` physics; identified by the paper's plain SI at the
/// target's rms (which overdrives the lab hydraulics on a road target) 1.00-1.05. A unit
/// slip is a factor of 9.81 (g and m/s^2) or more (10 cm/mm, 25.4 in/mm, 57.3 deg/rad,
/// 1000 mm/m or N/kN). Three keeps a margin of about 3 on both sides; and a rig whose
/// real gain is 3x the identified one could not be iterated anyway (the update's loop
/// gain `C2 H/H_est` must stay under 2).
pub const MAX_GAIN_FACTOR: f64 = 3.0;

/// Rejects a response (the answer to the drive file `drive_file`) when a channel's
/// correlation with the predicted response is below [`MIN_PREDICTED_CORRELATION`], or
/// its amplitude is off the prediction's by more than [`MAX_GAIN_FACTOR`], naming the
/// channel and the value.
pub fn judge_prediction(
    drive_file: &str,
    correlations: &[ChannelCorrelation],
) -> Result<(), Rejection> {
    let worst = correlations
        .iter()
        .filter(|c| c.judged)
        .min_by(|a, b| a.correlation.total_cmp(&b.correlation));
    match worst {
        Some(w) if w.correlation < MIN_PREDICTED_CORRELATION => Err(Rejection::new(
            Rejected::NotTheRigsAnswer,
            format!(
                "{} '{}' correlates {:.3} with the response the identified FRF predicts for the drive {drive_file} (a genuine response gives at least {MIN_PREDICTED_CORRELATION}): it is not the rig's response to that drive (another drive's, shifted in time, channels swapped or mapped wrong, another rig?); record the response to {drive_file}, or check [files].response_channels",
                if w.dof { "DOF" } else { "channel" },
                w.channel,
                w.correlation
            ),
        )),
        _ => judge_scale(drive_file, correlations),
    }
}

/// The amplitude half of [`judge_prediction`]: the judged channel whose gain is
/// furthest from 1, rejected beyond [`MAX_GAIN_FACTOR`].
fn judge_scale(drive_file: &str, correlations: &[ChannelCorrelation]) -> Result<(), Rejection> {
    let off = |c: &ChannelCorrelation| c.gain.abs().ln().abs();
    let worst = correlations
        .iter()
        .filter(|c| c.judged)
        .max_by(|a, b| off(a).total_cmp(&off(b)));
    match worst {
        Some(w) if !(w.gain >= 1.0 / MAX_GAIN_FACTOR && w.gain <= MAX_GAIN_FACTOR) => {
            Err(Rejection::new(
                Rejected::OffScale,
                format!(
                    "{} '{}' is {:.4}x the response the identified FRF predicts for the drive {drive_file} (a genuine response is within {:.3}-{MAX_GAIN_FACTOR}x; it correlates {:.3}, so it has the right shape at the wrong scale): check the channel's unit in the file's header (mm recorded as m, g as m/s^2?) and its calibration",
                    if w.dof { "DOF" } else { "channel" },
                    w.channel,
                    w.gain,
                    1.0 / MAX_GAIN_FACTOR,
                    w.correlation
                ),
            ))
        }
        _ => Ok(()),
    }
}

/// The largest factor by which a DOF's identified gain onto itself (drive DOF and
/// response DOF of the same name, the response in the drive's unit or its velocity or
/// acceleration, see [`low_frequency_scales`]) may differ from 1 at the lowest lines of
/// the SI band before the identification response is refused as mis-scaled.
///
/// 5 lies between the largest genuine gain measured (1.07; an LVDT 20 % off gives 1.2)
/// and the smallest common unit slip it must catch, an accelerometer in g read as
/// m/s^2 (9.81); cm and inch (2.54) lie below it and are left to the calibration.
///
/// A position-controlled table tracks its drive below its resonances. Measured with
/// `twr session` on the virtual rigs: 1.02-1.03 at 0.5-2.5 Hz (the default band's
/// lowest five lines) on presets B-F and on every cube6 preset, each of its six DOFs;
/// on presets B-F with `lab` physics, noise and the road target, Z 1.03 and P 1.07 at
/// 1-3 Hz (the 0.5 Hz line's coherence is below `si.coherence_warn`).
/// `tests/plausible.rs` asserts B, F and F `lab` within 0.1 of 1. An LVDT calibration
/// error moves the gain by that error (20 %: 1.2, accepted). Only the first identification pass is judged: a second pass (the
/// paper's refinement, shaped like the targets) may leave the band's low end without
/// a coherent response. A response written in other units than its header says
/// gives the ratio of the units: mm as m 1000, cm 100, inch 39.4 (and their inverses).
/// The SI response sets the scale every later check compares with, so a slip there is
/// invisible afterwards: the iteration would converge on the mis-scaled channel and
/// the table would move the target divided by the slip.
pub const MAX_SI_SCALE_FACTOR: f64 = 5.0;

/// How many of the SI band's lowest lines the scale is taken over (their median).
const SCALE_LINES: usize = 5;

/// A DOF's identified gain onto itself at the low end of the SI band.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DofScale {
    /// The DOF (a drive DOF and a response DOF of this name).
    pub dof: String,
    /// Median over the lowest coherent lines of the band of `|H_dd| / (2 pi f)^derivative`.
    pub gain: f64,
    /// How many times the response DOF is differentiated from its drive: 0 for the same
    /// unit, 1 for a velocity (`m/s` of a drive in `m`), 2 for an acceleration
    /// (`m/s^2`), whose gain onto a tracked drive is `(2 pi f)^2`.
    pub derivative: u32,
    /// The lowest of those lines, Hz.
    pub from_hz: f64,
    /// The highest of them, Hz.
    pub to_hz: f64,
}

/// Per DOF driven and observed under one name, in the same unit or in its first or
/// second time derivative (a displacement drive observed by accelerometers), the median
/// of `|H_dd| / (2 pi f)^derivative` of `frf` over the lowest [`SCALE_LINES`] lines of
/// the SI band (above 0 Hz) where the DOF's multiple coherence reaches
/// `si.coherence_warn`: lines the SI drive left without a coherent response (a shaped
/// drive's floor on a noisy rig) say nothing of the scale. A DOF without such a line,
/// or observed in another unit, is not judged.
pub fn low_frequency_scales(engine: &Engine, frf: &Frf) -> Vec<DofScale> {
    scales_of(engine.space(), &engine.config().si, frf)
}

/// How many times `observed` differentiates `driven` in time (`m` -> `m/s^2`: 2).
fn derivative_order(observed: &str, driven: &str) -> Option<u32> {
    if observed == driven {
        Some(0)
    } else if observed == format!("{driven}/s") {
        Some(1)
    } else if observed == format!("{driven}/s^2") {
        Some(2)
    } else {
        None
    }
}

/// [`low_frequency_scales`] of a control space and SI settings.
fn scales_of(space: &ControlSpace, si: &SiConfig, frf: &Frf) -> Vec<DofScale> {
    let mut out = Vec::new();
    for (o, dof) in frf.outputs.iter().enumerate() {
        let Some(i) = frf.inputs.iter().position(|x| x == dof) else {
            continue;
        };
        let (Some(rd), Some(dd)) = (space.dof_index(dof), space.drive_dof_index(dof)) else {
            continue;
        };
        let Some(derivative) = derivative_order(&space.units[rd], space.drive_dof_unit(dd)) else {
            continue; // e.g. a force observed, a displacement driven
        };
        let lines: Vec<usize> = (0..frf.freq.len())
            .filter(|&k| {
                let f = frf.freq[k];
                f > 0.0
                    && f >= si.band.0
                    && f <= si.band.1
                    && frf.coherence[o][k] >= si.coherence_warn
            })
            .take(SCALE_LINES)
            .collect();
        let (Some(&first), Some(&last)) = (lines.first(), lines.last()) else {
            continue;
        };
        let mut g: Vec<f64> = lines
            .iter()
            .map(|&k| {
                let w = 2.0 * std::f64::consts::PI * frf.freq[k];
                frf.h(o, i, k).norm() / w.powi(derivative as i32)
            })
            .collect();
        g.sort_by(f64::total_cmp);
        out.push(DofScale {
            dof: dof.clone(),
            gain: g[g.len() / 2],
            derivative,
            from_hz: frf.freq[first],
            to_hz: frf.freq[last],
        });
    }
    out
}

/// Rejects an identification response whose DOF gains onto themselves at the low end
/// of the band are off 1 by more than [`MAX_SI_SCALE_FACTOR`] (the furthest named).
pub fn judge_si_scale(scales: &[DofScale]) -> Result<(), Rejection> {
    // A non-finite gain is as far off as any (NaN last in total order: made +inf).
    let off = |s: &DofScale| {
        let x = s.gain.ln().abs();
        if x.is_nan() {
            f64::INFINITY
        } else {
            x
        }
    };
    let worst = scales.iter().max_by(|a, b| off(a).total_cmp(&off(b)));
    match worst {
        Some(w) if !(w.gain * MAX_SI_SCALE_FACTOR >= 1.0 && w.gain <= MAX_SI_SCALE_FACTOR) => {
            Err(Rejection::new(
                Rejected::SiScale,
                format!(
                    "the FRF identified from it moves DOF {} {:.4}x its drive{} at {:.2}-{:.2} Hz (its lowest coherent lines), where a position-controlled rig tracks its drive (about 1; refused beyond {MAX_SI_SCALE_FACTOR}x either way): a response written in other units than its header says (mm as m gives 1000, cm 100, inch 39.4, g as m/s^2 0.102)? Check the units of the recorder's channels; if this rig's {} does not follow its drive there, pass --accept-si-scale",
                    w.dof, w.gain, derivative_note(w.derivative), w.from_hz, w.to_hz, w.dof
                ),
            ))
        }
        _ => Ok(()),
    }
}

/// How a [`DofScale`]'s gain was normalised, for messages ("" for the same unit).
pub fn derivative_note(derivative: u32) -> &'static str {
    match derivative {
        0 => "",
        1 => " (its velocity divided by 2 pi f)",
        _ => " (its acceleration divided by (2 pi f)^2)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-DOF FRF `h(f)` over 0..=20 Hz in 0.5 Hz lines, coherence 1.
    fn frf(h: impl Fn(f64) -> Complex64) -> Frf {
        let freq: Vec<f64> = (0..=40).map(|k| 0.5 * k as f64).collect();
        let blocks = freq
            .iter()
            .map(|&f| DMatrix::from_element(1, 1, h(f)))
            .collect();
        Frf::from_parts(freq, vec!["Z".into()], vec!["Z".into()], blocks)
    }

    fn scales(unit: &str, h: impl Fn(f64) -> Complex64) -> Vec<DofScale> {
        let space = ControlSpace::identity_mn(&["Z"], &["m"], &["Z"], &[unit]);
        scales_of(&space, &SiConfig::default(), &frf(h))
    }

    #[test]
    fn an_acceleration_of_a_tracked_drive_is_judged_divided_by_omega_squared() {
        let w = |f: f64| 2.0 * std::f64::consts::PI * f;
        // Displacement: H = 1; acceleration of the same motion: H = -(2 pi f)^2.
        let d = scales("m", |_| Complex64::new(1.0, 0.0));
        let a = scales("m/s^2", |f| Complex64::new(-w(f) * w(f), 0.0));
        let v = scales("m/s", |f| Complex64::new(0.0, w(f)));
        for (s, k) in [(&d, 0), (&a, 2), (&v, 1)] {
            assert_eq!(s.len(), 1);
            assert_eq!(s[0].derivative, k);
            assert!((s[0].gain - 1.0).abs() < 1e-12, "{s:?}");
            assert_eq!((s[0].from_hz, s[0].to_hz), (0.5, 2.5));
        }
        // Accelerometers in g read as m/s^2 (1/9.81) and in mm/s^2 (1000x) are refused;
        // one 20 % off its calibration is not.
        let g = scales("m/s^2", |f| Complex64::new(-w(f) * w(f) / 9.80665, 0.0));
        let e = judge_si_scale(&g).unwrap_err();
        assert_eq!(e.kind, Rejected::SiScale);
        assert!(e.reason.contains("moves DOF Z 0.1020x its drive"), "{e}");
        let cal = scales("m/s^2", |f| Complex64::new(-w(f) * w(f) * 1.2, 0.0));
        assert!(judge_si_scale(&cal).is_ok());
        let mm = scales("m/s^2", |f| Complex64::new(-w(f) * w(f) * 1e3, 0.0));
        let e = judge_si_scale(&mm).unwrap_err().reason;
        assert!(
            e.contains("moves DOF Z 1000.0000x its drive (its acceleration divided by (2 pi f)^2) at 0.50-2.50 Hz"),
            "{e}"
        );
        // A force observed for a displacement drive is not judged.
        assert!(scales("N", |_| Complex64::new(1.0, 0.0)).is_empty());
    }
}
