//! Exact discretisation of linear time-invariant models, for every rig's plant.

use nalgebra::{DMatrix, SMatrix};

/// Exact zero-order-hold discretisation over `h` seconds: (Phi, Gamma) with
/// x(t + h) = Phi x(t) + Gamma w for w held constant, from the matrix exponential of
/// the augmented matrix [[A, B], [0, 0]] h.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Copies a dynamic matrix into a fixed-size one (the sizes must agree).
pub fn to_static<const R: usize, const C: usize>(m: &DMatrix<f64>) -> SMatrix<f64, R, C> {
    SMatrix::<f64, R, C>::from_fn(|i, j| m[(i, j)])
}
