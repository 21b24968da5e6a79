//! The folders twr leaves, and the refusals that must leave them as they were.

use super::{s, stderr, twr};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;

/// What a folder holds: each path below it (relative to it) with its bytes.
pub type Tree = BTreeMap<PathBuf, Vec<u8>>;

/// Every file and folder under `dir` (hidden ones included), a folder with no bytes: a
/// folder created empty counts as a change.
pub fn tree(dir: &Path) -> Tree {
    walk(dir, true)
}

/// Every file under `dir` (hidden ones included), without the folders.
pub fn files(dir: &Path) -> Tree {
    walk(dir, false)
}

fn walk(dir: &Path, folders: bool) -> Tree {
    fn into(base: &Path, d: &Path, folders: bool, out: &mut Tree) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(base).unwrap().to_path_buf();
            if p.is_dir() {
                if folders {
                    out.insert(rel, Vec::new());
                }
                into(base, &p, folders, out);
            } else {
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = Tree::new();
    into(dir, dir, folders, &mut out);
    out
}

/// The names of the entries directly in `dir` that start with `prefix`.
pub fn names_starting(dir: &Path, prefix: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix))
        .collect()
}

/// Checks that `o` exited `code` naming every one of `words` on stderr; returns its
/// stderr, or what was not so.
pub fn refusal(o: &Output, code: i32, words: &[&str]) -> Result<String, String> {
    let err = stderr(o);
    if o.status.code() != Some(code) {
        return Err(format!(
            "expected exit {code}, got {:?}; stderr: {err}",
            o.status.code()
        ));
    }
    match words.iter().find(|w| !err.contains(**w)) {
        Some(w) => Err(format!("expected '{w}' in: {err}")),
        None => Ok(err),
    }
}

/// [`refusal`], panicking with what was not so.
pub fn assert_refusal(o: &Output, code: i32, words: &[&str]) -> String {
    refusal(o, code, words).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs `twr ARGS`, asserting that it was refused as [`refusal`] says; returns its
/// stderr.
pub fn refuses(args: &[&str], code: i32, words: &[&str]) -> String {
    refusal(&twr(args), code, words).unwrap_or_else(|e| panic!("twr {}: {e}", args.join(" ")))
}

/// Runs `twr ARGS` and checks that it was refused as [`refusal`] says and that no file
/// or folder under `watch` was created, changed or removed; returns its stderr, or what
/// was not so (for a table of cases to report every failing one).
pub fn try_refused(
    watch: &Path,
    args: &[&str],
    code: i32,
    words: &[&str],
) -> Result<String, String> {
    let before = tree(watch);
    let o = twr(args);
    refusal(&o, code, words)
        .and_then(|err| unchanged(watch, &before).map(|()| err))
        .map_err(|e| format!("twr {}: {e}", args.join(" ")))
}

/// [`try_refused`], panicking with what was not so.
pub fn refused(watch: &Path, args: &[&str], code: i32, words: &[&str]) -> String {
    try_refused(watch, args, code, words).unwrap_or_else(|e| panic!("{e}"))
}

/// Whether `dir` still holds `before` ([`tree`]): else what was created, and what was
/// changed or removed.
pub fn unchanged(dir: &Path, before: &Tree) -> Result<(), String> {
    let after = tree(dir);
    let created: Vec<&PathBuf> = after.keys().filter(|k| !before.contains_key(*k)).collect();
    let changed: Vec<&PathBuf> = before
        .iter()
        .filter(|(k, v)| after.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    if created.is_empty() && changed.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "in {}: created {created:?}, changed or removed {changed:?}",
            s(dir)
        ))
    }
}

/// Panics with every message of `failures`, if there is one (the cases of a table are
/// all run before a test fails, so that one run names every failing case).
pub fn assert_none(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
