//! The files the tests give twr: configurations, time histories and their seeded
//! random sources.

use std::path::Path;
use twr_core::Signals;

/// A run configuration as TOML sections, starting from the tests' usual small run (the
/// modal strategy, seed 3, the built-in sine, 12 SI averages, 2 updates on the default
/// rig) and changed key by key, so that a test says only how its run differs.
#[derive(Clone, Debug)]
pub struct Config {
    /// (section, its `key = value` lines); section "" is the top level, first.
    sections: Vec<(String, Vec<String>)>,
}

impl Config {
    /// The usual small run.
    pub fn base() -> Self {
        let section = |name: &str, lines: &[&str]| {
            (
                name.to_string(),
                lines.iter().map(|l| l.to_string()).collect(),
            )
        };
        Self {
            sections: vec![
                section("", &["strategy = \"modal\"", "seed = 3"]),
                section("target", &["builtin = \"sine\""]),
                section("si", &["averages = 12"]),
                section("iteration", &["updates = 2"]),
            ],
        }
    }

    /// `line` (`key = value`) in `section`, in place of a line of the same key or added
    /// (a section not there yet is added at the end).
    pub fn set(mut self, section: &str, line: &str) -> Self {
        let key = key_of(line).to_string();
        let lines = self.lines(section);
        lines.retain(|l| key_of(l) != key);
        lines.push(line.to_string());
        self
    }

    /// [`Config::set`] for each `(section, line)`.
    pub fn with(self, overrides: &[(&str, &str)]) -> Self {
        overrides
            .iter()
            .fold(self, |c, (section, line)| c.set(section, line))
    }

    /// Without the key `key` of `section`.
    pub fn unset(mut self, section: &str, key: &str) -> Self {
        self.lines(section).retain(|l| key_of(l) != key);
        self
    }

    /// The target read from `file` instead of the built-in sine.
    pub fn target_file(self, file: &str) -> Self {
        self.unset("target", "builtin")
            .set("target", &format!("file = \"{file}\""))
    }

    /// The TOML text (a section left without keys is left out).
    pub fn text(&self) -> String {
        let mut text = String::new();
        for (name, lines) in self.sections.iter().filter(|(_, l)| !l.is_empty()) {
            if !name.is_empty() {
                text.push_str(&format!("[{name}]\n"));
            }
            for l in lines {
                text.push_str(l);
                text.push('\n');
            }
        }
        text
    }

    /// Writes the text to `path`.
    pub fn write(&self, path: &Path) {
        std::fs::write(path, self.text()).unwrap();
    }

    fn lines(&mut self, section: &str) -> &mut Vec<String> {
        let i = match self.sections.iter().position(|(n, _)| n == section) {
            Some(i) => i,
            None => {
                self.sections.push((section.to_string(), Vec::new()));
                self.sections.len() - 1
            }
        };
        &mut self.sections[i].1
    }
}

fn key_of(line: &str) -> &str {
    line.split('=').next().unwrap().trim()
}

/// The usual small run's text with `overrides` (section, `key = value` line) applied.
pub fn config(overrides: &[(&str, &str)]) -> String {
    Config::base().with(overrides).text()
}

/// Writes `data` at `fs` Hz to `path` (CSV, RPC III, ... by its extension), channel
/// `k` named `names[k]` in `units[k]`.
pub fn write_record(path: &Path, fs: f64, names: &[&str], units: &[&str], data: Vec<Vec<f64>>) {
    let owned = |v: &[&str]| v.iter().map(|x| x.to_string()).collect();
    let s = Signals::new(fs, owned(names), owned(units), data).unwrap();
    twr_formats::write_signals(path, &s).unwrap();
}

/// Writes a CSV by hand: a time column at `fs` Hz, the header `time,<header>`, and one
/// column per entry of `cols` (all of one length) in Rust's shortest round-trip text.
pub fn write_csv(path: &Path, header: &str, fs: f64, cols: &[Vec<f64>]) {
    let mut t = format!("time,{header}\n");
    for i in 0..cols[0].len() {
        t.push_str(&format!("{}", i as f64 / fs));
        for c in cols {
            t.push_str(&format!(",{:?}", c[i]));
        }
        t.push('\n');
    }
    std::fs::write(path, t).unwrap();
}

/// `a sin(2 pi f t + phase)`, `n` samples at `fs` Hz.
pub fn sine(n: usize, fs: f64, f: f64, a: f64, phase: f64) -> Vec<f64> {
    (0..n)
        .map(|i| a * (2.0 * std::f64::consts::PI * f * i as f64 / fs + phase).sin())
        .collect()
}

/// The weight of sample `i` of `n` under raised-cosine fades of `fade` samples at both
/// ends (0 at the ends, 1 between the fades), as a target starts and stops on a rig.
pub fn fade(i: usize, n: usize, fade: usize) -> f64 {
    let half_cosine = |k: usize| 0.5 - 0.5 * (std::f64::consts::PI * k as f64 / fade as f64).cos();
    if i < fade {
        half_cosine(i)
    } else if i >= n - fade {
        half_cosine(n - 1 - i)
    } else {
        1.0
    }
}

/// Marsaglia's xorshift64 (13, 7, 17): a seeded, reproducible sequence.
pub struct Xorshift(pub u64);

impl Xorshift {
    /// The next state.
    pub fn next_u64(&mut self) -> u64 {
        let x = &mut self.0;
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        *x
    }
}

/// A deterministic broadband sequence in [-0.5, 0.5) (no two seeds alike).
pub fn hash_noise(n: usize, seed: u64) -> Vec<f64> {
    let mut x = Xorshift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    (0..n)
        .map(|_| (x.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
        .collect()
}

/// The moments to kill a command at: `fixed` ones, then `n` spread over `span` seconds
/// by the xorshift sequence of `seed` (reproducible).
pub fn moments(fixed: &[f64], n: usize, span: f64, seed: u64) -> Vec<f64> {
    let mut x = Xorshift(seed);
    let mut v = fixed.to_vec();
    v.extend((0..n).map(|_| span * (x.next_u64() % 1000) as f64 / 1000.0));
    v
}

/// Knuth's 64-bit linear congruential generator (MMIX constants), seeded.
pub struct Lcg(pub u64);

impl Lcg {
    /// The next value, uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}
