//! The paper's simulation study (section 5): shaker conditions x strategies x targets
//! on the virtual table, with the paper's iteration counts. Case ids are
//! `TARGET/CONDITION/STRATEGY` (e.g. `road/F/two-stage`), in the order targets,
//! conditions, strategies of the settings.

use serde::{Deserialize, Serialize};
use twr_engine::Strategy;
use twr_rig::Physics;

use crate::framework::{CaseId, Study};
use crate::twr::{self, TwrCase, TwrResult, TwrSettings, TARGETS};
use crate::StudyError;

/// The paper's shaker conditions, in its order.
pub const CONDITIONS: [&str; 6] = ["B", "C", "D", "E", "E-prime", "F"];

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

/// The parts of a case id.
struct Parts<'a> {
    target: &'a str,
    condition: &'a str,
    strategy: Strategy,
}

impl PaperStudy {
    fn parts<'a>(&self, id: &'a CaseId) -> Result<Parts<'a>, StudyError> {
        let p = id.parts();
        let [target, condition, strategy] = p.as_slice() else {
            return Err(StudyError::case(id, "not TARGET/CONDITION/STRATEGY"));
        };
        Ok(Parts {
            target,
            condition,
            strategy: strategy.parse().map_err(|e| StudyError::case(id, e))?,
        })
    }
}

impl Study for PaperStudy {
    const NAME: &'static str = "paper";
    type Settings = PaperSettings;
    type Case = TwrResult;
    type Output = PaperOutput;

    fn new(settings: PaperSettings) -> Result<Self, StudyError> {
        settings.twr.validate()?;
        twr::check_list("targets", &settings.targets, twr::check_target)?;
        twr::check_list("conditions", &settings.conditions, twr::check_condition)?;
        twr::check_list("strategies", &settings.strategies, |_| Ok(()))?;
        Ok(Self { settings })
    }

    fn settings(&self) -> &PaperSettings {
        &self.settings
    }

    fn case_ids(&self) -> Vec<CaseId> {
        let s = &self.settings;
        let mut out = Vec::new();
        for t in &s.targets {
            for c in &s.conditions {
                for k in &s.strategies {
                    out.push(CaseId::from_parts(&[t, c, k.name()]).expect("validated names"));
                }
            }
        }
        out
    }

    fn run_case(&self, id: &CaseId) -> Result<TwrResult, StudyError> {
        let p = self.parts(id)?;
        let s = &self.settings;
        let target = s.twr.target(p.target)?;
        let params = twr::condition_params(p.condition, s.physics, s.noise)
            .map_err(|e| StudyError::case(id, e))?;
        let mut player = twr::virtual_player(params.clone(), s.twr.seed)?;
        let case = TwrCase {
            target_name: p.target,
            target: &target,
            condition: p.condition,
            strategy: p.strategy,
            params: &params,
            // The paper's figure 13: the pitch of the sine on the offset table.
            pitch_trace: p.target == "sine" && p.condition == "F",
        };
        let mut r =
            twr::run_twr(&case, &s.twr, player.as_mut()).map_err(|e| StudyError::case(id, e))?;
        r.physics = Some(s.physics.to_string());
        Ok(r)
    }

    fn assemble(&self, cases: Vec<TwrResult>) -> Result<PaperOutput, StudyError> {
        Ok(PaperOutput { cases })
    }
}
