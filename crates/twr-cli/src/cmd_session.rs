//! `twr session init | next | status`: offline iteration through files, for a rig whose
//! controller (MTS, Instron, Servotest, Moog, ...) plays drive files and records
//! response files. The engine is the one of `twr run`; the session folder holds its
//! state between steps (see the twr-session `offline` documentation).
//!
//! This module uses only library crates (no other module of the binary), so the
//! integration tests can compile it on its own.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use twr_session::config::FilesConfig;
use twr_session::offline::{self, NextOptions, StatusReport};
use twr_session::schema::PendingDrive;

/// The `twr session` subcommands.
#[derive(Debug, Subcommand)]
pub enum SessionCommand {
    /// Start an offline session: write the identification drive file and say what to
    /// play and record.
    Init(InitArgs),
    /// Take the measured response to the drive awaiting one, check it, run one engine
    /// step and write the next drive and the metrics.
    Next(NextArgs),
    /// Show the phase, the error per update and the drive's margin to its limits.
    Status(StatusArgs),
    /// Take back the last accepted response (a response that should not have been
    /// given): the session returns to exactly before the step that accepted it, and
    /// the drive it answered awaits a response again. Repeat to go further back.
    Undo(UndoArgs),
}

/// Arguments of `twr session init`.
#[derive(Debug, Args)]
pub struct InitArgs {
    /// The configuration: a `twr run` configuration (TOML) with an optional `[files]`
    /// section (drive_format, rpc_data, drive_units, drive_channels, response_channels,
    /// full_scale, clip_run).
    pub config: PathBuf,
    /// The session folder to create (must not exist, or be empty).
    pub dir: PathBuf,
    /// Kind of the drive files: drv, rsp, tim (RPC III) or csv; overrides
    /// `[files].drive_format` (default drv).
    #[arg(long)]
    pub format: Option<String>,
    /// Unit of the drive files (m, mm, ...); overrides `[files].drive_units` (default m).
    #[arg(long)]
    pub drive_units: Option<String>,
}

/// Arguments of `twr session next`.
#[derive(Debug, Args)]
pub struct NextArgs {
    /// The session folder.
    pub dir: PathBuf,
    /// The response recorded while the awaited drive was played (.rsp, .tim, .drv, .csv,
    /// .uff, .unv).
    #[arg(long, value_name = "FILE")]
    pub response: PathBuf,
    /// Accept a response file last modified before its drive was written.
    #[arg(long)]
    pub ignore_time: bool,
    /// Continue with a config.toml edited since the session started (the change is
    /// recorded in offline.json); without it an edited configuration is refused.
    #[arg(long)]
    pub accept_config_change: bool,
    /// Accept an identification response whose DOFs do not follow their drives at the
    /// low end of the SI band (gain off 1 by more than 5x: refused by default as a
    /// unit slip).
    #[arg(long)]
    pub accept_si_scale: bool,
}

/// Arguments of `twr session status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The session folder.
    pub dir: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `twr session undo`.
#[derive(Debug, Args)]
pub struct UndoArgs {
    /// The session folder.
    pub dir: PathBuf,
}

/// Runs a `twr session` subcommand; `quiet`: print nothing on success (`-q`).
pub fn run(cmd: SessionCommand, quiet: bool) -> Result<()> {
    match cmd {
        SessionCommand::Init(a) => init(&a, quiet),
        SessionCommand::Next(a) => next(&a, quiet),
        SessionCommand::Status(a) => status(&a),
        SessionCommand::Undo(a) => undo(&a, quiet),
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.3}", 100.0 * x)
    } else {
        "-".into()
    }
}

/// Recorder channel names for engine channels (through `[files].response_channels`).
fn recorder_names(files: &FilesConfig, engine: &[String]) -> Vec<String> {
    engine
        .iter()
        .map(|c| {
            files
                .response_channels
                .iter()
                .find(|(_, v)| *v == c)
                .map_or(c.clone(), |(k, _)| k.clone())
        })
        .collect()
}

fn print_play(dir: &Path, files: &FilesConfig, p: &PendingDrive) {
    let units = files.drive_units.trim();
    println!(
        "play:   {}  ({}: channels {} in {units}, {} Hz, {} samples, {:.3} s)",
        dir.join(&p.file).display(),
        p.play,
        p.channels.join(", "),
        p.fs,
        p.samples,
        p.samples as f64 / p.fs
    );
    println!(
        "record: channels {} at {} Hz, {} samples, into an RPC III or CSV file",
        recorder_names(files, &p.record).join(", "),
        p.fs,
        p.samples
    );
    println!("then:   twr session next {} --response FILE", dir.display());
}

/// `twr session init CONFIG.toml DIR`.
pub fn init(a: &InitArgs, quiet: bool) -> Result<()> {
    let started = offline::init_from_file(
        &a.config,
        &a.dir,
        a.format.as_deref(),
        a.drive_units.as_deref(),
        |cfg, base| {
            let source = cfg.rig.source(base, twr_rig::DEFAULT_PRESET)?;
            Ok(
                twr_rig::RigModel::load(&source, &twr_rig::Overrides::default())
                    .map_err(|e| twr_session::error::config("rig", e.to_string()))?
                    .describe(),
            )
        },
        |w| tracing::warn!("{w}"),
    )
    .with_context(|| format!("cannot start the session in {}", a.dir.display()))?;
    if quiet {
        return Ok(());
    }
    println!(
        "session started in {} (strategy {}, drive files .{})",
        a.dir.display(),
        started.config.strategy,
        started.files.drive_format
    );
    print_play(&a.dir, &started.files, &started.pending);
    Ok(())
}

/// `twr session next DIR --response FILE`.
pub fn next(a: &NextArgs, quiet: bool) -> Result<()> {
    // twr-session's `fault-injection` feature (on in its own tests, and so in a
    // workspace-wide build) adds a field that the update fills.
    #[allow(clippy::needless_update)]
    let opts = NextOptions {
        ignore_time: a.ignore_time,
        accept_config_change: a.accept_config_change,
        accept_si_scale: a.accept_si_scale,
        ..Default::default()
    };
    let out = offline::next(&a.dir, &a.response, &opts)?;
    if quiet {
        refresh_report(&a.dir);
        return Ok(());
    }
    println!(
        "accepted {} as the response to {}",
        a.response.display(),
        out.accepted
    );
    if let Some(al) = &out.aligned {
        let lag = al
            .fraction
            .map(|f| {
                let retimed = al
                    .shifted
                    .map(|sh| {
                        format!(
                            "; read {} samples later, to the first response's timing ([files].align.resample)",
                            offline::lag_text(sh)
                        )
                    })
                    .unwrap_or_default();
                format!(
                    " (and lags it by {} samples beyond the cut{retimed})",
                    offline::lag_text(f)
                )
            })
            .unwrap_or_default();
        println!(
            "cut at sample {} ({:.3} s) of its {} samples, where its copy of the command correlates {:.6} with the drive{lag}",
            al.offset, al.offset_s, al.recorded_samples, al.correlation
        );
    }
    if let Some(w) = &out.timing_warning {
        println!("warning: {w}");
    }
    if let Some(r) = &out.record {
        let errs: Vec<String> = r
            .errors
            .iter()
            .map(|(d, e)| format!("{d} {} %", pct(*e)))
            .collect();
        println!(
            "update {} ({}): error {} % ({})",
            r.number,
            r.updated.join("+"),
            pct(r.error),
            errs.join(", ")
        );
    }
    if !out.correlations.is_empty() {
        let list: Vec<String> = out
            .correlations
            .iter()
            .map(|c| {
                let judged = if c.judged { "" } else { " (not judged: small)" };
                format!("{} {:.4}{judged}", c.channel, c.correlation)
            })
            .collect();
        println!(
            "correlation with the FRF's prediction (at least {}): {}",
            offline::MIN_PREDICTED_CORRELATION,
            list.join(", ")
        );
    }
    if !out.si_scales.is_empty() {
        let list: Vec<String> = out
            .si_scales
            .iter()
            .map(|s| {
                format!(
                    "{} {:.3}{} at {:.2}-{:.2} Hz",
                    s.dof,
                    s.gain,
                    offline::derivative_note(s.derivative),
                    s.from_hz,
                    s.to_hz
                )
            })
            .collect();
        println!(
            "SI gain of each DOF onto its drive at the band's lowest coherent lines (about 1 on a position-controlled rig): {}",
            list.join(", ")
        );
    }
    for w in &out.si_warnings {
        println!("SI warning: {w}");
    }
    let state = offline::read_state(&a.dir)?;
    match (&out.next, &out.stop) {
        (Some(p), _) => print_play(&a.dir, &state.files, p),
        (None, Some(r)) => println!(
            "the iteration stopped: {}; see twr session status {}",
            r,
            a.dir.display()
        ),
        (None, None) => {}
    }
    if let Some(p) = refresh_report(&a.dir) {
        println!("report written to {}", p.display());
    }
    Ok(())
}

/// `twr session undo DIR`.
pub fn undo(a: &UndoArgs, quiet: bool) -> Result<()> {
    let out = offline::undo(&a.dir, &offline::UndoOptions::default())?;
    if quiet {
        refresh_report(&a.dir);
        return Ok(());
    }
    let what = out.undone.as_ref().map_or_else(
        || "a response".to_string(),
        |u| {
            format!(
                "the response accepted for {} ({}, stored as {})",
                u.play, u.source, u.stored
            )
        },
    );
    if out.completed_interrupted {
        println!(
            "completed the undo an interrupted command had begun: took back {what}; nothing more was taken back (run `twr session undo` again to go further); {} response(s) remain accepted",
            out.accepted
        );
    } else {
        println!(
            "took back {what}; {} response(s) remain accepted",
            out.accepted
        );
    }
    for c in &out.config_changes {
        println!(
            "also taken back, accepted with that step: the configuration change {c} (`session next` asks for --accept-config-change again)"
        );
    }
    let state = offline::read_state(&a.dir)?;
    match &out.awaiting {
        Some(p) => print_play(&a.dir, &state.files, p),
        None => println!("no drive awaits a response"),
    }
    if let Some(p) = refresh_report(&a.dir) {
        println!("report written to {}", p.display());
    }
    Ok(())
}

/// Rewrites the session's report after a step or an undo; a failure to draw it is a
/// warning (it does not undo what the command did). The report's path on success.
fn refresh_report(dir: &Path) -> Option<PathBuf> {
    match twr_report::write_session_report(dir, &twr_report::SessionOptions::default(), None) {
        Ok(p) => Some(p),
        Err(e) => {
            eprintln!(
                "warning: the report of {} could not be written: {e}",
                dir.display()
            );
            None
        }
    }
}

fn render_status(dir: &Path, s: &StatusReport) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    if let Some(r) = &s.recovered {
        let _ = writeln!(o, "note: {r}");
    }
    let _ = writeln!(o, "session {} (strategy {})", dir.display(), s.strategy);
    let _ = writeln!(o, "phase: {}", s.phase);
    match &s.awaiting {
        Some(p) => {
            let _ = writeln!(
                o,
                "awaiting the response to {}: {}",
                p.play,
                dir.join(&p.file).display()
            );
        }
        None => {
            let stop = s
                .stop
                .as_ref()
                .map_or("none".to_string(), ToString::to_string);
            let _ = writeln!(o, "stopped: {stop}");
        }
    }
    if let Some(p) = &s.undoable {
        let _ = writeln!(
            o,
            "the response to {p} can be taken back: twr session undo {}",
            dir.display()
        );
    }
    let cuts: Vec<String> = s
        .accepted
        .iter()
        .filter_map(|a| {
            a.aligned.map(|c| {
                let lag = c
                    .fraction
                    .map(|f| format!(" {}", offline::lag_text(f)))
                    .unwrap_or_default();
                format!(
                    "{} at sample {}{lag} ({:.3} s)",
                    a.play, c.offset, c.offset_s
                )
            })
        })
        .collect();
    if !cuts.is_empty() {
        let _ = writeln!(o, "recordings cut to their drives: {}", cuts.join(", "));
    }
    if let Some(si) = &s.si {
        for c in &si.coherence {
            let _ = writeln!(
                o,
                "SI coherence {}: mean {:.3}, min {:.3} at {:.1} Hz",
                c.dof, c.mean, c.min, c.min_at_hz
            );
        }
        for w in &si.warnings {
            let _ = writeln!(o, "SI warning: {w}");
        }
    }
    if !s.history.is_empty() {
        let dofs: Vec<String> = s.history[0].errors.keys().cloned().collect();
        let mut head = format!("{:>6}  {:>8}  {:>8}", "update", "stage", "updated");
        for d in &dofs {
            let _ = write!(head, "  {:>10}", format!("{d} err %"));
        }
        let _ = write!(head, "  {:>10}", "error %");
        let _ = writeln!(o, "{head}");
        for r in &s.history {
            let mut line = format!(
                "{:>6}  {:>8}  {:>8}",
                r.number,
                r.stage,
                r.updated.join("+")
            );
            for d in &dofs {
                let _ = write!(
                    line,
                    "  {:>10}",
                    pct(r.errors.get(d).copied().unwrap_or(f64::NAN))
                );
            }
            let _ = write!(line, "  {:>10}", pct(r.error));
            let _ = writeln!(o, "{line}");
        }
        let best = s.best.map_or("none".to_string(), |b| b.to_string());
        let _ = writeln!(o, "best update: {best}");
    }
    if let Some(f) = &s.margins_of {
        let _ = writeln!(o, "drive margins ({f}):");
        for m in &s.margins {
            let lim = m.limit.map_or("none".to_string(), |l| format!("{l:.4e}"));
            let mar = m
                .margin
                .map_or("-".to_string(), |x| format!("{:.1} %", 100.0 * x));
            let _ = writeln!(
                o,
                "  {:>4} {:<12} peak {:.4e}  limit {lim}  margin {mar}",
                m.channel, m.quantity, m.peak
            );
        }
    }
    o
}

/// `twr session status DIR`.
pub fn status(a: &StatusArgs) -> Result<()> {
    let s = offline::status(&a.dir)?;
    let text = if a.json {
        let mut t = serde_json::to_string_pretty(&s)?;
        t.push('\n');
        t
    } else {
        render_status(&a.dir, &s)
    };
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .context("cannot write to stdout")
}
