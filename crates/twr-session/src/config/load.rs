//! Reading a configuration: TOML with every key defaulted and unknown keys refused,
//! the target it names, and everything a session needs from it (space, target in the
//! DOFs, engine).

use std::path::{Path, PathBuf};
use twr_core::{RigDescription, Signals};
use twr_engine::engine::{Engine, EngineConfig};
use twr_engine::strategy::{StrategyKind, StrategySpec};
use twr_engine::targets;

use crate::config::files::FilesConfig;
use crate::config::schema::RunConfig;
use crate::config::space::{target_in_space, ResolvedSpace};
use crate::error::{config, io_at, SessionError};

/// A configuration that does not fit its schema (unknown key, wrong type), named by
/// `source` (the file, and a section), with the closest known key for a mistyped one.
pub(crate) fn schema_error(source: &str, e: &impl std::fmt::Display) -> SessionError {
    config(
        "",
        format!("{source}: {}", twr_core::suggest::schema_message(e)),
    )
}

impl RunConfig {
    /// Parses a configuration; `source` names the file in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, SessionError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| config("", format!("{source}: {e}")))?;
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
                kind: StrategyKind::Staged(_),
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
    pub fn load(path: &Path) -> Result<Self, SessionError> {
        let text = std::fs::read_to_string(path).map_err(io_at(path))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The same configuration with its defaulted choices written out (the built-in road,
    /// the control space the rig described), so a session's `config.toml` says what ran
    /// and can be resumed without the rig's description.
    pub fn explicit(&self, rig: Option<&RigDescription>) -> Result<RunConfig, SessionError> {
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
    pub fn load_target(&self, base: &Path) -> Result<Signals, SessionError> {
        match self.target_file(base)? {
            Some(path) => Ok(twr_formats::read_signals(&path, None)?),
            None => self.builtin_target(),
        }
    }

    /// The target's sample rate, Hz, reading only a file's header: what the ranges of
    /// [`RunConfig::validate_ranges`] need, before the target is loaded.
    pub fn target_fs(&self, base: &Path) -> Result<f64, SessionError> {
        match self.target_file(base)? {
            Some(path) => Ok(twr_formats::sample_rate(&path, None)?),
            None => Ok(self.builtin_target()?.fs()),
        }
    }

    /// Which target: the file's path (relative to `base`, not checked), or `None` for a
    /// built-in one; both keys set is refused, naming the conflict.
    pub fn target_file(&self, base: &Path) -> Result<Option<PathBuf>, SessionError> {
        match (&self.target.builtin, &self.target.file) {
            (Some(_), Some(_)) => Err(config(
                "target",
                "target: give either `builtin` or `file`, not both",
            )),
            (None, Some(file)) => Ok(Some(base.join(file))),
            _ => Ok(None),
        }
    }

    /// The built-in target (`builtin`, the road when neither key is given).
    fn builtin_target(&self) -> Result<Signals, SessionError> {
        let name = self.target.builtin.as_deref().unwrap_or("road");
        Ok(targets::builtin(name, self.target.seed)?)
    }

    /// A target error with the target file named (a built-in target has no file).
    fn in_target_file(&self, e: SessionError) -> SessionError {
        match (e.as_config(), &self.target.file) {
            (Some(c), Some(f)) => config(
                c.key.clone(),
                format!("[target] file = \"{}\": {}", f.display(), c.message),
            ),
            _ => e,
        }
    }

    /// Everything a session needs from this configuration: the space, the target in its
    /// DOFs and the engine, for the raw target (as [`RunConfig::load_target`] gives it)
    /// on the rig `rig` describes (or on the space `[space]` names alone).
    pub fn prepare(
        &self,
        raw_target: &Signals,
        rig: Option<&RigDescription>,
    ) -> Result<Prepared, SessionError> {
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
    ) -> Result<Engine, SessionError> {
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
pub fn check_pairs(table: &toml::Table, source: &str) -> Result<(), SessionError> {
    let check = |key: String, v: &toml::Value| -> Result<(), SessionError> {
        match v.as_array() {
            Some(a) if a.len() == 2 => Ok(()),
            _ => Err(config(
                key.clone(),
                format!("{source}: {key} = {v}: must be exactly two numbers [low, high]"),
            )),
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

/// A configuration for offline sessions: a `twr run` configuration with an optional
/// `[files]` section.
pub fn load_config(path: &Path) -> Result<(RunConfig, FilesConfig), SessionError> {
    let text = std::fs::read_to_string(path).map_err(io_at(path))?;
    config_from_str(&text, &path.display().to_string())
}

/// Parses a configuration with an optional `[files]` section; `source` names it in errors.
pub fn config_from_str(text: &str, source: &str) -> Result<(RunConfig, FilesConfig), SessionError> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| config("", format!("{source}: {e}")))?;
    check_pairs(&table, source)?;
    let files = match table.remove("files") {
        Some(v) => v
            .try_into::<FilesConfig>()
            .map_err(|e| schema_error(&format!("{source}: [files]"), &e))?,
        None => FilesConfig::default(),
    };
    let cfg: RunConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e| schema_error(source, &e))?;
    Ok((cfg, files))
}
