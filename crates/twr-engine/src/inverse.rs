//! The TWR inverse model: a regularised inverse of the FRF matrix per frequency line.
//!
//! Per line `k` the identified `H(f_k)` (`n_out x n_in`, responses from drives) is
//! inverted by truncated SVD (singular values below `rel_threshold * sigma_max` dropped)
//! or Tikhonov (`lambda = rel * sigma_max^2`), in whole form or block-diagonal form
//! (only the blocks of the given DOF groups are kept before inverting: one group per
//! DOF gives the decoupled 1x1 loops of the 2-stage algorithm). Outside the iteration
//! band the inverse is zero, with raised-cosine roll-offs at the band edges; where the
//! coherence of an output is below a threshold, the inverse's column for that output
//! can be scaled down (`coherence / threshold`).

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use twr_core::linalg::{pinv_tikhonov_rel, pinv_truncated, singular_values};

/// Regularisation of the per-line inverse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Regularisation {
    /// Truncated SVD: singular values at or below `rel_threshold * sigma_max` dropped.
    TruncatedSvd {
        /// Relative threshold (dimensionless), e.g. 0.01.
        rel_threshold: f64,
    },
    /// Tikhonov: `(H^H H + lambda I)^-1 H^H` with `lambda = rel * sigma_max^2`.
    Tikhonov {
        /// Relative regularisation (dimensionless), e.g. 1e-4.
        rel: f64,
    },
}

impl Default for Regularisation {
    fn default() -> Self {
        Regularisation::TruncatedSvd {
            rel_threshold: 0.01,
        }
    }
}

/// How the inverse model is built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InverseConfig {
    /// Regularisation per line.
    pub regularisation: Regularisation,
    /// Iteration band `[f_lo, f_hi]`, Hz: the inverse is zero outside. Keep it inside
    /// the SI band: only lines identified with drive energy are inverted.
    pub band: (f64, f64),
    /// Widths of the raised-cosine roll-offs inside the band edges, Hz: the weight rises
    /// from 0 at `f_lo` to 1 at `f_lo + rolloff.0` and falls from 1 at `f_hi -
    /// rolloff.1` to 0 at `f_hi`.
    pub rolloff: (f64, f64),
    /// Scale the inverse's column of output `o` by `min(1, coherence_o / threshold)`
    /// (multiple coherence, 0-1); `None` for no gain reduction.
    pub coherence_gain: Option<f64>,
    /// The inverse is interpolated (linearly, complex) onto a grid this many times finer
    /// than the FRF's before its impulse response is formed, so that the band-edge
    /// roll-offs span many lines and the kernel (this many FRF blocks long) holds their
    /// ringing: the applied inverse then matches the line values between lines too.
    pub oversample: usize,
    /// Fraction of each half of the inverse's impulse response faded out at its ends.
    pub kernel_taper: f64,
}

impl Default for InverseConfig {
    fn default() -> Self {
        Self {
            regularisation: Regularisation::default(),
            band: (0.5, 100.0),
            rolloff: (0.25, 20.0),
            coherence_gain: None,
            oversample: 4,
            kernel_taper: 0.125,
        }
    }
}

/// Band weight at `f` Hz: 0 outside `[lo, hi]` (and at DC), raised-cosine roll-offs of
/// widths `(w_lo, w_hi)` inside the edges, 1 between them.
pub fn band_weight(f: f64, (lo, hi): (f64, f64), (w_lo, w_hi): (f64, f64)) -> f64 {
    if f <= 0.0 || f < lo || f > hi {
        return 0.0;
    }
    let mut w = 1.0;
    if w_lo > 0.0 && f < lo + w_lo {
        w *= 0.5 - 0.5 * (PI * (f - lo) / w_lo).cos();
    }
    if w_hi > 0.0 && f > hi - w_hi {
        w *= 0.5 - 0.5 * (PI * (hi - f) / w_hi).cos();
    }
    w
}

/// The inverse lines (at `freq`, spacing `df`, from DC) interpolated linearly onto a grid
/// `factor` times finer (from DC to the same Nyquist) and multiplied by the band weight:
/// the inverse's band for every column, or `out_bands[o]` for the column of output `o`
/// (each response DOF corrected in its own band).
pub fn fine_lines(
    freq: &[f64],
    lines: &[DMatrix<Complex64>],
    factor: usize,
    cfg: &InverseConfig,
    out_bands: Option<&[(f64, f64)]>,
) -> Vec<DMatrix<Complex64>> {
    let factor = factor.max(1);
    let nl = lines.len();
    let df = if nl > 1 { freq[1] - freq[0] } else { 1.0 };
    let n_fine = (nl - 1) * factor + 1;
    let (rows, cols) = (lines[0].nrows(), lines[0].ncols());
    (0..n_fine)
        .map(|j| {
            let f = j as f64 * df / factor as f64;
            let weights: Vec<f64> = match out_bands {
                None => vec![band_weight(f, cfg.band, cfg.rolloff)],
                Some(b) => b
                    .iter()
                    .map(|&band| band_weight(f, band, cfg.rolloff))
                    .collect(),
            };
            if weights.iter().all(|&w| w == 0.0) {
                return DMatrix::zeros(rows, cols);
            }
            let (a, r) = (j / factor, j % factor);
            let m = if r == 0 || a + 1 >= nl {
                lines[a.min(nl - 1)].clone()
            } else {
                let t = r as f64 / factor as f64;
                &lines[a] * Complex64::new(1.0 - t, 0.0) + &lines[a + 1] * Complex64::new(t, 0.0)
            };
            match out_bands {
                None => m * Complex64::new(weights[0], 0.0),
                Some(_) => {
                    let mut m = m;
                    for (o, &w) in weights.iter().enumerate() {
                        m.column_mut(o).scale_mut(w);
                    }
                    m
                }
            }
        })
        .collect()
}

/// Regularised inverse of one matrix.
pub fn regularised_inverse(h: &DMatrix<Complex64>, reg: Regularisation) -> DMatrix<Complex64> {
    match reg {
        Regularisation::TruncatedSvd { rel_threshold } => {
            pinv_truncated(h.as_view(), rel_threshold)
        }
        Regularisation::Tikhonov { rel } => pinv_tikhonov_rel(h.as_view(), rel),
    }
}

/// One block of a block-diagonal inverse: the outputs (rows of `H`) and inputs
/// (columns) it couples, as indices.
pub type Block = (Vec<usize>, Vec<usize>);

/// Per-line inverse of `h[k]` (`n_out x n_in`, `n_out >= n_in`) at `freq[k]` Hz, giving
/// `n_in x n_out` matrices (drives from responses), zero outside the band (unweighted
/// inside: see [`fine_lines`] for the roll-offs).
///
/// - `weights[o]`: weight of output `o` in the least-squares sense: the inverse is
///   `pinv(W H) W` with `W = diag(weights)`, which for a square, well-conditioned `H` is
///   `H^-1` whatever the weights, and for `n_out > n_in` minimises the weighted error.
/// - `groups`: `None` for the whole inverse, or blocks (output and input indices) for
///   the block-diagonal inverse (each block regularised relative to the largest singular
///   value of the whole weighted matrix).
/// - `coherence[o][k]` is needed only with `coherence_gain`.
pub fn inverse_lines(
    freq: &[f64],
    h: &[DMatrix<Complex64>],
    coherence: Option<&[Vec<f64>]>,
    groups: Option<&[Block]>,
    weights: Option<&[f64]>,
    cfg: &InverseConfig,
) -> Vec<DMatrix<Complex64>> {
    freq.iter()
        .zip(h)
        .enumerate()
        .map(|(k, (&f, hk))| {
            let (n_out, n_in) = hk.shape();
            let mut inv = DMatrix::zeros(n_in, n_out);
            if f <= 0.0 || f < cfg.band.0 || f > cfg.band.1 {
                return inv;
            }
            let weighted;
            let hw = match weights {
                None => hk,
                Some(w) => {
                    let mut m = hk.clone();
                    for (o, &wo) in w.iter().enumerate() {
                        m.row_mut(o).scale_mut(wo);
                    }
                    weighted = m;
                    &weighted
                }
            };
            match groups {
                None => inv = regularised_inverse(hw, cfg.regularisation),
                Some(gs) => {
                    // Regularise every block relative to the whole matrix, so that a
                    // block that is negligible against the others (e.g. an FRF column
                    // that was never excited) is dropped, not inverted into huge gains.
                    let s_full = singular_values(hw.as_view())
                        .first()
                        .copied()
                        .unwrap_or(0.0);
                    for (g_out, g_in) in gs {
                        let sub = DMatrix::from_fn(g_out.len(), g_in.len(), |r, c| {
                            hw[(g_out[r], g_in[c])]
                        });
                        let s_sub = singular_values(sub.as_view())
                            .first()
                            .copied()
                            .unwrap_or(0.0);
                        let reg = match cfg.regularisation {
                            _ if s_sub <= 0.0 => None,
                            Regularisation::TruncatedSvd { rel_threshold } => {
                                Some(Regularisation::TruncatedSvd {
                                    rel_threshold: rel_threshold * s_full / s_sub,
                                })
                            }
                            Regularisation::Tikhonov { rel } => Some(Regularisation::Tikhonov {
                                rel: rel * (s_full / s_sub).powi(2),
                            }),
                        };
                        let Some(reg) = reg else { continue };
                        let si = regularised_inverse(&sub, reg);
                        for (r, &gi) in g_in.iter().enumerate() {
                            for (c, &go) in g_out.iter().enumerate() {
                                inv[(gi, go)] = si[(r, c)];
                            }
                        }
                    }
                }
            }
            if let Some(w) = weights {
                for (o, &wo) in w.iter().enumerate() {
                    inv.column_mut(o).scale_mut(wo);
                }
            }
            if let (Some(thr), Some(coh)) = (cfg.coherence_gain, coherence) {
                for (o, co) in coh.iter().enumerate().take(n_out) {
                    let g = (co[k] / thr).clamp(0.0, 1.0);
                    if g < 1.0 {
                        inv.column_mut(o).scale_mut(g);
                    }
                }
            }
            inv
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block-diagonal inverse of two 1 x 1 blocks (DOF 0, DOF 1), default settings.
    fn diagonal_blocks(freq: &[f64], h: &[DMatrix<Complex64>]) -> Vec<DMatrix<Complex64>> {
        let groups = vec![(vec![0], vec![0]), (vec![1], vec![1])];
        inverse_lines(
            freq,
            h,
            None,
            Some(&groups),
            None,
            &InverseConfig::default(),
        )
    }

    fn c(re: f64, im: f64) -> Complex64 {
        Complex64::new(re, im)
    }

    #[test]
    fn band_weight_is_one_inside_zero_outside_and_smooth() {
        let b = (1.0, 100.0);
        let r = (0.5, 20.0);
        assert_eq!(band_weight(0.0, b, r), 0.0);
        assert_eq!(band_weight(0.5, b, r), 0.0);
        assert_eq!(band_weight(1.0, b, r), 0.0);
        assert!((band_weight(1.25, b, r) - 0.5).abs() < 1e-12);
        assert_eq!(band_weight(1.25, b, (0.25, 20.0)), 1.0);
        assert_eq!(band_weight(1.5, b, r), 1.0);
        assert_eq!(band_weight(50.0, b, r), 1.0);
        assert_eq!(band_weight(80.0, b, r), 1.0);
        assert!((band_weight(90.0, b, r) - 0.5).abs() < 1e-12);
        assert_eq!(band_weight(100.0, b, r), 0.0);
        assert_eq!(band_weight(120.0, b, r), 0.0);
    }

    #[test]
    fn fine_lines_interpolate_and_weight() {
        let freq = vec![0.0, 1.0, 2.0, 3.0];
        let lines: Vec<_> = (0..4)
            .map(|k| DMatrix::from_element(1, 1, c(k as f64, 0.0)))
            .collect();
        let cfg = InverseConfig {
            band: (0.0, 3.0),
            rolloff: (0.0, 0.0),
            ..Default::default()
        };
        let f = fine_lines(&freq, &lines, 4, &cfg, None);
        assert_eq!(f.len(), 13);
        assert_eq!(f[0][(0, 0)], c(0.0, 0.0)); // DC is always zero
        assert!((f[5][(0, 0)].re - 1.25).abs() < 1e-12);
        assert!((f[12][(0, 0)].re - 3.0).abs() < 1e-12);
    }

    #[test]
    fn inverse_times_h_is_identity_where_well_conditioned() {
        let freq = vec![10.0, 20.0];
        let h = vec![
            DMatrix::from_row_slice(
                2,
                2,
                &[c(1.0, 0.2), c(0.1, 0.0), c(-0.05, 0.1), c(0.8, -0.3)],
            ),
            DMatrix::from_row_slice(2, 2, &[c(0.5, 0.5), c(0.0, 0.1), c(0.1, 0.0), c(1.2, 0.0)]),
        ];
        for reg in [
            Regularisation::TruncatedSvd {
                rel_threshold: 0.01,
            },
            Regularisation::Tikhonov { rel: 1e-8 },
        ] {
            let cfg = InverseConfig {
                regularisation: reg,
                ..Default::default()
            };
            let inv = inverse_lines(&freq, &h, None, None, None, &cfg);
            for (g, hk) in inv.iter().zip(&h) {
                let p = g * hk;
                let eye = DMatrix::<Complex64>::identity(2, 2);
                assert!((p - eye).norm() < 1e-6, "{reg:?}");
            }
        }
    }

    #[test]
    fn block_diagonal_inverse_ignores_cross_terms_and_band_zeroes() {
        let freq = vec![0.0, 10.0, 500.0];
        // (no weighting here: the band only zeroes lines outside it)
        let hk =
            DMatrix::from_row_slice(2, 2, &[c(2.0, 0.0), c(0.5, 0.0), c(0.3, 0.0), c(4.0, 0.0)]);
        let h = vec![hk.clone(), hk.clone(), hk];
        let inv = diagonal_blocks(&freq, &h);
        assert_eq!(inv[0].norm(), 0.0);
        assert_eq!(inv[2].norm(), 0.0);
        assert!((inv[1][(0, 0)] - c(0.5, 0.0)).norm() < 1e-12);
        assert!((inv[1][(1, 1)] - c(0.25, 0.0)).norm() < 1e-12);
        assert_eq!(inv[1][(0, 1)].norm(), 0.0);
        assert_eq!(inv[1][(1, 0)].norm(), 0.0);
    }

    #[test]
    fn a_negligible_block_is_dropped_not_inverted() {
        let freq = vec![10.0];
        // The P column was never excited: its block is 1e-9 of the Z block.
        let h = vec![DMatrix::from_row_slice(
            2,
            2,
            &[c(1.0, 0.0), c(0.0, 0.0), c(0.1, 0.0), c(1e-9, 0.0)],
        )];
        let inv = diagonal_blocks(&freq, &h);
        assert!((inv[0][(0, 0)] - c(1.0, 0.0)).norm() < 1e-12);
        assert_eq!(inv[0][(1, 1)], c(0.0, 0.0));
        let tik = InverseConfig {
            regularisation: Regularisation::Tikhonov { rel: 1e-4 },
            ..Default::default()
        };
        let groups = vec![(vec![0], vec![0]), (vec![1], vec![1])];
        let inv = inverse_lines(&freq, &h, None, Some(&groups), None, &tik);
        assert!(inv[0][(1, 1)].norm() < 1e-3, "{}", inv[0][(1, 1)]);
    }

    #[test]
    fn truncation_drops_the_weak_direction_and_coherence_lowers_gain() {
        let freq = vec![10.0];
        // Rank-deficient up to 1e-6: the truncated inverse must stay bounded.
        let h = vec![DMatrix::from_row_slice(
            2,
            2,
            &[c(1.0, 0.0), c(1.0, 0.0), c(1.0, 0.0), c(1.0 + 1e-6, 0.0)],
        )];
        let inv = inverse_lines(&freq, &h, None, None, None, &InverseConfig::default());
        assert!(inv[0].norm() < 1.0, "{}", inv[0]);
        let eye = vec![DMatrix::<Complex64>::identity(2, 2)];
        let coh = vec![vec![0.25], vec![1.0]];
        let cfg = InverseConfig {
            coherence_gain: Some(0.5),
            ..Default::default()
        };
        let inv = inverse_lines(&freq, &eye, Some(&coh), None, None, &cfg);
        assert!((inv[0][(0, 0)].re - 0.5).abs() < 1e-12);
        assert!((inv[0][(1, 1)].re - 1.0).abs() < 1e-12);
    }

    #[test]
    fn least_squares_inverse_of_a_tall_frf_solves_the_weighted_problem() {
        // Three responses of two drives: the weighted least-squares solution of
        // H x = e is (H^H W^2 H)^-1 H^H W^2 e.
        let freq = vec![10.0];
        let hk = DMatrix::from_row_slice(
            3,
            2,
            &[
                c(1.0, 0.1),
                c(0.2, 0.0),
                c(0.3, 0.0),
                c(0.9, -0.2),
                c(0.5, 0.5),
                c(0.1, 0.0),
            ],
        );
        let w = [1.0, 2.0, 0.5];
        let inv = inverse_lines(
            &freq,
            std::slice::from_ref(&hk),
            None,
            None,
            Some(&w),
            &InverseConfig::default(),
        );
        let wm = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
            3,
            w.iter().map(|&v| c(v * v, 0.0)),
        ));
        let normal = hk.adjoint() * &wm * &hk;
        let want = normal.try_inverse().unwrap() * hk.adjoint() * &wm;
        assert!(
            (&inv[0] - &want).norm() < 1e-12 * want.norm(),
            "{}\n{}",
            inv[0],
            want
        );
        // Unweighted square: weights do not change an exact inverse.
        let sq = DMatrix::from_row_slice(
            2,
            2,
            &[c(1.0, 0.2), c(0.1, 0.0), c(-0.05, 0.1), c(0.8, -0.3)],
        );
        let a = inverse_lines(
            &freq,
            std::slice::from_ref(&sq),
            None,
            None,
            None,
            &InverseConfig::default(),
        );
        let b = inverse_lines(
            &freq,
            &[sq],
            None,
            None,
            Some(&[3.0, 0.2]),
            &InverseConfig::default(),
        );
        assert!((&a[0] - &b[0]).norm() < 1e-12);
    }

    #[test]
    fn per_output_bands_weight_their_own_columns() {
        let freq = vec![0.0, 1.0, 2.0, 3.0];
        let lines: Vec<_> = (0..4)
            .map(|_| DMatrix::from_element(1, 2, c(1.0, 0.0)))
            .collect();
        let cfg = InverseConfig {
            band: (0.0, 3.0),
            rolloff: (0.0, 0.0),
            ..Default::default()
        };
        let f = fine_lines(&freq, &lines, 1, &cfg, Some(&[(0.5, 1.5), (0.5, 3.0)]));
        assert_eq!(f[1][(0, 0)], c(1.0, 0.0));
        assert_eq!(f[2][(0, 0)], c(0.0, 0.0));
        assert_eq!(f[2][(0, 1)], c(1.0, 0.0));
    }
}
