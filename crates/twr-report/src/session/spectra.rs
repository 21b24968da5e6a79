//! The spectra section: target against response ASD and the ASD error (paper figures 1
//! and 2).

use twr_core::Signals;

use super::files::Update;
use super::metrics::{asd_series, db_series, shade_outside, Ctx, Played};
use crate::format::fmt_sig;
use crate::model::{
    palette, per_dof_figures, Axis, Figure, FigureKind, Grid, HLine, LegendPos, LinePanel, Panel,
    Rgb, Section, FEW_DOFS,
};

/// The spectra section: per DOF the target's and responses' ASDs and the ASD error
/// of the first and last update, and with many DOFs an overview of the errors.
pub(super) fn spectra_section(
    ctx: &Ctx,
    si: Option<&Signals>,
    first: &Update,
    last: &Update,
) -> Section {
    let mut sec = Section {
        title: "Spectra".into(),
        ..Default::default()
    };
    let played = Played::new(first, last);
    let mut asd = Vec::new();
    let mut err = Vec::new();
    for i in 0..ctx.dofs.len() {
        asd.push((i, Panel::Line(asd_panel(ctx, i, si, &played))));
        if !ctx.zero_target[i] {
            err.push((i, Panel::Line(error_panel(ctx, i, &played))));
        }
    }
    let cols = if asd.len() > 1 { 2 } else { 1 };
    let many = ctx.dofs.len() > FEW_DOFS;
    if many && !err.is_empty() {
        sec.figures.push(error_overview(ctx, &err));
    }
    let spectra = Figure::new(
        "spectra",
        FigureKind::Spectra,
        "Target against response spectra (cf. paper figure 1)",
        format!(
            "Auto spectral densities (Welch, Hann, {} lines of {} Hz) of the target, the identification \
             response, and the first and last update's response. Grey: outside the {}-{} Hz band.",
            ctx.welch.block / 2 + 1,
            fmt_sig(ctx.fs / ctx.welch.block as f64, 3),
            fmt_sig(ctx.band.0, 3),
            fmt_sig(ctx.band.1, 4)
        ),
        vec![],
        cols,
    );
    sec.figures.extend(per_dof_figures(&ctx.dofs, spectra, asd));
    if !err.is_empty() {
        let cols = if err.len() > 1 { 2 } else { 1 };
        let spectral_error = Figure::new(
            "spectral_error",
            FigureKind::SpectralError,
            "Spectral error (cf. paper figure 2)",
            "ASD error in dB per frequency line (paper eq. 2), first and last update. Lines where the \
             target carries no energy are left out; grey: outside the band; thin lines at ±3 dB.",
            vec![],
            cols,
        );
        sec.figures
            .extend(per_dof_figures(&ctx.dofs, spectral_error, err));
    }
    sec
}

/// The ASD panel of DOF `i`: the target's, the identification response's (DOFs with a
/// target) and the played responses'.
fn asd_panel(ctx: &Ctx, i: usize, si: Option<&Signals>, played: &Played<'_>) -> LinePanel {
    let d = &ctx.dofs[i];
    let (_, u) = ctx.unit(i);
    let mut s = Vec::new();
    if !ctx.zero_target[i] {
        s.extend(asd_series(
            ctx,
            i,
            ctx.target.channel(i),
            "target",
            palette::TARGET,
            4,
        ));
    }
    // The SI drives a zero-target DOF with noise at the translation's level: its
    // response would dwarf what the iteration leaves there.
    if let (Some(si), false) = (si, ctx.zero_target[i]) {
        s.extend(asd_series(
            ctx,
            i,
            si.channel(i),
            "SI response",
            palette::SI,
            1,
        ));
    }
    s.extend(played.series(i, 2, |x, label, color, width| {
        asd_series(ctx, i, x, label, color, width)
    }));
    let title = if ctx.zero_target[i] {
        format!("{d}: response ASD (target 0)")
    } else {
        format!("{d}: target and response ASD")
    };
    let mut p = LinePanel::new(
        title,
        frequency_axis(ctx),
        Axis::log(format!("ASD [{u}\u{b2}/Hz]")),
        s,
    );
    p.shade_x = shade_outside(ctx.band, ctx.fs / 2.0);
    p
}

/// The ASD error panel of DOF `i` (a DOF with a target): the played responses' dB
/// per line, the band and ±3 dB marked.
fn error_panel(ctx: &Ctx, i: usize, played: &Played<'_>) -> LinePanel {
    let s = played.series(i, 2, |x, label, color, _| {
        db_series(ctx, i, x, label, color)
    });
    let mut p = LinePanel::new(
        format!("{}: ASD error", ctx.dofs[i]),
        frequency_axis(ctx),
        Axis::linear("10 log10(ASD response / ASD target) [dB]"),
        s,
    );
    p.shade_x = shade_outside(ctx.band, ctx.fs / 2.0);
    p.vlines = vec![ctx.band.0, ctx.band.1];
    for y in [3.0, -3.0] {
        p.hlines
            .push(HLine::reference(y, format!("{y:+} dB"), Rgb(130, 130, 130)));
    }
    p.hlines.push(HLine::reference(0.0, "", Rgb(40, 40, 40)));
    p
}

/// The frequency axis of the spectra: log, from the Welch resolution to Nyquist.
fn frequency_axis(ctx: &Ctx) -> Axis {
    Axis::log("Frequency [Hz]").with_range(ctx.fs / ctx.welch.block as f64, ctx.fs / 2.0)
}

/// Height of a row of the spectral-error overview, px.
const OVERVIEW_ROW: u32 = 150;
/// Columns of the spectral-error overview.
const OVERVIEW_COLUMNS: usize = 4;

/// Every DOF's last-update ASD error on one page (small multiples, dB):
/// where each channel misses, before the folded per-channel figures.
fn error_overview(ctx: &Ctx, err: &[(usize, Panel)]) -> Figure {
    let panels: Vec<Panel> = err
        .iter()
        .map(|(i, p)| {
            let Panel::Line(p) = p else {
                return p.clone();
            };
            let mut p = p.clone();
            // The last update only: the overview compares channels, not updates.
            p.series.retain(|s| s.color == palette::LAST);
            p.title = ctx.dofs[*i].clone();
            p.y = Axis::linear("ASD error [dB]");
            p.hlines.retain(|h| h.y != 0.0);
            p.legend = LegendPos::None;
            Panel::Line(p)
        })
        .collect();
    let cols = panels.len().min(OVERVIEW_COLUMNS);
    Figure::new(
        "spectral_error_overview",
        FigureKind::SpectralError,
        "Spectral error of the last update, every DOF",
        "ASD error in dB per frequency line (paper eq. 2) of the last update, one panel per DOF (the \
         panels of a row share their scale); thin lines at ±3 dB, grey: outside the band. Each DOF's spectra, errors and \
         traces follow, folded: open the one wanted.",
        panels,
        cols,
    )
    .with_grid(Grid::default(), OVERVIEW_ROW)
}
