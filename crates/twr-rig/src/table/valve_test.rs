//! The valve test mode of the table (paper 3.2-3.3): the position loop opened and the
//! actuators held, the valve command applied directly to each valve's spool loop and
//! the spool position read from its spool LVDT.

use crate::shared::acquisition::{check_drive_units, empty_response, interpolate, padded_response};
use crate::shared::hydraulics::{ValveStates, Valves};
use crate::shared::lti::to_static;
use crate::shared::streams;
use crate::table::model::valves;
use crate::table::params::{RigParamError, RigParams};
use nalgebra::{DMatrix, SMatrix, SVector};
use std::f64::consts::PI;
use twr_core::rig::check_drive_channels;
use twr_core::{Rig, RigError, Signals};

/// Drive channels of the valve test mode: the valve commands, V.
pub const VALVE_DRIVE_CHANNELS: [&str; 2] = ["u1", "u2"];
/// Observed channels of the valve test mode: the valve commands as acquired (V) and
/// the spool positions (m).
pub const VALVE_OBSERVED_CHANNELS: [&str; 4] = ["u1", "u2", "spool1", "spool2"];
const VALVE_OBSERVED_UNITS: [&str; 4] = ["V", "V", "m", "m"];

type M3 = SMatrix<f64, 3, 3>;
type V3 = SVector<f64, 3>;

/// The table in valve test mode, playable as a [`Rig`]: drive `u1`, `u2` (V, the
/// command of each valve, the dither added on top), observe `u1`, `u2` (the commands,
/// V) and `spool1`, `spool2` (spool positions, m, with `spool_noise_rms_m` of
/// measurement noise when `noise` is on). The actuators are held, so the two spool
/// loops (pilot stage, main stage, span feedback and valve-loop gain K_vl) run alone.
///
/// Drives may be sampled at up to the plant rate (1 / plant step, 20 kHz by default);
/// the valve loop is simulated exactly at the plant step for the command interpolated
/// linearly between drive samples (first-order hold; the dither held per step), and the outputs are point-sampled (a scope, no
/// anti-alias filter) at the plant step nearest to each drive sample. Each play starts
/// from rest; play k of a rig made with `seed` draws ChaCha8 stream k of the seed.
#[derive(Debug, Clone)]
pub struct ValveTestRig {
    params: RigParams,
    seed: u64,
    plays: u64,
    phi: [M3; 2],
    gam: [V3; 2],
    /// Response to a unit ramp of the command over one plant step (first-order hold).
    gam1: [V3; 2],
}

impl ValveTestRig {
    /// Builds the valve test mode for a table (validating the parameters).
    pub fn new(params: RigParams, seed: u64) -> Result<ValveTestRig, RigParamError> {
        params.validate()?;
        let h = params.plant_dt();
        let valves = valves(&params);
        let loops: [(M3, V3, V3); 2] = std::array::from_fn(|i| {
            spool_loop(
                &valves,
                params.valve_loop_gain_a_per_v[i],
                params.valve_span_v_per_m[i],
                h,
            )
        });
        Ok(ValveTestRig {
            params,
            seed,
            plays: 0,
            phi: loops.map(|l| l.0),
            gam: loops.map(|l| l.1),
            gam1: loops.map(|l| l.2),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &RigParams {
        &self.params
    }

    /// Sets the number of the next play (its noise stream).
    pub fn set_plays(&mut self, plays: u64) {
        self.plays = plays;
    }
}

/// One valve's spool loop (pilot, main stage, span feedback and valve-loop gain `kvl`)
/// over a plant step of `h` seconds, exact for a command linear over the step:
/// `exp([[A h, B h, 0], [0, 0, 1], [0, 0, 0]]) = [[Phi, Gamma0, Gamma1], ...]`.
fn spool_loop(valves: &Valves, kvl: f64, span: f64, h: f64) -> (M3, V3, V3) {
    let mut a = DMatrix::<f64>::zeros(3, 3);
    let mut b = DMatrix::<f64>::zeros(3, 1);
    let at = ValveStates {
        xp: 0,
        vp: 1,
        xs: 2,
        command: 0,
    };
    valves.rows(&mut a, &mut b, at, kvl, span);
    let mut aug = DMatrix::<f64>::zeros(5, 5);
    aug.view_mut((0, 0), (3, 3)).copy_from(&(&a * h));
    aug.view_mut((0, 3), (3, 1)).copy_from(&(&b * h));
    aug[(3, 4)] = 1.0;
    let e = aug.exp();
    (
        to_static(&e.view((0, 0), (3, 3)).into_owned()),
        to_static(&e.view((0, 3), (3, 1)).into_owned()),
        to_static(&e.view((0, 4), (3, 1)).into_owned()),
    )
}

impl Rig for ValveTestRig {
    fn drive_channels(&self) -> Vec<String> {
        VALVE_DRIVE_CHANNELS.iter().map(|s| s.to_string()).collect()
    }

    fn observed_channels(&self) -> Vec<String> {
        VALVE_OBSERVED_CHANNELS
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError> {
        check_drive_channels(&self.drive_channels(), drive)?;
        check_drive_units(drive, "V", "valve commands (a voltage)")?;
        let fs = drive.fs();
        let fp = 1.0 / self.params.plant_dt();
        if !(fs.is_finite() && fs > 0.0 && fs <= fp) {
            return Err(RigError::SampleRate {
                fs,
                reason: format!("the valve test mode plays drives sampled at up to {fp} Hz"),
            });
        }
        let n = drive.len();
        let names = self.observed_channels();
        let units: Vec<String> = VALVE_OBSERVED_UNITS.iter().map(|s| s.to_string()).collect();
        if n == 0 {
            return empty_response(fs, names, units);
        }
        let p = &self.params;
        let mut rng = streams::stream(self.seed, self.plays);
        self.plays += 1;
        let noise = if p.noise { p.spool_noise_rms_m } else { 0.0 };
        let d = [drive.channel(0), drive.channel(1)];
        let ratio = fp / fs;
        let last = ((n - 1) as f64 * ratio).round() as usize;
        let damp = p.dither_amplitude_v();
        let wd = 2.0 * PI * p.dither_freq_hz / fp;
        // the spool stop of `spool_saturation` (a projection after each exact step)
        let stop = if p.spool_saturation {
            p.spool_stop_m()
        } else {
            f64::INFINITY
        };
        let mut x = [V3::zeros(); 2];
        let mut out: Vec<Vec<f64>> = (0..4).map(|_| Vec::with_capacity(n)).collect();
        let mut next_i = 0usize;
        let cmd = |m: usize| -> [f64; 2] {
            let q = m as f64 / ratio;
            std::array::from_fn(|c| interpolate(d[c], q))
        };
        let mut u = cmd(0);
        for m in 0..=last {
            let u_next = cmd(m + 1);
            while next_i < n && (next_i as f64 * ratio).round() as usize == m {
                for c in 0..2 {
                    let w: f64 = if noise > 0.0 {
                        streams::normal(&mut rng)
                    } else {
                        0.0
                    };
                    out[c].push(u[c]);
                    out[2 + c].push(x[c][2] + noise * w);
                }
                next_i += 1;
            }
            let dith = damp * (wd * m as f64).sin();
            for c in 0..2 {
                x[c] = self.phi[c] * x[c]
                    + self.gam[c] * (u[c] + dith)
                    + self.gam1[c] * (u_next[c] - u[c]);
                if x[c][2].abs() > stop {
                    x[c][2] = stop.copysign(x[c][2]);
                }
            }
            u = u_next;
        }
        padded_response(fs, names, units, out, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_gain_is_one_over_span_and_bandwidth_follows_k_vl() {
        let mut p = RigParams::preset("D").unwrap();
        p.dither_fraction = 0.0;
        let mut rig = ValveTestRig::new(p.clone(), 0).unwrap();
        let fs = 20_000.0;
        let n = 2000;
        let step = vec![1.0; n];
        let d = Signals::from_channels(fs, &["u1", "u2"], vec![step.clone(), step]).unwrap();
        let r = rig.play(&d).unwrap();
        let s1 = r.by_name("spool1").unwrap();
        let s2 = r.by_name("spool2").unwrap();
        assert!((s1[n - 1] - 1e-4).abs() < 1e-9, "{}", s1[n - 1]);
        assert!((s2[n - 1] - 1e-4).abs() < 1e-9, "{}", s2[n - 1]);
        // first-order-like: 63 % at about 1/w_v; valve 1 (K_vl +2.5 %) is faster
        let t63 = |s: &[f64]| s.iter().position(|v| *v >= 0.632e-4).unwrap();
        let w = p.valve_bandwidth();
        let t1 = t63(s1) as f64 / fs;
        assert!((t1 * w[0] - 1.0).abs() < 0.3, "t63 {t1} s, w_v {}", w[0]);
        assert!(t63(s1) <= t63(s2));
    }
}
