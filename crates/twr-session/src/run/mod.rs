//! `twr run`: a TWR run persisted in a session folder as it proceeds, resumable.
//!
//! The folder's layout is [`crate::layout`]'s. One writer at a time: the session's
//! [`crate::lock::SessionLock`] is held by every command that writes it; a second one
//! is refused at once ([`SessionError::Locked`]).
//!
//! A new folder comes into being atomically: `config.toml`, `target.csv` and
//! `session.json` are written into `.twr-new-NAME-*` beside it, which is renamed into
//! place, so a kill at any moment leaves either no session or one that `resume`
//! finishes (from the identification on, with the same result). A user's configuration
//! is checked whole before anything is written ([`NewSession`] with [`Checks::User`],
//! [`RunConfig::validate`]). `session.json` records the configuration as the session
//! started: `resume` refuses a `config.toml` edited since, naming the key that changed,
//! unless the change is accepted (recorded there; the mechanism of offline sessions,
//! [`crate::config::change`]).
//!
//! Every file is written atomically (temporary file in the same folder, then rename);
//! `resume` removes the temporaries (`.twr-*.tmp`) an interrupted write left, and
//! refuses a file changed since the run wrote it (its SHA-256 in `index.json`, sealed),
//! naming the file; in a folder of an older twr (no index), a `state.json` or
//! `frf.json` that no run writes. An update is complete once its `response.csv` exists;
//! `resume` continues from the last complete update by the engine's pure step and gives
//! the same result as an uninterrupted run (the virtual rig seeds its noise per play).
//!
//! The player and the extra observer (a progress display) bring their own error types;
//! each must convert into [`SessionError`], which the run returns.

mod adapt;
mod resume;
mod state;
mod writer;

use std::path::Path;
use twr_core::{RigDescription, Signals};
use twr_engine::run::{self, Outcome};
use twr_engine::stepper::Stepper;

use crate::config::RunConfig;
use crate::error::SessionError;
use crate::folder::{build_prefix, check_new_folder, clear_earlier_session, Build, BuildKind};
use crate::layout::{CONFIG_FILE, RUN_RECORD, SPACE_FILE, TARGET_FILE};
use crate::lock::SessionLock;
use crate::schema::{ConfigRecord, RunIndex, Summary};
use crate::store::{csv_bytes, json_bytes, rename_durably, write_atomic};
use adapt::{SessionObserver, SessionPlayer};
pub use adapt::{SessionObserves, SessionPlays};
use writer::Writer;

pub use resume::{accept_config, config_change, resume_session, resume_session_observed};
pub use state::{check_progress, load_update_state};

/// Options of a session run.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Interrupt after this update is complete (a resumable stop; for tests and for
    /// stepping through a run).
    pub stop_after: Option<usize>,
    /// Resume with a `config.toml` edited since the session started (the change is
    /// recorded in `session.json`); without it such a file is refused, naming the key.
    pub accept_config_change: bool,
}

/// What a run produced: the engine's outcome and the session's summary.
pub type RunResult = Result<(Outcome, Summary), SessionError>;

/// Runs a new session into `dir` (created; files in it are overwritten), with the
/// checks the engine needs: the library's and the studies' way. `base`: folder of the
/// configuration file (relative paths).
pub fn run_session<P: SessionPlays + ?Sized>(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&RigDescription>,
    player: &mut P,
    opts: &SessionOptions,
) -> RunResult {
    let job = NewSession {
        cfg,
        base,
        dir,
        rig,
        opts,
        checks: Checks::Engine,
    };
    job.run(player, &mut run::Quiet)
}

/// How much a new session checks before it writes.
#[derive(Debug, Clone, Copy)]
pub enum Checks {
    /// What the engine needs (library callers, studies).
    Engine,
    /// For a configuration a user wrote: every key held to its range
    /// ([`RunConfig::validate`]) and, under the session's lock, the folder empty or
    /// absent unless `force`. Nothing is written before these checks pass.
    User {
        /// Write into a folder that holds files.
        force: bool,
    },
}

/// What `twr run` and `twr demo` tell a user whose `--out` already holds files.
const OCCUPIED_RUN: &str = "choose another --out, or pass --force to write into it";

/// Refuses `dir` as the `--out` of a new run ([`Checks::User`] checks again under
/// the session's lock): a file, or a folder that holds files unless `force`.
pub fn check_run_folder(dir: &Path, force: bool) -> Result<(), SessionError> {
    check_new_folder(dir, force, OCCUPIED_RUN)
}

/// A new session to run: the configuration, where, and how much to check.
#[derive(Debug, Clone, Copy)]
pub struct NewSession<'a> {
    /// The configuration.
    pub cfg: &'a RunConfig,
    /// The folder relative paths of the configuration are taken from.
    pub base: &'a Path,
    /// The session folder (created; an earlier session's files in it are replaced).
    pub dir: &'a Path,
    /// The rig's description (its channels, space and views), when it has one.
    pub rig: Option<&'a RigDescription>,
    /// Options of the run.
    pub opts: &'a SessionOptions,
    /// How much is checked before anything is written.
    pub checks: Checks,
}

impl NewSession<'_> {
    /// Runs the session, `extra` (e.g. a progress display) observing it beside the
    /// session's own persistence.
    pub fn run<P: SessionPlays + ?Sized, O: SessionObserves + ?Sized>(
        &self,
        player: &mut P,
        extra: &mut O,
    ) -> RunResult {
        let (cfg, dir) = (self.cfg, self.dir);
        let raw = cfg.load_target(self.base)?;
        let user = matches!(self.checks, Checks::User { .. });
        if user {
            cfg.validate_ranges(raw.fs())?;
        }
        let prepared = cfg.prepare(&raw, self.rig)?;
        if user {
            cfg.validate_prepared(&prepared)?;
        }
        // The procedure, and with it the identification drive, before the folder
        // exists: a drive over a limit is refused here (on its first play the run would
        // leave a folder behind).
        let stepper = Stepper::new(prepared.engine.clone())?;
        let explicit = cfg.explicit(self.rig)?;
        let text =
            toml::to_string(&explicit).map_err(crate::error::toml_at(&dir.join(CONFIG_FILE)))?;
        let _lock = SessionLock::acquire(dir)?;
        if let Checks::User { force } = self.checks {
            check_new_folder(dir, force, OCCUPIED_RUN)?;
        }
        create_session_dir(dir, text.as_bytes(), &prepared.target)?;
        let engine = prepared.engine;
        let index = index_definition(dir, &engine)?;
        let mut w = Writer {
            dir,
            engine: &engine,
            strategy: cfg.strategy.name(),
            report: None,
            stop_after: self.opts.stop_after,
            index: Some(index),
        };
        let out = run::drive(
            stepper,
            &mut SessionPlayer(player),
            &mut run::Tee(&mut w, &mut SessionObserver(extra)),
        )?;
        finish(&w, out)
    }
}

/// Writes the control space (the report maps the rig's channels to the DOFs with it,
/// any rig, not only the pair) and starts the folder's index with it and the target
/// (written with the folder: read back once).
fn index_definition(dir: &Path, engine: &twr_engine::Engine) -> Result<RunIndex, SessionError> {
    let space = json_bytes(engine.space(), SPACE_FILE)?;
    write_atomic(&dir.join(SPACE_FILE), &space)?;
    let target_path = dir.join(TARGET_FILE);
    let target = std::fs::read(&target_path).map_err(crate::error::io_at(&target_path))?;
    let mut index = RunIndex::default();
    index.record(SPACE_FILE, &space);
    index.record(TARGET_FILE, &target);
    index.save(dir)?;
    Ok(index)
}

/// Brings the session folder `dir` into being with its definition (`config.toml` and
/// `target.csv`): built under a temporary name beside it and renamed into place, so
/// that a kill at any moment leaves either no session or one `resume` can finish.
/// `session.json` records the configuration ([`ConfigRecord`]), so that `resume` sees
/// an edit. Into an existing folder (`--force`, or an empty one), an earlier
/// session's files are removed first ([`clear_earlier_session`]), and the target and
/// the record are moved in before the configuration (a folder with `config.toml`
/// always has them). Build folders left by killed runs are removed first (the caller
/// holds the lock).
fn create_session_dir(dir: &Path, config: &[u8], target: &Signals) -> Result<(), SessionError> {
    let build = Build::new(dir, &build_prefix(dir, BuildKind::Run))?;
    build.write(TARGET_FILE, &csv_bytes(target))?;
    let text = String::from_utf8_lossy(config);
    build.write(
        RUN_RECORD,
        &json_bytes(&ConfigRecord::new(&text, Some(dir)), RUN_RECORD)?,
    )?;
    build.write(CONFIG_FILE, config)?;
    if !dir.exists() {
        return build.finish(dir);
    }
    clear_earlier_session(dir)?;
    for f in [TARGET_FILE, RUN_RECORD, CONFIG_FILE] {
        rename_durably(&build.path().join(f), &dir.join(f))?;
    }
    Ok(())
}

/// The run's outcome, with the summary written once more.
fn finish(w: &Writer<'_>, out: Outcome) -> RunResult {
    let s = w.summary(&out.state)?;
    Ok((out, s))
}
