//! The time-trace section: controlled DOFs over a window (paper figure 13), the
//! uncontrolled and zero-target DOFs.

use super::files::Update;
use super::metrics::{fmt_sig, per_dof_figures, window_idx, Ctx};
use crate::model::{palette, Axis, Figure, FigureKind, LinePanel, Panel, Rgb, Section, Series};
use crate::ReportError;

pub(super) fn default_window(ctx: &Ctx) -> (f64, f64) {
    let dur = ctx.target.duration();
    let w = 2.0f64.min(dur);
    let i = (0..ctx.dofs.len())
        .find(|&i| !ctx.zero_target[i])
        .unwrap_or(0);
    // The largest peak away from the fades at the ends of the record.
    let x = ctx.target.channel(i);
    let (a0, a1) = (x.len() / 10, x.len() - x.len() / 10);
    let ipk = x[a0..a1]
        .iter()
        .enumerate()
        .fold(
            (0, 0.0),
            |(im, m), (k, v)| if v.abs() > m { (k, v.abs()) } else { (im, m) },
        )
        .0
        + a0;
    let c = ipk as f64 / ctx.fs;
    let a = (c - w / 2.0).clamp(0.0, (dur - w).max(0.0));
    (a, a + w)
}

pub(super) fn trace(
    ctx: &Ctx,
    i: usize,
    x: &[f64],
    w: (usize, usize),
    label: &str,
    color: Rgb,
    width: u32,
) -> Series {
    let (k, _) = ctx.unit(i);
    let (a, b) = (w.0.min(x.len()), w.1.min(x.len()));
    let t = (a..b).map(|n| n as f64 / ctx.fs).collect();
    let y = x[a..b].iter().map(|v| v * k).collect();
    Series::line(label, t, y, color).width(width)
}

pub(super) fn traces_section(
    ctx: &Ctx,
    controlled: &[bool],
    first: &Update,
    last: &Update,
    window: Option<(f64, f64)>,
) -> Result<Section, ReportError> {
    let mut sec = Section {
        title: "Time traces".into(),
        ..Default::default()
    };
    let win = window.unwrap_or_else(|| default_window(ctx));
    if win.1 <= win.0 || win.0.is_nan() || win.1.is_nan() {
        return Err(ReportError::Options(format!(
            "--window {}:{} s: the end must be after the start",
            win.0, win.1
        )));
    }
    let n = ctx.target.len();
    let w = window_idx(ctx.fs, n, win);
    if w.1 - w.0 < 2 {
        return Err(ReportError::Options(format!(
            "--window {}:{} s is outside the record (0 to {} s)",
            win.0,
            win.1,
            fmt_sig(ctx.target.duration(), 4)
        )));
    }
    let fr = first.response.as_ref().expect("played");
    let lr = last.response.as_ref().expect("played");
    let xa = || Axis::linear("Time [s]").with_range(win.0, win.1.min(ctx.target.duration()));
    let mut ctrl = Vec::new();
    let mut unc = Vec::new();
    for (i, d) in ctx.dofs.iter().enumerate() {
        let (_, u) = ctx.unit(i);
        let t = ctx.target.channel(i);
        let e = |r: &[f64]| -> Vec<f64> { t.iter().zip(r).map(|(a, b)| a - b).collect() };
        let same = first.number == last.number;
        let lbl_f = format!("update {}", first.number);
        let lbl_l = format!("update {} (last)", last.number);
        if controlled[i] && !ctx.zero_target[i] {
            let mut s = vec![trace(ctx, i, t, w, "target", palette::TARGET, 3)];
            if !same {
                s.push(trace(ctx, i, fr.channel(i), w, &lbl_f, palette::FIRST, 1));
            }
            s.push(trace(ctx, i, lr.channel(i), w, &lbl_l, palette::LAST, 1));
            ctrl.push((
                i,
                Panel::Line(LinePanel::new(
                    format!("{d}: target and response"),
                    xa(),
                    Axis::linear(format!("{d} [{u}]")),
                    s,
                )),
            ));
            let mut s = Vec::new();
            if !same {
                s.push(trace(
                    ctx,
                    i,
                    &e(fr.channel(i)),
                    w,
                    &lbl_f,
                    palette::FIRST,
                    1,
                ));
            }
            s.push(trace(
                ctx,
                i,
                &e(lr.channel(i)),
                w,
                &lbl_l,
                palette::LAST,
                2,
            ));
            ctrl.push((
                i,
                Panel::Line(LinePanel::new(
                    format!("{d}: error (target - response)"),
                    xa(),
                    Axis::linear(format!("{d} error [{u}]")),
                    s,
                )),
            ));
        } else {
            let mut s = Vec::new();
            if !same {
                s.push(trace(ctx, i, fr.channel(i), w, &lbl_f, palette::FIRST, 1));
            }
            s.push(trace(ctx, i, lr.channel(i), w, &lbl_l, palette::LAST, 2));
            if !ctx.zero_target[i] {
                s.insert(0, trace(ctx, i, t, w, "target", palette::TARGET, 3));
            }
            let what = if controlled[i] {
                "zero target"
            } else {
                "uncontrolled"
            };
            unc.push((
                i,
                Panel::Line(LinePanel::new(
                    format!("{d} ({what}): window"),
                    xa(),
                    Axis::linear(format!("{d} [{u}]")),
                    s,
                )),
            ));
            let all = (0, n);
            let mut s = Vec::new();
            if !same {
                s.push(trace(ctx, i, fr.channel(i), all, &lbl_f, palette::FIRST, 1));
            }
            s.push(trace(ctx, i, lr.channel(i), all, &lbl_l, palette::LAST, 1));
            let mut p = LinePanel::new(
                format!("{d} ({what}): whole record"),
                Axis::linear("Time [s]"),
                Axis::linear(format!("{d} [{u}]")),
                s,
            );
            p.vlines = vec![win.0, win.1];
            unc.push((i, Panel::Line(p)));
        }
    }
    let span = format!("{}-{} s", fmt_sig(win.0, 4), fmt_sig(win.1, 4));
    if !ctrl.is_empty() {
        sec.figures.extend(per_dof_figures(
            ctx,
            Figure::new(
                "traces",
                FigureKind::Traces,
                format!("Controlled DOFs over {span} (cf. paper figure 13)"),
                "Left: target and the first and last update's response; right: the error target - response.",
                vec![],
                2,
            ),
            ctrl,
        ));
    }
    if !unc.is_empty() {
        sec.figures.extend(per_dof_figures(
            ctx,
            Figure::new(
                "uncontrolled",
                FigureKind::Uncontrolled,
                "Uncontrolled and zero-target DOFs",
                format!(
                    "The rotation a translation-only TWR leaves to the rig's PID (paper section 4): \
                     over {span} (left) and over the whole record (right, window marked)."
                ),
                vec![],
                2,
            ),
            unc,
        ));
    }
    Ok(sec)
}
