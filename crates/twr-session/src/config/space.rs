//! Resolving a configuration's control space: `[space]`, and for what it leaves out the
//! rig's description; and mapping a target onto the space's DOFs.

use std::collections::BTreeMap;
use twr_core::kinematics::CubeGeometry;
use twr_core::{Kinematics, RigDescription, Signals};
use twr_engine::ControlSpace;

use crate::config::schema::{RunConfig, SpaceKind, SpaceSpec};
use crate::error::{config, SessionError};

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

impl RunConfig {
    /// The control space and monitors, from `[space]` and, for what it leaves out, the
    /// rig's description.
    pub fn resolve_space(
        &self,
        rig: Option<&RigDescription>,
    ) -> Result<ResolvedSpace, SessionError> {
        let kind = space_kind(self.space.as_ref(), rig)?;
        let mut spec = self.space.clone().unwrap_or_else(|| SpaceSpec::of(kind));
        let views = rig_views(rig, kind);
        let view = self.view(&spec, &views)?;
        let ch = Channels::resolve(&spec, kind, view.as_ref(), rig)?;
        let mut space = built_space(&mut spec, kind, &ch, rig)?;
        if kind != SpaceKind::Identity && kind != SpaceKind::Matrix {
            space.drive_units = ch.drive_units.clone();
            if let Some(u) = &spec.units {
                space.units = u.clone();
            }
        }
        space.weights = spec.weights.clone();
        space.bands = spec.bands.clone();
        space.normalise = spec.normalise.clone();
        space.validate()?;
        check_normalise(&space)?;
        let monitors: Vec<(String, Vec<String>)> = match &spec.monitors {
            Some(m) => m.iter().map(|(k, v)| (k.clone(), v.clone())).collect(),
            None => views,
        };
        check_monitors(&space, &monitors)?;
        spec.write_out(ch, &monitors);
        Ok(ResolvedSpace {
            space,
            monitors,
            spec,
        })
    }

    /// The rig's view TWR observes: `observe`'s, or the rig's first (none when the rig
    /// describes none); `observe` and `space.responses` both given is refused.
    fn view(
        &self,
        spec: &SpaceSpec,
        views: &[(String, Vec<String>)],
    ) -> Result<Option<(String, Vec<String>)>, SessionError> {
        if let (Some(o), Some(_)) = (&self.observe, &spec.responses) {
            return Err(config(
                "observe",
                format!(
                    "observe = \"{o}\" and space.responses both name what TWR observes: give one"
                ),
            ));
        }
        let Some(name) = &self.observe else {
            return Ok(views.first().cloned());
        };
        match views.iter().find(|(n, _)| n == name) {
            Some(v) => Ok(Some(v.clone())),
            None => Err(config(
                "observe",
                format!(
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
                ),
            )),
        }
    }
}

/// The kind of space: `[space] kind`, or the one the rig's kinematics describe.
fn space_kind(
    given: Option<&SpaceSpec>,
    rig: Option<&RigDescription>,
) -> Result<SpaceKind, SessionError> {
    match (given, rig.map(|r| &r.kinematics)) {
        (Some(s), _) => Ok(s.kind),
        (None, Some(Kinematics::Pair { .. })) => Ok(SpaceKind::Pair),
        (None, Some(Kinematics::Cube6 { .. })) => Ok(SpaceKind::Cube6),
        (None, Some(Kinematics::None)) => Ok(SpaceKind::Identity),
        (None, None) => Err(config(
            "space",
            "[space]: give the control space (kind, drives, responses): the rig does not describe itself",
        )),
    }
}

impl SpaceSpec {
    /// A `[space]` of `kind` with nothing else given.
    fn of(kind: SpaceKind) -> Self {
        SpaceSpec {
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
        }
    }

    /// The section with the channels and monitors it resolved to written out, as a
    /// session's `config.toml` states it (drive units only where not all metres).
    fn write_out(&mut self, ch: Channels, monitors: &[(String, Vec<String>)]) {
        self.drives = Some(ch.drives);
        self.responses = Some(ch.responses);
        if self.drive_units.is_none() && ch.drive_units.iter().any(|u| u != "m") {
            self.drive_units = Some(ch.drive_units);
        }
        self.monitors = Some(monitors.iter().cloned().collect());
    }
}

/// The channels of a space: drives and responses with their units.
struct Channels {
    drives: Vec<String>,
    responses: Vec<String>,
    drive_units: Vec<String>,
    obs_units: Vec<String>,
}

impl Channels {
    /// From `[space]`, then the observed view, then the rig's description; each
    /// checked against the rig's channels.
    fn resolve(
        spec: &SpaceSpec,
        kind: SpaceKind,
        view: Option<&(String, Vec<String>)>,
        rig: Option<&RigDescription>,
    ) -> Result<Self, SessionError> {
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
            (None, None) => {
                return Err(config(
                    "space.drives",
                    "space.drives: give the rig's drive channels",
                ))
            }
        };
        let responses = match (&spec.responses, view, rig) {
            (Some(r), _, _) => r.clone(),
            (None, Some((_, ch)), _) => ch.clone(),
            (None, None, Some(r)) => r.observed.iter().map(|c| c.name.clone()).collect(),
            (None, None, None) => {
                return Err(config(
                    "space.responses",
                    "space.responses: give the response channels",
                ))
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
        let ch = Self {
            drives,
            responses,
            drive_units,
            obs_units,
        };
        if let Some(r) = rig {
            ch.check_against(r)?;
        }
        Ok(ch)
    }

    /// Every drive and response a channel of the rig.
    fn check_against(&self, r: &RigDescription) -> Result<(), SessionError> {
        if let Some(d) = self.drives.iter().find(|d| r.drive_unit(d).is_none()) {
            return Err(config(
                "space.drives",
                format!(
                    "space.drives: '{d}' is not a drive channel of the rig ({})",
                    r.drives
                        .iter()
                        .map(|c| c.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        if let Some(o) = self.responses.iter().find(|o| r.observed_unit(o).is_none()) {
            return Err(config(
                "space.responses",
                format!("space.responses: '{o}' is not a response channel of the rig"),
            ));
        }
        Ok(())
    }

    /// Refuses other than `n` channels of `what` for a space of `kind`.
    fn need(kind: SpaceKind, what: &str, v: &[String], n: usize) -> Result<(), SessionError> {
        if v.len() != n {
            return Err(config(
                format!("space.{what}"),
                format!(
                    "space.{what}: kind = \"{}\" needs {n} channels, got {} ({})",
                    kind.name(),
                    v.len(),
                    v.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

fn refs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// The space of `kind` on the channels `ch` (cube6: its geometry written into `spec`).
fn built_space(
    spec: &mut SpaceSpec,
    kind: SpaceKind,
    ch: &Channels,
    rig: Option<&RigDescription>,
) -> Result<ControlSpace, SessionError> {
    let (drives, responses) = (&ch.drives, &ch.responses);
    Ok(match kind {
        SpaceKind::Identity => {
            let units = spec.units.clone().unwrap_or(ch.obs_units.clone());
            ControlSpace::identity_mn(
                &refs(drives),
                &refs(&ch.drive_units),
                &refs(responses),
                &refs(&units),
            )
        }
        SpaceKind::Pair => {
            Channels::need(kind, "drives", drives, 2)?;
            Channels::need(kind, "responses", responses, 2)?;
            ControlSpace::pair(
                [&drives[0], &drives[1]],
                [&responses[0], &responses[1]],
                &twr_engine::control::PAIR_DOFS,
            )
        }
        SpaceKind::Cube6 => {
            Channels::need(kind, "drives", drives, 6)?;
            Channels::need(kind, "responses", responses, 6)?;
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
            Channels::need(kind, "drives", drives, 4)?;
            Channels::need(kind, "responses", responses, 4)?;
            let a: [&str; 4] = std::array::from_fn(|i| drives[i].as_str());
            let o: [&str; 4] = std::array::from_fn(|i| responses[i].as_str());
            ControlSpace::four_poster(a, o, &twr_core::kinematics::FOUR_POSTER_DOFS)
        }
        SpaceKind::Matrix => matrix_space(spec, drives, &ch.drive_units, responses, &ch.obs_units)?,
    })
}

/// Each `space.normalise` entry between two DOFs of the space.
fn check_normalise(space: &ControlSpace) -> Result<(), SessionError> {
    for (d, by) in &space.normalise {
        if !space.dofs.contains(d) || !space.dofs.contains(by) {
            return Err(config(
                "space.normalise",
                format!(
                    "space.normalise.{d} = \"{by}\": both must be DOFs of the space ({})",
                    space.dofs.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// Each monitor observing as many channels as the space.
fn check_monitors(
    space: &ControlSpace,
    monitors: &[(String, Vec<String>)],
) -> Result<(), SessionError> {
    for (name, ch) in monitors {
        if ch.len() != space.observed.len() {
            return Err(config(
                "space.monitors",
                format!(
                    "space.monitors.{name}: {} channels, the space observes {}",
                    ch.len(),
                    space.observed.len()
                ),
            ));
        }
    }
    Ok(())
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
) -> Result<ControlSpace, SessionError> {
    let dofs = spec.dofs.clone().ok_or_else(|| {
        config(
            "space.dofs",
            "space.dofs: kind = \"matrix\" needs the names of its DOFs",
        )
    })?;
    let t = spec.t.clone().ok_or_else(|| {
        config(
            "space.t",
            "space.t: kind = \"matrix\" needs t (dofs x responses)",
        )
    })?;
    let drive_map = spec.drive_map.clone().ok_or_else(|| {
        config(
            "space.drive_map",
            "space.drive_map: kind = \"matrix\" needs drive_map (drives x drive_dofs)",
        )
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
                        return Err(config("space.units", format!(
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
) -> Result<Signals, SessionError> {
    let mut names: Vec<String> = raw.names().to_vec();
    for (dof, column) in channels {
        if !space.dofs.contains(dof) && !space.observed.contains(dof) {
            return Err(config("target.channels", format!(
                "target.channels.{dof}: '{dof}' is neither a DOF ({}) nor a response channel ({}) of the space",
                space.dofs.join(", "),
                space.observed.join(", ")
            )));
        }
        let Some(i) = raw.index_of(column) else {
            return Err(config("target.channels", format!(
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
            return Err(config("target.channels", format!(
                "target channel '{c}' is not a DOF of the space ({}) nor one of its response channels ({}); map it with [target] channels",
                space.dofs.join(", "),
                space.observed.join(", ")
            )));
        }
    }
    if matched == 0 {
        return Err(config(
            "target.channels",
            format!(
                "target channels [{}] are neither the DOFs [{}] nor the response channels [{}]",
                raw.names().join(", "),
                space.dofs.join(", "),
                space.observed.join(", ")
            ),
        ));
    }
    let (dofs, units) = (space.dofs.clone(), space.units.clone());
    Ok(Signals::new(renamed.fs(), dofs, units, data)?)
}

/// A target channel's unit against its DOF's: equal, or none given.
fn check_unit(channel: &str, unit: &str, want: &str) -> Result<(), SessionError> {
    if unit.is_empty() || unit == want {
        Ok(())
    } else {
        Err(config(
            "target.channels",
            format!("target channel '{channel}' is in '{unit}', its DOF is in '{want}'"),
        ))
    }
}
