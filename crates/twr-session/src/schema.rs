//! The one Rust type of every file a session writes, defined once and used by
//! everything that writes or reads it: `twr run`, offline sessions, the report, the
//! command line, Python and the console. Files the engine's types describe are
//! re-exported from it, so that each has one definition.
//!
//! | file | type |
//! |---|---|
//! | `config.toml` | [`RunConfig`] (with `[files]`: [`FilesConfig`]) |
//! | `target.csv`, `si/*.csv`, `update_NNN/*.csv` | time histories (`twr_core::Signals`, CSV) |
//! | `space.json` | [`ControlSpace`] |
//! | `si/report.json` | [`SiReport`] |
//! | `frf.json` | [`FrfFile`] |
//! | `update_NNN/state.json` | [`Progress`] |
//! | `update_NNN/metrics.json` | [`UpdateRecord`] (with its [`LineTrust`]) |
//! | `summary.json` | [`Summary`] |
//! | `run.json` | [`RunInfo`] |
//! | `session.json` | [`ConfigRecord`] |
//! | `index.json` | [`RunIndex`] |
//! | `offline.json`, `undo/step_KKK/state.json` | [`OfflineState`] (with [`PendingDrive`], [`Accepted`], [`Alignment`], [`ConfigRecord`]) |
//! | `undo/step_KKK/added.json` | a list of relative paths |
//! | `.step/COMMIT` | [`CommitList`] |

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::{SystemTime, UNIX_EPOCH};
use twr_core::frf::Frf;

use crate::error::{refused, Refusal, SessionError};

pub use crate::config::{ConfigRecord, FilesConfig, RunConfig};
pub use twr_engine::checks::align::Alignment;
pub use twr_engine::engine::{Progress, StopReason};
pub use twr_engine::ident::SiReport;
pub use twr_engine::record::{LineTrust, UpdateRecord};
pub use twr_engine::ControlSpace;

/// `summary.json`: a session's state, summarised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Strategy name.
    pub strategy: String,
    /// [`Summary::RUNNING`] (resumable) or [`Summary::STOPPED`].
    pub status: String,
    /// Why it stopped.
    pub stop: Option<StopReason>,
    /// Updates played.
    pub updates: usize,
    /// Update with the lowest combined error (its folder holds the best drive).
    pub best: Option<usize>,
    /// First update at which divergence was detected.
    pub diverged_at: Option<usize>,
    /// The SI report.
    pub si: SiReport,
    /// Every update's record.
    pub history: Vec<UpdateRecord>,
}

impl Summary {
    /// [`Summary::status`] of a session that can go on (`twr run --resume`).
    pub const RUNNING: &'static str = "running";
    /// [`Summary::status`] of a session that has stopped.
    pub const STOPPED: &'static str = "stopped";

    /// The summary of a session whose engine progress is `p`.
    pub fn new(strategy: &str, report: &SiReport, p: &Progress) -> Self {
        Self {
            strategy: strategy.into(),
            status: if matches!(p.stop, None | Some(StopReason::Interrupted)) {
                Self::RUNNING.into()
            } else {
                Self::STOPPED.into()
            },
            stop: p.stop.clone(),
            updates: p.history.len(),
            best: p.best,
            diverged_at: p.diverged_at,
            si: report.clone(),
            history: p.history.clone(),
        }
    }
}

/// `run.json`: which command and version of twr wrote a session, and how long it took.
/// Kept apart from `summary.json`, which must not depend on the wall clock (a resumed
/// session's summary equals an uninterrupted one's byte for byte).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// twr's version.
    pub twr_version: String,
    /// The command (`twr run`, `twr run --resume`, `twr demo`).
    pub command: String,
    /// Wall-clock time of the command, s.
    pub elapsed_s: f64,
    /// When it finished, s since the Unix epoch (for machines).
    pub finished_unix_s: u64,
    /// The same instant as an RFC 3339 UTC date (for people; absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finished_utc: Option<String>,
}

impl RunInfo {
    /// The record of `command` (twr `version`) that took `elapsed_s` and finished at
    /// `finished`.
    pub fn new(version: &str, command: &str, elapsed_s: f64, finished: SystemTime) -> Self {
        let unix = finished
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Self {
            twr_version: version.into(),
            command: command.into(),
            // To the millisecond: the file is read by people.
            elapsed_s: (elapsed_s * 1000.0).round() / 1000.0,
            finished_unix_s: unix,
            finished_utc: Some(utc(unix)),
        }
    }

    /// The finish time as `YYYY-MM-DD HH:MM:SS UTC`.
    pub fn finished(&self) -> String {
        utc(self.finished_unix_s)
    }
}

/// `unix` (s since the epoch) as `YYYY-MM-DD HH:MM:SS UTC`.
fn utc(unix: u64) -> String {
    let t = UNIX_EPOCH + std::time::Duration::from_secs(unix);
    humantime::format_rfc3339_seconds(t)
        .to_string()
        .replacen('T', " ", 1)
        .replace('Z', " UTC")
}

/// `frf.json`: an FRF in a JSON-friendly form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrfFile {
    /// Line frequencies, Hz.
    pub freq: Vec<f64>,
    /// Input (drive DOF) names.
    pub inputs: Vec<String>,
    /// Output (response DOF) names.
    pub outputs: Vec<String>,
    /// Real parts of `H[out][inp]`, indexed `[out][inp][line]`.
    pub h_re: Vec<Vec<Vec<f64>>>,
    /// Imaginary parts, same layout.
    pub h_im: Vec<Vec<Vec<f64>>>,
    /// Multiple coherence `[out][line]`.
    pub coherence: Vec<Vec<f64>>,
    /// Ordinary coherence `|S_xy|^2 / (S_xx S_yy)` per pair, `[out][inp][line]`: with
    /// the SI's uncorrelated drives, the share of an output's power each drive explains
    /// (absent from files written before it was stored, and when any value is not
    /// finite: JSON has no NaN).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ordinary_coherence: Option<Vec<Vec<Vec<f64>>>>,
    /// Condition number of `S_xx` per line (`null` for infinite).
    pub condition: Vec<Option<f64>>,
    /// Welch averages.
    pub averages: usize,
}

impl FrfFile {
    /// Refuses an FRF file (at `path`) no identification writes: a non-finite value,
    /// or every H zero (an inverse of it would leave every drive unchanged).
    pub fn check(&self, path: &std::path::Path) -> Result<(), SessionError> {
        let all = || self.h_re.iter().chain(&self.h_im).flatten().flatten();
        let refuse = |why: String| {
            Err(refused(
                Refusal::Corrupt,
                format!(
                    "{}: {why}: not an FRF twr identified (edited or corrupt); restore it, or delete it to identify again",
                    path.display()
                ),
            ))
        };
        if let Some(v) = all().find(|v| !v.is_finite()) {
            return refuse(format!("H holds {v}"));
        }
        if all().all(|v| *v == 0.0) {
            return refuse("every H is zero".into());
        }
        Ok(())
    }

    /// From an FRF.
    pub fn from_frf(f: &Frf) -> Self {
        let h = |part: fn(Complex64) -> f64| -> Vec<Vec<Vec<f64>>> {
            (0..f.n_out())
                .map(|o| {
                    (0..f.n_in())
                        .map(|i| f.h_of(o, i).into_iter().map(part).collect())
                        .collect()
                })
                .collect()
        };
        Self {
            freq: f.freq.clone(),
            inputs: f.inputs.clone(),
            outputs: f.outputs.clone(),
            h_re: h(|c| c.re),
            h_im: h(|c| c.im),
            coherence: f.coherence.clone(),
            ordinary_coherence: f
                .ordinary_coherence
                .iter()
                .flatten()
                .flatten()
                .all(|v| v.is_finite())
                .then(|| f.ordinary_coherence.clone()),
            condition: f
                .condition
                .iter()
                .map(|c| c.is_finite().then_some(*c))
                .collect(),
            averages: f.averages,
        }
    }

    /// Whether every array has the shape the names and lines say.
    fn shaped(&self) -> bool {
        let (no, ni, nl) = (self.outputs.len(), self.inputs.len(), self.freq.len());
        let cube = |c: &Vec<Vec<Vec<f64>>>| {
            c.len() == no
                && c.iter()
                    .all(|r| r.len() == ni && r.iter().all(|v| v.len() == nl))
        };
        cube(&self.h_re)
            && cube(&self.h_im)
            && self.coherence.len() == no
            && self.condition.len() == nl
            && self.ordinary_coherence.as_ref().is_none_or(cube)
    }

    /// Back to an FRF (ordinary coherences NaN where the file has none).
    pub fn to_frf(&self) -> Result<Frf, SessionError> {
        let (no, ni, nl) = (self.outputs.len(), self.inputs.len(), self.freq.len());
        if !self.shaped() {
            return Err(refused(
                Refusal::Corrupt,
                format!("frf.json: arrays do not match {no} outputs x {ni} inputs x {nl} lines"),
            ));
        }
        let blocks = (0..nl)
            .map(|l| {
                DMatrix::from_fn(no, ni, |o, i| {
                    Complex64::new(self.h_re[o][i][l], self.h_im[o][i][l])
                })
            })
            .collect();
        let mut f = Frf::from_parts(
            self.freq.clone(),
            self.inputs.clone(),
            self.outputs.clone(),
            blocks,
        );
        f.coherence = self.coherence.clone();
        f.ordinary_coherence = self
            .ordinary_coherence
            .clone()
            .unwrap_or_else(|| vec![vec![vec![f64::NAN; nl]; ni]; no]);
        f.condition = self
            .condition
            .iter()
            .map(|c| c.unwrap_or(f64::INFINITY))
            .collect();
        f.averages = self.averages;
        Ok(f)
    }
}

/// `index.json`: a run folder's files with their checksums, and the seal of that list.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunIndex {
    /// Relative path (with `/`) -> `sha256:` and 64 hex digits.
    pub files: BTreeMap<String, String>,
    /// The checksum of `files` as JSON: an index edited by hand does not match it.
    pub seal: String,
}

/// One play of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Play {
    /// Identification pass (0; 1 for a second pass: the paper's refinement, or the
    /// level-true SI's pass raised toward the first model's drive).
    Si {
        /// Pass.
        pass: usize,
    },
    /// Update `number` (1 = first drive).
    Update {
        /// Update number.
        number: usize,
    },
}

impl Play {
    /// The stem of this play's drive files (`si/drive`, `si/drive_refine1`,
    /// `update_NNN/drive`): `.csv` is the engine's, the file to play is
    /// [`FilesConfig::play_path`]'s.
    pub fn drive_stem(self) -> String {
        match self {
            Play::Si { pass: 0 } => "si/drive".into(),
            Play::Si { pass } => format!("si/drive_refine{pass}"),
            Play::Update { number } => format!("update_{number:03}/drive"),
        }
    }

    /// The stem of the copy of this play's recorded response (`si/recorded`,
    /// `si/recorded_refine1`, `update_NNN/recorded`; its extension is the file's).
    pub fn recorded_stem(self) -> String {
        match self {
            Play::Si { pass: 0 } => "si/recorded".into(),
            Play::Si { pass } => format!("si/recorded_refine{pass}"),
            Play::Update { number } => format!("update_{number:03}/recorded"),
        }
    }
}

impl std::fmt::Display for Play {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Play::Si { pass: 0 } => f.write_str("identification"),
            Play::Si { pass } => write!(f, "identification pass {}", pass + 1),
            Play::Update { number } => write!(f, "update {number}"),
        }
    }
}

/// A drive file written and awaiting its response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PendingDrive {
    /// What it is.
    pub play: Play,
    /// The file to play, relative to the session folder.
    pub file: String,
    /// The same drive in SI units and engine channel names (CSV), relative.
    pub engine_file: String,
    /// The drive file's checksum ([`crate::integrity::checksum`]).
    pub hash: String,
    /// Sample rate, Hz.
    pub fs: f64,
    /// Samples per channel.
    pub samples: usize,
    /// Drive channels as named in the file.
    pub channels: Vec<String>,
    /// Engine channels the response must hold (before `response_channels` renaming).
    pub record: Vec<String>,
}

/// A response accepted by [`crate::offline::next`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accepted {
    /// The play it answered.
    pub play: Play,
    /// The path given.
    pub source: String,
    /// Its copy in the folder (relative).
    pub stored: String,
    /// Checksum of its bytes ([`crate::integrity::checksum`]).
    pub hash: String,
    /// Checksum of its data as the engine used them (SI, engine channels); empty for
    /// a response accepted by a twr that fingerprinted data another way (format 1),
    /// which is then told a duplicate by its bytes alone.
    pub data_hash: String,
    /// Checksum of the drive file it answered.
    pub drive_hash: String,
    /// Where the recording was cut to the drive (`[files].align`; none: taken whole).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aligned: Option<Alignment>,
}

/// `offline.json`: the state of the cycle (written last by every step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OfflineState {
    /// Layout version.
    pub format_version: u32,
    /// Strategy name.
    pub strategy: String,
    /// File settings.
    pub files: FilesConfig,
    /// The drive awaiting a response (`None` once stopped).
    pub awaiting: Option<PendingDrive>,
    /// Why the iteration stopped.
    pub stop: Option<StopReason>,
    /// Monitor spaces used (`sensed`, `true`), fixed by the SI response's channels.
    pub monitors: Option<Vec<String>>,
    /// Every accepted response, in order.
    pub accepted: Vec<Accepted>,
    /// The session's `config.toml` as `init` wrote it (or as a change was last
    /// accepted) and the changes accepted (`config`, `config_changes`): a file edited
    /// since is refused, naming the key that changed, unless the change is accepted
    /// ([`crate::offline::NextOptions::accept_config_change`]). The mechanism of `twr run` sessions.
    #[serde(flatten)]
    pub record: ConfigRecord,
    /// The index: every file the session wrote (relative path) with the SHA-256 of its
    /// bytes ([`crate::integrity::checksum`]), as of the last whole step; `next` and `status` refuse a
    /// file that differs (empty in sessions of an older twr: not checked).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub index: BTreeMap<String, String>,
    /// The checksum of this state itself (serialised with `seal` empty), so that the
    /// index is not edited with the files it lists; see [`crate::integrity::seal_state`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seal: Option<String>,
}

impl OfflineState {
    /// `identification`, `refinement` (a second identification pass, the paper's or
    /// the level-true SI's), `iteration` or `stopped`.
    pub fn phase(&self) -> &'static str {
        match self.awaiting.as_ref().map(|p| p.play) {
            None => "stopped",
            Some(Play::Si { pass: 0 }) => "identification",
            Some(Play::Si { .. }) => "refinement",
            Some(Play::Update { .. }) => "iteration",
        }
    }
}

/// The commit list of a step (`.step/COMMIT`): the files to move into place, and for
/// an undo the files to remove. An undo's list is an object, which a twr older than
/// undo cannot read as its plain list: it refuses to complete the step (and says to
/// delete the staging folder, which returns the session to before the undo) instead
/// of moving the files and leaving those the undo removes.
#[derive(Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CommitList {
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
    /// The files to move, and those to remove.
    pub fn parts(&self) -> (&[String], &[String]) {
        match self {
            CommitList::Moves(m) => (m, &[]),
            CommitList::WithRemovals { moves, remove } => (moves, remove),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 x 2 FRF on 3 lines with distinct ordinary coherences.
    fn frf() -> Frf {
        let blocks = (0..3)
            .map(|l| {
                DMatrix::from_fn(2, 2, |o, i| {
                    Complex64::new((1 + o + 2 * i + l) as f64, -(l as f64))
                })
            })
            .collect();
        let mut f = Frf::from_parts(
            vec![0.0, 1.0, 2.0],
            vec!["u".into(), "v".into()],
            vec!["a".into(), "b".into()],
            blocks,
        );
        f.ordinary_coherence = vec![
            vec![vec![0.9, 0.8, 0.7], vec![0.05, 0.1, 0.2]],
            vec![vec![0.3, 0.2, 0.1], vec![0.6, 0.7, 0.8]],
        ];
        f
    }

    #[test]
    fn the_frf_file_keeps_the_pair_coherence_and_reads_files_without_it() {
        let f = frf();
        let json = serde_json::to_string(&FrfFile::from_frf(&f)).unwrap();
        let back: FrfFile = serde_json::from_str(&json).unwrap();
        let g = back.to_frf().unwrap();
        assert_eq!(g.ordinary_coherence, f.ordinary_coherence);
        assert_eq!(g.coherence, f.coherence);
        // A file from before the field: NaN per pair, everything else as written.
        let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
        v.as_object_mut().unwrap().remove("ordinary_coherence");
        let old: FrfFile = serde_json::from_value(v).unwrap();
        let g = old.to_frf().unwrap();
        assert!(g
            .ordinary_coherence
            .iter()
            .flatten()
            .flatten()
            .all(|x| x.is_nan()));
        assert_eq!(g.h_of(1, 0), f.h_of(1, 0));
        // An FRF read from such a file writes no field (JSON has no NaN to write).
        assert!(FrfFile::from_frf(&g).ordinary_coherence.is_none());
        // A pair array of the wrong shape is refused.
        let mut bad = back.clone();
        bad.ordinary_coherence.as_mut().unwrap()[1].pop();
        let e = bad.to_frf().unwrap_err().to_string();
        assert!(
            e.contains("arrays do not match 2 outputs x 2 inputs x 3 lines"),
            "{e}"
        );
    }
}
