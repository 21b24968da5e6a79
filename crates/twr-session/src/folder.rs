//! Session folders coming into being: refusing a folder that holds files, building a
//! new one beside its destination and renaming it into place durably, clearing an
//! earlier session written over with `--force`, and the temporaries a kill leaves.

use std::path::{Path, PathBuf};

use crate::error::{io_at, refused, Refusal, SessionError};
use crate::layout::{
    folder_name, is_update_name, parent_of, CONFIG_FILE, SESSION_ENTRIES, TEMP_PREFIX, TEMP_SUFFIX,
    UPDATE_MARKERS,
};
use crate::store::{rename_durably, sync_dir, write_synced};

/// Refuses `dir` as the folder of a new session: a path that exists and is not a
/// folder, or (unless `force`) a folder that already holds files, so that an earlier
/// session is never overwritten without being asked. `instead`: what the user can do,
/// for the message.
pub fn check_new_folder(dir: &Path, force: bool, instead: &str) -> Result<(), SessionError> {
    if dir.exists() && !dir.is_dir() {
        return Err(refused(
            Refusal::Occupied,
            format!(
                "{}: this is a file, not a folder; give a folder for the session (created if missing)",
                dir.display()
            ),
        ));
    }
    let occupied = std::fs::read_dir(dir)
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if occupied && !force {
        return Err(refused(
            Refusal::Occupied,
            format!("{} already holds files; {instead}", dir.display()),
        ));
    }
    Ok(())
}

/// Whether `path` (named `name`) is a session's update folder: `update_` and digits,
/// holding a file an update writes (a user's own `update_2024` notes folder is not).
fn is_update_folder(path: &Path, name: &str) -> bool {
    is_update_name(name) && UPDATE_MARKERS.iter().any(|f| path.join(f).is_file())
}

/// Removes an earlier session's files from `dir` (written into with `--force`), so
/// that none of its updates is taken for the new session's: `config.toml` first (a
/// kill after it leaves a folder that is no session, not a mixed one), then what a
/// session writes. Files that are not a session's stay.
pub fn clear_earlier_session(dir: &Path) -> Result<(), SessionError> {
    let config = dir.join(CONFIG_FILE);
    if config.exists() {
        std::fs::remove_file(&config).map_err(io_at(&config))?;
        sync_dir(dir)?;
    }
    let entries = std::fs::read_dir(dir).map_err(io_at(dir))?;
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
        gone.map_err(io_at(&path))?;
    }
    Ok(())
}

/// A folder being built beside its destination `dir`, under a temporary name starting
/// with `prefix` (removed if it is dropped before [`Build::finish`]).
pub struct Build {
    tmp: tempfile::TempDir,
}

impl Build {
    /// Starts building the folder of `dir` as `PARENT/PREFIX*`, after removing the
    /// builds of that prefix that killed commands left (the caller holds the lock).
    pub fn new(dir: &Path, prefix: &str) -> Result<Self, SessionError> {
        let parent = parent_of(dir);
        std::fs::create_dir_all(&parent).map_err(io_at(&parent))?;
        remove_stale_builds(&parent, prefix);
        let tmp = tempfile::Builder::new()
            .prefix(prefix)
            .tempdir_in(&parent)
            .map_err(|e| crate::error::io_error(&parent, twr_formats::atomic::without_path(e)))?;
        Ok(Self { tmp })
    }

    /// The folder being built.
    pub fn path(&self) -> &Path {
        self.tmp.path()
    }

    /// Writes `bytes` as `rel` into the folder being built (synced to disk).
    pub fn write(&self, rel: &str, bytes: &[u8]) -> Result<(), SessionError> {
        write_synced(&self.path().join(rel), bytes)
    }

    /// Renames the built folder into place as `dir` (which must not exist, or be an
    /// empty folder, removed first), durably.
    pub fn finish(self, dir: &Path) -> Result<(), SessionError> {
        if dir.exists() {
            std::fs::remove_dir(dir).map_err(io_at(dir))?;
        }
        let built: PathBuf = self.tmp.keep();
        rename_durably(&built, dir).inspect_err(|_| {
            let _ = std::fs::remove_dir_all(&built);
        })
    }
}

/// The prefix of the build folders of `dir` for a command whose builds are named
/// `kind` (`.twr-new-NAME-` for `twr run`, `.NAME.init-` for `session init`).
pub fn build_prefix(dir: &Path, kind: BuildKind) -> String {
    let name = folder_name(dir);
    match kind {
        BuildKind::Run => format!("{}{name}-", crate::layout::BUILD_PREFIX),
        BuildKind::Init => format!(".{name}.init-"),
    }
}

/// Which command builds a folder (their build folders are named apart).
#[derive(Debug, Clone, Copy)]
pub enum BuildKind {
    /// `twr run`.
    Run,
    /// `twr session init`.
    Init,
}

/// Removes build folders (`prefix*`) that killed commands left in `parent`.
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
        } else if name.starts_with(TEMP_PREFIX)
            && name.ends_with(TEMP_SUFFIX)
            && std::fs::remove_file(&p).is_ok()
        {
            n += 1;
        }
    }
    n
}
