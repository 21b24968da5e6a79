//! `twr study paper|calibration|hydraulics|merge`: the parameter studies of crate
//! twr-study, whole or one case at a time (DESIGN.md "Beyond one machine").
//!
//! Every study command takes `--list` (its case ids, one a line), `--case ID --json
//! FILE` (one case into a case file; skipped when FILE already holds that case for
//! the same settings) and, without either, runs every case in parallel and writes the
//! study file with `--json`. `twr study merge FILES... --json OUT` writes exactly the
//! study file the whole run writes, from the case files.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use twr_engine::robust::VARIANTS;
use twr_engine::Strategy;
use twr_rig::Physics;
use twr_study::calibration::{CalibrationOutput, CalibrationSettings, CalibrationStudy};
use twr_study::cube::{CubeSettings, CubeStudy};
use twr_study::hydraulics::{HydraulicsOutput, HydraulicsSettings, HydraulicsStudy};
use twr_study::paper::{PaperOutput, PaperSettings, PaperStudy, CONDITIONS};
use twr_study::robust::{RobustOutput, RobustResult, RobustSettings, RobustStudy};
use twr_study::twr::{TwrResult, TwrSettings, TARGETS};
use twr_study::{CaseOutcome, Study, Whole};

use crate::common::{check_output, help_naming, pct, quiet, say, split_names};
use crate::progress;

use twr_study::twr::SINE;

/// Parameter studies: whole, one case at a time (for a cluster), or merged.
#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// The paper's section 5 study: conditions B..F x the four strategies x sine and road.
    Paper(PaperArgs),
    /// The paper's cases on a rig with real hydraulics (`lab` physics), each strategy
    /// plain and with twr's robust mechanisms, over seeds.
    Robust(RobustArgs),
    /// Conditions C, D, E, F before and after calibration, through the four strategies.
    Calibration(CalibrationArgs),
    /// The TWR error floor against supply pressure, oil cleanliness and temperature.
    Hydraulics(HydraulicsArgs),
    /// The paper's table 1 (SDOF and MDOF TWR) on the virtual 6-DOF CUBE.
    Cube(CubeArgs),
    /// Merge case files (from `twr study NAME --case ID --json FILE`) into the study
    /// file, byte for byte what the whole study's `--json` writes.
    Merge(MergeArgs),
}

/// Runs a `twr study` command.
pub fn run(c: StudyCommand) -> Result<()> {
    match c {
        StudyCommand::Paper(a) => paper(&a),
        StudyCommand::Robust(a) => robust(&a),
        StudyCommand::Calibration(a) => calibration(&a),
        StudyCommand::Hydraulics(a) => hydraulics(&a),
        StudyCommand::Cube(a) => cube(&a),
        StudyCommand::Merge(a) => merge(&a),
    }
}

/// Sharding options every study takes.
#[derive(Debug, Args)]
pub struct ShardArgs {
    /// Print the study's case ids (for these settings), one a line, and exit.
    #[arg(long, conflicts_with = "case")]
    pub list: bool,
    /// Run only case ID (one of --list) and write its case file to --json FILE;
    /// nothing is done when FILE already holds that case for the same settings, and a
    /// FILE holding anything else is refused (unless --force).
    #[arg(long, value_name = "ID", requires = "json")]
    pub case: Option<String>,
    /// Write the study file (or with --case, the case file) to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
}

/// TWR options every study takes (recorded in its files).
#[derive(Debug, Args)]
pub struct TwrArgs {
    /// Seed of the SI noise and of the rig's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Duration of the sine target, s (the paper's 20; shorter runs faster).
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub sine_s: f64,
    /// Duration of the road target, s (the paper's 60).
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub road_s: f64,
}

impl TwrArgs {
    fn settings(&self) -> TwrSettings {
        TwrSettings {
            seed: self.seed,
            sine_s: self.sine_s,
            road_s: self.road_s,
            ..TwrSettings::default()
        }
    }
}

/// Which of the paper's conditions and strategies a study runs (the paper, robust and
/// calibration studies share its grid).
#[derive(Debug, Args)]
pub struct GridArgs {
    // Help: "Only these conditions, comma-separated (of B, C, ...)".
    #[arg(long, value_name = "LIST",
          help = help_naming("Only these conditions, comma-separated", &CONDITIONS))]
    pub conditions: Option<String>,
    // Help: "Only these strategies, comma-separated (of nonmodal, ...)".
    #[arg(long, value_name = "LIST",
          help = help_naming("Only these strategies, comma-separated", &Strategy::ALL.map(Strategy::name)))]
    pub strategies: Option<String>,
}

impl GridArgs {
    /// `--conditions`, or `all` when not given (the study checks the names).
    fn conditions(&self, all: Vec<String>) -> Vec<String> {
        list_or(&self.conditions, all)
    }

    /// `--strategies`, or all four.
    fn strategies(&self) -> Result<Vec<Strategy>> {
        match &self.strategies {
            None => Ok(Strategy::ALL.to_vec()),
            Some(s) => split_names(s)
                .iter()
                .map(|n| {
                    n.parse::<Strategy>()
                        .with_context(|| "--strategies".to_string())
                })
                .collect(),
        }
    }
}

/// The settings `$settings { ... }` of a study on the paper's grid: the fields given,
/// then what the shared options choose (`TwrArgs`, `--target`, [`GridArgs`]) out of
/// the study's defaults `$d`, then the rest of `$d`. The paper, robust and calibration
/// studies' settings share these fields by name but no type, so a macro fills them in
/// one place. The fields given are evaluated first.
macro_rules! on_paper_grid {
    ($args:expr, $d:ident, $settings:ident { $($field:ident: $value:expr),* $(,)? }) => {{
        // The paper study's own settings are all fields of the grid.
        #[allow(clippy::needless_update)]
        let settings = $settings {
            $($field: $value,)*
            twr: $args.twr.settings(),
            targets: targets(&$args.target, $d.targets)?,
            conditions: $args.grid.conditions($d.conditions),
            strategies: $args.grid.strategies()?,
            ..$d
        };
        settings
    }};
}

/// `--target T`: only that target, checked.
fn targets(target: &Option<String>, all: Vec<String>) -> Result<Vec<String>> {
    match target {
        None => Ok(all),
        Some(t) if TARGETS.contains(&t.as_str()) => Ok(vec![t.clone()]),
        Some(t) => bail!("--target '{t}': allowed are {}", TARGETS.join(", ")),
    }
}

/// A comma-separated list option, or `all` when not given.
fn list_or(opt: &Option<String>, all: Vec<String>) -> Vec<String> {
    opt.as_ref().map_or(all, |s| split_names(s))
}

/// Lists, runs one case, or runs the whole study (then `show` prints its tables and
/// `after` writes anything beyond the study file).
fn drive<S: Study>(
    study: S,
    shard: &ShardArgs,
    show: impl FnOnce(&S, &Whole<S::Output>),
    after: impl FnOnce(&Whole<S::Output>) -> Result<()>,
) -> Result<()> {
    if shard.list {
        print!("{}", twr_study::list_cases(&study));
        return Ok(());
    }
    if let Some(id) = &shard.case {
        let path = shard
            .json
            .as_deref()
            .expect("clap requires --json with --case");
        match twr_study::run_case_file(&study, id, path, shard.force)? {
            CaseOutcome::Ran => say!("case {id} written to {}", path.display()),
            CaseOutcome::Skipped => say!(
                "case {id}: {} already holds its result for these settings; nothing to do",
                path.display()
            ),
        }
        return Ok(());
    }
    if let Some(p) = &shard.json {
        check_output(p, shard.force)?;
    }
    let n = study.case_ids().len();
    let t0 = Instant::now();
    let pb = progress::bar(n as u64, S::NAME);
    let whole = twr_study::run_whole(&study, &|id| {
        tracing::info!(study = S::NAME, case = %id, "case done");
        pb.set_message(id.to_string());
        pb.inc(1);
    })?;
    pb.finish_and_clear();
    if !quiet() {
        show(&study, &whole);
    }
    say!(
        "{n} cases in {:.1} s (study {})",
        t0.elapsed().as_secs_f64(),
        S::NAME
    );
    if let Some(p) = &shard.json {
        write_text(p, &whole.json)?;
        say!("results written to {}", p.display());
    }
    after(&whole)
}

/// Writes `text` to `path` atomically.
fn write_text(path: &Path, text: &str) -> Result<()> {
    twr_formats::atomic::write_bytes_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Arguments of `twr study paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub twr: TwrArgs,
    /// Switch the rig's sensor and hydraulic noise on (the presets have it off).
    #[arg(long)]
    pub noise: bool,
    /// Physics of the table: `linear` (the paper's) or `lab` (orifice flow, rated-flow
    /// saturation, noise, 450 kg payload; MODEL.md "Realistic hydraulics").
    #[arg(long, value_name = "linear|lab", default_value_t = Physics::Linear)]
    pub physics: Physics,
    /// Only this target (`sine` or `road`).
    #[arg(long)]
    pub target: Option<String>,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Write an HTML report with the paper-style bar charts to this file.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["list", "case"])]
    pub report: Option<PathBuf>,
}

/// Arguments of `twr study robust`.
#[derive(Debug, Args)]
pub struct RobustArgs {
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub twr: TwrArgs,
    /// Physics of the table (default `lab`).
    #[arg(long, value_name = "linear|lab", default_value_t = Physics::Lab)]
    pub physics: Physics,
    /// Switch the noise on on top of the physics (`lab` has it on anyway).
    #[arg(long)]
    pub noise: bool,
    /// Only this target (`sine` or `road`).
    #[arg(long)]
    pub target: Option<String>,
    #[command(flatten)]
    pub grid: GridArgs,
    // Help: "Only these variants, comma-separated (of plain, si, ...)".
    #[arg(long, value_name = "LIST",
          help = help_naming("Only these variants, comma-separated", &VARIANTS))]
    pub variants: Option<String>,
    /// Seeds of the SI and rig noise, comma-separated (default 1,2,3).
    #[arg(long, value_name = "LIST")]
    pub seeds: Option<String>,
}

/// `twr study paper`.
fn paper(args: &PaperArgs) -> Result<()> {
    let d = PaperSettings::default();
    let settings = on_paper_grid!(
        args,
        d,
        PaperSettings {
            physics: args.physics,
            noise: args.noise,
        }
    );
    let study = PaperStudy::new(settings)?;
    if let Some(p) = &args.report {
        check_output(p, args.shard.force)?;
    }
    drive(study, &args.shard, print_paper, |w| {
        if let Some(path) = &args.report {
            let value: serde_json::Value = serde_json::from_str(&w.json)?;
            twr_report::write_study_report(&value, path)
                .with_context(|| format!("writing the study report {}", path.display()))?;
            say!("report written to {}", path.display());
        }
        Ok(())
    })
}

/// The paper study's tables, one pair per target.
fn print_paper(study: &PaperStudy, w: &Whole<PaperOutput>) {
    let s = study.settings();
    for t in &s.targets {
        let title = if t == SINE {
            "Sine target, 5 Hz, 1 mm (paper figure 12): after the last update"
        } else {
            "Road target, 1-50 Hz, 1.6 mm rms (paper figure 14): after the last update"
        };
        print_paper_table(&w.output, s, t, title);
    }
    say!(
        "1 SI + {} updates (two-stage: 13, 8 Z + 5 P); errors as TWR observes (E: true positions, others: sensed); physics {}, rig noise {}",
        s.twr.updates,
        s.physics,
        if s.noise || s.physics == Physics::Lab { "on" } else { "off" }
    );
}

/// `twr study robust`.
fn robust(args: &RobustArgs) -> Result<()> {
    let d = RobustSettings::default();
    let seeds = match &args.seeds {
        None => d.seeds,
        Some(s) => split_names(s)
            .iter()
            .map(|x| {
                x.parse::<u64>()
                    .with_context(|| format!("--seeds: '{x}' is not a seed"))
            })
            .collect::<Result<_>>()?,
    };
    let settings = on_paper_grid!(
        args,
        d,
        RobustSettings {
            physics: args.physics,
            noise: args.noise,
            variants: list_or(&args.variants, d.variants),
            seeds: seeds,
        }
    );
    let study = RobustStudy::new(settings)?;
    drive(study, &args.shard, print_robust, |_| Ok(()))
}

/// The robust study's table: per target, condition, strategy and variant, the worst
/// case over the seeds (best update's Z and P errors, and how many seeds diverged).
fn print_robust(study: &RobustStudy, w: &Whole<RobustOutput>) {
    let s = study.settings();
    say!(
        "{:<6} {:<8} {:<10} {:<8} {:>12} {:>12} {:>12} {:>12} {:>9}",
        "target",
        "cond",
        "strategy",
        "variant",
        "Z best max%",
        "P best max%",
        "Z last max%",
        "P last max%",
        "diverged"
    );
    for t in &s.targets {
        for c in &s.conditions {
            for k in &s.strategies {
                for v in &s.variants {
                    let rows = w.output.cases_of(t, c, *k, v);
                    let max = |f: &dyn Fn(&RobustResult) -> f64| {
                        rows.iter().map(|r| f(r)).fold(f64::NAN, f64::max)
                    };
                    say!(
                        "{:<6} {:<8} {:<10} {:<8} {:>12} {:>12} {:>12} {:>12} {:>6}/{}",
                        t,
                        c,
                        k.name(),
                        v,
                        pct(max(&|r| r.z_error_best)),
                        pct(max(&|r| r.p_error_best)),
                        pct(max(&|r| r.case.z_error)),
                        pct(max(&|r| r.case.p_error)),
                        rows.iter().filter(|r| r.case.diverged).count(),
                        rows.len()
                    );
                }
            }
        }
    }
    say!(
        "errors: relative rms as TWR observes (P by the Z target rms), worst over seeds {:?}; physics {}",
        s.seeds, s.physics
    );
}

/// One error of a paper-study case (a fraction), as a table shows it.
type CaseError = fn(&TwrResult) -> f64;

/// The two tables of one target (Z and P error in %, conditions x strategies).
fn print_paper_table(r: &PaperOutput, s: &PaperSettings, target: &str, title: &str) {
    say!("{title}");
    let head: Vec<String> = s
        .strategies
        .iter()
        .map(|k| format!("{:>10}", k.name()))
        .collect();
    let tables: [(&str, CaseError); 2] = [
        ("Z relative rms error, %", |k| k.z_error),
        ("Pitch relative rms error (by the Z target rms), %", |k| {
            k.p_error
        }),
    ];
    for (label, error) in tables {
        say!("  {label}");
        say!("  {:>9} {}", "condition", head.join(" "));
        for c in &s.conditions {
            let cells: Vec<String> = s
                .strategies
                .iter()
                .map(|&k| match r.get(target, c, k) {
                    Some(k) => format!(
                        "{:>10}",
                        format!("{}{}", pct(error(k)), if k.diverged { "*" } else { "" })
                    ),
                    None => format!("{:>10}", "-"),
                })
                .collect();
            say!("  {c:>9} {}", cells.join(" "));
        }
    }
    say!(
        "  (* divergence detected: a controlled DOF's error rose over 3 consecutive updates of it)"
    );
}

/// Arguments of `twr study calibration`: the paper's dual approach measured,
/// conditions C, D, E, F through the four TWR strategies, before and after the
/// calibration procedures.
#[derive(Debug, Args)]
pub struct CalibrationArgs {
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub twr: TwrArgs,
    /// Only this target (sine or road).
    #[arg(long)]
    pub target: Option<String>,
    #[command(flatten)]
    pub grid: GridArgs,
    /// Skip the PID tuning (3.6).
    #[arg(long)]
    pub no_pid: bool,
}

/// `twr study calibration`.
fn calibration(args: &CalibrationArgs) -> Result<()> {
    let d = CalibrationSettings::default();
    let settings = on_paper_grid!(
        args,
        d,
        CalibrationSettings {
            tune_pid: !args.no_pid,
            calibration_seed: args.twr.seed,
        }
    );
    drive(
        CalibrationStudy::new(settings)?,
        &args.shard,
        |_, w| print_calibration(&w.output),
        |_| Ok(()),
    )
}

fn print_calibration(r: &CalibrationOutput) {
    say!(
        "{:<6} {:<7} {:<10} {:>9} {:>9} {:>9} {:>9}",
        "target",
        "cond",
        "strategy",
        "Z before",
        "Z after",
        "P before",
        "P after"
    );
    for c in &r.cases {
        say!(
            "{:<6} {:<7} {:<10} {:>8.2}% {:>8.2}% {:>8.2}% {:>8.2}%",
            c.target,
            c.condition,
            c.strategy,
            100.0 * c.before.z_error,
            100.0 * c.after.z_error,
            100.0 * c.before.p_error,
            100.0 * c.after.p_error
        );
    }
    for c in &r.corrections {
        say!(
            "{}: measured span {:.2} %, valve loop {:.2} %, LVDT {:.2} %, offset {:.2} % of d/2",
            c.condition,
            c.span_mismatch_pct,
            c.valve_mismatch_pct,
            c.lvdt_mismatch_pct,
            c.offset_pct_of_half_spacing
        );
    }
    say!("errors: relative rms after the last update, as TWR observes (E: true positions; P relative to the Z target's rms)");
}

/// Arguments of `twr study hydraulics`: the TWR error floor against the hydraulic
/// environment (paper 3.1): supply pressure, oil temperature (and its run-to-run
/// variation) and oil cleanliness.
#[derive(Debug, Args)]
pub struct HydraulicsArgs {
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub twr: TwrArgs,
    /// Target (sine or road).
    #[arg(long, default_value = SINE)]
    pub target: String,
}

/// `twr study hydraulics`.
fn hydraulics(args: &HydraulicsArgs) -> Result<()> {
    let targets = targets(&Some(args.target.clone()), Vec::new())?;
    let settings = HydraulicsSettings {
        twr: args.twr.settings(),
        target: targets[0].clone(),
        strategy: Strategy::Modal,
        rig_seed: args.twr.seed,
        ..HydraulicsSettings::default()
    };
    drive(
        HydraulicsStudy::new(settings)?,
        &args.shard,
        |s, w| print_hydraulics(s.settings(), &w.output),
        |_| Ok(()),
    )
}

fn print_hydraulics(s: &HydraulicsSettings, r: &HydraulicsOutput) {
    say!(
        "{:>8} {:>6} {:>5} {:>10} {:>7} {:>9} {:>9} {:>9} {:>9}",
        "P_s MPa",
        "T degC",
        "+/-",
        "oil",
        "noise x",
        "noise um",
        "non-rep",
        "Z error",
        "P error"
    );
    for h in &r.cases {
        say!(
            "{:>8.1} {:>6.0} {:>5.0} {:>10} {:>7.2} {:>9.2} {:>8.2}% {:>8.2}% {:>8.2}%",
            h.setting.supply_pressure_pa / 1e6,
            h.setting.oil_temperature_c,
            h.setting.oil_temperature_band_c,
            h.setting.oil_cleanliness,
            h.noise_factor,
            1e6 * h.position_noise_rms_m,
            100.0 * h.non_repeatability,
            100.0 * h.twr.z_error,
            100.0 * h.twr.p_error
        );
    }
    say!(
        "TWR ({} strategy) on preset B with noise: the error floor follows the run-to-run non-repeatability, which no iteration removes",
        s.strategy
    );
}

/// Arguments of `twr study cube`: the paper's table 1 rows (SDOF: Z, 450 kg, 0.6 g
/// rms; MDOF: the quarter car's spindle x, y, z accelerations, 3 g peak, by remote
/// parameter control; `mdof-table`: the same car, TWR on the table's X, Y, Z; 5-150 Hz)
/// with the strategies translations, modal and staged.
#[derive(Debug, Args)]
pub struct CubeArgs {
    #[command(flatten)]
    pub shard: ShardArgs,
    /// Seed of the SI noise, the targets and the rig's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Duration of each target, s.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub target_s: f64,
    /// Switch the rig's sensor and hydraulic noise on.
    #[arg(long)]
    pub noise: bool,
    /// Write an HTML table of the results to this file.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["list", "case"])]
    pub report: Option<PathBuf>,
}

/// `twr study cube`.
fn cube(args: &CubeArgs) -> Result<()> {
    let settings = CubeSettings {
        seed: args.seed,
        target_s: args.target_s,
        noise: args.noise,
        ..CubeSettings::default()
    };
    if let Some(p) = &args.report {
        check_output(p, args.shard.force)?;
    }
    drive(
        CubeStudy::new(settings)?,
        &args.shard,
        |_, w| print!("{}", twr_study::cube::table(&w.output)),
        |w| {
            if let Some(path) = &args.report {
                write_text(path, &twr_study::cube::report_html(&w.output))?;
                say!("report written to {}", path.display());
            }
            Ok(())
        },
    )
}

/// Arguments of `twr study merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Case files, or folders of `*.json` case files (keep OUT outside them).
    #[arg(required = true, value_name = "FILES")]
    pub files: Vec<PathBuf>,
    /// The study file to write: exactly what the whole study's --json writes.
    #[arg(long, value_name = "OUT")]
    pub json: PathBuf,
    /// Overwrite OUT if it exists.
    #[arg(long)]
    pub force: bool,
}

/// `twr study merge FILES... --json OUT`.
fn merge(args: &MergeArgs) -> Result<()> {
    check_output(&args.json, args.force)?;
    let m = twr_study::merge_files(&args.files)?;
    write_text(&args.json, &m.json)?;
    say!(
        "{} cases of study {} merged into {}",
        m.cases,
        m.study,
        args.json.display()
    );
    Ok(())
}
