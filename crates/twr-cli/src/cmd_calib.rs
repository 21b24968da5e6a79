//! `twr calibrate span|valve-gain|lvdt|offset|pid|all`: the calibration and tuning
//! procedures of paper section 3 on a rig, through its measurement channels only (crate
//! twr-calib). (`twr study calibration` and `hydraulics`: `cmd_study`.)
//!
//! Each `calibrate` run writes into `--out DIR`: `<procedure>.json` (measurements and
//! findings), the corrected rig file `rig_corrected.toml` (every parameter, the new
//! settings applied) and, where a procedure records step responses, CSV files. The
//! input rig file is never changed.

use crate::cmd_rig::load_rig;
use crate::common::{check_output, write_json};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use twr_calib::{all, lvdt, offset, pid, span, valve, Table, VirtualTable};
use twr_core::Signals;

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
    /// Rig: a preset (B, C, D, E, E-prime, F) or a rig file (TOML).
    #[arg(long)]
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

#[derive(Serialize)]
struct Findings<T: Serialize> {
    procedure: &'static str,
    rig: String,
    noise: bool,
    seed: u64,
    settings_before: twr_rig::ControllerSettings,
    settings_after: twr_rig::ControllerSettings,
    summary: Vec<String>,
    report: T,
}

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

/// `twr calibrate ...`.
pub fn calibrate(args: &CalibrateArgs) -> Result<()> {
    let mut params = load_rig(&args.rig)?;
    if args.noise {
        params.noise = true;
    }
    crate::common::check_output_folder(&args.out, "--out", "the calibration's files")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output directory {}", args.out.display()))?;
    let json_path = args
        .out
        .join(format!("{}.json", args.procedure.file_stem()));
    let rig_path = args.out.join("rig_corrected.toml");
    // never write the corrected rig over the input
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
    let html_path = args.out.join("calibration.html");
    check_output(&json_path, args.force)?;
    check_output(&rig_path, args.force)?;
    check_output(&html_path, args.force)?;
    let mut table = VirtualTable::new(params, args.seed)?;
    let before = table.settings();
    let mut summary = Vec::new();
    let mut figures = Vec::new();
    let out = &args.out;
    let report: serde_json::Value = match args.procedure {
        Procedure::Span => {
            let r = span::match_spans(&mut table, &span::SpanOptions::default(), true)?;
            summary.push(format!(
                "span mismatch {:.3} %: spans {:?} -> {:?} V/m; after {:.3} %",
                r.before.mismatch_pct,
                r.span_before_v_per_m,
                r.span_after_v_per_m,
                r.after.as_ref().map_or(f64::NAN, |a| a.mismatch_pct)
            ));
            serde_json::to_value(&r)?
        }
        Procedure::ValveGain => {
            let r = valve::match_dynamics(&mut table, &valve::ValveOptions::default(), true)?;
            summary.push(format!(
                "valve-loop mismatch {:.3} %: K_vl {:?} -> {:?} A/V; after {:.3} %; square-wave check {}",
                r.before.mismatch_pct,
                r.k_vl_before,
                r.k_vl_after,
                r.after.as_ref().map_or(f64::NAN, |a| a.mismatch_pct),
                if r.square_check.passes { "passed" } else { "failed" }
            ));
            figures.extend(crate::calib_figures::valve(&r));
            let c = &r.square_check;
            write_steps(
                &out.join("valve_square.csv"),
                c.fs_hz,
                &["spool1_step", "spool2_step"],
                vec![c.step_response[0].clone(), c.step_response[1].clone()],
                args.force,
            )?;
            serde_json::to_value(&r)?
        }
        Procedure::Lvdt => {
            let r = lvdt::calibrate(&mut table, &lvdt::LvdtOptions::default(), true)?;
            summary.push(lvdt_line(&r));
            figures.extend(crate::calib_figures::lvdt(&r));
            serde_json::to_value(&r)?
        }
        Procedure::Offset => {
            let r = offset::remove_offset(&mut table, &offset::OffsetOptions::default(), true)?;
            summary.push(offset_line(&r));
            serde_json::to_value(&r)?
        }
        Procedure::Pid => {
            let r = pid::tune(&mut table, &pid::PidOptions::default(), true)?;
            pid_lines(&r, &mut summary);
            write_pid_steps(&r, out, args.force)?;
            figures.extend(crate::calib_figures::pid(&r));
            serde_json::to_value(&r)?
        }
        Procedure::All => {
            let r = all::calibrate_all(&mut table, &all::AllOptions::default(), true)?;
            summary.push(format!(
                "span mismatch {:.3} % -> spans {:?} V/m",
                r.span.before.mismatch_pct, r.span.span_after_v_per_m
            ));
            summary.push(format!(
                "valve-loop mismatch {:.3} % -> K_vl {:?} A/V",
                r.valve.before.mismatch_pct, r.valve.k_vl_after
            ));
            summary.push(lvdt_line(&r.lvdt));
            summary.push(offset_line(&r.offset));
            figures.extend(crate::calib_figures::valve(&r.valve));
            figures.extend(crate::calib_figures::lvdt(&r.lvdt));
            if let Some(p) = &r.pid {
                pid_lines(p, &mut summary);
                write_pid_steps(p, out, args.force)?;
                figures.extend(crate::calib_figures::pid(p));
            }
            serde_json::to_value(&r)?
        }
    };
    let findings = Findings {
        procedure: args.procedure.file_stem(),
        rig: args.rig.clone(),
        noise: args.noise,
        seed: args.seed,
        settings_before: before,
        settings_after: table.settings(),
        summary: summary.clone(),
        report,
    };
    write_json(&json_path, &findings)?;
    let mut corrected = table.corrected_params();
    corrected.name = format!(
        "{} (calibrated: {})",
        corrected.name,
        args.procedure.file_stem()
    );
    twr_formats::atomic::write_bytes_atomic(&rig_path, corrected.to_toml_string().as_bytes())
        .with_context(|| format!("cannot write {}", rig_path.display()))?;
    if !figures.is_empty() {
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
        crate::calib_figures::write(&html_path, &title, facts, figures)?;
        crate::say!("wrote {}", html_path.display());
    }
    for l in &summary {
        crate::say!("{l}");
    }
    crate::say!("wrote {} and {}", json_path.display(), rig_path.display());
    Ok(())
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
