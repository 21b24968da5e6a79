//! Benchmarks of the TWR engine on the virtual rig: one run (SI + 8 updates, 60 s road,
//! 2-DOF) and one update's numerics. (The whole paper study: `twr-study`'s bench.)

use twr_core::{Rig, Signals};
use twr_engine::run::{self, FnPlayer, Player, Quiet};
use twr_engine::{targets, EngineConfig, EngineError, PlayId, Strategy};
use twr_rig::{RigParams, VirtualRig};

fn main() {
    divan::main();
}

/// The paper study's engine settings: 8 updates, divergence recorded, not stopped on.
fn study_engine_config() -> EngineConfig {
    let mut cfg = EngineConfig::default();
    cfg.iteration.stop_on_divergence = false;
    cfg.iteration.updates = 8;
    cfg.seed = 1;
    cfg
}

fn player(condition: &str) -> Box<dyn Player<Error = EngineError>> {
    let mut rig = VirtualRig::new(RigParams::preset(condition).unwrap(), 1).unwrap();
    Box::new(FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, EngineError> {
            rig.set_plays(id.index());
            Ok(rig.play(d)?)
        },
    ))
}

/// SI + 8 updates of `modal` on preset F with the 60 s road target.
#[divan::bench(sample_count = 3, sample_size = 1)]
fn one_run_road_60s() {
    let target = targets::road(targets::FS, 60.0, 7);
    let cfg = study_engine_config();
    let e = Strategy::Modal
        .engine(cfg, ["a1", "a2"], ["a1", "a2"], &target, &[])
        .unwrap();
    let mut p = player("F");
    let out = run::run(&e, p.as_mut(), &mut Quiet).unwrap();
    assert_eq!(out.state.progress.history.len(), 8);
}

/// The inverse applied to a 60 s, 2-DOF record (one update's numerics, no rig).
#[divan::bench(sample_count = 10)]
fn inverse_apply_60s(b: divan::Bencher) {
    let target = targets::road(targets::FS, 60.0, 7);
    let cfg = study_engine_config();
    let e = Strategy::Modal
        .engine(cfg, ["a1", "a2"], ["a1", "a2"], &target, &[])
        .unwrap();
    let mut p = player("B");
    let (frf, _) = run::identify(&e, p.as_mut(), &mut Quiet).unwrap();
    let inv = e.inverse(&frf).unwrap();
    let x = target.data().to_vec();
    b.bench(|| inv.kernel().apply(divan::black_box(&x)));
}
