//! The range checks of every rig's validation. A check names the key (with its index
//! for per-actuator arrays) and the value, and says what is allowed; each rig's error
//! type adds the file or "rig parameters" it came from.

/// A refused value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Refusal {
    /// The key, e.g. `valve_span_v_per_m[1]` or `pid_z.kp`.
    pub key: String,
    /// The value as written.
    pub value: String,
    /// What is allowed.
    pub reason: String,
}

/// A refusal of `value` at `key` for `reason`.
pub(crate) fn refuse(key: &str, value: impl ToString, reason: &str) -> Refusal {
    Refusal {
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// Refuses `v` at `key` unless `ok`.
fn require(ok: bool, key: &str, v: f64, reason: &str) -> Result<(), Refusal> {
    if ok {
        Ok(())
    } else {
        Err(refuse(key, v, reason))
    }
}

/// `v` must be finite and above 0.
pub(crate) fn positive(key: &str, v: f64) -> Result<(), Refusal> {
    require(
        v.is_finite() && v > 0.0,
        key,
        v,
        "must be finite and positive",
    )
}

/// `v` must be finite and not below 0.
pub(crate) fn non_negative(key: &str, v: f64) -> Result<(), Refusal> {
    require(
        v.is_finite() && v >= 0.0,
        key,
        v,
        "must be finite and not negative",
    )
}

/// `v` must be finite.
pub(crate) fn finite(key: &str, v: f64) -> Result<(), Refusal> {
    require(v.is_finite(), key, v, "must be finite")
}

/// Every component of `v` must be finite (the value is written as the whole vector).
pub(crate) fn finite3(key: &str, v: &[f64; 3]) -> Result<(), Refusal> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(refuse(key, format!("{v:?}"), "must be finite"))
    }
}

/// `check(key[i], v[i])` for each element, in order.
pub(crate) fn each<const N: usize>(
    key: &str,
    v: &[f64; N],
    check: fn(&str, f64) -> Result<(), Refusal>,
) -> Result<(), Refusal> {
    v.iter()
        .enumerate()
        .try_for_each(|(i, &x)| check(&format!("{key}[{i}]"), x))
}
