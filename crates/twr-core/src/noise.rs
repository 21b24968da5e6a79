//! Seeded random drives: band-limited white, pink and arbitrary-ASD-shaped noise,
//! mutually uncorrelated across channels (the drives of a system identification).
//!
//! Gaussian white noise is drawn from a ChaCha stream, shaped in the frequency domain
//! over the whole record (a brick-wall band, so nothing leaks outside it), scaled to the
//! requested rms and given a raised-cosine taper at both ends so a rig starts and stops
//! smoothly. Each channel uses its own ChaCha stream of the same seed, so channels are
//! independent and the result depends only on (seed, stream, length, spec).
//!
//! [`NoiseGenerator`] does the same with its FFT plans, spectral gains and buffers made
//! once for a length, rate and shape, for callers that draw many records of one length
//! (the virtual rig's flow noise, every play); [`noise`] is a generator used once.

use crate::signals::{SignalError, Signals};
use num_complex::Complex64;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use realfft::{ComplexToReal, RealToComplex};
use std::sync::Arc;

/// Spectral shape of a random signal inside its band.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Flat power spectral density.
    White,
    /// PSD proportional to 1/f (-3 dB per octave).
    Pink,
    /// PSD given at breakpoints `(frequency Hz, PSD in any unit^2/Hz)`, interpolated
    /// linearly in log-log and held flat beyond the first and last breakpoint. Only the
    /// shape matters: the level comes from [`NoiseSpec::rms`].
    Asd(Vec<(f64, f64)>),
}

/// What one channel of random drive looks like.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSpec {
    /// Spectral shape inside the band.
    pub shape: Shape,
    /// Lower band edge, Hz (inclusive).
    pub f_lo: f64,
    /// Upper band edge, Hz (inclusive).
    pub f_hi: f64,
    /// Rms of the stationary (untapered) signal, in the channel's unit.
    pub rms: f64,
    /// Length of the raised-cosine fade-in and fade-out, s (0 for none).
    pub taper_s: f64,
}

impl NoiseSpec {
    /// Band-limited white noise with the given rms and a 0.5 s taper.
    pub fn white(f_lo: f64, f_hi: f64, rms: f64) -> Self {
        Self {
            shape: Shape::White,
            f_lo,
            f_hi,
            rms,
            taper_s: 0.5,
        }
    }
}

/// One channel of seeded random noise of `len` samples at `fs` Hz.
///
/// `stream` selects an independent random stream of the same `seed`: use one stream
/// per channel for mutually uncorrelated channels. The stationary part has exactly
/// `spec.rms` (before tapering); the spectrum is exactly zero outside `[f_lo, f_hi]`
/// before tapering.
pub fn noise(len: usize, fs: f64, spec: &NoiseSpec, seed: u64, stream: u64) -> Vec<f64> {
    NoiseGenerator::new(len, fs, spec).draw(seed, stream)
}

/// Seeded noise records of one length, rate and [`NoiseSpec`], with the FFT plans, the
/// gain of every spectral line and the spectrum buffers made once: each draw costs the
/// Gaussian samples, one forward and one inverse real FFT. Every draw is bit-identical
/// to [`noise`] with the same arguments (a test checks it against the unplanned
/// computation).
#[derive(Clone)]
pub struct NoiseGenerator {
    len: usize,
    spec: NoiseSpec,
    taper: usize,
    /// `G(k fs / len) / len` per line of the real FFT: the shape's amplitude inside the
    /// band, zero outside, with the inverse FFT's normalisation.
    gains: Vec<f64>,
    fwd: Arc<dyn RealToComplex<f64>>,
    inv: Arc<dyn ComplexToReal<f64>>,
    spectrum: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl std::fmt::Debug for NoiseGenerator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NoiseGenerator")
            .field("len", &self.len)
            .field("spec", &self.spec)
            .finish_non_exhaustive()
    }
}

impl NoiseGenerator {
    /// A generator of `len`-sample records at `fs` Hz with the spectrum of `spec`
    /// (its `rms` is the default level of [`NoiseGenerator::draw`]).
    pub fn new(len: usize, fs: f64, spec: &NoiseSpec) -> NoiseGenerator {
        // a zero-length record draws nothing; plan a trivial length so the type holds
        let fwd = crate::fftplan::forward(len.max(1));
        let inv = crate::fftplan::inverse(len.max(1));
        let df = fs / len as f64;
        let scale = 1.0 / len as f64;
        let lines = if len == 0 { 0 } else { len / 2 + 1 };
        let gains = (0..lines)
            .map(|k| line_gain(spec, k as f64 * df) * scale)
            .collect();
        let scratch_len = fwd.get_scratch_len().max(inv.get_scratch_len());
        NoiseGenerator {
            len,
            spec: spec.clone(),
            taper: (spec.taper_s * fs).round() as usize,
            gains,
            spectrum: fwd.make_output_vec(),
            scratch: vec![Complex64::new(0.0, 0.0); scratch_len],
            fwd,
            inv,
        }
    }

    /// Record length, samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the records are empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// One record from `stream` of `seed` at the spec's rms.
    pub fn draw(&mut self, seed: u64, stream: u64) -> Vec<f64> {
        let rms = self.spec.rms;
        self.draw_with_rms(seed, stream, rms)
    }

    /// One record from `stream` of `seed` with the stationary part scaled to `rms` (in
    /// the channel's unit) instead of the spec's.
    pub fn draw_with_rms(&mut self, seed: u64, stream: u64, rms: f64) -> Vec<f64> {
        let mut x = Vec::new();
        self.draw_into(seed, stream, rms, &mut x);
        x
    }

    /// [`NoiseGenerator::draw_with_rms`] into `out` (cleared first), reusing its
    /// allocation: a caller drawing record after record touches no fresh memory.
    pub fn draw_into(&mut self, seed: u64, stream: u64, rms: f64, out: &mut Vec<f64>) {
        out.clear();
        if self.len == 0 {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        out.extend((0..self.len).map(|_| -> f64 { StandardNormal.sample(&mut rng) }));
        self.shape(out);
        scale_to_rms(out, rms);
        apply_taper(out, self.taper);
    }

    /// Multiplies the record's spectrum by the line gains (the operations, in order, of
    /// `fftfilt::apply_gain`, so the result is the same to the bit).
    fn shape(&mut self, x: &mut [f64]) {
        self.fwd
            .process_with_scratch(x, &mut self.spectrum, &mut self.scratch)
            .expect("buffer sizes come from the plan");
        for (c, g) in self.spectrum.iter_mut().zip(&self.gains) {
            *c *= *g;
        }
        // The inverse real FFT requires real DC and (for even n) Nyquist bins.
        self.spectrum[0].im = 0.0;
        if self.len.is_multiple_of(2) {
            if let Some(last) = self.spectrum.last_mut() {
                last.im = 0.0;
            }
        }
        self.inv
            .process_with_scratch(&mut self.spectrum, x, &mut self.scratch)
            .expect("buffer sizes come from the plan");
    }
}

/// Mutually uncorrelated random channels (one spec per channel), channel `i` drawn
/// from stream `i` of `seed`.
pub fn uncorrelated(
    names: Vec<String>,
    units: Vec<String>,
    fs: f64,
    len: usize,
    specs: &[NoiseSpec],
    seed: u64,
) -> Result<Signals, SignalError> {
    assert_eq!(
        names.len(),
        specs.len(),
        "one noise spec per channel is required"
    );
    let data = specs
        .iter()
        .enumerate()
        .map(|(i, s)| noise(len, fs, s, seed, i as u64))
        .collect();
    Signals::new(fs, names, units, data)
}

/// Amplitude gain of the spectral line at `f` Hz: the square root of the PSD shape
/// inside the band, zero outside it (and at DC).
fn line_gain(spec: &NoiseSpec, f: f64) -> f64 {
    if f >= spec.f_lo && f <= spec.f_hi && f > 0.0 {
        psd_shape(&spec.shape, f).sqrt()
    } else {
        0.0
    }
}

/// Relative PSD of a shape at frequency `f` > 0.
fn psd_shape(shape: &Shape, f: f64) -> f64 {
    match shape {
        Shape::White => 1.0,
        Shape::Pink => 1.0 / f,
        Shape::Asd(points) => loglog_interp(points, f),
    }
}

/// Log-log interpolation of breakpoints, held flat outside them; non-positive
/// values count as zero.
fn loglog_interp(points: &[(f64, f64)], f: f64) -> f64 {
    match points {
        [] => 0.0,
        [only] => only.1.max(0.0),
        _ => {
            if f <= points[0].0 {
                return points[0].1.max(0.0);
            }
            for w in points.windows(2) {
                let ((f0, p0), (f1, p1)) = (w[0], w[1]);
                if f <= f1 {
                    if p0 <= 0.0 || p1 <= 0.0 || f0 <= 0.0 {
                        // log-log is undefined: fall back to linear interpolation.
                        let t = (f - f0) / (f1 - f0);
                        return (p0 + t * (p1 - p0)).max(0.0);
                    }
                    let t = (f / f0).ln() / (f1 / f0).ln();
                    return (p0.ln() + t * (p1 / p0).ln()).exp();
                }
            }
            points[points.len() - 1].1.max(0.0)
        }
    }
}

fn scale_to_rms(x: &mut [f64], rms: f64) {
    let now = crate::signals::rms(x);
    if now > 0.0 {
        let g = rms / now;
        x.iter_mut().for_each(|v| *v *= g);
    }
}

/// Raised-cosine fade-in over the first `n` samples and fade-out over the last `n`
/// (shortened to half the record if it is shorter than `2 n`).
pub fn apply_taper(x: &mut [f64], n: usize) {
    let n = n.min(x.len() / 2);
    if n == 0 {
        return;
    }
    let len = x.len();
    for i in 0..n {
        let w = 0.5 * (1.0 - (std::f64::consts::PI * i as f64 / n as f64).cos());
        x[i] *= w;
        x[len - 1 - i] *= w;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fftfilt::apply_gain;
    use crate::signals::rms;
    use realfft::RealFftPlanner;

    /// The unplanned computation `noise` did before [`NoiseGenerator`]: draws, then
    /// `fftfilt::apply_gain` with the line gain as a closure, rms scaling and taper.
    fn noise_unplanned(len: usize, fs: f64, spec: &NoiseSpec, seed: u64, stream: u64) -> Vec<f64> {
        if len == 0 {
            return Vec::new();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let mut x: Vec<f64> = (0..len).map(|_| StandardNormal.sample(&mut rng)).collect();
        apply_gain(&mut x, fs, |f| line_gain(spec, f));
        scale_to_rms(&mut x, spec.rms);
        apply_taper(&mut x, (spec.taper_s * fs).round() as usize);
        x
    }

    #[test]
    fn planned_generator_draws_the_unplanned_bits() {
        let asd = Shape::Asd(vec![(0.05, 1e-3), (3.0, 1.0), (400.0, 1.0), (5000.0, 1e-9)]);
        let specs = [
            NoiseSpec::white(1.0, 200.0, 1.0),
            untapered(Shape::Pink, 3.0, 300.0, 2e-3),
            untapered(asd, 0.05, 5000.0, 2.6e-6),
        ];
        // even, odd and 5-smooth lengths, several draws from one generator
        for (spec, len, fs) in [
            (&specs[0], 4096, 1024.0),
            (&specs[1], 3001, 1000.0),
            (&specs[2], 60_000, 10_000.0),
            (&specs[2], 1, 10_000.0),
        ] {
            let mut g = NoiseGenerator::new(len, fs, spec);
            for stream in [0, 1, 7, 501] {
                let a = g.draw(42, stream);
                let b = noise_unplanned(len, fs, spec, 42, stream);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "len {len}, stream {stream}");
            }
            let scaled = g.draw_with_rms(3, 2, 5.0);
            let spec5 = NoiseSpec {
                rms: 5.0,
                ..spec.clone()
            };
            assert_eq!(scaled, noise_unplanned(len, fs, &spec5, 3, 2));
        }
        assert!(NoiseGenerator::new(0, 1.0, &specs[0]).draw(1, 1).is_empty());
    }

    fn spectrum(x: &[f64]) -> Vec<Complex64> {
        let mut planner = RealFftPlanner::<f64>::new();
        let fwd = planner.plan_fft_forward(x.len());
        let mut buf = x.to_vec();
        let mut out = fwd.make_output_vec();
        fwd.process(&mut buf, &mut out).unwrap();
        out
    }

    fn untapered(shape: Shape, lo: f64, hi: f64, rms: f64) -> NoiseSpec {
        NoiseSpec {
            shape,
            f_lo: lo,
            f_hi: hi,
            rms,
            taper_s: 0.0,
        }
    }

    #[test]
    fn rms_is_exact_and_band_edges_are_hard() {
        let fs = 1024.0;
        let n = 8192;
        let spec = untapered(Shape::White, 5.0, 100.0, 2.5e-3);
        let x = noise(n, fs, &spec, 7, 0);
        assert!((rms(&x) - 2.5e-3).abs() < 1e-15);
        let s = spectrum(&x);
        let df = fs / n as f64;
        let total: f64 = s.iter().map(|c| c.norm_sqr()).sum();
        let outside: f64 = s
            .iter()
            .enumerate()
            .filter(|(k, _)| {
                let f = *k as f64 * df;
                !(5.0..=100.0).contains(&f)
            })
            .map(|(_, c)| c.norm_sqr())
            .sum();
        assert!(outside / total < 1e-24, "leak {}", outside / total);
        // A flat band: the power in the lower and upper half of the band are close
        // (each about half, within the scatter of ~380 chi-square lines).
        let half = |a: f64, b: f64| -> f64 {
            s.iter()
                .enumerate()
                .filter(|(k, _)| (a..b).contains(&(*k as f64 * df)))
                .map(|(_, c)| c.norm_sqr())
                .sum::<f64>()
        };
        let r = half(5.0, 52.5) / half(52.5, 100.0);
        assert!((r - 1.0).abs() < 0.2, "ratio {r}");
    }

    #[test]
    fn pink_noise_falls_three_db_per_octave() {
        let fs = 1024.0;
        let n = 1 << 16;
        let x = noise(n, fs, &untapered(Shape::Pink, 10.0, 320.0, 1.0), 3, 0);
        let s = spectrum(&x);
        let df = fs / n as f64;
        let band_power = |a: f64, b: f64| -> f64 {
            s.iter()
                .enumerate()
                .filter(|(k, _)| (a..b).contains(&(*k as f64 * df)))
                .map(|(_, c)| c.norm_sqr())
                .sum::<f64>()
        };
        // Equal power per octave for a 1/f PSD.
        let p1 = band_power(10.0, 20.0);
        let p2 = band_power(80.0, 160.0);
        assert!((p1 / p2 - 1.0).abs() < 0.1, "{}", p1 / p2);
        // Mean PSD per line halves per octave.
        let lines = |a: f64, b: f64| ((b - a) / df).round();
        let d1 = band_power(20.0, 22.0) / lines(20.0, 22.0);
        let d2 = band_power(40.0, 44.0) / lines(40.0, 44.0);
        assert!((d1 / d2 - 2.0).abs() < 0.5, "{}", d1 / d2);
    }

    #[test]
    fn asd_breakpoints_shape_the_spectrum() {
        // A 20 dB step: PSD 1 below 50 Hz, 100 above 60 Hz.
        let fs = 512.0;
        let n = 1 << 15;
        let shape = Shape::Asd(vec![
            (10.0, 1.0),
            (50.0, 1.0),
            (60.0, 100.0),
            (200.0, 100.0),
        ]);
        let x = noise(n, fs, &untapered(shape, 10.0, 200.0, 1.0), 11, 0);
        let s = spectrum(&x);
        let df = fs / n as f64;
        let mean_psd = |a: f64, b: f64| -> f64 {
            let v: Vec<f64> = s
                .iter()
                .enumerate()
                .filter(|(k, _)| (a..b).contains(&(*k as f64 * df)))
                .map(|(_, c)| c.norm_sqr())
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        let ratio = mean_psd(100.0, 180.0) / mean_psd(15.0, 45.0);
        assert!((ratio / 100.0 - 1.0).abs() < 0.15, "{ratio}");
    }

    #[test]
    fn channels_are_uncorrelated_and_seeded() {
        let names = vec!["z".to_string(), "p".to_string()];
        let units = vec!["m".to_string(), "m".to_string()];
        let specs = vec![NoiseSpec::white(1.0, 200.0, 1.0); 2];
        let n = 50_000;
        let a = uncorrelated(names.clone(), units.clone(), 1024.0, n, &specs, 42).unwrap();
        let b = uncorrelated(names.clone(), units.clone(), 1024.0, n, &specs, 42).unwrap();
        let c = uncorrelated(names, units, 1024.0, n, &specs, 43).unwrap();
        assert_eq!(a, b, "same seed, same result");
        assert_ne!(a.channel(0), c.channel(0));
        let (x, y) = (a.channel(0), a.channel(1));
        let rho = x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>()
            / (x.iter().map(|p| p * p).sum::<f64>() * y.iter().map(|q| q * q).sum::<f64>()).sqrt();
        // For independent channels rho ~ N(0, 1/N_eff); 4.5 sigma with N_eff ~ N.
        assert!(rho.abs() < 4.5 / (n as f64).sqrt() * 1.5, "rho {rho}");
    }

    #[test]
    fn taper_fades_both_ends() {
        let spec = NoiseSpec {
            taper_s: 0.25,
            ..NoiseSpec::white(1.0, 100.0, 1.0)
        };
        let x = noise(2048, 1024.0, &spec, 1, 0);
        assert_eq!(x[0], 0.0);
        assert!(x[x.len() - 1].abs() < 1e-4);
        let mid = rms(&x[512..1536]);
        assert!(mid > 0.7 && mid < 1.3, "{mid}");
        // Short records: the taper shrinks to half the record instead of failing.
        let y = noise(5, 1024.0, &spec, 1, 0);
        assert_eq!(y.len(), 5);
    }

    #[test]
    fn loglog_interpolation_is_exact_on_power_laws() {
        let pts = vec![(1.0, 1.0), (100.0, 1e-4)];
        assert!((loglog_interp(&pts, 10.0) - 1e-2).abs() < 1e-15);
        assert_eq!(loglog_interp(&pts, 0.5), 1.0);
        assert_eq!(loglog_interp(&pts, 500.0), 1e-4);
    }
}
