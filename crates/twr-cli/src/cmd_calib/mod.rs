//! `twr calibrate span|valve-gain|lvdt|offset|pid|all`: the calibration and tuning
//! procedures of paper section 3 on a rig, through its measurement channels only (crate
//! twr-calib). (`twr study calibration` and `hydraulics`: `cmd_study`.)
//!
//! Each `calibrate` run writes into `--out DIR`: `<procedure>.json` (measurements and
//! findings), the corrected rig file `rig_corrected.toml` (every parameter, the new
//! settings applied) and, where a procedure records step responses, CSV files. The
//! input rig file is never changed.

mod figures;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use twr_calib::{all, lvdt, offset, pid, span, valve, Table, VirtualTable};
use twr_core::Signals;
use twr_report::Figure;
use twr_rig::{ControllerSettings, Overrides, RigModel, RigParams, PRESETS};

use crate::common::{check_output, check_output_folder, say, write_json};

/// Which procedure `twr calibrate` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Procedure {
    /// Valve span matching (3.2).
    Span,
    /// Valve dynamics matching: the valve-loop gain K_vl (3.3).
    ValveGain,
    /// LVDT calibration against the external reference (3.4).
    Lvdt,
    /// CG / force-centre offset removal (3.5).
    Offset,
    /// Square-wave PID tuning of the Z and pitch loops (3.6).
    Pid,
    /// All of them in the paper's order.
    All,
}

impl Procedure {
    fn file_stem(self) -> &'static str {
        match self {
            Procedure::Span => "span",
            Procedure::ValveGain => "valve_gain",
            Procedure::Lvdt => "lvdt",
            Procedure::Offset => "offset",
            Procedure::Pid => "pid",
            Procedure::All => "all",
        }
    }
}

/// Calibrate or tune a rig through its measurement channels; writes the findings and a
/// corrected rig file into --out DIR (the input rig file is never changed).
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The procedure.
    #[arg(value_enum)]
    pub procedure: Procedure,
    // Help: "Rig: a preset (B, C, ...) or a rig file (TOML)", the 2-DOF table's presets.
    #[arg(long, help = format!("Rig: a preset ({}) or a rig file (TOML)", PRESETS.join(", ")))]
    pub rig: String,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Switch the rig's measurement and hydraulic noise on.
    #[arg(long)]
    pub noise: bool,
    /// Seed of the rig's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
}

/// What `<procedure>.json` holds: the run's inputs, the controller settings before and
/// after, the summary lines printed, and the procedure's own report.
#[derive(Serialize)]
struct Findings<'a, T: Serialize> {
    procedure: &'static str,
    rig: &'a str,
    noise: bool,
    seed: u64,
    settings_before: ControllerSettings,
    settings_after: ControllerSettings,
    summary: &'a [String],
    report: T,
}

/// What a procedure found: its report (for the findings file), the summary lines and
/// the figures of the HTML page.
struct Outcome {
    report: serde_json::Value,
    summary: Vec<String>,
    figures: Vec<Figure>,
}

impl Outcome {
    fn new(report: &impl Serialize, summary: Vec<String>, figures: Vec<Figure>) -> Result<Self> {
        Ok(Self {
            report: serde_json::to_value(report)?,
            summary,
            figures,
        })
    }
}

/// The three files every `calibrate` run writes into `--out`.
struct OutputFiles {
    findings: PathBuf,
    rig: PathBuf,
    html: PathBuf,
}

/// The 2-DOF table of a preset name or rig file (the calibration procedures are the
/// 2-DOF table's).
fn load_rig(spec: &str) -> Result<RigParams> {
    match RigModel::load(spec, &Overrides::default())? {
        RigModel::Table(p) => Ok(p),
        other => bail!(
            "rig '{spec}' ({}) is not the 2-DOF table: this command works on the 2-DOF \
             table (presets {} or a `kind = \"table\"` rig file)",
            other.name(),
            PRESETS.join(", ")
        ),
    }
}

/// Writes one CSV of step responses (channels cut to the shortest); nothing when a
/// channel has no samples (the procedure recorded none).
fn write_steps(
    path: &Path,
    fs: f64,
    names: &[&str],
    data: Vec<Vec<f64>>,
    force: bool,
) -> Result<()> {
    if data.iter().any(|d| d.is_empty()) {
        return Ok(());
    }
    let n = data.iter().map(Vec::len).min().unwrap_or(0);
    let data: Vec<Vec<f64>> = data
        .into_iter()
        .map(|mut d| {
            d.truncate(n);
            d
        })
        .collect();
    check_output(path, force)?;
    let s = Signals::from_channels(fs, names, data)?;
    twr_formats::write_signals(path, &s).with_context(|| format!("cannot write {}", path.display()))
}

/// `twr calibrate ...`: every output checked before the rig is played, then the
/// procedure, then its files, then what it found.
pub fn calibrate(args: &CalibrateArgs) -> Result<()> {
    let mut params = load_rig(&args.rig)?;
    if args.noise {
        params.noise = true;
    }
    let files = prepare_out(args)?;
    let mut table = VirtualTable::new(params, args.seed)?;
    let before = table.settings();
    let outcome = run_procedure(args.procedure, &mut table, &args.out, args.force)?;
    write_json(
        &files.findings,
        &Findings {
            procedure: args.procedure.file_stem(),
            rig: &args.rig,
            noise: args.noise,
            seed: args.seed,
            settings_before: before,
            settings_after: table.settings(),
            summary: &outcome.summary,
            report: &outcome.report,
        },
    )?;
    write_corrected_rig(&table, args.procedure, &files.rig)?;
    if !outcome.figures.is_empty() {
        write_figures(args, &files.html, outcome.figures)?;
        say!("wrote {}", files.html.display());
    }
    for l in &outcome.summary {
        say!("{l}");
    }
    say!(
        "wrote {} and {}",
        files.findings.display(),
        files.rig.display()
    );
    Ok(())
}

/// Creates `--out` and refuses, before anything is played, an output that exists
/// (unless `--force`) and a corrected rig file that would replace the input rig file.
fn prepare_out(args: &CalibrateArgs) -> Result<OutputFiles> {
    check_output_folder(&args.out, "--out", "the calibration's files")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output directory {}", args.out.display()))?;
    let files = OutputFiles {
        findings: args
            .out
            .join(format!("{}.json", args.procedure.file_stem())),
        rig: args.out.join("rig_corrected.toml"),
        html: args.out.join("calibration.html"),
    };
    refuse_overwriting_input(args, &files.rig)?;
    check_output(&files.findings, args.force)?;
    check_output(&files.rig, args.force)?;
    check_output(&files.html, args.force)?;
    Ok(files)
}

/// The corrected rig is never written over the input rig file, even with `--force`.
fn refuse_overwriting_input(args: &CalibrateArgs, rig_path: &Path) -> Result<()> {
    let input = Path::new(&args.rig);
    if input.exists() {
        if let (Ok(a), Ok(b)) = (input.canonicalize(), rig_path.canonicalize()) {
            if a == b {
                bail!(
                    "--out {} would overwrite the input rig file {}; choose another directory",
                    args.out.display(),
                    args.rig
                );
            }
        }
    }
    Ok(())
}

/// Runs `procedure` on `table` (its step-response CSV files written into `out`).
fn run_procedure(
    procedure: Procedure,
    table: &mut VirtualTable,
    out: &Path,
    force: bool,
) -> Result<Outcome> {
    match procedure {
        Procedure::Span => run_span(table),
        Procedure::ValveGain => run_valve(table, out, force),
        Procedure::Lvdt => run_lvdt(table),
        Procedure::Offset => run_offset(table),
        Procedure::Pid => run_pid(table, out, force),
        Procedure::All => run_all(table, out, force),
    }
}

/// Valve span matching (3.2).
fn run_span(table: &mut VirtualTable) -> Result<Outcome> {
    let r = span::match_spans(table, &span::SpanOptions::default(), true)?;
    let line = format!(
        "span mismatch {:.3} %: spans {:?} -> {:?} V/m; after {:.3} %",
        r.before.mismatch_pct,
        r.span_before_v_per_m,
        r.span_after_v_per_m,
        r.after.as_ref().map_or(f64::NAN, |a| a.mismatch_pct)
    );
    Outcome::new(&r, vec![line], Vec::new())
}

/// Valve dynamics matching (3.3), with the square-wave check's steps as a CSV file.
fn run_valve(table: &mut VirtualTable, out: &Path, force: bool) -> Result<Outcome> {
    let r = valve::match_dynamics(table, &valve::ValveOptions::default(), true)?;
    let line =
        format!(
        "valve-loop mismatch {:.3} %: K_vl {:?} -> {:?} A/V; after {:.3} %; square-wave check {}",
        r.before.mismatch_pct,
        r.k_vl_before,
        r.k_vl_after,
        r.after.as_ref().map_or(f64::NAN, |a| a.mismatch_pct),
        if r.square_check.passes { "passed" } else { "failed" }
    );
    let figures = figures::valve(&r);
    let c = &r.square_check;
    write_steps(
        &out.join("valve_square.csv"),
        c.fs_hz,
        &["spool1_step", "spool2_step"],
        vec![c.step_response[0].clone(), c.step_response[1].clone()],
        force,
    )?;
    Outcome::new(&r, vec![line], figures)
}

/// LVDT calibration against the external reference (3.4).
fn run_lvdt(table: &mut VirtualTable) -> Result<Outcome> {
    let r = lvdt::calibrate(table, &lvdt::LvdtOptions::default(), true)?;
    Outcome::new(&r, vec![lvdt_line(&r)], figures::lvdt(&r))
}

/// CG / force-centre offset removal (3.5).
fn run_offset(table: &mut VirtualTable) -> Result<Outcome> {
    let r = offset::remove_offset(table, &offset::OffsetOptions::default(), true)?;
    Outcome::new(&r, vec![offset_line(&r)], Vec::new())
}

/// Square-wave PID tuning (3.6), with the tuned loops' steps as a CSV file.
fn run_pid(table: &mut VirtualTable, out: &Path, force: bool) -> Result<Outcome> {
    let r = pid::tune(table, &pid::PidOptions::default(), true)?;
    let mut summary = Vec::new();
    pid_lines(&r, &mut summary);
    write_pid_steps(&r, out, force)?;
    Outcome::new(&r, summary, figures::pid(&r))
}

/// Every procedure in the paper's order.
fn run_all(table: &mut VirtualTable, out: &Path, force: bool) -> Result<Outcome> {
    let r = all::calibrate_all(table, &all::AllOptions::default(), true)?;
    let mut summary = vec![
        format!(
            "span mismatch {:.3} % -> spans {:?} V/m",
            r.span.before.mismatch_pct, r.span.span_after_v_per_m
        ),
        format!(
            "valve-loop mismatch {:.3} % -> K_vl {:?} A/V",
            r.valve.before.mismatch_pct, r.valve.k_vl_after
        ),
        lvdt_line(&r.lvdt),
        offset_line(&r.offset),
    ];
    let mut figures = figures::valve(&r.valve);
    figures.extend(figures::lvdt(&r.lvdt));
    if let Some(p) = &r.pid {
        pid_lines(p, &mut summary);
        write_pid_steps(p, out, force)?;
        figures.extend(figures::pid(p));
    }
    Outcome::new(&r, summary, figures)
}

/// `rig_corrected.toml`: every parameter of the table with the new settings applied,
/// named after the procedure that corrected it.
fn write_corrected_rig(table: &VirtualTable, procedure: Procedure, path: &Path) -> Result<()> {
    let mut corrected = table.corrected_params();
    corrected.name = format!("{} (calibrated: {})", corrected.name, procedure.file_stem());
    twr_formats::atomic::write_bytes_atomic(path, corrected.to_toml_string().as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// `calibration.html`: the figures under the run's facts.
fn write_figures(args: &CalibrateArgs, path: &Path, figures: Vec<Figure>) -> Result<()> {
    let facts = vec![
        (
            "Procedure".to_string(),
            args.procedure.file_stem().to_string(),
        ),
        ("Rig".to_string(), args.rig.clone()),
        ("Noise".to_string(), args.noise.to_string()),
        ("Seed".to_string(), args.seed.to_string()),
        ("twr".to_string(), env!("CARGO_PKG_VERSION").to_string()),
    ];
    let title = format!("twr calibrate {}", args.procedure.file_stem());
    figures::write(path, &title, facts, figures)
}

fn lvdt_line(r: &lvdt::LvdtReport) -> String {
    format!(
        "LVDT calibration errors {:+.3} % / {:+.3} % (mismatch {:.3} %), noise LVDT {:.2} um, reference {:.2} um rms: gains {:?} -> {:?}, offsets -> {:?} m",
        100.0 * r.calibration_error[0],
        100.0 * r.calibration_error[1],
        r.mismatch_pct,
        1e6 * r.fits[0].lvdt_noise_rms_m,
        1e6 * r.fits[0].reference_noise_rms_m,
        r.lvdt_gain_before,
        r.lvdt_gain_after,
        r.lvdt_offset_after_m
    )
}

fn offset_line(r: &offset::OffsetReport) -> String {
    format!(
        "CG offset {:.3} mm ({:.3} % of d/2): correction {:.3} -> {:.3} mm, residual |P/Z| {:.1e}",
        1e3 * r.offset_m,
        r.offset_pct_of_half_spacing,
        1e3 * r.correction_before_m,
        1e3 * r.correction_after_m,
        r.residual_pitch_ratio
    )
}

fn pid_lines(r: &pid::PidReport, summary: &mut Vec<String>) {
    for l in [&r.z, &r.pitch] {
        summary.push(format!(
            "{:?} loop: kp {:.0} ki {:.0} ({}) -> kp {:.0} V/m, ki {:.0} V/(m s): overshoot {:.2} %, rise {:.1} ms, {} lobes",
            l.modal_loop,
            l.before.gains.kp,
            l.before.gains.ki,
            if l.before.meets_rule { "met the 5 % rule" } else { "broke the 5 % rule" },
            l.chosen.gains.kp,
            l.chosen.gains.ki,
            l.chosen.figures.overshoot_pct,
            1e3 * l.chosen.figures.rise_time_s,
            l.chosen.figures.oscillation_lobes
        ));
    }
}

fn write_pid_steps(r: &pid::PidReport, out: &Path, force: bool) -> Result<()> {
    write_steps(
        &out.join("pid_square.csv"),
        r.z.fs_hz,
        &["z_step", "pitch_step"],
        vec![r.z.step_response.clone(), r.pitch.step_response.clone()],
        force,
    )
}

#[cfg(test)]
mod tests {
    use super::load_rig;

    #[test]
    fn load_rig_takes_presets_and_files() {
        assert_eq!(load_rig("F").unwrap().name, "F");
        assert_eq!(load_rig("E'").unwrap().name, "E-prime");
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("r.toml");
        std::fs::write(&f, "preset = \"C\"\npayload_kg = 100.0\n").unwrap();
        let p = load_rig(f.to_str().unwrap()).unwrap();
        assert_eq!((p.name.as_str(), p.payload_kg), ("C", 100.0));
        std::fs::write(&f, "table_mass_kg = -5.0\n").unwrap();
        let e = format!("{:#}", load_rig(f.to_str().unwrap()).unwrap_err());
        assert!(e.contains("r.toml") && e.contains("table_mass_kg"), "{e}");
        let e = load_rig("nope").unwrap_err().to_string();
        assert!(e.contains("'nope'") && e.contains("B, C, D"), "{e}");
        let e = load_rig("cube6-F").unwrap_err().to_string();
        assert!(e.contains("cube6-F") && e.contains("2-DOF"), "{e}");
    }
}
