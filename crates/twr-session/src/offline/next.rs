//! `twr session next`: one engine step on an accepted response.
//!
//! The step, in order: open the session (lock, recovery, load, configuration
//! change), find the drive awaiting a response and hold it to what twr wrote, check
//! the response (file, channels, samples, alignment), refuse a duplicate or a stale
//! one, run the engine step (identification or update, with its plausibility checks),
//! stage the next drive, and commit.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;
use twr_core::Signals;
use twr_engine::checks::align::{alignment_warning, Alignment, DriveRef};
use twr_engine::checks::clip::judge_drive_given_back;
use twr_engine::checks::plausible::{
    judge_prediction, judge_si_scale, low_frequency_scales, predicted_correlation,
    ChannelCorrelation, DofScale,
};
use twr_engine::engine::{Action, Engine, State, StopReason, TwrInverse};
use twr_engine::ident::SiReport;
use twr_engine::stepper::check_si_limits;
use twr_engine::UpdateRecord;

use super::checks::{check_response, Against, Checked};
use super::commit::{commit, Hook, StepFiles};
use super::drive_files::stage_drive;
use super::state::{all_monitors, check_align, check_config, engine_for, load, needed_channels};
use super::state::{summary_bytes, Loaded};
use crate::config::FilesConfig;
use crate::error::{io_at, refused_response, rejected, Refusal, SessionError};
use crate::integrity::checksum;
use crate::layout::{
    update_file, DRIVE_DOFS_FILE, FRF_FILE, METRICS_FILE, RESPONSE_FILE, SI_REPORT_FILE,
    STATE_FILE, SUMMARY_FILE, TRACKED_FILE, UPDATE_STATE_FILE,
};
use crate::lock::SessionLock;
use crate::run::load_update_state;
use crate::schema::{Accepted, FrfFile, OfflineState, PendingDrive, Play};
use crate::store::{csv_bytes, json_bytes, read_json, read_sig};

/// Options of [`next`].
#[derive(Debug, Clone, Default)]
pub struct NextOptions {
    /// Accept a response last modified before its drive was written.
    pub ignore_time: bool,
    /// Continue with a `config.toml` edited since the session started (the change is
    /// recorded in `offline.json`); without it such a file is refused.
    pub accept_config_change: bool,
    /// Accept an identification response whose DOFs do not follow their drives at the
    /// low end of the SI band (see [`super::MAX_SI_SCALE_FACTOR`]); without it such a
    /// response is refused as mis-scaled.
    pub accept_si_scale: bool,
    /// Test hook (feature `fault-injection`; empty otherwise).
    pub hook: Hook,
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
    /// SI step; about 1 on a position-controlled rig, see
    /// [`super::MAX_SI_SCALE_FACTOR`]).
    pub si_scales: Vec<DofScale>,
    /// Per channel, the response's correlation with the FRF's prediction for its drive
    /// (after an update; see [`super::MIN_PREDICTED_CORRELATION`]).
    pub correlations: Vec<ChannelCorrelation>,
    /// Where the recording was cut to the drive (with `[files].align`).
    pub aligned: Option<Alignment>,
    /// Set when the recorded copy's sub-sample delay moved by more than
    /// [`super::MAX_SUBSAMPLE_SHIFT`] samples since the first response cut (a
    /// recorder on a clock of its own; not with `align.resample`), or drifts by more
    /// than that within the play (a clock of another rate): what it costs and the
    /// remedy. The response is accepted.
    pub timing_warning: Option<String>,
}

/// Takes the measured `response` to the drive awaiting one, checks it, runs one engine
/// step and writes the next drive and the metrics (see the module documentation).
pub fn next(dir: &Path, response: &Path, opts: &NextOptions) -> Result<NextOutcome, SessionError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    let _lock = SessionLock::acquire(dir)?;
    super::commit::recover(dir)?;
    let session = open(dir, opts)?;
    let pending = awaiting(&session.loaded.state, response)?;
    refuse_changed_drive(dir, response, &pending)?;
    let taken = take_response(dir, response, &pending, &session)?;
    refuse_repeated(dir, response, &pending, &session.loaded.state, &taken, opts)?;
    let monitors = monitors(&session, &taken.checked.sig)?;
    let engine = engine_for(&session.loaded.cfg, &session.loaded.target, &monitors)?;
    let mut step = Step::new(&session.loaded, &pending, &taken, response, monitors)?;
    let (state, action, report) = match pending.play {
        Play::Si { pass } => match step.identify(&engine, pass, &taken, response, opts)? {
            Identified::SecondPass => return step.commit(dir, opts),
            Identified::Started(started) => *started,
        },
        Play::Update { number } => step.update(dir, &engine, number, &taken, response)?,
    };
    step.stage_action(&engine, &state, action)?;
    step.out.add(
        SUMMARY_FILE,
        summary_bytes(&session.strategy_name, &report, &state.progress)?,
    );
    step.commit(dir, opts)
}

/// A session opened for a step: loaded, its configuration change (if any) checked and
/// recorded.
struct Session {
    loaded: Loaded,
    strategy_name: String,
}

/// Loads the session with its files held to the index, and holds `config.toml` to the
/// recorded one: a change is refused unless accepted, then checked whole and recorded.
fn open(dir: &Path, opts: &NextOptions) -> Result<Session, SessionError> {
    let mut loaded = load(dir, true)?;
    check_config(dir, &loaded, opts.accept_config_change)?;
    if let Some(c) = loaded.change.clone() {
        loaded.cfg.validate_ranges(loaded.target.fs())?;
        let state = &mut loaded.state;
        let when = format!(
            "before {}",
            state
                .awaiting
                .as_ref()
                .map_or("the end".to_string(), |p| p.play.to_string())
        );
        state.record.accept(&loaded.config_text, &when, &c, None);
        state.index.insert(
            crate::layout::CONFIG_FILE.into(),
            checksum(loaded.config_text.as_bytes()),
        );
    }
    let strategy_name = loaded.cfg.strategy.name();
    Ok(Session {
        loaded,
        strategy_name,
    })
}

/// The drive awaiting a response; refuses `response` when the session has stopped.
fn awaiting(state: &OfflineState, response: &Path) -> Result<PendingDrive, SessionError> {
    match &state.awaiting {
        Some(p) => Ok(p.clone()),
        None => {
            let why = state
                .stop
                .as_ref()
                .map(ToString::to_string)
                .unwrap_or_else(|| "for a reason it did not record".into());
            Err(refused_response(
                Refusal::Stopped,
                response,
                format!("the session has stopped ({why}); no drive awaits a response"),
            ))
        }
    }
}

/// Refuses `response` when the drive file it should answer is not the one twr wrote.
fn refuse_changed_drive(
    dir: &Path,
    response: &Path,
    pending: &PendingDrive,
) -> Result<(), SessionError> {
    let drive_path = dir.join(&pending.file);
    let bytes = std::fs::read(&drive_path).map_err(io_at(&drive_path))?;
    let now = checksum(&bytes);
    if now == pending.hash {
        return Ok(());
    }
    Err(refused_response(
        Refusal::DriveChanged,
        response,
        format!(
            "the drive {} it should answer was changed since twr wrote it (hash {} != {}); restore it",
            pending.file,
            crate::integrity::short(&now),
            crate::integrity::short(&pending.hash)
        ),
    ))
}

/// A response taken from its file and checked, with what the checks measured.
struct Taken {
    /// The drive as played (what the file holds), in engine names and SI.
    played: Signals,
    checked: Checked,
    /// The timing warning of its cut, if any.
    timing_warning: Option<String>,
    /// The channels the step needs (before the monitors are fixed).
    needed: Vec<String>,
}

/// Reads and checks the response to `pending` (see [`check_response`]).
fn take_response(
    dir: &Path,
    response: &Path,
    pending: &PendingDrive,
    session: &Session,
) -> Result<Taken, SessionError> {
    let (cfg, state) = (&session.loaded.cfg, &session.loaded.state);
    let files = &state.files;
    let needed = needed_channels(cfg, state.monitors.as_deref().unwrap_or(&[]))?;
    let played = played_drive(dir, pending, files)?;
    if session.loaded.change.is_some() {
        check_align(files, cfg, played.names())?;
    }
    let first = first_cut_lag(state);
    let against = Against {
        pending,
        played: &played,
        files,
        needed: &needed,
        reference_lag: first.as_ref().map(|f| f.1),
    };
    let checked = check_response(response, &against)?;
    let drive = DriveRef {
        file: &pending.file,
        samples: pending.samples,
        fs: pending.fs,
    };
    let timing_warning = checked.aligned.and_then(|a| {
        alignment_warning(
            first.as_ref().map(|(p, f)| (p.as_str(), *f)),
            &a,
            cfg.si.band.1,
            &drive,
        )
    });
    Ok(Taken {
        played,
        checked,
        timing_warning,
        needed: needed.into_iter().map(|(c, _)| c).collect(),
    })
}

impl Taken {
    /// The samples as recorded: what duplicates and a drive given back are judged by.
    fn as_recorded(&self) -> &Signals {
        self.checked.recorded.as_ref().unwrap_or(&self.checked.sig)
    }

    /// The checksum of the needed channels' data as recorded (names and bit patterns).
    fn data_hash(&self) -> String {
        data_checksum(self.as_recorded(), &self.needed)
    }
}

/// Refuses the drive given back as its response, a duplicate of an accepted response
/// (byte-identical, or the same data), and (unless `ignore_time`) a response last
/// modified before its drive was written.
fn refuse_repeated(
    dir: &Path,
    response: &Path,
    pending: &PendingDrive,
    state: &OfflineState,
    taken: &Taken,
    opts: &NextOptions,
) -> Result<(), SessionError> {
    let engine_drive = read_sig(&dir.join(&pending.engine_file))?;
    judge_drive_given_back(taken.as_recorded(), &engine_drive)
        .map_err(|r| rejected(response, r))?;
    let rhash = checksum(&taken.checked.bytes);
    let dhash = taken.data_hash();
    let same = |a: &&Accepted| a.hash == rhash || (!a.data_hash.is_empty() && a.data_hash == dhash);
    if let Some(a) = state.accepted.iter().find(same) {
        return Err(refused_response(
            Refusal::Duplicate,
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
    if opts.ignore_time {
        return Ok(());
    }
    refuse_stale(response, &dir.join(&pending.file), pending)
}

/// Refuses a response last modified before the drive file it should answer.
fn refuse_stale(
    response: &Path,
    drive_path: &Path,
    pending: &PendingDrive,
) -> Result<(), SessionError> {
    let rt = std::fs::metadata(response).and_then(|m| m.modified());
    let dt = std::fs::metadata(drive_path).and_then(|m| m.modified());
    let (Ok(rt), Ok(dt)) = (rt, dt) else {
        return Ok(());
    };
    if rt >= dt {
        return Ok(());
    }
    let ago = dt
        .duration_since(rt)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0);
    Err(refused_response(
        Refusal::Stale,
        response,
        format!(
            "stale: last modified {ago:.3} s before the drive {} it should answer was written; record the response to that drive (or pass --ignore-time if it is)",
            pending.file
        ),
    ))
}

/// The monitor spaces of the session: fixed by the first (SI) response, to those whose
/// channels it carried.
fn monitors(session: &Session, resp: &Signals) -> Result<Vec<String>, SessionError> {
    if let Some(m) = &session.loaded.state.monitors {
        return Ok(m.clone());
    }
    Ok(all_monitors(&session.loaded.cfg)?
        .into_iter()
        .filter(|(_, ch)| ch.iter().all(|c| resp.index_of(c).is_some()))
        .map(|(n, _)| n)
        .collect())
}

/// The files and the new state of the step being built, and what it tells.
struct Step {
    out: StepFiles,
    new: OfflineState,
    outcome: NextOutcome,
    files: FilesConfig,
    /// The channels the next drive's response must hold.
    needed: Vec<String>,
    /// The drive file the response answers.
    drive_file: String,
}

/// What an identification step led to.
enum Identified {
    /// A second SI pass is staged: the step commits without an FRF.
    SecondPass,
    /// The FRF is known and the first drive proposed (boxed: the state holds the
    /// drives).
    Started(Box<(State, Action, SiReport)>),
}

impl Step {
    /// The step for the response `taken` to `pending`: the recording stored and
    /// accepted in the new state, the outcome started.
    fn new(
        loaded: &Loaded,
        pending: &PendingDrive,
        taken: &Taken,
        response: &Path,
        monitors: Vec<String>,
    ) -> Result<Self, SessionError> {
        let ext = response
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("csv")
            .to_ascii_lowercase();
        let mut out = StepFiles::default();
        let mut new = loaded.state.clone();
        let needed = needed_channels(&loaded.cfg, &monitors)?
            .into_iter()
            .map(|(c, _)| c)
            .collect();
        new.monitors = Some(monitors);
        let stored = format!("{}.{ext}", pending.play.recorded_stem());
        out.add(stored.clone(), taken.checked.bytes.clone());
        new.accepted.push(Accepted {
            play: pending.play,
            source: response.display().to_string(),
            stored,
            hash: checksum(&taken.checked.bytes),
            data_hash: taken.data_hash(),
            drive_hash: pending.hash.clone(),
            aligned: taken.checked.aligned,
        });
        let outcome = NextOutcome {
            accepted: pending.play,
            record: None,
            next: None,
            stop: None,
            si_warnings: Vec::new(),
            si_scales: Vec::new(),
            correlations: Vec::new(),
            aligned: taken.checked.aligned,
            timing_warning: taken.timing_warning.clone(),
        };
        Ok(Self {
            out,
            new,
            outcome,
            files: loaded.state.files.clone(),
            needed,
            drive_file: pending.file.clone(),
        })
    }

    /// Identification pass `pass` from the response: the FRF, the SI scale check (on
    /// the first pass), then a second pass staged, or the FRF written and the first
    /// drive proposed.
    fn identify(
        &mut self,
        engine: &Engine,
        pass: usize,
        taken: &Taken,
        response: &Path,
        opts: &NextOptions,
    ) -> Result<Identified, SessionError> {
        let resp = &taken.checked.sig;
        let resp_name = format!("si/response{}.csv", crate::layout::si_suffix(pass));
        self.out.add(resp_name, csv_bytes(resp));
        let (frf, rep) = engine.identify(&taken.played, resp)?;
        let scales = low_frequency_scales(engine, &frf);
        if pass == 0 && !opts.accept_si_scale {
            judge_si_scale(&scales).map_err(|r| rejected(response, r))?;
        }
        self.outcome.si_scales = scales;
        let inv = engine.inverse_for(&frf, &rep)?;
        let second = if pass == 0 {
            engine.second_si_drive(&inv)?
        } else {
            None
        };
        if let Some(d) = second {
            check_si_limits(engine, &d)?;
            let play = Play::Si { pass: 1 };
            let p = stage_drive(
                &mut self.out,
                &self.files,
                play,
                &play.drive_stem(),
                &d,
                self.needed.clone(),
            )?;
            self.new.awaiting = Some(p.clone());
            self.outcome.next = Some(p);
            return Ok(Identified::SecondPass);
        }
        self.out
            .add(SI_REPORT_FILE, json_bytes(&rep, SI_REPORT_FILE)?);
        self.out
            .add(FRF_FILE, json_bytes(&FrfFile::from_frf(&frf), FRF_FILE)?);
        self.outcome.si_warnings = rep.warnings.clone();
        let (s, a) = engine.start(&inv)?;
        Ok(Identified::Started(Box::new((s, a, rep))))
    }

    /// Update `number` from the response: held to the FRF's prediction, then the
    /// engine's step.
    fn update(
        &mut self,
        dir: &Path,
        engine: &Engine,
        number: usize,
        taken: &Taken,
        response: &Path,
    ) -> Result<(State, Action, SiReport), SessionError> {
        let resp = &taken.checked.sig;
        let (frf, rep, inv) = identified(dir, engine)?;
        let rho = predicted_correlation(engine, &frf, &taken.played, resp)?;
        judge_prediction(&self.drive_file, &rho).map_err(|r| rejected(response, r))?;
        self.outcome.correlations = rho;
        let st = load_update_state(dir, number)?;
        self.out
            .add(update_file(number, RESPONSE_FILE), csv_bytes(resp));
        let (s, a) = engine.step(&inv, &st, resp)?;
        let rec = s
            .progress
            .history
            .last()
            .cloned()
            .expect("a step records its update");
        self.out.add(
            update_file(number, METRICS_FILE),
            json_bytes(&rec, METRICS_FILE)?,
        );
        self.outcome.record = Some(rec);
        Ok((s, a, rep))
    }

    /// Stages what the engine asks next: the next drive (with its DOF drives, tracked
    /// residual and state), or the stop.
    fn stage_action(
        &mut self,
        engine: &Engine,
        state: &State,
        action: Action,
    ) -> Result<(), SessionError> {
        match action {
            Action::Play { update, drive } => {
                let play = Play::Update { number: update };
                let p = stage_drive(
                    &mut self.out,
                    &self.files,
                    play,
                    &play.drive_stem(),
                    &drive,
                    self.needed.clone(),
                )?;
                let dofs = engine.drive_dof_signals(&state.drive)?;
                self.out
                    .add(update_file(update, DRIVE_DOFS_FILE), csv_bytes(&dofs));
                if let Some(t) = engine.tracked_signals(state)? {
                    self.out
                        .add(update_file(update, TRACKED_FILE), csv_bytes(&t));
                }
                self.out.add(
                    update_file(update, UPDATE_STATE_FILE),
                    json_bytes(&state.progress, UPDATE_STATE_FILE)?,
                );
                self.new.awaiting = Some(p.clone());
                self.outcome.next = Some(p);
            }
            Action::Stop(r) => {
                self.new.awaiting = None;
                self.new.stop = Some(r.clone());
                self.outcome.stop = Some(r);
            }
        }
        Ok(())
    }

    /// Commits the step ([`commit`]) and returns what it did.
    fn commit(self, dir: &Path, opts: &NextOptions) -> Result<NextOutcome, SessionError> {
        commit(dir, self.out, &self.new, opts.hook.point())?;
        Ok(self.outcome)
    }
}

/// The identified FRF (held to what an identification writes), the SI report and the
/// inverse of the session in `dir`.
fn identified(
    dir: &Path,
    engine: &Engine,
) -> Result<(twr_core::frf::Frf, SiReport, TwrInverse), SessionError> {
    let frf_path = dir.join(FRF_FILE);
    let frf_file: FrfFile = read_json(&frf_path)?;
    frf_file.check(&frf_path)?;
    let frf = frf_file.to_frf()?;
    let rep: SiReport = read_json(&dir.join(SI_REPORT_FILE))?;
    let inv = engine.inverse_for(&frf, &rep)?;
    Ok((frf, rep, inv))
}

/// Per channel, the correlation of `response` with the response the identified FRF
/// predicts for the drive awaiting one (an update's; see
/// [`super::MIN_PREDICTED_CORRELATION`]): what [`next`] checks, without taking the
/// response.
pub fn response_correlation(
    dir: &Path,
    response: &Path,
) -> Result<Vec<ChannelCorrelation>, SessionError> {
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
            return Err(refused_response(
                Refusal::Stopped,
                response,
                "no update drive awaits a response (the check needs the identified FRF)",
            ))
        }
    };
    let monitors = state.monitors.clone().unwrap_or_default();
    let needed = needed_channels(&cfg, &monitors)?;
    let played = played_drive(dir, &pending, &state.files)?;
    let against = Against {
        pending: &pending,
        played: &played,
        files: &state.files,
        needed: &needed,
        reference_lag: first_cut_lag(&state).map(|f| f.1),
    };
    let resp = check_response(response, &against)?.sig;
    let engine = engine_for(&cfg, &target, &monitors)?;
    let (frf, _, _) = identified(dir, &engine)?;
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
fn played_drive(
    dir: &Path,
    pending: &PendingDrive,
    files: &FilesConfig,
) -> Result<Signals, SessionError> {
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

/// The checksum of `channels` of `s` (each name and its samples' bit patterns): the
/// same data, whatever file it came in.
fn data_checksum(s: &Signals, channels: &[String]) -> String {
    let mut bytes = Vec::new();
    for c in channels {
        if let Some(i) = s.index_of(c) {
            bytes.extend_from_slice(c.as_bytes());
            for v in s.channel(i) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
    }
    checksum(&bytes)
}
