//! `twr session undo`: takes back the last accepted response, so that the session is
//! exactly as it was before the step that accepted it (a response recorded with the
//! wrong channel map, at the wrong payload, or of the wrong drive, that passed the
//! checks of [`super::next`]).

use serde::Serialize;
use std::path::Path;

use super::commit::{
    committed_undo, recover, stage_and_apply, undo_state_file, Hook, StepFiles, UNDO_ADDED,
    UNDO_RESTORE,
};
use super::state::{load, read_state};
use crate::error::{io_at, json_at, refused, Refusal, SessionError};
use crate::integrity::{verify_seal, verify_undo_record};
use crate::layout::{undo_record, STAGING, STATE_FILE};
use crate::lock::SessionLock;
use crate::schema::{Accepted, OfflineState, PendingDrive, Play};
use crate::store::read_json;

/// Options of [`undo`].
#[derive(Debug, Clone, Default)]
pub struct UndoOptions {
    /// Test hook (feature `fault-injection`; empty otherwise).
    pub hook: Hook,
}

/// What [`undo`] did (serialised for the Python layer).
#[derive(Debug, Clone, Serialize)]
pub struct UndoOutcome {
    /// The response taken back (as it was accepted); `None` when the command only
    /// completed an undo an interrupted one had committed and its record is gone.
    pub undone: Option<Accepted>,
    /// The drive awaiting a response again (the one that response answered).
    pub awaiting: Option<PendingDrive>,
    /// Responses still accepted.
    pub accepted: usize,
    /// The command completed an undo that an interrupted command had committed, and
    /// took nothing more back (run it again to go further).
    pub completed_interrupted: bool,
    /// Configuration changes accepted with the step taken back, so taken back too:
    /// `session next` refuses the edited `config.toml` again until it is accepted.
    pub config_changes: Vec<String>,
}

/// Takes back the last accepted response: removes every file its step added, restores
/// every file it replaced and `offline.json` as they were before it, as one step of
/// the commit protocol (a kill leaves the folder before or after the undo). Repeated,
/// it walks the session back to the identification drive. Nothing is taken back from
/// the drive files the rig played: the drive that response answered awaits a
/// response again, and the response taken back may be given again (it is no longer a
/// duplicate). When an interrupted undo is found committed, it is completed and
/// nothing more is taken back, so that a repeated command does not go two steps back.
pub fn undo(dir: &Path, opts: &UndoOptions) -> Result<UndoOutcome, SessionError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    let _lock = SessionLock::acquire(dir)?;
    if committed_undo(dir) {
        return complete_interrupted(dir);
    }
    recover(dir)?;
    // The configuration is not checked: undo runs no engine step, and the state it
    // restores carries its own record of config.toml (`next` holds the file to it).
    let state = load(dir, true)?.state;
    let Some(last) = state.accepted.last().cloned() else {
        return Err(refused_in(
            dir,
            "nothing to take back: no response has been accepted since `twr session init`",
        ));
    };
    let k = state.accepted.len();
    let rec = undo_record(k);
    let state_rel = undo_state_file(k);
    if !state.index.contains_key(&state_rel) {
        return Err(refused_in(
            dir,
            format!(
                "the response accepted for {} ({}) cannot be taken back: its step was taken by an older twr, which kept no undo record",
                last.play, last.source
            ),
        ));
    }
    verify_undo_record(dir, &state, &rec)?;
    let before_path = dir.join(&state_rel);
    let before_bytes = std::fs::read(&before_path).map_err(io_at(&before_path))?;
    let before: OfflineState =
        serde_json::from_slice(&before_bytes).map_err(json_at(&before_path))?;
    verify_seal(&before_path, &before)?;
    if before.accepted[..] != state.accepted[..k - 1] {
        return Err(refused_in(
            dir,
            format!(
                "{state_rel}: the undo record does not belong to this session (its accepted responses are not the session's first {})",
                k - 1
            ),
        ));
    }
    let added_path = dir.join(format!("{rec}/{UNDO_ADDED}"));
    let mut remove: Vec<String> = read_json(&added_path)?;
    let restore_prefix = format!("{rec}/{UNDO_RESTORE}/");
    let rec_prefix = format!("{rec}/");
    let mut restore = StepFiles::default();
    for rel in state.index.keys().filter(|r| r.starts_with(&rec_prefix)) {
        if let Some(target) = rel.strip_prefix(&restore_prefix) {
            let p = dir.join(rel);
            restore.add(target, std::fs::read(&p).map_err(io_at(&p))?);
        }
        // The record goes with the step it records (restored files as copies).
        remove.push(rel.clone());
    }
    stage_and_apply(dir, &restore, &remove, &before_bytes, opts.hook.point())?;
    let config_changes = state
        .record
        .config_changes
        .get(before.record.config_changes.len()..)
        .unwrap_or_default()
        .to_vec();
    Ok(UndoOutcome {
        undone: Some(last),
        awaiting: before.awaiting,
        accepted: before.accepted.len(),
        completed_interrupted: false,
        config_changes,
    })
}

/// Completes a committed undo an interrupted command left, and reports it.
fn complete_interrupted(dir: &Path) -> Result<UndoOutcome, SessionError> {
    // Until the state is moved, offline.json is the one before the undo: its last
    // response is the one taken back.
    let staged_state = dir.join(STAGING).join(STATE_FILE).is_file();
    let undone = if staged_state {
        read_state(dir)
            .ok()
            .and_then(|s| s.accepted.last().cloned())
    } else {
        None
    };
    recover(dir)?;
    let state = load(dir, true)?.state;
    Ok(UndoOutcome {
        undone,
        awaiting: state.awaiting,
        accepted: state.accepted.len(),
        completed_interrupted: true,
        config_changes: Vec::new(),
    })
}

/// A refusal to take back a response of the session in `dir`.
fn refused_in(dir: &Path, why: impl std::fmt::Display) -> SessionError {
    refused(Refusal::NotUndoable, format!("{}: {why}", dir.display()))
}

/// The play whose response [`undo`] would take back, if any: the last accepted one,
/// when its step's undo record is there (a step of an older twr kept none; the record
/// may have been deleted).
pub fn undoable(dir: &Path, state: &OfflineState) -> Option<Play> {
    let last = state.accepted.last()?;
    let rec = undo_state_file(state.accepted.len());
    (state.index.contains_key(&rec) && dir.join(&rec).is_file()).then_some(last.play)
}
