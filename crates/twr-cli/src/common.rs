//! What every command shares: the `--quiet` switch and [`say!`], output-file policy,
//! JSON and stdout writing, option parsing, reading time histories, and how they are
//! shown (percentages, the streaming block size). A command family imports this module
//! and no other family, so what two families need has its one home here.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use twr_core::spectra::{Detrend, WelchConfig};
use twr_core::window::Window;
use twr_core::Signals;

/// Samples per channel the streaming commands read at a time (64 s at 1024 Hz: 24
/// channels take 12.6 MB), so memory does not grow with the record.
pub const CHUNK: usize = 1 << 16;

static QUIET: AtomicBool = AtomicBool::new(false);

/// Set once from `--quiet` ("print only errors").
pub fn set_quiet(q: bool) {
    QUIET.store(q, Ordering::Relaxed);
}

/// True under `--quiet`: a command that succeeds prints nothing, and no progress is
/// drawn.
pub fn quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// `println!` unless `--quiet`: the human output of a command that succeeds. Imported
/// by path (`use crate::common::say`), not exported at the crate root, so that a
/// command module names only this module.
macro_rules! say {
    ($($arg:tt)*) => {
        if !$crate::common::quiet() {
            println!($($arg)*);
        }
    };
}
pub(crate) use say;

/// `x` (a fraction) in percent with 3 decimals, `-` when not finite: the error columns
/// of the iteration and study tables.
pub fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.3}", 100.0 * x)
    } else {
        "-".into()
    }
}

/// The help line `TEXT (of A, B, C)` of an option that takes names from a list its
/// owning crate defines (presets, conditions, strategies, variants), so that the help
/// names exactly what the owner accepts.
pub fn help_naming(text: &str, names: &[&str]) -> String {
    format!("{text} (of {})", names.join(", "))
}

/// Writes `text` to stdout, returning an error (not a panic) on a closed pipe.
pub fn write_stdout(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("cannot write to stdout")
}

/// Refuses an output path a file cannot be written to, before any work is done: a
/// directory, an existing file unless `force` (nothing the user had is replaced without
/// being asked), or a path whose folder does not exist. Otherwise the last two surface
/// only at the final rename, after the command has computed and printed its results.
pub fn check_output(path: &Path, force: bool) -> Result<()> {
    if path.is_dir() {
        bail!(
            "{} is a directory, not a file; give the path of the file to write",
            path.display()
        );
    }
    if path.exists() && !force {
        bail!(
            "{} already exists; pass --force to overwrite it",
            path.display()
        );
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        bail!(
            "cannot write {}: the folder {} does not exist",
            path.display(),
            parent.display()
        );
    }
    Ok(())
}

/// Refuses `dir` as a folder to write `what` into (`option` names it in the message):
/// an existing path that is not a folder, or one below a file (it could not be
/// created). A missing folder is fine: the caller creates it.
pub fn check_output_folder(dir: &Path, option: &str, what: &str) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        bail!(
            "{option} {}: this is a file, not a folder; give a folder for {what} (created if missing)",
            dir.display()
        );
    }
    if let Some(file) = dir.ancestors().skip(1).find(|a| a.is_file()) {
        bail!(
            "{option} {}: {} is a file, so the folder cannot be created",
            dir.display(),
            file.display()
        );
    }
    Ok(())
}

/// Writes `value` as pretty JSON to `path`, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_vec_pretty(value).context("cannot encode JSON")?;
    twr_formats::atomic::write_bytes_atomic(path, &text)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Welch options shared by the spectral commands.
#[derive(Debug, Clone, clap::Args)]
pub struct WelchArgs {
    /// Block (segment) length in samples; the line spacing is fs/block.
    #[arg(long, default_value_t = 2048)]
    pub block: usize,
    /// Overlap of consecutive blocks, as a fraction in [0, 1).
    #[arg(long, default_value_t = 0.5)]
    pub overlap: f64,
    /// Window: hann, hamming, flattop, rect, tukey or tukey:ALPHA.
    #[arg(long, default_value = "hann")]
    pub window: String,
    /// Trend removal per block: none or mean.
    #[arg(long, default_value = "none")]
    pub detrend: String,
}

impl WelchArgs {
    /// The checked Welch configuration.
    pub fn config(&self) -> Result<WelchConfig> {
        let window: Window = self
            .window
            .parse()
            .map_err(|e| anyhow::anyhow!("--window: {e}"))?;
        let detrend: Detrend = self
            .detrend
            .parse()
            .map_err(|e| anyhow::anyhow!("--detrend: {e}"))?;
        let cfg = WelchConfig {
            block: self.block,
            overlap: self.overlap,
            window,
            detrend,
        };
        cfg.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(cfg)
    }
}

/// Parses `LO:HI` (Hz).
pub fn parse_band(s: &str) -> Result<(f64, f64)> {
    let (lo, hi) = s
        .split_once(':')
        .with_context(|| format!("band '{s}' must be LO:HI in Hz, e.g. 0.5:50"))?;
    let lo: f64 = lo
        .trim()
        .parse()
        .with_context(|| format!("band '{s}': '{lo}' is not a number"))?;
    let hi: f64 = hi
        .trim()
        .parse()
        .with_context(|| format!("band '{s}': '{hi}' is not a number"))?;
    if !(lo >= 0.0 && hi > lo) {
        bail!("band '{s}' must have 0 <= LO < HI");
    }
    Ok((lo, hi))
}

/// Splits a comma-separated list of channel names.
pub fn split_names(s: &str) -> Vec<String> {
    s.split(',')
        .map(|n| n.trim().to_string())
        .filter(|n| !n.is_empty())
        .collect()
}

/// Reads a time-history file (CSV or RPC III by extension); `fs` for CSV files without
/// a time column. A directory is refused as one (by the reader).
pub fn read_file(path: &Path, fs: Option<f64>) -> Result<Signals> {
    Ok(twr_formats::read_signals(path, fs)?)
}

/// The channels of `s` named in the comma-separated `names` (all of them when `None`);
/// `what` names the option in errors.
pub fn select(s: Signals, names: &Option<String>, what: &str) -> Result<Signals> {
    match names {
        None => Ok(s),
        Some(list) => {
            let names = split_names(list);
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            s.select(&refs).with_context(|| format!("--{what}"))
        }
    }
}
