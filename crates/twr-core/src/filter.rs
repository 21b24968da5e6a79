//! Digital IIR filters: Butterworth low-pass and high-pass designs as cascaded
//! second-order sections (SOS), causal filtering (`sosfilt`, and a streaming
//! [`SosFilter`] that keeps its state between samples) and zero-phase forward-backward
//! filtering (`filtfilt`, the algorithm of scipy's `sosfiltfilt`).
//!
//! Designs use the bilinear transform with frequency pre-warping, so the digital
//! magnitude response is exactly the Butterworth one on the warped axis:
//! `|H(f)|^2 = 1 / (1 + (tan(pi f / fs) / tan(pi fc / fs))^(2n))` for a low-pass of
//! order `n` and cut-off `fc` (Hz), sample rate `fs` (Hz).

use num_complex::Complex64;
use std::f64::consts::PI;
use thiserror::Error;

/// Why a filter could not be designed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FilterError {
    /// Order 0, or an order too large to be useful.
    #[error("filter order must be between 1 and 40, got {0}")]
    Order(usize),
    /// The cut-off frequency is not strictly between 0 and the Nyquist frequency.
    #[error("cut-off frequency {fc} Hz must lie strictly between 0 and fs/2 = {nyquist} Hz")]
    Cutoff { fc: f64, nyquist: f64 },
    /// The sample rate is not finite and positive.
    #[error("sample rate must be finite and positive, got {0} Hz")]
    SampleRate(f64),
}

/// One second-order section `H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`.
///
/// A first-order section has `b2 = a2 = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sos {
    /// Numerator coefficients `[b0, b1, b2]`.
    pub b: [f64; 3],
    /// Denominator coefficients `[a1, a2]` (the leading `a0` is 1).
    pub a: [f64; 2],
}

impl Sos {
    /// Complex response of this section at `f` Hz for sample rate `fs` Hz.
    pub fn response(&self, f: f64, fs: f64) -> Complex64 {
        let zi = Complex64::from_polar(1.0, -2.0 * PI * f / fs); // z^-1
        let num = self.b[0] + self.b[1] * zi + self.b[2] * zi * zi;
        let den = 1.0 + self.a[0] * zi + self.a[1] * zi * zi;
        num / den
    }

    /// Steady-state state of one section (transposed direct form II) for a constant unit
    /// input, and the section's DC gain.
    fn unit_step_state(&self) -> ([f64; 2], f64) {
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let g = (b0 + b1 + b2) / (1.0 + a1 + a2);
        let z1 = b2 - a2 * g;
        let z0 = b1 - a1 * g + z1;
        ([z0, z1], g)
    }
}

/// Complex frequency response of a cascade at `f` Hz for sample rate `fs` Hz.
pub fn sos_response(sos: &[Sos], f: f64, fs: f64) -> Complex64 {
    sos.iter()
        .fold(Complex64::new(1.0, 0.0), |h, s| h * s.response(f, fs))
}

fn check_design(order: usize, fc: f64, fs: f64) -> Result<(), FilterError> {
    if !(fs.is_finite() && fs > 0.0) {
        return Err(FilterError::SampleRate(fs));
    }
    if order == 0 || order > 40 {
        return Err(FilterError::Order(order));
    }
    if !(fc.is_finite() && fc > 0.0 && fc < fs / 2.0) {
        return Err(FilterError::Cutoff {
            fc,
            nyquist: fs / 2.0,
        });
    }
    Ok(())
}

/// Digital poles of the Butterworth design (upper half plane and, for odd orders, the
/// real pole last), after pre-warping and the bilinear transform.
fn butter_digital_poles(order: usize, fc: f64, fs: f64) -> Vec<Complex64> {
    let wc = 2.0 * fs * (PI * fc / fs).tan(); // pre-warped analog cut-off, rad/s
    let k2 = 2.0 * fs;
    let mut poles = Vec::with_capacity(order.div_ceil(2));
    for k in 0..order / 2 {
        // analog pole in the upper-left quadrant
        let theta = PI * (2 * k + order + 1) as f64 / (2 * order) as f64;
        let p = Complex64::from_polar(wc, theta);
        poles.push((k2 + p) / (k2 - p));
    }
    if order % 2 == 1 {
        let p = Complex64::new(-wc, 0.0);
        poles.push((k2 + p) / (k2 - p));
    }
    poles
}

/// Butterworth low-pass of `order` with cut-off `fc` Hz (-3 dB) at sample rate `fs` Hz,
/// as second-order sections, each with unit gain at DC.
pub fn butter_lowpass(order: usize, fc: f64, fs: f64) -> Result<Vec<Sos>, FilterError> {
    butter_sections(order, fc, fs, Pass::Low)
}

/// Butterworth high-pass of `order` with cut-off `fc` Hz (-3 dB) at sample rate `fs` Hz,
/// as second-order sections, each with unit gain at the Nyquist frequency.
pub fn butter_highpass(order: usize, fc: f64, fs: f64) -> Result<Vec<Sos>, FilterError> {
    // The high-pass prototype s -> wc/s maps the Butterworth poles onto themselves
    // (they lie on a circle), so the digital poles are those of the low-pass; the
    // zeros move from z = -1 to z = 1.
    butter_sections(order, fc, fs, Pass::High)
}

/// The side of the cut-off a Butterworth design passes.
#[derive(Debug, Clone, Copy)]
enum Pass {
    Low,
    High,
}

impl Pass {
    /// The point `z = sign` where each section has unit gain (1: DC, -1: Nyquist); the
    /// zeros sit at `z = -sign`, so the numerator's odd powers carry its sign.
    fn sign(self) -> f64 {
        match self {
            Pass::Low => 1.0,
            Pass::High => -1.0,
        }
    }
}

/// The sections of a Butterworth design: the digital poles, zeros at `z = -sign` and
/// unit gain at `z = sign` (see [`Pass::sign`]). Multiplying by the sign is exact, so
/// the coefficients are those of the written-out low- and high-pass formulas bit for
/// bit.
fn butter_sections(order: usize, fc: f64, fs: f64, pass: Pass) -> Result<Vec<Sos>, FilterError> {
    check_design(order, fc, fs)?;
    let sign = pass.sign();
    let poles = butter_digital_poles(order, fc, fs);
    let n = poles.len();
    Ok(poles
        .iter()
        .enumerate()
        .map(|(i, zp)| {
            if order % 2 == 1 && i == n - 1 {
                // g (1 + sign z^-1) / (1 - p z^-1), unit gain at z = sign.
                let g = (1.0 - sign * zp.re) / 2.0;
                Sos {
                    b: [g, sign * g, 0.0],
                    a: [-zp.re, 0.0],
                }
            } else {
                // g (1 + sign z^-1)^2 / ((1 - p z^-1)(1 - conj(p) z^-1)).
                let a1 = -2.0 * zp.re;
                let a2 = zp.norm_sqr();
                let g = (1.0 + sign * a1 + a2) / 4.0;
                Sos {
                    b: [g, sign * (2.0 * g), g],
                    a: [a1, a2],
                }
            }
        })
        .collect())
}

/// A cascade of second-order sections with its state, filtering one sample at a time
/// (transposed direct form II). No allocation after construction.
#[derive(Debug, Clone)]
pub struct SosFilter {
    sos: Vec<Sos>,
    state: Vec<[f64; 2]>,
}

impl SosFilter {
    /// A filter at rest (all states zero).
    pub fn new(sos: Vec<Sos>) -> Self {
        let state = vec![[0.0; 2]; sos.len()];
        Self { sos, state }
    }

    /// The sections.
    pub fn sections(&self) -> &[Sos] {
        &self.sos
    }

    /// Returns the filter to rest.
    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|s| *s = [0.0; 2]);
    }

    /// Sets the state to the steady state for a constant input `x0` (so a signal that
    /// starts at `x0` produces no start-up transient).
    pub fn set_steady(&mut self, x0: f64) {
        let mut scale = x0;
        for (s, st) in self.sos.iter().zip(self.state.iter_mut()) {
            let (z, g) = s.unit_step_state();
            *st = [z[0] * scale, z[1] * scale];
            scale *= g;
        }
    }

    /// Filters one sample.
    #[inline]
    pub fn process(&mut self, x: f64) -> f64 {
        let mut v = x;
        for (s, st) in self.sos.iter().zip(self.state.iter_mut()) {
            let y = s.b[0] * v + st[0];
            st[0] = s.b[1] * v - s.a[0] * y + st[1];
            st[1] = s.b[2] * v - s.a[1] * y;
            v = y;
        }
        v
    }
}

/// Causal filtering of `x` through the cascade, starting at rest (scipy `sosfilt`).
pub fn sosfilt(sos: &[Sos], x: &[f64]) -> Vec<f64> {
    let mut f = SosFilter::new(sos.to_vec());
    x.iter().map(|&v| f.process(v)).collect()
}

/// Zero-phase filtering: forward then backward through the cascade, with odd-symmetric
/// padding at both ends and steady-state initial conditions (scipy `sosfiltfilt` with its
/// default `padtype='odd'`). The magnitude response is that of the cascade squared and
/// the phase is zero. For records shorter than scipy's default pad length the pad is
/// shortened to `len - 1` samples (scipy refuses such records).
pub fn filtfilt(sos: &[Sos], x: &[f64]) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let zeros_b2 = sos.iter().filter(|s| s.b[2] == 0.0).count();
    let zeros_a2 = sos.iter().filter(|s| s.a[1] == 0.0).count();
    let ntaps = 2 * sos.len() + 1 - zeros_b2.min(zeros_a2);
    let pad = (3 * ntaps).min(n - 1);
    // odd extension: 2 x[0] - x[pad..0], x, 2 x[n-1] - x[n-2 .. n-1-pad]
    let mut ext = Vec::with_capacity(n + 2 * pad);
    for i in (1..=pad).rev() {
        ext.push(2.0 * x[0] - x[i]);
    }
    ext.extend_from_slice(x);
    for i in 1..=pad {
        ext.push(2.0 * x[n - 1] - x[n - 1 - i]);
    }
    let mut f = SosFilter::new(sos.to_vec());
    f.set_steady(ext[0]);
    for v in ext.iter_mut() {
        *v = f.process(*v);
    }
    f.set_steady(*ext.last().unwrap());
    for v in ext.iter_mut().rev() {
        *v = f.process(*v);
    }
    ext[pad..pad + n].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn butter_mag(order: usize, fc: f64, fs: f64, f: f64, high: bool) -> f64 {
        let r = (PI * f / fs).tan() / (PI * fc / fs).tan();
        let r = if high { 1.0 / r } else { r };
        1.0 / (1.0 + r.powi(2 * order as i32)).sqrt()
    }

    #[test]
    fn lowpass_matches_the_analytic_butterworth_magnitude() {
        for order in 1..=8 {
            let sos = butter_lowpass(order, 400.0, 10_000.0).unwrap();
            assert_eq!(sos.len(), order.div_ceil(2));
            for &f in &[0.0, 10.0, 100.0, 399.0, 400.0, 800.0, 2000.0, 4900.0] {
                let h = sos_response(&sos, f, 10_000.0).norm();
                let want = butter_mag(order, 400.0, 10_000.0, f, false);
                assert!(
                    (h - want).abs() < 1e-12 * want.max(1e-3),
                    "order {order} f {f}: {h} vs {want}"
                );
            }
            let h3 = sos_response(&sos, 400.0, 10_000.0).norm();
            assert!((h3 - 0.5f64.sqrt()).abs() < 1e-12);
        }
    }

    #[test]
    fn highpass_matches_the_analytic_butterworth_magnitude() {
        for order in 1..=7 {
            let sos = butter_highpass(order, 20.0, 1000.0).unwrap();
            for &f in &[1.0, 5.0, 19.0, 20.0, 40.0, 200.0, 499.0] {
                let h = sos_response(&sos, f, 1000.0).norm();
                let want = butter_mag(order, 20.0, 1000.0, f, true);
                assert!(
                    (h - want).abs() < 1e-9 * want,
                    "order {order} f {f}: {h} vs {want}"
                );
            }
            assert!(sos_response(&sos, 0.0, 1000.0).norm() < 1e-12);
        }
    }

    #[test]
    fn sosfilt_of_a_sine_has_the_designed_gain_and_phase() {
        let fs = 1000.0;
        let sos = butter_lowpass(4, 50.0, fs).unwrap();
        let f = 30.0;
        let x: Vec<f64> = (0..4000)
            .map(|i| (2.0 * PI * f * i as f64 / fs).sin())
            .collect();
        let y = sosfilt(&sos, &x);
        let h = sos_response(&sos, f, fs);
        for (i, yi) in y.iter().enumerate().skip(3000) {
            let want = h.norm() * (2.0 * PI * f * i as f64 / fs + h.arg()).sin();
            assert!((yi - want).abs() < 1e-9, "sample {i}");
        }
    }

    #[test]
    fn filtfilt_is_zero_phase_with_squared_magnitude() {
        let fs = 1000.0;
        let sos = butter_lowpass(3, 50.0, fs).unwrap();
        let f = 40.0;
        let x: Vec<f64> = (0..6000)
            .map(|i| (2.0 * PI * f * i as f64 / fs).cos())
            .collect();
        let y = filtfilt(&sos, &x);
        let g = sos_response(&sos, f, fs).norm_sqr();
        // away from the ends, y = |H|^2 cos(...) exactly in phase
        for (i, (yi, xi)) in y.iter().zip(&x).enumerate().take(4000).skip(2000) {
            assert!((yi - g * xi).abs() < 1e-9, "sample {i}: {yi} vs {}", g * xi);
        }
    }

    #[test]
    fn matches_scipy_sosfilt_and_sosfiltfilt() {
        // Reference values from scipy 1.17.1:
        //   n = np.arange(64); x = sin(2 pi 7 n/100) + 0.3 cos(2 pi 31 n/100) + 0.01 n
        //   sosfiltfilt / sosfilt with butter(2, 10, fs=100) and butter(3, 20, 'high', fs=100)
        let x: Vec<f64> = (0..64)
            .map(|i| {
                let n = i as f64;
                (2.0 * PI * 7.0 * n / 100.0).sin()
                    + 0.3 * (2.0 * PI * 31.0 * n / 100.0).cos()
                    + 0.01 * n
            })
            .collect();
        let idx = [0usize, 1, 10, 31, 63];
        let cases: [(Vec<Sos>, [f64; 5], [f64; 5]); 2] = [
            (
                butter_lowpass(2, 10.0, 100.0).unwrap(),
                [
                    0.3019959847576188,
                    0.5249169132897973,
                    -0.67612389254442,
                    1.0253993486653585,
                    0.8820891477568147,
                ],
                [
                    0.020236582166721567,
                    0.08554921189776915,
                    -0.09924960453277407,
                    0.2902131414163507,
                    1.5227356272938841,
                ],
            ),
            (
                butter_highpass(3, 20.0, 100.0).unwrap(),
                [
                    0.0001377099963023945,
                    -0.13733442900585854,
                    0.23720459237845654,
                    -0.22710979587896607,
                    9.75499797399304e-05,
                ],
                [
                    0.07707468037453899,
                    -0.1031479957070617,
                    -0.004001944290782898,
                    0.0203891669822822,
                    -0.09001588117535778,
                ],
            ),
        ];
        for (sos, ff, f) in cases.iter() {
            let yff = filtfilt(sos, &x);
            let yf = sosfilt(sos, &x);
            for (k, &i) in idx.iter().enumerate() {
                assert!(
                    (yff[i] - ff[k]).abs() < 1e-12,
                    "filtfilt[{i}] {} vs {}",
                    yff[i],
                    ff[k]
                );
                assert!(
                    (yf[i] - f[k]).abs() < 1e-12,
                    "sosfilt[{i}] {} vs {}",
                    yf[i],
                    f[k]
                );
            }
        }
    }

    #[test]
    fn steady_state_start_has_no_transient() {
        let sos = butter_lowpass(4, 100.0, 10_000.0).unwrap();
        let mut f = SosFilter::new(sos);
        f.set_steady(2.5);
        for _ in 0..100 {
            assert!((f.process(2.5) - 2.5).abs() < 1e-12);
        }
        f.reset();
        assert_eq!(f.process(0.0), 0.0);
    }

    #[test]
    fn refuses_bad_designs() {
        assert_eq!(butter_lowpass(0, 10.0, 100.0), Err(FilterError::Order(0)));
        assert!(matches!(
            butter_lowpass(2, 50.0, 100.0),
            Err(FilterError::Cutoff { .. })
        ));
        assert!(matches!(
            butter_highpass(2, -1.0, 100.0),
            Err(FilterError::Cutoff { .. })
        ));
        assert!(butter_lowpass(2, 10.0, f64::NAN)
            .unwrap_err()
            .to_string()
            .contains("sample rate"));
    }
}
