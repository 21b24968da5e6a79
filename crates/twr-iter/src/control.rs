//! The control space: the degrees of freedom (DOFs) TWR works in, and their maps to and
//! from the rig's channels.
//!
//! A control space has
//! - `observed`: the rig response channels it reads (e.g. the sensed LVDTs `a1`, `a2`, or
//!   the true positions `a1_true`, `a2_true`: conditions E' versus E);
//! - `t`: `n_dof x n_obs`, the DOFs from the observed channels (`dof = T obs`; for the
//!   actuator pair `Z = (a1 + a2)/2`, `P = (a1 - a2)/2`, paper eq. 3-4);
//! - `drive_map`: `n_drive x n_dof`, the rig drive channels from the DOF drives
//!   (`drive = D dof_drive`; for the pair `a1 = Z + P`, `a2 = Z - P`);
//! - `controlled`: the DOFs TWR drives. The others get a zero drive (the rig's own
//!   controller holds them at a zero reference) but are still observed and reported.
//!
//! The identity space (DOFs = actuators) is the non-modal configuration.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use twr_core::Signals;

use crate::IterError;

/// DOFs, their transformation from observed channels and their drive map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSpace {
    /// Names of the DOFs, in order (e.g. `["Z", "P"]`).
    pub dofs: Vec<String>,
    /// Units of the DOFs (e.g. `"m"`).
    pub units: Vec<String>,
    /// Observed rig channels the DOFs are computed from.
    pub observed: Vec<String>,
    /// Rig drive channels.
    pub drives: Vec<String>,
    /// `t[dof][obs]`: DOF = sum over obs of t * observed channel.
    pub t: Vec<Vec<f64>>,
    /// `drive_map[drive][dof]`: drive channel = sum over dofs of d * DOF drive.
    pub drive_map: Vec<Vec<f64>>,
    /// Names of the DOFs TWR controls (a subset of `dofs`, in `dofs` order).
    pub controlled: Vec<String>,
}

impl ControlSpace {
    /// The non-modal space: one DOF per drive channel, observed on `observed[i]`
    /// (DOF `i` is named like drive channel `i`), all controlled.
    pub fn identity(drives: &[&str], observed: &[&str], unit: &str) -> Self {
        let n = drives.len();
        assert_eq!(n, observed.len(), "one observed channel per drive channel");
        let eye: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
            .collect();
        Self {
            dofs: drives.iter().map(|s| s.to_string()).collect(),
            units: vec![unit.to_string(); n],
            observed: observed.iter().map(|s| s.to_string()).collect(),
            drives: drives.iter().map(|s| s.to_string()).collect(),
            t: eye.clone(),
            drive_map: eye,
            controlled: drives.iter().map(|s| s.to_string()).collect(),
        }
    }

    /// The modal space of one actuator pair: `Z = (o1 + o2)/2`, `P = (o1 - o2)/2` from
    /// the observed channels `observed = [o1, o2]`, drives `d1 = Z + P`, `d2 = Z - P`
    /// (metres); `controlled` names the DOFs TWR drives (`["Z", "P"]` or `["Z"]`).
    pub fn pair(drives: [&str; 2], observed: [&str; 2], controlled: &[&str]) -> Self {
        Self {
            dofs: vec!["Z".into(), "P".into()],
            units: vec!["m".into(), "m".into()],
            observed: observed.iter().map(|s| s.to_string()).collect(),
            drives: drives.iter().map(|s| s.to_string()).collect(),
            t: vec![vec![0.5, 0.5], vec![0.5, -0.5]],
            drive_map: vec![vec![1.0, 1.0], vec![1.0, -1.0]],
            controlled: controlled.iter().map(|s| s.to_string()).collect(),
        }
    }

    /// Checks shapes and names.
    pub fn validate(&self) -> Result<(), IterError> {
        let bad = |m: String| Err(IterError::Config(m));
        let nd = self.dofs.len();
        if nd == 0 {
            return bad("the control space has no DOFs".into());
        }
        if self.units.len() != nd {
            return bad(format!("{} units for {} DOFs", self.units.len(), nd));
        }
        if self.t.len() != nd || self.t.iter().any(|r| r.len() != self.observed.len()) {
            return bad(format!(
                "transformation matrix must be {} x {} (DOFs x observed channels)",
                nd,
                self.observed.len()
            ));
        }
        if self.drive_map.len() != self.drives.len() || self.drive_map.iter().any(|r| r.len() != nd)
        {
            return bad(format!(
                "drive map must be {} x {} (drive channels x DOFs)",
                self.drives.len(),
                nd
            ));
        }
        if self.controlled.is_empty() {
            return bad("no DOF is controlled".into());
        }
        for c in &self.controlled {
            if !self.dofs.contains(c) {
                return bad(format!(
                    "controlled DOF '{c}' is not a DOF (DOFs are: {})",
                    self.dofs.join(", ")
                ));
            }
        }
        Ok(())
    }

    /// Number of DOFs.
    pub fn n_dofs(&self) -> usize {
        self.dofs.len()
    }

    /// Index of DOF `name`.
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d == name)
    }

    /// Indices of the controlled DOFs, in DOF order.
    pub fn controlled_indices(&self) -> Vec<usize> {
        self.dofs
            .iter()
            .enumerate()
            .filter(|(_, d)| self.controlled.contains(d))
            .map(|(i, _)| i)
            .collect()
    }

    /// `t` as a matrix (`n_dof x n_obs`).
    pub fn t_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.dofs.len(), self.observed.len(), |i, j| self.t[i][j])
    }

    /// The DOFs of a rig response (all DOFs, controlled or not).
    pub fn to_dofs(&self, response: &Signals) -> Result<Signals, IterError> {
        let mut obs = Vec::with_capacity(self.observed.len());
        for name in &self.observed {
            obs.push(
                response.by_name(name).map_err(|e| {
                    IterError::Rig(format!("response lacks an observed channel: {e}"))
                })?,
            );
        }
        let n = response.len();
        let data: Vec<Vec<f64>> = self
            .t
            .iter()
            .map(|row| {
                let mut y = vec![0.0; n];
                for (c, &w) in row.iter().enumerate() {
                    if w != 0.0 {
                        for (yi, xi) in y.iter_mut().zip(obs[c]) {
                            *yi += w * xi;
                        }
                    }
                }
                y
            })
            .collect();
        Ok(Signals::new(
            response.fs(),
            self.dofs.clone(),
            self.units.clone(),
            data,
        )?)
    }

    /// The rig drive (its drive channels) from DOF drives `dof_drive[dof][sample]`.
    pub fn to_drive(&self, fs: f64, dof_drive: &[Vec<f64>]) -> Result<Signals, IterError> {
        let n = dof_drive.first().map_or(0, Vec::len);
        let data: Vec<Vec<f64>> = self
            .drive_map
            .iter()
            .map(|row| {
                let mut y = vec![0.0; n];
                for (d, &w) in row.iter().enumerate() {
                    if w != 0.0 {
                        for (yi, xi) in y.iter_mut().zip(&dof_drive[d]) {
                            *yi += w * xi;
                        }
                    }
                }
                y
            })
            .collect();
        let units = vec!["m".to_string(); self.drives.len()];
        Ok(Signals::new(fs, self.drives.clone(), units, data)?)
    }

    /// A target in this space: either its channels are exactly the DOFs (taken as they
    /// are), or it carries every observed channel (transformed by `t`).
    pub fn target_from(&self, target: &Signals) -> Result<Signals, IterError> {
        let dof_refs: Vec<&str> = self.dofs.iter().map(String::as_str).collect();
        if self.dofs.iter().all(|d| target.index_of(d).is_some()) {
            return Ok(target.select(&dof_refs)?);
        }
        if self.observed.iter().all(|o| target.index_of(o).is_some()) {
            return self.to_dofs(target);
        }
        Err(IterError::Config(format!(
            "target channels [{}] are neither the DOFs [{}] nor the observed channels [{}]",
            target.names().join(", "),
            self.dofs.join(", "),
            self.observed.join(", ")
        )))
    }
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
