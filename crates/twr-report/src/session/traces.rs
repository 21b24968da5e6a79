//! The time-trace section: controlled DOFs over a window (paper figure 13), the
//! uncontrolled and zero-target DOFs.

use super::files::Update;
use super::metrics::{window_idx, Ctx, Played};
use crate::error::ReportError;
use crate::format::fmt_sig;
use crate::model::{
    palette, per_dof_figures, Axis, Figure, FigureKind, LinePanel, Panel, Rgb, Section, Series,
};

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

/// The time-trace section: the controlled DOFs over the window `window` (default
/// [`default_window`]) with their error, the uncontrolled and zero-target DOFs over
/// the window and the whole record.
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
    let w = window_samples(ctx, win)?;
    let played = Played::new(first, last);
    let view = View {
        ctx,
        played: &played,
        win,
        w,
    };
    let mut ctrl = Vec::new();
    let mut unc = Vec::new();
    for (i, &is_controlled) in controlled.iter().enumerate().take(ctx.dofs.len()) {
        if is_controlled && !ctx.zero_target[i] {
            ctrl.extend(view.controlled(i).map(|p| (i, Panel::Line(p))));
        } else {
            let what = if is_controlled {
                "zero target"
            } else {
                "uncontrolled"
            };
            unc.extend(view.uncontrolled(i, what).map(|p| (i, Panel::Line(p))));
        }
    }
    let span = format!("{}-{} s", fmt_sig(win.0, 4), fmt_sig(win.1, 4));
    if !ctrl.is_empty() {
        sec.figures.extend(per_dof_figures(
            &ctx.dofs,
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
            &ctx.dofs,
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

/// The samples of the window `win` (s), refused when it is empty or outside the
/// record.
fn window_samples(ctx: &Ctx, win: (f64, f64)) -> Result<(usize, usize), ReportError> {
    if win.1 <= win.0 || win.0.is_nan() || win.1.is_nan() {
        return Err(ReportError::Options(format!(
            "--window {}:{} s: the end must be after the start",
            win.0, win.1
        )));
    }
    let w = window_idx(ctx.fs, ctx.target.len(), win);
    if w.1 - w.0 < 2 {
        return Err(ReportError::Options(format!(
            "--window {}:{} s is outside the record (0 to {} s)",
            win.0,
            win.1,
            fmt_sig(ctx.target.duration(), 4)
        )));
    }
    Ok(w)
}

/// The traces' view of the session: the played responses over the window `win` (s,
/// samples `w`).
struct View<'a> {
    ctx: &'a Ctx,
    played: &'a Played<'a>,
    win: (f64, f64),
    w: (usize, usize),
}

impl View<'_> {
    /// The time axis of the window.
    fn time_axis(&self) -> Axis {
        Axis::linear("Time [s]").with_range(self.win.0, self.win.1.min(self.ctx.target.duration()))
    }

    /// The target of DOF `i` over the window.
    fn target(&self, i: usize) -> Series {
        let ctx = self.ctx;
        trace(
            ctx,
            i,
            ctx.target.channel(i),
            self.w,
            "target",
            palette::TARGET,
            3,
        )
    }

    /// The responses of DOF `i` over the samples `w`, the last one `last_width` wide;
    /// `of` turns a response into what is drawn.
    fn responses(
        &self,
        i: usize,
        w: (usize, usize),
        last_width: u32,
        of: impl Fn(&[f64]) -> Vec<f64>,
    ) -> Vec<Series> {
        self.played.series(i, last_width, |r, label, color, width| {
            Some(trace(self.ctx, i, &of(r), w, label, color, width))
        })
    }

    /// A controlled DOF with a target: target and responses, and the error.
    fn controlled(&self, i: usize) -> [LinePanel; 2] {
        let (d, (_, u)) = (&self.ctx.dofs[i], self.ctx.unit(i));
        let t = self.ctx.target.channel(i);
        let mut s = vec![self.target(i)];
        s.extend(self.responses(i, self.w, 1, <[f64]>::to_vec));
        let error = self.responses(i, self.w, 2, |r| {
            t.iter().zip(r).map(|(a, b)| a - b).collect()
        });
        [
            LinePanel::new(
                format!("{d}: target and response"),
                self.time_axis(),
                Axis::linear(format!("{d} [{u}]")),
                s,
            ),
            LinePanel::new(
                format!("{d}: error (target - response)"),
                self.time_axis(),
                Axis::linear(format!("{d} error [{u}]")),
                error,
            ),
        ]
    }

    /// An uncontrolled or zero-target DOF (`what`): over the window (with its target,
    /// if any) and over the whole record (the window marked).
    fn uncontrolled(&self, i: usize, what: &str) -> [LinePanel; 2] {
        let (d, (_, u)) = (&self.ctx.dofs[i], self.ctx.unit(i));
        let mut s = Vec::new();
        if !self.ctx.zero_target[i] {
            s.push(self.target(i));
        }
        s.extend(self.responses(i, self.w, 2, <[f64]>::to_vec));
        let all = (0, self.ctx.target.len());
        let mut whole = LinePanel::new(
            format!("{d} ({what}): whole record"),
            Axis::linear("Time [s]"),
            Axis::linear(format!("{d} [{u}]")),
            self.responses(i, all, 1, <[f64]>::to_vec),
        );
        whole.vlines = vec![self.win.0, self.win.1];
        [
            LinePanel::new(
                format!("{d} ({what}): window"),
                self.time_axis(),
                Axis::linear(format!("{d} [{u}]")),
                s,
            ),
            whole,
        ]
    }
}
