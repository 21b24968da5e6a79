//! A session's configuration as recorded when it started: one home for `twr run`
//! sessions (`session.json`) and offline sessions (`offline.json`). A `config.toml`
//! edited since is refused, naming the first key that changed, unless the change is
//! accepted (`--accept-config-change`), which records it in the session.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::IterError;

/// The record file of a `twr run` session.
pub const RUN_RECORD: &str = "session.json";

/// A session's configuration text as recorded, and the changes accepted since.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ConfigRecord {
    /// The session's `config.toml` as written when it started (or as a change was last
    /// accepted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<String>,
    /// Configuration changes accepted during the session, each as `WHEN: KEY ...`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub config_changes: Vec<String>,
}

impl ConfigRecord {
    /// A record of `text`, with no change.
    pub fn new(text: &str) -> Self {
        Self {
            config: Some(text.to_string()),
            config_changes: Vec::new(),
        }
    }

    /// How `text` (the current `config.toml`, at `path`) differs from the recorded
    /// text, as `KEY = NEW (was OLD)`; `None` when it does not (or nothing was
    /// recorded: a session of an older twr).
    pub fn change(&self, path: &Path, text: &str) -> Result<Option<String>, IterError> {
        match &self.config {
            Some(orig) if orig != text => Ok(Some(config_change(path, orig, text)?)),
            _ => Ok(None),
        }
    }

    /// Accepts `text` as the configuration from now on, recording `change` as `when`.
    pub fn accept(&mut self, text: &str, when: &str, change: &str) {
        self.config_changes.push(format!("{when}: {change}"));
        self.config = Some(text.to_string());
    }
}

/// Refuses `change` of the `config.toml` at `path` unless `accept`; `record` names
/// the file the accepted change is recorded in.
pub fn refuse_unless_accepted(
    path: &Path,
    change: Option<&str>,
    accept: bool,
    record: &str,
) -> Result<(), IterError> {
    match change {
        Some(c) if !accept => Err(IterError::Refused(format!(
            "{}: changed since the session recorded it: {c}; restore the file, or pass --accept-config-change to continue with it (the change is recorded in {record})",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// The first key whose value differs between two configuration texts, as
/// `KEY = NEW (was OLD)`; `path` names the file in errors.
pub fn config_change(path: &Path, before: &str, after: &str) -> Result<String, IterError> {
    let parse = |t: &str| -> Result<toml::Value, IterError> {
        toml::from_str::<toml::Table>(t)
            .map(toml::Value::Table)
            .map_err(|e| IterError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    };
    let (a, b) = (parse(before)?, parse(after)?);
    Ok(first_difference("", &a, &b).unwrap_or_else(|| "its layout (no value)".into()))
}

/// The first dotted key at which `a` and `b` differ (`KEY = B (was A)`).
fn first_difference(key: &str, a: &toml::Value, b: &toml::Value) -> Option<String> {
    let join = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(u), Some(v)) => first_difference(&join(k), u, v),
                (Some(u), None) => Some(format!("{} removed (was {u})", join(k))),
                (None, Some(v)) => Some(format!("{} = {v} added", join(k))),
                (None, None) => None,
            })
        }
        _ if a == b => None,
        _ => Some(format!("{key} = {b} (was {a})")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_changed_key_is_named_with_both_values() {
        let p = Path::new("config.toml");
        let a = "seed = 1\n[iteration]\nc2 = 0.8\n";
        let r = ConfigRecord::new(a);
        assert_eq!(r.change(p, a).unwrap(), None);
        let c = r.change(p, &a.replace("0.8", "0.5")).unwrap().unwrap();
        assert_eq!(c, "iteration.c2 = 0.5 (was 0.8)");
        let c = r.change(p, "seed = 1\n").unwrap().unwrap();
        assert!(c.starts_with("iteration removed"), "{c}");
        let e = refuse_unless_accepted(p, Some(&c), false, RUN_RECORD).unwrap_err();
        assert!(e.to_string().contains("--accept-config-change"), "{e}");
        assert!(refuse_unless_accepted(p, Some(&c), true, RUN_RECORD).is_ok());
        // An older session recorded nothing: nothing to compare.
        assert_eq!(ConfigRecord::default().change(p, a).unwrap(), None);
    }
}
