//! The drive section: drive peaks against the limits.

use twr_core::metrics::peak;
use twr_core::Signals;

use super::config::CfgView;
use super::files::Update;
use crate::format::fmt_sig;
use crate::model::{
    palette, Axis, BarPanel, BarSeries, Figure, FigureKind, HLine, LegendPos, LinePanel, Panel,
    Rgb, Section, Series, Table,
};

/// Peak |x|, peak |dx/dt|, peak |d2x/dt2| of each channel (SI).
pub(super) fn peaks(s: &Signals) -> Vec<[f64; 3]> {
    let fs = s.fs();
    s.data()
        .iter()
        .map(|x| {
            let v = x
                .windows(2)
                .map(|w| ((w[1] - w[0]) * fs).abs())
                .fold(0.0, f64::max);
            let a = x
                .windows(3)
                .map(|w| ((w[2] - 2.0 * w[1] + w[0]) * fs * fs).abs())
                .fold(0.0, f64::max);
            [peak(x), v, a]
        })
        .collect()
}

/// A drive quantity whose peaks are shown: its key in `limits.*`, the panel title,
/// the display unit and the factor from SI to it.
struct Quantity {
    name: &'static str,
    title: &'static str,
    unit: &'static str,
    k: f64,
}

/// Displacement, velocity and acceleration, in the order of [`peaks`].
const QUANTITIES: [Quantity; 3] = [
    Quantity {
        name: "displacement",
        title: "Peak |drive|",
        unit: "mm",
        k: 1e3,
    },
    Quantity {
        name: "velocity",
        title: "Peak |drive velocity|",
        unit: "mm/s",
        k: 1e3,
    },
    Quantity {
        name: "acceleration",
        title: "Peak |drive acceleration|",
        unit: "m/s\u{b2}",
        k: 1.0,
    },
];

/// The drive section: the peaks of the SI's and every update's drive against the
/// configured limits.
pub(super) fn drive_section(cv: &CfgView, si: Option<&Signals>, updates: &[Update]) -> Section {
    let mut sec = Section {
        title: "Drive".into(),
        ..Default::default()
    };
    let drives: Vec<(String, &Signals)> = si
        .map(|s| ("SI".to_string(), s))
        .into_iter()
        .chain(updates.iter().filter_map(|u| {
            u.drive
                .as_ref()
                .map(|d| (format!("update {}", u.number), d))
        }))
        .collect();
    let Some((_, first)) = drives.first() else {
        sec.text.push("No drive file in the session.".into());
        return sec;
    };
    let peaks = Peaks {
        chans: first.names().to_vec(),
        pk: drives.iter().map(|(l, s)| (l.clone(), peaks(s))).collect(),
        with_si: si.is_some(),
        numbers: updates
            .iter()
            .filter(|u| u.drive.is_some())
            .map(|u| u.number as f64)
            .collect(),
    };
    let mut panels = Vec::new();
    for (q, quantity) in QUANTITIES.iter().enumerate() {
        let limit = cv.limits[q].1;
        if q > 0 && limit.is_none() {
            continue;
        }
        panels.push(Panel::Bars(peaks.bars(q, quantity, limit)));
        panels.extend(peaks.per_update(q, quantity, limit).map(Panel::Line));
    }
    let lim = cv.limits[0]
        .1
        .map_or("none".into(), |l| format!("{} mm", fmt_sig(l * 1e3, 4)));
    sec.text.push(format!(
        "Displacement limit: {lim} (velocity and acceleration shown where limited)."
    ));
    sec.tables.push(peaks.table());
    sec.figures.push(Figure::new(
        "drive_peaks",
        FigureKind::DrivePeaks,
        "Drive peaks against the limits",
        "Peak absolute value of each drive channel for the identification, the first and the last update, \
         and per update, with the configured limit.",
        panels,
        2,
    ));
    sec
}

/// The peaks of the session's drives.
struct Peaks {
    /// The drive channels.
    chans: Vec<String>,
    /// Per drive (the SI's first, if any, then the updates'): its label and [`peaks`].
    pk: Vec<(String, Vec<[f64; 3]>)>,
    /// The first drive is the SI's.
    with_si: bool,
    /// The numbers of the updates with a drive.
    numbers: Vec<f64>,
}

impl Peaks {
    /// The drives of the bars: the SI's, the first update's and the last update's
    /// (those there are), each with its colour.
    fn chosen(&self) -> Vec<(usize, Rgb)> {
        let first_update = usize::from(self.with_si);
        let nu = self.pk.len() - first_update;
        let mut out = Vec::new();
        if self.with_si {
            out.push((0, palette::SI));
        }
        if nu > 0 {
            out.push((first_update, palette::FIRST));
        }
        if nu > 1 {
            out.push((self.pk.len() - 1, palette::LAST));
        }
        out
    }

    /// Bars of quantity `q` per drive channel for the SI, first and last update,
    /// against the limit (SI).
    fn bars(&self, q: usize, quantity: &Quantity, limit: Option<f64>) -> BarPanel {
        let Quantity {
            name,
            title,
            unit,
            k,
            ..
        } = quantity;
        let n = self.chans.len();
        let series = self
            .chosen()
            .into_iter()
            .map(|(c, color)| BarSeries {
                label: self.pk[c].0.clone(),
                values: (0..n)
                    .map(|ch| self.pk[c].1.get(ch).map(|p| p[q] * k))
                    .collect(),
                marked: vec![false; n],
                color,
            })
            .collect();
        let mut p = BarPanel {
            title: format!("{title} per drive channel"),
            categories: self.chans.clone(),
            x_label: "Drive channel".into(),
            y: Axis::linear(format!("Peak {name} [{unit}]")),
            series,
            hlines: vec![],
            mark_note: String::new(),
            legend: LegendPos::Top,
        };
        if let Some(l) = limit {
            p.hlines.push(HLine::limit(
                l * k,
                format!("limit {} {unit}", fmt_sig(l * k, 4)),
            ));
        }
        p
    }

    /// Peaks of quantity `q` against the update number, a curve per channel; `None`
    /// with fewer than two updates.
    fn per_update(&self, q: usize, quantity: &Quantity, limit: Option<f64>) -> Option<LinePanel> {
        let upd = &self.pk[usize::from(self.with_si)..];
        if upd.len() <= 1 {
            return None;
        }
        let Quantity {
            name,
            title,
            unit,
            k,
            ..
        } = quantity;
        let s = (0..self.chans.len())
            .map(|ch| {
                Series::line(
                    &self.chans[ch],
                    self.numbers.clone(),
                    upd.iter()
                        .map(|(_, p)| p.get(ch).map_or(f64::NAN, |p| p[q] * k))
                        .collect(),
                    palette::cycle(ch),
                )
                .width(2)
                .with_markers()
            })
            .collect();
        let mut lp = LinePanel::new(
            format!("{title} per update"),
            Axis::linear("Update number").integer(),
            Axis::linear(format!("Peak {name} [{unit}]")),
            s,
        );
        if let Some(l) = limit {
            lp.hlines.push(HLine::limit(l * k, "limit"));
        }
        Some(lp)
    }

    /// The displacement peak of every drive and channel, mm.
    fn table(&self) -> Table {
        let mut header = vec!["drive".to_string()];
        header.extend(self.chans.iter().map(|c| format!("{c} peak [mm]")));
        let rows = self
            .pk
            .iter()
            .map(|(l, p)| {
                let mut row = vec![l.clone()];
                row.extend(p.iter().map(|p| fmt_sig(p[0] * 1e3, 4)));
                row
            })
            .collect();
        Table {
            caption: "Drive peaks".into(),
            header,
            rows,
        }
    }
}
