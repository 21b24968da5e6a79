//! The paper's table 1 on the virtual 6-DOF CUBE (MODEL.md "Targets"): the lab's SDOF
//! TWR (Z, 450 kg rigid payload, 5-150 Hz, 0.6 g rms) and MDOF TWR (the quarter car on
//! the table, X, Y and Z, 5-150 Hz, 3 g peak on Z, X and Y at 1/3 and 1/4 of its rms),
//! each with three strategies: `translations` (the target's translations controlled,
//! the rotations left to the PID, as the lab ran it), `modal` (all six DOFs, the
//! rotations controlled to zero) and `staged` (translations, then rotations).
//!
//! TWR iterates on the table's six DOFs from the actuator LVDTs (the `cube6` control
//! space) in metres and radians; the targets are acceleration spectra (flat in 5-150
//! Hz), turned into table displacements by their PSD shape (acceleration flat means
//! displacement PSD proportional to f^-4). The errors are evaluated on the
//! accelerations (second differences of target and response at the sample rate):
//! relative rms error, max |ASD error| in 5-150 Hz and the relative rms error in 55-85
//! Hz (the paper's figure 2 band), of the table's true motion (the LVDTs' noise,
//! differentiated twice, would stand in for accelerometers badly). A zero-target DOF's errors are relative to the
//! largest translation target (rotations in rad/s^2 against m/s^2, as the 2-DOF study
//! puts P against Z); its ASD error is not defined (NaN, `null` in JSON).
//!
//! Case ids: `sdof/translations`, `sdof/modal`, `sdof/staged`, `mdof/...`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::noise::{NoiseSpec, Shape};
use twr_core::spectra::{psd, WelchConfig};
use twr_core::Signals;
use twr_iter::config::RunConfig;
use twr_iter::run::{PlayId, Player};
use twr_iter::{IterError, StrategySpec};
use twr_rig::{Overrides, RigModel, SimRig};

use crate::framework::{CaseId, Study};
use crate::json::f64_or_nan;
use crate::StudyError;

/// Standard gravity, m/s^2.
const G: f64 = 9.806_65;
/// The six DOFs of the table, in the study file's order.
pub const DOFS: [&str; 6] = ["X", "Y", "Z", "Roll", "Pitch", "Yaw"];
/// The target band (table 1), Hz.
const BAND: (f64, f64) = (5.0, 150.0);
/// The band the paper's figure 2 shows worst, Hz.
const BAND_55_85: (f64, f64) = (55.0, 85.0);
/// The names of the table 1 rows.
pub const ROWS: [&str; 2] = ["sdof", "mdof"];
/// The strategies of each row.
pub const STRATEGIES: [&str; 3] = ["translations", "modal", "staged"];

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
    /// Updates played.
    pub iterations: usize,
    /// Per DOF, after the last update.
    pub dofs: BTreeMap<String, DofErrors>,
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
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, IterError> {
        self.0.set_play(id.index());
        Ok(self.0.play(drive)?)
    }
}

/// Displacement (m) whose acceleration is flat in [`BAND`] at `acc_rms` m/s^2 rms.
fn displacement(len: usize, fs: f64, acc_rms: f64, seed: u64, stream: u64) -> Vec<f64> {
    // Acceleration PSD A flat: displacement PSD A / (2 pi f)^4, its variance the
    // integral over the band.
    let a = acc_rms * acc_rms / (BAND.1 - BAND.0);
    let w4 = (2.0 * std::f64::consts::PI).powi(4);
    let var = a / w4 / 3.0 * (BAND.0.powi(-3) - BAND.1.powi(-3));
    let pts: Vec<(f64, f64)> = [5.0, 10.0, 20.0, 40.0, 80.0, 150.0]
        .iter()
        .map(|&f: &f64| (f, f.powi(-4)))
        .collect();
    let spec = NoiseSpec {
        shape: Shape::Asd(pts),
        f_lo: BAND.0,
        f_hi: BAND.1,
        rms: var.sqrt(),
        taper_s: 1.0,
    };
    twr_core::noise::noise(len, fs, &spec, seed, stream)
}

/// Second difference times fs^2: the acceleration of a displacement, m/s^2.
fn accel(x: &[f64], fs: f64) -> Vec<f64> {
    let mut a = vec![0.0; x.len()];
    for i in 1..x.len().saturating_sub(1) {
        a[i] = (x[i + 1] - 2.0 * x[i] + x[i - 1]) * fs * fs;
    }
    a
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

impl CubeStudy {
    /// The target (table displacements, m) of row `name`.
    fn target(&self, name: &str) -> Result<Signals, String> {
        let s = &self.settings;
        let fs = 1024.0;
        let len = (s.target_s * fs).round() as usize;
        let sig = |names: &[&str], data| {
            Signals::new(
                fs,
                names.iter().map(|n| n.to_string()).collect(),
                vec!["m".into(); names.len()],
                data,
            )
            .map_err(|e| e.to_string())
        };
        match name {
            "sdof" => sig(
                &["Z"],
                vec![displacement(len, fs, s.sdof_rms_m_s2, s.seed, 0)],
            ),
            _ => {
                // Z scaled to its peak acceleration; X, Y at 1/3 and 1/4 of its rms.
                let mut z = displacement(len, fs, 1.0, s.seed, 1);
                let az = accel(&z, fs);
                let peak = az.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let k = s.mdof_peak_m_s2 / peak;
                z.iter_mut().for_each(|v| *v *= k);
                let rms_z = k * twr_core::rms(&az);
                let x = displacement(len, fs, rms_z / 3.0, s.seed, 2);
                let y = displacement(len, fs, rms_z / 4.0, s.seed, 3);
                sig(&["X", "Y", "Z"], vec![x, y, z])
            }
        }
    }

    /// Runs row `name` with `strategy`.
    fn twr(&self, name: &str, strategy: &str) -> Result<CubeCase, String> {
        let s = &self.settings;
        let condition = if name == "sdof" {
            "cube6-450"
        } else {
            "cube6-qc"
        };
        let model = RigModel::load(
            condition,
            &Overrides {
                noise: Some(s.noise),
                physics: None,
            },
        )
        .map_err(|e| e.to_string())?;
        let description = model.describe();
        let target = self.target(name)?;
        let mut cfg = RunConfig {
            seed: s.seed,
            strategy: StrategySpec::from_name(strategy).map_err(|e| e.to_string())?,
            ..RunConfig::default()
        };
        let band = (2.0, 170.0);
        cfg.si.band = band;
        cfg.inverse.band = band;
        cfg.iteration.updates = s.updates;
        cfg.iteration.two_stage.z_updates = s.updates;
        cfg.iteration.two_stage.p_updates = s.updates;
        let prepared = cfg
            .prepare(&target, Some(&description))
            .map_err(|e| e.to_string())?;
        let mut player = SimPlayer(model.build(s.seed).map_err(|e| e.to_string())?);
        let out = twr_iter::run::run(&prepared.engine, &mut player, &mut twr_iter::run::Quiet)
            .map_err(|e| e.to_string())?;
        let p = &out.state.progress;
        let resp = out.last_response.as_ref().ok_or("no update was played")?;
        let space = &prepared.resolved.space;
        // Errors over the target as given: the response without the lead-in and -out.
        let (a, b) = prepared.engine.span();
        // The table's true motion (the rig's `true` view): differentiated LVDT noise
        // would swamp the accelerations, which the lab measures with accelerometers.
        let observed = match prepared.resolved.monitors.iter().find(|(n, _)| n == "true") {
            Some((_, ch)) => {
                let names: Vec<&str> = ch.iter().map(String::as_str).collect();
                resp.select(&names)
                    .and_then(|r| r.renamed(space.observed.clone()))
                    .map_err(|e| e.to_string())?
            }
            None => resp.clone(),
        };
        let y = space
            .to_dofs(&observed)
            .map_err(|e| e.to_string())?
            .slice(a, b);
        let t = prepared.engine.target_unpadded();
        let fs = t.fs();
        let welch = WelchConfig::with_block(2048);
        let spectra = |x: &[f64]| psd(x, fs, &welch).map_err(|e| e.to_string());
        // Largest translation target: rms and 55-85 Hz rms of its acceleration.
        let mut ref_rms: f64 = 0.0;
        let mut ref_band: f64 = 0.0;
        for d in ["X", "Y", "Z"] {
            let a = accel(t.by_name(d).map_err(|e| e.to_string())?, fs);
            let (f, pa) = spectra(&a)?;
            if twr_core::rms(&a) > ref_rms {
                ref_rms = twr_core::rms(&a);
                ref_band = band_power(&f, &pa, BAND_55_85).sqrt();
            }
        }
        let mut dofs = BTreeMap::new();
        for d in DOFS {
            let at = accel(t.by_name(d).map_err(|e| e.to_string())?, fs);
            let ay = accel(y.by_name(d).map_err(|e| e.to_string())?, fs);
            let e: Vec<f64> = ay.iter().zip(&at).map(|(a, b)| a - b).collect();
            let trms = twr_core::rms(&at);
            let zero = trms <= 1e-9 * ref_rms;
            let (f, pt) = spectra(&at)?;
            let (_, py) = spectra(&ay)?;
            let (_, pe) = spectra(&e)?;
            let (norm, norm_band) = if zero {
                (ref_rms, ref_band)
            } else {
                (trms, band_power(&f, &pt, BAND_55_85).sqrt())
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
            dofs.insert(
                d.to_string(),
                DofErrors {
                    rms_error: twr_core::rms(&e) / norm,
                    max_asd_db,
                    rms_error_55_85: band_power(&f, &pe, BAND_55_85).sqrt() / norm_band,
                },
            );
        }
        Ok(CubeCase {
            name: name.into(),
            strategy: strategy.into(),
            condition: condition.into(),
            diverged: p.diverged_at.is_some(),
            iterations: p.history.len(),
            dofs,
        })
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
            _ => Err(StudyError::case(id, "no such case")),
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

/// The study as a plain-text table: one line per case and DOF.
pub fn table(out: &CubeOutput) -> String {
    let mut t = format!(
        "{:<5} {:<13} {:<10} {:>4} {:>5} {:<6} {:>9} {:>9} {:>12}\n",
        "row",
        "strategy",
        "condition",
        "div",
        "iter",
        "DOF",
        "rms err %",
        "max ASD dB",
        "55-85 Hz %"
    );
    for c in &out.cases {
        for d in DOFS {
            let e = &c.dofs[d];
            t.push_str(&format!(
                "{:<5} {:<13} {:<10} {:>4} {:>5} {:<6} {:>9} {:>9} {:>12}\n",
                c.name,
                c.strategy,
                c.condition,
                if c.diverged { "yes" } else { "no" },
                c.iterations,
                d,
                pct(e.rms_error),
                db(e.max_asd_db),
                pct(e.rms_error_55_85)
            ));
        }
    }
    t
}

/// A self-contained HTML page with the study's table beside the paper's table 1.
pub fn report_html(out: &CubeOutput) -> String {
    let mut h = String::from(
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>twr study cube</title>\
         <style>body{font-family:sans-serif}td,th{padding:2px 8px;text-align:right}\
         th{background:#eee}</style></head><body><h1>twr study cube: the paper's table 1 \
         on the virtual 6-DOF CUBE</h1><p>Accelerations, 5-150 Hz; zero-target DOFs \
         relative to the largest translation target. Paper (CUBE with LMS TWR): SDOF 2 % \
         rms, 2 dB max ASD error; MDOF 3.5 % rms, 5.2 dB.</p><table><tr><th>row</th>\
         <th>strategy</th><th>condition</th><th>diverged</th><th>updates</th><th>DOF</th>\
         <th>rms error %</th><th>max ASD error dB</th><th>rms error 55-85 Hz %</th>\
         <th>paper rms %</th><th>paper ASD dB</th></tr>",
    );
    for c in &out.cases {
        let paper = PAPER.iter().find(|p| p.0 == c.name);
        for d in DOFS {
            let e = &c.dofs[d];
            let (pr, pa) = match paper {
                Some(p) if d == "Z" => (pct(p.1), db(p.2)),
                _ => ("".into(), "".into()),
            };
            h.push_str(&format!(
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{d}</td>\
                 <td>{}</td><td>{}</td><td>{}</td><td>{pr}</td><td>{pa}</td></tr>",
                c.name,
                c.strategy,
                c.condition,
                c.diverged,
                c.iterations,
                pct(e.rms_error),
                db(e.max_asd_db),
                pct(e.rms_error_55_85)
            ));
        }
    }
    h.push_str("</table></body></html>\n");
    h
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let az = accel(t.by_name("Z").unwrap(), t.fs());
        let peak = az.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((peak / (3.0 * G) - 1.0).abs() < 1e-12, "{peak}");
        assert_eq!(st.case_ids().len(), 6);
        assert_eq!(st.case_ids()[0].as_str(), "sdof/translations");
    }

    #[test]
    fn noise_free_cases_converge_and_shard_like_the_whole() {
        let st = CubeStudy::new(CubeSettings {
            target_s: 10.0,
            updates: 4,
            ..CubeSettings::default()
        })
        .unwrap();
        let id = CaseId::from_parts(&["sdof", "modal"]).unwrap();
        let c = st.run_case(&id).unwrap();
        assert!(!c.diverged && c.iterations == 4, "{c:?}");
        let z = &c.dofs["Z"];
        assert!(z.rms_error < 0.01, "Z {:?}", z);
        assert!(z.max_asd_db < 0.5, "Z {:?}", z);
        assert!(z.max_asd_db.is_finite() && c.dofs["Pitch"].max_asd_db.is_nan());
        for d in ["X", "Y", "Roll", "Pitch", "Yaw"] {
            assert!(c.dofs[d].rms_error < 0.01, "{d} {:?}", c.dofs[d]);
        }
        // A case run alone is the case of a whole run, to the bit.
        let tmp = tempfile::tempdir().unwrap();
        let f = tmp.path().join("case.json");
        crate::run_case_file(&st, id.as_str(), &f, false).unwrap();
        let text = std::fs::read_to_string(&f).unwrap();
        let again: crate::CaseFile<CubeSettings, CubeCase> = serde_json::from_str(&text).unwrap();
        // (NaN fields: compare the JSON, as the merge does.)
        assert_eq!(
            serde_json::to_string(&again.result).unwrap(),
            serde_json::to_string(&c).unwrap()
        );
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
}
