//! The control space: the degrees of freedom (DOFs) TWR works in, and their maps to and
//! from the rig's channels.
//!
//! A rig has N drive channels and M >= N observed response channels. A control space has
//! - `observed`: the response channels it reads (positions, accelerations, forces,
//!   strains: any mix);
//! - `t`: `n_dof x n_obs`, the response DOFs from the observed channels
//!   (`dof = T obs`; for an actuator pair `Z = (a1 + a2)/2`, `P = (a1 - a2)/2`, paper eq.
//!   3-4; for the identity space the observed channels themselves);
//! - `drive_map`: `n_drive x n_drive_dof`, the rig drive channels from the drive DOFs
//!   (`drive = D dof_drive`; for the pair `a1 = Z + P`, `a2 = Z - P`);
//! - `controlled`: the drive DOFs TWR drives. The others get a zero drive (the rig's own
//!   controller holds them at a zero reference);
//! - `outputs`: the response DOFs TWR corrects (the rows of the FRF it inverts). Every
//!   response DOF is observed and reported, controlled or not;
//! - `weights` and `bands`: per response DOF, its weight in the least-squares inverse and
//!   the band its error is corrected in.
//!
//! When the drive DOFs are the response DOFs by name (a pair, the 6-DOF table, any
//! square space) a DOF is one name on both sides. With M > N response DOFs (remote
//! parameter control: targets on specimen sensors) the drive DOFs are their own names
//! and the inverse is a weighted, regularised least-squares solution.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use twr_core::Signals;

use crate::error::{config, EngineError};

/// DOFs, their transformation from observed channels and their drive map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpace {
    /// Names of the response DOFs, in order (e.g. `["Z", "P"]`).
    pub dofs: Vec<String>,
    /// SI units of the response DOFs (e.g. `"m"`).
    pub units: Vec<String>,
    /// Observed rig channels the DOFs are computed from.
    pub observed: Vec<String>,
    /// Rig drive channels.
    pub drives: Vec<String>,
    /// SI units of the drive channels (empty in files of older sessions: metres).
    #[serde(default)]
    pub drive_units: Vec<String>,
    /// Names of the drive DOFs (the columns of `drive_map`); empty: the response DOFs.
    #[serde(default)]
    pub drive_dofs: Vec<String>,
    /// `t[dof][obs]`: DOF = sum over obs of t * observed channel.
    pub t: Vec<Vec<f64>>,
    /// `drive_map[drive][drive_dof]`: drive channel = sum over drive DOFs of d * DOF drive.
    pub drive_map: Vec<Vec<f64>>,
    /// Names of the drive DOFs TWR controls (a subset of the drive DOFs, in their order).
    pub controlled: Vec<String>,
    /// Names of the response DOFs TWR corrects (a subset of `dofs`, in their order);
    /// empty: the controlled DOFs (a square space).
    #[serde(default)]
    pub outputs: Vec<String>,
    /// Weight of a response DOF in the least-squares inverse (default 1).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub weights: BTreeMap<String, f64>,
    /// Band of a response DOF, Hz: its error is corrected inside it only (default: the
    /// inverse's band).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bands: BTreeMap<String, (f64, f64)>,
    /// A DOF's relative error normalised by the target rms of another DOF (e.g. `P` by
    /// `Z`); by default a DOF with a zero target is normalised by the largest target rms
    /// of its unit.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub normalise: BTreeMap<String, String>,
}

fn eye(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

impl ControlSpace {
    /// The non-modal space: one DOF per drive channel, observed on `observed[i]`
    /// (DOF `i` is named like drive channel `i`), all controlled.
    pub fn identity(drives: &[&str], observed: &[&str], unit: &str) -> Self {
        let n = drives.len();
        assert_eq!(n, observed.len(), "one observed channel per drive channel");
        Self {
            dofs: strings(drives),
            units: vec![unit.to_string(); n],
            observed: strings(observed),
            drives: strings(drives),
            drive_units: vec![unit.to_string(); n],
            drive_dofs: strings(drives),
            t: eye(n),
            drive_map: eye(n),
            controlled: strings(drives),
            outputs: strings(drives),
            weights: BTreeMap::new(),
            bands: BTreeMap::new(),
            normalise: BTreeMap::new(),
        }
    }

    /// The identity space of a rig with N drives and M >= N responses: the response
    /// DOFs are the observed channels (`units` theirs), the drive DOFs the drive channels
    /// (`drive_units`), all controlled. A DOF observed under the name of a drive channel
    /// is that drive's own DOF (square case); otherwise the inverse is least squares.
    pub fn identity_mn(
        drives: &[&str],
        drive_units: &[&str],
        observed: &[&str],
        units: &[&str],
    ) -> Self {
        Self {
            dofs: strings(observed),
            units: strings(units),
            observed: strings(observed),
            drives: strings(drives),
            drive_units: strings(drive_units),
            drive_dofs: strings(drives),
            t: eye(observed.len()),
            drive_map: eye(drives.len()),
            controlled: strings(drives),
            outputs: strings(observed),
            weights: BTreeMap::new(),
            bands: BTreeMap::new(),
            normalise: BTreeMap::new(),
        }
    }

    /// The modal space of one actuator pair: `Z = (o1 + o2)/2`, `P = (o1 - o2)/2` from
    /// the observed channels `observed = [o1, o2]`, drives `d1 = Z + P`, `d2 = Z - P`
    /// (metres); `controlled` names the DOFs TWR drives (`["Z", "P"]` or `["Z"]`).
    pub fn pair(drives: [&str; 2], observed: [&str; 2], controlled: &[&str]) -> Self {
        Self::square(
            &PAIR_DOFS,
            "m",
            &observed,
            &drives,
            vec![vec![0.5, 0.5], vec![0.5, -0.5]],
            vec![vec![1.0, 1.0], vec![1.0, -1.0]],
            controlled,
        )
    }

    /// The modal space of the 6-DOF table of `geometry` (pair coordinates, see
    /// [`twr_core::kinematics`]): DOFs `X Y Z Roll Pitch Yaw` in metres from the six
    /// observed channels (in the order `x1 x2 y1 y2 z1 z2` of `drives`).
    pub fn cube6(
        drives: [&str; 6],
        observed: [&str; 6],
        geometry: &twr_core::kinematics::CubeGeometry,
        controlled: &[&str],
    ) -> Result<Self, EngineError> {
        let (t, dm) = geometry.modal_transform().ok_or_else(|| {
            config(
                "space.geometry",
                format!("space.geometry {geometry:?} makes the table's Jacobian singular"),
            )
        })?;
        Ok(Self::square(
            &twr_core::kinematics::DOF6,
            "m",
            &observed,
            &drives,
            rows(&t),
            rows(&dm),
            controlled,
        ))
    }

    /// The modal space of a four-poster (`Heave Pitch Roll Warp`, metres) on drives and
    /// observed channels in the order front-left, front-right, rear-left, rear-right.
    pub fn four_poster(drives: [&str; 4], observed: [&str; 4], controlled: &[&str]) -> Self {
        let (t, dm) = twr_core::kinematics::four_poster_transform();
        Self::square(
            &twr_core::kinematics::FOUR_POSTER_DOFS,
            "m",
            &observed,
            &drives,
            rows(&t),
            rows(&dm),
            controlled,
        )
    }

    /// A square space whose drive DOFs are its response DOFs.
    fn square(
        dofs: &[&str],
        unit: &str,
        observed: &[&str],
        drives: &[&str],
        t: Vec<Vec<f64>>,
        drive_map: Vec<Vec<f64>>,
        controlled: &[&str],
    ) -> Self {
        Self {
            dofs: strings(dofs),
            units: vec![unit.to_string(); dofs.len()],
            observed: strings(observed),
            drives: strings(drives),
            drive_units: vec![unit.to_string(); drives.len()],
            drive_dofs: strings(dofs),
            t,
            drive_map,
            controlled: strings(controlled),
            outputs: strings(controlled),
            weights: BTreeMap::new(),
            bands: BTreeMap::new(),
            normalise: BTreeMap::new(),
        }
    }

    /// The space with every defaulted field written out (files of older sessions leave
    /// `drive_units`, `drive_dofs` and `outputs` empty).
    pub fn completed(mut self) -> Self {
        if self.drive_dofs.is_empty() {
            self.drive_dofs = self.dofs.clone();
        }
        if self.drive_units.is_empty() {
            self.drive_units = vec!["m".into(); self.drives.len()];
        }
        if self.outputs.is_empty() {
            self.outputs = self
                .dofs
                .iter()
                .filter(|d| self.controlled.contains(d))
                .cloned()
                .collect();
        }
        self
    }

    /// Checks shapes, names and values; every message names the key (`space.*`).
    pub fn validate(&self) -> Result<(), EngineError> {
        self.check_names()?;
        self.check_shapes()?;
        self.check_ranks()?;
        self.check_selection()?;
        self.check_weights_and_bands()
    }

    /// DOFs given, and no name twice in a list.
    fn check_names(&self) -> Result<(), EngineError> {
        if self.dofs.is_empty() {
            return space_err("space: the control space has no DOFs".into());
        }
        for (what, list) in [
            ("space.dofs", &self.dofs),
            ("space.responses", &self.observed),
            ("space.drives", &self.drives),
            ("space.drive_dofs", &self.drive_dofs),
        ] {
            if let Some(d) = first_duplicate(list) {
                return space_err(format!("{what}: '{d}' is named twice"));
            }
        }
        Ok(())
    }

    /// The matrices' shapes against the names, then the units (units derived from a
    /// misshapen t follow its shape), then finite entries.
    fn check_shapes(&self) -> Result<(), EngineError> {
        let nd = self.dofs.len();
        let (no, ndr, ndd) = (
            self.observed.len(),
            self.drives.len(),
            self.drive_dofs.len(),
        );
        if self.t.len() != nd || self.t.iter().any(|r| r.len() != no) {
            return space_err(format!(
                "space.t must be {nd} x {no} (DOFs x response channels), it is {}",
                shape(&self.t)
            ));
        }
        if self.drive_map.len() != ndr || self.drive_map.iter().any(|r| r.len() != ndd) {
            return space_err(format!(
                "space.drive_map must be {ndr} x {ndd} (drive channels x drive DOFs), it is {}",
                shape(&self.drive_map)
            ));
        }
        if self.units.len() != nd {
            return space_err(format!(
                "space.units: {} units for {} DOFs",
                self.units.len(),
                nd
            ));
        }
        if self.drive_units.len() != self.drives.len() {
            return space_err(format!(
                "space.drive_units: {} units for {} drive channels",
                self.drive_units.len(),
                self.drives.len()
            ));
        }
        if let Some(v) = self
            .t
            .iter()
            .chain(&self.drive_map)
            .flatten()
            .find(|v| !v.is_finite())
        {
            return space_err(format!("space: matrix entry {v} is not a finite number"));
        }
        Ok(())
    }

    /// Independent drive DOFs, and DOFs that can all be observed independently.
    fn check_ranks(&self) -> Result<(), EngineError> {
        let (nd, no, ndr, ndd) = (
            self.dofs.len(),
            self.observed.len(),
            self.drives.len(),
            self.drive_dofs.len(),
        );
        if ndd > ndr {
            return space_err(format!(
                "space: {ndd} drive DOFs from {ndr} drive channels cannot be independent"
            ));
        }
        if rank(&self.drive_map) < ndd {
            return space_err(format!(
                "space.drive_map ({ndr} x {ndd}) is singular: its drive DOFs are not independent"
            ));
        }
        if nd > no || rank(&self.t) < nd {
            return space_err(format!(
                "space.t ({nd} x {no}) is singular: its DOFs cannot all be observed independently"
            ));
        }
        Ok(())
    }

    /// Controlled drive DOFs and corrected response DOFs: given, known, and enough
    /// corrected ones to determine the controlled drives.
    fn check_selection(&self) -> Result<(), EngineError> {
        if self.controlled.is_empty() {
            return space_err("space: no DOF is controlled".into());
        }
        all_among(
            &self.controlled,
            "controlled",
            (&self.drive_dofs, "drive", "drive DOFs"),
        )?;
        if self.outputs.is_empty() {
            return space_err("space: no response DOF is corrected (outputs is empty)".into());
        }
        all_among(&self.outputs, "corrected", (&self.dofs, "response", "DOFs"))?;
        if self.outputs.len() < self.controlled.len() {
            return space_err(format!(
                "space: {} controlled drive DOFs but only {} corrected response DOFs ({}): \
                 the drives would not be determined",
                self.controlled.len(),
                self.outputs.len(),
                self.outputs.join(", ")
            ));
        }
        Ok(())
    }

    /// Weights positive and bands increasing, each of a response DOF.
    fn check_weights_and_bands(&self) -> Result<(), EngineError> {
        for (d, w) in &self.weights {
            if !self.dofs.contains(d) {
                return space_err(format!("space.weights: '{d}' is not a response DOF"));
            }
            if !(w.is_finite() && *w > 0.0) {
                return space_err(format!(
                    "space.weights.{d} = {w}: a weight must be a positive number"
                ));
            }
        }
        for (d, (lo, hi)) in &self.bands {
            if !self.dofs.contains(d) {
                return space_err(format!("space.bands: '{d}' is not a response DOF"));
            }
            if !(lo.is_finite() && hi.is_finite() && *lo >= 0.0 && hi > lo) {
                return space_err(format!(
                    "space.bands.{d} = [{lo}, {hi}]: need two increasing frequencies >= 0 Hz"
                ));
            }
        }
        Ok(())
    }

    /// Number of response DOFs.
    pub fn n_dofs(&self) -> usize {
        self.dofs.len()
    }

    /// Number of drive DOFs.
    pub fn n_drive_dofs(&self) -> usize {
        self.drive_dofs.len()
    }

    /// Index of response DOF `name`.
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d == name)
    }

    /// Index of drive DOF `name`.
    pub fn drive_dof_index(&self, name: &str) -> Option<usize> {
        self.drive_dofs.iter().position(|d| d == name)
    }

    /// Indices of the controlled drive DOFs, in drive-DOF order.
    pub fn controlled_indices(&self) -> Vec<usize> {
        indices_of(&self.drive_dofs, &self.controlled)
    }

    /// Indices of the corrected response DOFs, in DOF order.
    pub fn output_indices(&self) -> Vec<usize> {
        indices_of(&self.dofs, &self.outputs)
    }

    /// The SI unit of drive DOF `k`: that of the drive channels it moves (the first
    /// one with a non-zero entry in its `drive_map` column).
    pub fn drive_dof_unit(&self, k: usize) -> &str {
        self.drive_map
            .iter()
            .zip(&self.drive_units)
            .find(|(row, _)| row[k] != 0.0)
            .map_or("m", |(_, u)| u.as_str())
    }

    /// The SI unit observed channel `k` must carry: that of the first DOF it feeds.
    pub fn observed_unit(&self, k: usize) -> &str {
        self.t
            .iter()
            .zip(&self.units)
            .find(|(row, _)| row.get(k).is_some_and(|w| *w != 0.0))
            .map_or("m", |(_, u)| u.as_str())
    }

    /// `t` as a matrix (`n_dof x n_obs`).
    pub fn t_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.dofs.len(), self.observed.len(), |i, j| self.t[i][j])
    }

    /// `drive_map` as a matrix (`n_drive x n_drive_dof`).
    pub fn drive_map_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.drives.len(), self.drive_dofs.len(), |i, j| {
            self.drive_map[i][j]
        })
    }

    /// The DOFs of a rig response (all DOFs, controlled or not).
    pub fn to_dofs(&self, response: &Signals) -> Result<Signals, EngineError> {
        let mut obs = Vec::with_capacity(self.observed.len());
        for name in &self.observed {
            obs.push(
                response
                    .by_name(name)
                    .map_err(EngineError::ResponseChannel)?,
            );
        }
        let data = combine(&self.t, &obs, response.len());
        Ok(Signals::new(
            response.fs(),
            self.dofs.clone(),
            self.units.clone(),
            data,
        )?)
    }

    /// The rig drive (its drive channels) from drive-DOF drives `dof_drive[dof][sample]`.
    pub fn to_drive(&self, fs: f64, dof_drive: &[Vec<f64>]) -> Result<Signals, EngineError> {
        let n = dof_drive.first().map_or(0, Vec::len);
        let refs: Vec<&[f64]> = dof_drive.iter().map(Vec::as_slice).collect();
        let data = combine(&self.drive_map, &refs, n);
        let units = if self.drive_units.is_empty() {
            vec!["m".to_string(); self.drives.len()]
        } else {
            self.drive_units.clone()
        };
        Ok(Signals::new(fs, self.drives.clone(), units, data)?)
    }

    /// A target in this space: either its channels are exactly the DOFs (taken as they
    /// are), or it carries every observed channel (transformed by `t`).
    pub fn target_from(&self, target: &Signals) -> Result<Signals, EngineError> {
        let dof_refs: Vec<&str> = self.dofs.iter().map(String::as_str).collect();
        if self.dofs.iter().all(|d| target.index_of(d).is_some()) {
            return Ok(target.select(&dof_refs)?);
        }
        if self.observed.iter().all(|o| target.index_of(o).is_some()) {
            return self.to_dofs(target);
        }
        Err(config(
            "target.channels",
            format!(
                "target channels [{}] are neither the DOFs [{}] nor the observed channels [{}]",
                target.names().join(", "),
                self.dofs.join(", "),
                self.observed.join(", ")
            ),
        ))
    }
}

/// `out[r] = sum_c m[r][c] x[c]` for records of `n` samples (zero weights skipped, so a
/// selection matrix copies its channel exactly).
fn combine(m: &[Vec<f64>], x: &[&[f64]], n: usize) -> Vec<Vec<f64>> {
    m.iter()
        .map(|row| {
            let mut y = vec![0.0; n];
            for (c, &w) in row.iter().enumerate() {
                if w != 0.0 {
                    for (yi, xi) in y.iter_mut().zip(x[c]) {
                        *yi += w * xi;
                    }
                }
            }
            y
        })
        .collect()
}

/// Refuses a `what` DOF of `list` that is not a `kind` DOF: one of `among`, which
/// the message lists as `label`.
fn all_among(
    list: &[String],
    what: &str,
    (among, kind, label): (&[String], &str, &str),
) -> Result<(), EngineError> {
    match list.iter().find(|d| !among.contains(d)) {
        Some(d) => space_err(format!(
            "{what} DOF '{d}' is not a {kind} DOF ({label} are: {})",
            among.join(", ")
        )),
        None => Ok(()),
    }
}

/// The DOFs of an actuator pair (paper eq. 3-4): `Z = (a1 + a2)/2`, `P = (a1 - a2)/2`.
pub const PAIR_DOFS: [&str; 2] = ["Z", "P"];

/// The indices in `all` of the names `chosen` holds, in `all`'s order.
fn indices_of(all: &[String], chosen: &[String]) -> Vec<usize> {
    all.iter()
        .enumerate()
        .filter(|(_, d)| chosen.contains(d))
        .map(|(i, _)| i)
        .collect()
}

/// A control space refusal of `space` (the message names the key).
fn space_err(message: String) -> Result<(), EngineError> {
    Err(config("space", message))
}

fn first_duplicate(list: &[String]) -> Option<&String> {
    list.iter()
        .enumerate()
        .find(|(i, a)| list[..*i].contains(a))
        .map(|(_, a)| a)
}

fn shape(m: &[Vec<f64>]) -> String {
    let cols: Vec<usize> = m.iter().map(Vec::len).collect();
    match cols.first() {
        None => "empty".into(),
        Some(&c) if cols.iter().all(|&k| k == c) => format!("{} x {c}", m.len()),
        _ => format!("{} rows of lengths {cols:?}", m.len()),
    }
}

/// Numerical rank (singular values above 1e-10 of the largest).
fn rank(m: &[Vec<f64>]) -> usize {
    let (r, c) = (m.len(), m.first().map_or(0, Vec::len));
    if r == 0 || c == 0 {
        return 0;
    }
    let a = DMatrix::from_fn(r, c, |i, j| m[i][j]);
    let sv = a.singular_values();
    let max = sv.iter().cloned().fold(0.0, f64::max);
    sv.iter().filter(|&&s| s > 1e-10 * max && max > 0.0).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_transform_and_drive_map_are_inverse() {
        let s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        s.validate().unwrap();
        let resp = Signals::from_channels(
            10.0,
            &["a1", "a2", "x"],
            vec![vec![3.0], vec![1.0], vec![9.0]],
        )
        .unwrap();
        let d = s.to_dofs(&resp).unwrap();
        assert_eq!(d.names(), &["Z".to_string(), "P".to_string()]);
        assert_eq!(d.channel(0), &[2.0]);
        assert_eq!(d.channel(1), &[1.0]);
        let drive = s.to_drive(10.0, d.data()).unwrap();
        assert_eq!(drive.channel(0), &[3.0]);
        assert_eq!(drive.channel(1), &[1.0]);
    }

    #[test]
    fn validate_names_bad_controlled_dof() {
        let s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Q"]);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("'Q'"), "{e}");
    }

    #[test]
    fn validate_refuses_wrong_shapes_duplicates_and_singular_matrices() {
        let mut s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        s.t = vec![vec![0.5, 0.5, 0.0], vec![0.5, -0.5, 0.0]];
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("space.t must be 2 x 2") && e.contains("2 x 3"),
            "{e}"
        );
        let mut s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        s.t = vec![vec![0.5, 0.5], vec![1.0, 1.0]];
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("space.t") && e.contains("singular"), "{e}");
        let mut s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        s.drive_map = vec![vec![1.0, 1.0], vec![2.0, 2.0]];
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("space.drive_map") && e.contains("singular"),
            "{e}"
        );
        let s = ControlSpace::identity_mn(&["d1", "d2"], &["m", "m"], &["y1", "y1"], &["m", "m"]);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("'y1' is named twice"), "{e}");
        let mut s = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        s.weights.insert("Z".into(), -1.0);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("space.weights.Z = -1"), "{e}");
    }

    #[test]
    fn identity_mn_has_more_responses_than_drives() {
        let s = ControlSpace::identity_mn(
            &["d1", "d2"],
            &["m", "m"],
            &["y1", "y2", "y3"],
            &["m", "m/s^2", "m"],
        );
        s.validate().unwrap();
        assert_eq!(s.controlled_indices(), vec![0, 1]);
        assert_eq!(s.output_indices(), vec![0, 1, 2]);
        assert_eq!(s.drive_dof_unit(1), "m");
    }

    #[test]
    fn cube6_space_is_the_kinematics_modal_transform() {
        let g = twr_core::kinematics::CubeGeometry::default();
        let ch = ["x1", "x2", "y1", "y2", "z1", "z2"];
        let s = ControlSpace::cube6(ch, ch, &g, &["X", "Y", "Z"]).unwrap();
        s.validate().unwrap();
        // A pure pitch of the pair coordinate P: z1 = +P, z2 = -P, and the X pair moves
        // by (2h/d) P (paper eq. 8).
        let mut dof = vec![vec![0.0]; 6];
        dof[4] = vec![1e-3];
        let d = s.to_drive(1.0, &dof).unwrap();
        assert!((d.channel(4)[0] - 1e-3).abs() < 1e-15);
        assert!((d.channel(5)[0] + 1e-3).abs() < 1e-15);
        assert!((d.channel(0)[0] - 2.0 * g.h / g.d * 1e-3).abs() < 1e-15);
        let back = s.to_dofs(&d.renamed(strings(&ch)).unwrap()).unwrap();
        assert!((back.channel(4)[0] - 1e-3).abs() < 1e-15);
        assert!(back.channel(0)[0].abs() < 1e-15);
    }

    #[test]
    fn target_from_observed_channels_is_transformed() {
        let s = ControlSpace::pair(["a1", "a2"], ["a1_true", "a2_true"], &["Z"]);
        let t = Signals::from_channels(1.0, &["a1_true", "a2_true"], vec![vec![1.0], vec![1.0]])
            .unwrap();
        let d = s.target_from(&t).unwrap();
        assert_eq!(d.channel(0), &[1.0]);
        assert_eq!(d.channel(1), &[0.0]);
        let bad = Signals::from_channels(1.0, &["q"], vec![vec![1.0]]).unwrap();
        assert!(s.target_from(&bad).is_err());
    }
}
