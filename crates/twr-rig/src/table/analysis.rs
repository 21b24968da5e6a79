//! Analysis of a rig configuration: derived quantities, oil-column modes, closed-loop
//! poles and the square-wave tuning aid of paper section 3.6. Pure functions with
//! serialisable results.

use crate::table::model;
use crate::table::params::{Physics, RigParamError, RigParams};
use crate::table::sim::VirtualRig;
use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One lightly damped mode: undamped natural frequency and damping ratio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// Undamped natural frequency |s| / (2 pi), Hz.
    pub freq_hz: f64,
    /// Damping ratio -Re(s) / |s|.
    pub damping_ratio: f64,
    /// Dominant motion: "Z" or "pitch" (by the larger of |z| and |theta d/2| in the mode
    /// shape).
    pub dof: String,
}

/// One closed-loop pole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pole {
    /// Discrete pole z (at the controller rate): real part.
    pub z_re: f64,
    /// Discrete pole: imaginary part.
    pub z_im: f64,
    /// |z|; the loop is stable when every |z| < 1.
    pub z_abs: f64,
    /// Equivalent continuous pole s = ln(z) / T: real part, 1/s.
    pub s_re: f64,
    /// Equivalent continuous pole: imaginary part, rad/s.
    pub s_im: f64,
    /// |s| / (2 pi), Hz.
    pub freq_hz: f64,
    /// -Re(s) / |s| (1 for a real pole on the left, negative when unstable).
    pub damping_ratio: f64,
}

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
        stable: spectral_radius < 1.0 - 1e-12,
    }
}

/// Oscillatory modes of the hydraulic and mechanical subsystem with the spools fixed
/// (states z, theta, z', theta', F1, F2), from the eigenvalues of its continuous state
/// matrix, sorted by frequency.
pub fn oil_column_modes(p: &RigParams) -> Vec<Mode> {
    let (a, _) = model::continuous_physical(p);
    let raw = a.view((0, 0), (6, 6)).into_owned();
    let eig = eigenvalues(&raw);
    let half_d = p.actuator_spacing_m / 2.0;
    let mut modes: Vec<Mode> = eig
        .iter()
        .filter(|l| l.im > 1e-9 * l.norm().max(1.0))
        .map(|&l| {
            let v = eigenvector(&raw, l);
            let dof = if v[0].norm() >= (v[1] * half_d).norm() {
                "Z"
            } else {
                "pitch"
            };
            Mode {
                freq_hz: l.norm() / (2.0 * PI),
                damping_ratio: -l.re / l.norm(),
                dof: dof.to_string(),
            }
        })
        .collect();
    modes.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    modes
}

/// Eigenvector for eigenvalue `l` by one step of inverse iteration.
fn eigenvector(a: &DMatrix<f64>, l: Complex64) -> Vec<Complex64> {
    let n = a.nrows();
    let shift = l * (1.0 + 1e-10);
    let m = DMatrix::<Complex64>::from_fn(n, n, |i, j| {
        Complex64::new(a[(i, j)], 0.0)
            - if i == j {
                shift
            } else {
                Complex64::new(0.0, 0.0)
            }
    });
    let b = nalgebra::DVector::<Complex64>::from_fn(n, |i, _| Complex64::new(1.0 + i as f64, 0.5));
    match m.lu().solve(&b) {
        Some(v) => v.iter().copied().collect(),
        None => vec![Complex64::new(1.0, 0.0); n],
    }
}

/// Why a rig's poles are unknown.
pub(crate) const NO_POLES: &str =
    "the eigenvalues of its closed loop could not be computed (the QR iteration did not \
     converge); its stability is unknown, so it is treated as unstable";

/// Eigenvalues of a real square matrix by twr-core's bounded QR iteration (which
/// balances first: these matrices mix forces of 1e3 N with positions of 1e-3 m); when that
/// does not converge, a single NaN, so that every stability check downstream refuses
/// (a spectral radius of NaN is not below 1) instead of passing on no poles.
pub(crate) fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex64> {
    twr_core::linalg::eigenvalues(m).unwrap_or_else(|| vec![Complex64::new(f64::NAN, f64::NAN)])
}

/// The largest of `abs` (|z| of poles), NaN when any is NaN (`f64::max` would drop it).
pub(crate) fn spectral_radius(abs: impl Iterator<Item = f64>) -> f64 {
    abs.fold(0.0, |a, b| {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else {
            a.max(b)
        }
    })
}

/// Poles of the discrete linear closed loop, sorted by |z| descending.
pub fn closed_loop_poles(p: &RigParams) -> Vec<Pole> {
    let m = model::closed_loop_matrix(p);
    let tc = p.controller_dt();
    let mut poles: Vec<Pole> = eigenvalues(&m)
        .iter()
        .map(|&z| {
            let s = if z.norm() > 0.0 {
                z.ln() / tc
            } else {
                Complex64::new(f64::NEG_INFINITY, 0.0)
            };
            let sn = s.norm();
            Pole {
                z_re: z.re,
                z_im: z.im,
                z_abs: z.norm(),
                s_re: s.re,
                s_im: s.im,
                freq_hz: if sn.is_finite() {
                    sn / (2.0 * PI)
                } else {
                    f64::INFINITY
                },
                damping_ratio: if sn > 0.0 && sn.is_finite() {
                    -s.re / sn
                } else {
                    1.0
                },
            }
        })
        .collect();
    poles.sort_by(|a, b| b.z_abs.total_cmp(&a.z_abs));
    // drop the exact zeros that the derivative-filter states give when K_d = 0 (|z| = 0
    // maps to s = -inf, which JSON cannot carry); a NaN (no convergence) stays
    poles.retain(|q| q.z_abs != 0.0);
    poles
}

/// The check behind [`RigParams::check_closed_loop_stable`]: the pole of largest |z|
/// of the linear closed loop, refused when |z| >= 1 - 1e-12 (the same bound as
/// [`RigInfo::stable`]), with the modal loop whose sensed coordinate its mode moves
/// most.
pub(crate) fn check_closed_loop(p: &RigParams) -> Result<(), RigParamError> {
    let m = model::closed_loop_matrix(p);
    let eig = eigenvalues(&m);
    if eig.iter().any(|z| z.norm().is_nan()) {
        return Err(RigParamError::Invalid {
            source_name: "rig parameters".into(),
            key: "pid_z, pid_pitch".into(),
            value: "(the closed loop)".into(),
            reason: NO_POLES.into(),
        });
    }
    let Some(&z) = eig.iter().max_by(|a, b| a.norm().total_cmp(&b.norm())) else {
        return Ok(());
    };
    if z.norm() < 1.0 - 1e-12 {
        return Ok(());
    }
    // the mode's share in the sensed modal coordinates Z_s = cz.x and P_s = cp.x (both
    // in m, so comparable whatever the scaling of the other states)
    let v = eigenvector(&m, z);
    let (cz, cp) = model::sensed_modal_rows(p);
    let proj = |row: &[f64; model::NX]| -> f64 {
        row.iter()
            .zip(&v)
            .map(|(c, vi)| vi * *c)
            .sum::<Complex64>()
            .norm()
    };
    let (loop_name, g, key) = if proj(&cz) >= proj(&cp) {
        ("Z", &p.pid_z, "pid_z")
    } else {
        ("pitch", &p.pid_pitch, "pid_pitch")
    };
    let tc = p.controller_dt();
    let s = if z.norm() > 0.0 {
        z.ln() / tc
    } else {
        Complex64::new(0.0, 0.0)
    };
    Err(RigParamError::ClosedLoopUnstable {
        source_name: "rig parameters".into(),
        loop_name: loop_name.into(),
        z_re: z.re,
        z_im: z.im,
        magnitude: z.norm(),
        s_re: s.re,
        freq_hz: s.norm() / (2.0 * PI),
        controller_rate_hz: p.controller_rate_hz,
        gains: format!(
            "{key}.kp = {} V/m, {key}.ki = {} V/(m s), {key}.kd = {} V s/m",
            g.kp, g.ki, g.kd
        ),
    })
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

/// Settings of the square-wave tuning test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SquareWaveOptions {
    /// Amplitude of the modal square wave, m (it steps between -A and +A).
    pub amplitude_m: f64,
    /// Frequency of the square wave, Hz.
    pub freq_hz: f64,
    /// Number of full periods simulated (after a first half period at -A).
    pub periods: usize,
}

impl Default for SquareWaveOptions {
    fn default() -> Self {
        Self {
            amplitude_m: 1.0e-3,
            freq_hz: 1.0,
            periods: 2,
        }
    }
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
) -> Result<SquareWaveReport, crate::table::params::RigParamError> {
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
    let half = ((fc / (2.0 * o.freq_hz)).round() as usize).max(2);
    let nhalf = 1 + 2 * o.periods.max(1);
    let n = half * nhalf;
    let amp = o.amplitude_m;
    let level = |k: usize| {
        if (k / half).is_multiple_of(2) {
            -amp
        } else {
            amp
        }
    };
    let refs: Vec<[f64; 2]> = (0..n)
        .map(|k| {
            let v = level(k);
            match lp {
                ModalLoop::Z => [v, v],
                ModalLoop::Pitch => [v, -v],
            }
        })
        .collect();
    let obs = match rig.run_at_controller_rate(&refs) {
        Ok(o) => o,
        // the stroke limit tripped: the loop ran away
        Err(_) => {
            return LoopTuning {
                modal_loop: lp,
                overshoot_pct: f64::INFINITY,
                rise_time_s: f64::INFINITY,
                tracking_error_rms_m: f64::INFINITY,
                tracking_error_rel: f64::INFINITY,
                oscillation_lobes: usize::MAX,
                oscillates: true,
                meets_5pct_rule: false,
            }
        }
    };
    let y: Vec<f64> = obs
        .iter()
        .map(|o| match lp {
            ModalLoop::Z => 0.5 * (o[0] + o[1]),
            ModalLoop::Pitch => 0.5 * (o[0] - o[1]),
        })
        .collect();
    let dt = 1.0 / fc;
    let err: Vec<f64> = (0..y.len()).map(|k| level(k) - y[k]).collect();
    let tracking = twr_core::rms(&err);
    let mut overshoot: f64 = 0.0;
    let mut rise: f64 = 0.0;
    let mut lobes_max = 0usize;
    // steps at the start of every half period after the first (the first one starts from rest)
    for h in 1..nhalf {
        let s = h * half;
        let e = (s + half).min(y.len());
        let l0 = level(s - 1);
        let l1 = level(s);
        let dl = l1 - l0;
        let sg = dl.signum();
        let w = &y[s..e];
        let peak = w
            .iter()
            .map(|v| (v - l1) * sg)
            .fold(f64::NEG_INFINITY, f64::max);
        overshoot = overshoot.max(peak.max(0.0) / dl.abs() * 100.0);
        let t10 = w.iter().position(|v| (v - l0) * sg >= 0.1 * dl.abs());
        let t90 = w.iter().position(|v| (v - l0) * sg >= 0.9 * dl.abs());
        if let (Some(a), Some(b)) = (t10, t90) {
            rise = rise.max((b - a) as f64 * dt);
        } else {
            rise = f64::INFINITY;
        }
        if let Some(b) = t90 {
            let band = 0.01 * dl.abs();
            let mut lobes = 0usize;
            // the response approaches the new level from below (in the step's sense)
            let mut side = -1i32;
            for v in &w[b..] {
                let d = (v - l1) * sg;
                let now = if d > band {
                    1
                } else if d < -band {
                    -1
                } else {
                    0
                };
                if now != 0 && now != side {
                    lobes += 1;
                    side = now;
                }
            }
            lobes_max = lobes_max.max(lobes);
        }
    }
    let oscillates = lobes_max >= 2;
    LoopTuning {
        modal_loop: lp,
        overshoot_pct: overshoot,
        rise_time_s: rise,
        tracking_error_rms_m: tracking,
        tracking_error_rel: tracking / amp,
        oscillation_lobes: lobes_max,
        oscillates,
        meets_5pct_rule: overshoot <= 5.0 && !oscillates,
    }
}
