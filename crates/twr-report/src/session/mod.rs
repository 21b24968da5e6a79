//! Builds a [`ReportData`] from a session folder.
//!
//! The layout read (every file but the target and one update is optional, and what is
//! missing is named in the report's warnings):
//! - `config.toml`: the configuration used, read as the engine's
//!   [`twr_session::schema::RunConfig`] (its seed, strategy, robust variant, rig and
//!   target in the header; `si.band`, `si.block`, `iteration.pad_s` and `limits.*`
//!   used) and shown verbatim in the appendix;
//! - `target.csv` (or `.rsp`/`.tim`): the target, in DOF channels or in the observed
//!   channels of the control space;
//! - `space.json`: the control space, read as the engine writes it
//!   ([`twr_session::schema::ControlSpace`]) and used through its own maps (`target_from`,
//!   `to_dofs`) to turn rig responses into DOFs;
//! - `frf.json`: the identified FRF ([`twr_session::schema::FrfFile`]), shown as a grid of
//!   one panel per (response, drive) pair;
//! - `si/`: identification drive and response (`drive*.csv`, `response*.csv`; the last
//!   pass in name order is shown);
//! - `update_NNN/`: `drive.csv`, `response.csv`, `metrics.json` (the engine's update
//!   record, [`twr_session::schema::UpdateRecord`]);
//! - `summary.json` ([`twr_session::schema::Summary`]): status and stop reason, best
//!   update, identification in the header; `run.json`
//!   ([`twr_session::schema::RunInfo`]): the command, twr version, elapsed time and the
//!   finish date.
//!
//! The JSON files are read with the types twr-iter writes them with: a file those types
//! cannot read (another twr version, an edit) is named in a warning and left out.
//!
//! Every metric plotted is computed here from the time histories with twr-core (so
//! the figures are consistent with each other); the relative rms errors printed in the
//! per-update table are the engine's own from `metrics.json` where present.

mod config;
mod drive;
mod files;
mod frf;
mod metrics;
mod results;
mod spectra;
mod traces;

use std::path::Path;
use twr_core::Signals;
use twr_session::schema::{ControlSpace, FrfFile, RunInfo, StopReason, Summary};

use crate::error::ReportError;
pub use crate::format::fmt_sig;
use crate::model::{ReportData, Section};
use crate::trust::{history_trust, trust_section};
use config::{config_view, CfgView};
use drive::drive_section;
use files::{
    align, find_ts, io, last_update_state, last_with_prefix, read_frf, read_space, read_text,
    read_ts, read_typed, strip_arrays, target_dofs, to_dofs, update_dirs, Update,
};
use frf::frf_section;
use metrics::{Ctx, DofMetrics};
use results::results_section;
use spectra::spectra_section;
use traces::traces_section;

/// Options of a session report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionOptions {
    /// Time window of the trace figures `(start, end)`, s; `None`: 2 s around the
    /// largest target peak.
    pub window: Option<(f64, f64)>,
    /// Title; `None`: from the folder name.
    pub title: Option<String>,
}

/// Builds the report of the session in `dir`.
pub fn load_session(dir: &Path, opts: &SessionOptions) -> Result<ReportData, ReportError> {
    if !dir.is_dir() {
        return Err(io(dir, "not a session folder (no such folder)"));
    }
    let mut h = Header {
        facts: vec![("Session".into(), dir.display().to_string())],
        warnings: Vec::new(),
        appendix: Vec::new(),
    };
    let cv = h.config(dir)?;
    let summary = h.summary(dir)?;
    h.run_info(dir)?;
    let space = read_space(dir, &mut h.warnings)?;
    if let Some(s) = &summary {
        h.warnings.extend(summary_warnings(s));
    }
    let (ctx, controlled) = h.target(dir, space.as_ref(), &cv)?;
    let updates = h.updates(dir, &ctx, space.as_ref(), &cv)?;
    let played: Vec<&Update> = updates.iter().filter(|u| u.response.is_some()).collect();
    if played.is_empty() {
        h.warnings
            .push("no played update (update_NNN/response.csv) in the session".into());
    }
    h.facts
        .push(("Updates played".into(), played.len().to_string()));
    let si = h.si(dir, &ctx.dofs, space.as_ref())?;
    let frf = read_frf(dir, &mut h.warnings)?;
    let found = Found {
        ctx: &ctx,
        controlled: &controlled,
        space: space.as_ref(),
        summary: summary.as_ref(),
        updates: &updates,
        played: &played,
        si,
        frf: frf.as_ref(),
    };
    let sections = found.sections(dir, &cv, opts.window)?;
    let title = opts.title.clone().unwrap_or_else(|| {
        format!(
            "TWR session {}",
            dir.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        )
    });
    h.facts.push((
        "Report".into(),
        format!("twr-report {}", env!("CARGO_PKG_VERSION")),
    ));
    Ok(ReportData {
        title,
        facts: h.facts,
        warnings: h.warnings,
        sections,
        appendix: h.appendix,
    })
}

/// The report's header as the session's files are read, in the order they are: the
/// facts, the warnings (what is missing or unreadable) and the appendix.
struct Header {
    facts: Vec<(String, String)>,
    warnings: Vec<String>,
    appendix: Vec<(String, String)>,
}

impl Header {
    /// `config.toml` (shown verbatim in the appendix) and what the report takes of it.
    fn config(&mut self, dir: &Path) -> Result<CfgView, ReportError> {
        let cfg_path = dir.join("config.toml");
        let cfg = if cfg_path.is_file() {
            let text = read_text(&cfg_path)?;
            let cfg = config::parse_config(&cfg_path, &text, &mut self.warnings);
            self.appendix
                .push(("Configuration (config.toml)".to_string(), text));
            cfg
        } else {
            None
        };
        let cv = config_view(cfg.as_ref(), &mut self.warnings);
        self.facts.extend(cv.facts.iter().cloned());
        Ok(cv)
    }

    /// `summary.json`: its facts, and the file in the appendix (long arrays shortened).
    fn summary(&mut self, dir: &Path) -> Result<Option<Summary>, ReportError> {
        let summary_path = dir.join("summary.json");
        if !summary_path.is_file() {
            self.warnings
                .push("no summary.json: versions, timings and the stop reason are unknown".into());
        }
        let summary: Option<Summary> =
            read_typed(&summary_path, "a session summary", &mut self.warnings)?;
        if let Some(s) = &summary {
            self.facts.extend(summary_facts(s));
            let v = serde_json::to_value(s).unwrap_or_default();
            self.appendix.push((
                "Summary (summary.json)".to_string(),
                serde_json::to_string_pretty(&strip_arrays(&v)).unwrap_or_default(),
            ));
        }
        Ok(summary)
    }

    /// `run.json`: versions and timings of the command that wrote the session.
    fn run_info(&mut self, dir: &Path) -> Result<(), ReportError> {
        let run: Option<RunInfo> =
            read_typed(&dir.join("run.json"), "a run record", &mut self.warnings)?;
        if let Some(r) = &run {
            self.facts.push((
                "Written by".into(),
                format!("{} (twr {})", r.command, r.twr_version),
            ));
            self.facts
                .push(("Elapsed".into(), format!("{:.2} s", r.elapsed_s)));
            self.facts.push(("Finished".into(), r.finished()));
        }
        Ok(())
    }

    /// The target in the space's DOFs with what every section computes from it, and
    /// which DOFs TWR controls.
    fn target(
        &mut self,
        dir: &Path,
        space: Option<&ControlSpace>,
        cv: &CfgView,
    ) -> Result<(Ctx, Vec<bool>), ReportError> {
        let tpath = find_ts(dir, "target")
            .ok_or_else(|| io(dir, "no target.csv (the target the session replicates)"))?;
        let target = target_dofs(read_ts(&tpath)?, space, &tpath)?;
        let ctx = Ctx::new(target, space, cv);
        // A response DOF is "controlled" when TWR corrects it (the space's `outputs`:
        // with M > N responses these are not the drive DOFs the space calls
        // `controlled`).
        let controlled: Vec<bool> = match space {
            Some(sp) => ctx.dofs.iter().map(|d| sp.outputs.contains(d)).collect(),
            None => {
                self.warnings
                    .push("no control space (space.json): every DOF is taken as controlled".into());
                vec![true; ctx.dofs.len()]
            }
        };
        self.facts.push((
            "Target file".into(),
            format!(
                "{} ({}), {} s at {} Hz",
                tpath
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default(),
                ctx.dofs
                    .iter()
                    .zip(&controlled)
                    .map(|(d, c)| if *c {
                        d.clone()
                    } else {
                        format!("{d} (uncontrolled)")
                    })
                    .collect::<Vec<_>>()
                    .join(", "),
                fmt_sig(ctx.target.duration(), 4),
                fmt_sig(ctx.fs, 6)
            ),
        ));
        self.facts.push((
            "Band".into(),
            format!("{}-{} Hz", fmt_sig(cv.band.0, 3), fmt_sig(cv.band.1, 4)),
        ));
        Ok((ctx, controlled))
    }

    /// The updates `update_NNN/` in number order: drive, response (in the target's
    /// DOFs, lined up with it) and the engine's record, each if there.
    fn updates(
        &mut self,
        dir: &Path,
        ctx: &Ctx,
        space: Option<&ControlSpace>,
        cv: &CfgView,
    ) -> Result<Vec<Update>, ReportError> {
        let mut updates = Vec::new();
        for (n, p) in update_dirs(dir)? {
            let drive = match find_ts(&p, "drive") {
                Some(f) => Some(read_ts(&f)?),
                None => {
                    self.warnings.push(format!("{}: no drive.csv", p.display()));
                    None
                }
            };
            let response = match find_ts(&p, "response") {
                Some(f) => {
                    let r = to_dofs(&read_ts(&f)?, &ctx.dofs, space, &f)?;
                    Some(align(r, &ctx.target, cv.pad_s, &f, &mut self.warnings)?)
                }
                None => {
                    self.warnings.push(format!(
                        "{}: no response.csv (update not played?)",
                        p.display()
                    ));
                    None
                }
            };
            let metrics = read_typed(
                &p.join("metrics.json"),
                "an update record",
                &mut self.warnings,
            )?;
            updates.push(Update {
                number: n,
                drive,
                response,
                metrics,
            });
        }
        Ok(updates)
    }

    /// The identification's last response (in the target's DOFs) and drive in `si/`.
    fn si(
        &mut self,
        dir: &Path,
        dofs: &[String],
        space: Option<&ControlSpace>,
    ) -> Result<Si, ReportError> {
        let si_dir = dir.join("si");
        let response = match last_with_prefix(&si_dir, "response") {
            Some(p) => match to_dofs(&read_ts(&p)?, dofs, space, &p) {
                Ok(s) => Some(s),
                Err(e) => {
                    self.warnings.push(e.to_string());
                    None
                }
            },
            None => {
                self.warnings
                    .push("no si/response.csv: the identification response is not shown".into());
                None
            }
        };
        let drive = last_with_prefix(&si_dir, "drive")
            .map(|p| read_ts(&p))
            .transpose()?;
        Ok(Si { response, drive })
    }
}

/// The identification's files as found.
struct Si {
    response: Option<Signals>,
    drive: Option<Signals>,
}

/// The warnings of `summary.json`: the identification's, and a stop other than the
/// planned end.
fn summary_warnings(s: &Summary) -> Vec<String> {
    let mut out: Vec<String> =
        s.si.warnings
            .iter()
            .map(|w| format!("identification: {w}"))
            .collect();
    match &s.stop {
        None | Some(StopReason::Complete | StopReason::Goal { .. }) => {}
        Some(stop) => out.push(format!("the iteration stopped: {stop}")),
    }
    out
}

/// Everything read of the session that the sections are made of.
struct Found<'a> {
    ctx: &'a Ctx,
    controlled: &'a [bool],
    space: Option<&'a ControlSpace>,
    summary: Option<&'a Summary>,
    updates: &'a [Update],
    played: &'a [&'a Update],
    si: Si,
    frf: Option<&'a FrfFile>,
}

impl Found<'_> {
    /// The report's sections: results, spectra and traces of the first and last
    /// played update, the FRF, the robust iteration's trust, the drives.
    fn sections(
        &self,
        dir: &Path,
        cv: &CfgView,
        window: Option<(f64, f64)>,
    ) -> Result<Vec<Section>, ReportError> {
        let ctx = self.ctx;
        let metrics: Vec<(usize, Vec<DofMetrics>)> = self
            .played
            .iter()
            .map(|u| (u.number, ctx.metrics(u.response.as_ref().expect("played"))))
            .collect();
        let mut sections = vec![results_section(ctx, self.controlled, self.played, &metrics)];
        if let (Some(first), Some(last)) = (self.played.first(), self.played.last()) {
            sections.push(spectra_section(ctx, self.si.response.as_ref(), first, last));
            sections.push(traces_section(ctx, self.controlled, first, last, window)?);
        }
        if let Some(f) = self.frf {
            sections.push(frf_section(f, ctx, self.space));
        }
        if let Some(sum) = self.summary {
            // `run` and `session` both keep the engine's progress per update.
            let backoff = last_update_state(dir)
                .and_then(|p| p.robust)
                .map(|r| (r.gain_scale, r.retreats));
            sections.extend(trust_section(
                &history_trust(&sum.history),
                ctx.band,
                backoff,
            ));
        }
        sections.push(drive_section(cv, self.si.drive.as_ref(), self.updates));
        Ok(sections)
    }
}

/// The header's facts from `summary.json`: where the iteration stands and why.
fn summary_facts(s: &Summary) -> Vec<(String, String)> {
    let mut out = vec![(
        "Status".to_string(),
        match (&s.stop, s.status.as_str()) {
            (Some(stop), "stopped") => format!("stopped: {stop}"),
            (_, "running") => "running (resumable with --resume)".to_string(),
            (_, other) => other.to_string(),
        },
    )];
    if let Some(b) = s.best {
        out.push(("Best update".into(), b.to_string()));
    }
    if let Some(d) = s.diverged_at {
        out.push(("Divergence detected at update".into(), d.to_string()));
    }
    let cond = match (s.si.condition_median, s.si.condition_max) {
        (Some(m), Some(x)) => format!(
            "; FRF condition number median {}, max {}",
            fmt_sig(m, 3),
            fmt_sig(x, 3)
        ),
        _ => String::new(),
    };
    out.push((
        "Identification".into(),
        format!("{} averages{cond}", s.si.averages),
    ));
    out
}
