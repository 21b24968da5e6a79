//! State-space form of the plant of MODEL.md and its exact discretisation.
//!
//! The plant state is kept in *pair-modal* coordinates: the mechanics in q = [z, theta]
//! (about the CG) and every per-actuator quantity p (force, pilot position and velocity,
//! spool position) as its pair mean p_S = (p1 + p2)/2 and half-difference
//! p_D = (p1 - p2)/2. This is only a change of coordinates, but it makes the perfect
//! rig's matrices exactly block-structured, so a pure Z drive on preset B gives a pitch
//! that is exactly zero in floating point, not merely a few ulps.

use crate::table::params::RigParams;
use nalgebra::{DMatrix, SMatrix, SVector};
use std::f64::consts::PI;

/// Number of plant states.
pub const NX: usize = 12;
/// Number of plant inputs: modal valve commands u_S, u_D (V) and modal flow
/// disturbances q_S, q_D (m^3/s).
pub const NU: usize = 4;

/// Plant state indices (pair-modal coordinates: S = pair mean, D = half difference).
#[allow(missing_docs)]
pub mod ix {
    pub const Z: usize = 0;
    pub const TH: usize = 1;
    pub const ZD: usize = 2;
    pub const THD: usize = 3;
    pub const FS: usize = 4;
    pub const FD: usize = 5;
    pub const XPS: usize = 6;
    pub const XPD: usize = 7;
    pub const VPS: usize = 8;
    pub const VPD: usize = 9;
    pub const XSS: usize = 10;
    pub const XSD: usize = 11;
}

/// State matrix type.
pub type Mat = SMatrix<f64, NX, NX>;
/// Input matrix type.
pub type MatU = SMatrix<f64, NX, NU>;
/// State vector type.
pub type Vecx = SVector<f64, NX>;

/// Continuous plant in physical per-actuator coordinates:
/// x = [z, th, z', th', F1, F2, xp1, xp2, vp1, vp2, xs1, xs2], w = [u1, u2, q1, q2].
pub fn continuous_physical(p: &RigParams) -> (DMatrix<f64>, DMatrix<f64>) {
    let m = p.total_mass();
    let j = p.total_pitch_inertia();
    let r = p.arms();
    let c = p.parasitic_damping_n_s_per_m;
    let kh = p.hydraulic_stiffness();
    let area = p.piston_area_m2;
    let lam = p.leakage_rate();
    let kq = p.spool_flow_gain_m2_per_s;
    let wp = 2.0 * PI * p.pilot_freq_hz;
    let zp = p.pilot_damping;
    let kvc = p.voice_coil_gain_m_per_a;
    let kps = p.main_stage_gain_per_s;
    let mut a = DMatrix::<f64>::zeros(NX, NX);
    let mut b = DMatrix::<f64>::zeros(NX, NU);
    // kinematics
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    // M z'' = F1 + F2 - c1 (z' + r1 th') - c2 (z' + r2 th')
    a[(2, 4)] = 1.0 / m;
    a[(2, 5)] = 1.0 / m;
    a[(2, 2)] = -(c[0] + c[1]) / m;
    a[(2, 3)] = -(c[0] * r[0] + c[1] * r[1]) / m;
    // J th'' = r1 (F1 - c1 a1') + r2 (F2 - c2 a2')
    a[(3, 4)] = r[0] / j;
    a[(3, 5)] = r[1] / j;
    a[(3, 2)] = -(r[0] * c[0] + r[1] * c[1]) / j;
    a[(3, 3)] = -(r[0] * r[0] * c[0] + r[1] * r[1] * c[1]) / j;
    for i in 0..2 {
        let f = 4 + i;
        let xp = 6 + i;
        let vp = 8 + i;
        let xs = 10 + i;
        // F' = K_h (K_q xs / A + q / A - (z' + r th')) - lam F
        a[(f, xs)] = kh * kq / area;
        a[(f, 2)] = -kh;
        a[(f, 3)] = -kh * r[i];
        a[(f, f)] = -lam;
        b[(f, 2 + i)] = kh / area;
        // pilot: xp'' + 2 zp wp xp' + wp^2 xp = wp^2 K_vc K_vl (u - span xs)
        let kvl = p.valve_loop_gain_a_per_v[i];
        let span = p.valve_span_v_per_m[i];
        a[(xp, vp)] = 1.0;
        a[(vp, xp)] = -wp * wp;
        a[(vp, vp)] = -2.0 * zp * wp;
        a[(vp, xs)] = -wp * wp * kvc * kvl * span;
        b[(vp, i)] = wp * wp * kvc * kvl;
        // main stage: xs' = K_ps xp
        a[(xs, xp)] = kps;
    }
    (a, b)
}

/// Coordinate change physical -> pair-modal (x_modal = T x_phys) for states (`n = NX`)
/// or for the inputs (`n = NU`, pairs (0,1), (2,3)).
fn pair_transform(n: usize, pairs: &[(usize, usize)]) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut t = DMatrix::<f64>::identity(n, n);
    let mut ti = DMatrix::<f64>::identity(n, n);
    for &(i, k) in pairs {
        t[(i, i)] = 0.5;
        t[(i, k)] = 0.5;
        t[(k, i)] = 0.5;
        t[(k, k)] = -0.5;
        ti[(i, i)] = 1.0;
        ti[(i, k)] = 1.0;
        ti[(k, i)] = 1.0;
        ti[(k, k)] = -1.0;
    }
    (t, ti)
}

const STATE_PAIRS: [(usize, usize); 4] = [(4, 5), (6, 7), (8, 9), (10, 11)];

/// Continuous plant in pair-modal coordinates (see the module doc), inputs
/// [u_S, u_D, q_S, q_D].
pub fn continuous_modal(p: &RigParams) -> (DMatrix<f64>, DMatrix<f64>) {
    let (a, b) = continuous_physical(p);
    let (t, ti) = pair_transform(NX, &STATE_PAIRS);
    let (_, tui) = pair_transform(NU, &[(0, 1), (2, 3)]);
    (&t * &a * &ti, &t * &b * &tui)
}

/// Exact zero-order-hold discretisation over `h` seconds: (Phi, Gamma) with
/// x(t + h) = Phi x(t) + Gamma w for w held constant, from the matrix exponential of
/// the augmented matrix [[A, B], [0, 0]] h.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// The plant discretised at the controller rate.
#[derive(Debug, Clone)]
pub struct Discrete {
    /// State transition over one controller sample.
    pub phi: Mat,
    /// Input matrix over one controller sample for inputs held over the sample.
    pub gamma: MatU,
    /// Dither input columns: the effect of a unit u_S held over plant step `j` of the
    /// controller sample, on the state at the end of the sample.
    pub dither_cols: Vec<Vecx>,
    /// State transition over one plant step.
    pub phi_step: Mat,
    /// Input matrix over one plant step.
    pub gamma_step: MatU,
}

/// Copies a dynamic matrix into a fixed-size one (the sizes must agree).
pub fn to_static<const R: usize, const C: usize>(m: &DMatrix<f64>) -> SMatrix<f64, R, C> {
    SMatrix::<f64, R, C>::from_fn(|i, j| m[(i, j)])
}

/// Discretises the modal plant: exact ZOH at the plant step, composed over the
/// `plant_steps_per_sample` steps of one controller sample.
pub fn discretise(p: &RigParams) -> Discrete {
    let (a, b) = continuous_modal(p);
    let (phi_h, gam_h) = zoh(&a, &b, p.plant_dt());
    let phi_step: Mat = to_static(&phi_h);
    let gamma_step: MatU = to_static(&gam_h);
    let n = p.plant_steps_per_sample;
    let mut phi = Mat::identity();
    let mut gamma = MatU::zeros();
    for _ in 0..n {
        gamma = phi_step * gamma + gamma_step;
        phi = phi_step * phi;
    }
    let col: Vecx = gamma_step.column(0).into_owned();
    let mut dither_cols = vec![Vecx::zeros(); n];
    // u held over step j affects the end state through phi_step^(n-1-j)
    let mut acc = col;
    for j in (0..n).rev() {
        dither_cols[j] = acc;
        acc = phi_step * acc;
    }
    Discrete {
        phi,
        gamma,
        dither_cols,
        phi_step,
        gamma_step,
    }
}

/// Rows of the modal sensed positions as functions of the plant state:
/// Z_s = cz . x, P_s = cp . x, with y_i = gain_i (1 + eps_i)(z + r_i th) (constant
/// offsets left out).
pub fn sensed_modal_rows(p: &RigParams) -> ([f64; NX], [f64; NX]) {
    let r = p.arms();
    let g = [
        p.lvdt_gain[0] * (1.0 + p.lvdt_eps[0]),
        p.lvdt_gain[1] * (1.0 + p.lvdt_eps[1]),
    ];
    let mut cz = [0.0; NX];
    let mut cp = [0.0; NX];
    cz[ix::Z] = (g[0] + g[1]) / 2.0;
    cz[ix::TH] = (g[0] * r[0] + g[1] * r[1]) / 2.0;
    cp[ix::Z] = (g[0] - g[1]) / 2.0;
    cp[ix::TH] = (g[0] * r[0] - g[1] * r[1]) / 2.0;
    (cz, cp)
}

/// Number of states of the discrete closed loop.
pub const NCL: usize = NX + 8;

/// The discrete closed loop at the controller rate, references, noise and dither zero:
/// state [plant (12), u_S and u_D in the delay line, I_Z, I_P, D_Z, D_P, e_Z and e_P of
/// the previous sample].
pub fn closed_loop_matrix(p: &RigParams) -> DMatrix<f64> {
    closed_loop_matrix_with(p, &discretise(p))
}

/// [`closed_loop_matrix`] from an existing discretisation.
pub fn closed_loop_matrix_with(p: &RigParams, d: &Discrete) -> DMatrix<f64> {
    let tc = p.controller_dt();
    let (cz, cp) = sensed_modal_rows(p);
    let kdp = p.delta_p_feedback_v_per_pa / p.piston_area_m2;
    let mut m = DMatrix::<f64>::zeros(NCL, NCL);
    let (iu, ii, id, ie) = (NX, NX + 2, NX + 4, NX + 6);
    // plant: x' = Phi x + Gamma[:, 0..2] u_delayed
    for r in 0..NX {
        for c in 0..NX {
            m[(r, c)] = d.phi[(r, c)];
        }
        m[(r, iu)] = d.gamma[(r, 0)];
        m[(r, iu + 1)] = d.gamma[(r, 1)];
    }
    for (k, (row, g)) in [(cz, &p.pid_z), (cp, &p.pid_pitch)].iter().enumerate() {
        // e = -row . x  (references zero)
        let tau = g.derivative_filter_s;
        let dd = g.kd / (tau + tc);
        let dk = tau / (tau + tc);
        // I' = I + ki tc e
        m[(ii + k, ii + k)] = 1.0;
        for c in 0..NX {
            m[(ii + k, c)] = -g.ki * tc * row[c];
        }
        // D' = dk D + dd (e - e_prev)
        m[(id + k, id + k)] = dk;
        m[(id + k, ie + k)] = -dd;
        for c in 0..NX {
            m[(id + k, c)] = -dd * row[c];
        }
        // e_prev' = e
        for c in 0..NX {
            m[(ie + k, c)] = -row[c];
        }
        // u' = kp e + I' + D' - kdp F
        for c in 0..NX {
            m[(iu + k, c)] = -g.kp * row[c] + m[(ii + k, c)] + m[(id + k, c)];
        }
        m[(iu + k, ii + k)] += 1.0;
        m[(iu + k, id + k)] += dk;
        m[(iu + k, ie + k)] += -dd;
        m[(iu + k, ix::FS + k)] += -kdp;
    }
    m
}
