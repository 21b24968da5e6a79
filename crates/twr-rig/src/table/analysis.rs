//! Analysis of a 2-DOF table: everything `twr rig info` prints (derived quantities,
//! oil-column modes, closed-loop poles) and the square-wave tuning aid of paper
//! section 3.6, which plays the rig. Pure functions with serialisable results.

use crate::shared::modal::{is_stable, spectral_radius};
use crate::shared::square_wave::{SquareWave, StepMetrics};
use crate::table::params::{Physics, RigParamError, RigParams};
use crate::table::sim::VirtualRig;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

pub use crate::shared::modal::{Mode, Pole};
pub use crate::shared::square_wave::SquareWaveOptions;
pub use crate::table::stability::{closed_loop_poles, oil_column_modes};

/// Quantities derived from the parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Derived {
    /// Oil-column stiffness per actuator K_h = 4 beta A^2 / V, N/m.
    pub hydraulic_stiffness_n_per_m: f64,
    /// Total moving mass, kg.
    pub total_mass_kg: f64,
    /// Total pitch inertia about the CG, kg m^2.
    pub total_pitch_inertia_kg_m2: f64,
    /// Arms r1 = d/2 - e, r2 = -d/2 - e, m.
    pub arms_m: [f64; 2],
    /// sqrt(2 K_h / M) / (2 pi), Hz (Z oil column, undamped, no leakage).
    pub oil_column_z_hz: f64,
    /// sqrt(K_h (r1^2 + r2^2) / J) / (2 pi), Hz (pitch oil column; K d^2/(2J) for e = 0).
    pub oil_column_pitch_hz: f64,
    /// Leakage decay rate 4 beta K_ce / V, 1/s.
    pub leakage_rate_per_s: f64,
    /// Valve-loop bandwidth per valve, Hz.
    pub valve_bandwidth_hz: [f64; 2],
    /// Static flow per volt K_q / span per valve, m^3/(s V).
    pub flow_per_volt_m3_per_s_v: [f64; 2],
    /// Position-loop crossover of the Z loop K_p (K_q/span) / A (proportional part,
    /// valve and oil column ignored), Hz.
    pub z_loop_crossover_hz: f64,
    /// Dither amplitude, V.
    pub dither_amplitude_v: f64,
    /// Controller rate, Hz.
    pub controller_rate_hz: f64,
    /// Plant step, s.
    pub plant_step_s: f64,
    /// How a play integrates the plant: "zoh" (exact discretisation, linear plant),
    /// "zoh-flow-correction" (exact ZOH of the linear part with the nonlinear flow
    /// correction as a held input) or "rk4".
    pub integrator: String,
    /// Where the spool stops when `spool_saturation` is on, m (`null` when it is off).
    pub spool_stop_m: Option<f64>,
}

/// Everything `twr rig info` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigInfo {
    /// The physics bundle the rig was built with (`linear` or `lab`; its parts are in
    /// `params` and may have been overridden one by one).
    pub physics: Physics,
    /// True when a nonlinearity is on (orifice law, flow limit or spool saturation):
    /// the poles below are then those of the linearised rig.
    pub nonlinear: bool,
    /// The parameters.
    pub params: RigParams,
    /// Derived quantities.
    pub derived: Derived,
    /// Oil-column modes with the valves blocked (spool positions fixed): the hydraulic
    /// and mechanical subsystem alone, with its leakage and parasitic damping.
    pub oil_column_modes: Vec<Mode>,
    /// How the closed-loop poles were computed.
    pub closed_loop_pole_basis: String,
    /// Poles of the linear closed loop (controller, delay, plant), sorted by |z|
    /// descending.
    pub closed_loop_poles: Vec<Pole>,
    /// Largest |z| of the closed loop.
    pub spectral_radius: f64,
    /// True when every closed-loop pole lies inside the unit circle.
    pub stable: bool,
}

/// Derived quantities, modes and closed-loop poles of a rig (the square-wave test is
/// separate: [`square_wave_test`]).
pub fn rig_info(p: &RigParams) -> RigInfo {
    let kh = p.hydraulic_stiffness();
    let r = p.arms();
    let m = p.total_mass();
    let j = p.total_pitch_inertia();
    let fpv = p.flow_per_volt();
    let derived = Derived {
        hydraulic_stiffness_n_per_m: kh,
        total_mass_kg: m,
        total_pitch_inertia_kg_m2: j,
        arms_m: r,
        oil_column_z_hz: (2.0 * kh / m).sqrt() / (2.0 * PI),
        oil_column_pitch_hz: (kh * (r[0] * r[0] + r[1] * r[1]) / j).sqrt() / (2.0 * PI),
        leakage_rate_per_s: p.leakage_rate(),
        valve_bandwidth_hz: p.valve_bandwidth().map(|w| w / (2.0 * PI)),
        flow_per_volt_m3_per_s_v: fpv,
        z_loop_crossover_hz: p.pid_z.kp * 0.5 * (fpv[0] + fpv[1]) / p.piston_area_m2 / (2.0 * PI),
        dither_amplitude_v: p.dither_amplitude_v(),
        controller_rate_hz: p.controller_rate_hz,
        plant_step_s: p.plant_dt(),
        integrator: p.integration_method().into(),
        spool_stop_m: p.spool_saturation.then(|| p.spool_stop_m()),
    };
    let poles = closed_loop_poles(p);
    let spectral_radius = spectral_radius(poles.iter().map(|q| q.z_abs));
    RigInfo {
        physics: p.physics,
        nonlinear: p.is_nonlinear(),
        params: p.clone(),
        derived,
        oil_column_modes: oil_column_modes(p),
        closed_loop_pole_basis: format!(
            "eigenvalues z of the discrete closed loop at the {} Hz controller rate (plant \
             discretised exactly with a zero-order hold, one sample of computation delay, \
             linear model: dither, noise and nonlinearities left out), mapped to s = ln(z)/T",
            p.controller_rate_hz
        ),
        closed_loop_poles: poles,
        spectral_radius,
        stable: is_stable(spectral_radius),
    }
}

/// Which modal loop a square-wave test excites.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModalLoop {
    /// Z: a1 = a2 = square wave.
    Z,
    /// Pitch: a1 = -a2 = square wave.
    Pitch,
}

/// Square-wave response of one modal loop (paper 3.6: at most 5 % overshoot, minimal
/// rise time, low tracking error and no oscillation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopTuning {
    /// The loop.
    pub modal_loop: ModalLoop,
    /// Largest overshoot over all steps, % of the step height (2A).
    pub overshoot_pct: f64,
    /// Longest 10-90 % rise time over all steps, s.
    pub rise_time_s: f64,
    /// rms of (reference - sensed) of the loop's modal coordinate over the record, m.
    pub tracking_error_rms_m: f64,
    /// The same relative to the amplitude.
    pub tracking_error_rel: f64,
    /// Largest number of alternating excursions outside a +/-1 % band around the new
    /// level after a step reached 90 % (1 = a single overshoot that settles).
    pub oscillation_lobes: usize,
    /// True when `oscillation_lobes >= 2` (an undershoot follows the overshoot).
    pub oscillates: bool,
    /// True when the overshoot is at most 5 % and there is no oscillation.
    pub meets_5pct_rule: bool,
}

/// Square-wave tests of the Z and pitch loops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SquareWaveReport {
    /// Settings used.
    pub options: SquareWaveOptions,
    /// Z loop.
    pub z: LoopTuning,
    /// Pitch loop.
    pub pitch: LoopTuning,
}

/// Runs the square-wave tuning test of paper 3.6 on both modal loops of the rig
/// described by `p` (noise switched off; the rig otherwise as given), observing the
/// sensed modal coordinate at the controller rate as a tuning scope would.
pub fn square_wave_test(
    p: &RigParams,
    opts: &SquareWaveOptions,
) -> Result<SquareWaveReport, RigParamError> {
    let mut q = p.clone();
    q.noise = false;
    let mut rig = VirtualRig::new(q, 0)?;
    let z = square_wave_loop(&mut rig, ModalLoop::Z, opts);
    let pitch = square_wave_loop(&mut rig, ModalLoop::Pitch, opts);
    Ok(SquareWaveReport {
        options: *opts,
        z,
        pitch,
    })
}

fn square_wave_loop(rig: &mut VirtualRig, lp: ModalLoop, o: &SquareWaveOptions) -> LoopTuning {
    let fc = rig.params().controller_rate_hz;
    let wave = SquareWave::new(o, fc);
    let refs: Vec<[f64; 2]> = (0..wave.len())
        .map(|k| {
            let v = wave.level(k);
            match lp {
                ModalLoop::Z => [v, v],
                ModalLoop::Pitch => [v, -v],
            }
        })
        .collect();
    let metrics = match rig.run_at_controller_rate(&refs) {
        Ok(obs) => {
            let y: Vec<f64> = obs
                .iter()
                .map(|o| match lp {
                    ModalLoop::Z => 0.5 * (o[0] + o[1]),
                    ModalLoop::Pitch => 0.5 * (o[0] - o[1]),
                })
                .collect();
            let dt = 1.0 / fc;
            StepMetrics::of(&y, &wave, |n| n as f64 * dt)
        }
        // the stroke limit tripped: the loop ran away
        Err(_) => StepMetrics::runaway(),
    };
    LoopTuning {
        modal_loop: lp,
        overshoot_pct: metrics.overshoot_pct,
        rise_time_s: metrics.rise_time_s,
        tracking_error_rms_m: metrics.tracking_error_rms_m,
        tracking_error_rel: metrics.tracking_error_rms_m / wave.amp,
        oscillation_lobes: metrics.oscillation_lobes,
        oscillates: metrics.oscillates(),
        meets_5pct_rule: metrics.meets_5pct_rule(),
    }
}
