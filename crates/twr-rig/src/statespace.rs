//! A linear state-space rig from a file (`kind = "statespace"`, issue 12's contract):
//! the way a user plugs in a model of their own rig.
//!
//! ```toml
//! kind = "statespace"
//! time = "discrete"            # or "continuous" (discretised by zero-order hold at fs)
//! fs = 1024.0                  # Hz: the only rate the rig plays
//! inputs = ["d1", "d2"]
//! outputs = ["y1", "y2", "y3"]
//! units_in = ["m", "m"]
//! units_out = ["m", "m", "m/s^2"]
//! a = [[0.9, 0.1], [0.0, 0.8]] # n x n, rows as arrays
//! b = [[1.0, 0.0], [0.0, 1.0]] # n x N
//! c = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]   # M x n
//! d = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]   # M x N (absent: zero)
//! ```
//!
//! Every play starts from rest (x = 0): `x[k+1] = A x[k] + B u[k]`,
//! `y[k] = C x[k] + D u[k]` (scipy's `dlsim` convention). A continuous model
//! `x' = A x + B u` is discretised exactly for inputs held over each sample
//! (a zero-order hold through the matrix exponential, scipy's `cont2discrete(method="zoh")`). Everything is
//! validated when the file is read; the schema is in `STATESPACE.md`.

use crate::shared::lti::zoh;
use crate::shared::modal::{eigenvalues, sort_by_magnitude, spectral_radius, Pole};
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;
use twr_core::linalg::cond;
use twr_core::rig::check_drive_channels;
use twr_core::{Rig, RigError, Signals};

/// Units a state-space rig may name: the SI units twr computes in (files in other
/// units are converted to these on reading). `"1"` is dimensionless.
pub const SI_UNITS: [&str; 16] = [
    "m", "rad", "m/s", "rad/s", "m/s^2", "rad/s^2", "N", "N m", "Pa", "V", "A", "s", "kg",
    "strain", "1", "m^3/s",
];

/// Why a state-space rig file was refused: always the file, the key and the value or
/// shape, and what is allowed.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{source_name}: `{key}` {problem}")]
pub struct StateSpaceError {
    /// The file (or "state-space rig" when built in memory).
    pub source_name: String,
    /// The offending key, e.g. `b` or `a[2][0]` or `units_out[3]`.
    pub key: String,
    /// What is wrong and what is allowed, as the rest of the sentence.
    pub problem: String,
}

/// Whether the matrices are a discrete or a continuous model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeDomain {
    /// `x[k+1] = A x[k] + B u[k]` at `fs`.
    Discrete,
    /// `x' = A x + B u`, discretised by zero-order hold at `fs`.
    Continuous,
}

/// The state-space rig file as written (after `kind` is taken out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceSpec {
    /// Descriptive name (default: "statespace").
    #[serde(default = "default_name")]
    pub name: String,
    /// `discrete` or `continuous`.
    pub time: TimeDomain,
    /// Sample rate, Hz: the rate of the matrices (discrete) or of the zero-order hold
    /// (continuous), and the only rate the rig plays.
    pub fs: f64,
    /// Input (drive) channel names, N of them.
    pub inputs: Vec<String>,
    /// Output (response) channel names, M of them.
    pub outputs: Vec<String>,
    /// SI unit of each input ([`SI_UNITS`]).
    pub units_in: Vec<String>,
    /// SI unit of each output ([`SI_UNITS`]).
    pub units_out: Vec<String>,
    /// State matrix, n x n, rows as arrays.
    pub a: Vec<Vec<f64>>,
    /// Input matrix, n x N.
    pub b: Vec<Vec<f64>>,
    /// Output matrix, M x n.
    pub c: Vec<Vec<f64>>,
    /// Feed-through matrix, M x N; absent: zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d: Option<Vec<Vec<f64>>>,
    /// Accept a model whose discrete A has a spectral radius >= 1 (unstable or
    /// marginally stable: integrators, undamped modes). Off by default: such a rig's
    /// response grows without bound or drifts, which TWR cannot iterate.
    #[serde(default)]
    pub allow_unstable: bool,
}

fn default_name() -> String {
    "statespace".into()
}

/// A validated, discretised state-space rig.
#[derive(Debug, Clone)]
pub struct StateSpaceRig {
    spec: StateSpaceSpec,
    phi: DMatrix<f64>,
    gamma: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    spectral_radius: f64,
}

/// `rig info` of a state-space rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateSpaceInfo {
    /// The rig file's content.
    pub spec: StateSpaceSpec,
    /// Number of states n.
    pub states: usize,
    /// Poles of the discrete model (eigenvalues of the discrete A), with their
    /// continuous equivalents s = ln(z) fs, sorted by |z| descending.
    pub poles: Vec<Pole>,
    /// Largest |z|.
    pub spectral_radius: f64,
    /// True when every |z| < 1.
    pub stable: bool,
    /// Static gains `C (I - A)^-1 B + D` of the discrete model, outputs x inputs (rows
    /// per output); absent when a pole sits at z = 1 (an integrator).
    pub dc_gain: Option<Vec<Vec<f64>>>,
}

impl StateSpaceSpec {
    /// The spec as a complete rig file (`kind = "statespace"` first, then every key),
    /// which [`StateSpaceSpec::from_table`] and `RigModel::load` read back to the same
    /// spec, bit for bit (TOML floats are written in their shortest round-trip form).
    /// `source` names the rig in an error.
    pub fn to_toml_string(&self, source: &str) -> Result<String, StateSpaceError> {
        toml::to_string(self)
            .map(|body| format!("kind = \"statespace\"\n{body}"))
            .map_err(|e| StateSpaceError {
                source_name: source.into(),
                key: "(file)".into(),
                problem: format!("cannot be written as TOML: {e}"),
            })
    }

    /// Reads the spec from a TOML table without its `kind` key; errors name `source`.
    pub fn from_table(table: toml::Table, source: &str) -> Result<Self, StateSpaceError> {
        StateSpaceSpec::deserialize(toml::Value::Table(table)).map_err(|e| {
            let msg = e.to_string();
            let msg = msg.trim_end();
            // serde names the key in its message ("missing field `a`", "unknown field `q`")
            let key = msg
                .split('`')
                .nth(1)
                .map(str::to_string)
                .unwrap_or_else(|| "(file)".into());
            StateSpaceError {
                source_name: source.into(),
                key,
                problem: format!(
                    "refused: {msg} (keys: name, time, fs, inputs, outputs, units_in, \
                     units_out, a, b, c, d, allow_unstable)"
                ),
            }
        })
    }
}

impl StateSpaceRig {
    /// Validates the spec and discretises it; `source` names the file in errors.
    pub fn new(spec: StateSpaceSpec, source: &str) -> Result<Self, StateSpaceError> {
        let err = |key: &str, problem: String| StateSpaceError {
            source_name: source.into(),
            key: key.into(),
            problem,
        };
        if !(spec.fs.is_finite() && spec.fs > 0.0) {
            return Err(err(
                "fs",
                format!(
                    "= {}: must be a finite, positive sample rate in Hz",
                    spec.fs
                ),
            ));
        }
        check_names("inputs", &spec.inputs, &err)?;
        check_names("outputs", &spec.outputs, &err)?;
        check_units(
            "units_in",
            &spec.units_in,
            spec.inputs.len(),
            "inputs",
            &err,
        )?;
        check_units(
            "units_out",
            &spec.units_out,
            spec.outputs.len(),
            "outputs",
            &err,
        )?;
        let n = spec.a.len();
        if n == 0 {
            return Err(err(
                "a",
                "is empty: the model needs at least one state (n x n, n >= 1)".into(),
            ));
        }
        let (ni, no) = (spec.inputs.len(), spec.outputs.len());
        let a = matrix(
            "a",
            &spec.a,
            n,
            n,
            "n x n, n = the number of rows of `a`",
            &err,
        )?;
        let b = matrix("b", &spec.b, n, ni, "n x N (states x inputs)", &err)?;
        let c = matrix("c", &spec.c, no, n, "M x n (outputs x states)", &err)?;
        let d = match &spec.d {
            Some(d) => matrix("d", d, no, ni, "M x N (outputs x inputs)", &err)?,
            None => DMatrix::zeros(no, ni),
        };
        let (phi, gamma) = match spec.time {
            TimeDomain::Discrete => (a, b),
            TimeDomain::Continuous => {
                let (phi, gamma) = zoh(&a, &b, 1.0 / spec.fs);
                if phi.iter().chain(gamma.iter()).any(|v| !v.is_finite()) {
                    return Err(err(
                        "a",
                        format!(
                            "cannot be discretised at fs = {} Hz: the matrix exponential \
                             overflows (poles far in the right half-plane)",
                            spec.fs
                        ),
                    ));
                }
                (phi, gamma)
            }
        };
        let spectral_radius = spectral_radius(eigenvalues(&phi).iter().map(|z| z.norm()));
        if spectral_radius.is_nan() {
            return Err(err(
                "a",
                "gives a discrete model whose eigenvalues could not be computed (the QR \
                 iteration did not converge): its stability is unknown"
                    .to_string(),
            ));
        }
        if spectral_radius >= 1.0 && !spec.allow_unstable {
            return Err(err(
                "a",
                format!(
                    "gives a discrete model with spectral radius {spectral_radius:.6} >= 1 \
                     (unstable or marginally stable: its response grows or drifts); \
                     refused unless `allow_unstable = true`"
                ),
            ));
        }
        Ok(StateSpaceRig {
            spec,
            phi,
            gamma,
            c,
            d,
            spectral_radius,
        })
    }

    /// Reads a rig file's table (without `kind`).
    pub fn from_table(table: toml::Table, source: &str) -> Result<Self, StateSpaceError> {
        Self::new(StateSpaceSpec::from_table(table, source)?, source)
    }

    /// The spec as read.
    pub fn spec(&self) -> &StateSpaceSpec {
        &self.spec
    }

    /// The discrete model `(A_d, B_d, C, D)` at `fs`.
    pub fn discrete(&self) -> (&DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>, &DMatrix<f64>) {
        (&self.phi, &self.gamma, &self.c, &self.d)
    }

    /// Poles, stability and static gains.
    pub fn info(&self) -> StateSpaceInfo {
        let fs = self.spec.fs;
        let mut poles: Vec<Pole> = eigenvalues(&self.phi)
            .into_iter()
            .map(|z| Pole::at_rate(z, fs))
            .collect();
        sort_by_magnitude(&mut poles);
        let n = self.phi.nrows();
        let dc_gain = (DMatrix::<f64>::identity(n, n) - &self.phi)
            .lu()
            .solve(&self.gamma)
            .filter(|_| poles.iter().all(|p| (p.z_re - 1.0).hypot(p.z_im) > 1e-9))
            .map(|x| {
                let g = &self.c * x + &self.d;
                (0..g.nrows())
                    .map(|r| (0..g.ncols()).map(|c| g[(r, c)]).collect())
                    .collect()
            });
        StateSpaceInfo {
            spec: self.spec.clone(),
            states: n,
            poles,
            spectral_radius: self.spectral_radius,
            stable: self.spectral_radius < 1.0,
            dc_gain,
        }
    }

    /// The exact frequency response of the rig as it plays, one `M x N` matrix (outputs x
    /// inputs, dimensionless ratios of the outputs' units to the inputs') per frequency
    /// of `freqs_hz` (Hz): `H(z) = C (z I - A_d)^-1 B_d + D` at `z = exp(j 2 pi f / fs)`.
    ///
    /// It is the transfer function of the **discrete** model `(A_d, B_d, C, D)`, the
    /// matrices [`StateSpaceRig::play`](twr_core::Rig::play) steps, not the continuous
    /// `C (j w I - A)^-1 B + D` of a `time = "continuous"` file: a play holds each drive
    /// sample for 1/fs (the zero-order hold), which delays and shapes the response (a
    /// phase lag of about `pi f / fs`, 2.9 degrees at 16 Hz at 1024 Hz, and a gain near
    /// Nyquist that the continuous model does not have). A steady sine of frequency `f`
    /// played on the rig leaves exactly `|H| sin(2 pi f t + arg H)` at the samples, so
    /// an FRF identified from the rig's plays converges to this one, and this one is
    /// the reference to compare it with. Periodic in `f` with period `fs`.
    ///
    /// Each line is one complex LU solve of the `n x n` system. A line whose `z` is
    /// exactly a pole (possible only with `allow_unstable`) is `NaN` throughout.
    pub fn frf(&self, freqs_hz: &[f64]) -> Vec<DMatrix<Complex64>> {
        let phi = self.phi.map(real);
        let gamma = self.gamma.map(real);
        let c = self.c.map(real);
        let d = self.d.map(real);
        let fs = self.spec.fs;
        freqs_hz
            .par_iter()
            .map(|&f| discrete_frf_line(&phi, &gamma, &c, &d, f / fs))
            .collect()
    }

    /// The 2-norm condition number `sigma_max / sigma_min` of the exact FRF
    /// ([`StateSpaceRig::frf`]) at each frequency of `freqs_hz` (Hz): how much a
    /// least-squares inverse of that line amplifies relative errors (1 for an
    /// isometry, `inf` where the rig loses a direction).
    pub fn frf_cond(&self, freqs_hz: &[f64]) -> Vec<f64> {
        cond_per_line(&self.frf(freqs_hz))
    }

    fn units_out(&self) -> Vec<String> {
        self.spec.units_out.clone()
    }
}

fn real(v: f64) -> Complex64 {
    Complex64::new(v, 0.0)
}

/// `C (z I - A)^-1 B + D` at `z = exp(j 2 pi f_norm)` (`f_norm` = f / fs).
fn discrete_frf_line(
    a: &DMatrix<Complex64>,
    b: &DMatrix<Complex64>,
    c: &DMatrix<Complex64>,
    d: &DMatrix<Complex64>,
    f_norm: f64,
) -> DMatrix<Complex64> {
    let n = a.nrows();
    let z = Complex64::from_polar(1.0, 2.0 * PI * f_norm);
    let resolvent = DMatrix::from_diagonal_element(n, n, z) - a;
    match resolvent.lu().solve(b) {
        Some(x) => c * x + d,
        None => DMatrix::from_element(d.nrows(), d.ncols(), Complex64::new(f64::NAN, f64::NAN)),
    }
}

/// The 2-norm condition number `sigma_max / sigma_min` of each FRF line (over its
/// `min(M, N)` singular values; `inf` for a rank-deficient line, `NaN` for a line with
/// non-finite entries), as `twr_core::linalg::cond` computes it.
pub fn cond_per_line(frf: &[DMatrix<Complex64>]) -> Vec<f64> {
    frf.par_iter().map(|h| cond(h.as_view())).collect()
}

fn check_names<E>(key: &str, names: &[String], err: &E) -> Result<(), StateSpaceError>
where
    E: Fn(&str, String) -> StateSpaceError,
{
    if names.is_empty() {
        return Err(err(key, "is empty: give at least one channel name".into()));
    }
    for (i, n) in names.iter().enumerate() {
        if n.trim().is_empty() || n.trim() != n {
            return Err(err(
                &format!("{key}[{i}]"),
                format!("= \"{n}\": a channel name must be non-empty without surrounding spaces"),
            ));
        }
        if let Some(j) = names[..i].iter().position(|m| m == n) {
            return Err(err(
                &format!("{key}[{i}]"),
                format!("= \"{n}\" duplicates `{key}[{j}]`: channel names must be unique"),
            ));
        }
    }
    Ok(())
}

fn check_units<E>(
    key: &str,
    units: &[String],
    want: usize,
    names_key: &str,
    err: &E,
) -> Result<(), StateSpaceError>
where
    E: Fn(&str, String) -> StateSpaceError,
{
    if units.len() != want {
        return Err(err(
            key,
            format!(
                "has {} entries, expected {want} (one per entry of `{names_key}`)",
                units.len()
            ),
        ));
    }
    for (i, u) in units.iter().enumerate() {
        if !SI_UNITS.contains(&u.as_str()) {
            return Err(err(
                &format!("{key}[{i}]"),
                format!(
                    "= \"{u}\" is not an SI unit twr computes in (allowed: {})",
                    SI_UNITS.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

fn matrix<E>(
    key: &str,
    rows: &[Vec<f64>],
    nr: usize,
    nc: usize,
    shape: &str,
    err: &E,
) -> Result<DMatrix<f64>, StateSpaceError>
where
    E: Fn(&str, String) -> StateSpaceError,
{
    if rows.len() != nr {
        return Err(err(
            key,
            format!(
                "has {} rows, expected {nr}: its shape must be {nr} x {nc} ({shape})",
                rows.len()
            ),
        ));
    }
    for (r, row) in rows.iter().enumerate() {
        if row.len() != nc {
            return Err(err(
                &format!("{key}[{r}]"),
                format!(
                    "has {} entries, expected {nc}: `{key}` must be {nr} x {nc} ({shape})",
                    row.len()
                ),
            ));
        }
        if let Some(c) = row.iter().position(|v| !v.is_finite()) {
            return Err(err(
                &format!("{key}[{r}][{c}]"),
                format!("= {}: matrix entries must be finite", row[c]),
            ));
        }
    }
    Ok(DMatrix::from_fn(nr, nc, |r, c| rows[r][c]))
}

impl Rig for StateSpaceRig {
    fn drive_channels(&self) -> Vec<String> {
        self.spec.inputs.clone()
    }

    fn observed_channels(&self) -> Vec<String> {
        self.spec.outputs.clone()
    }

    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError> {
        check_drive_channels(&self.spec.inputs, drive)?;
        let fs = self.spec.fs;
        if (drive.fs() - fs).abs() > 1e-9 * fs {
            return Err(RigError::SampleRate {
                fs: drive.fs(),
                reason: format!(
                    "the state-space rig '{}' is a discrete model at {fs} Hz and plays \
                     drives at exactly that rate (resample the drive)",
                    self.spec.name
                ),
            });
        }
        for (i, u) in drive.units().iter().enumerate() {
            if !u.is_empty() && *u != self.spec.units_in[i] {
                return Err(RigError::Other(format!(
                    "drive channel '{}' is in '{u}' but the state-space rig '{}' takes '{}'",
                    self.spec.inputs[i], self.spec.name, self.spec.units_in[i]
                )));
            }
        }
        let n = drive.len();
        let ns = self.phi.nrows();
        let no = self.c.nrows();
        let mut x = DVector::<f64>::zeros(ns);
        let mut u = DVector::<f64>::zeros(drive.n_channels());
        let mut out: Vec<Vec<f64>> = (0..no).map(|_| Vec::with_capacity(n)).collect();
        for k in 0..n {
            for (c, v) in u.iter_mut().enumerate() {
                *v = drive.channel(c)[k];
            }
            let y = &self.c * &x + &self.d * &u;
            for (o, ch) in out.iter_mut().enumerate() {
                ch.push(y[o]);
            }
            x = &self.phi * &x + &self.gamma * &u;
        }
        if let Some((o, i)) = out
            .iter()
            .enumerate()
            .find_map(|(o, ch)| ch.iter().position(|v| !v.is_finite()).map(|i| (o, i)))
        {
            return Err(RigError::Other(format!(
                "the state-space rig '{}' diverged: output '{}' is not finite at sample {i}",
                self.spec.name, self.spec.outputs[o]
            )));
        }
        Signals::new(fs, self.spec.outputs.clone(), self.units_out(), out)
            .map_err(|e| RigError::Other(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_order(time: &str, a: f64, b: f64, fs: f64) -> String {
        format!(
            "time = \"{time}\"\nfs = {fs}\ninputs = [\"u\"]\noutputs = [\"y\"]\n\
             units_in = [\"V\"]\nunits_out = [\"m\"]\na = [[{a}]]\nb = [[{b}]]\nc = [[1.0]]\n"
        )
    }

    fn load(text: &str) -> Result<StateSpaceRig, StateSpaceError> {
        StateSpaceRig::from_table(text.parse().unwrap(), "ss.toml")
    }

    #[test]
    fn continuous_first_order_step_is_exact() {
        // x' = -a x + b u: for a unit step held over samples, x[k] = (b/a)(1 - e^{-a k T})
        let (a, b, fs) = (20.0, 5.0, 100.0);
        let mut rig = load(&first_order("continuous", -a, b, fs)).unwrap();
        let drive = Signals::from_channels(fs, &["u"], vec![vec![1.0; 50]]).unwrap();
        let y = rig.play(&drive).unwrap();
        for (k, v) in y.channel(0).iter().enumerate() {
            let want = b / a * (1.0 - (-a * k as f64 / fs).exp());
            assert!((v - want).abs() < 1e-14, "k {k}: {v} vs {want}");
        }
        let info = rig.info();
        assert!(info.stable);
        assert!((info.poles[0].z_re - (-a / fs).exp()).abs() < 1e-15);
        assert!((info.poles[0].s_re + a).abs() < 1e-9);
        assert!((info.dc_gain.unwrap()[0][0] - b / a).abs() < 1e-12);
    }

    #[test]
    fn discrete_second_order_matches_its_recursion() {
        // a damped oscillator z = r e^{+/- i w}: impulse response r^k sin((k) w) / sin w
        let (r, w): (f64, f64) = (0.95, 0.3);
        let text = format!(
            "time = \"discrete\"\nfs = 10.0\ninputs = [\"u\"]\noutputs = [\"y\", \"v\"]\n\
             units_in = [\"N\"]\nunits_out = [\"m\", \"m\"]\n\
             a = [[{}, {}], [1.0, 0.0]]\nb = [[1.0], [0.0]]\nc = [[1.0, 0.0], [0.0, 1.0]]\n\
             d = [[0.0], [2.0]]\n",
            2.0 * r * w.cos(),
            -r * r
        );
        let mut rig = load(&text).unwrap();
        let mut u = vec![0.0; 40];
        u[0] = 1.0;
        let y = rig
            .play(&Signals::from_channels(10.0, &["u"], vec![u]).unwrap())
            .unwrap();
        for k in 1..40 {
            let want = r.powi(k as i32 - 1) * ((k as f64) * w).sin() / w.sin();
            assert!((y.channel(0)[k] - want).abs() < 1e-12, "k {k}");
        }
        assert_eq!(y.channel(0)[0], 0.0);
        assert_eq!(y.channel(1)[0], 2.0); // feed-through
        let info = rig.info();
        assert!((info.spectral_radius - r).abs() < 1e-12);
        assert!((info.poles[0].s_im.abs() - w * 10.0).abs() < 1e-9);
    }

    #[test]
    fn refusals_name_the_key_and_the_shape() {
        let base = first_order("discrete", 0.5, 1.0, 100.0);
        let e = load(&base.replace("b = [[1]]", "b = [[1.0, 2.0]]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`b[0]`") && e.contains("expected 1"), "{e}");
        let e = load(&base.replace("c = [[1.0]]", "c = [[1.0], [2.0]]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`c`") && e.contains("2 rows, expected 1"), "{e}");
        let e = load(&base.replace("a = [[0.5]]", "a = [[nan]]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`a[0][0]`") && e.contains("NaN"), "{e}");
        let e = load(&base.replace("a = [[0.5]]", "a = [[1.0]]"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("spectral radius 1.0") && e.contains("allow_unstable"),
            "{e}"
        );
        assert!(load(&format!(
            "{}allow_unstable = true\n",
            base.replace("[[0.5]]", "[[1.0]]")
        ))
        .is_ok());
        let e = load(&base.replace("[\"m\"]", "[\"furlong\"]"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`units_out[0]`") && e.contains("furlong"), "{e}");
        let e = load(&base.replace("[\"y\"]", "[\"y\", \"y\"]"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`outputs[1]`") && e.contains("duplicates"),
            "{e}"
        );
        let e = load(&format!("{base}q = 1\n")).unwrap_err().to_string();
        assert!(e.contains("ss.toml") && e.contains("`q`"), "{e}");
        let e = load(&base.replace("fs = 100", "fs = -1"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`fs`") && e.contains("-1"), "{e}");
        let e = load(&first_order("continuous", 5.0, 1.0, 10.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("spectral radius"), "{e}");
    }

    #[test]
    fn plays_only_at_its_own_rate_and_units() {
        let mut rig = load(&first_order("discrete", 0.5, 1.0, 100.0)).unwrap();
        let d = Signals::from_channels(200.0, &["u"], vec![vec![0.0; 4]]).unwrap();
        let e = rig.play(&d).unwrap_err().to_string();
        assert!(e.contains("200") && e.contains("100 Hz"), "{e}");
        let d = Signals::new(
            100.0,
            vec!["u".into()],
            vec!["m".into()],
            vec![vec![0.0; 4]],
        )
        .unwrap();
        let e = rig.play(&d).unwrap_err().to_string();
        assert!(e.contains("'m'") && e.contains("'V'"), "{e}");
    }
}
