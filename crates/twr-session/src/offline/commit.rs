//! The commit protocol of a step: every file staged in `.step/`, a `COMMIT` list, the
//! moves into place (`offline.json` last), and the recovery of an interrupted step.
//!
//! Durability: every staged file is synced before the list is written; the list is
//! synced and renamed into place, and the staging folder synced, before anything
//! moves; every folder a file moved into is synced before `offline.json` is renamed
//! into place; and the session folder is synced after that rename. A power cut at
//! any moment leaves the step either not committed (discarded on the next command) or
//! committed with all its files on disk (completed on the next command).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::error::{io_at, refused, Refusal, SessionError};
use crate::integrity::{record_files, seal_state};
use crate::layout::{undo_record, COMMIT, STAGING, STATE_FILE};
use crate::schema::{CommitList, OfflineState};
use crate::store::{json_bytes, read_json, rename_durably, sync_dir, write_synced};

/// In an undo record: `offline.json` as it was before the step.
pub(super) const UNDO_STATE: &str = "state.json";
/// In an undo record: the files the step added (JSON list of relative paths).
pub(super) const UNDO_ADDED: &str = "added.json";
/// In an undo record: the folder of the files the step replaced, as they were.
pub(super) const UNDO_RESTORE: &str = "restore";

/// Where a test makes a step fail, to prove that the folder stays consistent. Public
/// only with the feature `fault-injection` (no option of the library sets it
/// otherwise).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(feature = "fault-injection"), allow(dead_code))]
pub enum FailPoint {
    /// After staging every file, before the commit list.
    BeforeCommit,
    /// After this many files were moved into place.
    AfterMoves(usize),
    /// After every move and removal, before `offline.json` is moved into place.
    BeforeState,
}

/// A test hook: where a step is made to fail, to prove that the folder stays
/// consistent. Its field exists only with the feature `fault-injection`; without it a
/// hook never fails a step.
#[derive(Debug, Clone, Copy, Default)]
pub struct Hook {
    /// Fail the step at this point.
    #[cfg(feature = "fault-injection")]
    pub fail: Option<FailPoint>,
}

impl Hook {
    /// Where the hook fails the step.
    pub(super) fn point(self) -> Option<FailPoint> {
        #[cfg(feature = "fault-injection")]
        return self.fail;
        #[cfg(not(feature = "fault-injection"))]
        None
    }
}

/// Stops the step at `at` when the test hook asks to.
fn fail_at(st: &Path, hook: Option<FailPoint>, at: FailPoint) -> Result<(), SessionError> {
    if hook != Some(at) {
        return Ok(());
    }
    let at = match at {
        FailPoint::BeforeCommit => "before the commit".to_string(),
        FailPoint::AfterMoves(i) => format!("after {i} moves"),
        FailPoint::BeforeState => "before the state".to_string(),
    };
    Err(SessionError::Simulated {
        path: st.to_path_buf(),
        at,
    })
}

/// A step's files, relative path -> bytes, in write order.
#[derive(Default)]
pub(super) struct StepFiles(pub(super) Vec<(String, Vec<u8>)>);

impl StepFiles {
    pub(super) fn add(&mut self, rel: impl Into<String>, bytes: Vec<u8>) {
        let rel = rel.into();
        self.0.retain(|(r, _)| *r != rel);
        self.0.push((rel, bytes));
    }
}

/// Whether `dir` holds a committed undo that an interrupted command left (the next
/// command completes it first).
pub(super) fn committed_undo(dir: &Path) -> bool {
    matches!(
        read_json::<CommitList>(&dir.join(STAGING).join(COMMIT)),
        Ok(CommitList::WithRemovals { .. })
    )
}

/// The state file of the undo record of response `k` (relative path): its presence in
/// the index says the step kept a record.
pub(super) fn undo_state_file(k: usize) -> String {
    format!("{}/{UNDO_STATE}", undo_record(k))
}

/// Stages `files` and the new state with the step's undo record, commits, moves them
/// into place (state last).
pub(super) fn commit(
    dir: &Path,
    files: StepFiles,
    state: &OfflineState,
    fail: Option<FailPoint>,
) -> Result<(), SessionError> {
    let files = with_undo_record(dir, files, state.accepted.len())?;
    // The index is part of the state this step commits: it names the files of the
    // step as they will be once it is applied.
    let mut state = state.clone();
    record_files(&mut state.index, files.0.iter().map(|(r, b)| (r, b)));
    seal_state(&mut state)?;
    let bytes = json_bytes(&state, STATE_FILE)?;
    stage_and_apply(dir, &files, &[], &bytes, fail)
}

/// `files` plus the record of what they replace: the current `offline.json`, the
/// current bytes of every file they overwrite, and the list of those they add.
fn with_undo_record(dir: &Path, files: StepFiles, k: usize) -> Result<StepFiles, SessionError> {
    let rec = undo_record(k);
    let sp = dir.join(STATE_FILE);
    let before = std::fs::read(&sp).map_err(io_at(&sp))?;
    let mut out = StepFiles::default();
    let mut added = Vec::new();
    for (rel, bytes) in files.0 {
        let path = dir.join(&rel);
        match std::fs::read(&path) {
            Ok(old) => out.add(format!("{rec}/{UNDO_RESTORE}/{rel}"), old),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => added.push(rel.clone()),
            Err(e) => return Err(crate::error::io_error(&path, e)),
        }
        out.add(rel, bytes);
    }
    out.add(
        format!("{rec}/{UNDO_ADDED}"),
        json_bytes(&added, UNDO_ADDED)?,
    );
    out.add(format!("{rec}/{UNDO_STATE}"), before);
    Ok(out)
}

/// Stages `files` and the state's bytes, writes the commit list (with the files to
/// `remove`), then applies the step.
pub(super) fn stage_and_apply(
    dir: &Path,
    files: &StepFiles,
    remove: &[String],
    state_bytes: &[u8],
    fail: Option<FailPoint>,
) -> Result<(), SessionError> {
    let st = dir.join(STAGING);
    if st.exists() {
        return Err(SessionError::NotASession {
            path: st,
            reason: "a step is already in progress (staging folder exists)".into(),
        });
    }
    std::fs::create_dir(&st).map_err(io_at(&st))?;
    let mut list = Vec::new();
    for (rel, bytes) in &files.0 {
        write_synced(&st.join(rel), bytes)?;
        list.push(rel.clone());
    }
    write_synced(&st.join(STATE_FILE), state_bytes)?;
    fail_at(&st, fail, FailPoint::BeforeCommit)?;
    let list = if remove.is_empty() {
        CommitList::Moves(list)
    } else {
        CommitList::WithRemovals {
            moves: list,
            remove: remove.to_vec(),
        }
    };
    let tmp = st.join(format!("{COMMIT}.tmp"));
    write_synced(&tmp, &json_bytes(&list, COMMIT)?)?;
    sync_staged_folders(&st, &files.0)?;
    // The commit point: once COMMIT is durable, the step is completed, never lost.
    rename_durably(&tmp, &st.join(COMMIT))?;
    apply(dir, fail)
}

/// Syncs the staging folder and every folder inside it that a staged file went into.
fn sync_staged_folders(st: &Path, files: &[(String, Vec<u8>)]) -> Result<(), SessionError> {
    let folders: BTreeSet<PathBuf> = files
        .iter()
        .filter_map(|(rel, _)| st.join(rel).parent().map(Path::to_path_buf))
        .collect();
    for f in &folders {
        sync_dir(f)?;
    }
    sync_dir(st)
}

/// Moves a committed staging folder into place, removes what its list names for
/// removal, then moves the state.
pub(super) fn apply(dir: &Path, fail: Option<FailPoint>) -> Result<(), SessionError> {
    let st = dir.join(STAGING);
    let list: CommitList = read_json(&st.join(COMMIT))?;
    let (moves, remove) = list.parts();
    let mut touched = BTreeSet::new();
    for (i, rel) in moves.iter().enumerate() {
        fail_at(&st, fail, FailPoint::AfterMoves(i))?;
        let src = st.join(rel);
        if !src.exists() {
            continue; // moved before an interruption
        }
        let dst = dir.join(rel);
        if let Some(p) = dst.parent() {
            std::fs::create_dir_all(p).map_err(io_at(p))?;
            touched.insert(p.to_path_buf());
        }
        std::fs::rename(&src, &dst).map_err(io_at(&dst))?;
    }
    for rel in remove {
        remove_file_and_empty_parents(dir, rel)?;
        if let Some(p) = dir.join(rel).parent() {
            touched.insert(p.to_path_buf());
        }
    }
    // Every move and removal is durable before the state says the step happened.
    for p in touched.iter().filter(|p| p.exists()) {
        sync_dir(p)?;
    }
    fail_at(&st, fail, FailPoint::BeforeState)?;
    let src = st.join(STATE_FILE);
    if src.exists() {
        rename_durably(&src, &dir.join(STATE_FILE))?;
    }
    std::fs::remove_dir_all(&st).map_err(io_at(&st))?;
    sync_dir(dir)
}

/// Removes `dir/rel` (already gone: removed before an interruption) and then each of
/// its parent folders inside `dir` that it left empty.
fn remove_file_and_empty_parents(dir: &Path, rel: &str) -> Result<(), SessionError> {
    let path = dir.join(rel);
    match std::fs::remove_file(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(crate::error::io_error(&path, e)),
    }
    let mut p = path.parent();
    while let Some(d) = p {
        if d == dir || !d.starts_with(dir) {
            break;
        }
        // Fails (and stops) on a folder that still holds a file, the user's included.
        if std::fs::remove_dir(d).is_err() {
            break;
        }
        p = d.parent();
    }
    Ok(())
}

/// Completes or discards a step an interrupted command left; says which.
pub fn recover(dir: &Path) -> Result<Option<String>, SessionError> {
    let st = dir.join(STAGING);
    if !st.exists() {
        return Ok(None);
    }
    if !st.join(COMMIT).exists() {
        std::fs::remove_dir_all(&st).map_err(io_at(&st))?;
        sync_dir(dir)?;
        return Ok(Some(
            "discarded an uncommitted step that had been interrupted".into(),
        ));
    }
    if let Err(e) = read_json::<CommitList>(&st.join(COMMIT)) {
        return Err(refused(
            Refusal::Corrupt,
            format!(
                "{e}: the list of an interrupted step is unreadable, so the step cannot be completed; delete the folder {} to discard it (the session returns to before that step)",
                st.display()
            ),
        ));
    }
    apply(dir, None)?;
    Ok(Some(
        "completed a committed step that had been interrupted".into(),
    ))
}
