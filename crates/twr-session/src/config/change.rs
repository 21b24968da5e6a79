//! A session's configuration as recorded when it started: one home for `twr run`
//! sessions (`session.json`) and offline sessions (`offline.json`). A `config.toml`
//! edited since is refused, naming the first key that changed, unless the change is
//! accepted (`--accept-config-change`), which records it in the session. The rig file
//! the configuration names (`[rig] file`) is part of it: a virtual rig edited between
//! two commands of a session would otherwise change under its FRF and drives unseen.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{refused, toml_at, Refusal, SessionError};

/// `session.json` (and part of `offline.json`): a session's configuration text as recorded, and the changes accepted since.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ConfigRecord {
    /// The session's `config.toml` as written when it started (or as a change was last
    /// accepted).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<String>,
    /// Configuration changes accepted during the session, each as `WHEN: KEY ...`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub config_changes: Vec<String>,
    /// The text of the rig file the configuration names, as it was when the session
    /// started (or a change was last accepted); absent without one (or in a session of
    /// an older twr).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_file: Option<String>,
}

/// The path and text of the rig file the configuration `config_text` names (`[rig]
/// file`, a relative path taken from `base`), when it names one that can be read;
/// never without a `base` (a session that holds no rig file).
pub fn rig_file_text(config_text: &str, base: Option<&Path>) -> Option<(PathBuf, String)> {
    let base = base?;
    let table: toml::Table = toml::from_str(config_text).ok()?;
    let file = table.get("rig")?.get("file")?.as_str()?;
    let path = base.join(file);
    let text = std::fs::read_to_string(&path).ok()?;
    Some((path, text))
}

impl ConfigRecord {
    /// A record of `text`, with no change, and of the rig file it names (a relative
    /// path taken from `base`, the session folder). `base` is `None` for a session
    /// that reads no rig file after it started (an offline one: the rig is real, the
    /// file only named its channels), so that an edit of it is no change.
    pub fn new(text: &str, base: Option<&Path>) -> Self {
        Self {
            config: Some(text.to_string()),
            config_changes: Vec::new(),
            rig_file: rig_file_text(text, base).map(|(_, t)| t),
        }
    }

    /// How `text` (the current `config.toml`, at `path`) differs from the recorded
    /// text, as `KEY = NEW (was OLD)`, or else how the rig file it names does (a
    /// relative path taken from `base`; none without one); `None` when neither does
    /// (or nothing was recorded: a session of an older twr).
    pub fn change(
        &self,
        path: &Path,
        text: &str,
        base: Option<&Path>,
    ) -> Result<Option<String>, SessionError> {
        if let Some(orig) = &self.config {
            if orig != text {
                return Ok(Some(config_change(path, orig, text)?));
            }
        }
        let (Some(orig), Some((rig, now))) = (&self.rig_file, rig_file_text(text, base)) else {
            return Ok(None);
        };
        if *orig == now {
            return Ok(None);
        }
        Ok(Some(format!(
            "the rig file it names, {}, changed: {}",
            rig.display(),
            config_change(&rig, orig, &now)?
        )))
    }

    /// Accepts `text` as the configuration from now on (and the rig file it names as
    /// it is now, with a `base`), recording `change` as `when`.
    pub fn accept(&mut self, text: &str, when: &str, change: &str, base: Option<&Path>) {
        self.config_changes.push(format!("{when}: {change}"));
        self.config = Some(text.to_string());
        if let Some((_, now)) = rig_file_text(text, base) {
            self.rig_file = Some(now);
        }
    }
}

/// Refuses `change` of the `config.toml` at `path` unless `accept`; `record` names
/// the file the accepted change is recorded in.
pub fn refuse_unless_accepted(
    path: &Path,
    change: Option<&str>,
    accept: bool,
    record: &str,
) -> Result<(), SessionError> {
    match change {
        Some(c) if !accept => Err(refused(Refusal::ConfigChanged, format!(
            "{}: changed since the session recorded it: {c}; restore the file, or pass --accept-config-change to continue with it (the change is recorded in {record})",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// The first key whose value differs between two configuration texts, as
/// `KEY = NEW (was OLD)`; `path` names the file in errors.
pub fn config_change(path: &Path, before: &str, after: &str) -> Result<String, SessionError> {
    let parse = |t: &str| -> Result<toml::Value, SessionError> {
        toml::from_str::<toml::Table>(t)
            .map(toml::Value::Table)
            .map_err(toml_at(path))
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
    use crate::layout::RUN_RECORD;

    #[test]
    fn the_first_changed_key_is_named_with_both_values() {
        let p = Path::new("config.toml");
        let a = "seed = 1\n[iteration]\nc2 = 0.8\n";
        let here = Some(Path::new("."));
        let r = ConfigRecord::new(a, here);
        assert_eq!(r.change(p, a, here).unwrap(), None);
        let c = r
            .change(p, &a.replace("0.8", "0.5"), here)
            .unwrap()
            .unwrap();
        assert_eq!(c, "iteration.c2 = 0.5 (was 0.8)");
        let c = r.change(p, "seed = 1\n", here).unwrap().unwrap();
        assert!(c.starts_with("iteration removed"), "{c}");
        let e = refuse_unless_accepted(p, Some(&c), false, RUN_RECORD).unwrap_err();
        assert!(e.to_string().contains("--accept-config-change"), "{e}");
        assert!(refuse_unless_accepted(p, Some(&c), true, RUN_RECORD).is_ok());
        // An older session recorded nothing: nothing to compare.
        assert_eq!(ConfigRecord::default().change(p, a, here).unwrap(), None);
    }

    /// The rig file a configuration names is recorded with it: an edit of it is a
    /// change of the configuration, named by the rig file's key; accepted, the new text
    /// is the reference.
    #[test]
    fn an_edited_rig_file_is_a_change() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("rig.toml"), "preset = \"C\"\n").unwrap();
        let text = "seed = 1\n[rig]\nfile = \"rig.toml\"\n";
        let p = dir.path().join("config.toml");
        let base = Some(dir.path());
        let mut r = ConfigRecord::new(text, base);
        assert_eq!(r.rig_file.as_deref(), Some("preset = \"C\"\n"));
        assert_eq!(r.change(&p, text, base).unwrap(), None);
        // A session that holds no rig file (offline) records none.
        let offline = ConfigRecord::new(text, None);
        assert_eq!(offline.rig_file, None);
        std::fs::write(dir.path().join("rig.toml"), "preset = \"D\"\n").unwrap();
        assert_eq!(offline.change(&p, text, None).unwrap(), None);
        // Nor is a rig file recorded by an older twr's offline session a change.
        assert_eq!(r.change(&p, text, None).unwrap(), None);
        let c = r.change(&p, text, base).unwrap().unwrap();
        assert!(
            c.contains("rig.toml, changed: preset = \"D\" (was \"C\")"),
            "{c}"
        );
        r.accept(text, "now", &c, base);
        assert_eq!(r.change(&p, text, base).unwrap(), None);
        assert_eq!(r.config_changes.len(), 1);
    }
}
