//! Errors keep their cause: the I/O error (with its kind) or the parser's own error is
//! the error's `source`, and the message, which names the file, still says it (the
//! command line's texts are those of the messages, unchanged).

use std::error::Error as _;
use std::io::ErrorKind;

use twr_formats::csv::CsvError;
use twr_formats::rpc3::{encode_rpc3, read_rpc3, Rpc3Error, Rpc3File, Rpc3WriteOptions};
use twr_formats::uff::{self, UffError};
use twr_formats::{read_signals, write_signals, FormatError};

/// The kind of the I/O error in the source chain of `e`, if there is one.
fn io_kind(e: &(dyn std::error::Error + 'static)) -> Option<ErrorKind> {
    let mut cause = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            return Some(io.kind());
        }
        cause = c.source();
    }
    None
}

#[test]
fn a_missing_file_of_each_kind_keeps_its_io_error() {
    let dir = tempfile::tempdir().unwrap();
    // ENOENT's text, as the OS gives it.
    let os_text = std::io::Error::from_raw_os_error(2).to_string();

    let csv = dir.path().join("missing.csv");
    let e = read_signals(&csv, Some(100.0)).unwrap_err();
    assert!(
        matches!(e, FormatError::Csv(CsvError::Open { .. })),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        format!("{}: cannot open: {os_text}", csv.display())
    );
    assert_eq!(io_kind(&e), Some(ErrorKind::NotFound));

    let rsp = dir.path().join("missing.rsp");
    let e = read_signals(&rsp, None).unwrap_err();
    assert!(
        matches!(e, FormatError::Rpc3(Rpc3Error::Io { .. })),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        format!("reading {}: {os_text}", rsp.display())
    );
    assert_eq!(io_kind(&e), Some(ErrorKind::NotFound));

    let unv = dir.path().join("missing.unv");
    let e = read_signals(&unv, None).unwrap_err();
    let FormatError::Io { path, cause } = &e else {
        panic!("{e:?}");
    };
    assert_eq!(
        (path.as_path(), cause.kind()),
        (unv.as_path(), ErrorKind::NotFound)
    );
    assert_eq!(e.to_string(), format!("{}: {os_text}", unv.display()));
    assert_eq!(io_kind(&e), Some(ErrorKind::NotFound));
}

#[test]
fn a_write_into_a_missing_folder_keeps_its_io_error() {
    let dir = tempfile::tempdir().unwrap();
    let s = twr_core::Signals::from_channels(10.0, &["a"], vec![vec![1.0, 2.0]]).unwrap();
    for name in ["x.csv", "x.rsp", "x.uff"] {
        let p = dir.path().join("absent").join(name);
        let e = write_signals(&p, &s).unwrap_err();
        assert_eq!(io_kind(&e), Some(ErrorKind::NotFound), "{name}: {e}");
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
        assert!(!p.exists());
    }
}

#[test]
fn a_universal_file_without_a_record_keeps_the_parsers_error() {
    let dir = tempfile::tempdir().unwrap();
    // One FRF and its coherence, no time response.
    let x: Vec<f64> = (0..256)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 50.0)
        .collect();
    let y: Vec<f64> = x.iter().map(|v| 2.0 * v).collect();
    let frf = twr_core::frf::estimate_frf(
        &twr_core::Signals::from_channels(64.0, &["x"], vec![x]).unwrap(),
        &twr_core::Signals::from_channels(64.0, &["y"], vec![y]).unwrap(),
        &twr_core::spectra::WelchConfig::with_block(16),
        twr_core::frf::Estimator::H1,
    )
    .unwrap();
    let text = uff::encode(&uff::from_frf(&frf, &[], &[], "test").unwrap()).unwrap();
    let p = dir.path().join("frf.uff");
    std::fs::write(&p, text).unwrap();
    let e = read_signals(&p, None).unwrap_err();
    let FormatError::Uff { cause, .. } = &e else {
        panic!("{e:?}");
    };
    assert!(matches!(cause, UffError::NotARecord(_)), "{cause:?}");
    assert_eq!(
        e.to_string(),
        format!(
            "{}: no time response (function type 1) among its 2 datasets 58 (types 4, 6)",
            p.display()
        )
    );
    let source = e.source().and_then(|s| s.downcast_ref::<UffError>());
    assert_eq!(source, Some(cause));
}

#[test]
fn rpc3_channels_sharing_a_name_keep_the_records_error() {
    let dir = tempfile::tempdir().unwrap();
    let s = twr_core::Signals::from_channels(64.0, &["a", "b"], vec![vec![1.0; 8], vec![2.0; 8]])
        .unwrap();
    let mut f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    f.channels[1].name = "a".into();
    let p = dir.path().join("twice.rsp");
    std::fs::write(&p, encode_rpc3(&f).unwrap()).unwrap();
    let e = read_rpc3(&p).unwrap().to_signals().unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("{}: channel name 'a' appears more than once", p.display())
    );
    let source = e
        .source()
        .and_then(|s| s.downcast_ref::<twr_core::SignalError>());
    assert_eq!(
        source,
        Some(&twr_core::SignalError::DuplicateName("a".into()))
    );
    // The stream refuses it when opened, with the same message.
    let e = read_signals(&p, None).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("{}: channel name 'a' appears more than once", p.display())
    );
}
