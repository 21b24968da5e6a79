//! The linear plant of the 6-DOF table in state-space form, its exact discretisation
//! at the controller rate, the output rows and the discrete closed loop.
//!
//! State (physical coordinates, SI):
//! - mechanics and hydraulics, `nm` states: `q` (6: x y z roll pitch yaw about O, m and
//!   rad), `q'` (6), actuator forces `F` (6, order `x1 x2 y1 y2 z1 z2`, N) and, with
//!   the quarter car, the spindle `x_u y_u z_u`, the body `z_b` and their velocities (8);
//! - valves, 18 states after them: per actuator `[x_p, v_p, x_s]` (pilot position and
//!   velocity, main-stage spool position).
//!
//! Inputs: valve commands `u` (6, V), valve flow disturbances (6, m^3/s) and, with the
//! quarter car, the nonlinear part of the suspension force (1, N, pushing wheel and
//! body apart).
//!
//! The valves do not depend on the mechanics (their spool loop is closed inside the
//! valve), so the state matrix is block triangular, `[[A_mm, A_mv], [0, A_vv]]` with
//! `A_vv` block diagonal (one 3 x 3 block per valve). The simulation keeps that
//! structure after discretisation.

use crate::cube6::params::{Cube6Params, QuarterCar};
use crate::shared::controller::{DiscretePid, LoopStates};
use crate::shared::hydraulics::{OilColumn, ValveStates, Valves};
use crate::shared::lti::zoh;
use nalgebra::{DMatrix, Matrix6, SMatrix};
use twr_core::kinematics::{point_jacobian, CubeGeometry};

/// Index of the first force state.
pub const IF: usize = 12;
/// Index of the first quarter-car state (spindle x, y, z, body z, then velocities).
pub const IQ: usize = 18;
/// Number of valve states.
pub const NV: usize = 18;
/// Number of valve command / flow inputs.
pub const NA: usize = 6;

/// Sizes of the plant of one parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Mechanical and hydraulic states (18, or 26 with the quarter car).
    pub nm: usize,
    /// All states.
    pub n: usize,
    /// Inputs: 6 commands, 6 flows and, with the quarter car, the correction force.
    pub ni: usize,
    /// Whether the quarter car is on the table.
    pub qc: bool,
}

impl Dims {
    /// Sizes for these parameters.
    pub fn of(p: &Cube6Params) -> Dims {
        let qc = p.quarter_car().is_some();
        let nm = if qc { 26 } else { 18 };
        Dims {
            nm,
            n: nm + NV,
            ni: 12 + usize::from(qc),
            qc,
        }
    }

    /// Index of valve `i`'s state `s` (0 pilot position, 1 pilot velocity, 2 spool).
    pub fn valve(&self, i: usize, s: usize) -> usize {
        self.nm + 3 * i + s
    }
}

/// The actuator Jacobian `J` (6 x 6, `a = J q`) of the layout.
pub fn jacobian6(g: &CubeGeometry) -> Matrix6<f64> {
    let j = g.jacobian();
    Matrix6::from_fn(|r, c| j[(r, c)])
}

/// The damping matrix on `q'` from the parasitic actuator damping and the bearings'
/// cross-coupling: `J^T C_a J + sum_i c_b P_i^T (I - n_i n_i^T) P_i`.
pub fn damping_matrix(p: &Cube6Params) -> Matrix6<f64> {
    let g = p.geometry();
    let j = jacobian6(&g);
    let ca = Matrix6::from_diagonal(&nalgebra::Vector6::from(p.parasitic_damping_n_s_per_m));
    let mut d = j.transpose() * ca * j;
    for a in g.actuators() {
        let pj = point_jacobian(a.r);
        let pm = SMatrix::<f64, 3, 6>::from_fn(|r, c| pj[r][c]);
        let n = nalgebra::Vector3::from(a.n);
        let perp = nalgebra::Matrix3::identity() - n * n.transpose();
        d += pm.transpose() * perp * pm * p.bearing_damping_n_s_per_m;
    }
    d
}

/// The continuous plant `x' = A x + B w` (see the module documentation).
pub fn continuous(p: &Cube6Params) -> (DMatrix<f64>, DMatrix<f64>) {
    let dm = Dims::of(p);
    let n = dm.n;
    let g = p.geometry();
    let j = jacobian6(&g);
    let mp = p.mass_properties();
    let minv = mp
        .mass_matrix
        .try_inverse()
        .unwrap_or_else(Matrix6::identity);
    let damp = damping_matrix(p);
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DMatrix::<f64>::zeros(n, dm.ni);
    // generalised forces on the table: Jt F - D q' (+ the quarter car's reactions)
    // q'' = M^-1 (...): the generalised-force rows first, multiplied by M^-1 after
    let mut qf = DMatrix::<f64>::zeros(6, n);
    for r in 0..6 {
        a[(r, 6 + r)] = 1.0;
        for c in 0..6 {
            qf[(r, IF + c)] = j[(c, r)];
            qf[(r, 6 + c)] = -damp[(r, c)];
        }
    }
    if let Some(q) = p.quarter_car() {
        quarter_car_rows(q, &mut a, &mut qf, &mut b);
    }
    let acc = DMatrix::from_fn(6, 6, |r, c| minv[(r, c)]) * &qf;
    for r in 0..6 {
        for c in 0..n {
            a[(6 + r, c)] = acc[(r, c)];
        }
    }
    actuator_rows(p, &j, dm, &mut a, &mut b);
    (a, b)
}

/// Every actuator's oil column and valve: `F' = K_h (K_q xs / A + q / A - a') - lam F`
/// with `a' = J q'`, and the valve's pilot and main stage.
fn actuator_rows(
    p: &Cube6Params,
    j: &Matrix6<f64>,
    dm: Dims,
    a: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) {
    // per-actuator derived quantities have their one home in the 2-DOF parameters
    let v = p.pair_view(0);
    let column = OilColumn {
        kh: v.hydraulic_stiffness(),
        kq: p.spool_flow_gain_m2_per_s,
        area: p.piston_area_m2,
        lam: v.leakage_rate(),
    };
    let valves = Valves::new(
        p.pilot_freq_hz,
        p.pilot_damping,
        p.voice_coil_gain_m_per_a,
        p.main_stage_gain_per_s,
    );
    for i in 0..6 {
        let velocity: [(usize, f64); 6] = std::array::from_fn(|c| (6 + c, j[(i, c)]));
        column.rows(a, b, IF + i, dm.valve(i, 2), NA + i, &velocity);
        let at = ValveStates {
            xp: dm.valve(i, 0),
            vp: dm.valve(i, 1),
            xs: dm.valve(i, 2),
            command: i,
        };
        valves.rows(
            a,
            b,
            at,
            p.valve_loop_gain_a_per_v[i],
            p.valve_span_v_per_m[i],
        );
    }
}

/// The quarter car's rows: its own accelerations in `a` (and the correction input in
/// `b`) and its reactions on the table in the generalised-force rows `qf`.
fn quarter_car_rows(
    q: &QuarterCar,
    a: &mut DMatrix<f64>,
    qf: &mut DMatrix<f64>,
    b: &mut DMatrix<f64>,
) {
    let pc = point_jacobian(q.contact_m);
    let (xu, yu, zu, zb) = (IQ, IQ + 1, IQ + 2, IQ + 3);
    let vel = |s: usize| s + 4;
    for s in 0..4 {
        a[(s + IQ, vel(s + IQ))] = 1.0;
    }
    let mu = q.unsprung_mass_kg;
    let mb = q.body_mass_kg;
    let cs = q.linear_damping();
    let ks = q.suspension_stiffness_n_per_m;
    // the force on the spindle from the table along axis k: k_k (u_c,k - u_k) + c_k (..)'
    let springs = [
        (0, xu, q.bush_stiffness_n_per_m, q.bush_damping_n_s_per_m),
        (1, yu, q.bush_stiffness_n_per_m, q.bush_damping_n_s_per_m),
        (2, zu, q.tyre_stiffness_n_per_m, q.tyre_damping_n_s_per_m),
    ];
    for (k, s, kk, ck) in springs {
        // on the spindle: + k (P_c q - u) + c (P_c q' - u')
        for c in 0..6 {
            a[(vel(s), c)] += kk * pc[k][c] / mu;
            a[(vel(s), 6 + c)] += ck * pc[k][c] / mu;
        }
        a[(vel(s), s)] -= kk / mu;
        a[(vel(s), vel(s))] -= ck / mu;
        // on the table, at the contact point: the opposite force, Q = P_c^T f
        for r in 0..6 {
            let arm = pc[k][r];
            if arm == 0.0 {
                continue;
            }
            for c in 0..6 {
                qf[(r, c)] -= arm * kk * pc[k][c];
                qf[(r, 6 + c)] -= arm * ck * pc[k][c];
            }
            qf[(r, s)] += arm * kk;
            qf[(r, vel(s))] += arm * ck;
        }
    }
    // suspension: force ks (zu - zb) + cs (zu' - zb') pushes the body up, the wheel down
    a[(vel(zu), zu)] -= ks / mu;
    a[(vel(zu), zb)] += ks / mu;
    a[(vel(zu), vel(zu))] -= cs / mu;
    a[(vel(zu), vel(zb))] += cs / mu;
    a[(vel(zb), zu)] += ks / mb;
    a[(vel(zb), zb)] -= ks / mb;
    a[(vel(zb), vel(zu))] += cs / mb;
    a[(vel(zb), vel(zb))] -= cs / mb;
    // the nonlinear correction force: same directions
    let fi = 2 * NA;
    b[(vel(zu), fi)] = -1.0 / mu;
    b[(vel(zb), fi)] = 1.0 / mb;
}

/// The plant discretised at the controller rate: exact zero-order hold at the plant
/// step, composed over one controller sample.
#[derive(Debug, Clone)]
pub struct Discrete {
    /// Sizes.
    pub dims: Dims,
    /// State transition over one controller sample.
    pub phi: DMatrix<f64>,
    /// Inputs held over the sample.
    pub gamma: DMatrix<f64>,
    /// The dither (the same command on every valve) held over plant step `j`: its
    /// effect on the state at the end of the sample, one column per plant step.
    pub dither: Vec<nalgebra::DVector<f64>>,
}

/// Exact discretisation of the plant (ZOH at the plant step, composed over `plant_steps_per_sample` steps).
pub fn discretise(p: &Cube6Params) -> Discrete {
    let dims = Dims::of(p);
    let (a, b) = continuous(p);
    let ns = p.plant_steps_per_sample;
    let h = 1.0 / (p.controller_rate_hz * ns as f64);
    let (phi_h, gam_h) = zoh(&a, &b, h);
    let mut phi = DMatrix::<f64>::identity(dims.n, dims.n);
    let mut gamma = DMatrix::<f64>::zeros(dims.n, dims.ni);
    for _ in 0..ns {
        gamma = &phi_h * gamma + &gam_h;
        phi = &phi_h * phi;
    }
    // the dither enters every valve command: the sum of the command columns
    let col: nalgebra::DVector<f64> = (0..NA).map(|i| gam_h.column(i).into_owned()).sum();
    let mut dither = vec![nalgebra::DVector::zeros(dims.n); ns];
    let mut acc = col;
    for jj in (0..ns).rev() {
        dither[jj] = acc.clone();
        acc = &phi_h * acc;
    }
    // columns of A that are zero (the positions without the quarter car: nothing
    // depends on them) map to exact unit columns of Phi
    for c in 0..dims.n {
        if a.column(c).iter().all(|v| *v == 0.0) {
            phi.column_mut(c).fill(0.0);
            phi[(c, c)] = 1.0;
        }
    }
    Discrete {
        dims,
        phi,
        gamma,
        dither,
    }
}

/// Rows giving `q''` (6 x n) and the quarter car's accelerations (4 x n: spindle x, y,
/// z, body z) from the state, and their columns on the correction input (4).
pub fn acceleration_rows(p: &Cube6Params) -> (DMatrix<f64>, DMatrix<f64>, [f64; 4]) {
    let dm = Dims::of(p);
    let (a, b) = continuous(p);
    let q = DMatrix::from_fn(6, dm.n, |r, c| a[(6 + r, c)]);
    let mut qc = DMatrix::zeros(4, dm.n);
    let mut fc = [0.0; 4];
    if dm.qc {
        for k in 0..4 {
            for c in 0..dm.n {
                qc[(k, c)] = a[(IQ + 4 + k, c)];
            }
            fc[k] = b[(IQ + 4 + k, 2 * NA)];
        }
    }
    (q, qc, fc)
}

/// The modal transform of the controller: `t` (pair coordinates from actuator
/// positions) and `drive_map` (actuator motions from pair coordinates), 6 x 6.
pub fn transforms(p: &Cube6Params) -> (Matrix6<f64>, Matrix6<f64>) {
    let (t, dmap) = p
        .geometry()
        .modal_transform()
        .unwrap_or_else(|| (DMatrix::identity(6, 6), DMatrix::identity(6, 6)));
    (
        Matrix6::from_fn(|r, c| t[(r, c)]),
        Matrix6::from_fn(|r, c| dmap[(r, c)]),
    )
}

/// Number of controller states of the closed loop: commands in the delay line (6),
/// integrators (6), derivative filters (6) and the previous errors (6).
pub const NCTRL: usize = 24;

/// The discrete linear closed loop at the controller rate (references, noise, dither
/// and the quarter car's nonlinear correction zero): state `[plant (n), u delayed (6),
/// I (6), D (6), e_prev (6)]`.
pub fn closed_loop_matrix(p: &Cube6Params, d: &Discrete) -> DMatrix<f64> {
    let n = d.dims.n;
    let tc = 1.0 / p.controller_rate_hz;
    let (t, dmap) = transforms(p);
    let g = p.geometry();
    let j = jacobian6(&g);
    // sensed modal DOFs: m_s = T diag(gain (1 + eps)) J q
    let gains = Matrix6::from_diagonal(&nalgebra::Vector6::from_fn(|i, _| {
        p.lvdt_gain[i] * (1.0 + p.lvdt_eps[i])
    }));
    let sense = t * gains * j; // 6 x 6 on q
    let kdp = p.delta_p_feedback_v_per_pa / p.piston_area_m2;
    let nt = n + NCTRL;
    let (iu, ii, id, ie) = (n, n + 6, n + 12, n + 18);
    let mut m = DMatrix::<f64>::zeros(nt, nt);
    for r in 0..n {
        for c in 0..n {
            m[(r, c)] = d.phi[(r, c)];
        }
        for k in 0..6 {
            m[(r, iu + k)] = d.gamma[(r, k)];
        }
    }
    // modal command rows (before the drive map), as functions of the loop state
    let mut um = DMatrix::<f64>::zeros(6, nt);
    for (k, gk) in p.pids().iter().enumerate() {
        let pid = DiscretePid::new(gk, tc);
        let at = LoopStates {
            integ: ii + k,
            deriv: id + k,
            e_prev: ie + k,
        };
        // e = -sense . q
        let sense_k: Vec<f64> = (0..6).map(|c| sense[(k, c)]).collect();
        for (c, v) in pid
            .closed_loop_rows(&mut m, at, &sense_k)
            .into_iter()
            .enumerate()
        {
            um[(k, c)] = v;
        }
        let [on_integ, on_deriv, on_e_prev] = pid.own_terms();
        um[(k, ii + k)] = on_integ;
        um[(k, id + k)] = on_deriv;
        um[(k, ie + k)] = on_e_prev;
    }
    // actuator commands: u = drive_map u_modal - kdp F
    for i in 0..6 {
        for c in 0..nt {
            let mut v = 0.0;
            for k in 0..6 {
                v += dmap[(i, k)] * um[(k, c)];
            }
            m[(iu + i, c)] = v;
        }
        m[(iu + i, IF + i)] -= kdp;
    }
    m
}
