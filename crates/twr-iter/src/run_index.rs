//! The index of a `twr run` folder (`index.json`): the SHA-256 of every file a run
//! writes once and reads back on resume (target, space, SI records, FRF, every
//! update's drives, state, response and metrics), with a seal over the index itself,
//! as offline sessions keep theirs ([`crate::offline::checksum`]).
//!
//! A file is recorded from the bytes just written (atomically) and the index is saved
//! after each step's files, so an interrupted step leaves files that are either absent
//! from the index or match it: a kill at any moment never makes a folder's own files
//! look edited (a file about to be removed is forgotten, and the index saved, first). Files rewritten on purpose are
//! not indexed: `summary.json` (every update), `run.json` (the clock), and
//! `config.toml` with `session.json`, which the configuration record holds (it names
//! the key that changed and can accept the change). A folder of an older twr has no
//! index and is not checked.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

use crate::offline::checksum;
use crate::offline::index::{short, verify_listed, Listing};
use crate::offline::json_bytes;
use crate::{io_err, IterError};

/// File name of the index in a run folder.
pub const INDEX_FILE: &str = "index.json";

/// A run folder's files with their checksums, and the seal of that list.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunIndex {
    /// Relative path (with `/`) -> `sha256:` and 64 hex digits.
    pub files: BTreeMap<String, String>,
    /// The checksum of `files` as JSON: an index edited by hand does not match it.
    pub seal: String,
}

/// The seal of `files`.
fn seal_of(files: &BTreeMap<String, String>) -> Result<String, IterError> {
    let text = serde_json::to_string(files).map_err(|e| IterError::Numerics(e.to_string()))?;
    Ok(checksum(text.as_bytes()))
}

impl RunIndex {
    /// The index of the run folder `dir`, verified: its seal, then every file it lists
    /// (the first missing or changed one is refused, named, with the way out). `None`
    /// for a folder without an index (an older twr).
    pub fn load_verified(dir: &Path) -> Result<Option<RunIndex>, IterError> {
        let path = dir.join(INDEX_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let edited = |why: String| {
            IterError::Refused(format!(
                "{}: {why}: it is the run's index of its files, so nothing in the folder can be trusted to it; restore the file twr wrote (from a backup), or start a new run",
                path.display()
            ))
        };
        let index: RunIndex = serde_json::from_str(&text)
            .map_err(|e| edited(format!("not an index twr wrote ({e})")))?;
        let got = seal_of(&index.files)?;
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
    pub fn forget(&mut self, dir: &Path, drop: impl Fn(&str) -> bool) -> Result<(), IterError> {
        let before = self.files.len();
        self.files.retain(|k, _| !drop(k));
        if self.files.len() == before {
            return Ok(());
        }
        self.save(dir)
    }

    /// Seals the index and writes it into `dir`.
    pub fn save(&mut self, dir: &Path) -> Result<(), IterError> {
        self.seal = seal_of(&self.files)?;
        let path = dir.join(INDEX_FILE);
        let bytes = json_bytes(self, INDEX_FILE)?;
        twr_formats::atomic::write_bytes_atomic(&path, &bytes).map_err(|e| io_err(&path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
