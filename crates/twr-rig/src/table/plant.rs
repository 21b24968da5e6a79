//! The plant of the 2-DOF table as a play steps it between controller samples: its
//! discretisation for one oil temperature, the nonlinear flow law of the valves
//! (orifice factor, flow limit, spool stop) and the three ways of stepping it (exact
//! ZOH for the linear plant, ZOH with the flow correction held per plant step, RK4).

use crate::shared::controller::Dither;
use crate::shared::lti::{to_static, zoh};
use crate::table::model::{self, ix, Mat, MatU, Vecx, NX};
use crate::table::params::RigParams;
use nalgebra::SVector;

/// Columns of one plant step of the flow-corrected path: the states and the inputs.
const NSTEP: usize = NX + model::NU;

/// The discretised plant for one oil temperature.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    /// Continuous modal plant (for RK4).
    a_c: Mat,
    b_c: MatU,
    /// Columns of [Phi | Gamma | dither columns] at the controller rate, for a fast
    /// column-wise update.
    cols: Vec<[f64; NX]>,
    /// Columns of [Phi_h | Gamma_h] over one plant step (the flow-corrected path).
    step_cols: [[f64; NX]; NSTEP],
    /// Effect over one plant step of a unit spool-velocity input on x_S and on x_D,
    /// held over the step (m/s): how a spool on its stop is held there.
    hold_cols: [[f64; NX]; 2],
}

impl Plant {
    /// The plant of `params`, discretised at its plant step and controller rate.
    pub(crate) fn new(params: &RigParams) -> Plant {
        let disc = model::discretise(params);
        let (a, b) = model::continuous_modal(params);
        let mut cols: Vec<[f64; NX]> = Vec::new();
        for j in 0..NX {
            cols.push(std::array::from_fn(|i| disc.phi[(i, j)]));
        }
        for j in 0..model::NU {
            cols.push(std::array::from_fn(|i| disc.gamma[(i, j)]));
        }
        for c in &disc.dither_cols {
            cols.push(std::array::from_fn(|i| c[i]));
        }
        let step_cols: [[f64; NX]; NSTEP] = std::array::from_fn(|j| {
            std::array::from_fn(|i| {
                if j < NX {
                    disc.phi_step[(i, j)]
                } else {
                    disc.gamma_step[(i, j - NX)]
                }
            })
        });
        let mut e = nalgebra::DMatrix::<f64>::zeros(NX, 2);
        e[(ix::XSS, 0)] = 1.0;
        e[(ix::XSD, 1)] = 1.0;
        let (_, hold) = zoh(&a, &e, params.plant_dt());
        let hold_cols = [0, 1].map(|j| std::array::from_fn(|i| hold[(i, j)]));
        Plant {
            a_c: to_static(&a),
            b_c: to_static(&b),
            cols,
            step_cols,
            hold_cols,
        }
    }
}

/// How a play steps the plant between controller samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stepper {
    /// The exact ZOH update over a whole controller sample (linear plant).
    Zoh,
    /// The exact ZOH update over each plant step with the nonlinear flow correction
    /// held as a flow input over the step.
    FlowCorrected,
    /// Fixed-step RK4 of the full nonlinear plant.
    Rk4,
}

impl Stepper {
    /// The stepper of [`RigParams::integration_method`].
    pub(crate) fn of(params: &RigParams) -> Stepper {
        match params.integration_method() {
            "rk4" => Stepper::Rk4,
            "zoh" => Stepper::Zoh,
            _ => Stepper::FlowCorrected,
        }
    }
}

/// How one play steps its plant over a controller sample.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stepping<'a> {
    /// The plant of the play's oil temperature.
    pub plant: &'a Plant,
    /// Which integration.
    pub stepper: Stepper,
    /// The valves' flow law.
    pub law: FlowLaw,
    /// Plant steps per controller sample.
    pub nsub: usize,
    /// The plant step, s.
    pub hstep: f64,
    /// RK4 steps per plant step.
    pub rk4_substeps: usize,
    /// Whether the flow noise is on (the ZOH update skips its columns when off).
    pub noise_on: bool,
}

impl<'a> Stepping<'a> {
    /// The stepping of `params` on `plant`.
    pub(crate) fn new(params: &RigParams, plant: &'a Plant, stepper: Stepper) -> Stepping<'a> {
        Stepping {
            plant,
            stepper,
            law: FlowLaw::new(params),
            nsub: params.plant_steps_per_sample,
            hstep: params.plant_dt(),
            rk4_substeps: params.rk4_substeps,
            noise_on: params.noise,
        }
    }

    /// The plant over one controller sample with the modal valve commands `u` (V)
    /// held and the modal flow noise `q` (m^3/s), the dither added per plant step.
    /// `c_prev` is the flow-corrected path's correction of the previous plant step.
    #[inline(always)]
    pub(crate) fn sample(
        &self,
        x: &mut Vecx,
        c_prev: &mut [f64; 2],
        dither: &mut Dither,
        u: [f64; 2],
        q: [f64; 2],
    ) {
        let plant = self.plant;
        let [qs, qd] = q;
        match self.stepper {
            Stepper::Rk4 => {
                for _ in 0..self.nsub {
                    let w = SVector::<f64, 4>::new(u[0] + dither.command(), u[1], qs, qd);
                    rk4_step(self.rk4_substeps, &self.law, plant, x, &w, self.hstep);
                    dither.advance();
                }
            }
            Stepper::FlowCorrected => {
                let mut xa: [f64; NX] = (*x).into();
                for _ in 0..self.nsub {
                    let w = [u[0] + dither.command(), u[1], qs, qd];
                    flow_corrected_step(&self.law, plant, &mut xa, c_prev, w);
                    dither.advance();
                }
                *x = Vecx::from(xa);
            }
            Stepper::Zoh => *x = self.zoh_sample(x, dither, [u[0], u[1], qs, qd]),
        }
    }

    /// The exact ZOH update over a controller sample, column by column:
    /// `x <- Phi x + Gamma w + sum_j dither_j d_j`.
    #[inline(always)]
    fn zoh_sample(&self, x: &Vecx, dither: &mut Dither, w: [f64; 4]) -> Vecx {
        let mut xn = [0.0f64; NX];
        let (phi_cols, rest) = self.plant.cols.split_at(NX);
        let (gam_cols, dith_cols) = rest.split_at(model::NU);
        for (col, &c) in phi_cols.iter().zip(x.iter()) {
            axpy(&mut xn, col, c);
        }
        // the flow-noise columns only when noise is on (they would add zeros)
        let nw = if self.noise_on { model::NU } else { 2 };
        for (col, &c) in gam_cols[..nw].iter().zip(w.iter()) {
            axpy(&mut xn, col, c);
        }
        if dither.amplitude != 0.0 {
            for col in dith_cols {
                axpy(&mut xn, col, dither.command());
                dither.advance();
            }
        }
        Vecx::from(xn)
    }
}

/// The nonlinear flow law of a valve, as constants for the hot loop.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FlowLaw {
    kq: f64,
    /// K_h / A: force rate per unit of flow, N/m^3.
    kh_a: f64,
    inv_area: f64,
    inv_ps: f64,
    orifice: bool,
    /// Flow limit, m^3/s (infinite when off).
    limit: f64,
    /// Spool stop, m (infinite when off).
    stop: f64,
    /// Main-stage gain K_ps (spool velocity per pilot displacement), 1/s.
    kps: f64,
}

/// Width of the band of `1 - sgn(x_s) p_L / P_s` around zero where the orifice
/// factor is linear instead of a square root: a finite slope, so the flow stays smooth
/// and the integration stable as |p_L| reaches P_s (within 0.1 % of it).
const ORIFICE_LINEAR_BAND: f64 = 1e-3;

/// The orifice factor g(r) for r = 1 - sgn(x_s) p_L / P_s: sqrt(r) for r >= the
/// band, sgn(r) sqrt(|r|) beyond P_s (the flow reverses into the supply, pushing the
/// load pressure back), and linear through zero inside the band (continuous at its
/// edges).
#[inline(always)]
fn orifice_factor(r: f64) -> f64 {
    if r >= ORIFICE_LINEAR_BAND {
        r.sqrt()
    } else if r <= -ORIFICE_LINEAR_BAND {
        -(-r).sqrt()
    } else {
        r / ORIFICE_LINEAR_BAND.sqrt()
    }
}

impl FlowLaw {
    /// The flow law of `p`'s valves.
    pub(crate) fn new(p: &RigParams) -> FlowLaw {
        FlowLaw {
            kq: p.spool_flow_gain_m2_per_s,
            kh_a: p.hydraulic_stiffness() / p.piston_area_m2,
            inv_area: 1.0 / p.piston_area_m2,
            inv_ps: 1.0 / p.supply_pressure_pa,
            orifice: p.orifice_nonlinearity,
            limit: if p.flow_limit_m3_per_s > 0.0 {
                p.flow_limit_m3_per_s
            } else {
                f64::INFINITY
            },
            stop: if p.spool_saturation {
                p.spool_stop_m()
            } else {
                f64::INFINITY
            },
            kps: p.main_stage_gain_per_s,
        }
    }

    /// Flow of one valve less the linear model's K_q x_s, m^3/s: the spool stop, the
    /// flow limit and the orifice factor at spool position `xs` (m) and load pressure
    /// `pl` (Pa).
    #[inline(always)]
    fn correction(&self, xs: f64, pl: f64) -> f64 {
        let q_lin = self.kq * xs;
        let mut q = (self.kq * xs.clamp(-self.stop, self.stop)).clamp(-self.limit, self.limit);
        if self.orifice {
            let s = if xs >= 0.0 { 1.0 } else { -1.0 };
            q *= orifice_factor(1.0 - s * pl * self.inv_ps);
        }
        q - q_lin
    }

    /// Modal flow corrections [S, D] of the state (pair-modal coordinates), m^3/s.
    #[inline(always)]
    fn modal_correction(&self, x: &[f64; NX]) -> [f64; 2] {
        let c1 = self.correction(
            x[ix::XSS] + x[ix::XSD],
            (x[ix::FS] + x[ix::FD]) * self.inv_area,
        );
        let c2 = self.correction(
            x[ix::XSS] - x[ix::XSD],
            (x[ix::FS] - x[ix::FD]) * self.inv_area,
        );
        [0.5 * (c1 + c2), 0.5 * (c1 - c2)]
    }

    /// Modal spool-velocity inputs [S, D] (m/s) over a plant step from `x0` that hold
    /// each spool on its stop: for a spool on its stop pushing outward, minus its
    /// velocity; for one that reaches its stop during the step (inside at `x0`, beyond
    /// it after the free linear step `x1`), minus its velocity at the crossing for the
    /// part of the step after it (first order in the crossing time); zero otherwise.
    #[inline(always)]
    fn spool_hold(&self, x0: &[f64; NX], x1: &[f64; NX]) -> [f64; 2] {
        let on = self.stop * (1.0 - 1e-12);
        let xs = |x: &[f64; NX]| [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let v = |x: &[f64; NX]| {
            [
                self.kps * (x[ix::XPS] + x[ix::XPD]),
                self.kps * (x[ix::XPS] - x[ix::XPD]),
            ]
        };
        let (s0, s1, v0) = (xs(x0), xs(x1), v(x0));
        let h = [0, 1].map(|i| {
            if s0[i].abs() >= on {
                // on the stop: held while it pushes outward
                if v0[i] * s0[i] > 0.0 {
                    -v0[i]
                } else {
                    0.0
                }
            } else if s1[i].abs() > self.stop {
                let lim = self.stop.copysign(s1[i]);
                let th = ((lim - s0[i]) / (s1[i] - s0[i])).clamp(0.0, 1.0);
                let vc = v0[i] + th * (v(x1)[i] - v0[i]);
                if vc * s1[i] > 0.0 {
                    -vc * (1.0 - th)
                } else {
                    0.0
                }
            } else {
                0.0
            }
        });
        [0.5 * (h[0] + h[1]), 0.5 * (h[0] - h[1])]
    }

    /// A spool that was held on its stop over a step and still pushes outward at the
    /// step's end is on the stop (the hold input cancels only the initial velocity, so
    /// the linear step leaves it a little inside).
    #[inline(always)]
    fn keep_on_stop(&self, x: &mut [f64; NX]) {
        let mut xs = [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let v = [
            self.kps * (x[ix::XPS] + x[ix::XPD]),
            self.kps * (x[ix::XPS] - x[ix::XPD]),
        ];
        let mut moved = false;
        for i in 0..2 {
            if xs[i].abs() >= 0.99 * self.stop && v[i] * xs[i] > 0.0 {
                xs[i] = self.stop.copysign(xs[i]);
                moved = true;
            }
        }
        if moved {
            x[ix::XSS] = 0.5 * (xs[0] + xs[1]);
            x[ix::XSD] = 0.5 * (xs[0] - xs[1]);
        }
    }

    /// Puts spools that passed their stop back on it (the stop absorbs the spool's
    /// motion: nothing winds up beyond it).
    #[inline(always)]
    fn project(&self, x: &mut [f64; NX]) {
        let xs1 = x[ix::XSS] + x[ix::XSD];
        let xs2 = x[ix::XSS] - x[ix::XSD];
        if xs1.abs() > self.stop || xs2.abs() > self.stop {
            let (s1, s2) = (
                xs1.clamp(-self.stop, self.stop),
                xs2.clamp(-self.stop, self.stop),
            );
            x[ix::XSS] = 0.5 * (s1 + s2);
            x[ix::XSD] = 0.5 * (s1 - s2);
        }
    }
}

/// One plant step of the flow-corrected integrator: the exact ZOH step of the linear
/// plant, `x <- Phi_h x + Gamma_h [u_S, u_D, q_S + c_S, q_D + c_D]`, with the nonlinear
/// flow correction c (spool stop, flow limit, orifice factor; `FlowLaw::correction`)
/// entering as a flow input held over the step. `u` holds the modal valve commands
/// (dither included) and the modal flow noise; `c_prev` the previous step's
/// correction.
///
/// - The correction is extrapolated to the step's midpoint from this step's and the
///   previous one's, `1.5 c_k - 0.5 c_(k-1)` (second order, like Adams-Bashforth 2;
///   holding c_k alone is first order and ten times less accurate, see the test
///   `flow_corrected_zoh_matches_fine_rk4`).
/// - A spool on its stop that pushes outward is held there by a spool-velocity input
///   cancelling its velocity; a spool that reaches its stop during the step is held
///   from the crossing on (first order in the crossing time), and a held spool still
///   pushing outward at the step's end is put exactly on the stop. So the oil column
///   sees the flow of a spool that stops, and the pilot stage sees the spool where it
///   is: no windup beyond the stop.
#[inline(always)]
fn flow_corrected_step(
    law: &FlowLaw,
    plant: &Plant,
    x: &mut [f64; NX],
    c_prev: &mut [f64; 2],
    u: [f64; 4],
) {
    let c = law.modal_correction(x);
    let mut v = [0.0f64; NSTEP];
    v[..NX].copy_from_slice(x);
    v[NX..].copy_from_slice(&[
        u[0],
        u[1],
        u[2] + 1.5 * c[0] - 0.5 * c_prev[0],
        u[3] + 1.5 * c[1] - 0.5 * c_prev[1],
    ]);
    *c_prev = c;
    // four partial sums: a dependency chain a quarter as long as one running sum
    let mut acc = [[0.0f64; NX]; 4];
    for j in (0..NSTEP).step_by(4) {
        for q in 0..4 {
            axpy(&mut acc[q], &plant.step_cols[j + q], v[j + q]);
        }
    }
    let mut xn = [0.0f64; NX];
    for i in 0..NX {
        xn[i] = (acc[0][i] + acc[1][i]) + (acc[2][i] + acc[3][i]);
    }
    if law.stop.is_finite() {
        let hold = law.spool_hold(x, &xn);
        if hold != [0.0, 0.0] {
            axpy(&mut xn, &plant.hold_cols[0], hold[0]);
            axpy(&mut xn, &plant.hold_cols[1], hold[1]);
            law.keep_on_stop(&mut xn);
        }
        law.project(&mut xn);
    }
    *x = xn;
}

/// The state derivative of the nonlinear plant.
fn deriv(law: &FlowLaw, plant: &Plant, x: &Vecx, w: &SVector<f64, 4>) -> Vecx {
    let mut dx = plant.a_c * x + plant.b_c * w;
    let xa: [f64; NX] = (*x).into();
    let [cs, cd] = law.modal_correction(&xa);
    dx[ix::FS] += law.kh_a * cs;
    dx[ix::FD] += law.kh_a * cd;
    if law.stop.is_finite() {
        // a spool on its stop does not move further out
        let xs = [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let mut v = [
            law.kps * (x[ix::XPS] + x[ix::XPD]),
            law.kps * (x[ix::XPS] - x[ix::XPD]),
        ];
        for i in 0..2 {
            if xs[i].abs() >= law.stop && v[i] * xs[i] > 0.0 {
                v[i] = 0.0;
            }
        }
        dx[ix::XSS] = 0.5 * (v[0] + v[1]);
        dx[ix::XSD] = 0.5 * (v[0] - v[1]);
    }
    dx
}

/// `n` RK4 steps over `h` seconds of the full nonlinear plant, inputs `w` held.
fn rk4_step(n: usize, law: &FlowLaw, plant: &Plant, x: &mut Vecx, w: &SVector<f64, 4>, h: f64) {
    let hs = h / n as f64;
    for _ in 0..n {
        let k1 = deriv(law, plant, x, w);
        let k2 = deriv(law, plant, &(*x + k1 * (hs / 2.0)), w);
        let k3 = deriv(law, plant, &(*x + k2 * (hs / 2.0)), w);
        let k4 = deriv(law, plant, &(*x + k3 * hs), w);
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
        let mut xa: [f64; NX] = (*x).into();
        law.project(&mut xa);
        *x = Vecx::from(xa);
    }
}

/// `y += col c`.
#[inline(always)]
fn axpy(y: &mut [f64; NX], col: &[f64; NX], c: f64) {
    for i in 0..NX {
        y[i] += col[i] * c;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_factor_is_a_guarded_signed_square_root() {
        for r in [0.0025, 0.3, 1.0, 1.7, 2.0] {
            assert_eq!(orifice_factor(r), r.sqrt());
            assert_eq!(orifice_factor(-r), -r.sqrt());
        }
        // continuous at the edges of the linear band, finite slope inside it
        let b = ORIFICE_LINEAR_BAND;
        assert!((orifice_factor(b * (1.0 - 1e-12)) - b.sqrt()).abs() < 1e-12);
        assert_eq!(orifice_factor(0.0), 0.0);
        let slope = (orifice_factor(b / 2.0) - orifice_factor(-b / 2.0)) / b;
        assert!((slope - 1.0 / b.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn flow_law_of_the_lab_valve() {
        let mut p = RigParams::default();
        p.apply_physics(crate::Physics::Lab);
        let law = FlowLaw::new(&p);
        let (kq, ps) = (p.spool_flow_gain_m2_per_s, p.supply_pressure_pa);
        let flow = |xs: f64, pl: f64| kq * xs + law.correction(xs, pl);
        let xs = 4e-4;
        // no load: the linear flow; Merritt's law q = K_q x_s sqrt(1 - sgn(x_s) p_L/P_s)
        assert_eq!(flow(xs, 0.0), kq * xs);
        assert!((flow(xs, 0.75 * ps) - 0.5 * kq * xs).abs() < 1e-18);
        assert!((flow(-xs, 0.75 * ps) + kq * xs * 1.75f64.sqrt()).abs() < 1e-18);
        assert!((flow(-xs, -0.75 * ps) + 0.5 * kq * xs).abs() < 1e-18);
        // at and beyond P_s: no flow, then reversed flow into the supply
        assert_eq!(flow(xs, ps), 0.0);
        assert!((flow(xs, 1.25 * ps) + 0.5 * kq * xs).abs() < 1e-18);
        // the spool stop caps the opening at the rated flow
        let stop = p.spool_stop_m();
        assert_eq!(flow(3.0 * stop, 0.0), p.rated_flow_m3_per_s);
        assert_eq!(flow(-3.0 * stop, 0.0), -p.rated_flow_m3_per_s);
        assert!((flow(3.0 * stop, 0.75 * ps) - 0.5 * p.rated_flow_m3_per_s).abs() < 1e-18);
    }
}
