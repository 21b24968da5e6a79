//! The drive section: drive peaks against the limits.

use twr_core::metrics::peak;
use twr_core::Signals;

use super::config::CfgView;
use super::files::Update;
use super::metrics::fmt_sig;
use crate::model::{
    palette, Axis, BarPanel, BarSeries, Figure, FigureKind, HLine, LegendPos, LinePanel, Panel,
    Section, Series, Table,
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
    let chans: Vec<String> = first.names().to_vec();
    let pk: Vec<(String, Vec<[f64; 3]>)> =
        drives.iter().map(|(l, s)| (l.clone(), peaks(s))).collect();
    let quantities = [
        ("displacement", "Peak |drive|", "mm", 1e3),
        ("velocity", "Peak |drive velocity|", "mm/s", 1e3),
        (
            "acceleration",
            "Peak |drive acceleration|",
            "m/s\u{b2}",
            1.0,
        ),
    ];
    let mut panels = Vec::new();
    // Bars: SI, first update and last update per channel, against the limit.
    let mut chosen: Vec<usize> = Vec::new();
    if si.is_some() {
        chosen.push(0);
    }
    let nu = pk.len() - usize::from(si.is_some());
    if nu > 0 {
        chosen.push(usize::from(si.is_some()));
    }
    if nu > 1 {
        chosen.push(pk.len() - 1);
    }
    for (q, (qname, title, unit, k)) in quantities.iter().enumerate() {
        let limit = cv.limits[q].1;
        if q > 0 && limit.is_none() {
            continue;
        }
        let series = chosen
            .iter()
            .enumerate()
            .map(|(j, &c)| BarSeries {
                label: pk[c].0.clone(),
                values: (0..chans.len())
                    .map(|ch| pk[c].1.get(ch).map(|p| p[q] * k))
                    .collect(),
                marked: vec![false; chans.len()],
                color: [palette::SI, palette::FIRST, palette::LAST]
                    [if si.is_some() { j } else { j + 1 }],
            })
            .collect();
        let mut p = BarPanel {
            title: format!("{title} per drive channel"),
            categories: chans.clone(),
            x_label: "Drive channel".into(),
            y: Axis::linear(format!("Peak {qname} [{unit}]")),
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
        panels.push(Panel::Bars(p));
        // Peaks against update number.
        let upd: Vec<&(String, Vec<[f64; 3]>)> =
            pk.iter().skip(usize::from(si.is_some())).collect();
        if upd.len() > 1 {
            let xs: Vec<f64> = updates
                .iter()
                .filter(|u| u.drive.is_some())
                .map(|u| u.number as f64)
                .collect();
            let s = (0..chans.len())
                .map(|ch| {
                    Series::line(
                        &chans[ch],
                        xs.clone(),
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
                Axis::linear(format!("Peak {qname} [{unit}]")),
                s,
            );
            if let Some(l) = limit {
                lp.hlines.push(HLine::limit(l * k, "limit"));
            }
            panels.push(Panel::Line(lp));
        }
    }
    let mut t = Table {
        caption: "Drive peaks".into(),
        header: vec!["drive".into()],
        rows: vec![],
    };
    for c in &chans {
        t.header.push(format!("{c} peak [mm]"));
    }
    for (l, p) in &pk {
        let mut row = vec![l.clone()];
        row.extend(p.iter().map(|p| fmt_sig(p[0] * 1e3, 4)));
        t.rows.push(row);
    }
    let lim = cv.limits[0]
        .1
        .map_or("none".into(), |l| format!("{} mm", fmt_sig(l * 1e3, 4)));
    sec.text.push(format!(
        "Displacement limit: {lim} (velocity and acceleration shown where limited)."
    ));
    sec.tables.push(t);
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
