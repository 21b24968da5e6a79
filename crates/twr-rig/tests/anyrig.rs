//! The anyrig family (issue 26): the two named rigs have the properties of their
//! description, every rig is reproducible from its seed bit for bit, the case list
//! covers the family with stable ids and the conditioning it promises, and a rig
//! written as a rig file, loaded back and played answers a steady sine exactly as
//! its exact FRF says.

mod common;

use common::fnv;
use nalgebra::DMatrix;
use num_complex::Complex64;
use std::f64::consts::PI;
use std::sync::OnceLock;
use twr_core::{Rig, Signals};
use twr_rig::anyrig::{
    anyrig_case, anyrig_case_ids, anyrig_cases, band_lines, cond_summary, AnyRigCase, AnyRigError,
    AnyRigSpec, ModalModel, ANYRIG_BAND_HZ, CASE_COND_RANGE,
};
use twr_rig::statespace::cond_per_line;
use twr_rig::{Overrides, RigModel, StateSpaceRig};

fn rig_of(spec: &AnyRigSpec) -> StateSpaceRig {
    spec.rig("anyrig test").unwrap()
}

/// Natural frequencies (Hz) and damping ratios of the rig's discrete poles, one per
/// conjugate pair, ascending.
fn modes_from_poles(rig: &StateSpaceRig) -> Vec<(f64, f64)> {
    let mut m: Vec<(f64, f64)> = rig
        .info()
        .poles
        .iter()
        .filter(|p| p.z_im > 0.0)
        .map(|p| (p.freq_hz, p.damping_ratio))
        .collect();
    m.sort_by(|a, b| a.0.total_cmp(&b.0));
    m
}

fn largest_singular_value(rows: &[Vec<f64>]) -> f64 {
    let g = DMatrix::from_fn(rows.len(), rows[0].len(), |r, c| rows[r][c]);
    g.singular_values().max()
}

/// The properties of a named rig its description states, from the rig as it plays.
fn assert_described(spec: &AnyRigSpec, n: usize, m: usize, k: usize, band: [f64; 2]) {
    let rig = rig_of(spec);
    assert_eq!(rig.drive_channels().len(), n);
    assert_eq!(rig.observed_channels().len(), m);
    let modes = modes_from_poles(&rig);
    assert_eq!(modes.len(), k, "{modes:?}");
    assert!((modes[0].0 - band[0]).abs() < 1e-9, "{modes:?}");
    assert!((modes[k - 1].0 - band[1]).abs() < 1e-9, "{modes:?}");
    for &(f, z) in &modes {
        assert!(f >= band[0] - 1e-9 && f <= band[1] + 1e-9, "{f} Hz");
        assert!((z - 0.03).abs() < 1e-9, "damping {z} at {f} Hz");
    }
    let info = rig.info();
    assert!(info.stable);
    // the static gain's largest singular value is 1 (displacement in, displacement out)
    let top = largest_singular_value(&info.dc_gain.unwrap());
    assert!((top - 1.0).abs() < 1e-9, "static gain {top}");
    // full column rank on every line from 0.25 Hz to 200 Hz
    let cond = rig.frf_cond(&band_lines([0.25, 200.0], 0.25));
    assert!(cond.iter().all(|c| c.is_finite() && *c < 1e4), "{cond:?}");
}

#[test]
fn the_4_by_8_rig_has_4_drives_8_responses_modes_from_8_to_70_hz_at_3_percent() {
    let spec = AnyRigSpec::four_by_eight();
    assert_described(&spec, 4, 8, 6, [8.0, 70.0]);
    let rig = rig_of(&spec);
    let s = cond_summary(&rig.frf_cond(&band_lines([2.0, 60.0], 0.5)));
    eprintln!("4 x 8: cond in 2-60 Hz every 0.5 Hz {s:?}");
    assert!(s.median > 5.0 && s.median < 30.0, "{s:?}");
    assert!(s.max < 200.0, "{s:?}");
}

#[test]
fn the_12_by_24_rig_has_14_modes_from_6_to_80_hz_and_a_median_condition_of_185() {
    let spec = AnyRigSpec::twelve_by_twentyfour();
    assert_described(&spec, 12, 24, 14, [6.0, 80.0]);
    let rig = rig_of(&spec);
    // the lines (0.5 Hz) and a finer grid (0.125 Hz) give the same median
    for df in [0.5, 0.125] {
        let s = cond_summary(&rig.frf_cond(&band_lines([2.0, 60.0], df)));
        eprintln!("12 x 24: cond in 2-60 Hz every {df} Hz {s:?}");
        assert!((s.median - 185.0).abs() < 0.02 * 185.0, "{s:?}");
        assert!(s.min < 2.0 && s.max > 1000.0 && s.max < 2000.0, "{s:?}");
    }
}

#[test]
fn the_same_seed_gives_the_same_rig_bit_for_bit_and_another_seed_another() {
    for spec in [
        AnyRigSpec::four_by_eight(),
        AnyRigSpec::twelve_by_twentyfour(),
    ] {
        let a = spec.state_space("x").unwrap();
        let b = spec.clone().state_space("x").unwrap();
        assert_eq!(a, b);
        let other = AnyRigSpec {
            seed: spec.seed + 1,
            ..spec.clone()
        }
        .state_space("x")
        .unwrap();
        assert_ne!(a.b, other.b);
        assert_ne!(a.c, other.c);
    }
}

/// FNV over the bits of A, B and C.
fn matrices_checksum(spec: &AnyRigSpec) -> u64 {
    let ss = spec.state_space("x").unwrap();
    let words = [&ss.a, &ss.b, &ss.c]
        .into_iter()
        .flat_map(|m| m.iter().flatten().map(|v| v.to_bits()))
        .collect::<Vec<u64>>();
    fnv(words)
}

/// The named rigs' matrices, pinned: a change of the generator (a draw order, a
/// stream, a formula) changes the rigs every study result rests on, and must be a
/// deliberate one.
#[test]
fn the_named_rigs_matrices_are_pinned() {
    let got = [
        matrices_checksum(&AnyRigSpec::four_by_eight()),
        matrices_checksum(&AnyRigSpec::twelve_by_twentyfour()),
        matrices_checksum(&AnyRigSpec::new(3, 7, 5, 42)),
    ];
    eprintln!("checksums {got:#018x?}");
    assert_eq!(got, GOLDEN_MATRICES);
}

const GOLDEN_MATRICES: [u64; 3] = [0x1853668c511e0e52, 0x76dcf9c8533f70da, 0xd6aac08ec1fb62be];

#[test]
fn each_quantity_has_its_own_stream() {
    // the participation's condition number changes only its singular values
    let base = AnyRigSpec::new(4, 9, 6, 7);
    let m1 = base.modal().unwrap();
    let m2 = AnyRigSpec {
        participation_cond: 30.0,
        ..base.clone()
    }
    .modal()
    .unwrap();
    assert_eq!(m1.freqs_hz, m2.freqs_hz);
    assert_eq!(m1.damping, m2.damping);
    assert_eq!(m1.shapes, m2.shapes);
    let s1 = m1.participation.singular_values();
    let s2 = m2.participation.singular_values();
    assert!((s1.max() / s1.min() - 1.0).abs() < 1e-12, "{s1}");
    assert!((s2.max() / s2.min() - 30.0).abs() < 1e-9, "{s2}");
    // more responses change the shapes only
    let m3 = AnyRigSpec {
        responses: 12,
        ..base.clone()
    }
    .modal()
    .unwrap();
    assert_eq!(m1.freqs_hz, m3.freqs_hz);
    assert_eq!(m1.damping, m3.damping);
    assert_eq!(m1.participation, m3.participation);
    assert_eq!(m3.shapes.shape(), (12, 6));
}

#[test]
fn the_generator_builds_the_modal_model_it_describes() {
    let spec = AnyRigSpec {
        damping: [0.01, 0.05],
        jitter: 0.9,
        participation_cond: 5.0,
        ..AnyRigSpec::new(5, 11, 8, 99)
    };
    let m = spec.modal().unwrap();
    // log-spaced with jitter: both ends exact, ascending, each interior mode within
    // +/- jitter / 2 of its log step
    let [lo, hi] = spec.band_hz;
    assert_eq!((m.freqs_hz[0], m.freqs_hz[7]), (lo, hi));
    for (i, f) in m.freqs_hz.iter().enumerate() {
        let pos = (f / lo).ln() / (hi / lo).ln() * 7.0;
        assert!((pos - i as f64).abs() <= 0.45 + 1e-12, "mode {i} at {f} Hz");
    }
    assert!(m.freqs_hz.windows(2).all(|w| w[0] < w[1]));
    assert!(m.damping.iter().all(|z| (0.01..=0.05).contains(z)));
    // orthonormal shapes (M >= K): Psi^T Psi = I
    let gram = m.shapes.transpose() * &m.shapes;
    assert!((gram - DMatrix::identity(8, 8)).amax() < 1e-12);
    // balanced gains (gain_tilt = 1): w_k f_k is the same for every mode
    let wf: Vec<f64> = m
        .gains
        .iter()
        .zip(&m.freqs_hz)
        .map(|(w, f)| w * f)
        .collect();
    assert!(wf.iter().all(|v| (v / wf[0] - 1.0).abs() < 1e-12), "{wf:?}");
    // the state-space matrices give the modal FRF: C (jw I - A)^-1 B = Psi diag Phi
    let ss = spec.state_space("x").unwrap();
    let freqs = [0.0, 3.0, m.freqs_hz[2], 33.3, 90.0];
    for (f, want) in freqs.iter().zip(m.continuous_frf(&freqs)) {
        let got = continuous_frf_of(&ss.a, &ss.b, &ss.c, *f);
        let e = (&got - &want).norm() / want.norm();
        assert!(e < 1e-12, "{f} Hz: {e:e}");
    }
}

/// `C (j w I - A)^-1 B` of a continuous model's rows.
fn continuous_frf_of(a: &[Vec<f64>], b: &[Vec<f64>], c: &[Vec<f64>], f: f64) -> DMatrix<Complex64> {
    let cm =
        |x: &[Vec<f64>]| DMatrix::from_fn(x.len(), x[0].len(), |r, k| Complex64::new(x[r][k], 0.0));
    let (a, b, c) = (cm(a), cm(b), cm(c));
    let jw = Complex64::new(0.0, 2.0 * PI * f);
    let n = a.nrows();
    let x = (DMatrix::from_diagonal_element(n, n, jw) - a)
        .lu()
        .solve(&b)
        .unwrap();
    c * x
}

#[test]
fn the_condition_number_stays_under_its_modal_bound() {
    // M >= K: the FRF's condition number is at most participation_cond x the spread
    // of the modal factors, on every line
    for spec in [
        AnyRigSpec {
            participation_cond: 7.0,
            ..AnyRigSpec::new(4, 10, 7, 3)
        },
        AnyRigSpec::twelve_by_twentyfour(),
        AnyRigSpec {
            damping: [0.01, 0.01],
            ..AnyRigSpec::new(6, 6, 6, 5)
        },
    ] {
        let m = spec.modal().unwrap();
        let lines = band_lines([0.5, 120.0], 0.125);
        let cond = cond_per_line(&m.continuous_frf(&lines));
        for (a, b) in cond.iter().zip(m.continuous_cond(&lines)) {
            assert!((a / b - 1.0).abs() < 1e-9, "{a} vs {b}");
        }
        // with K = N = M and orthonormal participation both frames are rotations, and
        // the bound is the condition number itself
        let exact = spec.modes == spec.drives && spec.participation_cond == 1.0;
        for (f, c) in lines.iter().zip(&cond) {
            let bound = m.cond_bound(*f);
            assert!(*c <= bound * (1.0 + 1e-9), "{f} Hz: {c} > {bound}");
            if exact {
                assert!((c / bound - 1.0).abs() < 1e-9, "{f} Hz: {c} vs {bound}");
            }
        }
    }
}

#[test]
fn a_spec_out_of_range_is_refused_naming_the_field_and_its_value() {
    let base = AnyRigSpec::four_by_eight();
    let cases: Vec<(AnyRigSpec, &str, &str)> = vec![
        (
            AnyRigSpec {
                drives: 0,
                ..base.clone()
            },
            "drives",
            "= 0",
        ),
        (
            AnyRigSpec {
                responses: 3,
                ..base.clone()
            },
            "responses",
            "= 3",
        ),
        (
            AnyRigSpec {
                modes: 2,
                ..base.clone()
            },
            "modes",
            "= 2",
        ),
        (
            AnyRigSpec {
                band_hz: [70.0, 8.0],
                ..base.clone()
            },
            "band_hz",
            "[70, 8]",
        ),
        (
            AnyRigSpec {
                band_hz: [8.0, 600.0],
                ..base.clone()
            },
            "band_hz",
            "fs / 2 = 512",
        ),
        (
            AnyRigSpec {
                damping: [0.05, 0.01],
                ..base.clone()
            },
            "damping",
            "[0.05, 0.01]",
        ),
        (
            AnyRigSpec {
                damping: [0.0, 0.01],
                ..base.clone()
            },
            "damping",
            "[0, 0.01]",
        ),
        (
            AnyRigSpec {
                jitter: 1.0,
                ..base.clone()
            },
            "jitter",
            "= 1",
        ),
        (
            AnyRigSpec {
                participation_cond: 0.5,
                ..base.clone()
            },
            "participation_cond",
            "= 0.5",
        ),
        (
            AnyRigSpec {
                gain_tilt: f64::NAN,
                ..base.clone()
            },
            "gain_tilt",
            "NaN",
        ),
        (
            AnyRigSpec {
                fs: -1.0,
                ..base.clone()
            },
            "fs",
            "= -1",
        ),
    ];
    for (spec, key, value) in cases {
        let e = spec.modal().unwrap_err();
        assert!(
            matches!(&e, AnyRigError::Spec { key: k, .. } if *k == key),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("`{key}`")) && msg.contains(value),
            "{msg}"
        );
    }
    // one mode may sit at f_lo = f_hi
    let one = AnyRigSpec {
        drives: 1,
        responses: 1,
        modes: 1,
        band_hz: [10.0, 10.0],
        ..base
    };
    assert_eq!(one.modal().unwrap().freqs_hz, vec![10.0]);
}

/// The case list of study seed 1, built once for every test here.
fn cases() -> &'static [AnyRigCase] {
    static CASES: OnceLock<Vec<AnyRigCase>> = OnceLock::new();
    CASES.get_or_init(|| anyrig_cases(1))
}

fn parse_id(id: &str) -> (usize, usize, usize, u64) {
    let parts: Vec<&str> = id.split('-').collect();
    assert_eq!(parts.len(), 4, "{id}");
    let num = |p: &str, tag: char| p.strip_prefix(tag).unwrap().parse::<u64>().unwrap();
    (
        num(parts[0], 'n') as usize,
        num(parts[1], 'm') as usize,
        num(parts[2], 'z') as usize,
        num(parts[3], 's'),
    )
}

#[test]
fn the_case_list_covers_n_2_to_12_m_n_to_3n_and_damping_1_to_5_percent() {
    let cases = cases();
    assert_eq!(cases.len(), 33);
    let ids: Vec<String> = cases.iter().map(|c| c.id.clone()).collect();
    assert_eq!(ids, anyrig_case_ids(1));
    assert_eq!(ids[0], "n2-m2-z3-s1");
    assert_eq!(ids[32], "n12-m36-z2-s1");
    let unique: std::collections::BTreeSet<&String> = ids.iter().collect();
    assert_eq!(unique.len(), 33);
    let mut dampings = std::collections::BTreeSet::new();
    for c in cases {
        let (n, m, z, s) = parse_id(&c.id);
        let sp = &c.spec;
        assert_eq!((sp.drives, sp.responses, s), (n, m, 1), "{}", c.id);
        assert!(m == n || m == 2 * n || m == 3 * n, "{}", c.id);
        assert_eq!(sp.damping, [z as f64 / 100.0; 2], "{}", c.id);
        dampings.insert(z);
        assert!(sp.modes >= n && sp.modes <= m, "{}: K {}", c.id, sp.modes);
        let [lo, hi] = sp.band_hz;
        assert!(lo >= 4.0 && hi <= 75.0 && lo < hi, "{}: {lo}-{hi}", c.id);
        assert!(lo > c.band_hz[0] && hi < c.band_hz[1]);
        assert_eq!(c.band_hz, ANYRIG_BAND_HZ);
    }
    assert_eq!(
        dampings.into_iter().collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5]
    );
    for n in 2..=12 {
        for m in [n, 2 * n, 3 * n] {
            assert!(cases
                .iter()
                .any(|c| c.spec.drives == n && c.spec.responses == m));
        }
    }
}

/// The case list of study seed 1, pinned: every number of every case's spec (and so
/// every rig of the study) comes out bit for bit as when this was written.
#[test]
fn the_case_list_is_pinned() {
    let words: Vec<u64> = cases()
        .iter()
        .flat_map(|c| {
            let s = &c.spec;
            let mut w = vec![s.drives as u64, s.responses as u64, s.modes as u64, s.seed];
            w.extend(
                [
                    s.band_hz[0],
                    s.band_hz[1],
                    s.damping[0],
                    s.damping[1],
                    s.jitter,
                ]
                .into_iter()
                .chain([s.participation_cond, s.gain_tilt, s.fs])
                .chain(c.cond_target)
                .map(f64::to_bits),
            );
            w.extend(c.id.bytes().map(u64::from));
            w
        })
        .collect();
    let got = fnv(words);
    eprintln!("case list checksum {got:#018x}");
    assert_eq!(got, GOLDEN_CASE_LIST);
}

const GOLDEN_CASE_LIST: u64 = 0x3808d3c185c8c149;

#[test]
fn band_lines_and_summaries_count_as_documented() {
    let l = band_lines([2.0, 60.0], 0.5);
    assert_eq!((l.len(), l[0], l[116]), (117, 2.0, 60.0));
    assert_eq!(band_lines([2.0, 80.0], 1.0 / 64.0).len(), 4993);
    assert!(band_lines([2.0, 1.0], 0.5).is_empty());
    assert!(band_lines([2.0, 3.0], 0.0).is_empty());
    let s = cond_summary(&[3.0, 1.0, 10.0, 2.0]);
    assert_eq!((s.lines, s.min, s.median, s.max), (4, 1.0, 2.5, 10.0));
    assert!(cond_summary(&[]).median.is_nan());
}

/// A case's JSON reads back to the same case to the last ulp or so (serde_json
/// without its `float_roundtrip` feature may read a float one ulp off: a study
/// rebuilds a case from its study seed and id, never from its JSON).
#[test]
fn a_case_reads_back_from_its_json() {
    let cases = cases();
    for case in cases {
        let text = serde_json::to_string(case).unwrap();
        let back: AnyRigCase = serde_json::from_str(&text).unwrap();
        let (a, b) = (&back.spec, &case.spec);
        assert_eq!(back.id, case.id);
        assert_eq!(
            (a.drives, a.responses, a.modes, a.seed),
            (b.drives, b.responses, b.modes, b.seed)
        );
        let close = |x: f64, y: f64| (x - y).abs() <= 4.0 * f64::EPSILON * y.abs();
        assert!(close(a.participation_cond, b.participation_cond));
        assert!(close(a.band_hz[0], b.band_hz[0]) && close(a.band_hz[1], b.band_hz[1]));
        assert_eq!(anyrig_case(1, &back.id).as_ref(), Some(case));
    }
    let spec_text = serde_json::to_string(&cases[5].spec).unwrap();
    let e = serde_json::from_str::<AnyRigSpec>(&spec_text.replace("jitter", "jiter"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("jiter"), "{e}");
}

#[test]
fn a_case_is_rebuilt_alone_as_the_list_builds_it() {
    let cases = cases();
    for i in [0, 7, 20, 31] {
        let alone = anyrig_case(1, &cases[i].id).unwrap();
        assert_eq!(alone, cases[i]);
        assert_eq!(
            alone.spec.state_space("x").unwrap(),
            cases[i].spec.state_space("x").unwrap()
        );
    }
    assert_eq!(anyrig_case(1, "n4-m8-z3-s2"), None);
    assert_eq!(anyrig_case(1, "n13-m13-z3-s1"), None);
    // another study seed: the same grid, other rigs
    let other = anyrig_case(2, "n2-m2-z3-s2").unwrap();
    assert_eq!(other.spec.drives, 2);
    assert_ne!(other.spec.seed, cases[0].spec.seed);
}

#[test]
fn the_case_list_spans_well_to_ill_conditioned_rigs_up_to_about_1000() {
    let summaries: Vec<(String, f64, f64, Option<f64>, f64)> = cases()
        .iter()
        .map(|c| {
            let s = c.cond_summary().unwrap();
            (
                c.id.clone(),
                s.median,
                s.max,
                c.cond_target,
                c.spec.participation_cond,
            )
        })
        .collect();
    for (id, median, max, target, kappa) in &summaries {
        eprintln!(
            "{id}: cond median {median:.1}, max {max:.0}, target {target:?}, kappa {kappa:.2}"
        );
        assert!(
            max.is_finite() && *max <= 1.05 * CASE_COND_RANGE[1],
            "{id}: {max}"
        );
        // a case steered to its target reaches it (the search is on the continuous
        // FRF every 1/32 Hz, the check on the rig's discrete FRF every 1/64 Hz)
        if let (Some(t), true) = (target, *kappa > 1.0) {
            assert!(
                (max / t - 1.0).abs() < 0.03,
                "{id}: max {max} for target {t}"
            );
        }
    }
    let below_100 = summaries.iter().filter(|s| s.2 < 100.0).count();
    let above_500 = summaries.iter().filter(|s| s.2 > 500.0).count();
    let highest = summaries.iter().map(|s| s.2).fold(0.0_f64, f64::max);
    let lowest = summaries.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
    eprintln!("max cond: {below_100} cases below 100, {above_500} above 500, from {lowest:.0} to {highest:.0}");
    assert!(below_100 >= 6, "{below_100}");
    assert!(above_500 >= 3, "{above_500}");
    assert!(highest > 800.0, "{highest}");
}

#[test]
fn a_rig_file_written_and_loaded_back_plays_a_sine_as_its_exact_frf_says() {
    let spec = AnyRigSpec::four_by_eight();
    let ss = spec.state_space("anyrig 4x8").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("anyrig_4x8.toml");
    std::fs::write(&path, ss.to_toml_string("anyrig_4x8.toml").unwrap()).unwrap();
    let model = RigModel::load(path.to_str().unwrap(), &Overrides::default()).unwrap();
    let RigModel::StateSpace(mut rig) = model else {
        panic!("not a state-space rig");
    };
    assert_eq!(rig.spec(), &ss, "the round trip changed the spec");
    let modal = spec.modal().unwrap();
    // 8 Hz is the lowest mode (at resonance), 20 Hz between modes, 49 Hz near one
    for (j, f0) in [(0, 8.0), (2, 20.0), (3, 49.0)] {
        check_sine(&mut rig, &modal, j, f0);
    }
}

/// Plays `1e-3 sin(2 pi f0 t)` on drive `j` for 21 s and estimates the response's
/// phasor over the last second (an integer number of periods: f0 is a whole number
/// of Hz and the window 1024 samples at 1024 Hz) against column j of the exact FRF.
///
/// Tolerance, derived: the response is the steady state `Im(H_j e^{j W k})` plus the
/// transient `-C A^k Im(X)` (X = (e^{jW} I - A)^-1 B e_j, the steady state's phasor,
/// the play starting from rest). Over the window k >= k0 its norm is at most
/// `|C| |A^k0| max_{m < L} |A^m| |X|`, computed here, and the single-bin DFT
/// estimate of each entry is off by at most twice that. Rounding in 21 504 steps of a
/// model whose slowest mode decays over ~700 samples adds about 1e-13 relative; 1e-10
/// of the column is allowed for it.
fn check_sine(rig: &mut StateSpaceRig, modal: &ModalModel, j: usize, f0: f64) {
    let (fs, len, k0) = (1024.0, 1024usize, 20 * 1024usize);
    let amp = 1e-3;
    let total = k0 + len;
    let mut drive = vec![vec![0.0; total]; 4];
    let w = 2.0 * PI * f0 / fs;
    for (k, v) in drive[j].iter_mut().enumerate() {
        *v = amp * (w * k as f64).sin();
    }
    let names = ["d1", "d2", "d3", "d4"];
    let y = rig
        .play(&Signals::from_channels(fs, &names, drive).unwrap())
        .unwrap();
    let h = rig.frf(&[f0])[0].column(j).into_owned();
    let est: Vec<Complex64> = (0..8)
        .map(|o| {
            let sum: Complex64 = (k0..total)
                .map(|k| y.channel(o)[k] * Complex64::from_polar(1.0, -w * k as f64))
                .sum();
            Complex64::new(0.0, 2.0) * sum / (len as f64 * amp)
        })
        .collect();
    let transient = transient_bound(rig, j, f0, k0, len);
    let allowed = 2.0 * transient + 1e-10 * h.norm();
    assert!(
        allowed < 1e-9 * h.norm(),
        "tolerance {allowed:e} is not tight"
    );
    let err = (0..8)
        .map(|o| (est[o] - h[o]).norm_sqr())
        .sum::<f64>()
        .sqrt();
    eprintln!(
        "sine {f0} Hz on d{}: |error| {err:e} (allowed {allowed:e})",
        j + 1
    );
    assert!(
        err <= allowed * 8f64.sqrt(),
        "{f0} Hz: {err:e} > {allowed:e}"
    );
    for o in 0..8 {
        if h[o].norm() < 1e-3 * h.norm() {
            continue;
        }
        let tol = allowed / h[o].norm();
        let mag = est[o].norm() / h[o].norm() - 1.0;
        let phase = (est[o] / h[o]).arg();
        assert!(
            mag.abs() <= tol && phase.abs() <= tol,
            "y{} at {f0} Hz: {mag:e}, {phase:e} rad",
            o + 1
        );
    }
    // the continuous model's FRF is not what the rig plays: the hold's delay of half
    // a sample alone is pi f0 / fs rad (0.025 rad at 8 Hz)
    let hc = modal.continuous_frf(&[f0])[0].column(j).into_owned();
    let miss = (0..8)
        .map(|o| (hc[o] - est[o]).norm_sqr())
        .sum::<f64>()
        .sqrt()
        / h.norm();
    assert!(
        miss > 0.5 * PI * f0 / fs,
        "{f0} Hz: continuous FRF off by only {miss:e}"
    );
}

/// `|C| |A^k0| max_{m < len} |A^m| |X|` (2-norms): the transient's bound over the
/// window.
fn transient_bound(rig: &StateSpaceRig, j: usize, f0: f64, k0: usize, len: usize) -> f64 {
    let (a, b, c, _) = rig.discrete();
    let fs = rig.spec().fs;
    let n = a.nrows();
    let norm2 = |m: &DMatrix<f64>| m.singular_values().max();
    let ac = a.map(|v| Complex64::new(v, 0.0));
    let z = Complex64::from_polar(1.0, 2.0 * PI * f0 / fs);
    let bj = b.column(j).map(|v| Complex64::new(v, 0.0));
    let x = (DMatrix::from_diagonal_element(n, n, z) - ac)
        .lu()
        .solve(&bj)
        .unwrap();
    let mut power = DMatrix::<f64>::identity(n, n);
    let mut worst: f64 = 1.0;
    for _ in 1..len {
        power = &power * a;
        worst = worst.max(norm2(&power));
    }
    let a_k0 = a.pow(k0 as u32);
    norm2(c) * norm2(&a_k0) * worst * x.norm()
}
