//! The identification section: the FRF matrix, coherence and conditioning.

use super::files::{FrfJson, SpaceJson};
use super::metrics::{fmt_sig, shade_outside, Ctx};
use crate::model::{
    palette, Axis, Figure, FigureKind, LegendPos, LinePanel, Panel, Section, Series, Table,
};

pub(super) fn frf_section(f: &FrfJson, ctx: &Ctx, _space: Option<&SpaceJson>) -> Section {
    let mut sec = Section {
        title: "Identification".into(),
        ..Default::default()
    };
    let (no, ni) = (f.outputs.len(), f.inputs.len());
    let nl = f.freq.len();
    let ok = f.h_re.len() == no
        && f.h_im.len() == no
        && f.h_re
            .iter()
            .chain(&f.h_im)
            .all(|r| r.len() == ni && r.iter().all(|v| v.len() == nl));
    if !ok {
        sec.text.push(format!(
            "frf.json: arrays do not match {no} outputs x {ni} inputs x {nl} lines; not shown."
        ));
        return sec;
    }
    let band = ctx.band;
    let inb: Vec<usize> = (0..nl)
        .filter(|&l| f.freq[l] >= band.0 && f.freq[l] <= band.1)
        .collect();
    let fmin = f.freq.iter().cloned().find(|&v| v > 0.0).unwrap_or(0.1);
    let fmax = f.freq.last().cloned().unwrap_or(1.0);
    // Outside the SI band the drive has no energy and the estimate is noise: FRF
    // curves stop a little above the band.
    let f_hi = (1.5 * band.1).min(fmax);
    let xa_h = || Axis::log("Frequency [Hz]").with_range(fmin, f_hi);
    let xa = || Axis::log("Frequency [Hz]").with_range(fmin, fmax);
    let shade = shade_outside(band, fmax);
    let n_h = f.freq.iter().take_while(|&&v| v <= f_hi).count();
    let mut panels = Vec::new();
    for o in 0..no {
        let mut mag = Vec::new();
        let mut ph = Vec::new();
        for i in 0..ni {
            let c = palette::cycle(o * ni + i);
            let name = format!("H {}/{}", f.outputs[o], f.inputs[i]);
            let m: Vec<f64> = (0..n_h)
                .map(|l| f.h_re[o][i][l].hypot(f.h_im[o][i][l]))
                .collect();
            let p: Vec<f64> = (0..n_h)
                .map(|l| f.h_im[o][i][l].atan2(f.h_re[o][i][l]).to_degrees())
                .collect();
            let fr = f.freq[..n_h].to_vec();
            mag.push(Series::line(&name, fr.clone(), m, c).width(if o == i { 2 } else { 1 }));
            ph.push(Series::line(&name, fr, p, c).width(if o == i { 2 } else { 1 }));
        }
        let mut pm = LinePanel::new(
            format!("Magnitude, output {}", f.outputs[o]),
            xa_h(),
            Axis::log("|H| [output unit / input unit]"),
            mag,
        );
        pm.shade_x = shade.clone();
        let mut pp = LinePanel::new(
            format!("Phase, output {}", f.outputs[o]),
            xa_h(),
            Axis::linear("Phase [deg]").with_range(-180.0, 180.0),
            ph,
        );
        pp.shade_x = shade.clone();
        panels.push(Panel::Line(pm));
        panels.push(Panel::Line(pp));
    }
    sec.figures.push(Figure::new(
        "frf",
        FigureKind::Frf,
        "Identified FRF matrix",
        format!(
            "H1 estimate{} from the identification run, up to 1.5 times the band's upper limit; \
             diagonal terms thick. Grey: outside the band.",
            f.averages
                .map_or(String::new(), |a| format!(" ({a} averages)"))
        ),
        panels,
        2,
    ));
    let mut coh = Vec::new();
    for (o, c) in f.coherence.iter().enumerate() {
        if c.len() == nl {
            coh.push(
                Series::line(
                    f.outputs.get(o).cloned().unwrap_or_default(),
                    f.freq.clone(),
                    c.clone(),
                    palette::cycle(o),
                )
                .width(2),
            );
        }
    }
    let cond: Vec<f64> = f.condition.iter().map(|c| c.unwrap_or(f64::NAN)).collect();
    let mut pc = LinePanel::new(
        "Multiple coherence",
        xa(),
        Axis::linear("Coherence [-]").with_range(0.0, 1.05),
        coh,
    );
    pc.shade_x = shade.clone();
    let mut pk = LinePanel::new(
        "Condition number of Sxx",
        xa(),
        Axis::log("Condition number [-]"),
        if cond.len() == nl {
            vec![
                Series::line("cond(Sxx)", f.freq.clone(), cond.clone(), palette::cycle(4)).width(2),
            ]
        } else {
            vec![]
        },
    );
    pk.shade_x = shade;
    pk.legend = LegendPos::None;
    sec.figures.push(Figure::new(
        "coherence",
        FigureKind::Coherence,
        "Coherence and conditioning of the identification",
        "Multiple coherence per output DOF (1: the response is fully explained by the drives) and \
         the condition number of the drive cross-spectral matrix (1 for a single drive).",
        vec![Panel::Line(pc), Panel::Line(pk)],
        2,
    ));
    let mut t = Table {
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
        rows: vec![],
    };
    for (o, c) in f.coherence.iter().enumerate() {
        let mut v: Vec<f64> = inb
            .iter()
            .filter_map(|&l| c.get(l).copied())
            .filter(|x| x.is_finite())
            .collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            continue;
        }
        t.rows.push(vec![
            f.outputs.get(o).cloned().unwrap_or_default(),
            fmt_sig(v[0], 4),
            fmt_sig(v[v.len() / 2], 4),
        ]);
    }
    let mut cv: Vec<f64> = inb
        .iter()
        .filter_map(|&l| cond.get(l).copied())
        .filter(|x| x.is_finite())
        .collect();
    cv.sort_by(f64::total_cmp);
    if !cv.is_empty() {
        sec.text.push(format!(
            "Condition number of Sxx in the band: median {}, max {}.",
            fmt_sig(cv[cv.len() / 2], 4),
            fmt_sig(cv[cv.len() - 1], 4)
        ));
    }
    sec.tables.push(t);
    sec
}
