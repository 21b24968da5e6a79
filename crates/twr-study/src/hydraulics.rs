//! The TWR error floor against the hydraulic environment (paper 3.1): for each
//! environment (supply pressure, oil temperature and its run-to-run variation, oil
//! cleanliness), preset B with noise on: the position noise at rest, the run-to-run
//! non-repeatability and the TWR errors after the last update. Case ids name the
//! environment, e.g. `p21MPa/t40C/band2C/oil15-13-10`, in the settings' order.

use serde::{Deserialize, Serialize};
use twr_core::{Rig, Signals};
use twr_engine::Strategy;
use twr_rig::{Observes, RigParams, VirtualRig, DRIVE_CHANNELS};

use crate::calibration::Errors;
use crate::error::{CaseError, StudyError};
use crate::framework::{CaseId, Study};
use crate::json::f64_or_nan;
use crate::twr::{self, TwrCase, TwrSettings};

/// One hydraulic environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HydraulicSetting {
    /// Supply pressure, Pa.
    pub supply_pressure_pa: f64,
    /// Oil temperature, degC.
    pub oil_temperature_c: f64,
    /// Run-to-run temperature variation, +/- degC.
    pub oil_temperature_band_c: f64,
    /// Oil cleanliness (ISO 4406 or NAS).
    pub oil_cleanliness: String,
}

impl HydraulicSetting {
    /// The case id: `p<MPa>MPa/t<degC>C/band<degC>C/oil<cleanliness>` (`/` of the
    /// cleanliness code as `-`, spaces dropped).
    pub fn case_id(&self) -> Result<CaseId, StudyError> {
        let oil: String = self
            .oil_cleanliness
            .chars()
            .filter(|c| !c.is_whitespace())
            .map(|c| if c == '/' { '-' } else { c })
            .collect();
        CaseId::from_parts(&[
            &format!("p{}MPa", self.supply_pressure_pa / 1e6),
            &format!("t{}C", self.oil_temperature_c),
            &format!("band{}C", self.oil_temperature_band_c),
            &format!("oil{oil}"),
        ])
    }

    /// Preset B with noise on in this environment, validated.
    pub fn params(&self) -> Result<RigParams, StudyError> {
        let mut p = RigParams::preset(BASE).map_err(|e| StudyError::Preset(Box::new(e)))?;
        p.noise = true;
        p.supply_pressure_pa = self.supply_pressure_pa;
        p.oil_temperature_c = self.oil_temperature_c;
        p.oil_temperature_band_c = self.oil_temperature_band_c;
        p.oil_cleanliness = self.oil_cleanliness.clone();
        p.validate()
            .map_err(|source| StudyError::rig("environments", source))?;
        Ok(p)
    }
}

/// The error floor of one environment (a case's result).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HydraulicResult {
    /// The environment.
    pub setting: HydraulicSetting,
    /// Hydraulic noise factor at the nominal temperature (1 at the defaults).
    #[serde(deserialize_with = "f64_or_nan")]
    pub noise_factor: f64,
    /// Bearing transition pressure at the oil temperature, Pa.
    #[serde(deserialize_with = "f64_or_nan")]
    pub bearing_transition_pressure_pa: f64,
    /// Table position noise at rest, m rms (true position of actuator 1).
    #[serde(deserialize_with = "f64_or_nan")]
    pub position_noise_rms_m: f64,
    /// Non-repeatability: rms difference of Z between two plays of the same drive,
    /// relative to the target's rms.
    #[serde(deserialize_with = "f64_or_nan")]
    pub non_repeatability: f64,
    /// TWR errors after the last update (the error floor).
    pub twr: Errors,
}

/// Settings of the hydraulic environment study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HydraulicsSettings {
    /// TWR settings.
    pub twr: TwrSettings,
    /// Target (`sine` or `road`).
    pub target: String,
    /// Strategy.
    pub strategy: Strategy,
    /// Seed of the rig noise.
    pub rig_seed: u64,
    /// The environments, in study order (one case each).
    pub environments: Vec<HydraulicSetting>,
}

impl Default for HydraulicsSettings {
    fn default() -> Self {
        let nominal = RigParams::default();
        let base = HydraulicSetting {
            supply_pressure_pa: nominal.supply_pressure_pa,
            oil_temperature_c: nominal.oil_temperature_c,
            oil_temperature_band_c: 2.0,
            oil_cleanliness: nominal.oil_cleanliness.clone(),
        };
        let mut environments = Vec::new();
        for c in ["13/11/8", "15/13/10", "17/15/12", "19/17/14", "21/19/16"] {
            environments.push(HydraulicSetting {
                oil_cleanliness: c.into(),
                ..base.clone()
            });
        }
        for p in [14e6, 17.5e6, 24e6, 28e6] {
            environments.push(HydraulicSetting {
                supply_pressure_pa: p,
                ..base.clone()
            });
        }
        for (t, band) in [
            (40.0, 0.0),
            (40.0, 5.0),
            (40.0, 10.0),
            (50.0, 2.0),
            (55.0, 5.0),
        ] {
            environments.push(HydraulicSetting {
                oil_temperature_c: t,
                oil_temperature_band_c: band,
                ..base.clone()
            });
        }
        Self {
            twr: TwrSettings::default(),
            target: "sine".into(),
            strategy: Strategy::Modal,
            rig_seed: 1,
            environments,
        }
    }
}

impl HydraulicsSettings {
    /// The case ids of the environments, in their order; refuses bad TWR settings, a
    /// target other than `sine` and `road`, no environment, an environment the rig
    /// refuses and one given twice.
    fn case_ids(&self) -> Result<Vec<CaseId>, StudyError> {
        self.twr.validate()?;
        twr::check_target(&self.target)?;
        if self.environments.is_empty() {
            return Err(StudyError::Settings(
                "environments: give at least one".into(),
            ));
        }
        let mut ids = Vec::new();
        for env in &self.environments {
            env.params()?;
            let id = env.case_id()?;
            if ids.contains(&id) {
                return Err(StudyError::Settings(format!(
                    "environments: {id} given twice"
                )));
            }
            ids.push(id);
        }
        Ok(ids)
    }
}

/// The study's fields of the study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HydraulicsOutput {
    /// One per environment, in study order.
    pub cases: Vec<HydraulicResult>,
}

/// The hydraulic environment study.
#[derive(Debug, Clone)]
pub struct HydraulicsStudy {
    settings: HydraulicsSettings,
    ids: Vec<CaseId>,
}

/// The shaker condition every environment is applied to.
const BASE: &str = "B";

/// Z = (a1 + a2)/2 of the sensed positions in `r`.
fn z_of(r: &Signals) -> Vec<f64> {
    let [a, b] = Observes::Sensed
        .channels()
        .map(|c| r.by_name(c).unwrap_or(&[]));
    a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
}

/// Seconds of zero drive the noise at rest is measured over; the first tenth
/// (settling) is dropped.
const REST_S: f64 = 10.0;

impl HydraulicsStudy {
    /// The floor of environment `env` (the table `p` of it) against `target`.
    fn floor(
        &self,
        env: &HydraulicSetting,
        p: &RigParams,
        target: &Signals,
    ) -> Result<HydraulicResult, CaseError> {
        let s = &self.settings;
        let factor = p.hydraulic_noise_factor(p.oil_temperature_c)?;
        let mut rig = VirtualRig::new(p.clone(), s.rig_seed)?;
        let fs = target.fs();
        let noise_rms = rest_noise(&mut rig, fs)?;
        let nonrep = non_repeatability(&mut rig, target)?;
        // TWR on a fresh rig of the same seed
        let twr_rig = VirtualRig::new(p.clone(), s.rig_seed)?;
        let mut player = twr::sequential_player(twr_rig);
        let case = TwrCase {
            target_name: &s.target,
            target,
            condition: BASE,
            strategy: s.strategy,
            params: p,
            pitch_trace: false,
        };
        let c = twr::run_twr(&case, &s.twr, player.as_mut())?;
        Ok(HydraulicResult {
            setting: env.clone(),
            noise_factor: factor,
            bearing_transition_pressure_pa: p.bearing_transition_pressure(p.oil_temperature_c),
            position_noise_rms_m: noise_rms,
            non_repeatability: nonrep,
            twr: Errors::from(&c),
        })
    }
}

/// The table's position noise at rest, m rms: the true position of actuator 1 over
/// [`REST_S`] of zero drive at `fs`, its first tenth dropped.
fn rest_noise(rig: &mut VirtualRig, fs: f64) -> Result<f64, CaseError> {
    let n = (REST_S * fs) as usize;
    let zeros = Signals::from_channels(fs, &DRIVE_CHANNELS, vec![vec![0.0; n]; 2])?;
    let r = rig.play(&zeros)?;
    let a1 = r.by_name(Observes::True.channels()[0])?;
    Ok(twr_core::rms(&a1[n / 10..]))
}

/// The rms difference of Z between two plays of the target (Z, P) as actuator drives,
/// relative to the target's Z rms.
fn non_repeatability(rig: &mut VirtualRig, target: &Signals) -> Result<f64, CaseError> {
    let z = target.channel(0);
    let p_t = target.channel(1);
    let d1: Vec<f64> = z.iter().zip(p_t).map(|(a, b)| a + b).collect();
    let d2: Vec<f64> = z.iter().zip(p_t).map(|(a, b)| a - b).collect();
    let drive = Signals::from_channels(target.fs(), &DRIVE_CHANNELS, vec![d1, d2])?;
    let ra = rig.play(&drive)?;
    let rb = rig.play(&drive)?;
    let diff: Vec<f64> = z_of(&ra)
        .iter()
        .zip(&z_of(&rb))
        .map(|(a, b)| a - b)
        .collect();
    Ok(twr_core::rms(&diff) / twr_core::rms(z).max(1e-300))
}

impl Study for HydraulicsStudy {
    const NAME: &'static str = "hydraulics";
    type Settings = HydraulicsSettings;
    type Case = HydraulicResult;
    type Output = HydraulicsOutput;

    fn new(settings: HydraulicsSettings) -> Result<Self, StudyError> {
        let ids = settings.case_ids()?;
        Ok(Self { settings, ids })
    }

    fn settings(&self) -> &HydraulicsSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        self.ids.clone()
    }

    fn run_case(&self, id: &CaseId) -> Result<HydraulicResult, StudyError> {
        let i = self.ids.iter().position(|k| k == id).ok_or_else(|| {
            StudyError::case(
                id,
                CaseError::NoSuch {
                    what: "environment",
                },
            )
        })?;
        let env = &self.settings.environments[i];
        let target = self.settings.twr.target(&self.settings.target)?;
        let params = env.params()?;
        self.floor(env, &params, &target)
            .map_err(|e| StudyError::case(id, e))
    }

    fn assemble(&self, cases: Vec<HydraulicResult>) -> Result<HydraulicsOutput, StudyError> {
        Ok(HydraulicsOutput { cases })
    }
}
