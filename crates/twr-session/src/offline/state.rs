//! Loading an offline session folder: its state (`offline.json`, an older format
//! migrated), configuration, target, engine and the response channels a step needs.

use std::path::Path;
use twr_core::Signals;
use twr_engine::engine::{Engine, Progress};
use twr_engine::ident::SiReport;

use super::FORMAT_VERSION;
use crate::config::{refuse_unless_accepted, target_in_space, FilesConfig, RunConfig};
use crate::error::{io_at, SessionError};
use crate::integrity::{checksum, verify, verify_seal};
use crate::layout::{CONFIG_FILE, STATE_FILE, TARGET_FILE};
use crate::schema::{OfflineState, Summary};
use crate::store::{json_bytes, read_json, read_sig};

/// The engine of a session, with the monitors of `monitors` (names) only: those whose
/// channels the first (SI) response carried.
pub(super) fn engine_for(
    cfg: &RunConfig,
    target: &Signals,
    monitors: &[String],
) -> Result<Engine, SessionError> {
    let r = cfg.resolve_space(None)?;
    let m: Vec<(String, Vec<String>)> = r
        .monitors
        .into_iter()
        .filter(|(n, _)| monitors.contains(n))
        .collect();
    let target = target_in_space(target, &r.space, &cfg.target.channels)?;
    Ok(cfg
        .strategy
        .engine(cfg.engine_config(), &r.space, &target, &m)?)
}

/// The response channels a step needs (the space's, then the monitors'), each with the
/// SI unit it must carry.
pub(super) fn needed_channels(
    cfg: &RunConfig,
    monitors: &[String],
) -> Result<Vec<(String, String)>, SessionError> {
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
pub(super) fn all_monitors(cfg: &RunConfig) -> Result<Vec<(String, Vec<String>)>, SessionError> {
    Ok(cfg.resolve_space(None)?.monitors)
}

/// [`FilesConfig::validate_align`] against the configuration's drive channels
/// (`drives`) and every channel it may read (observed and monitored): at `init`, and
/// again when a changed configuration is accepted.
pub(super) fn check_align(
    files: &FilesConfig,
    cfg: &RunConfig,
    drives: &[String],
) -> Result<(), SessionError> {
    let monitors: Vec<String> = all_monitors(cfg)?.into_iter().map(|(n, _)| n).collect();
    let read: Vec<String> = needed_channels(cfg, &monitors)?
        .into_iter()
        .map(|(c, _)| c)
        .collect();
    files.validate_align(drives, &read)
}

pub(super) struct Loaded {
    pub(super) cfg: RunConfig,
    pub(super) target: Signals,
    pub(super) state: OfflineState,
    /// The text of `config.toml`.
    pub(super) config_text: String,
    /// How `config.toml` differs from the text the session recorded, if it does.
    pub(super) change: Option<String>,
}

/// Refuses a `config.toml` edited since the session recorded it, unless `accept`.
pub(super) fn check_config(dir: &Path, l: &Loaded, accept: bool) -> Result<(), SessionError> {
    refuse_unless_accepted(
        &dir.join(CONFIG_FILE),
        l.change.as_deref(),
        accept,
        STATE_FILE,
    )
}

/// Reads a session folder; with `verify`, first holds its files to the index (before
/// any is parsed, so that a file edited or removed is named as such).
pub(super) fn load(dir: &Path, verify_files: bool) -> Result<Loaded, SessionError> {
    let sp = dir.join(STATE_FILE);
    if !sp.is_file() {
        return Err(SessionError::NotASession {
            path: dir.to_path_buf(),
            reason: format!(
                "not an offline session folder (no {STATE_FILE}); start one with `twr session init`"
            ),
        });
    }
    let mut state: OfflineState = read_json(&sp)?;
    if !(state.format_version == FORMAT_VERSION || state.format_version == 1) {
        return Err(SessionError::NotASession {
            path: sp,
            reason: format!(
                "format_version {} (this twr reads {FORMAT_VERSION} and 1)",
                state.format_version
            ),
        });
    }
    if verify_files {
        verify_seal(&sp, &state)?;
        verify(dir, &state)?;
    }
    migrate(dir, &mut state)?;
    let cp = dir.join(CONFIG_FILE);
    let config_text = std::fs::read_to_string(&cp).map_err(io_at(&cp))?;
    let cfg = RunConfig::from_toml_str(&config_text, &cp.display().to_string())?;
    let target = read_sig(&dir.join(TARGET_FILE))?;
    let change = state.record.change(&cp, &config_text, None)?;
    Ok(Loaded {
        cfg,
        target,
        state,
        config_text,
        change,
    })
}

/// Brings a state of format 1 (FNV-1a fingerprints) to the current format: each
/// fingerprint becomes the SHA-256 of the same file, as the index lists it (the index
/// was verified against the files) or, in a folder without an index, as the file is
/// now. A data fingerprint cannot be recomputed from a file: it becomes empty, and that
/// response is then told a duplicate by its bytes alone. The state is written in the
/// new format by the next step that commits.
pub(super) fn migrate(dir: &Path, state: &mut OfflineState) -> Result<(), SessionError> {
    if state.format_version == FORMAT_VERSION {
        return Ok(());
    }
    let sum = |rel: &str| -> Result<String, SessionError> {
        match state.index.get(rel) {
            Some(c) => Ok(c.clone()),
            None => {
                let p = dir.join(rel);
                Ok(checksum(&std::fs::read(&p).map_err(io_at(&p))?))
            }
        }
    };
    let pending = match &state.awaiting {
        Some(p) => Some(sum(&p.file)?),
        None => None,
    };
    let mut accepted = Vec::with_capacity(state.accepted.len());
    for a in &state.accepted {
        let drive = state.files.play_path(&a.play.drive_stem());
        accepted.push((sum(&a.stored)?, sum(&drive)?));
    }
    if let (Some(p), Some(h)) = (&mut state.awaiting, pending) {
        p.hash = h;
    }
    for (a, (h, d)) in state.accepted.iter_mut().zip(accepted) {
        a.hash = h;
        a.data_hash = String::new();
        a.drive_hash = d;
    }
    state.format_version = FORMAT_VERSION;
    Ok(())
}

pub(super) fn summary_bytes(
    strategy: &str,
    report: &SiReport,
    p: &Progress,
) -> Result<Vec<u8>, SessionError> {
    let s = Summary::new(strategy, report, p);
    json_bytes(&s, crate::layout::SUMMARY_FILE)
}

/// Reads the cycle state of a session folder (no recovery).
pub fn read_state(dir: &Path) -> Result<OfflineState, SessionError> {
    read_json(&dir.join(STATE_FILE))
}
