//! The session folder layout: every file name and path a session uses, in one place.
//!
//! ```text
//! config.toml          the configuration as used (all defaults written out)
//! target.csv           the target in the space's DOFs, as used
//! space.json           the control space (DOFs, t, drive map)
//! si/drive.csv         SI drive (rig drive channels, SI, exact); si/response.csv;
//!                      si/report.json; a second pass: si/drive_refine1.csv, ...
//! frf.json             the FRF of the controlled DOFs
//! update_NNN/          drive.csv (rig drive), drive_dofs.csv (DOF drives), state.json
//!                      (engine progress that proposed it), tracked.csv (the residual
//!                      predicted for the drive, with robust.line_gain.track),
//!                      response.csv, metrics.json
//! summary.json         status, stop reason, best update, every update's errors
//! report.html          the report, when written
//! `twr run` only:
//! session.json         the configuration as the session started, and the changes
//!                      accepted on resume since
//! run.json             the command and twr version that wrote it, its elapsed time
//! index.json           the SHA-256 of every file above written once, sealed
//! offline sessions only:
//! offline.json         the state of the cycle, the configuration record and the index
//! si/drive.drv, update_NNN/drive.drv (or _play.csv)   the files the rig plays
//! si/recorded.<ext>, update_NNN/recorded.<ext>        the responses as accepted
//! undo/step_KKK/       what the step that accepted response KKK replaced
//! .step/               a step being committed (COMMIT: its list)
//! ```
//!
//! Beside the folder: `.NAME.twr-lock`, the lock ([`crate::lock`]), and while a new
//! session is built, `.twr-new-NAME-*` (`twr run`) or `.NAME.init-*` (`session init`).

use std::path::{Path, PathBuf};

/// The configuration as used.
pub const CONFIG_FILE: &str = "config.toml";
/// The target in the space's DOFs.
pub const TARGET_FILE: &str = "target.csv";
/// The control space.
pub const SPACE_FILE: &str = "space.json";
/// The identification's folder.
pub const SI_DIR: &str = "si";
/// The SI report (`si/report.json`).
pub const SI_REPORT_FILE: &str = "si/report.json";
/// The identified FRF.
pub const FRF_FILE: &str = "frf.json";
/// The session's summary.
pub const SUMMARY_FILE: &str = "summary.json";
/// The report.
pub const REPORT_FILE: &str = "report.html";
/// `twr run`: the configuration as the session started, and the changes accepted.
pub const RUN_RECORD: &str = "session.json";
/// `twr run`: the command, version and time.
pub const RUN_INFO_FILE: &str = "run.json";
/// `twr run`: the index of the folder's files.
pub const INDEX_FILE: &str = "index.json";
/// Offline sessions: the state of the cycle.
pub const STATE_FILE: &str = "offline.json";
/// Offline sessions: the undo records.
pub const UNDO_DIR: &str = "undo";
/// Offline sessions: the staging folder of a step being committed.
pub const STAGING: &str = ".step";
/// In the staging folder: the commit list.
pub const COMMIT: &str = "COMMIT";

/// In an update folder: the rig drive (CSV, SI, engine names).
pub const DRIVE_FILE: &str = "drive.csv";
/// In an update folder: the DOF drives.
pub const DRIVE_DOFS_FILE: &str = "drive_dofs.csv";
/// In an update folder: the engine progress that proposed the drive.
pub const UPDATE_STATE_FILE: &str = "state.json";
/// In an update folder: the residual predicted for its drive (with
/// `robust.line_gain.track`).
pub const TRACKED_FILE: &str = "tracked.csv";
/// In an update folder: the response as the engine used it.
pub const RESPONSE_FILE: &str = "response.csv";
/// In an update folder: the update's record.
pub const METRICS_FILE: &str = "metrics.json";

/// Suffix of the lock file kept beside a session folder (`.NAME.twr-lock`).
pub const LOCK_SUFFIX: &str = ".twr-lock";
/// Prefix of the folder a new `twr run` session is built in, beside its destination.
pub const BUILD_PREFIX: &str = ".twr-new-";
/// Prefix and suffix of the temporary files an atomic write leaves when killed.
pub const TEMP_PREFIX: &str = ".twr-";
/// See [`TEMP_PREFIX`].
pub const TEMP_SUFFIX: &str = ".tmp";

/// Top-level entries a run or an offline session writes into its folder (besides the
/// `update_NNN` folders): what `--force` clears of an earlier session.
pub const SESSION_ENTRIES: [&str; 11] = [
    RUN_RECORD,
    TARGET_FILE,
    SPACE_FILE,
    SI_DIR,
    FRF_FILE,
    SUMMARY_FILE,
    INDEX_FILE,
    RUN_INFO_FILE,
    REPORT_FILE,
    STATE_FILE,
    UNDO_DIR,
];

/// Files of which one marks an `update_NNN` folder as a session's.
pub const UPDATE_MARKERS: [&str; 4] = [UPDATE_STATE_FILE, DRIVE_FILE, METRICS_FILE, RESPONSE_FILE];

/// Name of the folder of update `n` (`update_NNN`).
pub fn update_name(n: usize) -> String {
    format!("update_{n:03}")
}

/// Folder of update `n` of the session in `dir`.
pub fn update_dir(dir: &Path, n: usize) -> PathBuf {
    dir.join(update_name(n))
}

/// `file` of update `n`, relative to the session folder (`update_NNN/file`).
pub fn update_file(n: usize, file: &str) -> String {
    format!("{}/{file}", update_name(n))
}

/// Whether `name` is that of an update folder: `update_` and digits.
pub fn is_update_name(name: &str) -> bool {
    name.strip_prefix("update_")
        .is_some_and(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
}

/// The suffix of identification pass `pass`'s files (`""`, `_refine1`, ...).
pub fn si_suffix(pass: usize) -> String {
    if pass == 0 {
        String::new()
    } else {
        format!("_refine{pass}")
    }
}

/// The folder `dir` is in (`.` for a bare name).
pub fn parent_of(dir: &Path) -> PathBuf {
    match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The name of the folder `dir` (`session` where it has none).
pub fn folder_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".into())
}

/// The lock file of session folder `dir`: `.NAME.twr-lock` beside it, so that a folder
/// that does not exist yet (being built under a temporary name) can be locked too, and
/// the folder's own contents are only the session's.
pub fn lock_path(dir: &Path) -> PathBuf {
    parent_of(dir).join(format!(".{}{LOCK_SUFFIX}", folder_name(dir)))
}

/// Offline sessions: the undo record of the step that accepts response `k` (relative
/// folder, `undo/step_KKK`).
pub fn undo_record(k: usize) -> String {
    format!("{UNDO_DIR}/step_{k:03}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_those_sessions_have_always_had() {
        assert_eq!(update_file(7, METRICS_FILE), "update_007/metrics.json");
        assert_eq!(update_dir(Path::new("s"), 12), Path::new("s/update_012"));
        assert!(
            is_update_name("update_001")
                && !is_update_name("update_")
                && !is_update_name("update_x1")
        );
        assert_eq!(si_suffix(0), "");
        assert_eq!(si_suffix(1), "_refine1");
        assert_eq!(lock_path(Path::new("a/run")), Path::new("a/.run.twr-lock"));
        assert_eq!(lock_path(Path::new("run")), Path::new("./.run.twr-lock"));
        assert_eq!(undo_record(3), "undo/step_003");
    }
}
