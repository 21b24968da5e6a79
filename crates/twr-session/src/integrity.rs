//! Integrity of a session folder: the SHA-256 of every file a session writes, kept in
//! an index with a seal over the index itself, so that a file edited, truncated,
//! replaced or removed since twr wrote it is refused by name.
//!
//! - `twr run` folders keep theirs in `index.json` ([`RunIndex`]): a file is recorded
//!   from the bytes just written (atomically) and the index is saved after each step's
//!   files, so an interrupted step leaves files that are either absent from the index
//!   or match it: a kill at any moment never makes a folder's own files look edited (a
//!   file about to be removed is forgotten, and the index saved, first). Files rewritten
//!   on purpose are not indexed: `summary.json` (every update), `run.json` (the clock),
//!   and `config.toml` with `session.json`, which the configuration record holds (it
//!   names the key that changed and can accept the change). A folder of an older twr
//!   has no index and is not checked.
//! - Offline sessions keep theirs in `offline.json` ([`OfflineState::index`]): part of
//!   the state a step commits (moved into place last), so it always describes the files
//!   of the last whole step. `offline.json` carries a seal, the checksum of its own
//!   content ([`verify_seal`]), so that the index cannot be edited along with a file it
//!   lists. `config.toml` is held by the configuration check instead.
//!
//! Checksums are SHA-256 and nothing else: the same function marks a file, a response
//! accepted (duplicates), the drive awaiting one, and the seals.

use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{io_error, refused, Refusal, SessionError};
use crate::layout::{CONFIG_FILE, INDEX_FILE, STATE_FILE, UNDO_DIR};
use crate::schema::{OfflineState, RunIndex};
use crate::store::{json_bytes, write_atomic};

/// The index's checksum of `bytes`: `sha256:` and 64 hex digits.
pub fn checksum(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    let mut s = String::with_capacity(7 + 64);
    s.push_str("sha256:");
    for b in d {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// Records `files` (relative path -> bytes) in `index`, replacing older entries of the
/// same path.
pub fn record_files<'a>(
    index: &mut BTreeMap<String, String>,
    files: impl IntoIterator<Item = (&'a String, &'a Vec<u8>)>,
) {
    for (rel, bytes) in files {
        if rel != STATE_FILE {
            index.insert(rel.clone(), checksum(bytes));
        }
    }
}

/// The checksum of `state` serialised with its seal empty.
fn seal_of_state(state: &OfflineState) -> Result<String, SessionError> {
    let mut s = state.clone();
    s.seal = None;
    Ok(checksum(&json_bytes(&s, STATE_FILE)?))
}

/// Seals `state` (sets [`OfflineState::seal`]) before it is written.
pub fn seal_state(state: &mut OfflineState) -> Result<(), SessionError> {
    state.seal = Some(seal_of_state(state)?);
    Ok(())
}

/// Refuses a state (read from `path`) whose seal does not match it: `offline.json`
/// edited by hand (the index with it). A state without a seal (an older twr) passes.
pub fn verify_seal(path: &Path, state: &OfflineState) -> Result<(), SessionError> {
    let Some(want) = &state.seal else {
        return Ok(());
    };
    let got = seal_of_state(state)?;
    if got == *want {
        return Ok(());
    }
    Err(refused(Refusal::Edited, format!(
        "{}: was changed since twr wrote it (its seal {} does not match its content, {}): it is the session's state and index, so nothing in the folder can be trusted to it; restore the file twr wrote (from a backup), or start a new session with `twr session init`",
        path.display(),
        short(want),
        short(&got)
    )))
}

/// Refuses a session whose files differ from its index: the first file (in path
/// order) that is missing or whose bytes have another checksum, named with the way
/// out. A session of an older twr (no index) is not checked.
pub fn verify(dir: &Path, state: &OfflineState) -> Result<(), SessionError> {
    verify_listed(
        dir,
        state
            .index
            .iter()
            .filter(|(rel, _)| rel.as_str() != CONFIG_FILE && !is_undo_record(rel)),
        &Listing {
            file: STATE_FILE,
            missing_from: "a backup or the recorder",
            or_else: "start a new session with `twr session init`",
        },
    )
}

/// Whether `rel` lies in the undo records (`undo/`): history the session does not need
/// to go on, so it may be deleted to save space; `undo` holds the one record it uses
/// to the index ([`verify_undo_record`]).
pub fn is_undo_record(rel: &str) -> bool {
    rel.strip_prefix(UNDO_DIR)
        .is_some_and(|r| r.starts_with('/'))
}

/// Refuses the undo record `rec` (relative folder) when a file of it that the index
/// lists is missing or differs.
pub fn verify_undo_record(dir: &Path, state: &OfflineState, rec: &str) -> Result<(), SessionError> {
    let prefix = format!("{rec}/");
    verify_listed(
        dir,
        state
            .index
            .iter()
            .filter(|(rel, _)| rel.starts_with(&prefix)),
        &Listing {
            file: STATE_FILE,
            missing_from: "a backup",
            or_else: "go on without taking this response back",
        },
    )
}

/// Where a list of checksums is kept and what a refusal offers instead.
pub struct Listing<'a> {
    /// The file that lists the checksums.
    pub file: &'a str,
    /// Where a missing file may be restored from.
    pub missing_from: &'a str,
    /// The way out other than restoring.
    pub or_else: &'a str,
}

/// Refuses the first of `files` (relative path, checksum) in `dir` that is missing or
/// whose bytes have another checksum, naming it and the way out (`listing`). Shared by
/// offline sessions and `twr run` folders ([`RunIndex`]).
pub fn verify_listed<'a>(
    dir: &Path,
    files: impl IntoIterator<Item = (&'a String, &'a String)>,
    listing: &Listing,
) -> Result<(), SessionError> {
    let Listing {
        file,
        missing_from,
        or_else,
    } = listing;
    for (rel, want) in files {
        let path = dir.join(rel);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(refused(Refusal::Missing, format!(
                    "{}: missing: twr wrote it and {file} lists it, so the session cannot go on without it; restore the file (from {missing_from}), or {or_else}",
                    path.display()
                )))
            }
            Err(e) => return Err(io_error(&path, e)),
        };
        let got = checksum(&bytes);
        if got != *want {
            return Err(refused(Refusal::Edited, format!(
                "{}: was changed since twr wrote it ({} in {file}, the file has {}): edited, truncated or replaced; restore the file twr wrote (from a backup), or {or_else}",
                path.display(),
                short(want),
                short(&got)
            )));
        }
    }
    Ok(())
}

/// The first 12 hex digits of a checksum, enough to tell two apart in a message.
pub fn short(c: &str) -> &str {
    let end = "sha256:".len() + 12;
    &c[..c.len().min(end)]
}

/// The seal of `files`.
fn seal_of_files(files: &BTreeMap<String, String>) -> Result<String, SessionError> {
    let text =
        serde_json::to_string(files).map_err(crate::error::json_at(Path::new(INDEX_FILE)))?;
    Ok(checksum(text.as_bytes()))
}

impl RunIndex {
    /// The index of the run folder `dir`, verified: its seal, then every file it lists
    /// (the first missing or changed one is refused, named, with the way out). `None`
    /// for a folder without an index (an older twr).
    pub fn load_verified(dir: &Path) -> Result<Option<RunIndex>, SessionError> {
        let path = dir.join(INDEX_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| io_error(&path, e))?;
        let edited = |why: String| {
            refused(Refusal::Edited, format!(
                "{}: {why}: it is the run's index of its files, so nothing in the folder can be trusted to it; restore the file twr wrote (from a backup), or start a new run",
                path.display()
            ))
        };
        let index: RunIndex = serde_json::from_str(&text)
            .map_err(|e| edited(format!("not an index twr wrote ({e})")))?;
        let got = seal_of_files(&index.files)?;
        if got != index.seal {
            return Err(edited(format!(
                "was changed since twr wrote it (its seal {} does not match its content, {})",
                short(&index.seal),
                short(&got)
            )));
        }
        verify_listed(
            dir,
            &index.files,
            &Listing {
                file: INDEX_FILE,
                missing_from: "a backup",
                or_else: "start a new run",
            },
        )?;
        Ok(Some(index))
    }

    /// Records `bytes` as the content of the file `rel` (written just now); the index
    /// is written by [`RunIndex::save`].
    pub fn record(&mut self, rel: &str, bytes: &[u8]) {
        self.files.insert(rel.to_string(), checksum(bytes));
    }

    /// Whether the index lists the file `rel` (relative path, with `/`).
    pub fn lists(&self, rel: &str) -> bool {
        self.files.contains_key(rel)
    }

    /// Forgets the files for which `drop` holds (they are about to be written again)
    /// and writes the index.
    pub fn forget(&mut self, dir: &Path, drop: impl Fn(&str) -> bool) -> Result<(), SessionError> {
        let before = self.files.len();
        self.files.retain(|k, _| !drop(k));
        if self.files.len() == before {
            return Ok(());
        }
        self.save(dir)
    }

    /// Seals the index and writes it into `dir`.
    pub fn save(&mut self, dir: &Path) -> Result<(), SessionError> {
        self.seal = seal_of_files(&self.files)?;
        let path = dir.join(INDEX_FILE);
        let bytes = json_bytes(self, INDEX_FILE)?;
        write_atomic(&path, &bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksums_are_sha256_and_differ_for_one_changed_byte() {
        // SHA-256("abc"), FIPS 180-2 appendix B.1.
        assert_eq!(
            checksum(b"abc"),
            "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_ne!(checksum(b"abc"), checksum(b"abd"));
    }

    #[test]
    fn an_index_refuses_a_changed_or_missing_file_and_an_edited_seal() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        std::fs::create_dir(d.join("u")).unwrap();
        std::fs::write(d.join("a.csv"), b"1,2\n").unwrap();
        std::fs::write(d.join("u/b.json"), b"{}").unwrap();
        let mut ix = RunIndex::default();
        ix.record("a.csv", b"1,2\n");
        ix.record("u/b.json", b"{}");
        ix.save(d).unwrap();
        assert_eq!(RunIndex::load_verified(d).unwrap(), Some(ix.clone()));
        // One byte changed.
        std::fs::write(d.join("a.csv"), b"1,3\n").unwrap();
        let e = RunIndex::load_verified(d).unwrap_err().to_string();
        assert!(e.contains("a.csv: was changed since twr wrote it"), "{e}");
        std::fs::write(d.join("a.csv"), b"1,2\n").unwrap();
        // Missing.
        std::fs::remove_file(d.join("u/b.json")).unwrap();
        let e = RunIndex::load_verified(d).unwrap_err().to_string();
        assert!(e.contains("b.json: missing"), "{e}");
        // Forgotten, it is no longer asked for.
        ix.forget(d, |k| k.starts_with("u/")).unwrap();
        assert!(RunIndex::load_verified(d).unwrap().is_some());
        // The index edited along with a file: the seal no longer matches.
        std::fs::write(d.join("a.csv"), b"9\n").unwrap();
        let text = std::fs::read_to_string(d.join(INDEX_FILE)).unwrap();
        let forged = text.replace(&checksum(b"1,2\n"), &checksum(b"9\n"));
        assert_ne!(forged, text);
        std::fs::write(d.join(INDEX_FILE), forged).unwrap();
        let e = RunIndex::load_verified(d).unwrap_err().to_string();
        assert!(
            e.contains("index.json: was changed since twr wrote it (its seal"),
            "{e}"
        );
        // No index: an older twr's folder, not checked.
        std::fs::remove_file(d.join(INDEX_FILE)).unwrap();
        assert_eq!(RunIndex::load_verified(d).unwrap(), None);
    }
}
