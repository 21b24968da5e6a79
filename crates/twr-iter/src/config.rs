//! The configuration of a TWR session (`twr run CONFIG.toml`, `twr session init`): any
//! rig, as N drive channels and M >= N response channels, a control space, a strategy,
//! a target, identification, inverse, iteration and limits.
//!
//! Every key has a default; unknown keys are errors. Paths are relative to the file.
//!
//! ```toml
//! strategy = "two-stage"   # nonmodal | modal | modal-z | two-stage | modal-subset | staged
//!                          # | translations, or a table: [strategy] kind = "staged" ...
//! observe = "sensed"       # which of the rig's views TWR observes (virtual rigs: sensed | true)
//! seed = 1                 # seed of the SI noise (and of the virtual rig's noise)
//!
//! [rig]                    # the rig (read by the command line, not by the engine)
//! preset = "F"             # a virtual rig, or `file = "rig.toml"`; physics = "lab"; noise = true
//!
//! [space]                  # the control space; defaults from the rig when it describes itself
//! kind = "pair"            # identity | pair | cube6 | four-poster | matrix
//! drives = ["a1", "a2"]    # the rig's drive channels
//! responses = ["a1", "a2"] # the response channels the DOFs are computed from
//! # matrix: dofs = [...], drive_dofs = [...], t = [[...]], drive_map = [[...]], units = [...]
//! weights = { Z = 1.0 }    # per response DOF, in the least-squares inverse
//! bands = { Z = [0.5, 50.0] }   # per response DOF, Hz
//! normalise = { P = "Z" }  # a DOF's relative error by another DOF's target rms
//! monitors = { true = ["a1_true", "a2_true"] }   # the same space on other channels
//!
//! [target]                 # neither builtin nor file: the built-in road
//! builtin = "road"         # sine | road; or `file = "target.csv"`
//! channels = { Z = "vertical" }   # DOF (or response channel) <- file column
//! seed = 7                 # seed of the synthetic road
//!
//! [si]                     # see ident::SiConfig
//! [inverse]                # see inverse::InverseConfig
//! [iteration]              # see engine::IterConfig
//! [limits]                 # see limits::DriveLimits (per channel: [limits.channels.a1])
//! ```
//!
//! A target file's channels are the space's DOFs (those it lacks get a zero target: the
//! paper's zero rotation target; an all-zero column that is not a DOF is ignored) or
//! every response channel of the space (turned into DOFs by `t`). Each channel's unit
//! (after the reader's conversion to SI) must be its DOF's; a column without a unit is
//! taken as given in the DOF's unit.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use twr_core::kinematics::CubeGeometry;
use twr_core::{Kinematics, RigDescription, Signals};
use twr_formats::read_signals;

use crate::control::ControlSpace;
use crate::engine::{Engine, EngineConfig, IterConfig};
use crate::ident::SiConfig;
use crate::inverse::InverseConfig;
use crate::limits::DriveLimits;
use crate::robust::RobustConfig;
use crate::strategy::StrategySpec;
use crate::{io_err, targets, IterError};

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
    pub fn source(&self, base: &Path, default_preset: &str) -> Result<String, IterError> {
        match (&self.preset, &self.file) {
            (Some(_), Some(_)) => Err(cfg_err("[rig]: give either `preset` or `file`, not both")),
            (Some(p), None) => Ok(p.clone()),
            (None, Some(file)) => {
                let path = base.join(file);
                if path.is_file() {
                    Ok(path.display().to_string())
                } else {
                    Err(cfg_err(format!(
                        "[rig] file = \"{}\": no such file",
                        path.display()
                    )))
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
    fn name(self) -> &'static str {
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
    /// paper's algorithms) or a `[robust]` table (see [`crate::robust::RobustConfig`]).
    #[serde(deserialize_with = "crate::robust::de_config")]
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

fn cfg_err(msg: impl Into<String>) -> IterError {
    IterError::Config(msg.into())
}

/// The control space a configuration resolves to, with its monitors.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedSpace {
    /// The space (every DOF controllable; the strategy chooses).
    pub space: ControlSpace,
    /// Monitor spaces: name and the response channels.
    pub monitors: Vec<(String, Vec<String>)>,
    /// The `[space]` section written out, as a session's `config.toml` states it.
    pub spec: SpaceSpec,
}

/// A configuration that does not fit its schema (unknown key, wrong type), named by
/// `source` (the file, and a section), with the closest known key for a mistyped one.
pub(crate) fn schema_error(source: &str, e: &impl std::fmt::Display) -> IterError {
    IterError::Config(format!(
        "{source}: {}",
        twr_core::suggest::schema_message(e)
    ))
}

impl RunConfig {
    /// Parses a configuration; `source` names the file in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, IterError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| IterError::Config(format!("{source}: {e}")))?;
        check_pairs(&table, source)?;
        toml::Value::Table(table)
            .try_into()
            .map_err(|e| schema_error(source, &e))
    }

    /// Keys set in the configuration text `text` that its strategy does not use, with
    /// what it uses instead (a user who sets them expects an effect): `iteration.updates`
    /// under a staged strategy (which counts `iteration.two_stage.z_updates` and
    /// `p_updates`, or its own `updates`), `iteration.two_stage` under a single-stage one,
    /// `iteration.damage_slopes` without `iteration.damage_band`.
    pub fn unused_keys(&self, text: &str) -> Vec<String> {
        let Ok(table) = toml::from_str::<toml::Table>(text) else {
            return Vec::new();
        };
        let iteration = table.get("iteration").and_then(toml::Value::as_table);
        let has = |key: &str| iteration.is_some_and(|t| t.contains_key(key));
        let staged = matches!(
            &self.strategy,
            StrategySpec::General {
                kind: crate::strategy::StrategyKind::Staged { .. },
                ..
            }
        );
        let mut out = Vec::new();
        if staged && has("updates") {
            out.push(
                "iteration.updates is not used by a staged strategy such as two-stage: it \
                 counts iteration.two_stage.z_updates and p_updates (default 8 and 5)"
                    .to_string(),
            );
        }
        if !staged && has("two_stage") {
            out.push(format!(
                "iteration.two_stage is used only by a staged strategy such as two-stage, \
                 not by {}: it counts iteration.updates",
                self.strategy
            ));
        }
        if has("damage_slopes") && !has("damage_band") {
            out.push(
                "iteration.damage_slopes is used only with iteration.damage_band (the \
                 pseudo-damage ratios and their stop rule)"
                    .to_string(),
            );
        }
        out
    }

    /// [`RunConfig::unused_keys`] of the configuration file at `path`, each prefixed
    /// with the file (none when it cannot be read: loading it says why): what `twr run`
    /// and `twr session init` warn of.
    pub fn unused_keys_of_file(&self, path: &Path) -> Vec<String> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        self.unused_keys(&text)
            .into_iter()
            .map(|w| format!("{}: {w}", path.display()))
            .collect()
    }

    /// Reads a configuration file.
    pub fn load(path: &Path) -> Result<Self, IterError> {
        let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The same configuration with its defaulted choices written out (the built-in road,
    /// the control space the rig described), so a session's `config.toml` says what ran
    /// and can be resumed without the rig's description.
    pub fn explicit(&self, rig: Option<&RigDescription>) -> Result<RunConfig, IterError> {
        let mut c = self.clone();
        if c.target.builtin.is_none() && c.target.file.is_none() {
            c.target.builtin = Some("road".into());
        }
        c.space = Some(self.resolve_space(rig)?.spec);
        // The view is resolved into the space's responses.
        c.observe = None;
        Ok(c)
    }

    /// The engine settings.
    pub fn engine_config(&self) -> EngineConfig {
        EngineConfig {
            si: self.si.clone(),
            inverse: self.inverse.clone(),
            iteration: self.iteration.clone(),
            limits: self.limits.clone(),
            seed: self.seed,
            robust: self.robust,
        }
    }

    /// The target as given (a built-in target, or the file's channels in SI); file paths
    /// relative to `base`. [`RunConfig::engine`] maps it onto the space's DOFs.
    pub fn load_target(&self, base: &Path) -> Result<Signals, IterError> {
        match self.target_file(base)? {
            Some(path) => read_signals(&path, None).map_err(IterError::from),
            None => self.builtin_target(),
        }
    }

    /// The target's sample rate, Hz, reading only a file's header: what the ranges of
    /// [`RunConfig::validate_ranges`] need, before the target is loaded.
    pub fn target_fs(&self, base: &Path) -> Result<f64, IterError> {
        match self.target_file(base)? {
            Some(path) => twr_formats::sample_rate(&path, None).map_err(IterError::from),
            None => Ok(self.builtin_target()?.fs()),
        }
    }

    /// Which target: the file's path (relative to `base`, not checked), or `None` for a
    /// built-in one; both keys set is refused, naming the conflict.
    pub fn target_file(&self, base: &Path) -> Result<Option<PathBuf>, IterError> {
        match (&self.target.builtin, &self.target.file) {
            (Some(_), Some(_)) => Err(cfg_err("target: give either `builtin` or `file`, not both")),
            (None, Some(file)) => Ok(Some(base.join(file))),
            _ => Ok(None),
        }
    }

    /// The built-in target (`builtin`, the road when neither key is given).
    fn builtin_target(&self) -> Result<Signals, IterError> {
        let name = self.target.builtin.as_deref().unwrap_or("road");
        targets::builtin(name, self.target.seed)
    }

    /// The control space and monitors, from `[space]` and, for what it leaves out, the
    /// rig's description.
    pub fn resolve_space(&self, rig: Option<&RigDescription>) -> Result<ResolvedSpace, IterError> {
        let given = self.space.clone();
        let kind = match (&given, rig.map(|r| &r.kinematics)) {
            (Some(s), _) => s.kind,
            (None, Some(Kinematics::Pair { .. })) => SpaceKind::Pair,
            (None, Some(Kinematics::Cube6 { .. })) => SpaceKind::Cube6,
            (None, Some(Kinematics::None)) => SpaceKind::Identity,
            (None, None) => {
                return Err(cfg_err(
                    "[space]: give the control space (kind, drives, responses): the rig does not describe itself",
                ))
            }
        };
        let mut spec = given.unwrap_or(SpaceSpec {
            kind,
            drives: None,
            responses: None,
            drive_units: None,
            dofs: None,
            drive_dofs: None,
            t: None,
            drive_map: None,
            units: None,
            geometry: None,
            weights: BTreeMap::new(),
            bands: BTreeMap::new(),
            normalise: BTreeMap::new(),
            monitors: None,
        });
        let views = rig_views(rig, kind);
        if let (Some(o), Some(_)) = (&self.observe, &spec.responses) {
            return Err(cfg_err(format!(
                "observe = \"{o}\" and space.responses both name what TWR observes: give one"
            )));
        }
        let view = match (&self.observe, views.first()) {
            (None, first) => first.cloned(),
            (Some(name), _) => Some(views.iter().find(|(n, _)| n == name).cloned().ok_or_else(
                || {
                    cfg_err(format!(
                        "observe = \"{name}\": the rig's views are: {}",
                        if views.is_empty() {
                            "none".to_string()
                        } else {
                            views
                                .iter()
                                .map(|(n, _)| n.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        }
                    ))
                },
            )?),
        };
        let drives = match (&spec.drives, rig) {
            (Some(d), _) => d.clone(),
            (None, Some(r)) => match (&r.kinematics, kind) {
                (Kinematics::Pair { drives, .. }, SpaceKind::Pair | SpaceKind::Identity) => {
                    drives.to_vec()
                }
                (Kinematics::Cube6 { drives, .. }, SpaceKind::Cube6 | SpaceKind::Identity) => {
                    drives.to_vec()
                }
                _ => r.drives.iter().map(|c| c.name.clone()).collect(),
            },
            (None, None) => return Err(cfg_err("space.drives: give the rig's drive channels")),
        };
        let responses = match (&spec.responses, &view, rig) {
            (Some(r), _, _) => r.clone(),
            (None, Some((_, ch)), _) => ch.clone(),
            (None, None, Some(r)) => r.observed.iter().map(|c| c.name.clone()).collect(),
            (None, None, None) => {
                return Err(cfg_err("space.responses: give the response channels"))
            }
        };
        let drive_units: Vec<String> = match &spec.drive_units {
            Some(u) => u.clone(),
            None => drives
                .iter()
                .map(|d| rig.and_then(|r| r.drive_unit(d)).unwrap_or("m").to_string())
                .collect(),
        };
        let obs_units: Vec<String> = responses
            .iter()
            .map(|o| {
                rig.and_then(|r| r.observed_unit(o))
                    .unwrap_or("m")
                    .to_string()
            })
            .collect();
        if let Some(r) = rig {
            for d in &drives {
                if r.drive_unit(d).is_none() {
                    return Err(cfg_err(format!(
                        "space.drives: '{d}' is not a drive channel of the rig ({})",
                        r.drives
                            .iter()
                            .map(|c| c.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )));
                }
            }
            for o in &responses {
                if r.observed_unit(o).is_none() {
                    return Err(cfg_err(format!(
                        "space.responses: '{o}' is not a response channel of the rig"
                    )));
                }
            }
        }
        fn refs(v: &[String]) -> Vec<&str> {
            v.iter().map(String::as_str).collect()
        }
        let need = |what: &str, v: &[String], n: usize| -> Result<(), IterError> {
            if v.len() != n {
                return Err(cfg_err(format!(
                    "space.{what}: kind = \"{}\" needs {n} channels, got {} ({})",
                    kind.name(),
                    v.len(),
                    v.join(", ")
                )));
            }
            Ok(())
        };
        let mut space = match kind {
            SpaceKind::Identity => {
                let du = refs(&drive_units);
                let units = spec.units.clone().unwrap_or(obs_units.clone());
                ControlSpace::identity_mn(&refs(&drives), &du, &refs(&responses), &refs(&units))
            }
            SpaceKind::Pair => {
                need("drives", &drives, 2)?;
                need("responses", &responses, 2)?;
                ControlSpace::pair(
                    [&drives[0], &drives[1]],
                    [&responses[0], &responses[1]],
                    &["Z", "P"],
                )
            }
            SpaceKind::Cube6 => {
                need("drives", &drives, 6)?;
                need("responses", &responses, 6)?;
                let geometry = match (spec.geometry, rig.map(|r| &r.kinematics)) {
                    (Some(g), _) => g.into(),
                    (None, Some(Kinematics::Cube6 { geometry, .. })) => *geometry,
                    _ => CubeGeometry::default(),
                };
                spec.geometry = Some(geometry.into());
                let a: [&str; 6] = std::array::from_fn(|i| drives[i].as_str());
                let o: [&str; 6] = std::array::from_fn(|i| responses[i].as_str());
                ControlSpace::cube6(a, o, &geometry, &twr_core::kinematics::DOF6)?
            }
            SpaceKind::FourPoster => {
                need("drives", &drives, 4)?;
                need("responses", &responses, 4)?;
                let a: [&str; 4] = std::array::from_fn(|i| drives[i].as_str());
                let o: [&str; 4] = std::array::from_fn(|i| responses[i].as_str());
                ControlSpace::four_poster(a, o, &twr_core::kinematics::FOUR_POSTER_DOFS)
            }
            SpaceKind::Matrix => {
                matrix_space(&spec, &drives, &drive_units, &responses, &obs_units)?
            }
        };
        if kind != SpaceKind::Identity && kind != SpaceKind::Matrix {
            space.drive_units = drive_units.clone();
            if let Some(u) = &spec.units {
                space.units = u.clone();
            }
        }
        space.weights = spec.weights.clone();
        space.bands = spec.bands.clone();
        space.normalise = spec.normalise.clone();
        space.validate()?;
        for (d, by) in &space.normalise {
            if !space.dofs.contains(d) || !space.dofs.contains(by) {
                return Err(cfg_err(format!(
                    "space.normalise.{d} = \"{by}\": both must be DOFs of the space ({})",
                    space.dofs.join(", ")
                )));
            }
        }
        let monitors: Vec<(String, Vec<String>)> = match &spec.monitors {
            Some(m) => m.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            None => views,
        };
        for (name, ch) in &monitors {
            if ch.len() != space.observed.len() {
                return Err(cfg_err(format!(
                    "space.monitors.{name}: {} channels, the space observes {}",
                    ch.len(),
                    space.observed.len()
                )));
            }
        }
        spec.drives = Some(drives);
        spec.responses = Some(responses);
        if spec.drive_units.is_none() && drive_units.iter().any(|u| u != "m") {
            spec.drive_units = Some(drive_units);
        }
        spec.monitors = Some(monitors.iter().cloned().collect());
        Ok(ResolvedSpace {
            space,
            monitors,
            spec,
        })
    }

    /// A target error with the target file named (a built-in target has no file).
    fn in_target_file(&self, e: IterError) -> IterError {
        match (e, &self.target.file) {
            (IterError::Config(m), Some(f)) => {
                cfg_err(format!("[target] file = \"{}\": {m}", f.display()))
            }
            (e, _) => e,
        }
    }

    /// Everything a session needs from this configuration: the space, the target in its
    /// DOFs and the engine, for the raw target (as [`RunConfig::load_target`] gives it)
    /// on the rig `rig` describes (or on the space `[space]` names alone).
    pub fn prepare(
        &self,
        raw_target: &Signals,
        rig: Option<&RigDescription>,
    ) -> Result<Prepared, IterError> {
        let resolved = self.resolve_space(rig)?;
        let target = target_in_space(raw_target, &resolved.space, &self.target.channels)
            .map_err(|e| self.in_target_file(e))?;
        let engine = self.strategy.engine(
            self.engine_config(),
            &resolved.space,
            &target,
            &resolved.monitors,
        )?;
        Ok(Prepared {
            resolved,
            target,
            engine,
        })
    }

    /// The engine alone (see [`RunConfig::prepare`]).
    pub fn engine(
        &self,
        raw_target: &Signals,
        rig: Option<&RigDescription>,
    ) -> Result<Engine, IterError> {
        Ok(self.prepare(raw_target, rig)?.engine)
    }
}

/// Keys whose value is a pair `[a, b]`: a longer or shorter array is refused (serde's
/// tuples would take the first two numbers of a longer one).
const PAIR_KEYS: [(&str, &str); 4] = [
    ("si", "band"),
    ("inverse", "band"),
    ("inverse", "rolloff"),
    ("iteration", "pad_s"),
];

/// Refuses a pair key (`si.band`, `inverse.band`, `inverse.rolloff`, `iteration.pad_s`
/// and every `space.bands` entry) that is not an array of exactly two numbers; `source`
/// names the file.
pub fn check_pairs(table: &toml::Table, source: &str) -> Result<(), IterError> {
    let check = |key: String, v: &toml::Value| -> Result<(), IterError> {
        match v.as_array() {
            Some(a) if a.len() == 2 => Ok(()),
            _ => Err(cfg_err(format!(
                "{source}: {key} = {v}: must be exactly two numbers [low, high]"
            ))),
        }
    };
    for (section, key) in PAIR_KEYS {
        if let Some(v) = table.get(section).and_then(|s| s.get(key)) {
            check(format!("{section}.{key}"), v)?;
        }
    }
    if let Some(bands) = table
        .get("space")
        .and_then(|s| s.get("bands"))
        .and_then(toml::Value::as_table)
    {
        for (dof, v) in bands {
            check(format!("space.bands.{dof}"), v)?;
        }
    }
    Ok(())
}

/// Samples per channel the SI record may hold (8 bytes each: 1 GiB per channel), so
/// that a huge `si.block` or `si.averages` is refused instead of exhausting memory.
pub const MAX_RECORD_SAMPLES: usize = 1 << 27;

/// `key = value` is refused unless `ok`; `range` says what is allowed.
fn in_range(key: &str, value: f64, ok: bool, range: &str) -> Result<(), IterError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(cfg_err(format!("{key} = {value}: must be in {range}")))
    }
}

/// `key` in the open interval `(lo, hi)`.
fn open_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), IterError> {
    in_range(key, v, v > lo && v < hi, &format!("({lo}, {hi})"))
}

/// `key` strictly positive (and finite).
fn positive(key: &str, v: f64) -> Result<(), IterError> {
    in_range(key, v, v > 0.0, "(0, inf)")
}

/// `key` at least zero (and finite).
fn non_negative(key: &str, v: f64) -> Result<(), IterError> {
    in_range(key, v, v >= 0.0, "[0, inf)")
}

/// `key` (a count) at least `min`.
fn at_least(key: &str, v: usize, min: usize) -> Result<(), IterError> {
    if v >= min {
        Ok(())
    } else {
        Err(cfg_err(format!("{key} = {v}: must be at least {min}")))
    }
}

/// A frequency band `[lo, hi]` Hz: two increasing numbers inside (0, fs/2].
fn band_range(key: &str, (lo, hi): (f64, f64), fs: f64) -> Result<(), IterError> {
    let ny = fs / 2.0;
    if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo && hi <= ny {
        Ok(())
    } else {
        Err(cfg_err(format!(
            "{key} = [{lo}, {hi}] Hz: must be two increasing numbers with 0 < low < high <= fs/2 = {ny} Hz"
        )))
    }
}

impl RunConfig {
    /// Checks every numeric key against its allowed range, and the target `prepared`
    /// holds against the identification, before a session writes anything. The errors
    /// name the key, its value and the allowed range.
    ///
    /// The engine itself ([`Engine::new`]) accepts wider gains (studies of divergence
    /// and back-off play `c2` above 2); a configuration file run by a user is held to
    /// the ranges here.
    pub fn validate(&self, prepared: &Prepared) -> Result<(), IterError> {
        self.validate_ranges(prepared.target.fs())?;
        self.validate_prepared(prepared)
    }

    /// The ranges of every numeric key ([`RunConfig::validate`]'s first half), for a
    /// target sampled at `fs` Hz: what can be checked before the engine is built.
    pub fn validate_ranges(&self, fs: f64) -> Result<(), IterError> {
        self.validate_iteration()?;
        // Also checked by the engine; here so that the error names the file.
        crate::engine::check_damage_rule(&self.iteration)?;
        self.robust.validate(&self.si)?;
        self.validate_inverse(fs)?;
        self.validate_si(fs)?;
        self.validate_limits()?;
        self.validate_space(fs)
    }

    /// The checks that need the prepared engine and target ([`RunConfig::validate`]'s
    /// second half): the SI block within the record, a target that can be reproduced.
    pub fn validate_prepared(&self, prepared: &Prepared) -> Result<(), IterError> {
        let record = prepared.engine.target().len();
        if self.si.block > record {
            return Err(cfg_err(format!(
                "si.block = {}: must be at most the record's {record} samples (the target with iteration.pad_s)",
                self.si.block
            )));
        }
        validate_target(&prepared.target, self.si.block)
    }

    fn validate_iteration(&self) -> Result<(), IterError> {
        let it = &self.iteration;
        open_range("iteration.c1", it.c1, 0.0, 2.0)?;
        open_range("iteration.c2", it.c2, 0.0, 2.0)?;
        at_least("iteration.updates", it.updates, 1)?;
        at_least("iteration.max_updates", it.max_updates, 1)?;
        at_least("iteration.divergence_updates", it.divergence_updates, 1)?;
        non_negative("iteration.divergence_tolerance", it.divergence_tolerance)?;
        if let Some(g) = it.error_goal {
            open_range("iteration.error_goal", g, 0.0, 1.0)?;
        }
        let lv = it.two_stage.level;
        in_range(
            "iteration.two_stage.level",
            lv,
            lv > 0.0 && lv <= 1.0,
            "(0, 1]",
        )?;
        at_least("iteration.two_stage.z_updates", it.two_stage.z_updates, 1)?;
        non_negative("iteration.pad_s[0]", it.pad_s.0)?;
        non_negative("iteration.pad_s[1]", it.pad_s.1)
    }

    fn validate_inverse(&self, fs: f64) -> Result<(), IterError> {
        let inv = &self.inverse;
        match inv.regularisation {
            crate::inverse::Regularisation::TruncatedSvd { rel_threshold } => open_range(
                "inverse.regularisation.rel_threshold",
                rel_threshold,
                0.0,
                1.0,
            )?,
            crate::inverse::Regularisation::Tikhonov { rel } => {
                open_range("inverse.regularisation.rel", rel, 0.0, 1.0)?
            }
        }
        band_range("inverse.band", inv.band, fs)?;
        non_negative("inverse.rolloff[0]", inv.rolloff.0)?;
        non_negative("inverse.rolloff[1]", inv.rolloff.1)?;
        let width = inv.band.1 - inv.band.0;
        let r = inv.rolloff.0 + inv.rolloff.1;
        in_range(
            "inverse.rolloff (sum)",
            r,
            r <= width,
            &format!("[0, {width}] Hz, the width of inverse.band"),
        )?;
        if let Some(c) = inv.coherence_gain {
            in_range("inverse.coherence_gain", c, c > 0.0 && c <= 1.0, "(0, 1]")?;
        }
        if !(1..=64).contains(&inv.oversample) {
            return Err(cfg_err(format!(
                "inverse.oversample = {}: must be in [1, 64]",
                inv.oversample
            )));
        }
        let t = inv.kernel_taper;
        in_range(
            "inverse.kernel_taper",
            t,
            (0.0..=0.5).contains(&t),
            "[0, 0.5]",
        )
    }

    fn validate_si(&self, fs: f64) -> Result<(), IterError> {
        let si = &self.si;
        band_range("si.band", si.band, fs)?;
        non_negative("si.taper_s", si.taper_s)?;
        if let Some(l) = si.level {
            positive("si.level", l)?;
        }
        for (dof, l) in &si.levels {
            positive(&format!("si.levels.{dof}"), *l)?;
        }
        non_negative("si.zero_target_level", si.zero_target_level)?;
        if let Some(l) = si.refine_zero_target_level {
            non_negative("si.refine_zero_target_level", l)?;
        }
        let c = si.coherence_warn;
        in_range("si.coherence_warn", c, (0.0..=1.0).contains(&c), "[0, 1]")?;
        let k = si.condition_warn;
        in_range("si.condition_warn", k, k >= 1.0, "[1, inf)")?;
        si.validate(fs)
    }

    fn validate_limits(&self) -> Result<(), IterError> {
        let l = &self.limits;
        for (key, v) in [
            ("limits.displacement", l.displacement),
            ("limits.velocity", l.velocity),
            ("limits.acceleration", l.acceleration),
        ] {
            if let Some(v) = v {
                positive(key, v)?;
            }
        }
        Ok(())
    }

    fn validate_space(&self, fs: f64) -> Result<(), IterError> {
        let Some(space) = &self.space else {
            return Ok(());
        };
        for (dof, w) in &space.weights {
            positive(&format!("space.weights.{dof}"), *w)?;
        }
        for (dof, b) in &space.bands {
            band_range(&format!("space.bands.{dof}"), *b, fs)?;
        }
        Ok(())
    }
}

/// A target the iteration can reproduce: finite, at least one SI block long, and not
/// zero on every DOF (its errors would be 0/0).
pub fn validate_target(target: &Signals, block: usize) -> Result<(), IterError> {
    if target.len() < block {
        return Err(cfg_err(format!(
            "target: {} samples ({:.3} s) is shorter than one SI block (si.block = {block} samples, {:.3} s)",
            target.len(),
            target.len() as f64 / target.fs(),
            block as f64 / target.fs()
        )));
    }
    for (name, x) in target.names().iter().zip(target.data()) {
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(cfg_err(format!(
                "target channel '{name}' sample {k} is {}: a target must be finite",
                x[k]
            )));
        }
    }
    if target.data().iter().all(|x| x.iter().all(|v| *v == 0.0)) {
        return Err(cfg_err(format!(
            "target: every DOF ({}) is all zero; there is nothing to reproduce",
            target.names().join(", ")
        )));
    }
    Ok(())
}

/// A configuration made ready to run (see [`RunConfig::prepare`]).
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The control space and monitors.
    pub resolved: ResolvedSpace,
    /// The target in the space's DOFs (what a session stores as `target.csv`).
    pub target: Signals,
    /// The engine.
    pub engine: Engine,
}

/// The views of the rig that fit a space of `kind` (the pair's or the cube's).
fn rig_views(rig: Option<&RigDescription>, kind: SpaceKind) -> Vec<(String, Vec<String>)> {
    match rig.map(|r| &r.kinematics) {
        Some(Kinematics::Pair { views, .. })
            if matches!(kind, SpaceKind::Pair | SpaceKind::Identity) =>
        {
            views.iter().map(|(n, v)| (n.clone(), v.to_vec())).collect()
        }
        Some(Kinematics::Cube6 { views, .. })
            if matches!(kind, SpaceKind::Cube6 | SpaceKind::Identity) =>
        {
            views.iter().map(|(n, v)| (n.clone(), v.to_vec())).collect()
        }
        _ => Vec::new(),
    }
}

/// A `matrix` space from its written-out matrices.
fn matrix_space(
    spec: &SpaceSpec,
    drives: &[String],
    drive_units: &[String],
    responses: &[String],
    obs_units: &[String],
) -> Result<ControlSpace, IterError> {
    let dofs = spec
        .dofs
        .clone()
        .ok_or_else(|| cfg_err("space.dofs: kind = \"matrix\" needs the names of its DOFs"))?;
    let t = spec
        .t
        .clone()
        .ok_or_else(|| cfg_err("space.t: kind = \"matrix\" needs t (dofs x responses)"))?;
    let drive_map = spec.drive_map.clone().ok_or_else(|| {
        cfg_err("space.drive_map: kind = \"matrix\" needs drive_map (drives x drive_dofs)")
    })?;
    let drive_dofs = spec.drive_dofs.clone().unwrap_or_else(|| dofs.clone());
    let units = match &spec.units {
        Some(u) => u.clone(),
        None => {
            // A DOF's unit is that of the responses it combines, when they share one.
            let mut out = Vec::new();
            for (k, row) in t.iter().enumerate() {
                let used: Vec<&String> = row
                    .iter()
                    .zip(obs_units)
                    .filter(|(w, _)| **w != 0.0)
                    .map(|(_, u)| u)
                    .collect();
                match used.first() {
                    Some(u) if used.iter().all(|v| v == u) => out.push((*u).clone()),
                    _ => {
                        return Err(cfg_err(format!(
                            "space.units: DOF '{}' combines responses of different units; give space.units",
                            dofs.get(k).map_or("?", String::as_str)
                        )))
                    }
                }
            }
            out
        }
    };
    let sp = ControlSpace {
        dofs,
        units,
        observed: responses.to_vec(),
        drives: drives.to_vec(),
        drive_units: drive_units.to_vec(),
        controlled: drive_dofs.clone(),
        drive_dofs,
        t,
        drive_map,
        outputs: Vec::new(),
        weights: BTreeMap::new(),
        bands: BTreeMap::new(),
        normalise: BTreeMap::new(),
    }
    .completed();
    let mut sp = sp;
    sp.outputs = sp.dofs.clone();
    Ok(sp)
}

/// The target in the space's DOFs, from a target whose channels are (after the renames
/// of `channels`: DOF or response name -> column) the DOFs or every response channel.
/// DOFs the target lacks get a zero target; a column that is neither is refused unless
/// it is all zero. Units must be the DOFs' (a column without a unit is taken in them).
pub fn target_in_space(
    raw: &Signals,
    space: &ControlSpace,
    channels: &BTreeMap<String, String>,
) -> Result<Signals, IterError> {
    let mut names: Vec<String> = raw.names().to_vec();
    for (dof, column) in channels {
        if !space.dofs.contains(dof) && !space.observed.contains(dof) {
            return Err(cfg_err(format!(
                "target.channels.{dof}: '{dof}' is neither a DOF ({}) nor a response channel ({}) of the space",
                space.dofs.join(", "),
                space.observed.join(", ")
            )));
        }
        let Some(i) = raw.index_of(column) else {
            return Err(cfg_err(format!(
                "target.channels.{dof} = \"{column}\": the target has no channel '{column}' (it has: {})",
                raw.names().join(", ")
            )));
        };
        names[i] = dof.clone();
    }
    let renamed = raw.clone().renamed(names)?;
    let from_observed = space.observed.iter().all(|o| renamed.index_of(o).is_some())
        && !space.dofs.iter().all(|d| renamed.index_of(d).is_some());
    if from_observed {
        for (c, o) in space.observed.iter().enumerate() {
            let unit = &renamed.units()[renamed.index_of(o).expect("present")];
            // The channel feeds the DOFs with a non-zero entry in its column of t.
            for (d, row) in space.t.iter().enumerate() {
                if row[c] != 0.0 {
                    check_unit(o, unit, &space.units[d])?;
                }
            }
        }
        let dofs = space.to_dofs(&renamed)?;
        return Ok(dofs);
    }
    let n = renamed.len();
    let mut data = Vec::with_capacity(space.n_dofs());
    let mut matched = 0;
    for (d, unit) in space.dofs.iter().zip(&space.units) {
        match renamed.index_of(d) {
            Some(i) => {
                check_unit(d, &renamed.units()[i], unit)?;
                data.push(renamed.channel(i).to_vec());
                matched += 1;
            }
            None => data.push(vec![0.0; n]),
        }
    }
    for (i, c) in renamed.names().iter().enumerate() {
        let known = space.dofs.contains(c);
        if !known && renamed.channel(i).iter().any(|v| *v != 0.0) {
            return Err(cfg_err(format!(
                "target channel '{c}' is not a DOF of the space ({}) nor one of its response channels ({}); map it with [target] channels",
                space.dofs.join(", "),
                space.observed.join(", ")
            )));
        }
    }
    if matched == 0 {
        return Err(cfg_err(format!(
            "target channels [{}] are neither the DOFs [{}] nor the response channels [{}]",
            raw.names().join(", "),
            space.dofs.join(", "),
            space.observed.join(", ")
        )));
    }
    Ok(Signals::new(
        renamed.fs(),
        space.dofs.clone(),
        space.units.clone(),
        data,
    )?)
}

/// A target channel's unit against its DOF's: equal, or none given.
fn check_unit(channel: &str, unit: &str, want: &str) -> Result<(), IterError> {
    if unit.is_empty() || unit == want {
        Ok(())
    } else {
        Err(cfg_err(format!(
            "target channel '{channel}' is in '{unit}', its DOF is in '{want}'"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use twr_core::Channel;

    fn pair_rig() -> RigDescription {
        let ch = |n: &str| Channel::new(n, "m");
        RigDescription {
            name: "test pair".into(),
            drives: vec![ch("d1"), ch("d2")],
            observed: vec![
                ch("s1"),
                ch("s2"),
                ch("t1"),
                ch("t2"),
                Channel::new("p", "Pa"),
            ],
            kinematics: Kinematics::Pair {
                drives: ["d1".into(), "d2".into()],
                views: vec![
                    ("sensed".into(), ["s1".into(), "s2".into()]),
                    ("true".into(), ["t1".into(), "t2".into()]),
                ],
            },
        }
    }

    #[test]
    fn the_space_defaults_from_the_rig_and_is_written_out() {
        let cfg = RunConfig::default();
        let r = cfg.resolve_space(Some(&pair_rig())).unwrap();
        assert_eq!(r.space.drives, ["d1", "d2"]);
        assert_eq!(r.space.observed, ["s1", "s2"]);
        assert_eq!(r.monitors.len(), 2);
        let cfg = RunConfig {
            observe: Some("true".into()),
            ..RunConfig::default()
        };
        let ex = cfg.explicit(Some(&pair_rig())).unwrap();
        let text = toml::to_string(&ex).unwrap();
        let back = RunConfig::from_toml_str(&text, "x").unwrap();
        let r = back.resolve_space(None).unwrap();
        assert_eq!(r.space.observed, ["t1", "t2"]);
        assert_eq!(r.monitors.len(), 2, "{text}");
        let bad = RunConfig {
            observe: Some("camera".into()),
            ..RunConfig::default()
        };
        let e = bad
            .resolve_space(Some(&pair_rig()))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("observe = \"camera\"") && e.contains("sensed, true"),
            "{e}"
        );
    }

    #[test]
    fn matrix_spaces_are_checked_with_their_keys() {
        let text = r#"
            strategy = "nonmodal"
            [space]
            kind = "matrix"
            drives = ["d1", "d2"]
            responses = ["y1", "y2", "y3"]
            dofs = ["A", "B"]
            t = [[1.0, 0.0, 0.0], [0.0, 1.0]]
            drive_map = [[1.0, 0.0], [0.0, 1.0]]
        "#;
        let cfg = RunConfig::from_toml_str(text, "cfg.toml").unwrap();
        let e = cfg.resolve_space(None).unwrap_err().to_string();
        assert!(e.contains("space.t must be 2 x 3"), "{e}");
        let cfg = RunConfig::from_toml_str(
            "[space]\nkind = \"pair\"\ndrives = [\"a\"]\nresponses = [\"x\", \"y\"]\n",
            "c",
        )
        .unwrap();
        let e = cfg.resolve_space(None).unwrap_err().to_string();
        assert!(e.contains("space.drives") && e.contains("needs 2"), "{e}");
        let cfg = RunConfig::from_toml_str(
            "[space]\nkind = \"identity\"\ndrives = [\"a\", \"a\"]\nresponses = [\"x\", \"y\"]\n",
            "c",
        )
        .unwrap();
        let e = cfg.resolve_space(None).unwrap_err().to_string();
        assert!(e.contains("'a' is named twice"), "{e}");
    }

    #[test]
    fn targets_map_onto_dofs_with_units_checked() {
        let space = ControlSpace::pair(["d1", "d2"], ["s1", "s2"], &["Z", "P"]);
        let raw = Signals::new(
            100.0,
            vec!["vert".into()],
            vec!["m".into()],
            vec![vec![1.0, 2.0]],
        )
        .unwrap();
        let map: BTreeMap<String, String> = [("Z".to_string(), "vert".to_string())].into();
        let t = target_in_space(&raw, &space, &map).unwrap();
        assert_eq!(t.channel(0), &[1.0, 2.0]);
        assert_eq!(t.channel(1), &[0.0, 0.0]);
        let e = target_in_space(&raw, &space, &BTreeMap::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("'vert'"), "{e}");
        let bad: BTreeMap<String, String> = [("Z".to_string(), "nope".to_string())].into();
        let e = target_in_space(&raw, &space, &bad).unwrap_err().to_string();
        assert!(e.contains("target.channels.Z = \"nope\""), "{e}");
        let newton =
            Signals::new(100.0, vec!["Z".into()], vec!["N".into()], vec![vec![1.0]]).unwrap();
        let e = target_in_space(&newton, &space, &BTreeMap::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("'N'") && e.contains("'m'"), "{e}");
    }

    /// `iteration.updates` under two-stage (the default strategy) and `two_stage` under
    /// a single-stage strategy are named as unused; a key the strategy uses is not.
    #[test]
    fn keys_the_strategy_does_not_use_are_named() {
        let unused = |text: &str| {
            RunConfig::from_toml_str(text, "t.toml")
                .unwrap()
                .unused_keys(text)
        };
        let u = unused("[iteration]\nupdates = 20\n");
        assert_eq!(u.len(), 1);
        assert!(u[0].starts_with("iteration.updates is not used"), "{u:?}");
        let u = unused("strategy = \"modal\"\n[iteration.two_stage]\nz_updates = 3\n");
        assert!(u.len() == 1 && u[0].contains("not by modal"), "{u:?}");
        assert!(unused("strategy = \"modal\"\n[iteration]\nupdates = 20\n").is_empty());
        assert!(unused("[iteration.two_stage]\nz_updates = 3\n").is_empty());
        let u = unused("[iteration]\ndamage_slopes = [4.0]\n");
        assert!(
            u.len() == 1 && u[0].contains("only with iteration.damage_band"),
            "{u:?}"
        );
        assert!(
            unused("[iteration]\ndamage_band = [0.8, 1.25]\ndamage_slopes = [4.0]\n").is_empty()
        );
    }
}
