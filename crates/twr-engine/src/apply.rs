//! Applying a per-line MIMO frequency response (e.g. the TWR inverse) to records of any
//! length.
//!
//! The response, given at the lines `k fs / N` (`k = 0..=N/2`, `N` the FRF block), is
//! turned into a non-causal FIR kernel of `N` taps (lags `-N/2 .. N/2 - 1`, the ends
//! tapered against truncation). The record is cut into Tukey-tapered frames of `2 N`
//! samples overlapping by half; each frame is weighted by its window divided by the sum
//! of all windows at that sample (so the weights sum to exactly one everywhere, record
//! ends included), zero-padded to `3 N` (no circular wrap-around), convolved by FFT and
//! overlap-added. The result is the exact linear convolution of the record with the
//! kernel: no edge artefacts, and any length (odd, prime, shorter than a block) works.

use nalgebra::DMatrix;
use num_complex::Complex64;
use std::f64::consts::PI;

/// A MIMO FIR filter `y_o = sum_i k_oi * x_i` with taps at lags `-n/2 .. n/2 - 1`.
#[derive(Debug, Clone)]
pub struct MimoKernel {
    n_out: usize,
    n_in: usize,
    /// Kernel length (the FRF block), even.
    n: usize,
    /// `taps[o * n_in + i]`, length `n`, linear order: index `j` is lag `j - n/2`.
    taps: Vec<Vec<f64>>,
}

impl MimoKernel {
    /// Builds the kernel from `lines[k]` (`n_out x n_in`, one per line `k = 0..=n/2`, the
    /// response at `k fs / n`). `taper` is the fraction of each half of the kernel that
    /// is faded out at its ends (0 for none; 0.125 is a good default).
    ///
    /// # Panics
    /// If `lines` is empty or the blocks differ in shape.
    pub fn from_lines(lines: &[DMatrix<Complex64>], taper: f64) -> Self {
        assert!(
            lines.len() >= 2,
            "at least two lines (DC and Nyquist) are needed"
        );
        let n = 2 * (lines.len() - 1);
        let (n_out, n_in) = lines[0].shape();
        let inv = twr_core::fftplan::inverse(n);
        let half = n / 2;
        let taper_len = ((taper.clamp(0.0, 1.0)) * half as f64).round() as usize;
        let mut taps = Vec::with_capacity(n_out * n_in);
        for o in 0..n_out {
            for i in 0..n_in {
                let mut spec: Vec<Complex64> = lines.iter().map(|m| m[(o, i)] / n as f64).collect();
                spec[0].im = 0.0;
                spec[half].im = 0.0;
                let mut circ = inv.make_output_vec();
                inv.process(&mut spec, &mut circ)
                    .expect("buffer sizes come from the plan");
                // Linear order: lag -half .. half-1.
                let mut lin: Vec<f64> = (0..n).map(|j| circ[(j + half) % n]).collect();
                for (j, v) in lin.iter_mut().enumerate() {
                    let dist = (j as isize - half as isize).unsigned_abs(); // |lag|
                    let from_end = half.saturating_sub(dist); // samples to the kernel end
                    if taper_len > 0 && from_end < taper_len {
                        let u = from_end as f64 / taper_len as f64;
                        *v *= 0.5 - 0.5 * (PI * u).cos();
                    }
                }
                taps.push(lin);
            }
        }
        Self {
            n_out,
            n_in,
            n,
            taps,
        }
    }

    /// Number of outputs.
    pub fn n_out(&self) -> usize {
        self.n_out
    }

    /// Number of inputs.
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    /// Kernel length (taps per input-output pair).
    pub fn len(&self) -> usize {
        self.n
    }

    /// Never true: a kernel has at least two taps.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Taps of output `o` from input `i`, index `j` being lag `j - len/2` samples.
    pub fn taps(&self, o: usize, i: usize) -> &[f64] {
        &self.taps[o * self.n_in + i]
    }

    /// Filters `x` (`n_in` channels of equal length) into `n_out` channels of the same
    /// length, by framed FFT convolution (see the module documentation).
    ///
    /// # Panics
    /// If `x` does not have `n_in` channels of equal length.
    pub fn apply(&self, x: &[Vec<f64>]) -> Vec<Vec<f64>> {
        assert_eq!(x.len(), self.n_in, "one input channel per kernel input");
        let len = x.first().map_or(0, Vec::len);
        assert!(
            x.iter().all(|c| c.len() == len),
            "input channels differ in length"
        );
        let mut y = vec![vec![0.0; len]; self.n_out];
        if len == 0 {
            return y;
        }
        let n = self.n;
        let half = n / 2;
        let frame = 2 * n;
        let hop = n;
        let m = frame + n; // >= frame + n - 1: linear convolution
        let fwd = twr_core::fftplan::forward(m);
        let inv = twr_core::fftplan::inverse(m);
        // Kernel spectra at size m.
        let kspec: Vec<Vec<Complex64>> = self
            .taps
            .iter()
            .map(|t| {
                let mut buf = vec![0.0; m];
                buf[..n].copy_from_slice(t);
                let mut out = fwd.make_output_vec();
                fwd.process(&mut buf, &mut out).expect("plan sizes");
                out
            })
            .collect();
        // Frames and the normalising window sum.
        let starts: Vec<usize> = (0..).map(|k| k * hop).take_while(|&s| s < len).collect();
        let w: Vec<f64> = (0..frame).map(|p| tukey(p, frame, 0.5)).collect();
        let mut wsum = vec![0.0; len];
        for &s in &starts {
            for p in 0..frame.min(len - s) {
                wsum[s + p] += w[p];
            }
        }
        let mut buf = vec![0.0; m];
        let mut xs: Vec<Vec<Complex64>> = vec![fwd.make_output_vec(); self.n_in];
        let mut acc = fwd.make_output_vec();
        let mut out = inv.make_output_vec();
        for &s in &starts {
            let valid = frame.min(len - s);
            for (i, xi) in x.iter().enumerate() {
                buf.iter_mut().for_each(|v| *v = 0.0);
                for p in 0..valid {
                    buf[p] = xi[s + p] * w[p] / wsum[s + p];
                }
                fwd.process(&mut buf, &mut xs[i]).expect("plan sizes");
            }
            for (o, yo) in y.iter_mut().enumerate() {
                acc.iter_mut().for_each(|c| *c = Complex64::new(0.0, 0.0));
                for (i, xsi) in xs.iter().enumerate() {
                    let k = &kspec[o * self.n_in + i];
                    for ((a, b), c) in acc.iter_mut().zip(xsi).zip(k) {
                        *a += b * c;
                    }
                }
                acc[0].im = 0.0;
                if let Some(l) = acc.last_mut() {
                    l.im = 0.0;
                }
                inv.process(&mut acc, &mut out).expect("plan sizes");
                // Output index q is time s + q - half.
                let scale = 1.0 / m as f64;
                for (q, v) in out.iter().enumerate().take(valid + n - 1) {
                    let t = s as isize + q as isize - half as isize;
                    if t >= 0 && (t as usize) < len {
                        yo[t as usize] += v * scale;
                    }
                }
            }
        }
        y
    }
}

/// Tukey window of length `n` with taper fraction `alpha`, sampled at the midpoints
/// `(p + 1/2) / n` so it is positive everywhere.
fn tukey(p: usize, n: usize, alpha: f64) -> f64 {
    let u = (p as f64 + 0.5) / n as f64;
    let a = alpha / 2.0;
    if u < a {
        0.5 - 0.5 * (PI * u / a).cos()
    } else if u > 1.0 - a {
        0.5 - 0.5 * (PI * (1.0 - u) / a).cos()
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;

    /// Direct time-domain linear convolution with the kernel's taps.
    fn direct(k: &MimoKernel, x: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let len = x[0].len();
        let half = k.len() / 2;
        (0..k.n_out())
            .map(|o| {
                (0..len)
                    .map(|t| {
                        let mut s = 0.0;
                        for (i, xi) in x.iter().enumerate() {
                            for (j, &h) in k.taps(o, i).iter().enumerate() {
                                // y[t] = sum_lag h[lag] x[t - lag], lag = j - half
                                let src = t as isize - (j as isize - half as isize);
                                if src >= 0 && (src as usize) < len {
                                    s += h * xi[src as usize];
                                }
                            }
                        }
                        s
                    })
                    .collect()
            })
            .collect()
    }

    fn lines(n: usize) -> Vec<DMatrix<Complex64>> {
        // A 2x2 response with delays, a lead and a low-pass, smooth enough to have a
        // short impulse response.
        (0..=n / 2)
            .map(|k| {
                let w = 2.0 * PI * k as f64 / n as f64; // rad/sample
                let lp = Complex64::new(1.0, 0.0) / Complex64::new(1.0, 3.0 * w.sin());
                let delay = Complex64::from_polar(1.0, -3.0 * w);
                let lead = Complex64::from_polar(1.0, 2.0 * w);
                DMatrix::from_row_slice(2, 2, &[lp, delay * 0.3, lead * 0.2, lp * delay])
            })
            .collect()
    }

    fn signal(len: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..len)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            })
            .collect()
    }

    #[test]
    fn framed_convolution_equals_direct_for_any_length() {
        let k = MimoKernel::from_lines(&lines(64), 0.125);
        for len in [1usize, 2, 7, 31, 64, 127, 128, 131, 257, 1000] {
            let x = vec![signal(len, 1), signal(len, 2)];
            let a = k.apply(&x);
            let b = direct(&k, &x);
            for o in 0..2 {
                for t in 0..len {
                    assert!(
                        (a[o][t] - b[o][t]).abs() < 1e-12,
                        "len {len} out {o} t {t}: {} vs {}",
                        a[o][t],
                        b[o][t]
                    );
                }
            }
        }
    }

    #[test]
    fn kernel_reproduces_the_response_at_its_lines() {
        // Without taper, the FFT of the (circular) taps gives back the lines.
        let n = 64;
        let ls = lines(n);
        let k = MimoKernel::from_lines(&ls, 0.0);
        let mut planner = RealFftPlanner::<f64>::new();
        let fwd = planner.plan_fft_forward(n);
        let mut circ: Vec<f64> = (0..n).map(|j| k.taps(1, 0)[(j + n / 2) % n]).collect();
        let mut out = fwd.make_output_vec();
        fwd.process(&mut circ, &mut out).unwrap();
        for (kk, m) in ls.iter().enumerate().skip(1).take(n / 2 - 1) {
            assert!((out[kk] - m[(1, 0)]).norm() < 1e-12, "line {kk}");
        }
    }

    #[test]
    fn a_pure_delay_kernel_delays_the_record() {
        let n = 32;
        let ls: Vec<DMatrix<Complex64>> = (0..=n / 2)
            .map(|k| {
                let w = 2.0 * PI * k as f64 / n as f64;
                DMatrix::from_element(1, 1, Complex64::from_polar(1.0, -5.0 * w))
            })
            .collect();
        // A delay of 5 samples has real Nyquist bin -1: the kernel is exact.
        let k = MimoKernel::from_lines(&ls, 0.0);
        let x = vec![signal(300, 7)];
        let y = k.apply(&x);
        for t in 5..300 {
            assert!((y[0][t] - x[0][t - 5]).abs() < 1e-12);
        }
        assert!(y[0][..5].iter().all(|v| v.abs() < 1e-12));
    }
}
