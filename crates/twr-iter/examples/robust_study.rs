//! The robust study on the nonlinear virtual rig (issue 10): conditions x targets x
//! strategies x variants x seeds, cases in parallel, JSON to stdout's named file.
//!
//! `cargo run --release -p twr-iter --example robust_study -- OUT.json [conds=B,C,F]
//! [targets=road,sine] [plain=nonmodal,modal,modal-z,two-stage]
//! [robust=robust:two-stage,robust:modal-z] [seeds=1] [noise=1]`
//!
//! Rig: each preset with the orifice flow law, the rated-flow limit 1.5e-3 m^3/s, a
//! 450 kg payload and (with `noise=1`) the sensor and hydraulic noise: the `lab`
//! physics of MODEL.md, built by hand until the rig offers it by name.

use rayon::prelude::*;
use std::collections::BTreeMap;
use twr_core::{Rig, Signals};
use twr_iter::robust_study::{run_robust_case, RobustCase, RobustCaseResult};
use twr_iter::run::FnPlayer;
use twr_iter::study::{self, StudyConfig};
use twr_iter::{IterError, PlayId, Strategy};
use twr_rig::{RigParams, VirtualRig};

fn main() {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .expect("usage: robust_study OUT.json [key=value...]");
    let kv: BTreeMap<String, String> = args
        .filter_map(|a| {
            a.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
        })
        .collect();
    let list = |k: &str, d: &str| -> Vec<String> {
        kv.get(k)
            .map_or(d, |v| v.as_str())
            .split(',')
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect()
    };
    let noise = kv.get("noise").is_none_or(|v| v != "0");
    let mut cases = Vec::new();
    for seed in list("seeds", "1") {
        let seed: u64 = seed.parse().expect("seed");
        for t in list("targets", "road,sine") {
            for c in list("conds", "B,C,F") {
                for s in list("plain", "nonmodal,modal,modal-z,two-stage") {
                    cases.push(RobustCase {
                        target: t.clone(),
                        condition: c.clone(),
                        strategy: s.parse().unwrap(),
                        variant: "plain".into(),
                        seed,
                    });
                }
                for vs in list("robust", "robust:two-stage,robust:modal-z") {
                    let (v, s) = vs.split_once(':').expect("variant:strategy");
                    cases.push(RobustCase {
                        target: t.clone(),
                        condition: c.clone(),
                        strategy: s.parse::<Strategy>().unwrap(),
                        variant: v.into(),
                        seed,
                    });
                }
            }
        }
    }
    let cfg = StudyConfig::default();
    let targets: BTreeMap<String, Signals> = ["road", "sine"]
        .iter()
        .map(|t| (t.to_string(), study::target(t, &cfg).unwrap()))
        .collect();
    let t0 = std::time::Instant::now();
    let results: Vec<RobustCaseResult> = cases
        .par_iter()
        .map(|c| {
            let mut p = RigParams::preset(&c.condition).unwrap();
            p.noise = noise;
            p.orifice_nonlinearity = true;
            p.flow_limit_m3_per_s = 1.5e-3;
            p.payload_kg = 450.0;
            let mut rig = VirtualRig::new(p, c.seed).unwrap();
            let mut player = FnPlayer(
                move |id: PlayId, d: &Signals| -> Result<Signals, IterError> {
                    rig.set_plays(id.index());
                    Ok(rig.play(d)?)
                },
            );
            let r = run_robust_case(c, &cfg, &targets[&c.target], &mut player).unwrap();
            eprintln!(
                "{} {} {} {} seed {}: Z {:.3} % P {:.3} % (best {:?}: Z {:.3} P {:.3}) {}{}",
                c.target,
                c.condition,
                c.strategy,
                c.variant,
                c.seed,
                100.0 * r.case.z_error,
                100.0 * r.case.p_error,
                r.best_update,
                100.0 * r.z_error_best,
                100.0 * r.p_error_best,
                r.case.stop,
                if r.case.diverged { " DIVERGED" } else { "" }
            );
            r
        })
        .collect();
    eprintln!(
        "{} cases in {:.0} s",
        results.len(),
        t0.elapsed().as_secs_f64()
    );
    let text = serde_json::to_string_pretty(&serde_json::json!({ "noise": noise, "physics": "orifice+flow-limit+450kg", "cases": results })).unwrap();
    std::fs::write(&out, text).unwrap();
}
