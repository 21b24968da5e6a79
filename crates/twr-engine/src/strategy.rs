//! Strategies: which DOFs TWR drives and corrects, with which inverse and in which
//! order. The general forms (DESIGN.md) are `nonmodal` (the identity space of the drive
//! channels), `modal` (every DOF of a space), `modal-subset` (some DOFs; the others left
//! to the rig's own controller) and `staged` (DOF groups updated in turn, one group's
//! drive per loop, each group's update from its rows of the whole inverse or, as the
//! paper's decoupled loops, from its own diagonal block: [`StagedInverse`]). The
//! paper's four configurations for an actuator pair (section 4.1-4.2) are their pair
//! cases and keep their names: `modal-z` is the modal subset of the target's DOFs,
//! `two-stage` the staged strategy with the target's DOFs first and the zero-target DOFs
//! second, on diagonal blocks.

use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::str::FromStr;
use twr_core::Signals;

use crate::control::ControlSpace;
use crate::engine::{Engine, EngineConfig, IterConfig, Monitor};
use crate::error::{config, ConfigError, EngineError};
use crate::schedule::Schedule;

/// The paper's four configurations, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// Both actuators controlled, each gets the target; full 2x2 FRF (paper eq. 12).
    Nonmodal,
    /// Z and P controlled, P target zero, full 2x2 FRF (paper eq. 9).
    Modal,
    /// Only Z controlled (1x1 FRF, eq. 13); P left to the rig's PID.
    ModalZ,
    /// The paper's 1(+1)-DOF: decoupled 1x1 loops, Z first, then alternating, then P
    /// only (eq. 15-19).
    TwoStage,
}

impl Strategy {
    /// All four, in the paper's order.
    pub const ALL: [Strategy; 4] = [
        Strategy::Nonmodal,
        Strategy::Modal,
        Strategy::ModalZ,
        Strategy::TwoStage,
    ];

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Nonmodal => "nonmodal",
            Strategy::Modal => "modal",
            Strategy::ModalZ => "modal-z",
            Strategy::TwoStage => "two-stage",
        }
    }

    /// The general form of this configuration.
    pub fn spec(self) -> StrategySpec {
        match self {
            Strategy::Nonmodal => StrategySpec::Nonmodal,
            Strategy::Modal => StrategySpec::Modal,
            Strategy::ModalZ => StrategySpec::named("modal-z", StrategyKind::modal_subset()),
            Strategy::TwoStage => StrategySpec::named("two-stage", StrategyKind::staged()),
        }
    }

    /// An engine for the pair `drives` observed on `observed`, with the target
    /// `target_zp` (channels `Z`, `P`) and monitors in Z/P on each pair of `monitors`
    /// (`(name, [o1, o2])`).
    pub fn engine(
        self,
        cfg: EngineConfig,
        drives: [&str; 2],
        observed: [&str; 2],
        target_zp: &Signals,
        monitors: &[(&str, [&str; 2])],
    ) -> Result<Engine, EngineError> {
        let space = ControlSpace::pair(drives, observed, &["Z", "P"]);
        let target = target_zp.select(&["Z", "P"])?;
        let monitors: Vec<(String, Vec<String>)> = monitors
            .iter()
            .map(|(n, o)| (n.to_string(), o.iter().map(|s| s.to_string()).collect()))
            .collect();
        self.spec().engine(cfg, &space, &target, &monitors)
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = EngineError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                config(
                    "strategy",
                    format!(
                        "unknown strategy '{s}' (allowed: nonmodal, modal, modal-z, two-stage)"
                    ),
                )
            })
    }
}

/// The parameters of a general strategy.
#[derive(Debug, Clone, PartialEq)]
pub enum StrategyKind {
    /// A modal subset: `dofs` controlled (`None`: the DOFs with a non-zero target).
    ModalSubset {
        /// The DOFs TWR drives and corrects.
        dofs: Option<Vec<String>>,
    },
    /// DOF groups updated in turn, each with its own diagonal block of the inverse.
    Staged(StagedSpec),
}

/// The settings of a staged strategy (every one defaulted: the paper's two-stage).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StagedSpec {
    /// The two groups (`None`: the DOFs with a target, then the zero-target DOFs).
    pub groups: Option<Vec<Vec<String>>>,
    /// The first group's level that ends its first stage, as a fraction of its
    /// target rms (`None`: `iteration.two_stage.level`).
    pub level: Option<f64>,
    /// Most updates of the first stage (`None`: `iteration.two_stage.max_first`).
    pub max_first: Option<usize>,
    /// Total updates per group (`None`: `iteration.two_stage.z_updates` and
    /// `p_updates`).
    pub updates: Option<Vec<usize>>,
    /// Which inverse a group's update comes from (`None`: [`StagedInverse::Blocks`],
    /// the paper's decoupled loops).
    pub inverse: Option<StagedInverse>,
}

/// Where a staged strategy's group update comes from.
///
/// With `blocks` each group is inverted on its own (`delta_g = H_gg^-1 e_g`): the
/// paper's decoupled 1x1 loops (eq. 15-19), exact only when the groups do not couple.
/// With `whole` a group's update is its rows of the whole inverse (`delta_g = [H^-1]_g
/// e`): its share of the full correction `H^-1 e`. Only one group's drive still changes
/// per loop (the paper's alternation and level rule are kept), but what one group's
/// drive does to the other group's DOFs is accounted for: on a linear rig, updating
/// group 1 leaves exactly group 2's share of the correction to do, so two alternating
/// loops make one full update. On the 6-DOF table the tall payload and the X pair acting
/// below the top plate couple X with pitch and Y with roll, which the blocks leave
/// uncorrected (`twr study cube`). One group's `whole` update is half a correction:
/// it can raise the combined error until the other group's share is played, so it is
/// refused together with `robust.backoff`, which judges every update on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StagedInverse {
    /// Each group inverted on its own (block-diagonal inverse).
    Blocks,
    /// Each group's rows of the whole inverse.
    Whole,
}

impl StagedInverse {
    /// The name in files.
    pub fn name(self) -> &'static str {
        match self {
            StagedInverse::Blocks => "blocks",
            StagedInverse::Whole => "whole",
        }
    }
}

impl FromStr for StagedInverse {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, ConfigError> {
        match s {
            "blocks" => Ok(StagedInverse::Blocks),
            "whole" => Ok(StagedInverse::Whole),
            other => Err(ConfigError::new(
                "strategy.inverse",
                format!("strategy.inverse = \"{other}\": unknown (allowed: blocks, whole)"),
            )),
        }
    }
}

impl StrategyKind {
    fn modal_subset() -> Self {
        StrategyKind::ModalSubset { dofs: None }
    }

    fn staged() -> Self {
        StrategyKind::Staged(StagedSpec::default())
    }
}

/// A strategy as a configuration gives it: a name (`nonmodal`, `modal`, `modal-z`,
/// `two-stage`, `modal-subset`, `staged`, `translations`) or a table with `kind` and its
/// parameters:
///
/// ```toml
/// strategy = "two-stage"
/// # or
/// [strategy]
/// kind = "staged"
/// groups = [["X", "Y", "Z"], ["Roll", "Pitch", "Yaw"]]
/// updates = [8, 5]
/// inverse = "whole"     # or "blocks" (see StagedInverse)
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum StrategySpec {
    /// The identity space of the drive channels.
    Nonmodal,
    /// Every DOF of the space.
    Modal,
    /// A modal subset or a staged strategy, under the name it was given by (`None`:
    /// written as a table).
    General {
        /// The alias it was named by (`modal-z`, `two-stage`, ...), if any.
        alias: Option<String>,
        /// Its parameters.
        kind: StrategyKind,
    },
}

/// Names a strategy can be given by, with what they mean.
const NAMES: &str = "nonmodal, modal, modal-z, two-stage, modal-subset, staged, translations";

impl StrategySpec {
    fn named(alias: &str, kind: StrategyKind) -> Self {
        StrategySpec::General {
            alias: Some(alias.into()),
            kind,
        }
    }

    /// The strategy a name stands for.
    pub fn from_name(name: &str) -> Result<Self, EngineError> {
        Ok(match name {
            "nonmodal" => StrategySpec::Nonmodal,
            "modal" => StrategySpec::Modal,
            "modal-z" | "modal-subset" | "translations" => {
                StrategySpec::named(name, StrategyKind::modal_subset())
            }
            "two-stage" | "staged" => StrategySpec::named(name, StrategyKind::staged()),
            other => {
                return Err(config(
                    "strategy",
                    format!(
                        "strategy = '{other}': unknown (allowed: {NAMES}, or a table with `kind`)"
                    ),
                ))
            }
        })
    }

    /// The name shown in reports: the alias, or the kind.
    pub fn name(&self) -> String {
        match self {
            StrategySpec::Nonmodal => "nonmodal".into(),
            StrategySpec::Modal => "modal".into(),
            StrategySpec::General { alias: Some(a), .. } => a.clone(),
            StrategySpec::General {
                kind: StrategyKind::ModalSubset { .. },
                ..
            } => "modal-subset".into(),
            StrategySpec::General {
                kind: StrategyKind::Staged(_),
                ..
            } => "staged".into(),
        }
    }

    /// The paper configuration this is, if it is one by name.
    pub fn paper(&self) -> Option<Strategy> {
        Strategy::from_str(&self.name()).ok()
    }

    /// The control space, target, schedule and inverse groups of this strategy on
    /// `space` (its controlled sets are set here) with `target` in its DOFs.
    pub fn plan(
        &self,
        space: &ControlSpace,
        target: &Signals,
        it: &IterConfig,
    ) -> Result<Plan, EngineError> {
        match self {
            StrategySpec::Nonmodal => {
                let (sp, t) = nonmodal_space(space, target)?;
                Ok(fixed_plan(sp, t, it))
            }
            StrategySpec::Modal => {
                let mut sp = space.clone();
                sp.controlled = sp.drive_dofs.clone();
                sp.outputs = sp.dofs.clone();
                Ok(fixed_plan(sp, target.clone(), it))
            }
            StrategySpec::General {
                kind: StrategyKind::ModalSubset { dofs },
                ..
            } => {
                let dofs = match dofs {
                    Some(d) => d.clone(),
                    None => with_target(target, &space.drive_dofs),
                };
                let sp = subset(space, &dofs, "strategy.dofs")?;
                Ok(fixed_plan(sp, target.clone(), it))
            }
            StrategySpec::General {
                kind: StrategyKind::Staged(staged),
                ..
            } => staged.plan(space, target, it),
        }
    }

    /// An engine on `space` (every DOF of it may be controlled) for `target` (in its
    /// DOFs), with monitors: the same space observed on other channels (`(name,
    /// observed)`), reporting the errors there.
    pub fn engine(
        &self,
        cfg: EngineConfig,
        space: &ControlSpace,
        target: &Signals,
        monitors: &[(String, Vec<String>)],
    ) -> Result<Engine, EngineError> {
        let plan = self.plan(space, target, &cfg.iteration)?;
        if plan.shares && cfg.robust.backoff.is_some() {
            return Err(config(
                "strategy.inverse",
                "strategy.inverse = \"whole\" with robust.backoff: a group's update is its \
                 share of the whole correction and may raise the combined error until the \
                 other group's share is played, which back-off would reject; give robust \
                 without backoff (e.g. robust = \"plain\" or \"si\") or strategy.inverse = \
                 \"blocks\"",
            ));
        }
        let mut e = Engine::new(cfg, plan.space, &plan.target, plan.schedule, plan.groups)?;
        for (name, obs) in monitors {
            if obs.len() != space.observed.len() {
                return Err(config(
                    "space.monitors",
                    format!(
                        "space.monitors.{name}: {} channels for a space that observes {}",
                        obs.len(),
                        space.observed.len()
                    ),
                ));
            }
            let mut ms = space.clone();
            ms.observed = obs.clone();
            e = e.with_monitor(Monitor {
                name: name.clone(),
                space: ms,
                target: target.clone(),
            });
        }
        Ok(e)
    }
}

/// The names among `names` whose target is not zero.
fn with_target(target: &Signals, names: &[String]) -> Vec<String> {
    names
        .iter()
        .filter(|d| {
            target
                .index_of(d)
                .is_some_and(|i| target.channel(i).iter().any(|v| *v != 0.0))
        })
        .cloned()
        .collect()
}

/// A single-stage plan: the configured schedule, or `iteration.updates` updates of
/// every controlled DOF, with the whole inverse.
fn fixed_plan(sp: ControlSpace, target: Signals, it: &IterConfig) -> Plan {
    let schedule = it
        .schedule
        .clone()
        .unwrap_or_else(|| Schedule::fixed(sp.controlled.clone(), it.updates));
    Plan {
        space: sp,
        target,
        schedule,
        groups: None,
        shares: false,
    }
}

impl StagedSpec {
    /// The two groups (default: the DOFs with a target, then the others), each
    /// updated with its own diagonal block (or a share of the whole correction), on the
    /// two-group schedule.
    fn plan(
        &self,
        space: &ControlSpace,
        target: &Signals,
        it: &IterConfig,
    ) -> Result<Plan, EngineError> {
        let groups = match &self.groups {
            Some(g) => g.clone(),
            None => {
                let first = with_target(target, &space.drive_dofs);
                let second: Vec<String> = space
                    .drive_dofs
                    .iter()
                    .filter(|d| !first.contains(d))
                    .cloned()
                    .collect();
                vec![first, second]
            }
        };
        if groups.len() != 2 || groups.iter().any(Vec::is_empty) {
            return Err(config(
                "strategy.groups",
                format!(
                    "strategy.groups: the staged strategy needs two non-empty DOF groups \
                 (the target's DOFs, then the DOFs to hold at zero), got [{}]; for \
                 another order give [iteration.schedule]",
                    groups
                        .iter()
                        .map(|g| format!("[{}]", g.join(", ")))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        let all: Vec<String> = groups.concat();
        let sp = subset(space, &all, "strategy.groups")?;
        let ts = &it.two_stage;
        let (n_first, n_second) = match self.updates.as_deref() {
            None => (ts.z_updates, ts.p_updates),
            Some(u) if u.len() == 2 => (u[0], u[1]),
            Some(u) => {
                return Err(config(
                    "strategy.updates",
                    format!("strategy.updates = {u:?}: give one count per group (2)"),
                ))
            }
        };
        let mut level_dofs = with_target(target, &groups[0]);
        if level_dofs.is_empty() {
            level_dofs = groups[0].clone();
        }
        let schedule = it.schedule.clone().unwrap_or_else(|| {
            Schedule::two_group(
                &groups[0],
                &level_dofs,
                &groups[1],
                self.level.unwrap_or(ts.level),
                self.max_first.unwrap_or(ts.max_first),
                n_first,
                n_second,
            )
        });
        let groups = match self.inverse.unwrap_or(StagedInverse::Blocks) {
            StagedInverse::Blocks => Some(groups),
            StagedInverse::Whole => None,
        };
        Ok(Plan {
            space: sp,
            target: target.clone(),
            schedule,
            shares: groups.is_none(),
            groups,
        })
    }
}

/// What a strategy makes of a space.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The space with its controlled and corrected DOFs set.
    pub space: ControlSpace,
    /// The target in that space's DOFs.
    pub target: Signals,
    /// The update schedule.
    pub schedule: Schedule,
    /// Inverse groups (`None`: the whole inverse).
    pub groups: Option<Vec<Vec<String>>>,
    /// Whether an update is one group's share of a whole correction (a staged strategy
    /// on the whole inverse), which may raise the combined error until the other
    /// groups' shares are played.
    pub shares: bool,
}

/// `space` with `dofs` controlled and corrected (a modal subset; `key` names the
/// configuration key in errors).
fn subset(space: &ControlSpace, dofs: &[String], key: &str) -> Result<ControlSpace, EngineError> {
    if dofs.is_empty() {
        return Err(config(
            key,
            format!("{key}: no DOF to control (the target is zero on every DOF)"),
        ));
    }
    // A name is a drive DOF (controlled), a response DOF (corrected) or, in a square
    // space, both; with M > N responses the two sides have their own names.
    for d in dofs {
        if !space.drive_dofs.contains(d) && !space.dofs.contains(d) {
            return Err(config(
                key,
                format!(
                    "{key}: '{d}' is not a DOF of the space (DOFs: {}; drive DOFs: {})",
                    space.dofs.join(", "),
                    space.drive_dofs.join(", ")
                ),
            ));
        }
    }
    for (side, names) in [("drive", &space.drive_dofs), ("response", &space.dofs)] {
        if !dofs.iter().any(|d| names.contains(d)) {
            return Err(config(
                key,
                format!(
                    "{key}: [{}] names no {side} DOF (they are: {})",
                    dofs.join(", "),
                    names.join(", ")
                ),
            ));
        }
    }
    let mut sp = space.clone();
    sp.controlled = sp
        .drive_dofs
        .iter()
        .filter(|d| dofs.contains(d))
        .cloned()
        .collect();
    sp.outputs = sp
        .dofs
        .iter()
        .filter(|d| dofs.contains(d))
        .cloned()
        .collect();
    Ok(sp)
}

/// The non-modal form of `space`: one DOF per drive channel (named like it), observed on
/// the space's observed channels, and the target mapped to them through the drive map
/// (each actuator gets the motion that makes the target, paper eq. 12). Needs a square
/// space whose drive map inverts `t`.
fn nonmodal_space(
    space: &ControlSpace,
    target: &Signals,
) -> Result<(ControlSpace, Signals), EngineError> {
    let (nd, no, ndr) = (space.n_dofs(), space.observed.len(), space.drives.len());
    if space.drive_dofs == space.drives && space.dofs == space.observed {
        // Already the identity space (e.g. N drives, M >= N responses): control it all.
        let mut sp = space.clone();
        sp.controlled = sp.drive_dofs.clone();
        sp.outputs = sp.dofs.clone();
        return Ok((sp, target.clone()));
    }
    let square =
        nd == no && no == ndr && space.n_drive_dofs() == nd && space.drive_dofs == space.dofs;
    let inverse = square && {
        let p = space.t_matrix() * space.drive_map_matrix();
        (p - nalgebra::DMatrix::identity(nd, nd)).norm() < 1e-9
    };
    if !inverse {
        return Err(config(
            "strategy",
            "strategy = \"nonmodal\" needs a square space whose drive map inverts t \
             (or space.kind = \"identity\")",
        ));
    }
    let drives: Vec<&str> = space.drives.iter().map(String::as_str).collect();
    let observed: Vec<&str> = space.observed.iter().map(String::as_str).collect();
    let mut sp = ControlSpace::identity(&drives, &observed, "m");
    sp.units = space.drive_units.clone();
    sp.drive_units = space.drive_units.clone();
    let act = space.to_drive(target.fs(), target.data())?;
    let t = Signals::new(
        target.fs(),
        sp.dofs.clone(),
        sp.units.clone(),
        act.into_data(),
    )?;
    Ok((sp, t))
}

impl Serialize for StrategySpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        match self {
            StrategySpec::Nonmodal | StrategySpec::Modal => s.serialize_str(&self.name()),
            StrategySpec::General {
                alias: Some(a),
                kind: StrategyKind::ModalSubset { dofs: None },
            } => s.serialize_str(a),
            StrategySpec::General {
                alias: Some(a),
                kind: StrategyKind::Staged(st),
            } if *st == StagedSpec::default() => s.serialize_str(a),
            StrategySpec::General { kind, .. } => {
                let mut m = s.serialize_map(None)?;
                match kind {
                    StrategyKind::ModalSubset { dofs } => {
                        m.serialize_entry("kind", "modal-subset")?;
                        if let Some(d) = dofs {
                            m.serialize_entry("dofs", d)?;
                        }
                    }
                    StrategyKind::Staged(st) => {
                        m.serialize_entry("kind", "staged")?;
                        if let Some(i) = st.inverse {
                            m.serialize_entry("inverse", i.name())?;
                        }
                        if let Some(g) = &st.groups {
                            m.serialize_entry("groups", g)?;
                        }
                        if let Some(l) = st.level {
                            m.serialize_entry("level", &l)?;
                        }
                        if let Some(x) = st.max_first {
                            m.serialize_entry("max_first", &x)?;
                        }
                        if let Some(u) = &st.updates {
                            m.serialize_entry("updates", u)?;
                        }
                    }
                }
                m.end()
            }
        }
    }
}

/// The table form of a strategy.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StrategyTable {
    kind: String,
    dofs: Option<Vec<String>>,
    groups: Option<Vec<Vec<String>>>,
    level: Option<f64>,
    max_first: Option<usize>,
    updates: Option<Vec<usize>>,
    inverse: Option<String>,
}

impl StrategyTable {
    fn into_spec(self) -> Result<StrategySpec, ConfigError> {
        let only = |allowed: &[&str]| -> Result<(), ConfigError> {
            let given = [
                ("dofs", self.dofs.is_some()),
                ("groups", self.groups.is_some()),
                ("level", self.level.is_some()),
                ("max_first", self.max_first.is_some()),
                ("updates", self.updates.is_some()),
                ("inverse", self.inverse.is_some()),
            ];
            match given.iter().find(|(k, g)| *g && !allowed.contains(k)) {
                Some((k, _)) => Err(ConfigError::new(
                    format!("strategy.{k}"),
                    format!(
                        "strategy.{k} does not apply to kind = \"{}\" (it takes: {})",
                        self.kind,
                        if allowed.is_empty() {
                            "nothing".to_string()
                        } else {
                            allowed.join(", ")
                        }
                    ),
                )),
                None => Ok(()),
            }
        };
        if let Some(l) = self.level {
            if !(l > 0.0 && l <= 1.5) {
                return Err(ConfigError::new(
                    "strategy.level",
                    format!("strategy.level = {l}: a fraction of the target rms in (0, 1.5]"),
                ));
            }
        }
        match self.kind.as_str() {
            "nonmodal" => only(&[]).map(|_| StrategySpec::Nonmodal),
            "modal" => only(&[]).map(|_| StrategySpec::Modal),
            "modal-subset" => only(&["dofs"]).map(|_| StrategySpec::General {
                alias: None,
                kind: StrategyKind::ModalSubset { dofs: self.dofs },
            }),
            "staged" => {
                only(&["groups", "level", "max_first", "updates", "inverse"])?;
                let inverse = self
                    .inverse
                    .as_deref()
                    .map(StagedInverse::from_str)
                    .transpose()?;
                Ok(StrategySpec::General {
                    alias: None,
                    kind: StrategyKind::Staged(StagedSpec {
                        groups: self.groups,
                        level: self.level,
                        max_first: self.max_first,
                        updates: self.updates,
                        inverse,
                    }),
                })
            }
            other => Err(ConfigError::new(
                "strategy.kind",
                format!(
                    "strategy.kind = \"{other}\": unknown (allowed: nonmodal, modal, modal-subset, staged)"
                ),
            )),
        }
    }
}

impl<'de> Deserialize<'de> for StrategySpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = StrategySpec;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "a strategy name ({NAMES}) or a table with `kind`")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<StrategySpec, E> {
                StrategySpec::from_name(v).map_err(|e| E::custom(e.to_string()))
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> Result<StrategySpec, A::Error> {
                let t = StrategyTable::deserialize(de::value::MapAccessDeserializer::new(m))?;
                t.into_spec().map_err(|e| de::Error::custom(e.message))
            }
        }
        d.deserialize_any(V)
    }
}

impl Default for StrategySpec {
    /// The paper's 2-stage algorithm.
    fn default() -> Self {
        Strategy::TwoStage.spec()
    }
}

impl fmt::Display for StrategySpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Serialize)]
    struct C {
        strategy: StrategySpec,
    }

    fn parse(text: &str) -> Result<StrategySpec, String> {
        toml::from_str::<C>(text)
            .map(|c| c.strategy)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn names_and_tables_parse_and_round_trip() {
        for name in [
            "nonmodal",
            "modal",
            "modal-z",
            "two-stage",
            "staged",
            "translations",
        ] {
            let s = parse(&format!("strategy = \"{name}\"")).unwrap();
            assert_eq!(s.name(), name);
            let text = toml::to_string(&C {
                strategy: s.clone(),
            })
            .unwrap();
            assert_eq!(parse(&text).unwrap(), s, "{text}");
        }
        let s = parse(
            "[strategy]\nkind = \"staged\"\ngroups = [[\"X\", \"Y\", \"Z\"], [\"Roll\", \"Pitch\", \"Yaw\"]]\nupdates = [8, 5]\n",
        )
        .unwrap();
        let text = toml::to_string(&C {
            strategy: s.clone(),
        })
        .unwrap();
        assert_eq!(parse(&text).unwrap(), s, "{text}");
        assert_eq!(s.name(), "staged");
    }

    #[test]
    fn bad_strategies_are_refused_with_the_key() {
        let e = parse("strategy = \"twostage\"").unwrap_err();
        assert!(e.contains("'twostage'") && e.contains("two-stage"), "{e}");
        let e = parse("[strategy]\nkind = \"modal\"\ndofs = [\"Z\"]\n").unwrap_err();
        assert!(e.contains("strategy.dofs does not apply"), "{e}");
        let e = parse("[strategy]\nkind = \"staged\"\nlevel = 7.0\n").unwrap_err();
        assert!(e.contains("strategy.level = 7"), "{e}");
        let e = parse("[strategy]\nkind = \"staged\"\ngroup = []\n").unwrap_err();
        assert!(e.contains("group"), "{e}");
    }

    #[test]
    fn staged_on_the_whole_inverse_parses_plans_and_refuses_backoff() {
        let s = parse("[strategy]\nkind = \"staged\"\ninverse = \"whole\"\n").unwrap();
        let text = toml::to_string(&C {
            strategy: s.clone(),
        })
        .unwrap();
        assert!(text.contains("inverse = \"whole\""), "{text}");
        assert_eq!(parse(&text).unwrap(), s);
        let e = parse("[strategy]\nkind = \"staged\"\ninverse = \"all\"\n").unwrap_err();
        assert!(e.contains("strategy.inverse = \"all\""), "{e}");
        let e = parse("[strategy]\nkind = \"modal\"\ninverse = \"whole\"\n").unwrap_err();
        assert!(e.contains("strategy.inverse does not apply"), "{e}");
        let space = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        let target = crate::targets::sine(1024.0, 2.0);
        let it = IterConfig::default();
        let p = s.plan(&space, &target, &it).unwrap();
        // The same schedule as the paper's, the whole inverse.
        assert!(p.groups.is_none() && p.shares);
        assert_eq!(
            p.schedule,
            Schedule::paper_two_stage("Z", "P", 0.8, 4, 8, 5)
        );
        let p = Strategy::TwoStage
            .spec()
            .plan(&space, &target, &it)
            .unwrap();
        assert!(p.groups.is_some() && !p.shares);
        let cfg = EngineConfig {
            robust: crate::robust::RobustConfig::robust(),
            ..EngineConfig::default()
        };
        let e = s
            .engine(cfg.clone(), &space, &target, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("robust.backoff"), "{e}");
        // Without back-off it builds.
        let plain = EngineConfig {
            robust: crate::robust::RobustConfig::plain(),
            ..cfg
        };
        assert!(s.engine(plain, &space, &target, &[]).is_ok());
    }

    #[test]
    fn subsets_name_drive_and_response_dofs_of_an_m_by_n_space() {
        // 2 drives, 3 responses: the drive DOFs and the response DOFs have their names.
        let space = ControlSpace::identity_mn(
            &["d1", "d2"],
            &["m", "m"],
            &["y1", "y2", "y3"],
            &["m", "m", "m"],
        );
        let target = Signals::from_channels(
            1024.0,
            &["y1", "y2", "y3"],
            vec![vec![1.0; 8], vec![0.5; 8], vec![0.0; 8]],
        )
        .unwrap();
        let it = IterConfig::default();
        let spec = StrategySpec::General {
            alias: None,
            kind: StrategyKind::ModalSubset {
                dofs: Some(vec!["d1".into(), "y1".into(), "y2".into()]),
            },
        };
        let p = spec.plan(&space, &target, &it).unwrap();
        assert_eq!(p.space.controlled, ["d1"]);
        assert_eq!(p.space.outputs, ["y1", "y2"]);
        let only_responses = StrategySpec::General {
            alias: None,
            kind: StrategyKind::ModalSubset {
                dofs: Some(vec!["y1".into()]),
            },
        };
        let e = only_responses
            .plan(&space, &target, &it)
            .unwrap_err()
            .to_string();
        assert!(e.contains("names no drive DOF"), "{e}");
        let unknown = StrategySpec::General {
            alias: None,
            kind: StrategyKind::ModalSubset {
                dofs: Some(vec!["d1".into(), "q".into()]),
            },
        };
        let e = unknown.plan(&space, &target, &it).unwrap_err().to_string();
        assert!(e.contains("'q' is not a DOF"), "{e}");
    }

    #[test]
    fn paper_aliases_plan_the_papers_configurations() {
        let space = ControlSpace::pair(["a1", "a2"], ["a1", "a2"], &["Z", "P"]);
        let target = crate::targets::sine(1024.0, 2.0);
        let it = IterConfig::default();
        let p = Strategy::ModalZ.spec().plan(&space, &target, &it).unwrap();
        assert_eq!(p.space.controlled, ["Z"]);
        assert!(p.groups.is_none());
        let p = Strategy::TwoStage
            .spec()
            .plan(&space, &target, &it)
            .unwrap();
        assert_eq!(p.space.controlled, ["Z", "P"]);
        assert_eq!(
            p.groups,
            Some(vec![vec!["Z".to_string()], vec!["P".to_string()]])
        );
        assert_eq!(
            p.schedule,
            Schedule::paper_two_stage("Z", "P", 0.8, 4, 8, 5)
        );
        let p = Strategy::Nonmodal
            .spec()
            .plan(&space, &target, &it)
            .unwrap();
        assert_eq!(p.space.dofs, ["a1", "a2"]);
        // Each actuator gets the motion that makes the target: a1 = Z + P, a2 = Z - P.
        assert_eq!(p.target.channel(0), target.channel(0));
        assert_eq!(p.target.channel(1), target.channel(0));
    }
}
