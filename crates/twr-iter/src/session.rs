//! Sessions: a TWR run persisted in a folder, resumable. The only module of this crate
//! that touches files; the numerical engine stays I/O-free behind [`crate::run`].
//!
//! # Configuration (`twr run CONFIG.toml`)
//!
//! Every key has a default; unknown keys are errors. Paths are relative to the file.
//!
//! ```toml
//! strategy = "two-stage"   # nonmodal | modal | modal-z | two-stage
//! observe = "sensed"       # TWR observes the sensed LVDTs (a1, a2) or "true" (a1_true, a2_true)
//! seed = 1                 # seed of the SI noise (and of the virtual rig's noise)
//!
//! [rig]                    # neither preset nor file: preset F
//! preset = "F"             # B, C, D, E, E-prime, F; or `file = "rig.toml"`
//! noise = true             # optional: override the rig's noise switch
//!
//! [target]                 # neither builtin nor file: the built-in road
//! builtin = "road"         # sine | road; or `file = "target.csv"` (channels Z[,P] or a1,a2)
//! seed = 7                 # seed of the synthetic road
//!
//! [si]                     # see ident::SiConfig
//! band = [0.5, 100.0]
//! block = 2048
//! averages = 30
//!
//! [inverse]                # see inverse::InverseConfig
//! regularisation = { method = "truncated-svd", rel_threshold = 0.01 }
//!
//! [iteration]              # see engine::IterConfig
//! c1 = 0.8
//! c2 = 0.8
//! updates = 8
//!
//! [limits]                 # see limits::DriveLimits
//! displacement = 0.0127
//! ```
//!
//! # Folder layout
//!
//! ```text
//! config.toml          the configuration as used (all defaults written out)
//! target.csv           the target (Z, P) as used
//! si/drive.csv         SI drive (rig drive channels); si/response.csv; si/report.json
//! frf.json             the FRF of the controlled DOFs (ident::FrfFile)
//! update_NNN/          drive.csv (rig drive), drive_dofs.csv (DOF drives), state.json
//!                      (engine progress that proposed it), response.csv, metrics.json
//! summary.json         status, stop reason, best update, every update's errors
//! ```
//!
//! Every file is written atomically (temporary file in the same folder, then rename).
//! An update is complete once its `response.csv` exists; `resume` continues from the
//! last complete update by the engine's pure step and gives the same result as an
//! uninterrupted run (the virtual rig seeds its noise per play).

use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use twr_core::frf::Frf;
use twr_core::Signals;
use twr_formats::{read_signals, write_signals};

use crate::engine::{
    Action, Engine, EngineConfig, IterConfig, Progress, State, StopReason, UpdateRecord,
};
use crate::ident::{FrfFile, SiConfig, SiReport};
use crate::inverse::InverseConfig;
use crate::limits::DriveLimits;
use crate::robust::RobustConfig;
use crate::run::{self, Observer, Player};
use crate::strategy::Strategy;
use crate::{targets, IterError};

/// Which positions TWR observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Observe {
    /// The sensed LVDT positions `a1`, `a2` (what a real controller has; condition E').
    #[default]
    Sensed,
    /// The true positions `a1_true`, `a2_true` (condition E).
    True,
}

impl Observe {
    /// The observed channel names.
    pub fn channels(self) -> [&'static str; 2] {
        match self {
            Observe::Sensed => ["a1", "a2"],
            Observe::True => ["a1_true", "a2_true"],
        }
    }
}

/// Which rig to use (built by the caller: the engine only sees a [`Player`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSpec {
    /// A virtual-rig preset name (B, C, D, E, E-prime, F).
    pub preset: Option<String>,
    /// A virtual-rig parameter file (TOML), relative to the configuration file.
    pub file: Option<PathBuf>,
    /// Override the rig's sensor and hydraulic noise switch (the presets have it off).
    pub noise: Option<bool>,
}

impl Default for RigSpec {
    /// Neither preset nor file: the preset `F`.
    fn default() -> Self {
        Self {
            preset: None,
            file: None,
            noise: None,
        }
    }
}

impl RigSpec {
    /// The preset to use: the given one, or `F` when neither preset nor file is given.
    pub fn preset_or_default(&self) -> Option<&str> {
        match (&self.preset, &self.file) {
            (Some(p), _) => Some(p),
            (None, None) => Some("F"),
            (None, Some(_)) => None,
        }
    }
}

/// Which target to reproduce.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetSpec {
    /// A built-in target: `sine` or `road`.
    pub builtin: Option<String>,
    /// A time-history file (`.csv` or RPC III) with channels `Z` (and optionally `P`)
    /// or `a1`, `a2`, relative to the configuration file.
    pub file: Option<PathBuf>,
    /// Seed of the synthetic road.
    pub seed: u64,
}

impl Default for TargetSpec {
    /// Neither built-in nor file: the built-in road.
    fn default() -> Self {
        Self {
            builtin: None,
            file: None,
            seed: 7,
        }
    }
}

/// A `twr run` configuration (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Strategy.
    pub strategy: Strategy,
    /// Observed positions.
    pub observe: Observe,
    /// Seed of every random drive (and of the virtual rig's noise).
    pub seed: u64,
    /// The rig.
    pub rig: RigSpec,
    /// The target.
    pub target: TargetSpec,
    /// Identification.
    pub si: SiConfig,
    /// Inverse model.
    pub inverse: InverseConfig,
    /// Iteration.
    pub iteration: IterConfig,
    /// Drive limits.
    pub limits: DriveLimits,
    /// Robust mechanisms: a variant name (`"robust"`, the default; `"plain"` for the
    /// paper's algorithms) or a `[robust]` table (see `robust::RobustConfig`).
    #[serde(deserialize_with = "crate::robust::de_config")]
    pub robust: RobustConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            strategy: Strategy::TwoStage,
            observe: Observe::Sensed,
            seed: 1,
            rig: RigSpec::default(),
            target: TargetSpec::default(),
            si: SiConfig::default(),
            inverse: InverseConfig::default(),
            iteration: IterConfig::default(),
            limits: DriveLimits::default(),
            robust: RobustConfig::robust(),
        }
    }
}

impl RunConfig {
    /// Parses a configuration; `source` names the file in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, IterError> {
        toml::from_str(text).map_err(|e| IterError::Config(format!("{source}: {e}")))
    }

    /// Reads a configuration file.
    pub fn load(path: &Path) -> Result<Self, IterError> {
        let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The same configuration with its defaulted choices written out (preset `F`, the
    /// built-in road), so a session's `config.toml` says what ran.
    pub fn explicit(&self) -> RunConfig {
        let mut c = self.clone();
        if c.rig.preset.is_none() && c.rig.file.is_none() {
            c.rig.preset = Some("F".into());
        }
        if c.target.builtin.is_none() && c.target.file.is_none() {
            c.target.builtin = Some("road".into());
        }
        c
    }

    /// The engine settings.
    pub fn engine_config(&self) -> EngineConfig {
        EngineConfig {
            si: self.si.clone(),
            inverse: self.inverse.clone(),
            iteration: self.iteration.clone(),
            limits: self.limits.clone(),
            seed: self.seed,
            robust: self.robust,
        }
    }

    /// The target in Z, P (metres); file paths relative to `base`.
    pub fn load_target(&self, base: &Path) -> Result<Signals, IterError> {
        match (&self.target.builtin, &self.target.file) {
            (Some(_), Some(_)) => Err(IterError::Config(
                "target: give either `builtin` or `file`, not both".into(),
            )),
            (Some(name), None) => targets::builtin(name, self.target.seed),
            (None, Some(file)) => {
                let path = base.join(file);
                let s = read_signals(&path, None).map_err(|e| IterError::Io {
                    path: path.display().to_string(),
                    message: e.to_string(),
                })?;
                target_zp(&s).map_err(|e| IterError::Config(format!("{}: {e}", path.display())))
            }
            (None, None) => targets::builtin("road", self.target.seed),
        }
    }

    /// The engine for `target` (Z, P), with monitors on the sensed and true positions.
    pub fn engine(&self, target: &Signals) -> Result<Engine, IterError> {
        self.strategy.engine(
            self.engine_config(),
            ["a1", "a2"],
            self.observe.channels(),
            target,
            &[("sensed", ["a1", "a2"]), ("true", ["a1_true", "a2_true"])],
        )
    }
}

/// A `Z`, `P` target from a file's channels: `Z` (with `P`, or zero pitch), or `a1`, `a2`.
pub fn target_zp(s: &Signals) -> Result<Signals, IterError> {
    let n = s.len();
    let (z, p) = if let Some(zi) = s.index_of("Z") {
        let p = s
            .index_of("P")
            .map_or(vec![0.0; n], |i| s.channel(i).to_vec());
        (s.channel(zi).to_vec(), p)
    } else if let (Some(a), Some(b)) = (s.index_of("a1"), s.index_of("a2")) {
        let (a, b) = (s.channel(a), s.channel(b));
        (
            a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect(),
            a.iter().zip(b).map(|(x, y)| 0.5 * (x - y)).collect(),
        )
    } else {
        return Err(IterError::Config(format!(
            "target channels [{}]: need Z (and optionally P) or a1 and a2",
            s.names().join(", ")
        )));
    };
    Ok(Signals::new(
        s.fs(),
        vec!["Z".into(), "P".into()],
        vec!["m".into(), "m".into()],
        vec![z, p],
    )?)
}

/// Session state on disk, summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Strategy name.
    pub strategy: String,
    /// `running` (resumable) or `stopped`.
    pub status: String,
    /// Why it stopped.
    pub stop: Option<StopReason>,
    /// Updates played.
    pub updates: usize,
    /// Update with the lowest combined error (its folder holds the best drive).
    pub best: Option<usize>,
    /// First update at which divergence was detected.
    pub diverged_at: Option<usize>,
    /// The SI report.
    pub si: SiReport,
    /// Every update's record.
    pub history: Vec<UpdateRecord>,
}

impl Summary {
    /// The summary of a session whose engine progress is `p`.
    pub fn new(strategy: &str, report: &SiReport, p: &Progress) -> Self {
        Self {
            strategy: strategy.into(),
            status: if matches!(p.stop, None | Some(StopReason::Interrupted)) {
                "running".into()
            } else {
                "stopped".into()
            },
            stop: p.stop.clone(),
            updates: p.history.len(),
            best: p.best,
            diverged_at: p.diverged_at,
            si: report.clone(),
            history: p.history.clone(),
        }
    }
}

/// Options of a session run.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Interrupt after this update is complete (a resumable stop; for tests and for
    /// stepping through a run).
    pub stop_after: Option<usize>,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> IterError {
    IterError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), IterError> {
    let text = serde_json::to_string_pretty(v).map_err(|e| io_err(path, e))?;
    twr_formats::atomic::write_bytes_atomic(path, text.as_bytes()).map_err(|e| io_err(path, e))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, IterError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, e))
}

fn write_sig(path: &Path, s: &Signals) -> Result<(), IterError> {
    write_signals(path, s).map_err(|e| io_err(path, e))
}

fn read_sig(path: &Path) -> Result<Signals, IterError> {
    read_signals(path, None).map_err(|e| io_err(path, e))
}

fn mkdir(path: &Path) -> Result<(), IterError> {
    std::fs::create_dir_all(path).map_err(|e| io_err(path, e))
}

/// Folder of update `n`.
pub fn update_dir(dir: &Path, n: usize) -> PathBuf {
    dir.join(format!("update_{n:03}"))
}

/// Writes the session files as the run proceeds.
struct Writer<'a> {
    dir: &'a Path,
    engine: &'a Engine,
    strategy: Strategy,
    report: Option<SiReport>,
    stop_after: Option<usize>,
}

impl Writer<'_> {
    fn dof_signals(&self, dof: &[Vec<f64>]) -> Result<Signals, IterError> {
        let sp = self.engine.space();
        Ok(Signals::new(
            self.engine.fs(),
            sp.dofs.clone(),
            sp.units.clone(),
            dof.to_vec(),
        )?)
    }

    fn summary(&self, state: &State) -> Result<Summary, IterError> {
        let report = self
            .report
            .as_ref()
            .expect("identified before the first update");
        let s = Summary::new(self.strategy.name(), report, &state.progress);
        write_json(&self.dir.join("summary.json"), &s)?;
        Ok(s)
    }
}

impl Observer for Writer<'_> {
    fn si(&mut self, pass: usize, drive: &Signals, response: &Signals) -> Result<(), IterError> {
        let d = self.dir.join("si");
        mkdir(&d)?;
        let sfx = if pass == 0 {
            String::new()
        } else {
            format!("_refine{pass}")
        };
        write_sig(&d.join(format!("drive{sfx}.csv")), drive)?;
        write_sig(&d.join(format!("response{sfx}.csv")), response)
    }

    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), IterError> {
        write_json(&self.dir.join("si").join("report.json"), report)?;
        write_json(&self.dir.join("frf.json"), &FrfFile::from_frf(frf))?;
        self.report = Some(report.clone());
        Ok(())
    }

    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), IterError> {
        let d = update_dir(self.dir, state.progress.update);
        mkdir(&d)?;
        // A leftover response of an interrupted earlier attempt is stale.
        let _ = std::fs::remove_file(d.join("response.csv"));
        write_sig(&d.join("drive.csv"), drive)?;
        write_sig(&d.join("drive_dofs.csv"), &self.dof_signals(&state.drive)?)?;
        write_json(&d.join("state.json"), &state.progress)
    }

    fn played(&mut self, state: &State, response: &Signals) -> Result<(), IterError> {
        write_sig(
            &update_dir(self.dir, state.progress.update).join("response.csv"),
            response,
        )
    }

    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, IterError> {
        let rec = state
            .progress
            .history
            .last()
            .expect("a step records its update");
        write_json(&update_dir(self.dir, rec.number).join("metrics.json"), rec)?;
        self.summary(state)?;
        Ok(match self.stop_after {
            Some(k) if rec.number >= k => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        })
    }
}

/// Runs a new session into `dir` (created; files in it are overwritten). `base`:
/// folder of the configuration file (relative paths).
pub fn run_session(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    player: &mut dyn Player,
    opts: &SessionOptions,
) -> Result<(run::Outcome, Summary), IterError> {
    run_session_observed(cfg, base, dir, player, opts, &mut run::Quiet)
}

/// [`run_session`] with one more observer (e.g. a progress display) beside the
/// session's own persistence.
pub fn run_session_observed(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    player: &mut dyn Player,
    opts: &SessionOptions,
    extra: &mut dyn Observer,
) -> Result<(run::Outcome, Summary), IterError> {
    mkdir(dir)?;
    let target = cfg.load_target(base)?;
    let text = toml::to_string(&cfg.explicit()).map_err(|e| io_err(&dir.join("config.toml"), e))?;
    twr_formats::atomic::write_bytes_atomic(&dir.join("config.toml"), text.as_bytes())
        .map_err(|e| io_err(&dir.join("config.toml"), e))?;
    write_sig(&dir.join("target.csv"), &target)?;
    let engine = cfg.engine(&target)?;
    let mut w = Writer {
        dir,
        engine: &engine,
        strategy: cfg.strategy,
        report: None,
        stop_after: opts.stop_after,
    };
    let out = run::run(&engine, player, &mut run::Tee(&mut w, extra))?;
    finish(&w, out)
}

fn finish(w: &Writer<'_>, out: run::Outcome) -> Result<(run::Outcome, Summary), IterError> {
    let s = w.summary(&out.state)?;
    Ok((out, s))
}

/// Continues the session in `dir` from its last complete update.
pub fn resume_session(
    dir: &Path,
    player: &mut dyn Player,
    opts: &SessionOptions,
) -> Result<(run::Outcome, Summary), IterError> {
    resume_session_observed(dir, player, opts, &mut run::Quiet)
}

/// [`resume_session`] with one more observer beside the session's persistence.
pub fn resume_session_observed(
    dir: &Path,
    player: &mut dyn Player,
    opts: &SessionOptions,
    extra: &mut dyn Observer,
) -> Result<(run::Outcome, Summary), IterError> {
    let cfg = RunConfig::load(&dir.join("config.toml"))?;
    let target = read_sig(&dir.join("target.csv"))?;
    let engine = cfg.engine(&target)?;
    let frf_path = dir.join("frf.json");
    if !frf_path.exists() {
        // Interrupted before the identification finished: start again.
        let mut w = Writer {
            dir,
            engine: &engine,
            strategy: cfg.strategy,
            report: None,
            stop_after: opts.stop_after,
        };
        let out = run::run(&engine, player, &mut run::Tee(&mut w, &mut *extra))?;
        return finish(&w, out);
    }
    let frf = read_json::<FrfFile>(&frf_path)?.to_frf()?;
    let report: SiReport = read_json(&dir.join("si").join("report.json"))?;
    let inv = engine.inverse_for(&frf, &report)?;
    let mut w = Writer {
        dir,
        engine: &engine,
        strategy: cfg.strategy,
        report: Some(report.clone()),
        stop_after: opts.stop_after,
    };
    // The last update folder with a proposal.
    let mut last = 0;
    while update_dir(dir, last + 1).join("state.json").exists() {
        last += 1;
    }
    if last == 0 {
        let (state, action) = engine.start(&inv)?;
        let out = run::iterate(
            &engine,
            &inv,
            frf,
            report,
            state,
            action,
            None,
            player,
            &mut run::Tee(&mut w, &mut *extra),
        )?;
        return finish(&w, out);
    }
    let d = update_dir(dir, last);
    let progress: Progress = read_json(&d.join("state.json"))?;
    let drive = read_sig(&d.join("drive_dofs.csv"))?.into_data();
    let best_drive = match progress.best {
        Some(b) => Some(read_sig(&update_dir(dir, b).join("drive_dofs.csv"))?.into_data()),
        None => None,
    };
    let state = State {
        progress,
        drive,
        best_drive,
    };
    let resp_path = d.join("response.csv");
    let (state, action, last_response) = if resp_path.exists() {
        let resp = read_sig(&resp_path)?;
        let (s, a) = engine.step(&inv, &state, &resp)?;
        if let ControlFlow::Break(()) = w.stepped(&s)? {
            let mut s = s;
            if !matches!(a, Action::Stop(_)) {
                s.progress.stop = Some(StopReason::Interrupted);
            }
            let out = run::Outcome {
                frf,
                report,
                state: s,
                last_response: Some(resp),
            };
            return finish(&w, out);
        }
        (s, a, Some(resp))
    } else {
        let drive = read_sig(&d.join("drive.csv"))?;
        let a = Action::Play {
            update: last,
            drive,
        };
        (state, a, None)
    };
    let out = run::iterate(
        &engine,
        &inv,
        frf,
        report,
        state,
        action,
        last_response,
        player,
        &mut run::Tee(&mut w, extra),
    )?;
    finish(&w, out)
}
