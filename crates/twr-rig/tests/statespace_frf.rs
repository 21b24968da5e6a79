//! The exact FRF of a state-space rig (`StateSpaceRig::frf`) against independent
//! references: a zero-order-hold mass-spring-damper whose discrete transfer function is
//! derived by hand below, a first-order discrete file, and scipy
//! (`tests/fixtures/statespace_frf_scipy.json`, made by
//! `scripts/make_statespace_frf_fixture.py`).

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::Deserialize;
use std::f64::consts::PI;
use twr_rig::statespace::cond_per_line;
use twr_rig::StateSpaceRig;

fn load(text: &str) -> StateSpaceRig {
    StateSpaceRig::from_table(text.parse().unwrap(), "test.toml").unwrap()
}

/// `x` as a TOML array of rows.
fn toml_matrix(x: &[Vec<f64>]) -> String {
    let rows: Vec<String> = x
        .iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|v| format!("{v:e}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// The ZOH-discretised unit-static-gain oscillator `w^2 / (s^2 + 2 zeta w s + w^2)`.
///
/// Its sampled step response is `1 - e^{-sigma t} (cos(w_d t) + (sigma / w_d)
/// sin(w_d t))` (sigma = zeta w, w_d = w sqrt(1 - zeta^2)). With r = e^{-sigma T},
/// theta = w_d T and the z-transforms of `r^k cos(k theta)` and `r^k sin(k theta)`,
/// the step response's transform is `z / (z - 1) - z (z - r cos theta + (sigma / w_d)
/// r sin theta) / (z^2 - 2 r cos theta z + r^2)`, and the ZOH transfer function is
/// `(1 - z^-1)` times it:
///
/// `H(z) = 1 - (z - 1)(z - r cos theta + (sigma / w_d) r sin theta)
///             / (z^2 - 2 r cos theta z + r^2)`.
fn zoh_oscillator(f_n: f64, zeta: f64, fs: f64, f: f64) -> Complex64 {
    let w = 2.0 * PI * f_n;
    let t = 1.0 / fs;
    let sigma = zeta * w;
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let (r, theta) = ((-sigma * t).exp(), wd * t);
    let z = Complex64::from_polar(1.0, 2.0 * PI * f / fs);
    let num = (z - 1.0) * (z - r * theta.cos() + sigma / wd * r * theta.sin());
    let den = z * z - 2.0 * r * theta.cos() * z + r * r;
    1.0 - num / den
}

fn relative(a: Complex64, b: Complex64) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn a_zoh_mass_spring_damper_has_its_derived_discrete_transfer_function() {
    let (f_n, zeta, fs) = (12.5, 0.02, 200.0);
    let w = 2.0 * PI * f_n;
    // states displacement and velocity; a unit-static-gain oscillator
    let text = format!(
        "time = \"continuous\"\nfs = {fs}\ninputs = [\"u\"]\noutputs = [\"y\"]\n\
         units_in = [\"m\"]\nunits_out = [\"m\"]\na = {}\nb = {}\nc = [[1.0, 0.0]]\n",
        toml_matrix(&[vec![0.0, 1.0], vec![-w * w, -2.0 * zeta * w]]),
        toml_matrix(&[vec![0.0], vec![w * w]])
    );
    let rig = load(&text);
    let mut freqs: Vec<f64> = (0..=400).map(|i| i as f64 * 0.25).collect(); // 0..100 Hz
    freqs.extend([f_n, f_n * (1.0 - zeta), f_n * (1.0 + zeta), 99.9]);
    let h = rig.frf(&freqs);
    let mut worst = 0.0_f64;
    for (f, hf) in freqs.iter().zip(&h) {
        assert_eq!(hf.shape(), (1, 1));
        let e = relative(hf[(0, 0)], zoh_oscillator(f_n, zeta, fs, *f));
        worst = worst.max(e);
    }
    eprintln!(
        "ZOH oscillator: worst relative error {worst:e} over {} lines",
        freqs.len()
    );
    assert!(worst < 1e-10, "worst relative error {worst:e}");
    // at the resonance the gain is about 1 / (2 zeta) = 25, and the DC gain is 1
    let peak = rig.frf(&[f_n])[0][(0, 0)].norm();
    assert!((peak - 25.0).abs() < 0.5, "{peak}");
    assert!((rig.frf(&[0.0])[0][(0, 0)] - 1.0).norm() < 1e-12);
    // periodic in f with period fs, conjugate-symmetric about 0
    let a = rig.frf(&[7.0, 7.0 + fs, -7.0]);
    assert!(relative(a[1][(0, 0)], a[0][(0, 0)]) < 1e-10);
    assert!(relative(a[2][(0, 0)], a[0][(0, 0)].conj()) < 1e-12);
}

#[test]
fn a_discrete_file_has_its_transfer_function_with_feed_through() {
    // x[k+1] = 0.9 x[k] + 0.5 u, y = 2 x + 0.25 u: H(z) = 1 / (z - 0.9) + 0.25
    let rig = load(
        "time = \"discrete\"\nfs = 50.0\ninputs = [\"u\"]\noutputs = [\"y\"]\n\
         units_in = [\"V\"]\nunits_out = [\"m\"]\na = [[0.9]]\nb = [[0.5]]\nc = [[2.0]]\n\
         d = [[0.25]]\n",
    );
    for f in [0.0, 1.0, 3.3, 12.5, 24.9, 25.0] {
        let z = Complex64::from_polar(1.0, 2.0 * PI * f / 50.0);
        let want = 1.0 / (z - 0.9) + 0.25;
        let got = rig.frf(&[f])[0][(0, 0)];
        assert!(relative(got, want) < 1e-14, "{f} Hz: {got} vs {want}");
    }
}

#[derive(Deserialize)]
struct Fixture {
    fs: f64,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    d: Vec<Vec<f64>>,
    ad: Vec<Vec<f64>>,
    bd: Vec<Vec<f64>>,
    freqs_hz: Vec<f64>,
    h_re: Vec<Vec<Vec<f64>>>,
    h_im: Vec<Vec<Vec<f64>>>,
}

fn dense(rows: &[Vec<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), rows[0].len(), |r, c| rows[r][c])
}

fn fixture() -> Fixture {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/statespace_frf_scipy.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_mimo_rig_matches_scipy_cont2discrete_and_its_discrete_frf() {
    let fx = fixture();
    let text = format!(
        "time = \"continuous\"\nfs = {}\ninputs = [\"u1\", \"u2\", \"u3\"]\n\
         outputs = [\"y1\", \"y2\", \"y3\", \"y4\"]\nunits_in = [\"m\", \"m\", \"m\"]\n\
         units_out = [\"m\", \"m\", \"m\", \"m\"]\na = {}\nb = {}\nc = {}\nd = {}\n",
        fx.fs,
        toml_matrix(&fx.a),
        toml_matrix(&fx.b),
        toml_matrix(&fx.c),
        toml_matrix(&fx.d)
    );
    let rig = load(&text);
    let (ad, bd, _, _) = rig.discrete();
    let (ad_ref, bd_ref) = (dense(&fx.ad), dense(&fx.bd));
    let e_a = (ad - &ad_ref).amax() / ad_ref.amax();
    let e_b = (bd - &bd_ref).amax() / bd_ref.amax();
    assert!(e_a < 1e-12 && e_b < 1e-12, "A_d {e_a:e}, B_d {e_b:e}");
    let h = rig.frf(&fx.freqs_hz);
    let mut worst = 0.0_f64;
    for (l, hf) in h.iter().enumerate() {
        let want = DMatrix::from_fn(4, 3, |r, c| {
            Complex64::new(fx.h_re[l][r][c], fx.h_im[l][r][c])
        });
        assert_eq!(hf.shape(), (4, 3));
        // Frobenius norm of the error relative to the line's
        worst = worst.max((hf - &want).norm() / want.norm());
    }
    eprintln!("scipy: A_d {e_a:e}, B_d {e_b:e}, worst relative line error {worst:e}");
    assert!(worst < 1e-10, "worst relative line error {worst:e}");
    // and on the lines the fixture holds, conditioning is finite (full column rank)
    assert!(cond_per_line(&h).iter().all(|c| c.is_finite() && *c >= 1.0));
}

#[test]
fn the_condition_number_per_line_is_sigma_max_over_sigma_min() {
    let c = |v: f64| Complex64::new(v, 0.0);
    let lines = vec![
        DMatrix::from_row_slice(2, 2, &[c(1.0), c(0.0), c(0.0), c(1e-3)]),
        DMatrix::from_row_slice(3, 2, &[c(2.0), c(0.0), c(0.0), c(0.5), c(0.0), c(0.0)]),
        // rank one: the second column is twice the first
        DMatrix::from_row_slice(2, 2, &[c(1.0), c(2.0), c(3.0), c(6.0)]),
        // unitary times 7: condition 1
        DMatrix::from_row_slice(
            2,
            2,
            &[
                Complex64::new(0.0, 7.0),
                c(0.0),
                c(0.0),
                Complex64::new(7.0, 0.0),
            ],
        ),
    ];
    let k = cond_per_line(&lines);
    assert!((k[0] - 1e3).abs() < 1e-9, "{}", k[0]);
    assert!((k[1] - 4.0).abs() < 1e-12, "{}", k[1]);
    assert!(k[2] > 1e14, "{}", k[2]);
    assert!((k[3] - 1.0).abs() < 1e-12, "{}", k[3]);
}
