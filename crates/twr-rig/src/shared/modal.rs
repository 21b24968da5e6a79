//! Modes and poles of linear models, for every rig's analysis: eigenvalues by
//! twr-core's bounded QR iteration, eigenvectors, the spectral radius and the
//! serialisable [`Mode`] and [`Pole`] that `twr rig info` prints.

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One lightly damped mode: undamped natural frequency and damping ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// Undamped natural frequency |s| / (2 pi), Hz.
    pub freq_hz: f64,
    /// Damping ratio -Re(s) / |s|.
    pub damping_ratio: f64,
    /// Dominant motion: "Z" or "pitch" on the 2-DOF table (by the larger of |z| and
    /// |theta d/2| in the mode shape); a DOF or a specimen's part on the CUBE.
    pub dof: String,
}

impl Mode {
    /// The mode of the continuous eigenvalue `l` (rad/s), dominated by `dof`.
    pub(crate) fn of(l: Complex64, dof: &str) -> Mode {
        Mode {
            freq_hz: l.norm() / (2.0 * PI),
            damping_ratio: -l.re / l.norm(),
            dof: dof.to_string(),
        }
    }
}

/// One pole of a discrete model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pole {
    /// Discrete pole z (at the controller rate): real part.
    pub z_re: f64,
    /// Discrete pole: imaginary part.
    pub z_im: f64,
    /// |z|; the loop is stable when every |z| < 1.
    pub z_abs: f64,
    /// Equivalent continuous pole s = ln(z) / T: real part, 1/s.
    pub s_re: f64,
    /// Equivalent continuous pole: imaginary part, rad/s.
    pub s_im: f64,
    /// |s| / (2 pi), Hz.
    pub freq_hz: f64,
    /// -Re(s) / |s| (1 for a real pole on the left, negative when unstable).
    pub damping_ratio: f64,
}

/// How a pole whose s is not finite (z = 0, or NaN when the eigenvalues did not
/// converge) is written. The two forms are kept as each report has always printed
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Unbounded {
    /// s as computed (-inf for z = 0), the frequency infinite: the 2-DOF table.
    Infinite,
    /// Re(s) clamped to the most negative finite number, the frequency 0 (JSON has
    /// no infinity): the CUBE and state-space rigs.
    Clamped,
}

impl Pole {
    /// The pole `z` with its continuous equivalent `s` (the caller's ln(z) / T).
    pub(crate) fn new(z: Complex64, s: Complex64, unbounded: Unbounded) -> Pole {
        let sn = s.norm();
        let clamped = unbounded == Unbounded::Clamped;
        Pole {
            z_re: z.re,
            z_im: z.im,
            z_abs: z.norm(),
            s_re: if clamped && !s.re.is_finite() {
                f64::MIN
            } else {
                s.re
            },
            s_im: s.im,
            freq_hz: match (sn.is_finite(), clamped) {
                (true, _) => sn / (2.0 * PI),
                (false, false) => f64::INFINITY,
                (false, true) => 0.0,
            },
            damping_ratio: if sn > 0.0 && sn.is_finite() {
                -s.re / sn
            } else {
                1.0
            },
        }
    }

    /// The pole `z` of a model sampled at `fs` Hz, s = ln(z) fs, clamped.
    pub(crate) fn at_rate(z: Complex64, fs: f64) -> Pole {
        Pole::new(z, continuous(z, |l| l * fs), Unbounded::Clamped)
    }
}

/// The continuous equivalent `to_s(ln z)` of a discrete pole; -inf for z = 0.
pub(crate) fn continuous(z: Complex64, to_s: impl Fn(Complex64) -> Complex64) -> Complex64 {
    if z.norm() > 0.0 {
        to_s(z.ln())
    } else {
        Complex64::new(f64::NEG_INFINITY, 0.0)
    }
}

/// Sorts poles by |z| descending (a NaN, from eigenvalues that did not converge,
/// first).
pub(crate) fn sort_by_magnitude(poles: &mut [Pole]) {
    poles.sort_by(|a, b| b.z_abs.total_cmp(&a.z_abs));
}

/// Why a rig's poles are unknown.
pub(crate) const NO_POLES: &str =
    "the eigenvalues of its closed loop could not be computed (the QR iteration did not \
     converge); its stability is unknown, so it is treated as unstable";

/// Eigenvalues of a real square matrix by twr-core's bounded QR iteration (which
/// balances first: these matrices mix forces of 1e3 N with positions of 1e-3 m); when that
/// does not converge, a single NaN, so that every stability check downstream refuses
/// (a spectral radius of NaN is not below 1) instead of passing on no poles.
pub(crate) fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex64> {
    twr_core::linalg::eigenvalues(m).unwrap_or_else(|| vec![Complex64::new(f64::NAN, f64::NAN)])
}

/// The eigenvalues of a continuous state matrix that belong to oscillatory modes: one
/// of each complex pair (positive imaginary part), in the order found.
pub(crate) fn oscillatory_eigenvalues(a: &DMatrix<f64>) -> Vec<Complex64> {
    eigenvalues(a)
        .into_iter()
        .filter(|l| l.im > 1e-9 * l.norm().max(1.0))
        .collect()
}

/// An eigenvector of `a` for its eigenvalue `l`, by one step of inverse iteration.
pub(crate) fn eigenvector(a: &DMatrix<f64>, l: Complex64) -> Vec<Complex64> {
    let n = a.nrows();
    let shift = l * (1.0 + 1e-10);
    let m = DMatrix::<Complex64>::from_fn(n, n, |i, j| {
        let v = Complex64::new(a[(i, j)], 0.0);
        if i == j {
            v - shift
        } else {
            v
        }
    });
    let b = nalgebra::DVector::<Complex64>::from_fn(n, |i, _| Complex64::new(1.0 + i as f64, 0.5));
    match m.lu().solve(&b) {
        Some(v) => v.iter().copied().collect(),
        None => vec![Complex64::new(1.0, 0.0); n],
    }
}

/// The largest of `abs` (|z| of poles), NaN when any is NaN (`f64::max` would drop it).
pub(crate) fn spectral_radius(abs: impl Iterator<Item = f64>) -> f64 {
    abs.fold(0.0, |a, b| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    })
}

/// The stability bound of a closed loop: every |z| below 1 - 1e-12 (a pole within
/// round-off of the unit circle counts as unstable).
pub fn is_stable(spectral_radius: f64) -> bool {
    spectral_radius < 1.0 - 1e-12
}

/// The index and value of the largest of `values`, the first of equals; `(0, 0.0)`
/// when none is above 0 (the dominant coordinate of a mode shape's magnitudes).
pub(crate) fn dominant(values: impl Iterator<Item = f64>) -> (usize, f64) {
    values
        .enumerate()
        .fold((0, 0.0), |acc, (i, v)| if v > acc.1 { (i, v) } else { acc })
}
