//! Engineering units at the edge: files may say mm, deg, g, kN or bar; twr computes
//! in SI. Known units are converted on reading and renamed to their SI unit; unknown
//! units are kept as they are (twr cannot know what they mean).

use thiserror::Error;
use twr_core::{SignalError, Signals};

/// Standard gravity, m/s^2 (for `g` units).
pub const G0: f64 = 9.80665;

/// `(unit as written, factor to SI, SI unit)`; matching is case-sensitive because
/// `m` and `M` differ.
const TABLE: &[(&str, f64, &str)] = &[
    ("mm", 1e-3, "m"),
    ("um", 1e-6, "m"),
    ("µm", 1e-6, "m"),
    ("cm", 1e-2, "m"),
    ("in", 0.0254, "m"),
    ("deg", std::f64::consts::PI / 180.0, "rad"),
    ("mrad", 1e-3, "rad"),
    ("mm/s", 1e-3, "m/s"),
    ("mm/s^2", 1e-3, "m/s^2"),
    ("g", G0, "m/s^2"),
    ("G", G0, "m/s^2"),
    ("kN", 1e3, "N"),
    ("bar", 1e5, "Pa"),
    ("kPa", 1e3, "Pa"),
    ("MPa", 1e6, "Pa"),
    ("mV", 1e-3, "V"),
    ("ms", 1e-3, "s"),
];

/// Factor and SI name of a unit, if twr knows it.
pub fn si_factor(unit: &str) -> Option<(f64, &'static str)> {
    TABLE
        .iter()
        .find(|(u, _, _)| *u == unit.trim())
        .map(|(_, f, si)| (*f, *si))
}

/// Why a record could not be converted to SI: a value that overflows once scaled (the
/// one check a sound record can fail after a change of unit).
#[derive(Debug, Clone, PartialEq, Error)]
#[error(transparent)]
pub struct ToSiError(#[from] pub SignalError);

/// The message, for callers that carry reasons as text (twr-iter's refusals).
impl From<ToSiError> for String {
    fn from(e: ToSiError) -> String {
        e.to_string()
    }
}

/// Converts every channel with a known non-SI unit to SI.
pub fn to_si(s: Signals) -> Result<Signals, ToSiError> {
    if s.units().iter().all(|u| si_factor(u).is_none()) {
        return Ok(s);
    }
    let fs = s.fs();
    let names = s.names().to_vec();
    let mut units = s.units().to_vec();
    let mut data = s.into_data();
    for (u, ch) in units.iter_mut().zip(data.iter_mut()) {
        if let Some((factor, si)) = si_factor(u) {
            ch.iter_mut().for_each(|v| *v *= factor);
            *u = si.to_string();
        }
    }
    Ok(Signals::new(fs, names, units, data)?)
}

#[cfg(test)]
mod tests {
    use super::{to_si, Signals, ToSiError};

    #[test]
    fn millimetres_become_metres_and_unknown_units_stay() {
        let s = Signals::new(
            10.0,
            vec!["z".into(), "f".into(), "q".into()],
            vec!["mm".into(), "kN".into(), "furlong".into()],
            vec![vec![1.5], vec![2.0], vec![3.0]],
        )
        .unwrap();
        let si = to_si(s).unwrap();
        assert_eq!(si.units(), &["m", "N", "furlong"]);
        assert!((si.channel(0)[0] - 1.5e-3).abs() < 1e-18);
        assert_eq!(si.channel(1)[0], 2000.0);
        assert_eq!(si.channel(2)[0], 3.0);
    }

    #[test]
    fn a_value_beyond_range_once_in_si_is_refused_with_its_channel() {
        let s = Signals::new(
            10.0,
            vec!["p".into()],
            vec!["MPa".into()],
            vec![vec![1.0, 1e303]],
        )
        .unwrap();
        let e: ToSiError = to_si(s).unwrap_err();
        assert_eq!(
            e.to_string(),
            "channel 'p' has a non-finite sample (inf) at index 1"
        );
        let text: String = e.into();
        assert!(text.starts_with("channel 'p'"), "{text}");
    }
}
