//! What the reference tests share: their fixtures (JSON written by the scripts under
//! `scripts/`, numbers in Python's shortest round-trip text, read back exactly with
//! serde_json's `float_roundtrip`).

use serde_json::Value;

/// The fixture `tests/fixtures/{name}`, parsed.
pub fn fixture(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A JSON array of numbers.
pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}
