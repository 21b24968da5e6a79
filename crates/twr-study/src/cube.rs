//! The paper's table 1 on the virtual 6-DOF CUBE (MODEL.md "Targets"): the lab's SDOF
//! TWR (Z, 450 kg rigid payload, 5-150 Hz, 0.6 g rms) and MDOF TWR (the quarter car on
//! the table, its spindle's x, y, z accelerations, 5-150 Hz, 3 g peak vertical), each
//! with three strategies: `translations` (the target's translations controlled, the
//! rotations left to the PID, as the lab ran it), `modal` (all six drive DOFs, the
//! rotations controlled to zero) and `staged` (translations, then rotations: the
//! paper's 2-stage rule in 6-DOF, each group's update from its rows of the whole
//! inverse, [`twr_iter::strategy::StagedInverse::Whole`]).
//!
//! Rows:
//! - `sdof`: TWR on the table's six DOFs from the actuator LVDTs (the `cube6` control
//!   space, metres and radians); the Z target is an acceleration spectrum flat in 5-150
//!   Hz turned into a table displacement (acceleration flat means displacement PSD
//!   proportional to f^-4).
//! - `mdof`: remote parameter control, the row the paper's table 1 reports. The six
//!   drive DOFs are the table's (X .. Yaw, through the cube6 drive map); the response
//!   DOFs are seven, from 13 accelerometer channels (M > N: the weighted, regularised
//!   least-squares inverse): `spindle_ax spindle_ay spindle_az` (the target), `body_az`
//!   (the quarter body, also in the road measurement) and the table's angular
//!   accelerations `Roll Pitch Yaw` (rad/s^2, from the three table accelerometers,
//!   target zero). The vertical target is an ISO 8608 road (PSD proportional to f^-2,
//!   5-150 Hz) run through the quarter car ([`twr_rig::cube6::QuarterCar::road_response`])
//!   and scaled to 3 g peak at the spindle; x and y are band-limited random (flat, 5-150
//!   Hz) at 1/3 and 1/4 of the vertical rms (MODEL.md \[est\]).
//! - `mdof-table`: the quarter car on the table, but TWR on the table's own X, Y, Z (the
//!   cube6 space, targets as table displacements like `sdof`): what the lab's table
//!   motion would be iterated on without the spindle sensors.
//!
//! Errors (accelerations): relative rms error, max |ASD error| in 5-150 Hz and the
//! relative rms error in 55-85 Hz (the paper's figure 2 band). `sdof` and `mdof-table`
//! evaluate the table's true motion (second differences at the sample rate: the LVDTs'
//! noise, differentiated twice, would stand in for accelerometers badly) on `X Y Z Roll
//! Pitch Yaw`; `mdof` evaluates its response DOFs as the accelerometers give them,
//! in the study file keyed `X Y Z body_az Roll Pitch Yaw` (X, Y, Z being the spindle's
//! `spindle_ax spindle_ay spindle_az`, so every row has the six keys). A
//! zero-target DOF's errors are relative to the largest translation target (rotations in
//! rad/s^2 against m/s^2, as the 2-DOF study puts P against Z); its ASD error is not
//! defined (NaN, `null` in JSON).
//!
//! Case ids: `sdof/translations`, `sdof/modal`, `sdof/staged`, `mdof/...`,
//! `mdof-table/...`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::noise::{NoiseSpec, Shape};
use twr_core::spectra::{psd, WelchConfig};
use twr_core::{Kinematics, RigDescription, SignalError, Signals};
use twr_engine::robust::RobustConfig;
use twr_engine::run::Player;
use twr_engine::strategy::{StagedInverse, StagedSpec, StrategyKind};
use twr_engine::PlayId;
use twr_engine::{EngineError, StrategySpec};
use twr_rig::cube6::{ACCELEROMETERS, QC_CHANNELS};
use twr_rig::{Cube6Params, Observes, Overrides, RigModel, SimRig};
use twr_session::config::{Prepared, RunConfig, SpaceKind, SpaceSpec};

use crate::error::{CaseError, StudyError};
use crate::framework::{CaseId, Study};
use crate::json::f64_or_nan;
use crate::twr::{monitor_space, stop_name};

/// Standard gravity, m/s^2.
const G: f64 = 9.806_65;
/// The six DOFs of the table, in the study file's order (rows `sdof`, `mdof-table`).
pub const DOFS: [&str; 6] = ["X", "Y", "Z", "Roll", "Pitch", "Yaw"];
/// The response DOFs of row `mdof`, in the study file's order: the spindle's and the
/// body's accelerations (m/s^2) and the table's angular accelerations (rad/s^2).
pub const SPINDLE_DOFS: [&str; 7] = [
    "spindle_ax",
    "spindle_ay",
    "spindle_az",
    "body_az",
    "Roll",
    "Pitch",
    "Yaw",
];
/// The keys of row `mdof`'s errors in the study file: [`SPINDLE_DOFS`] with the
/// spindle's x, y, z accelerations as `X Y Z`, so every row's `dofs` hold X, Y, Z,
/// Roll, Pitch, Yaw (issue 12's JSON contract; on `mdof` they are the spindle's
/// translations and the table's rotations) and `mdof` adds `body_az`.
pub const SPINDLE_KEYS: [&str; 7] = ["X", "Y", "Z", "body_az", "Roll", "Pitch", "Yaw"];
/// The target band (table 1), Hz.
const BAND: (f64, f64) = (5.0, 150.0);
/// The band the paper's figure 2 shows worst, Hz.
const BAND_55_85: (f64, f64) = (55.0, 85.0);
/// The band of identification and inverse, Hz: the target band with room for the
/// inverse's roll-offs.
const TWR_BAND: (f64, f64) = (2.0, 170.0);
/// The weight of the table's angular accelerations (rad/s^2) against the spindle's
/// accelerations (m/s^2) in the `mdof` least-squares inverse, m: a rotation counts as
/// the tangential acceleration this far from O. The spindle follows the table through
/// a 17 Hz bush, so at 150 Hz its rows of the FRF are about 1/80 of the table's and,
/// with weight 1, the truncated SVD (1 % of the largest singular value) drops them
/// (measured, noise off: modal leaves 62 % rms in spindle_ax with weight 1, 0.02 % with
/// 0.1; with 0.01 the rotations keep 3.8 %).
const ROTATION_WEIGHT_M: f64 = 0.1;
/// The rig preset of row `sdof`: the table with its 450 kg rigid payload.
const PAYLOAD: &str = "cube6-450";
/// The rig preset of rows `mdof` and `mdof-table`: the quarter car on the table.
const QC: &str = "cube6-qc";
/// The names of the table 1 rows.
pub const ROWS: [&str; 3] = ["sdof", "mdof", "mdof-table"];
/// The strategies of each row.
pub const STRATEGIES: [&str; 3] = ["translations", "modal", "staged"];

/// The DOFs a row's errors are keyed by, in order.
pub fn row_dofs(row: &str) -> &'static [&'static str] {
    if row == "mdof" {
        &SPINDLE_KEYS
    } else {
        &DOFS
    }
}

/// The keys of the translation DOFs in every row's errors (those with a target; the
/// errors of a zero-target DOF are relative to the largest of them).
#[cfg(test)]
fn row_translations(_row: &str) -> &'static [&'static str] {
    &DOFS[..3]
}

/// Settings of the cube study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CubeSettings {
    /// Seed of the SI noise, of the targets and of the rig's noise.
    pub seed: u64,
    /// Duration of each target, s.
    pub target_s: f64,
    /// Updates per strategy (the staged strategy: per group).
    pub updates: usize,
    /// The rig's sensor and hydraulic noise (MODEL.md levels).
    pub noise: bool,
    /// SDOF vertical acceleration, m/s^2 rms (table 1: 0.6 g).
    pub sdof_rms_m_s2: f64,
    /// MDOF vertical acceleration peak, m/s^2 (table 1: 3 g).
    pub mdof_peak_m_s2: f64,
}

impl Default for CubeSettings {
    fn default() -> Self {
        Self {
            seed: 1,
            target_s: 30.0,
            updates: 8,
            noise: false,
            sdof_rms_m_s2: 0.6 * G,
            mdof_peak_m_s2: 3.0 * G,
        }
    }
}

/// The errors of one DOF (accelerations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofErrors {
    /// Relative rms error of the acceleration (fraction).
    #[serde(deserialize_with = "f64_or_nan")]
    pub rms_error: f64,
    /// Max |10 log10(response ASD / target ASD)| over 5-150 Hz, dB (NaN: zero target).
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_asd_db: f64,
    /// Relative rms error in 55-85 Hz (fraction).
    #[serde(deserialize_with = "f64_or_nan")]
    pub rms_error_55_85: f64,
    /// Relative rms error in the targets' band, 5-150 Hz (fraction): `rms_error` less
    /// what lies outside the band (noise above 150 Hz, drift below 5 Hz).
    #[serde(deserialize_with = "f64_or_nan")]
    pub rms_error_5_150: f64,
}

/// One case's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubeCase {
    /// The table 1 row: `sdof` or `mdof`.
    pub name: String,
    /// The strategy.
    pub strategy: String,
    /// The rig condition (preset): `cube6-450` or `cube6-qc`.
    pub condition: String,
    /// Whether the engine detected divergence.
    pub diverged: bool,
    /// Why the case stopped: `complete` for the full count, `diverged`, or `limit: ...`
    /// when the next drive would leave the rig's limits (the drive is not played, the
    /// errors are the last played update's).
    pub stop: String,
    /// Updates played.
    pub iterations: usize,
    /// Per DOF, after the last update.
    pub dofs: BTreeMap<String, DofErrors>,
    /// With the rig's noise on: per DOF, the errors that the noise alone leaves, in
    /// the metrics of `dofs` (the target plus the response to a zero drive, play 100,
    /// against the target): the floor no drive goes below.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<BTreeMap<String, DofErrors>>,
}

/// The study's fields of the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CubeOutput {
    /// One per case, in study order.
    pub cases: Vec<CubeCase>,
}

/// The cube study.
#[derive(Debug, Clone)]
pub struct CubeStudy {
    settings: CubeSettings,
}

/// A player on a virtual rig: play `id` draws the rig's noise from stream `id.index()`.
struct SimPlayer(Box<dyn SimRig>);

impl Player for SimPlayer {
    type Error = EngineError;
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, EngineError> {
        self.0.set_play(id.index());
        Ok(self.0.play(drive)?)
    }
}

/// Band-limited random in [`BAND`] of `shape` at `rms` (1 s fades), `len` samples at
/// `fs`, from noise stream `stream` of `seed`.
fn band_random(len: usize, fs: f64, shape: Shape, rms: f64, seed: u64, stream: u64) -> Vec<f64> {
    let spec = NoiseSpec {
        shape,
        f_lo: BAND.0,
        f_hi: BAND.1,
        rms,
        taper_s: 1.0,
    };
    twr_core::noise::noise(len, fs, &spec, seed, stream)
}

/// An ASD proportional to f^`exponent` over [`BAND`] (given at 5, 10, 20, 40, 80 and
/// 150 Hz).
fn power_law(exponent: i32) -> Shape {
    Shape::Asd(
        [5.0, 10.0, 20.0, 40.0, 80.0, 150.0]
            .iter()
            .map(|&f: &f64| (f, f.powi(exponent)))
            .collect(),
    )
}

/// Displacement (m) whose acceleration is flat in [`BAND`] at `acc_rms` m/s^2 rms.
fn displacement(len: usize, fs: f64, acc_rms: f64, seed: u64, stream: u64) -> Vec<f64> {
    // Acceleration PSD A flat: displacement PSD A / (2 pi f)^4, its variance the
    // integral over the band.
    let a = acc_rms * acc_rms / (BAND.1 - BAND.0);
    let w4 = (2.0 * std::f64::consts::PI).powi(4);
    let var = a / w4 / 3.0 * (BAND.0.powi(-3) - BAND.1.powi(-3));
    band_random(len, fs, power_law(-4), var.sqrt(), seed, stream)
}

/// Second difference times fs^2: the acceleration of a displacement, m/s^2.
fn accel(x: &[f64], fs: f64) -> Vec<f64> {
    let mut a = vec![0.0; x.len()];
    for i in 1..x.len().saturating_sub(1) {
        a[i] = (x[i + 1] - 2.0 * x[i] + x[i - 1]) * fs * fs;
    }
    a
}

/// `a + b` on the channels `names` (both keyed by name, same length), in `a`'s units.
fn plus(a: &Signals, b: &Signals, names: &[&str]) -> Result<Signals, SignalError> {
    let (a, b) = (a.select(names)?, b.select(names)?);
    let data = a
        .data()
        .iter()
        .zip(b.data())
        .map(|(x, y)| x.iter().zip(y).map(|(u, v)| u + v).collect())
        .collect();
    Signals::new(a.fs(), a.names().to_vec(), a.units().to_vec(), data)
}

/// The integral of a PSD over `band` (trapezoid on its lines).
fn band_power(f: &[f64], p: &[f64], band: (f64, f64)) -> f64 {
    let df = f.get(1).map_or(1.0, |f1| f1 - f[0]);
    f.iter()
        .zip(p)
        .filter(|(f, _)| **f >= band.0 && **f <= band.1)
        .map(|(_, p)| p * df)
        .sum()
}

/// Band-limited random (flat in [`BAND`]) at `rms`, in the signal's own unit.
fn flat(len: usize, fs: f64, rms: f64, seed: u64, stream: u64) -> Vec<f64> {
    band_random(len, fs, Shape::White, rms, seed, stream)
}

/// The largest absolute value.
fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// The SI drive rms (m) of a table translation whose response acceleration should be
/// near `acc_rms` m/s^2: white displacement over [`TWR_BAND`] has the acceleration rms
/// `(2 pi)^2 sqrt((f2^5 - f1^5) / (5 (f2 - f1)))` per metre rms.
fn si_level(acc_rms: f64) -> f64 {
    let (f1, f2) = TWR_BAND;
    let gain = (2.0 * std::f64::consts::PI).powi(2)
        * ((f2.powi(5) - f1.powi(5)) / (5.0 * (f2 - f1))).sqrt();
    acc_rms / gain
}

/// Relative rms error, max |ASD error| in [`BAND`] and relative rms error in 55-85 Hz
/// of each DOF of `dofs`: `target` and `response` are accelerations keyed by DOF name;
/// `translations` name the DOFs whose largest target normalises the zero-target DOFs.
fn errors(
    target: &Signals,
    response: &Signals,
    dofs: &[&str],
    translations: &[&str],
) -> Result<BTreeMap<String, DofErrors>, CaseError> {
    let fs = target.fs();
    let welch = WelchConfig::with_block(2048);
    let spectra = |x: &[f64]| psd(x, fs, &welch);
    let chan = |s: &Signals, d: &str| s.by_name(d).map(<[f64]>::to_vec);
    // Largest translation target: rms, 55-85 Hz and 5-150 Hz rms.
    let mut ref_rms: f64 = 0.0;
    let mut ref_band: f64 = 0.0;
    let mut ref_target_band: f64 = 0.0;
    for d in translations {
        let a = chan(target, d)?;
        let (f, pa) = spectra(&a)?;
        if twr_core::rms(&a) > ref_rms {
            ref_rms = twr_core::rms(&a);
            ref_band = band_power(&f, &pa, BAND_55_85).sqrt();
            ref_target_band = band_power(&f, &pa, BAND).sqrt();
        }
    }
    let mut out = BTreeMap::new();
    for d in dofs {
        let at = chan(target, d)?;
        let ay = chan(response, d)?;
        let e: Vec<f64> = ay.iter().zip(&at).map(|(a, b)| a - b).collect();
        let trms = twr_core::rms(&at);
        let zero = trms <= 1e-9 * ref_rms;
        let (f, pt) = spectra(&at)?;
        let (_, py) = spectra(&ay)?;
        let (_, pe) = spectra(&e)?;
        let (norm, norm_band, norm_target_band) = if zero {
            (ref_rms, ref_band, ref_target_band)
        } else {
            (
                trms,
                band_power(&f, &pt, BAND_55_85).sqrt(),
                band_power(&f, &pt, BAND).sqrt(),
            )
        };
        let max_asd_db = if zero {
            f64::NAN
        } else {
            f.iter()
                .zip(pt.iter().zip(&py))
                .filter(|(f, _)| **f >= BAND.0 && **f <= BAND.1)
                .map(|(_, (t, y))| (10.0 * (y / t).log10()).abs())
                .fold(0.0, f64::max)
        };
        out.insert(
            d.to_string(),
            DofErrors {
                rms_error: twr_core::rms(&e) / norm,
                max_asd_db,
                rms_error_55_85: band_power(&f, &pe, BAND_55_85).sqrt() / norm_band,
                rms_error_5_150: band_power(&f, &pe, BAND).sqrt() / norm_target_band,
            },
        );
    }
    Ok(out)
}

/// Signals of `names` (all in `unit`) at `fs`.
fn signals(
    fs: f64,
    names: &[&str],
    unit: &str,
    data: Vec<Vec<f64>>,
) -> Result<Signals, SignalError> {
    Signals::new(
        fs,
        names.iter().map(|n| n.to_string()).collect(),
        vec![unit.into(); names.len()],
        data,
    )
}

/// The `mdof` row's control space, written out as a `[space] kind = "matrix"` section:
/// drives the rig's six actuators, drive DOFs the table's `X .. Yaw` (the cube6 drive
/// map of the rig's geometry, pair coordinates), response DOFs [`SPINDLE_DOFS`] from the
/// quarter car's four accelerometers and the table's nine (M = 13 channels).
fn spindle_space(rig: &RigDescription, params: &Cube6Params) -> Result<SpaceSpec, CaseError> {
    let Kinematics::Cube6 {
        drives, geometry, ..
    } = &rig.kinematics
    else {
        return Err(CaseError::NotCube6 {
            rig: rig.name.clone(),
        });
    };
    let (_, dm) = geometry
        .modal_transform()
        .ok_or(CaseError::SingularJacobian)?;
    let rot = params
        .angular_acceleration_rows()
        .ok_or(CaseError::CollinearAccelerometers)?;
    let mut responses: Vec<String> = QC_CHANNELS.iter().map(|c| c.to_string()).collect();
    for s in ACCELEROMETERS {
        for ax in ["ax", "ay", "az"] {
            responses.push(format!("{s}_{ax}"));
        }
    }
    let m = responses.len();
    let mut t = vec![vec![0.0; m]; SPINDLE_DOFS.len()];
    for (k, row) in t.iter_mut().enumerate().take(QC_CHANNELS.len()) {
        row[k] = 1.0;
    }
    for (r, w) in rot.iter().enumerate() {
        t[QC_CHANNELS.len() + r][QC_CHANNELS.len()..].copy_from_slice(w);
    }
    let mut units = vec!["m/s^2".to_string(); QC_CHANNELS.len()];
    units.extend(vec!["rad/s^2".to_string(); 3]);
    Ok(SpaceSpec {
        kind: SpaceKind::Matrix,
        drives: Some(drives.to_vec()),
        responses: Some(responses),
        drive_units: None,
        dofs: Some(SPINDLE_DOFS.iter().map(|d| d.to_string()).collect()),
        drive_dofs: Some(DOFS.iter().map(|d| d.to_string()).collect()),
        t: Some(t),
        drive_map: Some(
            (0..dm.nrows())
                .map(|i| (0..dm.ncols()).map(|j| dm[(i, j)]).collect())
                .collect(),
        ),
        units: Some(units),
        geometry: None,
        weights: ["Roll", "Pitch", "Yaw"]
            .iter()
            .map(|d| (d.to_string(), ROTATION_WEIGHT_M))
            .collect(),
        bands: BTreeMap::new(),
        normalise: BTreeMap::new(),
        monitors: Some(BTreeMap::new()),
    })
}

/// The strategy `name` of row `row`. `staged` updates one group per loop (the paper's
/// level rule and update counts) from the group's rows of the whole inverse: on the
/// table the diagonal blocks leave the X-pitch and Y-roll coupling uncorrected
/// (measured on `mdof-table`: 69 % rms left in X, all of it in 85-150 Hz; 0.09 % with
/// the whole inverse's rows). On `mdof` the drive and response DOFs have their own
/// names, so the translation group is named on both sides: drives `X Y Z` and the
/// accelerations they correct; the rotations `Roll Pitch Yaw` are one name on both.
fn strategy(row: &str, name: &str) -> Result<StrategySpec, EngineError> {
    let strings = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let first = strings(&[
        "X",
        "Y",
        "Z",
        "spindle_ax",
        "spindle_ay",
        "spindle_az",
        "body_az",
    ]);
    let spindle = row == "mdof";
    Ok(match name {
        "translations" if spindle => StrategySpec::General {
            alias: Some(name.into()),
            kind: StrategyKind::ModalSubset { dofs: Some(first) },
        },
        "staged" => StrategySpec::General {
            alias: Some(name.into()),
            kind: StrategyKind::Staged(StagedSpec {
                groups: spindle.then(|| vec![first, strings(&["Roll", "Pitch", "Yaw"])]),
                inverse: Some(StagedInverse::Whole),
                ..StagedSpec::default()
            }),
        },
        _ => StrategySpec::from_name(name)?,
    })
}

/// The robust mechanisms of every case: level-true SI and per-line gains, no back-off.
/// Back-off judges each update on its own, and one group's update of the staged
/// strategy is only its share of the whole correction (it may raise the combined error
/// until the other group's share is played); the three strategies get the same
/// mechanisms so that they compare.
fn robust() -> RobustConfig {
    RobustConfig {
        backoff: None,
        ..RobustConfig::robust()
    }
}

impl CubeStudy {
    /// The target of row `name`: table displacements (m) for `sdof` and `mdof-table`,
    /// the quarter car's accelerations (m/s^2) for `mdof`.
    fn target(&self, name: &str) -> Result<Signals, CaseError> {
        let s = &self.settings;
        let fs = 1024.0;
        let len = (s.target_s * fs).round() as usize;
        match name {
            "sdof" => Ok(signals(
                fs,
                &["Z"],
                "m",
                vec![displacement(len, fs, s.sdof_rms_m_s2, s.seed, 0)],
            )?),
            "mdof" => {
                let [su, sb] = self.spindle_vertical(len, fs)?;
                let rms_z = twr_core::rms(&su);
                let x = flat(len, fs, rms_z / 3.0, s.seed, 2);
                let y = flat(len, fs, rms_z / 4.0, s.seed, 3);
                Ok(signals(fs, &QC_CHANNELS, "m/s^2", vec![x, y, su, sb])?)
            }
            _ => {
                // Z scaled to its peak acceleration; X, Y at 1/3 and 1/4 of its rms.
                let mut z = displacement(len, fs, 1.0, s.seed, 1);
                let az = accel(&z, fs);
                let k = s.mdof_peak_m_s2 / peak(&az);
                z.iter_mut().for_each(|v| *v *= k);
                let rms_z = k * twr_core::rms(&az);
                let x = displacement(len, fs, rms_z / 3.0, s.seed, 2);
                let y = displacement(len, fs, rms_z / 4.0, s.seed, 3);
                Ok(signals(fs, &DOFS[..3], "m", vec![x, y, z])?)
            }
        }
    }

    /// The spindle's and the body's vertical accelerations (m/s^2) on an ISO 8608 road
    /// (displacement PSD proportional to f^-2, [`BAND`]), scaled so that the spindle
    /// peaks at `mdof_peak_m_s2`. The quarter car is nonlinear (bump stop), so the road
    /// is rescaled and run again until the peak is within 1e-6.
    fn spindle_vertical(&self, len: usize, fs: f64) -> Result<[Vec<f64>; 2], CaseError> {
        let s = &self.settings;
        let car = Cube6Params::preset(QC)?
            .quarter_car()
            .copied()
            .ok_or(CaseError::NoQuarterCar)?;
        let mut road = band_random(len, fs, power_law(-2), 1e-3, s.seed, 1);
        for _ in 0..8 {
            let out = car.road_response(&road, fs, 8);
            let k = s.mdof_peak_m_s2 / peak(&out[0]);
            if (k - 1.0).abs() < 1e-6 {
                return Ok(out);
            }
            road.iter_mut().for_each(|v| *v *= k);
        }
        Err(CaseError::PeakUnsettled)
    }

    /// Runs row `name` with strategy `strategy_name`: the run configured, the engine
    /// run to its end, the last response and (with the noise on) the noise floor
    /// evaluated.
    fn twr(&self, name: &str, strategy_name: &str) -> Result<CubeCase, CaseError> {
        let s = &self.settings;
        let condition = condition(name);
        let model = RigModel::load(
            condition,
            &Overrides {
                noise: Some(s.noise),
                physics: None,
            },
        )?;
        let description = model.describe();
        let target = self.target(name)?;
        let cfg = self.run_config(name, strategy_name, &target, &description)?;
        let prepared = cfg.prepare(&target, Some(&description))?;
        let mut player = SimPlayer(model.build(s.seed)?);
        let out = twr_engine::run::run(&prepared.engine, &mut player, &mut twr_engine::run::Quiet)?;
        let resp = out
            .last_response
            .as_ref()
            .ok_or(CaseError::NoUpdatePlayed)?;
        let eval = Evaluation::new(name, &prepared)?;
        let dofs = eval.errors(&eval.observed_dofs(resp)?)?;
        let floor = if s.noise {
            Some(eval.noise_floor(&mut player, &description)?)
        } else {
            None
        };
        let p = &out.state.progress;
        Ok(CubeCase {
            name: name.into(),
            strategy: strategy_name.into(),
            condition: condition.into(),
            diverged: p.diverged_at.is_some(),
            stop: stop_name(p.stop.as_ref()),
            iterations: p.history.len(),
            dofs,
            floor,
        })
    }

    /// The run configuration of row `name` with strategy `strategy_name` for `target`
    /// on the rig `description` describes: the study's seed, update counts and bands,
    /// and on `mdof` the spindle space and SI levels.
    fn run_config(
        &self,
        name: &str,
        strategy_name: &str,
        target: &Signals,
        description: &RigDescription,
    ) -> Result<RunConfig, CaseError> {
        let s = &self.settings;
        let mut cfg = RunConfig {
            seed: s.seed,
            strategy: strategy(name, strategy_name)?,
            robust: robust(),
            ..RunConfig::default()
        };
        cfg.si.band = TWR_BAND;
        cfg.inverse.band = TWR_BAND;
        cfg.iteration.updates = s.updates;
        cfg.iteration.two_stage.z_updates = s.updates;
        cfg.iteration.two_stage.p_updates = s.updates;
        if name == "mdof" {
            let params = Cube6Params::preset(condition(name))?;
            cfg.space = Some(spindle_space(description, &params)?);
            spindle_si_levels(&mut cfg, target)?;
        }
        Ok(cfg)
    }
}

/// The rig condition (preset) of row `name`: the rigid payload for `sdof`, the quarter
/// car otherwise.
fn condition(name: &str) -> &'static str {
    if name == "sdof" {
        PAYLOAD
    } else {
        QC
    }
}

/// The SI levels of the `mdof` row: the drive DOFs are table positions, the targets
/// accelerations, so each translation's level is the displacement whose acceleration
/// is near its target's ([`si_level`]) and the rotations get the zero-target share of
/// the largest.
fn spindle_si_levels(cfg: &mut RunConfig, target: &Signals) -> Result<(), SignalError> {
    let lv: Vec<f64> = ["spindle_ax", "spindle_ay", "spindle_az"]
        .iter()
        .map(|c| target.by_name(c).map(|x| si_level(twr_core::rms(x))))
        .collect::<Result<_, _>>()?;
    let max = lv.iter().cloned().fold(0.0, f64::max);
    let rot = cfg.si.zero_target_level * max;
    for (d, l) in DOFS.iter().zip([lv[0], lv[1], lv[2], rot, rot, rot]) {
        cfg.si.levels.insert(d.to_string(), l);
    }
    Ok(())
}

/// How a row's responses are evaluated: over the target as given (the response
/// without the engine's lead-in and -out), in the row's DOFs.
struct Evaluation<'a> {
    /// The row.
    name: &'a str,
    /// The prepared run (space, monitors, engine).
    prepared: &'a Prepared,
    /// The target's samples in the played record.
    span: (usize, usize),
    /// Sample rate, Hz.
    fs: f64,
    /// The target the errors are against, in the evaluated DOFs (accelerations).
    reference: Signals,
}

impl<'a> Evaluation<'a> {
    /// The evaluation of row `name`'s run `prepared`.
    fn new(name: &'a str, prepared: &'a Prepared) -> Result<Self, CaseError> {
        let t = prepared.engine.target_unpadded();
        let fs = t.fs();
        let mut eval = Evaluation {
            name,
            prepared,
            span: prepared.engine.span(),
            fs,
            reference: t.clone(),
        };
        if !eval.spindle() {
            eval.reference = eval.accelerations(t)?;
        }
        Ok(eval)
    }

    /// Row `mdof`: the accelerometers are the DOFs evaluated.
    fn spindle(&self) -> bool {
        self.name == "mdof"
    }

    /// The DOFs the errors are of, in the response's DOF names.
    fn evaluated(&self) -> &'static [&'static str] {
        if self.spindle() {
            &SPINDLE_DOFS
        } else {
            &DOFS
        }
    }

    /// The table DOFs `x` (displacements) as accelerations.
    fn accelerations(&self, x: &Signals) -> Result<Signals, SignalError> {
        let data = DOFS
            .iter()
            .map(|d| x.by_name(d).map(|c| accel(c, self.fs)))
            .collect::<Result<Vec<_>, _>>()?;
        signals(self.fs, &DOFS, "m/s^2", data)
    }

    /// The DOFs the errors are of, from a response: the accelerometers as TWR
    /// observed them (`mdof`), or the table's true motion (the rig's `true` view:
    /// differentiated LVDT noise would swamp the accelerations, which the lab
    /// measures with accelerometers), as accelerations.
    fn observed_dofs(&self, resp: &Signals) -> Result<Signals, CaseError> {
        let space = &self.prepared.resolved.space;
        let (a, b) = self.span;
        if self.spindle() {
            return Ok(space.to_dofs(resp)?.slice(a, b));
        }
        let truth = monitor_space(Observes::True);
        let observed = match self
            .prepared
            .resolved
            .monitors
            .iter()
            .find(|(n, _)| n == truth)
        {
            Some((_, ch)) => {
                let names: Vec<&str> = ch.iter().map(String::as_str).collect();
                resp.select(&names)
                    .and_then(|r| r.renamed(space.observed.clone()))?
            }
            None => resp.clone(),
        };
        let y = space.to_dofs(&observed)?.slice(a, b);
        Ok(self.accelerations(&y)?)
    }

    /// The errors of `response` (evaluated DOFs) against the reference, keyed as the
    /// study file keys the row's DOFs ([`row_dofs`]).
    fn errors(&self, response: &Signals) -> Result<BTreeMap<String, DofErrors>, CaseError> {
        let evaluated = self.evaluated();
        let by_dof = errors(&self.reference, response, evaluated, &evaluated[..3])?;
        if !self.spindle() {
            return Ok(by_dof);
        }
        Ok(SPINDLE_DOFS
            .iter()
            .zip(SPINDLE_KEYS)
            .filter_map(|(d, k)| by_dof.get(*d).map(|e| (k.to_string(), e.clone())))
            .collect())
    }

    /// The noise floor: the errors of the target plus the response to a zero drive
    /// (play 100 of `player`, on the rig `description` describes), whose error is that
    /// response alone.
    fn noise_floor(
        &self,
        player: &mut SimPlayer,
        description: &RigDescription,
    ) -> Result<BTreeMap<String, DofErrors>, CaseError> {
        let zeros = Signals::zeros(
            self.fs,
            description.drives.iter().map(|c| c.name.clone()).collect(),
            description.drives.iter().map(|c| c.unit.clone()).collect(),
            self.prepared.engine.target().len(),
        )?;
        let noise = self.observed_dofs(&player.play(PlayId::Update(0), &zeros)?)?;
        let noisy = plus(&self.reference, &noise, self.evaluated())?;
        self.errors(&noisy)
    }
}

impl Study for CubeStudy {
    const NAME: &'static str = "cube";
    type Settings = CubeSettings;
    type Case = CubeCase;
    type Output = CubeOutput;

    fn new(settings: CubeSettings) -> Result<Self, StudyError> {
        let bad = |k: &str, v: f64, allowed: &str| {
            Err(StudyError::Settings(format!("{k} = {v}: {allowed}")))
        };
        if !(settings.target_s.is_finite() && settings.target_s >= 8.0) {
            return bad("target_s", settings.target_s, "at least 8 s");
        }
        if settings.updates == 0 {
            return bad("updates", 0.0, "at least 1");
        }
        for (k, v) in [
            ("sdof_rms_m_s2", settings.sdof_rms_m_s2),
            ("mdof_peak_m_s2", settings.mdof_peak_m_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(k, v, "a positive acceleration, m/s^2");
            }
        }
        Ok(Self { settings })
    }

    fn settings(&self) -> &CubeSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        ROWS.iter()
            .flat_map(|r| {
                STRATEGIES
                    .iter()
                    .map(move |s| CaseId::from_parts(&[r, s]).expect("valid parts"))
            })
            .collect()
    }

    fn run_case(&self, id: &CaseId) -> Result<CubeCase, StudyError> {
        let parts = id.parts();
        match parts.as_slice() {
            [r, s] if ROWS.contains(r) && STRATEGIES.contains(s) => {
                self.twr(r, s).map_err(|e| StudyError::case(id, e))
            }
            _ => Err(StudyError::case(id, CaseError::NoSuch { what: "case" })),
        }
    }

    fn assemble(&self, cases: Vec<CubeCase>) -> Result<CubeOutput, StudyError> {
        Ok(CubeOutput { cases })
    }
}

/// The paper's table 1 values: (row, relative rms error, max ASD error dB).
pub const PAPER: [(&str, f64, f64); 2] = [("sdof", 0.02, 2.0), ("mdof", 0.035, 5.2)];

/// A text cell: `x` in percent with 2 decimals, `-` when not finite.
fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.2}", 100.0 * x)
    } else {
        "-".into()
    }
}

/// A dB cell with 2 decimals, `-` when not finite.
fn db(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "-".into()
    }
}

/// A line of the study's tables: a case, one of its DOFs, that DOF's errors as text
/// (rms %, 5-150 Hz %, max ASD dB, 55-85 Hz %) and its floor's (rms %, 5-150 Hz %;
/// empty without a floor).
struct Line<'a> {
    case: &'a CubeCase,
    dof: &'static str,
    errors: [String; 4],
    floor: [String; 2],
}

impl Line<'_> {
    /// The line of the text table (the floor's cells with `floors`).
    fn text(&self, floors: bool) -> String {
        let (c, [rms, band, asd, mid]) = (self.case, &self.errors);
        let mut t = format!(
            "{:<10} {:<13} {:<10} {:<8} {:>5} {:<10} {rms:>9} {band:>10} {asd:>10} {mid:>10}",
            c.name,
            c.strategy,
            c.condition,
            // `limit: <violation>` in the file; its first word here
            c.stop.split(':').next().unwrap_or_default(),
            c.iterations,
            self.dof,
        );
        if floors {
            let [f_rms, f_band] = &self.floor;
            t.push_str(&format!(" {f_rms:>9} {f_band:>12}"));
        }
        t
    }

    /// The row of the HTML table (the floor's cells with `floors`), with the paper's
    /// table 1 value beside the row's Z.
    fn html(&self, floors: bool) -> String {
        let (c, [rms, band, asd, mid]) = (self.case, &self.errors);
        let (pr, pa) = match PAPER.iter().find(|p| p.0 == c.name) {
            Some(p) if self.dof == "Z" => (pct(p.1), db(p.2)),
            _ => ("".into(), "".into()),
        };
        let mut h = format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{rms}</td><td>{band}</td><td>{asd}</td><td>{mid}</td>",
            c.name, c.strategy, c.condition, c.stop, c.iterations, self.dof,
        );
        if floors {
            let [f_rms, f_band] = &self.floor;
            h.push_str(&format!("<td>{f_rms}</td><td>{f_band}</td>"));
        }
        h.push_str(&format!("<td>{pr}</td><td>{pa}</td></tr>"));
        h
    }
}

/// The lines of every case, its DOFs in the row's order.
fn lines(out: &CubeOutput) -> Vec<Line<'_>> {
    out.cases
        .iter()
        .flat_map(|c| {
            row_dofs(&c.name).iter().filter_map(move |&dof| {
                let e = c.dofs.get(dof)?;
                let f = c.floor.as_ref().and_then(|f| f.get(dof));
                Some(Line {
                    case: c,
                    dof,
                    errors: [
                        pct(e.rms_error),
                        pct(e.rms_error_5_150),
                        db(e.max_asd_db),
                        pct(e.rms_error_55_85),
                    ],
                    floor: [
                        f.map_or(String::new(), |f| pct(f.rms_error)),
                        f.map_or(String::new(), |f| pct(f.rms_error_5_150)),
                    ],
                })
            })
        })
        .collect()
}

/// The study as a plain-text table: one line per case and DOF (with the noise on,
/// each DOF's floor beside its errors).
pub fn table(out: &CubeOutput) -> String {
    let floors = out.cases.iter().any(|c| c.floor.is_some());
    let mut t = format!(
        "{:<10} {:<13} {:<10} {:<8} {:>5} {:<10} {:>9} {:>10} {:>10} {:>10}",
        "row",
        "strategy",
        "condition",
        "stop",
        "iter",
        "DOF",
        "rms err %",
        "5-150 Hz %",
        "max ASD dB",
        "55-85 Hz %"
    );
    if floors {
        t.push_str(&format!(" {:>9} {:>12}", "floor %", "floor 5-150"));
    }
    t.push('\n');
    for l in lines(out) {
        t.push_str(&l.text(floors));
        t.push('\n');
    }
    t
}

/// A self-contained HTML page with the study's table beside the paper's table 1.
pub fn report_html(out: &CubeOutput) -> String {
    let floors = out.cases.iter().any(|c| c.floor.is_some());
    let mut h = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>twr study cube</title>\
         <style>body{font-family:sans-serif}td,th{padding:2px 8px;text-align:right}\
         th{background:#eee}</style></head><body><h1>twr study cube: the paper's table 1 \
         on the virtual 6-DOF CUBE</h1><p>Accelerations; the targets lie in 5-150 Hz. \
         The rms error is over the whole record's band, the 5-150 Hz and 55-85 Hz \
         errors over theirs, the max ASD error over 5-150 Hz; zero-target DOFs \
         relative to the largest translation target. Row mdof: remote parameter \
         control on the quarter car's spindle (table rotations as angular \
         accelerations, rad/s<sup>2</sup>). Paper (CUBE with LMS TWR): SDOF 2 % \
         rms, 2 dB max ASD error; MDOF 3.5 % rms, 5.2 dB.</p>",
    );
    if floors {
        h.push_str(
            "<p>With the rig's noise on, the floor columns give the errors that the noise \
             alone leaves (the target plus the response to a zero drive): no drive goes \
             below them.</p>",
        );
    }
    h.push_str(
        "<table><tr><th>row</th><th>strategy</th><th>condition</th><th>stop</th>\
         <th>updates</th><th>DOF</th><th>rms error %</th><th>rms error 5-150 Hz %</th>\
         <th>max ASD error dB</th><th>rms error 55-85 Hz %</th>",
    );
    if floors {
        h.push_str("<th>floor rms %</th><th>floor 5-150 Hz %</th>");
    }
    h.push_str("<th>paper rms %</th><th>paper ASD dB</th></tr>");
    for l in lines(out) {
        h.push_str(&l.html(floors));
    }
    h.push_str("</table></body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The case file `id` writes holds `c`, the case as a whole run computes it (NaN
    /// fields: compared as JSON, as the merge does).
    fn assert_case_file_holds(st: &CubeStudy, id: &CaseId, c: &CubeCase) {
        let tmp = tempfile::tempdir().unwrap();
        let f = tmp.path().join("case.json");
        crate::run_case_file(st, id.as_str(), &f, false).unwrap();
        let text = std::fs::read_to_string(&f).unwrap();
        let again: crate::CaseFile<CubeSettings, CubeCase> = serde_json::from_str(&text).unwrap();
        assert_eq!(
            serde_json::to_string(&again.result).unwrap(),
            serde_json::to_string(c).unwrap()
        );
    }

    #[test]
    fn the_sdof_target_has_the_table_1_level_and_band() {
        let st = CubeStudy::new(CubeSettings::default()).unwrap();
        let t = st.target("sdof").unwrap();
        let a = accel(t.channel(0), t.fs());
        // Away from the 1 s fades.
        let n = a.len();
        let r = twr_core::rms(&a[2048..n - 2048]);
        assert!((r / (0.6 * G) - 1.0).abs() < 0.05, "{r} m/s^2 rms");
        let t = st.target("mdof").unwrap();
        let pk = peak(t.by_name("spindle_az").unwrap());
        assert!((pk / (3.0 * G) - 1.0).abs() < 1e-6, "{pk}");
        let rms = |d: &str| twr_core::rms(t.by_name(d).unwrap());
        let z = rms("spindle_az");
        // x and y at 1/3 and 1/4 of the vertical rms (the fades cost a little).
        assert!((rms("spindle_ax") / (z / 3.0) - 1.0).abs() < 0.05);
        assert!((rms("spindle_ay") / (z / 4.0) - 1.0).abs() < 0.05);
        // The body rides on the suspension: far less than the spindle in 5-150 Hz.
        assert!(rms("body_az") < 0.3 * z, "{} vs {z}", rms("body_az"));
        let t = st.target("mdof-table").unwrap();
        let az = accel(t.by_name("Z").unwrap(), t.fs());
        assert!((peak(&az) / (3.0 * G) - 1.0).abs() < 1e-12);
        assert_eq!(st.case_ids().len(), 9);
        assert_eq!(st.case_ids()[0].as_str(), "sdof/translations");
        assert_eq!(st.case_ids()[3].as_str(), "mdof/translations");
    }

    /// Case `row/strategy` of `st`, checked to have run its `updates` to the end
    /// without diverging.
    fn completed(st: &CubeStudy, row: &str, strategy: &str, updates: usize) -> (CaseId, CubeCase) {
        let id = CaseId::from_parts(&[row, strategy]).unwrap();
        let c = st.run_case(&id).unwrap();
        assert!(
            !c.diverged && c.stop == "complete" && c.iterations == updates,
            "{c:?}"
        );
        (id, c)
    }

    fn short() -> CubeStudy {
        CubeStudy::new(CubeSettings {
            target_s: 10.0,
            updates: 4,
            ..CubeSettings::default()
        })
        .unwrap()
    }

    #[test]
    fn the_spindle_case_converges_by_least_squares_and_shards_like_the_whole() {
        // Remote parameter control, M > N: 6 drive DOFs, 7 response DOFs from 13
        // accelerometer channels, rotations controlled to zero.
        let st = short();
        let (id, c) = completed(&st, "mdof", "modal", 4);
        assert!(c.floor.is_none(), "no noise, no floor");
        let keys: Vec<&str> = c.dofs.keys().map(String::as_str).collect();
        let mut want = SPINDLE_KEYS.to_vec();
        want.sort();
        assert_eq!(keys, want);
        for d in ["X", "Y", "Z"] {
            let e = &c.dofs[d];
            assert!(e.rms_error < 0.01 && e.max_asd_db < 0.5, "{d} {e:?}");
        }
        for d in ["Roll", "Pitch", "Yaw"] {
            let e = &c.dofs[d];
            assert!(e.rms_error < 0.02 && e.max_asd_db.is_nan(), "{d} {e:?}");
        }
        assert_case_file_holds(&st, &id, &c);
    }

    /// With the rig's noise on, the spindle case identifies at the drive's level (the
    /// level-true SI's second pass: the first pass's table motion, set from the
    /// target's accelerations, moved the spindle at 1/60 of the target rms) and ends
    /// near the noise floor the case records (a zero drive's error: spindle x 5.8 %,
    /// y 4.4 %, z 0.36 %, measured on its own). Without the pass the case stopped on
    /// the stroke limit at update 2 with a spindle x error of 1290 %.
    #[test]
    fn the_noisy_spindle_case_converges_near_its_noise_floor() {
        let st = CubeStudy::new(CubeSettings {
            target_s: 10.0,
            noise: true,
            ..CubeSettings::default()
        })
        .unwrap();
        let (_, c) = completed(&st, "mdof", "translations", 8);
        let floor = c.floor.as_ref().expect("a noise floor with the noise on");
        for (d, lo, hi) in [("X", 0.04, 0.08), ("Y", 0.03, 0.06), ("Z", 0.0025, 0.005)] {
            let (e, f) = (c.dofs[d].rms_error, floor[d].rms_error);
            assert!(f > lo && f < hi, "{d}: floor {:.3} %", 100.0 * f);
            assert!(
                e > 0.95 * f && e < 1.5 * f,
                "{d}: {:.3} % against {:.3} %",
                100.0 * e,
                100.0 * f
            );
        }
    }

    /// Issue 12's acceptance: MDOF TWR converges on the translations; staged control
    /// leaves less rotation than translations-only, at no more than 1.05x its
    /// translation errors (noise off, a 10 s target, 8 updates per group). Both
    /// strategies end at the noise-free floor (0.02-0.1 % rms), where two residuals
    /// differ by up to 0.01 percentage points whatever the strategy: that much is
    /// allowed on top of 1.05x (the study's 30 s targets meet 1.05x alone, see
    /// `results/study_cube.json`).
    #[test]
    fn staged_leaves_less_rotation_than_translations_at_their_translation_errors() {
        let st = CubeStudy::new(CubeSettings {
            target_s: 10.0,
            ..CubeSettings::default()
        })
        .unwrap();
        for row in ["mdof", "mdof-table"] {
            let run = |s: &str| {
                st.run_case(&CaseId::from_parts(&[row, s]).unwrap())
                    .unwrap()
            };
            let (tr, sg) = (run("translations"), run("staged"));
            assert!(!tr.diverged && !sg.diverged, "{row}");
            let dofs = row_dofs(row);
            for d in row_translations(row) {
                let (a, b) = (tr.dofs[*d].rms_error, sg.dofs[*d].rms_error);
                assert!(a < 0.01, "{row} translations {d} {a}");
                assert!(
                    b <= (1.05 * a).max(a + 1e-4),
                    "{row} {d}: staged {b} vs translations {a}"
                );
            }
            for d in &dofs[dofs.len() - 3..] {
                let (a, b) = (tr.dofs[*d].rms_error, sg.dofs[*d].rms_error);
                assert!(b < a, "{row} {d}: staged {b} vs translations {a}");
            }
        }
    }

    #[test]
    fn noise_free_cases_converge_and_shard_like_the_whole() {
        let st = short();
        let (id, c) = completed(&st, "sdof", "modal", 4);
        let z = &c.dofs["Z"];
        assert!(z.rms_error < 0.01, "Z {:?}", z);
        assert!(z.max_asd_db < 0.5, "Z {:?}", z);
        assert!(z.max_asd_db.is_finite() && c.dofs["Pitch"].max_asd_db.is_nan());
        for d in ["X", "Y", "Roll", "Pitch", "Yaw"] {
            assert!(c.dofs[d].rms_error < 0.01, "{d} {:?}", c.dofs[d]);
        }
        // A case run alone is the case of a whole run, to the bit.
        assert_case_file_holds(&st, &id, &c);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let e = CubeStudy::new(CubeSettings {
            target_s: 2.0,
            ..CubeSettings::default()
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("target_s = 2"), "{e}");
    }

    /// The text table and the HTML page show the 5-150 Hz error beside the broadband
    /// one, and with the noise on each DOF's floor (columns absent without it).
    #[test]
    fn tables_show_the_band_error_and_the_floor_where_recorded() {
        let e = |rms: f64, band: f64| DofErrors {
            rms_error: rms,
            max_asd_db: 1.5,
            rms_error_55_85: 0.02,
            rms_error_5_150: band,
        };
        let case = |floor: Option<BTreeMap<String, DofErrors>>| CubeCase {
            name: "sdof".into(),
            strategy: "modal".into(),
            condition: PAYLOAD.into(),
            diverged: false,
            stop: "complete".into(),
            iterations: 8,
            dofs: [("Z".to_string(), e(0.1482, 0.1426))].into(),
            floor,
        };
        let quiet = CubeOutput {
            cases: vec![case(None)],
        };
        for text in [table(&quiet), report_html(&quiet)] {
            assert!(text.contains("14.82") && text.contains("14.26"), "{text}");
            assert!(!text.contains("floor"), "{text}");
        }
        let noisy = CubeOutput {
            cases: vec![case(Some([("Z".to_string(), e(0.1177, 0.1110))].into()))],
        };
        let t = table(&noisy);
        let z = t.lines().find(|l| l.contains(" Z ")).unwrap();
        let cols: Vec<&str> = z.split_whitespace().collect();
        assert_eq!(
            cols[6..],
            ["14.82", "14.26", "1.50", "2.00", "11.77", "11.10"]
        );
        let h = report_html(&noisy);
        assert!(
            h.contains("<td>14.26</td><td>1.50</td><td>2.00</td><td>11.77</td><td>11.10</td>"),
            "{h}"
        );
        assert!(h.contains("floor 5-150 Hz %"));
    }
}
