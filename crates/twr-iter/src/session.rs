//! Sessions: a TWR run persisted in a folder, resumable. The only module of this crate
//! that touches files; the numerical engine stays I/O-free behind [`crate::run`].
//!
//! The configuration is [`crate::config::RunConfig`].
//!
//! # Folder layout
//!
//! ```text
//! config.toml          the configuration as used (all defaults written out)
//! target.csv           the target (Z, P) as used
//! space.json           the control space (DOFs, t, drive map; as offline sessions)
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

pub use crate::config::{RigSpec, RunConfig, TargetSpec};
use crate::engine::{Action, Engine, Progress, State, StopReason, UpdateRecord};
use crate::ident::{FrfFile, SiReport};
use crate::run::{self, Observer, Player};
use crate::IterError;
use twr_core::RigDescription;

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
    strategy: String,
    report: Option<SiReport>,
    stop_after: Option<usize>,
}

impl Writer<'_> {
    fn dof_signals(&self, dof: &[Vec<f64>]) -> Result<Signals, IterError> {
        let sp = self.engine.space();
        let units = (0..sp.n_drive_dofs())
            .map(|k| sp.drive_dof_unit(k).to_string())
            .collect();
        Ok(Signals::new(
            self.engine.fs(),
            sp.drive_dofs.clone(),
            units,
            dof.to_vec(),
        )?)
    }

    fn summary(&self, state: &State) -> Result<Summary, IterError> {
        let report = self
            .report
            .as_ref()
            .expect("identified before the first update");
        let s = Summary::new(&self.strategy, report, &state.progress);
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
    rig: Option<&RigDescription>,
    player: &mut dyn Player,
    opts: &SessionOptions,
) -> Result<(run::Outcome, Summary), IterError> {
    run_session_observed(cfg, base, dir, rig, player, opts, &mut run::Quiet)
}

/// [`run_session`] with one more observer (e.g. a progress display) beside the
/// session's own persistence.
#[allow(clippy::too_many_arguments)]
pub fn run_session_observed(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&RigDescription>,
    player: &mut dyn Player,
    opts: &SessionOptions,
    extra: &mut dyn Observer,
) -> Result<(run::Outcome, Summary), IterError> {
    let raw = cfg.load_target(base)?;
    let prepared = cfg.prepare(&raw, rig)?;
    let explicit = cfg.explicit(rig)?;
    let text = toml::to_string(&explicit).map_err(|e| io_err(&dir.join("config.toml"), e))?;
    mkdir(dir)?;
    twr_formats::atomic::write_bytes_atomic(&dir.join("config.toml"), text.as_bytes())
        .map_err(|e| io_err(&dir.join("config.toml"), e))?;
    write_sig(&dir.join("target.csv"), &prepared.target)?;
    let engine = prepared.engine;
    // The control space, as offline sessions write it: the report maps the rig's
    // channels to the DOFs with it (any rig, not only the pair).
    write_json(&dir.join("space.json"), engine.space())?;
    let mut w = Writer {
        dir,
        engine: &engine,
        strategy: cfg.strategy.name(),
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
    let engine = cfg.engine(&target, None)?;
    let frf_path = dir.join("frf.json");
    if !frf_path.exists() {
        // Interrupted before the identification finished: start again.
        let mut w = Writer {
            dir,
            engine: &engine,
            strategy: cfg.strategy.name(),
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
        strategy: cfg.strategy.name(),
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
