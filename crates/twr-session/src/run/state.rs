//! The engine state an update folder holds: the progress that proposed its drive, the
//! drives, and the tracked residual; refused when it is not that update's.

use std::path::Path;
use twr_engine::engine::{Progress, State};

use crate::error::{refused, Refusal, SessionError};
use crate::layout::{update_dir, DRIVE_DOFS_FILE, TRACKED_FILE, UPDATE_STATE_FILE};
use crate::store::{read_json, read_sig};

/// Refuses an update's `state.json` (at `path`) that does not belong to update
/// `number`: an edited or misplaced file, which would make the session write the wrong
/// update folders.
pub fn check_progress(path: &Path, number: usize, p: &Progress) -> Result<(), SessionError> {
    let consistent = p.update == number
        && p.history.len() < number
        && p.best.is_none_or(|b| b >= 1 && b < number)
        && p.history.iter().enumerate().all(|(i, r)| r.number == i + 1);
    if consistent {
        return Ok(());
    }
    Err(refused(Refusal::Corrupt, format!(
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
pub fn load_update_state(dir: &Path, number: usize) -> Result<State, SessionError> {
    let d = update_dir(dir, number);
    let progress: Progress = read_json(&d.join(UPDATE_STATE_FILE))?;
    check_progress(&d.join(UPDATE_STATE_FILE), number, &progress)?;
    let drive = read_sig(&d.join(DRIVE_DOFS_FILE))?.into_data();
    let best_drive = match progress.best {
        Some(b) => Some(read_sig(&update_dir(dir, b).join(DRIVE_DOFS_FILE))?.into_data()),
        None => None,
    };
    let tracked = match &progress.tracked_var {
        Some(var) => {
            let path = d.join(TRACKED_FILE);
            if !path.exists() {
                return Err(refused(Refusal::Missing, format!(
                    "{}: missing, and {} tracks a residual for this drive (robust.line_gain.track); restore the file twr wrote",
                    path.display(),
                    d.join(UPDATE_STATE_FILE).display()
                )));
            }
            let t = read_sig(&path)?.into_data();
            let len = drive.first().map_or(0, Vec::len);
            if t.len() != var.len() || t.iter().any(|c| c.len() != len) {
                return Err(refused(Refusal::Corrupt, format!(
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
