//! Builds a [`ReportData`] from the JSON of `twr study paper --json`: grouped bar charts
//! of the Z and P errors per shaker condition and strategy (the paper's figures 12 and
//! 14), one figure per target, and tables of the same numbers.
//!
//! The cases are read through twr-study's own type of them ([`StudySummary`]): per
//! case `target`, `condition`, `strategy`, `z_error`, `p_error` (fractions, as TWR
//! observes them), optionally `z_error_true`, `p_error_true` (true positions),
//! `diverged`, `iterations` and `pitch_trace`. Other scalar fields of the top-level
//! object are shown in the header, and the study's `settings` as `settings.key`.

use serde_json::Value;
use std::path::Path;
use twr_engine::Strategy;
use twr_rig::{RigParams, PRESETS};
use twr_study::summary::{CaseSummary, StudySummary, SummaryError};
use twr_study::twr::{ROAD, SINE, TARGETS};

use crate::error::ReportError;
use crate::format::{file_safe, fmt_sig};
use crate::model::{
    palette, Axis, BarPanel, BarSeries, Figure, FigureKind, LegendPos, LinePanel, Panel,
    ReportData, Section, Series, Table,
};

/// Reads the study JSON at `path`.
pub fn load_study(path: &Path) -> Result<(StudySummary, Value), ReportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let v: Value = serde_json::from_str(&text).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: format!("invalid JSON: {e}"),
    })?;
    let f = study_from_value(&v).map_err(|error| ReportError::Study {
        path: path.display().to_string(),
        error,
    })?;
    Ok((f, v))
}

/// The study from its JSON value (as `twr study paper --json` writes it), e.g. from
/// `serde_json::to_value(&results)` in memory.
pub fn study_from_value(v: &Value) -> Result<StudySummary, SummaryError> {
    StudySummary::from_value(v)
}

/// Names in the order of `known` (the names known to come in that order), then the
/// unknown ones in file order; `key` gives a name's entry of `known` (its canonical
/// spelling).
fn ordered(
    names: impl Iterator<Item = String>,
    known: &[&str],
    key: impl Fn(&str) -> Option<usize>,
) -> Vec<String> {
    let mut all: Vec<String> = Vec::new();
    for n in names {
        if !all.contains(&n) {
            all.push(n);
        }
    }
    let mut out = Vec::new();
    for k in 0..known.len() {
        out.extend(all.iter().filter(|a| key(a) == Some(k)).cloned());
    }
    out.extend(all.into_iter().filter(|a| key(a).is_none()));
    out
}

/// The shaker conditions of the cases in the paper's order (the virtual rig's
/// presets, an alias such as `E'` beside its preset), unknown ones after them.
fn conditions(study: &StudySummary) -> Vec<String> {
    let preset = |c: &str| {
        let canonical = RigParams::preset(c).ok()?.name;
        PRESETS.iter().position(|p| *p == canonical)
    };
    ordered(
        study.cases.iter().map(|c| c.condition.clone()),
        &PRESETS,
        preset,
    )
}

/// The strategies of the cases in the paper's order, unknown ones after them.
fn strategies(study: &StudySummary) -> Vec<String> {
    let known = Strategy::ALL.map(Strategy::name);
    ordered(
        study.cases.iter().map(|c| c.strategy.clone()),
        &known,
        |s| known.iter().position(|k| *k == s),
    )
}

/// The targets of the cases, the study's own (sine, road) first.
fn targets(study: &StudySummary) -> Vec<String> {
    ordered(
        study.cases.iter().map(|c| c.target.clone()),
        &TARGETS,
        |t| TARGETS.iter().position(|k| *k == t),
    )
}

/// The paper's name of condition `c` (`E-prime` is its E').
fn label_condition(c: &str) -> String {
    twr_rig::preset_label(c).into()
}

/// The scalars of `v` (and lists of scalars, joined) as facts named by their dotted
/// key path under `path`.
fn setting_facts(path: &str, v: &Value, facts: &mut Vec<(String, String)>) {
    match v {
        Value::Object(o) => {
            for (k, x) in o {
                setting_facts(&format!("{path}.{k}"), x, facts);
            }
        }
        Value::Array(a) => {
            let items: Option<Vec<String>> = a.iter().map(scalar).collect();
            if let Some(items) = items {
                facts.push((path.to_string(), items.join(", ")));
            }
        }
        other => {
            if let Some(s) = scalar(other) {
                facts.push((path.to_string(), s));
            }
        }
    }
}

/// A string, number or boolean as text.
fn scalar(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// The header's facts: the case count, the top-level scalars of `raw` and its
/// `settings` (twr-study's study files), the report's version.
fn header_facts(study: &StudySummary, raw: &Value) -> Vec<(String, String)> {
    let mut facts = vec![("Cases".to_string(), study.cases.len().to_string())];
    for (k, v) in raw.as_object().into_iter().flatten() {
        match v {
            Value::Object(_) if k == "settings" => setting_facts(k, v, &mut facts),
            other => facts.extend(scalar(other).map(|s| (k.clone(), s))),
        }
    }
    facts.push((
        "Report".into(),
        format!("twr-report {}", env!("CARGO_PKG_VERSION")),
    ));
    facts
}

/// The study's cases, and the orders its figures and tables show them in.
struct Grid<'a> {
    study: &'a StudySummary,
    conds: Vec<String>,
    strats: Vec<String>,
}

impl Grid<'_> {
    /// The case of target `t`, condition `c` and strategy `s`, if the study has it.
    fn find(&self, t: &str, c: &str, s: &str) -> Option<&CaseSummary> {
        self.study
            .cases
            .iter()
            .find(|k| k.target == t && k.condition == c && k.strategy == s)
    }

    /// The bars of `get` (a fraction, shown in %) on target `t`: a series per
    /// strategy, a bar per condition, diverged cases marked.
    fn bars(&self, t: &str, get: fn(&CaseSummary) -> Option<f64>, what: &str) -> Panel {
        let series = self
            .strats
            .iter()
            .enumerate()
            .map(|(si, s)| BarSeries {
                label: s.clone(),
                values: self
                    .conds
                    .iter()
                    .map(|c| self.find(t, c, s).and_then(get).map(|v| 100.0 * v))
                    .collect(),
                marked: self
                    .conds
                    .iter()
                    .map(|c| self.find(t, c, s).is_some_and(|k| k.diverged))
                    .collect(),
                color: palette::cycle(si),
            })
            .collect();
        Panel::Bars(BarPanel {
            title: format!("{what}, {t} target"),
            categories: self.conds.iter().map(|c| label_condition(c)).collect(),
            x_label: "Shaker condition".into(),
            y: Axis::linear(format!("{what} rel. rms error [%]")),
            series,
            hlines: vec![],
            mark_note: "div.".into(),
            legend: LegendPos::Top,
        })
    }

    /// The section of target `t` (the `ti`-th): its bars of the observed errors, of
    /// the true ones where the study has them, and the table of the numbers.
    fn target_section(&self, ti: usize, t: &str) -> Section {
        let fig_no = match t {
            SINE => " (cf. paper figure 12)",
            ROAD => " (cf. paper figure 14)",
            _ => "",
        };
        let id = format!("study_{ti}_{}", file_safe(t));
        let mut sec = Section {
            title: format!("Target {t}"),
            ..Default::default()
        };
        sec.figures.push(Figure::new(
            id.clone(),
            FigureKind::StudyBars,
            format!("{t} target: relative rms error per condition and strategy{fig_no}"),
            "Relative rms error of Z (left) and of the pitch P relative to the Z target level (right), \
             as TWR observes them, after the last update. Hatched: the iteration diverged (bars over \
             the axis are cut and carry their value).",
            vec![self.bars(t, |c| c.z_error, "Z"), self.bars(t, |c| c.p_error, "Pitch")],
            2,
        ));
        let has_true = self
            .study
            .cases
            .iter()
            .any(|c| c.target == t && (c.z_error_true.is_some() || c.p_error_true.is_some()));
        if has_true {
            sec.figures.push(Figure::new(
                format!("{id}_true"),
                FigureKind::StudyBars,
                format!("{t} target: errors of the true positions"),
                "The same errors computed from the true actuator positions (they differ from the observed \
                 ones where the sensors are miscalibrated, condition E').",
                vec![
                    self.bars(t, |c| c.z_error_true, "Z (true)"),
                    self.bars(t, |c| c.p_error_true, "Pitch (true)"),
                ],
                2,
            ));
        }
        sec.tables.push(self.table(t));
        sec
    }

    /// The table of target `t`: per condition and strategy `Z / P (updates)`.
    fn table(&self, t: &str) -> Table {
        let pct = |v: Option<f64>| v.map_or("-".into(), |v| fmt_sig(100.0 * v, 3));
        let rows = self
            .conds
            .iter()
            .map(|c| {
                let mut row = vec![label_condition(c)];
                row.extend(self.strats.iter().map(|s| match self.find(t, c, s) {
                    Some(k) => format!(
                        "{} / {}{}{}",
                        pct(k.z_error),
                        pct(k.p_error),
                        k.iterations.map_or(String::new(), |n| format!(" ({n})")),
                        if k.diverged { " div." } else { "" }
                    ),
                    None => "-".into(),
                }));
                row
            })
            .collect();
        Table {
            caption: format!("{t} target: Z / Pitch relative rms error [%] (updates played)"),
            header: std::iter::once("condition".to_string())
                .chain(self.strats.iter().cloned())
                .collect(),
            rows,
        }
    }
}

/// The warning naming the diverged cases, if any.
fn diverged_warning(study: &StudySummary) -> Option<String> {
    let diverged: Vec<String> = study
        .cases
        .iter()
        .filter(|c| c.diverged)
        .map(|c| {
            format!(
                "{}/{}/{}",
                c.target,
                label_condition(&c.condition),
                c.strategy
            )
        })
        .collect();
    (!diverged.is_empty()).then(|| format!("diverged: {} (hatched bars)", diverged.join(", ")))
}

/// The study report of `study` (`raw`: the whole JSON, for the header).
pub fn study_report(study: &StudySummary, raw: &Value, title: Option<&str>) -> ReportData {
    let grid = Grid {
        study,
        conds: conditions(study),
        strats: strategies(study),
    };
    let mut warnings: Vec<String> = diverged_warning(study).into_iter().collect();
    let mut sections: Vec<Section> = targets(study)
        .iter()
        .enumerate()
        .map(|(ti, t)| grid.target_section(ti, t))
        .collect();
    match pitch_traces_figure(study) {
        Some(fig) => {
            sections.push(Section {
                title: "Pitch traces (cf. paper figure 13)".into(),
                text: vec![],
                tables: vec![],
                figures: vec![fig],
            });
        }
        None => warnings.push(
            "no pitch traces in the study JSON: the figure-13 comparison of condition F is not shown".into(),
        ),
    }
    ReportData {
        title: title
            .unwrap_or("TWR study: the paper's simulation study")
            .to_string(),
        facts: header_facts(study, raw),
        warnings,
        sections,
        appendix: vec![],
    }
}

/// The paper's figure 13: the pitch of the last update on condition F (sine target),
/// one curve per strategy, in mm.
fn pitch_traces_figure(study: &StudySummary) -> Option<Figure> {
    let series: Vec<Series> = study
        .cases
        .iter()
        .filter_map(|c| c.pitch_trace.as_ref().map(|t| (c, t)))
        .enumerate()
        .map(|(i, (c, t))| {
            let x = (0..t.p_m.len())
                .map(|k| t.start_s + k as f64 / t.fs_hz)
                .collect();
            let y = t.p_m.iter().map(|p| 1e3 * p).collect();
            Series::line(
                format!("{} {} {}", c.strategy, c.target, c.condition),
                x,
                y,
                palette::cycle(i),
            )
            .width(2)
        })
        .collect();
    if series.is_empty() {
        return None;
    }
    let panel = LinePanel::new(
        "Pitch P = (a1 - a2)/2 after the last update",
        Axis::linear("Time [s]"),
        Axis::linear("P [mm]"),
        series,
    );
    Some(Figure::new(
        "study_pitch_traces",
        FigureKind::Traces,
        "Pitch levels for a Z target of 5 Hz, 1 mm, condition F (cf. paper figure 13)",
        "The pitch each strategy leaves, over one second in the middle of the record, as TWR \
         observes it (zero is the target).",
        vec![Panel::Line(panel)],
        1,
    ))
}

#[cfg(test)]
mod tests {
    use super::{conditions, strategies};
    use twr_study::summary::StudySummary;

    fn study(cases: &[(&str, &str)]) -> StudySummary {
        let cases: Vec<serde_json::Value> = cases
            .iter()
            .map(|(c, s)| serde_json::json!({"target": "sine", "condition": c, "strategy": s}))
            .collect();
        StudySummary::from_value(&serde_json::json!({ "cases": cases })).unwrap()
    }

    /// Conditions in the presets' order, `E'` as its preset E-prime, unknown names
    /// after them in file order; strategies likewise.
    #[test]
    fn conditions_and_strategies_come_in_the_papers_order() {
        let s = study(&[
            ("X", "zigzag"),
            ("F", "two-stage"),
            ("E'", "modal"),
            ("B", "nonmodal"),
            ("D", "modal"),
        ]);
        assert_eq!(conditions(&s), ["B", "D", "E'", "F", "X"]);
        assert_eq!(strategies(&s), ["nonmodal", "modal", "two-stage", "zigzag"]);
    }
}
