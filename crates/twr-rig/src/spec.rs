//! One loader for every virtual rig: a preset name or a TOML rig file dispatched on its
//! `kind`, with the command line's overrides, giving a [`RigModel`] that builds a seeded
//! rig ([`SimRig`]), describes its channels and kinematics for the iteration
//! ([`RigDescription`]) and reports itself for `twr rig info` ([`RigReport`]).
//!
//! Kinds (`kind = "..."` at the top of a rig file):
//! - `"table"` (the default when `kind` is absent, so every 2-DOF rig file loads as
//!   before): the 2-DOF table, [`RigParams`] (`RIG_FILE.md`);
//! - `"cube6"`: the 6-DOF CUBE, [`Cube6Params`] (`CUBE6.md`);
//! - `"statespace"`: a linear model of the user's own rig, [`StateSpaceSpec`](crate::StateSpaceSpec)
//!   (`STATESPACE.md`).
//!
//! Callers never match on preset names: [`preset_names`] lists them, [`RigModel::load`]
//! resolves them.

use crate::cube6::{self, Cube6Info, Cube6Params, Cube6Rig};
use crate::describe::{cube6_description, table_description_observing};
use crate::statespace::{StateSpaceError, StateSpaceInfo, StateSpaceRig};
use crate::table::analysis::{
    rig_info, square_wave_test, RigInfo, SquareWaveOptions, SquareWaveReport,
};
use crate::table::params::{Physics, RigParamError, RigParams, PRESETS};
use crate::table::sim::VirtualRig;
use serde::Serialize;
use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::{Channel, Kinematics, Rig, RigDescription};

/// A rig that can be simulated: a [`Rig`] whose noise stream is chosen per play.
pub trait SimRig: Rig + Send {
    /// Sets the number of the next play: its noise is drawn from the streams of
    /// `(seed, play)`, so a resumed session meets the same noise as an uninterrupted
    /// one (as [`VirtualRig::set_plays`]). A noise-free rig ignores it.
    fn set_play(&mut self, play: u64);
}

impl SimRig for VirtualRig {
    fn set_play(&mut self, play: u64) {
        self.set_plays(play);
    }
}

impl SimRig for StateSpaceRig {
    fn set_play(&mut self, _play: u64) {}
}

impl SimRig for Cube6Rig {
    fn set_play(&mut self, play: u64) {
        self.set_plays(play);
    }
}

/// Why a rig could not be loaded. Every variant names the file (or preset), the key
/// and the value, and what is allowed; a file that could not be read keeps the I/O
/// error as its source.
#[derive(Debug, Error)]
pub enum SpecError {
    /// The 2-DOF table's parameters were refused.
    #[error(transparent)]
    Table(#[from] RigParamError),
    /// The 6-DOF table's parameters were refused.
    #[error(transparent)]
    Cube6(#[from] cube6::Cube6Error),
    /// A state-space rig file was refused.
    #[error(transparent)]
    StateSpace(#[from] StateSpaceError),
    /// Neither a preset nor an existing file.
    #[error("rig '{spec}' is neither a preset ({allowed}) nor an existing rig file")]
    NotFound {
        /// What was asked for.
        spec: String,
        /// The presets.
        allowed: String,
    },
    /// The file could not be read (the reason is the source, as a chain of errors
    /// prints it: "rig file 'x': cannot read it: permission denied").
    #[error("rig file '{}': cannot read it", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML.
    #[error("rig file '{source_name}': {}", error.to_string().trim_end())]
    Syntax {
        /// The file.
        source_name: String,
        /// What the TOML parser said (with the line and column).
        error: toml::de::Error,
    },
    /// An unknown or mistyped `kind`.
    #[error("rig file '{source_name}': `kind` = {value} is not a rig kind (allowed: \"table\", \"cube6\", \"statespace\")")]
    Kind {
        /// The file.
        source_name: String,
        /// The value as written.
        value: String,
    },
    /// An override that this kind of rig does not have.
    #[error("rig '{rig}': {message}")]
    Override {
        /// The rig.
        rig: String,
        /// Why.
        message: String,
    },
}

/// Overrides from the command line or a run configuration, applied after loading.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Overrides {
    /// Switch the rig's sensor and hydraulic noise on or off (applied last, so it
    /// also wins over a physics bundle's noise).
    pub noise: Option<bool>,
    /// A physics bundle (2-DOF table only): replaces a rig file's `physics` key, so
    /// the keys the file writes still win over the bundle.
    pub physics: Option<Physics>,
}

/// `twr rig info` of any rig, as JSON (serialised without a wrapper: a 2-DOF table's
/// JSON is as it always was).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum RigReport {
    /// The 2-DOF table: parameters, modes, poles and the square-wave test.
    Table {
        /// Parameters, modes and poles.
        #[serde(flatten)]
        info: Box<RigInfo>,
        /// The square-wave test of both loops.
        square_wave: SquareWaveReport,
    },
    /// The 6-DOF table.
    Cube6(Box<Cube6Info>),
    /// A state-space rig.
    StateSpace(Box<StateSpaceInfo>),
}

/// A loaded rig: the parameters of one kind of virtual rig.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // loaded once per command; boxing the table's would change its callers
pub enum RigModel {
    /// The 2-DOF table.
    Table(RigParams),
    /// The 6-DOF CUBE.
    Cube6(Box<Cube6Params>),
    /// A state-space rig.
    StateSpace(Box<StateSpaceRig>),
}

/// Every preset name, 2-DOF first.
pub fn preset_names() -> Vec<&'static str> {
    PRESETS
        .iter()
        .copied()
        .chain(cube6::PRESETS.iter().copied())
        .collect()
}

impl RigModel {
    /// A preset (see [`preset_names`]; `E'` is accepted for `E-prime`) or the path of a
    /// TOML rig file, then the overrides.
    pub fn load(spec: &str, overrides: &Overrides) -> Result<RigModel, SpecError> {
        let model = match Self::preset(spec) {
            Some(m) => match (m?, overrides.physics) {
                (RigModel::Table(mut p), Some(ph)) => {
                    p.apply_physics(ph);
                    RigModel::Table(p)
                }
                (m, _) => m,
            },
            None => {
                let path = Path::new(spec);
                if !path.is_file() {
                    return Err(SpecError::NotFound {
                        spec: spec.into(),
                        allowed: preset_names().join(", "),
                    });
                }
                Self::from_file_with(path, overrides.physics)?
            }
        };
        model.with_overrides(overrides)
    }

    /// The preset of that name, if it is one.
    pub fn preset(name: &str) -> Option<Result<RigModel, SpecError>> {
        if PRESETS.contains(&name) || name == "E'" {
            return Some(
                RigParams::preset(name)
                    .map(RigModel::Table)
                    .map_err(Into::into),
            );
        }
        if cube6::PRESETS.contains(&name) {
            return Some(
                Cube6Params::preset(name)
                    .map(|p| RigModel::Cube6(Box::new(p)))
                    .map_err(Into::into),
            );
        }
        None
    }

    /// Reads a rig file (any kind).
    pub fn from_file(path: &Path) -> Result<RigModel, SpecError> {
        Self::from_file_with(path, None)
    }

    /// [`RigModel::from_file`] with a physics bundle from outside (a command line's
    /// `--physics`).
    pub fn from_file_with(path: &Path, physics: Option<Physics>) -> Result<RigModel, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str_with(&text, &path.display().to_string(), physics)
    }

    /// Parses a rig file's text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<RigModel, SpecError> {
        Self::from_toml_str_with(text, source, None)
    }

    /// [`RigModel::from_toml_str`] with a physics bundle from outside.
    pub fn from_toml_str_with(
        text: &str,
        source: &str,
        physics: Option<Physics>,
    ) -> Result<RigModel, SpecError> {
        let mut table: toml::Table =
            text.parse()
                .map_err(|error: toml::de::Error| SpecError::Syntax {
                    source_name: source.into(),
                    error,
                })?;
        let kind = match table.remove("kind") {
            None => "table".to_string(),
            Some(toml::Value::String(s)) => s,
            Some(v) => {
                return Err(SpecError::Kind {
                    source_name: source.into(),
                    value: v.to_string(),
                })
            }
        };
        match kind.as_str() {
            "table" => {
                // the 2-DOF reader takes text: give it the file without `kind`
                let text = if text.contains("kind") {
                    toml::to_string(&table).unwrap_or_default()
                } else {
                    text.to_string()
                };
                Ok(RigModel::Table(RigParams::from_toml_str_with(
                    &text, source, physics,
                )?))
            }
            "cube6" => Ok(RigModel::Cube6(Box::new(Cube6Params::from_table(
                table, source,
            )?))),
            "statespace" => Ok(RigModel::StateSpace(Box::new(StateSpaceRig::from_table(
                table, source,
            )?))),
            other => Err(SpecError::Kind {
                source_name: source.into(),
                value: format!("\"{other}\""),
            }),
        }
    }

    /// Applies the overrides (a state-space rig has no noise to switch on).
    pub fn with_overrides(mut self, o: &Overrides) -> Result<RigModel, SpecError> {
        if let (Some(ph), false) = (o.physics, matches!(self, RigModel::Table(_))) {
            if ph != Physics::Linear {
                return Err(SpecError::Override {
                    rig: self.name(),
                    message: format!(
                        "physics = \"{ph}\" exists for the 2-DOF table only (this rig's \
                         physics is linear; allowed here: linear)"
                    ),
                });
            }
        }
        if let Some(noise) = o.noise {
            match &mut self {
                RigModel::Table(p) => p.noise = noise,
                RigModel::Cube6(p) => p.noise = noise,
                RigModel::StateSpace(s) => {
                    if noise {
                        return Err(SpecError::Override {
                            rig: s.spec().name.clone(),
                            message: "a state-space rig has no noise model: the noise \
                                      override cannot switch it on"
                                .into(),
                        });
                    }
                }
            }
        }
        Ok(self)
    }

    /// The rig's name.
    pub fn name(&self) -> String {
        match self {
            RigModel::Table(p) => p.name.clone(),
            RigModel::Cube6(p) => p.name.clone(),
            RigModel::StateSpace(s) => s.spec().name.clone(),
        }
    }

    /// Builds the rig; `seed` seeds every noise source.
    pub fn build(&self, seed: u64) -> Result<Box<dyn SimRig>, SpecError> {
        Ok(match self {
            RigModel::Table(p) => Box::new(VirtualRig::new(p.clone(), seed)?),
            RigModel::Cube6(p) => Box::new(Cube6Rig::new((**p).clone(), seed)?),
            RigModel::StateSpace(s) => Box::new((**s).clone()),
        })
    }

    /// Channels, units and the control space that fits.
    pub fn describe(&self) -> RigDescription {
        match self {
            RigModel::Table(p) => table_description_observing(&p.name, p.twr_observes),
            RigModel::Cube6(p) => cube6_description(p),
            RigModel::StateSpace(s) => {
                let sp = s.spec();
                let channels = |n: &[String], u: &[String]| {
                    n.iter()
                        .zip(u)
                        .map(|(n, u)| Channel::new(n.clone(), u.clone()))
                        .collect()
                };
                RigDescription {
                    name: sp.name.clone(),
                    drives: channels(&sp.inputs, &sp.units_in),
                    observed: channels(&sp.outputs, &sp.units_out),
                    kinematics: Kinematics::None,
                }
            }
        }
    }

    /// Everything `twr rig info` shows (the square-wave tests run the rig).
    pub fn report(&self) -> Result<RigReport, SpecError> {
        Ok(match self {
            RigModel::Table(p) => {
                p.validate()?;
                RigReport::Table {
                    info: Box::new(rig_info(p)),
                    square_wave: square_wave_test(p, &SquareWaveOptions::default())?,
                }
            }
            RigModel::Cube6(p) => RigReport::Cube6(Box::new(cube6::info(p)?)),
            RigModel::StateSpace(s) => RigReport::StateSpace(Box::new(s.info())),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::sim::OBSERVED_CHANNELS;

    fn write(dir: &Path, name: &str, text: &str) -> String {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        f.display().to_string()
    }

    #[test]
    fn presets_of_every_kind_load() {
        for name in preset_names() {
            let m = RigModel::load(name, &Overrides::default()).unwrap();
            assert_eq!(m.name(), name);
        }
        assert_eq!(
            RigModel::load("E'", &Overrides::default()).unwrap().name(),
            "E-prime"
        );
        let e = RigModel::load("G", &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'G'") && e.contains("E-prime") && e.contains("cube6-qc"),
            "{e}"
        );
    }

    #[test]
    fn files_dispatch_on_kind_and_table_is_the_default() {
        let dir = tempfile_dir();
        let old = write(&dir, "old.toml", "preset = \"C\"\npayload_kg = 100.0\n");
        match RigModel::load(&old, &Overrides::default()).unwrap() {
            RigModel::Table(p) => assert_eq!((p.name.as_str(), p.payload_kg), ("C", 100.0)),
            m => panic!("not a table: {m:?}"),
        }
        let t = write(&dir, "t.toml", "kind = \"table\"\npreset = \"F\"\n");
        assert_eq!(
            RigModel::load(&t, &Overrides::default()).unwrap().name(),
            "F"
        );
        let c = write(&dir, "c.toml", "kind = \"cube6\"\npreset = \"cube6-D\"\n");
        let m = RigModel::load(
            &c,
            &Overrides {
                noise: Some(true),
                ..Default::default()
            },
        )
        .unwrap();
        match &m {
            RigModel::Cube6(p) => assert!(p.noise && p.name == "cube6-D"),
            m => panic!("not a cube6: {m:?}"),
        }
        let k = write(&dir, "k.toml", "kind = \"tabel\"\n");
        let e = RigModel::load(&k, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("k.toml") && e.contains("\"tabel\"") && e.contains("statespace"),
            "{e}"
        );
        let k = write(&dir, "k2.toml", "kind = 3\n");
        let e = RigModel::load(&k, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("`kind` = 3"), "{e}");
        let bad = write(&dir, "bad.toml", "kind = \"table\"\ntable_mass_kg = -1.0\n");
        let e = RigModel::load(&bad, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.toml") && e.contains("table_mass_kg") && e.contains("-1"),
            "{e}"
        );
        let e = RigModel::load("nope.toml", &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("'nope.toml'") && e.contains("cube6"), "{e}");
        let syn = write(&dir, "syn.toml", "kind = \n");
        let e = RigModel::load(&syn, &Overrides::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("syn.toml") && e.contains("line 1"), "{e}");
    }

    #[test]
    fn a_statespace_rig_refuses_noise_and_describes_itself() {
        let dir = tempfile_dir();
        let s = write(
            &dir,
            "ss.toml",
            "kind = \"statespace\"\ntime = \"discrete\"\nfs = 100.0\ninputs = [\"u\"]\n\
             outputs = [\"y\", \"f\"]\nunits_in = [\"m\"]\nunits_out = [\"m\", \"N\"]\n\
             a = [[0.5]]\nb = [[1.0]]\nc = [[1.0], [2.0]]\n",
        );
        let m = RigModel::load(&s, &Overrides::default()).unwrap();
        let d = m.describe();
        assert_eq!(d.drives, vec![Channel::new("u", "m")]);
        assert_eq!(d.observed[1], Channel::new("f", "N"));
        assert_eq!(d.kinematics, Kinematics::None);
        let mut rig = m.build(0).unwrap();
        rig.set_play(7);
        let y = rig
            .play(
                &twr_core::Signals::from_channels(100.0, &["u"], vec![vec![1.0, 0.0, 0.0]])
                    .unwrap(),
            )
            .unwrap();
        assert_eq!(y.channel(1), &[0.0, 2.0, 1.0]);
        let e = RigModel::load(
            &s,
            &Overrides {
                noise: Some(true),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("noise"), "{e}");
    }

    #[test]
    fn the_table_describes_its_pair() {
        let m = RigModel::load("E", &Overrides::default()).unwrap();
        let d = m.describe();
        assert_eq!(d.drives.len(), 2);
        assert_eq!(d.observed.len(), OBSERVED_CHANNELS.len());
        match d.kinematics {
            // E observes the true positions: its `true` view comes first
            Kinematics::Pair { views, .. } => {
                assert_eq!(views[0].0, "true");
                assert_eq!(views[0].1, ["a1_true", "a2_true"]);
                assert_eq!(views[1].1, ["a1", "a2"]);
            }
            k => panic!("{k:?}"),
        }
        let r = m.report().unwrap();
        let RigReport::Table { info, .. } = r else {
            panic!("not a table report")
        };
        assert_eq!(info.oil_column_modes.len(), 2);
    }

    /// A file that cannot be read names itself and keeps the I/O error (its kind and
    /// message) as the source, for a chain of errors to print.
    #[test]
    fn an_unreadable_rig_file_keeps_its_io_error() {
        let dir = tempfile_dir();
        let e = RigModel::from_file(&dir).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("rig file '{}': cannot read it", dir.display())
        );
        let io = std::error::Error::source(&e)
            .and_then(|s| s.downcast_ref::<std::io::Error>())
            .expect("the I/O error is the source");
        assert_eq!(io.kind(), std::io::ErrorKind::IsADirectory);
    }

    fn tempfile_dir() -> std::path::PathBuf {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let d = std::env::temp_dir().join(format!(
            "twr-rig-spec-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}
