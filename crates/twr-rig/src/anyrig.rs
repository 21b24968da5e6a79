//! "anyrig": a reproducible family of random linear rigs (issue 26), each a continuous
//! modal model written as a state-space rig ([`StateSpaceSpec`], `time = "continuous"`),
//! so it can be saved as a rig file and played by `twr run` / `twr simulate` like any
//! other.
//!
//! An [`AnyRigSpec`] says how many drives N, responses M and modes K (K >= N), the band
//! the natural frequencies lie in, the damping range, how ill-conditioned the input
//! participation is, the sample rate and the seed. [`AnyRigSpec::modal`] draws the
//! model ([`ModalModel`]) from ChaCha8 streams of the seed (one stream per quantity,
//! so the same spec gives the same rig, bit for bit):
//!
//! - natural frequencies `f_k = f_lo (f_hi / f_lo)^((k + j_k) / (K - 1))`, log-spaced
//!   from `f_lo` to `f_hi` (both ends exact), interior modes jittered by `j_k` uniform
//!   in `+/- jitter / 2` of a log step (stream 0);
//! - damping ratios uniform in `[zeta_lo, zeta_hi]` (stream 1);
//! - input participation `Phi = U diag(s) V^T` (K x N): `U` a random K x N orthonormal
//!   frame, `V` a random N x N rotation (streams 2 and 3), singular values `s_i`
//!   log-spaced from 1 down to `1 / participation_cond`;
//! - output mode shapes `Psi` (M x K): a random frame, orthonormal columns when M >= K
//!   (orthonormal rows otherwise) (stream 4). Random frames are in general position.
//!   With M >= K >= N the rig has full column rank N at every frequency, exactly: the
//!   shapes are an isometry, the modal factors never vanish and `Phi` has rank N
//!   (with K > M, in general position);
//! - static modal gains `w_k = c (f_k / sqrt(f_lo f_hi))^-gain_tilt`, with `c` such that
//!   the static gain `Psi diag(w) Phi` has its largest singular value exactly 1: drives
//!   and responses are displacements in metres (a position-controlled table moves its
//!   responses by about as much as its drive at low frequency).
//!
//! The model is `y(s) = Psi diag(w_k w_k0^2 / (s^2 + 2 zeta_k w_k0 s + w_k0^2)) Phi u(s)`
//! (`w_k0 = 2 pi f_k`); as states, per mode `q_k` and `q_k' / w_k0`.
//!
//! **Conditioning.** With M >= K the shapes are an isometry, so the FRF's condition
//! number at f is that of `diag(w_k g_k(f)) Phi`, at most `participation_cond x
//! max_k |w_k g_k(f)| / min_k |w_k g_k(f)|` ([`ModalModel::cond_bound`]). Three things
//! set it: the resonance (a mode's gain peaks at `1 / (2 zeta)`, 10 at 5 %, 50 at 1 %),
//! the roll-off of the modes below f (`(f_k / f)^2`; with `gain_tilt = 1` the spread
//! is at most `f_hi / f_lo` at any frequency, with 0 it reaches `(f_hi / f_lo)^2` above
//! the band), and `participation_cond` (the angle between drives' participation).
//! So roughly `cond <= participation_cond (f_hi / f_lo) / (2 zeta_min)` for
//! `gain_tilt = 1` and K = N; more modes than drives (K > N) lower it, because each
//! line then has more than N modes to choose N directions from.
//!
//! [`anyrig_cases`] is the case list of `twr study anyrig`: N = 2..12, M = N, 2N, 3N,
//! damping 1-5 %, `gain_tilt = 1`; half of its cases keep orthonormal participation
//! (their conditioning is what damping and modes give), the other half have their
//! `participation_cond` solved ([`solve_participation_cond`]) for a largest condition
//! number drawn in 30-1000. [`AnyRigSpec::four_by_eight`] and
//! [`AnyRigSpec::twelve_by_twentyfour`] are the two rigs of issue 26's table.

use crate::shared::streams::stream;
use crate::statespace::{StateSpaceError, StateSpaceRig, StateSpaceSpec, TimeDomain};
use nalgebra::DMatrix;
use num_complex::Complex64;
use rand::{Rng, RngCore};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// Why an [`AnyRigSpec`] was refused, or its rig could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AnyRigError {
    /// A field of the spec is out of range.
    #[error("anyrig spec: `{key}` = {value} {problem}")]
    Spec {
        /// The field, e.g. `band_hz`.
        key: &'static str,
        /// Its value as given.
        value: String,
        /// What is allowed, as the rest of the sentence.
        problem: String,
    },
    /// The generated state-space model was refused (it should not be: a bug).
    #[error(transparent)]
    StateSpace(#[from] StateSpaceError),
}

/// How a random rig of the family is drawn (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnyRigSpec {
    /// Drives N (inputs `d1`..`dN`, m), >= 1.
    pub drives: usize,
    /// Responses M (outputs `y1`..`yM`, m), >= N.
    pub responses: usize,
    /// Modes K (2 K states), >= N.
    pub modes: usize,
    /// `[f_lo, f_hi]`, Hz: the lowest and highest natural frequency (both ends are
    /// modes when K >= 2), `0 < f_lo < f_hi < fs / 2` (`f_lo = f_hi` only for K = 1).
    pub band_hz: [f64; 2],
    /// `[zeta_lo, zeta_hi]`: the damping ratios (fractions of critical, 0.03 = 3 %)
    /// are uniform in this range, `0 < zeta_lo <= zeta_hi < 1`.
    pub damping: [f64; 2],
    /// Jitter of the interior natural frequencies, as a fraction of a log step, in
    /// `[0, 1)` (0: exactly log-spaced; below 1 the order is kept).
    pub jitter: f64,
    /// Condition number of the input participation matrix `Phi` (K x N), >= 1: 1 gives
    /// orthonormal participation columns, larger values bring drives' participation
    /// closer to collinear and raise the FRF's condition number about in proportion.
    pub participation_cond: f64,
    /// Exponent of the static modal gains `w_k ~ (f_k / sqrt(f_lo f_hi))^-gain_tilt`:
    /// 0 gives every mode the same static gain (the condition number grows as
    /// `(f / f_lo)^2` above the low modes), 1 balances low and high modes (the least
    /// spread over the band).
    pub gain_tilt: f64,
    /// Sample rate of the rig file (the zero-order hold), Hz.
    pub fs: f64,
    /// Seed of the ChaCha8 streams the model is drawn from.
    pub seed: u64,
}

/// A drawn modal model: what [`AnyRigSpec::modal`] gives, before it is written as a
/// state-space rig ([`ModalModel::state_space`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ModalModel {
    /// Natural frequencies f_k, Hz, ascending (K).
    pub freqs_hz: Vec<f64>,
    /// Damping ratios zeta_k (K).
    pub damping: Vec<f64>,
    /// Static modal gains w_k (K), scaled so the static gain's largest singular value
    /// is 1.
    pub gains: Vec<f64>,
    /// Input participation Phi, K x N (unitless).
    pub participation: DMatrix<f64>,
    /// Output mode shapes Psi, M x K (m per unit modal coordinate).
    pub shapes: DMatrix<f64>,
    /// Condition number of `participation` (the spec's `participation_cond`).
    pub participation_cond: f64,
    /// Sample rate of the rig file, Hz.
    pub fs: f64,
}

/// One case of `twr study anyrig`: a stable id, the rig and the band its target and
/// condition numbers are stated over. A case is identified by its study seed and id
/// ([`anyrig_case`] rebuilds it bit for bit); its JSON is a record, not a way to
/// rebuild it (serde_json without its `float_roundtrip` feature may read a float back
/// one ulp off, and a rig of other bits).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnyRigCase {
    /// `n{N}-m{M}-z{damping %}-s{study seed}`, e.g. `n4-m8-z3-s1`.
    pub id: String,
    /// The rig.
    pub spec: AnyRigSpec,
    /// The band the case's target lives in and its condition numbers are stated over,
    /// Hz ([`ANYRIG_BAND_HZ`]); every mode lies inside it.
    pub band_hz: [f64; 2],
    /// The largest condition number over the band the case's participation was
    /// solved for (the odd cases of the list); the rig's may exceed it where its
    /// damping and modes alone do (then `participation_cond` is 1). `None` for the
    /// even cases, whose participation is orthonormal.
    pub cond_target: Option<f64>,
}

/// Minimum, median and maximum of the condition numbers over a band's lines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CondSummary {
    /// Number of lines.
    pub lines: usize,
    /// Smallest condition number.
    pub min: f64,
    /// Median (the mean of the middle two for an even count).
    pub median: f64,
    /// Largest condition number.
    pub max: f64,
}

/// Sample rate of every rig of the family, Hz (the rate `twr run` works at).
pub const ANYRIG_FS: f64 = 1024.0;

/// The band every case of [`anyrig_cases`] states its target and condition numbers
/// over, Hz: it holds every mode of the case list (whose modes lie in 4-75 Hz).
pub const ANYRIG_BAND_HZ: [f64; 2] = [2.0, 80.0];

/// Line spacing on which [`AnyRigCase::cond_summary`] resolves the resonance peaks of
/// the condition number, Hz (the half-power bandwidth of a 1 % mode at 4 Hz is 0.08 Hz).
pub const COND_LINE_HZ: f64 = 1.0 / 64.0;

/// Damping ratios of the case list, one per case in turn: 1, 2, 3, 4 and 5 %.
pub const CASE_DAMPING: [f64; 5] = [0.01, 0.02, 0.03, 0.04, 0.05];

/// The range the case list draws each case's target condition number from
/// (log-uniform): the largest exact-FRF condition number over the case's band that
/// its participation is solved for, where its damping and modes allow it.
pub const CASE_COND_RANGE: [f64; 2] = [30.0, 1000.0];

impl AnyRigSpec {
    /// N drives, M responses, K modes from `seed`, with the family's defaults: modes in
    /// 5-70 Hz, damping 1-5 %, jitter 0.5, orthonormal participation, balanced gains
    /// (`gain_tilt = 1`), [`ANYRIG_FS`].
    pub fn new(drives: usize, responses: usize, modes: usize, seed: u64) -> AnyRigSpec {
        AnyRigSpec {
            drives,
            responses,
            modes,
            band_hz: [5.0, 70.0],
            damping: [0.01, 0.05],
            jitter: 0.5,
            participation_cond: 1.0,
            gain_tilt: 1.0,
            fs: ANYRIG_FS,
            seed,
        }
    }

    /// Issue 26's "4 drives x 8 responses, modes 8-70 Hz, 3 % damping": 6 modes (N + 2,
    /// as the 12 x 24), every mode with the same static gain (`gain_tilt = 0`),
    /// orthonormal participation, at 1024 Hz.
    pub fn four_by_eight() -> AnyRigSpec {
        AnyRigSpec {
            band_hz: [8.0, 70.0],
            damping: [0.03, 0.03],
            gain_tilt: 0.0,
            ..AnyRigSpec::new(4, 8, 6, FOUR_BY_EIGHT_SEED)
        }
    }

    /// Issue 26's "12 drives x 24 responses, 14 modes 6-80 Hz, exact FRF condition
    /// number median 185 in 2-60 Hz": 3 % damping (as every rig of that table), every
    /// mode with the same static gain (`gain_tilt = 0`), orthonormal participation, at
    /// 1024 Hz; the seed was chosen for the median (README: its measured properties).
    pub fn twelve_by_twentyfour() -> AnyRigSpec {
        AnyRigSpec {
            band_hz: [6.0, 80.0],
            damping: [0.03, 0.03],
            gain_tilt: 0.0,
            ..AnyRigSpec::new(12, 24, 14, TWELVE_BY_TWENTYFOUR_SEED)
        }
    }

    /// Refuses a spec out of range, naming the field and its value.
    pub fn validate(&self) -> Result<(), AnyRigError> {
        let bad = |key: &'static str, value: String, problem: &str| {
            Err(AnyRigError::Spec {
                key,
                value,
                problem: problem.into(),
            })
        };
        let (n, m, k) = (self.drives, self.responses, self.modes);
        if n == 0 {
            return bad("drives", n.to_string(), "must be at least 1");
        }
        if m < n {
            return bad(
                "responses",
                m.to_string(),
                &format!("must be at least `drives` = {n} (M >= N: full column rank)"),
            );
        }
        if k < n {
            return bad(
                "modes",
                k.to_string(),
                &format!("must be at least `drives` = {n} (K >= N: full column rank)"),
            );
        }
        if !(self.fs.is_finite() && self.fs > 0.0) {
            return bad(
                "fs",
                self.fs.to_string(),
                "must be a finite, positive rate in Hz",
            );
        }
        self.validate_ranges()
    }

    fn validate_ranges(&self) -> Result<(), AnyRigError> {
        let bad = |key: &'static str, value: String, problem: String| {
            Err(AnyRigError::Spec {
                key,
                value,
                problem,
            })
        };
        let [lo, hi] = self.band_hz;
        let nyquist = self.fs / 2.0;
        let ordered = if self.modes == 1 { lo <= hi } else { lo < hi };
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && ordered && hi < nyquist) {
            return bad(
                "band_hz",
                format!("[{lo}, {hi}]"),
                format!(
                    "must be 0 < f_lo < f_hi < fs / 2 = {nyquist} Hz (f_lo = f_hi only \
                     with one mode)"
                ),
            );
        }
        let [z_lo, z_hi] = self.damping;
        if !(z_lo > 0.0 && z_lo <= z_hi && z_hi < 1.0) {
            return bad(
                "damping",
                format!("[{z_lo}, {z_hi}]"),
                "must be 0 < zeta_lo <= zeta_hi < 1 (fractions of critical damping)".into(),
            );
        }
        if !(0.0..1.0).contains(&self.jitter) {
            return bad(
                "jitter",
                self.jitter.to_string(),
                "must be in [0, 1) (a fraction of a log step)".into(),
            );
        }
        if !(self.participation_cond.is_finite() && self.participation_cond >= 1.0) {
            return bad(
                "participation_cond",
                self.participation_cond.to_string(),
                "must be a finite condition number >= 1".into(),
            );
        }
        if !self.gain_tilt.is_finite() {
            return bad(
                "gain_tilt",
                self.gain_tilt.to_string(),
                "must be finite".into(),
            );
        }
        Ok(())
    }

    /// Draws the modal model from the seed (validated first).
    pub fn modal(&self) -> Result<ModalModel, AnyRigError> {
        self.validate()?;
        let (n, m, k) = (self.drives, self.responses, self.modes);
        let freqs_hz = natural_frequencies(self.band_hz, k, self.jitter, self.seed);
        let damping = damping_ratios(self.damping, k, self.seed);
        let participation = participation(k, n, self.participation_cond, self.seed);
        let shapes = random_frame(m, k, &mut stream(self.seed, STREAM_SHAPES));
        let gains = static_gains(&freqs_hz, self.gain_tilt, &shapes, &participation);
        Ok(ModalModel {
            freqs_hz,
            damping,
            gains,
            participation,
            shapes,
            participation_cond: self.participation_cond,
            fs: self.fs,
        })
    }

    /// The rig as a continuous state-space rig file's spec, named `name`.
    pub fn state_space(&self, name: &str) -> Result<StateSpaceSpec, AnyRigError> {
        Ok(self.modal()?.state_space(name))
    }

    /// The rig, validated and discretised (zero-order hold at `fs`) as it plays.
    pub fn rig(&self, name: &str) -> Result<StateSpaceRig, AnyRigError> {
        Ok(StateSpaceRig::new(self.state_space(name)?, name)?)
    }
}

/// Seed of [`AnyRigSpec::four_by_eight`].
pub const FOUR_BY_EIGHT_SEED: u64 = 4008;

/// Seed of [`AnyRigSpec::twelve_by_twentyfour`], chosen among the first seeds for the
/// median condition number in 2-60 Hz nearest 185.
pub const TWELVE_BY_TWENTYFOUR_SEED: u64 = 239;

const STREAM_FREQS: u64 = 0;
const STREAM_DAMPING: u64 = 1;
const STREAM_PARTICIPATION_U: u64 = 2;
const STREAM_PARTICIPATION_V: u64 = 3;
const STREAM_SHAPES: u64 = 4;

/// Log-spaced natural frequencies over the band, both ends exact, the interior
/// jittered by up to +/- `jitter` / 2 of a log step.
fn natural_frequencies(band: [f64; 2], k: usize, jitter: f64, seed: u64) -> Vec<f64> {
    let [lo, hi] = band;
    if k == 1 {
        return vec![lo];
    }
    let mut rng = stream(seed, STREAM_FREQS);
    let steps = (k - 1) as f64;
    let ratio = hi / lo;
    (0..k)
        .map(|i| {
            if i == 0 {
                lo
            } else if i == k - 1 {
                hi
            } else {
                let j = jitter * (rng.random::<f64>() - 0.5);
                lo * ratio.powf((i as f64 + j) / steps)
            }
        })
        .collect()
}

/// Damping ratios uniform in `[lo, hi]` (exactly `lo` when the two are equal).
fn damping_ratios(range: [f64; 2], k: usize, seed: u64) -> Vec<f64> {
    let [lo, hi] = range;
    let mut rng = stream(seed, STREAM_DAMPING);
    (0..k)
        .map(|_| lo + (hi - lo) * rng.random::<f64>())
        .collect()
}

/// `U diag(s) V^T`: a random K x N frame, singular values log-spaced from 1 to
/// 1 / `kappa`, a random N x N rotation.
fn participation(k: usize, n: usize, kappa: f64, seed: u64) -> DMatrix<f64> {
    let u = random_frame(k, n, &mut stream(seed, STREAM_PARTICIPATION_U));
    let v = random_frame(n, n, &mut stream(seed, STREAM_PARTICIPATION_V));
    let s = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(n, |i, _| {
        if n == 1 {
            1.0
        } else {
            kappa.powf(-(i as f64) / (n - 1) as f64)
        }
    }));
    u * s * v.transpose()
}

/// A random `rows x cols` frame: orthonormal columns when `rows >= cols`, orthonormal
/// rows otherwise (the Q factor of a Gaussian matrix, signs fixed by R's diagonal, so
/// it is uniformly distributed).
fn random_frame(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> DMatrix<f64> {
    let (tall, wide) = (rows.max(cols), rows.min(cols));
    // the tall Gaussian matrix, drawn column by column
    let draws: Vec<f64> = (0..tall * wide).map(|_| normal(rng)).collect();
    let g = DMatrix::from_vec(tall, wide, draws);
    let qr = g.qr();
    let (q, r) = (qr.q(), qr.r());
    let q = DMatrix::from_fn(tall, wide, |i, j| {
        if r[(j, j)] < 0.0 {
            -q[(i, j)]
        } else {
            q[(i, j)]
        }
    });
    if rows >= cols {
        q
    } else {
        q.transpose()
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// `w_k ~ (f_k / sqrt(f_lo f_hi))^-tilt`, scaled so that `Psi diag(w) Phi` has its
/// largest singular value 1.
fn static_gains(
    freqs: &[f64],
    tilt: f64,
    shapes: &DMatrix<f64>,
    participation: &DMatrix<f64>,
) -> Vec<f64> {
    let centre = (freqs[0] * freqs[freqs.len() - 1]).sqrt();
    let raw: Vec<f64> = freqs.iter().map(|f| (f / centre).powf(-tilt)).collect();
    let w = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&raw));
    let g0 = shapes * w * participation;
    let top = g0.singular_values().iter().copied().fold(0.0_f64, f64::max);
    raw.iter().map(|w| w / top).collect()
}

impl ModalModel {
    /// Number of drives N.
    pub fn drives(&self) -> usize {
        self.participation.ncols()
    }

    /// Number of responses M.
    pub fn responses(&self) -> usize {
        self.shapes.nrows()
    }

    /// Number of modes K.
    pub fn modes(&self) -> usize {
        self.freqs_hz.len()
    }

    /// The continuous state-space rig: per mode k the states `q_k` and `q_k' / w_k0`
    /// (`w_k0 = 2 pi f_k`), `A_k = [[0, w], [-w, -2 zeta w]]`, `B_k = [0; w w_k Phi_k]`,
    /// `C_k = [Psi_k, 0]`, no feed-through; inputs `d1`..`dN` and outputs `y1`..`yM`
    /// in metres, at `fs`.
    pub fn state_space(&self, name: &str) -> StateSpaceSpec {
        let (n, m, k) = (self.drives(), self.responses(), self.modes());
        let mut a = vec![vec![0.0; 2 * k]; 2 * k];
        let mut b = vec![vec![0.0; n]; 2 * k];
        let mut c = vec![vec![0.0; 2 * k]; m];
        for i in 0..k {
            let w = 2.0 * PI * self.freqs_hz[i];
            a[2 * i][2 * i + 1] = w;
            a[2 * i + 1][2 * i] = -w;
            a[2 * i + 1][2 * i + 1] = -2.0 * self.damping[i] * w;
            for (j, v) in b[2 * i + 1].iter_mut().enumerate() {
                *v = w * self.gains[i] * self.participation[(i, j)];
            }
            for (r, row) in c.iter_mut().enumerate() {
                row[2 * i] = self.shapes[(r, i)];
            }
        }
        StateSpaceSpec {
            name: name.into(),
            time: TimeDomain::Continuous,
            fs: self.fs,
            inputs: (1..=n).map(|i| format!("d{i}")).collect(),
            outputs: (1..=m).map(|i| format!("y{i}")).collect(),
            units_in: vec!["m".into(); n],
            units_out: vec!["m".into(); m],
            a,
            b,
            c,
            d: None,
            allow_unstable: false,
        }
    }

    /// The modal factor `w_k g_k(f)` of each mode at `f` Hz, with `g_k(f) = w_k0^2 /
    /// (w_k0^2 - w^2 + 2 j zeta_k w_k0 w)` the continuous second-order response.
    pub fn modal_factors(&self, f_hz: f64) -> Vec<Complex64> {
        let w = 2.0 * PI * f_hz;
        self.freqs_hz
            .iter()
            .zip(&self.damping)
            .zip(&self.gains)
            .map(|((&fk, &z), &g)| {
                let wk = 2.0 * PI * fk;
                let den = Complex64::new(wk * wk - w * w, 2.0 * z * wk * w);
                g * wk * wk / den
            })
            .collect()
    }

    /// The continuous model's FRF `Psi diag(w_k g_k(f)) Phi` (M x N) at each of
    /// `freqs_hz`: the rig before its zero-order hold. The rig plays the discrete one
    /// ([`StateSpaceRig::frf`]), which differs by the hold (about `pi f / fs` of phase).
    pub fn continuous_frf(&self, freqs_hz: &[f64]) -> Vec<DMatrix<Complex64>> {
        let shapes = self.shapes.map(|v| Complex64::new(v, 0.0));
        freqs_hz
            .par_iter()
            .map(|&f| &shapes * self.scaled_participation(f))
            .collect()
    }

    /// The condition number of [`ModalModel::continuous_frf`] at each of `freqs_hz`,
    /// cheaper: with M >= K the shapes are an isometry and it is that of the K x N
    /// `diag(w_k g_k(f)) Phi` alone.
    pub fn continuous_cond(&self, freqs_hz: &[f64]) -> Vec<f64> {
        if self.responses() < self.modes() {
            return crate::statespace::cond_per_line(&self.continuous_frf(freqs_hz));
        }
        freqs_hz
            .par_iter()
            .map(|&f| twr_core::linalg::cond(self.scaled_participation(f).as_view()))
            .collect()
    }

    /// `diag(w_k g_k(f)) Phi`, K x N.
    fn scaled_participation(&self, f_hz: f64) -> DMatrix<Complex64> {
        let factors = self.modal_factors(f_hz);
        DMatrix::from_fn(self.modes(), self.drives(), |k, j| {
            factors[k] * self.participation[(k, j)]
        })
    }

    /// The bound `participation_cond x max_k |w_k g_k(f)| / min_k |w_k g_k(f)|` on the
    /// continuous FRF's condition number at `f` Hz, valid when M >= K (the shapes are
    /// then an isometry): what the module documentation's conditioning rests on.
    pub fn cond_bound(&self, f_hz: f64) -> f64 {
        let mags: Vec<f64> = self.modal_factors(f_hz).iter().map(|v| v.norm()).collect();
        let max = mags.iter().copied().fold(0.0_f64, f64::max);
        let min = mags.iter().copied().fold(f64::INFINITY, f64::min);
        self.participation_cond * max / min
    }
}

/// Lines from `band[0]` to `band[1]` Hz (both included when they fall on the grid)
/// every `df` Hz; none for a non-positive `df` or a reversed band.
pub fn band_lines(band: [f64; 2], df: f64) -> Vec<f64> {
    let span = band[1] - band[0];
    if !(df > 0.0 && span >= 0.0 && (span / df).is_finite()) {
        return Vec::new();
    }
    let count = (span / df + 1e-9).floor() as usize + 1;
    (0..count).map(|i| band[0] + i as f64 * df).collect()
}

/// Minimum, median and maximum of `cond` (an empty slice gives zero lines and NaN).
pub fn cond_summary(cond: &[f64]) -> CondSummary {
    let mut v = cond.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    };
    CondSummary {
        lines: n,
        min: v.first().copied().unwrap_or(f64::NAN),
        median,
        max: v.last().copied().unwrap_or(f64::NAN),
    }
}

impl AnyRigCase {
    /// The case's exact-FRF condition numbers over its band, on lines every
    /// [`COND_LINE_HZ`] (fine enough to resolve every resonance peak).
    pub fn cond_summary(&self) -> Result<CondSummary, AnyRigError> {
        let rig = self.spec.rig(&self.id)?;
        Ok(cond_summary(
            &rig.frf_cond(&band_lines(self.band_hz, COND_LINE_HZ)),
        ))
    }
}

/// The case ids of [`anyrig_cases`] for `study_seed`, in its canonical order, without
/// building a rig (`twr study anyrig --list`): for each N in 2..=12, M = N, 2N and 3N,
/// `n{N}-m{M}-z{damping %}-s{study_seed}`.
pub fn anyrig_case_ids(study_seed: u64) -> Vec<String> {
    case_grid()
        .map(|(_, n, m, zeta)| case_id(n, m, zeta, study_seed))
        .collect()
}

/// The case list of `twr study anyrig` for `study_seed`, in its canonical order (that
/// of [`anyrig_case_ids`]): for each N in 2..=12, three cases with M = N, 2N and 3N;
/// the damping of every mode is exactly `CASE_DAMPING[(N + 2 level) mod 5]` (level 0,
/// 1, 2 for M = N, 2N, 3N), so each N sees three dampings and each of 1-5 % appears
/// 6-7 times. From ChaCha8 stream `index` of the study seed (its position in the
/// list) each case draws, in this order: its modes K (K = N when M = N, whose square
/// rig then has no transmission zeros; otherwise uniform in N..=min(M, 2N), so the
/// shapes stay an isometry), f_lo uniform in 4-8 Hz, the ratio f_hi / f_lo
/// log-uniform in 6-12 (f_hi at most 75 Hz), a target condition number log-uniform
/// in [`CASE_COND_RANGE`] and the rig's seed. The even cases (index 0, 2, ...) keep
/// orthonormal participation (`participation_cond = 1`: their conditioning is what
/// their damping and modes give, `cond_target = None`); the odd ones solve their
/// participation condition number for the target ([`solve_participation_cond`]).
/// Jitter 0.5, `gain_tilt = 1`, [`ANYRIG_FS`], band [`ANYRIG_BAND_HZ`]. The cases
/// are built in parallel; each depends only on the study seed and its index.
pub fn anyrig_cases(study_seed: u64) -> Vec<AnyRigCase> {
    let grid: Vec<_> = case_grid().collect();
    grid.into_par_iter()
        .map(|(index, n, m, zeta)| build_case(study_seed, index, n, m, zeta))
        .collect()
}

/// The case of that id in [`anyrig_cases`] of `study_seed` (built alone, as the whole
/// list builds it), if it is one.
pub fn anyrig_case(study_seed: u64, id: &str) -> Option<AnyRigCase> {
    case_grid()
        .find(|&(_, n, m, zeta)| case_id(n, m, zeta, study_seed) == id)
        .map(|(index, n, m, zeta)| build_case(study_seed, index, n, m, zeta))
}

/// `(index, N, M, damping)` of every case, in the canonical order.
fn case_grid() -> impl Iterator<Item = (u64, usize, usize, f64)> {
    (2..=12usize)
        .flat_map(|n| (0..3usize).map(move |level| (n, level)))
        .enumerate()
        .map(|(index, (n, level))| {
            let zeta = CASE_DAMPING[(n + 2 * level) % CASE_DAMPING.len()];
            (index as u64, n, n * (level + 1), zeta)
        })
}

fn case_id(n: usize, m: usize, zeta: f64, study_seed: u64) -> String {
    format!("n{n}-m{m}-z{}-s{study_seed}", (zeta * 100.0).round())
}

fn build_case(study_seed: u64, index: u64, n: usize, m: usize, zeta: f64) -> AnyRigCase {
    let mut rng = stream(study_seed, index);
    let k = if m == n {
        n
    } else {
        rng.random_range(n..=m.min(2 * n))
    };
    let f_lo = rng.random_range(4.0..8.0);
    let ratio = rng.random_range(6.0f64.ln()..12.0f64.ln()).exp();
    let f_hi = (f_lo * ratio).min(75.0);
    let [c_lo, c_hi] = CASE_COND_RANGE;
    let target = rng.random_range(c_lo.ln()..c_hi.ln()).exp();
    let mut spec = AnyRigSpec {
        band_hz: [f_lo, f_hi],
        damping: [zeta, zeta],
        ..AnyRigSpec::new(n, m, k, rng.next_u64())
    };
    let cond_target = (index % 2 == 1).then_some(target);
    if let Some(target) = cond_target {
        spec.participation_cond = solve_participation_cond(&spec, ANYRIG_BAND_HZ, target);
    }
    AnyRigCase {
        id: case_id(n, m, zeta, study_seed),
        spec,
        band_hz: ANYRIG_BAND_HZ,
        cond_target,
    }
}

/// The participation condition number (>= 1) for which the largest condition number
/// of the spec's continuous FRF over `band` (lines every [`SOLVE_LINE_HZ`]) is
/// `target`, by bisection on its logarithm to 0.5 % of the target; 1 when the rig
/// with orthonormal participation already exceeds the target (its resonances and
/// roll-off alone set a floor), and at most 10^4. The other draws of the spec do not
/// depend on it, so only the singular values of the participation change.
pub fn solve_participation_cond(spec: &AnyRigSpec, band: [f64; 2], target: f64) -> f64 {
    let lines = band_lines(band, SOLVE_LINE_HZ);
    let peak = |kappa: f64| {
        let spec = AnyRigSpec {
            participation_cond: kappa,
            ..spec.clone()
        };
        spec.modal()
            .map_or(f64::NAN, |m| cond_summary(&m.continuous_cond(&lines)).max)
    };
    let (mut lo, mut hi) = (0.0_f64, SOLVE_MAX_COND.ln());
    let floor = peak(1.0);
    if floor.is_nan() || floor >= target {
        return 1.0;
    }
    if peak(SOLVE_MAX_COND) < target {
        return SOLVE_MAX_COND;
    }
    for _ in 0..SOLVE_MAX_STEPS {
        let mid = 0.5 * (lo + hi);
        let c = peak(mid.exp());
        if (c - target).abs() <= 0.005 * target {
            return mid.exp();
        }
        if c < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// Line spacing of [`solve_participation_cond`]'s search, Hz.
pub const SOLVE_LINE_HZ: f64 = 1.0 / 32.0;

const SOLVE_MAX_COND: f64 = 1e4;
const SOLVE_MAX_STEPS: usize = 40;
