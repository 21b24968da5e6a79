//! The session's index of its files: every file a step wrote (configuration, target,
//! space, drives, the responses as accepted, the FRF, the states, the metrics, the
//! summary), each with the SHA-256 of its bytes, kept in `offline.json`.
//!
//! The index is part of the state a step commits (`.step/offline.json`, moved into
//! place last), so it always describes the files of the last whole step: a kill at any
//! moment leaves a folder whose index holds (the interrupted step is completed or
//! discarded first). [`verify`] refuses a file edited, truncated or removed since, with
//! its name and what to do. `config.toml` is held by the configuration check instead
//! (which names the changed key and can accept the change). `offline.json` itself
//! carries a seal, the checksum of its own content ([`verify_seal`]), so that the index
//! cannot be edited along with a file it lists.

use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::Path;

use super::{json_bytes, OfflineState, STATE_FILE};
use crate::{io_err, IterError};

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
pub(super) fn record<'a>(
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
fn seal_of(state: &OfflineState) -> Result<String, IterError> {
    let mut s = state.clone();
    s.seal = None;
    Ok(checksum(&json_bytes(&s, STATE_FILE)?))
}

/// Seals `state` (sets [`OfflineState::seal`]) before it is written.
pub(super) fn seal(state: &mut OfflineState) -> Result<(), IterError> {
    state.seal = Some(seal_of(state)?);
    Ok(())
}

/// Refuses a state (read from `path`) whose seal does not match it: `offline.json`
/// edited by hand (the index with it). A state without a seal (an older twr) passes.
pub fn verify_seal(path: &Path, state: &OfflineState) -> Result<(), IterError> {
    let Some(want) = &state.seal else {
        return Ok(());
    };
    let got = seal_of(state)?;
    if got == *want {
        return Ok(());
    }
    Err(IterError::Refused(format!(
        "{}: was changed since twr wrote it (its seal {} does not match its content, {}): it is the session's state and index, so nothing in the folder can be trusted to it; restore the file twr wrote (from a backup), or start a new session with `twr session init`",
        path.display(),
        short(want),
        short(&got)
    )))
}

/// The file of `dir` a session's configuration check holds instead of the index.
const CONFIG: &str = "config.toml";

/// Refuses a session whose files differ from its index: the first file (in path
/// order) that is missing or whose bytes have another checksum, named with the way
/// out. A session of an older twr (no index) is not checked.
pub fn verify(dir: &Path, state: &OfflineState) -> Result<(), IterError> {
    verify_listed(
        dir,
        state
            .index
            .iter()
            .filter(|(rel, _)| rel.as_str() != CONFIG && !is_undo_record(rel)),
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
pub(super) fn is_undo_record(rel: &str) -> bool {
    rel.strip_prefix(super::UNDO_DIR)
        .is_some_and(|r| r.starts_with('/'))
}

/// Refuses the undo record `rec` (relative folder) when a file of it that the index
/// lists is missing or differs.
pub(super) fn verify_undo_record(
    dir: &Path,
    state: &OfflineState,
    rec: &str,
) -> Result<(), IterError> {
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
pub(crate) struct Listing<'a> {
    /// The file that lists the checksums.
    pub file: &'a str,
    /// Where a missing file may be restored from.
    pub missing_from: &'a str,
    /// The way out other than restoring.
    pub or_else: &'a str,
}

/// Refuses the first of `files` (relative path, checksum) in `dir` that is missing or
/// whose bytes have another checksum, naming it and the way out (`listing`). Shared by
/// offline sessions and `twr run` folders ([`crate::run_index`]).
pub(crate) fn verify_listed<'a>(
    dir: &Path,
    files: impl IntoIterator<Item = (&'a String, &'a String)>,
    listing: &Listing,
) -> Result<(), IterError> {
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
                return Err(IterError::Refused(format!(
                    "{}: missing: twr wrote it and {file} lists it, so the session cannot go on without it; restore the file (from {missing_from}), or {or_else}",
                    path.display()
                )))
            }
            Err(e) => return Err(io_err(&path, e)),
        };
        let got = checksum(&bytes);
        if got != *want {
            return Err(IterError::Refused(format!(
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
pub(crate) fn short(c: &str) -> &str {
    let end = "sha256:".len() + 12;
    &c[..c.len().min(end)]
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
}
