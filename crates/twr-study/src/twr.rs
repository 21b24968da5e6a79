//! One TWR case on the virtual table: the settings every study shares, the built-in
//! targets, the one function that builds an engine ([`engine`]), the player on the
//! virtual rig and the per-case result ([`TwrResult`], the paper study's case JSON).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::{Rig, Signals};
use twr_engine::control::PAIR_DOFS;
use twr_engine::engine::StopReason;
use twr_engine::limits::DriveLimits;
use twr_engine::robust::RobustConfig;
use twr_engine::run::{self, FnPlayer, Player, Quiet};
use twr_engine::{targets, Engine, EngineConfig, EngineError, PlayId, Strategy};
use twr_rig::{Observes, Physics, RigParamError, RigParams, VirtualRig, DRIVE_CHANNELS};

use crate::error::{CaseError, StudyError};
use crate::framework::CaseId;
use crate::json::{f64_or_nan, vec_f64_or_nan};

/// The 5 Hz, 1 mm sine target (paper figures 12 and 13).
pub const SINE: &str = "sine";
/// The road target (paper figure 14).
pub const ROAD: &str = "road";
/// The built-in targets a study runs: the sine and the road, in that order.
pub const TARGETS: [&str; 2] = [SINE, ROAD];

/// TWR settings shared by every study's runs (the paper's, unless changed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwrSettings {
    /// Seed of the SI noise (and of the rig's noise where a study switches it on).
    pub seed: u64,
    /// Seed of the road target.
    pub target_seed: u64,
    /// Duration of the sine target, s (the paper's: 20).
    pub sine_s: f64,
    /// Duration of the road target, s (the paper's: 60).
    pub road_s: f64,
    /// Updates after the SI for `nonmodal`, `modal` and `modal-z` (the paper's: 8;
    /// `two-stage` always runs its 8 Z + 5 P).
    pub updates: usize,
}

impl Default for TwrSettings {
    fn default() -> Self {
        Self {
            seed: 1,
            target_seed: 7,
            sine_s: 20.0,
            road_s: 60.0,
            updates: 8,
        }
    }
}

impl TwrSettings {
    /// Refuses target durations shorter than their fades plus one second (sine: 1 s
    /// fades, at least 3 s; road: 2 s fades, at least 5 s) and a zero update count.
    pub fn validate(&self) -> Result<(), StudyError> {
        for (key, v, min) in [("sine_s", self.sine_s, 3.0), ("road_s", self.road_s, 5.0)] {
            if !(v.is_finite() && v >= min) {
                return Err(StudyError::Settings(format!(
                    "twr.{key} = {v}: the target duration must be at least {min} s (its fades and one second)"
                )));
            }
        }
        if self.updates == 0 {
            return Err(StudyError::Settings(
                "twr.updates = 0: at least one update after the SI".into(),
            ));
        }
        Ok(())
    }

    /// The engine settings of every study case: fixed update counts (divergence is
    /// recorded, not stopped on), the stroke limit, the SI seed.
    pub fn engine_config(&self) -> EngineConfig {
        let mut engine = EngineConfig::default();
        engine.iteration.stop_on_divergence = false;
        engine.iteration.updates = self.updates;
        engine.limits = DriveLimits::default();
        engine.seed = self.seed;
        engine
    }

    /// The target `name` (`sine` or `road`), channels `Z`, `P`.
    pub fn target(&self, name: &str) -> Result<Signals, StudyError> {
        match name {
            SINE => Ok(targets::sine(targets::FS, self.sine_s)),
            ROAD => Ok(targets::road(targets::FS, self.road_s, self.target_seed)),
            other => Err(unknown_target(other)),
        }
    }
}

/// The refusal of a target name.
pub fn unknown_target(name: &str) -> StudyError {
    StudyError::Settings(format!(
        "unknown target '{name}' (allowed: {})",
        TARGETS.join(", ")
    ))
}

/// Refuses an empty list, a repeated item or an item `valid` refuses (`what` names the
/// setting in the message).
pub fn check_list<T: PartialEq + std::fmt::Display>(
    what: &str,
    items: &[T],
    valid: impl Fn(&T) -> Result<(), StudyError>,
) -> Result<(), StudyError> {
    if items.is_empty() {
        return Err(StudyError::Settings(format!("{what}: give at least one")));
    }
    for (i, x) in items.iter().enumerate() {
        valid(x)?;
        if items[..i].contains(x) {
            return Err(StudyError::Settings(format!("{what}: '{x}' given twice")));
        }
    }
    Ok(())
}

/// Refuses a condition that is not a virtual-rig preset.
#[allow(clippy::ptr_arg)] // a check_list validator of Vec<String>
pub fn check_condition(name: &String) -> Result<(), StudyError> {
    RigParams::preset(name)
        .map(|_| ())
        .map_err(|source| StudyError::rig("condition", source))
}

/// Refuses a target other than `sine` and `road`.
#[allow(clippy::ptr_arg)] // a check_list validator of Vec<String>
pub fn check_target(name: &String) -> Result<(), StudyError> {
    if TARGETS.contains(&name.as_str()) {
        Ok(())
    } else {
        Err(unknown_target(name))
    }
}

/// The cases every study of the paper's cases spans: targets x conditions x
/// strategies, in the settings' order. Case ids start `TARGET/CONDITION/STRATEGY`;
/// a study may add parts after them (the robust study's variant and seed).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Grid<'a> {
    /// Targets (`sine`, `road`).
    pub targets: &'a [String],
    /// Shaker conditions (virtual-rig presets).
    pub conditions: &'a [String],
    /// Strategies.
    pub strategies: &'a [Strategy],
}

/// The first three parts of a case id of a [`Grid`].
pub(crate) struct GridParts<'a> {
    /// Target name.
    pub target: &'a str,
    /// Condition name.
    pub condition: &'a str,
    /// Strategy.
    pub strategy: Strategy,
}

impl<'a> Grid<'a> {
    /// The grid of `targets`, `conditions` and `strategies`.
    pub fn new(
        targets: &'a [String],
        conditions: &'a [String],
        strategies: &'a [Strategy],
    ) -> Self {
        Grid {
            targets,
            conditions,
            strategies,
        }
    }

    /// Refuses the TWR settings `twr` ([`TwrSettings::validate`]), then an empty or
    /// repeated list, an unknown target and a condition that is not a virtual-rig
    /// preset.
    pub fn validate(&self, twr: &TwrSettings) -> Result<(), StudyError> {
        twr.validate()?;
        check_list("targets", self.targets, check_target)?;
        check_list("conditions", self.conditions, check_condition)?;
        check_list("strategies", self.strategies, |_| Ok(()))
    }

    /// The parts `[target, condition, strategy]` of every case, in study order.
    pub fn cases(&self) -> impl Iterator<Item = [&'a str; 3]> + 'a {
        let Grid {
            targets,
            conditions,
            strategies,
        } = *self;
        targets.iter().flat_map(move |t| {
            conditions.iter().flat_map(move |c| {
                strategies
                    .iter()
                    .map(move |k| [t.as_str(), c.as_str(), k.name()])
            })
        })
    }

    /// The grid's parts of `parts` (an id's parts, `expected` naming all of them);
    /// the parts after the grid's are the study's own.
    pub fn parts<'p>(
        parts: &[&'p str],
        expected: &'static str,
    ) -> Result<GridParts<'p>, CaseError> {
        let [target, condition, strategy, ..] = *parts else {
            return Err(CaseError::NotAnId { expected });
        };
        if parts.len() != expected.split('/').count() {
            return Err(CaseError::NotAnId { expected });
        }
        Ok(GridParts {
            target,
            condition,
            strategy: strategy.parse()?,
        })
    }
}

/// What a case on the virtual table plays on: its target, the table of its condition
/// and a player on that table.
pub(crate) struct TableCase {
    /// The target (channels `Z`, `P`).
    pub target: Signals,
    /// The table's parameters.
    pub params: RigParams,
    /// A player on the table (noise of play `id` from stream `id.index()`).
    pub player: Box<dyn Player<Error = EngineError>>,
}

impl TableCase {
    /// The case of `parts` (of case `id`) with the TWR settings `tw` (whose seed
    /// seeds the rig's noise too), the physics bundle `physics` and `noise`.
    pub fn new(
        id: &CaseId,
        parts: &GridParts<'_>,
        tw: &TwrSettings,
        physics: Physics,
        noise: bool,
    ) -> Result<TableCase, StudyError> {
        let target = tw.target(parts.target)?;
        let params = condition_params(parts.condition, physics, noise)
            .map_err(|e| StudyError::case(id, e))?;
        let player = virtual_player(params.clone(), tw.seed)?;
        Ok(TableCase {
            target,
            params,
            player,
        })
    }

    /// The TWR case of `parts` on this table (`pitch_trace`: record the last update's
    /// pitch) and the player to run it on.
    pub fn case<'a>(
        &'a mut self,
        parts: &GridParts<'a>,
        pitch_trace: bool,
    ) -> (TwrCase<'a>, &'a mut dyn Player<Error = EngineError>) {
        let case = TwrCase {
            target_name: parts.target,
            target: &self.target,
            condition: parts.condition,
            strategy: parts.strategy,
            params: &self.params,
            pitch_trace,
        };
        (case, self.player.as_mut())
    }
}

/// The table of condition `condition` (a preset) with the physics bundle `physics`;
/// `noise` switches the noise on (it never switches a bundle's noise off).
pub fn condition_params(
    condition: &str,
    physics: Physics,
    noise: bool,
) -> Result<RigParams, RigParamError> {
    let mut p = RigParams::preset(condition)?;
    if physics != Physics::Linear {
        p.apply_physics(physics);
    }
    p.noise = p.noise || noise;
    Ok(p)
}

/// The pair's translation DOF, as the engine's pair space names it.
const Z: &str = PAIR_DOFS[0];
/// The pair's pitch DOF, as the engine's pair space names it.
const P: &str = PAIR_DOFS[1];

/// The monitor spaces every case records: the positions as the LVDTs sense them and
/// the true positions, each named as the rig's [`Observes`] is in files.
const MONITORS: [Observes; 2] = [Observes::Sensed, Observes::True];

/// The name of the monitor space of `observes` (its name in rig files).
pub(crate) fn monitor_space(observes: Observes) -> &'static str {
    observes.name()
}

/// The engine of `strategy` for the table of `params` (observed as its preset says:
/// true positions for E, sensed otherwise) and the target `target_zp`, monitoring Z
/// and P on the sensed and the true positions. Every study builds its engines here.
pub fn engine(
    strategy: Strategy,
    settings: &TwrSettings,
    params: &RigParams,
    target_zp: &Signals,
) -> Result<Engine, EngineError> {
    engine_with(strategy, settings, RobustConfig::plain(), params, target_zp)
}

/// [`engine`] with the robust mechanisms `robust` (the robust study's variants).
pub fn engine_with(
    strategy: Strategy,
    settings: &TwrSettings,
    robust: RobustConfig,
    params: &RigParams,
    target_zp: &Signals,
) -> Result<Engine, EngineError> {
    let mut cfg = settings.engine_config();
    cfg.robust = robust;
    let monitors = MONITORS.map(|o| (monitor_space(o), o.channels()));
    strategy.engine(
        cfg,
        DRIVE_CHANNELS,
        params.twr_observes.channels(),
        target_zp,
        &monitors,
    )
}

/// A player on the virtual rig of `params`: the noise of play `id` is drawn from
/// stream `id.index()` (what `twr run` does, so a study case equals a session run).
pub fn virtual_player(
    params: RigParams,
    seed: u64,
) -> Result<Box<dyn Player<Error = EngineError>>, StudyError> {
    let mut rig =
        VirtualRig::new(params, seed).map_err(|source| StudyError::rig("virtual rig", source))?;
    Ok(Box::new(FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, EngineError> {
            rig.set_plays(id.index());
            Ok(rig.play(d)?)
        },
    )))
}

/// A player on `rig` whose noise streams follow the order of its plays (the
/// calibration and hydraulics studies, which play other drives on the same seed first).
pub fn sequential_player(rig: VirtualRig) -> Box<dyn Player<Error = EngineError>> {
    let mut rig = rig;
    Box::new(FnPlayer(
        move |_: PlayId, d: &Signals| -> Result<Signals, EngineError> { Ok(rig.play(d)?) },
    ))
}

/// One update of a case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// Update number (1 = first drive).
    pub number: usize,
    /// DOFs the update changed, joined by `+` (e.g. `Z`, `P`, `Z+P`, `a1+a2`).
    pub dof: String,
    /// Z relative rms error as TWR observes, fraction.
    #[serde(deserialize_with = "f64_or_nan")]
    pub z_error: f64,
    /// P relative rms error (by the Z target rms) as TWR observes, fraction.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_error: f64,
}

/// The result of one TWR case (the paper study's case JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwrResult {
    /// `sine` or `road`.
    pub target: String,
    /// Shaker condition.
    pub condition: String,
    /// Strategy name.
    pub strategy: String,
    /// Z relative rms error after the last update, as TWR observes (fraction).
    #[serde(deserialize_with = "f64_or_nan")]
    pub z_error: f64,
    /// P relative rms error by the Z target rms after the last update, as TWR observes.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_error: f64,
    /// Z error on the true positions.
    #[serde(deserialize_with = "f64_or_nan")]
    pub z_error_true: f64,
    /// P error on the true positions.
    #[serde(deserialize_with = "f64_or_nan")]
    pub p_error_true: f64,
    /// Whether divergence was detected (some controlled DOF's error rising over
    /// consecutive updates of it).
    pub diverged: bool,
    /// Why the case stopped (`complete` for the full count).
    pub stop: String,
    /// Per update.
    pub iterations: Vec<Iteration>,
    /// The pitch response of the last update over one second in the middle of the
    /// record, for the sine target on condition F (the paper's figure 13); absent
    /// otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch_trace: Option<PitchTrace>,
    /// The rig's physics bundle (`linear`, `lab`), where the study varies it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physics: Option<String>,
    /// The update with the lowest combined error of the controlled DOFs (the drive a
    /// session hands over), where the study records it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_update: Option<usize>,
}

/// A short pitch time history: P = (o1 - o2)/2 of the observed channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PitchTrace {
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Time of the first sample from the start of the played drive, s.
    pub start_s: f64,
    /// P, m.
    #[serde(deserialize_with = "vec_f64_or_nan")]
    pub p_m: Vec<f64>,
}

/// P over one second in the middle of `response` (observed channels `obs`).
fn pitch_trace(response: &Signals, obs: [&str; 2]) -> Option<PitchTrace> {
    let a = response.by_name(obs[0]).ok()?;
    let b = response.by_name(obs[1]).ok()?;
    let fs = response.fs();
    let n = (fs.round() as usize).min(a.len());
    let start = (a.len() - n) / 2;
    Some(PitchTrace {
        fs_hz: fs,
        start_s: start as f64 / fs,
        p_m: (start..start + n).map(|i| 0.5 * (a[i] - b[i])).collect(),
    })
}

/// The study files' name of a stop reason (`limit: ...` names the first violation).
pub(crate) fn stop_name(s: Option<&StopReason>) -> String {
    match s {
        None => "none".into(),
        Some(StopReason::Complete) => "complete".into(),
        Some(StopReason::Goal { .. }) => "goal".into(),
        Some(StopReason::Diverged { .. }) => "diverged".into(),
        Some(StopReason::Limit { violations, .. }) => format!(
            "limit: {}",
            violations
                .first()
                .map(|v| v.to_string())
                .unwrap_or_default()
        ),
        Some(StopReason::MaxUpdates) => "max-updates".into(),
        Some(StopReason::Interrupted) => "interrupted".into(),
    }
}

/// What a TWR case is: which target, condition (the preset's name, for the record),
/// strategy and rig.
pub struct TwrCase<'a> {
    /// Target name (`sine`, `road`).
    pub target_name: &'a str,
    /// The target (channels `Z`, `P`).
    pub target: &'a Signals,
    /// Condition name.
    pub condition: &'a str,
    /// Strategy.
    pub strategy: Strategy,
    /// The rig's parameters (which positions TWR observes comes from them).
    pub params: &'a RigParams,
    /// Record the pitch of the last update ([`TwrResult::pitch_trace`]).
    pub pitch_trace: bool,
}

/// Runs `case` with `settings`, playing on `player` (a rig of `case.params`).
pub fn run_twr(
    case: &TwrCase<'_>,
    settings: &TwrSettings,
    player: &mut dyn Player<Error = EngineError>,
) -> Result<TwrResult, EngineError> {
    // The paper's files record the last update only.
    let mut r = run_twr_with(case, settings, RobustConfig::plain(), player)?;
    r.best_update = None;
    Ok(r)
}

/// [`run_twr`] with the robust mechanisms `robust`.
pub fn run_twr_with(
    case: &TwrCase<'_>,
    settings: &TwrSettings,
    robust: RobustConfig,
    player: &mut dyn Player<Error = EngineError>,
) -> Result<TwrResult, EngineError> {
    Ok(run_twr_repeat(case, settings, robust, player, false)?.0)
}

/// Z and P errors (fractions, as TWR observes) of the last update's drive played once
/// more: what a fixed drive's errors scatter by from play to play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repeat {
    /// Z relative rms error.
    pub z_error: f64,
    /// P relative rms error by the Z target rms.
    pub p_error: f64,
}

/// [`run_twr_with`], and with `repeat` the last played drive played once more (as the
/// update after the last, so on that update's noise) and its errors.
pub fn run_twr_repeat(
    case: &TwrCase<'_>,
    settings: &TwrSettings,
    robust: RobustConfig,
    player: &mut dyn Player<Error = EngineError>,
    repeat: bool,
) -> Result<(TwrResult, Option<Repeat>), EngineError> {
    let engine = engine_with(case.strategy, settings, robust, case.params, case.target)?;
    let mut rec = LastUpdate {
        inner: player,
        keep: repeat,
        last: None,
    };
    let out = run::run(&engine, &mut rec, &mut Quiet)?;
    let seen = seen_space(case.params);
    // Only a drive whose response the history records is repeated (a drive refused
    // by the limits is never played).
    let recorded = out.state.progress.history.last().map(|r| r.number);
    let again = match rec.last {
        Some((n, drive)) if Some(n) == recorded => {
            let resp = rec.inner.play(PlayId::Update(n + 1), &drive)?;
            let (_, _, _, monitors) = engine.evaluate(&resp)?;
            Some(Repeat {
                z_error: monitor_error(&monitors, seen, Z),
                p_error: monitor_error(&monitors, seen, P),
            })
        }
        _ => None,
    };
    Ok((result_of(case, &out), again))
}

/// The error of `dof` in the monitor space `space` (NaN when not monitored).
fn monitor_error(
    monitors: &BTreeMap<String, BTreeMap<String, f64>>,
    space: &str,
    dof: &str,
) -> f64 {
    monitors
        .get(space)
        .and_then(|m| m.get(dof))
        .copied()
        .unwrap_or(f64::NAN)
}

/// The monitor space of what TWR observes on `params`' rig.
fn seen_space(params: &RigParams) -> &'static str {
    monitor_space(params.twr_observes)
}

/// A player that remembers the last update it played (number and drive) when `keep`.
struct LastUpdate<'a> {
    inner: &'a mut dyn Player<Error = EngineError>,
    keep: bool,
    last: Option<(usize, Signals)>,
}

impl Player for LastUpdate<'_> {
    type Error = EngineError;
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, EngineError> {
        if let (true, PlayId::Update(n)) = (self.keep, id) {
            self.last = Some((n, drive.clone()));
        }
        self.inner.play(id, drive)
    }
}

/// The case JSON of a run's outcome.
fn result_of(case: &TwrCase<'_>, out: &run::Outcome) -> TwrResult {
    let observed = case.params.twr_observes.channels();
    let seen = seen_space(case.params);
    let h = &out.state.progress.history;
    let monitor = |r: &twr_engine::UpdateRecord, space: &str, dof: &str| -> f64 {
        monitor_error(&r.monitors, space, dof)
    };
    let iterations: Vec<Iteration> = h
        .iter()
        .map(|r| Iteration {
            number: r.number,
            dof: r.updated.join("+"),
            z_error: monitor(r, seen, Z),
            p_error: monitor(r, seen, P),
        })
        .collect();
    let last = |space: &str, dof: &str| h.last().map_or(f64::NAN, |r| monitor(r, space, dof));
    let truth = monitor_space(Observes::True);
    TwrResult {
        target: case.target_name.into(),
        condition: case.condition.into(),
        strategy: case.strategy.name().into(),
        z_error: last(seen, Z),
        p_error: last(seen, P),
        z_error_true: last(truth, Z),
        p_error_true: last(truth, P),
        diverged: out.state.progress.diverged_at.is_some(),
        stop: stop_name(out.stop()),
        iterations,
        pitch_trace: if case.pitch_trace {
            out.last_response
                .as_ref()
                .and_then(|r| pitch_trace(r, observed))
        } else {
            None
        },
        physics: None,
        best_update: out.state.progress.best,
    }
}
