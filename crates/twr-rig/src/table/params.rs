//! Parameters of the virtual 2-DOF table (`MODEL.md`), presets for the paper's shaker
//! conditions, validation and TOML loading. SI units throughout; the unit of each field
//! is part of its name or its doc comment.

use crate::shared::check::{finite, non_negative, positive, refuse, Refusal};
pub use crate::shared::controller::PidGains;
use crate::shared::rigfile::{overlay, string_key, DO_NOT_SERIALISE};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// Names accepted by [`RigParams::preset`].
pub const PRESETS: [&str; 6] = ["B", "C", "D", "E", "E-prime", "F"];

/// The paper's label of preset `name` (`E-prime` is its E'; the others are their own).
pub fn preset_label(name: &str) -> &str {
    if name == "E-prime" {
        "E'"
    } else {
        name
    }
}

/// Pitch inertia a 450 kg payload adds (MODEL.md: 105 kg m^2 in total at 450 kg, 36 of
/// them the empty table's), kg m^2. A payload of `m` kg adds `m / 450` of it.
pub const PAYLOAD_450_PITCH_INERTIA: f64 = 105.0 - 36.0;

/// Why rig parameters were refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RigParamError {
    /// A parameter has a non-physical value.
    #[error("{source_name}: rig parameter `{key}` = {value}: {reason}")]
    Invalid {
        source_name: String,
        key: String,
        value: String,
        reason: String,
    },
    /// An unknown preset name.
    #[error("{source_name}: unknown rig preset '{name}' (presets are: {allowed})")]
    UnknownPreset {
        source_name: String,
        name: String,
        allowed: String,
    },
    /// The rig file is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("rig file '{source_name}': {message}")]
    Toml {
        source_name: String,
        message: String,
    },
    /// The linear closed loop (controller, delay, plant) has a pole on or outside the
    /// unit circle: a play would diverge.
    #[error(
        "{source_name}: the closed loop is unstable: the {loop_name} loop has the pole \
         z = {z_re:.6} {z_im:+.6}i at the {controller_rate_hz} Hz controller rate, |z| = \
         {magnitude:.6} >= 1 (s = {s_re:+.1} 1/s, {freq_hz:.1} Hz): lower its gains ({gains}); \
         `twr rig info` lists every pole"
    )]
    ClosedLoopUnstable {
        source_name: String,
        /// `Z` or `pitch`: the modal loop the unstable pole's mode moves most.
        loop_name: String,
        /// The pole z, real part.
        z_re: f64,
        /// The pole z, imaginary part.
        z_im: f64,
        /// |z|.
        magnitude: f64,
        /// Re(ln(z) / T), 1/s (positive: growth rate).
        s_re: f64,
        /// |ln(z) / T| / (2 pi), Hz.
        freq_hz: f64,
        /// Controller rate, Hz.
        controller_rate_hz: f64,
        /// The loop's PID gains, as `pid_z.kp = ..., ki = ..., kd = ...`.
        gains: String,
    },
}

impl RigParamError {
    /// The error of a value refused by a check, from `source` (a file, or "rig
    /// parameters").
    pub(crate) fn refused(r: Refusal, source: &str) -> RigParamError {
        RigParamError::Invalid {
            source_name: source.to_string(),
            key: r.key,
            value: r.value,
            reason: r.reason,
        }
    }

    fn with_source(self, source: &str) -> Self {
        match self {
            RigParamError::Invalid {
                key, value, reason, ..
            } => RigParamError::Invalid {
                source_name: source.to_string(),
                key,
                value,
                reason,
            },
            RigParamError::UnknownPreset { name, allowed, .. } => RigParamError::UnknownPreset {
                source_name: source.to_string(),
                name,
                allowed,
            },
            RigParamError::ClosedLoopUnstable {
                loop_name,
                z_re,
                z_im,
                magnitude,
                s_re,
                freq_hz,
                controller_rate_hz,
                gains,
                ..
            } => RigParamError::ClosedLoopUnstable {
                source_name: source.to_string(),
                loop_name,
                z_re,
                z_im,
                magnitude,
                s_re,
                freq_hz,
                controller_rate_hz,
                gains,
            },
            e => e,
        }
    }
}

/// The controller's tunable settings of the table (paper section 3): what calibration
/// and tuning may read and change. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerSettings {
    /// Span per valve, V/m.
    pub valve_span_v_per_m: [f64; 2],
    /// Valve-loop gain K_vl per valve, A/V.
    pub valve_loop_gain_a_per_v: [f64; 2],
    /// LVDT gain per actuator (reading = gain x raw + offset).
    pub lvdt_gain: [f64; 2],
    /// LVDT offset per actuator, m.
    pub lvdt_offset_m: [f64; 2],
    /// CG / force-centre offset correction, m.
    pub cg_offset_correction_m: f64,
    /// Z-loop PID.
    pub pid_z: PidGains,
    /// Pitch-loop PID.
    pub pid_pitch: PidGains,
    /// Dither amplitude, fraction of the rated command.
    pub dither_fraction: f64,
}

/// The ISO 4406 code for particles >= 6 um (second number) of a cleanliness string:
/// `"R4/R6/R14"` or `"R6/R14"` (ISO 4406), or `"NAS n"` (NAS 1638 class n, mapped as
/// ISO R6 = n + 9 [est, the usual cross-reference]).
pub fn cleanliness_code6(s: &str) -> Option<f64> {
    let t = s.trim();
    let up = t.to_ascii_uppercase();
    if let Some(rest) = up.strip_prefix("NAS") {
        let n: f64 = rest.trim().parse().ok()?;
        return ((0.0..=12.0).contains(&n)).then_some(n + 9.0);
    }
    let parts: Vec<&str> = t.split('/').map(str::trim).collect();
    let nums: Option<Vec<f64>> = parts.iter().map(|p| p.parse::<f64>().ok()).collect();
    let nums = nums?;
    let ok = |v: &f64| (0.0..=30.0).contains(v) && v.fract() == 0.0;
    match nums.as_slice() {
        [_, r6, _] | [r6, _] if nums.iter().all(ok) => Some(*r6),
        _ => None,
    }
}

/// What a TWR run on this rig should observe: the sensed LVDT positions (`a1`, `a2`,
/// the paper's E') or the true positions (`a1_true`, `a2_true`, the paper's E, as if
/// measured by an external reference such as a CMM).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Observes {
    /// Sensed LVDT positions `a1`, `a2`.
    #[default]
    Sensed,
    /// True positions `a1_true`, `a2_true`.
    True,
}

impl Observes {
    /// The view's name in rig files and rig descriptions (`sensed`, `true`).
    pub fn name(self) -> &'static str {
        match self {
            Observes::Sensed => crate::describe::SENSED_VIEW,
            Observes::True => crate::describe::TRUE_VIEW,
        }
    }

    /// The two response channels a TWR run should control.
    pub fn channels(self) -> [&'static str; 2] {
        match self {
            Observes::Sensed => ["a1", "a2"],
            Observes::True => ["a1_true", "a2_true"],
        }
    }
}

/// How the plant is integrated between controller samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Exact zero-order-hold discretisation (matrix exponential) at the controller
    /// rate when the plant is linear; when a nonlinearity is on, the exact ZOH step of
    /// the linear part at the plant step with the nonlinear flow correction (orifice
    /// factor, flow limit, spool stop) entering as a held flow input per step.
    #[default]
    Auto,
    /// Always fixed-step RK4 (with `rk4_substeps` steps per plant step).
    Rk4,
}

/// Names accepted for [`Physics`], as a rig file writes them.
pub const PHYSICS_NAMES: [&str; 2] = ["linear", "lab"];

/// Rated flow of each valve under `lab` physics (MODEL.md, "Realistic hydraulics"):
/// 1.5e-3 m^3/s (90 l/min), a table velocity limit near 1 m/s.
pub const LAB_RATED_FLOW: f64 = 1.5e-3;

/// Payload of `lab` physics, kg (the paper's SDOF TWR mass, table 1).
pub const LAB_PAYLOAD_KG: f64 = 450.0;

/// A bundle of physics switched on together (MODEL.md, "Realistic hydraulics"). Each
/// part keeps its own key; the bundle only sets them (order of precedence in a rig
/// file: preset, then the bundle, then the keys the file writes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Physics {
    /// The paper's linear, noise-free table: orifice law, spool saturation, flow limit
    /// and noise off, no payload (exactly the presets).
    #[default]
    Linear,
    /// A rig as a lab meets it, all at once: orifice flow, spool saturation at the
    /// rated flow ([`LAB_RATED_FLOW`]), sensor and hydraulic noise, a 450 kg payload
    /// with its pitch inertia.
    Lab,
}

impl std::fmt::Display for Physics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Physics::Linear => "linear",
            Physics::Lab => "lab",
        })
    }
}

impl std::str::FromStr for Physics {
    type Err = RigParamError;

    fn from_str(s: &str) -> Result<Physics, RigParamError> {
        match s {
            "linear" => Ok(Physics::Linear),
            "lab" => Ok(Physics::Lab),
            _ => Err(RigParamError::Invalid {
                source_name: "physics".into(),
                key: "physics".into(),
                value: format!("\"{s}\""),
                reason: format!("unknown physics (allowed: {})", PHYSICS_NAMES.join(", ")),
            }),
        }
    }
}

/// Largest calibration error a sensor may have (`lvdt_eps`, fraction, exclusive).
pub const MAX_LVDT_EPS: f64 = 0.5;

/// Largest dither amplitude (`dither_fraction`, fraction of `rated_command_v`).
pub const MAX_DITHER_FRACTION: f64 = 0.5;

/// Loop rates a digital servo controller may have (`controller_rate_hz`), Hz.
pub const CONTROLLER_RATE_HZ: std::ops::RangeInclusive<f64> = 100.0..=1.0e6;

/// Every parameter of the virtual 2-DOF (Z, pitch) table. Defaults are MODEL.md's
/// nominal values with the perfect pair of preset B; SI units.
///
/// Per-actuator arrays are `[actuator 1, actuator 2]`; actuator 1 sits at x = +d/2 from
/// the pair midpoint, actuator 2 at x = -d/2. Gravity is not modelled: the states are
/// motions about the static equilibrium.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigParams {
    /// Descriptive name (the preset's name, or "custom").
    pub name: String,
    /// Which response channels a TWR run should control (E: true, E': sensed).
    pub twr_observes: Observes,
    /// The physics bundle last applied ([`RigParams::apply_physics`]); the parts it
    /// set are the fields below and may have been overridden one by one since.
    pub physics: Physics,

    // --- table and payload ---
    /// Moving mass of the empty table, kg.
    pub table_mass_kg: f64,
    /// Pitch inertia of the empty table about its CG, kg m^2.
    pub table_pitch_inertia_kg_m2: f64,
    /// Payload mass, kg (0-450 on the CUBE).
    pub payload_kg: f64,
    /// Payload pitch inertia about the CG, kg m^2; absent: `payload_kg / 450 * 69`
    /// (MODEL.md: 105 kg m^2 in total with 450 kg).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload_pitch_inertia_kg_m2: Option<f64>,
    /// Height of the payload's CG above the table top, m. Not used by the 2-DOF model
    /// (kept for the 6-DOF extension).
    pub payload_cg_height_m: f64,
    /// Centre distance d between the two actuators of the pair, m.
    pub actuator_spacing_m: f64,
    /// Height h from the X-actuator line to the pitch centre, m (for `dX = h 2P/d`).
    pub pitch_centre_height_m: f64,
    /// Offset e of the CG from the actuator pair's midpoint along x, m (preset F: 0.05 d/2).
    pub cg_offset_m: f64,

    // --- hydraulics (Merritt) ---
    /// Supply pressure P_s, Pa.
    pub supply_pressure_pa: f64,
    /// Effective bulk modulus beta_e, Pa.
    pub bulk_modulus_pa: f64,
    /// Piston area A per actuator, m^2.
    pub piston_area_m2: f64,
    /// Total trapped volume V_t per actuator, m^3.
    pub trapped_volume_m3: f64,
    /// Leakage coefficient K_ce, m^3/(s Pa).
    pub leakage_m3_per_s_pa: f64,
    /// Parasitic viscous damping c_a of each actuator, N s/m.
    pub parasitic_damping_n_s_per_m: [f64; 2],
    /// Stroke (half of the total travel), m.
    pub stroke_m: f64,

    // --- two-stage voice-coil valve with its spool loop ---
    /// Flow gain K_q of the main-stage spool, m^3/s per m of spool travel.
    pub spool_flow_gain_m2_per_s: f64,
    /// Span: gain of the spool-position feedback, V/m, per valve. The static spool
    /// position is u/span, so flow per volt = K_q/span.
    pub valve_span_v_per_m: [f64; 2],
    /// Valve-loop gain K_vl (coil current per volt of loop error), A/V, per valve.
    pub valve_loop_gain_a_per_v: [f64; 2],
    /// Voice-coil pilot static gain K_vc, m/A.
    pub voice_coil_gain_m_per_a: f64,
    /// Main-stage gain K_ps (spool velocity per pilot displacement), 1/s.
    pub main_stage_gain_per_s: f64,
    /// Pilot natural frequency, Hz.
    pub pilot_freq_hz: f64,
    /// Pilot damping ratio.
    pub pilot_damping: f64,
    /// Rated valve command, V (the dither level is a fraction of it).
    pub rated_command_v: f64,
    /// Dither frequency, Hz.
    pub dither_freq_hz: f64,
    /// Dither amplitude as a fraction of the rated command (0.02 = 2 %).
    pub dither_fraction: f64,

    // --- sensors ---
    /// LVDT calibration error eps per actuator: the transducer's raw signal is
    /// (1 + eps) a + zero + n (a hidden imperfection, found by calibration, paper 3.4).
    pub lvdt_eps: [f64; 2],
    /// LVDT zero error per actuator, m (a hidden imperfection, added to the raw signal).
    pub lvdt_zero_m: [f64; 2],
    /// Controller setting: LVDT gain per actuator (the reading the controller uses is
    /// `lvdt_gain * raw + lvdt_offset_m`), dimensionless.
    pub lvdt_gain: [f64; 2],
    /// Controller setting: LVDT offset per actuator, m.
    pub lvdt_offset_m: [f64; 2],
    /// Correction of the CG / force-centre offset, m (paper 3.5: re-centring the outer
    /// shell on the force centre, or a trim): the effective offset is
    /// `cg_offset_m + cg_offset_correction_m`. A tunable setting.
    pub cg_offset_correction_m: f64,

    // --- external reference measurement (a Krypton K600-like camera system) ---
    /// Sample rate of the external pose reference (`ref_a1`, `ref_a2`), Hz [est].
    pub reference_rate_hz: f64,
    /// Noise of the external reference per sample, m rms, when `noise` is on [est].
    pub reference_noise_rms_m: f64,
    /// Noise of the spool-position measurement in the valve test mode, m rms, when
    /// `noise` is on [est].
    pub spool_noise_rms_m: f64,

    // --- hydraulic environment (paper 3.1) ---
    /// Oil temperature, degC. Sets the viscosity (ISO VG 46 [est]), hence the laminar
    /// leakage (`leakage_m3_per_s_pa` is its value at 40 degC) and the bearing's
    /// laminar-turbulent transition pressure.
    pub oil_temperature_c: f64,
    /// Run-to-run oil-temperature variation, +/- degC (uniform, drawn per play when
    /// `noise` is on): the non-repeatable part of the hydraulic environment.
    pub oil_temperature_band_c: f64,
    /// Oil cleanliness as an ISO 4406 code `"R4/R6/R14"` (e.g. `"15/13/10"`) or a NAS
    /// 1638 class (`"NAS 4"`). Dirtier oil gives noisier valves.
    pub oil_cleanliness: String,
    /// Hydrostatic-bearing leakage: pressure at which it turns turbulent at 40 degC, Pa
    /// [est]; it scales with the square of the viscosity.
    pub bearing_transition_pressure_40c_pa: f64,

    // --- noise ---
    /// Master switch for the sensor and hydraulic noise (off in the presets).
    pub noise: bool,
    /// LVDT noise, m rms (white at the controller rate), when `noise` is on.
    pub lvdt_noise_rms_m: f64,
    /// Hydraulic noise: band-limited random flow at each valve, m^3/s rms, when `noise`
    /// is on. The default gives about 5 um rms of table position noise.
    pub hydraulic_noise_flow_rms_m3_per_s: f64,
    /// Band of the hydraulic noise, [low, high] Hz (Butterworth band-pass).
    pub hydraulic_noise_band_hz: [f64; 2],

    // --- controller ---
    /// Controller sample rate, Hz.
    pub controller_rate_hz: f64,
    /// Plant steps per controller sample (2 gives the 50 us plant step at 10 kHz).
    pub plant_steps_per_sample: usize,
    /// PID on the Z modal error.
    pub pid_z: PidGains,
    /// PID on the pitch modal error.
    pub pid_pitch: PidGains,
    /// Velocity feed-forward on each modal reference, V/(m/s) (0 = off; MODEL.md's
    /// nominal value when used is A / (K_q/span) = 10).
    pub velocity_ff_v_per_m_s: f64,
    /// Delta-P feedback, V/Pa, subtracted from each valve command (0 = off; nominal
    /// 5e-8 when used).
    pub delta_p_feedback_v_per_pa: f64,

    // --- nonlinearities and limits (off in the presets) ---
    /// Orifice nonlinearity: flow scaled by sqrt(1 - sgn(x_s) p_L / P_s).
    pub orifice_nonlinearity: bool,
    /// Flow limit per valve, m^3/s (0 = no limit). A nonlinearity: the flow is clipped
    /// while the spool moves on (use `spool_saturation` for a spool that stops).
    pub flow_limit_m3_per_s: f64,
    /// Spool saturation: each main-stage spool stops at its rated opening
    /// `rated_flow_m3_per_s / spool_flow_gain_m2_per_s` (it cannot travel, nor wind
    /// up, beyond the stop). A nonlinearity.
    pub spool_saturation: bool,
    /// Rated flow of each valve at full opening and no load, m^3/s (> 0): where the
    /// spool stops when `spool_saturation` is on.
    pub rated_flow_m3_per_s: f64,
    /// Refuse drives beyond the stroke and stop a play whose true position leaves it.
    pub stroke_limit: bool,
    /// Integration method.
    pub integrator: Integrator,
    /// RK4 steps per plant step when RK4 is used.
    pub rk4_substeps: usize,

    // --- acquisition ---
    /// Anti-alias low-pass cut-off, Hz (lowered to 0.4 x the drive rate for slow drives).
    pub anti_alias_hz: f64,
    /// Anti-alias Butterworth order.
    pub anti_alias_order: usize,
}

impl Default for RigParams {
    fn default() -> Self {
        let span = 1.0e4; // V/m: 10 V rated command = 1 mm spool travel
        let k_vl = 1.0; // A/V
        let k_vc = 1.0e-3; // m/A
        Self {
            name: "B".to_string(),
            twr_observes: Observes::Sensed,
            physics: Physics::Linear,
            table_mass_kg: 200.0,
            table_pitch_inertia_kg_m2: 36.0,
            payload_kg: 0.0,
            payload_pitch_inertia_kg_m2: None,
            payload_cg_height_m: 0.0,
            actuator_spacing_m: 0.55,
            pitch_centre_height_m: 0.55,
            cg_offset_m: 0.0,
            supply_pressure_pa: 20.7e6,
            bulk_modulus_pa: 1.2e9,
            piston_area_m2: 1.5e-3,
            trapped_volume_m3: 9.0e-5,
            leakage_m3_per_s_pa: 5e-12,
            parasitic_damping_n_s_per_m: [1000.0, 1000.0],
            stroke_m: 0.0127,
            // flow per volt K_q/span = 1.5 / 1e4 = 1.5e-4 m^3/(s V)
            spool_flow_gain_m2_per_s: 1.5,
            valve_span_v_per_m: [span, span],
            valve_loop_gain_a_per_v: [k_vl, k_vl],
            voice_coil_gain_m_per_a: k_vc,
            // w_v = K_vl K_vc K_ps span = 2 pi 600 rad/s
            main_stage_gain_per_s: 2.0 * PI * 600.0 / (k_vl * k_vc * span),
            pilot_freq_hz: 2000.0,
            pilot_damping: 0.5,
            rated_command_v: 10.0,
            dither_freq_hz: 1250.0,
            dither_fraction: 0.02,
            lvdt_eps: [0.0, 0.0],
            lvdt_zero_m: [0.0, 0.0],
            lvdt_gain: [1.0, 1.0],
            lvdt_offset_m: [0.0, 0.0],
            cg_offset_correction_m: 0.0,
            reference_rate_hz: 500.0,
            reference_noise_rms_m: 5.0e-6,
            spool_noise_rms_m: 1.0e-7,
            oil_temperature_c: 40.0,
            oil_temperature_band_c: 0.0,
            oil_cleanliness: "15/13/10".to_string(),
            bearing_transition_pressure_40c_pa: 28.8e6,
            noise: false,
            lvdt_noise_rms_m: 1.0e-6,
            hydraulic_noise_flow_rms_m3_per_s: DEFAULT_HYDRAULIC_NOISE,
            hydraulic_noise_band_hz: [1.0, 500.0],
            controller_rate_hz: 10_000.0,
            plant_steps_per_sample: 2,
            pid_z: PidGains::default(),
            pid_pitch: PidGains::default(),
            velocity_ff_v_per_m_s: 0.0,
            delta_p_feedback_v_per_pa: 0.0,
            orifice_nonlinearity: false,
            flow_limit_m3_per_s: 0.0,
            spool_saturation: false,
            rated_flow_m3_per_s: LAB_RATED_FLOW,
            stroke_limit: false,
            integrator: Integrator::Auto,
            rk4_substeps: 1,
            anti_alias_hz: 400.0,
            anti_alias_order: 4,
        }
    }
}

/// Hydraulic flow noise (m^3/s rms per valve) that gives about 5 um rms of table
/// position noise on the nominal rig (measured by the `noise_level` test).
pub const DEFAULT_HYDRAULIC_NOISE: f64 = 2.6e-6;

impl RigParams {
    /// The paper's shaker conditions (DESIGN.md): `B` perfect; `C` valve span mismatch
    /// 5 % (+/-2.5 %); `D` valve-loop gain mismatch 5 %; `E` LVDT calibration error 5 %
    /// with TWR on the true position; `E-prime` (also `E'`) the same rig with TWR on the
    /// sensed position; `F` CG offset e = 0.05 d/2. Noise off, empty table.
    pub fn preset(name: &str) -> Result<RigParams, RigParamError> {
        let mut p = RigParams::default();
        let m = 0.025;
        match name {
            "B" => {}
            "C" => {
                let s = p.valve_span_v_per_m[0];
                p.valve_span_v_per_m = [s * (1.0 + m), s * (1.0 - m)];
            }
            "D" => {
                let k = p.valve_loop_gain_a_per_v[0];
                p.valve_loop_gain_a_per_v = [k * (1.0 + m), k * (1.0 - m)];
            }
            "E" => {
                p.lvdt_eps = [m, -m];
                p.twr_observes = Observes::True;
            }
            "E-prime" | "E'" => {
                p.lvdt_eps = [m, -m];
                p.twr_observes = Observes::Sensed;
            }
            "F" => {
                p.cg_offset_m = 0.05 * p.actuator_spacing_m / 2.0;
            }
            _ => {
                return Err(RigParamError::UnknownPreset {
                    source_name: "preset".to_string(),
                    name: name.to_string(),
                    allowed: PRESETS.join(", "),
                })
            }
        }
        p.name = if name == "E'" { "E-prime" } else { name }.to_string();
        Ok(p)
    }

    /// Total moving mass (table + payload), kg.
    pub fn total_mass(&self) -> f64 {
        self.table_mass_kg + self.payload_kg
    }

    /// Payload pitch inertia in use, kg m^2.
    pub fn payload_pitch_inertia(&self) -> f64 {
        self.payload_pitch_inertia_kg_m2
            .unwrap_or(self.payload_kg / 450.0 * PAYLOAD_450_PITCH_INERTIA)
    }

    /// Total pitch inertia about the CG, kg m^2.
    pub fn total_pitch_inertia(&self) -> f64 {
        self.table_pitch_inertia_kg_m2 + self.payload_pitch_inertia()
    }

    /// Arms of the two actuators about the CG, m: `[d/2 - e, -d/2 - e]`.
    pub fn arms(&self) -> [f64; 2] {
        let h = self.actuator_spacing_m / 2.0;
        let e = self.effective_cg_offset();
        [h - e, -h - e]
    }

    /// Effective CG offset `cg_offset_m + cg_offset_correction_m`, m.
    pub fn effective_cg_offset(&self) -> f64 {
        self.cg_offset_m + self.cg_offset_correction_m
    }

    /// The controller's tunable settings (what a calibration procedure may read and
    /// change; everything else is the table's hidden physics).
    pub fn settings(&self) -> ControllerSettings {
        ControllerSettings {
            valve_span_v_per_m: self.valve_span_v_per_m,
            valve_loop_gain_a_per_v: self.valve_loop_gain_a_per_v,
            lvdt_gain: self.lvdt_gain,
            lvdt_offset_m: self.lvdt_offset_m,
            cg_offset_correction_m: self.cg_offset_correction_m,
            pid_z: self.pid_z,
            pid_pitch: self.pid_pitch,
            dither_fraction: self.dither_fraction,
        }
    }

    /// These parameters with the given settings applied (not validated).
    pub fn with_settings(&self, s: &ControllerSettings) -> RigParams {
        let mut p = self.clone();
        p.valve_span_v_per_m = s.valve_span_v_per_m;
        p.valve_loop_gain_a_per_v = s.valve_loop_gain_a_per_v;
        p.lvdt_gain = s.lvdt_gain;
        p.lvdt_offset_m = s.lvdt_offset_m;
        p.cg_offset_correction_m = s.cg_offset_correction_m;
        p.pid_z = s.pid_z;
        p.pid_pitch = s.pid_pitch;
        p.dither_fraction = s.dither_fraction;
        p
    }

    /// Kinematic viscosity of the oil at `t_c` degC relative to 40 degC (ISO VG 46:
    /// 46 cSt at 40 degC, 6.8 cSt at 100 degC, exponential in between [est]).
    pub fn viscosity_ratio(t_c: f64) -> f64 {
        let k = (46.0f64 / 6.8).ln() / 60.0;
        (-k * (t_c - 40.0)).exp()
    }

    /// Pressure at which the bearing leakage turns turbulent at `t_c` degC, Pa: the
    /// slot-flow Reynolds number goes with p / viscosity^2.
    pub fn bearing_transition_pressure(&self, t_c: f64) -> f64 {
        self.bearing_transition_pressure_40c_pa * Self::viscosity_ratio(t_c).powi(2)
    }

    /// Valve noise factor of the oil cleanliness relative to `"15/13/10"`: noise power
    /// proportional to the count of particles >= 6 um (ISO 4406 second number; one code
    /// step doubles the count), so the amplitude grows by sqrt(2) per step [est].
    pub fn cleanliness_noise_factor(&self) -> Result<f64, RigParamError> {
        let code = self
            .cleanliness_code()
            .map_err(|r| RigParamError::refused(r, "rig parameters"))?;
        Ok(2f64.powf((code - 13.0) / 2.0))
    }

    /// The ISO 4406 code of particles >= 6 um of `oil_cleanliness`.
    fn cleanliness_code(&self) -> Result<f64, Refusal> {
        cleanliness_code6(&self.oil_cleanliness).ok_or_else(|| {
            refuse(
                "oil_cleanliness",
                format!("\"{}\"", self.oil_cleanliness),
                "must be an ISO 4406 code like \"15/13/10\" or a NAS 1638 class like \"NAS 4\" (00-12)",
            )
        })
    }

    /// Bearing noise factor at `t_c` degC: 1 while the leakage is laminar, rising
    /// smoothly (logistic over +/-5 % of the transition pressure) to 4 when turbulent [est].
    pub fn bearing_noise_factor(&self, t_c: f64) -> f64 {
        let pt = self.bearing_transition_pressure(t_c);
        let x = (self.supply_pressure_pa - pt) / (0.05 * pt);
        1.0 + 3.0 / (1.0 + (-x).exp())
    }

    /// Multiplier of `hydraulic_noise_flow_rms_m3_per_s` set by the hydraulic
    /// environment at oil temperature `t_c`: exactly 1 at the defaults (20.7 MPa,
    /// 40 degC, `"15/13/10"`).
    pub fn hydraulic_noise_factor(&self, t_c: f64) -> Result<f64, RigParamError> {
        let nominal = RigParams::default();
        Ok(
            self.cleanliness_noise_factor()? * self.bearing_noise_factor(t_c)
                / nominal.bearing_noise_factor(40.0),
        )
    }

    /// Oil-column stiffness per actuator K_h = 4 beta_e A^2 / V_t, N/m.
    pub fn hydraulic_stiffness(&self) -> f64 {
        4.0 * self.bulk_modulus_pa * self.piston_area_m2.powi(2) / self.trapped_volume_m3
    }

    /// Leakage decay rate 4 beta_e K_ce(T) / V_t at the oil temperature, 1/s (laminar
    /// leakage goes with 1/viscosity).
    pub fn leakage_rate(&self) -> f64 {
        4.0 * self.bulk_modulus_pa * self.leakage_m3_per_s_pa
            / Self::viscosity_ratio(self.oil_temperature_c)
            / self.trapped_volume_m3
    }

    /// Closed valve-loop bandwidth w_v = K_vl K_vc K_ps span per valve, rad/s.
    pub fn valve_bandwidth(&self) -> [f64; 2] {
        let k = self.voice_coil_gain_m_per_a * self.main_stage_gain_per_s;
        [
            self.valve_loop_gain_a_per_v[0] * k * self.valve_span_v_per_m[0],
            self.valve_loop_gain_a_per_v[1] * k * self.valve_span_v_per_m[1],
        ]
    }

    /// Static flow per volt K_q / span per valve, m^3/(s V).
    pub fn flow_per_volt(&self) -> [f64; 2] {
        [
            self.spool_flow_gain_m2_per_s / self.valve_span_v_per_m[0],
            self.spool_flow_gain_m2_per_s / self.valve_span_v_per_m[1],
        ]
    }

    /// Controller sample interval, s.
    pub fn controller_dt(&self) -> f64 {
        1.0 / self.controller_rate_hz
    }

    /// Plant integration step, s.
    pub fn plant_dt(&self) -> f64 {
        self.controller_dt() / self.plant_steps_per_sample as f64
    }

    /// True when a nonlinearity is on (orifice law, flow limit or spool saturation).
    pub fn is_nonlinear(&self) -> bool {
        self.orifice_nonlinearity || self.flow_limit_m3_per_s > 0.0 || self.spool_saturation
    }

    /// How a play integrates the plant: `"zoh"` (exact zero-order hold, the linear
    /// plant), `"zoh-flow-correction"` (the exact ZOH step of the linear part with the
    /// nonlinear flow correction as a held input, the default when a nonlinearity is
    /// on) or `"rk4"` (fixed-step RK4, `integrator = "rk4"`).
    pub fn integration_method(&self) -> &'static str {
        match (self.integrator, self.is_nonlinear()) {
            (Integrator::Rk4, _) => "rk4",
            (Integrator::Auto, false) => "zoh",
            (Integrator::Auto, true) => "zoh-flow-correction",
        }
    }

    /// Spool travel at which the spool stops when `spool_saturation` is on, m
    /// (`rated_flow_m3_per_s / spool_flow_gain_m2_per_s`; 1 mm by default, the spool
    /// position of the 10 V rated command at the nominal span).
    pub fn spool_stop_m(&self) -> f64 {
        self.rated_flow_m3_per_s / self.spool_flow_gain_m2_per_s
    }

    /// Applies a physics bundle: `Lab` switches on the orifice law, spool saturation at
    /// [`LAB_RATED_FLOW`], the noise and a [`LAB_PAYLOAD_KG`] payload (its pitch
    /// inertia from the payload mass); `Linear` switches all of them (and the flow
    /// limit) off and removes the payload. Every other field is left as it is.
    pub fn apply_physics(&mut self, physics: Physics) {
        match physics {
            Physics::Lab => {
                self.orifice_nonlinearity = true;
                self.spool_saturation = true;
                self.rated_flow_m3_per_s = LAB_RATED_FLOW;
                self.noise = true;
                self.payload_kg = LAB_PAYLOAD_KG;
            }
            Physics::Linear => {
                self.orifice_nonlinearity = false;
                self.spool_saturation = false;
                self.flow_limit_m3_per_s = 0.0;
                self.noise = false;
                self.payload_kg = 0.0;
            }
        }
        self.payload_pitch_inertia_kg_m2 = None;
        self.physics = physics;
    }

    /// Dither amplitude, V.
    pub fn dither_amplitude_v(&self) -> f64 {
        self.dither_fraction * self.rated_command_v
    }

    /// Refuses non-physical values, naming the key and the value.
    pub fn validate(&self) -> Result<(), RigParamError> {
        self.check()
            .map_err(|r| RigParamError::refused(r, "rig parameters"))
    }

    /// Every check of [`RigParams::validate`], in the order the keys are reported (the
    /// first refused key is the one named).
    fn check(&self) -> Result<(), Refusal> {
        self.check_table()?;
        self.check_oil_columns()?;
        self.check_actuators()?;
        self.check_corrections()?;
        self.check_environment()?;
        self.check_valves()?;
        self.check_noise()?;
        self.check_controller()?;
        self.check_limits()?;
        self.check_acquisition()
    }

    /// The table, the payload and where the CG sits.
    fn check_table(&self) -> Result<(), Refusal> {
        positive("table_mass_kg", self.table_mass_kg)?;
        positive("table_pitch_inertia_kg_m2", self.table_pitch_inertia_kg_m2)?;
        non_negative("payload_kg", self.payload_kg)?;
        if let Some(j) = self.payload_pitch_inertia_kg_m2 {
            non_negative("payload_pitch_inertia_kg_m2", j)?;
        }
        finite("payload_cg_height_m", self.payload_cg_height_m)?;
        positive("actuator_spacing_m", self.actuator_spacing_m)?;
        finite("pitch_centre_height_m", self.pitch_centre_height_m)?;
        finite("cg_offset_m", self.cg_offset_m)?;
        if self.cg_offset_m.abs() >= self.actuator_spacing_m / 2.0 {
            return Err(refuse(
                "cg_offset_m",
                self.cg_offset_m,
                "the CG must lie between the two actuators (|e| < d/2)",
            ));
        }
        Ok(())
    }

    /// The oil columns' supply, oil and chambers.
    fn check_oil_columns(&self) -> Result<(), Refusal> {
        positive("supply_pressure_pa", self.supply_pressure_pa)?;
        positive("bulk_modulus_pa", self.bulk_modulus_pa)?;
        positive("piston_area_m2", self.piston_area_m2)?;
        positive("trapped_volume_m3", self.trapped_volume_m3)?;
        non_negative("leakage_m3_per_s_pa", self.leakage_m3_per_s_pa)
    }

    /// Each actuator's damping, valve span and gain, and LVDT calibration error.
    fn check_actuators(&self) -> Result<(), Refusal> {
        for i in 0..2 {
            non_negative(
                &format!("parasitic_damping_n_s_per_m[{i}]"),
                self.parasitic_damping_n_s_per_m[i],
            )?;
            positive(
                &format!("valve_span_v_per_m[{i}]"),
                self.valve_span_v_per_m[i],
            )?;
            positive(
                &format!("valve_loop_gain_a_per_v[{i}]"),
                self.valve_loop_gain_a_per_v[i],
            )?;
            // A sensor's calibration error is a few per cent (paper 3.2: 2.5 %); half
            // its reading or more is a wrong unit or a broken sensor, not a calibration.
            let e = self.lvdt_eps[i];
            if !(e.is_finite() && e.abs() < MAX_LVDT_EPS) {
                return Err(refuse(
                    &format!("lvdt_eps[{i}]"),
                    e,
                    &format!("must lie strictly between -{MAX_LVDT_EPS} and {MAX_LVDT_EPS} (a fraction: 0.025 is 2.5 %)"),
                ));
            }
        }
        Ok(())
    }

    /// The CG-offset correction and the LVDTs' zero errors and settings.
    fn check_corrections(&self) -> Result<(), Refusal> {
        let e_eff = self.effective_cg_offset();
        if !(e_eff.is_finite() && e_eff.abs() < self.actuator_spacing_m / 2.0) {
            return Err(refuse(
                "cg_offset_correction_m",
                self.cg_offset_correction_m,
                "the corrected CG must lie between the two actuators (|e + correction| < d/2)",
            ));
        }
        for i in 0..2 {
            finite(&format!("lvdt_zero_m[{i}]"), self.lvdt_zero_m[i])?;
            finite(&format!("lvdt_offset_m[{i}]"), self.lvdt_offset_m[i])?;
            positive(&format!("lvdt_gain[{i}]"), self.lvdt_gain[i])?;
        }
        Ok(())
    }

    /// The external reference, the spool LVDTs and the hydraulic environment.
    fn check_environment(&self) -> Result<(), Refusal> {
        positive("reference_rate_hz", self.reference_rate_hz)?;
        non_negative("reference_noise_rms_m", self.reference_noise_rms_m)?;
        non_negative("spool_noise_rms_m", self.spool_noise_rms_m)?;
        if !(self.oil_temperature_c.is_finite()
            && (-20.0..=120.0).contains(&self.oil_temperature_c))
        {
            return Err(refuse(
                "oil_temperature_c",
                self.oil_temperature_c,
                "must lie between -20 and 120 degC",
            ));
        }
        non_negative("oil_temperature_band_c", self.oil_temperature_band_c)?;
        positive(
            "bearing_transition_pressure_40c_pa",
            self.bearing_transition_pressure_40c_pa,
        )?;
        self.cleanliness_code().map(|_| ())
    }

    /// The stroke, the valves and their dither.
    fn check_valves(&self) -> Result<(), Refusal> {
        positive("stroke_m", self.stroke_m)?;
        positive("spool_flow_gain_m2_per_s", self.spool_flow_gain_m2_per_s)?;
        positive("voice_coil_gain_m_per_a", self.voice_coil_gain_m_per_a)?;
        positive("main_stage_gain_per_s", self.main_stage_gain_per_s)?;
        positive("pilot_freq_hz", self.pilot_freq_hz)?;
        positive("pilot_damping", self.pilot_damping)?;
        self.check_spool_loops()?;
        positive("rated_command_v", self.rated_command_v)?;
        positive("dither_freq_hz", self.dither_freq_hz)?;
        if !(self.dither_fraction.is_finite()
            && (0.0..=MAX_DITHER_FRACTION).contains(&self.dither_fraction))
        {
            return Err(refuse(
                "dither_fraction",
                self.dither_fraction,
                &format!("must lie between 0 and {MAX_DITHER_FRACTION} (a fraction of rated_command_v; the default 0.02)"),
            ));
        }
        Ok(())
    }

    /// Each valve's spool loop: with the pilot, `s^3 + 2 zp wp s^2 + wp^2 s + wp^2 w_v`
    /// is stable (Routh) only for `w_v < 2 zp wp`.
    fn check_spool_loops(&self) -> Result<(), Refusal> {
        let wp = 2.0 * PI * self.pilot_freq_hz;
        let limit = 2.0 * self.pilot_damping * wp;
        for (i, w) in self.valve_bandwidth().iter().enumerate() {
            if w.is_nan() || *w >= limit {
                return Err(refuse(
                    &format!("valve_loop_gain_a_per_v[{i}]"),
                    self.valve_loop_gain_a_per_v[i],
                    &format!(
                        "makes valve {}'s spool loop unstable: K_vl K_vc K_ps span = {:.0} rad/s \
                         reaches the pilot's limit 2 zeta_p w_p = {:.0} rad/s",
                        i + 1,
                        w,
                        limit
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The sensor and flow noise levels.
    fn check_noise(&self) -> Result<(), Refusal> {
        non_negative("lvdt_noise_rms_m", self.lvdt_noise_rms_m)?;
        non_negative(
            "hydraulic_noise_flow_rms_m3_per_s",
            self.hydraulic_noise_flow_rms_m3_per_s,
        )
    }

    /// The controller's rate, what must lie below its Nyquist frequency, and its gains.
    fn check_controller(&self) -> Result<(), Refusal> {
        if !(self.controller_rate_hz.is_finite()
            && CONTROLLER_RATE_HZ.contains(&self.controller_rate_hz))
        {
            // Far around any digital servo controller (the default 10 kHz); 1e9 made the
            // simulation allocate tens of GB and abort.
            return Err(refuse(
                "controller_rate_hz",
                self.controller_rate_hz,
                &format!(
                    "must lie between {} and {} Hz",
                    CONTROLLER_RATE_HZ.start(),
                    CONTROLLER_RATE_HZ.end()
                ),
            ));
        }
        let nyq = self.controller_rate_hz / 2.0;
        let [lo, hi] = self.hydraulic_noise_band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi && hi < nyq) {
            return Err(refuse(
                "hydraulic_noise_band_hz",
                format!("[{lo}, {hi}]"),
                &format!("must satisfy 0 < low < high < controller_rate_hz/2 = {nyq}"),
            ));
        }
        if self.dither_freq_hz >= nyq {
            return Err(refuse(
                "dither_freq_hz",
                self.dither_freq_hz,
                &format!("must be below controller_rate_hz/2 = {nyq}"),
            ));
        }
        if self.plant_steps_per_sample == 0 || self.plant_steps_per_sample > 100 {
            return Err(refuse(
                "plant_steps_per_sample",
                self.plant_steps_per_sample,
                "must be between 1 and 100",
            ));
        }
        self.pid_z.check("pid_z")?;
        self.pid_pitch.check("pid_pitch")?;
        finite("velocity_ff_v_per_m_s", self.velocity_ff_v_per_m_s)?;
        finite("delta_p_feedback_v_per_pa", self.delta_p_feedback_v_per_pa)
    }

    /// The flow limit, the rated flow and the RK4 steps.
    fn check_limits(&self) -> Result<(), Refusal> {
        non_negative("flow_limit_m3_per_s", self.flow_limit_m3_per_s)?;
        positive("rated_flow_m3_per_s", self.rated_flow_m3_per_s)?;
        if self.rk4_substeps == 0 || self.rk4_substeps > 10_000 {
            return Err(refuse(
                "rk4_substeps",
                self.rk4_substeps,
                "must be between 1 and 10000",
            ));
        }
        Ok(())
    }

    /// The anti-alias filter.
    fn check_acquisition(&self) -> Result<(), Refusal> {
        let nyq = self.controller_rate_hz / 2.0;
        if !(self.anti_alias_hz.is_finite() && self.anti_alias_hz > 0.0 && self.anti_alias_hz < nyq)
        {
            return Err(refuse(
                "anti_alias_hz",
                self.anti_alias_hz,
                &format!("must lie strictly between 0 and controller_rate_hz/2 = {nyq}"),
            ));
        }
        if self.anti_alias_order == 0 || self.anti_alias_order > 12 {
            return Err(refuse(
                "anti_alias_order",
                self.anti_alias_order,
                "must be between 1 and 12",
            ));
        }
        Ok(())
    }

    /// Reads a rig file. The file may start from a preset (`preset = "F"`) and override
    /// any field; fields it does not name keep the preset's (or the default) value.
    /// Errors name `source_name` (the file) and the offending key.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<RigParams, RigParamError> {
        RigParams::from_toml_str_with(text, source_name, None)
    }

    /// [`RigParams::from_toml_str`] with the physics bundle given from outside (a
    /// command line's `--physics`): `physics`, when given, replaces the file's
    /// `physics` key and takes its place in the order of precedence (preset, bundle,
    /// the file's other keys), so a key the file writes still wins over the bundle.
    pub fn from_toml_str_with(
        text: &str,
        source_name: &str,
        physics: Option<Physics>,
    ) -> Result<RigParams, RigParamError> {
        let toml_err = |message: String| RigParamError::Toml {
            source_name: source_name.to_string(),
            message,
        };
        let schema_err = |e: toml::de::Error| toml_err(twr_core::suggest::schema_message(&e));
        let in_file = |e: RigParamError| e.with_source(&format!("rig file '{source_name}'"));
        let mut table: toml::Table = text.parse().map_err(schema_err)?;
        let mut base = match string_key(table.remove("preset"), "preset", &PRESETS, toml_err)? {
            None => RigParams::default(),
            Some(name) => RigParams::preset(&name).map_err(|e| e.with_source(source_name))?,
        };
        // preset, then the physics bundle, then the keys the file writes
        let from_file = table.remove("physics");
        let bundle = physics.map_or(from_file, |ph| Some(toml::Value::String(ph.to_string())));
        if let Some(name) = string_key(bundle, "physics", &PHYSICS_NAMES, toml_err)? {
            base.apply_physics(name.parse().map_err(in_file)?);
        }
        // Schema check of the user's keys alone (unknown keys, wrong types).
        RigParams::deserialize(toml::Value::Table(table.clone())).map_err(schema_err)?;
        let merged = overlay(&base, table).ok_or_else(|| toml_err(DO_NOT_SERIALISE.into()))?;
        let params = RigParams::deserialize(toml::Value::Table(merged)).map_err(schema_err)?;
        params.validate().map_err(in_file)?;
        Ok(params)
    }

    /// The parameters as a TOML document (every field), loadable by
    /// [`RigParams::from_toml_str`].
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
#[allow(clippy::field_reassign_with_default)]
mod tests {
    use super::*;

    #[test]
    fn nominal_values_give_model_md_derived_quantities() {
        let p = RigParams::default();
        assert!((p.hydraulic_stiffness() - 1.2e8).abs() < 1.0);
        for w in p.valve_bandwidth() {
            assert!((w - 2.0 * PI * 600.0).abs() < 1e-9);
        }
        for q in p.flow_per_volt() {
            assert!((q - 1.5e-4).abs() < 1e-18);
        }
        assert!((p.plant_dt() - 50e-6).abs() < 1e-18);
        p.validate().unwrap();
    }

    #[test]
    fn presets_split_the_mismatch_over_the_pair() {
        let c = RigParams::preset("C").unwrap();
        assert_eq!(c.valve_span_v_per_m, [1.025e4, 0.975e4]);
        let d = RigParams::preset("D").unwrap();
        assert_eq!(d.valve_loop_gain_a_per_v, [1.025, 0.975]);
        let e = RigParams::preset("E").unwrap();
        assert_eq!(e.lvdt_eps, [0.025, -0.025]);
        assert_eq!(e.twr_observes, Observes::True);
        let ep = RigParams::preset("E-prime").unwrap();
        assert_eq!(ep.lvdt_eps, [0.025, -0.025]);
        assert_eq!(ep.twr_observes, Observes::Sensed);
        let f = RigParams::preset("F").unwrap();
        assert!((f.cg_offset_m - 0.01375).abs() < 1e-15);
        for n in PRESETS {
            let p = RigParams::preset(n).unwrap();
            assert!(!p.noise && p.payload_kg == 0.0 && !p.is_nonlinear());
            p.validate().unwrap();
        }
        let err = RigParams::preset("G").unwrap_err().to_string();
        assert!(
            err.contains("'G'") && err.contains("B, C, D, E, E-prime, F"),
            "{err}"
        );
    }

    #[test]
    fn payload_adds_mass_and_inertia() {
        let mut p = RigParams::default();
        p.payload_kg = 450.0;
        assert_eq!(p.total_mass(), 650.0);
        assert!((p.total_pitch_inertia() - 105.0).abs() < 1e-12);
        p.payload_pitch_inertia_kg_m2 = Some(10.0);
        assert_eq!(p.total_pitch_inertia(), 46.0);
    }

    #[test]
    fn toml_starts_from_a_preset_and_overrides() {
        let text = "preset = \"F\"\npayload_kg = 450.0\nnoise = true\n[pid_z]\nkp = 1500.0\n";
        let p = RigParams::from_toml_str(text, "rig.toml").unwrap();
        assert_eq!(p.name, "F");
        assert!((p.cg_offset_m - 0.01375).abs() < 1e-15);
        assert_eq!(p.payload_kg, 450.0);
        assert!(p.noise);
        assert_eq!(p.pid_z.kp, 1500.0);
        assert_eq!(p.pid_z.ki, 3000.0); // untouched field keeps its default
        assert_eq!(p.pid_pitch.kp, 1000.0);
        // round trip
        let back = RigParams::from_toml_str(&p.to_toml_string(), "round.toml").unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn toml_errors_name_the_file_and_key() {
        let e = RigParams::from_toml_str("table_mass = 3.0\n", "my_rig.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("my_rig.toml") && e.contains("table_mass"), "{e}");
        let e = RigParams::from_toml_str("table_mass_kg = -200.0\n", "neg.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("neg.toml") && e.contains("table_mass_kg") && e.contains("-200"),
            "{e}"
        );
        let e = RigParams::from_toml_str("preset = \"Q\"\n", "p.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("p.toml") && e.contains("'Q'"), "{e}");
        let e = RigParams::from_toml_str("[pid_z]\nkq = 1.0\n", "k.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("k.toml") && e.contains("kq"), "{e}");
        let e = RigParams::from_toml_str("valve_span_v_per_m = [1.0e4, 0.0]\n", "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("valve_span_v_per_m[1]") && e.contains("= 0"),
            "{e}"
        );
        let e = RigParams::from_toml_str("payload_kg = \"heavy\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("payload_kg"), "{e}");
    }

    /// Values past what any rig can have are refused by key (a controller rate of 1 GHz
    /// used to abort the simulation on a 40 GB allocation); the edges of the ranges pass.
    #[test]
    fn values_no_rig_has_are_refused() {
        let refused = |text: &str, key: &str| {
            let e = RigParams::from_toml_str(text, "r.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{text}: {e}");
        };
        refused(
            "controller_rate_hz = 1e9
",
            "controller_rate_hz",
        );
        refused(
            "controller_rate_hz = 50.0
",
            "controller_rate_hz",
        );
        refused(
            "lvdt_eps = [5.0, 0.0]
",
            "lvdt_eps[0]",
        );
        refused(
            "lvdt_eps = [0.0, -0.5]
",
            "lvdt_eps[1]",
        );
        refused(
            "dither_fraction = 2.0
",
            "dither_fraction",
        );
        refused(
            "dither_fraction = -0.01
",
            "dither_fraction",
        );
        for ok in [
            "lvdt_eps = [0.49, -0.49]
",
            "dither_fraction = 0.5
",
            "controller_rate_hz = 1e6
",
        ] {
            RigParams::from_toml_str(ok, "r.toml").unwrap_or_else(|e| panic!("{ok}: {e}"));
        }
    }
}
