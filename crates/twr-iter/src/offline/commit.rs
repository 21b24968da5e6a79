//! The commit protocol of a step: every file staged in `.step/`, a `COMMIT` list, the
//! moves into place (`offline.json` last), and the recovery of an interrupted step.

use super::*;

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

pub(super) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), IterError> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).map_err(|e| io_err(p, e))?;
    }
    let mut f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(bytes).map_err(|e| io_err(path, e))?;
    f.sync_all().map_err(|e| io_err(path, e))
}

/// Where a step keeps what it replaced, so that [`super::undo`] can take it back:
/// `undo/step_KKK/` for the step that accepted response `KKK` (1 = the SI response).
pub const UNDO_DIR: &str = "undo";
/// In an undo record: `offline.json` as it was before the step.
pub(super) const UNDO_STATE: &str = "state.json";
/// In an undo record: the files the step added (JSON list of relative paths).
pub(super) const UNDO_ADDED: &str = "added.json";
/// In an undo record: the folder of the files the step replaced, as they were.
pub(super) const UNDO_RESTORE: &str = "restore";
/// The commit list of a step (`.step/COMMIT`): the files to move into place, and for
/// an undo the files to remove. An undo's list is an object, which a twr older than
/// undo cannot read as its plain list: it refuses to complete the step (and says to
/// delete the staging folder, which returns the session to before the undo) instead
/// of moving the files and leaving those the undo removes.
#[derive(Debug, Serialize, Deserialize)]
#[serde(untagged)]
enum CommitList {
    /// A step of `next`: moves only.
    Moves(Vec<String>),
    /// An undo: moves, then removals.
    WithRemovals {
        /// Files to move into place.
        moves: Vec<String>,
        /// Files to remove (already gone: removed before an interruption).
        remove: Vec<String>,
    },
}

impl CommitList {
    fn parts(&self) -> (&[String], &[String]) {
        match self {
            CommitList::Moves(m) => (m, &[]),
            CommitList::WithRemovals { moves, remove } => (moves, remove),
        }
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

/// The undo record of the step that accepts response `k` (relative folder).
pub(super) fn undo_record(k: usize) -> String {
    format!("{UNDO_DIR}/step_{k:03}")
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
) -> Result<(), IterError> {
    let files = with_undo_record(dir, files, state.accepted.len())?;
    // The index is part of the state this step commits: it names the files of the
    // step as they will be once it is applied.
    let mut state = state.clone();
    index::record(&mut state.index, files.0.iter().map(|(r, b)| (r, b)));
    index::seal(&mut state)?;
    let bytes = json_bytes(&state, STATE_FILE)?;
    stage_and_apply(dir, &files, &[], &bytes, fail)
}

/// `files` plus the record of what they replace: the current `offline.json`, the
/// current bytes of every file they overwrite, and the list of those they add.
fn with_undo_record(dir: &Path, files: StepFiles, k: usize) -> Result<StepFiles, IterError> {
    let rec = undo_record(k);
    let sp = dir.join(STATE_FILE);
    let before = std::fs::read(&sp).map_err(|e| io_err(&sp, e))?;
    let mut out = StepFiles::default();
    let mut added = Vec::new();
    for (rel, bytes) in files.0 {
        let path = dir.join(&rel);
        match std::fs::read(&path) {
            Ok(old) => out.add(format!("{rec}/{UNDO_RESTORE}/{rel}"), old),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => added.push(rel.clone()),
            Err(e) => return Err(io_err(&path, e)),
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
) -> Result<(), IterError> {
    let st = dir.join(STAGING);
    if st.exists() {
        return Err(io_err(
            &st,
            "a step is already in progress (staging folder exists)",
        ));
    }
    std::fs::create_dir(&st).map_err(|e| io_err(&st, e))?;
    let mut list = Vec::new();
    for (rel, bytes) in &files.0 {
        write_file(&st.join(rel), bytes)?;
        list.push(rel.clone());
    }
    write_file(&st.join(STATE_FILE), state_bytes)?;
    if fail == Some(FailPoint::BeforeCommit) {
        return Err(io_err(&st, "simulated failure before the commit"));
    }
    let list = if remove.is_empty() {
        CommitList::Moves(list)
    } else {
        CommitList::WithRemovals {
            moves: list,
            remove: remove.to_vec(),
        }
    };
    let tmp = st.join(format!("{COMMIT}.tmp"));
    write_file(&tmp, &json_bytes(&list, COMMIT)?)?;
    std::fs::rename(&tmp, st.join(COMMIT)).map_err(|e| io_err(&st, e))?;
    apply(dir, fail)
}

/// Moves a committed staging folder into place, removes what its list names for
/// removal, then moves the state.
pub(super) fn apply(dir: &Path, fail: Option<FailPoint>) -> Result<(), IterError> {
    let st = dir.join(STAGING);
    let list: CommitList = read_json(&st.join(COMMIT))?;
    let (moves, remove) = list.parts();
    for (i, rel) in moves.iter().enumerate() {
        if fail == Some(FailPoint::AfterMoves(i)) {
            return Err(io_err(&st, format!("simulated failure after {i} moves")));
        }
        let src = st.join(rel);
        if !src.exists() {
            continue; // moved before an interruption
        }
        let dst = dir.join(rel);
        if let Some(p) = dst.parent() {
            std::fs::create_dir_all(p).map_err(|e| io_err(p, e))?;
        }
        std::fs::rename(&src, &dst).map_err(|e| io_err(&dst, e))?;
    }
    for rel in remove {
        remove_file_and_empty_parents(dir, rel)?;
    }
    if fail == Some(FailPoint::BeforeState) {
        return Err(io_err(&st, "simulated failure before the state"));
    }
    let src = st.join(STATE_FILE);
    if src.exists() {
        std::fs::rename(&src, dir.join(STATE_FILE)).map_err(|e| io_err(dir, e))?;
    }
    std::fs::remove_dir_all(&st).map_err(|e| io_err(&st, e))
}

/// Removes `dir/rel` (already gone: removed before an interruption) and then each of
/// its parent folders inside `dir` that it left empty.
fn remove_file_and_empty_parents(dir: &Path, rel: &str) -> Result<(), IterError> {
    let path = dir.join(rel);
    match std::fs::remove_file(&path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err(&path, e)),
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
pub fn recover(dir: &Path) -> Result<Option<String>, IterError> {
    let st = dir.join(STAGING);
    if !st.exists() {
        return Ok(None);
    }
    if st.join(COMMIT).exists() {
        if let Err(e) = read_json::<CommitList>(&st.join(COMMIT)) {
            return Err(IterError::Refused(format!(
                "{e}: the list of an interrupted step is unreadable, so the step cannot be completed; delete the folder {} to discard it (the session returns to before that step)",
                st.display()
            )));
        }
        apply(dir, None)?;
        Ok(Some(
            "completed a committed step that had been interrupted".into(),
        ))
    } else {
        std::fs::remove_dir_all(&st).map_err(|e| io_err(&st, e))?;
        Ok(Some(
            "discarded an uncommitted step that had been interrupted".into(),
        ))
    }
}
