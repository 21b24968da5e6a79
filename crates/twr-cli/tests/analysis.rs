//! The analysis commands (`frf`, `psd`, `metrics`) driven as a user would.

mod common;

use common::{assert_ok, frf, json, metrics, ok, s, stderr, twr};
use std::path::{Path, PathBuf};
use twr_core::noise::{noise, NoiseSpec};
use twr_core::Signals;
use twr_formats::uff::{self, Ordinate};

/// `s` written to `dir/name`.
fn written(dir: &Path, name: &str, s: &Signals) -> PathBuf {
    let path = dir.join(name);
    twr_formats::write_signals(&path, s).unwrap();
    path
}

/// y[n] = 0.5 x[n] + 0.25 x[n-1]: H(f) = 0.5 + 0.25 e^{-j 2 pi f / fs}.
fn fir(x: &[f64]) -> Vec<f64> {
    (0..x.len())
        .map(|n| 0.5 * x[n] + if n > 0 { 0.25 * x[n - 1] } else { 0.0 })
        .collect()
}

#[test]
fn frf_of_a_known_fir_system_from_files() {
    let dir = tempfile::tempdir().unwrap();
    let fs = 1024.0;
    let n = 32 * 1024;
    let x = noise(n, fs, &NoiseSpec::white(0.0, 512.0, 1.0), 5, 0);
    let y = fir(&x);
    let drive = Signals::from_channels(fs, &["u"], vec![x]).unwrap();
    let resp = Signals::from_channels(fs, &["y"], vec![y]).unwrap();
    let d = written(dir.path(), "d.csv", &drive);
    let r = written(dir.path(), "r.csv", &resp);
    let out = dir.path().join("frf.json");
    assert_ok(&frf(&d, &r, &out, &["--block", "1024"]));
    let j = json(&out);
    assert_eq!(j["inputs"][0], "u");
    assert_eq!(j["outputs"][0], "y");
    let freq = j["freq_hz"].as_array().unwrap();
    assert_eq!(freq.len(), 513);
    for k in [10usize, 100, 300, 500] {
        let f = freq[k].as_f64().unwrap();
        let w = 2.0 * std::f64::consts::PI * f / fs;
        let (re, im) = (0.5 + 0.25 * w.cos(), -0.25 * w.sin());
        let hre = j["h_re"][0][0][k].as_f64().unwrap();
        let him = j["h_im"][0][0][k].as_f64().unwrap();
        // A one-sample delay inside a 1024 block biases H1 by about 1/1024 (leakage of
        // the delayed part), so 1e-2 is a meaningful bound; coherence is nearly 1.
        assert!((hre - re).abs() < 1e-2 && (him - im).abs() < 1e-2, "{f} Hz");
        assert!(j["coherence"][0][k].as_f64().unwrap() > 0.99);
    }
    // Refuses to overwrite without --force.
    let o = frf(&d, &r, &out, &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"));
}

#[test]
fn bad_input_is_one_clear_sentence_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "time,a,b\n0,1,2\n0.1,3\n").unwrap();
    let out = dir.path().join("o.json");
    let o = frf(&bad, &bad, &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("bad.csv: line 3: 2 cells, but the header has 3"),
        "{err}"
    );
    assert!(!out.exists());
    let o = twr(&["psd", s(&dir.path().join("missing.csv"))]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("missing.csv: cannot open"));
}

#[test]
fn metrics_and_psd_report_hand_checkable_values() {
    let dir = tempfile::tempdir().unwrap();
    let fs = 1024.0;
    let n = 8192;
    let z = common::fixtures::sine(n, fs, 5.0, 1e-3, 0.0);
    let target = Signals::from_channels(fs, &["Z", "P"], vec![z.clone(), vec![0.0; n]]).unwrap();
    let resp = Signals::from_channels(
        fs,
        &["Z", "P"],
        vec![
            z.iter().map(|v| 0.98 * v).collect(),
            z.iter().map(|v| 0.01 * v).collect(),
        ],
    )
    .unwrap();
    let t = written(dir.path(), "t.csv", &target);
    let r = written(dir.path(), "r.csv", &resp);
    let j = dir.path().join("m.json");
    assert_ok(&metrics(&t, &r, &["--normalise", "P=Z", "--json", s(&j)]));
    let v = json(&j);
    let z_err = v["channels"][0]["relative_rms_error"].as_f64().unwrap();
    let p_err = v["channels"][1]["relative_rms_error"].as_f64().unwrap();
    assert!((z_err - 0.02).abs() < 1e-9, "{z_err}");
    assert!((p_err - 0.01).abs() < 1e-9, "{p_err}");
    let text = ok(&["psd", s(&t), "--block", "1024"]);
    let zline = text.lines().find(|l| l.starts_with("Z ")).unwrap();
    // rms of a 1 mm sine is 0.7071 mm, and the PSD integrates to the same.
    assert!(zline.contains("7.071068e-4"), "{zline}");
}

/// The FRF of output `o` to input `i` at line `k` of `twr frf`'s JSON, as (re, im).
fn h_json(j: &serde_json::Value, o: usize, i: usize, k: usize) -> (f64, f64) {
    let part = |key: &str| j[key][o][i][k].as_f64().unwrap();
    (part("h_re"), part("h_im"))
}

/// The values of a universal file's dataset of complex ordinates.
fn complex(data: &Ordinate) -> &[num_complex::Complex64] {
    let Ordinate::Complex(h) = data else {
        panic!("complex ordinates expected")
    };
    h
}

/// The values of a universal file's dataset of real ordinates.
fn real(data: &Ordinate) -> &[f64] {
    let Ordinate::Real(c) = data else {
        panic!("real ordinates expected")
    };
    c
}

/// The ordinary coherences of the test's two inputs, `c1` of u1 and `c2` of the other.
/// At line k the response's power from u1 is |0.5 + 0.25 e^{-jw}|^2 = 0.3125 + 0.25 cos
/// w (w = 2 pi k / 1024, the lines 1 Hz apart), from the second input 4, so the
/// coherences are their shares. Compared as band means of 40 lines (127 averages each:
/// the estimate's scatter and its bias (1 - coherence) / averages are below 0.01 there).
fn assert_coherence_shares(c1: &[f64], c2: &[f64], fs: f64) {
    let share = |k: usize| {
        let p1 = 0.3125 + 0.25 * (2.0 * std::f64::consts::PI * k as f64 / fs).cos();
        p1 / (p1 + 4.0)
    };
    for b in (20..460).step_by(40) {
        let band = b..b + 40;
        let want: f64 = band.clone().map(share).sum::<f64>() / 40.0;
        let got1: f64 = c1[band.clone()].iter().sum::<f64>() / 40.0;
        let got2: f64 = c2[band].iter().sum::<f64>() / 40.0;
        assert!((got1 - want).abs() < 0.02, "lines {b}+: {got1} vs {want}");
        assert!((got2 - (1.0 - want)).abs() < 0.02, "lines {b}+: {got2}");
    }
}

#[test]
fn frf_to_a_universal_file_holds_the_json_frf_and_coherence_per_pair() {
    let dir = tempfile::tempdir().unwrap();
    let fs = 1024.0;
    let n = 64 * 1024;
    let x1 = noise(n, fs, &NoiseSpec::white(0.0, 512.0, 1.0), 5, 0);
    let x2 = noise(n, fs, &NoiseSpec::white(0.0, 512.0, 1.0), 6, 0);
    let y: Vec<f64> = fir(&x1).iter().zip(&x2).map(|(a, b)| a - 2.0 * b).collect();
    let drive = Signals::new(
        fs,
        vec!["u1".into(), "a_long_input_name".into()],
        vec!["m".into(), "m".into()],
        vec![x1, x2],
    )
    .unwrap();
    let resp = Signals::new(fs, vec!["y".into()], vec!["m/s^2".into()], vec![y]).unwrap();
    let d = written(dir.path(), "d.csv", &drive);
    let r = written(dir.path(), "r.csv", &resp);
    let run = |out: &Path, extra: &[&str]| {
        let mut args = vec!["--block", "1024"];
        args.extend_from_slice(extra);
        frf(&d, &r, out, &args)
    };
    let (json_out, unv) = (dir.path().join("h.json"), dir.path().join("h.unv"));
    assert_ok(&run(&json_out, &[]));
    assert_ok(&run(&unv, &[]));
    let j = json(&json_out);
    let f = uff::parse(&std::fs::read_to_string(&unv).unwrap()).unwrap();
    // Per pair, output-major: the FRF, then its coherence.
    assert_eq!(f.len(), 4);
    let h2 = &f[2];
    assert_eq!(h2.function_type, uff::FRF);
    assert_eq!(h2.id[0], "H y/a_long_input_name");
    assert_eq!(h2.reference.entity, "a_long_inp");
    assert_eq!((h2.response.node, h2.reference.node), (1, 2));
    assert_eq!(h2.axes[1].units, "m/s^2");
    assert_eq!(h2.axes[2].units, "m");
    let h = complex(&h2.data);
    assert_eq!(h.len(), 513);
    for (k, z) in h.iter().enumerate() {
        let (re, im) = h_json(&j, 0, 1, k);
        assert!(
            (z.re - re).abs() < 1e-11 && (z.im - im).abs() < 1e-11,
            "line {k}"
        );
    }
    // H of the second input is -2 at every line.
    assert!(
        (h[100].re + 2.0).abs() < 0.05 && h[100].im.abs() < 0.05,
        "{}",
        h[100]
    );
    assert_eq!(f[3].function_type, uff::COHERENCE);
    assert_coherence_shares(real(&f[1].data), real(&f[3].data), fs);
    assert_eq!(
        f[0].abscissa,
        uff::Abscissa::Even {
            min: 0.0,
            increment: 1.0
        }
    );
    // --binary: the same datasets as 58b, the FRF exactly the JSON's (both hold every
    // bit of a double); --binary for a JSON output is refused and writes nothing.
    let bin = dir.path().join("h_b.uff");
    assert_ok(&run(&bin, &["--binary"]));
    let b = uff::parse_bytes(&std::fs::read(&bin).unwrap()).unwrap();
    assert_eq!(b.len(), 4);
    assert!(b.iter().all(|(_, e)| *e == uff::Encoding::Binary));
    assert_eq!((&b[2].0.id, &b[2].0.axes), (&h2.id, &h2.axes));
    for (k, z) in complex(&b[2].0.data).iter().enumerate() {
        assert_eq!((z.re, z.im), h_json(&j, 0, 1, k), "line {k}");
    }
    let refused = dir.path().join("h_b.json");
    let o = run(&refused, &["--binary"]);
    let e = stderr(&o);
    assert!(
        o.status.code() == Some(1) && e.contains("--binary is for a universal file"),
        "{:?} {e}",
        o.status
    );
    assert!(!refused.exists());
}

#[test]
fn convert_writes_and_reads_universal_files_of_time_responses() {
    let dir = tempfile::tempdir().unwrap();
    let fs = 2048.0;
    let x = noise(4096, fs, &NoiseSpec::white(0.0, 500.0, 1e-3), 9, 0);
    let y: Vec<f64> = x.iter().map(|v| -3.0 * v).collect();
    let rec = Signals::new(
        fs,
        vec!["front_lvdt".into(), "rear".into()],
        vec!["mm".into(), "mm".into()],
        vec![x, y],
    )
    .unwrap();
    let csv = written(dir.path(), "in.csv", &rec);
    let (unv, back) = (dir.path().join("rec.unv"), dir.path().join("back.csv"));
    for (a, b) in [(&csv, &unv), (&unv, &back)] {
        ok(&["convert", s(a), s(b)]);
    }
    let info = ok(&["info", s(&unv)]);
    assert!(
        info.contains("front_lvdt")
            && info.contains(": UFF 58, 2 channels, 4096 samples at 2048 Hz"),
        "{info}"
    );
    let a = twr_formats::read_signals(&csv, None).unwrap();
    let b = twr_formats::read_signals(&back, None).unwrap();
    assert_eq!((b.fs(), b.names()), (a.fs(), a.names()));
    assert_eq!(b.units(), ["m", "m"]);
    for c in 0..2 {
        for (p, q) in a.channel(c).iter().zip(b.channel(c)) {
            assert!((p - q).abs() <= 1e-12 * p.abs().max(1e-12), "{p} {q}");
        }
    }
    // Binary 58b: every value as read from the CSV, named so by twr info, 8 bytes a
    // value against the text's 20.25; --binary for another kind is refused (exit 1, an
    // error of the command line DESIGN.md counts as clap's only) and writes nothing.
    let bin = dir.path().join("rec_b.uff");
    let o = twr(&["convert", s(&csv), s(&bin), "--binary"]);
    assert_ok(&o);
    let said = [o.stdout.as_slice(), &o.stderr].concat();
    assert!(String::from_utf8_lossy(&said).contains("(UFF 58b time responses)"));
    let c = twr_formats::read_signals(&bin, None).unwrap();
    assert_eq!(
        (c.fs(), c.names(), c.units()),
        (a.fs(), a.names(), a.units())
    );
    for ch in 0..2 {
        assert_eq!(c.channel(ch), a.channel(ch), "channel {ch}: bit for bit");
    }
    let (text_len, bin_len) = (
        std::fs::metadata(&unv).unwrap().len(),
        std::fs::metadata(&bin).unwrap().len(),
    );
    // 8 bytes against 81 per 4 values (`4E20.12` and a line feed), plus the records.
    assert!(100 * bin_len < 42 * text_len, "{bin_len} vs {text_len}");
    let info = String::from_utf8_lossy(&twr(&["info", s(&bin)]).stdout).into_owned();
    assert!(
        info.contains(": UFF 58 binary, 2 channels, 4096 samples at 2048 Hz"),
        "{info}"
    );
    let not_uff = dir.path().join("b.csv");
    let o = twr(&["convert", s(&bin), s(&not_uff), "--binary"]);
    let e = stderr(&o);
    assert!(
        o.status.code() == Some(1)
            && e.contains("--binary is for a universal file (.uff, .unv) output"),
        "{:?} {e}",
        o.status
    );
    assert!(!not_uff.exists());
}
