//! The hydraulics every virtual table is built of (`MODEL.md`): the rows of one
//! actuator's oil column and of one two-stage valve in a continuous state-space model,
//! and the band-pass whose power spectrum the valves' flow noise has.

use crate::shared::check::{refuse, Refusal};
use nalgebra::DMatrix;
use std::f64::consts::PI;
use twr_core::filter::{butter_highpass, butter_lowpass, Sos};

/// The constants of the two-stage voice-coil valves of a rig (every valve has them;
/// span and valve-loop gain are per valve).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Valves {
    /// Pilot natural frequency w_p, rad/s.
    pub wp: f64,
    /// Pilot damping ratio zeta_p.
    pub zp: f64,
    /// Voice-coil gain K_vc, m/A.
    pub kvc: f64,
    /// Main-stage gain K_ps, 1/s.
    pub kps: f64,
}

/// Where one valve's states and command sit in a continuous model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ValveStates {
    /// Pilot position x_p.
    pub xp: usize,
    /// Pilot velocity v_p.
    pub vp: usize,
    /// Main-stage spool position x_s.
    pub xs: usize,
    /// The column of its command u in the input matrix.
    pub command: usize,
}

impl Valves {
    /// The valves of pilot frequency `pilot_freq_hz` (Hz), damping `pilot_damping`,
    /// voice-coil gain `kvc` (m/A) and main-stage gain `kps` (1/s).
    pub fn new(pilot_freq_hz: f64, pilot_damping: f64, kvc: f64, kps: f64) -> Valves {
        Valves {
            wp: 2.0 * PI * pilot_freq_hz,
            zp: pilot_damping,
            kvc,
            kps,
        }
    }

    /// Writes one valve's rows into `x' = A x + B w`: the pilot
    /// `x_p'' + 2 zeta_p w_p x_p' + w_p^2 x_p = w_p^2 K_vc K_vl (u - span x_s)` and the
    /// main stage `x_s' = K_ps x_p`, for its valve-loop gain `kvl` (A/V) and span (V/m).
    pub fn rows(
        &self,
        a: &mut DMatrix<f64>,
        b: &mut DMatrix<f64>,
        at: ValveStates,
        kvl: f64,
        span: f64,
    ) {
        let (wp, zp, kvc) = (self.wp, self.zp, self.kvc);
        a[(at.xp, at.vp)] = 1.0;
        a[(at.vp, at.xp)] = -wp * wp;
        a[(at.vp, at.vp)] = -2.0 * zp * wp;
        a[(at.vp, at.xs)] = -wp * wp * kvc * kvl * span;
        b[(at.vp, at.command)] = wp * wp * kvc * kvl;
        a[(at.xs, at.xp)] = self.kps;
    }
}

/// The oil column of one actuator (Merritt, with leakage):
/// `F' = K_h (K_q x_s / A + q / A - a') - lambda F`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OilColumn {
    /// Oil-column stiffness K_h, N/m.
    pub kh: f64,
    /// Spool flow gain K_q, m^2/s.
    pub kq: f64,
    /// Piston area A, m^2.
    pub area: f64,
    /// Leakage decay rate lambda, 1/s.
    pub lam: f64,
}

impl OilColumn {
    /// Writes the force row `f` into `x' = A x + B w`: the spool at state `xs`, the
    /// flow disturbance at input `flow`, and the actuator velocity `a'` as
    /// `sum velocity[k].1 x[velocity[k].0]`.
    pub fn rows(
        &self,
        a: &mut DMatrix<f64>,
        b: &mut DMatrix<f64>,
        f: usize,
        xs: usize,
        flow: usize,
        velocity: &[(usize, f64)],
    ) {
        let kh = self.kh;
        a[(f, xs)] = kh * self.kq / self.area;
        for &(c, w) in velocity {
            a[(f, c)] = -kh * w;
        }
        a[(f, f)] = -self.lam;
        b[(f, flow)] = kh / self.area;
    }
}

/// The band-pass whose power spectrum the flow noise of every valve has: Butterworth
/// high-pass of order 2 at `band[0]` and low-pass of order 4 at `band[1]` (Hz), at the
/// controller rate `fc`.
pub(crate) fn flow_noise_band(band: [f64; 2], fc: f64) -> Result<Vec<Sos>, Refusal> {
    let [lo, hi] = band;
    let refused = |e: twr_core::filter::FilterError| {
        refuse(
            "hydraulic_noise_band_hz",
            format!("[{lo}, {hi}]"),
            &e.to_string(),
        )
    };
    let mut sos = butter_highpass(2, lo, fc).map_err(refused)?;
    sos.extend(butter_lowpass(4, hi, fc).map_err(refused)?);
    Ok(sos)
}
