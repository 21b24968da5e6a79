//! The linear analysis of the 2-DOF table from its model and parameters alone: the
//! oil-column modes, the poles of the digital closed loop and the stability check a
//! play relies on (`RigParams::check_closed_loop_stable`).

use crate::shared::modal::{
    continuous, eigenvalues, eigenvector, is_stable, oscillatory_eigenvalues, sort_by_magnitude,
    Mode, Pole, Unbounded, NO_POLES,
};
use crate::table::model::{self, NX};
use crate::table::params::{RigParamError, RigParams};
use num_complex::Complex64;
use std::f64::consts::PI;

/// Oscillatory modes of the hydraulic and mechanical subsystem with the spools fixed
/// (states z, theta, z', theta', F1, F2), from the eigenvalues of its continuous state
/// matrix, sorted by frequency.
pub fn oil_column_modes(p: &RigParams) -> Vec<Mode> {
    let (a, _) = model::continuous_physical(p);
    let raw = a.view((0, 0), (6, 6)).into_owned();
    let half_d = p.actuator_spacing_m / 2.0;
    let mut modes: Vec<Mode> = oscillatory_eigenvalues(&raw)
        .into_iter()
        .map(|l| {
            let v = eigenvector(&raw, l);
            let dof = if v[0].norm() >= (v[1] * half_d).norm() {
                "Z"
            } else {
                "pitch"
            };
            Mode::of(l, dof)
        })
        .collect();
    modes.sort_by(|a, b| a.freq_hz.total_cmp(&b.freq_hz));
    modes
}

/// Poles of the discrete linear closed loop, sorted by |z| descending.
pub fn closed_loop_poles(p: &RigParams) -> Vec<Pole> {
    let m = model::closed_loop_matrix(p);
    let tc = p.controller_dt();
    let mut poles: Vec<Pole> = eigenvalues(&m)
        .into_iter()
        .map(|z| Pole::new(z, continuous(z, |l| l / tc), Unbounded::Infinite))
        .collect();
    sort_by_magnitude(&mut poles);
    // drop the exact zeros that the derivative-filter states give when K_d = 0 (|z| = 0
    // maps to s = -inf, which JSON cannot carry); a NaN (no convergence) stays
    poles.retain(|q| q.z_abs != 0.0);
    poles
}

impl RigParams {
    /// Refuses a rig whose linear closed loop (controller, one sample of delay, plant;
    /// `twr rig info`'s poles) is unstable, naming the modal loop, the pole and its
    /// magnitude. Call it before playing a drive: an unstable loop diverges whatever
    /// the drive.
    ///
    /// The pole of largest |z| is refused when |z| >= 1 - 1e-12 (the bound of
    /// `RigInfo::stable`), with the modal loop whose sensed coordinate its mode moves
    /// most.
    pub fn check_closed_loop_stable(&self) -> Result<(), RigParamError> {
        let m = model::closed_loop_matrix(self);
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
        if is_stable(z.norm()) {
            return Ok(());
        }
        Err(self.unstable(z, &eigenvector(&m, z)))
    }

    /// The refusal of the unstable pole `z` whose mode shape is `v`, naming the modal
    /// loop whose sensed coordinate (Z_s = cz.x, P_s = cp.x, both in m, so comparable
    /// whatever the scaling of the other states) the mode moves most.
    fn unstable(&self, z: Complex64, v: &[Complex64]) -> RigParamError {
        let (cz, cp) = model::sensed_modal_rows(self);
        let proj = |row: &[f64; NX]| -> f64 {
            row.iter()
                .zip(v)
                .map(|(c, vi)| vi * *c)
                .sum::<Complex64>()
                .norm()
        };
        let (loop_name, g, key) = if proj(&cz) >= proj(&cp) {
            ("Z", &self.pid_z, "pid_z")
        } else {
            ("pitch", &self.pid_pitch, "pid_pitch")
        };
        let tc = self.controller_dt();
        // |z| >= 1 here, so ln(z) exists
        let s = continuous(z, |l| l / tc);
        RigParamError::ClosedLoopUnstable {
            source_name: "rig parameters".into(),
            loop_name: loop_name.into(),
            z_re: z.re,
            z_im: z.im,
            magnitude: z.norm(),
            s_re: s.re,
            freq_hz: s.norm() / (2.0 * PI),
            controller_rate_hz: self.controller_rate_hz,
            gains: format!(
                "{key}.kp = {} V/m, {key}.ki = {} V/(m s), {key}.kd = {} V s/m",
                g.kp, g.ki, g.kd
            ),
        }
    }
}
