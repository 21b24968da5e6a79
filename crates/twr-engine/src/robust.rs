//! Robust iteration for rigs with real hydraulics (issue 10): mechanisms that keep TWR
//! converging when the FRF depends on the excitation (orifice flow, rated-flow
//! saturation, a heavy payload) and the response carries noise.
//!
//! Each mechanism is data in [`RobustConfig`] and can be switched on alone:
//! - [`LevelTrueSi`]: identification at the target's level and spectral shape. The
//!   paper's SI drive is white noise at the target rms over 0.5-100 Hz on every DOF, so
//!   a road target (displacement falling as 1/f) is identified at table velocities many
//!   times the road's, where orifice flow and the rated-flow limit lower the apparent
//!   gain; a zero-target DOF is driven as hard as the translation. The estimate is then
//!   too small where the iteration runs, `C2 H_true / H_est` exceeds 2 on some lines and
//!   those lines grow every update. Here each DOF with a target is driven by noise
//!   shaped like its target (with a floor, so every line of the band stays
//!   identifiable) at the target's rms, and a zero-target DOF by white noise at a small
//!   fraction of the largest target rms.
//! - [`LineGain`]: per-line update gains from the noise floor. The SI drive's second
//!   half repeats its first, so the difference of the two response halves is the
//!   non-repeatable part `N_o(f)` alone: what no drive can correct. (The non-coherent
//!   power `S_yy (1 - gamma^2)` of a random SI is no substitute: on this rig it is
//!   dominated by nonlinear distortion, which repeats for a fixed drive and which the
//!   iteration does correct.) With the error's own PSD `E_o(f)` at an update, the gain
//!   `g = 1 - kappa N / E` (clipped to `[0, 1]`) is the Wiener gain that minimises the
//!   expected error after the update (`(1 - g)^2 R + g^2 N` with `R = E - N`), so lines
//!   whose error is only noise are left alone instead of being filled with last play's
//!   noise.
//!   With [`LineGain::track`] (the default) the error a gain acts on is not the last
//!   play's alone but a per-line Kalman estimate of the repeatable residual: the
//!   previous estimate, less the model's prediction of what the update changed, is
//!   combined with the new measurement in proportion to their variances. On a line the
//!   update left alone (gain 0) successive plays are repeated measurements of one
//!   residual, so the estimate's variance falls towards `N / n` (less where the
//!   changes of neighbouring lines leak in) and a residual below the noise is corrected
//!   once it is significant, where the plain gain would freeze it for good (with
//!   `kappa = 2`, a residual of up to the noise's power: an error of up to 1.41 times
//!   the floor in rms).
//!   There is no process noise: a residual that drifts between plays by less than
//!   [`LineGain::reset`] times the expected innovation on a line is averaged in.
//! - [`Backoff`]: an update whose combined error is worse than the best one's is not
//!   accepted: the next drive goes back to the best drive plus `factor` times the step
//!   that failed, and later updates use the gain scaled by `factor` (recovering by
//!   `1/sqrt(factor)` per improving update).
//!
//! Everything the engine learns is persisted: the noise floor in the SI report
//! (`si/report.json`), the gain scale, the retreats and the tracked residual's
//! variance in the engine's progress (`state.json`), the tracked residual itself beside
//! it (`tracked.csv`), the per-line trust in each update's record. A resumed session therefore equals
//! an uninterrupted one bit for bit.

use serde::{Deserialize, Serialize};
use twr_core::fftfilt::apply_gain;
use twr_core::frf::Frf;
use twr_core::spectra::{psd, WelchConfig};
use twr_core::Signals;

use crate::error::{config, EngineError};
use crate::ident::{NoiseFloor, SiConfig};
use crate::record::{LineTrust, UpdateRecord};

/// Identification at the target's level and spectral shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LevelTrueSi {
    /// rms of the white noise on a zero-target DOF, relative to the largest target rms
    /// of the space (dimensionless, `(0, 1]`): small, so the DOF's FRF column stays
    /// identifiable without driving the hydraulics far from where the iteration runs.
    pub zero_target_level: f64,
    /// Floor of the shaped drive's PSD relative to its largest line, dB (`< 0`): lines
    /// where the target has nothing are still excited this much, so the inverse is not
    /// built from noise there.
    pub floor_db: f64,
    /// A second SI pass when a controlled drive DOF has no response DOF of its name
    /// (remote parameters: a table position driven for a spindle acceleration). The
    /// first pass cannot know such a DOF's level, so its noise may sit far below the
    /// drive the iteration plays (the noisy `mdof` cube case: the first pass moved the
    /// spindle at 1/60 of the target's rms, the rig's noise left a coherence of 0.15
    /// and the second update ran into the stroke limit). The second pass plays the
    /// first pass's drive again with its remote DOFs and the DOFs without a target of
    /// their own raised by one factor, the one that brings the remote DOFs' rms (taken
    /// together) to the first model's drive `H^-1 target`; no pass below a factor of 2.
    /// One factor keeps the first pass's balance between the inputs: on the noise-free
    /// quarter car, noise shaped per DOF like the first drive left the small rotation
    /// inputs 10-100 times under the translations, whose damper distortion then
    /// swamped the FRF's rotation columns (the first drive's spindle z error 81-93 %
    /// instead of 20 %). The iteration uses the second pass's FRF and noise floor.
    /// With `si.refine` the paper's refinement is the second pass instead.
    pub first_drive_pass: bool,
}

impl Default for LevelTrueSi {
    fn default() -> Self {
        Self {
            zero_target_level: 0.1,
            floor_db: -30.0,
            first_drive_pass: true,
        }
    }
}

/// Per-line update gains from the noise floor (Wiener gain).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LineGain {
    /// Weight of the noise floor in `g = 1 - kappa N / E` (dimensionless, `> 0`): 1 is
    /// the Wiener gain for exact spectra; the default 2 allows for the scatter of the
    /// estimated `N` and `E` (15 and about 60 Welch averages), which with 1 still passes
    /// some noise where `E` is near `N` (measured on B: pitch 0.224 % with 1, 0.215 %
    /// with 2, the PID alone 0.215 %).
    pub kappa: f64,
    /// Track each line's repeatable residual across updates (a per-line Kalman filter)
    /// instead of taking each play's error as it comes. On a line the update leaves
    /// alone, successive errors are repeated measurements of one residual plus
    /// independent noise, so their running combination separates a residual smaller
    /// than the noise from it, and the line is corrected once that is significant.
    pub track: bool,
    /// Relative uncertainty of the model's prediction of an update's effect
    /// (dimensionless, `[0, 1]`): the tracked residual's variance grows by its square
    /// times the predicted change's PSD, so a line the update moves is re-measured
    /// rather than averaged. The default 1 lets the model be wrong by its own size: on
    /// the 2-DOF lab study 0.25 gave the same sine errors and 0.1-0.8 % higher road Z
    /// errors; the cube study was the same with either.
    pub model_error: f64,
    /// A line whose measured error departs from the prediction by more than this
    /// factor on the expected innovation power is re-measured from scratch
    /// (dimensionless, `> 1`): the rig did not do what the model predicted there.
    pub reset: f64,
}

impl Default for LineGain {
    fn default() -> Self {
        Self {
            kappa: 2.0,
            track: true,
            model_error: 1.0,
            reset: 4.0,
        }
    }
}

/// Backing the gain off when the error grows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Backoff {
    /// Fraction of a failed step that is retried, and factor on the gain after a failure
    /// (dimensionless, `(0, 1)`).
    pub factor: f64,
    /// An update counts as failed when its combined error exceeds the best one's by more
    /// than this fraction (dimensionless, `>= 0`).
    pub tolerance: f64,
    /// The gain scale never drops below this (dimensionless, `(0, 1]`).
    pub min_scale: f64,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            factor: 0.5,
            tolerance: 0.05,
            min_scale: 0.125,
        }
    }
}

/// The robust mechanisms of an engine; all `None` is the paper's plain algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RobustConfig {
    /// Identification at the target's level and shape (`None`: the plain SI).
    pub si: Option<LevelTrueSi>,
    /// Per-line update gains (`None`: every line at the full gain).
    pub line_gain: Option<LineGain>,
    /// Back-off on a worse error (`None`: every update accepted).
    pub backoff: Option<Backoff>,
}

/// The named robust variants, in the order the study runs them.
pub const VARIANTS: [&str; 6] = ["plain", "si", "gain", "backoff", "untracked", "robust"];

impl RobustConfig {
    /// The paper's algorithm: no robust mechanism.
    pub fn plain() -> Self {
        Self::default()
    }

    /// Every mechanism at its default: twr's robust iteration.
    pub fn robust() -> Self {
        Self {
            si: Some(LevelTrueSi::default()),
            line_gain: Some(LineGain::default()),
            backoff: Some(Backoff::default()),
        }
    }

    /// A named variant: `plain`, `si` (level-true SI only), `gain` (per-line gains
    /// only, tracked), `backoff` (back-off only), `untracked` (all three, the per-line
    /// gains on each play's error as it comes: the ablation of [`LineGain::track`]) or
    /// `robust` (all three).
    pub fn variant(name: &str) -> Result<Self, EngineError> {
        let all = Self::robust();
        Ok(match name {
            "plain" => Self::plain(),
            "si" => Self {
                si: all.si,
                ..Self::plain()
            },
            "gain" => Self {
                line_gain: all.line_gain,
                ..Self::plain()
            },
            "backoff" => Self {
                backoff: all.backoff,
                ..Self::plain()
            },
            "robust" => all,
            "untracked" => Self {
                line_gain: all.line_gain.map(|g| LineGain { track: false, ..g }),
                ..all
            },
            other => {
                return Err(config(
                    "robust",
                    format!(
                        "unknown robust variant '{other}' (allowed: {})",
                        VARIANTS.join(", ")
                    ),
                ))
            }
        })
    }

    /// The variant's name if it is one of [`VARIANTS`], else `custom`.
    pub fn name(&self) -> &'static str {
        VARIANTS
            .into_iter()
            .find(|v| Self::variant(v).is_ok_and(|c| c == *self))
            .unwrap_or("custom")
    }

    /// The variant's name with the mechanisms that are on, for people:
    /// `robust (level-true SI, per-line gains (tracked), back-off)`, `plain (the paper's algorithm)`.
    pub fn describe(&self) -> String {
        if self.is_plain() {
            return "plain (the paper's algorithm)".into();
        }
        let on: Vec<&str> = [
            (self.si.is_some(), "level-true SI"),
            (
                self.line_gain.is_some_and(|g| g.track),
                "per-line gains (tracked)",
            ),
            (self.line_gain.is_some_and(|g| !g.track), "per-line gains"),
            (self.backoff.is_some(), "back-off"),
        ]
        .into_iter()
        .filter_map(|(b, n)| b.then_some(n))
        .collect();
        format!("{} ({})", self.name(), on.join(", "))
    }

    /// Whether no mechanism is on.
    pub fn is_plain(&self) -> bool {
        *self == Self::plain()
    }

    /// Checks the values (`robust.*` keys).
    pub fn validate(&self, si: &SiConfig) -> Result<(), EngineError> {
        let bad = |key: &str, v: f64, allowed: &str| {
            Err(config(
                format!("robust.{key}"),
                format!("robust.{key} = {v} is not allowed ({allowed})"),
            ))
        };
        if let Some(s) = &self.si {
            let z = s.zero_target_level;
            if !(z > 0.0 && z <= 1.0) {
                return bad("si.zero_target_level", z, "0 < level <= 1");
            }
            if !(s.floor_db < 0.0 && s.floor_db.is_finite()) {
                return bad("si.floor_db", s.floor_db, "a finite negative dB value");
            }
        }
        if let Some(g) = &self.line_gain {
            if !(g.kappa > 0.0 && g.kappa.is_finite()) {
                return bad("line_gain.kappa", g.kappa, "a positive number");
            }
            if !(0.0..=1.0).contains(&g.model_error) {
                return bad(
                    "line_gain.model_error",
                    g.model_error,
                    "0 <= model_error <= 1",
                );
            }
            if !(g.reset > 1.0 && g.reset.is_finite()) {
                return bad("line_gain.reset", g.reset, "a finite factor > 1");
            }
            if si.refine {
                return Err(config(
                    "si.refine",
                    "si.refine = true cannot be combined with robust.line_gain (the noise \
                     floor is measured on the first SI pass, whose halves repeat); the \
                     robust SI (robust.si) already identifies at the target's level and \
                     shape: drop si.refine, or set robust = \"plain\" for the paper's \
                     refinement",
                ));
            }
        }
        if let Some(b) = &self.backoff {
            if !(b.factor > 0.0 && b.factor < 1.0) {
                return bad("backoff.factor", b.factor, "0 < factor < 1");
            }
            if !(b.tolerance >= 0.0 && b.tolerance.is_finite()) {
                return bad("backoff.tolerance", b.tolerance, "a finite fraction >= 0");
            }
            if !(b.min_scale > 0.0 && b.min_scale <= 1.0) {
                return bad("backoff.min_scale", b.min_scale, "0 < scale <= 1");
            }
        }
        Ok(())
    }
}

/// Reads a [`RobustConfig`] from a variant name (`robust = "plain"`) or a table
/// (`[robust]` with `si`, `line_gain`, `backoff`; an empty table is `plain`).
pub fn de_config<'de, D: serde::Deserializer<'de>>(d: D) -> Result<RobustConfig, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Name(String),
        Table(RobustConfig),
    }
    match Repr::deserialize(d)? {
        Repr::Name(n) => RobustConfig::variant(&n).map_err(serde::de::Error::custom),
        Repr::Table(t) => Ok(t),
    }
}

/// What the robust iteration has learned and decided so far (part of the engine's
/// persisted progress).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobustProgress {
    /// Factor on `C2` from the back-off (1 until an update fails).
    pub gain_scale: f64,
    /// Updates that were retreats towards the best drive (their number).
    pub retreats: Vec<usize>,
}

impl Default for RobustProgress {
    fn default() -> Self {
        Self {
            gain_scale: 1.0,
            retreats: Vec::new(),
        }
    }
}

/// Whether an update failed: its combined error, or the error of a DOF it changed
/// (`group`), exceeds the best update's by more than the tolerance. The DOF test
/// matters in staged schedules, where a pitch update hardly moves the combined error
/// while Z is still far from its target.
pub fn update_failed(
    b: &Backoff,
    best: &UpdateRecord,
    combined: f64,
    errors: &std::collections::BTreeMap<String, f64>,
    group: &[String],
) -> bool {
    let worse = |now: f64, then: f64| now > then * (1.0 + b.tolerance);
    worse(combined, best.error)
        || group
            .iter()
            .any(|d| match (errors.get(d), best.errors.get(d)) {
                (Some(&now), Some(&then)) => worse(now, then),
                _ => false,
            })
}

/// A shaped SI channel: noise with the PSD of `target` inside `si.band` (floored at
/// `floor_db` below its largest line), at `rms`.
#[allow(clippy::too_many_arguments)] // one shaped record: its target, rate and SI settings
fn shaped_channel(
    target: &[f64],
    fs: f64,
    si: &SiConfig,
    len: usize,
    floor_db: f64,
    rms: f64,
    seed: u64,
    stream: u64,
) -> Result<Vec<f64>, EngineError> {
    let welch = WelchConfig::with_block(si.block.min(target.len().max(16)) & !1);
    let (f, p) = psd(target, fs, &welch).map_err(|e| EngineError::numerics("target PSD", e))?;
    let inband = |fk: f64| fk > 0.0 && fk >= si.band.0 && fk <= si.band.1;
    let peak = f
        .iter()
        .zip(&p)
        .filter(|(fk, _)| inband(**fk))
        .map(|(_, pk)| *pk)
        .fold(0.0, f64::max);
    let floor = peak * 10f64.powf(floor_db / 10.0);
    let pts: Vec<(f64, f64)> = f
        .iter()
        .zip(&p)
        .filter(|(fk, _)| inband(**fk))
        .map(|(fk, pk)| (*fk, pk.max(floor).max(1e-300)))
        .collect();
    let shape = if pts.len() >= 2 && peak > 0.0 {
        twr_core::noise::Shape::Asd(pts)
    } else {
        twr_core::noise::Shape::White
    };
    let spec = twr_core::noise::NoiseSpec {
        shape,
        f_lo: si.band.0,
        f_hi: si.band.1,
        rms,
        taper_s: 0.0,
    };
    Ok(twr_core::noise::noise(len, fs, &spec, seed, stream))
}

/// Samples of each repeated half of an SI record of `len` samples.
fn half_len(len: usize) -> usize {
    len / 2
}

/// A record of `len` samples whose second half repeats the first (`half`, untapered),
/// with the SI's raised-cosine fade-in and fade-out at the record's ends.
fn repeated(half: &[f64], len: usize, taper: usize) -> Vec<f64> {
    let mut x: Vec<f64> = half.iter().chain(half).copied().collect();
    x.resize(len, 0.0);
    twr_core::noise::apply_taper(&mut x, taper);
    x
}

/// The SI drive per drive DOF (`[drive dof][sample]`), with repeated halves (so
/// [`repeat_noise_floor`] can measure what does not repeat). `levels` are the plain
/// SI levels per drive DOF, `target` the target per response DOF, `same_dof[d]` the
/// response DOF of drive DOF `d`'s name (if any), `controlled` the drive DOFs the SI
/// excites. With `level_true`, a drive DOF whose response DOF has a target is driven by
/// noise shaped like that target at its rms, one whose target is zero by white noise
/// at `zero_target_level` times the largest target rms; without it (or without a
/// same-named response DOF) by white noise at its plain level.
#[allow(clippy::too_many_arguments)]
pub fn si_dof_drive(
    level_true: Option<&LevelTrueSi>,
    levels: &[f64],
    si: &SiConfig,
    target: &Signals,
    same_dof: &[Option<usize>],
    controlled: &[usize],
    seed: u64,
) -> Result<Vec<Vec<f64>>, EngineError> {
    let fs = target.fs();
    let len = si.record_len(fs);
    let half = half_len(len);
    let taper = (si.taper_s * fs).round() as usize;
    let tr: Vec<f64> = target.data().iter().map(|c| twr_core::rms(c)).collect();
    let max = tr.iter().cloned().fold(0.0, f64::max);
    let white = |rms: f64, d: usize| {
        let spec = twr_core::noise::NoiseSpec {
            shape: twr_core::noise::Shape::White,
            f_lo: si.band.0,
            f_hi: si.band.1,
            rms,
            taper_s: 0.0,
        };
        twr_core::noise::noise(half, fs, &spec, seed, d as u64)
    };
    (0..levels.len())
        .map(|d| {
            if !controlled.contains(&d) {
                return Ok(vec![0.0; len]);
            }
            let h = match (level_true, same_dof.get(d).copied().flatten()) {
                (Some(lt), Some(o)) if tr[o] > 1e-9 * max => shaped_channel(
                    target.channel(o),
                    fs,
                    si,
                    half,
                    lt.floor_db,
                    tr[o],
                    seed,
                    d as u64,
                )?,
                (Some(lt), Some(_)) => white(lt.zero_target_level * max, d),
                _ => white(levels[d], d),
            };
            Ok(repeated(&h, len, taper))
        })
        .collect()
}

/// The factor by which the second SI pass raises the first pass's drive (see
/// [`LevelTrueSi::first_drive_pass`]): over the remote drive DOFs `remote` taken
/// together, the rms of the first model's drive `H^-1 target` (`first`, per
/// controlled DOF in `controlled` order) over the rms of the first pass's drive
/// (`pass0`, per drive DOF), each a root sum of squares over the DOFs. Together, so
/// that a remote DOF with little to do (a zero target's compensation) does not hold
/// back the others; `None` without a remote DOF or when the ratio is not finite.
pub fn first_drive_scale(
    first: &[Vec<f64>],
    pass0: &[Vec<f64>],
    controlled: &[usize],
    remote: &[usize],
) -> Option<f64> {
    let (mut num, mut den) = (0.0, 0.0);
    for (&d, x) in controlled.iter().zip(first) {
        if remote.contains(&d) {
            num += twr_core::rms(x).powi(2);
            den += twr_core::rms(&pass0[d]).powi(2);
        }
    }
    let k = (num / den).sqrt();
    (k.is_finite() && k > 0.0).then_some(k)
}

/// The noise floor per controlled DOF on the FRF lines from the response `y`
/// (`[dof][sample]`) to an SI drive made by [`si_dof_drive`] with repeated halves: the
/// Welch PSD of the difference of the two halves (away from the fades and a settling
/// second) halved, i.e. the PSD of what does not repeat. Nonlinear distortion repeats
/// and is left out: the iteration can correct it.
pub fn repeat_noise_floor(
    frf: &Frf,
    y: &[Vec<f64>],
    fs: f64,
    si: &SiConfig,
) -> Result<NoiseFloor, EngineError> {
    let len = y.first().map_or(0, Vec::len);
    let half = half_len(len);
    let skip = ((si.taper_s + 1.0) * fs).round() as usize;
    if half < skip + si.block * 2 {
        return Err(config(
            "robust.line_gain",
            format!(
                "robust.line_gain: the SI record ({len} samples) is too short to measure the \
             noise from its repeated halves (raise si.averages above {})",
                si.averages
            ),
        ));
    }
    let welch = si.welch();
    let mut out = Vec::with_capacity(y.len());
    for r in y {
        let d: Vec<f64> = (skip..half).map(|i| r[i + half] - r[i]).collect();
        let (_, p) = psd(&d, fs, &welch).map_err(|e| EngineError::numerics("noise PSD", e))?;
        out.push(p.into_iter().map(|v| 0.5 * v).collect());
    }
    Ok(NoiseFloor {
        freq: frf.freq.clone(),
        coherence: frf.coherence.clone(),
        psd: out,
    })
}

/// Per-DOF, per-line gains and the error PSDs they were computed from.
pub type GainsAndPsds = (Vec<Vec<f64>>, Vec<Vec<f64>>);

/// Wiener gains per DOF and line for the errors `err` (controlled DOFs, `[dof][sample]`):
/// `clip(1 - kappa N / E, 0, 1)` with `E` the error's Welch PSD on the FRF lines and `N`
/// the `floor` per DOF and line (the noise floor, or a tracked estimate's variance).
/// Returns the gains and the error PSDs.
pub fn line_gains(
    err: &[Vec<f64>],
    fs: f64,
    floor: &[Vec<f64>],
    cfg: &LineGain,
    welch: &WelchConfig,
) -> Result<GainsAndPsds, EngineError> {
    let mut gains = Vec::with_capacity(err.len());
    let mut psds = Vec::with_capacity(err.len());
    for (o, e) in err.iter().enumerate() {
        let p = welch_psd(e, fs, welch)?;
        let g: Vec<f64> = p
            .iter()
            .zip(&floor[o])
            .map(|(&ep, &np)| {
                if ep <= 0.0 || !np.is_finite() {
                    0.0
                } else {
                    (1.0 - cfg.kappa * np / ep).clamp(0.0, 1.0)
                }
            })
            .collect();
        gains.push(g);
        psds.push(p);
    }
    Ok((gains, psds))
}

fn welch_psd(x: &[f64], fs: f64, welch: &WelchConfig) -> Result<Vec<f64>, EngineError> {
    psd(x, fs, welch)
        .map(|(_, p)| p)
        .map_err(|e| EngineError::numerics("error PSD", e))
}

/// A tracked repeatable residual per controlled output DOF and how uncertain it is per
/// line (with [`LineGain::track`]): the estimate for a play just measured, or the
/// prediction for the drive about to be played. A prediction is kept between updates:
/// the record in the engine's [`State`](crate::engine::State), the variance in its
/// progress (`state.json`).
#[derive(Debug, Clone, PartialEq)]
pub struct Tracked {
    /// The error `target - response` without noise, `[dof][sample]` (the DOF's unit).
    pub residual: Vec<Vec<f64>>,
    /// Its variance per DOF and FRF line, unit^2/Hz.
    pub var: Vec<Vec<f64>>,
}

/// The tracked estimate of the repeatable error of the play just measured (`err`,
/// controlled output DOFs) and its variance per DOF and line: the Kalman update of the
/// prediction `tracked` by the measurement, line by line. Without a prediction (the
/// first update) the measurement itself, with the noise floor as its variance. A line
/// whose innovation power exceeds [`LineGain::reset`] times the expected one is taken
/// from the measurement alone.
pub fn track_estimate(
    err: &[Vec<f64>],
    tracked: Option<&Tracked>,
    noise: &NoiseFloor,
    cfg: &LineGain,
    fs: f64,
    welch: &WelchConfig,
) -> Result<Tracked, EngineError> {
    let Some(t) = tracked else {
        return Ok(Tracked {
            residual: err.to_vec(),
            var: noise.psd.iter().map(|v| storable(v.clone())).collect(),
        });
    };
    let len = err.first().map_or(0, Vec::len);
    let lines = noise.freq.len();
    if t.residual.len() != err.len()
        || t.var.len() != err.len()
        || t.residual.iter().any(|r| r.len() != len)
        || t.var.iter().any(|v| v.len() != lines)
    {
        return Err(config(
            "",
            format!(
                "the tracked residual ({} DOFs, {} samples; variance of {} DOFs) does not fit \
             the error ({} DOFs, {len} samples) and the noise floor ({lines} lines)",
                t.residual.len(),
                t.residual.first().map_or(0, Vec::len),
                t.var.len(),
                err.len()
            ),
        ));
    }
    let mut est = Vec::with_capacity(err.len());
    let mut var = Vec::with_capacity(err.len());
    for (o, e) in err.iter().enumerate() {
        let pred = &t.residual[o];
        let mut innov: Vec<f64> = e.iter().zip(pred).map(|(a, b)| a - b).collect();
        let ip = welch_psd(&innov, fs, welch)?;
        let (k, v): (Vec<f64>, Vec<f64>) = ip
            .iter()
            .zip(&t.var[o])
            .zip(&noise.psd[o])
            .map(|((&i, &vp), &n)| {
                if !(n.is_finite() && vp.is_finite()) || i > cfg.reset * (vp + n) {
                    (1.0, if n.is_finite() { n } else { f64::MAX })
                } else if vp + n <= 0.0 {
                    (0.0, 0.0)
                } else {
                    let k = vp / (vp + n);
                    (k, k * n)
                }
            })
            .unzip();
        apply_line_gains(std::slice::from_mut(&mut innov), fs, &noise.freq, &[k]);
        est.push(pred.iter().zip(&innov).map(|(p, i)| p + i).collect());
        var.push(v);
    }
    Ok(Tracked { residual: est, var })
}

/// The prediction for the next play: the estimate `est` less the change `dy` the model
/// predicts from the drive's change, with the variance grown by
/// [`LineGain::model_error`]^2 times the change's PSD.
pub fn track_predict(
    est: Tracked,
    dy: &[Vec<f64>],
    cfg: &LineGain,
    fs: f64,
    welch: &WelchConfig,
) -> Result<Tracked, EngineError> {
    let Tracked {
        mut residual,
        mut var,
    } = est;
    for ((r, v), d) in residual.iter_mut().zip(&mut var).zip(dy) {
        let dp = welch_psd(d, fs, welch)?;
        for (x, p) in v.iter_mut().zip(&dp) {
            *x += cfg.model_error.powi(2) * p;
        }
        *v = storable(std::mem::take(v));
        for (x, y) in r.iter_mut().zip(d) {
            *x -= y;
        }
    }
    Ok(Tracked { residual, var })
}

/// Multiplies each error record by its per-line gains (zero-phase, over the whole
/// record; gains linearly interpolated between the lines `freq`, Hz).
pub fn apply_line_gains(err: &mut [Vec<f64>], fs: f64, freq: &[f64], gains: &[Vec<f64>]) {
    let df = if freq.len() > 1 {
        freq[1] - freq[0]
    } else {
        1.0
    };
    for (e, g) in err.iter_mut().zip(gains) {
        apply_gain(e, fs, |f| {
            let x = f / df;
            let a = x.floor() as usize;
            if a + 1 >= g.len() {
                return *g.last().unwrap_or(&0.0);
            }
            let t = x - a as f64;
            g[a] * (1.0 - t) + g[a + 1] * t
        });
    }
}

/// `v` with every non-finite value (a line without a noise estimate) as `f64::MAX`, so
/// that it serialises (JSON has no infinity) and still reads as "no trust" (gain 0).
fn finite(v: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    v.into_iter().map(storable).collect()
}

fn storable(v: Vec<f64>) -> Vec<f64> {
    v.into_iter()
        .map(|x| if x.is_finite() { x } else { f64::MAX })
        .collect()
}

/// The per-line trust record of one update, restricted to `band` (Hz).
pub fn trust_record(
    dofs: Vec<String>,
    noise: &NoiseFloor,
    estimate_var: Option<&[Vec<f64>]>,
    error_psd: &[Vec<f64>],
    gains: &[Vec<f64>],
    band: (f64, f64),
) -> LineTrust {
    let idx: Vec<usize> = (0..noise.freq.len())
        .filter(|&k| noise.freq[k] > 0.0 && noise.freq[k] >= band.0 && noise.freq[k] <= band.1)
        .collect();
    let pick = |v: &[Vec<f64>]| -> Vec<Vec<f64>> {
        v.iter()
            .map(|r| idx.iter().map(|&k| r[k]).collect())
            .collect()
    };
    LineTrust {
        dofs,
        freq: idx.iter().map(|&k| noise.freq[k]).collect(),
        coherence: pick(&noise.coherence),
        noise_psd: finite(pick(&noise.psd)),
        estimate_var: estimate_var.map(|v| finite(pick(v))),
        error_psd: pick(error_psd),
        gain: pick(gains),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` samples of white noise at `fs` Hz over the whole band, `rms`, seeded.
    fn white_noise(n: usize, fs: f64, rms: f64, seed: u64, stream: u64) -> Vec<f64> {
        let spec = twr_core::noise::NoiseSpec {
            shape: twr_core::noise::Shape::White,
            f_lo: 0.0,
            f_hi: fs / 2.0,
            rms,
            taper_s: 0.0,
        };
        twr_core::noise::noise(n, fs, &spec, seed, stream)
    }

    #[test]
    fn variants_round_trip_by_name() {
        for v in VARIANTS {
            assert_eq!(RobustConfig::variant(v).unwrap().name(), v);
        }
        assert!(RobustConfig::plain().is_plain());
        let e = RobustConfig::variant("fast").unwrap_err().to_string();
        assert!(
            e.contains("'fast'") && e.contains("plain, si, gain, backoff, untracked, robust"),
            "{e}"
        );
    }

    #[test]
    fn validate_names_key_and_value() {
        let si = SiConfig::default();
        let mut c = RobustConfig::robust();
        c.validate(&si).unwrap();
        c.backoff.as_mut().unwrap().factor = 1.5;
        let e = c.validate(&si).unwrap_err().to_string();
        assert!(
            e.contains("robust.backoff.factor = 1.5") && e.contains("0 < factor < 1"),
            "{e}"
        );
        let mut c = RobustConfig::robust();
        c.si.as_mut().unwrap().zero_target_level = 0.0;
        let e = c.validate(&si).unwrap_err().to_string();
        assert!(e.contains("robust.si.zero_target_level = 0"), "{e}");
        let si_refine = SiConfig {
            refine: true,
            ..SiConfig::default()
        };
        assert!(RobustConfig::robust().validate(&si_refine).is_err());
    }

    /// A drive with repeated halves into `2 x` plus independent output noise: the
    /// noise floor is the added noise's PSD (the repeating part cancels), and the
    /// Wiener gain of an error that is that noise alone is near 0, of an error 100x
    /// above it (in power) near 1.
    #[test]
    fn repeat_noise_floor_and_wiener_gain_of_additive_noise() {
        let fs = 1024.0;
        let si = SiConfig {
            averages: 60,
            ..SiConfig::default()
        };
        let target = Signals::new(
            fs,
            vec!["Z".into()],
            vec!["m".into()],
            vec![vec![1.0; 4096]],
        )
        .unwrap();
        let x = si_dof_drive(None, &[1.0], &si, &target, &[Some(0)], &[0], 3)
            .unwrap()
            .remove(0);
        let n = x.len();
        let h = half_len(n);
        let taper = (si.taper_s * fs).round() as usize;
        assert!(
            (taper..h - taper).all(|i| x[i] == x[i + h]),
            "second half repeats the first"
        );
        let white = |rms: f64, stream: u64| white_noise(n, fs, rms, 3, stream);
        let v = white(0.1, 7);
        let y: Vec<f64> = x.iter().zip(&v).map(|(a, b)| 2.0 * a + b).collect();
        let xs = Signals::new(fs, vec!["Z".into()], vec!["m".into()], vec![x]).unwrap();
        let ys = Signals::new(fs, vec!["Z".into()], vec!["m".into()], vec![y.clone()]).unwrap();
        let frf = crate::ident::estimate(&xs, &ys, &si).unwrap();
        let nf = repeat_noise_floor(&frf, &[y], fs, &si).unwrap();
        // White of variance 0.01 at 1024 Hz: one-sided PSD 2 * 0.01 / 1024.
        let expect = 0.01 / 512.0;
        let lines: Vec<usize> = (20..1000).collect();
        let mean = lines.iter().map(|&k| nf.psd[0][k]).sum::<f64>() / lines.len() as f64;
        assert!(
            (mean / expect - 1.0).abs() < 0.1,
            "noise floor {mean} vs {expect}"
        );
        let welch = si.welch();
        let (g_noise, _) =
            line_gains(&[white(0.1, 2)], fs, &nf.psd, &LineGain::default(), &welch).unwrap();
        let (g_big, _) =
            line_gains(&[white(1.0, 3)], fs, &nf.psd, &LineGain::default(), &welch).unwrap();
        let avg = |g: &Vec<f64>| lines.iter().map(|&k| g[k]).sum::<f64>() / lines.len() as f64;
        assert!(
            avg(&g_noise[0]) < 0.25,
            "gain on noise {}",
            avg(&g_noise[0])
        );
        assert!(
            avg(&g_big[0]) > 0.95,
            "gain on a large error {}",
            avg(&g_big[0])
        );
    }

    #[test]
    fn first_drive_scale_takes_the_remote_dofs_together() {
        let c = |v: f64, n: usize| vec![v; n];
        // Drive DOFs 0..3, controlled 0, 1, 2; remote 0 and 2. First drives 3 and 4
        // (rss 5) against first-pass drives 0.6 and 0.8 (rss 1): factor 5; DOF 1's
        // first drive (100) is not remote and does not count.
        let first = [c(3.0, 8), c(100.0, 8), c(-4.0, 8)];
        let pass0 = [c(0.6, 8), c(1.0, 8), c(0.8, 8), c(9.0, 8)];
        let k = first_drive_scale(&first, &pass0, &[0, 1, 2], &[0, 2]).unwrap();
        assert!((k - 5.0).abs() < 1e-12, "{k}");
        assert_eq!(first_drive_scale(&first, &pass0, &[0, 1, 2], &[]), None);
        let silent = [c(0.0, 8), c(0.0, 8), c(0.0, 8), c(0.0, 8)];
        assert_eq!(
            first_drive_scale(&first, &silent, &[0, 1, 2], &[0, 2]),
            None
        );
    }

    /// A Welch configuration of `block` samples and a flat noise floor `np` (unit^2/Hz)
    /// of one DOF on its lines.
    fn flat_floor(fs: f64, block: usize, np: f64) -> (WelchConfig, NoiseFloor) {
        let lines = block / 2 + 1;
        let noise = NoiseFloor {
            freq: (0..lines).map(|k| k as f64 * fs / block as f64).collect(),
            coherence: vec![vec![1.0; lines]],
            psd: vec![vec![np; lines]],
        };
        let welch = WelchConfig {
            block,
            ..WelchConfig::default()
        };
        (welch, noise)
    }

    /// A residual of a third of the noise's power, repeated play after play on a line
    /// the update leaves alone: the plain gain never corrects it; the tracked estimate
    /// converges on it with the variance `N / n`, and its gain opens.
    #[test]
    fn tracking_separates_a_residual_below_the_noise() {
        let fs = 256.0;
        let n = 256 * 120;
        // Noise of variance 1 (PSD 2/fs); the residual a band of white noise of a third
        // of the noise's power per line there, the same every play.
        let np = 2.0 / fs;
        let (welch, noise) = flat_floor(fs, 256, np);
        let lines = noise.freq.len();
        let white = |rms: f64, stream: u64| white_noise(n, fs, rms, 11, stream);
        let band = twr_core::noise::NoiseSpec {
            shape: twr_core::noise::Shape::White,
            f_lo: 20.0,
            f_hi: 40.0,
            rms: (20.0 * np / 3.0).sqrt(),
            taper_s: 0.0,
        };
        let r = twr_core::noise::noise(n, fs, &band, 11, 99);
        let cfg = LineGain::default();
        let in_band: Vec<usize> = (0..lines)
            .filter(|&k| noise.freq[k] > 22.0 && noise.freq[k] < 38.0)
            .collect();
        let mean = |v: &[f64]| in_band.iter().map(|&k| v[k]).sum::<f64>() / in_band.len() as f64;
        let plays = 12;
        let mut tracked = None;
        let mut last = None;
        for play in 0..plays {
            let v = white(1.0, play);
            let e: Vec<Vec<f64>> = vec![r.iter().zip(&v).map(|(a, b)| a + b).collect()];
            if play == 0 {
                let (g, _) = line_gains(&e, fs, &noise.psd, &cfg, &welch).unwrap();
                assert!(mean(&g[0]) < 0.02, "plain gain {}", mean(&g[0]));
            }
            let est = track_estimate(&e, tracked.as_ref(), &noise, &cfg, fs, &welch).unwrap();
            let zero = vec![vec![0.0; n]];
            tracked = Some(track_predict(est.clone(), &zero, &cfg, fs, &welch).unwrap());
            last = Some(est);
        }
        let Tracked { residual: est, var } = last.unwrap();
        let v_mean = mean(&var[0]);
        assert!(
            (v_mean / (np / plays as f64) - 1.0).abs() < 0.01,
            "variance {v_mean} vs N/n {}",
            np / plays as f64
        );
        // The estimate's error is the noise averaged over the plays: its power over the
        // band is N / n (within the scatter of 120 Welch blocks).
        let d: Vec<f64> = est[0].iter().zip(&r).map(|(a, b)| a - b).collect();
        let dp = welch_psd(&d, fs, &welch).unwrap();
        let ratio = mean(&dp) / (np / plays as f64);
        assert!(
            (0.8..1.25).contains(&ratio),
            "estimate error power {ratio} x N/n"
        );
        let (g, _) = line_gains(&est, fs, &var, &cfg, &welch).unwrap();
        assert!(mean(&g[0]) > 0.6, "tracked gain {}", mean(&g[0]));
    }

    /// Where the rig did not do what the prediction says (the residual jumped), the
    /// estimate is the new measurement, not a blend with the stale prediction.
    #[test]
    fn tracking_resets_a_line_the_prediction_missed() {
        let fs = 256.0;
        let n = 256 * 60;
        let np = 2.0 / fs * 1e-4;
        let (welch, noise) = flat_floor(fs, 256, np);
        let lines = noise.freq.len();
        let t = |i: usize| i as f64 / fs;
        let e: Vec<Vec<f64>> = vec![(0..n)
            .map(|i| (2.0 * std::f64::consts::PI * 30.0 * t(i)).sin())
            .collect()];
        let stale = Tracked {
            residual: vec![vec![0.0; n]],
            var: vec![vec![np / 10.0; lines]],
        };
        let cfg = LineGain::default();
        let Tracked { residual: est, var } =
            track_estimate(&e, Some(&stale), &noise, &cfg, fs, &welch).unwrap();
        let k30 = 30;
        assert_eq!(
            var[0][k30], np,
            "a reset line is as certain as one measurement"
        );
        assert!(
            var[0][60] < np / 5.0,
            "a line the prediction matched keeps averaging"
        );
        let mid = n / 2..n / 2 + 256;
        let worst = mid.map(|i| (est[0][i] - e[0][i]).abs()).fold(0.0, f64::max);
        assert!(worst < 0.02, "estimate off the measurement by {worst}");
        // A prediction that does not fit the error is refused, not cut to size.
        let short = Tracked {
            residual: vec![vec![0.0; n - 1]],
            var: vec![vec![np; lines]],
        };
        let msg = track_estimate(&e, Some(&short), &noise, &cfg, fs, &welch)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("does not fit"), "{msg}");
    }

    /// A line without a noise estimate (non-finite floor) is measured afresh, and its
    /// variance is stored as `f64::MAX` (no trust), which JSON can hold.
    #[test]
    fn a_line_without_a_noise_floor_keeps_a_storable_variance() {
        let fs = 64.0;
        let n = 640;
        let (welch, mut noise) = flat_floor(fs, 64, 1e-6);
        noise.psd[0][5] = f64::INFINITY;
        let cfg = LineGain::default();
        let e = vec![(0..n).map(|i| (i as f64 * 0.3).sin()).collect::<Vec<f64>>()];
        let first = track_estimate(&e, None, &noise, &cfg, fs, &welch).unwrap();
        assert_eq!(first.var[0][5], f64::MAX);
        let pred = track_predict(first, &[vec![1.0; n]], &cfg, fs, &welch).unwrap();
        let again = track_estimate(&e, Some(&pred), &noise, &cfg, fs, &welch).unwrap();
        for t in [&pred, &again] {
            assert!(t.var[0].iter().all(|v| v.is_finite()), "{:?}", t.var[0]);
            let json = serde_json::to_string(&t.var).unwrap();
            let back: Vec<Vec<f64>> = serde_json::from_str(&json).unwrap();
            assert_eq!(back, t.var);
        }
        assert_eq!(again.var[0][5], f64::MAX);
    }

    #[test]
    fn line_gains_filter_lines_apart() {
        let fs = 64.0;
        let n = 640;
        let t: Vec<f64> = (0..n).map(|i| i as f64 / fs).collect();
        let sig: Vec<f64> = t
            .iter()
            .map(|&t| {
                (2.0 * std::f64::consts::PI * 2.0 * t).sin()
                    + (2.0 * std::f64::consts::PI * 10.0 * t).sin()
            })
            .collect();
        let freq: Vec<f64> = (0..=32).map(|k| k as f64).collect();
        let gains = vec![freq
            .iter()
            .map(|&f| if f < 6.0 { 1.0 } else { 0.0 })
            .collect::<Vec<_>>()];
        let mut e = vec![sig];
        apply_line_gains(&mut e, fs, &freq, &gains);
        for (i, &ti) in t.iter().enumerate() {
            let want = (2.0 * std::f64::consts::PI * 2.0 * ti).sin();
            assert!(
                (e[0][i] - want).abs() < 1e-9,
                "sample {i}: {} vs {want}",
                e[0][i]
            );
        }
    }
}
