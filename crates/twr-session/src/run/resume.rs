//! `twr run --resume`: a session continued from its last complete update, with the
//! result of an uninterrupted run.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use twr_core::frf::Frf;
use twr_engine::engine::{Action, Engine, StopReason};
use twr_engine::ident::SiReport;
use twr_engine::run::{self, Observer, Outcome};

use super::adapt::{SessionObserver, SessionObserves, SessionPlayer, SessionPlays};
use super::state::load_update_state;
use super::writer::Writer;
use super::{finish, RunResult, SessionOptions};
use crate::config::{refuse_unless_accepted, RunConfig};
use crate::error::{io_at, refused, Refusal, SessionError};
use crate::folder::remove_stale_temporaries;
use crate::layout::{
    update_dir, update_file, CONFIG_FILE, DRIVE_FILE, FRF_FILE, METRICS_FILE, RESPONSE_FILE,
    RUN_RECORD, SI_REPORT_FILE, STATE_FILE, TARGET_FILE, UPDATE_STATE_FILE,
};
use crate::lock::SessionLock;
use crate::schema::{ConfigRecord, FrfFile, RunIndex};
use crate::store::{read_json, read_sig, write_json};

/// How the `config.toml` of the session in `dir` differs from the configuration its
/// `session.json` recorded, as `KEY = NEW (was OLD)` (`None`: it does not, or the
/// session has no record: one of an older twr).
pub fn config_change(dir: &Path) -> Result<Option<String>, SessionError> {
    let (record, path, text) = config_record(dir)?;
    record.map_or(Ok(None), |r| r.change(&path, &text, Some(dir)))
}

/// The session's record (if any), the path of its `config.toml` and its text.
fn config_record(dir: &Path) -> Result<(Option<ConfigRecord>, PathBuf, String), SessionError> {
    let path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_at(&path))?;
    let rp = dir.join(RUN_RECORD);
    let record = if rp.is_file() {
        Some(read_json::<ConfigRecord>(&rp)?)
    } else {
        None
    };
    Ok((record, path, text))
}

/// Refuses a `config.toml` changed since the session recorded it unless `accept`
/// (the offline session's rule, [`refuse_unless_accepted`]); an accepted change is
/// recorded in `session.json` with the updates complete when it was made.
pub fn accept_config(dir: &Path, accept: bool) -> Result<(), SessionError> {
    let (record, path, text) = config_record(dir)?;
    let Some(mut record) = record else {
        return Ok(());
    };
    let Some(change) = record.change(&path, &text, Some(dir))? else {
        return Ok(());
    };
    refuse_unless_accepted(&path, Some(&change), accept, RUN_RECORD)?;
    let mut done = 0;
    while update_dir(dir, done + 1).join(METRICS_FILE).is_file() {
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
pub fn resume_session<P: SessionPlays + ?Sized>(
    dir: &Path,
    player: &mut P,
    opts: &SessionOptions,
) -> RunResult {
    resume_session_observed(dir, player, opts, &mut run::Quiet)
}

/// [`resume_session`] with one more observer beside the session's persistence.
pub fn resume_session_observed<P: SessionPlays + ?Sized, O: SessionObserves + ?Sized>(
    dir: &Path,
    player: &mut P,
    opts: &SessionOptions,
    extra: &mut O,
) -> RunResult {
    refuse_other_folders(dir)?;
    let _lock = SessionLock::acquire(dir)?;
    remove_stale_temporaries(dir);
    let mut index = RunIndex::load_verified(dir)?;
    accept_config(dir, opts.accept_config_change)?;
    let cfg = RunConfig::load(&dir.join(CONFIG_FILE))?;
    let target = read_sig(&dir.join(TARGET_FILE))?;
    let engine = cfg.engine(&target, None)?;
    let (player, mut extra) = (&mut SessionPlayer(player), SessionObserver(extra));
    if !dir.join(FRF_FILE).exists() {
        // Interrupted before the identification finished: start again (the SI records
        // are written anew, so the index forgets them first).
        if let Some(ix) = &mut index {
            ix.forget(dir, |k| k.starts_with("si/") || k.starts_with("update_"))?;
        }
        let mut w = writer(dir, &engine, &cfg, opts, None, index);
        let out = run::run(&engine, player, &mut run::Tee(&mut w, &mut extra))?;
        return finish(&w, out);
    }
    let (frf, report) = identified(dir)?;
    let inv = engine.inverse_for(&frf, &report)?;
    let mut w = writer(dir, &engine, &cfg, opts, Some(report.clone()), index);
    let last = last_proposed(dir, w.index.as_ref());
    let (state, action, last_response) = match last {
        0 => {
            let (state, action) = engine.start(&inv)?;
            (state, action, None)
        }
        _ => {
            let d = update_dir(dir, last);
            let state = load_update_state(dir, last)?;
            let resp_path = d.join(RESPONSE_FILE);
            if !resp_path.exists() {
                let drive = read_sig(&d.join(DRIVE_FILE))?;
                let action = Action::Play {
                    update: last,
                    drive,
                };
                (state, action, None)
            } else {
                // The last proposal was played: its step, then on from there (or stopped
                // there).
                let resp = read_sig(&resp_path)?;
                let (s, a) = engine.step(&inv, &state, &resp)?;
                if let ControlFlow::Break(()) = w.stepped(&s)? {
                    let mut s = s;
                    if !matches!(a, Action::Stop(_)) {
                        s.progress.stop = Some(StopReason::Interrupted);
                    }
                    let out = Outcome {
                        frf,
                        report,
                        state: s,
                        last_response: Some(resp),
                    };
                    return finish(&w, out);
                }
                (s, a, Some(resp))
            }
        }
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
        &mut run::Tee(&mut w, &mut extra),
    )?;
    finish(&w, out)
}

/// Refuses a folder that is no `twr run` session: without `config.toml`, or an
/// offline session (its drives are for a real rig, played by its controller: a resume
/// would play them on the virtual rig and write a run's files among the offline ones).
fn refuse_other_folders(dir: &Path) -> Result<(), SessionError> {
    if !dir.join(CONFIG_FILE).is_file() {
        return Err(SessionError::NotASession {
            path: dir.to_path_buf(),
            reason: "not a session folder (no config.toml); start a session with `twr run CONFIG`"
                .into(),
        });
    }
    let offline = dir.join(STATE_FILE);
    if offline.exists() {
        return Err(refused(
            Refusal::WrongKind,
            format!(
                "{}: an offline session ({} is there): continue it with `twr session next`, see where it is with `twr session status`",
                dir.display(),
                offline.display()
            ),
        ));
    }
    Ok(())
}

/// The session's writer for a resume.
fn writer<'a>(
    dir: &'a Path,
    engine: &'a Engine,
    cfg: &RunConfig,
    opts: &SessionOptions,
    report: Option<SiReport>,
    index: Option<RunIndex>,
) -> Writer<'a> {
    Writer {
        dir,
        engine,
        strategy: cfg.strategy.name(),
        report,
        stop_after: opts.stop_after,
        index,
    }
}

/// The identified FRF and SI report of the session in `dir`, the FRF held to what an
/// identification writes.
fn identified(dir: &Path) -> Result<(Frf, SiReport), SessionError> {
    let frf_path = dir.join(FRF_FILE);
    let frf_file: FrfFile = read_json(&frf_path)?;
    frf_file.check(&frf_path)?;
    let frf = frf_file.to_frf()?;
    let report: SiReport = read_json(&dir.join(SI_REPORT_FILE))?;
    Ok((frf, report))
}

/// The last update folder with a proposal. With an index, only a proposal it lists
/// counts: an unlisted one was cut off before the index was saved (and is proposed
/// again), or is not this session's.
fn last_proposed(dir: &Path, index: Option<&RunIndex>) -> usize {
    let proposed = |n: usize| {
        let listed = index.is_none_or(|ix| ix.lists(&update_file(n, UPDATE_STATE_FILE)));
        listed && update_dir(dir, n).join(UPDATE_STATE_FILE).exists()
    };
    let mut last = 0;
    while proposed(last + 1) {
        last += 1;
    }
    last
}
