//! Builds a [`ReportData`] from a session folder.
//!
//! The layout read (every file but the target and one update is optional, and what is
//! missing is named in the report's warnings):
//! - `config.toml`: the configuration used (shown verbatim; `seed`, `si.band`,
//!   `si.block` and `limits.*` are read from it);
//! - `target.csv` (or `.rsp`/`.tim`): the target, in DOF channels or in the observed
//!   channels of the control space;
//! - `space.json` (or a `space` object in `summary.json` or `state.json`): the control
//!   space (`dofs`, `units`, `observed`, `drives`, `t`, `drive_map`, `controlled`),
//!   used to turn rig responses into DOFs;
//! - `frf.json`: `freq` (or `freq_hz`), `inputs`, `outputs`, `h_re`/`h_im`
//!   `[out][in][line]`, `coherence [out][line]`, `condition` (or `condition_number`)
//!   `[line]`;
//! - `si/`: identification drive and response (`drive*.csv`, `response*.csv`; the last
//!   pass in name order is shown);
//! - `update_NNN/`: `drive.csv`, `response.csv`, `metrics.json` (the engine's update
//!   record: `number`, `stage`, `updated`, `errors {dof: fraction}`, `error`,
//!   `monitors`, `drive_scale`);
//! - `summary.json`: shown in the header (scalars: stop reason, best update...);
//!   `run.json` (twr version, command, elapsed time) likewise.
//!
//! Every metric plotted is computed here from the time histories with twr-core (so
//! the figures are consistent with each other); the relative rms errors printed in the
//! per-update table are the engine's own from `metrics.json` where present.

use serde::Deserialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use twr_core::metrics::{asd_error_db, peak, peak_error, signal_rms_error};
use twr_core::spectra::{psd, WelchConfig};
use twr_core::{rms, Signals};

use crate::model::{
    display_unit, palette, Axis, BarPanel, BarSeries, Figure, FigureKind, HLine, LegendPos,
    LinePanel, Panel, ReportData, Rgb, Section, Series, Table,
};
use crate::ReportError;

/// Options of a session report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionOptions {
    /// Time window of the trace figures `(start, end)`, s; `None`: 2 s around the
    /// largest target peak.
    pub window: Option<(f64, f64)>,
    /// Title; `None`: from the folder name.
    pub title: Option<String>,
}

/// The control space as the engine serialises it.
#[derive(Debug, Clone, Deserialize)]
struct SpaceJson {
    dofs: Vec<String>,
    #[serde(default)]
    units: Vec<String>,
    observed: Vec<String>,
    t: Vec<Vec<f64>>,
    #[serde(default)]
    controlled: Vec<String>,
}

/// `frf.json` (the engine's `FrfFile` or the `twr frf` output).
#[derive(Debug, Clone, Deserialize)]
struct FrfJson {
    #[serde(alias = "freq_hz")]
    freq: Vec<f64>,
    inputs: Vec<String>,
    outputs: Vec<String>,
    h_re: Vec<Vec<Vec<f64>>>,
    h_im: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    coherence: Vec<Vec<f64>>,
    #[serde(default, alias = "condition_number")]
    condition: Vec<Option<f64>>,
    #[serde(default)]
    averages: Option<usize>,
}

/// One update as found on disk.
struct Update {
    number: usize,
    drive: Option<Signals>,
    /// Response in DOFs.
    response: Option<Signals>,
    metrics: Option<Value>,
}

fn io(path: &Path, message: impl std::fmt::Display) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|e| io(path, e))
}

fn read_json(path: &Path) -> Result<Value, ReportError> {
    serde_json::from_str(&read_text(path)?).map_err(|e| io(path, format!("invalid JSON: {e}")))
}

fn read_ts(path: &Path) -> Result<Signals, ReportError> {
    twr_formats::read_signals(path, None).map_err(|e| io(path, e))
}

/// Pseudo-damage ratio response/target per update, DOF with a target and Basquin
/// slope (the durability engineer's measure: 1 is the target's damage).
fn damage_table(ctx: &Ctx, played: &[&Update], metrics: &[(usize, Vec<DofMetrics>)]) -> Table {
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

/// The `state.json` of the session's last `update_NNN` folder, if readable.
fn last_update_state(dir: &Path) -> Option<Value> {
    let mut ups: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("update_"))
                && p.join("state.json").is_file()
        })
        .collect();
    ups.sort();
    read_json(&ups.pop()?.join("state.json")).ok()
}

/// The first existing `dir/stem.EXT` for the time-history extensions.
fn find_ts(dir: &Path, stem: &str) -> Option<PathBuf> {
    ["csv", "rsp", "drv", "tim"]
        .iter()
        .map(|e| dir.join(format!("{stem}.{e}")))
        .find(|p| p.is_file())
}

/// `v[path[0]][path[1]]...`.
fn get<'a>(v: &'a toml::Value, path: &[&str]) -> Option<&'a toml::Value> {
    let mut cur = v;
    for k in path {
        cur = cur.get(k)?;
    }
    Some(cur)
}

fn toml_f64(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Settings the report takes from the configuration.
struct CfgView {
    band: (f64, f64),
    block: usize,
    /// `iteration.pad_s`: quiet lead-in and lead-out the engine adds to the target, s.
    pad_s: Option<(f64, f64)>,
    limits: Vec<(&'static str, Option<f64>)>,
    facts: Vec<(String, String)>,
}

fn config_view(cfg: Option<&toml::Value>, warnings: &mut Vec<String>) -> CfgView {
    let mut facts = Vec::new();
    let mut band = (0.5, 100.0);
    let mut block = 2048;
    // The engine's default drive limits (twr-iter `DriveLimits::default`).
    let mut limits = vec![
        ("displacement", Some(12.7e-3)),
        ("velocity", None),
        ("acceleration", None),
    ];
    let Some(cfg) = cfg else {
        warnings.push(format!(
            "no config.toml: the band {}-{} Hz and the default 12.7 mm drive limit are assumed",
            band.0, band.1
        ));
        return CfgView {
            band,
            block,
            pad_s: None,
            limits,
            facts,
        };
    };
    let prefixes: [&[&str]; 3] = [&[], &["engine"], &["twr"]];
    let find = |keys: &[&str]| -> Option<&toml::Value> {
        prefixes.iter().find_map(|p| {
            let full: Vec<&str> = p.iter().chain(keys.iter()).copied().collect();
            get(cfg, &full)
        })
    };
    if let Some(b) = find(&["si", "band"]).and_then(|v| v.as_array()) {
        if let (Some(lo), Some(hi)) = (b.first().and_then(toml_f64), b.get(1).and_then(toml_f64)) {
            band = (lo, hi);
        }
    }
    if let Some(b) = find(&["si", "block"]).and_then(|v| v.as_integer()) {
        block = b.max(16) as usize;
    }
    for (q, lim) in limits.iter_mut() {
        if let Some(v) = find(&["limits", q]) {
            *lim = toml_f64(v);
        }
    }
    for (label, keys) in [
        ("Seed", &["seed"][..]),
        ("Strategy", &["strategy"][..]),
        ("Rig", &["rig"][..]),
        ("Condition", &["condition"][..]),
        ("Target", &["target"][..]),
    ] {
        if let Some(v) = find(keys) {
            let s = match v {
                toml::Value::String(s) => s.clone(),
                toml::Value::Table(t) => t
                    .iter()
                    .filter(|(_, v)| !v.is_table() && !v.is_array())
                    .map(|(k, v)| format!("{k} = {v}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                other => other.to_string(),
            };
            if !s.is_empty() {
                facts.push((label.to_string(), s));
            }
        }
    }
    let pad_s = find(&["iteration", "pad_s"])
        .and_then(|v| v.as_array())
        .and_then(|a| Some((a.first().and_then(toml_f64)?, a.get(1).and_then(toml_f64)?)));
    CfgView {
        band,
        block,
        pad_s,
        limits,
        facts,
    }
}

/// The control space of an actuator pair as a `twr run` configuration implies it:
/// DOFs `Z = (o1 + o2)/2`, `P = (o1 - o2)/2` of the observed channels (`observe =
/// "sensed"`: `a1`, `a2`; `"true"`: `a1_true`, `a2_true`), controlled as the strategy
/// says (`modal-z`: Z only; `nonmodal` drives both actuators, so Z and P both).
fn pair_space(cfg: &toml::Value) -> Option<SpaceJson> {
    let strategy = cfg.get("strategy")?.as_str()?;
    let observed = match cfg
        .get("observe")
        .and_then(|v| v.as_str())
        .unwrap_or("sensed")
    {
        "true" => ["a1_true", "a2_true"],
        _ => ["a1", "a2"],
    };
    let controlled: Vec<String> = match strategy {
        "modal-z" => vec!["Z".into()],
        "nonmodal" | "modal" | "two-stage" => vec!["Z".into(), "P".into()],
        _ => return None,
    };
    Some(SpaceJson {
        dofs: vec!["Z".into(), "P".into()],
        units: vec!["m".into(), "m".into()],
        observed: observed.iter().map(|s| s.to_string()).collect(),
        t: vec![vec![0.5, 0.5], vec![0.5, -0.5]],
        controlled,
    })
}

fn space_from(v: &Value) -> Option<SpaceJson> {
    serde_json::from_value(v.clone()).ok()
}

/// DOFs of a response: as they are if it carries every target DOF, else through the
/// control space.
fn to_dofs(
    resp: &Signals,
    dofs: &[String],
    space: Option<&SpaceJson>,
    path: &Path,
) -> Result<Signals, ReportError> {
    if dofs.iter().all(|d| resp.index_of(d).is_some()) {
        let r: Vec<&str> = dofs.iter().map(String::as_str).collect();
        return resp.select(&r).map_err(|e| io(path, e));
    }
    let Some(sp) = space else {
        return Err(io(
            path,
            format!(
                "response channels [{}] are not the target DOFs [{}] and the session has no control space (space.json) to map them",
                resp.names().join(", "),
                dofs.join(", ")
            ),
        ));
    };
    let mut obs = Vec::new();
    for o in &sp.observed {
        obs.push(
            resp.by_name(o)
                .map_err(|e| io(path, format!("observed channel of the control space: {e}")))?,
        );
    }
    let n = resp.len();
    let mut data = Vec::new();
    for d in dofs {
        let i = sp.dofs.iter().position(|x| x == d).ok_or_else(|| {
            io(
                path,
                format!(
                    "target DOF '{d}' is not in the control space [{}]",
                    sp.dofs.join(", ")
                ),
            )
        })?;
        let mut y = vec![0.0; n];
        for (c, &w) in sp.t[i].iter().enumerate() {
            for (yi, xi) in y.iter_mut().zip(obs[c]) {
                *yi += w * xi;
            }
        }
        data.push(y);
    }
    let units = dofs
        .iter()
        .map(|d| {
            let i = sp.dofs.iter().position(|x| x == d).unwrap_or(0);
            sp.units.get(i).cloned().unwrap_or_else(|| "m".into())
        })
        .collect();
    Signals::new(resp.fs(), dofs.to_vec(), units, data).map_err(|e| io(path, e))
}

/// The part of an update's response that lines up with the target: the engine plays
/// the target with a quiet lead-in and lead-out (`iteration.pad_s`), so a response may
/// be longer than the target by those.
fn align(
    resp: Signals,
    target: &Signals,
    pad_s: Option<(f64, f64)>,
    path: &Path,
    warnings: &mut Vec<String>,
) -> Result<Signals, ReportError> {
    let (n, m) = (target.len(), resp.len());
    if m == n {
        return Ok(resp);
    }
    if m < n {
        return Err(io(
            path,
            format!("{m} samples, shorter than the target's {n}"),
        ));
    }
    let lead = match pad_s {
        Some((p0, p1)) => {
            let (a, b) = (
                (p0 * resp.fs()).round() as usize,
                (p1 * resp.fs()).round() as usize,
            );
            if a + n + b != m {
                warnings.push(format!(
                    "{}: {m} samples is not the target's {n} plus the lead-in {a} and lead-out {b} of iteration.pad_s; aligned by the lead-in",
                    path.display()
                ));
            }
            a.min(m - n)
        }
        None => {
            warnings.push(format!(
                "{}: {m} samples for a target of {n} and no iteration.pad_s in config.toml: compared from the first sample",
                path.display()
            ));
            0
        }
    };
    Ok(resp.slice(lead, lead + n))
}

fn update_dirs(dir: &Path) -> Result<Vec<(usize, PathBuf)>, ReportError> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| io(dir, e))? {
        let e = e.map_err(|e| io(dir, e))?;
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(n) = name
            .strip_prefix("update_")
            .and_then(|n| n.parse::<usize>().ok())
        {
            if e.path().is_dir() {
                out.push((n, e.path()));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The last file in `dir` whose name starts with `prefix` and is a time history.
fn last_with_prefix(dir: &Path, prefix: &str) -> Option<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(prefix))
                && twr_formats::kind_of(p).is_ok()
        })
        .collect();
    v.sort();
    v.pop()
}

/// Samples of `[start, end)` s.
fn window_idx(fs: f64, len: usize, w: (f64, f64)) -> (usize, usize) {
    let a = ((w.0 * fs).round().max(0.0) as usize).min(len);
    let b = ((w.1 * fs).round().max(0.0) as usize).min(len);
    (a, b.max(a))
}

/// Significant-digit formatting for tables (4 digits).
pub fn fmt_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() { "-".into() } else { "inf".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&e) {
        let d = sig.saturating_sub(1);
        return format!("{v:.d$e}");
    }
    let d = (sig as i32 - 1 - e).clamp(0, 12) as usize;
    format!("{v:.d$}")
}

fn pct(v: f64) -> String {
    fmt_sig(100.0 * v, 4)
}

/// Per-DOF metrics of one response against the target.
#[derive(Debug, Clone, Default)]
struct DofMetrics {
    rel: f64,
    signal: f64,
    peak: f64,
    max_db: Option<f64>,
    response_rms: f64,
    /// Pseudo-damage ratio response/target per slope of `DEFAULT_SLOPES` (rainflow,
    /// Basquin); empty for a zero target.
    damage: Vec<f64>,
}

struct Ctx {
    fs: f64,
    band: (f64, f64),
    welch: WelchConfig,
    dofs: Vec<String>,
    units: Vec<String>,
    target: Signals,
    /// Normaliser of each DOF's relative error (own target rms, or the largest one for a
    /// zero target: the engine's rule).
    norm: Vec<f64>,
    zero_target: Vec<bool>,
}

impl Ctx {
    fn metrics(&self, resp: &Signals) -> Vec<DofMetrics> {
        (0..self.dofs.len())
            .map(|i| {
                let t = self.target.channel(i);
                let r = resp.channel(i);
                let n = t.len().min(r.len());
                let (t, r) = (&t[..n], &r[..n]);
                let e: Vec<f64> = t.iter().zip(r).map(|(a, b)| a - b).collect();
                let rel = if self.norm[i] > 0.0 {
                    rms(&e) / self.norm[i]
                } else {
                    f64::NAN
                };
                let max_db = if self.zero_target[i] || n < self.welch.block {
                    None
                } else {
                    asd_error_db(t, r, self.fs, &self.welch)
                        .ok()
                        .and_then(|a| a.max_abs_db(self.band.0, self.band.1))
                };
                DofMetrics {
                    rel,
                    signal: if self.zero_target[i] {
                        f64::NAN
                    } else {
                        signal_rms_error(t, r)
                    },
                    peak: if self.zero_target[i] {
                        f64::NAN
                    } else {
                        peak_error(t, r)
                    },
                    max_db,
                    response_rms: rms(r),
                    damage: if self.zero_target[i] {
                        Vec::new()
                    } else {
                        twr_core::durability::channel_damage(
                            &self.dofs[i],
                            t,
                            r,
                            &twr_core::durability::DEFAULT_SLOPES,
                        )
                        .map(|c| c.ratios())
                        .unwrap_or_default()
                    },
                }
            })
            .collect()
    }

    /// (display factor, display unit) of DOF `i`.
    fn unit(&self, i: usize) -> (f64, String) {
        display_unit(self.units.get(i).map_or("", String::as_str))
    }

    fn psd(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        if x.len() < self.welch.block {
            return None;
        }
        psd(x, self.fs, &self.welch).ok()
    }
}

/// ASD series in display units (`unit^2/Hz`), skipping the 0 Hz line.
fn asd_series(
    ctx: &Ctx,
    i: usize,
    x: &[f64],
    label: &str,
    color: Rgb,
    width: u32,
) -> Option<Series> {
    let (f, p) = ctx.psd(x)?;
    let (k, _) = ctx.unit(i);
    let (f, p): (Vec<f64>, Vec<f64>) = f
        .into_iter()
        .zip(p)
        .skip(1)
        .map(|(f, p)| (f, p * k * k))
        .unzip();
    Some(Series::line(label, f, p, color).width(width))
}

fn db_series(ctx: &Ctx, i: usize, r: &[f64], label: &str, color: Rgb) -> Option<Series> {
    let t = ctx.target.channel(i);
    let n = t.len().min(r.len());
    if n < ctx.welch.block {
        return None;
    }
    let a = asd_error_db(&t[..n], &r[..n], ctx.fs, &ctx.welch).ok()?;
    let (f, y): (Vec<f64>, Vec<f64>) = a
        .freq_hz
        .iter()
        .zip(&a.db)
        .skip(1)
        .map(|(&f, d)| (f, d.unwrap_or(f64::NAN)))
        .unzip();
    Some(Series::line(label, f, y, color).width(2))
}

fn shade_outside(band: (f64, f64), fmax: f64) -> Vec<(f64, f64)> {
    vec![(1e-6, band.0), (band.1, fmax.max(band.1) * 10.0)]
}

/// Builds the report of the session in `dir`.
pub fn load_session(dir: &Path, opts: &SessionOptions) -> Result<ReportData, ReportError> {
    if !dir.is_dir() {
        return Err(io(dir, "not a session folder (no such folder)"));
    }
    let mut warnings = Vec::new();
    let mut facts: Vec<(String, String)> = vec![("Session".into(), dir.display().to_string())];
    let mut appendix = Vec::new();

    // Configuration.
    let cfg_path = dir.join("config.toml");
    let cfg = if cfg_path.is_file() {
        let text = read_text(&cfg_path)?;
        let v: toml::Value =
            toml::from_str(&text).map_err(|e| io(&cfg_path, format!("invalid TOML: {e}")))?;
        appendix.push(("Configuration (config.toml)".to_string(), text));
        Some(v)
    } else {
        None
    };
    let cv = config_view(cfg.as_ref(), &mut warnings);
    facts.extend(cv.facts.iter().cloned());

    // Summary and state.
    let summary = match dir.join("summary.json") {
        p if p.is_file() => Some(read_json(&p)?),
        _ => {
            warnings
                .push("no summary.json: versions, timings and the stop reason are unknown".into());
            None
        }
    };
    let state = match dir.join("state.json") {
        p if p.is_file() => read_json(&p).ok(),
        _ => None,
    };
    if let Some(s) = &summary {
        for (k, v) in flatten_facts(s) {
            if !facts.iter().any(|(a, _)| a.eq_ignore_ascii_case(&k)) {
                facts.push((k, v));
            }
        }
        appendix.push((
            "Summary (summary.json)".to_string(),
            serde_json::to_string_pretty(&strip_arrays(s)).unwrap_or_default(),
        ));
    }
    // Versions and timings of the command that wrote the session (twr's run.json).
    if let Some(run) = dir
        .join("run.json")
        .is_file()
        .then(|| read_json(&dir.join("run.json")))
        .transpose()?
    {
        for (k, v) in flatten_facts(&run) {
            if !facts.iter().any(|(a, _)| a.eq_ignore_ascii_case(&k)) {
                facts.push((k, v));
            }
        }
    }
    let space: Option<SpaceJson> = match dir.join("space.json") {
        p if p.is_file() => space_from(&read_json(&p)?),
        _ => None,
    }
    .or_else(|| {
        summary
            .as_ref()
            .and_then(|s| s.get("space"))
            .and_then(space_from)
    })
    .or_else(|| {
        state
            .as_ref()
            .and_then(|s| s.get("space"))
            .and_then(space_from)
    })
    .or_else(|| cfg.as_ref().and_then(pair_space));
    if let Some(w) = summary
        .as_ref()
        .and_then(|s| s.pointer("/si/warnings"))
        .and_then(Value::as_array)
    {
        warnings.extend(
            w.iter()
                .filter_map(Value::as_str)
                .map(|w| format!("identification: {w}")),
        );
    }
    if let Some(stop) = summary.as_ref().and_then(|s| s.get("stop")) {
        if let Some(r) = stop.get("reason").and_then(Value::as_str) {
            if r != "complete" && r != "goal" {
                warnings.push(format!(
                    "the iteration stopped: {}",
                    serde_json::to_string(stop).unwrap_or_default()
                ));
            }
        }
    }

    // Target.
    let tpath = find_ts(dir, "target")
        .ok_or_else(|| io(dir, "no target.csv (the target the session replicates)"))?;
    let traw = read_ts(&tpath)?;
    let target = match &space {
        Some(sp) if !sp.dofs.iter().all(|d| traw.index_of(d).is_some()) => {
            to_dofs(&traw, &sp.dofs, Some(sp), &tpath)?
        }
        Some(sp) => {
            let r: Vec<&str> = sp.dofs.iter().map(String::as_str).collect();
            traw.select(&r).map_err(|e| io(&tpath, e))?
        }
        None => traw,
    };
    let dofs: Vec<String> = target.names().to_vec();
    let units: Vec<String> = target
        .units()
        .iter()
        .enumerate()
        .map(|(i, u)| {
            if !u.is_empty() {
                u.clone()
            } else {
                space
                    .as_ref()
                    .and_then(|s| s.units.get(i).cloned())
                    .unwrap_or_else(|| "m".into())
            }
        })
        .collect();
    let fs = target.fs();
    let trms: Vec<f64> = target.data().iter().map(|c| rms(c)).collect();
    let tmax = trms.iter().cloned().fold(0.0, f64::max);
    let zero_target: Vec<bool> = trms.iter().map(|&r| r <= 1e-9 * tmax).collect();
    let norm: Vec<f64> = trms
        .iter()
        .zip(&zero_target)
        .map(|(&r, &z)| if z { tmax } else { r })
        .collect();
    let controlled: Vec<bool> = match &space {
        Some(sp) if !sp.controlled.is_empty() => {
            dofs.iter().map(|d| sp.controlled.contains(d)).collect()
        }
        _ => {
            if space.is_none() {
                warnings
                    .push("no control space (space.json): every DOF is taken as controlled".into());
            }
            vec![true; dofs.len()]
        }
    };
    let block = cv.block.min(target.len()) & !1;
    let ctx = Ctx {
        fs,
        band: cv.band,
        welch: WelchConfig::with_block(block.max(16)),
        dofs: dofs.clone(),
        units,
        target,
        norm,
        zero_target,
    };
    facts.push((
        "Target file".into(),
        format!(
            "{} ({}), {} s at {} Hz",
            tpath
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
            dofs.iter()
                .zip(&controlled)
                .map(|(d, c)| if *c {
                    d.clone()
                } else {
                    format!("{d} (uncontrolled)")
                })
                .collect::<Vec<_>>()
                .join(", "),
            fmt_sig(ctx.target.duration(), 4),
            fmt_sig(fs, 6)
        ),
    ));
    facts.push((
        "Band".into(),
        format!("{}-{} Hz", fmt_sig(cv.band.0, 3), fmt_sig(cv.band.1, 4)),
    ));

    // Updates.
    let mut updates = Vec::new();
    for (n, p) in update_dirs(dir)? {
        let drive = match find_ts(&p, "drive") {
            Some(f) => Some(read_ts(&f)?),
            None => {
                warnings.push(format!("{}: no drive.csv", p.display()));
                None
            }
        };
        let response = match find_ts(&p, "response") {
            Some(f) => {
                let r = to_dofs(&read_ts(&f)?, &dofs, space.as_ref(), &f)?;
                Some(align(r, &ctx.target, cv.pad_s, &f, &mut warnings)?)
            }
            None => {
                warnings.push(format!(
                    "{}: no response.csv (update not played?)",
                    p.display()
                ));
                None
            }
        };
        let metrics = match p.join("metrics.json") {
            m if m.is_file() => Some(read_json(&m)?),
            _ => None,
        };
        updates.push(Update {
            number: n,
            drive,
            response,
            metrics,
        });
    }
    let played: Vec<&Update> = updates.iter().filter(|u| u.response.is_some()).collect();
    if played.is_empty() {
        warnings.push("no played update (update_NNN/response.csv) in the session".into());
    }
    facts.push(("Updates played".into(), played.len().to_string()));

    // SI.
    let si_dir = dir.join("si");
    let si_resp = match last_with_prefix(&si_dir, "response") {
        Some(p) => match to_dofs(&read_ts(&p)?, &dofs, space.as_ref(), &p) {
            Ok(s) => Some(s),
            Err(e) => {
                warnings.push(e.to_string());
                None
            }
        },
        None => {
            warnings.push("no si/response.csv: the identification response is not shown".into());
            None
        }
    };
    let si_drive = last_with_prefix(&si_dir, "drive")
        .map(|p| read_ts(&p))
        .transpose()?;

    // FRF.
    let frf_path = dir.join("frf.json");
    let frf: Option<FrfJson> = if frf_path.is_file() {
        Some(
            serde_json::from_value(read_json(&frf_path)?)
                .map_err(|e| io(&frf_path, format!("not an FRF file: {e}")))?,
        )
    } else {
        warnings.push("no frf.json: the FRF figures are left out".into());
        None
    };

    let metrics: Vec<(usize, Vec<DofMetrics>)> = played
        .iter()
        .map(|u| (u.number, ctx.metrics(u.response.as_ref().expect("played"))))
        .collect();

    let mut sections = Vec::new();
    sections.push(results_section(&ctx, &controlled, &played, &metrics));
    if let (Some(first), Some(last)) = (played.first(), played.last()) {
        sections.push(spectra_section(&ctx, si_resp.as_ref(), first, last));
        sections.push(traces_section(&ctx, &controlled, first, last, opts.window)?);
    }
    if let Some(f) = &frf {
        sections.push(frf_section(f, &ctx, space.as_ref()));
    }
    if let Some(sum) = &summary {
        let backoff = last_update_state(dir)
            .or_else(|| state.clone())
            .and_then(|s| crate::trust::backoff_of(&s));
        if let Some(sec) =
            crate::trust::trust_section(&crate::trust::history_trust(sum), ctx.band, backoff)
        {
            sections.push(sec);
        }
    }
    sections.push(drive_section(&cv, si_drive.as_ref(), &updates));

    let title = opts.title.clone().unwrap_or_else(|| {
        format!(
            "TWR session {}",
            dir.file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default()
        )
    });
    facts.push((
        "Report".into(),
        format!("twr-report {}", env!("CARGO_PKG_VERSION")),
    ));
    Ok(ReportData {
        title,
        facts,
        warnings,
        sections,
        appendix,
    })
}

/// Scalar fields of a JSON object (one level of nesting flattened as `a.b`), for the
/// header.
fn flatten_facts(v: &Value) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let Some(obj) = v.as_object() else { return out };
    for (k, x) in obj {
        match x {
            Value::Object(inner) => {
                for (k2, y) in inner {
                    if let Some(s) = scalar(y) {
                        out.push((format!("{k}.{k2}"), s));
                    }
                }
            }
            other => {
                if let Some(s) = scalar(other) {
                    out.push((k.clone(), s));
                }
            }
        }
    }
    out
}

fn scalar(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(match n.as_f64() {
            Some(f) if n.is_f64() => crate::plot::format_number(f),
            _ => n.to_string(),
        }),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    }
}

/// The JSON with long arrays shortened (for the appendix).
fn strip_arrays(v: &Value) -> Value {
    match v {
        Value::Array(a) if a.len() > 20 => Value::String(format!("[{} values]", a.len())),
        Value::Array(a) => Value::Array(a.iter().map(strip_arrays).collect()),
        Value::Object(o) => Value::Object(
            o.iter()
                .map(|(k, v)| (k.clone(), strip_arrays(v)))
                .collect(),
        ),
        other => other.clone(),
    }
}

/// The engine's relative error of `dof` from an update's metrics.json, if present.
fn engine_error(m: &Value, dof: &str) -> Option<f64> {
    m.get("errors")
        .and_then(|e| e.get(dof))
        .and_then(Value::as_f64)
        .or_else(|| {
            // A list of twr-core ChannelMetrics.
            m.as_array()
                .or_else(|| m.get("channels").and_then(Value::as_array))?
                .iter()
                .find(|c| c.get("channel").and_then(Value::as_str) == Some(dof))?
                .get("relative_rms_error")?
                .as_f64()
        })
}

fn results_section(
    ctx: &Ctx,
    controlled: &[bool],
    played: &[&Update],
    metrics: &[(usize, Vec<DofMetrics>)],
) -> Section {
    let mut sec = Section {
        title: "Results".into(),
        ..Default::default()
    };
    let Some((last_n, last)) = metrics.last() else {
        sec.text.push("No update was played.".into());
        return sec;
    };
    let last_upd = played.last().expect("played");
    // Final errors per DOF.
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
    sec.tables.push(t);

    // Per update, the engine's numbers.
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
        let s = |k: &str| {
            j.and_then(|j| j.get(k)).map(|v| match v {
                Value::String(s) => s.clone(),
                Value::Array(a) => a
                    .iter()
                    .filter_map(Value::as_str)
                    .collect::<Vec<_>>()
                    .join(", "),
                Value::Number(n) => n.as_f64().map_or(n.to_string(), |f| fmt_sig(f, 4)),
                other => other.to_string(),
            })
        };
        let mut row = vec![
            u.number.to_string(),
            s("stage").unwrap_or_default(),
            s("updated").unwrap_or_default(),
        ];
        for (i, d) in ctx.dofs.iter().enumerate() {
            row.push(pct(j.and_then(|j| engine_error(j, d)).unwrap_or(m[i].rel)));
        }
        row.push(
            j.and_then(|j| j.get("error"))
                .and_then(Value::as_f64)
                .map_or("-".into(), pct),
        );
        row.push(
            j.and_then(|j| j.get("drive_scale"))
                .and_then(Value::as_f64)
                .map_or("-".into(), |v| fmt_sig(v, 4)),
        );
        per.rows.push(row);
    }
    sec.tables.push(per);
    sec.tables.push(damage_table(ctx, played, metrics));

    // Convergence figure.
    let xs: Vec<f64> = metrics.iter().map(|(n, _)| *n as f64).collect();
    let mut rel = Vec::new();
    let mut sig = Vec::new();
    let mut db = Vec::new();
    for (i, d) in ctx.dofs.iter().enumerate() {
        let c = palette::cycle(i);
        let tag = if controlled[i] {
            d.clone()
        } else {
            format!("{d} (uncontrolled)")
        };
        rel.push(
            Series::line(
                &tag,
                xs.clone(),
                metrics.iter().map(|(_, m)| 100.0 * m[i].rel).collect(),
                c,
            )
            .width(2)
            .with_markers(),
        );
        if !ctx.zero_target[i] {
            sig.push(
                Series::line(
                    &tag,
                    xs.clone(),
                    metrics.iter().map(|(_, m)| 100.0 * m[i].signal).collect(),
                    c,
                )
                .width(2)
                .with_markers(),
            );
            db.push(
                Series::line(
                    &tag,
                    xs.clone(),
                    metrics
                        .iter()
                        .map(|(_, m)| m[i].max_db.unwrap_or(f64::NAN))
                        .collect(),
                    c,
                )
                .width(2)
                .with_markers(),
            );
        }
    }
    // Monitors (errors in another space, e.g. the true positions).
    let mut mon: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for u in played {
        if let Some(m) = u
            .metrics
            .as_ref()
            .and_then(|m| m.get("monitors"))
            .and_then(Value::as_object)
        {
            for (space, errs) in m {
                if let Some(errs) = errs.as_object() {
                    for (d, v) in errs {
                        let key = format!("{d} ({space})");
                        let e = mon
                            .entry(key)
                            .or_insert_with(|| vec![f64::NAN; played.len()]);
                        let idx = played
                            .iter()
                            .position(|p| p.number == u.number)
                            .unwrap_or(0);
                        e[idx] = v.as_f64().unwrap_or(f64::NAN) * 100.0;
                    }
                }
            }
        }
    }
    // A monitor equal to what TWR observes (e.g. `sensed` when it observes the sensed
    // positions) repeats a curve: only those that differ are drawn.
    let mut k = 0;
    for (label, ys) in mon {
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
    sec.figures.push(Figure::new(
        "convergence",
        FigureKind::Convergence,
        "Error per update",
        "Relative rms error (zero-target DOFs relative to the largest target rms), signal rms error \
         (positive: response too small) and the largest |ASD error| in the band, for each update.",
        panels,
        3,
    ));
    sec
}

fn spectra_section(ctx: &Ctx, si: Option<&Signals>, first: &Update, last: &Update) -> Section {
    let mut sec = Section {
        title: "Spectra".into(),
        ..Default::default()
    };
    let fmax = ctx.fs / 2.0;
    let xr = (ctx.fs / ctx.welch.block as f64, fmax);
    let fr = first.response.as_ref().expect("played");
    let lr = last.response.as_ref().expect("played");
    let mut asd = Vec::new();
    let mut err = Vec::new();
    for (i, d) in ctx.dofs.iter().enumerate() {
        let (_, u) = ctx.unit(i);
        let mut s = Vec::new();
        if !ctx.zero_target[i] {
            s.extend(asd_series(
                ctx,
                i,
                ctx.target.channel(i),
                "target",
                palette::TARGET,
                4,
            ));
        }
        // The SI drives a zero-target DOF with noise at the translation's level: its
        // response would dwarf what the iteration leaves there.
        if let (Some(si), false) = (si, ctx.zero_target[i]) {
            s.extend(asd_series(
                ctx,
                i,
                si.channel(i),
                "SI response",
                palette::SI,
                1,
            ));
        }
        if first.number != last.number {
            s.extend(asd_series(
                ctx,
                i,
                fr.channel(i),
                &format!("update {}", first.number),
                palette::FIRST,
                1,
            ));
        }
        s.extend(asd_series(
            ctx,
            i,
            lr.channel(i),
            &format!("update {} (last)", last.number),
            palette::LAST,
            2,
        ));
        let title = if ctx.zero_target[i] {
            format!("{d}: response ASD (target 0)")
        } else {
            format!("{d}: target and response ASD")
        };
        let mut p = LinePanel::new(
            title,
            Axis::log("Frequency [Hz]").with_range(xr.0, xr.1),
            Axis::log(format!("ASD [{u}\u{b2}/Hz]")),
            s,
        );
        p.shade_x = shade_outside(ctx.band, fmax);
        asd.push(Panel::Line(p));
        if !ctx.zero_target[i] {
            let mut s = Vec::new();
            if first.number != last.number {
                s.extend(db_series(
                    ctx,
                    i,
                    fr.channel(i),
                    &format!("update {}", first.number),
                    palette::FIRST,
                ));
            }
            s.extend(db_series(
                ctx,
                i,
                lr.channel(i),
                &format!("update {} (last)", last.number),
                palette::LAST,
            ));
            let mut p = LinePanel::new(
                format!("{d}: ASD error"),
                Axis::log("Frequency [Hz]").with_range(xr.0, xr.1),
                Axis::linear("10 log10(ASD response / ASD target) [dB]"),
                s,
            );
            p.shade_x = shade_outside(ctx.band, fmax);
            p.vlines = vec![ctx.band.0, ctx.band.1];
            for y in [3.0, -3.0] {
                p.hlines
                    .push(HLine::reference(y, format!("{y:+} dB"), Rgb(130, 130, 130)));
            }
            p.hlines.push(HLine::reference(0.0, "", Rgb(40, 40, 40)));
            err.push(Panel::Line(p));
        }
    }
    let cols = if asd.len() > 1 { 2 } else { 1 };
    sec.figures.push(Figure::new(
        "spectra",
        FigureKind::Spectra,
        "Target against response spectra (cf. paper figure 1)",
        format!(
            "Auto spectral densities (Welch, Hann, {} lines of {} Hz) of the target, the identification \
             response, and the first and last update's response. Grey: outside the {}-{} Hz band.",
            ctx.welch.block / 2 + 1,
            fmt_sig(ctx.fs / ctx.welch.block as f64, 3),
            fmt_sig(ctx.band.0, 3),
            fmt_sig(ctx.band.1, 4)
        ),
        asd,
        cols,
    ));
    if !err.is_empty() {
        let cols = if err.len() > 1 { 2 } else { 1 };
        sec.figures.push(Figure::new(
            "spectral_error",
            FigureKind::SpectralError,
            "Spectral error (cf. paper figure 2)",
            "ASD error in dB per frequency line (paper eq. 2), first and last update. Lines where the \
             target carries no energy are left out; grey: outside the band; thin lines at ±3 dB.",
            err,
            cols,
        ));
    }
    sec
}

fn default_window(ctx: &Ctx) -> (f64, f64) {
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

fn trace(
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

fn traces_section(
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
            ctrl.push(Panel::Line(LinePanel::new(
                format!("{d}: target and response"),
                xa(),
                Axis::linear(format!("{d} [{u}]")),
                s,
            )));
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
            ctrl.push(Panel::Line(LinePanel::new(
                format!("{d}: error (target - response)"),
                xa(),
                Axis::linear(format!("{d} error [{u}]")),
                s,
            )));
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
            unc.push(Panel::Line(LinePanel::new(
                format!("{d} ({what}): window"),
                xa(),
                Axis::linear(format!("{d} [{u}]")),
                s,
            )));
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
            unc.push(Panel::Line(p));
        }
    }
    let span = format!("{}-{} s", fmt_sig(win.0, 4), fmt_sig(win.1, 4));
    if !ctrl.is_empty() {
        sec.figures.push(Figure::new(
            "traces",
            FigureKind::Traces,
            format!("Controlled DOFs over {span} (cf. paper figure 13)"),
            "Left: target and the first and last update's response; right: the error target - response.",
            ctrl,
            2,
        ));
    }
    if !unc.is_empty() {
        sec.figures.push(Figure::new(
            "uncontrolled",
            FigureKind::Uncontrolled,
            "Uncontrolled and zero-target DOFs",
            format!(
                "The rotation a translation-only TWR leaves to the rig's PID (paper section 4): \
                 over {span} (left) and over the whole record (right, window marked)."
            ),
            unc,
            2,
        ));
    }
    Ok(sec)
}

fn frf_section(f: &FrfJson, ctx: &Ctx, _space: Option<&SpaceJson>) -> Section {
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

/// Peak |x|, peak |dx/dt|, peak |d2x/dt2| of each channel (SI).
fn peaks(s: &Signals) -> Vec<[f64; 3]> {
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

fn drive_section(cv: &CfgView, si: Option<&Signals>, updates: &[Update]) -> Section {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_numbers_keep_four_significant_digits() {
        assert_eq!(fmt_sig(20.0535, 4), "20.05");
        assert_eq!(fmt_sig(0.8223, 4), "0.8223");
        assert_eq!(fmt_sig(3.198458e-5, 4), "3.198e-5");
        assert_eq!(fmt_sig(-0.2154, 4), "-0.2154");
        assert_eq!(fmt_sig(0.0, 4), "0");
        assert_eq!(fmt_sig(f64::NAN, 4), "-");
    }

    #[test]
    fn responses_with_the_engine_padding_are_aligned() {
        let t = Signals::from_channels(10.0, &["Z"], vec![vec![1.0, 2.0, 3.0]]).unwrap();
        let r =
            Signals::from_channels(10.0, &["Z"], vec![vec![0.0, 1.0, 2.0, 3.0, 0.0, 0.0]]).unwrap();
        let mut w = Vec::new();
        let a = align(r.clone(), &t, Some((0.1, 0.2)), Path::new("r.csv"), &mut w).unwrap();
        assert_eq!(a.channel(0), &[1.0, 2.0, 3.0]);
        assert!(w.is_empty());
        let a = align(r, &t, None, Path::new("r.csv"), &mut w).unwrap();
        assert_eq!(a.channel(0), &[0.0, 1.0, 2.0]);
        assert!(w[0].contains("r.csv") && w[0].contains("pad_s"), "{w:?}");
        let short = Signals::from_channels(10.0, &["Z"], vec![vec![1.0]]).unwrap();
        let e = align(short, &t, None, Path::new("s.csv"), &mut w)
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.csv") && e.contains("shorter"), "{e}");
    }
}
