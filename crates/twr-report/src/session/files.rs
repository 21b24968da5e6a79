//! Reading the session folder: the files, the updates, the mapping of rig responses to
//! the DOFs of the control space.

use serde::de::DeserializeOwned;
use serde_json::Value;
use std::path::{Path, PathBuf};
use twr_core::Signals;
use twr_session::schema::{ControlSpace, FrfFile, Progress, UpdateRecord};

use crate::error::ReportError;

/// One update as found on disk.
pub(super) struct Update {
    pub(super) number: usize,
    pub(super) drive: Option<Signals>,
    /// Response in DOFs.
    pub(super) response: Option<Signals>,
    /// The engine's record of the update (`metrics.json`), if readable.
    pub(super) metrics: Option<UpdateRecord>,
}

pub(super) fn io(path: &Path, message: impl std::fmt::Display) -> ReportError {
    ReportError::Io {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

pub(super) fn read_text(path: &Path) -> Result<String, ReportError> {
    std::fs::read_to_string(path).map_err(|e| io(path, e))
}

pub(super) fn read_ts(path: &Path) -> Result<Signals, ReportError> {
    twr_formats::read_signals(path, None).map_err(|e| io(path, e))
}

/// The engine's progress after the session's last update (`update_NNN/state.json`, the
/// engine's [`Progress`]), if there is one and it is readable.
pub(super) fn last_update_state(dir: &Path) -> Option<Progress> {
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
    serde_json::from_str(&read_text(&ups.pop()?.join("state.json")).ok()?).ok()
}

/// The first existing `dir/stem.EXT` for the time-history extensions.
pub(super) fn find_ts(dir: &Path, stem: &str) -> Option<PathBuf> {
    ["csv", "rsp", "drv", "tim"]
        .iter()
        .map(|e| dir.join(format!("{stem}.{e}")))
        .find(|p| p.is_file())
}

/// A session file read into the type twr-iter writes it with; `Ok(None)` with a
/// warning when the file exists but that type cannot read it (a folder written by an
/// older or newer twr, or an edited file): the report goes on without it.
pub(super) fn read_typed<T: DeserializeOwned>(
    path: &Path,
    what: &str,
    warnings: &mut Vec<String>,
) -> Result<Option<T>, ReportError> {
    if !path.is_file() {
        return Ok(None);
    }
    match serde_json::from_str(&read_text(path)?) {
        Ok(v) => Ok(Some(v)),
        Err(e) => {
            warnings.push(format!(
                "{}: not {what} this version of twr reads ({e}); {}",
                path.display(),
                "written by another twr version or edited? It is left out of the report"
            ));
            Ok(None)
        }
    }
}

/// The control space of `space.json` (the engine's [`ControlSpace`], its defaulted
/// fields written out), if the file is there, readable and valid.
pub(super) fn read_space(
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<Option<ControlSpace>, ReportError> {
    let path = dir.join("space.json");
    let Some(space) = read_typed::<ControlSpace>(&path, "a control space", warnings)? else {
        return Ok(None);
    };
    let space = space.completed();
    // A space whose matrices do not match its names would index out of range when
    // mapping responses: refused here, named.
    if let Err(e) = space.validate() {
        warnings.push(format!(
            "{}: {e}; the control space is left out of the report",
            path.display()
        ));
        return Ok(None);
    }
    Ok(Some(space))
}

/// The identified FRF of `frf.json` (the engine's [`FrfFile`]), if the file is there,
/// readable and its arrays match its names and lines.
pub(super) fn read_frf(
    dir: &Path,
    warnings: &mut Vec<String>,
) -> Result<Option<FrfFile>, ReportError> {
    let path = dir.join("frf.json");
    if !path.is_file() {
        warnings.push("no frf.json: the FRF figures are left out".into());
        return Ok(None);
    }
    let Some(frf) = read_typed::<FrfFile>(&path, "an FRF file", warnings)? else {
        return Ok(None);
    };
    // The engine's own shape check (frf.json arrays against outputs x inputs x lines).
    if let Err(e) = frf.to_frf() {
        warnings.push(format!(
            "{}: {e}; the FRF figures are left out",
            path.display()
        ));
        return Ok(None);
    }
    Ok(Some(frf))
}

/// The target in the DOFs of the control space (the engine's own
/// [`ControlSpace::target_from`]), or as it is without a space.
pub(super) fn target_dofs(
    raw: Signals,
    space: Option<&ControlSpace>,
    path: &Path,
) -> Result<Signals, ReportError> {
    match space {
        Some(sp) => sp.target_from(&raw).map_err(|e| io(path, e)),
        None => Ok(raw),
    }
}

/// DOFs `dofs` of a response: as they are if it carries every one by name, else
/// through the control space (the engine's own [`ControlSpace::to_dofs`]).
pub(super) fn to_dofs(
    resp: &Signals,
    dofs: &[String],
    space: Option<&ControlSpace>,
    path: &Path,
) -> Result<Signals, ReportError> {
    let names: Vec<&str> = dofs.iter().map(String::as_str).collect();
    if dofs.iter().all(|d| resp.index_of(d).is_some()) {
        return resp.select(&names).map_err(|e| io(path, e));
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
    sp.to_dofs(resp)
        .map_err(|e| io(path, format!("mapping to the DOFs of space.json: {e}")))?
        .select(&names)
        .map_err(|e| io(path, format!("target DOFs in the control space: {e}")))
}

/// The part of an update's response that lines up with the target: the engine plays
/// the target with a quiet lead-in and lead-out (`iteration.pad_s`), so a response may
/// be longer than the target by those.
pub(super) fn align(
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

pub(super) fn update_dirs(dir: &Path) -> Result<Vec<(usize, PathBuf)>, ReportError> {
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
pub(super) fn last_with_prefix(dir: &Path, prefix: &str) -> Option<PathBuf> {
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

/// The JSON with long arrays shortened (for the appendix).
pub(super) fn strip_arrays(v: &Value) -> Value {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    pub(super) fn responses_with_the_engine_padding_are_aligned() {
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
