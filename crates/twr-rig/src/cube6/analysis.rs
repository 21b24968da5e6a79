//! `twr rig info` for the 6-DOF table: derived quantities, the six oil-column modes,
//! the quarter car's own modes, the closed-loop poles and stability, and the
//! square-wave test of every modal loop (paper section 3.6).

use crate::cube6::model::{self, Dims, IQ};
use crate::cube6::params::{Cube6Error, Cube6Params};
use crate::cube6::sim::Cube6Rig;
use crate::shared::modal::{
    dominant, eigenvalues, eigenvector, is_stable, oscillatory_eigenvalues, sort_by_magnitude,
    spectral_radius, Mode, Pole,
};
use crate::shared::square_wave::{SquareWave, SquareWaveOptions, StepMetrics};
use crate::table::params::RigParams;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use twr_core::kinematics::DOF6;

/// Quantities derived from the parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cube6Derived {
    /// Rigid moving mass (table and rigid payload), kg.
    pub rigid_mass_kg: f64,
    /// Its CG from O, m.
    pub cg_m: [f64; 3],
    /// The 6 x 6 mass matrix about O (rows), kg and kg m.
    pub mass_matrix: Vec<[f64; 6]>,
    /// Oil-column stiffness per actuator, N/m.
    pub hydraulic_stiffness_n_per_m: f64,
    /// Leakage decay rate, 1/s.
    pub leakage_rate_per_s: f64,
    /// Valve-loop bandwidth per valve (x1 .. z2), Hz.
    pub valve_bandwidth_hz: [f64; 6],
    /// Static flow per volt per valve, m^3/(s V).
    pub flow_per_volt_m3_per_s_v: [f64; 6],
    /// Number of plant states (mechanics, hydraulics, valves, quarter car).
    pub plant_states: usize,
    /// Controller rate, Hz.
    pub controller_rate_hz: f64,
    /// Plant step, s.
    pub plant_step_s: f64,
    /// How the plant is integrated.
    pub integrator: String,
}

/// Square-wave response of one modal loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofTuning {
    /// The DOF (X Y Z Roll Pitch Yaw; rotations in metres at their pair).
    pub dof: String,
    /// Largest overshoot over all steps, % of the step height.
    pub overshoot_pct: f64,
    /// Longest 10-90 % rise time, s.
    pub rise_time_s: f64,
    /// rms of (reference - sensed) of the DOF over the record, m.
    pub tracking_error_rms_m: f64,
    /// Largest number of alternating excursions outside +/-1 % after a step reached 90 %.
    pub oscillation_lobes: usize,
    /// True when `oscillation_lobes >= 2`.
    pub oscillates: bool,
    /// Largest excursion of any other DOF (sensed), relative to the amplitude.
    pub cross_talk_rel: f64,
    /// True when the overshoot is at most 5 % and there is no oscillation.
    pub meets_5pct_rule: bool,
}

/// Square-wave tests of the six modal loops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cube6SquareWave {
    /// Settings (the 2-DOF table's defaults).
    pub options: SquareWaveOptions,
    /// One per DOF, in the order X Y Z Roll Pitch Yaw.
    pub dofs: Vec<DofTuning>,
}

/// Everything `twr rig info` shows for the 6-DOF table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cube6Info {
    /// The parameters.
    pub params: Cube6Params,
    /// Derived quantities.
    pub derived: Cube6Derived,
    /// The six oil-column modes of the table (valves blocked), labelled by the DOF that
    /// dominates the mode shape (rotations weighted by d/2).
    pub oil_column_modes: Vec<Mode>,
    /// The quarter car's own modes on a table held still (wheel hop, body, spindle in x
    /// and y); empty without it.
    pub specimen_modes: Vec<Mode>,
    /// How the closed-loop poles were computed.
    pub closed_loop_pole_basis: String,
    /// Poles of the linear closed loop, sorted by |z| descending.
    pub closed_loop_poles: Vec<Pole>,
    /// Largest |z|.
    pub spectral_radius: f64,
    /// True when every closed-loop pole lies inside the unit circle.
    pub stable: bool,
    /// The square-wave test of every modal loop.
    pub square_wave: Cube6SquareWave,
}

/// Derived quantities, modes, poles and the square-wave tests.
pub fn info(p: &Cube6Params) -> Result<Cube6Info, Cube6Error> {
    p.validate()?;
    let (oil, specimen) = modes(p);
    let poles = closed_loop_poles(p);
    let spectral_radius = spectral_radius(poles.iter().map(|q| q.z_abs));
    Ok(Cube6Info {
        params: p.clone(),
        derived: derived(p),
        oil_column_modes: oil,
        specimen_modes: specimen,
        closed_loop_pole_basis: format!(
            "eigenvalues z of the discrete closed loop at the {} Hz controller rate (plant \
             discretised exactly with a zero-order hold, one sample of computation delay, \
             six modal PIDs in pair coordinates; dither, noise and the quarter car's \
             damper asymmetry and bump stop left out), mapped to s = ln(z)/T",
            p.controller_rate_hz
        ),
        closed_loop_poles: poles,
        spectral_radius,
        stable: is_stable(spectral_radius),
        square_wave: square_wave_test(p, &SquareWaveOptions::default())?,
    })
}

/// Quantities derived from the parameters (per actuator from its pair's 2-DOF view,
/// their one home).
fn derived(p: &Cube6Params) -> Cube6Derived {
    let mp = p.mass_properties();
    let views: Vec<RigParams> = (0..3).map(|i| p.pair_view(i)).collect();
    let per6 = |f: &dyn Fn(&RigParams) -> [f64; 2]| -> [f64; 6] {
        let mut o = [0.0; 6];
        for (i, v) in views.iter().enumerate() {
            let two = f(v);
            o[2 * i] = two[0];
            o[2 * i + 1] = two[1];
        }
        o
    };
    let dims = Dims::of(p);
    Cube6Derived {
        rigid_mass_kg: mp.mass_kg,
        cg_m: mp.cg_m,
        mass_matrix: (0..6)
            .map(|r| std::array::from_fn(|c| mp.mass_matrix[(r, c)]))
            .collect(),
        hydraulic_stiffness_n_per_m: views[0].hydraulic_stiffness(),
        leakage_rate_per_s: views[0].leakage_rate(),
        valve_bandwidth_hz: per6(&|v| v.valve_bandwidth().map(|w| w / (2.0 * PI))),
        flow_per_volt_m3_per_s_v: per6(&|v| v.flow_per_volt()),
        plant_states: dims.n,
        controller_rate_hz: p.controller_rate_hz,
        plant_step_s: 1.0 / (p.controller_rate_hz * p.plant_steps_per_sample as f64),
        integrator: if dims.qc {
            "zoh (linear part) + the quarter car's nonlinear force held per sample".into()
        } else {
            "zoh".into()
        },
    }
}

/// The table's oil-column modes (valves blocked: the mechanical and hydraulic states
/// with the spools held) and the quarter car's modes on a motionless table.
pub fn modes(p: &Cube6Params) -> (Vec<Mode>, Vec<Mode>) {
    let dims = Dims::of(p);
    let (a, _) = model::continuous(p);
    let nm = dims.nm;
    let amm = a.view((0, 0), (nm, nm)).into_owned();
    let half_d = p.actuator_spacing_m / 2.0;
    let mut oil = Vec::new();
    for l in oscillatory_eigenvalues(&amm) {
        let v = eigenvector(&amm, l);
        // table motion with rotations in metres at their pair, against the specimen's
        let table = (0..6).map(|i| v[i].norm() * if i < 3 { 1.0 } else { half_d });
        let spec: f64 = if dims.qc {
            (IQ..IQ + 4).map(|i| v[i].norm()).fold(0.0, f64::max)
        } else {
            0.0
        };
        let (imax, tmax) = dominant(table);
        if tmax >= spec {
            oil.push(Mode::of(l, DOF6[imax]));
        }
    }
    oil.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    let specimen = if dims.qc {
        specimen_modes(&a.view((IQ, IQ), (8, 8)).into_owned())
    } else {
        Vec::new()
    };
    (oil, specimen)
}

/// The quarter car's modes from its own state matrix `aq` (the table held still).
fn specimen_modes(aq: &DMatrix<f64>) -> Vec<Mode> {
    let names = ["spindle x", "spindle y", "wheel hop", "body"];
    let mut specimen: Vec<Mode> = oscillatory_eigenvalues(aq)
        .into_iter()
        .map(|l| {
            let v = eigenvector(aq, l);
            let (imax, _) = dominant((0..4).map(|i| v[i].norm()));
            Mode::of(l, names[imax])
        })
        .collect();
    specimen.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    specimen
}

/// Poles of the discrete linear closed loop, sorted by |z| descending.
pub fn closed_loop_poles(p: &Cube6Params) -> Vec<Pole> {
    let d = model::discretise(p);
    let m = model::closed_loop_matrix(p, &d);
    let mut poles: Vec<Pole> = eigenvalues(&m)
        .into_iter()
        // exact zeros (derivative-filter states) dropped; a NaN (no convergence) kept
        .filter(|z| z.norm() != 0.0)
        .map(|z| Pole::at_rate(z, p.controller_rate_hz))
        .collect();
    sort_by_magnitude(&mut poles);
    poles
}

/// Square-wave test of every modal loop: a square wave of `amplitude_m` on one DOF
/// (pair coordinates, through the drive map), the others at zero, observed as the
/// sensed modal DOF at the controller rate; noise off.
pub fn square_wave_test(
    p: &Cube6Params,
    o: &SquareWaveOptions,
) -> Result<Cube6SquareWave, Cube6Error> {
    let mut q = p.clone();
    q.noise = false;
    let mut rig = Cube6Rig::new(q, 0)?;
    let (t, dmap) = model::transforms(p);
    let fc = p.controller_rate_hz;
    let wave = SquareWave::new(o, fc);
    let mut dofs = Vec::new();
    for (dof, name) in DOF6.iter().enumerate() {
        let refs: Vec<[f64; 6]> = (0..wave.len())
            .map(|k| std::array::from_fn(|i| dmap[(i, dof)] * wave.level(k)))
            .collect();
        let (metrics, cross) = match rig.run_at_controller_rate(&refs) {
            Ok(obs) => {
                let sensed: Vec<[f64; 6]> = obs
                    .iter()
                    .map(|o| {
                        let y: [f64; 6] = std::array::from_fn(|i| o[i]);
                        std::array::from_fn(|r| (0..6).map(|c| t[(r, c)] * y[c]).sum())
                    })
                    .collect();
                let y: Vec<f64> = sensed.iter().map(|s| s[dof]).collect();
                let cross = sensed
                    .iter()
                    .flat_map(|s| (0..6).filter(|&d| d != dof).map(move |d| s[d].abs()))
                    .fold(0.0, f64::max)
                    / wave.amp;
                (StepMetrics::of(&y, &wave, |n| n as f64 / fc), cross)
            }
            Err(_) => (StepMetrics::runaway(), f64::INFINITY),
        };
        dofs.push(DofTuning {
            dof: name.to_string(),
            overshoot_pct: metrics.overshoot_pct,
            rise_time_s: metrics.rise_time_s,
            tracking_error_rms_m: metrics.tracking_error_rms_m,
            oscillation_lobes: metrics.oscillation_lobes,
            oscillates: metrics.oscillates(),
            cross_talk_rel: cross,
            meets_5pct_rule: metrics.meets_5pct_rule(),
        });
    }
    Ok(Cube6SquareWave { options: *o, dofs })
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_complex::Complex64;

    /// The 450 kg rigid payload's closed loop made nalgebra's unbounded QR iteration
    /// spin forever (`twr rig info cube6-450` never returned): its eigenvalues now come
    /// back, and they are eigenvalues: they sum to the trace, and `A - lambda I` is
    /// singular for each (smallest singular value at round-off of |A|).
    #[test]
    fn the_rigid_payload_closed_loop_has_its_eigenvalues() {
        let p = Cube6Params::preset("cube6-450").unwrap();
        let d = model::discretise(&p);
        let a = model::closed_loop_matrix(&p, &d);
        let n = a.nrows();
        let eig = twr_core::linalg::eigenvalues(&a).expect("converges");
        assert_eq!(eig.len(), n);
        let trace: f64 = (0..n).map(|i| a[(i, i)]).sum();
        let sum: Complex64 = eig.iter().sum();
        assert!((sum.re - trace).abs() < 1e-9 * n as f64, "{sum} vs {trace}");
        assert!(sum.im.abs() < 1e-9);
        let mut b = a.clone();
        nalgebra::linalg::balancing::balance_parlett_reinsch(&mut b);
        let scale = b.norm();
        for &l in &eig {
            let m = DMatrix::<Complex64>::from_fn(n, n, |i, j| {
                Complex64::new(b[(i, j)], 0.0) - if i == j { l } else { Complex64::new(0.0, 0.0) }
            });
            let s = m.singular_values();
            let smin = s.iter().copied().fold(f64::INFINITY, f64::min);
            assert!(
                smin < 1e-8 * scale,
                "lambda {l}: smallest singular value {smin}"
            );
        }
        let info = info(&p).unwrap();
        assert!(info.stable && info.spectral_radius < 1.0 && info.spectral_radius > 0.9);
    }
}
