//! twr's windows and Welch spectra against scipy.signal (`get_window`, `csd`, `welch`,
//! `coherence`) on the fixed data set in `tests/fixtures/spectra_scipy.json`, made by
//! `scripts/make_spectra_fixture.py`.
//!
//! Agreement is measured per spectrum with a norm-relative error,
//! `||S_twr - S_scipy||_2 / ||S_scipy||_2` over the frequency lines, and must be below
//! 1e-9. A norm-relative measure (rather than line by line) is used because single lines
//! can be near zero — a cross spectrum between weakly related channels, the DC line
//! after mean removal — where a relative error per line compares rounding noise with
//! rounding noise. For coherence the DC line is left out when the mean is removed: both
//! auto spectra there are rounding noise (with the rectangular window exactly so) and
//! their ratio is meaningless in either program.

mod common;

use std::str::FromStr;

use common::{fixture, floats};
use num_complex::Complex64;
use serde_json::Value;
use twr_core::spectra::{
    cross_spectra, psd_matrix, CrossSpectraStream, Detrend, PsdStream, SyyMode, WelchConfig,
};
use twr_core::window::Window;

const TOL: f64 = 1e-9;

fn norm_rel(got: &[Complex64], want: &[Complex64]) -> f64 {
    assert_eq!(got.len(), want.len(), "length");
    let num: f64 = got.iter().zip(want).map(|(a, b)| (a - b).norm_sqr()).sum();
    let den: f64 = want.iter().map(|b| b.norm_sqr()).sum();
    (num / den).sqrt()
}

fn real(v: &[f64]) -> Vec<Complex64> {
    v.iter().map(|&r| Complex64::new(r, 0.0)).collect()
}

/// The Welch configuration of a fixture case, and its overlap in samples as scipy's
/// `noverlap`.
fn welch_config(case: &Value) -> (WelchConfig, usize) {
    let block = case["block"].as_u64().unwrap() as usize;
    let noverlap = case["noverlap"].as_u64().unwrap() as usize;
    let cfg = WelchConfig {
        block,
        overlap: noverlap as f64 / block as f64,
        window: Window::from_str(case["window"].as_str().unwrap()).unwrap(),
        detrend: match case["detrend"].as_str().unwrap() {
            "mean" => Detrend::Mean,
            _ => Detrend::None,
        },
    };
    (cfg, noverlap)
}

/// The channel pair `(i, j)` of a fixture spectrum.
fn pair(c: &Value) -> (usize, usize) {
    (
        c["i"].as_u64().unwrap() as usize,
        c["j"].as_u64().unwrap() as usize,
    )
}

/// scipy's cross spectrum of a fixture entry.
fn csd(c: &Value) -> Vec<Complex64> {
    floats(&c["re"])
        .into_iter()
        .zip(floats(&c["im"]))
        .map(|(r, m)| Complex64::new(r, m))
        .collect()
}

#[test]
fn windows_match_scipy_get_window() {
    let fx = fixture("spectra_scipy.json");
    let mut worst: f64 = 0.0;
    for w in fx["windows"].as_array().unwrap() {
        let name = w["window"].as_str().unwrap();
        let n = w["n"].as_u64().unwrap() as usize;
        let want = floats(&w["w"]);
        let got = Window::from_str(name).unwrap().coefficients(n);
        assert_eq!(got.len(), want.len(), "{name} n={n}");
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            let d = (a - b).abs();
            worst = worst.max(d);
            assert!(d < 1e-14, "{name} n={n} k={k}: {a} vs scipy {b}");
        }
    }
    eprintln!("windows: worst absolute difference {worst:e}");
}

#[test]
fn welch_csd_and_coherence_match_scipy() {
    let fx = fixture("spectra_scipy.json");
    let fs = fx["fs"].as_f64().unwrap();
    let x: Vec<Vec<f64>> = fx["x"].as_array().unwrap().iter().map(floats).collect();
    let refs: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
    let mut worst = (0.0f64, String::new());
    let mut note = |e: f64, what: String| {
        assert!(e < TOL, "{what}: norm-relative error {e:e}");
        if e > worst.0 {
            worst = (e, what);
        }
    };
    for case in fx["cases"].as_array().unwrap() {
        let (cfg, noverlap) = welch_config(case);
        assert_eq!(cfg.noverlap(), noverlap, "overlap fraction round trip");
        let (window, block, detrend) = (cfg.window, cfg.block, cfg.detrend);
        let label = format!("{window} block {block} noverlap {noverlap} detrend {detrend:?}");

        // All three channels as inputs and as outputs: S_xx, S_xy and S_yy all checked.
        let cs = cross_spectra(&refs, &refs, fs, &cfg).unwrap();
        let freq = floats(&case["freq"]);
        assert_eq!(cs.freq.len(), freq.len(), "{label}: lines");
        for (a, b) in cs.freq.iter().zip(&freq) {
            assert!((a - b).abs() <= 1e-12 * fs, "{label}: freq {a} vs {b}");
        }
        for c in case["csd"].as_array().unwrap() {
            let ((i, j), want) = (pair(c), csd(c));
            let n = cs.n_lines();
            let sxy: Vec<Complex64> = (0..n).map(|l| cs.sxy_at(i, j, l)).collect();
            let sxx: Vec<Complex64> = (0..n).map(|l| cs.sxx_at(i, j, l)).collect();
            let syy: Vec<Complex64> = (0..n).map(|l| cs.syy_at(i, j, l)).collect();
            // The Hermitian partner: S_ji = conj(S_ij).
            let sji: Vec<Complex64> = (0..n).map(|l| cs.sxy_at(j, i, l).conj()).collect();
            note(norm_rel(&sxy, &want), format!("{label}: S_xy[{i}][{j}]"));
            note(norm_rel(&sxx, &want), format!("{label}: S_xx[{i}][{j}]"));
            note(norm_rel(&syy, &want), format!("{label}: S_yy[{i}][{j}]"));
            note(
                norm_rel(&sji, &want),
                format!("{label}: conj S_xy[{j}][{i}]"),
            );
        }
        let (_, p) = psd_matrix(&refs, fs, &cfg).unwrap();
        for w in case["welch"].as_array().unwrap() {
            let i = w["i"].as_u64().unwrap() as usize;
            let want = floats(&w["psd"]);
            note(
                norm_rel(&real(&p[i]), &real(&want)),
                format!("{label}: welch[{i}]"),
            );
            note(
                norm_rel(&real(&cs.psd_x(i)), &real(&want)),
                format!("{label}: S_xx[{i}][{i}]"),
            );
        }
        let skip = usize::from(detrend == Detrend::Mean);
        for c in case["coherence"].as_array().unwrap() {
            let (i, j) = pair(c);
            let want = floats(&c["c"]);
            let got = cs.coherence_xy(i, j);
            note(
                norm_rel(&real(&got[skip..]), &real(&want[skip..])),
                format!("{label}: coherence[{i}][{j}]"),
            );
        }
        assert!(cs.averages >= 1);
    }
    eprintln!(
        "worst norm-relative error against scipy: {:e} ({})",
        worst.0, worst.1
    );
}

/// The fixture's data fed in chunks of 37 samples (segments straddle every chunk
/// boundary): scipy's values to the same tolerance, and the in-memory result bit for bit.
#[test]
fn streamed_welch_matches_scipy_and_the_in_memory_result() {
    let fx = fixture("spectra_scipy.json");
    let fs = fx["fs"].as_f64().unwrap();
    let x: Vec<Vec<f64>> = fx["x"].as_array().unwrap().iter().map(floats).collect();
    let refs: Vec<&[f64]> = x.iter().map(Vec::as_slice).collect();
    let len = refs[0].len();
    let mut worst = 0.0f64;
    for case in fx["cases"].as_array().unwrap() {
        let (cfg, _) = welch_config(case);
        let mut st = CrossSpectraStream::new(3, 3, fs, &cfg, SyyMode::Full).unwrap();
        let mut ps = PsdStream::new(3, fs, &cfg).unwrap();
        for start in (0..len).step_by(37) {
            let c: Vec<&[f64]> = refs
                .iter()
                .map(|ch| &ch[start..(start + 37).min(len)])
                .collect();
            st.push(&c, &c).unwrap();
            ps.push(&c).unwrap();
        }
        let cs = st.finish().unwrap();
        let whole = cross_spectra(&refs, &refs, fs, &cfg).unwrap();
        // No NaN in full mode: equality of every f64 is equality of the bits here.
        assert!(cs == whole, "{cfg:?}: stream differs from memory");
        let (_, p) = ps.finish().unwrap();
        let (_, pw) = psd_matrix(&refs, fs, &cfg).unwrap();
        assert!(p == pw, "{cfg:?}: PSD stream differs from memory");
        for c in case["csd"].as_array().unwrap() {
            let ((i, j), want) = (pair(c), csd(c));
            let got: Vec<Complex64> = (0..cs.n_lines()).map(|l| cs.sxy_at(i, j, l)).collect();
            let e = norm_rel(&got, &want);
            assert!(e < TOL, "{cfg:?} S_xy[{i}][{j}]: {e:e}");
            worst = worst.max(e);
        }
        for w in case["welch"].as_array().unwrap() {
            let i = w["i"].as_u64().unwrap() as usize;
            let e = norm_rel(&real(&p[i]), &real(&floats(&w["psd"])));
            assert!(e < TOL, "{cfg:?} welch[{i}]: {e:e}");
            worst = worst.max(e);
        }
    }
    eprintln!("streamed: worst norm-relative error against scipy {worst:e}");
}
