//! The paper's simulation study (section 5): shaker conditions x strategies x targets,
//! with the paper's iteration counts, cases in parallel.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use twr_core::Signals;

use crate::engine::{EngineConfig, StopReason};
use crate::limits::DriveLimits;
use crate::run::{self, Player, Quiet};
use crate::strategy::Strategy;
use crate::{targets, IterError};

/// The paper's shaker conditions, in its order.
pub const CONDITIONS: [&str; 6] = ["B", "C", "D", "E", "E-prime", "F"];

/// The two targets.
pub const TARGETS: [&str; 2] = ["sine", "road"];

/// One case of the study.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Case {
    /// `sine` or `road`.
    pub target: String,
    /// Shaker condition (B, C, D, E, E-prime, F).
    pub condition: String,
    /// Strategy.
    pub strategy: Strategy,
}

/// Which positions TWR observes in a condition: the true ones in E, else the sensed.
pub fn observe_for(condition: &str) -> &'static str {
    if condition == "E" {
        "true"
    } else {
        "sensed"
    }
}

/// The virtual rig's channels of a view.
fn view_channels(view: &str) -> [&'static str; 2] {
    if view == "true" {
        ["a1_true", "a2_true"]
    } else {
        ["a1", "a2"]
    }
}

/// Every case of the paper's study (2 targets x 6 conditions x 4 strategies).
pub fn paper_cases() -> Vec<Case> {
    let mut out = Vec::new();
    for t in TARGETS {
        for c in CONDITIONS {
            for s in Strategy::ALL {
                out.push(Case {
                    target: t.into(),
                    condition: c.into(),
                    strategy: s,
                });
            }
        }
    }
    out
}

/// Settings of the study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudyConfig {
    /// Engine settings shared by every case (fixed counts: divergence is recorded, not
    /// stopped on).
    pub engine: EngineConfig,
    /// Seed of the road target.
    pub target_seed: u64,
    /// Duration of the sine target, s.
    pub sine_s: f64,
    /// Duration of the road target, s.
    pub road_s: f64,
}

impl Default for StudyConfig {
    fn default() -> Self {
        let mut engine = EngineConfig::default();
        engine.iteration.stop_on_divergence = false;
        engine.iteration.updates = 8;
        engine.limits = DriveLimits::default();
        engine.seed = 1;
        Self {
            engine,
            target_seed: 7,
            sine_s: 20.0,
            road_s: 60.0,
        }
    }
}

/// One update of a case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// Update number (1 = first drive).
    pub number: usize,
    /// DOFs the update changed, joined by `+` (e.g. `Z`, `P`, `Z+P`, `a1+a2`).
    pub dof: String,
    /// Z relative rms error as TWR observes, fraction.
    pub z_error: f64,
    /// P relative rms error (by the Z target rms) as TWR observes, fraction.
    pub p_error: f64,
}

/// Result of one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// `sine` or `road`.
    pub target: String,
    /// Shaker condition.
    pub condition: String,
    /// Strategy name.
    pub strategy: String,
    /// Z relative rms error after the last update, as TWR observes (fraction).
    pub z_error: f64,
    /// P relative rms error by the Z target rms after the last update, as TWR observes.
    pub p_error: f64,
    /// Z error on the true positions.
    pub z_error_true: f64,
    /// P error on the true positions.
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
}

/// A short pitch time history: P = (o1 - o2)/2 of the observed channels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PitchTrace {
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Time of the first sample from the start of the played drive, s.
    pub start_s: f64,
    /// P, m.
    pub p_m: Vec<f64>,
}

/// The case whose pitch the paper shows in figure 13.
fn wants_pitch_trace(case: &Case) -> bool {
    case.target == "sine" && case.condition == "F"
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

/// All results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    /// One per case.
    pub cases: Vec<CaseResult>,
}

impl StudyResult {
    /// The case of `target`, `condition`, `strategy`.
    pub fn get(&self, target: &str, condition: &str, strategy: Strategy) -> Option<&CaseResult> {
        self.cases.iter().find(|c| {
            c.target == target && c.condition == condition && c.strategy == strategy.name()
        })
    }
}

/// The target of a case (Z, P).
pub fn target(name: &str, cfg: &StudyConfig) -> Result<Signals, IterError> {
    match name {
        "sine" => Ok(targets::sine(targets::FS, cfg.sine_s)),
        "road" => Ok(targets::road(targets::FS, cfg.road_s, cfg.target_seed)),
        other => targets::builtin(other, cfg.target_seed),
    }
}

fn stop_name(s: Option<&StopReason>) -> String {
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

/// Runs one case; `player` plays on the case's rig.
pub fn run_case(
    case: &Case,
    cfg: &StudyConfig,
    target_zp: &Signals,
    player: &mut dyn Player,
) -> Result<CaseResult, IterError> {
    let observe = observe_for(&case.condition);
    let engine = case.strategy.engine(
        cfg.engine.clone(),
        ["a1", "a2"],
        view_channels(observe),
        target_zp,
        &[("sensed", ["a1", "a2"]), ("true", ["a1_true", "a2_true"])],
    )?;
    let out = run::run(&engine, player, &mut Quiet)?;
    let seen = observe;
    let h = &out.state.progress.history;
    let iterations: Vec<Iteration> = h
        .iter()
        .map(|r| Iteration {
            number: r.number,
            dof: r.updated.join("+"),
            z_error: r.monitors[seen]["Z"],
            p_error: r.monitors[seen]["P"],
        })
        .collect();
    let last = h.last();
    let m = |space: &str, dof: &str| last.map_or(f64::NAN, |r| r.monitors[space][dof]);
    Ok(CaseResult {
        target: case.target.clone(),
        condition: case.condition.clone(),
        strategy: case.strategy.name().into(),
        z_error: m(seen, "Z"),
        p_error: m(seen, "P"),
        z_error_true: m("true", "Z"),
        p_error_true: m("true", "P"),
        diverged: out.state.progress.diverged_at.is_some(),
        stop: stop_name(out.stop()),
        iterations,
        pitch_trace: if wants_pitch_trace(case) {
            out.last_response
                .as_ref()
                .and_then(|r| pitch_trace(r, view_channels(observe)))
        } else {
            None
        },
    })
}

/// Runs `cases` in parallel; `make_player(condition)` builds a player on that
/// condition's rig (one per case).
pub fn run_study<F>(
    cases: &[Case],
    cfg: &StudyConfig,
    make_player: F,
) -> Result<StudyResult, IterError>
where
    F: Fn(&str) -> Result<Box<dyn Player>, IterError> + Sync,
{
    run_study_with(cases, cfg, make_player, |_| {})
}

/// [`run_study`], calling `done` as each case finishes (in completion order, from the
/// worker threads: e.g. to advance a progress bar).
pub fn run_study_with<F, D>(
    cases: &[Case],
    cfg: &StudyConfig,
    make_player: F,
    done: D,
) -> Result<StudyResult, IterError>
where
    F: Fn(&str) -> Result<Box<dyn Player>, IterError> + Sync,
    D: Fn(&CaseResult) + Sync,
{
    let mut tgts = Vec::new();
    for t in TARGETS {
        if cases.iter().any(|c| c.target == t) {
            tgts.push((t.to_string(), target(t, cfg)?));
        }
    }
    let results: Result<Vec<CaseResult>, IterError> = cases
        .par_iter()
        .map(|c| {
            let t = tgts
                .iter()
                .find(|(n, _)| *n == c.target)
                .map(|(_, s)| s)
                .ok_or_else(|| IterError::Config(format!("unknown target '{}'", c.target)))?;
            let mut p = make_player(&c.condition)?;
            let r = run_case(c, cfg, t, p.as_mut()).map_err(|e| {
                IterError::Numerics(format!(
                    "case {} {} {}: {e}",
                    c.target, c.condition, c.strategy
                ))
            })?;
            done(&r);
            Ok(r)
        })
        .collect();
    Ok(StudyResult { cases: results? })
}
