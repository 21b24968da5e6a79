//! `twr report`: the HTML report (and PNG figures) of a session folder or of a study.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use twr_report::{load_session, load_study, study_report, write_html, write_pngs, SessionOptions};
use twr_session::layout::REPORT_FILE;

use crate::common::{check_output, check_output_folder, say};

/// Write the report of a session (or of a study) as one self-contained HTML file.
///
/// DIR is a session folder (written by `twr run`, `twr demo` or `twr session`): the
/// report shows target against response spectra, spectral error, errors per update,
/// time traces (controlled and uncontrolled DOFs), the identified FRF with coherence
/// and condition number, and the drive's peaks against its limits. DIR may also be the
/// JSON file of `twr study paper --json`: the report then shows the errors per
/// condition and strategy as grouped bars.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Session folder, or a study JSON file.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// Output HTML file [default: DIR/report.html; for a study, the JSON's name with .html].
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Also write every figure as DIR/ID.png (1200 px wide), for slides.
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
    /// Time window of the trace figures, START:END in seconds [default: 2 s around the
    /// largest target peak].
    #[arg(long, value_name = "START:END")]
    pub window: Option<String>,
    /// Report title [default: from the folder name].
    #[arg(long)]
    pub title: Option<String>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    pub force: bool,
}

/// Parses `START:END` (seconds).
fn parse_window(s: &str) -> Result<(f64, f64)> {
    let (a, b) = s
        .split_once(':')
        .with_context(|| format!("--window '{s}' must be START:END in seconds, e.g. 10:12"))?;
    let num = |x: &str| -> Result<f64> {
        x.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("--window '{s}': '{x}' is not a number of seconds"))
    };
    let (a, b) = (num(a)?, num(b)?);
    if !(a >= 0.0 && b > a) {
        bail!("--window '{s}' must have 0 <= START < END");
    }
    Ok((a, b))
}

/// Refuses a `--png` folder that cannot be one: an existing path that is not a
/// folder, or a parent that is a file. `write_pngs` would find this only after the
/// HTML report had been rewritten.
fn check_png_dir(dir: &Path) -> Result<()> {
    check_output_folder(dir, "--png", "the PNG figures")
}

/// Runs `twr report`. The output file and the `--png` folder are checked before the
/// session is read: a refusal leaves the existing report untouched.
pub fn report(args: &ReportArgs) -> Result<()> {
    let window = args.window.as_deref().map(parse_window).transpose()?;
    let study = args.dir.is_file();
    if !study && !args.dir.is_dir() {
        bail!(
            "{}: no such session folder or study file",
            args.dir.display()
        );
    }
    if study && window.is_some() {
        bail!(
            "--window applies to a session folder, not to the study file {}",
            args.dir.display()
        );
    }
    let out = match &args.out {
        Some(out) => {
            check_output(out, args.force)?;
            out.clone()
        }
        // The default report is the folder's own and is always rewritten.
        None if study => args.dir.with_extension("html"),
        None => args.dir.join(REPORT_FILE),
    };
    if out.is_dir() {
        bail!("{} is a directory, not a file", out.display());
    }
    if let Some(dir) = &args.png {
        check_png_dir(dir)?;
    }
    let report = if study {
        let (study, raw) = load_study(&args.dir)?;
        study_report(&study, &raw, args.title.as_deref())
    } else {
        let opts = SessionOptions {
            window,
            title: args.title.clone(),
        };
        load_session(&args.dir, &opts)?
    };
    write_html(&report, &out)?;
    for w in &report.warnings {
        tracing::warn!("{w}");
    }
    say!("{}", out.display());
    if let Some(dir) = &args.png {
        for p in write_pngs(&report, dir)? {
            say!("{}", p.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::parse_window;

    #[test]
    fn windows_parse_and_bad_ones_are_named() {
        assert_eq!(parse_window("10:12.5").unwrap(), (10.0, 12.5));
        for bad in ["10", "a:2", "3:1", "-1:2"] {
            let e = parse_window(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }
}
