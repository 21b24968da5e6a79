//! Helpers shared by the golden tests and the benchmarks: the checksum of a response
//! and the drives they play. Each test target uses a part of them.
#![allow(dead_code)]

use std::f64::consts::PI;
use twr_core::Signals;

/// FNV-1a over a stream of 64-bit words.
pub fn fnv(words: impl IntoIterator<Item = u64>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in words {
        for b in v.to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// FNV-1a over the bit patterns of every sample of every channel (and the rate and
/// length), so a single flipped ulp anywhere changes the checksum.
pub fn checksum(s: &Signals) -> u64 {
    let head = [s.fs().to_bits(), s.len() as u64];
    fnv(head
        .into_iter()
        .chain(s.data().iter().flatten().map(|v| v.to_bits())))
}

/// FNV-1a over the bytes of a text (a JSON report, an error message), eight at a time.
pub fn text_checksum(t: &str) -> u64 {
    fnv(t.as_bytes().chunks(8).map(|c| {
        let mut w = [0u8; 8];
        w[..c.len()].copy_from_slice(c);
        u64::from_le_bytes(w)
    }))
}

/// A road-like drive of the 2-DOF table, `seconds` long at `fs`: two sines and a swept
/// component, a2 a scaled and shifted a1 so both modal loops work.
pub fn road_like(fs: f64, seconds: f64) -> Signals {
    let n = (seconds * fs) as usize;
    let a1: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            1e-3 * (2.0 * PI * 5.0 * t).sin()
                + 3e-4 * (2.0 * PI * 23.7 * t).sin()
                + 1e-4 * (2.0 * PI * (10.0 + 4.0 * t) * t).sin()
        })
        .collect();
    let a2: Vec<f64> = a1
        .iter()
        .enumerate()
        .map(|(i, v)| 0.9 * v + 2e-5 * (2.0 * PI * 61.0 * i as f64 / fs).cos())
        .collect();
    Signals::from_channels(fs, &["a1", "a2"], vec![a1, a2]).unwrap()
}

/// The 2-DOF benchmark's drive: 60 s at 1024 Hz, two sines (a2 = 0.9 a1).
pub fn bench_drive() -> Signals {
    let fs = 1024.0;
    let n = 60 * 1024;
    let a1: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            1e-3 * (2.0 * PI * 5.0 * t).sin() + 3e-4 * (2.0 * PI * 23.7 * t).sin()
        })
        .collect();
    let a2: Vec<f64> = a1.iter().map(|v| 0.9 * v).collect();
    Signals::from_channels(fs, &["a1", "a2"], vec![a1, a2]).unwrap()
}

/// Asserts `got` (case, checksum) against the golden table `want`, case by case,
/// after printing `got` in the form of a golden table (so it can be regenerated from
/// the test's output).
pub fn assert_golden<S: AsRef<str>>(got: &[(S, u64)], want: &[(&str, u64)]) {
    for (name, c) in got {
        println!("    (\"{}\", 0x{c:016x}),", name.as_ref());
    }
    assert_eq!(got.len(), want.len(), "one golden checksum per case");
    for ((name, c), (gname, g)) in got.iter().zip(want) {
        assert_eq!(name.as_ref(), *gname);
        assert_eq!(
            c,
            g,
            "{}: checksum 0x{c:016x}, the golden table has 0x{g:016x}",
            name.as_ref()
        );
    }
}

/// A road-like drive on all six actuators of the CUBE (m), `seconds` long at `fs`: a
/// few mm at 5 Hz and a smaller 23.7 Hz component, each pair moving a little apart (a
/// rotation) as well as together. At 1024 Hz for 60 s it is the 6-DOF benchmark's drive.
pub fn cube6_road_like(fs: f64, seconds: f64) -> Signals {
    let n = (seconds * fs) as usize;
    let names = ["x1", "x2", "y1", "y2", "z1", "z2"];
    let data: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            let (amp, rot) = (
                1e-3 / (1.0 + (k / 2) as f64),
                if k % 2 == 0 { 1.0 } else { 0.9 },
            );
            (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    rot * (amp * (2.0 * PI * 5.0 * t).sin() + 3e-4 * (2.0 * PI * 23.7 * t).sin())
                })
                .collect()
        })
        .collect();
    Signals::from_channels(fs, &names, data).unwrap()
}
