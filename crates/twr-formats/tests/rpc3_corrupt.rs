//! Random corruptions of valid RPC III files: the reader returns Ok or Err, never panics,
//! and whatever it accepts is self-consistent and bounded by the file's size.
//! (A longer search runs as the cargo-fuzz target `fuzz/fuzz_targets/rpc3_read.rs`.)

use proptest::prelude::*;
use twr_core::Signals;
use twr_formats::rpc3::{encode_rpc3, parse_rpc3, DataType, Rpc3File, Rpc3WriteOptions};

/// Valid files to corrupt: short and float data, whole and cut last groups, the nCode file.
fn seeds() -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for (dt, n, len) in [
        (DataType::ShortInteger, 3, 700),
        (DataType::FloatingPoint, 2, 300),
        (DataType::ShortInteger, 1, 0),
    ] {
        let data = (0..n)
            .map(|c| {
                (0..len)
                    .map(|i| ((i * (c + 1)) as f64 * 0.1).sin())
                    .collect()
            })
            .collect();
        let s = Signals::from_channels(256.0, &["a", "b", "c"][..n], data).unwrap();
        let opts = Rpc3WriteOptions {
            data_type: dt,
            pts_per_frame: 128,
            pts_per_group: 256,
            ..Default::default()
        };
        out.push(encode_rpc3(&Rpc3File::from_signals(&s, &opts).unwrap()).unwrap());
    }
    out.push(
        std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/ncode_5ch.rsp"
        ))
        .unwrap(),
    );
    out
}

#[derive(Debug, Clone)]
enum Corruption {
    Flip {
        at: usize,
        bit: u8,
    },
    Truncate {
        to: usize,
    },
    Overwrite {
        at: usize,
        bytes: Vec<u8>,
    },
    /// Replace a header value with a number-like string (sizes, counts, signs, exponents).
    Value {
        record: usize,
        text: String,
    },
    Append {
        bytes: Vec<u8>,
    },
}

fn corruption() -> impl Strategy<Value = Corruption> {
    prop_oneof![
        (any::<usize>(), 0u8..8).prop_map(|(at, bit)| Corruption::Flip { at, bit }),
        any::<usize>().prop_map(|to| Corruption::Truncate { to }),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..40))
            .prop_map(|(at, bytes)| Corruption::Overwrite { at, bytes }),
        (
            0usize..40,
            prop_oneof![
                "-?[0-9]{1,20}",
                "[0-9]\\.[0-9]{0,6}E[+-][0-9]{2,3}",
                "(SHORT_INTEGER|FLOATING_POINT|BINARY_IEEE_BIG_END|TIME_HISTORY|inf|NaN|)",
            ]
        )
            .prop_map(|(record, text)| Corruption::Value { record, text }),
        prop::collection::vec(any::<u8>(), 1..600).prop_map(|bytes| Corruption::Append { bytes }),
    ]
}

fn apply(mut b: Vec<u8>, c: &Corruption) -> Vec<u8> {
    if b.is_empty() {
        return b;
    }
    match c {
        Corruption::Flip { at, bit } => {
            let i = at % b.len();
            b[i] ^= 1 << bit;
        }
        Corruption::Truncate { to } => b.truncate(to % b.len()),
        Corruption::Overwrite { at, bytes } => {
            let i = at % b.len();
            for (k, &x) in bytes.iter().enumerate() {
                if let Some(v) = b.get_mut(i + k) {
                    *v = x;
                }
            }
        }
        Corruption::Value { record, text } => {
            let at = record * 128 + 32;
            if at + 96 <= b.len() {
                b[at..at + 96].fill(0);
                b[at..at + text.len().min(95)]
                    .copy_from_slice(&text.as_bytes()[..text.len().min(95)]);
            }
        }
        Corruption::Append { bytes } => b.extend_from_slice(bytes),
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(0x7772_c0de), ..ProptestConfig::default() })]

    #[test]
    fn corrupted_files_never_panic(seed in 0usize..4, cs in prop::collection::vec(corruption(), 1..4)) {
        static SEEDS: std::sync::OnceLock<Vec<Vec<u8>>> = std::sync::OnceLock::new();
        let mut b = SEEDS.get_or_init(seeds)[seed].clone();
        for c in &cs {
            b = apply(b, c);
        }
        match parse_rpc3(&b, "corrupt.rsp") {
            Ok(f) => {
                prop_assert!(f.n_channels() >= 1);
                prop_assert_eq!(f.data.n_channels(), f.n_channels());
                for c in 0..f.n_channels() {
                    prop_assert_eq!(f.data.channel_len(c), Some(f.len()));
                }
                let bytes_per = match f.data_type() { DataType::ShortInteger => 2, DataType::FloatingPoint => 4 };
                prop_assert!(f.len() * f.n_channels() * bytes_per <= b.len(), "allocation bounded by the file");
                prop_assert!(f.delta_t.is_finite() && f.delta_t > 0.0);
                // What was accepted can be converted and written again without panicking.
                let _ = f.to_signals();
                let _ = encode_rpc3(&f);
            }
            Err(e) => {
                let m = e.to_string();
                prop_assert!(m.starts_with("corrupt.rsp: "), "{}", m);
            }
        }
    }
}
