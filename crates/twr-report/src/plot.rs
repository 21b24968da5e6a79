//! Rendering of [`Figure`]s with plotters: SVG text (for inline HTML) and PNG files (for
//! slides). One drawing routine serves both backends.
//!
//! Log axes are drawn on linear coordinates of `log10(value)` with our own ticks
//! (1-2-5 per decade, or decades only over a wide range) and labels in plain numbers,
//! which reads better than plotters' own log ticks.

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::{
    BitMapBackend, Cartesian2d, ChartBuilder, ChartContext, Circle, Color, DrawingArea,
    DrawingAreaErrorKind, DrawingBackend, FontStyle, FontTransform, IntoDrawingArea, IntoFont,
    LineSeries, PathElement, RGBColor, Rectangle, SVGBackend, SeriesLabelPosition, Text, TextStyle,
    BLACK, WHITE,
};
use plotters::style::text_anchor::{self, VPos};
use std::path::Path;
use std::sync::OnceLock;

use crate::error::ReportError;
use crate::model::{
    Axis, BarPanel, BarSeries, Figure, Grid, HLine, LegendPos, LinePanel, Panel, Rgb,
};

/// The embedded font (DejaVu Sans, see `assets/DejaVu-LICENSE.txt`): plotters measures
/// text with it (no fontconfig); the PNG backend also draws with it.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn ensure_font() {
    static DONE: OnceLock<()> = OnceLock::new();
    DONE.get_or_init(|| {
        // The font is compiled in and known to parse; a failure would show as missing
        // text, never as a panic.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// Most points a line is drawn with; longer series are reduced to the min and max of
/// each of this many / 2 buckets, which keeps every peak visible.
const MAX_POINTS: usize = 4000;

fn color(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

fn err<E: std::fmt::Debug>(fig: &Figure) -> impl Fn(E) -> ReportError + '_ {
    move |e| ReportError::Plot {
        figure: fig.id.clone(),
        message: format!("{e:?}"),
    }
}

/// Renders `fig` as an SVG document (with a `viewBox`, so it scales to its container).
pub fn figure_svg(fig: &Figure) -> Result<String, ReportError> {
    ensure_font();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, fig.size()).into_drawing_area();
        draw_figure(&root, fig, false)?;
        root.present().map_err(err(fig))?;
    }
    Ok(out)
}

/// Renders `fig` as a PNG file at `path` (size [`Figure::size`]).
pub fn write_figure_png(fig: &Figure, path: &Path) -> Result<(), ReportError> {
    ensure_font();
    let root = BitMapBackend::new(path, fig.size()).into_drawing_area();
    draw_figure(&root, fig, true)?;
    root.present().map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: format!("cannot write PNG: {e:?}"),
    })?;
    Ok(())
}

/// Renders `fig` as PNG bytes.
pub fn figure_png(fig: &Figure) -> Result<Vec<u8>, ReportError> {
    let dir = tempfile::tempdir().map_err(|e| ReportError::Io {
        path: "temporary folder".into(),
        message: e.to_string(),
    })?;
    let path = dir.path().join("figure.png");
    write_figure_png(fig, &path)?;
    std::fs::read(&path).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// `bitmap`: the raster backend, whose thick polylines get unbounded miter joins at
/// sharp turns (spikes on noisy curves): thick lines are drawn segment by segment there.
fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    bitmap: bool,
) -> Result<(), ReportError> {
    root.fill(&WHITE).map_err(err(fig))?;
    if let Some(g) = &fig.grid {
        if fig.panels.iter().any(|p| matches!(p, Panel::Bars(_))) {
            return Err(ReportError::Plot {
                figure: fig.id.clone(),
                message: "a grid of small multiples holds line panels only".into(),
            });
        }
        return draw_grid_figure(root, fig, g, bitmap).map_err(err(fig));
    }
    let cols = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let areas = root.split_evenly((rows, cols));
    for (panel, area) in fig.panels.iter().zip(areas.iter()) {
        match panel {
            Panel::Line(p) => draw_line_panel(area, p, bitmap).map_err(err(fig))?,
            Panel::Bars(p) => draw_bar_panel(area, p).map_err(err(fig))?,
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------
// Axes: ranges and ticks

/// A prepared axis: range and ticks in plot coordinates (log10 for log axes).
struct Prepared {
    lo: f64,
    hi: f64,
    log: bool,
    bold: Vec<f64>,
    light: Vec<f64>,
}

fn nice_step(span: f64, target: usize) -> f64 {
    let raw = span / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let n = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 2.5 {
        2.5
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    n * mag
}

/// Range of the data on an axis (plot coordinates), or `None` if there is none.
fn data_range(values: impl Iterator<Item = f64>, log: bool) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values {
        let v = if log {
            if v > 0.0 {
                v.log10()
            } else {
                continue;
            }
        } else {
            v
        };
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

fn prepare(axis: &Axis, data: Option<(f64, f64)>, pad: bool, ticks: usize) -> Prepared {
    prepare_floor(axis, data, pad, ticks, None)
}

/// [`prepare`] with the lowest decade (log10) a log axis must reach, if any.
fn prepare_floor(
    axis: &Axis,
    data: Option<(f64, f64)>,
    pad: bool,
    ticks: usize,
    floor: Option<f64>,
) -> Prepared {
    let (mut lo, mut hi) = match axis.range {
        Some((a, b)) if axis.log => (a.max(1e-300).log10(), b.max(1e-300).log10()),
        Some(r) => r,
        None => data.unwrap_or((0.0, 1.0)),
    };
    if axis.range.is_none() {
        if axis.log {
            // At most 7 decades under the largest value: the floor of a spectrum
            // outside its band says nothing and would squash the curves.
            lo = lo.max((hi - 7.0).min(floor.unwrap_or(f64::INFINITY)));
            if hi - lo < 0.3 {
                lo -= 0.15;
                hi += 0.15;
            }
            if pad {
                let span = hi - lo;
                lo -= 0.04 * span;
                hi += 0.04 * span;
            }
        } else {
            if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
                let d = if hi.abs() > 0.0 { 0.1 * hi.abs() } else { 1.0 };
                lo -= d;
                hi += d;
            }
            if pad {
                let span = hi - lo;
                lo -= 0.05 * span;
                hi += 0.05 * span;
            }
        }
    }
    if hi <= lo {
        hi = lo + 1.0;
    }
    let (bold, light) = if axis.log {
        log_ticks(lo, hi)
    } else if axis.range == Some((-180.0, 180.0)) {
        // A phase in degrees: ticks at the quadrants (a 1-2-5 step misses +-180).
        let q = if ticks >= 5 { 90.0 } else { 180.0 };
        let bold = (-2..=2)
            .map(|k| k as f64 * 90.0)
            .filter(|v| (v / q).fract() == 0.0)
            .collect();
        (bold, vec![-90.0, 90.0])
    } else {
        let mut step = nice_step(hi - lo, ticks);
        if axis.integer {
            step = step.max(1.0).round();
        }
        let mut b = Vec::new();
        let mut v = (lo / step).ceil() * step;
        while v <= hi + 1e-9 * step {
            b.push(if v.abs() < 1e-9 * step { 0.0 } else { v });
            v += step;
        }
        (b, Vec::new())
    };
    Prepared {
        lo,
        hi,
        log: axis.log,
        bold,
        light,
    }
}

/// Labelled and light ticks of a log axis over `[lo, hi]` decades (log10).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let span = hi - lo;
    let mantissas: &[f64] = if span <= 1.2 {
        &[1.0, 2.0, 3.0, 5.0]
    } else if span <= 3.5 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let every = if span > 7.0 { 2 } else { 1 };
    let (d0, d1) = (lo.floor() as i32, hi.ceil() as i32);
    let mut bold = Vec::new();
    let mut light = Vec::new();
    for d in d0..=d1 {
        for m in 1..10 {
            let v = (m as f64).log10() + d as f64;
            if v < lo - 1e-9 || v > hi + 1e-9 {
                continue;
            }
            if mantissas.contains(&(m as f64)) && (m != 1 || d.rem_euclid(every) == 0) {
                bold.push(v);
            } else {
                light.push(v);
            }
        }
    }
    (bold, light)
}

/// A number as an axis label: plain up to 4 significant digits, scientific when
/// very large or small.
pub fn format_number(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let e = a.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        if (m.abs() - 1.0).abs() < 1e-6 {
            return format!("{}1e{e}", if v < 0.0 { "-" } else { "" });
        }
        return format!("{}e{e}", trim(format!("{m:.2}")));
    }
    let digits = (3 - a.log10().floor() as i32).clamp(0, 6) as usize;
    trim(format!("{v:.digits$}"))
}

fn trim(s: String) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

impl Prepared {
    /// The axis as plotters' coordinate, with these ticks.
    fn ticked(&self) -> TickedAxis {
        TickedAxis::new(self.lo, self.hi, self.bold.clone(), self.light.clone())
    }

    fn to_plot(&self, v: f64) -> Option<f64> {
        if self.log {
            (v > 0.0).then(|| v.log10())
        } else {
            v.is_finite().then_some(v)
        }
    }
    fn label(&self, v: f64) -> String {
        if self.log {
            format_number(10f64.powf(v))
        } else {
            format_number(v)
        }
    }
}

/// Splits a series into runs of valid points (plot coordinates), reducing long runs.
fn segments(x: &[f64], y: &[f64], ax: &Prepared, ay: &Prepared) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur = Vec::new();
    for (&xv, &yv) in x.iter().zip(y) {
        // On a log axis a value under the floor breaks the line (a spectrum's floor
        // outside its band means nothing); elsewhere far outliers are clamped.
        let py = ay
            .to_plot(yv)
            .filter(|&py| !ay.log || py >= ay.lo - 0.02 * (ay.hi - ay.lo));
        match (ax.to_plot(xv), py) {
            (Some(px), Some(py)) => cur.push((
                px,
                py.clamp(
                    ay.lo - 10.0 * (ay.hi - ay.lo),
                    ay.hi + 10.0 * (ay.hi - ay.lo),
                ),
            )),
            _ => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out.into_iter().map(|s| reduce(s, ax)).collect()
}

/// Min/max reduction of a long run (x increasing) to about [`MAX_POINTS`] points.
fn reduce(s: Vec<(f64, f64)>, ax: &Prepared) -> Vec<(f64, f64)> {
    if s.len() <= MAX_POINTS {
        return s;
    }
    let buckets = MAX_POINTS / 2;
    let w = (ax.hi - ax.lo) / buckets as f64;
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    let mut i = 0;
    while i < s.len() {
        let b = ((s[i].0 - ax.lo) / w).floor();
        let mut j = i;
        let (mut imin, mut imax) = (i, i);
        while j < s.len() && ((s[j].0 - ax.lo) / w).floor() == b {
            if s[j].1 < s[imin].1 {
                imin = j;
            }
            if s[j].1 > s[imax].1 {
                imax = j;
            }
            j += 1;
        }
        let (a, c) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push(s[a]);
        if c != a {
            out.push(s[c]);
        }
        i = j.max(i + 1);
    }
    out
}

/// A linear f64 axis with our own bold (labelled) and light grid points.
struct TickedAxis {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl TickedAxis {
    fn new(lo: f64, hi: f64, bold: Vec<f64>, light: Vec<f64>) -> Self {
        Self {
            inner: (lo..hi).into(),
            bold,
            light,
        }
    }
}

impl Ranged for TickedAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;
    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }
    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }
    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

fn legend_pos(p: LegendPos) -> Option<SeriesLabelPosition> {
    match p {
        LegendPos::Top => None,
        LegendPos::UpperRight => Some(SeriesLabelPosition::UpperRight),
        LegendPos::UpperLeft => Some(SeriesLabelPosition::UpperLeft),
        LegendPos::LowerLeft => Some(SeriesLabelPosition::LowerLeft),
        LegendPos::LowerRight => Some(SeriesLabelPosition::LowerRight),
        LegendPos::None => None,
    }
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Mark {
    Line(u32),
    Block,
}

/// Draws the title and (for [`LegendPos::Top`]) a legend row under it at the top of
/// `area`; returns the area left for the chart.
fn header<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    entries: &[(String, RGBColor, Mark)],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = area.dim_in_pixel();
    let font: TextStyle = (FAMILY, 12).into_font().color(&BLACK);
    // Lay the entries out in rows that fit the width (from the plot area's left edge).
    let x0 = 82i32;
    let avail = w as i32 - x0 - 16;
    let mut rows: Vec<Vec<(i32, usize)>> = vec![vec![]];
    let mut x = 0;
    for (k, (label, _, _)) in entries.iter().enumerate() {
        let (tw, _) = area.estimate_text_size(label, &font)?;
        let ew = 24 + tw as i32 + 18;
        if x > 0 && x + ew > avail {
            rows.push(vec![]);
            x = 0;
        }
        rows.last_mut().expect("a row").push((x, k));
        x += ew;
    }
    let n_rows = if entries.is_empty() {
        0
    } else {
        rows.len() as u32
    };
    let h = 26 + 17 * n_rows + if n_rows > 0 { 2 } else { 0 };
    let (top, rest) = area.split_vertically(h);
    let t = title_font().pos(text_anchor::Pos::new(
        text_anchor::HPos::Center,
        text_anchor::VPos::Top,
    ));
    top.draw(&Text::new(title.to_string(), (w as i32 / 2, 5), t))?;
    let lf = font.pos(text_anchor::Pos::new(
        text_anchor::HPos::Left,
        text_anchor::VPos::Center,
    ));
    for (r, row) in rows.iter().enumerate() {
        let y = 26 + 17 * r as i32 + 8;
        for &(x, k) in row {
            let (label, c, mark) = &entries[k];
            let x = x0 + x;
            match *mark {
                Mark::Line(wd) => top.draw(&PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    c.stroke_width(wd.max(2)),
                ))?,
                Mark::Block => top.draw(&Rectangle::new(
                    [(x + 3, y - 5), (x + 17, y + 5)],
                    c.filled(),
                ))?,
            }
            top.draw(&Text::new(label.clone(), (x + 24, y), lf.clone()))?;
        }
    }
    Ok(rest)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn title_font() -> TextStyle<'static> {
    (FAMILY, 17)
        .into_font()
        .style(FontStyle::Normal)
        .color(&BLACK)
}

/// The x axis of line panels drawn on one range (one panel, or a column of a grid).
fn x_prepared(axis: &Axis, panels: &[&LinePanel], ticks: usize) -> Prepared {
    let dx = data_range(
        panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.x.iter().cloned())),
        axis.log,
    );
    prepare(axis, dx, false, ticks)
}

/// The y axis of line panels drawn on one range (one panel, or a row of a grid).
fn y_prepared(axis: &Axis, panels: &[&LinePanel], ticks: usize) -> Prepared {
    let dy = data_range(
        panels.iter().flat_map(|p| {
            p.series
                .iter()
                .flat_map(|s| s.y.iter().cloned())
                .chain(p.hlines.iter().map(|h| h.y))
        }),
        axis.log,
    );
    // A log axis spans at most 7 decades under the largest value, but reaches down to
    // 6 decades under each curve's own peak, so a small curve (the pitch a 2-stage TWR
    // has removed) stays in view.
    let floor = if axis.log {
        panels
            .iter()
            .flat_map(|p| p.series.iter())
            .filter_map(|s| data_range(s.y.iter().cloned(), true).map(|r| r.1 - 6.0))
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))))
    } else {
        None
    };
    prepare_floor(axis, dy, true, ticks, floor)
}

/// The same axis with labels at decades only (a narrow panel of a grid: 1-2-5 labels
/// would run into each other).
fn decades_only(mut a: Prepared) -> Prepared {
    if a.log && a.bold.iter().filter(|v| v.fract().abs() < 1e-9).count() >= 2 {
        let (dec, rest): (Vec<f64>, Vec<f64>) =
            a.bold.iter().partition(|v| (*v - v.round()).abs() < 1e-9);
        a.bold = dec;
        a.light.extend(rest);
    }
    a
}

fn draw_line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &LinePanel,
    bitmap: bool,
) -> DrawResult<DB> {
    let ax = x_prepared(&p.x, &[p], 8);
    let ay = y_prepared(&p.y, &[p], 6);
    let entries: Vec<(String, RGBColor, Mark)> = if p.legend == LegendPos::Top {
        p.series
            .iter()
            .filter(|s| !s.label.is_empty() && s.n_finite() > 0)
            .map(|s| (s.label.clone(), color(s.color), Mark::Line(s.width)))
            .collect()
    } else {
        vec![]
    };
    let rest = header(area, &p.title, &entries)?;
    let mut chart = panel_chart(&rest, ax.ticked(), ay.ticked())?;
    let fx = |v: &f64| ax.label(*v);
    let fy = |v: &f64| ay.label(*v);
    let axes = MeshLabels {
        x_desc: &p.x.label,
        y_desc: &p.y.label,
        fx: &fx,
        fy: &fy,
        label_size: 12,
        x_mesh: true,
    };
    axes.draw(&mut chart)?;
    let any_label = draw_line_content(&mut chart, p, &ax, &ay, bitmap)?;
    if any_label {
        draw_legend(&mut chart, p.legend)?;
    }
    Ok(())
}

/// A panel's chart on `area`: its margins and tick label areas, the axes `xr`, `yr`.
fn panel_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    xr: TickedAxis,
    yr: TickedAxis,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    ChartBuilder::on(area)
        .margin(8)
        .margin_right(18)
        .x_label_area_size(46)
        .y_label_area_size(72)
        .build_cartesian_2d(xr, yr)
}

/// The chart of a panel: both axes ours ([`TickedAxis`]).
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<TickedAxis, TickedAxis>>;

/// The grid and tick labels of a panel's chart.
struct MeshLabels<'a> {
    x_desc: &'a str,
    y_desc: &'a str,
    fx: &'a dyn Fn(&f64) -> String,
    fy: &'a dyn Fn(&f64) -> String,
    /// Tick label size, px.
    label_size: u32,
    /// Vertical grid lines (off for bars).
    x_mesh: bool,
}

impl MeshLabels<'_> {
    fn draw<'a, DB: DrawingBackend + 'a>(&self, chart: &mut Chart<'a, DB>) -> DrawResult<DB> {
        let mut mesh = chart.configure_mesh();
        if !self.x_mesh {
            mesh.disable_x_mesh();
        }
        mesh.x_desc(self.x_desc)
            .y_desc(self.y_desc)
            .x_label_formatter(self.fx)
            .y_label_formatter(self.fy)
            .bold_line_style(BLACK.mix(0.16))
            .light_line_style(BLACK.mix(0.06))
            .axis_desc_style((FAMILY, 14))
            .label_style((FAMILY, self.label_size))
            .draw()
    }
}

/// The legend of the labelled curves or bars of `chart` in its corner `pos` (none
/// for [`LegendPos::Top`], drawn by [`header`], and [`LegendPos::None`]).
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pos: LegendPos,
) -> DrawResult<DB> {
    let Some(pos) = legend_pos(pos) else {
        return Ok(());
    };
    chart
        .configure_series_labels()
        .position(pos)
        .margin(8)
        .background_style(WHITE.mix(0.88))
        .border_style(BLACK.mix(0.35))
        .label_font((FAMILY, 12))
        .draw()
}

/// Draws the shades, reference lines and curves of `p` on a chart whose axes are `ax`,
/// `ay`; true if a curve carries a legend label.
fn draw_line_content<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<TickedAxis, TickedAxis>>,
    p: &LinePanel,
    ax: &Prepared,
    ay: &Prepared,
    bitmap: bool,
) -> Result<bool, DrawingAreaErrorKind<DB::ErrorType>> {
    // Shaded intervals and band limits first, under the curves.
    for &(a, b) in &p.shade_x {
        if let (Some(a), Some(b)) = (ax.to_plot(a), ax.to_plot(b)) {
            let (a, b) = (a.max(ax.lo), b.min(ax.hi));
            if b > a {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(a, ay.lo), (b, ay.hi)],
                    RGBColor(120, 120, 120).mix(0.14).filled(),
                )))?;
            }
        }
    }
    for &v in &p.vlines {
        if let Some(v) = ax.to_plot(v) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(v, ay.lo), (v, ay.hi)],
                RGBColor(90, 90, 90).stroke_width(1),
            )))?;
        }
    }
    for h in &p.hlines {
        draw_hline(chart, h, ax, ay)?;
    }
    let mut any_label = false;
    for s in &p.series {
        let style = color(s.color).stroke_width(s.width);
        let segs = segments(&s.x, &s.y, ax, ay);
        let mut labelled = false;
        for seg in &segs {
            let ann = if bitmap && s.width > 1 {
                chart.draw_series(
                    seg.windows(2)
                        .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                )?
            } else {
                chart.draw_series(LineSeries::new(seg.iter().cloned(), style))?
            };
            if !labelled && !s.label.is_empty() {
                let lw = s.width.max(2);
                ann.label(s.label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], style.stroke_width(lw))
                });
                labelled = true;
                any_label = true;
            }
            if s.markers {
                chart.draw_series(
                    seg.iter()
                        .map(|&(x, y)| Circle::new((x, y), 3, color(s.color).filled())),
                )?;
            }
        }
    }
    Ok(any_label)
}

/// Width of the y tick and axis label area left of a grid's first column, px.
const GRID_Y_AREA: u32 = 80;
/// Height of the x tick label area under a grid's bottom panels, px.
const GRID_X_TICKS: u32 = 22;

/// Draws a figure of small multiples ([`Grid`]): the panels of a row share their y
/// range, those of a column their x range; tick labels on the left column and the
/// bottom panel of each column only; one legend for the figure.
fn draw_grid_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    grid: &Grid,
    bitmap: bool,
) -> DrawResult<DB> {
    let panels: Vec<&LinePanel> = fig
        .panels
        .iter()
        .filter_map(|p| match p {
            Panel::Line(lp) => Some(lp),
            Panel::Bars(_) => None,
        })
        .collect();
    let cols = fig.columns.max(1);
    let rows = fig.rows();
    let (w, _) = root.dim_in_pixel();
    let rl = if grid.row_labels.is_empty() {
        0
    } else {
        Grid::ROW_LABEL_W as i32
    };
    let left = rl + GRID_Y_AREA as i32;
    let mut layout = GridLayout {
        left,
        cw: (w as i32 - left - 14) / cols as i32,
        top: Grid::LEGEND_H as i32,
        heights: (0..rows).map(|r| fig.row_height_of(r) as i32).collect(),
    };
    draw_grid_legend(root, &panels, left)?;
    if !grid.col_labels.is_empty() {
        let cf = (FAMILY, 14).into_font().color(&BLACK).pos(centre());
        for (c, l) in grid.col_labels.iter().enumerate().take(cols) {
            let cx = left + c as i32 * layout.cw + layout.cw / 2;
            root.draw(&Text::new(
                l.clone(),
                (cx, layout.top + Grid::COL_LABEL_H as i32 / 2),
                cf.clone(),
            ))?;
        }
        layout.top += Grid::COL_LABEL_H as i32;
    }
    let rot = (FAMILY, 13)
        .into_font()
        .transform(FontTransform::Rotate270)
        .color(&BLACK)
        .pos(centre());
    for (r, l) in grid.row_labels.iter().enumerate().take(rows) {
        root.draw(&Text::new(
            l.clone(),
            (rl / 2, layout.row_y(r) + layout.heights[r] / 2),
            rot.clone(),
        ))?;
    }
    let (row_axes, col_axes) = grid_axes(&panels, cols, &layout.heights);
    for (k, p) in panels.iter().enumerate() {
        let (r, c) = (k / cols, k % cols);
        let cell = GridCell {
            r,
            c,
            first_col: c == 0,
            bottom: k + cols >= panels.len(),
        };
        layout.draw_panel(root, p, (&col_axes[c], &row_axes[r]), &cell, bitmap)?;
    }
    if let Some(p) = panels.first() {
        let y = layout.top + layout.heights.iter().sum::<i32>() + GRID_X_TICKS as i32 + 14;
        root.draw(&Text::new(
            p.x.label.clone(),
            (left + cols as i32 * layout.cw / 2, y),
            (FAMILY, 14).into_font().color(&BLACK).pos(centre()),
        ))?;
    }
    Ok(())
}

/// Text anchored at its centre.
fn centre() -> text_anchor::Pos {
    text_anchor::Pos::new(text_anchor::HPos::Center, VPos::Center)
}

/// One legend for a grid figure, in a row above the panels from `left`: every
/// distinct labelled curve.
fn draw_grid_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[&LinePanel],
    left: i32,
) -> DrawResult<DB> {
    let mut entries: Vec<(String, RGBColor, Mark)> = Vec::new();
    for s in panels.iter().flat_map(|p| p.series.iter()) {
        if !s.label.is_empty() && !entries.iter().any(|(l, _, _)| *l == s.label) {
            entries.push((s.label.clone(), color(s.color), Mark::Line(s.width)));
        }
    }
    let small: TextStyle = (FAMILY, 12).into_font().color(&BLACK);
    let mut x = left;
    for (label, c, mark) in &entries {
        let y = Grid::LEGEND_H as i32 / 2;
        if let Mark::Line(wd) = *mark {
            root.draw(&PathElement::new(
                vec![(x, y), (x + 20, y)],
                c.stroke_width(wd.max(2)),
            ))?;
        }
        let lf = small.pos(text_anchor::Pos::new(text_anchor::HPos::Left, VPos::Center));
        root.draw(&Text::new(label.clone(), (x + 24, y), lf))?;
        let (tw, _) = root.estimate_text_size(label, &small)?;
        x += 24 + tw as i32 + 18;
    }
    Ok(())
}

/// The shared ranges of a grid: y per row (of its `heights`, px), x per column.
fn grid_axes(
    panels: &[&LinePanel],
    cols: usize,
    heights: &[i32],
) -> (Vec<Prepared>, Vec<Prepared>) {
    let row_axes = (0..heights.len())
        .map(|r| {
            let ps: Vec<&LinePanel> = panels.iter().skip(r * cols).take(cols).copied().collect();
            let ticks = (heights[r] / 45).clamp(2, 6) as usize;
            ps.first()
                .map(|p| decades_only(y_prepared(&p.y, &ps, ticks)))
                .unwrap_or_else(|| prepare(&Axis::linear(""), None, false, 2))
        })
        .collect();
    let col_axes = (0..cols)
        .map(|c| {
            let ps: Vec<&LinePanel> = panels.iter().skip(c).step_by(cols).copied().collect();
            ps.first()
                .map(|p| decades_only(x_prepared(&p.x, &ps, 4)))
                .unwrap_or_else(|| prepare(&Axis::linear(""), None, false, 2))
        })
        .collect();
    (row_axes, col_axes)
}

/// Where a grid's panels stand, px: from `left` (after the row labels and y tick
/// area), columns `cw` wide, rows from `top` (under the legend and column labels) of
/// their `heights`.
struct GridLayout {
    left: i32,
    cw: i32,
    top: i32,
    heights: Vec<i32>,
}

/// A panel's cell in a grid: row, column, and whether it carries the y tick labels
/// (first column) and the x tick labels (bottom of its column).
struct GridCell {
    r: usize,
    c: usize,
    first_col: bool,
    bottom: bool,
}

impl GridLayout {
    /// The top of row `r`.
    fn row_y(&self, r: usize) -> i32 {
        self.top + self.heights[..r].iter().sum::<i32>()
    }

    /// Draws panel `p` in its `cell` on the shared axes `(ax, ay)`: its title, its
    /// mesh (tick labels at the grid's edges), a frame and its content.
    fn draw_panel<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        p: &LinePanel,
        (ax, ay): (&Prepared, &Prepared),
        cell: &GridCell,
        bitmap: bool,
    ) -> DrawResult<DB> {
        let x0 = self.left + cell.c as i32 * self.cw;
        let y0 = self.row_y(cell.r);
        let title_h = if p.title.is_empty() { 0 } else { 16 };
        if title_h > 0 {
            let tf = (FAMILY, 12)
                .into_font()
                .color(&BLACK)
                .pos(text_anchor::Pos::new(text_anchor::HPos::Center, VPos::Top));
            root.draw(&Text::new(p.title.clone(), (x0 + self.cw / 2, y0 + 2), tf))?;
        }
        let (ya, xa) = (
            if cell.first_col {
                GRID_Y_AREA as i32
            } else {
                0
            },
            if cell.bottom { GRID_X_TICKS as i32 } else { 0 },
        );
        let area = root.clone().shrink(
            (x0 + 4 - ya, y0 + 3 + title_h),
            (self.cw - 8 + ya, self.heights[cell.r] - 6 - title_h + xa),
        );
        let mut chart = ChartBuilder::on(&area)
            .x_label_area_size(xa as u32)
            .y_label_area_size(ya as u32)
            .build_cartesian_2d(ax.ticked(), ay.ticked())?;
        let fx = |v: &f64| ax.label(*v);
        let fy = |v: &f64| ay.label(*v);
        let mut mesh = chart.configure_mesh();
        mesh.x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .bold_line_style(BLACK.mix(0.16))
            .light_line_style(BLACK.mix(0.06))
            .axis_desc_style((FAMILY, 12))
            .label_style((FAMILY, 11));
        if cell.first_col {
            mesh.y_desc(p.y.label.as_str());
        }
        mesh.draw()?;
        // The frame of the plot area: panels without tick labels still read as boxes.
        chart.draw_series(std::iter::once(Rectangle::new(
            [(ax.lo, ay.lo), (ax.hi, ay.hi)],
            BLACK.mix(0.45).stroke_width(1),
        )))?;
        draw_line_content(&mut chart, p, ax, ay, bitmap)?;
        Ok(())
    }
}

fn draw_hline<DB: DrawingBackend, X: Ranged<ValueType = f64>, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    h: &HLine,
    ax: &Prepared,
    ay: &Prepared,
) -> DrawResult<DB> {
    if let Some(y) = ay.to_plot(h.y) {
        if y < ay.lo || y > ay.hi {
            return Ok(());
        }
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(ax.lo, y), (ax.hi, y)],
            color(h.color).stroke_width(h.width.max(1)),
        )))?;
        if !h.label.is_empty() {
            let c = color(h.color);
            let style =
                TextStyle::from((FAMILY, 12).into_font())
                    .color(&c)
                    .pos(text_anchor::Pos::new(
                        text_anchor::HPos::Right,
                        text_anchor::VPos::Bottom,
                    ));
            chart.draw_series(std::iter::once(Text::new(
                h.label.clone(),
                (ax.hi - 0.01 * (ax.hi - ax.lo), y),
                style,
            )))?;
        }
    }
    Ok(())
}

fn draw_bar_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &BarPanel,
) -> DrawResult<DB> {
    let n = p.categories.len().max(1);
    let ay = bar_axis(p);
    let xr = TickedAxis::new(
        0.0,
        n as f64,
        (0..n).map(|i| i as f64 + 0.5).collect(),
        vec![],
    );
    let entries: Vec<(String, RGBColor, Mark)> = if p.legend == LegendPos::Top {
        p.series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| (s.label.clone(), color(s.color), Mark::Block))
            .collect()
    } else {
        vec![]
    };
    let rest = header(area, &p.title, &entries)?;
    let mut chart = panel_chart(&rest, xr, ay.ticked())?;
    let cats = p.categories.clone();
    let fx = move |v: &f64| cats.get(v.floor() as usize).cloned().unwrap_or_default();
    let fy = |v: &f64| ay.label(*v);
    let axes = MeshLabels {
        x_desc: &p.x_label,
        y_desc: &p.y.label,
        fx: &fx,
        fy: &fy,
        label_size: 13,
        x_mesh: false,
    };
    axes.draw(&mut chart)?;
    let bars = Bars {
        ay: &ay,
        base: if ay.log {
            ay.lo
        } else {
            0f64.clamp(ay.lo, ay.hi)
        },
        bar_w: 0.8 / p.series.len().max(1) as f64,
        mark_note: &p.mark_note,
    };
    for (si, s) in p.series.iter().enumerate() {
        bars.draw_series(&mut chart, si, s)?;
    }
    let ax = Prepared {
        lo: 0.0,
        hi: n as f64,
        log: false,
        bold: vec![],
        light: vec![],
    };
    for h in &p.hlines {
        draw_hline(&mut chart, h, &ax, &ay)?;
    }
    draw_legend(&mut chart, p.legend)
}

/// The y axis of a bar panel. Marked bars (e.g. diverged) may be huge: the range
/// follows the others (and the reference lines), and a marked bar over it is cut at
/// the top with its value written on it; a linear axis starts at zero.
fn bar_axis(p: &BarPanel) -> Prepared {
    let normal = p.series.iter().flat_map(|s| {
        s.values
            .iter()
            .zip(s.marked.iter().chain(std::iter::repeat(&false)))
            .filter(|(_, m)| !**m)
            .filter_map(|(v, _)| *v)
    });
    let mut dy = data_range(normal.chain(p.hlines.iter().map(|h| h.y)), p.y.log);
    if dy.is_none() {
        dy = data_range(
            p.series
                .iter()
                .flat_map(|s| s.values.iter().filter_map(|v| *v)),
            p.y.log,
        );
    }
    let mut yaxis = p.y.clone();
    if !yaxis.log && yaxis.range.is_none() {
        let hi = dy.map_or(1.0, |d| d.1.max(0.0));
        let lo = dy.map_or(0.0, |d| d.0.min(0.0));
        yaxis.range = Some((lo * 1.12, if hi > 0.0 { hi * 1.15 } else { 1.0 }));
    }
    prepare(&yaxis, dy, true, 6)
}

/// How a bar panel's bars are drawn: on the y axis `ay` from `base`, each `bar_w`
/// wide (a group of one bar per series fills 0.8 of a category), marked bars noted
/// with `mark_note`.
struct Bars<'a> {
    ay: &'a Prepared,
    base: f64,
    bar_w: f64,
    mark_note: &'a str,
}

impl Bars<'_> {
    /// The bars of series `s` (the `si`-th): one per category with a value, the
    /// first labelled for the legend.
    fn draw_series<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        si: usize,
        s: &BarSeries,
    ) -> DrawResult<DB> {
        let c = color(s.color);
        let mut labelled = false;
        for (ci, v) in s.values.iter().enumerate() {
            let Some(v) = *v else { continue };
            let Some(top) = self.ay.to_plot(v) else {
                continue;
            };
            let x0 = ci as f64 + 0.1 + si as f64 * self.bar_w;
            let x1 = x0 + self.bar_w * 0.92;
            let top_c = top.min(self.ay.hi);
            let marked = s.marked.get(ci).copied().unwrap_or(false);
            let fill = if marked {
                c.mix(0.35).filled()
            } else {
                c.filled()
            };
            let ann = chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, self.base), (x1, top_c)],
                fill,
            )))?;
            if !labelled && !s.label.is_empty() {
                ann.label(s.label.as_str()).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled())
                });
                labelled = true;
            }
            if marked {
                self.hatch(chart, c, (x0, x1), top_c)?;
            }
            let clipped = top > self.ay.hi;
            if clipped || marked {
                self.note(chart, v, (x0, x1), top_c, clipped, marked)?;
            }
        }
        Ok(())
    }

    /// Hatch: diagonal strokes over the pale bar `xs` up to `top`.
    fn hatch<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        c: RGBColor,
        (x0, x1): (f64, f64),
        top: f64,
    ) -> DrawResult<DB> {
        let h = (self.ay.hi - self.ay.lo) / 14.0;
        let mut y = self.base;
        while y < top {
            let y1 = (y + h).min(top);
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x0, y), (x1, y1)],
                c.stroke_width(1),
            )))?;
            y += h;
        }
        Ok(())
    }

    /// The note on bar `xs` of value `v`: its value where it is cut at the top
    /// (`clipped`), the mark note where `marked`.
    fn note<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        v: f64,
        (x0, x1): (f64, f64),
        top: f64,
        clipped: bool,
        marked: bool,
    ) -> DrawResult<DB> {
        let mut note = if clipped {
            format_number(v)
        } else {
            String::new()
        };
        if marked && !self.mark_note.is_empty() {
            if !note.is_empty() {
                note.push(' ');
            }
            note.push_str(self.mark_note);
        }
        let (ay, vpos) = (self.ay, if clipped { VPos::Top } else { VPos::Bottom });
        let y = if clipped {
            ay.hi - 0.02 * (ay.hi - ay.lo)
        } else {
            top
        };
        let style = TextStyle::from((FAMILY, 11).into_font())
            .color(&BLACK)
            .pos(text_anchor::Pos::new(text_anchor::HPos::Center, vpos));
        chart.draw_series(std::iter::once(Text::new(
            note,
            ((x0 + x1) / 2.0, y),
            style,
        )))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_format_compactly() {
        assert_eq!(format_number(0.0), "0");
        assert_eq!(format_number(1.0), "1");
        assert_eq!(format_number(20.0), "20");
        assert_eq!(format_number(0.5), "0.5");
        assert_eq!(format_number(-2.5), "-2.5");
        assert_eq!(format_number(1e-6), "1e-6");
        assert_eq!(format_number(2e-7), "2e-7");
        assert_eq!(format_number(123456.0), "1.23e5");
    }

    #[test]
    fn log_ticks_are_1_2_5_over_two_decades() {
        let (bold, light) = log_ticks(0.0, 2.0);
        let vals: Vec<f64> = bold
            .iter()
            .map(|v| (10f64.powf(*v) * 1e6).round() / 1e6)
            .collect();
        assert_eq!(vals, vec![1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]);
        assert_eq!(light.len(), 12); // 3, 4, 6, 7, 8, 9 in each of two decades
    }

    #[test]
    fn linear_ticks_are_nice() {
        let a = prepare(&Axis::linear("x"), Some((0.0, 9.3)), false, 6);
        assert_eq!(a.bold, vec![0.0, 2.0, 4.0, 6.0, 8.0]);
    }

    #[test]
    fn long_series_are_reduced_keeping_extremes() {
        let ax = Prepared {
            lo: 0.0,
            hi: 1.0,
            log: false,
            bold: vec![],
            light: vec![],
        };
        let mut s: Vec<(f64, f64)> = (0..100_000).map(|i| (i as f64 / 100_000.0, 0.0)).collect();
        s[54_321].1 = 7.0;
        let r = reduce(s, &ax);
        assert!(r.len() <= MAX_POINTS + 2, "{}", r.len());
        assert!(r.iter().any(|p| p.1 == 7.0));
    }
}
