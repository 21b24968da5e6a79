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

fn data(name: &str) -> Vec<u8> {
    std::fs::read(format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

#[test]
fn pyuffs_binary_58b_reads_as_its_ascii_58_and_as_the_formulas() {
    // The same datasets written by pyuff as ASCII and as binary (little-endian doubles;
    // pyuff announces 168 bytes for the FRF's 336, and record 7's count is taken).
    let ascii = uff::parse_bytes(&data("pyuff_58.uff")).unwrap();
    let binary = uff::parse_bytes(&data("pyuff_58b.uff")).unwrap();
    assert_eq!(
        (ascii.len(), binary.len()),
        (2, 2),
        "the nodes dataset is skipped"
    );
    for ((a, ea), (b, eb)) in ascii.iter().zip(&binary) {
        assert_eq!((*ea, *eb), (uff::Encoding::Ascii, uff::Encoding::Binary));
        assert_eq!(
            (&a.id, a.function_type, &a.response, &a.reference),
            (&b.id, b.function_type, &b.response, &b.reference)
        );
        assert_eq!((&a.abscissa, &a.axes), (&b.abscissa, &b.axes));
        // The ASCII holds 12 significant digits of the binary's values.
        let pairs: Vec<(f64, f64)> = match (&a.data, &b.data) {
            (Ordinate::Complex(x), Ordinate::Complex(y)) => x
                .iter()
                .zip(y)
                .flat_map(|(p, q)| [(p.re, q.re), (p.im, q.im)])
                .collect(),
            (Ordinate::Real(x), Ordinate::Real(y)) => {
                x.iter().copied().zip(y.iter().copied()).collect()
            }
            _ => panic!("kinds differ"),
        };
        assert_eq!(
            pairs.len(),
            a.data.len() * if a.function_type == 4 { 2 } else { 1 }
        );
        for (p, q) in pairs {
            assert!((p - q).abs() <= 1e-11 * q.abs().max(1e-3), "{p} vs {q}");
        }
    }
    let Ordinate::Complex(h) = &binary[0].0.data else {
        panic!("complex")
    };
    assert_eq!(h.len(), 21);
    for (k, z) in h.iter().enumerate() {
        let want = Complex64::new(1.0, 0.0) / Complex64::new(1.0, 0.05 * k as f64);
        // Binary doubles: numpy's values, to the rounding of the formula.
        assert!((z - want).norm() < 1e-15, "line {k}: {z} vs {want}");
    }
    let Ordinate::Real(x) = &binary[1].0.data else {
        panic!("real")
    };
    for (k, y) in x.iter().enumerate() {
        let want = (2.0 * std::f64::consts::PI * 3.0 * k as f64 / 256.0).sin();
        assert!((y - want).abs() < 1e-15, "sample {k}");
    }
    let path = format!("{}/tests/data/pyuff_58b.uff", env!("CARGO_MANIFEST_DIR"));
    let s = twr_formats::read_signals(std::path::Path::new(&path), None).unwrap();
    assert_eq!(
        (s.names(), s.fs(), s.len()),
        (&["x from pyuff".to_string()][..], 256.0, 64)
    );
}

#[test]
fn big_endian_single_precision_with_the_closing_line_apart_is_read() {
    // Built from the 58b definition by scripts/make_uff_fixture.py and read back there
    // by pyuff: two channels in N, 128 Hz, "\n    -1" after each block of data.
    let path = format!(
        "{}/tests/data/be_single_58b.uff",
        env!("CARGO_MANIFEST_DIR")
    );
    let s = twr_formats::read_signals(std::path::Path::new(&path), None).unwrap();
    assert_eq!(s.names(), ["F1 big-endian", "F2 big-endian"]);
    assert_eq!((s.fs(), s.len()), (128.0, 32));
    assert_eq!(s.units(), ["N", "N"]);
    for k in 0..32 {
        let t = k as f64 / 128.0;
        let (f1, f2) = ((2.0 * std::f64::consts::PI * 5.0 * t).cos(), -2.0 * t);
        // Single precision: half an ulp of a float near 1.
        assert!((s.channel(0)[k] - f1).abs() < 6e-8, "F1 {k}");
        assert!(
            (s.channel(1)[k] - f2).abs() < 6e-8 * f2.abs().max(1.0),
            "F2 {k}"
        );
        assert_eq!(s.channel(0)[k], f64::from(f1 as f32), "F1 {k} is the float");
    }
}

#[test]
fn uneven_and_complex_single_binary_layouts_read_as_their_formulas() {
    // pyuff's uneven 58b (it announces 40 and 32 bytes for 80 and 96): x^2, and H.
    let u = uff::parse_bytes(&data("pyuff_58b_uneven.uff")).unwrap();
    assert_eq!(u.len(), 2);
    let xs = [0.0, 0.1, 0.3, 0.7, 1.5];
    assert_eq!(u[0].0.abscissa, Abscissa::Uneven(xs.to_vec()));
    assert_eq!(
        u[0].0.data,
        Ordinate::Real(xs.iter().map(|x| x * x).collect())
    );
    let fs = [1.0, 2.0, 4.0, 8.0];
    assert_eq!(u[1].0.abscissa, Abscissa::Uneven(fs.to_vec()));
    let Ordinate::Complex(h) = &u[1].0.data else {
        panic!("complex")
    };
    for (z, f) in h.iter().zip(fs) {
        let want = Complex64::new(1.0, 0.0) / Complex64::new(1.0, f / 10.0);
        assert!((z - want).norm() < 1e-15, "{f} Hz: {z}");
    }
    // twr's own uneven complex 58b reads back bit for bit.
    let back = uff::parse_bytes(&uff::encode_binary(&[u[1].0.clone()]).unwrap()).unwrap();
    assert_eq!(back[0].0, u[1].0);
    // Complex single precision, little-endian (built from the definition, read back by
    // pyuff): H to the float.
    let c = uff::parse_bytes(&data("le_complex_single_58b.uff")).unwrap();
    let Ordinate::Complex(h) = &c[0].0.data else {
        panic!("complex")
    };
    assert_eq!(h.len(), 21);
    for (k, z) in h.iter().enumerate() {
        let want = Complex64::new(1.0, 0.0) / Complex64::new(1.0, 0.05 * k as f64);
        assert!((z - want).norm() < 1e-7, "line {k}: {z}");
        assert_eq!(z.re, f64::from(want.re as f32), "line {k}: the float");
    }
}

#[test]
fn twrs_binary_58b_round_trips_every_bit_and_mixes_with_ascii_datasets() {
    let f: Vec<uff::Function58> = uff::parse(&fixture()).unwrap();
    let bytes = uff::encode_binary(&f).unwrap();
    let back = uff::parse_bytes(&bytes).unwrap();
    assert_eq!(back.len(), 2);
    for ((b, e), a) in back.iter().zip(&f) {
        assert_eq!(*e, uff::Encoding::Binary);
        assert_eq!(b, a, "binary keeps every bit of the values read");
    }
    // The number line by the definition's columns, and the -1 right after the data.
    let text = String::from_utf8_lossy(&bytes);
    let number_line = text.lines().nth(1).unwrap();
    assert_eq!(
        number_line,
        "    58b     1     2          11         336     0     0           0           0"
    );
    assert!(bytes.ends_with(b"    -1\n"));
    // ASCII and binary datasets in one file, in order.
    let mixed = [
        uff::encode(&f[..1]).unwrap().into_bytes(),
        uff::encode_binary(&f[1..]).unwrap(),
        uff::encode(&f[..1]).unwrap().into_bytes(),
    ]
    .concat();
    let m = uff::parse_bytes(&mixed).unwrap();
    let encodings: Vec<_> = m.iter().map(|(_, e)| *e).collect();
    use uff::Encoding::{Ascii, Binary};
    assert_eq!(encodings, [Ascii, Binary, Ascii]);
    assert_eq!(m[1].0, f[1]);
}

#[test]
fn malformed_binary_datasets_are_refused_naming_dataset_line_and_count() {
    let f = uff::parse(&fixture()).unwrap();
    let one = uff::encode_binary(&f[1..]).unwrap();
    let err = |b: &[u8]| uff::parse_bytes(b).unwrap_err().to_string();
    let replace = |from: &str, to: &str| -> Vec<u8> {
        let s = String::from_utf8_lossy(&one).into_owned();
        assert!(s.contains(from), "{from}");
        let k = one
            .windows(from.len())
            .position(|w| w == from.as_bytes())
            .unwrap();
        [&one[..k], to.as_bytes(), &one[k + from.len()..]].concat()
    };
    // Byte ordering, floating-point format, the ASCII line count.
    let e = err(&replace("58b     1     2", "58b     3     2"));
    assert!(
        e.contains("dataset 1 (line 2): byte ordering 3: 1 (little-endian) or 2"),
        "{e}"
    );
    let e = err(&replace("58b     1     2", "58b     1     3"));
    assert!(
        e.contains("floating-point format 3: twr reads 2 (IEEE 754)"),
        "{e}"
    );
    let e = err(&replace("     2          11", "     2          12"));
    assert!(e.contains("12 ASCII lines, a dataset 58b has 11"), "{e}");
    // Data cut short: the count is larger than what is left.
    let cut = &one[..one.len() - 100];
    let e = err(cut);
    assert!(
        e.contains("announces 512 bytes of binary data, the file ends after"),
        "{e}"
    );
    // A wrong count (pyuff's for complex data) where record 7's count is followed by
    // the closing -1: record 7's is taken.
    let wrong = uff::parse_bytes(&replace("         512", "         504")).unwrap();
    assert_eq!(wrong[0].0, f[1]);
    // Data longer than both counts say.
    let long = [&one[..one.len() - 7], &[0u8; 8][..], b"    -1\n"].concat();
    let e = err(&long);
    assert!(
        e.contains("where the closing -1 belongs after the 512 bytes of binary data: is the byte count of the number line right?"),
        "{e}"
    );
    // Record 7 announcing other values than the data hold: 63 values of 8 bytes.
    let e = err(&replace("        64         1", "        63         1"));
    assert!(
        e.contains(
            "512 bytes of binary data, record 7 announces 63 numbers of 8 bytes (504 bytes)"
        ),
        "{e}"
    );
    // A NaN among the values.
    let mut nan = one.clone();
    let at = nan.len() - 7 - 8;
    nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    let e = err(&nan);
    assert!(
        e.contains("binary value NaN (number 64) is not a finite number"),
        "{e}"
    );
    // Binary bytes in an ASCII dataset (a number line without its b).
    let e = err(&replace("    58b", "    58 "));
    assert!(
        e.contains("NUL byte") || e.contains("is not a line of numbers"),
        "{e}"
    );
    // Another binary dataset is skipped by its byte count, a "    -1" line among its
    // bytes (which a reader that looked for -1 lines would take for the dataset's end).
    let other = [
        b"    -1\n  2414b     1     2           1          11     0     0           0           0\nhead\n\x00\n    -1\n\x02\n    -1\n".as_slice(),
        &one,
    ]
    .concat();
    assert_eq!(uff::parse_bytes(&other).unwrap().len(), 1);
    // An ASCII dataset whose number ends in b but is no number is skipped as ASCII.
    let named = [b"    -1\n   Bob\n  text\n    -1\n".as_slice(), &one].concat();
    assert_eq!(uff::parse_bytes(&named).unwrap().len(), 1);
    // A DEC file with a wrong byte count is named by its format.
    let dec = replace(
        "58b     1     2          11         512",
        "58b     1     1          11         500",
    );
    let e = err(&dec);
    assert!(
        e.contains("floating-point format 1: twr reads 2 (IEEE 754)"),
        "{e}"
    );
}

#[test]
fn no_truncation_or_changed_byte_of_a_file_makes_the_reader_panic() {
    // As a hostile user or a broken transfer would leave them: every prefix, and every
    // byte replaced by a digit, a sign, a line feed, a NUL, 0xFF or a blank. Each is
    // read or refused; none may panic, overflow or allocate what a count claims.
    // What is read and can be written again as 58b reads back with the same values,
    // and as written (an empty name is written NONE, the format's "unused").
    let mut rewritten = 0;
    let write_read = |f: &uff::Function58| {
        uff::encode_binary(std::slice::from_ref(f)).ok().map(|b| {
            uff::parse_bytes(&b).expect("a file twr wrote reads")[0]
                .0
                .clone()
        })
    };
    let mut again = |read: Result<Vec<(uff::Function58, uff::Encoding)>, uff::UffError>| {
        for (f, _) in read.into_iter().flatten() {
            if let Some(once) = write_read(&f) {
                assert_eq!(once.data, f.data);
                // Record 7's minimum and increment are E13.5: six digits.
                let six = |a: f64, b: f64| (a - b).abs() <= 5e-6 * a.abs().max(b.abs());
                match (&once.abscissa, &f.abscissa) {
                    (
                        Abscissa::Even { min, increment },
                        Abscissa::Even {
                            min: m,
                            increment: i,
                        },
                    ) => assert!(six(*min, *m) && six(*increment, *i)),
                    (a, b) => assert_eq!(a, b),
                }
                assert_eq!(write_read(&once).as_ref(), Some(&once));
                rewritten += 1;
            }
        }
    };
    for name in [
        "pyuff_58.uff",
        "pyuff_58b.uff",
        "be_single_58b.uff",
        "pyuff_58b_uneven.uff",
        "le_complex_single_58b.uff",
    ] {
        let good = data(name);
        for k in 0..good.len() {
            again(uff::parse_bytes(&good[..k]));
            for b in [b'9', b'-', b'\n', 0, 0xFF, b' '] {
                let mut bad = good.clone();
                bad[k] = b;
                again(uff::parse_bytes(&bad));
            }
        }
    }
    assert!(rewritten > 10_000, "{rewritten}");
    // A count of ten digits (the most record 7's I10 holds) is refused against the
    // values there are, in either encoding, without allocating for it.
    let f = &uff::parse(&fixture()).unwrap()[1..];
    let text = uff::encode(f).unwrap();
    let huge = text.replacen("         4        64", "         49999999999", 1);
    let e = uff::parse(&huge).unwrap_err().to_string();
    assert!(
        e.contains("64 numbers, record 7 announces 9999999999 values (9999999999 numbers)"),
        "{e}"
    );
    let bin = uff::encode_binary(f).unwrap();
    let at = bin
        .windows(20)
        .position(|w| w == b"         4        64")
        .unwrap();
    let huge = [
        &bin[..at],
        b"         49999999999".as_slice(),
        &bin[at + 20..],
    ]
    .concat();
    let e = uff::parse_bytes(&huge).unwrap_err().to_string();
    assert!(
        e.contains("record 7 announces 9999999999 numbers of 8 bytes"),
        "{e}"
    );
}
