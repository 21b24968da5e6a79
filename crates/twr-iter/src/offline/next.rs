//! `twr session next`: one engine step on an accepted response.

use super::*;

/// Options of [`next`].
#[derive(Debug, Clone, Default)]
pub struct NextOptions {
    /// Accept a response last modified before its drive was written.
    pub ignore_time: bool,
    /// Continue with a `config.toml` edited since the session started (the change is
    /// recorded in `offline.json`); without it such a file is refused.
    pub accept_config_change: bool,
    /// Accept an identification response whose DOFs do not follow their drives at the
    /// low end of the SI band (see [`MAX_SI_SCALE_FACTOR`]); without it such a response
    /// is refused as mis-scaled.
    pub accept_si_scale: bool,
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
    /// After every move and removal, before `offline.json` is moved into place.
    BeforeState,
}

/// What [`next`] did (serialised for the Python layer).
#[derive(Debug, Clone, Serialize)]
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
    /// Each DOF's identified gain onto itself at the low end of the SI band (after an
    /// SI step; about 1 on a position-controlled rig, see [`MAX_SI_SCALE_FACTOR`]).
    pub si_scales: Vec<DofScale>,
    /// Per channel, the response's correlation with the FRF's prediction for its drive
    /// (after an update; see [`MIN_PREDICTED_CORRELATION`]).
    pub correlations: Vec<ChannelCorrelation>,
    /// Where the recording was cut to the drive (with `[files].align`).
    pub aligned: Option<Alignment>,
    /// Set when the recorded copy's sub-sample delay moved by more than
    /// [`MAX_SUBSAMPLE_SHIFT`] samples since the first response cut (a recorder on a
    /// clock of its own; not with `align.resample`), or drifts by more than that
    /// within the play (a clock of another rate): what it costs and the remedy. The
    /// response is accepted.
    pub timing_warning: Option<String>,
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
    let changed = change.is_some();
    if let Some(c) = change {
        let when = format!(
            "before {}",
            state
                .awaiting
                .as_ref()
                .map_or("the end".to_string(), |p| p.play.to_string())
        );
        state.record.accept(&config_text, &when, &c, None);
        state
            .index
            .insert("config.toml".into(), checksum(config_text.as_bytes()));
    }
    let files = state.files.clone();
    let Some(pending) = state.awaiting.clone() else {
        let why = state
            .stop
            .as_ref()
            .map(ToString::to_string)
            .unwrap_or_else(|| "for a reason it did not record".into());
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
    // The drive as played (what the file holds), in engine names and SI.
    let played = played_drive(dir, &pending, &files)?;
    if changed {
        check_align(&files, &cfg, played.names())?;
    }
    let first_fraction = first_cut_lag(&state);
    let Checked {
        sig: resp,
        recorded,
        bytes: rbytes,
        aligned,
    } = check_response(
        response,
        &pending,
        &played,
        &files,
        &needed,
        first_fraction.as_ref().map(|f| f.1),
    )?;
    // Duplicates and a drive given back are judged by the samples as recorded.
    let as_recorded = recorded.as_ref().unwrap_or(&resp);
    let timing_warning = aligned.and_then(|a| {
        alignment_warning(
            first_fraction.as_ref().map(|(p, f)| (p.as_str(), *f)),
            &a,
            cfg.si.band.1,
            &pending,
        )
    });
    let engine_drive = read_sig(&dir.join(&pending.engine_file))?;
    refuse_drive_as_response(response, as_recorded, &engine_drive)?;
    // Duplicate and stale.
    let rhash = fingerprint(&rbytes);
    let needed_names: Vec<String> = needed.iter().map(|(c, _)| c.clone()).collect();
    let dhash = data_fingerprint(as_recorded, &needed_names);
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
        si_scales: Vec::new(),
        correlations: Vec::new(),
        aligned,
        timing_warning,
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
        aligned,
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
            let (frf, rep) = engine.identify(&played, &resp)?;
            let scales = plausible::low_frequency_scales(&engine, &frf);
            if pass == 0 && !opts.accept_si_scale {
                plausible::refuse_si_scale(response, &scales)?;
            }
            outcome.si_scales = scales;
            let inv = engine.inverse_for(&frf, &rep)?;
            let second = if pass == 0 {
                engine.second_si_drive(&inv)?
            } else {
                None
            };
            if let Some(d) = second {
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
            let rho = predicted_correlation(&engine, &frf, &played, &resp)?;
            plausible::refuse_implausible(response, &pending.file, &rho)?;
            outcome.correlations = rho;
            let st = crate::session::load_update_state(dir, number)?;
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
            let dofs = engine.drive_dof_signals(&state_out.drive)?;
            out.add(format!("{ud}/drive_dofs.csv"), csv_bytes(&dofs));
            if let Some(t) = engine.tracked_signals(&state_out)? {
                out.add(
                    format!("{ud}/{}", crate::session::TRACKED_FILE),
                    csv_bytes(&t),
                );
            }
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
    let played = played_drive(dir, &pending, &state.files)?;
    let lag = first_cut_lag(&state).map(|f| f.1);
    let resp = check_response(response, &pending, &played, &state.files, &needed, lag)?.sig;
    let engine = engine_for(&cfg, &target, &monitors)?;
    let frf_path = dir.join("frf.json");
    let frf_file: FrfFile = read_json(&frf_path)?;
    frf_file.check(&frf_path)?;
    let frf = frf_file.to_frf()?;
    Ok(predicted_correlation(&engine, &frf, &played, &resp)?)
}

/// The play and sub-sample lag of the first response cut (the timing the FRF was
/// identified with); none where that one's lag was not measured (a session begun by an
/// earlier twr).
fn first_cut_lag(state: &OfflineState) -> Option<(String, f64)> {
    let first = state.accepted.iter().find(|a| a.aligned.is_some())?;
    Some((first.play.to_string(), first.aligned?.fraction?))
}

/// The drive of `pending` as the rig played it: the file read back (SI), in engine names.
pub(super) fn played_drive(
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
