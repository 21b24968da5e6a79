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
