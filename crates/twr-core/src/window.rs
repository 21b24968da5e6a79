//! Data windows for spectral estimation.
//!
//! Every window is *periodic* (the "DFT-even" form used for spectral analysis): the
//! coefficients of length `n` are the first `n` points of the symmetric window of
//! length `n + 1`, exactly as `scipy.signal.get_window(name, n, fftbins=True)`.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use thiserror::Error;

/// A data window applied to each Welch segment.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Window {
    /// All ones (scipy `boxcar`).
    Rectangular,
    /// Periodic Hann, `0.5 - 0.5 cos(2 pi k / n)`: the default.
    #[default]
    Hann,
    /// Periodic Hamming, `0.54 - 0.46 cos(2 pi k / n)`.
    Hamming,
    /// Periodic flat-top (scipy `flattop`, 5-term cosine sum), for amplitude accuracy.
    FlatTop,
    /// Periodic Tukey (tapered cosine): `alpha` is the tapered fraction of the window,
    /// in `[0, 1]`; 0 is rectangular, 1 is Hann (scipy `tukey`, default alpha 0.5).
    Tukey {
        /// Fraction of the window inside the cosine tapers, in `[0, 1]`.
        alpha: f64,
    },
}

/// The names [`Window::from_str`] accepts, for error messages and help texts.
pub const WINDOW_NAMES: &str =
    "hann, hamming, flattop, rect (or rectangular, boxcar), tukey (or tukey:ALPHA, ALPHA in [0, 1])";

/// A window name that could not be parsed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("unknown window '{given}' (allowed: {allowed})")]
pub struct WindowParseError {
    /// The text that was given.
    pub given: String,
    /// The names that are allowed.
    pub allowed: &'static str,
}

impl Window {
    /// The `n` periodic coefficients of this window (dimensionless).
    ///
    /// `n = 0` gives an empty vector and `n = 1` gives `[1.0]`, as scipy does.
    pub fn coefficients(&self, n: usize) -> Vec<f64> {
        if n <= 1 {
            return vec![1.0; n];
        }
        match *self {
            Window::Rectangular => vec![1.0; n],
            Window::Hann => cosine_sum(n, &[0.5, 0.5]),
            Window::Hamming => cosine_sum(n, &[0.54, 0.46]),
            Window::FlatTop => cosine_sum(
                n,
                &[
                    0.215_578_95,
                    0.416_631_58,
                    0.277_263_158,
                    0.083_578_947,
                    0.006_947_368,
                ],
            ),
            Window::Tukey { alpha } => tukey(n, alpha),
        }
    }

    /// Sum of the squared coefficients, `sum w[k]^2` (the density normalisation).
    pub fn power_sum(&self, n: usize) -> f64 {
        self.coefficients(n).iter().map(|w| w * w).sum()
    }

    /// The canonical name, as [`Window::from_str`] reads it back.
    pub fn name(&self) -> String {
        match self {
            Window::Rectangular => "rect".into(),
            Window::Hann => "hann".into(),
            Window::Hamming => "hamming".into(),
            Window::FlatTop => "flattop".into(),
            Window::Tukey { alpha } => format!("tukey:{alpha}"),
        }
    }
}

impl fmt::Display for Window {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl FromStr for Window {
    type Err = WindowParseError;

    /// Parses `hann`, `hamming`, `flattop`, `rect`/`rectangular`/`boxcar`, `tukey`
    /// (alpha 0.5) or `tukey:ALPHA`; case-insensitive, surrounding blanks ignored.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || WindowParseError {
            given: s.to_string(),
            allowed: WINDOW_NAMES,
        };
        let t = s.trim().to_ascii_lowercase();
        Ok(match t.as_str() {
            "hann" | "hanning" => Window::Hann,
            "hamming" => Window::Hamming,
            "flattop" | "flat-top" => Window::FlatTop,
            "rect" | "rectangular" | "boxcar" => Window::Rectangular,
            "tukey" => Window::Tukey { alpha: 0.5 },
            _ => {
                let alpha = t
                    .strip_prefix("tukey:")
                    .and_then(|a| a.trim().parse::<f64>().ok())
                    .filter(|a| (0.0..=1.0).contains(a))
                    .ok_or_else(err)?;
                Window::Tukey { alpha }
            }
        })
    }
}

/// Periodic generalised cosine window `sum_j (-1)^j a_j cos(2 pi j k / n)`.
fn cosine_sum(n: usize, a: &[f64]) -> Vec<f64> {
    (0..n)
        .map(|k| {
            a.iter()
                .enumerate()
                .map(|(j, aj)| {
                    let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                    sign * aj * (2.0 * PI * (j * k) as f64 / n as f64).cos()
                })
                .sum()
        })
        .collect()
}

/// Periodic Tukey window: scipy's symmetric formula on `n + 1` points, truncated.
fn tukey(n: usize, alpha: f64) -> Vec<f64> {
    if alpha <= 0.0 {
        return vec![1.0; n];
    }
    if alpha >= 1.0 {
        return cosine_sum(n, &[0.5, 0.5]);
    }
    let m = n + 1; // symmetric length
    let mm1 = (m - 1) as f64;
    let width = (alpha * mm1 / 2.0).floor() as usize;
    (0..n)
        .map(|k| {
            let kf = k as f64;
            if k <= width {
                0.5 * (1.0 + (PI * (-1.0 + 2.0 * kf / alpha / mm1)).cos())
            } else if k < m - width - 1 {
                1.0
            } else {
                0.5 * (1.0 + (PI * (-2.0 / alpha + 1.0 + 2.0 * kf / alpha / mm1)).cos())
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hann_of_four_is_periodic() {
        let w = Window::Hann.coefficients(4);
        let want = [0.0, 0.5, 1.0, 0.5];
        for (a, b) in w.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{w:?}");
        }
    }

    #[test]
    fn hamming_and_flattop_known_values() {
        let w = Window::Hamming.coefficients(4);
        assert!((w[0] - 0.08).abs() < 1e-15 && (w[2] - 1.0).abs() < 1e-15);
        // Flat-top peaks at the centre with the sum of its coefficients (~1.000000003).
        let f = Window::FlatTop.coefficients(8);
        assert!((f[4] - 1.000_000_003).abs() < 1e-9, "{f:?}");
        assert!((f[0] - (-0.000_421_051)).abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn tukey_limits_are_rect_and_hann() {
        assert_eq!(Window::Tukey { alpha: 0.0 }.coefficients(16), vec![1.0; 16]);
        let a = Window::Tukey { alpha: 1.0 }.coefficients(16);
        let b = Window::Hann.coefficients(16);
        assert_eq!(a, b);
        let t = Window::Tukey { alpha: 0.5 }.coefficients(16);
        assert_eq!(t[0], 0.0);
        assert!(t[6..12].iter().all(|&v| v == 1.0), "{t:?}");
    }

    #[test]
    fn short_windows() {
        assert!(Window::Hann.coefficients(0).is_empty());
        assert_eq!(Window::Hann.coefficients(1), vec![1.0]);
    }

    #[test]
    fn parses_names_and_lists_allowed_ones() {
        assert_eq!("HANN".parse::<Window>().unwrap(), Window::Hann);
        assert_eq!("boxcar".parse::<Window>().unwrap(), Window::Rectangular);
        assert_eq!("rect".parse::<Window>().unwrap(), Window::Rectangular);
        assert_eq!(
            "tukey".parse::<Window>().unwrap(),
            Window::Tukey { alpha: 0.5 }
        );
        assert_eq!(
            "tukey:0.25".parse::<Window>().unwrap(),
            Window::Tukey { alpha: 0.25 }
        );
        let e = "kaiser".parse::<Window>().unwrap_err().to_string();
        assert!(
            e.contains("'kaiser'") && e.contains("hann") && e.contains("flattop"),
            "{e}"
        );
        assert!("tukey:2".parse::<Window>().is_err());
        for w in [
            Window::Hann,
            Window::Hamming,
            Window::FlatTop,
            Window::Rectangular,
            Window::Tukey { alpha: 0.3 },
        ] {
            assert_eq!(w.name().parse::<Window>().unwrap(), w);
        }
    }
}
