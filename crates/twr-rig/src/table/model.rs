//! State-space form of the plant of MODEL.md and its exact discretisation.
//!
//! The plant state is kept in *pair-modal* coordinates: the mechanics in q = [z, theta]
//! (about the CG) and every per-actuator quantity p (force, pilot position and velocity,
//! spool position) as its pair mean p_S = (p1 + p2)/2 and half-difference
//! p_D = (p1 - p2)/2. This is only a change of coordinates, but it makes the perfect
//! rig's matrices exactly block-structured, so a pure Z drive on preset B gives a pitch
//! that is exactly zero in floating point, not merely a few ulps.

use crate::shared::controller::{DiscretePid, LoopStates};
use crate::shared::hydraulics::{OilColumn, ValveStates, Valves};
use crate::shared::lti::{to_static, zoh};
use crate::table::params::RigParams;
use nalgebra::{DMatrix, SMatrix, SVector};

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
    let column = oil_column(p);
    let valves = valves(p);
    for (i, &arm) in r.iter().enumerate() {
        let xs = 10 + i;
        // the actuator's velocity a' = z' + r th'
        column.rows(&mut a, &mut b, 4 + i, xs, 2 + i, &[(2, 1.0), (3, arm)]);
        let at = ValveStates {
            xp: 6 + i,
            vp: 8 + i,
            xs,
            command: i,
        };
        valves.rows(
            &mut a,
            &mut b,
            at,
            p.valve_loop_gain_a_per_v[i],
            p.valve_span_v_per_m[i],
        );
    }
    (a, b)
}

/// The oil column of each actuator.
pub(crate) fn oil_column(p: &RigParams) -> OilColumn {
    OilColumn {
        kh: p.hydraulic_stiffness(),
        kq: p.spool_flow_gain_m2_per_s,
        area: p.piston_area_m2,
        lam: p.leakage_rate(),
    }
}

/// The constants of the two valves.
pub(crate) fn valves(p: &RigParams) -> Valves {
    Valves::new(
        p.pilot_freq_hz,
        p.pilot_damping,
        p.voice_coil_gain_m_per_a,
        p.main_stage_gain_per_s,
    )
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
        let pid = DiscretePid::new(g, tc);
        let at = LoopStates {
            integ: ii + k,
            deriv: id + k,
            e_prev: ie + k,
        };
        // u' = kp e + I' + D' - kdp F
        for (c, v) in pid
            .closed_loop_rows(&mut m, at, row)
            .into_iter()
            .enumerate()
        {
            m[(iu + k, c)] = v;
        }
        // added to the zeros there (not written: a zero gain stays +0.0, as it always has)
        let [on_integ, on_deriv, on_e_prev] = pid.own_terms();
        m[(iu + k, ii + k)] += on_integ;
        m[(iu + k, id + k)] += on_deriv;
        m[(iu + k, ie + k)] += on_e_prev;
        m[(iu + k, ix::FS + k)] += -kdp;
    }
    m
}
