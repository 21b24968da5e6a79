//! Streaming readers and writers against the in-memory ones: the same values bit for bit
//! (SI conversion included) whatever the block length, the same bytes written, and the
//! errors of the in-memory readers, named the same way, wherever in the file they are.

use std::io::Cursor;
use std::path::Path;

use twr_core::Signals;
use twr_formats::csv::{write_csv_to, CsvWriter, RATE_ROWS};
use twr_formats::rpc3::{
    encode_rpc3, DataType, OverflowPolicy, Rpc3File, Rpc3Header, Rpc3WriteOptions, Rpc3Writer,
};
use twr_formats::stream::{Block, Stats, TimeHistoryReader, Units};
use twr_formats::{read_signals, write_signals};

/// A deterministic record: channel c is a sum of two sines plus an offset, in units
/// that the SI conversion changes (mm, kN) and ones it keeps.
fn record(fs: f64, len: usize, n: usize) -> Signals {
    let data = (0..n)
        .map(|c| {
            (0..len)
                .map(|i| {
                    let t = i as f64 / fs;
                    let a = 10f64.powi(c as i32 % 4 - 1);
                    a * ((7.3 * t + c as f64).sin() + 0.3 * (131.0 * t).cos() + 0.1 * c as f64)
                })
                .collect()
        })
        .collect();
    let units = (0..n)
        .map(|c| ["mm", "kN", "m/s^2", "", "deg"][c % 5].to_string())
        .collect();
    Signals::new(fs, (0..n).map(|c| format!("ch{c}")).collect(), units, data).unwrap()
}

fn bits(s: &Signals) -> Vec<Vec<u64>> {
    s.data()
        .iter()
        .map(|c| c.iter().map(|v| v.to_bits()).collect())
        .collect()
}

/// Reads `path` block by block (lengths cycling through `lens`) into one record.
fn streamed(path: &Path, fs: Option<f64>, units: Units, lens: &[usize]) -> Signals {
    let mut r = TimeHistoryReader::open(path, fs, units).unwrap();
    let h = r.header().clone();
    let mut data = vec![Vec::new(); h.n_channels()];
    let mut block = Block::new();
    let mut k = 0;
    loop {
        let want = lens[k % lens.len()];
        k += 1;
        let got = r.read_block(want, &mut block).unwrap();
        assert_eq!(block.len(), got);
        assert_eq!(block.start(), data[0].len(), "blocks are consecutive");
        if got == 0 {
            if want == 0 {
                continue;
            }
            break;
        }
        assert!(got == want || r.read_block(1, &mut Block::new()).unwrap() == 0);
        for (d, c) in data.iter_mut().zip(block.channels()) {
            d.extend_from_slice(c);
        }
    }
    if let Some(len) = h.len {
        assert_eq!(len, data[0].len(), "the header's length");
    }
    Signals::new(h.fs, h.names, h.units, data).unwrap()
}

#[test]
fn rpc3_streams_equal_the_in_memory_read_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let s = record(512.0, 5000, 5);
    for (data_type, ppf, ppg) in [
        (DataType::ShortInteger, 1024, 2048),
        (DataType::FloatingPoint, 256, 1024),
        (DataType::FloatingPoint, 128, 128),
    ] {
        let path = dir.path().join(format!("r_{ppf}_{ppg}.rsp"));
        let f = Rpc3File::from_signals(
            &s,
            &Rpc3WriteOptions {
                data_type,
                pts_per_frame: ppf,
                pts_per_group: ppg,
                ..Rpc3WriteOptions::default()
            },
        )
        .unwrap();
        twr_formats::rpc3::write_rpc3(&path, &f).unwrap();
        let whole = read_signals(&path, None).unwrap();
        assert_eq!(whole.units(), &["m", "N", "m/s^2", "", "rad"]);
        for lens in [&[1usize][..], &[7, 0, 2048, 3], &[100_000]] {
            let st = streamed(&path, None, Units::Si, lens);
            assert_eq!(st.names(), whole.names());
            assert_eq!(st.units(), whole.units());
            assert_eq!(st.fs(), whole.fs());
            assert!(
                bits(&st) == bits(&whole),
                "{data_type:?} {ppf}/{ppg} {lens:?}"
            );
        }
        // As written: the file's own units and count x scale.
        let raw = streamed(&path, None, Units::AsWritten, &[333]);
        assert_eq!(raw.units(), s.units());
        let back = f.to_signals().unwrap();
        assert!(bits(&raw) == bits(&back));
    }
}

#[test]
fn csv_streams_equal_the_in_memory_read_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    // Longer than the rows read ahead for the rate, and shorter.
    for len in [RATE_ROWS * 2 + 17, 50] {
        let s = record(1000.0, len, 4);
        let path = dir.path().join(format!("c{len}.csv"));
        write_signals(&path, &s).unwrap();
        let whole = read_signals(&path, None).unwrap();
        assert_eq!(whole.units(), &["m", "N", "m/s^2", ""]);
        assert!((whole.fs() - 1000.0).abs() < 1e-9, "{}", whole.fs());
        for lens in [&[1usize][..], &[5000, 0, 1], &[usize::MAX]] {
            let st = streamed(&path, None, Units::Si, lens);
            assert_eq!(st.fs(), whole.fs());
            assert!(bits(&st) == bits(&whole), "{len} {lens:?}");
        }
        let r = TimeHistoryReader::open(&path, None, Units::Si).unwrap();
        assert_eq!(r.header().len, None, "a CSV's length is known at its end");
        assert!(r.rpc3_header().is_none());
    }
}

#[test]
fn streaming_writers_write_the_in_memory_bytes() {
    let s = record(256.0, 3000, 3);
    let chunks = [0usize, 1, 1023, 1024, 2047, 3000];
    let spans: Vec<(usize, usize)> = chunks.windows(2).map(|w| (w[0], w[1])).collect();
    for (data_type, scales) in [
        (DataType::ShortInteger, None),
        (DataType::ShortInteger, Some(vec![1e-3, 2.0, 0.5])),
        (DataType::FloatingPoint, None),
    ] {
        let opts = Rpc3WriteOptions {
            data_type,
            scales,
            ..Rpc3WriteOptions::default()
        };
        let f = Rpc3File::from_signals(&s, &opts).unwrap();
        let want = encode_rpc3(&f).unwrap();
        let header = Rpc3Header {
            source: String::new(),
            data_type,
            delta_t: f.delta_t,
            pts_per_frame: f.pts_per_frame,
            pts_per_group: f.pts_per_group,
            int_full_scale: f.int_full_scale,
            channels: f.channels.clone(),
            extra: f.extra.clone(),
            len: 0,
        };
        let mut w = Rpc3Writer::new(Cursor::new(Vec::new()), &header, "mem").unwrap();
        for &(a, b) in &spans {
            let c: Vec<&[f64]> = s.data().iter().map(|c| &c[a..b]).collect();
            w.write_values(&c, OverflowPolicy::Refuse).unwrap();
        }
        assert_eq!(w.len(), 3000);
        let got = w.finish().unwrap().into_inner();
        assert!(got == want, "{data_type:?}: streamed bytes differ");
    }
    let mut want = Vec::new();
    write_csv_to(&mut want, &s).unwrap();
    let mut got = Vec::new();
    {
        let mut w = CsvWriter::new(&mut got, s.names(), s.units(), s.fs()).unwrap();
        for &(a, b) in &spans {
            let c: Vec<&[f64]> = s.data().iter().map(|c| &c[a..b]).collect();
            w.write_block(&c).unwrap();
        }
    }
    assert!(got == want, "streamed CSV differs");
}

#[test]
fn the_writer_refuses_overflow_with_the_record_index_and_clips_on_request() {
    let s = Signals::from_channels(10.0, &["a"], vec![vec![0.5; 10]]).unwrap();
    let f = Rpc3File::from_signals(
        &s,
        &Rpc3WriteOptions {
            scales: Some(vec![1e-3]),
            ..Rpc3WriteOptions::default()
        },
    )
    .unwrap();
    let header = Rpc3Header {
        source: String::new(),
        data_type: DataType::ShortInteger,
        delta_t: 0.1,
        pts_per_frame: 1024,
        pts_per_group: 2048,
        int_full_scale: None,
        channels: f.channels.clone(),
        extra: vec![],
        len: 0,
    };
    let mut w = Rpc3Writer::new(Cursor::new(Vec::new()), &header, "mem").unwrap();
    w.write_values(&[&[1.0, 2.0]], OverflowPolicy::Refuse)
        .unwrap();
    let e = w
        .write_values(&[&[3.0, 40.0]], OverflowPolicy::Refuse)
        .unwrap_err()
        .to_string();
    assert!(e.contains("channel 'a' sample 3 = 40"), "{e}");
    w.write_values(&[&[-50.0, 1.0]], OverflowPolicy::Clip)
        .unwrap();
    assert_eq!(w.clipped(), &[1]);
}

#[test]
fn errors_deep_in_a_stream_name_file_line_channel_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let n = RATE_ROWS + 500;
    let rows = |bad: Option<(usize, &str)>| {
        let mut t = String::from("time [s],a [mm],b\n");
        for i in 0..n {
            let time = format!("{}", i as f64 / 100.0);
            let time = match bad {
                Some((r, v)) if r == i && v == "gap" => format!("{}", (i as f64 + 0.5) / 100.0),
                _ => time,
            };
            let b = match bad {
                Some((r, v)) if r == i && v != "gap" => v.to_string(),
                _ => "2".to_string(),
            };
            t.push_str(&format!("{time},1,{b}\n"));
        }
        t
    };
    let read_err = |text: String| {
        let p = dir.path().join("e.csv");
        std::fs::write(&p, text).unwrap();
        let mut r = TimeHistoryReader::open(&p, None, Units::Si).unwrap();
        let mut b = Block::new();
        loop {
            match r.read_block(1000, &mut b) {
                Ok(0) => panic!("no error"),
                Ok(_) => {}
                Err(e) => return e.to_string(),
            }
        }
    };
    // Row i is on line i + 2 (the header is line 1).
    let e = read_err(rows(Some((RATE_ROWS + 100, "x"))));
    assert!(
        e.ends_with(&format!(
            "e.csv: line {}, column 3 ('b'): 'x' is not a finite number",
            RATE_ROWS + 102
        )),
        "{e}"
    );
    let e = read_err(rows(Some((RATE_ROWS + 7, "gap"))));
    assert!(
        e.contains(&format!("line {}: time 81.995 s", RATE_ROWS + 9))
            && e.contains("breaks the uniform step of 0.0"),
        "{e}"
    );
    // A float RPC III file with a NaN in its second group.
    let s =
        Signals::from_channels(100.0, &["p", "q"], vec![vec![1.0; 5000], vec![2.0; 5000]]).unwrap();
    let f = Rpc3File::from_signals(
        &s,
        &Rpc3WriteOptions {
            data_type: DataType::FloatingPoint,
            ..Rpc3WriteOptions::default()
        },
    )
    .unwrap();
    let mut bytes = encode_rpc3(&f).unwrap();
    let header_len = bytes.len() - 3 * 2048 * 2 * 4;
    // Group 1 (samples 2048..4096), channel q (the second run in the group), sample 2100.
    let at = header_len + 2048 * 2 * 4 + 2048 * 4 + (2100 - 2048) * 4;
    bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let p = dir.path().join("n.rsp");
    std::fs::write(&p, &bytes).unwrap();
    let mut r = TimeHistoryReader::open(&p, None, Units::Si).unwrap();
    let mut b = Block::new();
    assert_eq!(r.read_block(2000, &mut b).unwrap(), 2000);
    let e = r.read_block(2000, &mut b).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "channel 2 ('q') sample 2100 at byte offset {at} is NaN"
        )),
        "{e}"
    );
    // SI conversion that overflows is refused with the channel and index.
    let big = Signals::new(
        10.0,
        vec!["z".into()],
        vec!["kN".into()],
        vec![vec![1.0, f64::MAX / 10.0]],
    )
    .unwrap();
    let p = dir.path().join("big.csv");
    write_signals(&p, &big).unwrap();
    let e = read_signals(&p, None).unwrap_err().to_string();
    assert!(
        e.contains("channel 'z' has a non-finite sample (inf) at index 1"),
        "{e}"
    );
}

#[test]
fn stats_of_a_stream_equal_the_in_memory_values() {
    let dir = tempfile::tempdir().unwrap();
    let s = record(200.0, 7777, 3);
    let p = dir.path().join("s.rsp");
    write_signals(&p, &s).unwrap();
    let whole = read_signals(&p, None).unwrap();
    let mut r = TimeHistoryReader::open(&p, None, Units::Si).unwrap();
    let mut st = Stats::new(3);
    let mut b = Block::new();
    while r.read_block(1000, &mut b).unwrap() > 0 {
        st.add(&b.channels());
    }
    for (c, cs) in st.finish().iter().enumerate() {
        let x = whole.channel(c);
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let std = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / x.len() as f64).sqrt();
        assert_eq!(cs.rms, twr_core::rms(x));
        assert!((cs.mean - mean).abs() <= 1e-13 * cs.rms, "{c}");
        assert!((cs.std - std).abs() <= 1e-12 * std, "{c}");
        assert_eq!(cs.max, x.iter().copied().reduce(f64::max));
    }
}

/// A sample rate that cannot make sense is refused with the file, the value and where
/// it came from; rates across the plausible range read.
#[test]
fn implausible_sample_rates_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bare = dir.path().join("bare.csv");
    std::fs::write(&bare, "a [m]\n1\n2\n3\n").unwrap();
    for fs in [1e-300, 1e-4, 2e7, 1e300] {
        let e = read_signals(&bare, Some(fs)).unwrap_err().to_string();
        assert!(
            e.contains("bare.csv") && e.contains("--fs gives") && e.contains(&format!("{fs:e}")),
            "{e}"
        );
    }
    for fs in [1e-3, 1.0, 1024.0, 1e7] {
        assert_eq!(read_signals(&bare, Some(fs)).unwrap().fs(), fs);
    }
    // A time column in microseconds read as seconds: 1 MHz is fine; in 1e-9 s steps not.
    let fast = dir.path().join("fast.csv");
    std::fs::write(&fast, "time,a [m]\n0,1\n1e-9,2\n2e-9,3\n3e-9,4\n").unwrap();
    let e = read_signals(&fast, None).unwrap_err().to_string();
    assert!(e.contains("fast.csv") && e.contains("time base"), "{e}");
}
