//! Offline iteration through files: the session of [`crate::session`] as a state machine
//! saved in its folder, so that the same [`Engine`] runs step by step against a real
//! rig whose controller plays drive files and records response files (`twr session
//! init | next | status`).
//!
//! # The cycle
//!
//! 1. [`init`] writes the configuration, the target and the identification drive, and
//!    records in `offline.json` that this drive awaits a response.
//! 2. The lab plays the drive file on the rig and records the response.
//! 3. [`next`] checks the response against the drive it answers (see *Checks*), runs one
//!    engine step (identification, or one update by [`Engine::step`]) and writes the next
//!    drive and the updated metrics. Repeat 2-3 until the engine stops.
//! 4. [`status`] shows the phase, the error per update and the drive's margin to its
//!    limits.
//!
//! With the same configuration and a deterministic rig (noise off), a session driven
//! this way with CSV drive files gives exactly the result of `twr run` (CSV carries the
//! full `f64` precision); RPC III `SHORT_INTEGER` drives are quantised to 16 bits, so
//! the rig plays a drive within half a count of the engine's.
//!
//! # Folder layout
//!
//! The layout of [`crate::session`] (so that `twr report` reads offline sessions too),
//! plus the files the rig plays and the state of the cycle:
//!
//! ```text
//! config.toml, target.csv, space.json, frf.json, summary.json   as for `twr run`
//! si/drive.csv                 SI drive (SI units, engine channel names, exact)
//! si/drive.drv                 the file to play, when the drive format is RPC III
//!                              (`si/drive_play.csv` for CSV with other units or names)
//! si/recorded.<ext>            the response file as accepted (bytes as given)
//! si/response.csv              the response as the engine used it (SI, engine names)
//! update_NNN/drive.csv, drive_dofs.csv, state.json, response.csv, metrics.json
//!                              as for `twr run`; plus drive.<ext> and recorded.<ext>
//! offline.json                 the state of the cycle: which drive awaits a response
//!                              (its file and hash), every accepted response (its
//!                              hash, data hash and the drive it answered), the stop,
//!                              the configuration as recorded, and the index: every
//!                              file above with its SHA-256 (see [`checksum`])
//! ```
//!
//! # Files written for the rig
//!
//! Drive files carry the rig's drive channels (`a1`, `a2`, renamed by
//! `[files].drive_channels`), in `[files].drive_units` (default `m`; e.g. `mm`), at the
//! target's sample rate, with the lead-in and lead-out of `iteration.pad_s`. RPC III
//! drives are `TIME_TYPE = DRIVE`, `SHORT_INTEGER` (or `FLOATING_POINT` with
//! `rpc_data = "float"`) with each channel's scale chosen so that its peak is 32752
//! counts; the true length is in the `SAMPLES` key when it is not a whole frame.
//!
//! # Checks on a response
//!
//! A response is refused, with the reason and nothing in the folder changed, when:
//! - it lacks a channel the engine needs (observed, and monitored once the SI response
//!   had them), after `[files].response_channels` renames recorder channels;
//! - a needed channel is not in metres (after conversion of known units to SI);
//! - its sample rate or its length differ from the drive's;
//! - a needed channel holds a non-finite value, or is clipped: a sample at or beyond
//!   `[files].full_scale` (SI) of that channel, an RPC III count at the 16-bit limit
//!   (|count| >= 32767), or a flat top of `[files].clip_run` (default 5) or more
//!   consecutive samples exactly at the channel's largest |value|;
//! - it is a duplicate: byte-identical to an accepted response, or with the same data;
//! - it is stale: last modified before the drive it should answer was written
//!   (override with [`NextOptions::ignore_time`]);
//! - the drive file awaiting a response was changed since twr wrote it;
//! - a needed channel is dead (every sample the same value, all zero included);
//! - it is a drive, not a response: an RPC III header with `TIME_TYPE = DRIVE`, or
//!   channels holding exactly the drive they should answer;
//! - it is not the rig's answer to its drive (an update's): on a channel, its
//!   correlation in the SI band with the response the identified FRF predicts for the
//!   drive is below [`MIN_PREDICTED_CORRELATION`] (another drive's response, shifted
//!   or reversed in time, channels swapped; see [`predicted_correlation`]);
//! - the session's `config.toml` was edited since it was recorded in `offline.json`
//!   (the changed key is named; [`NextOptions::accept_config_change`] accepts it);
//! - a file of the session differs from the index in `offline.json` (edited,
//!   truncated, replaced or removed: `next` and `status` name it and say to restore
//!   it), an update's `state.json` or `frf.json` is not one twr wrote (sessions of an
//!   older twr, without an index), or a `.step/COMMIT` is unreadable (the message says
//!   what to delete);
//! - the session has stopped.
//!
//! Refusals leave the folder unchanged (exit code 3 on the command line), and so does
//! a second command on a folder another one is writing ([`crate::session::SessionLock`]).
//!
//! # Atomicity
//!
//! [`init`] builds the folder beside its destination and renames it into place. Each
//! [`next`] writes every file of the step into `DIR/.step/`, then a `COMMIT` list, then
//! moves the files into place, `offline.json` (with the index of the step's files)
//! last, and removes `.step`. Every command
//! first completes a committed step left by an interrupted one (or discards an
//! uncommitted one), so the folder is always either before or after a whole step.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::Signals;
use twr_formats::rpc3::{self, DataType, Rpc3Data, Rpc3WriteOptions};

use crate::engine::{Action, Engine, Progress, State, StopReason, TwrInverse, UpdateRecord};
use crate::ident::{FrfFile, SiReport};
use crate::recorded::{self, ConfigRecord};
use crate::session::{update_dir, RunConfig, SessionLock, Summary};
use crate::IterError;

mod index;
mod plausible;
pub use index::checksum;
pub use plausible::{
    predicted_correlation, ChannelCorrelation, MIN_JUDGED_LEVEL, MIN_PREDICTED_CORRELATION,
};

/// The cycle's state file in a session folder.
pub const STATE_FILE: &str = "offline.json";
/// Staging folder of a step in progress.
pub const STAGING: &str = ".step";
const COMMIT: &str = "COMMIT";
const FORMAT_VERSION: u32 = 1;

/// Why an offline step did not happen.
#[derive(Debug, Error)]
pub enum OfflineError {
    /// The response file was refused; the session folder is unchanged.
    #[error("{file}: refused: {reason} (the session is unchanged)")]
    Refused {
        /// The response file given.
        file: String,
        /// Why.
        reason: String,
    },
    /// The session itself cannot proceed (configuration, files, numerics).
    #[error(transparent)]
    Iter(#[from] IterError),
}

/// Storage of RPC III drive files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RpcData {
    /// `SHORT_INTEGER` (16-bit counts; what every controller reads).
    #[default]
    Short,
    /// `FLOATING_POINT` (32-bit).
    Float,
}

/// The `[files]` section of a configuration for offline sessions (every key optional).
///
/// ```toml
/// [files]
/// drive_format = "drv"          # drv | rsp | tim | csv
/// rpc_data = "short"            # short | float
/// drive_units = "mm"            # unit of the drive files (a length unit; default m)
/// drive_channels = { a1 = "ACT_FRONT", a2 = "ACT_REAR" }     # engine -> file
/// response_channels = { LVDT_F = "a1", LVDT_R = "a2" }       # recorder -> engine
/// full_scale = { a1 = 0.0127, a2 = 0.0127 }                  # recorder full scale, m
/// clip_run = 5
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilesConfig {
    /// Extension (kind) of the drive files: `drv`, `rsp`, `tim` (RPC III) or `csv`.
    pub drive_format: String,
    /// Storage of RPC III drive files.
    pub rpc_data: RpcData,
    /// Unit the drive files are written in (a length unit twr knows: m, mm, cm, in, um).
    pub drive_units: String,
    /// Names of the drive channels in the drive files (engine name -> file name).
    pub drive_channels: BTreeMap<String, String>,
    /// Recorder channel names (file name -> engine name, e.g. `a1`).
    pub response_channels: BTreeMap<String, String>,
    /// Recorder full scale per engine channel, SI units: a sample at or beyond it is
    /// clipping.
    pub full_scale: BTreeMap<String, f64>,
    /// This many consecutive samples exactly at a channel's largest |value| are a
    /// clipped (flat) top.
    pub clip_run: usize,
}

impl Default for FilesConfig {
    fn default() -> Self {
        Self {
            drive_format: "drv".into(),
            rpc_data: RpcData::Short,
            drive_units: "m".into(),
            drive_channels: BTreeMap::new(),
            response_channels: BTreeMap::new(),
            full_scale: BTreeMap::new(),
            clip_run: 5,
        }
    }
}

impl FilesConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), IterError> {
        if !["drv", "rsp", "tim", "csv"].contains(&self.drive_format.as_str()) {
            return Err(IterError::Config(format!(
                "files.drive_format = '{}': allowed are drv, rsp, tim, csv",
                self.drive_format
            )));
        }
        let u = self.drive_units.trim();
        let ok = u == "m" || twr_formats::units::si_factor(u).is_some_and(|(_, si)| si == "m");
        if !ok {
            return Err(IterError::Config(format!(
                "files.drive_units = '{u}': need a length unit (m, mm, cm, um, in)"
            )));
        }
        if self.clip_run < 2 {
            return Err(IterError::Config(format!(
                "files.clip_run = {}: must be at least 2",
                self.clip_run
            )));
        }
        for (c, v) in &self.full_scale {
            if !(v.is_finite() && *v > 0.0) {
                return Err(IterError::Config(format!(
                    "files.full_scale.{c} = {v}: must be a positive number (SI units)"
                )));
            }
        }
        Ok(())
    }

    fn units_factor(&self) -> f64 {
        twr_formats::units::si_factor(self.drive_units.trim()).map_or(1.0, |(f, _)| f)
    }

    /// True when the drive file equals the engine's drive as CSV (SI, same names).
    fn plain_csv(&self) -> bool {
        self.drive_format == "csv"
            && self.drive_units.trim() == "m"
            && self.drive_channels.iter().all(|(a, b)| a == b)
    }

    /// Relative path of the file to play for drive `stem` (e.g. `update_003/drive`).
    fn play_path(&self, stem: &str) -> String {
        if self.drive_format != "csv" {
            format!("{stem}.{}", self.drive_format)
        } else if self.plain_csv() {
            format!("{stem}.csv")
        } else {
            format!("{stem}_play.csv")
        }
    }
}

/// A configuration for offline sessions: a `twr run` configuration with an optional
/// `[files]` section.
pub fn load_config(path: &Path) -> Result<(RunConfig, FilesConfig), IterError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    config_from_str(&text, &path.display().to_string())
}

/// Parses a configuration with an optional `[files]` section; `source` names it in errors.
pub fn config_from_str(text: &str, source: &str) -> Result<(RunConfig, FilesConfig), IterError> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| IterError::Config(format!("{source}: {e}")))?;
    crate::config::check_pairs(&table, source)?;
    let files = match table.remove("files") {
        Some(v) => v
            .try_into::<FilesConfig>()
            .map_err(|e| IterError::Config(format!("{source}: [files]: {e}")))?,
        None => FilesConfig::default(),
    };
    let cfg: RunConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e| IterError::Config(format!("{source}: {e}")))?;
    Ok((cfg, files))
}

/// One play of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Play {
    /// Identification pass (0; 1 for the refinement).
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

impl std::fmt::Display for Play {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Play::Si { pass: 0 } => f.write_str("identification"),
            Play::Si { pass } => write!(f, "identification refinement {pass}"),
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
    /// FNV-1a 64 hash of the drive file's bytes (hex).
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

/// A response accepted by [`next`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accepted {
    /// The play it answered.
    pub play: Play,
    /// The path given.
    pub source: String,
    /// Its copy in the folder (relative).
    pub stored: String,
    /// Hash of its bytes.
    pub hash: String,
    /// Hash of its data as the engine used them (SI, engine channels).
    pub data_hash: String,
    /// Hash of the drive file it answered.
    pub drive_hash: String,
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
    /// ([`NextOptions::accept_config_change`]). The mechanism of `twr run` sessions.
    #[serde(flatten)]
    pub record: ConfigRecord,
    /// The index: every file the session wrote (relative path) with the SHA-256 of its
    /// bytes ([`checksum`]), as of the last whole step; `next` and `status` refuse a
    /// file that differs (empty in sessions of an older twr: not checked).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub index: BTreeMap<String, String>,
}

impl OfflineState {
    /// `identification`, `refinement`, `iteration` or `stopped`.
    pub fn phase(&self) -> &'static str {
        match self.awaiting.as_ref().map(|p| p.play) {
            None => "stopped",
            Some(Play::Si { pass: 0 }) => "identification",
            Some(Play::Si { .. }) => "refinement",
            Some(Play::Update { .. }) => "iteration",
        }
    }
}

/// Options of [`next`].
#[derive(Debug, Clone, Default)]
pub struct NextOptions {
    /// Accept a response last modified before its drive was written.
    pub ignore_time: bool,
    /// Continue with a `config.toml` edited since the session started (the change is
    /// recorded in `offline.json`); without it such a file is refused.
    pub accept_config_change: bool,
    /// Test hook: fail the step at this point (the folder must stay consistent).
    #[doc(hidden)]
    pub fail: Option<FailPoint>,
}

/// Where [`NextOptions::fail`] interrupts a step.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailPoint {
    /// After staging every file, before the commit list.
    BeforeCommit,
    /// After this many files were moved into place.
    AfterMoves(usize),
}

/// What [`next`] did.
#[derive(Debug, Clone)]
pub struct NextOutcome {
    /// The play the response answered.
    pub accepted: Play,
    /// The record of the update it answered (none for identification).
    pub record: Option<UpdateRecord>,
    /// The next drive to play.
    pub next: Option<PendingDrive>,
    /// Why the iteration stopped, if it has.
    pub stop: Option<StopReason>,
    /// Warnings of the identification report (after an SI step).
    pub si_warnings: Vec<String>,
}

/// Peak of a drive channel against its limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margin {
    /// Drive channel (engine name).
    pub channel: String,
    /// `displacement` (m), `velocity` (m/s) or `acceleration` (m/s^2).
    pub quantity: String,
    /// Peak |value|, SI.
    pub peak: f64,
    /// The limit, SI, if any.
    pub limit: Option<f64>,
    /// `1 - peak / limit` (fraction; negative: over the limit).
    pub margin: Option<f64>,
}

/// What [`status`] reports.
#[derive(Debug, Clone, Serialize)]
pub struct StatusReport {
    /// `identification`, `refinement`, `iteration` or `stopped`.
    pub phase: String,
    /// Strategy.
    pub strategy: String,
    /// The drive awaiting a response.
    pub awaiting: Option<PendingDrive>,
    /// Why it stopped.
    pub stop: Option<StopReason>,
    /// Update with the lowest combined error.
    pub best: Option<usize>,
    /// Every update played.
    pub history: Vec<UpdateRecord>,
    /// The SI report, once identified.
    pub si: Option<SiReport>,
    /// Margins of the drive awaiting a response (or of the last drive), per channel.
    pub margins: Vec<Margin>,
    /// The drive the margins are of (relative path).
    pub margins_of: Option<String>,
    /// Steps completed on opening (an interrupted step finished, or discarded).
    pub recovered: Option<String>,
}

// ---------------------------------------------------------------------------------
// Small helpers.

fn io_err(path: &Path, e: impl std::fmt::Display) -> IterError {
    IterError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// FNV-1a 64 of bytes, hex (a fingerprint against accidents, not an adversary).
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}-{}", bytes.len())
}

fn data_fingerprint(s: &Signals, channels: &[String]) -> String {
    let mut bytes = Vec::new();
    for c in channels {
        if let Some(i) = s.index_of(c) {
            bytes.extend_from_slice(c.as_bytes());
            for v in s.channel(i) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
    }
    fingerprint(&bytes)
}

fn json_bytes<T: Serialize>(v: &T, what: &str) -> Result<Vec<u8>, IterError> {
    serde_json::to_vec_pretty(v).map_err(|e| IterError::Io {
        path: what.into(),
        message: e.to_string(),
    })
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, IterError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, e))
}

fn csv_bytes(s: &Signals) -> Vec<u8> {
    let mut v = Vec::new();
    twr_formats::csv::write_csv_to(&mut v, s).expect("writing to memory");
    v
}

fn read_sig(path: &Path) -> Result<Signals, IterError> {
    twr_formats::read_signals(path, None).map_err(|e| io_err(path, e))
}

/// The file to play from an engine drive (SI, engine names): renamed, in the drive
/// units, encoded as configured.
fn play_bytes(files: &FilesConfig, drive: &Signals) -> Result<(Vec<u8>, Vec<String>), IterError> {
    let names: Vec<String> = drive
        .names()
        .iter()
        .map(|n| files.drive_channels.get(n).cloned().unwrap_or(n.clone()))
        .collect();
    let f = files.units_factor();
    let unit = files.drive_units.trim().to_string();
    let data: Vec<Vec<f64>> = drive
        .data()
        .iter()
        .map(|c| c.iter().map(|v| v / f).collect())
        .collect();
    let s = Signals::new(drive.fs(), names.clone(), vec![unit; names.len()], data)?;
    let bytes = if files.drive_format == "csv" {
        csv_bytes(&s)
    } else {
        let opts = Rpc3WriteOptions {
            data_type: match files.rpc_data {
                RpcData::Short => DataType::ShortInteger,
                RpcData::Float => DataType::FloatingPoint,
            },
            time_type: "DRIVE".into(),
            ..Rpc3WriteOptions::default()
        };
        let file = rpc3::Rpc3File::from_signals(&s, &opts)
            .map_err(|e| IterError::Config(format!("drive file: {e}")))?;
        rpc3::encode_rpc3(&file).map_err(|e| IterError::Config(format!("drive file: {e}")))?
    };
    Ok((bytes, names))
}

/// A step's files, relative path -> bytes, in write order.
#[derive(Default)]
struct StepFiles(Vec<(String, Vec<u8>)>);

impl StepFiles {
    fn add(&mut self, rel: impl Into<String>, bytes: Vec<u8>) {
        let rel = rel.into();
        self.0.retain(|(r, _)| *r != rel);
        self.0.push((rel, bytes));
    }
}

/// Writes a drive (engine SI signals) as `stem` + the file to play; returns the pending
/// record.
fn stage_drive(
    out: &mut StepFiles,
    files: &FilesConfig,
    play: Play,
    stem: &str,
    drive: &Signals,
    record: Vec<String>,
) -> Result<PendingDrive, IterError> {
    let engine_file = format!("{stem}.csv");
    out.add(engine_file.clone(), csv_bytes(drive));
    let file = files.play_path(stem);
    let (bytes, channels) = play_bytes(files, drive)?;
    let hash = fingerprint(&bytes);
    out.add(file.clone(), bytes);
    Ok(PendingDrive {
        play,
        file,
        engine_file,
        hash,
        fs: drive.fs(),
        samples: drive.len(),
        channels,
        record,
    })
}

// ---------------------------------------------------------------------------------
// Commit and recovery.

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), IterError> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).map_err(|e| io_err(p, e))?;
    }
    let mut f = std::fs::File::create(path).map_err(|e| io_err(path, e))?;
    f.write_all(bytes).map_err(|e| io_err(path, e))?;
    f.sync_all().map_err(|e| io_err(path, e))
}

/// Stages `files` and the new state, commits, moves them into place (state last).
fn commit(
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
fn apply(dir: &Path, fail: Option<FailPoint>) -> Result<(), IterError> {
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

// ---------------------------------------------------------------------------------
// The engine of a session folder.

/// The engine of a session, with the monitors of `monitors` (names) only: those whose
/// channels the first (SI) response carried.
fn engine_for(cfg: &RunConfig, target: &Signals, monitors: &[String]) -> Result<Engine, IterError> {
    let r = cfg.resolve_space(None)?;
    let m: Vec<(String, Vec<String>)> = r
        .monitors
        .into_iter()
        .filter(|(n, _)| monitors.contains(n))
        .collect();
    let target = crate::config::target_in_space(target, &r.space, &cfg.target.channels)?;
    cfg.strategy
        .engine(cfg.engine_config(), &r.space, &target, &m)
}

/// The response channels a step needs (the space's, then the monitors'), each with the
/// SI unit it must carry.
fn needed_channels(
    cfg: &RunConfig,
    monitors: &[String],
) -> Result<Vec<(String, String)>, IterError> {
    let r = cfg.resolve_space(None)?;
    let mut v: Vec<(String, String)> = Vec::new();
    let mut add = |c: &String, u: &str| {
        if !v.iter().any(|(x, _)| x == c) {
            v.push((c.clone(), u.to_string()));
        }
    };
    for (k, c) in r.space.observed.iter().enumerate() {
        add(c, r.space.observed_unit(k));
    }
    for (n, ch) in &r.monitors {
        if monitors.contains(n) {
            for (k, c) in ch.iter().enumerate() {
                add(c, r.space.observed_unit(k));
            }
        }
    }
    Ok(v)
}

/// Every monitor of the configuration.
fn all_monitors(cfg: &RunConfig) -> Result<Vec<(String, Vec<String>)>, IterError> {
    Ok(cfg.resolve_space(None)?.monitors)
}

struct Loaded {
    cfg: RunConfig,
    target: Signals,
    state: OfflineState,
    /// The text of `config.toml`.
    config_text: String,
    /// How `config.toml` differs from the text the session recorded, if it does.
    change: Option<String>,
}

/// Refuses a `config.toml` edited since the session recorded it, unless `accept`.
fn check_config(dir: &Path, l: &Loaded, accept: bool) -> Result<(), IterError> {
    recorded::refuse_unless_accepted(
        &dir.join("config.toml"),
        l.change.as_deref(),
        accept,
        STATE_FILE,
    )
}

/// Reads a session folder; with `verify`, first holds its files to the index (before
/// any is parsed, so that a file edited or removed is named as such).
fn load(dir: &Path, verify: bool) -> Result<Loaded, IterError> {
    let sp = dir.join(STATE_FILE);
    if !sp.is_file() {
        return Err(io_err(
            dir,
            format!("not an offline session folder (no {STATE_FILE}); start one with `twr session init`"),
        ));
    }
    let state: OfflineState = read_json(&sp)?;
    if state.format_version != FORMAT_VERSION {
        return Err(io_err(
            &sp,
            format!(
                "format_version {} (this twr reads {FORMAT_VERSION})",
                state.format_version
            ),
        ));
    }
    if verify {
        index::verify(dir, &state)?;
    }
    let cp = dir.join("config.toml");
    let config_text = std::fs::read_to_string(&cp).map_err(|e| io_err(&cp, e))?;
    let cfg = RunConfig::from_toml_str(&config_text, &cp.display().to_string())?;
    let target = read_sig(&dir.join("target.csv"))?;
    let change = state.record.change(&cp, &config_text)?;
    Ok(Loaded {
        cfg,
        target,
        state,
        config_text,
        change,
    })
}

fn summary_bytes(strategy: &str, report: &SiReport, p: &Progress) -> Result<Vec<u8>, IterError> {
    let s = Summary::new(strategy, report, p);
    json_bytes(&s, "summary.json")
}

use crate::run::check_si_limits;

/// Starts an offline session in `dir` (which must not exist, or be empty): writes the
/// configuration as used, the target, the control space and the identification drive.
/// `base`: folder of the configuration file (relative target and rig paths).
pub fn init(
    cfg: &RunConfig,
    files: &FilesConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&twr_core::RigDescription>,
) -> Result<PendingDrive, IterError> {
    files.validate()?;
    let raw = cfg.load_target(base)?;
    cfg.validate_ranges(raw.fs())?;
    let cfg = &cfg.explicit(rig)?;
    let prepared = cfg.prepare(&raw, None)?;
    cfg.validate_prepared(&prepared)?;
    let engine = engine_for(cfg, &prepared.target, &[])?;
    let drive = engine.si_drive()?;
    check_si_limits(&engine, &drive)?;
    let _lock = SessionLock::acquire(dir)?;
    if dir.exists() {
        let empty = std::fs::read_dir(dir)
            .map_err(|e| io_err(dir, e))?
            .next()
            .is_none();
        if !empty {
            return Err(IterError::Refused(format!(
                "{}: exists and is not empty; give a new folder for the session",
                dir.display()
            )));
        }
    }
    let mut out = StepFiles::default();
    let text = toml::to_string(cfg).map_err(|e| io_err(&dir.join("config.toml"), e))?;
    out.add("config.toml", text.clone().into_bytes());
    out.add("target.csv", csv_bytes(&prepared.target));
    out.add("space.json", json_bytes(engine.space(), "space.json")?);
    let record: Vec<String> = needed_channels(cfg, &[])?
        .into_iter()
        .map(|(c, _)| c)
        .collect();
    let pending = stage_drive(
        &mut out,
        files,
        Play::Si { pass: 0 },
        "si/drive",
        &drive,
        record,
    )?;
    let mut state = OfflineState {
        format_version: FORMAT_VERSION,
        strategy: cfg.strategy.name(),
        files: files.clone(),
        awaiting: Some(pending.clone()),
        stop: None,
        monitors: None,
        accepted: Vec::new(),
        record: ConfigRecord::new(&text),
        index: BTreeMap::new(),
    };
    index::record(&mut state.index, out.0.iter().map(|(r, b)| (r, b)));
    out.add(STATE_FILE, json_bytes(&state, STATE_FILE)?);
    // Build beside the destination, then rename into place.
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "session".into());
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}.init-"))
        .tempdir_in(&parent)
        .map_err(|e| io_err(&parent, e))?;
    for (rel, bytes) in &out.0 {
        write_file(&tmp.path().join(rel), bytes)?;
    }
    if dir.exists() {
        std::fs::remove_dir(dir).map_err(|e| io_err(dir, e))?;
    }
    let tmp_path = tmp.keep();
    std::fs::rename(&tmp_path, dir).map_err(|e| {
        let _ = std::fs::remove_dir_all(&tmp_path);
        io_err(dir, e)
    })?;
    Ok(pending)
}

fn refuse(file: &Path, reason: impl Into<String>) -> OfflineError {
    OfflineError::Refused {
        file: file.display().to_string(),
        reason: reason.into(),
    }
}

/// The longest run of consecutive samples exactly at the largest |value| (same sign).
fn flat_top(x: &[f64]) -> (usize, usize, f64) {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (mut best, mut at, mut run) = (0usize, 0usize, 0usize);
    let mut sign = 0.0;
    for (i, &v) in x.iter().enumerate() {
        if peak > 0.0 && v.abs() == peak && (run == 0 || v == sign) {
            run += 1;
            sign = v;
        } else if peak > 0.0 && v.abs() == peak {
            run = 1;
            sign = v;
        } else {
            run = 0;
        }
        if run > best {
            best = run;
            at = i + 1 - run;
        }
    }
    (best, at, peak)
}

/// Refuses an RPC III file whose header says it is a drive (`TIME_TYPE = DRIVE`): a
/// drive file given as its own response.
fn refuse_drive_header(path: &Path, f: &rpc3::Rpc3File) -> Result<(), OfflineError> {
    let drive = f.extra.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("TIME_TYPE") && v.trim().eq_ignore_ascii_case("DRIVE")
    });
    if drive {
        return Err(refuse(
            path,
            "its header says TIME_TYPE = DRIVE: it is a drive file, not a recorded response; give the file the recorder wrote",
        ));
    }
    Ok(())
}

/// Refuses a dead channel: every sample the same value (all zero, or a disconnected
/// transducer's constant), which no response to a played drive is.
fn refuse_dead_channel(path: &Path, c: &str, unit: &str, x: &[f64]) -> Result<(), OfflineError> {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if !x.is_empty() && lo == hi {
        return Err(refuse(
            path,
            format!(
                "dead channel: '{c}' is {lo:e} {unit} at every one of its {} samples; check the transducer and the recorder channel",
                x.len()
            ),
        ));
    }
    Ok(())
}

/// Refuses a response whose channels of the drive's names hold exactly the drive: the
/// drive file given as its own response.
fn refuse_drive_as_response(
    path: &Path,
    resp: &Signals,
    drive: &Signals,
) -> Result<(), OfflineError> {
    let same: Vec<&String> = drive
        .names()
        .iter()
        .enumerate()
        .filter(|(i, n)| {
            resp.index_of(n)
                .is_some_and(|j| resp.channel(j) == drive.channel(*i))
        })
        .map(|(_, n)| n)
        .collect();
    if !same.is_empty() && same.len() == drive.n_channels() {
        return Err(refuse(
            path,
            format!(
                "channels {} hold exactly the drive they should answer: it is the drive file, not a recorded response",
                same.iter().map(|n| format!("'{n}'")).collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    Ok(())
}

/// Reads and checks a response against the pending drive; returns it in engine channel
/// names (SI) and its bytes.
fn check_response(
    path: &Path,
    pending: &PendingDrive,
    files: &FilesConfig,
    needed: &[(String, String)],
) -> Result<(Signals, Vec<u8>), OfflineError> {
    let bytes = std::fs::read(path).map_err(|e| refuse(path, format!("cannot read it: {e}")))?;
    let kind = twr_formats::kind_of(path).map_err(|e| refuse(path, e.to_string()))?;
    // Raw values for clipping: RPC III counts, or the values.
    let (sig, raw): (Signals, Option<Rpc3Data>) = match kind {
        twr_formats::Kind::Rpc3 => {
            let f = rpc3::parse_rpc3(&bytes, &path.display().to_string())
                .map_err(|e| refuse(path, e.to_string()))?;
            refuse_drive_header(path, &f)?;
            let s = f.to_signals().map_err(|e| refuse(path, e.to_string()))?;
            let s = twr_formats::units::to_si(s).map_err(|e| refuse(path, e))?;
            (s, Some(f.data))
        }
        twr_formats::Kind::Csv => {
            let s = match twr_formats::read_signals(path, None) {
                Ok(s) => s,
                Err(e) => twr_formats::read_signals(path, Some(pending.fs))
                    .map_err(|_| refuse(path, e.to_string()))?,
            };
            (s, None)
        }
    };
    // Rename recorder channels.
    let file_names = sig.names().to_vec();
    let names: Vec<String> = file_names
        .iter()
        .map(|n| files.response_channels.get(n).cloned().unwrap_or(n.clone()))
        .collect();
    let sig = sig.renamed(names.clone()).map_err(|e| {
        refuse(
            path,
            format!("after [files].response_channels renaming: {e}"),
        )
    })?;
    for (c, _) in needed {
        if sig.index_of(c).is_none() {
            let mapped: Vec<&String> = files
                .response_channels
                .iter()
                .filter(|(_, v)| *v == c)
                .map(|(k, _)| k)
                .collect();
            return Err(refuse(
                path,
                format!(
                    "no channel '{c}'{} (the file has: {}); name the recorder channels or map them in [files].response_channels",
                    if mapped.is_empty() { String::new() } else { format!(" (mapped from '{}')", mapped[0]) },
                    file_names.join(", ")
                ),
            ));
        }
    }
    if ((sig.fs() - pending.fs) / pending.fs).abs() > 1e-6 {
        return Err(refuse(
            path,
            format!(
                "sample rate {} Hz, but the drive {} it should answer is at {} Hz",
                sig.fs(),
                pending.file,
                pending.fs
            ),
        ));
    }
    if sig.len() != pending.samples {
        return Err(refuse(
            path,
            format!(
                "{} samples ({:.3} s), but the drive {} it should answer has {} ({:.3} s)",
                sig.len(),
                sig.len() as f64 / sig.fs(),
                pending.file,
                pending.samples,
                pending.samples as f64 / pending.fs
            ),
        ));
    }
    for (c, want) in needed {
        let i = sig.index_of(c).expect("checked");
        let u = &sig.units()[i];
        if !(u == want || u.is_empty()) {
            return Err(refuse(
                path,
                format!(
                    "channel '{c}' is in '{u}', expected '{want}' (or a unit twr converts to it)"
                ),
            ));
        }
        let x = sig.channel(i);
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(refuse(
                path,
                format!("channel '{c}' sample {k} is {}", x[k]),
            ));
        }
        refuse_dead_channel(path, c, want, x)?;
        if let Some(&fs) = files.full_scale.get(c) {
            if let Some(k) = x.iter().position(|v| v.abs() >= fs) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{c}' sample {k} ({:.3} s) = {:e} {want} reaches the recorder's full scale {fs:e} {want}",
                        k as f64 / sig.fs(),
                        x[k]
                    ),
                ));
            }
        }
        let fi = names.iter().position(|n| n == c).expect("checked");
        let counted: Option<Vec<f64>> = match &raw {
            Some(Rpc3Data::Short(d)) => Some(d[fi].iter().map(|&q| f64::from(q)).collect()),
            _ => None,
        };
        if let Some(q) = &counted {
            if let Some(k) = q.iter().position(|v| v.abs() >= f64::from(rpc3::MAX_COUNT)) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{}' sample {k} ({:.3} s) is at the 16-bit limit ({} counts)",
                        file_names[fi],
                        k as f64 / sig.fs(),
                        q[k]
                    ),
                ));
            }
        }
        let (run, at, _) = flat_top(counted.as_deref().unwrap_or(x));
        if run >= files.clip_run {
            return Err(refuse(
                path,
                format!(
                    "clipped: channel '{}' stays at its largest |value| ({:e} {want}) for {run} consecutive samples from sample {at} ({:.3} s) (a flat top of {} or more is clipping; [files].clip_run)",
                    file_names[fi],
                    x[at].abs(),
                    at as f64 / sig.fs(),
                    files.clip_run
                ),
            ));
        }
    }
    Ok((sig, bytes))
}

/// Takes the measured `response` to the drive awaiting one, checks it, runs one engine
/// step and writes the next drive and the metrics (see the module documentation).
pub fn next(dir: &Path, response: &Path, opts: &NextOptions) -> Result<NextOutcome, OfflineError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    let _lock = SessionLock::acquire(dir)?;
    recover(dir)?;
    let loaded = load(dir, true)?;
    check_config(dir, &loaded, opts.accept_config_change)?;
    if loaded.change.is_some() {
        loaded.cfg.validate_ranges(loaded.target.fs())?;
    }
    let Loaded {
        cfg,
        target,
        mut state,
        config_text,
        change,
    } = loaded;
    if let Some(c) = change {
        let when = format!(
            "before {}",
            state
                .awaiting
                .as_ref()
                .map_or("the end".to_string(), |p| p.play.to_string())
        );
        state.record.accept(&config_text, &when, &c);
        state
            .index
            .insert("config.toml".into(), checksum(config_text.as_bytes()));
    }
    let files = state.files.clone();
    let Some(pending) = state.awaiting.clone() else {
        let why = state
            .stop
            .as_ref()
            .map(|s| serde_json::to_string(s).unwrap_or_default())
            .unwrap_or_else(|| "unknown".into());
        return Err(refuse(
            response,
            format!("the session has stopped ({why}); no drive awaits a response"),
        ));
    };
    // The drive file must be the one twr wrote.
    let drive_path = dir.join(&pending.file);
    let dbytes = std::fs::read(&drive_path).map_err(|e| io_err(&drive_path, e))?;
    if fingerprint(&dbytes) != pending.hash {
        return Err(refuse(
            response,
            format!(
                "the drive {} it should answer was changed since twr wrote it (hash {} != {}); restore it",
                pending.file,
                fingerprint(&dbytes),
                pending.hash
            ),
        ));
    }
    let monitors_known = state.monitors.clone();
    let needed = needed_channels(&cfg, monitors_known.as_deref().unwrap_or(&[]))?;
    let (resp, rbytes) = check_response(response, &pending, &files, &needed)?;
    let engine_drive = read_sig(&dir.join(&pending.engine_file))?;
    refuse_drive_as_response(response, &resp, &engine_drive)?;
    // Duplicate and stale.
    let rhash = fingerprint(&rbytes);
    let needed_names: Vec<String> = needed.iter().map(|(c, _)| c.clone()).collect();
    let dhash = data_fingerprint(&resp, &needed_names);
    if let Some(a) = state
        .accepted
        .iter()
        .find(|a| a.hash == rhash || a.data_hash == dhash)
    {
        return Err(refuse(
            response,
            format!(
                "duplicate: {} the response accepted for {} ({}, stored as {})",
                if a.hash == rhash {
                    "byte-identical to"
                } else {
                    "the same data as"
                },
                a.play,
                a.source,
                a.stored
            ),
        ));
    }
    if !opts.ignore_time {
        let rt = std::fs::metadata(response).and_then(|m| m.modified());
        let dt = std::fs::metadata(&drive_path).and_then(|m| m.modified());
        if let (Ok(rt), Ok(dt)) = (rt, dt) {
            if rt < dt {
                let ago = dt
                    .duration_since(rt)
                    .map(|d| d.as_secs_f64())
                    .unwrap_or(0.0);
                return Err(refuse(
                    response,
                    format!(
                        "stale: last modified {ago:.3} s before the drive {} it should answer was written; record the response to that drive (or pass --ignore-time if it is)",
                        pending.file
                    ),
                ));
            }
        }
    }
    // Monitors: fixed by the first (SI) response.
    let monitors = match monitors_known {
        Some(m) => m,
        None => all_monitors(&cfg)?
            .into_iter()
            .filter(|(_, ch)| ch.iter().all(|c| resp.index_of(c).is_some()))
            .map(|(n, _)| n)
            .collect(),
    };
    let engine = engine_for(&cfg, &target, &monitors)?;
    let ext = response
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("csv")
        .to_ascii_lowercase();
    let mut out = StepFiles::default();
    let mut new = state.clone();
    new.monitors = Some(monitors.clone());
    let needed: Vec<String> = needed_channels(&cfg, &monitors)?
        .into_iter()
        .map(|(c, _)| c)
        .collect();
    let mut outcome = NextOutcome {
        accepted: pending.play,
        record: None,
        next: None,
        stop: None,
        si_warnings: Vec::new(),
    };
    let stored_stem = match pending.play {
        Play::Si { pass: 0 } => "si/recorded".to_string(),
        Play::Si { pass } => format!("si/recorded_refine{pass}"),
        Play::Update { number } => format!("update_{number:03}/recorded"),
    };
    let stored = format!("{stored_stem}.{ext}");
    out.add(stored.clone(), rbytes);
    new.accepted.push(Accepted {
        play: pending.play,
        source: response.display().to_string(),
        stored: stored.clone(),
        hash: rhash,
        data_hash: dhash,
        drive_hash: pending.hash.clone(),
    });
    let strategy = cfg.strategy.name();
    let (state_out, action, report) = match pending.play {
        Play::Si { pass } => {
            let resp_name = if pass == 0 {
                "si/response.csv".to_string()
            } else {
                format!("si/response_refine{pass}.csv")
            };
            out.add(resp_name, csv_bytes(&resp));
            // The drive as played (what the file holds), in engine names and SI.
            let played = played_drive(dir, &pending, &files)?;
            let (frf, rep) = engine.identify(&played, &resp)?;
            let inv = engine.inverse_for(&frf, &rep)?;
            if pass == 0 && cfg.si.refine {
                let d = engine.refine_drive(&inv)?;
                check_si_limits(&engine, &d)?;
                let p = stage_drive(
                    &mut out,
                    &files,
                    Play::Si { pass: 1 },
                    "si/drive_refine1",
                    &d,
                    needed.clone(),
                )?;
                new.awaiting = Some(p.clone());
                outcome.next = Some(p);
                commit(dir, out, &new, opts.fail)?;
                return Ok(outcome);
            }
            out.add("si/report.json", json_bytes(&rep, "si/report.json")?);
            out.add(
                "frf.json",
                json_bytes(&FrfFile::from_frf(&frf), "frf.json")?,
            );
            outcome.si_warnings = rep.warnings.clone();
            let (s, a) = engine.start(&inv)?;
            (s, a, rep)
        }
        Play::Update { number } => {
            let frf_path = dir.join("frf.json");
            let frf_file: FrfFile = read_json(&frf_path)?;
            frf_file.check(&frf_path)?;
            let frf = frf_file.to_frf()?;
            let rep: SiReport = read_json(&dir.join("si").join("report.json"))?;
            let inv: TwrInverse = engine.inverse_for(&frf, &rep)?;
            let played = played_drive(dir, &pending, &files)?;
            let rho = predicted_correlation(&engine, &frf, &played, &resp)?;
            plausible::refuse_implausible(response, &pending.file, &rho)?;
            let st = load_state(dir, number)?;
            let ud = format!("update_{number:03}");
            out.add(format!("{ud}/response.csv"), csv_bytes(&resp));
            let (s, a) = engine.step(&inv, &st, &resp)?;
            let rec = s
                .progress
                .history
                .last()
                .cloned()
                .expect("a step records its update");
            out.add(
                format!("{ud}/metrics.json"),
                json_bytes(&rec, "metrics.json")?,
            );
            outcome.record = Some(rec);
            (s, a, rep)
        }
    };
    match action {
        Action::Play { update, drive } => {
            let ud = format!("update_{update:03}");
            let p = stage_drive(
                &mut out,
                &files,
                Play::Update { number: update },
                &format!("{ud}/drive"),
                &drive,
                needed,
            )?;
            let sp = engine.space();
            let units = (0..sp.n_drive_dofs())
                .map(|k| sp.drive_dof_unit(k).to_string())
                .collect();
            let dofs = Signals::new(
                engine.fs(),
                sp.drive_dofs.clone(),
                units,
                state_out.drive.clone(),
            )
            .map_err(IterError::from)?;
            out.add(format!("{ud}/drive_dofs.csv"), csv_bytes(&dofs));
            out.add(
                format!("{ud}/state.json"),
                json_bytes(&state_out.progress, "state.json")?,
            );
            new.awaiting = Some(p.clone());
            outcome.next = Some(p);
        }
        Action::Stop(r) => {
            new.awaiting = None;
            new.stop = Some(r.clone());
            outcome.stop = Some(r);
        }
    }
    out.add(
        "summary.json",
        summary_bytes(&strategy, &report, &state_out.progress)?,
    );
    commit(dir, out, &new, opts.fail)?;
    Ok(outcome)
}

/// Per channel, the correlation of `response` with the response the identified FRF
/// predicts for the drive awaiting one (an update's; see [`MIN_PREDICTED_CORRELATION`]):
/// what [`next`] checks, without taking the response.
pub fn response_correlation(
    dir: &Path,
    response: &Path,
) -> Result<Vec<ChannelCorrelation>, OfflineError> {
    let Loaded {
        cfg, target, state, ..
    } = load(dir, true)?;
    let pending = match &state.awaiting {
        Some(
            p @ PendingDrive {
                play: Play::Update { .. },
                ..
            },
        ) => p.clone(),
        _ => {
            return Err(refuse(
                response,
                "no update drive awaits a response (the check needs the identified FRF)",
            ))
        }
    };
    let monitors = state.monitors.clone().unwrap_or_default();
    let needed = needed_channels(&cfg, &monitors)?;
    let (resp, _) = check_response(response, &pending, &state.files, &needed)?;
    let engine = engine_for(&cfg, &target, &monitors)?;
    let frf_path = dir.join("frf.json");
    let frf_file: FrfFile = read_json(&frf_path)?;
    frf_file.check(&frf_path)?;
    let frf = frf_file.to_frf()?;
    let played = played_drive(dir, &pending, &state.files)?;
    Ok(predicted_correlation(&engine, &frf, &played, &resp)?)
}

/// The drive of `pending` as the rig played it: the file read back (SI), in engine names.
fn played_drive(
    dir: &Path,
    pending: &PendingDrive,
    files: &FilesConfig,
) -> Result<Signals, IterError> {
    let s = read_sig(&dir.join(&pending.file))?;
    let rev: BTreeMap<&String, &String> =
        files.drive_channels.iter().map(|(a, b)| (b, a)).collect();
    let names: Vec<String> = s
        .names()
        .iter()
        .map(|n| rev.get(n).map_or(n.clone(), |e| (*e).clone()))
        .collect();
    Ok(s.renamed(names)?)
}

/// The engine state that proposed update `number` (as `session::resume_session` reads it).
fn load_state(dir: &Path, number: usize) -> Result<State, IterError> {
    let d = update_dir(dir, number);
    let progress: Progress = read_json(&d.join("state.json"))?;
    crate::session::check_progress(&d.join("state.json"), number, &progress)?;
    let drive = read_sig(&d.join("drive_dofs.csv"))?.into_data();
    let best_drive = match progress.best {
        Some(b) => Some(read_sig(&update_dir(dir, b).join("drive_dofs.csv"))?.into_data()),
        None => None,
    };
    Ok(State {
        progress,
        drive,
        best_drive,
    })
}

fn peak(x: impl Iterator<Item = f64>) -> f64 {
    x.fold(0.0, |m, v| m.max(v.abs()))
}

/// Margins of a drive (SI) to the configured limits, per channel and quantity.
pub fn margins(drive: &Signals, limits: &crate::limits::DriveLimits) -> Vec<Margin> {
    let fs = drive.fs();
    let mut out = Vec::new();
    for (name, x) in drive.names().iter().zip(drive.data()) {
        let q = [
            ("displacement", limits.displacement, peak(x.iter().copied())),
            (
                "velocity",
                limits.velocity,
                peak(x.windows(2).map(|w| (w[1] - w[0]) * fs)),
            ),
            (
                "acceleration",
                limits.acceleration,
                peak(x.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]) * fs * fs)),
            ),
        ];
        for (quantity, limit, p) in q {
            out.push(Margin {
                channel: name.clone(),
                quantity: quantity.into(),
                peak: p,
                limit,
                margin: limit.map(|l| 1.0 - p / l),
            });
        }
    }
    out
}

/// The state of an offline session (completing an interrupted step first).
pub fn status(dir: &Path) -> Result<StatusReport, IterError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    // An interrupted step is completed only when no other command is writing the
    // folder (status itself never waits for the lock).
    let (recovered, settled) = match SessionLock::acquire(dir) {
        Ok(_lock) => (recover(dir)?, true),
        Err(IterError::Locked { holder, .. }) => (
            Some(format!(
                "a step is being written by {holder}; shown as before it (files not checked against the index)"
            )),
            false,
        ),
        Err(e) => return Err(e),
    };
    // A step being written changes files the index lists: checked when settled.
    let Loaded {
        cfg, state, change, ..
    } = load(dir, settled)?;
    let recovered = match change {
        Some(c) => Some(format!(
            "config.toml was changed since the session recorded it ({c}); `session next` refuses it until restored or accepted{}",
            recovered.map(|r| format!("; {r}")).unwrap_or_default()
        )),
        None => recovered,
    };
    let summary: Option<Summary> = match dir.join("summary.json") {
        p if p.is_file() => Some(read_json(&p)?),
        _ => None,
    };
    let margins_of = match &state.awaiting {
        Some(p) => Some(p.engine_file.clone()),
        None => {
            let mut last = None;
            let mut n = 1;
            while update_dir(dir, n).join("drive.csv").is_file() {
                last = Some(format!("update_{n:03}/drive.csv"));
                n += 1;
            }
            last
        }
    };
    let margins = match &margins_of {
        Some(f) => margins(&read_sig(&dir.join(f))?, &cfg.limits),
        None => Vec::new(),
    };
    Ok(StatusReport {
        phase: state.phase().into(),
        strategy: state.strategy.clone(),
        awaiting: state.awaiting.clone(),
        stop: state.stop.clone(),
        best: summary.as_ref().and_then(|s| s.best),
        history: summary
            .as_ref()
            .map(|s| s.history.clone())
            .unwrap_or_default(),
        si: summary.map(|s| s.si),
        margins,
        margins_of,
        recovered,
    })
}

/// Reads the cycle state of a session folder (no recovery).
pub fn read_state(dir: &Path) -> Result<OfflineState, IterError> {
    read_json(&dir.join(STATE_FILE))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_tops_are_found_only_at_the_peak() {
        let x = [0.0, 1.0, 2.0, 2.0, 2.0, 1.0, -2.0, -2.0];
        assert_eq!(flat_top(&x), (3, 2, 2.0));
        let y = [0.0, 1.0, 1.0, 1.0, 3.0];
        assert_eq!(flat_top(&y).0, 1);
        assert_eq!(flat_top(&[0.0; 4]).0, 0);
    }

    #[test]
    fn files_section_is_split_from_the_run_configuration() {
        let (cfg, f) = config_from_str(
            "strategy = \"modal\"\n[files]\ndrive_format = \"csv\"\ndrive_units = \"mm\"\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(cfg.strategy.name(), "modal");
        assert_eq!(f.drive_format, "csv");
        assert_eq!(f.play_path("update_001/drive"), "update_001/drive_play.csv");
        let e = config_from_str("[files]\ndrive_format = \"xls\"\n", "t.toml")
            .unwrap()
            .1
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("'xls'"), "{e}");
        let e = config_from_str("[files]\ncolour = 1\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }

    #[test]
    fn fingerprints_differ_for_one_changed_byte() {
        assert_ne!(fingerprint(b"abc"), fingerprint(b"abd"));
        assert_eq!(fingerprint(b"abc"), fingerprint(b"abc"));
    }
}
