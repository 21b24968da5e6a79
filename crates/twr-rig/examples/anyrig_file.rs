//! Writes an anyrig rig as a state-space rig file on stdout, for `twr run` /
//! `twr simulate --rig FILE`:
//! `cargo run -p twr-rig --example anyrig_file -- 4x8 > rig.toml` (or `12x24`, or a
//! case id of `twr study anyrig` such as `n4-m8-z2-s1`, whose last part is the study
//! seed).

use twr_rig::anyrig::{anyrig_case, AnyRigSpec};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "4x8".into());
    let spec = match name.as_str() {
        "4x8" => AnyRigSpec::four_by_eight(),
        "12x24" => AnyRigSpec::twelve_by_twentyfour(),
        id => {
            let seed = id
                .rsplit_once("-s")
                .and_then(|(_, s)| s.parse().ok())
                .unwrap_or_else(|| panic!("'{id}' is neither 4x8, 12x24 nor a case id"));
            anyrig_case(seed, id)
                .unwrap_or_else(|| panic!("'{id}' is not a case of study seed {seed}"))
                .spec
        }
    };
    let rig = spec
        .state_space(&format!("anyrig {name}"))
        .expect("a valid spec");
    print!("{}", rig.to_toml_string("anyrig").expect("a rig file"));
}
