//! The BLA from orthogonal random-phase multisines against analytic references: a
//! discrete 2-input x 3-output LTI system of lightly damped modes whose exact FRF is
//! known in closed form, with and without output noise, and with a static cubic
//! nonlinearity on one output.
#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use nalgebra::DMatrix;
use num_complex::Complex64;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;
use twr_core::bla::{estimate_bla, Bla, BlaError, BlaStream};
use twr_core::excitation::{transient_periods, Multisine, MultisineSpec};
use twr_core::frf::{estimate_frf, Estimator};
use twr_core::noise::{uncorrelated, NoiseSpec};
use twr_core::spectra::WelchConfig;
use twr_core::Signals;

/// One mode: damped frequency `fd` Hz (the pole angle), damping ratio `zeta`.
#[derive(Clone, Copy)]
struct Mode {
    fd: f64,
    zeta: f64,
}

/// `H(z) = b1 z^-1 / (1 + a1 z^-1 + a2 z^-2)` with poles `r exp(+-j theta)`, `theta = 2
/// pi fd / fs`, `r = exp(-zeta w_n / fs)`, `w_n = 2 pi fd / sqrt(1 - zeta^2)`, and unit
/// DC gain (`b1 = 1 + a1 + a2`).
#[derive(Clone, Copy)]
struct Section {
    a1: f64,
    a2: f64,
    b1: f64,
}

impl Section {
    fn of(mode: Mode, fs: f64) -> Section {
        let wn = 2.0 * PI * mode.fd / (1.0 - mode.zeta * mode.zeta).sqrt();
        let r = (-mode.zeta * wn / fs).exp();
        let theta = 2.0 * PI * mode.fd / fs;
        let (a1, a2) = (-2.0 * r * theta.cos(), r * r);
        Section {
            a1,
            a2,
            b1: 1.0 + a1 + a2,
        }
    }

    /// The closed-form response at `f` Hz.
    fn response(&self, f: f64, fs: f64) -> Complex64 {
        let z1 = Complex64::from_polar(1.0, -2.0 * PI * f / fs);
        z1 * self.b1 / (1.0 + z1 * self.a1 + z1 * z1 * self.a2)
    }

    /// The difference equation from rest: `y[t] = b1 x[t-1] - a1 y[t-1] - a2 y[t-2]`.
    fn filter(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        for t in 0..x.len() {
            let x1 = if t >= 1 { x[t - 1] } else { 0.0 };
            let y1 = if t >= 1 { y[t - 1] } else { 0.0 };
            let y2 = if t >= 2 { y[t - 2] } else { 0.0 };
            y[t] = self.b1 * x1 - self.a1 * y1 - self.a2 * y2;
        }
        y
    }
}

const FS: f64 = 128.0;
/// 8 Hz at 3 % on a line of a 0.5 Hz grid, 13.25 Hz at 1 % between two lines, 21.5 Hz
/// at 1 % on a line.
const MODES: [Mode; 3] = [
    Mode {
        fd: 8.0,
        zeta: 0.03,
    },
    Mode {
        fd: 13.25,
        zeta: 0.01,
    },
    Mode {
        fd: 21.5,
        zeta: 0.01,
    },
];
/// Mode shapes at the outputs `phi[o][m]` and participation of the inputs `psi[i][m]`.
const PHI: [[f64; 3]; 3] = [[1.0, 0.6, -0.3], [0.5, -1.0, 0.8], [-0.7, 0.4, 1.0]];
const PSI: [[f64; 3]; 2] = [[1.0, -0.5, 0.7], [0.4, 1.0, -0.6]];
/// Direct feedthrough `d[o][i]`.
const D: [[f64; 2]; 3] = [[0.05, -0.02], [0.0, 0.03], [0.02, 0.04]];

/// The rig: `y_o = sum_m phi[o][m] H_m(sum_i psi[i][m] u_i) + sum_i d[o][i] u_i`.
struct System {
    sections: Vec<Section>,
    phi: Vec<Vec<f64>>,
    psi: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
    n_in: usize,
    n_out: usize,
}

impl System {
    /// The 2 x 3 system of [`MODES`], [`PHI`], [`PSI`] and [`D`], or its first `n_in`
    /// inputs and `n_out` outputs.
    fn new(n_in: usize, n_out: usize) -> System {
        System {
            sections: MODES.iter().map(|&m| Section::of(m, FS)).collect(),
            phi: PHI[..n_out].iter().map(|r| r.to_vec()).collect(),
            psi: PSI[..n_in].iter().map(|r| r.to_vec()).collect(),
            d: D[..n_out].iter().map(|r| r[..n_in].to_vec()).collect(),
            n_in,
            n_out,
        }
    }

    /// Issue 26's smaller rig rebuilt: 4 drives x 8 responses, 8 modes from 8 to 70 Hz
    /// at 3 % damping, seeded mode shapes (no feedthrough).
    fn four_by_eight() -> System {
        let mut rng = ChaCha8Rng::seed_from_u64(48);
        let modes = 8;
        let sections = (0..modes)
            .map(|m| {
                let fd = 8.0 * (70.0f64 / 8.0).powf(m as f64 / (modes - 1) as f64);
                Section::of(Mode { fd, zeta: 0.03 }, FS)
            })
            .collect();
        let mut shape = |rows: usize| -> Vec<Vec<f64>> {
            (0..rows)
                .map(|_| {
                    (0..modes)
                        .map(|_| StandardNormal.sample(&mut rng))
                        .collect()
                })
                .collect()
        };
        let (phi, psi) = (shape(8), shape(4));
        System {
            sections,
            phi,
            psi,
            d: vec![vec![0.0; 4]; 8],
            n_in: 4,
            n_out: 8,
        }
    }

    /// The exact FRF, `n_out x n_in`, at `f` Hz.
    fn frf(&self, f: f64) -> DMatrix<Complex64> {
        DMatrix::from_fn(self.n_out, self.n_in, |o, i| {
            let modal: Complex64 = self
                .sections
                .iter()
                .enumerate()
                .map(|(m, s)| s.response(f, FS) * (self.phi[o][m] * self.psi[i][m]))
                .sum();
            modal + self.d[o][i]
        })
    }

    /// The response to `u` (one channel per input), from rest.
    fn simulate(&self, u: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = u[0].len();
        let modal: Vec<Vec<f64>> = self
            .sections
            .iter()
            .enumerate()
            .map(|(m, s)| {
                let drive: Vec<f64> = (0..n)
                    .map(|t| (0..self.n_in).map(|i| self.psi[i][m] * u[i][t]).sum())
                    .collect();
                s.filter(&drive)
            })
            .collect();
        (0..self.n_out)
            .map(|o| {
                (0..n)
                    .map(|t| {
                        let q: f64 = (0..modal.len()).map(|m| self.phi[o][m] * modal[m][t]).sum();
                        let d: f64 = (0..self.n_in).map(|i| self.d[o][i] * u[i][t]).sum();
                        q + d
                    })
                    .collect()
            })
            .collect()
    }
}

fn names(p: &str, k: usize) -> Vec<String> {
    (0..k).map(|i| format!("{p}{i}")).collect()
}

fn signals(p: &str, data: Vec<Vec<f64>>) -> Signals {
    let k = data.len();
    Signals::new(FS, names(p, k), vec![String::new(); k], data).unwrap()
}

fn white(n: usize, seed: u64, sigma: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let z: f64 = StandardNormal.sample(&mut rng);
            sigma * z
        })
        .collect()
}

/// The slowest decay of the modes, `min zeta w_n`, 1/s.
fn slowest_mode() -> (f64, f64) {
    MODES
        .iter()
        .map(|m| (m.zeta, m.fd))
        .min_by(|a, b| (a.0 * a.1).total_cmp(&(b.0 * b.1)))
        .unwrap()
}

fn spec(
    n_in: usize,
    period: usize,
    transient: usize,
    periods: usize,
    realizations: usize,
) -> MultisineSpec {
    MultisineSpec {
        fs: FS,
        period,
        f_lo: 1.0,
        f_hi: 40.0,
        rms: (0..n_in).map(|i| 1.0 - 0.3 * i as f64).collect(),
        shape: None,
        transient,
        periods,
        realizations,
        fade: 0,
        seed: 26,
    }
}

/// Per line, `|G_est - G|_F / |G|_F` (Frobenius norms of the `n_out x n_in` blocks: an
/// entry near an anti-resonance is measured against the line's response, not its own).
fn relative_errors(bla: &Bla, sys: &System) -> Vec<f64> {
    let f = &bla.frf;
    (0..f.n_lines())
        .map(|l| {
            let exact = sys.frf(f.freq[l]);
            (f.block(l).into_owned() - &exact).norm() / exact.norm()
        })
        .collect()
}

fn max(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, f64::max)
}

/// Adds seeded white noise of standard deviation `sigma[o]` to each output.
fn add_noise(y: &mut [Vec<f64>], sigma: &[f64], seed: u64) {
    for (o, (ch, &s)) in y.iter_mut().zip(sigma).enumerate() {
        let e = white(ch.len(), seed + o as u64, s);
        ch.iter_mut().zip(e).for_each(|(v, e)| *v += e);
    }
}

/// Mean over `n` lines of `f(line)`.
fn mean_over_lines(n: usize, f: impl Fn(usize) -> f64) -> f64 {
    (0..n).map(f).sum::<f64>() / n as f64
}

#[test]
fn noise_free_bla_is_the_exact_frf_where_welch_h1_is_biased() {
    let sys = System::new(2, 3);
    let period = 256; // 0.5 Hz lines: 79 lines in 1-40 Hz
    let (zeta, fd) = slowest_mode();
    // 13.25 Hz at 1 %: 0.19 per 2 s period; 1e-13 after 18 periods
    let transient = transient_periods(zeta, fd, period as f64 / FS, 1e-13);
    assert_eq!(transient, 18);
    let mut sp = spec(2, period, transient, 2, 2);
    sp.fade = period / 2;
    let ms = Multisine::new(&sp).unwrap();
    let drive = ms.record(names("u", 2), vec![String::new(); 2]).unwrap();
    let response = signals("y", sys.simulate(drive.data()));
    let bla = estimate_bla(&drive, &response, ms.layout()).unwrap();
    assert_eq!(bla.frf.n_lines(), 79);
    assert_eq!(bla.frf.averages, 2 * 2 * 2);
    assert_eq!(bla.frf.estimator, Estimator::Bla);
    let worst = max(relative_errors(&bla, &sys));
    let coh = max(bla.frf.coherence.iter().flatten().map(|c| (c - 1.0).abs()));
    let cond = max(bla.frf.condition.iter().copied());
    eprintln!("BLA: worst relative error {worst:.2e}, worst |coherence - 1| {coh:.2e}, worst condition {cond}");
    // measured 2.1e-14, 5.6e-16 and 1 + 1e-15
    assert!(worst < 1e-9, "worst relative error {worst:e}");
    assert!(coh < 1e-9, "coherence off 1 by {coh:e}");
    assert!(
        (cond - 1.0).abs() < 1e-9,
        "orthogonal inputs: condition {cond}"
    );
    // Noise free: both variances at rounding level against |G|^2 (no noise, no
    // nonlinearity), and the kept periods in steady state.
    let v = &bla.variances;
    for l in 0..v.n_lines() {
        let g2 = bla.frf.block(l).norm_squared();
        for o in 0..3 {
            for i in 0..2 {
                assert!(
                    v.noise(o, i, l) < 1e-24 * g2,
                    "line {l}: noise {}",
                    v.noise(o, i, l)
                );
                assert!(v.total(o, i, l).unwrap() < 1e-24 * g2);
            }
        }
    }
    assert!(
        max(bla.transient.level.iter().copied()) < 1e-12,
        "{:?}",
        bla.transient
    );

    // Welch H1 (Hann, 50 % overlap, the same 0.5 Hz lines) from random noise of the
    // same length, same system, no noise: leakage at every resonance.
    let n = drive.len();
    let specs = vec![NoiseSpec::white(1.0, 40.0, 1.0); 2];
    let u = uncorrelated(names("u", 2), vec![String::new(); 2], FS, n, &specs, 7).unwrap();
    let y = signals("y", sys.simulate(u.data()));
    let h1 = estimate_frf(&u, &y, &WelchConfig::with_block(period), Estimator::H1).unwrap();
    for f0 in [8.0, 13.0, 13.5, 21.5] {
        let l = h1.line_of(f0);
        let exact = sys.frf(h1.freq[l]);
        let bias = (h1.block(l).into_owned() - &exact).norm() / exact.norm();
        let coh = max(h1.coherence.iter().map(|c| c[l]));
        let lb = bla.frf.line_of(f0);
        let e_bla =
            (bla.frf.block(lb).into_owned() - sys.frf(bla.frf.freq[lb])).norm() / exact.norm();
        eprintln!(
            "{f0} Hz: H1 off by {bias:.3} (best output coherence {coh:.3}), BLA by {e_bla:.1e}"
        );
        // measured: 0.40 (coherence 0.65), 0.43 (0.47), 0.58 (0.42), 0.45 (0.54)
        assert!(bias > 0.2, "{f0} Hz: H1 bias {bias}");
        assert!(coh < 0.8, "{f0} Hz: H1 coherence {coh}");
    }
}

/// Output noise of known variance: the BLA's noise variance against its theory, the
/// total variance against the noise variance (no nonlinearity), and the actual error.
///
/// With white output noise of variance `sigma_o^2` per sample, the FFT of a period has
/// `E |V(k)|^2 = period sigma_o^2` at every line, and the mean of `P` periods `period
/// sigma_o^2 / P`. With `|U_i(k)| = period a_i / 2` (cosine amplitude `a_i`) and the
/// orthogonal design (`|W[e][i]|^2 = 1 / (N^2 |U_i|^2)` for each of the `N`
/// experiments), `var(G_r[o][i]) = period sigma_o^2 / (N P |U_i|^2)`, and over `R`
/// realizations
///
/// ```text
/// var(G[o][i]) = period sigma_o^2 / (N P R |U_i|^2) = 4 sigma_o^2 / (N P R period a_i^2)
/// ```
///
/// (SISO, one realization: `sigma^2 / (P |U|^2)` with the FFT normalised by
/// `1 / sqrt(period)`, the textbook form.)
///
/// Tolerances: the noise variance estimate of a line is `theory chi2(nu) / nu` with `nu
/// = 2 N R (P - 1)` real degrees of freedom, independent across lines (white noise,
/// whole periods), so its mean over `L` lines has relative standard deviation `1 /
/// sqrt(N R (P - 1) L)`; the total variance has `nu = 2 (R - 1)`: `1 / sqrt((R - 1)
/// L)`; the squared error `|G_est - G|^2 / theory` is exponential with mean 1:
/// `1 / sqrt(L)`. Each mean is asserted within 4.5 of its standard deviations.
fn noise_case(n_in: usize, n_out: usize) {
    let sys = System::new(n_in, n_out);
    let period = 1024; // 0.125 Hz lines, 313 lines in 1-40 Hz
    let (zeta, fd) = slowest_mode();
    let transient = transient_periods(zeta, fd, period as f64 / FS, 1e-9);
    let (p, r) = (4, 8);
    let ms = Multisine::new(&spec(n_in, period, transient, p, r)).unwrap();
    let drive = ms
        .record(names("u", n_in), vec![String::new(); n_in])
        .unwrap();
    let mut y = sys.simulate(drive.data());
    let sigma: Vec<f64> = (0..n_out).map(|o| 0.02 * (1.0 + o as f64)).collect();
    add_noise(&mut y, &sigma, 900);
    let bla = estimate_bla(&drive, &signals("y", y), ms.layout()).unwrap();
    let v = &bla.variances;
    let nl = bla.frf.n_lines() as f64;
    assert_eq!(bla.frf.n_lines(), 313);
    assert_eq!(v.noise_dof(), 2 * n_in * r * (p - 1));
    assert_eq!(v.total_dof(), 2 * (r - 1));
    let sd_noise = 1.0 / ((n_in * r * (p - 1)) as f64 * nl).sqrt();
    let sd_total = 1.0 / ((r - 1) as f64 * nl).sqrt();
    let sd_error = 1.0 / nl.sqrt();
    for o in 0..n_out {
        for i in 0..n_in {
            let a = ms.amplitudes(i)[0]; // flat: the same on every line
            let theory = 4.0 * sigma[o].powi(2) / ((n_in * p * r * period) as f64 * a * a);
            let n = bla.frf.n_lines();
            let noise = mean_over_lines(n, |l| v.noise(o, i, l) / theory);
            let total = mean_over_lines(n, |l| v.total(o, i, l).unwrap() / theory);
            let error = mean_over_lines(n, |l| {
                (bla.frf.h(o, i, l) - sys.frf(bla.frf.freq[l])[(o, i)]).norm_sqr() / theory
            });
            eprintln!(
                "{n_in}x{n_out} G[{o}][{i}]: noise / theory {noise:.4} (sd {sd_noise:.4}), total / theory {total:.4} (sd {sd_total:.4}), |error|^2 / theory {error:.4} (sd {sd_error:.4})"
            );
            assert!(
                (noise - 1.0).abs() < 4.5 * sd_noise,
                "noise variance / theory {noise}"
            );
            assert!(
                (total - 1.0).abs() < 4.5 * sd_total,
                "total variance / theory {total}"
            );
            assert!(
                (error - 1.0).abs() < 4.5 * sd_error,
                "squared error / theory {error}"
            );
        }
    }
    // Steady state: the transient does not show above the noise.
    assert!(!bla.transient.any_visible(), "{:?}", bla.transient);
}

#[test]
fn siso_noise_variance_is_sigma2_over_p_u2() {
    noise_case(1, 1);
}

#[test]
fn mimo_noise_variance_is_its_theory() {
    noise_case(2, 3);
}

/// A static cubic `y + 0.1 y^3` on output 2 (a Wiener system: its BLA is known).
///
/// Theory. For a Gaussian input, Bussgang's theorem gives the BLA of the cubic as
/// `E[f'(y)] = 1 + 0.3 sigma^2` (`sigma^2` the variance of the linear output), so the
/// row of output 2 is `(1 + 0.3 sigma^2) G`. For a random-phase multisine the cubic's
/// part coherent with input `i` at line `k` is `(3 sigma^2 - 3 |G_i U_i|^2)` times the
/// linear line, `U_i = a_i / 2` the complex amplitude: the terms `(+k, +l, -l)` of the
/// triple sum, with `l = k` counted 3 times instead of 6 (the multisine's amplitudes
/// are fixed where a Gaussian's scatter). So `G_bla[2][i](k) = G[2][i](k) (1 + 0.1 (3
/// sigma^2 - 0.75 |G[2][i](k)|^2 a_i(k)^2))` with `sigma^2 = sum_k sum_j |G[2][j](k)|^2
/// a_j(k)^2 / 2`, up to the zero-mean stochastic distortions, whose variance the BLA
/// measures. The test compares the least-squares gain `alpha = sum conj(G) G_est /
/// sum |G|^2` of the row with that of the theory, within 5 standard deviations of
/// `alpha` from the estimated total variances (`sd^2 = sum |G|^2 var_t / (sum
/// |G|^2)^2`).
#[test]
fn cubic_output_nonlinearity_shows_as_distortion_and_raises_the_gain() {
    let sys = System::new(2, 3);
    let period = 1024;
    let (zeta, fd) = slowest_mode();
    let transient = transient_periods(zeta, fd, period as f64 / FS, 1e-9);
    let (p, r) = (2, 8);
    // drive levels for a linear output 2 of rms near 1
    let mut sp = spec(2, period, transient, p, r);
    sp.rms.iter_mut().for_each(|v| *v *= 0.155);
    let ms = Multisine::new(&sp).unwrap();
    let drive = ms.record(names("u", 2), vec![String::new(); 2]).unwrap();
    let mut y = sys.simulate(drive.data());
    y[2].iter_mut().for_each(|v| *v += 0.1 * *v * *v * *v);
    add_noise(&mut y, &[1e-3; 3], 77);
    let bla = estimate_bla(&drive, &signals("y", y), ms.layout()).unwrap();
    let v = &bla.variances;
    let (nl, freq) = (bla.frf.n_lines(), &bla.frf.freq);
    let sig2: f64 = (0..nl)
        .map(|l| {
            let g = sys.frf(freq[l]);
            (0..2)
                .map(|j| g[(2, j)].norm_sqr() * ms.amplitudes(j)[l].powi(2) / 2.0)
                .sum::<f64>()
        })
        .sum();
    eprintln!("variance of the linear output 2: {sig2:.4}");
    assert!(sig2 > 0.5 && sig2 < 2.0, "{sig2}");
    for o in 0..3 {
        let (mut est, mut theory, mut g2, mut var) = (Complex64::new(0.0, 0.0), 0.0, 0.0, 0.0);
        for l in 0..nl {
            let g = sys.frf(freq[l]);
            for i in 0..2 {
                let gain = if o == 2 {
                    1.0 + 0.1
                        * (3.0 * sig2 - 0.75 * g[(o, i)].norm_sqr() * ms.amplitudes(i)[l].powi(2))
                } else {
                    1.0
                };
                est += g[(o, i)].conj() * bla.frf.h(o, i, l);
                theory += g[(o, i)].norm_sqr() * gain;
                g2 += g[(o, i)].norm_sqr();
                var += g[(o, i)].norm_sqr() * v.total(o, i, l).unwrap();
            }
        }
        let (alpha, alpha_theory, sd) = (est / g2, theory / g2, var.sqrt() / g2);
        let mut ratio: Vec<f64> = (0..nl)
            .flat_map(|l| (0..2).map(move |i| (l, i)))
            .map(|(l, i)| v.distortion(o, i, l).unwrap() / v.noise(o, i, l))
            .collect();
        ratio.sort_by(f64::total_cmp);
        let median = ratio[ratio.len() / 2];
        eprintln!(
            "output {o}: alpha {alpha:.5} (sd {sd:.1e}), theory {alpha_theory:.5} (Gaussian {:.5}); median distortion / noise variance {median:.3e}",
            1.0 + 0.3 * sig2
        );
        assert!(
            (alpha - alpha_theory).norm() < 5.0 * sd,
            "output {o}: alpha {alpha} against {alpha_theory} (sd {sd})"
        );
        if o == 2 {
            // measured: alpha 1.2945 against 1.2965, shift 0.3; distortion 7e4 x noise
            assert!(alpha.re - 1.0 > 0.25 && alpha.re - 1.0 < 0.35);
            assert!(median > 100.0, "distortion / noise {median}");
            let coh = {
                let mut c = bla.frf.coherence[2].clone();
                c.sort_by(f64::total_cmp);
                c[nl / 2]
            };
            assert!(
                coh < 0.95,
                "the distortion lowers the coherence: median {coh}"
            );
        } else {
            // the linear outputs: no distortion beyond the noise's own scatter
            assert!(
                median < 10.0,
                "linear output {o}: distortion / noise {median}"
            );
        }
    }
}

#[test]
fn too_few_transient_periods_show_in_the_transient_check() {
    let sys = System::new(2, 3);
    let period = 256;
    let run = |transient: usize| {
        let ms = Multisine::new(&spec(2, period, transient, 4, 2)).unwrap();
        let drive = ms.record(names("u", 2), vec![String::new(); 2]).unwrap();
        let mut y = sys.simulate(drive.data());
        add_noise(&mut y, &[1e-4; 3], 5);
        let bla = estimate_bla(&drive, &signals("y", y), ms.layout()).unwrap();
        (max(relative_errors(&bla, &sys)), bla.transient)
    };
    // 1 transient period of 2 s: the 1 % mode at 13.25 Hz still rings at 0.19 of its
    // start when the kept periods begin; the check sees it above the noise.
    let (short_error, short) = run(1);
    // 18 periods: steady state to 1e-13.
    let (long_error, long) = run(18);
    eprintln!("1 period: error {short_error:.2e}, {short:?}\n18 periods: error {long_error:.2e}, {long:?}");
    assert!(short.any_visible(), "{short:?}");
    assert!(short.visible().iter().all(|&v| v));
    let ratio = short.ratio.as_ref().unwrap();
    // a transient decaying by 0.19 per period dominates: about 0.19^-4 = 770
    assert!(ratio.iter().all(|&r| r > 100.0), "{ratio:?}");
    assert!(!long.any_visible(), "{long:?}");
    assert!(long
        .level
        .iter()
        .zip(&short.level)
        .all(|(l, s)| l * 10.0 < *s));
    assert!(short_error > 10.0 * long_error);
}

/// The records of [`noise_case`]'s 2 x 3 system with noise, for the reproducibility
/// tests.
fn noisy_records(seed: u64) -> (Signals, Signals, twr_core::excitation::PeriodicLayout) {
    let sys = System::new(2, 3);
    let mut sp = spec(2, 256, 4, 3, 3);
    sp.seed = seed;
    let ms = Multisine::new(&sp).unwrap();
    let drive = ms.record(names("u", 2), vec![String::new(); 2]).unwrap();
    let mut y = sys.simulate(drive.data());
    add_noise(&mut y, &[0.01, 0.02, 0.03], seed);
    (drive, signals("y", y), ms.layout().clone())
}

#[test]
fn same_seed_same_bits_for_any_thread_count_and_from_a_stream() {
    let (d, r, layout) = noisy_records(3);
    let (d2, r2, _) = noisy_records(3);
    assert_eq!(d, d2);
    assert_eq!(r, r2);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| estimate_bla(&d, &r, &layout).unwrap())
    };
    // Debug prints every float in its shortest round-trip form: equal text, equal bits.
    let one = format!("{:?}", run(1));
    assert_eq!(one, format!("{:?}", run(2)), "2 threads");
    assert_eq!(one, format!("{:?}", run(3)), "3 threads");
    let (d3, _, _) = noisy_records(4);
    assert_ne!(d, d3, "another seed, other phases");
    // One realization at a time, as a rig plays them.
    let mut st = BlaStream::new(&layout, d.names().to_vec(), r.names().to_vec()).unwrap();
    let n = layout.realization_len();
    for k in 0..layout.realizations {
        let part = |s: &Signals| -> Vec<Vec<f64>> {
            s.data()
                .iter()
                .map(|c| c[k * n..(k + 1) * n].to_vec())
                .collect()
        };
        let (pd, pr) = (part(&d), part(&r));
        let sd: Vec<&[f64]> = pd.iter().map(Vec::as_slice).collect();
        let sr: Vec<&[f64]> = pr.iter().map(Vec::as_slice).collect();
        st.push_realization(&sd, &sr).unwrap();
    }
    assert_eq!(st.realizations(), layout.realizations);
    assert_eq!(one, format!("{:?}", st.finish().unwrap()), "from a stream");
}

#[test]
fn records_that_do_not_fit_the_layout_are_refused_by_name() {
    let (d, r, layout) = noisy_records(1);
    let short = r.slice(0, r.len() - 1);
    let e = estimate_bla(&d, &short, &layout).unwrap_err();
    assert!(
        matches!(
            e,
            BlaError::Length {
                what: "response",
                channel: 0,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(
        e.to_string(),
        format!(
            "response channel 0 has {} samples, expected {} (the layout's record)",
            r.len() - 1,
            r.len()
        )
    );
    let mut two = layout.clone();
    two.periods = 1;
    two.transient += 2;
    assert!(matches!(
        estimate_bla(&d, &r, &two),
        Err(BlaError::TooFewPeriods { periods: 1 })
    ));
    let fast = Signals::new(
        2.0 * FS,
        d.names().to_vec(),
        d.units().to_vec(),
        d.data().to_vec(),
    )
    .unwrap();
    let e = estimate_bla(&fast, &r, &layout).unwrap_err();
    assert!(matches!(e, BlaError::SampleRateMismatch { .. }), "{e}");
    let fast_r = Signals::new(
        2.0 * FS,
        r.names().to_vec(),
        r.units().to_vec(),
        r.data().to_vec(),
    )
    .unwrap();
    let e = estimate_bla(&fast, &fast_r, &layout).unwrap_err();
    assert_eq!(
        e.to_string(),
        "the records are sampled at 256 Hz but the layout at 128 Hz"
    );
    let one = d.select(&["u0"]).unwrap();
    let e = estimate_bla(&one, &r, &layout).unwrap_err();
    assert_eq!(e.to_string(), "drive: 1 channels, expected 2");
    let st = BlaStream::new(&layout, names("u", 2), names("y", 3)).unwrap();
    assert_eq!(st.finish().unwrap_err(), BlaError::NoRealizations);
    let mut bad = layout.clone();
    bad.lines.push(128); // Nyquist of a 256-sample period
    let e = estimate_bla(&d, &r, &bad).unwrap_err();
    assert!(matches!(e, BlaError::Layout(_)), "{e}");
}

/// Issue 26's 4 x 8 rig (3 % damping, modes 8-70 Hz, 0.5 Hz lines): Welch H1 from
/// noise-free random noise is off at the modes, the BLA is not.
#[test]
fn the_four_by_eight_rig_of_issue_26() {
    let sys = System::four_by_eight();
    let period = 256; // 0.5 Hz lines
    let transient = transient_periods(0.03, 8.0, period as f64 / FS, 1e-13);
    let mut sp = spec(4, period, transient, 2, 2);
    sp.f_lo = 0.5;
    sp.f_hi = 60.0;
    sp.rms = vec![1.0; 4];
    let ms = Multisine::new(&sp).unwrap();
    let drive = ms.record(names("u", 4), vec![String::new(); 4]).unwrap();
    let response = signals("y", sys.simulate(drive.data()));
    let bla = estimate_bla(&drive, &response, ms.layout()).unwrap();
    let worst = max(relative_errors(&bla, &sys));
    let coh = max(bla.frf.coherence.iter().flatten().map(|c| (c - 1.0).abs()));
    let u = uncorrelated(
        names("u", 4),
        vec![String::new(); 4],
        FS,
        drive.len(),
        &vec![NoiseSpec::white(0.5, 60.0, 1.0); 4],
        8,
    )
    .unwrap();
    let y = signals("y", sys.simulate(u.data()));
    let h1 = estimate_frf(&u, &y, &WelchConfig::with_block(period), Estimator::H1).unwrap();
    let l8 = h1.line_of(8.0);
    let exact = sys.frf(8.0);
    let at_8 = (h1.block(l8).into_owned() - &exact).norm() / exact.norm();
    let mut h1_err: Vec<f64> = (h1.line_of(2.0)..=h1.line_of(60.0))
        .map(|l| {
            let g = sys.frf(h1.freq[l]);
            (h1.block(l).into_owned() - &g).norm() / g.norm()
        })
        .collect();
    h1_err.sort_by(f64::total_cmp);
    let median = h1_err[h1_err.len() / 2];
    let coh8 = h1.coherence.iter().map(|c| c[l8]).fold(1.0, f64::min);
    eprintln!(
        "4 x 8: BLA worst {worst:.1e} (|coherence - 1| {coh:.1e}, {transient} transient periods); H1 at 8 Hz {at_8:.3} (coherence down to {coh8:.2}), median over 2-60 Hz {median:.3}"
    );
    // measured: BLA 1.8e-14 and 6.7e-16; H1 0.385 at 8 Hz with coherence 0.65 (the
    // issue's 36 % and 0.71), median 0.020 over 2-60 Hz
    assert!(worst < 1e-9 && coh < 1e-9);
    assert!(at_8 > 0.2, "H1 at 8 Hz: {at_8}");
    assert!(coh8 < 0.8, "H1 coherence at 8 Hz: {coh8}");
}
