//! Builds a [`ReportData`] from the JSON of `twr study paper --json`: grouped bar charts
//! of the Z and P errors per shaker condition and strategy (the paper's figures 12 and
//! 14), one figure per target, and tables of the same numbers.
//!
//! The JSON read: an object with `cases`, each with `target`, `condition`, `strategy`,
//! `z_error`, `p_error` (fractions, as TWR observes them), optionally `z_error_true`,
//! `p_error_true` (true positions), `diverged` and `iterations`. Other scalar fields
//! of the top-level object are shown in the header.

use serde::Deserialize;
use serde_json::Value;
use std::path::Path;

use crate::model::{
    palette, Axis, BarPanel, BarSeries, Figure, FigureKind, LegendPos, LinePanel, Panel,
    ReportData, Section, Series, Table,
};
use crate::session::fmt_sig;
use crate::ReportError;

/// One case of the study.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StudyCase {
    /// Target name (e.g. `sine`, `road`).
    pub target: String,
    /// Shaker condition (`B`, `C`, `D`, `E`, `E-prime`, `F`).
    pub condition: String,
    /// Strategy (`nonmodal`, `modal`, `modal-z`, `two-stage`).
    pub strategy: String,
    /// Relative rms error of Z (fraction).
    pub z_error: Option<f64>,
    /// Relative rms error of P, relative to the Z target level (fraction).
    pub p_error: Option<f64>,
    /// Z error of the true positions (fraction).
    #[serde(default)]
    pub z_error_true: Option<f64>,
    /// P error of the true positions (fraction).
    #[serde(default)]
    pub p_error_true: Option<f64>,
    /// The iteration diverged.
    #[serde(default)]
    pub diverged: bool,
    /// Updates played: the study writes `iterations` as the list of its updates; a
    /// plain count is accepted too.
    #[serde(default, deserialize_with = "count_or_list")]
    pub iterations: Option<usize>,
    /// The pitch of the last update over a short window (paper figure 13), if the
    /// study recorded it.
    #[serde(default)]
    pub pitch_trace: Option<PitchTrace>,
}

/// A short pitch time history of one case.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct PitchTrace {
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Time of the first sample, s.
    pub start_s: f64,
    /// Pitch P, m.
    pub p_m: Vec<f64>,
}

/// `iterations` as a number, or as a list (its length).
fn count_or_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    match Option::<Value>::deserialize(d)? {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Array(a)) => Ok(Some(a.len())),
        Some(Value::Number(n)) => n
            .as_u64()
            .map(|n| Some(n as usize))
            .ok_or_else(|| serde::de::Error::custom("iterations must be a count or a list")),
        Some(_) => Err(serde::de::Error::custom(
            "iterations must be a count or a list",
        )),
    }
}

/// The study file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StudyFile {
    /// The cases.
    pub cases: Vec<StudyCase>,
}

/// Reads the study JSON at `path`.
pub fn load_study(path: &Path) -> Result<(StudyFile, Value), ReportError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    })?;
    let v: Value = serde_json::from_str(&text).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: format!("invalid JSON: {e}"),
    })?;
    let f = study_from_value(&v).map_err(|e| ReportError::Io {
        path: path.display().to_string(),
        message: e,
    })?;
    Ok((f, v))
}

/// The study from its JSON value (as `twr study paper --json` writes it), e.g. from
/// `serde_json::to_value(&results)` in memory.
pub fn study_from_value(v: &Value) -> Result<StudyFile, String> {
    let f: StudyFile =
        serde_json::from_value(v.clone()).map_err(|e| format!("not a study file: {e}"))?;
    if f.cases.is_empty() {
        return Err("the study has no cases".into());
    }
    Ok(f)
}

/// The paper's order of conditions and strategies; unknown names follow in file order.
fn ordered(names: impl Iterator<Item = String>, known: &[&str]) -> Vec<String> {
    let mut all: Vec<String> = Vec::new();
    for n in names {
        if !all.contains(&n) {
            all.push(n);
        }
    }
    let mut out: Vec<String> = known
        .iter()
        .filter(|k| all.iter().any(|a| a == *k))
        .map(|s| s.to_string())
        .collect();
    out.extend(all.into_iter().filter(|a| !known.contains(&a.as_str())));
    out
}

const CONDITIONS: [&str; 7] = ["B", "C", "D", "E", "E-prime", "E'", "F"];
const STRATEGIES: [&str; 4] = ["nonmodal", "modal", "modal-z", "two-stage"];

fn label_condition(c: &str) -> String {
    if c == "E-prime" {
        "E'".into()
    } else {
        c.into()
    }
}

/// The scalars of `v` (and lists of scalars, joined) as facts named by their dotted
/// key path under `path`.
fn setting_facts(path: &str, v: &Value, facts: &mut Vec<(String, String)>) {
    let scalar = |v: &Value| match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    };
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

/// The study report of `study` (`raw`: the whole JSON, for the header).
pub fn study_report(study: &StudyFile, raw: &Value, title: Option<&str>) -> ReportData {
    let mut facts = vec![("Cases".to_string(), study.cases.len().to_string())];
    if let Some(o) = raw.as_object() {
        for (k, v) in o {
            match v {
                Value::String(s) => facts.push((k.clone(), s.clone())),
                Value::Number(n) => facts.push((k.clone(), n.to_string())),
                Value::Bool(b) => facts.push((k.clone(), b.to_string())),
                // the study's settings (twr-study's study files), as `settings.key`
                Value::Object(_) if k == "settings" => setting_facts(k, v, &mut facts),
                _ => {}
            }
        }
    }
    facts.push((
        "Report".into(),
        format!("twr-report {}", env!("CARGO_PKG_VERSION")),
    ));
    let targets = ordered(
        study.cases.iter().map(|c| c.target.clone()),
        &["sine", "road"],
    );
    let conds = ordered(study.cases.iter().map(|c| c.condition.clone()), &CONDITIONS);
    let strats = ordered(study.cases.iter().map(|c| c.strategy.clone()), &STRATEGIES);
    let mut warnings = Vec::new();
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
    if !diverged.is_empty() {
        warnings.push(format!("diverged: {} (hatched bars)", diverged.join(", ")));
    }
    let find = |t: &str, c: &str, s: &str| {
        study
            .cases
            .iter()
            .find(|k| k.target == t && k.condition == c && k.strategy == s)
    };
    let mut sections = Vec::new();
    for (ti, t) in targets.iter().enumerate() {
        let fig_no = match t.as_str() {
            "sine" => " (cf. paper figure 12)",
            "road" => " (cf. paper figure 14)",
            _ => "",
        };
        let bars = |get: fn(&StudyCase) -> Option<f64>, what: &str| -> Panel {
            let series = strats
                .iter()
                .enumerate()
                .map(|(si, s)| BarSeries {
                    label: s.clone(),
                    values: conds
                        .iter()
                        .map(|c| find(t, c, s).and_then(get).map(|v| 100.0 * v))
                        .collect(),
                    marked: conds
                        .iter()
                        .map(|c| find(t, c, s).is_some_and(|k| k.diverged))
                        .collect(),
                    color: palette::cycle(si),
                })
                .collect();
            Panel::Bars(BarPanel {
                title: format!("{what}, {t} target"),
                categories: conds.iter().map(|c| label_condition(c)).collect(),
                x_label: "Shaker condition".into(),
                y: Axis::linear(format!("{what} rel. rms error [%]")),
                series,
                hlines: vec![],
                mark_note: "div.".into(),
                legend: LegendPos::Top,
            })
        };
        let mut sec = Section {
            title: format!("Target {t}"),
            ..Default::default()
        };
        let mut panels = vec![bars(|c| c.z_error, "Z"), bars(|c| c.p_error, "Pitch")];
        let has_true = study
            .cases
            .iter()
            .any(|c| c.target == *t && (c.z_error_true.is_some() || c.p_error_true.is_some()));
        sec.figures.push(Figure::new(
            format!("study_{ti}_{}", t.replace(|c: char| !c.is_ascii_alphanumeric(), "_")),
            FigureKind::StudyBars,
            format!("{t} target: relative rms error per condition and strategy{fig_no}"),
            "Relative rms error of Z (left) and of the pitch P relative to the Z target level (right), \
             as TWR observes them, after the last update. Hatched: the iteration diverged (bars over \
             the axis are cut and carry their value).",
            std::mem::take(&mut panels),
            2,
        ));
        if has_true {
            sec.figures.push(Figure::new(
                format!("study_{ti}_{}_true", t.replace(|c: char| !c.is_ascii_alphanumeric(), "_")),
                FigureKind::StudyBars,
                format!("{t} target: errors of the true positions"),
                "The same errors computed from the true actuator positions (they differ from the observed \
                 ones where the sensors are miscalibrated, condition E').",
                vec![bars(|c| c.z_error_true, "Z (true)"), bars(|c| c.p_error_true, "Pitch (true)")],
                2,
            ));
        }
        let mut tab = Table {
            caption: format!("{t} target: Z / Pitch relative rms error [%] (updates played)"),
            header: std::iter::once("condition".to_string())
                .chain(strats.iter().cloned())
                .collect(),
            rows: vec![],
        };
        for c in &conds {
            let mut row = vec![label_condition(c)];
            for s in &strats {
                row.push(match find(t, c, s) {
                    Some(k) => format!(
                        "{} / {}{}{}",
                        k.z_error.map_or("-".into(), |v| fmt_sig(100.0 * v, 3)),
                        k.p_error.map_or("-".into(), |v| fmt_sig(100.0 * v, 3)),
                        k.iterations.map_or(String::new(), |n| format!(" ({n})")),
                        if k.diverged { " div." } else { "" }
                    ),
                    None => "-".into(),
                });
            }
            tab.rows.push(row);
        }
        sec.tables.push(tab);
        sections.push(sec);
    }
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
        facts,
        warnings,
        sections,
        appendix: vec![],
    }
}

/// The paper's figure 13: the pitch of the last update on condition F (sine target),
/// one curve per strategy, in mm.
fn pitch_traces_figure(study: &StudyFile) -> Option<Figure> {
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
