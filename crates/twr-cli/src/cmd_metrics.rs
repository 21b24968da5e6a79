//! `twr metrics`: error metrics of a response against its target, per channel, and
//! with `--damage` the pseudo-damage ratio per channel and Basquin slope.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use twr_core::durability::{channel_damage, check_slope, ChannelDamage, DEFAULT_SLOPES};
use twr_core::fftfilt::band_pass;
use twr_core::metrics::{compare, ChannelMetrics, MetricOptions};
use twr_core::Signals;

use crate::common::{check_output, parse_band, read_file as read, say, write_json};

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
    /// Also the rainflow pseudo-damage D = sum n S^m (S the cycle range) of target and
    /// response and their ratio response/target, per channel and slope.
    #[arg(long)]
    pub damage: bool,
    /// Basquin slope m of the damage (repeatable; default 3, 5 and 8 side by side).
    #[arg(long = "slope", value_name = "M", requires = "damage")]
    pub slopes: Vec<f64>,
    /// Also write the metrics as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Overwrite the JSON output if it exists.
    #[arg(long)]
    pub force: bool,
}

pub fn metrics(args: &MetricsArgs) -> Result<()> {
    // Every option is checked before a file is read, and every number is computed
    // before the first line is printed: a refusal leaves no partial table behind.
    if let Some(p) = &args.json {
        check_output(p, args.force)?;
    }
    let slopes = slopes(&args.slopes)?;
    let normalise_by = parse_normalise(&args.normalise)?;
    let opts = MetricOptions {
        band: args.band.as_deref().map(parse_band).transpose()?,
        welch: twr_core::spectra::WelchConfig::with_block(args.block),
        normalise_by,
    };
    let target = read(&args.target, args.fs)?;
    let response = read(&args.response, args.fs)?;
    let m = compare(&target, &response, &opts).with_context(|| {
        format!(
            "metrics of {} against {}",
            args.response.display(),
            args.target.display()
        )
    })?;
    let damage = if args.damage {
        Some(damage_per_channel(&target, &response, &slopes, opts.band)?)
    } else {
        None
    };
    print_metrics(&m);
    if let Some(d) = &damage {
        print_damage(d);
    }
    if let Some(p) = &args.json {
        let mut channels = serde_json::to_value(&m)?;
        if let (Some(d), Some(list)) = (&damage, channels.as_array_mut()) {
            for (c, d) in list.iter_mut().zip(d) {
                c["damage"] = serde_json::to_value(&d.slopes)?;
            }
        }
        write_json(
            p,
            &serde_json::json!({ "channels": channels, "band_hz": opts.band }),
        )?;
        say!("wrote {}", p.display());
    }
    Ok(())
}

/// The Basquin slopes asked for (the defaults when none), each held to
/// `twr_core::durability`'s rule here, so that a bad slope stops the command before
/// anything is read or printed.
fn slopes(given: &[f64]) -> Result<Vec<f64>> {
    if given.is_empty() {
        return Ok(DEFAULT_SLOPES.to_vec());
    }
    for m in given {
        check_slope(*m).with_context(|| format!("--slope {m}"))?;
    }
    Ok(given.to_vec())
}

/// `--normalise CHANNEL=REFERENCE` pairs.
fn parse_normalise(given: &[String]) -> Result<Vec<(String, String)>> {
    given
        .iter()
        .map(|n| {
            let Some((c, r)) = n.split_once('=') else {
                bail!("--normalise '{n}' must be CHANNEL=REFERENCE, e.g. P=Z");
            };
            Ok((c.trim().to_string(), r.trim().to_string()))
        })
        .collect()
}

/// The metrics table, one row per channel (rms in SI units, errors in % and dB).
fn print_metrics(m: &[ChannelMetrics]) {
    say!(
        "{:<12} {:>12} {:>12} {:>10} {:>10} {:>10} {:>10}",
        "channel",
        "target rms",
        "resp. rms",
        "rel rms %",
        "sig rms %",
        "peak %",
        "ASD dB"
    );
    for c in m {
        let norm = if c.normalised_by != c.channel {
            format!(" (of {})", c.normalised_by)
        } else {
            String::new()
        };
        say!(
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
}

/// Damage of every target channel against the response channel of the same name, on
/// the same band-limited signals as the other metrics. `compare` has already checked
/// that the channels exist and the records agree.
fn damage_per_channel(
    target: &Signals,
    response: &Signals,
    slopes: &[f64],
    band: Option<(f64, f64)>,
) -> Result<Vec<ChannelDamage>> {
    let fs = target.fs();
    let limit = |x: &[f64]| match band {
        Some((lo, hi)) => band_pass(x, fs, lo, hi),
        None => x.to_vec(),
    };
    target
        .names()
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let r = response
                .index_of(name)
                .with_context(|| format!("target channel '{name}' is not in the response"))?;
            channel_damage(
                name,
                &limit(target.channel(i)),
                &limit(response.channel(r)),
                slopes,
            )
            .with_context(|| format!("damage of channel '{name}' (--slope)"))
        })
        .collect()
}

fn print_damage(d: &[ChannelDamage]) {
    say!();
    say!(
        "{:<12} {:>6} {:>14} {:>14} {:>10}",
        "channel",
        "slope",
        "D target",
        "D response",
        "ratio"
    );
    for c in d {
        for s in &c.slopes {
            say!(
                "{:<12} {:>6} {:>14.4e} {:>14.4e} {:>10.4}",
                c.channel,
                s.slope,
                s.damage_target,
                s.damage_response,
                s.damage_ratio
            );
        }
    }
}
