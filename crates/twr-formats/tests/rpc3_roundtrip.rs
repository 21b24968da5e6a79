//! RPC III writer: Signals -> RPC III -> Signals round trips (in memory and through
//! files), scale choice, overflow refusal and clipping, writer options.

use proptest::prelude::*;
use twr_core::Signals;
use twr_formats::rpc3::{
    encode_rpc3, parse_rpc3, read_rpc3, write_rpc3, DataType, OverflowPolicy, Rpc3Data, Rpc3Error,
    Rpc3File, Rpc3WriteOptions, DEFAULT_INT_FULL_SCALE,
};

fn signals(fs: f64, data: Vec<Vec<f64>>) -> Signals {
    let n = data.len();
    Signals::new(
        fs,
        (0..n).map(|c| format!("ch {c} [x]")).collect(),
        (0..n)
            .map(|c| ["mm", "N", "m/s^2", "\u{b0}C", ""][c % 5].to_string())
            .collect(),
        data,
    )
    .unwrap()
}

fn round_trip(s: &Signals, opts: &Rpc3WriteOptions) -> (Rpc3File, Rpc3File, Signals) {
    let f = Rpc3File::from_signals(s, opts).unwrap();
    let bytes = encode_rpc3(&f).unwrap();
    let g = parse_rpc3(&bytes, "mem").unwrap();
    let back = g.to_signals().unwrap();
    (f, g, back)
}

/// Channel data: per channel an amplitude 10^k, k in -6..=6, and an offset, so scales
/// span many decades; lengths are arbitrary (mostly not multiples of a frame).
fn channel_data() -> impl Strategy<Value = Vec<Vec<f64>>> {
    (1usize..=64, 0usize..2600).prop_flat_map(|(n, len)| {
        prop::collection::vec(
            (
                -6i32..=6,
                -1.0f64..1.0,
                prop::collection::vec(-1.0f64..1.0, len),
            ),
            n,
        )
        .prop_map(|chs| {
            chs.into_iter()
                .map(|(k, off, x)| {
                    let a = 10f64.powi(k);
                    x.into_iter().map(|v| a * (v + 0.3 * off)).collect()
                })
                .collect()
        })
    })
}

fn framing() -> impl Strategy<Value = (usize, usize)> {
    (0usize..4, 0usize..3).prop_map(|(f, g)| {
        let ppf = [128usize, 256, 512, 1024][f];
        (ppf, ppf << g)
    })
}

const RATES: [f64; 7] = [100.0, 250.0, 256.0, 1000.0, 1024.0, 3000.0, 1234.5];

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, rng_seed: proptest::test_runner::RngSeed::Fixed(0x7772_0005), ..ProptestConfig::default() })]

    /// SHORT_INTEGER: every sample back within SCALE/2, the peak mapped to 32752 counts,
    /// names, units, length and rate kept.
    #[test]
    fn short_integer_round_trip_within_half_a_count(
        data in channel_data(), (ppf, ppg) in framing(), r in 0usize..RATES.len()
    ) {
        let s = signals(RATES[r], data);
        let opts = Rpc3WriteOptions { pts_per_frame: ppf, pts_per_group: ppg, ..Default::default() };
        let (f, g, back) = round_trip(&s, &opts);
        prop_assert_eq!(back.names(), s.names());
        prop_assert_eq!(back.units(), s.units());
        prop_assert_eq!(back.len(), s.len());
        prop_assert_eq!(back.fs(), s.fs());
        prop_assert_eq!(g.pts_per_frame, ppf);
        prop_assert_eq!(g.pts_per_group, ppg);
        prop_assert_eq!(&g.data, &f.data, "counts identical");
        let Rpc3Data::Short(counts) = &g.data else { panic!("short data") };
        for (c, counts_c) in counts.iter().enumerate() {
            let q = g.channels[c].scale;
            prop_assert_eq!(q, f.channels[c].scale, "SCALE text reads back exactly");
            let x = s.channel(c);
            let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if peak > 0.0 {
                let top = counts_c.iter().map(|v| v.unsigned_abs()).max().unwrap();
                prop_assert_eq!(i32::from(top), DEFAULT_INT_FULL_SCALE, "uses the 16-bit range");
            }
            for (i, (a, b)) in x.iter().zip(back.channel(c)).enumerate() {
                prop_assert!((a - b).abs() <= 0.5 * q * (1.0 + 1e-9), "ch {} sample {}: {} vs {} (scale {})", c, i, a, b, q);
            }
        }
    }

    /// FLOATING_POINT: values representable in f32 come back exactly; others as the
    /// nearest f32.
    #[test]
    fn floating_point_round_trip_is_exact(
        data in channel_data(), (ppf, ppg) in framing(), r in 0usize..RATES.len(), exact in any::<bool>()
    ) {
        let data: Vec<Vec<f64>> = if exact {
            data.into_iter().map(|c| c.into_iter().map(|v| f64::from(v as f32)).collect()).collect()
        } else {
            data
        };
        let s = signals(RATES[r], data);
        let opts = Rpc3WriteOptions { data_type: DataType::FloatingPoint, pts_per_frame: ppf, pts_per_group: ppg, ..Default::default() };
        let (_, g, back) = round_trip(&s, &opts);
        prop_assert_eq!(g.data_type(), DataType::FloatingPoint);
        prop_assert_eq!(back.len(), s.len());
        for c in 0..s.n_channels() {
            for (a, b) in s.channel(c).iter().zip(back.channel(c)) {
                if exact {
                    prop_assert_eq!(a, b);
                } else {
                    prop_assert_eq!(f64::from(*a as f32), *b);
                }
            }
        }
    }
}

#[test]
fn file_round_trip_through_disk_is_atomic_and_overwrites() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("drive.drv");
    let x: Vec<f64> = (0..3000).map(|i| (i as f64 * 0.01).sin() * 0.02).collect();
    let s = Signals::new(
        512.0,
        vec!["act1".into(), "act2".into()],
        vec!["m".into(), "m".into()],
        vec![x.clone(), x.iter().map(|v| -2.0 * v).collect()],
    )
    .unwrap();
    let f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    write_rpc3(&path, &f).unwrap();
    std::fs::write(dir.path().join("other.txt"), "x").unwrap();
    write_rpc3(&path, &f).unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "no temporary file left: {names:?}");
    let bytes = std::fs::read(&path).unwrap();
    // 3000 samples: 3 frames of 1024, 2 groups of 2048 points (last padded), 2 channels.
    assert_eq!(bytes.len() % 512, 0);
    let g = read_rpc3(&path).unwrap();
    assert_eq!(g.len(), 3000);
    let header_end = bytes.len() - 2 * 2048 * 2 * 2;
    assert_eq!(&bytes[..6], b"FORMAT");
    let back = g.to_signals().unwrap();
    assert_eq!(back.names(), s.names());
    let q = g.channels[1].scale;
    let peak = s.channel(1).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert_eq!(q, peak / 32752.0, "scale maps the peak to INT_FULL_SCALE");
    for (a, b) in s.channel(1).iter().zip(back.channel(1)) {
        assert!((a - b).abs() <= q / 2.0 * (1.0 + 1e-9));
    }
    // The padding of the last group repeats the last count of each channel.
    let Rpc3Data::Short(d) = &g.data else {
        panic!()
    };
    let last = d[0][2999];
    let ch0_group1 = header_end + 2 * 2048 * 2;
    let pad = &bytes[ch0_group1 + (3000 - 2048) * 2..ch0_group1 + 2048 * 2];
    assert!(pad
        .chunks(2)
        .all(|b| i16::from_le_bytes([b[0], b[1]]) == last));
    // Unknown directory: the error names the path.
    let e = write_rpc3(&dir.path().join("no/such/dir/x.rsp"), &f).unwrap_err();
    assert!(matches!(e, Rpc3Error::Io { .. }));
    assert!(e.to_string().contains("no/such/dir/x.rsp"), "{e}");
}

#[test]
fn header_of_a_written_file_reads_as_peers_expect() {
    let s = signals(1000.0, vec![vec![1.0, -2.0, 0.5]]);
    let f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    let b = encode_rpc3(&f).unwrap();
    let rec = |i: usize| {
        let r = &b[i * 128..(i + 1) * 128];
        let t = |x: &[u8]| {
            String::from_utf8(x.iter().take_while(|&&c| c != 0).cloned().collect()).unwrap()
        };
        (t(&r[..32]), t(&r[32..]))
    };
    let recs: Vec<(String, String)> = (0..21).map(rec).collect();
    let find = |k: &str| {
        recs.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(recs[0], ("FORMAT".into(), "BINARY".into()));
    assert_eq!(recs[1].0, "NUM_HEADER_BLOCKS");
    assert_eq!(recs[2].0, "NUM_PARAMS");
    let np: usize = recs[2].1.parse().unwrap();
    let nb: usize = recs[1].1.parse().unwrap();
    assert_eq!(nb, np.div_ceil(4));
    // 12 file keys, 5 channel keys, TIME_TYPE, OPERATION, BYPASS_FILTER, HALF_FRAMES.
    assert_eq!(np, 21);
    assert_eq!(find("DATA_TYPE").as_deref(), Some("SHORT_INTEGER"));
    assert_eq!(find("DELTA_T").as_deref(), Some("1.0E-03"));
    assert_eq!(find("INT_FULL_SCALE").as_deref(), Some("32752"));
    assert_eq!(find("FRAMES").as_deref(), Some("1"));
    assert_eq!(find("SAMPLES").as_deref(), Some("3"));
    assert_eq!(find("DESC.CHAN_1").as_deref(), Some("ch 0 [x]"));
    assert_eq!(find("UNITS.CHAN_1").as_deref(), Some("mm"));
    assert_eq!(
        find("SCALE.CHAN_1").unwrap().parse::<f64>().unwrap(),
        2.0 / 32752.0
    );
    assert_eq!(find("UPPER_LIMIT.CHAN_1").as_deref(), Some("1.0E+00"));
    assert_eq!(find("TIME_TYPE").as_deref(), Some("RESPONSE"));
    // 1024 points of one channel, one group of 2048 (padded), after 6 blocks.
    assert_eq!(b.len(), 6 * 512 + 2048 * 2);
}

#[test]
fn fixed_scale_overflow_is_refused_naming_channel_sample_and_value() {
    let s = Signals::new(
        100.0,
        vec!["a".into(), "b".into()],
        vec!["N".into(), "mm".into()],
        vec![vec![0.0, 1.0, 2.0], vec![0.0, 40.0, -3.0]],
    )
    .unwrap();
    let opts = Rpc3WriteOptions {
        scales: Some(vec![1e-3, 1e-3]),
        ..Default::default()
    };
    let e = Rpc3File::from_signals(&s, &opts).unwrap_err().to_string();
    for part in [
        "channel 'b'",
        "sample 1 = 40 mm",
        "SHORT_INTEGER",
        "largest magnitude 32.76",
        "SCALE 0.001",
        "clip",
    ] {
        assert!(e.contains(part), "lacks '{part}': {e}");
    }
}

#[test]
fn clip_policy_clips_and_counts_per_channel() {
    let s = Signals::from_channels(
        100.0,
        &["a", "b"],
        vec![vec![0.0, 1.0, 2.0, 3.0], vec![40.0, -50.0, 1.0, 32.8]],
    )
    .unwrap();
    let opts = Rpc3WriteOptions {
        scales: Some(vec![1e-3, 1e-3]),
        overflow: OverflowPolicy::Clip,
        ..Default::default()
    };
    let f = Rpc3File::from_signals(&s, &opts).unwrap();
    assert_eq!(f.clipped, vec![0, 3]);
    let g = parse_rpc3(&encode_rpc3(&f).unwrap(), "mem").unwrap();
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
    assert!(
        close(&g.values(1), &[32.767, -32.767, 1.0, 32.767]),
        "{:?}",
        g.values(1)
    );
    assert!(close(&g.values(0), &[0.0, 1.0, 2.0, 3.0]));
}

#[test]
fn float_overflow_is_refused_or_clipped() {
    let s = Signals::from_channels(1.0, &["big"], vec![vec![1.0, 1e39, -1e300]]).unwrap();
    let opts = Rpc3WriteOptions {
        data_type: DataType::FloatingPoint,
        ..Default::default()
    };
    let e = Rpc3File::from_signals(&s, &opts).unwrap_err().to_string();
    assert!(
        e.contains("channel 'big' sample 1") && e.contains("FLOATING_POINT"),
        "{e}"
    );
    let opts = Rpc3WriteOptions {
        overflow: OverflowPolicy::Clip,
        ..opts
    };
    let f = Rpc3File::from_signals(&s, &opts).unwrap();
    assert_eq!(f.clipped, vec![2]);
    assert_eq!(
        f.values(0),
        vec![1.0, f64::from(f32::MAX), -f64::from(f32::MAX)]
    );
}

#[test]
fn auto_scale_never_overflows_and_zero_channel_gets_unit_scale() {
    let s = Signals::from_channels(
        10.0,
        &["z", "p"],
        vec![vec![0.0; 5], vec![-7.0, 7.0, 0.0, 1.0, -1.0]],
    )
    .unwrap();
    let f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    assert_eq!(f.clipped, vec![0, 0]);
    assert_eq!(f.channels[0].scale, 1.0);
    let Rpc3Data::Short(d) = &f.data else {
        panic!()
    };
    assert_eq!(d[1][0], -32752);
    assert_eq!(d[1][1], 32752);
    assert_eq!(d[0], vec![0; 5]);
}

#[test]
fn empty_record_round_trips() {
    let s = Signals::from_channels(50.0, &["a"], vec![vec![]]).unwrap();
    let (_, g, back) = round_trip(&s, &Rpc3WriteOptions::default());
    assert_eq!(g.len(), 0);
    assert_eq!(back.len(), 0);
    assert_eq!(back.names(), ["a"]);
}

#[test]
fn bad_writer_options_and_unwritable_files() {
    let s = Signals::from_channels(10.0, &["a"], vec![vec![1.0; 4]]).unwrap();
    let try_opts = |o: Rpc3WriteOptions| Rpc3File::from_signals(&s, &o).unwrap_err().to_string();
    let e = try_opts(Rpc3WriteOptions {
        pts_per_frame: 1000,
        ..Default::default()
    });
    assert!(
        e.contains("points per frame must be a power of two, got 1000"),
        "{e}"
    );
    let e = try_opts(Rpc3WriteOptions {
        pts_per_frame: 1024,
        pts_per_group: 3072,
        ..Default::default()
    });
    assert!(e.contains("times a power of two, got 3072"), "{e}");
    let e = try_opts(Rpc3WriteOptions {
        scales: Some(vec![1.0, 2.0]),
        ..Default::default()
    });
    assert!(e.contains("2 scales were given for 1 channels"), "{e}");
    let e = try_opts(Rpc3WriteOptions {
        scales: Some(vec![-1.0]),
        ..Default::default()
    });
    assert!(
        e.contains("scale -1 for channel 'a' must be finite and positive"),
        "{e}"
    );
    let none = Signals::from_channels(10.0, &[], vec![]).unwrap();
    let e = Rpc3File::from_signals(&none, &Rpc3WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no channels"), "{e}");

    let mut f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    f.channels[0].name = "x".repeat(96);
    let e = encode_rpc3(&f).unwrap_err().to_string();
    assert!(
        e.contains("DESC.CHAN_1") && e.contains("96 bytes do not fit the 96-byte field"),
        "{e}"
    );
    f.channels[0].name = "\u{3a9} omega".into();
    let e = encode_rpc3(&f).unwrap_err().to_string();
    assert!(
        e.contains("'\u{3a9}' is not in the Windows-1252 code page"),
        "{e}"
    );
    f.channels[0].name = "a".into();
    f.extra.push(("CHANNELS".into(), "9".into()));
    let e = encode_rpc3(&f).unwrap_err().to_string();
    assert!(
        e.contains("CHANNELS = '9'") && e.contains("sets this key itself"),
        "{e}"
    );
    f.extra.pop();
    f.extra.push(("DESC.CHAN_1".into(), "dup".into()));
    assert!(
        encode_rpc3(&f).is_err(),
        "a channel key of an existing channel is refused"
    );
    f.extra.pop();
    f.extra.push(("TIME_TYPE".into(), "DRIVE".into()));
    let e = encode_rpc3(&f).unwrap_err().to_string();
    assert!(e.contains("TIME_TYPE") && e.contains("twice"), "{e}");
}

#[test]
fn unknown_keys_survive_in_order_and_latin1_text_round_trips() {
    let s = Signals::new(
        200.0,
        vec!["T\u{b0}1".into()],
        vec!["\u{b0}C".into()],
        vec![vec![20.0, 21.5]],
    )
    .unwrap();
    let mut f = Rpc3File::from_signals(&s, &Rpc3WriteOptions::default()).unwrap();
    f.extra.push(("ZZZ_VENDOR".into(), "first".into()));
    f.extra.push(("AAA_VENDOR".into(), "second \u{b5}m".into()));
    f.extra.push((
        "DESC.CHAN_7".into(),
        "a channel key beyond CHANNELS is just a key".into(),
    ));
    let g = parse_rpc3(&encode_rpc3(&f).unwrap(), "mem").unwrap();
    assert_eq!(g.extra, f.extra);
    assert_eq!(g.channels[0].name, "T\u{b0}1");
    assert_eq!(g.channels[0].units, "\u{b0}C");
    // And once more through a second generation.
    let h = parse_rpc3(&encode_rpc3(&g).unwrap(), "mem").unwrap();
    assert_eq!(h.extra, f.extra);
    assert_eq!(h.data, f.data);
}
