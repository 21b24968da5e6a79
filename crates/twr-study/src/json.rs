//! JSON helpers: `serde_json` writes a non-finite `f64` as `null`; these read `null`
//! back as NaN, so a case whose error is not finite (e.g. no update played) still
//! merges, to the same bytes a whole run writes. And a count written as a number or
//! as the list it counts.

use serde::{Deserialize, Deserializer};
use serde_json::Value;

/// An `f64`, `null` read as NaN.
pub fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// A list of `f64`, each `null` read as NaN.
pub fn vec_f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|x| x.unwrap_or(f64::NAN))
        .collect())
}

/// A count given as a number, or as a list (its length); `null` or absent: `None`.
pub fn count_or_list<'de, D: Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    const WHAT: &str = "iterations must be a count or a list";
    match Option::<Value>::deserialize(d)? {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Array(a)) => Ok(Some(a.len())),
        Some(Value::Number(n)) => n
            .as_u64()
            .map(|n| Some(n as usize))
            .ok_or_else(|| serde::de::Error::custom(WHAT)),
        Some(_) => Err(serde::de::Error::custom(WHAT)),
    }
}

#[cfg(test)]
mod tests {
    use super::{count_or_list, f64_or_nan, vec_f64_or_nan};
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct T {
        #[serde(deserialize_with = "f64_or_nan")]
        x: f64,
        #[serde(deserialize_with = "vec_f64_or_nan")]
        v: Vec<f64>,
    }

    #[test]
    fn null_reads_as_nan_and_numbers_exactly() {
        let t: T = serde_json::from_str(r#"{"x": null, "v": [0.1, null, 1e-300]}"#).unwrap();
        assert!(t.x.is_nan());
        assert_eq!(t.v[0], 0.1);
        assert!(t.v[1].is_nan());
        assert_eq!(t.v[2], 1e-300);
        let t: T = serde_json::from_str(r#"{"x": 0.30000000000000004, "v": []}"#).unwrap();
        assert_eq!(t.x, 0.1 + 0.2);
    }

    #[derive(Deserialize)]
    struct N {
        #[serde(default, deserialize_with = "count_or_list")]
        n: Option<usize>,
    }

    #[test]
    fn a_count_reads_from_a_number_or_a_list_and_nothing_else() {
        let n = |text: &str| serde_json::from_str::<N>(text).map(|v| v.n);
        assert_eq!(n(r#"{"n": 13}"#).unwrap(), Some(13));
        assert_eq!(n(r#"{"n": [{}, {}, {}]}"#).unwrap(), Some(3));
        assert_eq!(n(r#"{"n": null}"#).unwrap(), None);
        assert_eq!(n("{}").unwrap(), None);
        for bad in [r#"{"n": -1}"#, r#"{"n": 2.5}"#, r#"{"n": "8"}"#] {
            let e = n(bad).unwrap_err().to_string();
            assert!(e.contains("a count or a list"), "{bad}: {e}");
        }
    }
}
