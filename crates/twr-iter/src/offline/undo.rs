//! `twr session undo`: takes back the last accepted response, so that the session is
//! exactly as it was before the step that accepted it (a response recorded with the
//! wrong channel map, at the wrong payload, or of the wrong drive, that passed the
//! checks of [`super::next`]).

use super::*;

/// Options of [`undo`].
#[derive(Debug, Clone, Default)]
pub struct UndoOptions {
    /// Test hook: fail the undo at this point (the folder must stay consistent).
    #[doc(hidden)]
    pub fail: Option<FailPoint>,
}

/// What [`undo`] did.
#[derive(Debug, Clone)]
pub struct UndoOutcome {
    /// The response taken back (as it was accepted).
    pub undone: Accepted,
    /// The drive awaiting a response again (the one that response answered).
    pub awaiting: Option<PendingDrive>,
    /// Responses still accepted.
    pub accepted: usize,
}

/// Takes back the last accepted response: removes every file its step added, restores
/// every file it replaced and `offline.json` as they were before it, as one step of
/// the commit protocol (a kill leaves the folder before or after the undo). Repeated,
/// it walks the session back to the identification drive. Nothing is taken back from
/// the drive files the rig played: the drive that response answered awaits a
/// response again, and the response taken back may be given again (it is no longer a
/// duplicate).
pub fn undo(dir: &Path, opts: &UndoOptions) -> Result<UndoOutcome, OfflineError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    let _lock = SessionLock::acquire(dir)?;
    recover(dir)?;
    // The configuration is not checked: undo runs no engine step, and the state it
    // restores carries its own record of config.toml (`next` holds the file to it).
    let state = load(dir, true)?.state;
    let Some(last) = state.accepted.last().cloned() else {
        return Err(nothing_to_undo(dir));
    };
    let k = state.accepted.len();
    let rec = undo_record(k);
    let state_rel = format!("{rec}/{UNDO_STATE}");
    if !state.index.contains_key(&state_rel) {
        return Err(IterError::Refused(format!(
            "{}: the response accepted for {} ({}) cannot be taken back: its step was taken by an older twr, which kept no undo record ({} is missing); start a new session with `twr session init` if it must go",
            dir.display(),
            last.play,
            last.source,
            state_rel
        ))
        .into());
    }
    let before_bytes =
        std::fs::read(dir.join(&state_rel)).map_err(|e| io_err(&dir.join(&state_rel), e))?;
    let before: OfflineState =
        serde_json::from_slice(&before_bytes).map_err(|e| io_err(&dir.join(&state_rel), e))?;
    index::verify_seal(&dir.join(&state_rel), &before)?;
    if before.accepted[..] != state.accepted[..k - 1] {
        return Err(IterError::Refused(format!(
            "{}: the undo record does not belong to this session (its accepted responses are not the session's first {})",
            dir.join(&state_rel).display(),
            k - 1
        ))
        .into());
    }
    let added_path = dir.join(format!("{rec}/{UNDO_ADDED}"));
    let added: Vec<String> = read_json(&added_path)?;
    let restore_prefix = format!("{rec}/{UNDO_RESTORE}/");
    let mut restore = StepFiles::default();
    let mut remove: Vec<String> = added;
    for rel in state
        .index
        .keys()
        .filter(|r| r.starts_with(&format!("{rec}/")))
    {
        if let Some(target) = rel.strip_prefix(&restore_prefix) {
            let p = dir.join(rel);
            restore.add(target, std::fs::read(&p).map_err(|e| io_err(&p, e))?);
        }
        // The record goes with the step it records (restored files as copies).
        remove.push(rel.clone());
    }
    stage_and_apply(dir, &restore, &remove, &before_bytes, opts.fail)?;
    Ok(UndoOutcome {
        undone: last,
        awaiting: before.awaiting,
        accepted: before.accepted.len(),
    })
}

fn nothing_to_undo(dir: &Path) -> OfflineError {
    IterError::Refused(format!(
        "{}: nothing to take back: no response has been accepted since `twr session init`",
        dir.display()
    ))
    .into()
}

/// The play whose response [`undo`] would take back, if any (a step of an older twr
/// kept no undo record: `None`).
pub fn undoable(state: &OfflineState) -> Option<Play> {
    let last = state.accepted.last()?;
    let rec = undo_record(state.accepted.len());
    state
        .index
        .contains_key(&format!("{rec}/{UNDO_STATE}"))
        .then_some(last.play)
}
