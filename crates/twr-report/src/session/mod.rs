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
use twr_core::rms;
use twr_core::spectra::WelchConfig;
use twr_session::schema::{RunInfo, StopReason, Summary};

use crate::model::ReportData;
use crate::ReportError;
use config::config_view;
use drive::drive_section;
use files::*;
use frf::frf_section;
pub use metrics::fmt_sig;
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
    let mut warnings = Vec::new();
    let mut facts: Vec<(String, String)> = vec![("Session".into(), dir.display().to_string())];
    let mut appendix = Vec::new();

    // Configuration.
    let cfg_path = dir.join("config.toml");
    let cfg = if cfg_path.is_file() {
        let text = read_text(&cfg_path)?;
        let cfg = config::parse_config(&cfg_path, &text, &mut warnings);
        appendix.push(("Configuration (config.toml)".to_string(), text));
        cfg
    } else {
        None
    };
    let cv = config_view(cfg.as_ref(), &mut warnings);
    facts.extend(cv.facts.iter().cloned());

    // Summary and state.
    let summary_path = dir.join("summary.json");
    if !summary_path.is_file() {
        warnings.push("no summary.json: versions, timings and the stop reason are unknown".into());
    }
    let summary: Option<Summary> = read_typed(&summary_path, "a session summary", &mut warnings)?;
    if let Some(s) = &summary {
        facts.extend(summary_facts(s));
        let v = serde_json::to_value(s).unwrap_or_default();
        appendix.push((
            "Summary (summary.json)".to_string(),
            serde_json::to_string_pretty(&strip_arrays(&v)).unwrap_or_default(),
        ));
    }
    // Versions and timings of the command that wrote the session.
    let run: Option<RunInfo> = read_typed(&dir.join("run.json"), "a run record", &mut warnings)?;
    if let Some(r) = &run {
        facts.push((
            "Written by".into(),
            format!("{} (twr {})", r.command, r.twr_version),
        ));
        facts.push(("Elapsed".into(), format!("{:.2} s", r.elapsed_s)));
        facts.push(("Finished".into(), r.finished()));
    }
    let space = read_space(dir, &mut warnings)?;
    if let Some(s) = &summary {
        warnings.extend(s.si.warnings.iter().map(|w| format!("identification: {w}")));
        match &s.stop {
            None | Some(StopReason::Complete | StopReason::Goal { .. }) => {}
            Some(stop) => warnings.push(format!("the iteration stopped: {stop}")),
        }
    }

    // Target.
    let tpath = find_ts(dir, "target")
        .ok_or_else(|| io(dir, "no target.csv (the target the session replicates)"))?;
    let traw = read_ts(&tpath)?;
    let target = target_dofs(traw, space.as_ref(), &tpath)?;
    let dofs: Vec<String> = target.names().to_vec();
    let units: Vec<String> = target
        .units()
        .iter()
        .enumerate()
        .map(|(i, u)| {
            if !u.is_empty() {
                u.clone()
            } else {
                space
                    .as_ref()
                    .and_then(|s| s.units.get(i).cloned())
                    .unwrap_or_else(|| "m".into())
            }
        })
        .collect();
    let fs = target.fs();
    let trms: Vec<f64> = target.data().iter().map(|c| rms(c)).collect();
    let tmax = trms.iter().cloned().fold(0.0, f64::max);
    let zero_target: Vec<bool> = trms.iter().map(|&r| r <= 1e-9 * tmax).collect();
    let norm: Vec<f64> = trms
        .iter()
        .zip(&zero_target)
        .map(|(&r, &z)| if z { tmax } else { r })
        .collect();
    // A response DOF is "controlled" when TWR corrects it (the space's `outputs`: with
    // M > N responses these are not the drive DOFs the space calls `controlled`).
    let controlled: Vec<bool> = match &space {
        Some(sp) => dofs.iter().map(|d| sp.outputs.contains(d)).collect(),
        None => {
            warnings.push("no control space (space.json): every DOF is taken as controlled".into());
            vec![true; dofs.len()]
        }
    };
    let block = cv.block.min(target.len()) & !1;
    let ctx = Ctx {
        fs,
        band: cv.band,
        welch: WelchConfig::with_block(block.max(16)),
        dofs: dofs.clone(),
        units,
        target,
        norm,
        zero_target,
    };
    facts.push((
        "Target file".into(),
        format!(
            "{} ({}), {} s at {} Hz",
            tpath
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
            dofs.iter()
                .zip(&controlled)
                .map(|(d, c)| if *c {
                    d.clone()
                } else {
                    format!("{d} (uncontrolled)")
                })
                .collect::<Vec<_>>()
                .join(", "),
            fmt_sig(ctx.target.duration(), 4),
            fmt_sig(fs, 6)
        ),
    ));
    facts.push((
        "Band".into(),
        format!("{}-{} Hz", fmt_sig(cv.band.0, 3), fmt_sig(cv.band.1, 4)),
    ));

    // Updates.
    let mut updates = Vec::new();
    for (n, p) in update_dirs(dir)? {
        let drive = match find_ts(&p, "drive") {
            Some(f) => Some(read_ts(&f)?),
            None => {
                warnings.push(format!("{}: no drive.csv", p.display()));
                None
            }
        };
        let response = match find_ts(&p, "response") {
            Some(f) => {
                let r = to_dofs(&read_ts(&f)?, &dofs, space.as_ref(), &f)?;
                Some(align(r, &ctx.target, cv.pad_s, &f, &mut warnings)?)
            }
            None => {
                warnings.push(format!(
                    "{}: no response.csv (update not played?)",
                    p.display()
                ));
                None
            }
        };
        let metrics = read_typed(&p.join("metrics.json"), "an update record", &mut warnings)?;
        updates.push(Update {
            number: n,
            drive,
            response,
            metrics,
        });
    }
    let played: Vec<&Update> = updates.iter().filter(|u| u.response.is_some()).collect();
    if played.is_empty() {
        warnings.push("no played update (update_NNN/response.csv) in the session".into());
    }
    facts.push(("Updates played".into(), played.len().to_string()));

    // SI.
    let si_dir = dir.join("si");
    let si_resp = match last_with_prefix(&si_dir, "response") {
        Some(p) => match to_dofs(&read_ts(&p)?, &dofs, space.as_ref(), &p) {
            Ok(s) => Some(s),
            Err(e) => {
                warnings.push(e.to_string());
                None
            }
        },
        None => {
            warnings.push("no si/response.csv: the identification response is not shown".into());
            None
        }
    };
    let si_drive = last_with_prefix(&si_dir, "drive")
        .map(|p| read_ts(&p))
        .transpose()?;

    // FRF.
    let frf = read_frf(dir, &mut warnings)?;

    let metrics: Vec<(usize, Vec<DofMetrics>)> = played
        .iter()
        .map(|u| (u.number, ctx.metrics(u.response.as_ref().expect("played"))))
        .collect();

    let mut sections = Vec::new();
    sections.push(results_section(&ctx, &controlled, &played, &metrics));
    if let (Some(first), Some(last)) = (played.first(), played.last()) {
        sections.push(spectra_section(&ctx, si_resp.as_ref(), first, last));
        sections.push(traces_section(&ctx, &controlled, first, last, opts.window)?);
    }
    if let Some(f) = &frf {
        sections.push(frf_section(f, &ctx, space.as_ref()));
    }
    if let Some(sum) = &summary {
        // `run` and `session` both keep the engine's progress per update.
        let backoff = last_update_state(dir)
            .and_then(|p| p.robust)
            .map(|r| (r.gain_scale, r.retreats));
        if let Some(sec) = crate::trust::trust_section(
            &crate::trust::history_trust(&sum.history),
            ctx.band,
            backoff,
        ) {
            sections.push(sec);
        }
    }
    sections.push(drive_section(&cv, si_drive.as_ref(), &updates));

    let title = opts.title.clone().unwrap_or_else(|| {
        format!(
            "TWR session {}",
            dir.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        )
    });
    facts.push((
        "Report".into(),
        format!("twr-report {}", env!("CARGO_PKG_VERSION")),
    ));
    Ok(ReportData {
        title,
        facts,
        warnings,
        sections,
        appendix,
    })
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
