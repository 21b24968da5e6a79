//! `twr._twr`: the native module of the Python package `twr`.
//!
//! A thin layer over twr-core, twr-formats and twr-rig. The pure-Python package around
//! it (`python/twr/`) checks and converts the arguments (ranks, dtypes, contiguity,
//! NaN, names the argument in every error) and wraps the results in `Signals`, `Frf`
//! and `Cycles`; this module receives float64 arrays and plain values.
//!
//! Every function runs its Rust body under [`guard`]: an error becomes the Python
//! exception class of `twr._errors` its kind calls for, and a panic (a bug) becomes
//! `twr.TwrInternalError` instead of unwinding across the FFI boundary.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use num_complex::Complex64;
use numpy::ndarray::{Array1, Array2, Array3, ArrayView1, ArrayView2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyType;

use twr_core::durability;
use twr_core::frf::{frf_from_spectra, refuse_dead_inputs, Estimator};
use twr_core::metrics::{compare, MetricOptions};
use twr_core::spectra::{cross_spectra, cross_spectra_with, psd_matrix, Detrend, WelchConfig};
use twr_core::window::Window;
use twr_core::{Rig, Signals};
use twr_rig::{RigParams, VirtualRig};

/// The kinds of failure, each a class of `twr._errors`.
#[derive(Debug, Clone, Copy)]
enum Kind {
    /// Bad input: `TwrValueError` (a `ValueError`).
    Value,
    /// A file could not be read or written: `TwrFileError` (an `OSError`).
    File,
    /// A file does not exist: `TwrFileNotFoundError` (a `FileNotFoundError`).
    NotFound,
    /// The rig refused a drive: `RigError`.
    Rig,
    /// A bug: `TwrInternalError`.
    Internal,
}

impl Kind {
    fn class_name(self) -> &'static str {
        match self {
            Kind::Value => "TwrValueError",
            Kind::File => "TwrFileError",
            Kind::NotFound => "TwrFileNotFoundError",
            Kind::Rig => "RigError",
            Kind::Internal => "TwrInternalError",
        }
    }
}

/// An error on its way to Python.
struct Failure(Kind, String);

type Out<T> = Result<T, Failure>;

fn value_err(msg: impl std::fmt::Display) -> Failure {
    Failure(Kind::Value, msg.to_string())
}

fn to_pyerr(py: Python<'_>, f: Failure) -> PyErr {
    let class = py
        .import("twr._errors")
        .and_then(|m| m.getattr(f.0.class_name()))
        .and_then(|c| c.cast_into::<PyType>().map_err(PyErr::from));
    match class {
        Ok(cls) => PyErr::from_type(cls, f.1),
        // Only when the package is broken: still an exception, never a crash.
        Err(e) => e,
    }
}

/// Runs `f`, turning its failure into the right Python exception and a panic into
/// `TwrInternalError`.
fn guard<T>(py: Python<'_>, f: impl FnOnce() -> Out<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(fail)) => Err(to_pyerr(py, fail)),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(to_pyerr(
                py,
                Failure(
                    Kind::Internal,
                    format!("internal error in twr (please report it): {msg}"),
                ),
            ))
        }
    }
}

fn rows(a: ArrayView2<'_, f64>) -> Vec<Vec<f64>> {
    a.outer_iter().map(|r| r.to_vec()).collect()
}

fn signals(
    what: &str,
    data: ArrayView2<'_, f64>,
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
) -> Out<Signals> {
    Signals::new(fs, names, units, rows(data)).map_err(|e| value_err(format!("{what}: {e}")))
}

fn matrix(v: &[Vec<f64>], n: usize) -> Array2<f64> {
    let mut a = Array2::zeros((v.len(), n));
    for (mut row, src) in a.outer_iter_mut().zip(v) {
        row.assign(&ArrayView1::from(&src[..]));
    }
    a
}

fn welch(block: usize, overlap: f64, window: &str, detrend: &str) -> Out<WelchConfig> {
    let window = Window::from_str(window).map_err(|e| value_err(format!("window: {e}")))?;
    let detrend = Detrend::from_str(detrend).map_err(|e| value_err(format!("detrend: {e}")))?;
    let cfg = WelchConfig {
        block,
        overlap,
        window,
        detrend,
    };
    cfg.validate().map_err(value_err)?;
    Ok(cfg)
}

fn file_failure(e: twr_formats::FormatError) -> Failure {
    let kind = match &e {
        twr_formats::FormatError::Io { cause, .. }
            if cause.kind() == std::io::ErrorKind::NotFound =>
        {
            Kind::NotFound
        }
        _ => Kind::File,
    };
    Failure(kind, e.to_string())
}

type SignalsParts<'py> = (Bound<'py, PyArray2<f64>>, f64, Vec<String>, Vec<String>);

fn signals_parts<'py>(py: Python<'py>, s: Signals) -> SignalsParts<'py> {
    let (fs, names, units, n) = (s.fs(), s.names().to_vec(), s.units().to_vec(), s.len());
    let data = matrix(&s.into_data(), n);
    (data.into_pyarray(py), fs, names, units)
}

/// Reads a time history (CSV or RPC III by extension), in SI units:
/// `(data (channels, samples), fs, names, units)`.
#[pyfunction]
#[pyo3(signature = (path, fs=None))]
fn read<'py>(py: Python<'py>, path: &str, fs: Option<f64>) -> PyResult<SignalsParts<'py>> {
    let path = Path::new(path);
    if !path.exists() {
        return Err(to_pyerr(
            py,
            Failure(Kind::NotFound, format!("{}: no such file", path.display())),
        ));
    }
    let s = guard(py, || {
        twr_formats::read_signals(path, fs).map_err(file_failure)
    })?;
    Ok(signals_parts(py, s))
}

/// Writes a time history atomically (kind by extension).
#[pyfunction]
#[pyo3(signature = (path, data, fs, names, units, binary = false))]
fn write(
    py: Python<'_>,
    path: &str,
    data: PyReadonlyArray2<'_, f64>,
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
    binary: bool,
) -> PyResult<()> {
    let data = data.as_array();
    guard(py, || {
        let path = Path::new(path);
        let kind = twr_formats::kind_of(path).map_err(file_failure)?;
        let s = signals("signals", data, fs, names, units)?;
        if binary {
            if kind != twr_formats::Kind::Uff {
                return Err(value_err(format!(
                    "{}: binary is for a universal file (.uff, .unv); nothing was written",
                    path.display()
                )));
            }
            return twr_formats::write_uff(path, &s, twr_formats::uff::Encoding::Binary)
                .map_err(file_failure);
        }
        twr_formats::write_signals(path, &s).map_err(file_failure)
    })
}

/// One-sided PSDs (scipy `welch`, density scaling): `(freq, psd (channels, lines))`.
#[pyfunction]
fn psd<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    fs: f64,
    block: usize,
    overlap: f64,
    window: &str,
    detrend: &str,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
    let x = x.as_array();
    let (f, p) = guard(py, || {
        let cfg = welch(block, overlap, window, detrend)?;
        let chans = rows(x);
        let refs: Vec<&[f64]> = chans.iter().map(Vec::as_slice).collect();
        psd_matrix(&refs, fs, &cfg).map_err(value_err)
    })?;
    let n = f.len();
    Ok((f.into_pyarray(py), matrix(&p, n).into_pyarray(py)))
}

/// Cross spectral densities `S[line, j, i] = csd(x_i, y_j)` (scipy `csd` convention,
/// conj(X_i) Y_j, density scaling): `(freq, S (lines, ny, nx))`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn csd<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray2<'py, f64>,
    fs: f64,
    block: usize,
    overlap: f64,
    window: &str,
    detrend: &str,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray3<Complex64>>)> {
    let (x, y) = (x.as_array(), y.as_array());
    let (f, s) = guard(py, || {
        let cfg = welch(block, overlap, window, detrend)?;
        let (xc, yc) = (rows(x), rows(y));
        let xr: Vec<&[f64]> = xc.iter().map(Vec::as_slice).collect();
        let yr: Vec<&[f64]> = yc.iter().map(Vec::as_slice).collect();
        let cs = cross_spectra(&xr, &yr, fs, &cfg).map_err(value_err)?;
        let lines = cs.n_lines();
        let mut s = Array3::<Complex64>::zeros((lines, yc.len(), xc.len()));
        for l in 0..lines {
            for j in 0..yc.len() {
                for i in 0..xc.len() {
                    s[[l, j, i]] = cs.sxy_at(i, j, l);
                }
            }
        }
        Ok((cfg.frequencies(fs), s))
    })?;
    Ok((f.into_pyarray(py), s.into_pyarray(py)))
}

type FrfParts<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray3<Complex64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<f64>>,
    usize,
);

/// FRF matrix of `response` to `drive`: `(freq, H (lines, outputs, inputs), multiple
/// coherence (lines, outputs), ordinary coherence (lines, outputs, inputs), condition
/// number of S_xx (lines), number of averages)`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn frf<'py>(
    py: Python<'py>,
    drive: PyReadonlyArray2<'py, f64>,
    response: PyReadonlyArray2<'py, f64>,
    fs: f64,
    block: usize,
    overlap: f64,
    window: &str,
    detrend: &str,
    estimator: &str,
    inputs: Vec<String>,
) -> PyResult<FrfParts<'py>> {
    let (d, r) = (drive.as_array(), response.as_array());
    let out = guard(py, || {
        let cfg = welch(block, overlap, window, detrend)?;
        let est =
            Estimator::from_str(estimator).map_err(|e| value_err(format!("estimator: {e}")))?;
        let names = |p: &str, n: usize| (0..n).map(|k| format!("{p}{k}")).collect::<Vec<_>>();
        let units = |n: usize| vec![String::new(); n];
        let (ni, no) = (d.nrows(), r.nrows());
        if inputs.len() != ni {
            return Err(value_err(format!(
                "inputs: {} names for {ni} drive channels",
                inputs.len()
            )));
        }
        let ds = signals("drive", d, fs, inputs, units(ni))?;
        let rs = signals("response", r, fs, names("y", no), units(no))?;
        // `estimate_frf` in two steps, so that the spectra are held to the inputs
        // being excited (the message names the argument, as every refusal here).
        let xs: Vec<&[f64]> = ds.data().iter().map(Vec::as_slice).collect();
        let ys: Vec<&[f64]> = rs.data().iter().map(Vec::as_slice).collect();
        let cs = cross_spectra_with(&xs, &ys, fs, &cfg, est.syy_mode()).map_err(value_err)?;
        refuse_dead_inputs(&cs, ds.names()).map_err(|e| value_err(format!("drive: {e}")))?;
        let h = frf_from_spectra(&cs, est, ds.names().to_vec(), rs.names().to_vec())
            .map_err(value_err)?;
        let lines = h.n_lines();
        let mut hm = Array3::<Complex64>::zeros((lines, no, ni));
        let mut oc = Array3::<f64>::zeros((lines, no, ni));
        let mut mc = Array2::<f64>::zeros((lines, no));
        for l in 0..lines {
            for o in 0..no {
                mc[[l, o]] = h.coherence[o][l];
                for i in 0..ni {
                    hm[[l, o, i]] = h.h(o, i, l);
                    oc[[l, o, i]] = h.ordinary_coherence[o][i][l];
                }
            }
        }
        Ok((h.freq.clone(), hm, mc, oc, h.condition.clone(), h.averages))
    })?;
    Ok((
        out.0.into_pyarray(py),
        out.1.into_pyarray(py),
        out.2.into_pyarray(py),
        out.3.into_pyarray(py),
        out.4.into_pyarray(py),
        out.5,
    ))
}

/// Error metrics (and with `slopes`, damage) of `response` against `target`, per
/// target channel, as the JSON text of twr's own `ChannelMetrics` records.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (t_data, t_fs, t_names, r_data, r_fs, r_names, band, normalise, block, slopes))]
fn metrics_json(
    py: Python<'_>,
    t_data: PyReadonlyArray2<'_, f64>,
    t_fs: f64,
    t_names: Vec<String>,
    r_data: PyReadonlyArray2<'_, f64>,
    r_fs: f64,
    r_names: Vec<String>,
    band: Option<(f64, f64)>,
    normalise: Vec<(String, String)>,
    block: usize,
    slopes: Option<Vec<f64>>,
) -> PyResult<String> {
    let (td, rd) = (t_data.as_array(), r_data.as_array());
    guard(py, || {
        let tu = vec![String::new(); t_names.len()];
        let ru = vec![String::new(); r_names.len()];
        let t = signals("target", td, t_fs, t_names, tu)?;
        let r = signals("response", rd, r_fs, r_names, ru)?;
        let welch = WelchConfig::with_block(block);
        welch
            .validate()
            .map_err(|e| value_err(format!("block: {e}")))?;
        let opts = MetricOptions {
            band,
            welch,
            normalise_by: normalise,
        };
        let m = compare(&t, &r, &opts).map_err(value_err)?;
        let mut v = serde_json::to_value(&m).map_err(|e| Failure(Kind::Internal, e.to_string()))?;
        if let Some(slopes) = slopes {
            let (t, r) = match band {
                Some((lo, hi)) => (band_limited(&t, lo, hi)?, band_limited(&r, lo, hi)?),
                None => (t, r),
            };
            let d = durability::damage_ratio(&t, &r, &slopes).map_err(value_err)?;
            if let Some(list) = v.as_array_mut() {
                for (c, d) in list.iter_mut().zip(&d) {
                    c["damage"] = serde_json::to_value(&d.slopes)
                        .map_err(|e| Failure(Kind::Internal, e.to_string()))?;
                }
            }
        }
        Ok(v.to_string())
    })
}

/// The same brick-wall band limit the other metrics use.
fn band_limited(s: &Signals, lo: f64, hi: f64) -> Out<Signals> {
    let data = s
        .data()
        .iter()
        .map(|c| twr_core::fftfilt::band_pass(c, s.fs(), lo, hi))
        .collect();
    Signals::new(s.fs(), s.names().to_vec(), s.units().to_vec(), data).map_err(value_err)
}

type CycleParts<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
);

/// Rainflow cycles of `x` (ASTM E1049-85): `(range, mean, count, start, end)` arrays.
#[pyfunction]
fn rainflow<'py>(py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<CycleParts<'py>> {
    let x = x.as_array().to_vec();
    let c = guard(py, || durability::rainflow(&x).map_err(value_err))?;
    let col = |f: &dyn Fn(&durability::Cycle) -> f64| -> Array1<f64> { c.iter().map(f).collect() };
    let idx = |f: &dyn Fn(&durability::Cycle) -> usize| -> Array1<i64> {
        c.iter().map(|c| f(c) as i64).collect()
    };
    Ok((
        col(&|c| c.range).into_pyarray(py),
        col(&|c| c.mean).into_pyarray(py),
        col(&|c| c.count).into_pyarray(py),
        idx(&|c| c.start).into_pyarray(py),
        idx(&|c| c.end).into_pyarray(py),
    ))
}

/// Pseudo-damage `sum n S^m` of `x` for each slope.
#[pyfunction]
fn damage(py: Python<'_>, x: PyReadonlyArray1<'_, f64>, slopes: Vec<f64>) -> PyResult<Vec<f64>> {
    let x = x.as_array().to_vec();
    guard(py, || {
        durability::pseudo_damages(&x, &slopes).map_err(|e| value_err(format!("slope: {e}")))
    })
}

/// Damage ratio response/target per channel and slope, as JSON of `ChannelDamage`.
#[pyfunction]
fn damage_ratio_json(
    py: Python<'_>,
    t_data: PyReadonlyArray2<'_, f64>,
    t_names: Vec<String>,
    r_data: PyReadonlyArray2<'_, f64>,
    r_names: Vec<String>,
    slopes: Vec<f64>,
) -> PyResult<String> {
    let (td, rd) = (t_data.as_array(), r_data.as_array());
    guard(py, || {
        let tu = vec![String::new(); t_names.len()];
        let ru = vec![String::new(); r_names.len()];
        // The sample rate does not enter the damage.
        let t = signals("target", td, 1.0, t_names, tu)?;
        let r = signals("response", rd, 1.0, r_names, ru)?;
        let d = durability::damage_ratio(&t, &r, &slopes).map_err(value_err)?;
        serde_json::to_string(&d).map_err(|e| Failure(Kind::Internal, e.to_string()))
    })
}

/// Up-crossing counts of `x` at each of `levels` (sorted increasing).
#[pyfunction]
fn level_crossings(
    py: Python<'_>,
    x: PyReadonlyArray1<'_, f64>,
    levels: Vec<f64>,
) -> PyResult<Vec<u64>> {
    let x = x.as_array().to_vec();
    guard(py, || {
        if levels.windows(2).any(|w| !(w[0] < w[1])) || levels.iter().any(|l| !l.is_finite()) {
            return Err(value_err("levels: must be finite and strictly increasing"));
        }
        let grid = durability::LevelGrid { levels };
        durability::level_crossings(&x, &grid).map_err(value_err)
    })
}

/// `n` levels at the centres of `n` equal bins over the range of `x`.
#[pyfunction]
fn level_grid(py: Python<'_>, x: PyReadonlyArray1<'_, f64>, n: usize) -> PyResult<Vec<f64>> {
    let x = x.as_array().to_vec();
    guard(py, || {
        durability::LevelGrid::spanning(&x, n)
            .map(|g| g.levels)
            .map_err(|e| value_err(format!("n: {e}")))
    })
}

/// The virtual servo-hydraulic table of MODEL.md (`twr_rig::VirtualRig`).
#[pyclass(name = "_VirtualRig", module = "twr._twr")]
struct PyVirtualRig {
    rig: VirtualRig,
}

#[pymethods]
impl PyVirtualRig {
    /// A preset condition (B, C, D, E, E-prime, F); `seed` seeds every noise source.
    #[staticmethod]
    fn preset(py: Python<'_>, name: &str, seed: u64, noise: bool) -> PyResult<Self> {
        guard(py, || {
            let mut p = RigParams::preset(name).map_err(|e| value_err(format!("name: {e}")))?;
            p.noise |= noise;
            let rig = VirtualRig::new(p, seed).map_err(value_err)?;
            Ok(Self { rig })
        })
    }

    /// A rig from the text of a TOML rig file (`source` names it in errors).
    #[staticmethod]
    fn from_toml(
        py: Python<'_>,
        text: &str,
        source: &str,
        seed: u64,
        noise: bool,
    ) -> PyResult<Self> {
        guard(py, || {
            let mut p = RigParams::from_toml_str(text, source).map_err(value_err)?;
            p.noise |= noise;
            let rig = VirtualRig::new(p, seed).map_err(value_err)?;
            Ok(Self { rig })
        })
    }

    /// Names of the drive channels, in order.
    fn drive_channels(&self) -> Vec<String> {
        self.rig.drive_channels()
    }

    /// Names of the observed (response) channels, in order.
    fn observed_channels(&self) -> Vec<String> {
        self.rig.observed_channels()
    }

    /// Number of plays so far (the noise stream the next play draws from).
    #[getter]
    fn plays(&self) -> u64 {
        self.rig.plays()
    }

    #[setter]
    fn set_plays(&mut self, plays: u64) {
        self.rig.set_plays(plays);
    }

    /// The noise seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.rig.seed()
    }

    /// Plays a drive; returns the response as `(data, fs, names, units)`.
    fn play<'py>(
        &mut self,
        py: Python<'py>,
        data: PyReadonlyArray2<'py, f64>,
        fs: f64,
        names: Vec<String>,
        units: Vec<String>,
    ) -> PyResult<SignalsParts<'py>> {
        let d = data.as_array();
        let rig = &mut self.rig;
        let s = guard(py, || {
            let drive = signals("drive", d, fs, names, units)?;
            rig.play(&drive)
                .map_err(|e| Failure(Kind::Rig, e.to_string()))
        })?;
        Ok(signals_parts(py, s))
    }
}

/// The TWR engine step by step (`twr_engine::stepper::Stepper`): the drive it wants
/// played next, the response submitted back, until it stops.
#[pyclass(name = "_Engine", module = "twr._twr", unsendable)]
struct PyEngine {
    stepper: twr_engine::stepper::Stepper,
}

#[pymethods]
impl PyEngine {
    /// An engine from the text of a run configuration (`source` names it in errors).
    /// `target`: `(data, fs, names, units)`, or `None` for the configuration's own
    /// (`[target]`, paths relative to `base`). Without a `[space]`, the configuration's
    /// `[rig]` (a virtual rig preset or file) describes the channels.
    #[staticmethod]
    #[pyo3(signature = (text, source, base, target=None))]
    fn from_config<'py>(
        py: Python<'py>,
        text: &str,
        source: &str,
        base: &str,
        target: Option<(PyReadonlyArray2<'py, f64>, f64, Vec<String>, Vec<String>)>,
    ) -> PyResult<Self> {
        let target = target.map(|(d, fs, n, u)| (d.as_array().to_owned(), fs, n, u));
        guard(py, || {
            let cfg = twr_session::RunConfig::from_toml_str(text, source).map_err(value_err)?;
            let base = Path::new(base);
            let raw = match target {
                Some((d, fs, n, u)) => signals("target", d.view(), fs, n, u)?,
                None => cfg.load_target(base).map_err(value_err)?,
            };
            let description = match &cfg.space {
                Some(_) => None,
                None => Some(rig_description(&cfg, base)?),
            };
            let engine = cfg.engine(&raw, description.as_ref()).map_err(value_err)?;
            let stepper = twr_engine::stepper::Stepper::new(engine).map_err(value_err)?;
            Ok(Self { stepper })
        })
    }

    /// The drive to play next as `(data, fs, names, units)` and the play's number
    /// (0 the identification, 1 its second pass, 100 + n update n: what `twr run` seeds
    /// the virtual rig's noise of the play with), or `None` when the iteration has
    /// stopped.
    fn next_drive<'py>(&self, py: Python<'py>) -> Option<(SignalsParts<'py>, u64)> {
        self.stepper
            .pending()
            .map(|(id, d)| (signals_parts(py, d.clone()), id.index()))
    }

    /// Submits the response to the pending drive; returns what happened
    /// (`refining`, `identified`, `updated`).
    fn submit<'py>(
        &mut self,
        py: Python<'py>,
        data: PyReadonlyArray2<'py, f64>,
        fs: f64,
        names: Vec<String>,
        units: Vec<String>,
    ) -> PyResult<String> {
        let d = data.as_array();
        let st = &mut self.stepper;
        guard(py, || {
            let r = signals("response", d, fs, names, units)?;
            let ev = st.submit(r).map_err(value_err)?;
            Ok(format!("{ev:?}").to_lowercase())
        })
    }

    /// Whether the iteration has stopped.
    #[getter]
    fn done(&self) -> bool {
        self.stepper.pending().is_none()
    }

    /// The per-update records as JSON (errors per DOF, monitors, what was updated).
    fn history_json(&self) -> String {
        serde_json::to_string(self.stepper.history()).unwrap_or_else(|_| "[]".into())
    }

    /// Why the iteration stopped, as JSON (`null` while it runs).
    fn stop_json(&self) -> String {
        serde_json::to_string(&self.stepper.stop()).unwrap_or_else(|_| "null".into())
    }
}

/// An offline-session error as the Python exception of its kind: a refused response
/// or folder is bad input (`TwrValueError`, the message says why and that nothing
/// changed); files that cannot be read or written are `TwrFileError`.
fn offline_failure(e: twr_session::SessionError) -> Failure {
    use twr_engine::EngineError;
    use twr_session::SessionError;
    match e {
        SessionError::Format(f) => file_failure(f),
        e @ (SessionError::Io { .. }
        | SessionError::Json { .. }
        | SessionError::Toml { .. }
        | SessionError::NotASession { .. }
        | SessionError::Simulated { .. }) => Failure(Kind::File, e.to_string()),
        e @ SessionError::Engine(
            EngineError::Rig(_) | EngineError::ResponseLength { .. } | EngineError::ResponseChannel(_),
        ) => Failure(Kind::Rig, e.to_string()),
        e => value_err(e),
    }
}

fn json_out(v: Result<serde_json::Value, serde_json::Error>) -> Out<String> {
    v.map(|v| v.to_string())
        .map_err(|e| Failure(Kind::Internal, e.to_string()))
}

/// `twr session init CONFIG DIR`: `(JSON {strategy, drive_format, awaiting}, warnings)`.
#[pyfunction]
#[pyo3(signature = (config, folder, format=None, drive_units=None))]
fn offline_init(
    py: Python<'_>,
    config: PathBuf,
    folder: PathBuf,
    format: Option<String>,
    drive_units: Option<String>,
) -> PyResult<(String, Vec<String>)> {
    guard(py, || {
        let mut warnings = Vec::new();
        let started = twr_session::offline::init_from_file(
            &config,
            &folder,
            format.as_deref(),
            drive_units.as_deref(),
            |cfg, base| rig_description(cfg, base).map_err(|f| twr_session::error::config("rig", f.1)),
            |w| warnings.push(w.to_string()),
        )
        .map_err(offline_failure)?;
        let out = serde_json::json!({
            "strategy": started.config.strategy.name(),
            "drive_format": started.files.drive_format,
            "awaiting": started.pending,
        });
        Ok((json_out(Ok(out))?, warnings))
    })
}

/// `twr session next DIR --response FILE`: JSON of the outcome.
#[pyfunction]
#[pyo3(signature = (folder, response, ignore_time=false, accept_config_change=false, accept_si_scale=false))]
fn offline_next(
    py: Python<'_>,
    folder: PathBuf,
    response: PathBuf,
    ignore_time: bool,
    accept_config_change: bool,
    accept_si_scale: bool,
) -> PyResult<String> {
    guard(py, || {
        let opts = twr_session::offline::NextOptions {
            ignore_time,
            accept_config_change,
            accept_si_scale,
            ..Default::default()
        };
        let out = twr_session::offline::next(&folder, &response, &opts).map_err(offline_failure)?;
        json_out(serde_json::to_value(&out))
    })
}

/// `twr session undo DIR`: JSON of the outcome.
#[pyfunction]
fn offline_undo(py: Python<'_>, folder: PathBuf) -> PyResult<String> {
    guard(py, || {
        let out = twr_session::offline::undo(&folder, &Default::default()).map_err(offline_failure)?;
        json_out(serde_json::to_value(&out))
    })
}

/// `twr session status DIR --json`.
#[pyfunction]
fn offline_status(py: Python<'_>, folder: PathBuf) -> PyResult<String> {
    guard(py, || {
        let out = twr_session::offline::status(&folder).map_err(offline_failure)?;
        json_out(serde_json::to_value(&out))
    })
}

/// The channels of the configuration's virtual rig (`[rig]` preset or file).
fn rig_description(cfg: &twr_session::RunConfig, base: &Path) -> Out<twr_core::RigDescription> {
    let what = cfg
        .rig
        .source(base, twr_rig::DEFAULT_PRESET)
        .map_err(value_err)?;
    let model =
        twr_rig::RigModel::load(&what, &twr_rig::Overrides::default()).map_err(value_err)?;
    Ok(model.describe())
}

/// The native module of `twr`.
#[pymodule]
fn _twr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(write, m)?)?;
    m.add_function(wrap_pyfunction!(psd, m)?)?;
    m.add_function(wrap_pyfunction!(csd, m)?)?;
    m.add_function(wrap_pyfunction!(frf, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_json, m)?)?;
    m.add_function(wrap_pyfunction!(rainflow, m)?)?;
    m.add_function(wrap_pyfunction!(damage, m)?)?;
    m.add_function(wrap_pyfunction!(damage_ratio_json, m)?)?;
    m.add_function(wrap_pyfunction!(level_crossings, m)?)?;
    m.add_function(wrap_pyfunction!(level_grid, m)?)?;
    m.add_function(wrap_pyfunction!(offline_init, m)?)?;
    m.add_function(wrap_pyfunction!(offline_next, m)?)?;
    m.add_function(wrap_pyfunction!(offline_undo, m)?)?;
    m.add_function(wrap_pyfunction!(offline_status, m)?)?;
    m.add_class::<PyVirtualRig>()?;
    m.add_class::<PyEngine>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The limits the Python layer checks before it calls in, from their one home.
    m.add("MAX_SLOPE", twr_core::durability::MAX_SLOPE)?;
    m.add("PLAUSIBLE_FS", twr_formats::stream::PLAUSIBLE_FS)?;
    m.add("MAX_PLAY", twr_rig::MAX_PLAY)?;
    Ok(())
}
