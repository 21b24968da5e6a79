//! Small dense linear algebra for spectra, FRFs and the TWR inverse, hiding nalgebra.
//!
//! Everything here works on complex matrices of a few rows and columns (one per
//! frequency line), except [`expm`], which is real. Matrices are nalgebra's
//! column-major `DMatrix` / `DMatrixView`, so per-line blocks stored in flat `Vec`s
//! can be viewed without copying.

use nalgebra::{DMatrix, DMatrixView};
use num_complex::Complex64;

/// Complex double, the scalar of every spectrum and FRF.
pub type C64 = Complex64;

/// Solves `a x = b` by LU with partial pivoting; `None` when `a` is not square, the
/// shapes do not agree or `a` is exactly singular.
pub fn solve(a: DMatrixView<'_, C64>, b: DMatrixView<'_, C64>) -> Option<DMatrix<C64>> {
    if a.nrows() != a.ncols() || a.nrows() != b.nrows() {
        return None;
    }
    a.into_owned().lu().solve(&b.into_owned())
}

/// Solves `a x = b` for a Hermitian positive-definite `a` by Cholesky; `None` when
/// `a` is not (numerically) positive definite or the shapes do not agree.
pub fn solve_hermitian(a: DMatrixView<'_, C64>, b: DMatrixView<'_, C64>) -> Option<DMatrix<C64>> {
    if a.nrows() != a.ncols() || a.nrows() != b.nrows() {
        return None;
    }
    a.into_owned().cholesky().map(|c| c.solve(&b.into_owned()))
}

/// Eigen-decomposition of a Hermitian matrix (only its lower triangle is trusted by
/// nalgebra; pass a Hermitian one): real eigenvalues in ascending order and the
/// matching orthonormal eigenvectors as the columns of the returned matrix.
pub fn hermitian_eigen(a: DMatrixView<'_, C64>) -> (Vec<f64>, DMatrix<C64>) {
    let n = a.nrows();
    if n == 0 {
        return (Vec::new(), DMatrix::zeros(0, 0));
    }
    let e = a.into_owned().symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| e.eigenvalues[i].total_cmp(&e.eigenvalues[j]));
    let values = order.iter().map(|&i| e.eigenvalues[i]).collect();
    let vectors = DMatrix::from_fn(n, n, |r, c| e.eigenvectors[(r, order[c])]);
    (values, vectors)
}

/// Eigenvalues of a Hermitian matrix, ascending (cheaper than [`hermitian_eigen`]:
/// no eigenvectors).
pub fn hermitian_eigenvalues(a: DMatrixView<'_, C64>) -> Vec<f64> {
    if a.nrows() == 0 {
        return Vec::new();
    }
    let mut v: Vec<f64> = a
        .into_owned()
        .symmetric_eigenvalues()
        .iter()
        .copied()
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Singular values of `a`, in descending order.
pub fn singular_values(a: DMatrixView<'_, C64>) -> Vec<f64> {
    if a.nrows() == 0 || a.ncols() == 0 {
        return Vec::new();
    }
    let mut s: Vec<f64> = a
        .into_owned()
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    s
}

/// 2-norm condition number `sigma_max / sigma_min` of `a` (over its `min(rows, cols)`
/// singular values): 1 for an empty matrix, `inf` when `sigma_min` is 0, `NaN` if `a`
/// holds non-finite values.
pub fn cond(a: DMatrixView<'_, C64>) -> f64 {
    let s = singular_values(a);
    match (s.first(), s.last()) {
        (Some(&max), Some(&min)) => ratio(max, min),
        _ => 1.0,
    }
}

/// 2-norm condition number of a Hermitian matrix, `max |lambda| / min |lambda|`, from
/// its eigenvalues (cheaper than [`cond`], same value for a Hermitian matrix).
pub fn cond_hermitian(a: DMatrixView<'_, C64>) -> f64 {
    let (values, _) = hermitian_eigen(a);
    cond_from_eigenvalues(&values)
}

/// `max |lambda| / min |lambda|` (1 for none, `inf` when the smallest is 0).
pub fn cond_from_eigenvalues(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 1.0;
    }
    let max = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let min = values.iter().fold(f64::INFINITY, |m, v| m.min(v.abs()));
    ratio(max, min)
}

fn ratio(max: f64, min: f64) -> f64 {
    if max.is_nan() || min.is_nan() {
        f64::NAN
    } else if max == 0.0 {
        // The zero matrix: singular.
        f64::INFINITY
    } else {
        max / min
    }
}

/// Filters each singular value `s` of `a` (descending, `s_max` the first) into the
/// factor applied to it in the pseudo-inverse, and returns `V diag(f(s)) U^H`.
fn pinv_filtered(a: DMatrixView<'_, C64>, f: impl Fn(f64, f64) -> f64) -> DMatrix<C64> {
    let (m, n) = (a.nrows(), a.ncols());
    if m == 0 || n == 0 {
        return DMatrix::zeros(n, m);
    }
    let svd = a.into_owned().svd(true, true);
    let u = svd.u.expect("U was requested");
    let v_t = svd.v_t.expect("V^T was requested");
    let s = &svd.singular_values;
    let s_max = s.iter().fold(0.0f64, |acc, v| acc.max(*v));
    let k = s.len();
    // pinv = V diag(g) U^H = v_t^H diag(g) u^H, with n x k and k x m factors.
    let mut vg = v_t.adjoint(); // n x k
    for c in 0..k {
        let g = f(s[c], s_max);
        vg.column_mut(c).scale_mut(g);
    }
    vg * u.adjoint()
}

/// Truncated-SVD pseudo-inverse of `a` (`n x m` for an `m x n` input): singular values
/// at or below `rel_threshold * sigma_max` are dropped (treated as zero), the others
/// inverted. `rel_threshold = 0` keeps every non-zero singular value. A zero matrix
/// gives the zero matrix.
pub fn pinv_truncated(a: DMatrixView<'_, C64>, rel_threshold: f64) -> DMatrix<C64> {
    let rel = rel_threshold.max(0.0);
    pinv_filtered(a, |s, s_max| {
        if s > rel * s_max && s > 0.0 {
            1.0 / s
        } else {
            0.0
        }
    })
}

/// Tikhonov-regularised pseudo-inverse `(A^H A + lambda I)^-1 A^H = V diag(s / (s^2 +
/// lambda)) U^H`, with `lambda >= 0` in the units of `|A|^2` (absolute, not relative:
/// see [`pinv_tikhonov_rel`]). As `lambda -> 0` it tends to the Moore-Penrose inverse;
/// `lambda = 0` is that inverse (zero singular values stay zero).
pub fn pinv_tikhonov(a: DMatrixView<'_, C64>, lambda: f64) -> DMatrix<C64> {
    let lambda = lambda.max(0.0);
    pinv_filtered(a, |s, _| {
        let d = s * s + lambda;
        if d > 0.0 {
            s / d
        } else {
            0.0
        }
    })
}

/// [`pinv_tikhonov`] with `lambda = rel * sigma_max^2`, a scale-free regularisation.
pub fn pinv_tikhonov_rel(a: DMatrixView<'_, C64>, rel: f64) -> DMatrix<C64> {
    let rel = rel.max(0.0);
    pinv_filtered(a, |s, s_max| {
        let d = s * s + rel * s_max * s_max;
        if d > 0.0 {
            s / d
        } else {
            0.0
        }
    })
}

/// Matrix exponential `e^A` of a real square matrix (Pade approximation with scaling and
/// squaring), e.g. for the zero-order-hold discretisation of a state-space model.
///
/// # Panics
/// If `a` is not square.
pub fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    assert_eq!(a.nrows(), a.ncols(), "expm needs a square matrix");
    if a.nrows() == 0 {
        return a.clone();
    }
    a.exp()
}

/// Eigenvalues of a real square matrix, or `None` when the QR iteration does not
/// converge. nalgebra's own `complex_eigenvalues` iterates without a bound and never
/// returns on some structured matrices (measured: the 6-DOF table with a rigid payload,
/// whose symmetric modes repeat); here the Schur decomposition of the balanced matrix
/// gets `100 n` iterations, and on failure is retried on orthogonal similarity
/// transforms of it (same eigenvalues, structure broken up; seeded, so reproducible).
pub fn eigenvalues(a: &DMatrix<f64>) -> Option<Vec<C64>> {
    let n = a.nrows();
    if n != a.ncols() || a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if n == 0 {
        return Some(Vec::new());
    }
    let mut b = a.clone();
    nalgebra::linalg::balancing::balance_parlett_reinsch(&mut b);
    let schur = |m: DMatrix<f64>| nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 100 * n);
    if let Some(s) = schur(b.clone()) {
        return Some(s.complex_eigenvalues().iter().copied().collect());
    }
    (0..4u64).find_map(|seed| {
        let q = random_orthogonal(n, seed);
        schur(q.transpose() * &b * &q).map(|s| s.complex_eigenvalues().iter().copied().collect())
    })
}

/// An `n x n` orthogonal matrix: the Q of the QR decomposition of a seeded Gaussian one.
fn random_orthogonal(n: usize, seed: u64) -> DMatrix<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed_0e16 ^ seed);
    let g = DMatrix::<f64>::from_fn(n, n, |_, _| StandardNormal.sample(&mut rng));
    g.qr().q()
}

/// Largest absolute entry of `a - b` (for tests and diagnostics); `inf` on a shape
/// mismatch.
pub fn max_abs_diff(a: DMatrixView<'_, C64>, b: DMatrixView<'_, C64>) -> f64 {
    if a.shape() != b.shape() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b.iter())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).norm()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random(m: usize, n: usize, seed: u64) -> DMatrix<C64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        DMatrix::from_fn(m, n, |_, _| {
            C64::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
        })
    }

    #[test]
    fn eigenvalues_of_a_similarity_transform_of_known_ones() {
        // blocks with eigenvalues 0.9 +/- 0.3i, 0.5, -0.2 (a repeated pair twice), mixed
        // by a seeded orthogonal similarity: the same eigenvalues come back.
        let mut d = DMatrix::<f64>::zeros(6, 6);
        for k in [0, 2] {
            d[(k, k)] = 0.9;
            d[(k + 1, k + 1)] = 0.9;
            d[(k, k + 1)] = 0.3;
            d[(k + 1, k)] = -0.3;
        }
        d[(4, 4)] = 0.5;
        d[(5, 5)] = -0.2;
        let q = random_orthogonal(6, 3);
        let a = q.transpose() * &d * &q;
        let mut got = eigenvalues(&a).unwrap();
        let key = |x: &C64| ((x.re * 1e6).round(), x.im);
        got.sort_by(|x, y| key(x).partial_cmp(&key(y)).unwrap());
        let want = [
            C64::new(-0.2, 0.0),
            C64::new(0.5, 0.0),
            C64::new(0.9, -0.3),
            C64::new(0.9, -0.3),
            C64::new(0.9, 0.3),
            C64::new(0.9, 0.3),
        ];
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).norm() < 1e-7, "{g} vs {w}");
        }
        assert!(eigenvalues(&DMatrix::<f64>::zeros(2, 3)).is_none());
        let mut bad = DMatrix::<f64>::identity(2, 2);
        bad[(0, 1)] = f64::NAN;
        assert!(eigenvalues(&bad).is_none());
        assert_eq!(eigenvalues(&DMatrix::<f64>::zeros(0, 0)), Some(Vec::new()));
    }

    #[test]
    fn solve_and_solve_hermitian_agree() {
        let a = random(4, 4, 1);
        let h = a.adjoint() * &a + DMatrix::identity(4, 4) * C64::new(0.1, 0.0);
        let b = random(4, 2, 2);
        let x1 = solve(h.as_view(), b.as_view()).unwrap();
        let x2 = solve_hermitian(h.as_view(), b.as_view()).unwrap();
        assert!(max_abs_diff((&h * &x1).as_view(), b.as_view()) < 1e-12);
        assert!(max_abs_diff(x1.as_view(), x2.as_view()) < 1e-12);
        assert!(solve(random(3, 2, 3).as_view(), b.as_view()).is_none());
    }

    #[test]
    fn pinv_truncated_satisfies_penrose_on_rank_deficient() {
        // 5 x 4 of rank 2.
        let a = random(5, 2, 4) * random(2, 4, 5);
        let p = pinv_truncated(a.as_view(), 1e-10);
        assert_eq!(p.shape(), (4, 5));
        assert!(max_abs_diff((&a * &p * &a).as_view(), a.as_view()) < 1e-12);
        assert!(max_abs_diff((&p * &a * &p).as_view(), p.as_view()) < 1e-12);
        // A P and P A Hermitian.
        let ap = &a * &p;
        assert!(max_abs_diff(ap.as_view(), ap.adjoint().as_view()) < 1e-12);
        // Full-rank square: the inverse.
        let b = random(3, 3, 6);
        let pb = pinv_truncated(b.as_view(), 1e-12);
        assert!(max_abs_diff((&b * &pb).as_view(), DMatrix::identity(3, 3).as_view()) < 1e-12);
    }

    #[test]
    fn pinv_truncated_drops_small_singular_values() {
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            C64::new(1.0, 0.0),
            C64::new(1e-3, 0.0),
        ]));
        let p = pinv_truncated(d.as_view(), 1e-2);
        assert!((p[(0, 0)] - C64::new(1.0, 0.0)).norm() < 1e-14);
        assert_eq!(p[(1, 1)], C64::new(0.0, 0.0));
        let q = pinv_truncated(d.as_view(), 1e-4);
        assert!((q[(1, 1)] - C64::new(1e3, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn tikhonov_tends_to_pinv_and_shrinks() {
        let a = random(4, 3, 7);
        let p = pinv_truncated(a.as_view(), 0.0);
        let mut last = f64::INFINITY;
        for lambda in [1e-1, 1e-3, 1e-6, 1e-9] {
            let t = pinv_tikhonov(a.as_view(), lambda);
            let d = max_abs_diff(t.as_view(), p.as_view());
            assert!(d < last, "lambda {lambda}: {d} not below {last}");
            last = d;
        }
        assert!(last < 1e-7, "{last}");
        // Equal to (A^H A + lambda I)^-1 A^H.
        let lambda = 0.3;
        let ah = a.adjoint();
        let direct = (&ah * &a + DMatrix::identity(3, 3) * C64::new(lambda, 0.0))
            .try_inverse()
            .unwrap()
            * &ah;
        let t = pinv_tikhonov(a.as_view(), lambda);
        assert!(max_abs_diff(t.as_view(), direct.as_view()) < 1e-12);
        // Relative form: lambda = rel * s_max^2.
        let smax = singular_values(a.as_view())[0];
        let tr = pinv_tikhonov_rel(a.as_view(), 0.01);
        let ta = pinv_tikhonov(a.as_view(), 0.01 * smax * smax);
        assert!(max_abs_diff(tr.as_view(), ta.as_view()) < 1e-13);
        // Zero matrix -> zero.
        let z = pinv_tikhonov(DMatrix::<C64>::zeros(2, 2).as_view(), 0.0);
        assert!(z.iter().all(|v| *v == C64::new(0.0, 0.0)));
    }

    #[test]
    fn condition_numbers() {
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            C64::new(10.0, 0.0),
            C64::new(0.1, 0.0),
        ]));
        assert!((cond(d.as_view()) - 100.0).abs() < 1e-10);
        assert!((cond_hermitian(d.as_view()) - 100.0).abs() < 1e-10);
        let a = random(4, 4, 8);
        let h = &a * a.adjoint();
        let c1 = cond(h.as_view());
        let c2 = cond_hermitian(h.as_view());
        assert!((c1 - c2).abs() < 1e-8 * c1, "{c1} {c2}");
        assert_eq!(cond(DMatrix::<C64>::zeros(2, 2).as_view()), f64::INFINITY);
        assert_eq!(cond(DMatrix::<C64>::zeros(0, 0).as_view()), 1.0);
    }

    #[test]
    fn hermitian_eigen_sorted_and_reconstructs() {
        let a = random(3, 3, 9);
        let h = &a * a.adjoint();
        let (vals, vecs) = hermitian_eigen(h.as_view());
        assert!(vals.windows(2).all(|w| w[0] <= w[1]));
        let only = hermitian_eigenvalues(h.as_view());
        for (a, b) in only.iter().zip(&vals) {
            assert!((a - b).abs() < 1e-12 * vals[2]);
        }
        for (k, &lambda) in vals.iter().enumerate() {
            let v = vecs.column(k);
            let r = &h * v - v * C64::new(lambda, 0.0);
            assert!(r.norm() < 1e-12);
        }
    }

    #[test]
    fn expm_of_rotation_generator() {
        let t = 0.7f64;
        let a = DMatrix::from_row_slice(2, 2, &[0.0, -t, t, 0.0]);
        let e = expm(&a);
        let want = DMatrix::from_row_slice(2, 2, &[t.cos(), -t.sin(), t.sin(), t.cos()]);
        assert!((e - want).amax() < 1e-14);
        let d = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -2.0]);
        let ed = expm(&d);
        assert!((ed[(0, 0)] - 1f64.exp()).abs() < 1e-13);
        assert!((ed[(1, 1)] - (-2f64).exp()).abs() < 1e-14);
    }
}
