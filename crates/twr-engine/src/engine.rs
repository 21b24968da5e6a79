//! The TWR engine as a pure state machine.
//!
//! - [`Engine::si_drive`]: the identification drive (seeded, deterministic);
//! - [`Engine::identify`]: the FRF of the controlled DOFs and the SI report;
//! - [`Engine::inverse`]: the regularised inverse, ready to apply;
//! - [`Engine::start`]: the first drive, `C1 H^-1 target` (paper eq. 10), for the
//!   first scheduled group;
//! - [`Engine::step`]: from the state that proposed update `k` and the rig's response to
//!   it, the record of update `k` and the next action: update `k + 1`,
//!   `drive += C2 H^-1 (target - response)` on the scheduled group (eq. 11, 18, 19), or
//!   a stop. Nothing here touches a file or a rig, so the same step serves an
//!   in-process loop and an offline, file-based iteration.
//!
//! Update numbering: update 1 is the first drive; "8 updates" are 8 drives played after
//! the identification, the errors of update `k` being those of the response to drive `k`.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::frf::Frf;
use twr_core::{rms, Signals};

use crate::apply::MimoKernel;
use crate::control::ControlSpace;
use crate::error::{config, EngineError};
use crate::ident::{self, NoiseFloor, SiConfig, SiReport};
use crate::inverse::{inverse_lines, Block, InverseConfig};
use crate::limits::{DriveLimits, LimitAction, Violation};
use crate::record::UpdateRecord;
use crate::robust::{self, RobustConfig, RobustProgress, Tracked};
use crate::schedule::{Cursor, Levels, Schedule};

/// Iteration settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IterConfig {
    /// Gain of the first drive, `C1` (paper eq. 10; typically 0.5-0.8).
    pub c1: f64,
    /// Gain of the updates, `C2` (paper eq. 11).
    pub c2: f64,
    /// Updates of the single-stage strategies (`nonmodal`, `modal`, `modal-z`).
    pub updates: usize,
    /// The update schedule; `None`: the strategy's default.
    pub schedule: Option<Schedule>,
    /// Stop once the combined error (rms over controlled DOFs of the relative rms
    /// errors) is at or below this (fraction).
    pub error_goal: Option<f64>,
    /// Divergence: a controlled DOF's error rising over this many consecutive updates of
    /// that DOF.
    pub divergence_updates: usize,
    /// A rise counts when the error grows by more than this fraction of itself.
    pub divergence_tolerance: f64,
    /// Stop at divergence (the best drive is kept). `false` records it and goes on
    /// (the paper's fixed-count study).
    pub stop_on_divergence: bool,
    /// Hard cap on the number of updates.
    pub max_updates: usize,
    /// The default schedule of the `two-stage` strategy.
    pub two_stage: TwoStageConfig,
    /// Quiet lead-in and lead-out added to the target, s: drives and responses are this
    /// much longer than the target, so that the corrections the non-causal inverse puts
    /// before the first and after the last target sample are played instead of cut off
    /// (without a lead-out the error near the record end is not corrected and grows).
    /// Errors are evaluated over the target's own span.
    pub pad_s: (f64, f64),
    /// Damage-band stop rule `[lo, hi]` (durability practice, e.g. `[0.8, 1.25]`): each
    /// update records the pseudo-damage ratio response/target of every controlled DOF
    /// for each of `damage_slopes` (rainflow, Basquin), and the iteration stops (as
    /// `goal`) once every ratio lies in the band. `None`: no damage is computed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damage_band: Option<[f64; 2]>,
    /// Basquin slopes of the damage-band rule (dimensionless, > 0).
    pub damage_slopes: Vec<f64>,
}

/// The paper's 2-stage schedule (section 4.2), see [`Schedule::paper_two_stage`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwoStageConfig {
    /// Z-only updates until rms(Z response) >= `level` rms(Z target) (paper: 0.75-0.9).
    pub level: f64,
    /// At most this many Z-only updates in the first stage.
    pub max_first: usize,
    /// Total Z updates (paper's study: 8).
    pub z_updates: usize,
    /// Total P updates, the last one P-only (paper's study: 5).
    pub p_updates: usize,
}

impl Default for TwoStageConfig {
    fn default() -> Self {
        Self {
            level: 0.8,
            max_first: 4,
            z_updates: 8,
            p_updates: 5,
        }
    }
}

impl Default for IterConfig {
    fn default() -> Self {
        Self {
            c1: 0.8,
            c2: 0.8,
            updates: 8,
            schedule: None,
            error_goal: None,
            divergence_updates: 3,
            divergence_tolerance: 0.05,
            stop_on_divergence: true,
            max_updates: 100,
            two_stage: TwoStageConfig::default(),
            pad_s: (1.0, 2.0),
            damage_band: None,
            damage_slopes: twr_core::durability::DEFAULT_SLOPES.to_vec(),
        }
    }
}

impl IterConfig {
    /// Refuses a damage band that cannot make sense (`0 < lo <= 1 <= hi`, finite) and
    /// slopes that are not positive (even without a band, which alone uses them: a
    /// value that cannot make sense is refused, not left lying in the file).
    pub fn validate(&self) -> Result<(), EngineError> {
        let it = self;
        if let Some([lo, hi]) = it.damage_band {
            if !(lo > 0.0 && lo <= 1.0 && hi >= 1.0 && hi.is_finite()) {
                return Err(config(
                    "iteration.damage_band",
                    format!(
                "iteration.damage_band = [{lo}, {hi}]: give [lo, hi] with 0 < lo <= 1 <= hi \
                 (e.g. [0.8, 1.25])"
            ),
                ));
            }
        }
        let bad_slope = |m: &f64| twr_core::durability::check_slope(*m).is_err();
        if it.damage_slopes.is_empty() || it.damage_slopes.iter().any(bad_slope) {
            return Err(config(
                "iteration.damage_slopes",
                format!(
                    "iteration.damage_slopes = {:?}: give one or more Basquin slopes in (0, {}] \
             (e.g. [3.0, 5.0, 8.0])",
                    it.damage_slopes,
                    twr_core::durability::MAX_SLOPE
                ),
            ));
        }
        Ok(())
    }
}

/// Everything the engine needs besides the control space and the target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct EngineConfig {
    /// Identification.
    pub si: SiConfig,
    /// Inverse model.
    pub inverse: InverseConfig,
    /// Iteration.
    pub iteration: IterConfig,
    /// Drive limits.
    pub limits: DriveLimits,
    /// Seed of every random drive.
    pub seed: u64,
    /// Robust mechanisms (all off: the paper's plain algorithms).
    pub robust: RobustConfig,
}

/// Why an iteration stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum StopReason {
    /// The schedule (fixed count) is complete.
    Complete,
    /// The error goal was reached.
    Goal {
        /// Update that reached it.
        update: usize,
        /// Its combined error.
        error: f64,
    },
    /// Divergence was detected (and stopping on it is on).
    Diverged {
        /// Update at which it was detected.
        update: usize,
        /// DOFs whose error kept rising.
        dofs: Vec<String>,
    },
    /// The proposed drive exceeded a limit and was not played.
    Limit {
        /// Number the refused update would have had.
        update: usize,
        /// What it exceeded.
        violations: Vec<Violation>,
    },
    /// The hard cap on updates was reached.
    MaxUpdates,
    /// Stopped from outside (a hook); a session can be resumed.
    Interrupted,
}

/// Why an iteration stopped, as a sentence fragment (the CLI's and the report's words).
impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StopReason::Complete => write!(f, "the schedule is complete"),
            StopReason::Goal { update, error } => write!(
                f,
                "update {update} reached the error goal ({:.3} %)",
                100.0 * error
            ),
            StopReason::Diverged { update, dofs } => {
                write!(f, "diverged at update {update} ({})", dofs.join(", "))
            }
            StopReason::Limit { update, violations } => write!(
                f,
                "update {update} would exceed a drive limit ({})",
                violations
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            StopReason::MaxUpdates => {
                write!(f, "the cap on updates (iteration.max_updates) was reached")
            }
            StopReason::Interrupted => write!(f, "interrupted (resumable with --resume)"),
        }
    }
}

/// The serialisable part of a state (a session's `state.json`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Progress {
    /// Number of the update whose drive the state holds (0: none yet).
    pub update: usize,
    /// Stage index of that update.
    pub stage: usize,
    /// DOFs that update changed.
    pub group: Vec<String>,
    /// Limit scaling applied to that drive.
    pub drive_scale: f64,
    /// Position in the schedule after that update.
    pub cursor: Cursor,
    /// Records of the updates before it.
    pub history: Vec<UpdateRecord>,
    /// Update with the lowest combined error so far.
    pub best: Option<usize>,
    /// Consecutive rises per DOF.
    pub rising: BTreeMap<String, usize>,
    /// First update at which divergence was detected.
    pub diverged_at: Option<usize>,
    /// Why the iteration stopped, once it has.
    pub stop: Option<StopReason>,
    /// State of the robust back-off (absent without `robust.backoff`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustProgress>,
    /// With `robust.line_gain.track`, the variance per controlled output DOF and FRF
    /// line of the residual predicted for this drive ([`Tracked::var`], unit^2/Hz); the
    /// record itself is the state's [`State::tracked`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracked_var: Option<Vec<Vec<f64>>>,
}

/// The engine state: progress plus the drives (DOF space, all DOFs).
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Bookkeeping.
    pub progress: Progress,
    /// DOF drives of update `progress.update` (`[dof][sample]`).
    pub drive: Vec<Vec<f64>>,
    /// DOF drives of the best update so far (if known in memory).
    pub best_drive: Option<Vec<Vec<f64>>>,
    /// The residual predicted for this drive, controlled output DOFs (with
    /// `robust.line_gain.track`, from the second update on; its variance is
    /// `progress.tracked_var`).
    pub tracked: Option<Vec<Vec<f64>>>,
}

impl State {
    /// The tracked prediction for the drive, record and variance, when there is one.
    fn tracked(&self) -> Option<Tracked> {
        Some(Tracked {
            residual: self.tracked.clone()?,
            var: self.progress.tracked_var.clone()?,
        })
    }

    fn set_tracked(&mut self, t: Option<Tracked>) {
        (self.tracked, self.progress.tracked_var) = t.map(|t| (t.residual, t.var)).unzip();
    }
}

/// What to do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Play this drive (rig drive channels) as update `update`.
    Play {
        /// Update number.
        update: usize,
        /// The drive.
        drive: Signals,
    },
    /// Stop.
    Stop(StopReason),
}

/// What [`Engine::step`] learned from a played update before deciding the next.
struct Played {
    /// The update's number.
    update: usize,
    /// The record of the update before it.
    prev: Option<UpdateRecord>,
    /// Relative rms error per DOF.
    errors: BTreeMap<String, f64>,
    /// Levels per DOF.
    levels: Levels,
    /// The combined error.
    combined: f64,
    /// Damage ratios per controlled DOF and slope.
    damage: Option<BTreeMap<String, Vec<f64>>>,
    /// Worse than the best update by more than the back-off's tolerance.
    failed: bool,
    /// The response DOFs the update corrected.
    updated_outputs: Vec<String>,
}

/// The inverse model, ready to apply to records of any length.
#[derive(Debug, Clone)]
pub struct TwrInverse {
    kernel: MimoKernel,
    /// Noise floor of the identification (with `robust.line_gain`).
    noise: Option<NoiseFloor>,
    /// The FRF as a kernel (controlled output DOFs from controlled drive DOFs), to
    /// predict an update's effect (with `robust.line_gain.track`).
    forward: Option<MimoKernel>,
}

impl TwrInverse {
    /// The kernel (controlled DOF drives from controlled DOF errors).
    pub fn kernel(&self) -> &MimoKernel {
        &self.kernel
    }
}

/// The longest lead-in or lead-out `iteration.pad_s` takes when the target is shorter,
/// s: many times the few seconds the inverse's non-causal corrections need, and far
/// short of the hours a mistyped pad would write into every drive and response.
pub const MAX_PAD_S: f64 = 60.0;

/// The second, level-true SI pass is played only when it raises the remote drive DOFs
/// by more than this factor (6 dB): closer, the first pass already identified near
/// the level of the drive.
const MIN_SECOND_PASS_GAIN: f64 = 2.0;

/// One configured TWR job: control space, target, strategy-dependent schedule.
#[derive(Debug, Clone)]
pub struct Engine {
    cfg: EngineConfig,
    space: ControlSpace,
    /// Padded target (lead-in and lead-out zeros), response-DOF space.
    target: Signals,
    /// The target as given (response-DOF space).
    target_u: Signals,
    /// Span of `target_u` within `target`, samples.
    span: (usize, usize),
    /// Normaliser of each response DOF's relative error.
    norm: Vec<f64>,
    /// Controlled drive DOFs (indices into the space's drive DOFs).
    ctrl_in: Vec<usize>,
    /// Corrected response DOFs (indices into the space's DOFs).
    ctrl_out: Vec<usize>,
    schedule: Schedule,
    /// Blocks of a block-diagonal inverse, as positions in `ctrl_out` and `ctrl_in`.
    groups: Option<Vec<Block>>,
    monitors: Vec<Monitor>,
}

/// Errors of a response: per DOF, levels per DOF, the combined error over the
/// controlled DOFs, and per monitor space.
pub type Evaluation = (
    BTreeMap<String, f64>,
    BTreeMap<String, f64>,
    f64,
    BTreeMap<String, BTreeMap<String, f64>>,
);

/// Errors reported in another space (e.g. the true positions), not used for control.
#[derive(Debug, Clone)]
pub struct Monitor {
    /// Name (key in [`UpdateRecord::monitors`]).
    pub name: String,
    /// The space (only `dofs`, `units`, `observed` and `t` matter).
    pub space: ControlSpace,
    /// Target in that space's DOFs.
    pub target: Signals,
}

/// Per-DOF normaliser: its own target rms, or for a zero target the largest target rms
/// of the DOFs in the same unit (the paper's "relative to the Z target level"; the
/// largest of all when no DOF of that unit has a target), or the rms of the target of
/// the DOF `normalise` names for it.
fn normalisers(
    target: &Signals,
    normalise: &BTreeMap<String, String>,
) -> Result<Vec<f64>, EngineError> {
    let r: Vec<f64> = target.data().iter().map(|c| rms(c)).collect();
    let units = target.units();
    let max_all = r.iter().cloned().fold(0.0, f64::max);
    let max_of = |u: &str| {
        let m = r
            .iter()
            .zip(units)
            .filter(|(_, uu)| uu.as_str() == u)
            .map(|(v, _)| *v)
            .fold(0.0, f64::max);
        if m > 1e-9 * max_all {
            m
        } else {
            max_all
        }
    };
    let mut out: Vec<f64> = r
        .iter()
        .zip(units)
        .map(|(&v, u)| if v > 1e-9 * max_all { v } else { max_of(u) })
        .collect();
    for (dof, by) in normalise {
        let (Some(d), Some(b)) = (target.index_of(dof), target.index_of(by)) else {
            return Err(config(
                "space.normalise",
                format!(
                    "space.normalise.{dof} = '{by}': both must be DOFs of the space ({})",
                    target.names().join(", ")
                ),
            ));
        };
        if r[b] <= 0.0 {
            return Err(config(
                "space.normalise",
                format!("space.normalise.{dof} = '{by}': the target of {by} is zero"),
            ));
        }
        out[d] = r[b];
    }
    Ok(out)
}

/// Relative rms error against a normaliser: the one definition in twr-core.
fn rel_error(t: &[f64], r: &[f64], norm: f64) -> f64 {
    twr_core::metrics::relative_rms_error_ref(t, r, norm)
}

fn names_of(all: &[String], idx: &[usize]) -> Vec<String> {
    idx.iter().map(|&i| all[i].clone()).collect()
}

impl Engine {
    /// An engine for `target` (channels: the DOFs of `space`, or its observed channels)
    /// with the given schedule and inverse form (`groups`: DOF-name groups of a
    /// block-diagonal inverse, each naming its drive DOFs and the response DOFs it
    /// corrects; `None` for the whole inverse).
    pub fn new(
        cfg: EngineConfig,
        space: ControlSpace,
        target: &Signals,
        schedule: Schedule,
        groups: Option<Vec<Vec<String>>>,
    ) -> Result<Self, EngineError> {
        let space = space.completed();
        space.validate()?;
        cfg.si.validate(target.fs())?;
        let target_u = space.target_from(target)?;
        if target_u.is_empty() {
            return Err(config("target", "the target has no samples"));
        }
        let (p0, p1) = cfg.iteration.pad_s;
        if !(p0 >= 0.0 && p1 >= 0.0 && p0.is_finite() && p1.is_finite()) {
            return Err(config(
                "iteration.pad_s",
                format!("iteration.pad_s = [{p0}, {p1}] must be non-negative seconds"),
            ));
        }
        let fs = target_u.fs();
        let duration = target_u.len() as f64 / fs;
        let most = MAX_PAD_S.max(duration);
        if p0 > most || p1 > most {
            return Err(config(
                "iteration.pad_s",
                format!(
                    "iteration.pad_s = [{p0}, {p1}]: each pad is at most {most} s ({MAX_PAD_S} s \
                 or the target's {duration} s, whichever is longer); a pad is the quiet \
                 lead-in and lead-out that the inverse's corrections before and after the \
                 target need, a few seconds"
                ),
            ));
        }
        let (lead, tail) = ((p0 * fs).round() as usize, (p1 * fs).round() as usize);
        let n = target_u.len();
        let padded: Vec<Vec<f64>> = target_u
            .data()
            .iter()
            .map(|c| {
                let mut v = vec![0.0; lead];
                v.extend_from_slice(c);
                v.resize(lead + n + tail, 0.0);
                v
            })
            .collect();
        let target = Signals::new(
            fs,
            target_u.names().to_vec(),
            target_u.units().to_vec(),
            padded,
        )?;
        let span = (lead, lead + n);
        let ctrl_in = space.controlled_indices();
        let ctrl_out = space.output_indices();
        for d in schedule.dofs() {
            if !space.controlled.contains(&d) && !space.outputs.contains(&d) {
                return Err(config("iteration.schedule", format!(
                    "the schedule names DOF '{d}', which is neither controlled nor corrected (controlled: {})",
                    space.controlled.join(", ")
                )));
            }
        }
        let groups = match groups {
            None => None,
            Some(gs) => Some(Self::blocks(&space, &ctrl_in, &ctrl_out, gs)?),
        };
        cfg.robust.validate(&cfg.si)?;
        cfg.iteration.validate()?;
        let it = &cfg.iteration;
        if !(it.c1 > 0.0 && it.c1.is_finite() && it.c2 > 0.0 && it.c2.is_finite()) {
            return Err(config(
                "iteration.c1",
                format!(
                    "iteration.c1 = {} and iteration.c2 = {} must be positive",
                    it.c1, it.c2
                ),
            ));
        }
        Ok(Self {
            norm: normalisers(&target_u, &space.normalise)?,
            cfg,
            space,
            target,
            target_u,
            span,
            ctrl_in,
            ctrl_out,
            schedule,
            groups,
            monitors: Vec::new(),
        })
    }

    /// The blocks of a block-diagonal inverse from DOF-name groups: each group's drive
    /// DOFs (controlled) and response DOFs (corrected), as positions in `ctrl_in` and
    /// `ctrl_out`. Every controlled drive DOF must be in exactly one group.
    fn blocks(
        space: &ControlSpace,
        ctrl_in: &[usize],
        ctrl_out: &[usize],
        groups: Vec<Vec<String>>,
    ) -> Result<Vec<Block>, EngineError> {
        let mut out = Vec::new();
        let mut seen_in = vec![0usize; ctrl_in.len()];
        let mut seen_out = vec![0usize; ctrl_out.len()];
        for g in groups {
            let mut ins = Vec::new();
            let mut outs = Vec::new();
            for d in &g {
                let pin = ctrl_in.iter().position(|&c| &space.drive_dofs[c] == d);
                let pout = ctrl_out.iter().position(|&c| &space.dofs[c] == d);
                if pin.is_none() && pout.is_none() {
                    return Err(config(
                        "strategy.groups",
                        format!("inverse group DOF '{d}' is neither controlled nor corrected"),
                    ));
                }
                if let Some(p) = pin {
                    ins.push(p);
                    seen_in[p] += 1;
                }
                if let Some(p) = pout {
                    outs.push(p);
                    seen_out[p] += 1;
                }
            }
            if ins.is_empty() || outs.is_empty() {
                return Err(config("strategy.groups", format!(
                    "inverse group [{}] needs at least one controlled drive DOF and one corrected response DOF",
                    g.join(", ")
                )));
            }
            out.push((outs, ins));
        }
        if let Some(p) = seen_in.iter().position(|&c| c != 1) {
            return Err(config(
                "strategy.groups",
                format!(
                    "controlled DOF '{}' must be in exactly one inverse group (it is in {})",
                    space.drive_dofs[ctrl_in[p]], seen_in[p]
                ),
            ));
        }
        if let Some(p) = seen_out.iter().position(|&c| c > 1) {
            return Err(config(
                "strategy.groups",
                format!(
                    "corrected DOF '{}' is in {} inverse groups (at most one)",
                    space.dofs[ctrl_out[p]], seen_out[p]
                ),
            ));
        }
        Ok(out)
    }

    /// Adds a monitor space.
    pub fn with_monitor(mut self, m: Monitor) -> Self {
        self.monitors.push(m);
        self
    }

    /// The configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.cfg
    }

    /// The control space.
    pub fn space(&self) -> &ControlSpace {
        &self.space
    }

    /// The monitor spaces.
    pub fn monitors(&self) -> &[Monitor] {
        &self.monitors
    }

    /// The target in response-DOF space (all DOFs), with the lead-in and lead-out: the
    /// length of every drive and response.
    pub fn target(&self) -> &Signals {
        &self.target
    }

    /// The target as given (response-DOF space), over which errors are evaluated.
    pub fn target_unpadded(&self) -> &Signals {
        &self.target_u
    }

    /// Span of the given target within drives and responses, samples.
    pub fn span(&self) -> (usize, usize) {
        self.span
    }

    /// The schedule.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Sample rate, Hz.
    pub fn fs(&self) -> f64 {
        self.target.fs()
    }

    /// Names of the controlled drive DOFs (the FRF's inputs).
    pub fn input_names(&self) -> Vec<String> {
        names_of(&self.space.drive_dofs, &self.ctrl_in)
    }

    /// DOF drives (`[dof][sample]`, all drive DOFs) as signals in the DOFs' units: a
    /// session's `drive_dofs.csv`.
    pub fn drive_dof_signals(&self, dof: &[Vec<f64>]) -> Result<Signals, EngineError> {
        let sp = &self.space;
        let units = (0..sp.n_drive_dofs())
            .map(|k| sp.drive_dof_unit(k).to_string())
            .collect();
        Ok(Signals::new(
            self.fs(),
            sp.drive_dofs.clone(),
            units,
            dof.to_vec(),
        )?)
    }

    /// The residual `state` predicts for its drive (`robust.line_gain.track`), as
    /// signals of the corrected response DOFs: a session's `tracked.csv`.
    pub fn tracked_signals(&self, state: &State) -> Result<Option<Signals>, EngineError> {
        let Some(t) = &state.tracked else {
            return Ok(None);
        };
        let units = self
            .ctrl_out
            .iter()
            .map(|&d| self.target.units()[d].clone())
            .collect();
        Ok(Some(Signals::new(
            self.fs(),
            self.output_names(),
            units,
            t.clone(),
        )?))
    }

    /// Names of the corrected response DOFs (the FRF's outputs).
    pub fn output_names(&self) -> Vec<String> {
        names_of(&self.space.dofs, &self.ctrl_out)
    }

    /// SI drive rms per drive DOF (zero for uncontrolled DOFs), in the DOF's unit.
    ///
    /// `si.level` (one level for all) or `si.levels` (per DOF) when given; otherwise the
    /// target rms of the response DOF of the same name, or for a zero target
    /// `si.zero_target_level` times the largest target rms (with the roughly unit static
    /// gain of a position-controlled table this puts the response level near the
    /// target's); for a drive DOF with no response DOF of its name, the largest target
    /// rms among the response DOFs of its unit.
    pub fn si_levels(&self) -> Result<Vec<f64>, EngineError> {
        let si = &self.cfg.si;
        let (tr, max) = self.target_rms();
        (0..self.space.n_drive_dofs())
            .map(|d| {
                let name = &self.space.drive_dofs[d];
                if !self.ctrl_in.contains(&d) {
                    return Ok(0.0);
                }
                if let Some(l) = si.levels.get(name) {
                    return Ok(*l);
                }
                if let Some(l) = si.level {
                    return Ok(l);
                }
                if let Some(o) = self.space.dof_index(name) {
                    return Ok(if tr[o] > 1e-9 * max {
                        tr[o]
                    } else {
                        si.zero_target_level * max
                    });
                }
                let unit = self.space.drive_dof_unit(d);
                let same: f64 = tr
                    .iter()
                    .zip(&self.space.units)
                    .filter(|(_, u)| u.as_str() == unit)
                    .map(|(v, _)| *v)
                    .fold(0.0, f64::max);
                if same > 0.0 {
                    Ok(same)
                } else {
                    Err(config(
                        "si.levels",
                        format!(
                        "si.levels.{name}: give the SI level of drive DOF '{name}' ({unit} rms): \
                         no response DOF of that unit has a target to take it from"
                    ),
                    ))
                }
            })
            .collect()
    }

    /// The SI drive (rig drive channels): uncorrelated band-limited white noise on the
    /// controlled drive DOFs, zero on the others.
    pub fn si_drive(&self) -> Result<Signals, EngineError> {
        let dof = self.si_dof_drive()?;
        self.space.to_drive(self.fs(), &dof)
    }

    /// The SI drive per DOF (`[dof][sample]`): the plain white noise, or with a robust
    /// mechanism that needs it the level-true and/or half-repeating drive.
    fn si_dof_drive(&self) -> Result<Vec<Vec<f64>>, EngineError> {
        let r = &self.cfg.robust;
        if r.si.is_none() && r.line_gain.is_none() {
            return Ok(ident::si_noise(
                &self.cfg.si,
                self.fs(),
                &self.si_levels()?,
                self.cfg.seed,
            ));
        }
        // A level the configuration gives (si.level, si.levels) wins over the
        // level-true shaping: such a DOF gets white noise at that level.
        let si = &self.cfg.si;
        let same_dof: Vec<Option<usize>> = self
            .space
            .drive_dofs
            .iter()
            .map(|n| {
                let explicit = si.level.is_some() || si.levels.contains_key(n);
                (!explicit).then(|| self.space.dof_index(n)).flatten()
            })
            .collect();
        robust::si_dof_drive(
            r.si.as_ref(),
            &self.si_levels()?,
            &self.cfg.si,
            &self.target_u,
            &same_dof,
            &self.ctrl_in,
            self.cfg.seed,
        )
    }

    /// The drive of a second identification pass from the first pass's model `inv`, if
    /// the configuration asks for one: the paper's refinement ([`SiConfig::refine`],
    /// which takes the place of the level-true pass), or with the level-true SI, when a
    /// controlled drive DOF has no response DOF of its name, the first pass raised
    /// toward the level of the first model's `H^-1 target`
    /// ([`crate::robust::LevelTrueSi::first_drive_pass`]). A raised pass over a drive
    /// limit is raised less (an SI drive is never played over a limit, whatever
    /// `limits.action`); when that leaves a factor of 2 or less, there is no pass.
    pub fn second_si_drive(&self, inv: &TwrInverse) -> Result<Option<Signals>, EngineError> {
        if self.cfg.si.refine {
            return self.refine_drive(inv).map(Some);
        }
        match &self.cfg.robust.si {
            Some(lt) if lt.first_drive_pass => {}
            _ => return Ok(None),
        }
        let remote = self.remote_drive_dofs();
        let first = inv.kernel.apply(&self.out_rows(&self.target_u));
        let pass0 = self.si_dof_drive()?;
        let Some(mut k) = robust::first_drive_scale(&first, &pass0, &self.ctrl_in, &remote) else {
            return Ok(None);
        };
        let raised = self.dofs_without_own_target();
        let fs = self.fs();
        // The pass with the raised DOFs at `k` times their first-pass drive; over a
        // limit, `k` shrinks by the limits' factor (the first pass, k = 1, is within).
        for _ in 0..8 {
            if k <= MIN_SECOND_PASS_GAIN {
                return Ok(None);
            }
            let mut dof = pass0.clone();
            for &d in &raised {
                dof[d].iter_mut().for_each(|x| *x *= k);
            }
            let drive = self.space.to_drive(fs, &dof)?;
            let v = self.cfg.limits.check(&drive);
            if v.is_empty() {
                return Ok(Some(drive));
            }
            k *= DriveLimits::scale_factor(&v);
        }
        Ok(None)
    }

    /// The target rms per response DOF and the largest of them (the reference of
    /// zero-target DOFs and their SI levels).
    fn target_rms(&self) -> (Vec<f64>, f64) {
        let tr: Vec<f64> = self.target_u.data().iter().map(|c| rms(c)).collect();
        let max = tr.iter().cloned().fold(0.0, f64::max);
        (tr, max)
    }

    /// The controlled drive DOFs without a target of their own (no response DOF of
    /// their name, or one whose target is zero): those the second SI pass raises.
    fn dofs_without_own_target(&self) -> Vec<usize> {
        let (tr, max) = self.target_rms();
        self.ctrl_in
            .iter()
            .copied()
            .filter(|&d| {
                !self
                    .space
                    .dof_index(&self.space.drive_dofs[d])
                    .is_some_and(|o| tr[o] > 1e-9 * max)
            })
            .collect()
    }

    /// The controlled drive DOFs with no response DOF of their name (their SI level
    /// and shape cannot be taken from a target).
    fn remote_drive_dofs(&self) -> Vec<usize> {
        self.ctrl_in
            .iter()
            .copied()
            .filter(|&d| self.space.dof_index(&self.space.drive_dofs[d]).is_none())
            .collect()
    }

    /// The refinement drive (see [`SiConfig::refine`]) from a first model.
    pub fn refine_drive(&self, inv: &TwrInverse) -> Result<Signals, EngineError> {
        let si = &self.cfg.si;
        let fs = self.fs();
        let len = si.record_len(fs);
        let levels = self.si_levels()?;
        let (tr, max) = self.target_rms();
        let mut resp_like = Vec::new();
        for (k, &o) in self.ctrl_out.iter().enumerate() {
            let seed = self.cfg.seed.wrapping_add(0x5eed);
            let x = if tr[o] > 1e-9 * max {
                ident::shaped_noise(self.target_u.channel(o), fs, len, si, tr[o], seed, k as u64)?
            } else {
                let own = self
                    .space
                    .drive_dof_index(&self.space.dofs[o])
                    .map_or(si.zero_target_level * max, |d| levels[d]);
                let level = si.refine_zero_target_level.map_or(own, |l| l * max);
                ident::si_noise(si, fs, &[level], seed.wrapping_add(k as u64 + 1)).remove(0)
            };
            resp_like.push(x);
        }
        let dctrl = inv.kernel.apply(&resp_like);
        let mut dof = vec![vec![0.0; len]; self.space.n_drive_dofs()];
        for (k, &d) in self.ctrl_in.iter().enumerate() {
            dof[d] = dctrl[k].clone();
        }
        self.space.to_drive(fs, &dof)
    }

    /// The FRF of the corrected response DOFs to the controlled drive DOFs, from an SI
    /// drive (rig drive channels) and the rig's response, and the SI report.
    pub fn identify(
        &self,
        drive: &Signals,
        response: &Signals,
    ) -> Result<(Frf, SiReport), EngineError> {
        let resp = self.space.to_dofs(response)?;
        let out_names = self.output_names();
        let names: Vec<&str> = out_names.iter().map(String::as_str).collect();
        let y = resp.select(&names)?;
        let x = self.controlled_drive_dofs(drive)?;
        let frf = ident::estimate(&x, &y, &self.cfg.si)?;
        let mut rep = ident::report(&frf, &self.cfg.si);
        if self.cfg.robust.line_gain.is_some() {
            rep.noise = Some(robust::repeat_noise_floor(
                &frf,
                y.data(),
                self.fs(),
                &self.cfg.si,
            )?);
        }
        Ok((frf, rep))
    }

    /// The controlled drive DOFs (the FRF's inputs) of a rig drive (its drive
    /// channels): the SI drive was built as D * dof, so the DOF drives are recovered by
    /// least squares through the drive map (exact for the maps used here).
    pub fn controlled_drive_dofs(&self, drive: &Signals) -> Result<Signals, EngineError> {
        let pinv = self
            .space
            .drive_map_matrix()
            .pseudo_inverse(1e-12)
            .map_err(|e| EngineError::numerics("drive map pseudo-inverse", e))?;
        let mut rig_drive = Vec::new();
        for name in &self.space.drives {
            rig_drive.push(drive.by_name(name)?);
        }
        let n = drive.len();
        let xdata: Vec<Vec<f64>> = self
            .ctrl_in
            .iter()
            .map(|&d| {
                let mut v = vec![0.0; n];
                for (c, ch) in rig_drive.iter().enumerate() {
                    let w = pinv[(d, c)];
                    if w != 0.0 {
                        for (vi, xi) in v.iter_mut().zip(ch.iter()) {
                            *vi += w * xi;
                        }
                    }
                }
                v
            })
            .collect();
        let in_units = self
            .ctrl_in
            .iter()
            .map(|&d| self.space.drive_dof_unit(d).to_string())
            .collect();
        Ok(Signals::new(
            drive.fs(),
            self.input_names(),
            in_units,
            xdata,
        )?)
    }

    /// Weights of the corrected outputs, when any differs from 1.
    fn output_weights(&self) -> Option<Vec<f64>> {
        let w: Vec<f64> = self
            .ctrl_out
            .iter()
            .map(|&o| {
                self.space
                    .weights
                    .get(&self.space.dofs[o])
                    .copied()
                    .unwrap_or(1.0)
            })
            .collect();
        w.iter().any(|&v| v != 1.0).then_some(w)
    }

    /// Bands of the corrected outputs, when any has its own.
    fn output_bands(&self) -> Option<Vec<(f64, f64)>> {
        let any = self
            .ctrl_out
            .iter()
            .any(|&o| self.space.bands.contains_key(&self.space.dofs[o]));
        any.then(|| {
            self.ctrl_out
                .iter()
                .map(|&o| {
                    self.space
                        .bands
                        .get(&self.space.dofs[o])
                        .copied()
                        .unwrap_or(self.cfg.inverse.band)
                })
                .collect()
        })
    }

    /// The inverse of `frf` (outputs: the corrected response DOFs, inputs: the
    /// controlled drive DOFs, in order).
    pub fn inverse(&self, frf: &Frf) -> Result<TwrInverse, EngineError> {
        let (ins, outs) = (self.input_names(), self.output_names());
        if frf.inputs != ins || frf.outputs != outs {
            return Err(config(
                "",
                format!(
                    "the FRF is of [{}] from [{}], the engine corrects [{}] from [{}]",
                    frf.outputs.join(", "),
                    frf.inputs.join(", "),
                    outs.join(", "),
                    ins.join(", ")
                ),
            ));
        }
        let nl = frf.n_lines();
        let df = if nl > 1 {
            frf.freq[1] - frf.freq[0]
        } else {
            0.0
        };
        let n = 2 * (nl.max(2) - 1);
        let fs_frf = df * n as f64;
        if frf.freq[0] != 0.0 || ((fs_frf - self.fs()) / self.fs()).abs() > 1e-9 {
            return Err(config("", format!(
                "the FRF lines (from {} Hz, {} Hz apart, {} lines) are not the full one-sided grid of a {} Hz record",
                frf.freq[0], df, nl, self.fs()
            )));
        }
        let h: Vec<_> = (0..nl).map(|l| frf.block(l).into_owned()).collect();
        let weights = self.output_weights();
        let lines = inverse_lines(
            &frf.freq,
            &h,
            Some(&frf.coherence),
            self.groups.as_deref(),
            weights.as_deref(),
            &self.cfg.inverse,
        );
        let bands = self.output_bands();
        let fine = crate::inverse::fine_lines(
            &frf.freq,
            &lines,
            self.cfg.inverse.oversample,
            &self.cfg.inverse,
            bands.as_deref(),
        );
        Ok(TwrInverse {
            kernel: MimoKernel::from_lines(&fine, self.cfg.inverse.kernel_taper),
            noise: None,
            forward: None,
        })
    }

    /// The FRF as a kernel, zero outside the SI band and the inverse band: outside both
    /// nothing was identified (the estimate there is noise over a drive with no
    /// energy, which predicted responses 100x the drive's at the record's ends) and no
    /// update's drive has any. Inside the inverse band but outside the SI band (a
    /// configuration the inverse's documentation advises against) the estimate is as
    /// poor as the inverse built from it, and its large predictions only make the
    /// tracking measure those lines afresh.
    fn forward_kernel(&self, frf: &Frf) -> MimoKernel {
        let inside = |f: f64, (lo, hi): (f64, f64)| f >= lo && f <= hi;
        let lines: Vec<DMatrix<Complex64>> = frf
            .freq
            .iter()
            .enumerate()
            .map(|(l, &f)| {
                let m = frf.block(l).into_owned();
                if inside(f, self.cfg.si.band) || inside(f, self.cfg.inverse.band) {
                    m
                } else {
                    m.map(|_| Complex64::new(0.0, 0.0))
                }
            })
            .collect();
        MimoKernel::from_lines(&lines, self.cfg.inverse.kernel_taper)
    }

    /// [`Engine::inverse`] with what the identification learned besides the FRF (the
    /// noise floor of `robust.line_gain`, from the SI report).
    pub fn inverse_for(&self, frf: &Frf, report: &SiReport) -> Result<TwrInverse, EngineError> {
        let mut inv = self.inverse(frf)?;
        if self.cfg.robust.line_gain.is_some_and(|g| g.track) {
            inv.forward = Some(self.forward_kernel(frf));
        }
        if self.cfg.robust.line_gain.is_some() {
            inv.noise = Some(report.noise.clone().ok_or_else(|| {
                config(
                    "robust.line_gain",
                    "robust.line_gain needs the SI report's noise floor (si/report.json \
                     has none: identify again)",
                )
            })?);
        }
        Ok(inv)
    }

    /// The rows of `x` (response-DOF space) of the corrected outputs.
    fn out_rows(&self, x: &Signals) -> Vec<Vec<f64>> {
        self.ctrl_out
            .iter()
            .map(|&d| x.channel(d).to_vec())
            .collect()
    }

    /// Positions in `ctrl_in` of the drive DOFs of `group`.
    fn group_inputs(&self, group: &[String]) -> Vec<(usize, usize)> {
        group
            .iter()
            .filter_map(|g| {
                let d = self.space.drive_dof_index(g)?;
                let k = self.ctrl_in.iter().position(|&c| c == d)?;
                Some((d, k))
            })
            .collect()
    }

    /// The response DOFs an update of `group` corrects: those of the inverse blocks it
    /// drives (every corrected DOF for the whole inverse).
    fn group_outputs(&self, group: &[String]) -> Vec<String> {
        let outs = self.output_names();
        match &self.groups {
            None => outs,
            Some(blocks) => {
                let ins: Vec<usize> = self.group_inputs(group).iter().map(|&(_, k)| k).collect();
                let mut v: Vec<usize> = blocks
                    .iter()
                    .filter(|(_, bi)| bi.iter().any(|k| ins.contains(k)))
                    .flat_map(|(bo, _)| bo.iter().copied())
                    .collect();
                v.sort_unstable();
                v.dedup();
                v.into_iter().map(|k| outs[k].clone()).collect()
            }
        }
    }

    /// Proposes `new_drive` (drive-DOF space) as update `number`, applying the limits.
    fn propose(
        &self,
        mut state: State,
        mut new_drive: Vec<Vec<f64>>,
        number: usize,
        stage: usize,
        group: Vec<String>,
    ) -> Result<(State, Action), EngineError> {
        let fs = self.fs();
        let mut drive = self.space.to_drive(fs, &new_drive)?;
        let v = self.cfg.limits.check(&drive);
        let mut scale = 1.0;
        if !v.is_empty() {
            match self.cfg.limits.action {
                LimitAction::Stop => {
                    let r = StopReason::Limit {
                        update: number,
                        violations: v,
                    };
                    state.progress.stop = Some(r.clone());
                    return Ok((state, Action::Stop(r)));
                }
                LimitAction::Scale => {
                    scale = DriveLimits::scale_factor(&v);
                    new_drive.iter_mut().flatten().for_each(|x| *x *= scale);
                    drive = self.space.to_drive(fs, &new_drive)?;
                }
            }
        }
        state.progress.cursor.record(&self.schedule, &group);
        state.progress.update = number;
        state.progress.stage = stage;
        state.progress.group = group;
        state.progress.drive_scale = scale;
        state.drive = new_drive;
        Ok((
            state,
            Action::Play {
                update: number,
                drive,
            },
        ))
    }

    /// The first drive: `C1 H^-1 target` on the first scheduled group (paper eq. 10, 17).
    pub fn start(&self, inv: &TwrInverse) -> Result<(State, Action), EngineError> {
        let mut cursor = Cursor::default();
        let state = State {
            progress: Progress {
                drive_scale: 1.0,
                ..Default::default()
            },
            drive: vec![vec![0.0; self.target.len()]; self.space.n_drive_dofs()],
            best_drive: None,
            tracked: None,
        };
        let Some((stage, group)) = self.schedule.next(&mut cursor, None) else {
            let mut state = state;
            state.progress.stop = Some(StopReason::Complete);
            return Ok((state, Action::Stop(StopReason::Complete)));
        };
        let mut state = state;
        state.progress.cursor = cursor;
        let d = inv.kernel.apply(&self.out_rows(&self.target));
        let c1 = self.cfg.iteration.c1;
        let mut new_drive = state.drive.clone();
        for (gi, k) in self.group_inputs(&group) {
            new_drive[gi] = d[k].iter().map(|v| c1 * v).collect();
        }
        self.propose(state, new_drive, 1, stage, group)
    }

    /// Pseudo-damage ratios response/target per corrected output DOF and slope, over
    /// the target's span (`None` without `iteration.damage_band`).
    fn damage_ratios(
        &self,
        response: &Signals,
    ) -> Result<Option<BTreeMap<String, Vec<f64>>>, EngineError> {
        if self.cfg.iteration.damage_band.is_none() {
            return Ok(None);
        }
        let resp = self.space.to_dofs(response)?;
        let (a, b) = self.span;
        let slopes = &self.cfg.iteration.damage_slopes;
        let mut out = BTreeMap::new();
        for &d in &self.ctrl_out {
            let name = &self.space.dofs[d];
            let c = twr_core::durability::channel_damage(
                name,
                self.target_u.channel(d),
                &resp.channel(d)[a..b],
                slopes,
            )
            .map_err(|e| EngineError::numerics(format!("damage of {name}"), e))?;
            out.insert(name.clone(), c.ratios());
        }
        Ok(Some(out))
    }

    /// Whether every damage ratio of a DOF with a target lies in the band (a zero-target
    /// DOF has no damage to replicate and is left out).
    fn damage_within(&self, damage: &BTreeMap<String, Vec<f64>>) -> bool {
        let Some([lo, hi]) = self.cfg.iteration.damage_band else {
            return false;
        };
        let tmax = self.norm.iter().cloned().fold(0.0, f64::max);
        damage.iter().all(|(name, ratios)| {
            let zero_target = self
                .space
                .dof_index(name)
                .is_some_and(|d| rms(self.target_u.channel(d)) <= 1e-9 * tmax);
            zero_target || ratios.iter().all(|r| *r >= lo && *r <= hi)
        })
    }

    /// Errors, levels and monitors of a response (rig observed channels).
    pub fn evaluate(&self, response: &Signals) -> Result<Evaluation, EngineError> {
        let resp = self.space.to_dofs(response)?;
        if resp.len() != self.target.len() {
            return Err(EngineError::ResponseLength {
                response: resp.len(),
                target: self.target.len(),
            });
        }
        let (a, b) = self.span;
        let mut errors = BTreeMap::new();
        let mut levels = BTreeMap::new();
        for (d, name) in self.space.dofs.iter().enumerate() {
            let r = &resp.channel(d)[a..b];
            errors.insert(
                name.clone(),
                rel_error(self.target_u.channel(d), r, self.norm[d]),
            );
            levels.insert(name.clone(), rms(r) / self.norm[d]);
        }
        let combined = (self
            .ctrl_out
            .iter()
            .map(|&d| errors[&self.space.dofs[d]].powi(2))
            .sum::<f64>()
            / self.ctrl_out.len() as f64)
            .sqrt();
        let mut monitors = BTreeMap::new();
        for m in &self.monitors {
            let r = m.space.to_dofs(response)?;
            let norm = normalisers(&m.target, &m.space.normalise)?;
            let mut e = BTreeMap::new();
            for (d, name) in m.space.dofs.iter().enumerate() {
                e.insert(
                    name.clone(),
                    rel_error(m.target.channel(d), &r.channel(d)[a..b], norm[d]),
                );
            }
            monitors.insert(m.name.clone(), e);
        }
        Ok((errors, levels, combined, monitors))
    }

    /// One pure step: `state` proposed update `k` (its drive was played), `response` is
    /// the rig's response to it. Returns the state with update `k` recorded and the next
    /// action.
    pub fn step(
        &self,
        inv: &TwrInverse,
        state: &State,
        response: &Signals,
    ) -> Result<(State, Action), EngineError> {
        let mut st = state.clone();
        let k = st.progress.update;
        if k == 0 {
            return Err(EngineError::OutOfOrder(
                "step needs a state that has proposed a drive (call start first)",
            ));
        }
        let played = self.record_update(&mut st, response)?;
        if let Some(r) = self.stop_rule(&mut st.progress, &played) {
            st.progress.stop = Some(r.clone());
            return Ok((st, Action::Stop(r)));
        }
        let p = &mut st.progress;
        let mut cursor = p.cursor.clone();
        let Some((stage, group)) = self.schedule.next(&mut cursor, Some(&played.levels)) else {
            p.stop = Some(StopReason::Complete);
            return Ok((st, Action::Stop(StopReason::Complete)));
        };
        p.cursor = cursor;
        // The error of this play, and with tracking the estimate of its repeatable part.
        let err = self.play_error(response)?;
        let welch = self.cfg.si.welch();
        let lg = self.cfg.robust.line_gain.zip(inv.noise.as_ref());
        let tracked = match lg {
            Some((g, noise)) if g.track => Some(robust::track_estimate(
                &err,
                st.tracked().as_ref(),
                noise,
                &g,
                self.fs(),
                &welch,
            )?),
            _ => None,
        };
        // The drive just played, kept only to predict what the next one changes.
        let old_drive = tracked.as_ref().map(|_| st.drive.clone());
        if let Some(retreat) = self.back_off(&mut st, k, played.failed)? {
            let next = self.propose(st, retreat, k + 1, stage, group)?;
            return self.with_prediction(inv, old_drive, tracked, next);
        }
        let new_drive = self.corrected_drive(inv, &mut st, err, tracked.as_ref(), &group)?;
        let next = self.propose(st, new_drive, k + 1, stage, group)?;
        self.with_prediction(inv, old_drive, tracked, next)
    }

    /// Evaluates the response to update `k` (`st.progress.update`), records it in the
    /// history and keeps the best drive; returns what the stop rules and the back-off
    /// need.
    fn record_update(&self, st: &mut State, response: &Signals) -> Result<Played, EngineError> {
        let p = &mut st.progress;
        let k = p.update;
        let (errors, levels, combined, monitors) = self.evaluate(response)?;
        let damage = self.damage_ratios(response)?;
        let stage_name = self
            .schedule
            .stages
            .get(p.stage)
            .map_or_else(String::new, |s| s.name.clone());
        let prev = p.history.last().cloned();
        p.history.push(UpdateRecord {
            number: k,
            stage: stage_name,
            updated: p.group.clone(),
            errors: errors.clone(),
            levels: levels.clone(),
            error: combined,
            monitors,
            drive_scale: p.drive_scale,
            trust: None,
            damage: damage.clone(),
        });
        let best_rec = p
            .best
            .and_then(|b| p.history.iter().find(|r| r.number == b));
        let best_err = best_rec.map(|r| r.error);
        let failed = match (self.cfg.robust.backoff, best_rec) {
            (Some(b), Some(best)) => robust::update_failed(&b, best, combined, &errors, &p.group),
            _ => false,
        };
        if best_err.is_none_or(|e| combined < e) {
            p.best = Some(k);
            st.best_drive = Some(st.drive.clone());
        }
        let updated_outputs = self.group_outputs(&st.progress.group);
        Ok(Played {
            update: k,
            prev,
            errors,
            levels,
            combined,
            damage,
            failed,
            updated_outputs,
        })
    }

    /// The stop rules after update `played.update`: divergence (a corrected DOF's
    /// error rising over `divergence_updates` updates; recorded, and a stop when
    /// `stop_on_divergence`), the error goal or the damage band, the cap on updates.
    fn stop_rule(&self, p: &mut Progress, played: &Played) -> Option<StopReason> {
        let k = played.update;
        let it = &self.cfg.iteration;
        if let Some(prev) = &played.prev {
            for d in &played.updated_outputs {
                let (a, b) = (prev.errors[d], played.errors[d]);
                let c = p.rising.entry(d.clone()).or_insert(0);
                if b > a * (1.0 + it.divergence_tolerance) {
                    *c += 1;
                } else {
                    *c = 0;
                }
            }
        }
        let rising: Vec<String> = p
            .rising
            .iter()
            .filter(|(_, &c)| it.divergence_updates > 0 && c >= it.divergence_updates)
            .map(|(d, _)| d.clone())
            .collect();
        if !rising.is_empty() && p.diverged_at.is_none() {
            p.diverged_at = Some(k);
        }
        let combined = played.combined;
        if !rising.is_empty() && it.stop_on_divergence {
            Some(StopReason::Diverged {
                update: k,
                dofs: rising,
            })
        } else if it.error_goal.is_some_and(|g| combined <= g)
            || played
                .damage
                .as_ref()
                .is_some_and(|d| self.damage_within(d))
        {
            Some(StopReason::Goal {
                update: k,
                error: combined,
            })
        } else if k >= it.max_updates {
            Some(StopReason::MaxUpdates)
        } else {
            None
        }
    }

    /// `target - response` on the corrected response DOFs (`[dof][sample]`).
    fn play_error(&self, response: &Signals) -> Result<Vec<Vec<f64>>, EngineError> {
        let resp = self.space.to_dofs(response)?;
        Ok(self
            .ctrl_out
            .iter()
            .map(|&d| {
                self.target
                    .channel(d)
                    .iter()
                    .zip(resp.channel(d))
                    .map(|(t, r)| t - r)
                    .collect()
            })
            .collect())
    }

    /// The robust back-off after update `k`: a worse update (`failed`) is not
    /// accepted; the next drive retries a fraction of the failed step from the best
    /// drive (returned), and later updates go on with a smaller gain; an improving
    /// update recovers the gain. `None`: no retreat (or no back-off).
    fn back_off(
        &self,
        st: &mut State,
        k: usize,
        failed: bool,
    ) -> Result<Option<Vec<Vec<f64>>>, EngineError> {
        let Some(b) = self.cfg.robust.backoff else {
            return Ok(None);
        };
        let rp = st
            .progress
            .robust
            .get_or_insert_with(RobustProgress::default);
        if failed {
            rp.gain_scale = (rp.gain_scale * b.factor).max(b.min_scale);
            rp.retreats.push(k + 1);
            let best = st.best_drive.as_ref().ok_or(EngineError::OutOfOrder(
                "back-off needs the best drive in memory",
            ))?;
            let retreat: Vec<Vec<f64>> = best
                .iter()
                .zip(&st.drive)
                .map(|(bd, cd)| {
                    bd.iter()
                        .zip(cd)
                        .map(|(x0, x1)| x0 + b.factor * (x1 - x0))
                        .collect()
                })
                .collect();
            return Ok(Some(retreat));
        }
        if st.progress.best == Some(k) {
            rp.gain_scale = (rp.gain_scale / b.factor.sqrt()).min(1.0);
        }
        Ok(None)
    }

    /// `drive += C2 H^-1 (target - response)` on `group`'s drive DOFs, the error first
    /// weighted per line by the robust gains (on the tracked estimate, with its
    /// variance as the floor, or on this play's error, with the noise floor), whose
    /// trust is recorded in the update's record.
    fn corrected_drive(
        &self,
        inv: &TwrInverse,
        st: &mut State,
        mut err: Vec<Vec<f64>>,
        tracked: Option<&Tracked>,
        group: &[String],
    ) -> Result<Vec<Vec<f64>>, EngineError> {
        if let Some((g, noise)) = self.cfg.robust.line_gain.zip(inv.noise.as_ref()) {
            if let Some(t) = tracked {
                err.clone_from(&t.residual);
            }
            let welch = self.cfg.si.welch();
            let floor = tracked.map_or(&noise.psd, |t| &t.var);
            let (gains, epsd) = robust::line_gains(&err, self.fs(), floor, &g, &welch)?;
            robust::apply_line_gains(&mut err, self.fs(), &noise.freq, &gains);
            let rec = robust::trust_record(
                self.output_names(),
                noise,
                tracked.map(|t| t.var.as_slice()),
                &epsd,
                &gains,
                self.cfg.inverse.band,
            );
            if let Some(last) = st.progress.history.last_mut() {
                last.trust = Some(rec);
            }
        }
        let delta = inv.kernel.apply(&err);
        let it = &self.cfg.iteration;
        let c2 = it.c2 * st.progress.robust.as_ref().map_or(1.0, |r| r.gain_scale);
        let mut new_drive = st.drive.clone();
        for (gi, kk) in self.group_inputs(group) {
            for (x, dx) in new_drive[gi].iter_mut().zip(&delta[kk]) {
                *x += c2 * dx;
            }
        }
        Ok(new_drive)
    }

    /// With tracking, the residual predicted for the drive `next` proposes: the
    /// estimate `tracked` of the play of `old_drive` less the model's response to the
    /// drive's change (limits and retreats included).
    fn with_prediction(
        &self,
        inv: &TwrInverse,
        old_drive: Option<Vec<Vec<f64>>>,
        tracked: Option<Tracked>,
        next: (State, Action),
    ) -> Result<(State, Action), EngineError> {
        let (mut st, action) = next;
        st.set_tracked(None);
        let (Some(est), Some(old_drive), Some(fwd), Some(g), Action::Play { .. }) = (
            tracked,
            old_drive,
            inv.forward.as_ref(),
            self.cfg.robust.line_gain,
            &action,
        ) else {
            return Ok((st, action));
        };
        let du: Vec<Vec<f64>> = self
            .ctrl_in
            .iter()
            .map(|&d| {
                st.drive[d]
                    .iter()
                    .zip(&old_drive[d])
                    .map(|(a, b)| a - b)
                    .collect()
            })
            .collect();
        let dy = fwd.apply(&du);
        let welch = self.cfg.si.welch();
        let t = robust::track_predict(est, &dy, &g, self.fs(), &welch)?;
        st.set_tracked(Some(t));
        Ok((st, action))
    }
}
