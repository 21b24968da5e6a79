//! Frequency response function (FRF) estimation for MIMO systems: H1, H2 and Hv.
//!
//! Conventions follow [`crate::spectra`]: `S_xy[i][j] = E[conj(X_i) Y_j]` (scipy's
//! `csd`). For a linear system `y = H x` (`H` is `n_out x n_in`, indexed
//! `[output][input]`), `S_xy = S_xx H^T`, so H1 solves `S_xx h_o = s_xy[:, o]` per output
//! `o` and line, `h_o` being row `o` of `H` (the textbook `H = G_yx G_xx^-1`).
//!
//! * **H1** (default): least squares with noise on the outputs only.
//! * **H2**: `H = conj(S_yy S_xy^-1)`, noise on the inputs only; only for square
//!   systems (`n_in == n_out`), otherwise [`SpectraError::NotSquare`].
//! * **Hv**: total least squares per output, from the eigenvector of the smallest
//!   eigenvalue of the augmented matrix `[[S_xx, s_xy], [s_yx, S_yy]]`: assumes equal
//!   noise levels on inputs and output in their units, so scale channels comparably.
//!
//! **Ill-conditioned inputs.** The 2-norm condition number of the inputs' normalised
//! spectral matrix `D^-1/2 S_xx D^-1/2` (`D` its diagonal: the inputs' coherence matrix)
//! is reported per line ([`Frf::condition`]): it measures how correlated the inputs are
//! and not how different their levels are (uncorrelated inputs 100x apart in power are
//! perfectly identifiable). Where the condition of `S_xx` itself exceeds [`COND_LIMIT`]
//! (including a singular `S_xx`, condition `inf`), H1 and the multiple coherence use the minimum-norm
//! pseudo-inverse solution, which drops the eigen-directions of `S_xx` below
//! `1 / COND_LIMIT` of its largest eigenvalue: the FRF is then finite but not unique,
//! and the condition number is what tells the user their inputs are correlated.
//! H2 does the same with `S_xy`; Hv falls back to H1 for an output whose smallest
//! eigenvector has no output component.

use nalgebra::{DMatrix, DMatrixView};
use num_complex::Complex64;
use rayon::iter::{IntoParallelIterator, ParallelIterator};

use crate::linalg;
use crate::signals::Signals;
use crate::spectra::{cross_spectra_with, CrossSpectra, SpectraError, SyyMode, WelchConfig};

/// Above this condition number of `S_xx` a line is solved by pseudo-inverse.
pub const COND_LIMIT: f64 = 1e12;

/// Which FRF estimator to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Estimator {
    /// `S_xx^-1 S_xy`: unbiased with output noise (the default).
    #[default]
    H1,
    /// `conj(S_yy S_xy^-1)`: unbiased with input noise; square systems only.
    H2,
    /// Total least squares (eigenvector of the augmented spectral matrix).
    Hv,
    /// The best linear approximation from periodic excitation ([`crate::bla`]). Not a
    /// Welch estimator: [`estimate_frf`] and [`frf_from_spectra`] refuse it
    /// ([`SpectraError::NotWelch`]), and [`Estimator::from_str`](std::str::FromStr)
    /// parses only the Welch estimators.
    Bla,
}

impl std::str::FromStr for Estimator {
    type Err = String;
    /// Parses the Welch estimators `h1`, `h2`, `hv` (case-insensitive).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "h1" => Ok(Estimator::H1),
            "h2" => Ok(Estimator::H2),
            "hv" => Ok(Estimator::Hv),
            _ => Err(format!("unknown FRF estimator '{s}' (allowed: h1, h2, hv)")),
        }
    }
}

impl Estimator {
    /// How much of `S_yy` the estimator needs: all of it for H2, the diagonal (the
    /// output PSDs, for the coherences) otherwise. A streamed estimate
    /// ([`crate::spectra::CrossSpectraStream`] then [`frf_from_spectra`]) uses this to
    /// give exactly what [`estimate_frf`] gives.
    pub fn syy_mode(self) -> SyyMode {
        match self {
            Estimator::H2 => SyyMode::Full,
            Estimator::H1 | Estimator::Hv | Estimator::Bla => SyyMode::Diagonal,
        }
    }
}

impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Estimator::H1 => "h1",
            Estimator::H2 => "h2",
            Estimator::Hv => "hv",
            Estimator::Bla => "bla",
        })
    }
}

/// An FRF matrix per frequency line, with coherences and the conditioning of the inputs.
///
/// `H[out][inp]` is in `output unit / input unit`. Per line the block is `n_out x n_in`,
/// stored column-major, blocks in frequency order.
#[derive(Debug, Clone, PartialEq)]
pub struct Frf {
    /// Line frequencies, Hz.
    pub freq: Vec<f64>,
    /// Input (drive) channel names.
    pub inputs: Vec<String>,
    /// Output (response) channel names.
    pub outputs: Vec<String>,
    h: Vec<Complex64>,
    /// Multiple coherence `gamma^2 = s_yx S_xx^-1 s_xy / S_yy` per output, `[out][line]`,
    /// in `[0, 1]` up to rounding (0 where `S_yy` is 0); estimator-independent.
    pub coherence: Vec<Vec<f64>>,
    /// Ordinary coherence `|S_xy|^2 / (S_xx S_yy)`, `[out][inp][line]`.
    pub ordinary_coherence: Vec<Vec<Vec<f64>>>,
    /// 2-norm condition number of the normalised `S_xx` per line (`inf` when singular;
    /// 1 for uncorrelated inputs of any levels); see the module documentation.
    pub condition: Vec<f64>,
    /// Number of Welch segments averaged (0 for an analytic FRF from [`Frf::from_parts`]).
    pub averages: usize,
    /// The estimator that made it (H1 for [`Frf::from_parts`]).
    pub estimator: Estimator,
}

impl Frf {
    /// An FRF from given blocks (analytic or test FRFs): one `n_out x n_in` block per
    /// line; coherences 1, condition numbers 1, `averages` 0.
    ///
    /// # Panics
    /// If `h_blocks.len() != freq.len()` or a block is not `outputs.len() x inputs.len()`.
    pub fn from_parts(
        freq: Vec<f64>,
        inputs: Vec<String>,
        outputs: Vec<String>,
        h_blocks: Vec<DMatrix<Complex64>>,
    ) -> Frf {
        let (ni, no, nl) = (inputs.len(), outputs.len(), freq.len());
        assert_eq!(
            h_blocks.len(),
            nl,
            "Frf::from_parts: {} blocks for {nl} frequency lines",
            h_blocks.len()
        );
        let mut h = Vec::with_capacity(nl * ni * no);
        for (l, b) in h_blocks.iter().enumerate() {
            assert_eq!(
                b.shape(),
                (no, ni),
                "Frf::from_parts: block {l} is {:?}, expected {no} outputs x {ni} inputs",
                b.shape()
            );
            h.extend_from_slice(b.as_slice());
        }
        Frf {
            freq,
            inputs,
            outputs,
            h,
            coherence: vec![vec![1.0; nl]; no],
            ordinary_coherence: vec![vec![vec![1.0; nl]; ni]; no],
            condition: vec![1.0; nl],
            averages: 0,
            estimator: Estimator::H1,
        }
    }

    /// Number of frequency lines.
    pub fn n_lines(&self) -> usize {
        self.freq.len()
    }

    /// Number of inputs.
    pub fn n_in(&self) -> usize {
        self.inputs.len()
    }

    /// Number of outputs.
    pub fn n_out(&self) -> usize {
        self.outputs.len()
    }

    /// `H[out][inp]` at `line`.
    pub fn h(&self, out: usize, inp: usize, line: usize) -> Complex64 {
        let (ni, no) = (self.n_in(), self.n_out());
        self.h[line * ni * no + inp * no + out]
    }

    /// `H[out][inp]` over all lines.
    pub fn h_of(&self, out: usize, inp: usize) -> Vec<Complex64> {
        (0..self.n_lines()).map(|l| self.h(out, inp, l)).collect()
    }

    /// The `n_out x n_in` FRF matrix at `line`.
    pub fn block(&self, line: usize) -> DMatrixView<'_, Complex64> {
        let (ni, no) = (self.n_in(), self.n_out());
        let n = ni * no;
        DMatrixView::from_slice(&self.h[line * n..(line + 1) * n], no, ni)
    }

    /// All blocks, flat (`n_lines * n_out * n_in`, column-major blocks).
    pub fn as_slice(&self) -> &[Complex64] {
        &self.h
    }

    /// Index of the line nearest to `f` Hz.
    pub fn line_of(&self, f: f64) -> usize {
        self.freq
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - f).abs().total_cmp(&(b.1 - f).abs()))
            .map_or(0, |(i, _)| i)
    }
}

/// FRF of `response` to `drive` (names from both), by Welch spectra and `est`.
///
/// Both records must have the same sample rate and length, else
/// [`SpectraError::SampleRateMismatch`] / [`SpectraError::LengthMismatch`].
pub fn estimate_frf(
    drive: &Signals,
    response: &Signals,
    cfg: &WelchConfig,
    est: Estimator,
) -> Result<Frf, SpectraError> {
    if drive.fs() != response.fs() {
        return Err(SpectraError::SampleRateMismatch {
            drive: drive.fs(),
            response: response.fs(),
        });
    }
    if drive.len() != response.len() {
        return Err(SpectraError::LengthMismatch {
            drive: drive.len(),
            response: response.len(),
        });
    }
    let x: Vec<&[f64]> = drive.data().iter().map(Vec::as_slice).collect();
    let y: Vec<&[f64]> = response.data().iter().map(Vec::as_slice).collect();
    let cs = cross_spectra_with(&x, &y, drive.fs(), cfg, est.syy_mode())?;
    frf_from_spectra(&cs, est, drive.names().to_vec(), response.names().to_vec())
}

/// Below this fraction of the most excited input's power (summed over the lines), an
/// input counts as never excited: rounding residue, such as a constant channel after
/// mean removal (about 1e-32 of its square), lies far below; a live input in other
/// units than the rest (mm against V) far above.
pub const DEAD_INPUT_FRACTION: f64 = 1e-20;

/// Refuses cross spectra with an input that is never excited: power (summed over the
/// lines) zero, or below [`DEAD_INPUT_FRACTION`] of the most excited input's. Such an
/// input gives an FRF column of zeros from a singular input matrix, a result that only
/// looks like one; every FRF of measured files is held to this (`twr frf`, Python).
/// The engine's identification is not: its SI drives are built to excite every
/// controlled DOF, and where a configuration starves one on purpose (the paper's
/// near-singular S_xx, `si.refine_zero_target_level = 0`) its report warns of the
/// conditioning instead.
pub fn refuse_dead_inputs(cs: &CrossSpectra, inputs: &[String]) -> Result<(), SpectraError> {
    let power: Vec<f64> = (0..cs.n_x)
        .map(|i| (0..cs.n_lines()).map(|l| cs.sxx_at(i, i, l).re).sum())
        .collect();
    let max = power.iter().fold(0.0f64, |m, &p| m.max(p));
    match power
        .iter()
        .position(|&p| p == 0.0 || p <= DEAD_INPUT_FRACTION * max)
    {
        Some(i) => Err(SpectraError::DeadInput {
            name: inputs.get(i).cloned().unwrap_or_else(|| format!("{i}")),
        }),
        None => Ok(()),
    }
}

/// Per-line results before assembly.
struct LineFrf {
    h: DMatrix<Complex64>,
    coherence: Vec<f64>,
    ordinary: Vec<f64>,
    /// Condition of the normalised `S_xx` (what is reported).
    cond_norm: f64,
}

/// FRF from cross spectra, with the input and output names (one per channel).
pub fn frf_from_spectra(
    cs: &CrossSpectra,
    est: Estimator,
    inputs: Vec<String>,
    outputs: Vec<String>,
) -> Result<Frf, SpectraError> {
    let (ni, no) = (cs.n_x, cs.n_y);
    if inputs.len() != ni {
        return Err(SpectraError::NameCount {
            what: "inputs",
            given: inputs.len(),
            expected: ni,
        });
    }
    if outputs.len() != no {
        return Err(SpectraError::NameCount {
            what: "outputs",
            given: outputs.len(),
            expected: no,
        });
    }
    if est == Estimator::Bla {
        return Err(SpectraError::NotWelch);
    }
    if est == Estimator::H2 && ni != no {
        return Err(SpectraError::NotSquare {
            n_in: ni,
            n_out: no,
        });
    }
    let lines: Vec<LineFrf> = (0..cs.n_lines())
        .into_par_iter()
        .map(|l| line_frf(cs, l, est))
        .collect();
    let nl = lines.len();
    let mut h = Vec::with_capacity(nl * ni * no);
    let mut coherence = vec![vec![0.0; nl]; no];
    let mut ordinary = vec![vec![vec![0.0; nl]; ni]; no];
    let mut condition = Vec::with_capacity(nl);
    for (l, r) in lines.iter().enumerate() {
        h.extend_from_slice(r.h.as_slice());
        for (o, (coh, ord)) in coherence.iter_mut().zip(ordinary.iter_mut()).enumerate() {
            coh[l] = r.coherence[o];
            for (i, oi) in ord.iter_mut().enumerate() {
                oi[l] = r.ordinary[o * ni + i];
            }
        }
        condition.push(r.cond_norm);
    }
    Ok(Frf {
        freq: cs.freq.clone(),
        inputs,
        outputs,
        h,
        coherence,
        ordinary_coherence: ordinary,
        condition,
        averages: cs.averages,
        estimator: est,
    })
}

/// `A^-1 B` for Hermitian PSD `A` of condition number `cond`: Cholesky when well
/// conditioned, else the minimum-norm pseudo-inverse solution (eigen-directions below
/// `1 / COND_LIMIT` of the largest eigenvalue dropped).
fn solve_psd(
    a: DMatrixView<'_, Complex64>,
    cond: f64,
    b: DMatrixView<'_, Complex64>,
) -> DMatrix<Complex64> {
    if cond <= COND_LIMIT {
        if let Some(x) = linalg::solve_hermitian(a, b) {
            return x;
        }
    }
    let (vals, vecs) = linalg::hermitian_eigen(a);
    let max = vals.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut vb = vecs.adjoint() * b;
    for (k, &lambda) in vals.iter().enumerate() {
        let g = if lambda > max / COND_LIMIT && lambda > 0.0 {
            1.0 / lambda
        } else {
            0.0
        };
        vb.row_mut(k).scale_mut(g);
    }
    vecs * vb
}

fn line_frf(cs: &CrossSpectra, l: usize, est: Estimator) -> LineFrf {
    let (ni, no) = (cs.n_x, cs.n_y);
    let sxx = cs.sxx(l);
    let sxy = cs.sxy(l);
    let cond = linalg::cond_from_eigenvalues(&linalg::hermitian_eigenvalues(sxx));
    // H1 solution X = S_xx^-1 S_xy (n_in x n_out): column o is row o of H1.
    let x = solve_psd(sxx, cond, sxy);
    let syy_diag: Vec<f64> = (0..no).map(|o| cs.syy_at(o, o, l).re).collect();
    let coherence = (0..no)
        .map(|o| {
            if syy_diag[o] > 0.0 {
                let num: f64 = (0..ni).map(|i| (sxy[(i, o)].conj() * x[(i, o)]).re).sum();
                num / syy_diag[o]
            } else {
                0.0
            }
        })
        .collect();
    let mut ordinary = vec![0.0; no * ni];
    for o in 0..no {
        for i in 0..ni {
            let d = sxx[(i, i)].re * syy_diag[o];
            ordinary[o * ni + i] = if d > 0.0 {
                sxy[(i, o)].norm_sqr() / d
            } else {
                0.0
            };
        }
    }
    let h = match est {
        // Bla is refused before any line is solved (frf_from_spectra).
        Estimator::H1 | Estimator::Bla => x.transpose(),
        Estimator::H2 => {
            // conj(H) = S_yy S_xy^-1  <=>  S_xy^T conj(H)^T = S_yy^T.
            let a = sxy.transpose();
            let b = cs.syy(l).transpose();
            let mt = if linalg::cond(a.as_view()) <= COND_LIMIT {
                linalg::solve(a.as_view(), b.as_view())
            } else {
                None
            }
            .unwrap_or_else(|| linalg::pinv_truncated(a.as_view(), 1.0 / COND_LIMIT) * &b);
            mt.adjoint()
        }
        Estimator::Hv => {
            let mut h = x.transpose();
            let mut g = DMatrix::<Complex64>::zeros(ni + 1, ni + 1);
            g.view_mut((0, 0), (ni, ni)).copy_from(&sxx);
            for o in 0..no {
                for i in 0..ni {
                    g[(i, ni)] = sxy[(i, o)];
                    g[(ni, i)] = sxy[(i, o)].conj();
                }
                g[(ni, ni)] = Complex64::new(syy_diag[o], 0.0);
                let (_, v) = linalg::hermitian_eigen(g.as_view());
                let last = v[(ni, 0)];
                if last.norm() > 1e-12 {
                    for i in 0..ni {
                        h[(o, i)] = -v[(i, 0)] / last;
                    }
                }
            }
            h
        }
    };
    LineFrf {
        h,
        coherence,
        ordinary,
        cond_norm: normalised_condition(sxx),
    }
}

/// The condition number of `D^-1/2 A D^-1/2` (`D` the diagonal of Hermitian PSD `A`):
/// `inf` when an input has no power or the normalised matrix is singular.
fn normalised_condition(a: DMatrixView<'_, Complex64>) -> f64 {
    let n = a.nrows();
    let d: Vec<f64> = (0..n).map(|i| a[(i, i)].re).collect();
    if d.iter().any(|&v| v.is_nan() || v <= 0.0) {
        return f64::INFINITY;
    }
    let s: Vec<f64> = d.iter().map(|v| 1.0 / v.sqrt()).collect();
    let m = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * (s[i] * s[j]));
    linalg::cond_from_eigenvalues(&linalg::hermitian_eigenvalues(m.as_view()))
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the formulas
mod tests {
    use super::*;
    use crate::spectra::Detrend;
    use crate::testing::normal_noise as noise;
    use crate::window::Window;
    use std::f64::consts::PI;

    /// Linear (non-circular) FIR filtering from zero initial state.
    fn fir(b: &[f64], x: &[f64]) -> Vec<f64> {
        (0..x.len())
            .map(|n| (0..b.len().min(n + 1)).map(|k| b[k] * x[n - k]).sum())
            .collect()
    }

    /// Frequency response of `B(z) / A(z)` (`a[0] = 1`) at `f` Hz.
    fn tf(b: &[f64], a: &[f64], f: f64, fs: f64) -> Complex64 {
        let z1 = Complex64::from_polar(1.0, -2.0 * PI * f / fs); // z^-1
        let poly = |c: &[f64]| {
            c.iter()
                .rev()
                .fold(Complex64::new(0.0, 0.0), |acc, v| acc * z1 + v)
        };
        poly(b) / poly(a)
    }

    /// Bendat & Piersol normalised random error of |H| for coherence `g2`, `nd` averages.
    fn random_error(g2: f64, nd: f64) -> f64 {
        ((1.0 - g2) / (2.0 * g2 * nd)).sqrt()
    }

    /// Effective number of independent averages for Hann with 50 % overlap
    /// (Welch: variance reduced by 1 + 2 c^2, c = 0.167).
    fn nd_hann_half(n_seg: usize) -> f64 {
        n_seg as f64 / (1.0 + 2.0 * 0.167f64.powi(2))
    }

    fn sig(fs: f64, names: &[&str], data: Vec<Vec<f64>>) -> Signals {
        Signals::from_channels(fs, names, data).unwrap()
    }

    /// The H1 estimate from unitless inputs `x` and outputs `y` at `fs` Hz.
    fn h1(
        fs: f64,
        x: (&[&str], Vec<Vec<f64>>),
        y: (&[&str], Vec<Vec<f64>>),
        cfg: &WelchConfig,
    ) -> Frf {
        estimate_frf(&sig(fs, x.0, x.1), &sig(fs, y.0, y.1), cfg, Estimator::H1).unwrap()
    }

    /// Checks `|H_est - H| / |H|` against the random error, line by line, as a
    /// statistic: every normalised error below 5 and the mean square near its
    /// expected value 2 (two real components, each of variance eps^2).
    fn check_within_random_error(
        frf: &Frf,
        out: usize,
        inp: usize,
        truth: impl Fn(f64) -> Complex64,
        nd: f64,
        lines: std::ops::Range<usize>,
    ) -> f64 {
        let mut ms = 0.0;
        let mut count = 0.0;
        for l in lines {
            let h = truth(frf.freq[l]);
            let g2 = frf.coherence[out][l];
            let eps = random_error(g2, nd);
            let z = (frf.h(out, inp, l) - h).norm() / h.norm() / eps;
            assert!(
                z < 5.0,
                "line {l} ({} Hz): error {} is {z} random errors (eps {eps}, g2 {g2})",
                frf.freq[l],
                (frf.h(out, inp, l) - h).norm() / h.norm()
            );
            ms += z * z;
            count += 1.0;
        }
        let ms = ms / count;
        eprintln!("normalised mean square error {ms}");
        assert!(
            (1.4..2.8).contains(&ms),
            "mean square normalised error {ms}, expected ~2"
        );
        ms
    }

    #[test]
    fn h1_of_fir_within_random_error() {
        let fs = 1024.0;
        let b = [0.5, 1.0, -0.3, 0.2];
        let n = 1024 * 128;
        let x = noise(n, 11);
        let clean = fir(&b, &x);
        let e = noise(n, 12);
        let y: Vec<f64> = clean.iter().zip(&e).map(|(c, e)| c + 0.4 * e).collect();
        let cfg = WelchConfig::with_block(512);
        let frf = h1(fs, (&["x"], vec![x]), (&["y"], vec![y]), &cfg);
        let nd = nd_hann_half(frf.averages);
        // Every line but DC and Nyquist (where the one-sided density has half the dof).
        check_within_random_error(&frf, 0, 0, |f| tf(&b, &[1.0], f, fs), nd, 1..256);
    }

    #[test]
    fn h1_of_iir_biquad_and_coherence_from_snr() {
        // Resonance at 100 Hz, damping 0.1, run by its difference equation.
        let fs = 1024.0;
        let (f0, zeta) = (100.0, 0.1);
        let w0 = 2.0 * PI * f0 / fs;
        let r = (-zeta * w0).exp();
        let a = [
            1.0,
            -2.0 * r * (w0 * (1.0 - zeta * zeta).sqrt()).cos(),
            r * r,
        ];
        let b = [0.05, 0.1, 0.05];
        let n = 1024 * 128;
        let x = noise(n, 21);
        let mut clean = vec![0.0; n];
        for t in 0..n {
            let mut v = 0.0;
            for k in 0..3 {
                if t >= k {
                    v += b[k] * x[t - k];
                }
            }
            for k in 1..3 {
                if t >= k {
                    v -= a[k] * clean[t - k];
                }
            }
            clean[t] = v;
        }
        let sn = 0.3;
        let e = noise(n, 22);
        let y: Vec<f64> = clean.iter().zip(&e).map(|(c, e)| c + sn * e).collect();
        let cfg = WelchConfig::with_block(1024);
        let frf = h1(fs, (&["x"], vec![x]), (&["y"], vec![y]), &cfg);
        let nd = nd_hann_half(frf.averages);
        // 20..300 Hz: where the output SNR is not so low that the relative error is
        // dominated by the tiny |H| of the stop band.
        let lines = frf.line_of(20.0)..frf.line_of(300.0);
        check_within_random_error(&frf, 0, 0, |f| tf(&b, &a, f, fs), nd, lines.clone());
        // Coherence: expected |H|^2 sx^2 / (|H|^2 sx^2 + sn^2) for white x (sx = 1) and
        // white output noise; its random error is sqrt(2) (1 - g2) / (|g| sqrt(nd)).
        let mut ms = 0.0;
        for l in lines.clone() {
            let h2 = tf(&b, &a, frf.freq[l], fs).norm_sqr();
            let want = h2 / (h2 + sn * sn);
            let got = frf.coherence[0][l];
            let eps = 2f64.sqrt() * (1.0 - want) / (want.sqrt() * nd.sqrt());
            let z = (got - want) / eps;
            assert!(
                z.abs() < 5.0,
                "line {l}: coherence {got} vs {want} ({z} errors)"
            );
            assert!((frf.ordinary_coherence[0][0][l] - got).abs() < 1e-12);
            ms += z * z;
        }
        ms /= lines.len() as f64;
        eprintln!("coherence normalised mean square error {ms}");
        assert!(
            (0.5..1.6).contains(&ms),
            "coherence mean square error {ms}, expected ~1"
        );
        // Noise lowers the coherence where |H| is small, not at the resonance.
        assert!(frf.coherence[0][frf.line_of(100.0)] > 0.95);
        assert!(frf.coherence[0][frf.line_of(400.0)] < 0.5);
    }

    #[test]
    fn noise_free_linear_data_coherence_one_and_h1_equals_h2() {
        let fs = 512.0;
        let b = [1.0, -0.5, 0.25];
        let n = 512 * 40;
        let x = noise(n, 31);
        let y = fir(&b, &x);
        let cfg = WelchConfig::with_block(512);
        let d = sig(fs, &["x"], vec![x]);
        let r = sig(fs, &["y"], vec![y]);
        let h1 = estimate_frf(&d, &r, &cfg, Estimator::H1).unwrap();
        let h2 = estimate_frf(&d, &r, &cfg, Estimator::H2).unwrap();
        let hv = estimate_frf(&d, &r, &cfg, Estimator::Hv).unwrap();
        for l in 1..h1.n_lines() - 1 {
            // Only the segment edges (2 samples of memory in 512) break linearity.
            assert!(
                h1.coherence[0][l] > 0.999,
                "line {l}: {}",
                h1.coherence[0][l]
            );
            let h = tf(&b, &[1.0], h1.freq[l], fs);
            assert!((h1.h(0, 0, l) - h2.h(0, 0, l)).norm() < 1e-3 * h.norm());
            assert!((h1.h(0, 0, l) - hv.h(0, 0, l)).norm() < 1e-3 * h.norm());
            // The edge transients act as a tiny uncorrelated output noise: H1 is within
            // its (tiny) random error of the truth.
            let eps = random_error(h1.coherence[0][l], nd_hann_half(h1.averages));
            assert!((h1.h(0, 0, l) - h).norm() < 5.0 * eps * h.norm() + 1e-12);
        }
    }

    /// Independent blocks, each a circular convolution: with a rectangular window and
    /// no overlap every segment obeys `Y = H X` exactly, so all estimators are exact.
    #[test]
    fn all_estimators_exact_on_blockwise_circular_mimo_data() {
        let (fs, block, nblk) = (256.0, 64, 40);
        // taps[out][inp]
        let taps = [
            [vec![1.0, 0.5], vec![0.2, -0.1, 0.05]],
            [vec![-0.3, 0.0, 0.4], vec![0.8]],
        ];
        let x: Vec<Vec<f64>> = (0..2).map(|i| noise(block * nblk, 40 + i)).collect();
        let mut y = vec![vec![0.0; block * nblk]; 2];
        for (o, yo) in y.iter_mut().enumerate() {
            for blk in 0..nblk {
                for t in 0..block {
                    let mut v = 0.0;
                    for (i, xi) in x.iter().enumerate() {
                        for (k, bk) in taps[o][i].iter().enumerate() {
                            v += bk * xi[blk * block + (t + block - k) % block];
                        }
                    }
                    yo[blk * block + t] = v;
                }
            }
        }
        let cfg = WelchConfig {
            block,
            overlap: 0.0,
            window: Window::Rectangular,
            detrend: Detrend::None,
        };
        let d = sig(fs, &["u1", "u2"], x);
        let r = sig(fs, &["y1", "y2"], y);
        for est in [Estimator::H1, Estimator::H2, Estimator::Hv] {
            let frf = estimate_frf(&d, &r, &cfg, est).unwrap();
            assert_eq!(frf.inputs, vec!["u1", "u2"]);
            assert_eq!(frf.outputs, vec!["y1", "y2"]);
            assert_eq!(frf.averages, nblk);
            for l in 0..frf.n_lines() {
                for o in 0..2 {
                    for i in 0..2 {
                        let h = tf(&taps[o][i], &[1.0], frf.freq[l], fs);
                        let got = frf.h(o, i, l);
                        assert!(
                            (got - h).norm() < 1e-9,
                            "{est} H[{o}][{i}] line {l}: {got} vs {h}"
                        );
                    }
                    assert!((frf.coherence[o][l] - 1.0).abs() < 1e-9);
                }
                assert!(frf.condition[l] < 1e3);
            }
        }
    }

    #[test]
    fn mimo_two_uncorrelated_inputs_recovers_both_columns() {
        let fs = 1024.0;
        let n = 1024 * 128;
        let x1 = noise(n, 51);
        let x2 = noise(n, 52);
        let b11 = [1.0, 0.3];
        let b12 = [0.0, -0.5, 0.2];
        let b21 = [0.4, 0.4];
        let b22 = [0.7, 0.0, 0.0, -0.2];
        let e1 = noise(n, 53);
        let e2 = noise(n, 54);
        let mk = |ba: &[f64], bb: &[f64], e: &[f64]| -> Vec<f64> {
            let (p, q) = (fir(ba, &x1), fir(bb, &x2));
            (0..n).map(|t| p[t] + q[t] + 0.3 * e[t]).collect()
        };
        let y1 = mk(&b11, &b12, &e1);
        let y2 = mk(&b21, &b22, &e2);
        let cfg = WelchConfig::with_block(512);
        let frf = h1(
            fs,
            (&["x1", "x2"], vec![x1.clone(), x2.clone()]),
            (&["y1", "y2"], vec![y1, y2]),
            &cfg,
        );
        // With q inputs the error uses nd - q degrees of freedom (Bendat & Piersol 7.4)
        // and the multiple coherence; each path is checked against the same statistic.
        let nd = nd_hann_half(frf.averages) - 2.0;
        let b = [[&b11[..], &b12[..]], [&b21[..], &b22[..]]];
        for o in 0..2 {
            for i in 0..2 {
                // Scale by |H_oi| vs the output: a path's relative error grows as its share
                // of the output shrinks, so compare the error to |H| of the whole row.
                let row = |f: f64| {
                    (tf(b[o][0], &[1.0], f, fs).norm_sqr() + tf(b[o][1], &[1.0], f, fs).norm_sqr())
                        .sqrt()
                };
                let mut worst: f64 = 0.0;
                for l in 1..frf.n_lines() - 1 {
                    let f = frf.freq[l];
                    let h = tf(b[o][i], &[1.0], f, fs);
                    let eps = random_error(frf.coherence[o][l], nd);
                    let z = (frf.h(o, i, l) - h).norm() / row(f) / eps;
                    worst = worst.max(z);
                }
                eprintln!("H[{o}][{i}] worst {worst}");
                assert!(worst < 5.0, "H[{o}][{i}]: worst {worst} random errors");
            }
        }
        // Uncorrelated inputs: S_xx well conditioned, inputs' mutual coherence small.
        let worst_cond = frf.condition.iter().cloned().fold(0.0, f64::max);
        assert!(worst_cond < 2.0, "condition {worst_cond}");
    }

    #[test]
    fn inputs_of_different_levels_are_not_ill_conditioned() {
        // Uncorrelated inputs 60 dB apart in power: S_xx's own condition is ~1e6, the
        // reported (normalised) one stays near 1 (sampling scatter of 40 averages).
        let fs = 256.0;
        let n = 256 * 40;
        let x1 = noise(n, 71);
        let x2: Vec<f64> = noise(n, 72).iter().map(|v| 1e-3 * v).collect();
        let y: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| a + 100.0 * b).collect();
        let frf = h1(
            fs,
            (&["a", "b"], vec![x1, x2]),
            (&["y"], vec![y]),
            &WelchConfig::with_block(256),
        );
        let worst = frf.condition.iter().cloned().fold(0.0, f64::max);
        assert!(worst < 3.0, "condition {worst}");
        assert!((frf.h(0, 1, 10) - Complex64::new(100.0, 0.0)).norm() < 1e-6);
    }

    #[test]
    fn correlated_inputs_show_in_the_condition_number() {
        let fs = 256.0;
        let n = 256 * 40;
        let x1 = noise(n, 61);
        let small = noise(n, 62);
        let x2: Vec<f64> = x1.iter().zip(&small).map(|(a, b)| a + 1e-3 * b).collect();
        let y: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| a - 0.5 * b).collect();
        let cfg = WelchConfig::with_block(256);
        let r = sig(fs, &["y"], vec![y.clone()]);
        let near = estimate_frf(
            &sig(fs, &["a", "b"], vec![x1.clone(), x2]),
            &r,
            &cfg,
            Estimator::H1,
        )
        .unwrap();
        // eigenvalues ~ 2 S and ~ 1e-6 S / 2: condition ~ 4e6.
        let med = {
            let mut c = near.condition.clone();
            c.sort_by(f64::total_cmp);
            c[c.len() / 2]
        };
        assert!(med > 1e5 && med < 1e8, "median condition {med}");
        // Still solvable: the exact system is recovered (no noise).
        assert!((near.h(0, 0, 10) - Complex64::new(1.0, 0.0)).norm() < 1e-6);
        // Identical inputs: singular S_xx, condition huge, pseudo-inverse answer finite
        // and it splits the gain 0.5 equally (minimum norm).
        let same = estimate_frf(
            &sig(fs, &["a", "b"], vec![x1.clone(), x1.clone()]),
            &sig(fs, &["y"], vec![x1.iter().map(|v| 0.5 * v).collect()]),
            &cfg,
            Estimator::H1,
        )
        .unwrap();
        for l in 0..same.n_lines() {
            assert!(
                same.condition[l] > COND_LIMIT,
                "line {l}: {}",
                same.condition[l]
            );
            for i in 0..2 {
                let h = same.h(0, i, l);
                assert!(
                    (h - Complex64::new(0.25, 0.0)).norm() < 1e-9,
                    "line {l}: {h}"
                );
            }
            assert!((same.coherence[0][l] - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn estimator_names() {
        assert_eq!("H1".parse::<Estimator>().unwrap(), Estimator::H1);
        assert_eq!("hv".parse::<Estimator>().unwrap(), Estimator::Hv);
        let e = "h3".parse::<Estimator>().unwrap_err();
        assert!(e.contains("'h3'") && e.contains("h1, h2, hv"), "{e}");
        assert_eq!(Estimator::H2.to_string(), "h2");
        // the BLA is named but not parsed: it is not made from Welch spectra
        assert_eq!(Estimator::Bla.to_string(), "bla");
        assert!("bla".parse::<Estimator>().is_err());
    }

    #[test]
    fn from_parts_layout() {
        let b0 = DMatrix::from_fn(3, 2, |r, c| Complex64::new(r as f64, c as f64));
        let b1 = b0.map(|v| v * 2.0);
        let f = Frf::from_parts(
            vec![0.0, 1.0],
            vec!["a".into(), "b".into()],
            vec!["p".into(), "q".into(), "r".into()],
            vec![b0.clone(), b1],
        );
        assert_eq!((f.n_in(), f.n_out(), f.n_lines()), (2, 3, 2));
        assert_eq!(f.h(2, 1, 0), Complex64::new(2.0, 1.0));
        assert_eq!(f.h(2, 1, 1), Complex64::new(4.0, 2.0));
        assert_eq!(f.block(0).into_owned(), b0);
        assert_eq!(f.coherence[2], vec![1.0, 1.0]);
        assert_eq!(f.line_of(0.9), 1);
    }

    #[test]
    fn frf_is_bit_identical_for_any_thread_count_and_from_a_stream() {
        use crate::spectra::CrossSpectraStream;
        let n = 256 * 60 + 77;
        let names = |p: &str, k: usize| (0..k).map(|i| format!("{p}{i}")).collect::<Vec<_>>();
        let x: Vec<Vec<f64>> = (0..2).map(|i| noise(n, 40 + i)).collect();
        let mut y: Vec<Vec<f64>> = (0..3).map(|o| noise(n, 50 + o)).collect();
        for (o, yo) in y.iter_mut().enumerate() {
            for t in 1..n {
                yo[t] = 0.1 * yo[t] + x[0][t] - 0.3 * (o as f64) * x[1][t - 1];
            }
        }
        let d = Signals::new(256.0, names("d", 2), vec![String::new(); 2], x.clone()).unwrap();
        let r = Signals::new(256.0, names("r", 3), vec![String::new(); 3], y.clone()).unwrap();
        let cfg = WelchConfig::with_block(256);
        for est in [Estimator::H1, Estimator::Hv] {
            let run = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| estimate_frf(&d, &r, &cfg, est).unwrap())
            };
            // Debug prints every float in its shortest round-trip form: equal text is
            // equal bits (and -0 differs from 0).
            let one = format!("{:?}", run(1));
            assert_eq!(one, format!("{:?}", run(2)), "{est}, 2 threads");
            assert_eq!(one, format!("{:?}", run(3)), "{est}, 3 threads");
            let mut st = CrossSpectraStream::new(2, 3, 256.0, &cfg, est.syy_mode()).unwrap();
            let mut i = 0;
            while i < n {
                let e = (i + 1000).min(n);
                let cx: Vec<&[f64]> = x.iter().map(|c| &c[i..e]).collect();
                let cy: Vec<&[f64]> = y.iter().map(|c| &c[i..e]).collect();
                st.push(&cx, &cy).unwrap();
                i = e;
            }
            let cs = st.finish().unwrap();
            let streamed = frf_from_spectra(&cs, est, names("d", 2), names("r", 3)).unwrap();
            assert_eq!(one, format!("{streamed:?}"), "{est} from a stream");
        }
    }

    #[test]
    fn mismatched_records_are_errors() {
        let d = Signals::from_channels(100.0, &["u"], vec![vec![0.0; 64]]).unwrap();
        let r = Signals::from_channels(200.0, &["y"], vec![vec![0.0; 64]]).unwrap();
        let e = estimate_frf(&d, &r, &WelchConfig::with_block(16), Estimator::H1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "drive sample rate 100 Hz differs from response sample rate 200 Hz"
        );
        let r2 = Signals::from_channels(100.0, &["y"], vec![vec![0.0; 63]]).unwrap();
        let e = estimate_frf(&d, &r2, &WelchConfig::with_block(16), Estimator::H1).unwrap_err();
        assert_eq!(e.to_string(), "drive has 64 samples but response has 63");
        let r3 = Signals::from_channels(100.0, &["y", "z"], vec![vec![0.0; 64]; 2]).unwrap();
        let e = estimate_frf(&d, &r3, &WelchConfig::with_block(16), Estimator::H2).unwrap_err();
        assert!(matches!(e, SpectraError::NotSquare { n_in: 1, n_out: 2 }));
        let e = estimate_frf(&d, &d, &WelchConfig::with_block(16), Estimator::Bla).unwrap_err();
        assert_eq!(e, SpectraError::NotWelch);
    }

    #[test]
    fn an_input_never_excited_is_refused_by_name() {
        let x: Vec<f64> = (0..256).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
        let d =
            Signals::from_channels(100.0, &["u", "dead"], vec![x.clone(), vec![0.0; 256]]).unwrap();
        let r = Signals::from_channels(100.0, &["y"], vec![x.clone()]).unwrap();
        let cfg = WelchConfig::with_block(32);
        let spectra = |d: &Signals, cfg: &WelchConfig| {
            let xs: Vec<&[f64]> = d.data().iter().map(Vec::as_slice).collect();
            let ys: Vec<&[f64]> = r.data().iter().map(Vec::as_slice).collect();
            cross_spectra_with(&xs, &ys, 100.0, cfg, SyyMode::Full).unwrap()
        };
        let e = refuse_dead_inputs(&spectra(&d, &cfg), d.names()).unwrap_err();
        assert!(
            matches!(&e, SpectraError::DeadInput { name } if name == "dead"),
            "{e}"
        );
        assert!(
            e.to_string().starts_with("input 'dead' is never excited"),
            "{e}"
        );
        // The estimate itself takes it (the engine's SI may leave a DOF unexcited on
        // purpose): a zero column.
        let h = estimate_frf(&d, &r, &cfg, Estimator::H1).unwrap();
        assert!((0..h.n_lines()).all(|l| h.h(0, 1, l).norm() == 0.0));
        // A constant input is excited at 0 Hz without detrending, and never with the
        // mean removed, whether the mean is exact in binary (1.0) or not (0.1).
        let mut mean = cfg;
        mean.detrend = Detrend::Mean;
        for c0 in [1.0, 0.1] {
            let c =
                Signals::from_channels(100.0, &["u", "c"], vec![x.clone(), vec![c0; 256]]).unwrap();
            assert!(refuse_dead_inputs(&spectra(&c, &cfg), c.names()).is_ok());
            let e = refuse_dead_inputs(&spectra(&c, &mean), c.names()).unwrap_err();
            assert!(
                matches!(&e, SpectraError::DeadInput { name } if name == "c"),
                "{c0}: {e}"
            );
        }
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use crate::testing::normal_noise as noise;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// H1 is linear in the outputs: H(x, a y1 + b y2) = a H(x, y1) + b H(x, y2); and
        /// scaling an input by c divides its column by c. Coherence is scale-free.
        #[test]
        fn h1_is_linear_in_outputs_and_inverse_in_inputs(
            seed in 0u64..1000, a in -3.0f64..3.0, b in -3.0f64..3.0, c in 0.1f64..10.0,
        ) {
            let n = 64 * 20;
            let x1 = noise(n, seed);
            let x2 = noise(n, seed + 1);
            let y1 = noise(n, seed + 2);
            let y2: Vec<f64> = noise(n, seed + 3).iter().zip(&x1).map(|(e, x)| e + x).collect();
            let ym: Vec<f64> = y1.iter().zip(&y2).map(|(p, q)| a * p + b * q).collect();
            let cx2: Vec<f64> = x2.iter().map(|v| c * v).collect();
            let cfg = WelchConfig::with_block(64);
            let s = |d: Vec<Vec<f64>>, r: Vec<Vec<f64>>| {
                let dn = Signals::from_channels(100.0, &["u", "v"], d).unwrap();
                let rn: Vec<String> = (0..r.len()).map(|i| format!("y{i}")).collect();
                let rn: Vec<&str> = rn.iter().map(String::as_str).collect();
                let rs = Signals::from_channels(100.0, &rn, r).unwrap();
                estimate_frf(&dn, &rs, &cfg, Estimator::H1).unwrap()
            };
            let f = s(vec![x1.clone(), x2.clone()], vec![y1, y2, ym.clone()]);
            let g = s(vec![x1, cx2], vec![ym]);
            for l in 0..f.n_lines() {
                for i in 0..2 {
                    let want = f.h(0, i, l) * a + f.h(1, i, l) * b;
                    let tol = 1e-9 * (1.0 + want.norm() + f.h(0, i, l).norm() + f.h(1, i, l).norm());
                    prop_assert!((f.h(2, i, l) - want).norm() <= tol);
                    let gi = if i == 1 { g.h(0, i, l) * c } else { g.h(0, i, l) };
                    prop_assert!((gi - f.h(2, i, l)).norm() <= tol);
                }
                prop_assert!((g.coherence[0][l] - f.coherence[2][l]).abs() <= 1e-9);
            }
        }
    }
}
