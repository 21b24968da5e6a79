//! Update schedules as data: which DOF group each drive update changes, and when a
//! stage ends.
//!
//! A schedule is a list of stages. A stage cycles round-robin through its DOF groups
//! (one group updated per loop, the drive of the other DOFs kept) until its `until`
//! condition holds; `caps` limit the total number of updates of a DOF over the whole
//! run (a group containing a capped DOF is skipped; a stage whose groups are all capped
//! ends). The paper's 2-stage algorithm (eq. 16-19) is [`Schedule::paper_two_stage`];
//! the standard strategies are one stage of one group ([`Schedule::fixed`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// When a stage ends. Conditions are checked before each update of the stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Until {
    /// After `n` updates in this stage.
    Updates {
        /// Number of updates.
        n: usize,
    },
    /// Once DOF `dof` has been updated `n` times in the run.
    Count {
        /// DOF name.
        dof: String,
        /// Number of updates.
        n: usize,
    },
    /// Once rms(response of `dof`) >= `fraction` rms(target of `dof`) in the last
    /// response.
    Level {
        /// DOF name.
        dof: String,
        /// Fraction of the target rms (e.g. 0.8).
        fraction: f64,
    },
    /// When any of the conditions holds.
    Any {
        /// The conditions.
        of: Vec<Until>,
    },
    /// When all of the conditions hold.
    All {
        /// The conditions.
        of: Vec<Until>,
    },
}

/// One stage of a schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage {
    /// Name shown in reports (e.g. `"z-only"`).
    pub name: String,
    /// DOF groups updated in turn (each a list of DOF names).
    pub groups: Vec<Vec<String>>,
    /// Most updates of a DOF over the whole run; groups with a capped DOF are skipped.
    #[serde(default)]
    pub caps: BTreeMap<String, usize>,
    /// When the stage ends.
    pub until: Until,
}

/// A list of stages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// The stages, in order.
    pub stages: Vec<Stage>,
}

/// Where a run is in its schedule (serialisable: part of a session's state).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Cursor {
    /// Current stage index.
    pub stage: usize,
    /// Updates done in the current stage.
    pub in_stage: usize,
    /// Index of the next group to try in the current stage.
    pub next_group: usize,
    /// Updates per DOF over the run.
    pub counts: BTreeMap<String, usize>,
}

/// What the schedule knows about the last response: rms(response)/rms(target) per DOF.
pub type Levels = BTreeMap<String, f64>;

impl Until {
    fn holds(&self, cur: &Cursor, levels: Option<&Levels>) -> bool {
        match self {
            Until::Updates { n } => cur.in_stage >= *n,
            Until::Count { dof, n } => cur.counts.get(dof).copied().unwrap_or(0) >= *n,
            Until::Level { dof, fraction } => levels
                .and_then(|l| l.get(dof))
                .is_some_and(|v| *v >= *fraction),
            Until::Any { of } => of.iter().any(|u| u.holds(cur, levels)),
            Until::All { of } => of.iter().all(|u| u.holds(cur, levels)),
        }
    }

    fn dofs(&self, out: &mut Vec<String>) {
        match self {
            Until::Updates { .. } => {}
            Until::Count { dof, .. } | Until::Level { dof, .. } => out.push(dof.clone()),
            Until::Any { of } | Until::All { of } => of.iter().for_each(|u| u.dofs(out)),
        }
    }
}

impl Schedule {
    /// One stage updating `group` (all controlled DOFs) `n` times: the standard TWR loop.
    pub fn fixed(group: Vec<String>, n: usize) -> Self {
        Schedule {
            stages: vec![Stage {
                name: "all".into(),
                groups: vec![group],
                caps: BTreeMap::new(),
                until: Until::Updates { n },
            }],
        }
    }

    /// The paper's 2-stage schedule for DOFs `z` and `p` (section 4.2): `z`-only updates
    /// until the `z` level reaches `level` of its target (at most `max_z_only`), then
    /// alternating `p` and `z` updates until `z` has `n_z` updates and `p` has `n_p - 1`,
    /// then `p`-only updates until `p` has `n_p`. With `n_z = 8`, `n_p = 5` that is the
    /// paper's 13 updates, whatever the first stage took.
    pub fn paper_two_stage(
        z: &str,
        p: &str,
        level: f64,
        max_z_only: usize,
        n_z: usize,
        n_p: usize,
    ) -> Self {
        Self::two_group(
            &[z.to_string()],
            &[z.to_string()],
            &[p.to_string()],
            level,
            max_z_only,
            n_z,
            n_p,
        )
    }

    /// The 2-stage rule for two DOF groups (its 6-DOF case: translations, then
    /// rotations): `first`-only updates until every DOF of `level_dofs` (the first
    /// group's DOFs with a target) reaches `level` of its target rms (at most
    /// `max_first`), then alternating `second` and `first` updates until `first` has
    /// `n_first` updates and `second` has `n_second - 1`, then `second`-only updates until
    /// it has `n_second`. A group is always updated as a whole, so its DOFs share their
    /// counts. For one DOF per group this is [`Schedule::paper_two_stage`].
    pub fn two_group(
        first: &[String],
        level_dofs: &[String],
        second: &[String],
        level: f64,
        max_first: usize,
        n_first: usize,
        n_second: usize,
    ) -> Self {
        let name = |g: &[String]| g.join("+");
        let caps_of = |g: &[String], n: usize| -> BTreeMap<String, usize> {
            g.iter().map(|d| (d.clone(), n)).collect()
        };
        let mut level_until: Vec<Until> = level_dofs
            .iter()
            .map(|d| Until::Level {
                dof: d.clone(),
                fraction: level,
            })
            .collect();
        let first_until = if level_until.len() == 1 {
            level_until.remove(0)
        } else {
            Until::All { of: level_until }
        };
        let mut alt_caps = caps_of(first, n_first);
        alt_caps.extend(caps_of(second, n_second.saturating_sub(1)));
        Schedule {
            stages: vec![
                Stage {
                    name: format!("{}-only", name(first)),
                    groups: vec![first.to_vec()],
                    caps: caps_of(first, max_first.min(n_first)),
                    until: first_until,
                },
                Stage {
                    name: "alternate".into(),
                    groups: vec![second.to_vec(), first.to_vec()],
                    caps: alt_caps,
                    until: Until::All {
                        of: vec![
                            Until::Count {
                                dof: first[0].clone(),
                                n: n_first,
                            },
                            Until::Count {
                                dof: second[0].clone(),
                                n: n_second.saturating_sub(1),
                            },
                        ],
                    },
                },
                Stage {
                    name: format!("{}-only", name(second)),
                    groups: vec![second.to_vec()],
                    caps: caps_of(second, n_second),
                    until: Until::Count {
                        dof: second[0].clone(),
                        n: n_second,
                    },
                },
            ],
        }
    }

    /// Every DOF name the schedule mentions.
    pub fn dofs(&self) -> Vec<String> {
        let mut out = Vec::new();
        for s in &self.stages {
            s.groups.iter().flatten().for_each(|d| out.push(d.clone()));
            s.caps.keys().for_each(|d| out.push(d.clone()));
            s.until.dofs(&mut out);
        }
        out.sort();
        out.dedup();
        out
    }

    /// The next group to update (and the stage it belongs to), advancing `cur` past
    /// finished stages; `None` when the schedule is complete. Does not count the update:
    /// call [`Cursor::record`] once it is played.
    pub fn next(&self, cur: &mut Cursor, levels: Option<&Levels>) -> Option<(usize, Vec<String>)> {
        while cur.stage < self.stages.len() {
            let st = &self.stages[cur.stage];
            if !st.until.holds(cur, levels) && !st.groups.is_empty() {
                for k in 0..st.groups.len() {
                    let gi = (cur.next_group + k) % st.groups.len();
                    let g = &st.groups[gi];
                    let capped = g.iter().any(|d| {
                        st.caps
                            .get(d)
                            .is_some_and(|c| cur.counts.get(d).copied().unwrap_or(0) >= *c)
                    });
                    if !capped {
                        cur.next_group = gi;
                        return Some((cur.stage, g.clone()));
                    }
                }
            }
            cur.stage += 1;
            cur.in_stage = 0;
            cur.next_group = 0;
        }
        None
    }
}

impl Cursor {
    /// Counts one played update of `group` (the group [`Schedule::next`] returned).
    pub fn record(&mut self, schedule: &Schedule, group: &[String]) {
        self.in_stage += 1;
        if let Some(st) = schedule.stages.get(self.stage) {
            if !st.groups.is_empty() {
                self.next_group = (self.next_group + 1) % st.groups.len();
            }
        }
        for d in group {
            *self.counts.entry(d.clone()).or_insert(0) += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(s: &Schedule, level_after: impl Fn(usize) -> f64) -> Vec<String> {
        let mut cur = Cursor::default();
        let mut seq = Vec::new();
        let mut levels: Option<Levels> = None;
        while let Some((_, g)) = s.next(&mut cur, levels.as_ref()) {
            cur.record(s, &g);
            seq.push(g.join("+"));
            levels = Some([("Z".to_string(), level_after(seq.len()))].into());
            assert!(seq.len() < 100);
        }
        seq
    }

    #[test]
    fn paper_schedule_gives_8_z_and_5_p_whatever_the_first_stage_takes() {
        let s = Schedule::paper_two_stage("Z", "P", 0.8, 4, 8, 5);
        // Level reached after the first update.
        let a = run(&s, |_| 0.85);
        assert_eq!(
            a,
            ["Z", "P", "Z", "P", "Z", "P", "Z", "P", "Z", "Z", "Z", "Z", "P"]
        );
        // Level reached after three updates.
        let b = run(&s, |k| if k >= 3 { 0.9 } else { 0.5 });
        assert_eq!(
            b,
            ["Z", "Z", "Z", "P", "Z", "P", "Z", "P", "Z", "P", "Z", "Z", "P"]
        );
        // Never reached: at most 4 Z-only.
        let c = run(&s, |_| 0.1);
        assert_eq!(
            c.iter().take(5).collect::<Vec<_>>(),
            ["Z", "Z", "Z", "Z", "P"]
        );
        for seq in [a, b, c] {
            assert_eq!(seq.iter().filter(|g| *g == "Z").count(), 8);
            assert_eq!(seq.iter().filter(|g| *g == "P").count(), 5);
        }
    }

    #[test]
    fn fixed_schedule_and_serde_round_trip() {
        let s = Schedule::fixed(vec!["Z".into(), "P".into()], 3);
        assert_eq!(run(&s, |_| 1.0), ["Z+P", "Z+P", "Z+P"]);
        let p = Schedule::paper_two_stage("Z", "P", 0.8, 4, 8, 5);
        let text = toml::to_string(&p).unwrap();
        let back: Schedule = toml::from_str(&text).unwrap();
        assert_eq!(back, p);
        assert_eq!(p.dofs(), ["P", "Z"]);
    }
}
