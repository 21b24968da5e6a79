//! `twr session init`: a new session folder, built beside its destination and renamed
//! into place.

use std::collections::BTreeMap;
use std::path::Path;
use twr_engine::stepper::check_si_limits;

use super::commit::StepFiles;
use super::drive_files::stage_drive;
use super::state::{check_align, engine_for, needed_channels};
use super::FORMAT_VERSION;
use crate::config::{load_config, FilesConfig, RunConfig};
use crate::error::{config, refused, SessionError};
use crate::folder::{build_prefix, check_new_folder, Build, BuildKind};
use crate::integrity::{record_files, seal_state};
use crate::layout::{CONFIG_FILE, SPACE_FILE, STATE_FILE, TARGET_FILE};
use crate::lock::SessionLock;
use crate::schema::{ConfigRecord, OfflineState, PendingDrive, Play};
use crate::store::{csv_bytes, json_bytes};

/// Starts an offline session in `dir` (which must not exist, or be empty): writes the
/// configuration as used, the target, the control space and the identification drive.
/// `base`: folder of the configuration file (relative target and rig paths).
pub fn init(
    cfg: &RunConfig,
    files: &FilesConfig,
    base: &Path,
    dir: &Path,
    rig: Option<&twr_core::RigDescription>,
) -> Result<PendingDrive, SessionError> {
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
    check_new_folder(dir, false, "give a new folder for the session")?;
    let mut out = StepFiles::default();
    let text = toml::to_string(cfg).map_err(crate::error::toml_at(&dir.join(CONFIG_FILE)))?;
    out.add(CONFIG_FILE, text.clone().into_bytes());
    out.add(TARGET_FILE, csv_bytes(&prepared.target));
    out.add(SPACE_FILE, json_bytes(engine.space(), SPACE_FILE)?);
    let record: Vec<String> = needed_channels(cfg, &[])?
        .into_iter()
        .map(|(c, _)| c)
        .collect();
    check_align(files, cfg, drive.names())?;
    let si = Play::Si { pass: 0 };
    let pending = stage_drive(&mut out, files, si, &si.drive_stem(), &drive, record)?;
    let mut state = OfflineState {
        format_version: FORMAT_VERSION,
        strategy: cfg.strategy.name(),
        files: files.clone(),
        awaiting: Some(pending.clone()),
        stop: None,
        monitors: None,
        accepted: Vec::new(),
        record: ConfigRecord::new(&text, None),
        index: BTreeMap::new(),
        seal: None,
    };
    record_files(&mut state.index, out.0.iter().map(|(r, b)| (r, b)));
    seal_state(&mut state)?;
    out.add(STATE_FILE, json_bytes(&state, STATE_FILE)?);
    // Built beside the destination, then renamed into place.
    let build = Build::new(dir, &build_prefix(dir, BuildKind::Init))?;
    for (rel, bytes) in &out.0 {
        build.write(rel, bytes)?;
    }
    build.finish(dir)?;
    Ok(pending)
}

/// What [`init_from_file`] started.
#[derive(Debug, Clone)]
pub struct Started {
    /// The configuration as read (before the rig's channels were made explicit).
    pub config: RunConfig,
    /// The file settings, with the overrides applied.
    pub files: FilesConfig,
    /// The identification drive to play.
    pub pending: PendingDrive,
}

/// [`init`] from a configuration file (a `twr run` configuration with an optional
/// `[files]` section), as `twr session init` and Python start a session: `format` and
/// `drive_units` override `[files]`; the numeric ranges are checked naming the file;
/// `describe` gives the channels of the virtual rig the configuration names when it has
/// no `[space]` (the caller's rig loader: this crate sees no rig model); `warn` hears,
/// before any work, of each key the strategy does not use (naming the file).
pub fn init_from_file(
    config: &Path,
    dir: &Path,
    format: Option<&str>,
    drive_units: Option<&str>,
    describe: impl FnOnce(&RunConfig, &Path) -> Result<twr_core::RigDescription, SessionError>,
    mut warn: impl FnMut(&str),
) -> Result<Started, SessionError> {
    let (cfg, mut files) = load_config(config)?;
    for w in cfg.unused_keys_of_file(config) {
        warn(&w);
    }
    if let Some(f) = format {
        files.drive_format = f.trim_start_matches('.').to_ascii_lowercase();
    }
    if let Some(u) = drive_units {
        files.drive_units = u.to_string();
    }
    let base = config.parent().map(Path::to_path_buf).unwrap_or_default();
    // The ranges first, so that a refused value names the file it is in (init checks
    // them again, without the file's name).
    cfg.validate_ranges(cfg.target_fs(&base)?)
        .map_err(|e| named(config, e))?;
    // Without a [space], the channels are those of the virtual rig the configuration
    // names ([rig] preset or file, e.g. cube6's x1..z2; else the 2-DOF table's a1, a2),
    // as `twr run` would use.
    let rig = match &cfg.space {
        Some(_) => None,
        None => Some(describe(&cfg, &base)?),
    };
    let pending = init(&cfg, &files, &base, dir, rig.as_ref())?;
    Ok(Started {
        config: cfg,
        files,
        pending,
    })
}

/// `e` with the configuration file named in front, of the same kind (so that a refusal
/// keeps its exit code).
fn named(path: &Path, e: SessionError) -> SessionError {
    let p = path.display();
    if let Some(c) = e.as_config() {
        return config(c.key.clone(), format!("{p}: {}", c.message));
    }
    match e {
        SessionError::Refused { refusal, message } => refused(refusal, format!("{p}: {message}")),
        other => config("", format!("{p}: {other}")),
    }
}
