//! `twr`: Time Waveform Replication for multi-axis servo-hydraulic test rigs.

mod cmd_calib;
mod cmd_durability;
mod cmd_files;
mod cmd_metrics;
mod cmd_report;
mod cmd_rig;
mod cmd_session;
mod cmd_spectra;
mod cmd_study;
mod cmd_twr;
mod common;
mod interrupt;
mod progress;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The most worker threads `--threads` takes: far above any core count twr's
/// computations scale to, and far below the tens of thousands of OS threads that
/// exhaust a machine's memory before a single one works.
const MAX_THREADS: i64 = 1024;

/// Exit code of an input refused on purpose with nothing changed (DESIGN.md).
const EXIT_REFUSED: u8 = 3;

/// Time Waveform Replication (drive-file iteration) for servo-hydraulic test rigs.
///
/// Identify a rig from noise runs, compute drives that make it reproduce a target,
/// iterate, and measure how well it matches. Time histories are CSV (header of
/// names, optionally `name [unit]`, optional first column `time`), MTS RPC III
/// (.rsp, .drv, .tim) or universal files (.uff, .unv: dataset 58 time responses).
/// Units are converted to SI on reading (mm -> m, deg -> rad, ...).
#[derive(Debug, Parser)]
#[command(name = "twr", version, propagate_version = true)]
struct Cli {
    /// Print only errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Worker threads for the parallel computations (default: all cores; 1 to 1024).
    /// Results are bit-identical for any number.
    #[arg(long, global = true, value_name = "N",
          value_parser = clap::value_parser!(u16).range(1..=MAX_THREADS))]
    threads: Option<u16>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job on built-in defaults: 2-stage TWR on the virtual rig (preset F)
    /// with a synthetic road target; prints the error per update.
    Demo(cmd_twr::DemoArgs),
    /// A TWR session (identification and iteration) as configured in a TOML file.
    Run(cmd_twr::RunArgs),
    /// Calibration and tuning procedures of paper section 3 (span, valve-gain, lvdt,
    /// offset, pid, all), measured through the rig's channels; writes findings and a
    /// corrected rig file.
    Calibrate(cmd_calib::CalibrateArgs),
    /// Offline iteration through files: a real rig whose controller plays the drive
    /// files twr writes (init, then next with each measured response; status; undo).
    #[command(subcommand)]
    Session(cmd_session::SessionCommand),
    /// Parameter studies.
    #[command(subcommand)]
    Study(cmd_study::StudyCommand),
    /// Play a drive file on the virtual rig and write the response.
    Simulate(cmd_rig::SimulateArgs),
    /// The virtual rig: parameters, modes, stability.
    #[command(subcommand)]
    Rig(RigCommand),
    /// Write the self-contained HTML report (and PNG figures) of a session folder.
    Report(cmd_report::ReportArgs),
    /// Convert a time history between CSV and RPC III (by extension).
    Convert(cmd_files::ConvertArgs),
    /// Channels, units, sample rate, duration and statistics of a time-history file.
    Info(cmd_files::InfoArgs),
    /// FRF matrix (H1, H2, Hv) and coherences of a response to a drive, as JSON.
    Frf(cmd_spectra::FrfArgs),
    /// Power or amplitude spectral densities of every channel of a file.
    Psd(cmd_spectra::PsdArgs),
    /// Error metrics of a response against a target, per channel.
    Metrics(cmd_metrics::MetricsArgs),
    /// Rainflow cycles (ASTM E1049-85) and pseudo-damage of every channel of a file.
    Rainflow(cmd_durability::RainflowArgs),
}

#[derive(Debug, Subcommand)]
enum RigCommand {
    /// Parameters, derived quantities, oil-column modes, closed-loop poles, stability.
    Info(cmd_rig::RigInfoArgs),
}

fn init_logging(quiet: bool, verbose: u8) {
    let default = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Restores the default action of SIGPIPE, which the Rust runtime ignores: a reader
/// that closes the pipe early (`twr study cube --list | head -1`) then ends twr as it
/// ends any Unix filter, instead of the next print panicking on the broken pipe. Files
/// are never left half-written by it: every output is written to a temporary file and
/// renamed.
fn default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called once at the start of main, before any thread exists; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    default_sigpipe();
    let cli = Cli::parse();
    init_logging(cli.quiet, cli.verbose);
    common::set_quiet(cli.quiet);
    // The one global pool, built once; 0 asks rayon for its default (all cores).
    let threads = cli.threads.map_or(0, usize::from);
    if let Err(e) = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
    {
        eprintln!("error: cannot start the worker threads: {e}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Command::Demo(a) => cmd_twr::demo(a),
        Command::Run(a) => cmd_twr::run(a),
        Command::Session(c) => cmd_session::run(c, cli.quiet),
        Command::Calibrate(a) => cmd_calib::calibrate(&a),
        Command::Study(c) => cmd_study::run(c),
        Command::Simulate(a) => cmd_rig::simulate(&a),
        Command::Rig(RigCommand::Info(a)) => cmd_rig::rig_info(&a),
        Command::Report(a) => cmd_report::report(&a),
        Command::Convert(a) => cmd_files::convert(&a),
        Command::Info(a) => cmd_files::info(&a),
        Command::Frf(a) => cmd_spectra::frf(&a),
        Command::Psd(a) => cmd_spectra::psd(&a),
        Command::Metrics(a) => cmd_metrics::metrics(&a),
        Command::Rainflow(a) => cmd_durability::rainflow_cmd(&a),
    };
    match result {
        Ok(()) if interrupt::stopped_early() => ExitCode::from(interrupt::EXIT_INTERRUPTED),
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One sentence: the context chain joined, most general first.
            eprintln!("error: {}", message(&e));
            exit_code(&e)
        }
    }
}

/// The error as one sentence: the context chain joined, most general first. The
/// libraries' errors tell their source in their own message (Python and the console
/// show one message too), so a source whose words are already said is not said again.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for c in e.chain() {
        let s = c.to_string();
        if out.contains(&s) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&s);
    }
    out
}

/// Exit code of a failed command (DESIGN.md): 3 for an input refused on purpose with
/// nothing changed (a response that does not answer its drive, a session folder that
/// another command holds, a folder that already holds a session), 1 for every other
/// error. Clap's usage errors exit with 2 by themselves.
fn exit_code(e: &anyhow::Error) -> ExitCode {
    // By type: a session's refusal (twr_session::Refusal) or the engine's (a drive over
    // its limits), wherever it is in the chain.
    let refused = e.chain().any(|c| {
        c.downcast_ref::<twr_session::SessionError>()
            .is_some_and(twr_session::SessionError::is_refusal)
            || c.downcast_ref::<twr_engine::EngineError>()
                .is_some_and(twr_engine::EngineError::is_refusal)
    });
    if refused {
        ExitCode::from(EXIT_REFUSED)
    } else {
        ExitCode::FAILURE
    }
}
