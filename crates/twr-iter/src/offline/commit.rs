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

/// Stages `files` and the new state, commits, moves them into place (state last).
pub(super) fn commit(
    dir: &Path,
    files: StepFiles,
    state: &OfflineState,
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
    // The index is part of the state this step commits: it names the files of the
    // step as they will be once it is applied.
    let mut state = state.clone();
    index::record(&mut state.index, files.0.iter().map(|(r, b)| (r, b)));
    index::seal(&mut state)?;
    let state = &state;
    let mut list = Vec::new();
    for (rel, bytes) in &files.0 {
        write_file(&st.join(rel), bytes)?;
        list.push(rel.clone());
    }
    write_file(&st.join(STATE_FILE), &json_bytes(state, STATE_FILE)?)?;
    if fail == Some(FailPoint::BeforeCommit) {
        return Err(io_err(&st, "simulated failure before the commit"));
    }
    let tmp = st.join(format!("{COMMIT}.tmp"));
    write_file(&tmp, &json_bytes(&list, COMMIT)?)?;
    std::fs::rename(&tmp, st.join(COMMIT)).map_err(|e| io_err(&st, e))?;
    apply(dir, fail)
}

/// Moves a committed staging folder into place.
pub(super) fn apply(dir: &Path, fail: Option<FailPoint>) -> Result<(), IterError> {
    let st = dir.join(STAGING);
    let list: Vec<String> = read_json(&st.join(COMMIT))?;
    for (i, rel) in list.iter().enumerate() {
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
    let src = st.join(STATE_FILE);
    if src.exists() {
        std::fs::rename(&src, dir.join(STATE_FILE)).map_err(|e| io_err(dir, e))?;
    }
    std::fs::remove_dir_all(&st).map_err(|e| io_err(&st, e))
}

/// Completes or discards a step an interrupted command left; says which.
pub fn recover(dir: &Path) -> Result<Option<String>, IterError> {
    let st = dir.join(STAGING);
    if !st.exists() {
        return Ok(None);
    }
    if st.join(COMMIT).exists() {
        if let Err(e) = read_json::<Vec<String>>(&st.join(COMMIT)) {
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
