//! `twr rainflow` and `twr metrics --damage` driven as a user would, against the
//! `rainflow` Python package's cycles in twr-core's fixture
//! (`crates/twr-core/tests/fixtures/rainflow_reference.json`, made by
//! `scripts/make_rainflow_fixture.py`): the real nCode RPC III file and the seeded
//! synthetic cases written to CSV (shortest round-trip text, so the samples are exact).

mod common;

use common::folders::assert_refusal;
use common::{assert_ok, floats, json, metrics, ok, s, twr};
use serde_json::Value;
use std::path::{Path, PathBuf};
use twr_core::Signals;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture() -> Value {
    json(&root().join("crates/twr-core/tests/fixtures/rainflow_reference.json"))
}

/// The cycles of `got` (twr's JSON objects) equal `want` (the fixture's
/// `[range, mean, count, start, end]` rows): counts and indices exactly, range and mean
/// to 1e-12 relative to the largest range (the fixture's text is shortest round-trip,
/// so in practice they are equal).
fn assert_cycles(what: &str, got: &Value, want: &Value) {
    let (got, want) = (got.as_array().unwrap(), want.as_array().unwrap());
    assert_eq!(got.len(), want.len(), "{what}: number of cycles");
    let scale = want
        .iter()
        .map(|w| w[0].as_f64().unwrap())
        .fold(0.0, f64::max);
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        let w = floats(w);
        assert_eq!(g["count"].as_f64().unwrap(), w[2], "{what} cycle {k} count");
        assert_eq!(g["start"].as_f64().unwrap(), w[3], "{what} cycle {k} start");
        assert_eq!(g["end"].as_f64().unwrap(), w[4], "{what} cycle {k} end");
        for (field, i) in [("range", 0), ("mean", 1)] {
            let d = (g[field].as_f64().unwrap() - w[i]).abs();
            assert!(d <= 1e-12 * scale, "{what} cycle {k} {field}: {g} vs {w:?}");
        }
    }
}

fn assert_damage(what: &str, got: &Value, want: &Value) {
    for (g, w) in got.as_array().unwrap().iter().zip(floats(want)) {
        let d = g["damage"].as_f64().unwrap();
        assert!(
            (d - w).abs() <= 1e-12 * w,
            "{what} m={}: {d} vs {w}",
            g["slope"]
        );
    }
}

#[test]
fn rainflow_of_the_ncode_file_matches_the_rainflow_package() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rf.json");
    let file = root().join("crates/twr-formats/tests/data/ncode_5ch.rsp");
    let stdout = ok(&["rainflow", s(&file), "--json", s(&out)]);
    assert!(stdout.contains("D (m=8)"), "{stdout}");
    let got = json(&out);
    let fx = fixture();
    let want = fx["ncode"]["channels"].as_array().unwrap();
    let chans = got["channels"].as_array().unwrap();
    assert_eq!(chans.len(), want.len());
    for (g, w) in chans.iter().zip(want) {
        let name = w["channel"].as_str().unwrap();
        assert_eq!(g["channel"], w["channel"]);
        assert_cycles(name, &g["cycles"], &w["cycles"]);
        assert_damage(name, &g["damage"], &w["damage"]);
    }
    // The millimetre channel was counted in metres.
    assert_eq!(chans[4]["unit"], "m");
}

#[test]
fn rainflow_of_synthetic_csv_files_and_one_channel() {
    let dir = tempfile::tempdir().unwrap();
    let fx = fixture();
    for case in fx["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let x = floats(&case["x"]);
        let n = x.len();
        // A second channel, so --channel has something to leave out.
        let rec = Signals::from_channels(100.0, &["other", name], vec![vec![0.0; n], x]).unwrap();
        let csv = dir.path().join(format!("{name}.csv"));
        twr_formats::write_signals(&csv, &rec).unwrap();
        let out = dir.path().join(format!("{name}.json"));
        ok(&[
            "rainflow",
            s(&csv),
            "--channel",
            name,
            "--slope",
            "3",
            "--slope",
            "5",
            "--slope",
            "8",
            "--json",
            s(&out),
        ]);
        let got = json(&out);
        let chans = got["channels"].as_array().unwrap();
        assert_eq!(chans.len(), 1);
        assert_cycles(name, &chans[0]["cycles"], &case["cycles"]);
        assert_damage(name, &chans[0]["damage"], &case["damage"]);
    }
    // An unknown channel is refused with the names there are.
    let csv = dir.path().join("random.csv");
    let o = twr(&["rainflow", s(&csv), "--channel", "nope"]);
    assert_refusal(&o, 1, &["nope", "random"]);
}

#[test]
fn metrics_damage_reports_ratios_per_channel_and_slope() {
    let dir = tempfile::tempdir().unwrap();
    let fx = fixture();
    let x = floats(&fx["cases"][1]["x"]);
    // Response: 10 % too large on "a" (ratio 1.1^m), exact on "b".
    let t = Signals::from_channels(200.0, &["a", "b"], vec![x.clone(), x.clone()]).unwrap();
    let r = Signals::from_channels(
        200.0,
        &["a", "b"],
        vec![x.iter().map(|v| 1.1 * v).collect(), x],
    )
    .unwrap();
    let (tp, rp, out) = (
        dir.path().join("t.csv"),
        dir.path().join("r.csv"),
        dir.path().join("m.json"),
    );
    twr_formats::write_signals(&tp, &t).unwrap();
    twr_formats::write_signals(&rp, &r).unwrap();
    let o = metrics(&tp, &rp, &["--block", "512", "--damage", "--json", s(&out)]);
    let stdout = assert_ok(&o);
    assert!(
        stdout.contains("D target") && stdout.contains("ratio"),
        "{stdout}"
    );
    let m = json(&out);
    let want_t = floats(&fx["cases"][1]["damage"]);
    for (c, gain) in [(0, 1.1f64), (1, 1.0)] {
        let d = m["channels"][c]["damage"].as_array().unwrap();
        assert_eq!(d.len(), 3, "default slopes 3, 5, 8");
        for (s, wt) in d.iter().zip(&want_t) {
            let slope = s["slope"].as_f64().unwrap();
            let ratio = s["damage_ratio"].as_f64().unwrap();
            let want = gain.powf(slope);
            assert!(
                (ratio - want).abs() < 1e-9 * want,
                "ch {c} m={slope}: {ratio}"
            );
            let dt = s["damage_target"].as_f64().unwrap();
            assert!((dt - wt).abs() < 1e-12 * wt);
        }
    }
    // --slope without --damage is a usage error.
    assert_eq!(metrics(&tp, &rp, &["--slope", "4"]).status.code(), Some(2));
    // A nonsense slope is refused naming the option.
    let o = metrics(&tp, &rp, &["--damage", "--slope=-1"]);
    assert_refusal(&o, 1, &["--slope", "-1"]);
}
