//! JSON helpers: `serde_json` writes a non-finite `f64` as `null`; these read `null`
//! back as NaN, so a case whose error is not finite (e.g. no update played) still
//! merges, to the same bytes a whole run writes.

use serde::{Deserialize, Deserializer};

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
