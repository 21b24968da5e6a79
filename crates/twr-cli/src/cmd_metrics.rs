//! `twr metrics`: error metrics of a response against its target, per channel.

use crate::common::{check_output, parse_band, read_file as read, write_json};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use twr_core::metrics::{compare, MetricOptions};

/// Error metrics of a response against its target, per channel.
#[derive(Debug, clap::Args)]
pub struct MetricsArgs {
    /// Target time history.
    #[arg(long)]
    pub target: PathBuf,
    /// Response time history (channels matched to the target's by name).
    #[arg(long)]
    pub response: PathBuf,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Restrict the metrics to a band LO:HI in Hz.
    #[arg(long)]
    pub band: Option<String>,
    /// Normalise a channel's relative rms error by another target channel's rms,
    /// as CHANNEL=REFERENCE (e.g. P=Z, the paper's pitch error relative to the Z level).
    #[arg(long = "normalise", value_name = "CHANNEL=REFERENCE")]
    pub normalise: Vec<String>,
    /// Welch block length of the ASD error, samples.
    #[arg(long, default_value_t = 2048)]
    pub block: usize,
    /// Also write the metrics as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Overwrite the JSON output if it exists.
    #[arg(long)]
    pub force: bool,
}

pub fn metrics(args: &MetricsArgs) -> Result<()> {
    if let Some(p) = &args.json {
        check_output(p, args.force)?;
    }
    let target = read(&args.target, args.fs)?;
    let response = read(&args.response, args.fs)?;
    let mut normalise_by = Vec::new();
    for n in &args.normalise {
        let Some((c, r)) = n.split_once('=') else {
            bail!("--normalise '{n}' must be CHANNEL=REFERENCE, e.g. P=Z");
        };
        normalise_by.push((c.trim().to_string(), r.trim().to_string()));
    }
    let opts = MetricOptions {
        band: args.band.as_deref().map(parse_band).transpose()?,
        welch: twr_core::spectra::WelchConfig::with_block(args.block),
        normalise_by,
    };
    let m = compare(&target, &response, &opts).with_context(|| {
        format!(
            "metrics of {} against {}",
            args.response.display(),
            args.target.display()
        )
    })?;
    println!(
        "{:<12} {:>12} {:>12} {:>10} {:>10} {:>10} {:>10}",
        "channel", "target rms", "resp. rms", "rel rms %", "sig rms %", "peak %", "ASD dB"
    );
    for c in &m {
        let norm = if c.normalised_by != c.channel {
            format!(" (of {})", c.normalised_by)
        } else {
            String::new()
        };
        println!(
            "{:<12} {:>12.4e} {:>12.4e} {:>10.3} {:>10.3} {:>10.3} {:>10}{norm}",
            c.channel,
            c.target_rms,
            c.response_rms,
            100.0 * c.relative_rms_error,
            100.0 * c.signal_rms_error,
            100.0 * c.peak_error,
            c.max_asd_error_db
                .map_or("-".to_string(), |d| format!("{d:.2}")),
        );
    }
    if let Some(p) = &args.json {
        write_json(
            p,
            &serde_json::json!({ "channels": m, "band_hz": opts.band }),
        )?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
