//! The paper's four control configurations for an actuator pair (section 4.1-4.2),
//! named as DESIGN.md.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use twr_core::Signals;

use crate::control::ControlSpace;
use crate::engine::{Engine, EngineConfig, Monitor};
use crate::schedule::Schedule;
use crate::IterError;

/// A TWR configuration for a pair with a translation target and a zero rotation target.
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

    /// The control space on drive channels `drives` observed on `observed`.
    pub fn space(self, drives: [&str; 2], observed: [&str; 2]) -> ControlSpace {
        match self {
            Strategy::Nonmodal => ControlSpace::identity(&drives, &observed, "m"),
            Strategy::Modal | Strategy::TwoStage => {
                ControlSpace::pair(drives, observed, &["Z", "P"])
            }
            Strategy::ModalZ => ControlSpace::pair(drives, observed, &["Z"]),
        }
    }

    /// The default schedule for the configured counts.
    pub fn schedule(self, cfg: &EngineConfig, space: &ControlSpace) -> Schedule {
        let it = &cfg.iteration;
        if let Some(s) = &it.schedule {
            return s.clone();
        }
        match self {
            Strategy::TwoStage => {
                let t = &it.two_stage;
                Schedule::paper_two_stage("Z", "P", t.level, t.max_first, t.z_updates, t.p_updates)
            }
            _ => Schedule::fixed(space.controlled.clone(), it.updates),
        }
    }

    /// Inverse groups: block-diagonal (one group per DOF) for `two-stage`, whole otherwise.
    pub fn groups(self, space: &ControlSpace) -> Option<Vec<Vec<String>>> {
        match self {
            Strategy::TwoStage => Some(space.controlled.iter().map(|d| vec![d.clone()]).collect()),
            _ => None,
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
    ) -> Result<Engine, IterError> {
        let space = self.space(drives, observed);
        let zp = target_zp.select(&["Z", "P"])?;
        let target = if self == Strategy::Nonmodal {
            let (z, p) = (zp.channel(0), zp.channel(1));
            Signals::new(
                zp.fs(),
                space.dofs.clone(),
                space.units.clone(),
                vec![
                    z.iter().zip(p).map(|(a, b)| a + b).collect(),
                    z.iter().zip(p).map(|(a, b)| a - b).collect(),
                ],
            )?
        } else {
            zp.clone()
        };
        let schedule = self.schedule(&cfg, &space);
        let groups = self.groups(&space);
        let mut e = Engine::new(cfg, space, &target, schedule, groups)?;
        for (name, obs) in monitors {
            e = e.with_monitor(Monitor {
                name: name.to_string(),
                space: ControlSpace::pair(drives, *obs, &["Z", "P"]),
                target: zp.clone(),
            });
        }
        Ok(e)
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = IterError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                IterError::Config(format!(
                    "unknown strategy '{s}' (allowed: nonmodal, modal, modal-z, two-stage)"
                ))
            })
    }
}
