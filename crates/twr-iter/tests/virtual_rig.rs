//! The engine on the virtual rig of MODEL.md (twr-rig).

use twr_core::{Rig, Signals};
use twr_iter::run::{FnPlayer, Player};
use twr_iter::study::{self, Case, StudyConfig};
use twr_iter::{IterError, PlayId, Strategy};
use twr_rig::{RigParams, VirtualRig};

fn player(condition: &str, noise: bool) -> Box<dyn Player> {
    let mut p = RigParams::preset(condition).unwrap();
    p.noise = noise;
    let mut rig = VirtualRig::new(p, 42).unwrap();
    Box::new(FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, IterError> {
            rig.set_plays(id.index());
            Ok(rig.play(d)?)
        },
    ))
}

#[test]
fn two_stage_reduces_pitch_on_the_offset_rig() {
    let cfg = StudyConfig::default();
    let t0 = std::time::Instant::now();
    let cases: Vec<Case> = [Strategy::ModalZ, Strategy::TwoStage]
        .into_iter()
        .map(|s| Case {
            target: "sine".into(),
            condition: "F".into(),
            strategy: s,
        })
        .collect();
    let r = study::run_study(&cases, &cfg, |c| Ok(player(c, false))).unwrap();
    eprintln!("{:.1} s", t0.elapsed().as_secs_f64());
    for c in &r.cases {
        eprintln!(
            "{} {} z {:.4} p {:.4} zt {:.4} pt {:.4} div {} {}",
            c.strategy,
            c.condition,
            c.z_error,
            c.p_error,
            c.z_error_true,
            c.p_error_true,
            c.diverged,
            c.stop
        );
        for i in &c.iterations {
            eprintln!(
                "   {} {} z {:.5} p {:.5}",
                i.number, i.dof, i.z_error, i.p_error
            );
        }
    }
    let mz = r.get("sine", "F", Strategy::ModalZ).unwrap();
    let ts = r.get("sine", "F", Strategy::TwoStage).unwrap();
    assert!(
        ts.p_error < 0.5 * mz.p_error,
        "{} vs {}",
        ts.p_error,
        mz.p_error
    );
    assert!(ts.z_error < 0.05 && mz.z_error < 0.05);
}
