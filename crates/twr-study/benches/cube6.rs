//! A 6-DOF TWR run on the virtual CUBE (issue 12 item 4 aims at under 10 s): the cube
//! study's `mdof/modal` case with a 60 s target, i.e. SI and 8 updates of remote
//! parameter control on the quarter car's spindle (6 drive DOFs, 13 accelerometer
//! channels, 7 response DOFs), each play 60 s of the 44-state rig, plus the target's
//! synthesis and the errors.

use twr_study::cube::{CubeSettings, CubeStudy};
use twr_study::{CaseId, Study};

fn main() {
    divan::main();
}

#[divan::bench(sample_count = 2, sample_size = 1)]
fn cube6_twr_si_and_8_updates_60s() {
    let s = CubeStudy::new(CubeSettings {
        target_s: 60.0,
        updates: 8,
        ..CubeSettings::default()
    })
    .unwrap();
    let id = CaseId::from_parts(&["mdof", "modal"]).unwrap();
    let c = s.run_case(&id).unwrap();
    assert_eq!(c.iterations, 8);
}
