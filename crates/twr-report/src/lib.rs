//! Reports of twr: the figures a test engineer judges a replication by (the paper's
//! figures 1, 2, 12, 13 and 14 and more), as SVG and PNG, and one self-contained HTML
//! file per session or study.
//!
//! Two layers:
//! - [`model`]: the report as plain data ([`ReportData`]: sections of [`Figure`]s
//!   made of line and bar [`Panel`]s, tables, facts), rendered by [`plot`] (SVG text,
//!   PNG files) and [`html`] (the HTML page, inline SVG, no script, print stylesheet);
//! - loaders that build a [`ReportData`] from a session folder ([`session`]) or from
//!   the JSON of `twr study paper --json` ([`study`]).
//!
//! Values in a [`ReportData`] are in display units (mm, mrad, %, dB), converted from
//! the SI units of the files by the loaders.

mod error;
mod format;
pub mod html;
pub mod model;
pub mod plot;
pub mod session;
pub mod study;
pub mod trust;

use std::path::Path;

pub use error::ReportError;

pub use model::{
    Axis, BarPanel, BarSeries, Figure, FigureKind, Grid, HLine, LegendPos, LinePanel, Panel,
    ReportData, Rgb, Section, Series, Table,
};
pub use plot::{figure_png, figure_svg, write_figure_png};
pub use session::{load_session, SessionOptions};
pub use study::{load_study, study_report};

/// Builds the report of the session folder `dir` and writes it to `out` (default
/// `DIR/report.html`); returns the path written. This is what `twr run`, `twr demo` and
/// `twr session next` call at their end.
pub fn write_session_report(
    dir: &Path,
    opts: &SessionOptions,
    out: Option<&Path>,
) -> Result<std::path::PathBuf, ReportError> {
    let report = load_session(dir, opts)?;
    let path = out.map_or_else(|| dir.join("report.html"), Path::to_path_buf);
    write_html(&report, &path)?;
    Ok(path)
}

/// Builds the study report from the study JSON value (`twr study paper --json`'s
/// content) and writes it to `out`.
pub fn write_study_report(study: &serde_json::Value, out: &Path) -> Result<(), ReportError> {
    let s = study::study_from_value(study)?;
    write_html(&study_report(&s, study, None), out)
}

/// Writes `report` as one HTML file at `path` (atomically).
pub fn write_html(report: &ReportData, path: &Path) -> Result<(), ReportError> {
    let text = html::render(report)?;
    twr_formats::atomic::write_bytes_atomic(path, text.as_bytes()).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: format!("cannot write the report: {e}"),
    })
}

/// Writes every figure of `report` as `DIR/ID.png`; returns the paths written.
pub fn write_pngs(report: &ReportData, dir: &Path) -> Result<Vec<std::path::PathBuf>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|e| ReportError::Io {
        path: dir.display().to_string(),
        message: format!("cannot create the folder: {e}"),
    })?;
    let mut out = Vec::new();
    for fig in report.figures() {
        let path = dir.join(format!("{}.png", fig.id));
        write_figure_png(fig, &path)?;
        out.push(path);
    }
    Ok(out)
}
