//! The paper's simulation study (section 5): shaker conditions x strategies x targets
//! on the virtual table, with the paper's iteration counts. Case ids are
//! `TARGET/CONDITION/STRATEGY` (e.g. `road/F/two-stage`), in the order targets,
//! conditions, strategies of the settings.

use serde::{Deserialize, Serialize};
use twr_engine::Strategy;
use twr_rig::Physics;

use crate::error::StudyError;
use crate::framework::{CaseId, Study};
use crate::twr::{self, Grid, TableCase, TwrResult, TwrSettings, SINE, TARGETS};

/// The paper's shaker conditions, in its order: the virtual rig's presets.
pub const CONDITIONS: [&str; 6] = twr_rig::PRESETS;

/// Settings of the paper study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperSettings {
    /// TWR settings (seeds, target durations, update count).
    pub twr: TwrSettings,
    /// The rig's physics bundle (`linear`: the paper's table; `lab`: orifice flow,
    /// rated-flow saturation, noise and a 450 kg payload, MODEL.md).
    pub physics: Physics,
    /// The rig's sensor and hydraulic noise on (the presets have it off; `lab` physics
    /// has it on either way), seeded by `twr.seed`.
    pub noise: bool,
    /// Targets, in study order (`sine`, `road`).
    pub targets: Vec<String>,
    /// Shaker conditions (virtual-rig presets), in study order.
    pub conditions: Vec<String>,
    /// Strategies, in study order.
    pub strategies: Vec<Strategy>,
}

impl Default for PaperSettings {
    fn default() -> Self {
        Self {
            twr: TwrSettings::default(),
            physics: Physics::Linear,
            noise: false,
            targets: TARGETS.map(String::from).to_vec(),
            conditions: CONDITIONS.map(String::from).to_vec(),
            strategies: Strategy::ALL.to_vec(),
        }
    }
}

/// The study's fields of the study file: one case per target, condition and strategy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperOutput {
    /// One per case, in case-id order.
    pub cases: Vec<TwrResult>,
}

impl PaperOutput {
    /// The case of `target`, `condition`, `strategy`.
    pub fn get(&self, target: &str, condition: &str, strategy: Strategy) -> Option<&TwrResult> {
        self.cases.iter().find(|c| {
            c.target == target && c.condition == condition && c.strategy == strategy.name()
        })
    }
}

/// The paper study.
#[derive(Debug, Clone)]
pub struct PaperStudy {
    settings: PaperSettings,
}

impl PaperStudy {
    /// The grid of the settings' targets, conditions and strategies.
    fn grid(&self) -> Grid<'_> {
        let s = &self.settings;
        Grid::new(&s.targets, &s.conditions, &s.strategies)
    }
}

impl Study for PaperStudy {
    const NAME: &'static str = "paper";
    type Settings = PaperSettings;
    type Case = TwrResult;
    type Output = PaperOutput;

    fn new(settings: PaperSettings) -> Result<Self, StudyError> {
        let study = Self { settings };
        study.grid().validate(&study.settings.twr)?;
        Ok(study)
    }

    fn settings(&self) -> &PaperSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        self.grid()
            .cases()
            .map(|parts| CaseId::from_parts(&parts).expect("validated names"))
            .collect()
    }

    fn run_case(&self, id: &CaseId) -> Result<TwrResult, StudyError> {
        let p = Grid::parts(&id.parts(), "TARGET/CONDITION/STRATEGY")
            .map_err(|e| StudyError::case(id, e))?;
        let s = &self.settings;
        let mut table = TableCase::new(id, &p, &s.twr, s.physics, s.noise)?;
        // The paper's figure 13: the pitch of the sine on the offset table.
        let (case, player) = table.case(&p, p.target == SINE && p.condition == "F");
        let mut r = twr::run_twr(&case, &s.twr, player).map_err(|e| StudyError::case(id, e))?;
        r.physics = Some(s.physics.to_string());
        Ok(r)
    }

    fn assemble(&self, cases: Vec<TwrResult>) -> Result<PaperOutput, StudyError> {
        Ok(PaperOutput { cases })
    }
}
