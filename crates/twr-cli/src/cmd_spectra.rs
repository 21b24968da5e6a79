//! `twr frf`, `twr psd`: the spectral analysis commands on time-history files.

use crate::common::{check_output, read_file as read, select as pick, write_json, WelchArgs};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::PathBuf;
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::spectra::psd_matrix;

/// Estimate the FRF matrix and coherences from a drive and its response.
#[derive(Debug, clap::Args)]
pub struct FrfArgs {
    /// Drive (input) time history (.csv, .rsp, .drv, .tim).
    #[arg(long)]
    pub drive: PathBuf,
    /// Response (output) time history, same rate and length as the drive.
    #[arg(long)]
    pub response: PathBuf,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Drive channels to use, comma-separated (default: all).
    #[arg(long)]
    pub inputs: Option<String>,
    /// Response channels to use, comma-separated (default: all).
    #[arg(long)]
    pub outputs: Option<String>,
    /// Estimator: h1 (noise on the outputs), h2 (noise on the inputs), hv.
    #[arg(long, default_value = "h1")]
    pub estimator: String,
    #[command(flatten)]
    pub welch: WelchArgs,
    /// Output JSON file.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// The JSON of `twr frf`: `h_re`/`h_im` are indexed [output][input][frequency].
#[derive(Serialize)]
struct FrfJson<'a> {
    freq_hz: &'a [f64],
    inputs: &'a [String],
    outputs: &'a [String],
    estimator: String,
    window: String,
    block: usize,
    overlap: f64,
    averages: usize,
    h_re: Vec<Vec<Vec<f64>>>,
    h_im: Vec<Vec<Vec<f64>>>,
    /// Multiple coherence, [output][frequency].
    coherence: &'a [Vec<f64>],
    /// Condition number of the input cross-spectral matrix per line (null if singular).
    condition_number: Vec<Option<f64>>,
}

pub fn frf(args: &FrfArgs) -> Result<()> {
    check_output(&args.out, args.force)?;
    let cfg = args.welch.config()?;
    let est: Estimator = args
        .estimator
        .parse()
        .map_err(|e| anyhow::anyhow!("--estimator: {e}"))?;
    let drive = pick(read(&args.drive, args.fs)?, &args.inputs, "inputs")?;
    let response = pick(read(&args.response, args.fs)?, &args.outputs, "outputs")?;
    let frf = estimate_frf(&drive, &response, &cfg, est).with_context(|| {
        format!(
            "FRF of {} to {}",
            args.response.display(),
            args.drive.display()
        )
    })?;
    let per = |part: fn(&num_complex::Complex64) -> f64| -> Vec<Vec<Vec<f64>>> {
        (0..frf.n_out())
            .map(|o| {
                (0..frf.n_in())
                    .map(|i| frf.h_of(o, i).iter().map(part).collect())
                    .collect()
            })
            .collect()
    };
    let json = FrfJson {
        freq_hz: &frf.freq,
        inputs: &frf.inputs,
        outputs: &frf.outputs,
        estimator: est.to_string(),
        window: cfg.window.name(),
        block: cfg.block,
        overlap: cfg.overlap,
        averages: frf.averages,
        h_re: per(|c| c.re),
        h_im: per(|c| c.im),
        coherence: &frf.coherence,
        condition_number: frf
            .condition
            .iter()
            .map(|c| c.is_finite().then_some(*c))
            .collect(),
    };
    write_json(&args.out, &json)?;
    let worst = frf.condition.iter().cloned().fold(0.0, f64::max);
    println!(
        "FRF {} outputs x {} inputs, {} lines of {:.4} Hz, {} averages; worst input condition number {:.3e}",
        frf.n_out(),
        frf.n_in(),
        frf.n_lines(),
        frf.freq.get(1).copied().unwrap_or(0.0),
        frf.averages,
        worst
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Power (or amplitude) spectral densities of every channel of a file.
#[derive(Debug, clap::Args)]
pub struct PsdArgs {
    /// Time history (.csv, .rsp, .drv, .tim).
    pub file: PathBuf,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    #[command(flatten)]
    pub welch: WelchArgs,
    /// Write amplitude spectral density (sqrt of the PSD, unit/sqrt(Hz)) instead of PSD.
    #[arg(long)]
    pub asd: bool,
    /// Output JSON file (freq_hz, channels, units, and psd or asd [channel][frequency]).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

#[derive(Serialize)]
struct PsdJson<'a> {
    freq_hz: &'a [f64],
    channels: &'a [String],
    units: Vec<String>,
    kind: &'static str,
    window: String,
    block: usize,
    overlap: f64,
    values: Vec<Vec<f64>>,
}

pub fn psd(args: &PsdArgs) -> Result<()> {
    if let Some(out) = &args.out {
        check_output(out, args.force)?;
    }
    let cfg = args.welch.config()?;
    let s = read(&args.file, args.fs)?;
    let chans: Vec<&[f64]> = s.data().iter().map(Vec::as_slice).collect();
    let (freq, psds) = psd_matrix(&chans, s.fs(), &cfg)
        .with_context(|| format!("PSD of {}", args.file.display()))?;
    let df = s.fs() / cfg.block as f64;
    println!(
        "{:<16} {:>14} {:>14} {:>12}",
        "channel", "rms", "rms from PSD", "peak at Hz"
    );
    for (c, p) in psds.iter().enumerate() {
        let ms: f64 = p.iter().sum::<f64>() * df;
        let peak = p
            .iter()
            .enumerate()
            .fold((0, 0.0), |m, (k, v)| if *v > m.1 { (k, *v) } else { m });
        println!(
            "{:<16} {:>14.6e} {:>14.6e} {:>12.3}",
            s.names()[c],
            twr_core::rms(s.channel(c)),
            ms.sqrt(),
            freq[peak.0]
        );
    }
    if let Some(out) = &args.out {
        let (kind, values, suffix) = if args.asd {
            (
                "asd",
                psds.iter()
                    .map(|p| p.iter().map(|v| v.sqrt()).collect())
                    .collect(),
                "/sqrt(Hz)",
            )
        } else {
            ("psd", psds, "^2/Hz")
        };
        let units = s
            .units()
            .iter()
            .map(|u| {
                if u.is_empty() {
                    format!("1{suffix}")
                } else {
                    format!("{u}{suffix}")
                }
            })
            .collect();
        write_json(
            out,
            &PsdJson {
                freq_hz: &freq,
                channels: s.names(),
                units,
                kind,
                window: cfg.window.name(),
                block: cfg.block,
                overlap: cfg.overlap,
                values,
            },
        )?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
