//! The report as plain data: figures made of panels (line plots, grouped bar charts),
//! tables and facts. Nothing here draws or reads a file; [`crate::plot`] renders a
//! [`Figure`] to SVG or PNG and [`crate::html`] writes a whole [`ReportData`] as HTML.
//!
//! Values are stored in the units the axes name (the loaders convert SI to display
//! units such as mm, see [`display_unit`]).

use crate::format::file_safe;

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// The report's colours by role (the paper's figure 1: blue target, green SI, red final).
pub mod palette {
    use super::Rgb;
    /// Target.
    pub const TARGET: Rgb = Rgb(31, 86, 184);
    /// Identification (SI) response.
    pub const SI: Rgb = Rgb(44, 160, 44);
    /// First update's response.
    pub const FIRST: Rgb = Rgb(255, 140, 0);
    /// Last update's response.
    pub const LAST: Rgb = Rgb(214, 39, 40);
    /// Error traces.
    pub const ERROR: Rgb = Rgb(90, 90, 90);
    /// Limits and reference lines.
    pub const LIMIT: Rgb = Rgb(200, 0, 0);
    /// Colours for series without a role, in order.
    pub const CYCLE: [Rgb; 8] = [
        Rgb(31, 86, 184),
        Rgb(214, 39, 40),
        Rgb(44, 160, 44),
        Rgb(255, 140, 0),
        Rgb(148, 103, 189),
        Rgb(23, 190, 207),
        Rgb(140, 86, 75),
        Rgb(227, 119, 194),
    ];
    /// The `i`-th cycle colour.
    pub fn cycle(i: usize) -> Rgb {
        CYCLE[i % CYCLE.len()]
    }
}

/// One axis of a panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Quantity and unit, e.g. `"Frequency [Hz]"`.
    pub label: String,
    /// Logarithmic (base 10) scale.
    pub log: bool,
    /// Fixed range (in axis units); `None`: from the data.
    pub range: Option<(f64, f64)>,
    /// Ticks at whole numbers only (update numbers).
    pub integer: bool,
}

impl Axis {
    /// A linear axis with a range from the data.
    pub fn linear(label: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            log: false,
            range: None,
            integer: false,
        }
    }
    /// A log axis with a range from the data.
    pub fn log(label: impl Into<String>) -> Self {
        Self {
            label: label.into(),
            log: true,
            range: None,
            integer: false,
        }
    }
    /// The same axis with ticks at whole numbers only.
    pub fn integer(mut self) -> Self {
        self.integer = true;
        self
    }
    /// The same axis with a fixed range.
    pub fn with_range(mut self, lo: f64, hi: f64) -> Self {
        self.range = Some((lo, hi));
        self
    }
}

/// A curve: `y(x)` in axis units.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates (non-finite values, and non-positive ones on a log axis, break the line).
    pub y: Vec<f64>,
    /// Colour.
    pub color: Rgb,
    /// Line width, px.
    pub width: u32,
    /// Draw a marker at each point (for short series such as errors per update).
    pub markers: bool,
}

impl Series {
    /// A line of width 1 without markers.
    pub fn line(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>, color: Rgb) -> Self {
        Self {
            label: label.into(),
            x,
            y,
            color,
            width: 1,
            markers: false,
        }
    }
    /// The same series with another width.
    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
    /// The same series with markers.
    pub fn with_markers(mut self) -> Self {
        self.markers = true;
        self
    }
    /// Number of points with finite coordinates.
    pub fn n_finite(&self) -> usize {
        self.x
            .iter()
            .zip(&self.y)
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .count()
    }
}

/// A horizontal reference line (a limit, a tolerance).
#[derive(Debug, Clone, PartialEq)]
pub struct HLine {
    /// Ordinate, axis units.
    pub y: f64,
    /// Label drawn at its right end.
    pub label: String,
    /// Colour.
    pub color: Rgb,
    /// Line width, px.
    pub width: u32,
}

impl HLine {
    /// A limit: red, 2 px.
    pub fn limit(y: f64, label: impl Into<String>) -> Self {
        Self {
            y,
            label: label.into(),
            color: palette::LIMIT,
            width: 2,
        }
    }
    /// A thin reference line.
    pub fn reference(y: f64, label: impl Into<String>, color: Rgb) -> Self {
        Self {
            y,
            label: label.into(),
            color,
            width: 1,
        }
    }
}

/// Where a panel's legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPos {
    /// A row under the title, outside the plot area (default): never hides data.
    #[default]
    Top,
    /// Upper right corner.
    UpperRight,
    /// Upper left corner.
    UpperLeft,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// No legend.
    None,
}

/// A line plot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePanel {
    /// Title above the panel.
    pub title: String,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Curves, drawn in order (the last on top).
    pub series: Vec<Series>,
    /// Shaded x-intervals (e.g. outside the control band), axis units.
    pub shade_x: Vec<(f64, f64)>,
    /// Vertical lines (e.g. band limits), axis units.
    pub vlines: Vec<f64>,
    /// Horizontal reference lines.
    pub hlines: Vec<HLine>,
    /// Legend position.
    pub legend: LegendPos,
}

impl LinePanel {
    /// A panel with series and nothing else.
    pub fn new(title: impl Into<String>, x: Axis, y: Axis, series: Vec<Series>) -> Self {
        Self {
            title: title.into(),
            x,
            y,
            series,
            shade_x: Vec::new(),
            vlines: Vec::new(),
            hlines: Vec::new(),
            legend: LegendPos::Top,
        }
    }
}

/// One series of a grouped bar chart: a value per category.
#[derive(Debug, Clone, PartialEq)]
pub struct BarSeries {
    /// Legend text.
    pub label: String,
    /// Value per category (`None`: no bar).
    pub values: Vec<Option<f64>>,
    /// Per category: mark this bar (e.g. the iteration diverged); drawn hatched with a
    /// note above it.
    pub marked: Vec<bool>,
    /// Colour.
    pub color: Rgb,
}

/// A grouped bar chart: categories along x, one bar per series in each group.
#[derive(Debug, Clone, PartialEq)]
pub struct BarPanel {
    /// Title above the panel.
    pub title: String,
    /// Category names (x axis groups).
    pub categories: Vec<String>,
    /// Label of the x axis.
    pub x_label: String,
    /// Vertical axis (linear or log).
    pub y: Axis,
    /// Series (bars within a group, in order).
    pub series: Vec<BarSeries>,
    /// Reference lines (e.g. a limit).
    pub hlines: Vec<HLine>,
    /// What a marked bar means, e.g. `"diverged"`.
    pub mark_note: String,
    /// Legend position.
    pub legend: LegendPos,
}

/// A panel of a figure.
#[derive(Debug, Clone, PartialEq)]
pub enum Panel {
    /// Curves.
    Line(LinePanel),
    /// Grouped bars.
    Bars(BarPanel),
}

impl Panel {
    /// The panel's title.
    pub fn title(&self) -> &str {
        match self {
            Panel::Line(p) => &p.title,
            Panel::Bars(p) => &p.title,
        }
    }
}

/// What a figure shows (the loaders' figure kinds; used for ids and tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FigureKind {
    /// Target against response ASD (paper figure 1).
    Spectra,
    /// ASD error in dB against frequency (paper figure 2).
    SpectralError,
    /// Error metrics against update number.
    Convergence,
    /// Time traces of controlled DOFs (paper figure 13).
    Traces,
    /// Time traces of the uncontrolled (or zero-target) DOFs.
    Uncontrolled,
    /// FRF magnitude and phase.
    Frf,
    /// Coherence and condition number of the identification.
    Coherence,
    /// Drive peaks against limits.
    DrivePeaks,
    /// Study: grouped bars of errors (paper figures 12 and 14).
    StudyBars,
    /// Anything else.
    Other,
}

/// The layout of a figure of small multiples (e.g. the FRF matrix: one panel per
/// (response, drive) pair): panels share their axes, the rows' y range and the
/// columns' x range, and only the outer panels carry tick labels; rows and columns are
/// labelled once at the left and at the top.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Grid {
    /// Label of each row of panels, drawn at its left (empty: none).
    pub row_labels: Vec<String>,
    /// Label of each column of panels, drawn above it (empty: none).
    pub col_labels: Vec<String>,
    /// Height of each row of panels, px (empty or short: the figure's `row_height`).
    pub row_heights: Vec<u32>,
}

impl Grid {
    /// Left band for the row labels, px.
    pub const ROW_LABEL_W: u32 = 26;
    /// Band above the panels for the column labels, px.
    pub const COL_LABEL_H: u32 = 24;
    /// Band above everything for the legend, px.
    pub const LEGEND_H: u32 = 24;
    /// Band under the panels for the x tick labels and the x axis label, px.
    pub const BOTTOM_H: u32 = 48;
}

/// A figure: one or more panels laid out on a grid, with a caption.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File-name-safe identifier (PNG export uses `ID.png`).
    pub id: String,
    /// What it shows.
    pub kind: FigureKind,
    /// Heading.
    pub title: String,
    /// Caption under it.
    pub caption: String,
    /// Panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
    /// Height of one row of panels, px.
    pub row_height: u32,
    /// Small multiples with shared axes (`None`: panels each with their own axes,
    /// title and legend).
    pub grid: Option<Grid>,
    /// Shown folded in the HTML page (one of many per-channel figures: the reader opens
    /// the channel wanted).
    pub collapsed: bool,
}

impl Figure {
    /// Width of a rendered figure, px.
    pub const WIDTH: u32 = 1200;

    /// A figure with `columns` panels per row of 340 px.
    pub fn new(
        id: impl Into<String>,
        kind: FigureKind,
        title: impl Into<String>,
        caption: impl Into<String>,
        panels: Vec<Panel>,
        columns: usize,
    ) -> Self {
        Self {
            id: id.into(),
            kind,
            title: title.into(),
            caption: caption.into(),
            panels,
            columns: columns.max(1),
            row_height: 340,
            grid: None,
            collapsed: false,
        }
    }

    /// The same figure as small multiples laid out by `grid`, rows `row_height` px
    /// high unless `grid.row_heights` says otherwise.
    pub fn with_grid(mut self, grid: Grid, row_height: u32) -> Self {
        self.grid = Some(grid);
        self.row_height = row_height;
        self
    }

    /// The same figure, folded in the HTML page.
    pub fn collapsed(mut self) -> Self {
        self.collapsed = true;
        self
    }

    /// Number of rows of panels.
    pub fn rows(&self) -> usize {
        self.panels.len().div_ceil(self.columns).max(1)
    }

    /// Height of row `r` of panels, px.
    pub fn row_height_of(&self, r: usize) -> u32 {
        self.grid
            .as_ref()
            .and_then(|g| g.row_heights.get(r).copied())
            .unwrap_or(self.row_height)
    }

    /// Rendered size, px.
    pub fn size(&self) -> (u32, u32) {
        let rows = self.rows();
        let panels: u32 = (0..rows).map(|r| self.row_height_of(r)).sum();
        let bands = self.grid.as_ref().map_or(0, |g| {
            Grid::LEGEND_H
                + Grid::BOTTOM_H
                + if g.col_labels.is_empty() {
                    0
                } else {
                    Grid::COL_LABEL_H
                }
        });
        (Self::WIDTH, panels + bands)
    }
}

/// A table of text cells.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// Caption above it.
    pub caption: String,
    /// Column headings.
    pub header: Vec<String>,
    /// Rows of cells (as printed).
    pub rows: Vec<Vec<String>>,
}

/// A section of the report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Section {
    /// Heading.
    pub title: String,
    /// Paragraphs before the figures.
    pub text: Vec<String>,
    /// Tables (before the figures).
    pub tables: Vec<Table>,
    /// Figures.
    pub figures: Vec<Figure>,
}

/// A whole report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportData {
    /// Title.
    pub title: String,
    /// Key facts for the header (configuration, rig, seed, versions, timings).
    pub facts: Vec<(String, String)>,
    /// Warnings shown prominently under the header (missing files, divergence, ...).
    pub warnings: Vec<String>,
    /// The sections.
    pub sections: Vec<Section>,
    /// Preformatted appendices `(title, text)`, e.g. the configuration file.
    pub appendix: Vec<(String, String)>,
}

impl ReportData {
    /// Every figure, in order.
    pub fn figures(&self) -> impl Iterator<Item = &Figure> {
        self.sections.iter().flat_map(|s| s.figures.iter())
    }
    /// Every table, in order.
    pub fn tables(&self) -> impl Iterator<Item = &Table> {
        self.sections.iter().flat_map(|s| s.tables.iter())
    }
}

/// The display unit of an SI unit and the factor from SI to it: `m` is shown in `mm`,
/// `rad` in `mrad`, `m/s` in `mm/s`; others as they are.
pub fn display_unit(si: &str) -> (f64, String) {
    match si {
        "m" => (1e3, "mm".into()),
        "rad" => (1e3, "mrad".into()),
        "m/s" => (1e3, "mm/s".into()),
        "" => (1.0, "-".into()),
        u => (1.0, u.to_string()),
    }
}
/// Up to this many DOFs share one figure of each per-channel kind; more get one folded
/// figure per DOF (a 12-channel figure of 24 panels cannot be read).
pub(crate) const FEW_DOFS: usize = 4;

/// The figures of per-DOF `panels` (index in `dofs`, panel) made like `proto`: one figure of
/// them all for a few DOFs; for more, one folded figure per DOF, its id and title
/// naming the DOF.
pub(crate) fn per_dof_figures(
    dofs: &[String],
    proto: Figure,
    panels: Vec<(usize, Panel)>,
) -> Vec<Figure> {
    if dofs.len() <= FEW_DOFS {
        let mut f = proto;
        f.panels = panels.into_iter().map(|(_, p)| p).collect();
        return vec![f];
    }
    let mut out: Vec<Figure> = Vec::new();
    for (i, p) in panels {
        match out.last_mut() {
            Some(f) if f.id == dof_id(&proto.id, &dofs[i]) => f.panels.push(p),
            _ => {
                let mut f = proto.clone();
                f.id = dof_id(&proto.id, &dofs[i]);
                f.title = format!("{}: {}", dofs[i], proto.title);
                f.panels = vec![p];
                out.push(f.collapsed());
            }
        }
    }
    for f in &mut out {
        f.columns = f.columns.min(f.panels.len()).max(1);
    }
    out
}

/// A file-name-safe figure id for DOF `dof` of figure `id`.
fn dof_id(id: &str, dof: &str) -> String {
    format!("{id}-{}", file_safe(dof))
}
