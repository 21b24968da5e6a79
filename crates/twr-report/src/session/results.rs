//! The results section: errors of the last update, errors and damage per update, the
//! convergence figure.

use std::collections::BTreeMap;
use twr_core::rms;
use twr_session::schema::UpdateRecord;

use super::files::Update;
use super::metrics::{Ctx, DofMetrics};
use crate::format::{fmt_sig, pct};
use crate::model::{
    palette, Axis, Figure, FigureKind, HLine, LinePanel, Panel, Rgb, Section, Series, Table,
    FEW_DOFS,
};

/// Pseudo-damage ratio response/target per update, DOF with a target and Basquin
/// slope (the durability engineer's measure: 1 is the target's damage).
pub(super) fn damage_table(
    ctx: &Ctx,
    played: &[&Update],
    metrics: &[(usize, Vec<DofMetrics>)],
) -> Table {
    let slopes = twr_core::durability::DEFAULT_SLOPES;
    let mut header = vec!["update".to_string()];
    for (i, d) in ctx.dofs.iter().enumerate() {
        if !ctx.zero_target[i] {
            header.extend(slopes.iter().map(|m| format!("{d} m={m}")));
        }
    }
    let rows = played
        .iter()
        .zip(metrics)
        .map(|(u, (_, m))| {
            let mut row = vec![u.number.to_string()];
            for (i, dm) in m.iter().enumerate() {
                if !ctx.zero_target[i] {
                    row.extend(
                        (0..slopes.len())
                            .map(|k| dm.damage.get(k).map_or("-".into(), |r| format!("{r:.3}"))),
                    );
                }
            }
            row
        })
        .collect();
    Table {
        caption: "Damage ratio per update: pseudo-damage of the response over the target's \
                  (ASTM E1049 rainflow, Basquin slope m; 1 = the target's damage)"
            .into(),
        header,
        rows,
    }
}

/// The engine's relative error of `dof` in an update's record (`metrics.json`).
fn engine_error(m: &UpdateRecord, dof: &str) -> Option<f64> {
    m.errors.get(dof).copied()
}

/// The results section: the last update's errors per DOF, the errors and damage per
/// update, the convergence figure.
pub(super) fn results_section(
    ctx: &Ctx,
    controlled: &[bool],
    played: &[&Update],
    metrics: &[(usize, Vec<DofMetrics>)],
) -> Section {
    let mut sec = Section {
        title: "Results".into(),
        ..Default::default()
    };
    let (Some((last_n, last)), Some(last_upd)) = (metrics.last(), played.last()) else {
        sec.text.push("No update was played.".into());
        return sec;
    };
    sec.tables
        .push(final_errors(ctx, controlled, last_upd, *last_n, last));
    let per = per_update(ctx, played, metrics);
    let damage = damage_table(ctx, played, metrics);
    if ctx.dofs.len() > FEW_DOFS {
        // A column per DOF (and per slope) is too wide for many DOFs: a row each.
        sec.tables.push(by_rows(per, "per update"));
        sec.tables.push(by_rows(damage, "DOF and slope"));
    } else {
        sec.tables.push(per);
        sec.tables.push(damage);
    }
    sec.figures
        .push(convergence_figure(ctx, controlled, played, metrics));
    sec
}

/// The errors per DOF of the last update `last_upd` (number `last_n`, metrics
/// `last`); the relative rms error is the engine's own where its record has it.
fn final_errors(
    ctx: &Ctx,
    controlled: &[bool],
    last_upd: &Update,
    last_n: usize,
    last: &[DofMetrics],
) -> Table {
    let mut t = Table {
        caption: format!("Errors of the last update ({last_n}) per DOF"),
        header: vec![
            "DOF".into(),
            "controlled".into(),
            "target rms".into(),
            "response rms".into(),
            "relative rms error [%]".into(),
            "signal rms error [%]".into(),
            "peak error [%]".into(),
            format!(
                "max |ASD error| {}-{} Hz [dB]",
                fmt_sig(ctx.band.0, 3),
                fmt_sig(ctx.band.1, 4)
            ),
        ],
        rows: vec![],
    };
    for (i, d) in ctx.dofs.iter().enumerate() {
        let (k, u) = ctx.unit(i);
        let m = &last[i];
        let rel = last_upd
            .metrics
            .as_ref()
            .and_then(|j| engine_error(j, d))
            .unwrap_or(m.rel);
        t.rows.push(vec![
            d.clone(),
            if controlled[i] { "yes" } else { "no" }.into(),
            format!("{} {u}", fmt_sig(k * rms(ctx.target.channel(i)), 4)),
            format!("{} {u}", fmt_sig(k * m.response_rms, 4)),
            pct(rel),
            pct(m.signal),
            pct(m.peak),
            m.max_db.map_or("-".into(), |v| fmt_sig(v, 3)),
        ]);
    }
    t
}

/// The errors per update: the engine's numbers (`metrics.json`) where there, else
/// the report's own.
fn per_update(ctx: &Ctx, played: &[&Update], metrics: &[(usize, Vec<DofMetrics>)]) -> Table {
    let any_engine = played.iter().any(|u| u.metrics.is_some());
    let mut h = vec!["update".to_string(), "stage".into(), "updated".into()];
    for d in &ctx.dofs {
        h.push(format!("{d} rel. rms error [%]"));
    }
    h.push("combined [%]".into());
    h.push("drive scale".into());
    let mut per = Table {
        caption: if any_engine {
            "Errors per update (the engine's metrics.json)".into()
        } else {
            "Errors per update (computed; the session has no metrics.json)".into()
        },
        header: h,
        rows: vec![],
    };
    for (u, (_, m)) in played.iter().zip(metrics) {
        let j = u.metrics.as_ref();
        let mut row = vec![
            u.number.to_string(),
            j.map(|j| j.stage.clone()).unwrap_or_default(),
            j.map(|j| j.updated.join(", ")).unwrap_or_default(),
        ];
        for (i, d) in ctx.dofs.iter().enumerate() {
            row.push(pct(j.and_then(|j| engine_error(j, d)).unwrap_or(m[i].rel)));
        }
        row.push(j.map_or("-".into(), |j| pct(j.error)));
        row.push(j.map_or("-".into(), |j| fmt_sig(j.drive_scale, 4)));
        per.rows.push(row);
    }
    per
}

/// The curves of the convergence figure: per DOF the relative rms error (every DOF),
/// the signal rms error and the max |ASD error| (DOFs with a target).
struct Curves {
    rel: Vec<Series>,
    sig: Vec<Series>,
    db: Vec<Series>,
}

/// The convergence curves of every DOF against the update numbers `xs`.
fn dof_curves(
    ctx: &Ctx,
    controlled: &[bool],
    xs: &[f64],
    metrics: &[(usize, Vec<DofMetrics>)],
) -> Curves {
    let mut c = Curves {
        rel: Vec::new(),
        sig: Vec::new(),
        db: Vec::new(),
    };
    let curve = |tag: &str, color: Rgb, y: Vec<f64>| {
        Series::line(tag, xs.to_vec(), y, color)
            .width(2)
            .with_markers()
    };
    for (i, d) in ctx.dofs.iter().enumerate() {
        let color = palette::cycle(i);
        let tag = if controlled[i] {
            d.clone()
        } else {
            format!("{d} (uncontrolled)")
        };
        let of = |f: &dyn Fn(&DofMetrics) -> f64| metrics.iter().map(|(_, m)| f(&m[i])).collect();
        c.rel.push(curve(&tag, color, of(&|m| 100.0 * m.rel)));
        if !ctx.zero_target[i] {
            c.sig.push(curve(&tag, color, of(&|m| 100.0 * m.signal)));
            c.db.push(curve(&tag, color, of(&|m| m.max_db.unwrap_or(f64::NAN))));
        }
    }
    c
}

/// The monitors' errors per update (errors in another space, e.g. the true
/// positions), in %, by `DOF (space)`, NaN where an update has none.
fn monitor_errors(played: &[&Update]) -> BTreeMap<String, Vec<f64>> {
    let mut mon: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for u in played {
        let Some(m) = u.metrics.as_ref() else {
            continue;
        };
        let idx = played
            .iter()
            .position(|p| p.number == u.number)
            .unwrap_or(0);
        for (space, errs) in &m.monitors {
            for (d, v) in errs {
                let e = mon
                    .entry(format!("{d} ({space})"))
                    .or_insert_with(|| vec![f64::NAN; played.len()]);
                e[idx] = v * 100.0;
            }
        }
    }
    mon
}

/// The figure of the errors per update.
fn convergence_figure(
    ctx: &Ctx,
    controlled: &[bool],
    played: &[&Update],
    metrics: &[(usize, Vec<DofMetrics>)],
) -> Figure {
    let xs: Vec<f64> = metrics.iter().map(|(n, _)| *n as f64).collect();
    let Curves { mut rel, sig, db } = dof_curves(ctx, controlled, &xs, metrics);
    // A monitor equal to what TWR observes (e.g. `sensed` when it observes the sensed
    // positions) repeats a curve: only those that differ are drawn.
    let mut k = 0;
    for (label, ys) in monitor_errors(played) {
        let dof = label.split(' ').next().unwrap_or("");
        if let Some(i) = ctx.dofs.iter().position(|d| d == dof) {
            let same = ys
                .iter()
                .zip(metrics.iter())
                .all(|(y, (_, m))| (y - 100.0 * m[i].rel).abs() <= 1e-6 * y.abs().max(1e-12));
            if same {
                continue;
            }
        }
        rel.push(
            Series::line(label, xs.clone(), ys, palette::cycle(ctx.dofs.len() + k)).with_markers(),
        );
        k += 1;
    }
    let x = || {
        Axis::linear("Update number")
            .integer()
            .with_range(xs[0] - 0.5, xs[xs.len() - 1] + 0.5)
    };
    let mut p_sig = LinePanel::new(
        "Signal rms error (eq. 1)",
        x(),
        Axis::linear("Signal rms error [%]"),
        sig,
    );
    p_sig
        .hlines
        .push(HLine::reference(0.0, "", Rgb(60, 60, 60)));
    let panels = vec![
        Panel::Line(LinePanel::new(
            "Relative rms error",
            x(),
            Axis::log("rms(target - response) / rms(target) [%]"),
            rel,
        )),
        Panel::Line(p_sig),
        Panel::Line(LinePanel::new(
            "Max |ASD error| in band (eq. 2)",
            x(),
            Axis::linear("Max |ASD error| [dB]"),
            db,
        )),
    ];
    Figure::new(
        "convergence",
        FigureKind::Convergence,
        "Error per update",
        "Relative rms error (zero-target DOFs relative to the largest target rms), signal rms error \
         (positive: response too small) and the largest |ASD error| in the band, for each update.",
        panels,
        3,
    )
}

/// `t` (a row per update, the first column its number) turned to a row per column and
/// a column per update; `corner` heads the first column.
fn by_rows(t: Table, corner: &str) -> Table {
    let mut header = vec![corner.to_string()];
    header.extend(t.rows.iter().map(|r| format!("update {}", r[0])));
    let rows = (1..t.header.len())
        .map(|c| {
            let mut row = vec![t.header[c].clone()];
            row.extend(t.rows.iter().map(|r| r.get(c).cloned().unwrap_or_default()));
            row
        })
        .collect();
    Table {
        caption: t.caption,
        header,
        rows,
    }
}
