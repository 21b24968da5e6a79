//! What every TOML rig-file loader does: the name of the preset (or physics bundle) to
//! start from, and the file's own keys written over it.

use serde::Serialize;

/// The string at `key` of a rig file (`preset`, `physics`), taken out of its table:
/// `None` when absent; `err(message)` naming the key, the `allowed` names and the value
/// when it is not a string.
pub(crate) fn string_key<E>(
    value: Option<toml::Value>,
    key: &str,
    allowed: &[&str],
    err: impl FnOnce(String) -> E,
) -> Result<Option<String>, E> {
    match value {
        None => Ok(None),
        Some(toml::Value::String(name)) => Ok(Some(name)),
        Some(v) => Err(err(format!(
            "key `{key}` must be a string (one of {}), got {v}",
            allowed.join(", ")
        ))),
    }
}

/// `base` as a TOML table with the file's keys `user` written over it, tables merged
/// key by key (a file's `[pid_z]` with only `kp` keeps the base's other gains). `None`
/// when `base` does not serialise to a table (an internal error).
pub(crate) fn overlay<T: Serialize>(base: &T, user: toml::Table) -> Option<toml::Table> {
    match toml::Value::try_from(base) {
        Ok(toml::Value::Table(mut merged)) => {
            merge(&mut merged, user);
            Some(merged)
        }
        _ => None,
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// The message of an internal error: the parameters of a rig did not serialise.
pub(crate) const DO_NOT_SERIALISE: &str = "internal error: parameters do not serialise";
