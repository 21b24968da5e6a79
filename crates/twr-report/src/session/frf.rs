//! The identification section: the FRF matrix, coherence and conditioning.

use twr_session::schema::{ControlSpace, FrfFile};

use super::metrics::{shade_outside, Ctx};
use crate::format::fmt_sig;
use crate::model::{
    palette, Axis, Figure, FigureKind, Grid, LegendPos, LinePanel, Panel, Section, Series, Table,
};

/// The identification section of the FRF `f` (its shapes checked by the loader).
pub(super) fn frf_section(f: &FrfFile, ctx: &Ctx, space: Option<&ControlSpace>) -> Section {
    let mut sec = Section {
        title: "Identification".into(),
        ..Default::default()
    };
    let band = ctx.band;
    let inb: Vec<usize> = (0..f.freq.len())
        .filter(|&l| f.freq[l] >= band.0 && f.freq[l] <= band.1)
        .collect();
    let axes = FrfAxes::new(f, band);
    let n_h = f.freq.iter().take_while(|&&v| v <= axes.f_hi).count();
    let units = frf_units(f, ctx, space);
    sec.figures.push(frf_grid(
        f,
        n_h,
        &units,
        || Axis::log("Frequency [Hz]").with_range(axes.fmin, axes.f_hi),
        &axes.shade,
    ));
    let cond: Vec<f64> = f.condition.iter().map(|c| c.unwrap_or(f64::NAN)).collect();
    sec.figures.extend(coherence_figures(
        f,
        &axes,
        condition_panel(f, &cond, &axes),
    ));
    let cv = in_band_sorted(&cond, &inb);
    if !cv.is_empty() {
        sec.text.push(format!(
            "Condition number of Sxx in the band: median {}, max {}.",
            fmt_sig(cv[cv.len() / 2], 4),
            fmt_sig(cv[cv.len() - 1], 4)
        ));
    }
    sec.tables.push(coherence_table(f, &inb, band));
    if let Some(pairs) = pair_coherence_table(f, &inb) {
        sec.tables.push(pairs);
    }
    sec
}

/// The frequency axes of the identification's figures: from the first line above
/// 0 Hz to the last; FRF curves end at `f_hi`, a little above the band (outside the SI
/// band the drive has no energy and the estimate is noise).
struct FrfAxes {
    fmin: f64,
    fmax: f64,
    f_hi: f64,
    /// Shaded intervals: outside the band.
    shade: Vec<(f64, f64)>,
}

impl FrfAxes {
    fn new(f: &FrfFile, band: (f64, f64)) -> Self {
        let fmin = f.freq.iter().cloned().find(|&v| v > 0.0).unwrap_or(0.1);
        let fmax = f.freq.last().cloned().unwrap_or(1.0);
        FrfAxes {
            fmin,
            fmax,
            f_hi: (1.5 * band.1).min(fmax),
            shade: shade_outside(band, fmax),
        }
    }

    /// The whole frequency axis (log).
    fn x(&self) -> Axis {
        Axis::log("Frequency [Hz]").with_range(self.fmin, self.fmax)
    }
}

/// The finite values of `v` at the lines `inb`, sorted.
fn in_band_sorted(v: &[f64], inb: &[usize]) -> Vec<f64> {
    let mut out: Vec<f64> = inb
        .iter()
        .filter_map(|&l| v.get(l).copied())
        .filter(|x| x.is_finite())
        .collect();
    out.sort_by(f64::total_cmp);
    out
}

/// The condition number of Sxx per line (`cond`, NaN where unknown; no curve when the
/// file has none per line).
fn condition_panel(f: &FrfFile, cond: &[f64], axes: &FrfAxes) -> LinePanel {
    let mut pk = LinePanel::new(
        "Condition number of Sxx",
        axes.x(),
        Axis::log("Condition number [-]"),
        if cond.len() == f.freq.len() {
            vec![Series::line(
                "cond(Sxx)",
                f.freq.clone(),
                cond.to_vec(),
                palette::cycle(4),
            )
            .width(2)]
        } else {
            vec![]
        },
    );
    pk.shade_x = axes.shade.clone();
    pk.legend = LegendPos::None;
    pk
}

/// The coherence figures with the conditioning panel `pk`: one figure of both for a
/// few outputs; for more, a grid of one small coherence panel per output (a dozen
/// curves on one axis cannot be told apart) and the conditioning on its own.
fn coherence_figures(f: &FrfFile, axes: &FrfAxes, pk: LinePanel) -> Vec<Figure> {
    let no = f.outputs.len();
    let caption = "Multiple coherence per output DOF (1: the response is fully explained by the \
                   drives) and the condition number of the drive cross-spectral matrix (1 for a \
                   single drive).";
    let panel = |title: String, series: Vec<Series>| {
        let mut p = LinePanel::new(
            title,
            axes.x(),
            Axis::linear("Coherence [-]").with_range(0.0, 1.05),
            series,
        );
        p.shade_x = axes.shade.clone();
        p
    };
    let curve = |o: usize, label: &str, color| {
        Series::line(label, f.freq.clone(), f.coherence[o].clone(), color).width(2)
    };
    if no <= FEW_OUTPUTS {
        let coh = (0..no)
            .map(|o| curve(o, &f.outputs[o], palette::cycle(o)))
            .collect();
        return vec![Figure::new(
            "coherence",
            FigureKind::Coherence,
            "Coherence and conditioning of the identification",
            caption,
            vec![
                Panel::Line(panel("Multiple coherence".into(), coh)),
                Panel::Line(pk),
            ],
            2,
        )];
    }
    let panels = (0..no)
        .map(|o| {
            Panel::Line(panel(
                f.outputs[o].clone(),
                vec![curve(o, "", palette::TARGET)],
            ))
        })
        .collect();
    vec![
        Figure::new(
            "coherence",
            FigureKind::Coherence,
            "Multiple coherence per output",
            caption,
            panels,
            no.min(GRID_COLUMNS),
        )
        .with_grid(Grid::default(), 120),
        Figure::new(
            "condition",
            FigureKind::Coherence,
            "Conditioning of the identification",
            "Condition number of the drive cross-spectral matrix per line (1 for a single drive).",
            vec![Panel::Line(pk)],
            1,
        ),
    ]
}

/// The minimum and median multiple coherence per output over the lines `inb` of
/// `band`.
fn coherence_table(f: &FrfFile, inb: &[usize], band: (f64, f64)) -> Table {
    let rows = f
        .coherence
        .iter()
        .enumerate()
        .filter_map(|(o, c)| {
            let v = in_band_sorted(c, inb);
            (!v.is_empty()).then(|| {
                vec![
                    f.outputs.get(o).cloned().unwrap_or_default(),
                    fmt_sig(v[0], 4),
                    fmt_sig(v[v.len() / 2], 4),
                ]
            })
        })
        .collect();
    Table {
        caption: format!(
            "Identification in the band {}-{} Hz",
            fmt_sig(band.0, 3),
            fmt_sig(band.1, 4)
        ),
        header: vec![
            "output".into(),
            "min coherence".into(),
            "median coherence".into(),
        ],
        rows,
    }
}

/// The median ordinary coherence in the band (lines `inb`) per output (rows) and drive
/// (columns): which drive explains how much of each output. `None` for a single drive
/// (it equals the multiple coherence) or a file without per-pair coherence.
fn pair_coherence_table(f: &FrfFile, inb: &[usize]) -> Option<Table> {
    let pairs = f.ordinary_coherence.as_ref()?;
    if f.inputs.len() < 2 {
        return None;
    }
    let median = |c: &[f64]| {
        let mut v: Vec<f64> = inb.iter().filter_map(|&l| c.get(l).copied()).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let mut header = vec!["output".to_string()];
    header.extend(f.inputs.iter().cloned());
    let rows = f
        .outputs
        .iter()
        .zip(pairs)
        .map(|(o, row)| {
            let mut r = vec![o.clone()];
            r.extend(
                row.iter()
                    .map(|c| median(c).map_or("-".into(), |m| format!("{m:.3}"))),
            );
            r
        })
        .collect();
    Some(Table {
        caption: "Median ordinary coherence in the band per output (rows) and drive \
                  (columns): with uncorrelated SI drives (all but si.refine's), the share of \
                  the output's power each drive explains; each share reads high by about \
                  (1 - share)/n for n averages, so a drive that explains nothing reads about 1/n"
            .into(),
        header,
        rows,
    })
}

/// Up to this many outputs share one coherence panel; more get one panel each.
const FEW_OUTPUTS: usize = 4;
/// Columns of a grid of per-output panels.
const GRID_COLUMNS: usize = 6;
/// A term's phase is drawn where its |H| is at least this fraction of the largest
/// |H| of its output at that line.
const PHASE_FLOOR: f64 = 0.01;
/// Heights of an FRF grid's magnitude and phase rows, px.
const MAG_ROW: u32 = 130;
const PHASE_ROW: u32 = 80;

/// The unit of `|H|` per (output, input): output DOF unit over drive DOF unit (SI, as
/// the FRF is stored), `None` where unknown.
fn frf_units(f: &FrfFile, ctx: &Ctx, space: Option<&ControlSpace>) -> Vec<Vec<Option<String>>> {
    let out_unit = |o: &str| -> Option<String> {
        ctx.dofs
            .iter()
            .position(|d| d == o)
            .and_then(|i| ctx.units.get(i).cloned())
    };
    let in_unit = |i: &str| -> Option<String> {
        let sp = space?;
        sp.drive_dof_index(i)
            .map(|k| sp.drive_dof_unit(k).to_string())
    };
    f.outputs
        .iter()
        .map(|o| {
            f.inputs
                .iter()
                .map(|i| Some(format!("{}/{}", out_unit(o)?, in_unit(i)?)))
                .collect()
        })
        .collect()
}

/// The FRF matrix as small multiples: per output a magnitude row and a phase row (a
/// Bode pair), one column per input, the rows' y ranges and the columns' x range
/// shared, so a 6 x 12 matrix reads as 24 rows of 6 panels.
fn frf_grid(
    f: &FrfFile,
    n_h: usize,
    units: &[Vec<Option<String>>],
    xa: impl Fn() -> Axis,
    shade: &[(f64, f64)],
) -> Figure {
    let (no, ni) = (f.outputs.len(), f.inputs.len());
    let fr = f.freq[..n_h].to_vec();
    let mut panels = Vec::with_capacity(2 * no * ni);
    let mut grid = Grid {
        col_labels: f.inputs.clone(),
        ..Default::default()
    };
    for (o, row_units) in units.iter().enumerate().take(no) {
        // One unit for the row's axis label when every drive has the same.
        let unit = row_units
            .first()
            .cloned()
            .flatten()
            .filter(|u| row_units.iter().all(|v| v.as_deref() == Some(u.as_str())));
        let mag_label = unit.map_or("|H|".to_string(), |u| format!("|H| [{u}]"));
        let mut mags = Vec::with_capacity(ni);
        let mut phases = Vec::with_capacity(ni);
        let mag = |i: usize, l: usize| f.h_re[o][i][l].hypot(f.h_im[o][i][l]);
        // The largest |H| of the output's row per line: a term far under it is the
        // estimate's noise floor, whose phase is noise and only hides the others.
        let row_max: Vec<f64> = (0..n_h)
            .map(|l| (0..ni).map(|i| mag(i, l)).fold(0.0, f64::max))
            .collect();
        for i in 0..ni {
            let (re, im) = (&f.h_re[o][i], &f.h_im[o][i]);
            let m: Vec<f64> = (0..n_h).map(|l| mag(i, l)).collect();
            let p: Vec<f64> = (0..n_h)
                .map(|l| {
                    if m[l] >= PHASE_FLOOR * row_max[l] {
                        im[l].atan2(re[l]).to_degrees()
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            // The direct term (a drive on the DOF of its name) stands out.
            let (c, w) = if f.outputs[o] == f.inputs[i] {
                (palette::LAST, 2)
            } else {
                (palette::TARGET, 1)
            };
            let mut pm = LinePanel::new(
                "",
                xa(),
                Axis::log(mag_label.clone()),
                vec![Series::line("", fr.clone(), m, c).width(w)],
            );
            pm.shade_x = shade.to_vec();
            pm.legend = LegendPos::None;
            let mut pp = LinePanel::new(
                "",
                xa(),
                Axis::linear("Phase [deg]").with_range(-180.0, 180.0),
                vec![Series::line("", fr.clone(), p, c).width(w)],
            );
            pp.shade_x = shade.to_vec();
            pp.legend = LegendPos::None;
            mags.push(Panel::Line(pm));
            phases.push(Panel::Line(pp));
        }
        panels.extend(mags);
        panels.extend(phases);
        grid.row_labels.push(f.outputs[o].clone());
        grid.row_labels.push(format!("{} phase", f.outputs[o]));
        grid.row_heights.push(MAG_ROW);
        grid.row_heights.push(PHASE_ROW);
    }
    Figure::new(
        "frf",
        FigureKind::Frf,
        format!("Identified FRF matrix ({no} outputs x {ni} drives)"),
        format!(
            "H1 estimate ({} averages) from the identification run, up to 1.5 times the band's \
             upper limit: one column per drive, per output a magnitude row and a phase row (drawn \
             where |H| is at least 1 % of the row's largest, elsewhere it is noise); the panels \
             of a row share their scale. Red: a drive on the DOF of its own name. Grey: \
             outside the band.",
            f.averages
        ),
        panels,
        ni,
    )
    .with_grid(grid, MAG_ROW)
}
