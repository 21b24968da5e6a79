//! Rigid-body kinematics of actuator layouts: the one home of the geometry that the
//! virtual 6-DOF table (its controller's modal transform) and the built-in control
//! spaces of the iteration (`cube6`) share.
//!
//! Conventions (MODEL.md, "6-DOF extension"): right-handed axes, z up, origin O at the
//! table-top centre; the generalised coordinates are `q = [x, y, z, roll, pitch, yaw]`
//! (m, rad; small angles), the rotations about the x, y and z axes. An actuator at `r`
//! (m, from O) acting along the unit vector `n` has the displacement `a = J q` with the
//! Jacobian row `[n^T, (r x n)^T]`; its force `F` acts on the table as `J^T F`.
//!
//! **Modal (pair) coordinates.** The paper writes the DOFs of an actuator pair as
//! `Z = (a1 + a2)/2`, `Pitch = (a1 - a2)/2` (eq. 3-4): a rotation is expressed as the
//! half-difference of its pair's displacements, in metres, and its angle is
//! `asin(2 Pitch / d)` (eq. 7). The CUBE's six modal DOFs follow the same rule: each
//! rotation is measured in metres at its own pair, `rotation_m = -(d/2) angle` (so that
//! `Pitch = (z1 - z2)/2`, `Roll = (y1 - y2)/2`, `Yaw = (x1 - x2)/2` exactly), and the
//! translations are those of O. The X pair acts `h` below the top, so a pitch moves it:
//! `x1 = X + (2h/d) Pitch + Yaw`, the kinematic coupling of the paper's eq. 8
//! (`dX = h 2 Pitch / d`).

use nalgebra::{DMatrix, Matrix3, Vector3};

/// Names of the six rigid-body DOFs, in the order of `q`.
pub const DOF6: [&str; 6] = ["X", "Y", "Z", "Roll", "Pitch", "Yaw"];

/// One linear actuator: where it acts on the table and along which line.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuator {
    /// Channel name of the actuator (e.g. `z1`).
    pub name: String,
    /// Point of action from the table-top centre O, m.
    pub r: [f64; 3],
    /// Unit vector of the line of action.
    pub n: [f64; 3],
}

impl Actuator {
    /// Jacobian row `[n, r x n]`: the actuator displacement per unit of each DOF of
    /// `q` (m/m for translations, m/rad for rotations).
    pub fn jacobian_row(&self) -> [f64; 6] {
        let r = Vector3::from(self.r);
        let n = Vector3::from(self.n);
        let m = r.cross(&n);
        [n[0], n[1], n[2], m[0], m[1], m[2]]
    }
}

/// The Jacobian `J` (actuators x 6): actuator displacements `a = J q`.
pub fn jacobian(actuators: &[Actuator]) -> DMatrix<f64> {
    DMatrix::from_fn(actuators.len(), 6, |i, j| actuators[i].jacobian_row()[j])
}

/// The 3 x 6 map from `q` to the small-angle displacement of a table point `p` (m from
/// O): `u_p = u_O + theta x p = [I, -[p]x] q`. The same map gives the point's velocity
/// and acceleration from those of `q` (rigid body, small rotations).
pub fn point_jacobian(p: [f64; 3]) -> [[f64; 6]; 3] {
    let px = skew(p);
    let mut out = [[0.0; 6]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        row[i] = 1.0;
        for j in 0..3 {
            row[3 + j] = -px[(i, j)];
        }
    }
    out
}

/// The cross-product matrix `[p]x` (so that `[p]x v = p x v`).
fn skew(p: [f64; 3]) -> Matrix3<f64> {
    Matrix3::new(0.0, -p[2], p[1], p[2], 0.0, -p[0], -p[1], p[0], 0.0)
}

/// Geometry of the CUBE-like 6-DOF table (MODEL.md, "6-DOF extension"), m.
///
/// Z1/Z2 at `(+/-d/2, 0, -z_depth)` along +z; X1/X2 at `(0, +/-d/2, -h)` along +x;
/// Y1/Y2 at `(0, -y_offset, +/-d/2)` along +y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeGeometry {
    /// Centre distance of the two actuators of a pair, m (MODEL.md: 0.55).
    pub d: f64,
    /// Depth of the X actuator line below the table top, m (MODEL.md: 0.55).
    pub h: f64,
    /// Depth of the Z actuators' points of action below the top, m (MODEL.md: 0.4).
    pub z_depth: f64,
    /// Offset of the Y actuators' points of action along -y, m (MODEL.md: 0.4).
    pub y_offset: f64,
}

impl Default for CubeGeometry {
    fn default() -> Self {
        Self {
            d: 0.55,
            h: 0.55,
            z_depth: 0.4,
            y_offset: 0.4,
        }
    }
}

/// Actuator channel names of the 6-DOF table, in the order of [`CubeGeometry::actuators`].
pub const CUBE6_ACTUATORS: [&str; 6] = ["x1", "x2", "y1", "y2", "z1", "z2"];

impl CubeGeometry {
    /// The six actuators `x1 x2 y1 y2 z1 z2`.
    pub fn actuators(&self) -> Vec<Actuator> {
        let (d2, h) = (self.d / 2.0, self.h);
        let act = |name: &str, r: [f64; 3], n: [f64; 3]| Actuator {
            name: name.into(),
            r,
            n,
        };
        vec![
            act("x1", [0.0, d2, -h], [1.0, 0.0, 0.0]),
            act("x2", [0.0, -d2, -h], [1.0, 0.0, 0.0]),
            act("y1", [0.0, -self.y_offset, d2], [0.0, 1.0, 0.0]),
            act("y2", [0.0, -self.y_offset, -d2], [0.0, 1.0, 0.0]),
            act("z1", [d2, 0.0, -self.z_depth], [0.0, 0.0, 1.0]),
            act("z2", [-d2, 0.0, -self.z_depth], [0.0, 0.0, 1.0]),
        ]
    }

    /// The Jacobian of [`CubeGeometry::actuators`] (6 x 6, `a = J q`).
    pub fn jacobian(&self) -> DMatrix<f64> {
        jacobian(&self.actuators())
    }

    /// `S = diag(1, 1, 1, -d/2, -d/2, -d/2)`: modal (pair) coordinates from `q`
    /// (`m = S q`, see the module documentation).
    pub fn pair_scaling(&self) -> DMatrix<f64> {
        let a = -self.d / 2.0;
        DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 1.0, 1.0, a, a, a]))
    }

    /// The modal transform of the table in pair coordinates: `t` (6 x 6) gives the
    /// modal DOFs [`DOF6`] from the actuator displacements [`CUBE6_ACTUATORS`]
    /// (`m = S J^-1 a`), and `drive_map` (6 x 6) the actuator displacements from the
    /// modal DOFs (`a = J S^-1 m`). `None` if the geometry makes `J` singular.
    pub fn modal_transform(&self) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let j = self.jacobian();
        let s = self.pair_scaling();
        let s_inv = s.clone().try_inverse()?;
        let j_inv = j.clone().try_inverse()?;
        Some((&s * j_inv, j * s_inv))
    }
}

/// Names of the four modal DOFs of a four-poster, in the order of [`four_poster_transform`].
pub const FOUR_POSTER_DOFS: [&str; 4] = ["Heave", "Pitch", "Roll", "Warp"];

/// The modal transform of a four-poster (actuators front-left, front-right, rear-left,
/// rear-right, all vertical), in the pair convention of the paper: each DOF is a mean
/// or half-difference of actuator displacements, in metres. `t` (4 x 4) gives
/// `Heave = (FL + FR + RL + RR)/4`, `Pitch = (FL + FR - RL - RR)/4`,
/// `Roll = (FL - FR + RL - RR)/4`, `Warp = (FL - FR - RL + RR)/4`; `drive_map` is its
/// inverse (`FL = Heave + Pitch + Roll + Warp`, ...).
pub fn four_poster_transform() -> (DMatrix<f64>, DMatrix<f64>) {
    let signs = DMatrix::from_row_slice(
        4,
        4,
        &[
            1.0, 1.0, 1.0, 1.0, //
            1.0, 1.0, -1.0, -1.0, //
            1.0, -1.0, 1.0, -1.0, //
            1.0, -1.0, -1.0, 1.0,
        ],
    );
    // The sign matrix is symmetric with S S = 4 I: t = S/4 and its inverse is S.
    (&signs * 0.25, signs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn jacobian_rows_follow_the_layout() {
        let g = CubeGeometry::default();
        let j = g.jacobian();
        let (d2, h) = (0.275, 0.55);
        // x1 = X - h pitch - d/2 yaw; z1 = Z - d/2 pitch; y1 = Y - d/2 roll.
        let want = [
            [1.0, 0.0, 0.0, 0.0, -h, -d2],
            [1.0, 0.0, 0.0, 0.0, -h, d2],
            [0.0, 1.0, 0.0, -d2, 0.0, 0.0],
            [0.0, 1.0, 0.0, d2, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, -d2, 0.0],
            [0.0, 0.0, 1.0, 0.0, d2, 0.0],
        ];
        for (i, row) in want.iter().enumerate() {
            for (k, &w) in row.iter().enumerate() {
                assert!(close(j[(i, k)], w), "J[{i}][{k}] = {} != {w}", j[(i, k)]);
            }
        }
    }

    #[test]
    fn modal_transform_is_the_pair_rule_with_the_x_pitch_coupling() {
        let g = CubeGeometry::default();
        let (t, dm) = g.modal_transform().unwrap();
        let k = g.h / g.d; // (2h/d)/2
                           // X = (x1+x2)/2 - (h/d)(z1 - z2); Y, Z pair means; rotations pair half-differences.
        let want_t = [
            [0.5, 0.5, 0.0, 0.0, -k, k],
            [0.0, 0.0, 0.5, 0.5, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.5, 0.5],
            [0.0, 0.0, 0.5, -0.5, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.5, -0.5],
            [0.5, -0.5, 0.0, 0.0, 0.0, 0.0],
        ];
        for (i, row) in want_t.iter().enumerate() {
            for (c, &w) in row.iter().enumerate() {
                assert!(close(t[(i, c)], w), "t[{i}][{c}] = {} != {w}", t[(i, c)]);
            }
        }
        let id = &t * &dm;
        for i in 0..6 {
            for c in 0..6 {
                assert!(close(id[(i, c)], if i == c { 1.0 } else { 0.0 }));
            }
        }
        // x1 = X + (2h/d) Pitch + Yaw (the paper's dX = h 2P/d).
        assert!(close(dm[(0, 4)], 2.0 * k) && close(dm[(0, 5)], 1.0));
    }

    #[test]
    fn four_poster_transform_inverts() {
        let (t, dm) = four_poster_transform();
        let id = &t * &dm;
        for i in 0..4 {
            for c in 0..4 {
                assert!(close(id[(i, c)], if i == c { 1.0 } else { 0.0 }));
            }
        }
        // A front-left-only displacement of 4 mm: 1 mm of each DOF.
        let m = &t * nalgebra::DVector::from_vec(vec![4.0, 0.0, 0.0, 0.0]);
        assert!(m.iter().all(|&v| close(v, 1.0)));
    }

    #[test]
    fn point_jacobian_is_small_rotation_kinematics() {
        // A pitch (about +y) of theta moves a point at +x down by x theta.
        let pj = point_jacobian([0.3, 0.0, 0.0]);
        assert!(close(pj[2][4], -0.3));
        // A yaw (about +z) moves a point at +x along +y.
        assert!(close(pj[1][5], 0.3));
        // Roll (about +x) moves a point at +z along -y.
        let pj = point_jacobian([0.0, 0.0, 0.2]);
        assert!(close(pj[1][3], -0.2));
        assert!(close(pj[0][0], 1.0) && close(pj[1][1], 1.0) && close(pj[2][2], 1.0));
    }
}
