//! UFF dataset 58 against an independent writer: `tests/data/pyuff_58.uff` was written
//! by pyuff 2.5.8 (`scripts/make_uff_fixture.py`) from formulas, which twr's reader
//! must give back; and twr's own file read back.

use num_complex::Complex64;
use twr_formats::uff::{self, Abscissa, Ordinate};

fn fixture() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/pyuff_58.uff"
    ))
    .unwrap()
}

#[test]
fn a_pyuff_file_reads_as_the_formulas_it_was_written_from() {
    let f = uff::parse(&fixture()).unwrap();
    assert_eq!(f.len(), 2, "the nodes dataset is skipped");
    let h = &f[0];
    assert_eq!(h.function_type, uff::FRF);
    assert_eq!(h.id[0], "H Z/a1 from pyuff");
    assert_eq!(
        (
            h.response.entity.as_str(),
            h.response.node,
            h.response.direction
        ),
        ("Z", 2, 3)
    );
    assert_eq!(
        (
            h.reference.entity.as_str(),
            h.reference.node,
            h.reference.direction
        ),
        ("a1", 1, 3)
    );
    assert_eq!(
        h.abscissa,
        Abscissa::Even {
            min: 0.0,
            increment: 0.5
        }
    );
    assert_eq!((h.axes[0].data_type, h.axes[0].units.as_str()), (18, "Hz"));
    assert_eq!((h.axes[2].data_type, h.axes[2].units.as_str()), (8, "m"));
    let Ordinate::Complex(v) = &h.data else {
        panic!("complex")
    };
    assert_eq!(v.len(), 21);
    for (k, z) in v.iter().enumerate() {
        let f = 0.5 * k as f64;
        let want = Complex64::new(1.0, 0.0) / Complex64::new(1.0, f / 10.0);
        // pyuff writes 12 significant digits.
        assert!((z - want).norm() < 1e-11, "line {k}: {z} vs {want}");
    }
    let x = &f[1];
    assert_eq!(x.function_type, uff::TIME_RESPONSE);
    let Abscissa::Even { min, increment } = x.abscissa else {
        panic!("even")
    };
    assert_eq!(min, 0.0);
    // 1/256 in E13.5 (the format's six digits).
    assert!(
        (increment - 1.0 / 256.0).abs() < 5e-6 / 256.0,
        "{increment}"
    );
    let Ordinate::Real(v) = &x.data else {
        panic!("real")
    };
    assert_eq!(v.len(), 64);
    for (k, y) in v.iter().enumerate() {
        let want = (2.0 * std::f64::consts::PI * 3.0 * k as f64 / 256.0).sin();
        assert!((y - want).abs() < 1e-11, "sample {k}");
    }
}

#[test]
fn twr_rewrites_the_pyuff_functions_to_the_same_values() {
    let f = uff::parse(&fixture()).unwrap();
    let text = uff::encode(&f).unwrap();
    let back = uff::parse(&text).unwrap();
    assert_eq!(back.len(), 2);
    for (a, b) in back.iter().zip(&f) {
        assert_eq!(a.function_type, b.function_type);
        assert_eq!(a.response, b.response);
        assert_eq!(a.axes, b.axes);
        assert_eq!(a.abscissa, b.abscissa);
        match (&a.data, &b.data) {
            (Ordinate::Complex(x), Ordinate::Complex(y)) => {
                assert!(x.iter().zip(y).all(|(p, q)| (p - q).norm() < 1e-12))
            }
            (Ordinate::Real(x), Ordinate::Real(y)) => {
                assert!(x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-12))
            }
            _ => panic!("kinds differ"),
        }
    }
}

#[test]
fn the_pyuff_time_response_reads_as_a_record_named_by_its_id_line() {
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/pyuff_58.uff"
    ));
    let s = twr_formats::read_signals(path, None).unwrap();
    // The FRF dataset is not a time response; the 1/256 s increment is exact in six
    // digits (the rate rule's own test is in the module).
    assert_eq!(s.names(), ["x from pyuff"]);
    assert_eq!(s.fs(), 256.0);
    assert_eq!(s.units(), ["m"]);
    assert_eq!(s.len(), 64);
    assert!(
        (s.channel(0)[5] - (2.0 * std::f64::consts::PI * 3.0 * 5.0 / 256.0).sin()).abs() < 1e-11
    );
}

#[test]
fn a_record_written_as_a_universal_file_reads_back_with_its_names_rate_and_units() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rec.unv");
    let n = 3000;
    let a: Vec<f64> = (0..n).map(|k| (k as f64 * 0.01).sin() * 1e-3).collect();
    let b: Vec<f64> = (0..n).map(|k| -(k as f64) * 1e-7).collect();
    let s = twr_core::Signals::new(
        1024.0,
        vec!["table_heave_lvdt".into(), "P".into()],
        vec!["m".into(), "rad".into()],
        vec![a, b],
    )
    .unwrap();
    twr_formats::write_signals(&p, &s).unwrap();
    let back = twr_formats::read_signals(&p, None).unwrap();
    assert_eq!(
        back.fs(),
        1024.0,
        "1/1024 s has more than six digits: the rate is snapped"
    );
    assert_eq!(back.names(), s.names());
    assert_eq!(back.units(), s.units());
    for c in 0..2 {
        for (x, y) in back.channel(c).iter().zip(s.channel(c)) {
            assert!((x - y).abs() <= 1e-12 * y.abs().max(1e-300), "{x} {y}");
        }
    }
    // A file without time responses, or with two of different lengths, is refused.
    let frf_only = dir.path().join("frf.uff");
    let mut f = uff::parse(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f[0].function_type = uff::FRF;
    f[1].function_type = uff::FRF;
    std::fs::write(&frf_only, uff::encode(&f).unwrap()).unwrap();
    let e = twr_formats::read_signals(&frf_only, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no time response (function type 1) among its 2 datasets 58 (types 4, 4)"),
        "{e}"
    );
    let mut f = uff::parse(&std::fs::read_to_string(&p).unwrap()).unwrap();
    f[1].data = Ordinate::Real(vec![0.0; 10]);
    std::fs::write(&frf_only, uff::encode(&f).unwrap()).unwrap();
    let e = twr_formats::read_signals(&frf_only, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("dataset 58 number 2 (ID 'P'): 10 samples, the first time response 3000"),
        "{e}"
    );
}

#[test]
fn rates_of_fractional_hz_micro_units_and_bad_names_are_handled_on_writing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("r.uff");
    let s = twr_core::Signals::new(
        409.6,
        vec!["x".into()],
        vec!["\u{b5}m".into()],
        vec![vec![5.0, -2.0, 1.0]],
    )
    .unwrap();
    twr_formats::write_signals(&p, &s).unwrap();
    let back = twr_formats::read_signals(&p, None).unwrap();
    // 2.44141E-03 s is 409.6 Hz; µm is written um and read as 1e-6 m.
    assert_eq!(back.fs(), 409.6);
    assert_eq!(back.units(), ["m"]);
    assert!((back.channel(0)[0] - 5e-6).abs() < 1e-18);
    for (names, want) in [
        (vec![" x".to_string()], "without blanks around it"),
        (vec!["none".to_string()], "and not NONE"),
    ] {
        let s = twr_core::Signals::new(1000.0, names, vec!["m".into()], vec![vec![1.0]]).unwrap();
        let e = twr_formats::write_signals(&p, &s).unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
    let s = twr_core::Signals::new(
        1000.0,
        vec!["x".into()],
        vec!["m/s\u{b2}".into()],
        vec![vec![1.0]],
    )
    .unwrap();
    let e = twr_formats::write_signals(&p, &s).unwrap_err().to_string();
    assert!(e.contains("unit 'm/s\u{b2}' does not fit"), "{e}");
    // The file as it was is untouched by the refused writes.
    assert_eq!(twr_formats::read_signals(&p, None).unwrap().fs(), 409.6);
}
