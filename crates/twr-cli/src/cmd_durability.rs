//! `twr rainflow`: rainflow cycles (ASTM E1049-85) of every channel of a file, with the
//! pseudo-damage they add up to.

use std::path::PathBuf;

use anyhow::{Context, Result};
use serde::Serialize;
use twr_core::durability::{damage_of_cycles, rainflow, Cycle, DEFAULT_SLOPES};

use crate::common::{check_output, read_file, say, select, write_json};

/// Rainflow cycles of every channel (ASTM E1049-85, the residue as half cycles).
#[derive(Debug, clap::Args)]
pub struct RainflowArgs {
    /// Time history (CSV or RPC III); values are counted in SI units.
    pub file: PathBuf,
    /// Only these channels (comma-separated names).
    #[arg(long)]
    pub channel: Option<String>,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Basquin slopes of the pseudo-damage shown (repeatable; default 3, 5 and 8).
    #[arg(long = "slope", value_name = "M")]
    pub slopes: Vec<f64>,
    /// Write the cycles per channel as JSON: `{range, mean, count, start, end}` in the
    /// order they are extracted (as `rainflow.extract_cycles` of the Python package
    /// `rainflow` yields them).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Overwrite the JSON output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// One channel's cycles, as written to the JSON file.
#[derive(Debug, Serialize)]
struct ChannelCycles {
    channel: String,
    /// SI unit of range and mean.
    unit: String,
    /// Pseudo-damage `sum count * range^m` per slope, (unit)^m.
    damage: Vec<SlopeValue>,
    cycles: Vec<Cycle>,
}

#[derive(Debug, Serialize)]
struct SlopeValue {
    slope: f64,
    damage: f64,
}

pub fn rainflow_cmd(args: &RainflowArgs) -> Result<()> {
    if let Some(p) = &args.json {
        check_output(p, args.force)?;
    }
    let slopes = if args.slopes.is_empty() {
        DEFAULT_SLOPES.to_vec()
    } else {
        args.slopes.clone()
    };
    let s = select(read_file(&args.file, args.fs)?, &args.channel, "channel")?;
    let mut out = Vec::with_capacity(s.n_channels());
    for (i, name) in s.names().iter().enumerate() {
        let cycles = rainflow(s.channel(i))
            .with_context(|| format!("{}: channel '{name}'", args.file.display()))?;
        let damage = slopes
            .iter()
            .map(|&m| {
                damage_of_cycles(&cycles, m)
                    .map(|damage| SlopeValue { slope: m, damage })
                    .context("--slope")
            })
            .collect::<Result<Vec<_>>>()?;
        out.push(ChannelCycles {
            channel: name.clone(),
            unit: s.units()[i].clone(),
            damage,
            cycles,
        });
    }
    print_table(&out);
    if let Some(p) = &args.json {
        write_json(
            p,
            &serde_json::json!({
                "file": args.file.display().to_string(),
                "method": "ASTM E1049-85 rainflow, residue as half cycles; damage = sum count * range^m",
                "channels": out,
            }),
        )?;
        say!("wrote {}", p.display());
    }
    Ok(())
}

fn print_table(out: &[ChannelCycles]) {
    let Some(first) = out.first() else {
        return;
    };
    let mut head = format!(
        "{:<16} {:>8} {:>8} {:>12} {:<6}",
        "channel", "full", "half", "max range", "unit"
    );
    for d in &first.damage {
        head.push_str(&format!(" {:>12}", format!("D (m={})", d.slope)));
    }
    say!("{head}");
    for c in out {
        let full = c.cycles.iter().filter(|c| c.count == 1.0).count();
        let half = c.cycles.len() - full;
        let max = c.cycles.iter().fold(0.0, |m: f64, c| m.max(c.range));
        let mut line = format!(
            "{:<16} {:>8} {:>8} {:>12.4e} {:<6}",
            c.channel, full, half, max, c.unit
        );
        for d in &c.damage {
            line.push_str(&format!(" {:>12.4e}", d.damage));
        }
        say!("{line}");
    }
}
