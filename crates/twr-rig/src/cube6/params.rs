//! Parameters of the virtual 6-DOF CUBE (`MODEL.md`, "6-DOF extension"): geometry,
//! table and payload (rigid or the quarter car), per-actuator hydraulics, valves and
//! LVDTs with the 2-DOF model's meanings and defaults, the modal PID per DOF, presets
//! for the paper's conditions applied per pair, validation and TOML loading
//! (`kind = "cube6"`, schema in `CUBE6.md`). SI units; the unit is in each key's name.

use crate::shared::check::{each, finite, finite3, non_negative, positive, refuse, Refusal};
use crate::shared::controller::PidGains;
use crate::shared::rigfile::{overlay, string_key, DO_NOT_SERIALISE};
use crate::table::params::{RigParamError, RigParams, PAYLOAD_450_PITCH_INERTIA};
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use twr_core::kinematics::{CubeGeometry, CUBE6_ACTUATORS};

pub use crate::table::params::Observes;

/// Preset names of the 6-DOF table: the perfect empty table, the paper's conditions
/// applied to every pair, the quarter car and the 450 kg rigid payload (both on the
/// perfect table).
pub const PRESETS: [&str; 8] = [
    "cube6",
    "cube6-C",
    "cube6-D",
    "cube6-E",
    "cube6-E-prime",
    "cube6-F",
    "cube6-qc",
    "cube6-450",
];

/// Why 6-DOF rig parameters were refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Cube6Error {
    /// A parameter has a non-physical value.
    #[error("{source_name}: rig parameter `{key}` = {value}: {reason}")]
    Invalid {
        /// The file or "cube6 parameters".
        source_name: String,
        /// The key, with its index for per-actuator arrays (order x1 x2 y1 y2 z1 z2).
        key: String,
        /// The value as given.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// The file does not match the schema (unknown key, wrong type) or names an
    /// unknown preset.
    #[error("rig file '{source_name}': {message}")]
    Toml {
        /// The file.
        source_name: String,
        /// What serde or the loader said.
        message: String,
    },
}

impl Cube6Error {
    /// The error of a value refused by a check, from `source` (a file, or "cube6
    /// parameters").
    pub(crate) fn refused(r: Refusal, source: &str) -> Cube6Error {
        Cube6Error::Invalid {
            source_name: source.into(),
            key: r.key,
            value: r.value,
            reason: r.reason,
        }
    }
}

/// A rigid payload bolted to the table top.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigidPayload {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Its CG from the table-top centre O, m (z up: a payload on the top has z > 0).
    pub cg_m: [f64; 3],
    /// Principal inertias about its own CG along x, y, z, kg m^2.
    pub inertia_kg_m2: [f64; 3],
}

impl Default for RigidPayload {
    /// The paper's 450 kg SDOF payload (table 1) [est]: CG 0.15 m above the top (a
    /// 0.3 m tall block), 69 kg m^2 about each axis (the 2-DOF model's 105 kg m^2
    /// pitch inertia at 450 kg less the table's 36).
    fn default() -> Self {
        Self {
            mass_kg: 450.0,
            cg_m: [0.0, 0.0, 0.15],
            inertia_kg_m2: [PAYLOAD_450_PITCH_INERTIA; 3],
        }
    }
}

/// The quarter-car specimen of the paper's table 1 (MODEL.md): the tyre stands on the
/// table top at `contact_m`, the body is guided vertically by a frame fixed to the
/// floor; the spindle follows the table in x and y through a bush. Gravity is not
/// modelled (motions about the static equilibrium), so the bump-stop clearance is
/// counted from the static ride height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuarterCar {
    /// Tyre contact point on the table, from O, m.
    pub contact_m: [f64; 3],
    /// Unsprung mass (wheel, hub, spindle), kg.
    pub unsprung_mass_kg: f64,
    /// Quarter-body mass, kg.
    pub body_mass_kg: f64,
    /// Tyre vertical stiffness, N/m.
    pub tyre_stiffness_n_per_m: f64,
    /// Tyre vertical damping, N s/m.
    pub tyre_damping_n_s_per_m: f64,
    /// Suspension spring, N/m.
    pub suspension_stiffness_n_per_m: f64,
    /// Damper coefficient in rebound (extension), N s/m.
    pub damper_rebound_n_s_per_m: f64,
    /// Damper coefficient in compression, N s/m.
    pub damper_compression_n_s_per_m: f64,
    /// Suspension compression from the ride height at which the bump stop engages, m.
    pub bump_stop_clearance_m: f64,
    /// Bump-stop stiffness beyond the clearance, N/m.
    pub bump_stop_stiffness_n_per_m: f64,
    /// Longitudinal and lateral bush stiffness between the table and the spindle, N/m.
    pub bush_stiffness_n_per_m: f64,
    /// Longitudinal and lateral bush damping, N s/m.
    pub bush_damping_n_s_per_m: f64,
}

impl Default for QuarterCar {
    /// MODEL.md's values [est]: wheel hop near 12 Hz, body near 1.3 Hz.
    fn default() -> Self {
        Self {
            contact_m: [0.0, 0.0, 0.0],
            unsprung_mass_kg: 45.0,
            body_mass_kg: 350.0,
            tyre_stiffness_n_per_m: 250e3,
            tyre_damping_n_s_per_m: 100.0,
            suspension_stiffness_n_per_m: 25e3,
            damper_rebound_n_s_per_m: 1500.0,
            damper_compression_n_s_per_m: 500.0,
            bump_stop_clearance_m: 0.03,
            bump_stop_stiffness_n_per_m: 500e3,
            bush_stiffness_n_per_m: 500e3,
            bush_damping_n_s_per_m: 1000.0,
        }
    }
}

impl QuarterCar {
    /// Refuses non-physical values (keys `payload.*`).
    fn check(&self) -> Result<(), Refusal> {
        finite3("payload.contact_m", &self.contact_m)?;
        positive("payload.unsprung_mass_kg", self.unsprung_mass_kg)?;
        positive("payload.body_mass_kg", self.body_mass_kg)?;
        positive(
            "payload.tyre_stiffness_n_per_m",
            self.tyre_stiffness_n_per_m,
        )?;
        non_negative(
            "payload.tyre_damping_n_s_per_m",
            self.tyre_damping_n_s_per_m,
        )?;
        positive(
            "payload.suspension_stiffness_n_per_m",
            self.suspension_stiffness_n_per_m,
        )?;
        non_negative(
            "payload.damper_rebound_n_s_per_m",
            self.damper_rebound_n_s_per_m,
        )?;
        non_negative(
            "payload.damper_compression_n_s_per_m",
            self.damper_compression_n_s_per_m,
        )?;
        non_negative("payload.bump_stop_clearance_m", self.bump_stop_clearance_m)?;
        non_negative(
            "payload.bump_stop_stiffness_n_per_m",
            self.bump_stop_stiffness_n_per_m,
        )?;
        positive(
            "payload.bush_stiffness_n_per_m",
            self.bush_stiffness_n_per_m,
        )?;
        non_negative(
            "payload.bush_damping_n_s_per_m",
            self.bush_damping_n_s_per_m,
        )
    }

    /// The linear part of the damper: the mean of rebound and compression, N s/m (the
    /// rest is applied as a correction force each controller sample).
    pub fn linear_damping(&self) -> f64 {
        0.5 * (self.damper_rebound_n_s_per_m + self.damper_compression_n_s_per_m)
    }

    /// The nonlinear part of the suspension force (pushing wheel and body apart), N,
    /// at compression `s` (m, wheel up relative to the body) and compression velocity
    /// `v` (m/s): the damper's asymmetry and the bump stop.
    pub fn nonlinear_force(&self, s: f64, v: f64) -> f64 {
        let c = if v > 0.0 {
            self.damper_compression_n_s_per_m
        } else {
            self.damper_rebound_n_s_per_m
        };
        let bump = if s > self.bump_stop_clearance_m {
            self.bump_stop_stiffness_n_per_m * (s - self.bump_stop_clearance_m)
        } else {
            0.0
        };
        (c - self.linear_damping()) * v + bump
    }

    /// The quarter car on a road (no table, no bushes): the spindle's and the body's
    /// vertical accelerations (m/s^2), sampled at `fs` Hz, for the road height `road`
    /// (m, at the tyre, sampled at `fs`, linear between samples), from rest. The same
    /// vertical model as on the table (tyre spring and damper, suspension spring,
    /// asymmetric damper and bump stop; the body guided vertically), integrated by
    /// fourth-order Runge-Kutta with `substeps` steps per sample. This is how a road
    /// measurement at the spindle is made from an ISO 8608 profile (MODEL.md, "Targets").
    pub fn road_response(&self, road: &[f64], fs: f64, substeps: usize) -> [Vec<f64>; 2] {
        let n = road.len();
        let substeps = substeps.max(1);
        let h = 1.0 / (fs * substeps as f64);
        let (mu, mb) = (self.unsprung_mass_kg, self.body_mass_kg);
        let (kt, ct) = (self.tyre_stiffness_n_per_m, self.tyre_damping_n_s_per_m);
        let (ks, cs) = (self.suspension_stiffness_n_per_m, self.linear_damping());
        // State [z_u, v_u, z_b, v_b]; road height r and velocity rv at the instant.
        let accel = |x: &[f64; 4], r: f64, rv: f64| -> [f64; 2] {
            let (s, sv) = (x[0] - x[2], x[1] - x[3]);
            let susp = ks * s + cs * sv + self.nonlinear_force(s, sv);
            let tyre = kt * (r - x[0]) + ct * (rv - x[1]);
            [(tyre - susp) / mu, susp / mb]
        };
        let deriv = |x: &[f64; 4], r: f64, rv: f64| -> [f64; 4] {
            let a = accel(x, r, rv);
            [x[1], a[0], x[3], a[1]]
        };
        let mut x = [0.0; 4];
        let mut out = [Vec::with_capacity(n), Vec::with_capacity(n)];
        for i in 0..n {
            let r0 = road[i];
            let r1 = road.get(i + 1).copied().unwrap_or(r0);
            let rv = (r1 - r0) * fs;
            let a = accel(&x, r0, rv);
            out[0].push(a[0]);
            out[1].push(a[1]);
            for j in 0..substeps {
                let t0 = j as f64 / substeps as f64;
                let r_at = |t: f64| r0 + (r1 - r0) * t;
                let dt = 1.0 / substeps as f64;
                let k1 = deriv(&x, r_at(t0), rv);
                let step = |x: &[f64; 4], k: &[f64; 4], c: f64| -> [f64; 4] {
                    std::array::from_fn(|m| x[m] + c * h * k[m])
                };
                let k2 = deriv(&step(&x, &k1, 0.5), r_at(t0 + 0.5 * dt), rv);
                let k3 = deriv(&step(&x, &k2, 0.5), r_at(t0 + 0.5 * dt), rv);
                let k4 = deriv(&step(&x, &k3, 1.0), r_at(t0 + dt), rv);
                for m in 0..4 {
                    x[m] += h / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]);
                }
            }
        }
        out
    }
}

/// What the table carries.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Payload {
    /// Nothing: the empty table.
    #[default]
    None,
    /// A rigid mass with CG and inertia, moving with the table.
    Rigid(RigidPayload),
    /// The quarter-car specimen (its own degrees of freedom).
    QuarterCar(QuarterCar),
}

/// Every parameter of the virtual 6-DOF table. Defaults: MODEL.md's nominal values,
/// the perfect empty table. Per-actuator arrays are in the order `x1 x2 y1 y2 z1 z2`
/// ([`CUBE6_ACTUATORS`]); the keys shared with the 2-DOF table ([`RigParams`]) have
/// its meanings and defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Cube6Params {
    /// Descriptive name (the preset's, or "cube6-custom").
    pub name: String,
    /// Which actuator positions a TWR run should control (E: true, E': sensed).
    pub twr_observes: Observes,

    // --- geometry (twr_core::kinematics::CubeGeometry) ---
    /// Centre distance d of the two actuators of each pair, m.
    pub actuator_spacing_m: f64,
    /// Depth h of the X actuator line below the table top, m.
    pub pitch_centre_height_m: f64,
    /// Depth of the Z actuators' points of action below the top, m.
    pub z_actuator_depth_m: f64,
    /// Offset of the Y actuators' points of action along -y, m.
    pub y_actuator_offset_m: f64,

    // --- table and payload ---
    /// Moving mass of the empty table, kg.
    pub table_mass_kg: f64,
    /// Principal inertias of the empty table about its own CG, x y z, kg m^2.
    pub table_inertia_kg_m2: [f64; 3],
    /// CG of the empty table from O, m.
    pub table_cg_m: [f64; 3],
    /// Offset of the moving mass's CG (table and rigid payload) from where it should
    /// be, m: condition F in 3-D (inertia about the CG kept).
    pub cg_offset_m: [f64; 3],
    /// Correction of that offset (a trim, paper 3.5), m: the CG moves by
    /// `cg_offset_m + cg_offset_correction_m`.
    pub cg_offset_correction_m: [f64; 3],
    /// The payload.
    pub payload: Payload,

    // --- hydraulics (per actuator, Merritt) ---
    /// Supply pressure P_s, Pa.
    pub supply_pressure_pa: f64,
    /// Effective bulk modulus beta_e, Pa.
    pub bulk_modulus_pa: f64,
    /// Piston area A per actuator, m^2.
    pub piston_area_m2: f64,
    /// Trapped volume V_t per actuator, m^3.
    pub trapped_volume_m3: f64,
    /// Leakage coefficient K_ce at 40 degC, m^3/(s Pa).
    pub leakage_m3_per_s_pa: f64,
    /// Parasitic viscous damping c_a of each actuator on its own velocity, N s/m.
    pub parasitic_damping_n_s_per_m: [f64; 6],
    /// Hydrostatic-bearing cross-coupling c_b per actuator: viscous, on the table's
    /// velocity at the actuator's point of action across its line, N s/m.
    pub bearing_damping_n_s_per_m: f64,
    /// Stroke (half the travel), m.
    pub stroke_m: f64,
    /// Refuse drives beyond the stroke and stop a play whose true position leaves it.
    pub stroke_limit: bool,

    // --- valves (two-stage voice coil with spool loop), per actuator ---
    /// Flow gain K_q of the main-stage spool, m^3/s per m of spool travel.
    pub spool_flow_gain_m2_per_s: f64,
    /// Span (spool-position feedback gain), V/m, per valve.
    pub valve_span_v_per_m: [f64; 6],
    /// Valve-loop gain K_vl, A/V, per valve.
    pub valve_loop_gain_a_per_v: [f64; 6],
    /// Voice-coil pilot static gain K_vc, m/A.
    pub voice_coil_gain_m_per_a: f64,
    /// Main-stage gain K_ps, 1/s.
    pub main_stage_gain_per_s: f64,
    /// Pilot natural frequency, Hz.
    pub pilot_freq_hz: f64,
    /// Pilot damping ratio.
    pub pilot_damping: f64,
    /// Rated valve command, V.
    pub rated_command_v: f64,
    /// Dither frequency, Hz (the same dither on every valve).
    pub dither_freq_hz: f64,
    /// Dither amplitude, fraction of the rated command.
    pub dither_fraction: f64,

    // --- sensors ---
    /// LVDT calibration error eps per actuator (raw = (1 + eps) a + zero + noise).
    pub lvdt_eps: [f64; 6],
    /// LVDT zero error per actuator, m.
    pub lvdt_zero_m: [f64; 6],
    /// Controller setting: LVDT gain per actuator.
    pub lvdt_gain: [f64; 6],
    /// Controller setting: LVDT offset per actuator, m.
    pub lvdt_offset_m: [f64; 6],
    /// The two corner accelerometers' positions from O, m (a third sits at O). Two
    /// adjacent corners: with O they are not on one line, so the three tri-axial
    /// accelerometers observe all three angular accelerations (two opposite corners
    /// and O are collinear and leave the rotation about their diagonal unseen).
    pub accelerometer_corners_m: [[f64; 3]; 2],

    // --- hydraulic environment (as the 2-DOF table; no run-to-run variation) ---
    /// Oil temperature, degC (viscosity, hence leakage and bearing transition).
    pub oil_temperature_c: f64,
    /// Oil cleanliness, ISO 4406 (`"15/13/10"`) or NAS 1638 (`"NAS 4"`).
    pub oil_cleanliness: String,
    /// Pressure at which the bearing leakage turns turbulent at 40 degC, Pa.
    pub bearing_transition_pressure_40c_pa: f64,

    // --- noise ---
    /// Master switch for sensor and hydraulic noise (off in the presets).
    pub noise: bool,
    /// LVDT noise, m rms, white at the controller rate.
    pub lvdt_noise_rms_m: f64,
    /// Band-limited random flow at each valve, m^3/s rms.
    pub hydraulic_noise_flow_rms_m3_per_s: f64,
    /// Band of the flow noise, [low, high] Hz.
    pub hydraulic_noise_band_hz: [f64; 2],
    /// Accelerometer noise, m/s^2 rms, white at the response's rate.
    pub accelerometer_noise_rms_m_per_s2: f64,

    // --- controller ---
    /// Controller sample rate, Hz.
    pub controller_rate_hz: f64,
    /// Plant steps per controller sample (the dither is held per plant step).
    pub plant_steps_per_sample: usize,
    /// PID of the X DOF (pair coordinates: V per m of modal error).
    pub pid_x: PidGains,
    /// PID of the Y DOF.
    pub pid_y: PidGains,
    /// PID of the Z DOF.
    pub pid_z: PidGains,
    /// PID of roll, in metres at the Y pair (`(y1 - y2)/2`).
    pub pid_roll: PidGains,
    /// PID of pitch, in metres at the Z pair (`(z1 - z2)/2`).
    pub pid_pitch: PidGains,
    /// PID of yaw, in metres at the X pair (`(x1 - x2)/2`).
    pub pid_yaw: PidGains,
    /// Velocity feed-forward on each modal reference, V/(m/s).
    pub velocity_ff_v_per_m_s: f64,
    /// Delta-P feedback, V/Pa, subtracted from each valve command.
    pub delta_p_feedback_v_per_pa: f64,

    // --- acquisition ---
    /// Anti-alias low-pass cut-off, Hz (lowered to 0.4 x the drive rate for slow drives).
    pub anti_alias_hz: f64,
    /// Anti-alias Butterworth order.
    pub anti_alias_order: usize,
}

impl Default for Cube6Params {
    fn default() -> Self {
        // one home for the shared defaults: the 2-DOF table's
        let t = RigParams::default();
        let g = CubeGeometry::default();
        Self {
            name: "cube6".into(),
            twr_observes: Observes::Sensed,
            actuator_spacing_m: g.d,
            pitch_centre_height_m: g.h,
            z_actuator_depth_m: g.z_depth,
            y_actuator_offset_m: g.y_offset,
            table_mass_kg: t.table_mass_kg,
            table_inertia_kg_m2: [t.table_pitch_inertia_kg_m2; 3],
            table_cg_m: [0.0, 0.0, -0.4],
            cg_offset_m: [0.0; 3],
            cg_offset_correction_m: [0.0; 3],
            payload: Payload::None,
            supply_pressure_pa: t.supply_pressure_pa,
            bulk_modulus_pa: t.bulk_modulus_pa,
            piston_area_m2: t.piston_area_m2,
            trapped_volume_m3: t.trapped_volume_m3,
            leakage_m3_per_s_pa: t.leakage_m3_per_s_pa,
            parasitic_damping_n_s_per_m: [t.parasitic_damping_n_s_per_m[0]; 6],
            bearing_damping_n_s_per_m: 2000.0,
            stroke_m: t.stroke_m,
            stroke_limit: t.stroke_limit,
            spool_flow_gain_m2_per_s: t.spool_flow_gain_m2_per_s,
            valve_span_v_per_m: [t.valve_span_v_per_m[0]; 6],
            valve_loop_gain_a_per_v: [t.valve_loop_gain_a_per_v[0]; 6],
            voice_coil_gain_m_per_a: t.voice_coil_gain_m_per_a,
            main_stage_gain_per_s: t.main_stage_gain_per_s,
            pilot_freq_hz: t.pilot_freq_hz,
            pilot_damping: t.pilot_damping,
            rated_command_v: t.rated_command_v,
            dither_freq_hz: t.dither_freq_hz,
            dither_fraction: t.dither_fraction,
            lvdt_eps: [t.lvdt_eps[0]; 6],
            lvdt_zero_m: [t.lvdt_zero_m[0]; 6],
            lvdt_gain: [t.lvdt_gain[0]; 6],
            lvdt_offset_m: [t.lvdt_offset_m[0]; 6],
            accelerometer_corners_m: [[0.4, 0.4, 0.0], [-0.4, 0.4, 0.0]],
            oil_temperature_c: t.oil_temperature_c,
            oil_cleanliness: t.oil_cleanliness.clone(),
            bearing_transition_pressure_40c_pa: t.bearing_transition_pressure_40c_pa,
            noise: false,
            lvdt_noise_rms_m: t.lvdt_noise_rms_m,
            hydraulic_noise_flow_rms_m3_per_s: t.hydraulic_noise_flow_rms_m3_per_s,
            hydraulic_noise_band_hz: t.hydraulic_noise_band_hz,
            accelerometer_noise_rms_m_per_s2: 0.01,
            controller_rate_hz: t.controller_rate_hz,
            plant_steps_per_sample: t.plant_steps_per_sample,
            pid_x: t.pid_z,
            pid_y: t.pid_z,
            pid_z: t.pid_z,
            pid_roll: t.pid_pitch,
            pid_pitch: t.pid_pitch,
            pid_yaw: t.pid_pitch,
            velocity_ff_v_per_m_s: t.velocity_ff_v_per_m_s,
            delta_p_feedback_v_per_pa: t.delta_p_feedback_v_per_pa,
            anti_alias_hz: t.anti_alias_hz,
            anti_alias_order: t.anti_alias_order,
        }
    }
}

/// Applies a 5 % pair mismatch (+/-2.5 %) to every pair of a per-actuator array.
fn split_pairs(v: &mut [f64; 6]) {
    const M: f64 = 0.025;
    for p in 0..3 {
        v[2 * p] *= 1.0 + M;
        v[2 * p + 1] *= 1.0 - M;
    }
}

/// The mass properties of the rigid moving body (table and rigid payload) about O.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Total rigid moving mass, kg.
    pub mass_kg: f64,
    /// Its CG from O (offsets included), m.
    pub cg_m: [f64; 3],
    /// Inertia about its own CG, kg m^2.
    pub inertia_cg: Matrix3<f64>,
    /// The 6 x 6 mass matrix about O, `[[m I, -m [c]x], [m [c]x, J_O]]`.
    pub mass_matrix: Matrix6<f64>,
}

fn skew(c: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -c[2], c[1], c[2], 0.0, -c[0], -c[1], c[0], 0.0)
}

impl Cube6Params {
    /// The presets ([`PRESETS`]): `cube6` the perfect empty table; `cube6-C` span
    /// mismatch 5 % on every pair; `cube6-D` valve-loop gain mismatch 5 % on every
    /// pair; `cube6-E` LVDT calibration error 5 % on every pair with TWR on the true
    /// positions, `cube6-E-prime` the same on the sensed ones; `cube6-F` the CG offset
    /// by e = 0.05 d/2 along x, y and z (the force centre of each pair displaced along
    /// the pair's separation: x for Z1/Z2, y for X1/X2, z for Y1/Y2); `cube6-qc` the
    /// quarter car on the perfect table; `cube6-450` the 450 kg rigid payload on it.
    pub fn preset(name: &str) -> Result<Cube6Params, Cube6Error> {
        let mut p = Cube6Params::default();
        match name {
            "cube6" => {}
            "cube6-C" => split_pairs(&mut p.valve_span_v_per_m),
            "cube6-D" => split_pairs(&mut p.valve_loop_gain_a_per_v),
            "cube6-E" | "cube6-E-prime" => {
                p.lvdt_eps = [0.025, -0.025, 0.025, -0.025, 0.025, -0.025];
                p.twr_observes = if name == "cube6-E" {
                    Observes::True
                } else {
                    Observes::Sensed
                };
            }
            "cube6-F" => p.cg_offset_m = [0.05 * p.actuator_spacing_m / 2.0; 3],
            "cube6-qc" => p.payload = Payload::QuarterCar(QuarterCar::default()),
            "cube6-450" => p.payload = Payload::Rigid(RigidPayload::default()),
            _ => {
                return Err(Cube6Error::Toml {
                    source_name: "preset".into(),
                    message: format!(
                        "unknown cube6 preset '{name}' (presets are: {})",
                        PRESETS.join(", ")
                    ),
                })
            }
        }
        p.name = name.into();
        Ok(p)
    }

    /// The layout.
    pub fn geometry(&self) -> CubeGeometry {
        CubeGeometry {
            d: self.actuator_spacing_m,
            h: self.pitch_centre_height_m,
            z_depth: self.z_actuator_depth_m,
            y_offset: self.y_actuator_offset_m,
        }
    }

    /// The table's angular accelerations (roll, pitch, yaw about O, rad/s^2) from its
    /// nine accelerometer channels (`table_ax .. corner2_az`, m/s^2, the order of
    /// [`crate::cube6::ACCELEROMETERS`]): rows of the least-squares solution of
    /// `a_p = a_O + alpha x r_p` at the three points (small rotations: the simulation's
    /// own kinematics). `None` when the points are collinear (one rotation unseen).
    pub fn angular_acceleration_rows(&self) -> Option<[[f64; 9]; 3]> {
        let points = [
            [0.0; 3],
            self.accelerometer_corners_m[0],
            self.accelerometer_corners_m[1],
        ];
        let a = nalgebra::DMatrix::<f64>::from_fn(9, 6, |r, c| {
            twr_core::kinematics::point_jacobian(points[r / 3])[r % 3][c]
        });
        let svd = a.clone().svd(false, false);
        let smax = svd.singular_values.max();
        if svd.singular_values.min() <= 1e-9 * smax {
            return None;
        }
        let pinv = a.pseudo_inverse(0.0).ok()?;
        Some(std::array::from_fn(|r| {
            std::array::from_fn(|c| pinv[(3 + r, c)])
        }))
    }

    /// The quarter car, if that is the payload.
    pub fn quarter_car(&self) -> Option<&QuarterCar> {
        match &self.payload {
            Payload::QuarterCar(q) => Some(q),
            _ => None,
        }
    }

    /// Mass properties of the rigid moving body about O (parallel axis theorem).
    pub fn mass_properties(&self) -> MassProperties {
        let mut bodies = vec![(
            self.table_mass_kg,
            Vector3::from(self.table_cg_m),
            Matrix3::from_diagonal(&Vector3::from(self.table_inertia_kg_m2)),
        )];
        if let Payload::Rigid(r) = &self.payload {
            if r.mass_kg > 0.0 {
                bodies.push((
                    r.mass_kg,
                    Vector3::from(r.cg_m),
                    Matrix3::from_diagonal(&Vector3::from(r.inertia_kg_m2)),
                ));
            }
        }
        let m: f64 = bodies.iter().map(|b| b.0).sum();
        let c0 = bodies
            .iter()
            .fold(Vector3::zeros(), |acc, b| acc + b.1 * b.0)
            / m;
        // inertia about the combined CG
        let mut ic = Matrix3::zeros();
        for (mb, cb, ib) in &bodies {
            let r = cb - c0;
            ic += ib + (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * *mb;
        }
        let c = c0 + Vector3::from(self.cg_offset_m) + Vector3::from(self.cg_offset_correction_m);
        let cx = skew(&c);
        let jo = ic + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
        let mut mm = Matrix6::zeros();
        mm.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * m));
        mm.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-cx * m));
        mm.fixed_view_mut::<3, 3>(3, 0).copy_from(&(cx * m));
        mm.fixed_view_mut::<3, 3>(3, 3).copy_from(&jo);
        MassProperties {
            mass_kg: m,
            cg_m: [c[0], c[1], c[2]],
            inertia_cg: ic,
            mass_matrix: mm,
        }
    }

    /// The 2-DOF table's parameters for pair `p` (0 = X, 1 = Y, 2 = Z): its two
    /// actuators' hydraulics, valves and LVDTs, everything else at the 2-DOF defaults.
    /// The one home of the per-actuator derived quantities (K_h, leakage rate, valve
    /// bandwidth, noise factors) and of their validation.
    pub fn pair_view(&self, p: usize) -> RigParams {
        let two = |v: &[f64; 6]| [v[2 * p], v[2 * p + 1]];
        RigParams {
            name: format!("{} pair {}", self.name, ["X", "Y", "Z"][p]),
            supply_pressure_pa: self.supply_pressure_pa,
            bulk_modulus_pa: self.bulk_modulus_pa,
            piston_area_m2: self.piston_area_m2,
            trapped_volume_m3: self.trapped_volume_m3,
            leakage_m3_per_s_pa: self.leakage_m3_per_s_pa,
            parasitic_damping_n_s_per_m: two(&self.parasitic_damping_n_s_per_m),
            stroke_m: self.stroke_m,
            spool_flow_gain_m2_per_s: self.spool_flow_gain_m2_per_s,
            valve_span_v_per_m: two(&self.valve_span_v_per_m),
            valve_loop_gain_a_per_v: two(&self.valve_loop_gain_a_per_v),
            voice_coil_gain_m_per_a: self.voice_coil_gain_m_per_a,
            main_stage_gain_per_s: self.main_stage_gain_per_s,
            pilot_freq_hz: self.pilot_freq_hz,
            pilot_damping: self.pilot_damping,
            rated_command_v: self.rated_command_v,
            dither_freq_hz: self.dither_freq_hz,
            dither_fraction: self.dither_fraction,
            lvdt_eps: two(&self.lvdt_eps),
            lvdt_zero_m: two(&self.lvdt_zero_m),
            lvdt_gain: two(&self.lvdt_gain),
            lvdt_offset_m: two(&self.lvdt_offset_m),
            oil_temperature_c: self.oil_temperature_c,
            oil_cleanliness: self.oil_cleanliness.clone(),
            bearing_transition_pressure_40c_pa: self.bearing_transition_pressure_40c_pa,
            noise: self.noise,
            lvdt_noise_rms_m: self.lvdt_noise_rms_m,
            hydraulic_noise_flow_rms_m3_per_s: self.hydraulic_noise_flow_rms_m3_per_s,
            hydraulic_noise_band_hz: self.hydraulic_noise_band_hz,
            controller_rate_hz: self.controller_rate_hz,
            plant_steps_per_sample: self.plant_steps_per_sample,
            velocity_ff_v_per_m_s: self.velocity_ff_v_per_m_s,
            delta_p_feedback_v_per_pa: self.delta_p_feedback_v_per_pa,
            anti_alias_hz: self.anti_alias_hz,
            anti_alias_order: self.anti_alias_order,
            ..RigParams::default()
        }
    }

    /// The PID gains per DOF, in the order X Y Z Roll Pitch Yaw.
    pub fn pids(&self) -> [PidGains; 6] {
        [
            self.pid_x,
            self.pid_y,
            self.pid_z,
            self.pid_roll,
            self.pid_pitch,
            self.pid_yaw,
        ]
    }

    /// Refuses non-physical values, naming the key (with its actuator index) and value.
    pub fn validate(&self) -> Result<(), Cube6Error> {
        self.validate_from("cube6 parameters")
    }

    fn validate_from(&self, source: &str) -> Result<(), Cube6Error> {
        // the shared per-actuator rules live with the 2-DOF table: check each pair there
        for p in 0..3 {
            self.pair_view(p)
                .validate()
                .map_err(|e| remap_pair_error(e, p, source))?;
        }
        self.check().map_err(|r| Cube6Error::refused(r, source))
    }

    /// Every check of the CUBE's own keys, in the order they are reported.
    fn check(&self) -> Result<(), Refusal> {
        self.check_geometry()?;
        self.check_table()?;
        self.check_payload()?;
        if self.mass_properties().mass_matrix.cholesky().is_none() {
            return Err(refuse(
                "table_inertia_kg_m2",
                format!("{:?}", self.table_inertia_kg_m2),
                "with the payload gives a mass matrix that is not positive definite",
            ));
        }
        non_negative("bearing_damping_n_s_per_m", self.bearing_damping_n_s_per_m)?;
        for (c, p) in self.accelerometer_corners_m.iter().enumerate() {
            finite3(&format!("accelerometer_corners_m[{c}]"), p)?;
        }
        non_negative(
            "accelerometer_noise_rms_m_per_s2",
            self.accelerometer_noise_rms_m_per_s2,
        )?;
        let names = [
            "pid_x",
            "pid_y",
            "pid_z",
            "pid_roll",
            "pid_pitch",
            "pid_yaw",
        ];
        names
            .iter()
            .zip(self.pids())
            .try_for_each(|(name, g)| g.check(name))
    }

    /// The layout: finite, and an actuator Jacobian that moves every DOF.
    fn check_geometry(&self) -> Result<(), Refusal> {
        positive("actuator_spacing_m", self.actuator_spacing_m)?;
        finite("pitch_centre_height_m", self.pitch_centre_height_m)?;
        finite("z_actuator_depth_m", self.z_actuator_depth_m)?;
        finite("y_actuator_offset_m", self.y_actuator_offset_m)?;
        if self.geometry().modal_transform().is_none() {
            return Err(refuse(
                "actuator_spacing_m",
                self.actuator_spacing_m,
                "gives a singular actuator Jacobian: the six actuators cannot move every DOF",
            ));
        }
        Ok(())
    }

    /// The empty table and where its CG sits.
    fn check_table(&self) -> Result<(), Refusal> {
        positive("table_mass_kg", self.table_mass_kg)?;
        each("table_inertia_kg_m2", &self.table_inertia_kg_m2, positive)?;
        finite3("table_cg_m", &self.table_cg_m)?;
        finite3("cg_offset_m", &self.cg_offset_m)?;
        finite3("cg_offset_correction_m", &self.cg_offset_correction_m)
    }

    /// The payload's own keys (`payload.*`).
    fn check_payload(&self) -> Result<(), Refusal> {
        match &self.payload {
            Payload::None => Ok(()),
            Payload::Rigid(r) => {
                non_negative("payload.mass_kg", r.mass_kg)?;
                finite3("payload.cg_m", &r.cg_m)?;
                each("payload.inertia_kg_m2", &r.inertia_kg_m2, non_negative)
            }
            Payload::QuarterCar(q) => q.check(),
        }
    }

    /// Reads a rig file's table (without `kind`): it may start from a preset
    /// (`preset = "cube6-F"`) and override any key; a `[payload]` table replaces the
    /// preset's payload whole (its keys not given take that payload kind's defaults).
    pub fn from_table(mut table: toml::Table, source: &str) -> Result<Cube6Params, Cube6Error> {
        let toml_err = |message: String| Cube6Error::Toml {
            source_name: source.into(),
            message,
        };
        let mut base = match string_key(table.remove("preset"), "preset", &PRESETS, toml_err)? {
            None => Cube6Params {
                name: "cube6-custom".into(),
                ..Cube6Params::default()
            },
            Some(name) => Cube6Params::preset(&name).map_err(|e| match e {
                Cube6Error::Toml { message, .. } => toml_err(format!("key `preset`: {message}")),
                e => e,
            })?,
        };
        let clean = |e: toml::de::Error| toml_err(twr_core::suggest::schema_message(&e));
        // schema check of the user's keys alone (unknown keys, wrong types)
        Cube6Params::deserialize(toml::Value::Table(table.clone())).map_err(clean)?;
        // a `[payload]` replaces the preset's whole: its keys are not merged
        if let Some(p) = table.remove("payload") {
            base.payload = Payload::deserialize(p)
                .map_err(|e| toml_err(format!("[payload]: {}", e.to_string().trim_end())))?;
        }
        let merged = overlay(&base, table).ok_or_else(|| toml_err(DO_NOT_SERIALISE.into()))?;
        let p = Cube6Params::deserialize(toml::Value::Table(merged)).map_err(clean)?;
        p.validate_from(&format!("rig file '{source}'"))?;
        Ok(p)
    }

    /// The parameters as a rig file (`kind = "cube6"` and every key).
    pub fn to_toml_string(&self) -> String {
        format!(
            "kind = \"cube6\"\n{}",
            toml::to_string(self).unwrap_or_default()
        )
    }
}

/// A pair's 2-DOF validation error, with the key's index mapped to the actuator order
/// `x1 x2 y1 y2 z1 z2`.
fn remap_pair_error(e: RigParamError, p: usize, source: &str) -> Cube6Error {
    match e {
        RigParamError::Invalid {
            key, value, reason, ..
        } => {
            let key = match key.strip_suffix("[0]").or(key.strip_suffix("[1]")) {
                Some(stem) => {
                    let i = usize::from(key.ends_with("[1]"));
                    format!("{stem}[{}]", 2 * p + i)
                }
                None => key,
            };
            let reason = reason
                .replace("valve 1", &format!("valve {}", CUBE6_ACTUATORS[2 * p]))
                .replace("valve 2", &format!("valve {}", CUBE6_ACTUATORS[2 * p + 1]));
            Cube6Error::Invalid {
                source_name: source.into(),
                key,
                value,
                reason,
            }
        }
        e => Cube6Error::Invalid {
            source_name: source.into(),
            key: "(pair)".into(),
            value: String::new(),
            reason: e.to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_apply_the_condition_to_every_pair() {
        let c = Cube6Params::preset("cube6-C").unwrap();
        assert_eq!(
            c.valve_span_v_per_m,
            [1.025e4, 0.975e4, 1.025e4, 0.975e4, 1.025e4, 0.975e4]
        );
        let d = Cube6Params::preset("cube6-D").unwrap();
        assert_eq!(d.valve_loop_gain_a_per_v[4..], [1.025, 0.975]);
        let e = Cube6Params::preset("cube6-E").unwrap();
        assert_eq!(e.twr_observes, Observes::True);
        assert_eq!(e.lvdt_eps[2], 0.025);
        let f = Cube6Params::preset("cube6-F").unwrap();
        assert!((f.cg_offset_m[0] - 0.01375).abs() < 1e-15);
        for n in PRESETS {
            let p = Cube6Params::preset(n).unwrap();
            assert!(!p.noise && p.name == n);
            p.validate().unwrap();
        }
        assert!(Cube6Params::preset("cube7").is_err());
    }

    #[test]
    fn table_accelerometers_observe_every_angular_acceleration() {
        let p = Cube6Params::preset("cube6").unwrap();
        let rows = p
            .angular_acceleration_rows()
            .expect("three points not on a line");
        // The accelerometers of a pure pitch acceleration of 2 rad/s^2 (and 1 m/s^2 in
        // x): the rows give back the pitch and nothing else.
        let alpha = [0.0, 2.0, 0.0];
        let pts = [
            [0.0; 3],
            p.accelerometer_corners_m[0],
            p.accelerometer_corners_m[1],
        ];
        let mut ch = [0.0; 9];
        for (k, pt) in pts.iter().enumerate() {
            let pj = twr_core::kinematics::point_jacobian(*pt);
            for ax in 0..3 {
                ch[3 * k + ax] = pj[ax][0] + (0..3).map(|j| pj[ax][3 + j] * alpha[j]).sum::<f64>();
            }
        }
        for (r, want) in rows.iter().zip(alpha) {
            let got: f64 = r.iter().zip(&ch).map(|(w, x)| w * x).sum();
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
        // Opposite corners and O lie on one line: a rotation about it is unseen.
        let mut q = p.clone();
        q.accelerometer_corners_m = [[0.4, 0.4, 0.0], [-0.4, -0.4, 0.0]];
        assert!(q.angular_acceleration_rows().is_none());
    }

    #[test]
    fn the_quarter_car_on_a_road_has_its_wheel_hop_and_is_nonlinear() {
        let q = QuarterCar::default();
        let fs = 1024.0;
        // A 1 mm step-free sine at the wheel hop (12 Hz): the spindle's acceleration
        // exceeds the road's (resonance), the body's is far below it.
        let road: Vec<f64> = (0..4096)
            .map(|i| 1e-3 * (2.0 * std::f64::consts::PI * 12.0 * i as f64 / fs).sin())
            .collect();
        let [su, sb] = q.road_response(&road, fs, 8);
        let tail = |x: &[f64]| twr_core::rms(&x[2048..]);
        let a_road = 1e-3 * (2.0 * std::f64::consts::PI * 12.0).powi(2) / 2f64.sqrt();
        assert!(tail(&su) > 1.5 * a_road, "{} vs {a_road}", tail(&su));
        assert!(tail(&sb) < 0.2 * a_road, "{}", tail(&sb));
        // The road upside down is not the response upside down: the damper is softer
        // in compression than in rebound.
        let flipped: Vec<f64> = road.iter().map(|v| -v).collect();
        let [sf, _] = q.road_response(&flipped, fs, 8);
        let asym: Vec<f64> = sf.iter().zip(&su).map(|(a, b)| a + b).collect();
        assert!(tail(&asym) > 0.01 * tail(&su), "{}", tail(&asym));
        // The symmetric car answers the flipped road with the flipped response.
        let sym = QuarterCar {
            damper_compression_n_s_per_m: 1000.0,
            damper_rebound_n_s_per_m: 1000.0,
            ..q
        };
        let [a, _] = sym.road_response(&road, fs, 8);
        let [b, _] = sym.road_response(&flipped, fs, 8);
        let d = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x + y).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-9 * tail(&a), "{d}");
    }

    #[test]
    fn mass_matrix_follows_the_parallel_axis_theorem() {
        let p = Cube6Params::default();
        let mp = p.mass_properties();
        let m = mp.mass_matrix;
        // CG 0.4 m below O: J_O about x and y = 36 + 200 * 0.16 = 68, about z 36
        assert!((m[(3, 3)] - 68.0).abs() < 1e-12 && (m[(4, 4)] - 68.0).abs() < 1e-12);
        assert!((m[(5, 5)] - 36.0).abs() < 1e-12);
        // X couples with pitch: m c_z = -80 (a force along x at O pitches a body
        // hanging below O)
        assert!((m[(0, 4)] - (-200.0 * 0.4)).abs() < 1e-12);
        assert!((m[(1, 3)] - 200.0 * 0.4).abs() < 1e-12);
        // a rigid payload on top: the combined CG and inertia
        let mut q = p.clone();
        q.payload = Payload::Rigid(RigidPayload {
            mass_kg: 200.0,
            cg_m: [0.0, 0.0, 0.4],
            inertia_kg_m2: [10.0, 10.0, 10.0],
        });
        let mp = q.mass_properties();
        assert!((mp.cg_m[2]).abs() < 1e-15);
        assert!((mp.inertia_cg[(0, 0)] - (36.0 + 10.0 + 2.0 * 200.0 * 0.16)).abs() < 1e-12);
        assert!((mp.mass_matrix[(0, 4)]).abs() < 1e-12);
        // condition F: Z couples with pitch through m c_x
        let f = Cube6Params::preset("cube6-F").unwrap().mass_properties();
        assert!((f.mass_matrix[(2, 4)] - (-200.0 * 0.01375)).abs() < 1e-12);
    }

    #[test]
    fn toml_overrides_a_preset_and_refuses_nonsense() {
        let t: toml::Table = "preset = \"cube6-F\"\nnoise = true\n[pid_roll]\nkp = 1500.0\n"
            .parse()
            .unwrap();
        let p = Cube6Params::from_table(t, "r.toml").unwrap();
        assert!(p.noise && p.pid_roll.kp == 1500.0 && p.pid_roll.ki == 3000.0);
        assert!((p.cg_offset_m[1] - 0.01375).abs() < 1e-15);
        let back = Cube6Params::from_table(
            {
                let mut t: toml::Table = p.to_toml_string().parse().unwrap();
                t.remove("kind");
                t
            },
            "round.toml",
        )
        .unwrap();
        assert_eq!(back, p);
        let t: toml::Table =
            "preset = \"cube6-qc\"\n[payload]\nkind = \"quarter-car\"\nbody_mass_kg = 300.0\n"
                .parse()
                .unwrap();
        let p = Cube6Params::from_table(t, "q.toml").unwrap();
        assert_eq!(p.quarter_car().unwrap().body_mass_kg, 300.0);
        assert_eq!(p.quarter_car().unwrap().unsprung_mass_kg, 45.0);
        let err = |text: &str| {
            Cube6Params::from_table(text.parse().unwrap(), "bad.toml")
                .unwrap_err()
                .to_string()
        };
        let e = err("valve_span_v_per_m = [1e4, 1e4, 1e4, 0.0, 1e4, 1e4]\n");
        assert!(
            e.contains("bad.toml") && e.contains("valve_span_v_per_m[3]"),
            "{e}"
        );
        let e = err("valve_loop_gain_a_per_v = [1, 1, 1, 1, 1, 9]\n");
        assert!(
            e.contains("valve_loop_gain_a_per_v[5]") && e.contains("z2"),
            "{e}"
        );
        let e = err("tabel_mass_kg = 3.0\n");
        assert!(e.contains("bad.toml") && e.contains("tabel_mass_kg"), "{e}");
        let e = err("[payload]\nkind = \"rigid\"\nmass = 3.0\n");
        assert!(e.contains("payload") && e.contains("`mass`"), "{e}");
        let e = err("[payload]\nkind = \"sofa\"\n");
        assert!(e.contains("sofa"), "{e}");
        let e = err("[payload]\nkind = \"quarter-car\"\nbody_mass_kg = -1.0\n");
        assert!(
            e.contains("payload.body_mass_kg") && e.contains("-1"),
            "{e}"
        );
        let e = err("preset = \"cube6-Q\"\n");
        assert!(e.contains("cube6-Q") && e.contains("cube6-qc"), "{e}");
        let e = err("table_inertia_kg_m2 = [36.0, 0.0, 36.0]\n");
        assert!(e.contains("table_inertia_kg_m2[1]"), "{e}");
        let e = err("lvdt_gain = [1, 1, 1, 1, -1, 1]\n");
        assert!(e.contains("lvdt_gain[4]"), "{e}");
    }
}
