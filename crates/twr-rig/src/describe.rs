//! What the 2-DOF table tells the iteration about itself: its channels and the control
//! space that fits it (an actuator pair, observed on its sensed or true positions).

use twr_core::{Channel, Kinematics, RigDescription};

use crate::sim::{DRIVE_CHANNELS, OBSERVED_CHANNELS, OBSERVED_UNITS};

/// The description of the 2-DOF table named `name`: drives `a1`, `a2` (m), every
/// observed channel with its unit, and the pair kinematics with two views, `sensed`
/// (the LVDTs `a1`, `a2`: what a controller has; the default) and `true` (`a1_true`,
/// `a2_true`: an external reference, the paper's condition E).
pub fn table_description(name: &str) -> RigDescription {
    RigDescription {
        name: name.to_string(),
        drives: DRIVE_CHANNELS
            .iter()
            .map(|d| Channel::new(*d, "m"))
            .collect(),
        observed: OBSERVED_CHANNELS
            .iter()
            .zip(OBSERVED_UNITS)
            .map(|(n, u)| Channel::new(*n, u))
            .collect(),
        kinematics: Kinematics::Pair {
            drives: [DRIVE_CHANNELS[0].into(), DRIVE_CHANNELS[1].into()],
            views: vec![
                ("sensed".into(), ["a1".into(), "a2".into()]),
                ("true".into(), ["a1_true".into(), "a2_true".into()]),
            ],
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_views_are_observed_channels_in_metres() {
        let d = table_description("preset F");
        let Kinematics::Pair { views, .. } = &d.kinematics else {
            panic!("a pair")
        };
        for (_, ch) in views {
            for c in ch {
                assert_eq!(d.observed_unit(c), Some("m"), "{c}");
            }
        }
    }
}
