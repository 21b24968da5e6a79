//! The streaming commands (`frf`, `psd`, `info`, `convert`) through the binary: the same
//! results as the whole record in memory, and the same JSON bytes for any `--threads`.

mod common;

use common::fixtures::Lcg;
use common::{floats, json, ok, s};
use std::path::Path;
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::spectra::{psd_matrix, WelchConfig};
use twr_core::Signals;
use twr_formats::rpc3::{self, DataType, Rpc3File, Rpc3WriteOptions};

/// Seeded drives (white, LCG) and responses that mix them with a delay; `len` samples
/// at 512 Hz, longer than one read chunk of the commands (65536) so blocks and Welch
/// segments straddle chunk boundaries.
fn records(len: usize) -> (Signals, Signals) {
    let mut lcg = Lcg(14);
    let mut next = || lcg.unit() - 0.5;
    let x: Vec<Vec<f64>> = (0..2).map(|_| (0..len).map(|_| next()).collect()).collect();
    let y: Vec<Vec<f64>> = (0..3)
        .map(|o| {
            (0..len)
                .map(|t| {
                    let d = if t > o { x[1][t - o - 1] } else { 0.0 };
                    0.8 * x[0][t] - 0.3 * d + 0.05 * next()
                })
                .collect()
        })
        .collect();
    let d = Signals::new(
        512.0,
        vec!["u1".into(), "u2".into()],
        vec!["mm".into(), "mm".into()],
        x,
    )
    .unwrap();
    let r = Signals::new(
        512.0,
        vec!["a1".into(), "a2".into(), "a3".into()],
        vec!["g".into(), "m/s^2".into(), "".into()],
        y,
    )
    .unwrap();
    (d, r)
}

fn write_float(path: &Path, s: &Signals) {
    let f = Rpc3File::from_signals(
        s,
        &Rpc3WriteOptions {
            data_type: DataType::FloatingPoint,
            ..Rpc3WriteOptions::default()
        },
    )
    .unwrap();
    rpc3::write_rpc3(path, &f).unwrap();
}

#[test]
fn frf_json_is_byte_identical_for_any_thread_count_and_equals_the_in_memory_frf() {
    let dir = tempfile::tempdir().unwrap();
    let (d, r) = records(150_000);
    let (dp, rp) = (dir.path().join("d.drv"), dir.path().join("r.rsp"));
    write_float(&dp, &d);
    write_float(&rp, &r);
    let mut outs = Vec::new();
    for threads in ["1", "2", "3"] {
        let out = dir.path().join(format!("frf{threads}.json"));
        ok(&[
            "--threads",
            threads,
            "frf",
            "--drive",
            s(&dp),
            "--response",
            s(&rp),
            "--block",
            "1024",
            "--outputs",
            "a3,a1",
            "--out",
            s(&out),
        ]);
        outs.push(std::fs::read(&out).unwrap());
    }
    assert!(outs[0] == outs[1], "1 and 2 threads differ");
    assert!(outs[0] == outs[2], "1 and 3 threads differ");
    // The whole records in memory, through the library: the same numbers exactly.
    let dm = twr_formats::read_signals(&dp, None).unwrap();
    let rm = twr_formats::read_signals(&rp, None)
        .unwrap()
        .select(&["a3", "a1"])
        .unwrap();
    let want = estimate_frf(&dm, &rm, &WelchConfig::with_block(1024), Estimator::H1).unwrap();
    let j: serde_json::Value = serde_json::from_slice(&outs[0]).unwrap();
    assert_eq!(j["outputs"], serde_json::json!(["a3", "a1"]));
    assert_eq!(j["averages"].as_u64().unwrap() as usize, want.averages);
    for o in 0..2 {
        for i in 0..2 {
            let re = floats(&j["h_re"][o][i]);
            let im = floats(&j["h_im"][o][i]);
            let h = want.h_of(o, i);
            assert_eq!(
                re,
                h.iter().map(|c| c.re).collect::<Vec<_>>(),
                "h_re[{o}][{i}]"
            );
            assert_eq!(
                im,
                h.iter().map(|c| c.im).collect::<Vec<_>>(),
                "h_im[{o}][{i}]"
            );
        }
        assert_eq!(floats(&j["coherence"][o]), want.coherence[o]);
    }
    // The system: H[a1][u1] = 0.8 g per mm, in SI 0.8 x 9.80665 (m/s^2) per 1e-3 m.
    let h = floats(&j["h_re"][1][0]);
    let want_h = 0.8 * 9.80665 / 1e-3;
    assert!(
        (h[100] / want_h - 1.0).abs() < 0.02,
        "{} vs {want_h}",
        h[100]
    );
}

#[test]
fn psd_info_and_convert_stream_to_the_in_memory_results() {
    let dir = tempfile::tempdir().unwrap();
    let (_, r) = records(70_001);
    let rp = dir.path().join("r.rsp");
    write_float(&rp, &r);
    // psd: the in-memory Welch of the SI record, exactly.
    let pj = dir.path().join("p.json");
    ok(&[
        "--threads",
        "2",
        "psd",
        s(&rp),
        "--block",
        "512",
        "--out",
        s(&pj),
    ]);
    let j = json(&pj);
    let rm = twr_formats::read_signals(&rp, None).unwrap();
    let chans: Vec<&[f64]> = rm.data().iter().map(Vec::as_slice).collect();
    let (_, want) = psd_matrix(&chans, 512.0, &WelchConfig::with_block(512)).unwrap();
    for (c, w) in want.iter().enumerate() {
        assert_eq!(&floats(&j["values"][c]), w, "psd of channel {c}");
    }
    assert_eq!(j["units"][0], "m/s^2^2/Hz", "g converted to SI");
    // info: statistics in the file's units.
    let j: serde_json::Value = serde_json::from_str(&ok(&["info", s(&rp), "--json"])).unwrap();
    let raw = rpc3::read_rpc3(&rp).unwrap().to_signals().unwrap();
    assert_eq!(j["samples"], 70_001);
    for c in 0..3 {
        let x = raw.channel(c);
        let ch = &j["channels"][c];
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let std = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64).sqrt();
        assert_eq!(ch["rms"].as_f64().unwrap(), twr_core::rms(x));
        assert_eq!(ch["min"].as_f64(), x.iter().copied().reduce(f64::min));
        assert_eq!(ch["max"].as_f64(), x.iter().copied().reduce(f64::max));
        assert!((ch["mean"].as_f64().unwrap() - mean).abs() <= 1e-13 * std);
        assert!((ch["std"].as_f64().unwrap() - std).abs() <= 1e-12 * std);
    }
    assert_eq!(j["channels"][0]["unit"], "g");
    // convert: RPC III float -> CSV -> RPC III short, byte for byte what the in-memory
    // writers make of the in-memory records.
    let csv = dir.path().join("r.csv");
    ok(&["convert", s(&rp), s(&csv)]);
    let mut want = Vec::new();
    twr_formats::csv::write_csv_to(&mut want, &raw).unwrap();
    assert!(std::fs::read(&csv).unwrap() == want, "CSV bytes");
    let short = dir.path().join("s.rsp");
    ok(&["convert", s(&csv), s(&short)]);
    let from_csv = twr_formats::csv::read_csv(&csv, None).unwrap();
    let f = Rpc3File::from_signals(&from_csv, &Rpc3WriteOptions::default()).unwrap();
    assert!(
        std::fs::read(&short).unwrap() == rpc3::encode_rpc3(&f).unwrap(),
        "RPC III short bytes"
    );
    // RPC III -> RPC III of the same storage copies the stored samples and header.
    let copy = dir.path().join("copy.drv");
    ok(&["convert", s(&short), s(&copy)]);
    assert!(std::fs::read(&copy).unwrap() == std::fs::read(&short).unwrap());
    // --si to float: the SI values of the stream, rounded to f32.
    let si = dir.path().join("si.rsp");
    ok(&["convert", s(&rp), s(&si), "--si", "--data-type", "float"]);
    let back = rpc3::read_rpc3(&si).unwrap();
    assert_eq!(back.channels[0].units, "m/s^2");
    let v = back.values(0);
    assert!(v
        .iter()
        .zip(rm.channel(0))
        .all(|(a, b)| *a == f64::from(*b as f32)));
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
}
