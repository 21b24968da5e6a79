//! The spectra section: target against response ASD and the ASD error (paper figures 1
//! and 2).

use twr_core::Signals;

use super::files::Update;
use super::metrics::{
    asd_series, db_series, fmt_sig, per_dof_figures, shade_outside, Ctx, FEW_DOFS,
};
use crate::model::{
    palette, Axis, Figure, FigureKind, Grid, HLine, LegendPos, LinePanel, Panel, Rgb, Section,
};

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
    let fmax = ctx.fs / 2.0;
    let xr = (ctx.fs / ctx.welch.block as f64, fmax);
    let fr = first.response.as_ref().expect("played");
    let lr = last.response.as_ref().expect("played");
    let mut asd = Vec::new();
    let mut err = Vec::new();
    for (i, d) in ctx.dofs.iter().enumerate() {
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
        if first.number != last.number {
            s.extend(asd_series(
                ctx,
                i,
                fr.channel(i),
                &format!("update {}", first.number),
                palette::FIRST,
                1,
            ));
        }
        s.extend(asd_series(
            ctx,
            i,
            lr.channel(i),
            &format!("update {} (last)", last.number),
            palette::LAST,
            2,
        ));
        let title = if ctx.zero_target[i] {
            format!("{d}: response ASD (target 0)")
        } else {
            format!("{d}: target and response ASD")
        };
        let mut p = LinePanel::new(
            title,
            Axis::log("Frequency [Hz]").with_range(xr.0, xr.1),
            Axis::log(format!("ASD [{u}\u{b2}/Hz]")),
            s,
        );
        p.shade_x = shade_outside(ctx.band, fmax);
        asd.push((i, Panel::Line(p)));
        if !ctx.zero_target[i] {
            let mut s = Vec::new();
            if first.number != last.number {
                s.extend(db_series(
                    ctx,
                    i,
                    fr.channel(i),
                    &format!("update {}", first.number),
                    palette::FIRST,
                ));
            }
            s.extend(db_series(
                ctx,
                i,
                lr.channel(i),
                &format!("update {} (last)", last.number),
                palette::LAST,
            ));
            let mut p = LinePanel::new(
                format!("{d}: ASD error"),
                Axis::log("Frequency [Hz]").with_range(xr.0, xr.1),
                Axis::linear("10 log10(ASD response / ASD target) [dB]"),
                s,
            );
            p.shade_x = shade_outside(ctx.band, fmax);
            p.vlines = vec![ctx.band.0, ctx.band.1];
            for y in [3.0, -3.0] {
                p.hlines
                    .push(HLine::reference(y, format!("{y:+} dB"), Rgb(130, 130, 130)));
            }
            p.hlines.push(HLine::reference(0.0, "", Rgb(40, 40, 40)));
            err.push((i, Panel::Line(p)));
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
    sec.figures.extend(per_dof_figures(ctx, spectra, asd));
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
            .extend(per_dof_figures(ctx, spectral_error, err));
    }
    sec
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
