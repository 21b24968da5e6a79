//! The study framework: a [`Study`] is settings, a canonical list of case ids, a pure
//! case runner and an assembly. Whole runs, single cases in files and merges of case
//! files all go through `assemble`, so they give the same bytes.
//!
//! A case file (`twr study NAME --case ID --json FILE`):
//!
//! ```json
//! { "study": "paper", "twr_version": "0.1.0", "settings": { ... },
//!   "case": "road/F/two-stage", "result": { ... } }
//! ```
//!
//! A study file (the whole run, or the merge of every case file): `study`,
//! `twr_version`, `settings`, then the study's own fields (`cases`, ...).
//!
//! Byte-for-byte equality holds because a whole run passes every case result through
//! the same JSON text a case file holds (`serde_json` with `float_roundtrip` reads an
//! `f64` back bit-identical), then assembles exactly as a merge does.

use rayon::iter::{IntoParallelRefIterator, ParallelIterator};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::error::StudyError;

/// The version of twr that ran a case, recorded in case and study files: results of
/// different versions are not mixed.
pub const TWR_VERSION: &str = env!("CARGO_PKG_VERSION");

/// A case's stable, human-readable id: parts joined by `/` (e.g. `road/F/two-stage`,
/// `sine/C/modal`). Each part is non-empty and holds no `/` and no whitespace, so an id
/// is one shell word and, with `/` replaced, a file name.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct CaseId(String);

impl CaseId {
    /// The id of `parts`, refused when a part is empty or holds `/` or whitespace.
    pub fn from_parts(parts: &[&str]) -> Result<CaseId, StudyError> {
        for p in parts {
            if p.is_empty() || p.contains('/') || p.chars().any(char::is_whitespace) {
                return Err(StudyError::Settings(format!(
                    "case id part '{p}' (of {parts:?}) must be non-empty, without '/' or whitespace"
                )));
            }
        }
        Ok(CaseId(parts.join("/")))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The parts of the id.
    pub fn parts(&self) -> Vec<&str> {
        self.0.split('/').collect()
    }
}

impl fmt::Display for CaseId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A study: settings, a canonical list of independent cases, a case runner and an
/// assembly of the case results.
///
/// `run_case` must be a pure function of (settings, id): no state carried between
/// cases (a cache of a deterministic intermediate is fine), seeded randomness only, no
/// dependence on the thread count. Then a whole run, any sharding of it and any
/// thread count give the same bytes.
pub trait Study: Sync + Sized {
    /// The study's name, as on the command line (`twr study NAME`) and in files.
    const NAME: &'static str;
    /// Everything that changes results (noise, seeds, physics, targets, durations,
    /// which conditions, ...); recorded in every case file.
    type Settings: Serialize + DeserializeOwned + Clone + fmt::Debug + Send + Sync;
    /// The result of one case (its JSON is the case file's `result`).
    type Case: Serialize + DeserializeOwned + Send;
    /// The study's fields of the study file besides `study`, `twr_version` and
    /// `settings` (serialised flattened: it must be a struct or map without those keys).
    type Output: Serialize;

    /// The study of `settings`, refused (naming the setting, its value and what is
    /// allowed) when they are wrong.
    fn new(settings: Self::Settings) -> Result<Self, StudyError>;

    /// The settings.
    fn settings(&self) -> &Self::Settings;

    /// Every case id, in the canonical order of the study file; unique.
    fn case_ids(&self) -> Vec<CaseId>;

    /// Runs case `id` (one of [`Study::case_ids`]).
    fn run_case(&self, id: &CaseId) -> Result<Self::Case, StudyError>;

    /// The study's fields from every case's result, in the canonical order.
    fn assemble(&self, cases: Vec<Self::Case>) -> Result<Self::Output, StudyError>;
}

/// A case file: one case's result with what it was run with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseFile<S, R> {
    /// The study's name.
    pub study: String,
    /// The twr version that ran the case.
    pub twr_version: String,
    /// The study's settings.
    pub settings: S,
    /// The case id.
    pub case: CaseId,
    /// The case's result.
    pub result: R,
}

/// A case file as read, before its study is known.
pub type RawCaseFile = CaseFile<Value, Value>;

/// The study file's header and the study's fields, in that order.
#[derive(Serialize)]
struct StudyFile<'a, S, O> {
    study: &'a str,
    twr_version: &'a str,
    settings: &'a S,
    #[serde(flatten)]
    output: &'a O,
}

/// A whole study: its fields, and the exact JSON text of its study file.
#[derive(Debug, Clone)]
pub struct Whole<O> {
    /// The study's fields (e.g. the cases, for printing tables).
    pub output: O,
    /// The study file's text (pretty JSON), as `--json` writes it.
    pub json: String,
}

/// What [`run_case_file`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaseOutcome {
    /// The case ran and its file was written.
    Ran,
    /// The file already held this case's result for the same settings: nothing done.
    Skipped,
}

/// The case ids of `study`, one a line (`twr study NAME --list`).
pub fn list_cases<S: Study>(study: &S) -> String {
    study
        .case_ids()
        .iter()
        .map(|id| format!("{id}\n"))
        .collect()
}

/// Runs every case of `study` in parallel (rayon) and assembles them; `done(id)` is
/// called as each case finishes (in completion order, from the worker threads: e.g.
/// to advance a progress bar).
pub fn run_whole<S: Study>(
    study: &S,
    done: &(dyn Fn(&CaseId) + Sync),
) -> Result<Whole<S::Output>, StudyError> {
    let ids = study.case_ids();
    let results: Vec<Value> = ids
        .par_iter()
        .map(|id| {
            let r = study.run_case(id)?;
            let v = through_json_text(&r).map_err(|e| StudyError::case(id, e))?;
            done(id);
            Ok(v)
        })
        .collect::<Result<_, StudyError>>()?;
    assemble(study, TWR_VERSION, ids.into_iter().zip(results).collect())
}

/// `value` written as JSON text and read back: what a case file gives a merge.
fn through_json_text<T: Serialize>(value: &T) -> Result<Value, serde_json::Error> {
    serde_json::from_str(&serde_json::to_string(value)?)
}

/// The study file of `study` from its case results (every case, canonical order),
/// recorded as run by twr `version`.
fn assemble<S: Study>(
    study: &S,
    version: &str,
    results: Vec<(CaseId, Value)>,
) -> Result<Whole<S::Output>, StudyError> {
    let cases = results
        .into_iter()
        .map(|(id, v)| serde_json::from_value::<S::Case>(v).map_err(|e| StudyError::case(&id, e)))
        .collect::<Result<Vec<_>, _>>()?;
    let output = study.assemble(cases)?;
    let file = StudyFile {
        study: S::NAME,
        twr_version: version,
        settings: study.settings(),
        output: &output,
    };
    let json = serde_json::to_string_pretty(&file).map_err(|source| StudyError::Encode {
        what: "study file",
        source,
    })?;
    Ok(Whole { output, json })
}

/// The case of `study` named `id`, or an error listing a few ids.
pub fn find_case<S: Study>(study: &S, id: &str) -> Result<CaseId, StudyError> {
    let ids = study.case_ids();
    if let Some(c) = ids.iter().find(|c| c.as_str() == id) {
        return Ok(c.clone());
    }
    let few: Vec<&str> = ids.iter().take(3).map(CaseId::as_str).collect();
    Err(StudyError::UnknownCase {
        study: S::NAME.into(),
        id: id.into(),
        hint: format!(
            "{} cases with these settings, e.g. {}; `twr study {} --list` lists them",
            ids.len(),
            few.join(", "),
            S::NAME
        ),
    })
}

/// Runs case `id` of `study` into the case file `path`, atomically. When `path`
/// already holds this case's result for the same study, settings and twr version,
/// nothing is done ([`CaseOutcome::Skipped`]): a rerun array task is idempotent. A file
/// holding anything else is refused, not overwritten, unless `force`.
pub fn run_case_file<S: Study>(
    study: &S,
    id: &str,
    path: &Path,
    force: bool,
) -> Result<CaseOutcome, StudyError> {
    let id = find_case(study, id)?;
    let settings = settings_value(study)?;
    if path.exists() && !force {
        let existing = read_case_file(path).map_err(|e| {
            StudyError::Refused(format!(
                "{}; it is not overwritten (pass --force to replace it)",
                e.sentence()
            ))
        })?;
        check_same_case::<S>(&existing, &settings, &id, path)?;
        serde_json::from_value::<S::Case>(existing.result).map_err(|e| {
            StudyError::Refused(format!(
                "{}: the result of case {id} cannot be read ({e}); pass --force to rerun it",
                path.display()
            ))
        })?;
        return Ok(CaseOutcome::Skipped);
    }
    let result = study.run_case(&id)?;
    let file = CaseFile {
        study: S::NAME.to_string(),
        twr_version: TWR_VERSION.to_string(),
        settings: study.settings(),
        case: id.clone(),
        result: &result,
    };
    let text = serde_json::to_string_pretty(&file).map_err(|e| StudyError::case(&id, e))?;
    twr_formats::atomic::write_bytes_atomic(path, text.as_bytes()).map_err(|source| {
        StudyError::Write {
            path: path.to_path_buf(),
            source,
        }
    })?;
    Ok(CaseOutcome::Ran)
}

/// The settings of `study` as JSON, as a case file records them.
fn settings_value<S: Study>(study: &S) -> Result<Value, StudyError> {
    through_json_text(study.settings()).map_err(|source| StudyError::Encode {
        what: "settings",
        source,
    })
}

/// Refuses `existing` (the file at `path`) unless it is case `id` of study `S` with
/// `settings`, run by this twr version.
fn check_same_case<S: Study>(
    existing: &RawCaseFile,
    settings: &Value,
    id: &CaseId,
    path: &Path,
) -> Result<(), StudyError> {
    let p = path.display();
    let refuse = |what: String| {
        Err(StudyError::Refused(format!(
            "{p} holds {what}; it is not overwritten (choose another file, or pass --force to replace it)"
        )))
    };
    if existing.study != S::NAME {
        return refuse(format!(
            "a case of study '{}', not '{}'",
            existing.study,
            S::NAME
        ));
    }
    if existing.case != *id {
        return refuse(format!("case {}, not {id}", existing.case));
    }
    if existing.twr_version != TWR_VERSION {
        return refuse(format!(
            "case {id} run by twr {}, not {TWR_VERSION}",
            existing.twr_version
        ));
    }
    if let Some(d) = difference("settings", &existing.settings, settings) {
        return refuse(format!(
            "case {id} with other settings ({d}: the file has {}, this run {})",
            d.left, d.right
        ));
    }
    Ok(())
}

/// Reads a case file.
pub fn read_case_file(path: &Path) -> Result<RawCaseFile, StudyError> {
    let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|error| StudyError::NotACaseFile {
        path: path.to_path_buf(),
        error,
    })
}

/// Where two JSON values first differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Dotted key path (`settings.twr.seed`).
    pub key: String,
    /// The left value (`absent` when missing).
    pub left: String,
    /// The right value.
    pub right: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.key)
    }
}

/// The first key (depth first, in key order) at which `a` and `b` differ.
pub fn difference(path: &str, a: &Value, b: &Value) -> Option<Difference> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let sub = format!("{path}.{k}");
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => difference(&sub, u, v),
                    (u, v) => Some(Difference {
                        key: sub,
                        left: u.map_or("absent".into(), Value::to_string),
                        right: v.map_or("absent".into(), Value::to_string),
                    }),
                }
            })
        }
        _ if a == b => None,
        _ => Some(Difference {
            key: path.into(),
            left: a.to_string(),
            right: b.to_string(),
        }),
    }
}

/// Merges the case files `files` (path, content) of study `S` into the study file a
/// whole run writes: refuses files of mixed twr versions or settings, cases the study
/// does not have, a case given twice and missing cases, naming them.
pub fn merge_as<S: Study>(
    files: Vec<(PathBuf, RawCaseFile)>,
) -> Result<Whole<S::Output>, StudyError> {
    let Some((first_path, first)) = files.first() else {
        return Err(StudyError::Refused("no case files to merge".into()));
    };
    for (path, f) in &files[1..] {
        if f.twr_version != first.twr_version {
            return Err(StudyError::Refused(format!(
                "mixed twr versions: {} was run by twr {}, {} by twr {}",
                path.display(),
                f.twr_version,
                first_path.display(),
                first.twr_version
            )));
        }
        if let Some(d) = difference("settings", &f.settings, &first.settings) {
            return Err(StudyError::Refused(format!(
                "mixed settings: {} (case {}) has {d} = {}, {} (case {}) has {}",
                path.display(),
                f.case,
                d.left,
                first_path.display(),
                first.case,
                d.right
            )));
        }
    }
    let settings: S::Settings =
        serde_json::from_value(first.settings.clone()).map_err(|source| {
            StudyError::RecordedSettings {
                path: first_path.clone(),
                study: S::NAME,
                source,
            }
        })?;
    let study = S::new(settings)?;
    let ids = study.case_ids();
    let index: HashMap<&CaseId, usize> = ids.iter().enumerate().map(|(i, c)| (c, i)).collect();
    let mut slot: Vec<Option<usize>> = vec![None; ids.len()];
    let mut duplicated = Vec::new();
    for (k, (path, f)) in files.iter().enumerate() {
        let Some(&i) = index.get(&f.case) else {
            return Err(StudyError::Refused(format!(
                "{}: case '{}' is not a case of study '{}' with these settings (`twr study {} --list` lists them)",
                path.display(),
                f.case,
                S::NAME,
                S::NAME
            )));
        };
        match slot[i] {
            Some(j) => duplicated.push(format!(
                "{} ({} and {})",
                f.case,
                files[j].0.display(),
                path.display()
            )),
            None => slot[i] = Some(k),
        }
    }
    if !duplicated.is_empty() {
        return Err(StudyError::Refused(format!(
            "case given twice: {}",
            shortlist(&duplicated)
        )));
    }
    let missing: Vec<String> = ids
        .iter()
        .zip(&slot)
        .filter(|(_, s)| s.is_none())
        .map(|(id, _)| id.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(StudyError::Refused(format!(
            "{} of the {} cases of study '{}' missing: {}",
            missing.len(),
            ids.len(),
            S::NAME,
            shortlist(&missing)
        )));
    }
    let version = first.twr_version.clone();
    let mut files: Vec<Option<RawCaseFile>> = files.into_iter().map(|(_, f)| Some(f)).collect();
    let results = ids
        .into_iter()
        .zip(slot)
        .map(|(id, k)| {
            let f = k.and_then(|k| files[k].take()).expect("every slot filled");
            (id, f.result)
        })
        .collect();
    assemble(&study, &version, results)
}

/// Up to 10 items joined, with the count of the rest.
fn shortlist(items: &[String]) -> String {
    const SHOWN: usize = 10;
    let mut s = items
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if items.len() > SHOWN {
        s.push_str(&format!(" and {} more", items.len() - SHOWN));
    }
    s
}
