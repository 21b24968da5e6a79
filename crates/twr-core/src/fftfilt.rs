//! Zero-phase filtering of a whole record by a real gain in the frequency domain.
//!
//! One home for "multiply the record's spectrum by G(f)": random-drive shaping, band
//! limiting of error metrics, and brick-wall band-passes all go through here.

use num_complex::Complex64;

/// Replaces `x` (sampled at `fs` Hz) by the inverse FFT of `G(f) X(f)` over the whole
/// record, `gain(f)` taking the frequency in Hz of each line `k fs / n`. The result is
/// zero-phase and circular: the record is treated as one period.
pub fn apply_gain(x: &mut [f64], fs: f64, gain: impl Fn(f64) -> f64) {
    let n = x.len();
    if n == 0 {
        return;
    }
    let fwd = crate::fftplan::forward(n);
    let inv = crate::fftplan::inverse(n);
    let mut spectrum: Vec<Complex64> = fwd.make_output_vec();
    fwd.process(x, &mut spectrum)
        .expect("buffer sizes come from the plan");
    let df = fs / n as f64;
    let scale = 1.0 / n as f64;
    for (k, c) in spectrum.iter_mut().enumerate() {
        *c *= gain(k as f64 * df) * scale;
    }
    // The inverse real FFT requires real DC and (for even n) Nyquist bins.
    spectrum[0].im = 0.0;
    if n.is_multiple_of(2) {
        if let Some(last) = spectrum.last_mut() {
            last.im = 0.0;
        }
    }
    inv.process(&mut spectrum, x)
        .expect("buffer sizes come from the plan");
}

/// `x` with every spectral line outside `[f_lo, f_hi]` Hz removed.
pub fn band_pass(x: &[f64], fs: f64, f_lo: f64, f_hi: f64) -> Vec<f64> {
    let mut y = x.to_vec();
    apply_gain(
        &mut y,
        fs,
        |f| if f >= f_lo && f <= f_hi { 1.0 } else { 0.0 },
    );
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn unit_gain_is_identity_and_band_pass_separates_tones() {
        let fs = 100.0;
        let n = 1000;
        let t = |i: usize| i as f64 / fs;
        let low: Vec<f64> = (0..n).map(|i| (2.0 * PI * 3.0 * t(i)).sin()).collect();
        let high: Vec<f64> = (0..n)
            .map(|i| 0.5 * (2.0 * PI * 20.0 * t(i)).cos())
            .collect();
        let sum: Vec<f64> = low.iter().zip(&high).map(|(a, b)| a + b).collect();
        let mut same = sum.clone();
        apply_gain(&mut same, fs, |_| 1.0);
        for (a, b) in same.iter().zip(&sum) {
            assert!((a - b).abs() < 1e-12);
        }
        let only_low = band_pass(&sum, fs, 0.0, 10.0);
        for (a, b) in only_low.iter().zip(&low) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}
