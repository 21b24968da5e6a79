//! The configuration's types, one per section of `config.toml` (see the module
//! documentation of [`crate::config`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use twr_core::kinematics::CubeGeometry;
use twr_engine::engine::IterConfig;
use twr_engine::ident::SiConfig;
use twr_engine::inverse::InverseConfig;
use twr_engine::limits::DriveLimits;
use twr_engine::robust::RobustConfig;
use twr_engine::strategy::StrategySpec;

use crate::error::{config, SessionError};

/// Which rig to use. The engine never reads this: the command line (or any caller)
/// builds the rig from it and hands the engine a player.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RigSpec {
    /// A virtual-rig preset name.
    pub preset: Option<String>,
    /// A virtual-rig file (TOML), relative to the configuration file.
    pub file: Option<PathBuf>,
    /// Override the rig's sensor and hydraulic noise switch.
    pub noise: Option<bool>,
    /// Override the rig's physics (virtual rigs: `linear` or `lab`).
    pub physics: Option<String>,
}

impl RigSpec {
    /// What a virtual-rig loader should load: the preset's name, or the rig file's path
    /// (relative to `base`; it must exist), or `default_preset` when neither is given
    /// (the iteration crate knows no rig: the caller names its default).
    pub fn source(&self, base: &Path, default_preset: &str) -> Result<String, SessionError> {
        match (&self.preset, &self.file) {
            (Some(_), Some(_)) => Err(config(
                "rig",
                "[rig]: give either `preset` or `file`, not both",
            )),
            (Some(p), None) => Ok(p.clone()),
            (None, Some(file)) => {
                let path = base.join(file);
                if path.is_file() {
                    Ok(path.display().to_string())
                } else {
                    Err(config(
                        "rig.file",
                        format!("[rig] file = \"{}\": no such file", path.display()),
                    ))
                }
            }
            (None, None) => Ok(default_preset.to_string()),
        }
    }
}

/// The rig as a reader would say it: `preset F, lab physics, noise on`.
impl std::fmt::Display for RigSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (&self.preset, &self.file) {
            (Some(p), _) => write!(f, "preset {p}")?,
            (None, Some(file)) => write!(f, "file {}", file.display())?,
            (None, None) => f.write_str("the default virtual rig")?,
        }
        if let Some(p) = &self.physics {
            write!(f, ", {p} physics")?;
        }
        if let Some(n) = self.noise {
            write!(f, ", noise {}", if n { "on" } else { "off" })?;
        }
        Ok(())
    }
}

/// Which target to reproduce.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetSpec {
    /// A built-in target: `sine` or `road` (on the DOF `Z`).
    pub builtin: Option<String>,
    /// A time-history file (`.csv` or RPC III), relative to the configuration file.
    pub file: Option<PathBuf>,
    /// DOF (or response channel) name -> column of the file, where they differ.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub channels: BTreeMap<String, String>,
    /// Seed of the synthetic road.
    pub seed: u64,
}

impl Default for TargetSpec {
    /// Neither built-in nor file: the built-in road.
    fn default() -> Self {
        Self {
            builtin: None,
            file: None,
            channels: BTreeMap::new(),
            seed: 7,
        }
    }
}

/// The target as a reader would say it: `built-in road (seed 7)`, `file road.rsp`.
impl std::fmt::Display for TargetSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (&self.builtin, &self.file) {
            (_, Some(file)) => write!(f, "file {}", file.display()),
            (Some(b), None) if b == "sine" => f.write_str("built-in sine"),
            (Some(b), None) => write!(f, "built-in {b} (seed {})", self.seed),
            (None, None) => write!(f, "built-in road (seed {})", self.seed),
        }
    }
}

/// The built-in control spaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpaceKind {
    /// The response channels are the DOFs (non-modal; M > N by least squares).
    Identity,
    /// One actuator pair: `Z`, `P` (paper eq. 3-4).
    Pair,
    /// The 6-DOF table: `X Y Z Roll Pitch Yaw` in pair coordinates.
    Cube6,
    /// A four-poster: `Heave Pitch Roll Warp`.
    FourPoster,
    /// `t` and `drive_map` written out.
    Matrix,
}

impl SpaceKind {
    /// The name in files (`identity`, `pair`, ...).
    pub fn name(self) -> &'static str {
        match self {
            SpaceKind::Identity => "identity",
            SpaceKind::Pair => "pair",
            SpaceKind::Cube6 => "cube6",
            SpaceKind::FourPoster => "four-poster",
            SpaceKind::Matrix => "matrix",
        }
    }
}

/// The geometry of a built-in space, m (cube6: the table's; see
/// [`twr_core::kinematics::CubeGeometry`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    /// Centre distance of the actuators of a pair, m.
    pub d: f64,
    /// Depth of the X actuator line below the table top, m.
    pub h: f64,
    /// Depth of the Z actuators below the top, m.
    #[serde(default = "default_depth")]
    pub z_depth: f64,
    /// Offset of the Y actuators along -y, m.
    #[serde(default = "default_depth")]
    pub y_offset: f64,
}

fn default_depth() -> f64 {
    0.4
}

impl From<GeometrySpec> for CubeGeometry {
    fn from(g: GeometrySpec) -> Self {
        CubeGeometry {
            d: g.d,
            h: g.h,
            z_depth: g.z_depth,
            y_offset: g.y_offset,
        }
    }
}

impl From<CubeGeometry> for GeometrySpec {
    fn from(g: CubeGeometry) -> Self {
        GeometrySpec {
            d: g.d,
            h: g.h,
            z_depth: g.z_depth,
            y_offset: g.y_offset,
        }
    }
}

/// The `[space]` section (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpaceSpec {
    /// Which space.
    pub kind: SpaceKind,
    /// The rig's drive channels (default: from the rig).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drives: Option<Vec<String>>,
    /// The response channels the DOFs are computed from (default: from the rig).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub responses: Option<Vec<String>>,
    /// SI units of the drive channels (default: the rig's, else metres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_units: Option<Vec<String>>,
    /// `matrix`: names of the response DOFs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dofs: Option<Vec<String>>,
    /// `matrix`: names of the drive DOFs (default: the response DOFs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_dofs: Option<Vec<String>>,
    /// `matrix`: DOFs from responses (`dofs x responses`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<Vec<Vec<f64>>>,
    /// `matrix`: drives from drive DOFs (`drives x drive_dofs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive_map: Option<Vec<Vec<f64>>>,
    /// SI units of the response DOFs (default: those of the responses they come from).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<Vec<String>>,
    /// `cube6`: the table's geometry (default: the rig's, else MODEL.md's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<GeometrySpec>,
    /// Weight of a response DOF in the least-squares inverse.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub weights: BTreeMap<String, f64>,
    /// Band of a response DOF, Hz.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bands: BTreeMap<String, (f64, f64)>,
    /// A DOF's relative error normalised by another DOF's target rms.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub normalise: BTreeMap<String, String>,
    /// Monitor spaces: name -> the response channels the same space is observed on.
    /// Default: every view the rig describes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monitors: Option<BTreeMap<String, Vec<String>>>,
}

/// A `twr run` configuration (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Strategy.
    pub strategy: StrategySpec,
    /// Which of the rig's views TWR observes (`None`: its first).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observe: Option<String>,
    /// Seed of every random drive (and of the virtual rig's noise).
    pub seed: u64,
    /// The rig.
    pub rig: RigSpec,
    /// The control space (`None`: the one the rig describes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub space: Option<SpaceSpec>,
    /// The target.
    pub target: TargetSpec,
    /// Identification.
    pub si: SiConfig,
    /// Inverse model.
    pub inverse: InverseConfig,
    /// Iteration.
    pub iteration: IterConfig,
    /// Drive limits.
    pub limits: DriveLimits,
    /// Robust mechanisms: a variant name (`"robust"`, the default; `"plain"` for the
    /// paper's algorithms) or a `[robust]` table (see [`RobustConfig`]).
    #[serde(deserialize_with = "twr_engine::robust::de_config")]
    pub robust: RobustConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            strategy: StrategySpec::default(),
            observe: None,
            seed: 1,
            rig: RigSpec::default(),
            space: None,
            target: TargetSpec::default(),
            si: SiConfig::default(),
            inverse: InverseConfig::default(),
            iteration: IterConfig::default(),
            limits: DriveLimits::default(),
            robust: RobustConfig::robust(),
        }
    }
}
