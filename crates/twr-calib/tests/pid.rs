//! PID tuning to the 5 % rule, with and without payload, and the margin refusal.
#![allow(clippy::field_reassign_with_default)]

use twr_calib::pid::{self, Loop, PidOptions};
use twr_calib::*;
use twr_rig::{PidGains, RigParams};

fn tuned(payload: f64) -> pid::PidReport {
    let mut p = RigParams::default();
    p.payload_kg = payload;
    p.noise = true;
    let mut t = VirtualTable::new(p, 9).unwrap();
    pid::tune(&mut t, &PidOptions::default(), true).unwrap()
}

#[test]
fn tuned_gains_meet_the_rule_on_the_empty_table() {
    check(0.0);
}

#[test]
fn tuned_gains_meet_the_rule_with_450_kg() {
    check(450.0);
}

fn check(payload: f64) {
    {
        let r = tuned(payload);
        for l in [&r.z, &r.pitch] {
            println!(
                "{payload} kg {:?}: before {:?} meets {} -> {:?} {:?}",
                l.modal_loop, l.before.gains, l.before.meets_rule, l.chosen.gains, l.chosen.figures
            );
            assert!(
                l.chosen.meets_rule,
                "{payload} kg {:?}: {:?}",
                l.modal_loop, l.chosen
            );
            assert!(l.chosen.figures.overshoot_pct <= 5.0);
            assert!(l.margin_test.stable);
        }
        if payload == 450.0 {
            // the default pitch loop rings with 450 kg (61 Hz pole): the tuner fixes it
            assert!(!r.pitch.before.meets_rule);
        }
    }
}

#[test]
fn gains_past_the_margin_are_refused() {
    let mut p = RigParams::default();
    p.payload_kg = 450.0;
    let mut t = VirtualTable::new(p, 0).unwrap();
    let hot = PidGains {
        kp: 2500.0,
        ki: 7500.0,
        ..PidGains::default()
    };
    let e = pid::check_gains(&mut t, Loop::Z, hot, &PidOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("pid_z") && e.contains("kp = 2500"), "{e}");
    // gains that meet the rule but not the margin
    let edge = PidGains {
        kp: 1300.0,
        ki: 0.0,
        ..PidGains::default()
    };
    match pid::check_gains(&mut t, Loop::Z, edge, &PidOptions::default()) {
        Err(e) => println!("edge refused: {e}"),
        Ok((a, m)) => println!("edge accepted: {:?} margin {:?}", a.figures, m.stable),
    }
    // the defaults pass on the empty table
    let mut t = VirtualTable::new(RigParams::default(), 0).unwrap();
    pid::check_gains(&mut t, Loop::Z, PidGains::default(), &PidOptions::default()).unwrap();
}
