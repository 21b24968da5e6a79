//! `twr session init`: a new session folder, built beside its destination and renamed
//! into place.

use super::*;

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
    crate::session::check_new_folder(dir, false, "give a new folder for the session")?;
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
        record: ConfigRecord::new(&text, None),
        index: BTreeMap::new(),
        seal: None,
    };
    index::record(&mut state.index, out.0.iter().map(|(r, b)| (r, b)));
    index::seal(&mut state)?;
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
        .map_err(|e| io_err(&parent, twr_formats::atomic::without_path(e)))?;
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
