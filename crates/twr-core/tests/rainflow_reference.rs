//! Rainflow counting and pseudo-damage against the Python package `rainflow`
//! (`rainflow.extract_cycles`), on the seeded synthetic cases of
//! `tests/fixtures/rainflow_reference.json` (made by `scripts/make_rainflow_fixture.py`;
//! the nCode RPC III case is checked through the `twr rainflow` binary in twr-cli).
//!
//! Cycle for cycle: the same number of cycles in the same order, each with the same
//! count and the same start and end sample indices (exact), and the same range and
//! mean. Range and mean are one subtraction or addition of two input samples, so they
//! are compared exactly too (the fixture's numbers are Python's shortest round-trip
//! text, parsed back exactly with serde_json's `float_roundtrip`). Pseudo-damage must equal the fixture's sum over `rainflow`'s cycles to
//! 1e-12 relative (both sum in cycle order; `powf` and Python's `**` may differ by an
//! ulp per term).

mod common;

use common::{fixture, floats};
use serde_json::Value;
use twr_core::durability::{pseudo_damages, rainflow, Cycle};

fn assert_same_cycles(name: &str, got: &[Cycle], want: &Value) {
    let want = want.as_array().expect("cycles");
    assert_eq!(got.len(), want.len(), "{name}: number of cycles");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        let w = floats(w);
        let g_tuple = [g.range, g.mean, g.count, g.start as f64, g.end as f64];
        assert_eq!(g_tuple.as_slice(), w.as_slice(), "{name}: cycle {k}");
    }
}

#[test]
fn synthetic_cases_match_rainflow_extract_cycles() {
    let fx = fixture("rainflow_reference.json");
    let slopes = floats(&fx["slopes"]);
    let cases = fx["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let x = floats(&case["x"]);
        let cycles = rainflow(&x).unwrap();
        assert_same_cycles(name, &cycles, &case["cycles"]);
        let got = pseudo_damages(&x, &slopes).unwrap();
        for (m, (g, w)) in slopes.iter().zip(got.iter().zip(floats(&case["damage"]))) {
            let rel = (g - w).abs() / w;
            assert!(rel < 1e-12, "{name}: damage m={m}: {g} vs {w} ({rel:e})");
        }
    }
}

#[test]
fn the_cases_exercise_full_half_and_tied_cycles() {
    // A check of the fixture itself: it must hold full and half cycles and exactly
    // equal consecutive ranges, or the comparison above would prove less.
    let fx = fixture("rainflow_reference.json");
    for case in fx["cases"].as_array().unwrap() {
        let c: Vec<Vec<f64>> = case["cycles"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        assert!(c.iter().any(|c| c[2] == 1.0) && c.iter().any(|c| c[2] == 0.5));
    }
    let plateaus = floats(&fx["cases"][2]["x"]);
    assert!(plateaus.windows(2).any(|w| w[0] == w[1]));
}
