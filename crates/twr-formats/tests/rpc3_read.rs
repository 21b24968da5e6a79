//! RPC III reader: the real nCode file, accepted variants, and one test per malformed
//! case checking the error message (key, value, byte offset).

use std::path::{Path, PathBuf};

use twr_formats::rpc3::{
    encode_rpc3, parse_rpc3, read_rpc3, DataType, Rpc3Data, Rpc3Error, Rpc3File,
};

fn data_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

// ---------------------------------------------------------------- the nCode file

struct Stat {
    max: f64,
    min: f64,
    mean: f64,
    std: f64,
    rms: f64,
}

fn ncode_stat(f: &Rpc3File, n: usize) -> (Stat, [usize; 3]) {
    let get = |k: String| {
        f.extra
            .iter()
            .find(|(key, _)| *key == k)
            .unwrap_or_else(|| panic!("{k} kept in extra"))
            .1
            .clone()
    };
    let s: Vec<f64> = get(format!("NCODE_STAT1_CHAN_{n}"))
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    let i: Vec<usize> = get(format!("NCODE_STAT2_CHAN_{n}"))
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    (
        Stat {
            max: s[0],
            min: s[1],
            mean: s[2],
            std: s[3],
            rms: s[4],
        },
        [i[0], i[1], i[2]],
    )
}

#[test]
fn ncode_file_header_is_read() {
    let f = read_rpc3(&data_path("ncode_5ch.rsp")).unwrap();
    assert_eq!(f.n_channels(), 5);
    assert_eq!(f.len(), 2048);
    assert_eq!(f.data_type(), DataType::ShortInteger);
    assert_eq!(f.delta_t, 0.004);
    assert_eq!(f.sample_rate(), 250.0);
    assert_eq!(f.pts_per_frame, 1024);
    assert_eq!(f.pts_per_group, 2048);
    assert_eq!(f.int_full_scale, None);
    let names: Vec<&str> = f.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "FDO_54xLoc_sh",
            "ACC_76zGlob",
            "FFG_78zGlob",
            "FAD_7yknc",
            "D_23magLo"
        ]
    );
    let units: Vec<&str> = f.channels.iter().map(|c| c.units.as_str()).collect();
    assert_eq!(units, ["N", "m/s^2", "N", "N", "mm"]);
    let scales: Vec<f64> = f.channels.iter().map(|c| c.scale).collect();
    assert_eq!(
        scales,
        [
            7.384259E-03,
            3.518849E-03,
            3.784186E-03,
            4.735968E-03,
            3.056326E-02
        ]
    );
    assert!(f
        .channels
        .iter()
        .all(|c| c.lower_limit == Some(-1.0) && c.upper_limit == Some(1.0)));
    // The uninterpreted keys, in file order.
    let extra: Vec<&str> = f.extra.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(
        &extra[..10],
        [
            "TIME_TYPE",
            "DATE",
            "PARTITIONS",
            "PART.CHAN_1",
            "PART.NCHAN_1",
            "OPERATION",
            "BYPASS_FILTER",
            "REPEATS",
            "HALF_FRAMES",
            "MAP.CHAN_1"
        ]
    );
    // 59 records: 9 interpreted file keys, 25 channel keys, 25 others.
    assert_eq!(extra.len(), 59 - 9 - 25);
    assert_eq!(extra.last(), Some(&"NCODE_STAT_DATE"));
}

/// nCode's own statistics, computed before it quantised the data, agree with what the
/// reader returns within the 16-bit quantisation: SCALE/2 per sample, except that nCode
/// maps max|x| to 32768 counts and stores the peak as 32767, one count (SCALE) low. The
/// header holds SCALE to 7 digits, which adds up to 32768 x half a unit of its last digit.
#[test]
fn ncode_file_agrees_with_ncode_statistics() {
    let f = read_rpc3(&data_path("ncode_5ch.rsp")).unwrap();
    let s = f.to_signals().unwrap();
    assert_eq!(s.fs(), 250.0);
    assert_eq!(s.units()[4], "mm", "units are kept as written");
    eprintln!("ch  SCALE        d(max)/SCALE d(min)/SCALE d(mean)/SCALE d(std)/SCALE d(rms)/SCALE");
    for c in 0..5 {
        let x = s.channel(c);
        let q = f.channels[c].scale;
        let text = 32768.0 * 0.5 * 10f64.powi(q.log10().floor() as i32 - 6);
        let (st, idx) = ncode_stat(&f, c + 1);
        let n = x.len() as f64;
        let max = x.iter().cloned().fold(f64::MIN, f64::max);
        let min = x.iter().cloned().fold(f64::MAX, f64::min);
        let mean = x.iter().sum::<f64>() / n;
        let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let rms = twr_core::rms(x);
        eprintln!(
            "{}   {q:.6E} {:+.4}      {:+.4}      {:+.6}      {:+.6}     {:+.6}",
            c + 1,
            (max - st.max) / q,
            (min - st.min) / q,
            (mean - st.mean) / q,
            (std - st.std) / q,
            (rms - st.rms) / q
        );
        assert!(
            (max - st.max).abs() <= q + text,
            "ch{} max {max} vs nCode {}",
            c + 1,
            st.max
        );
        assert!(
            max <= st.max,
            "ch{}: the stored peak is never above nCode's",
            c + 1
        );
        assert!(
            (min - st.min).abs() <= q / 2.0 + text,
            "ch{} min {min} vs {}",
            c + 1,
            st.min
        );
        assert!(
            (mean - st.mean).abs() <= q / 2.0,
            "ch{} mean {mean} vs {}",
            c + 1,
            st.mean
        );
        assert!(
            (std - st.std).abs() <= q / 2.0,
            "ch{} std {std} vs {}",
            c + 1,
            st.std
        );
        assert!(
            (rms - st.rms).abs() <= q / 2.0,
            "ch{} rms {rms} vs {}",
            c + 1,
            st.rms
        );
        // nCode's std has the n-1 divisor: the population std is measurably off for ch1.
        if c == 0 {
            let pop = std * ((n - 1.0) / n).sqrt();
            assert!(
                (pop - st.std).abs() > q,
                "the test tells the two divisors apart"
            );
        }
        // nCode's sample indices (1-based) of the max, the min and the largest |x|.
        let first = |target: f64| x.iter().position(|&v| v == target).unwrap() + 1;
        assert_eq!(first(max), idx[0], "ch{} index of max", c + 1);
        assert_eq!(first(min), idx[1], "ch{} index of min", c + 1);
        let peak = if max.abs() >= min.abs() { max } else { min };
        assert_eq!(first(peak), idx[2], "ch{} index of max |x|", c + 1);
    }
}

#[test]
fn ncode_file_round_trips_with_its_unknown_keys() {
    let f = read_rpc3(&data_path("ncode_5ch.rsp")).unwrap();
    let bytes = encode_rpc3(&f).unwrap();
    let g = parse_rpc3(&bytes, "rewritten").unwrap();
    assert_eq!(g.data, f.data, "counts identical");
    assert_eq!(g.channels, f.channels);
    assert_eq!(g.delta_t, f.delta_t);
    assert_eq!(g.extra, f.extra, "unknown keys kept, in order");
    // Same size: 59 records + SAMPLES + DATA_TYPE = 61 records fit 16 blocks.
    assert_eq!(bytes.len(), 16 * 512 + 5 * 2048 * 2);
}

// ---------------------------------------------------------------- crafted files

/// A header of the given records (written verbatim), padded to `blocks` blocks.
fn header(recs: &[(&str, &str)], blocks: usize) -> Vec<u8> {
    let mut out = Vec::new();
    for (k, v) in recs {
        let mut kb = k.as_bytes().to_vec();
        kb.resize(32, 0);
        let mut vb = v.as_bytes().to_vec();
        vb.resize(96, 0);
        out.extend(kb);
        out.extend(vb);
    }
    out.resize(blocks * 512, 0);
    out
}

/// The records of a valid file: 2 channels, 3 frames of 4 points, 2 frames per group.
fn base() -> Vec<(&'static str, String)> {
    vec![
        ("FORMAT", "BINARY".into()),
        ("NUM_HEADER_BLOCKS", "5".into()),
        ("NUM_PARAMS", "17".into()),
        ("FILE_TYPE", "TIME_HISTORY".into()),
        ("DATA_TYPE", "SHORT_INTEGER".into()),
        ("DELTA_T", "1.0E-02".into()),
        ("CHANNELS", "2".into()),
        ("PTS_PER_FRAME", "4".into()),
        ("PTS_PER_GROUP", "8".into()),
        ("FRAMES", "3".into()),
        ("DESC.CHAN_1", "left".into()),
        ("UNITS.CHAN_1", "mm".into()),
        ("SCALE.CHAN_1", "0.5".into()),
        ("DESC.CHAN_2", "right".into()),
        ("UNITS.CHAN_2", "N".into()),
        ("SCALE.CHAN_2", "2.0".into()),
        ("VENDOR_KEY", "kept".into()),
    ]
}

/// Counts of the base file: channel 1 = 0..12, channel 2 = 100..112, groups padded.
fn base_data(whole_groups: bool) -> Vec<u8> {
    let mut d = Vec::new();
    for g in 0..2 {
        for c in 0..2i16 {
            let pts = if whole_groups || g == 0 { 8 } else { 4 };
            for i in 0..pts {
                let n = (g * 8 + i) as i16;
                let v = if n < 12 { n + 100 * c } else { 11 + 100 * c };
                d.extend(v.to_le_bytes());
            }
        }
    }
    d
}

fn build(recs: &[(&str, String)], data: &[u8]) -> Vec<u8> {
    let blocks: usize = recs
        .iter()
        .find(|(k, _)| *k == "NUM_HEADER_BLOCKS")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(5);
    let r: Vec<(&str, &str)> = recs.iter().map(|(k, v)| (*k, v.as_str())).collect();
    let mut b = header(&r, blocks.min(64));
    b.extend_from_slice(data);
    b
}

fn with(key: &str, value: &str) -> Vec<(&'static str, String)> {
    let mut r = base();
    let e = r.iter_mut().find(|(k, _)| *k == key).unwrap();
    e.1 = value.to_string();
    r
}

fn without(key: &str) -> Vec<(&'static str, String)> {
    let mut r = base();
    r.retain(|(k, _)| *k != key);
    let n = r.len().to_string();
    r.iter_mut().find(|(k, _)| *k == "NUM_PARAMS").unwrap().1 = n;
    r
}

fn err(bytes: &[u8]) -> String {
    let e: Rpc3Error = parse_rpc3(bytes, "t.rsp").unwrap_err();
    let s = e.to_string();
    assert!(s.starts_with("t.rsp: "), "names the file: {s}");
    s
}

fn assert_has(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message lacks '{p}': {msg}");
    }
}

#[test]
fn base_file_reads_with_padding_dropped() {
    let f = parse_rpc3(&build(&base(), &base_data(true)), "t.rsp").unwrap();
    assert_eq!(f.len(), 12);
    let Rpc3Data::Short(d) = &f.data else {
        panic!()
    };
    assert_eq!(d[0], (0..12).collect::<Vec<i16>>());
    assert_eq!(d[1], (100..112).collect::<Vec<i16>>());
    assert_eq!(f.values(0)[3], 1.5);
    assert_eq!(f.values(1)[1], 202.0);
    assert_eq!(f.sample_rate(), 100.0);
    assert_eq!(
        f.extra,
        vec![("VENDOR_KEY".to_string(), "kept".to_string())]
    );
    let s = f.to_signals().unwrap();
    assert_eq!(s.names(), ["left", "right"]);
    assert_eq!(s.units(), ["mm", "N"]);
}

#[test]
fn last_group_cut_after_its_last_frame_is_accepted() {
    let f = parse_rpc3(&build(&base(), &base_data(false)), "t.rsp").unwrap();
    let g = parse_rpc3(&build(&base(), &base_data(true)), "t.rsp").unwrap();
    assert_eq!(f.data, g.data);
}

#[test]
fn samples_key_gives_the_valid_length() {
    let mut r = base();
    r.push(("SAMPLES", "10".into()));
    r[2].1 = "18".into();
    let f = parse_rpc3(&build(&r, &base_data(true)), "t.rsp").unwrap();
    assert_eq!(f.len(), 10);
    assert_eq!(f.values(1).last(), Some(&218.0));
}

#[test]
fn missing_data_type_means_short_integer_and_big_endian_is_read() {
    let mut r = without("DATA_TYPE");
    r[0].1 = "BINARY_IEEE_BIG_END".into();
    let le = base_data(true);
    let be: Vec<u8> = le.chunks(2).flat_map(|b| [b[1], b[0]]).collect();
    let f = parse_rpc3(&build(&r, &be), "t.rsp").unwrap();
    let g = parse_rpc3(&build(&base(), &le), "t.rsp").unwrap();
    assert_eq!(f.data, g.data);
}

#[test]
fn floating_point_file_is_read_and_nan_is_refused_with_its_offset() {
    let r = with("DATA_TYPE", "FLOATING_POINT");
    let mut d = Vec::new();
    for c in 0..2 {
        for i in 0..16 {
            d.extend((i as f32 * 0.25 + c as f32).to_le_bytes());
        }
    }
    let f = parse_rpc3(&build(&r, &d), "t.rsp").unwrap();
    assert_eq!(f.values(0)[5], 1.25, "SCALE is not applied to floats");
    assert_eq!(f.values(1)[11], 3.75);
    // Channel 2, sample 2: group 0, after channel 1's 8 floats.
    let at = 2560 + 8 * 4 + 2 * 4;
    d[at - 2560..at - 2560 + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let m = err(&build(&r, &d));
    assert_has(
        &m,
        &[
            "channel 2 ('right') sample 2",
            &format!("byte offset {at}"),
            "NaN",
        ],
    );
}

#[test]
fn empty_or_tiny_file_is_truncated() {
    let m = err(&[]);
    assert_has(
        &m,
        &[
            "truncated",
            "first three header records",
            "384 bytes needed",
            "has 0",
        ],
    );
    let m = err(&build(&base(), &[])[..300]);
    assert_has(&m, &["truncated", "has 300"]);
}

#[test]
fn first_record_must_be_format() {
    let mut r = base();
    r[0] = ("FROMAT", "BINARY".into());
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &[
            "record 0 at byte offset 0 must be FORMAT",
            "'FROMAT' = 'BINARY'",
        ],
    );
}

#[test]
fn second_and_third_records_are_fixed() {
    let mut r = base();
    r.swap(1, 2);
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &["byte offset 128 must be NUM_HEADER_BLOCKS", "'NUM_PARAMS'"],
    );
}

#[test]
fn unsupported_format() {
    let m = err(&build(&with("FORMAT", "ASCII"), &base_data(true)));
    assert_has(
        &m,
        &["FORMAT = 'ASCII'", "byte offset 0", "unsupported FORMAT"],
    );
}

#[test]
fn non_numeric_header_blocks() {
    let m = err(&build(&with("NUM_HEADER_BLOCKS", "four"), &base_data(true)));
    assert_has(
        &m,
        &[
            "NUM_HEADER_BLOCKS = 'four'",
            "byte offset 128",
            "not an integer",
        ],
    );
}

#[test]
fn zero_header_blocks() {
    let mut b = build(&base(), &base_data(true));
    b[128 + 32] = b'0';
    let m = err(&b);
    assert_has(
        &m,
        &["NUM_HEADER_BLOCKS = '0'", "byte offset 128", "at least 1"],
    );
}

#[test]
fn header_blocks_beyond_the_file_end() {
    let mut b = build(&base(), &base_data(true));
    b[128 + 32..128 + 34].copy_from_slice(b"40");
    let m = err(&b);
    assert_has(
        &m,
        &[
            "truncated",
            "NUM_HEADER_BLOCKS = 40",
            "byte offset 128",
            "20480 bytes needed",
            "has 2624",
        ],
    );
}

#[test]
fn num_params_beyond_header_blocks() {
    // 17 records need 5 blocks of 4: NUM_HEADER_BLOCKS = 4 cannot hold them.
    let mut b = build(&base(), &base_data(true));
    b[128 + 32] = b'4';
    let m = err(&b);
    assert_has(
        &m,
        &[
            "NUM_PARAMS = '17'",
            "byte offset 256",
            "between 3 and 16",
            "NUM_HEADER_BLOCKS = 4",
        ],
    );
}

#[test]
fn num_params_below_three() {
    let m = err(&build(&with("NUM_PARAMS", "2"), &base_data(true)));
    assert_has(
        &m,
        &["NUM_PARAMS = '2'", "byte offset 256", "between 3 and 20"],
    );
}

#[test]
fn num_params_short_of_the_records_loses_required_keys() {
    // NUM_PARAMS = 6 leaves CHANNELS (record 6) outside the header.
    let m = err(&build(&with("NUM_PARAMS", "6"), &base_data(true)));
    assert_has(&m, &["required key CHANNELS is missing", "6 records"]);
}

#[test]
fn every_required_key_when_missing() {
    for key in [
        "CHANNELS",
        "DELTA_T",
        "PTS_PER_FRAME",
        "PTS_PER_GROUP",
        "FRAMES",
        "SCALE.CHAN_2",
    ] {
        let m = err(&build(&without(key), &base_data(true)));
        assert_has(
            &m,
            &[
                &format!("required key {key} is missing"),
                "16 records",
                "0..2560",
            ],
        );
    }
}

#[test]
fn zero_channels() {
    let m = err(&build(&with("CHANNELS", "0"), &base_data(true)));
    assert_has(
        &m,
        &["CHANNELS = '0'", "byte offset 768", "at least one channel"],
    );
}

#[test]
fn non_numeric_and_negative_channels() {
    let m = err(&build(&with("CHANNELS", "two"), &base_data(true)));
    assert_has(
        &m,
        &["CHANNELS = 'two'", "byte offset 768", "not an integer"],
    );
    let m = err(&build(&with("CHANNELS", "-2"), &base_data(true)));
    assert_has(&m, &["CHANNELS = '-2'", "at least one channel"]);
}

#[test]
fn absurd_channel_count_is_refused_without_allocating() {
    let m = err(&build(&with("CHANNELS", "4000000000"), &base_data(true)));
    assert_has(&m, &["CHANNELS = '4000000000'", "more than 65536 channels"]);
}

#[test]
fn unknown_data_type() {
    let m = err(&build(
        &with("DATA_TYPE", "DOUBLE_PRECISION"),
        &base_data(true),
    ));
    assert_has(
        &m,
        &[
            "DATA_TYPE = 'DOUBLE_PRECISION'",
            "byte offset 512",
            "unknown DATA_TYPE",
        ],
    );
}

#[test]
fn other_file_types_are_refused() {
    let m = err(&build(&with("FILE_TYPE", "MATRIX"), &base_data(true)));
    assert_has(
        &m,
        &[
            "FILE_TYPE = 'MATRIX'",
            "byte offset 384",
            "only TIME_HISTORY",
        ],
    );
}

#[test]
fn bad_delta_t() {
    for (v, why) in [
        ("fast", "not a finite number"),
        ("0.0", "must be positive"),
        ("-1E-3", "must be positive"),
        ("NaN", "not a finite number"),
        ("inf", "not a finite number"),
    ] {
        let m = err(&build(&with("DELTA_T", v), &base_data(true)));
        assert_has(&m, &[&format!("DELTA_T = '{v}'"), "byte offset 640", why]);
    }
}

#[test]
fn group_not_a_whole_number_of_frames() {
    let m = err(&build(&with("PTS_PER_GROUP", "6"), &base_data(true)));
    assert_has(
        &m,
        &[
            "PTS_PER_GROUP = '6'",
            "byte offset 1024",
            "whole number of frames of PTS_PER_FRAME = 4",
        ],
    );
    let m = err(&build(&with("PTS_PER_GROUP", "2"), &base_data(true)));
    assert_has(&m, &["PTS_PER_GROUP = '2'"]);
}

#[test]
fn zero_frame_size() {
    let m = err(&build(&with("PTS_PER_FRAME", "0"), &base_data(true)));
    assert_has(
        &m,
        &["PTS_PER_FRAME = '0'", "byte offset 896", "between 1 and"],
    );
}

#[test]
fn non_numeric_frames() {
    let m = err(&build(&with("FRAMES", "3.5"), &base_data(true)));
    assert_has(
        &m,
        &["FRAMES = '3.5'", "byte offset 1152", "not an integer"],
    );
}

#[test]
fn huge_frames_overflow_is_an_error_not_an_allocation() {
    let m = err(&build(
        &with("FRAMES", "9223372036854775807"),
        &base_data(true),
    ));
    assert_has(&m, &["FRAMES = '9223372036854775807'", "overflows 64 bits"]);
    let m = err(&build(&with("FRAMES", "1000000000000"), &base_data(true)));
    assert_has(
        &m,
        &[
            "truncated",
            "implies 16000000000000 bytes of data from byte offset 2560",
        ],
    );
}

#[test]
fn zero_or_non_numeric_scale() {
    let m = err(&build(&with("SCALE.CHAN_2", "0"), &base_data(true)));
    assert_has(
        &m,
        &["SCALE.CHAN_2 = '0'", "byte offset 1920", "scale of zero"],
    );
    let m = err(&build(&with("SCALE.CHAN_1", "1,5"), &base_data(true)));
    assert_has(
        &m,
        &[
            "SCALE.CHAN_1 = '1,5'",
            "byte offset 1536",
            "not a finite number",
        ],
    );
}

#[test]
fn a_scale_whose_counts_overflow_is_refused() {
    // Finite, but 32768 counts times it is infinite: the values would read as inf.
    let m = err(&build(&with("SCALE.CHAN_1", "1e308"), &base_data(true)));
    assert_has(
        &m,
        &[
            "SCALE.CHAN_1 = '1e308'",
            "byte offset 1536",
            "overflow to infinity",
        ],
    );
    // The largest scale that still holds 32768 counts reads.
    let ok = &with("SCALE.CHAN_1", "1e303");
    assert!(parse_rpc3(&build(ok, &base_data(true)), "t.rsp").is_ok());
}

#[test]
fn non_numeric_limit() {
    let mut r = base();
    r.push(("UPPER_LIMIT.CHAN_1", "high".into()));
    r[2].1 = "18".into();
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &[
            "UPPER_LIMIT.CHAN_1 = 'high'",
            "byte offset 2176",
            "not a finite number",
        ],
    );
}

#[test]
fn int_full_scale_out_of_range() {
    let mut r = base();
    r.push(("INT_FULL_SCALE", "40000".into()));
    r[2].1 = "18".into();
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &[
            "INT_FULL_SCALE = '40000'",
            "byte offset 2176",
            "between 1 and 32767",
        ],
    );
}

#[test]
fn samples_beyond_the_frames() {
    let mut r = base();
    r.push(("SAMPLES", "13".into()));
    r[2].1 = "18".into();
    let m = err(&build(&r, &base_data(true)));
    assert_has(&m, &["SAMPLES = '13'", "byte offset 2176", "3 x 4 = 12"]);
}

#[test]
fn duplicate_key() {
    let mut r = base();
    r[16] = ("UNITS.CHAN_1", "m".into());
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &[
            "key UNITS.CHAN_1 appears twice",
            "byte offsets 1408 ('mm') and 2048 ('m')",
        ],
    );
}

#[test]
fn empty_key_within_num_params() {
    let mut r = base();
    r[16] = ("", "orphan".into());
    let m = err(&build(&r, &base_data(true)));
    assert_has(
        &m,
        &["record 16 at byte offset 2048", "key is empty", "'orphan'"],
    );
}

#[test]
fn non_ascii_key() {
    let mut b = build(&base(), &base_data(true));
    b[2048 + 3] = 0xE9;
    let m = err(&b);
    assert_has(
        &m,
        &[
            "record 16 at byte offset 2048",
            "byte 0xE9 at byte offset 2051",
        ],
    );
}

#[test]
fn data_truncated() {
    let b = build(&base(), &base_data(true));
    let m = err(&b[..b.len() - 1]);
    assert_has(
        &m,
        &[
            "file is truncated",
            "CHANNELS = 2, FRAMES = 3, PTS_PER_FRAME = 4, PTS_PER_GROUP = 8",
            "implies 64 bytes of data from byte offset 2560",
            "has 63 bytes there",
        ],
    );
}

#[test]
fn header_disagrees_with_file_size() {
    let mut b = build(&base(), &base_data(true));
    b.extend([0u8; 10]);
    let m = err(&b);
    assert_has(
        &m,
        &[
            "implies 64 bytes",
            "or 48 if the last group stops after its last frame",
            "has 74 bytes there (file size 2634)",
        ],
    );
    // Wrong data type: the file's shorts read as floats need twice the bytes.
    let m = err(&build(
        &with("DATA_TYPE", "FLOATING_POINT"),
        &base_data(true),
    ));
    assert_has(
        &m,
        &[
            "truncated",
            "DATA_TYPE = FLOATING_POINT",
            "implies 128 bytes",
        ],
    );
}

#[test]
fn read_error_names_the_path() {
    let e = read_rpc3(Path::new("/nonexistent/x.rsp")).unwrap_err();
    assert!(matches!(e, Rpc3Error::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/x.rsp"), "{e}");
}

#[test]
fn duplicate_channel_names_fail_to_signals_naming_them() {
    let f = parse_rpc3(
        &build(&with("DESC.CHAN_2", "left"), &base_data(true)),
        "t.rsp",
    )
    .unwrap();
    let e = f.to_signals().unwrap_err().to_string();
    assert_has(&e, &["t.rsp", "'left' appears more than once"]);
}

#[test]
fn missing_desc_and_units_get_defaults() {
    let mut r = base();
    r.retain(|(k, _)| *k != "DESC.CHAN_2" && *k != "UNITS.CHAN_2");
    r[2].1 = r.len().to_string();
    let f = parse_rpc3(&build(&r, &base_data(true)), "t.rsp").unwrap();
    assert_eq!(f.channels[1].name, "CHAN_2");
    assert_eq!(f.channels[1].units, "");
    assert_eq!(f.values(1)[0], 200.0);
}

#[test]
fn blank_padded_values_and_keys_are_trimmed() {
    let mut b = build(&base(), &base_data(true));
    // UNITS.CHAN_1 = "  mm  " and key padded with blanks instead of NULs.
    let at = 11 * 128;
    b[at + 12..at + 32].fill(b' ');
    b[at + 32..at + 38].copy_from_slice(b"  mm  ");
    let f = parse_rpc3(&b, "t.rsp").unwrap();
    assert_eq!(f.channels[0].units, "mm");
}
