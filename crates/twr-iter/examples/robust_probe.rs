//! Probe of one TWR case on the nonlinear virtual rig (issue 10): prints the Z and P
//! errors per update. Arguments `key=value`: cond (B), strategy (two-stage), target
//! (road), noise (1), orifice (1), flow (1.5e-3), payload (450), seed (1), ztl
//! (SI zero-target level, 1.0), refine (0), rztl (refine zero-target level), updates (8),
//! variant (plain; see `robust::VARIANTS`), kappa (line-gain weight).
//!
//! `cargo run --release -p twr-iter --example robust_probe -- cond=C strategy=modal`

use std::collections::BTreeMap;
use twr_core::{Rig, Signals};
use twr_iter::run::{self, FnPlayer, Quiet};
use twr_iter::study::{self, StudyConfig};
use twr_iter::{IterError, PlayId, Strategy};
use twr_rig::{RigParams, VirtualRig};

fn main() {
    let args: BTreeMap<String, String> = std::env::args()
        .skip(1)
        .filter_map(|a| {
            a.split_once('=')
                .map(|(k, v)| (k.to_string(), v.to_string()))
        })
        .collect();
    let get = |k: &str, d: &str| args.get(k).cloned().unwrap_or_else(|| d.to_string());
    let f = |k: &str, d: f64| get(k, &d.to_string()).parse::<f64>().expect(k);
    let cond = get("cond", "B");
    let strategy: Strategy = get("strategy", "two-stage").parse().unwrap();
    let seed = f("seed", 1.0) as u64;
    let mut p = RigParams::preset(&cond).unwrap();
    p.noise = f("noise", 1.0) != 0.0;
    p.orifice_nonlinearity = f("orifice", 1.0) != 0.0;
    p.flow_limit_m3_per_s = f("flow", 1.5e-3);
    p.payload_kg = f("payload", 450.0);
    let mut cfg = StudyConfig::default();
    cfg.engine.seed = seed;
    cfg.engine.si.zero_target_level = f("ztl", 1.0);
    cfg.engine.si.refine = f("refine", 0.0) != 0.0;
    cfg.engine.si.refine_zero_target_level = args.get("rztl").map(|v| v.parse().unwrap());
    cfg.engine.iteration.updates = f("updates", 8.0) as usize;
    cfg.engine.robust = twr_iter::robust::RobustConfig::variant(&get("variant", "plain")).unwrap();
    if let Some(k) = args.get("kappa") {
        if let Some(g) = cfg.engine.robust.line_gain.as_mut() {
            g.kappa = k.parse().unwrap();
        }
    }
    let target = study::target(&get("target", "road"), &cfg).unwrap();
    let mut rig = VirtualRig::new(p, seed).unwrap();
    let mut player = FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, IterError> {
            rig.set_plays(id.index());
            Ok(rig.play(d)?)
        },
    );
    let observe = study::observe_for(&cond);
    let e = strategy
        .engine(
            cfg.engine.clone(),
            ["a1", "a2"],
            if observe == "true" {
                ["a1_true", "a2_true"]
            } else {
                ["a1", "a2"]
            },
            &target,
            &[("sensed", ["a1", "a2"]), ("true", ["a1_true", "a2_true"])],
        )
        .unwrap();
    let t0 = std::time::Instant::now();
    let out = run::run(&e, &mut player, &mut Quiet).unwrap();
    let seen = if cond == "E" { "true" } else { "sensed" };
    for w in &out.report.warnings {
        println!("SI: {w}");
    }
    for c in &out.report.coherence {
        println!(
            "SI coherence {}: mean {:.3} min {:.3} at {} Hz",
            c.dof, c.mean, c.min, c.min_at_hz
        );
    }
    for r in &out.state.progress.history {
        let g = r.trust.as_ref().map_or(String::new(), |t| {
            t.gain
                .iter()
                .zip(&t.dofs)
                .map(|(g, d)| format!(" g{d} {:.2}", g.iter().sum::<f64>() / g.len() as f64))
                .collect()
        });
        println!(
            "update {:2} {:>4}: Z {:.3} %  P {:.3} %{g}",
            r.number,
            r.updated.join("+"),
            100.0 * r.monitors[seen]["Z"],
            100.0 * r.monitors[seen]["P"]
        );
    }
    if let Some(r) = &out.state.progress.robust {
        println!("gain scale {:.3}, retreats {:?}", r.gain_scale, r.retreats);
    }
    println!(
        "stop {:?}, best {:?}, diverged_at {:?}, {:.1} s",
        out.stop(),
        out.state.progress.best,
        out.state.progress.diverged_at,
        t0.elapsed().as_secs_f64()
    );
}
