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
//!                      (engine progress that proposed it), tracked.csv (the residual
//!                      predicted for the drive, with robust.line_gain.track, from the
//!                      second update), response.csv, metrics.json
//! summary.json         status, stop reason, best update, every update's errors
//! session.json         the configuration as the session started, and the changes
//!                      accepted on resume since (crate::recorded::ConfigRecord)
//! run.json             the command and twr version that wrote it, its elapsed time and
//!                      finish date (RunInfo; the only file that depends on the clock)
//! index.json           the SHA-256 of every file above written once (crate::run_index)
//! ```
//!
//! One writer at a time: [`SessionLock`] (an OS lock on `.NAME.twr-lock` beside the
//! folder, naming its holder) is held by every command that writes a session; a second
//! one is refused at once ([`IterError::Locked`]).
//!
//! A new folder comes into being atomically: `config.toml` and `target.csv` are written
//! into `.twr-new-NAME-*` beside it, which is renamed into place, so a kill at any moment
//! leaves either no session or one that `resume` finishes (from the identification on,
//! with the same result). A user's configuration is checked whole before anything is
//! written ([`run_user_session`], [`RunConfig::validate`]). `session.json` records the
//! configuration as the session started: `resume` refuses a `config.toml` edited since,
//! naming the key that changed, unless the change is accepted (recorded there; the
//! mechanism of offline sessions, [`crate::recorded`]).
//!
//! Every file is written atomically (temporary file in the same folder, then rename);
//! `resume` removes the temporaries (`.twr-*.tmp`) an interrupted write left, and refuses
//! a file changed since the run wrote it (its SHA-256 in `index.json`, sealed), naming
//! the file; in a folder of an older twr (no index), a `state.json` or `frf.json` that
//! no run writes.
//! An update is complete once its `response.csv` exists; `resume` continues from the
//! last complete update by the engine's pure step and gives the same result as an
//! uninterrupted run (the virtual rig seeds its noise per play).

use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};
use twr_core::frf::Frf;
use twr_core::Signals;
use twr_formats::{read_signals, write_signals};

pub use crate::config::{RigSpec, RunConfig, TargetSpec};
use crate::engine::{Action, Engine, Progress, State, StopReason, UpdateRecord};
use crate::ident::{FrfFile, SiReport};
use crate::recorded::{self, ConfigRecord, RUN_RECORD};
use crate::run::{self, Observer, Player};
use crate::run_index::RunIndex;
use crate::stepper::Stepper;
use crate::{io_err, IterError};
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

/// `run.json`: which command and version of twr wrote a session, and how long it took.
/// Kept apart from `summary.json`, which must not depend on the wall clock (a resumed
/// session's summary equals an uninterrupted one's byte for byte).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// twr's version.
    pub twr_version: String,
    /// The command (`twr run`, `twr run --resume`, `twr demo`).
    pub command: String,
    /// Wall-clock time of the command, s.
    pub elapsed_s: f64,
    /// When it finished, s since the Unix epoch (for machines).
    pub finished_unix_s: u64,
    /// The same instant as an RFC 3339 UTC date (for people; absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finished_utc: Option<String>,
}

impl RunInfo {
    /// The record of `command` (twr `version`) that took `elapsed_s` and finished at
    /// `finished`.
    pub fn new(version: &str, command: &str, elapsed_s: f64, finished: SystemTime) -> Self {
        let unix = finished
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Self {
            twr_version: version.into(),
            command: command.into(),
            // To the millisecond: the file is read by people.
            elapsed_s: (elapsed_s * 1000.0).round() / 1000.0,
            finished_unix_s: unix,
            finished_utc: Some(utc(unix)),
        }
    }

    /// The finish time as `YYYY-MM-DD HH:MM:SS UTC`.
    pub fn finished(&self) -> String {
        utc(self.finished_unix_s)
    }
}

/// `unix` (s since the epoch) as `YYYY-MM-DD HH:MM:SS UTC`.
fn utc(unix: u64) -> String {
    let t = UNIX_EPOCH + std::time::Duration::from_secs(unix);
    humantime::format_rfc3339_seconds(t)
        .to_string()
        .replacen('T', " ", 1)
        .replace('Z', " UTC")
}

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
    read_signals(path, None).map_err(IterError::from)
}

fn mkdir(path: &Path) -> Result<(), IterError> {
    std::fs::create_dir_all(path).map_err(|e| io_err(path, e))
}

// ---------------------------------------------------------------------------------
// One writer per session folder.

/// Suffix of the lock file kept beside a session folder (`.NAME.twr-lock`).
pub const LOCK_SUFFIX: &str = ".twr-lock";

/// The lock file of session folder `dir`: `.NAME.twr-lock` beside it, so that a folder
/// that does not exist yet (being built under a temporary name) can be locked too, and
/// the folder's own contents are only the session's. The file is never removed
/// (removing a lock file races with a process about to lock it).
pub fn lock_path(dir: &Path) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".into());
    parent_of(dir).join(format!(".{name}{LOCK_SUFFIX}"))
}

/// The folder `dir` is in (`.` for a bare name).
pub(crate) fn parent_of(dir: &Path) -> PathBuf {
    match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// An exclusive OS lock (`flock`/`LockFileEx` through [`std::fs::File::try_lock`]) on
/// one session folder, held while a command writes it: `twr run`, `run --resume`,
/// `session init` and `session next`. A second writer is refused at once with
/// [`IterError::Locked`], naming the holder's pid and command line, which the holder
/// writes into the lock file. The OS releases the lock when the holder exits, however
/// it ends (a SIGKILL included), so a stale lock never blocks a session.
#[derive(Debug)]
pub struct SessionLock {
    file: std::fs::File,
    path: PathBuf,
}

impl SessionLock {
    /// Takes the lock of `dir` (creating the folder it is in, if needed) or refuses.
    pub fn acquire(dir: &Path) -> Result<Self, IterError> {
        use std::io::{Read, Seek, Write};
        let path = lock_path(dir);
        let parent = parent_of(dir);
        std::fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(IterError::Locked {
                    dir: dir.display().to_string(),
                    holder: if holder.is_empty() {
                        "a twr process that is just starting".into()
                    } else {
                        holder.to_string()
                    },
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io_err(&path, e)),
        }
        let me = format!("pid {}: {}", std::process::id(), command_line());
        file.set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|_| file.flush())
            .map_err(|e| io_err(&path, e))?;
        Ok(Self { file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for SessionLock {
    fn drop(&mut self) {
        // The holder's line is cleared before the lock is released; closing the file
        // releases it in any case.
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
    }
}

/// This process's command line, as the lock file names its holder.
fn command_line() -> String {
    let args: Vec<String> = std::env::args().collect();
    let mut line = args.join(" ");
    if let Some(first) = args.first() {
        // The program's own name, not its build path.
        let name = Path::new(first)
            .file_name()
            .map_or(first.clone(), |n| n.to_string_lossy().into_owned());
        line = std::iter::once(name)
            .chain(args.iter().skip(1).cloned())
            .collect::<Vec<_>>()
            .join(" ");
    }
    line
}

/// Refuses an update's `state.json` (at `path`) that does not belong to update
/// `number`: an edited or misplaced file, which would make the session write the wrong
/// update folders.
pub fn check_progress(path: &Path, number: usize, p: &Progress) -> Result<(), IterError> {
    let consistent = p.update == number
        && p.history.len() < number
        && p.best.is_none_or(|b| b >= 1 && b < number)
        && p.history.iter().enumerate().all(|(i, r)| r.number == i + 1);
    if consistent {
        return Ok(());
    }
    Err(IterError::Refused(format!(
        "{}: \"update\": {}, {} history records, best {:?}: not the state of update {number} (edited or moved); restore the file twr wrote",
        path.display(),
        p.update,
        p.history.len(),
        p.best
    )))
}

/// The engine state that proposed update `number`, from its folder: `state.json`,
/// `drive_dofs.csv`, the best update's `drive_dofs.csv` and, when the state tracks
/// the residual (`robust.line_gain.track`), `tracked.csv`.
pub(crate) fn load_update_state(dir: &Path, number: usize) -> Result<State, IterError> {
    let d = update_dir(dir, number);
    let progress: Progress = read_json(&d.join("state.json"))?;
    check_progress(&d.join("state.json"), number, &progress)?;
    let drive = read_sig(&d.join("drive_dofs.csv"))?.into_data();
    let best_drive = match progress.best {
        Some(b) => Some(read_sig(&update_dir(dir, b).join("drive_dofs.csv"))?.into_data()),
        None => None,
    };
    let tracked = match &progress.tracked_var {
        Some(var) => {
            let path = d.join(TRACKED_FILE);
            if !path.exists() {
                return Err(IterError::Refused(format!(
                    "{}: missing, and {} tracks a residual for this drive (robust.line_gain.track); restore the file twr wrote",
                    path.display(),
                    d.join("state.json").display()
                )));
            }
            let t = read_sig(&path)?.into_data();
            let len = drive.first().map_or(0, Vec::len);
            if t.len() != var.len() || t.iter().any(|c| c.len() != len) {
                return Err(IterError::Refused(format!(
                    "{}: {} channels of {} samples, the state tracks {} DOFs over {len} samples (edited or moved); restore the file twr wrote",
                    path.display(),
                    t.len(),
                    t.first().map_or(0, Vec::len),
                    var.len()
                )));
            }
            Some(t)
        }
        None => None,
    };
    Ok(State {
        progress,
        drive,
        best_drive,
        tracked,
    })
}

/// The file of an update folder holding the residual predicted for its drive (with
/// `robust.line_gain.track`).
pub(crate) const TRACKED_FILE: &str = "tracked.csv";

/// Folder of update `n`.
pub fn update_dir(dir: &Path, n: usize) -> PathBuf {
    dir.join(update_name(n))
}

/// Name of the folder of update `n` (`update_NNN`).
fn update_name(n: usize) -> String {
    format!("update_{n:03}")
}

/// Writes the session files as the run proceeds.
struct Writer<'a> {
    dir: &'a Path,
    engine: &'a Engine,
    strategy: String,
    report: Option<SiReport>,
    stop_after: Option<usize>,
    /// The folder's index (`None`: a folder of an older twr, resumed without one).
    index: Option<RunIndex>,
}

impl Writer<'_> {
    /// Writes `s` as CSV to `rel` (relative to the folder) and records it in the index.
    fn put_sig(&mut self, rel: &str, s: &Signals) -> Result<(), IterError> {
        self.put(rel, &crate::offline::csv_bytes(s))
    }

    /// Writes `v` as JSON to `rel` and records it in the index.
    fn put_json<T: Serialize>(&mut self, rel: &str, v: &T) -> Result<(), IterError> {
        self.put(rel, &crate::offline::json_bytes(v, rel)?)
    }

    fn put(&mut self, rel: &str, bytes: &[u8]) -> Result<(), IterError> {
        let path = self.dir.join(rel);
        twr_formats::atomic::write_bytes_atomic(&path, bytes).map_err(|e| io_err(&path, e))?;
        if let Some(ix) = &mut self.index {
            ix.record(rel, bytes);
        }
        Ok(())
    }

    /// Writes the index with the files put since it was last written.
    fn save_index(&mut self) -> Result<(), IterError> {
        match &mut self.index {
            Some(ix) => ix.save(self.dir),
            None => Ok(()),
        }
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
        self.put_sig(&format!("si/drive{sfx}.csv"), drive)?;
        self.put_sig(&format!("si/response{sfx}.csv"), response)?;
        self.save_index()
    }

    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), IterError> {
        self.put_json("si/report.json", report)?;
        self.put_json("frf.json", &FrfFile::from_frf(frf))?;
        self.report = Some(report.clone());
        self.save_index()
    }

    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), IterError> {
        let n = state.progress.update;
        let d = update_dir(self.dir, n);
        mkdir(&d)?;
        // A leftover response of an interrupted earlier attempt is stale.
        let rel = |f: &str| format!("{}/{f}", update_name(n));
        if let Some(ix) = &mut self.index {
            let stale = rel("response.csv");
            ix.forget(self.dir, |k| k == stale)?;
        }
        let _ = std::fs::remove_file(d.join("response.csv"));
        self.put_sig(&rel("drive.csv"), drive)?;
        let dofs = self.engine.drive_dof_signals(&state.drive)?;
        self.put_sig(&rel("drive_dofs.csv"), &dofs)?;
        if let Some(t) = self.engine.tracked_signals(state)? {
            self.put_sig(&rel(TRACKED_FILE), &t)?;
        }
        self.put_json(&rel("state.json"), &state.progress)?;
        self.save_index()
    }

    fn played(&mut self, state: &State, response: &Signals) -> Result<(), IterError> {
        let rel = format!("{}/response.csv", update_name(state.progress.update));
        self.put_sig(&rel, response)?;
        self.save_index()
    }

    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, IterError> {
        let rec = state
            .progress
            .history
            .last()
            .expect("a step records its update");
        let rel = format!("{}/metrics.json", update_name(rec.number));
        self.put_json(&rel, rec)?;
        self.save_index()?;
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
    new_session(cfg, base, dir, rig, player, opts, extra, Checks::Engine)
}

/// [`run_session_observed`] for a configuration a user wrote: every key is first held
/// to its range ([`RunConfig::validate`]) and, under the session's lock, `dir` must be
/// empty or absent unless `force`. Nothing is written before these checks pass.
#[allow(clippy::too_many_arguments)]
pub fn run_user_session(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&RigDescription>,
    player: &mut dyn Player,
    opts: &SessionOptions,
    extra: &mut dyn Observer,
    force: bool,
) -> Result<(run::Outcome, Summary), IterError> {
    new_session(
        cfg,
        base,
        dir,
        rig,
        player,
        opts,
        extra,
        Checks::User { force },
    )
}

/// How much a new session checks before it writes.
#[derive(Debug, Clone, Copy)]
enum Checks {
    /// What the engine needs (library callers, studies).
    Engine,
    /// Every range of a user's configuration, and an empty folder unless `force`.
    User { force: bool },
}

#[allow(clippy::too_many_arguments)]
fn new_session(
    cfg: &RunConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&RigDescription>,
    player: &mut dyn Player,
    opts: &SessionOptions,
    extra: &mut dyn Observer,
    checks: Checks,
) -> Result<(run::Outcome, Summary), IterError> {
    let raw = cfg.load_target(base)?;
    let user = matches!(checks, Checks::User { .. });
    if user {
        cfg.validate_ranges(raw.fs())?;
    }
    let prepared = cfg.prepare(&raw, rig)?;
    if user {
        cfg.validate_prepared(&prepared)?;
    }
    // The procedure, and with it the identification drive, before the folder exists:
    // a drive over a limit is refused here (on its first play the run would leave a
    // folder behind).
    let stepper = Stepper::new(prepared.engine.clone())?;
    let explicit = cfg.explicit(rig)?;
    let text = toml::to_string(&explicit).map_err(|e| io_err(&dir.join("config.toml"), e))?;
    let _lock = SessionLock::acquire(dir)?;
    if let Checks::User { force } = checks {
        check_new_folder(dir, force, OCCUPIED_RUN)?;
    }
    create_session_dir(dir, text.as_bytes(), &prepared.target)?;
    let engine = prepared.engine;
    // The control space, as offline sessions write it: the report maps the rig's
    // channels to the DOFs with it (any rig, not only the pair).
    let space = crate::offline::json_bytes(engine.space(), "space.json")?;
    let space_path = dir.join("space.json");
    twr_formats::atomic::write_bytes_atomic(&space_path, &space)
        .map_err(|e| io_err(&space_path, e))?;
    // The target was written with the folder (create_session_dir): read back once.
    let target_path = dir.join("target.csv");
    let target = std::fs::read(&target_path).map_err(|e| io_err(&target_path, e))?;
    let mut index = RunIndex::default();
    index.record("space.json", &space);
    index.record("target.csv", &target);
    index.save(dir)?;
    let mut w = Writer {
        dir,
        engine: &engine,
        strategy: cfg.strategy.name(),
        report: None,
        stop_after: opts.stop_after,
        index: Some(index),
    };
    let out = run::drive(stepper, player, &mut run::Tee(&mut w, extra))?;
    finish(&w, out)
}

/// Refuses `dir` as the folder of a new session: a path that exists and is not a
/// folder, or (unless `force`) a folder that already holds files, so that an earlier
/// session is never overwritten without being asked. `instead`: what the user can do,
/// for the message.
pub(crate) fn check_new_folder(dir: &Path, force: bool, instead: &str) -> Result<(), IterError> {
    if dir.exists() && !dir.is_dir() {
        return Err(IterError::Refused(format!(
            "{}: this is a file, not a folder; give a folder for the session (created if missing)",
            dir.display()
        )));
    }
    let occupied = std::fs::read_dir(dir)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if occupied && !force {
        return Err(IterError::Refused(format!(
            "{} already holds files; {instead}",
            dir.display()
        )));
    }
    Ok(())
}

/// What `twr run` and `twr demo` tell a user whose `--out` already holds files.
const OCCUPIED_RUN: &str = "choose another --out, or pass --force to write into it";

/// Refuses `dir` as the `--out` of a new run ([`run_user_session`] checks again under
/// the session's lock): a file, or a folder that holds files unless `force`.
pub fn check_run_folder(dir: &Path, force: bool) -> Result<(), IterError> {
    check_new_folder(dir, force, OCCUPIED_RUN)
}

/// Top-level files a run or an offline session writes into its folder (besides the
/// `update_NNN` folders).
const SESSION_ENTRIES: [&str; 11] = [
    RUN_RECORD,
    "target.csv",
    "space.json",
    "si",
    "frf.json",
    "summary.json",
    crate::run_index::INDEX_FILE,
    "run.json",
    "report.html",
    crate::offline::STATE_FILE,
    crate::offline::UNDO_DIR,
];

/// Whether `path` (named `name`) is a session's update folder: `update_` and digits,
/// holding a file an update writes (a user's own `update_2024` notes folder is not).
fn is_update_folder(path: &Path, name: &str) -> bool {
    let numbered = name
        .strip_prefix("update_")
        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()));
    numbered
        && ["state.json", "drive.csv", "metrics.json", "response.csv"]
            .iter()
            .any(|f| path.join(f).is_file())
}

/// Removes an earlier session's files from `dir` (written into with `--force`), so
/// that none of its updates is taken for the new session's: `config.toml` first (a
/// kill after it leaves a folder that is no session, not a mixed one), then what a
/// session writes. Files that are not a session's stay.
fn clear_earlier_session(dir: &Path) -> Result<(), IterError> {
    let config = dir.join("config.toml");
    if config.exists() {
        std::fs::remove_file(&config).map_err(|e| io_err(&config, e))?;
    }
    let entries = std::fs::read_dir(dir).map_err(|e| io_err(dir, e))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        if !(SESSION_ENTRIES.contains(&name.as_str()) || is_update_folder(&path, &name)) {
            continue;
        }
        let gone = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        gone.map_err(|e| io_err(&path, e))?;
    }
    Ok(())
}

/// Prefix of the folder a new session is built in, beside its destination.
const BUILD_PREFIX: &str = ".twr-new-";

/// Brings the session folder `dir` into being with its definition (`config.toml` and
/// `target.csv`): built under a temporary name beside it and renamed into place, so
/// that a kill at any moment leaves either no session or one `resume` can finish.
/// `session.json` records the configuration ([`ConfigRecord`]), so that `resume` sees
/// an edit. Into an existing folder (`--force`, or an empty one), an earlier
/// session's files are removed first ([`clear_earlier_session`]), and the target and
/// the record are moved in before the configuration (a folder with `config.toml`
/// always has them). Build
/// folders left by killed runs are removed first (the caller holds the lock).
fn create_session_dir(dir: &Path, config: &[u8], target: &Signals) -> Result<(), IterError> {
    let parent = parent_of(dir);
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".into());
    let prefix = format!("{BUILD_PREFIX}{name}-");
    remove_stale_builds(&parent, &prefix);
    let tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .tempdir_in(&parent)
        .map_err(|e| io_err(&parent, twr_formats::atomic::without_path(e)))?;
    write_sig(&tmp.path().join("target.csv"), target)?;
    let text = String::from_utf8_lossy(config);
    write_json(
        &tmp.path().join(RUN_RECORD),
        &ConfigRecord::new(&text, Some(dir)),
    )?;
    twr_formats::atomic::write_bytes_atomic(&tmp.path().join("config.toml"), config)
        .map_err(|e| io_err(&dir.join("config.toml"), e))?;
    if dir.exists() {
        clear_earlier_session(dir)?;
        for f in ["target.csv", RUN_RECORD, "config.toml"] {
            std::fs::rename(tmp.path().join(f), dir.join(f))
                .map_err(|e| io_err(&dir.join(f), e))?;
        }
        return Ok(());
    }
    let built = tmp.keep();
    std::fs::rename(&built, dir).map_err(|e| {
        let _ = std::fs::remove_dir_all(&built);
        io_err(dir, e)
    })
}

/// Removes build folders (`prefix*`) that killed runs left in `parent`.
fn remove_stale_builds(parent: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(prefix) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Removes the temporary files (`.twr-*.tmp`) that an interrupted atomic write left in
/// `dir` and its subfolders; returns how many.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut n = 0;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            n += remove_stale_temporaries(&p);
        } else if name.starts_with(".twr-")
            && name.ends_with(".tmp")
            && std::fs::remove_file(&p).is_ok()
        {
            n += 1;
        }
    }
    n
}

fn finish(w: &Writer<'_>, out: run::Outcome) -> Result<(run::Outcome, Summary), IterError> {
    let s = w.summary(&out.state)?;
    Ok((out, s))
}

/// How the `config.toml` of the session in `dir` differs from the configuration its
/// `session.json` recorded, as `KEY = NEW (was OLD)` (`None`: it does not, or the
/// session has no record: one of an older twr).
pub fn config_change(dir: &Path) -> Result<Option<String>, IterError> {
    let (record, path, text) = config_record(dir)?;
    record.map_or(Ok(None), |r| r.change(&path, &text, Some(dir)))
}

/// The session's record (if any), the path of its `config.toml` and its text.
fn config_record(dir: &Path) -> Result<(Option<ConfigRecord>, PathBuf, String), IterError> {
    let path = dir.join("config.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
    let rp = dir.join(RUN_RECORD);
    let record = if rp.is_file() {
        Some(read_json::<ConfigRecord>(&rp)?)
    } else {
        None
    };
    Ok((record, path, text))
}

/// Refuses a `config.toml` changed since the session recorded it unless `accept`
/// (the offline session's rule, [`recorded::refuse_unless_accepted`]); an accepted
/// change is recorded in `session.json` with the updates complete when it was made.
pub fn accept_config(dir: &Path, accept: bool) -> Result<(), IterError> {
    let (record, path, text) = config_record(dir)?;
    let Some(mut record) = record else {
        return Ok(());
    };
    let Some(change) = record.change(&path, &text, Some(dir))? else {
        return Ok(());
    };
    recorded::refuse_unless_accepted(&path, Some(&change), accept, RUN_RECORD)?;
    let mut done = 0;
    while update_dir(dir, done + 1).join("metrics.json").is_file() {
        done += 1;
    }
    record.accept(
        &text,
        &format!("on resume after update {done}"),
        &change,
        Some(dir),
    );
    write_json(&dir.join(RUN_RECORD), &record)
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
    let cfg_path = dir.join("config.toml");
    if !cfg_path.is_file() {
        return Err(io_err(
            dir,
            "not a session folder (no config.toml); start a session with `twr run CONFIG`",
        ));
    }
    let offline = dir.join(crate::offline::STATE_FILE);
    if offline.exists() {
        // Its drives are for a real rig, played by its controller: a resume would play
        // them on the virtual rig and write a run's files among the offline ones.
        return Err(IterError::Refused(format!(
            "{}: an offline session ({} is there): continue it with `twr session next`, see where it is with `twr session status`",
            dir.display(),
            offline.display()
        )));
    }
    let _lock = SessionLock::acquire(dir)?;
    remove_stale_temporaries(dir);
    let mut index = RunIndex::load_verified(dir)?;
    accept_config(dir, opts.accept_config_change)?;
    let cfg = RunConfig::load(&cfg_path)?;
    let target = read_sig(&dir.join("target.csv"))?;
    let engine = cfg.engine(&target, None)?;
    let frf_path = dir.join("frf.json");
    if !frf_path.exists() {
        // Interrupted before the identification finished: start again (the SI records
        // are written anew, so the index forgets them first).
        if let Some(ix) = &mut index {
            ix.forget(dir, |k| k.starts_with("si/") || k.starts_with("update_"))?;
        }
        let mut w = Writer {
            dir,
            engine: &engine,
            strategy: cfg.strategy.name(),
            report: None,
            stop_after: opts.stop_after,
            index,
        };
        let out = run::run(&engine, player, &mut run::Tee(&mut w, &mut *extra))?;
        return finish(&w, out);
    }
    let frf_file: FrfFile = read_json(&frf_path)?;
    frf_file.check(&frf_path)?;
    let frf = frf_file.to_frf()?;
    let report: SiReport = read_json(&dir.join("si").join("report.json"))?;
    let inv = engine.inverse_for(&frf, &report)?;
    let mut w = Writer {
        dir,
        engine: &engine,
        strategy: cfg.strategy.name(),
        report: Some(report.clone()),
        stop_after: opts.stop_after,
        index,
    };
    // The last update folder with a proposal. With an index, only a proposal it lists
    // counts: an unlisted one was cut off before the index was saved (and is proposed
    // again), or is not this session's.
    let proposed = |n: usize| {
        let listed = w
            .index
            .as_ref()
            .is_none_or(|ix| ix.lists(&format!("{}/state.json", update_name(n))));
        listed && update_dir(dir, n).join("state.json").exists()
    };
    let mut last = 0;
    while proposed(last + 1) {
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
    let state = load_update_state(dir, last)?;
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
