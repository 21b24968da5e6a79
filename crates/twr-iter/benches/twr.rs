//! Benchmarks of the TWR engine on the virtual rig: one run (SI + 8 updates, 60 s road,
//! 2-DOF) and the whole paper study (48 cases, parallel over the cores).

use twr_core::{Rig, Signals};
use twr_iter::run::{self, FnPlayer, Player, Quiet};
use twr_iter::study::{self, StudyConfig};
use twr_iter::{targets, IterError, PlayId, Strategy};
use twr_rig::{RigParams, VirtualRig};

fn main() {
    divan::main();
}

fn player(condition: &str) -> Box<dyn Player> {
    let mut rig = VirtualRig::new(RigParams::preset(condition).unwrap(), 1).unwrap();
    Box::new(FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, IterError> {
            rig.set_plays(id.index());
            Ok(rig.play(d)?)
        },
    ))
}

/// SI + 8 updates of `modal` on preset F with the 60 s road target.
#[divan::bench(sample_count = 3, sample_size = 1)]
fn one_run_road_60s() {
    let target = targets::road(targets::FS, 60.0, 7);
    let cfg = StudyConfig::default().engine;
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
    let cfg = StudyConfig::default().engine;
    let e = Strategy::Modal
        .engine(cfg, ["a1", "a2"], ["a1", "a2"], &target, &[])
        .unwrap();
    let mut p = player("B");
    let (frf, _) = run::identify(&e, p.as_mut(), &mut Quiet).unwrap();
    let inv = e.inverse(&frf).unwrap();
    let x = target.data().to_vec();
    b.bench(|| inv.kernel().apply(divan::black_box(&x)));
}

/// The paper's study: 6 conditions x 4 strategies x 2 targets.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn paper_study() {
    let r = study::run_study(&study::paper_cases(), &StudyConfig::default(), |c| {
        Ok(player(c))
    })
    .unwrap();
    assert_eq!(r.cases.len(), 48);
}
