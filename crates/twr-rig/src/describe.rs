//! What the 2-DOF table tells the iteration about itself: its channels and the control
//! space that fits it (an actuator pair, observed on its sensed or true positions).

use twr_core::kinematics::CUBE6_ACTUATORS;
use twr_core::{Channel, Kinematics, RigDescription};

use crate::cube6::{self, Cube6Params};
use crate::table::params::Observes;
use crate::table::sim::{DRIVE_CHANNELS, OBSERVED_CHANNELS, OBSERVED_UNITS};

/// The description of the 2-DOF table named `name`: drives `a1`, `a2` (m), every
/// observed channel with its unit, and the pair kinematics with two views, `sensed`
/// (the LVDTs `a1`, `a2`: what a controller has; the default) and `true` (`a1_true`,
/// `a2_true`: an external reference, the paper's condition E).
pub fn table_description(name: &str) -> RigDescription {
    table_description_observing(name, Observes::Sensed)
}

/// [`table_description`] with the view TWR observes by default first (a rig file's
/// `twr_observes`: preset E observes the true positions).
pub fn table_description_observing(name: &str, observes: Observes) -> RigDescription {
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
            views: ordered_views(
                observes,
                Observes::Sensed.channels().map(String::from),
                Observes::True.channels().map(String::from),
            ),
        },
    }
}

/// The 6-DOF CUBE's channels (drives `x1 x2 y1 y2 z1 z2`, m) and its `cube6` control
/// space, viewed on the sensed (`x1`...) or true (`x1_true`...) actuator positions.
pub fn cube6_description(p: &Cube6Params) -> RigDescription {
    let names = |suffix: &str| -> [String; 6] { CUBE6_ACTUATORS.map(|a| format!("{a}{suffix}")) };
    RigDescription {
        name: p.name.clone(),
        drives: names("")
            .iter()
            .map(|n| Channel::new(n.clone(), "m"))
            .collect(),
        observed: cube6::observed_channels(p)
            .into_iter()
            .map(|(n, u)| Channel::new(n, u))
            .collect(),
        kinematics: Kinematics::Cube6 {
            drives: names(""),
            views: ordered_views(p.twr_observes, names(""), names("_true")),
            geometry: p.geometry(),
        },
    }
}

/// The view of a virtual rig's sensed positions (its LVDTs, what the controller reads).
pub const SENSED_VIEW: &str = "sensed";
/// The view of a virtual rig's true positions (an external reference).
pub const TRUE_VIEW: &str = "true";

/// The `sensed` and `true` views, the one TWR observes by default first.
fn ordered_views<T>(observes: Observes, sensed: T, truth: T) -> Vec<(String, T)> {
    let s = (SENSED_VIEW.to_string(), sensed);
    let t = (TRUE_VIEW.to_string(), truth);
    match observes {
        Observes::Sensed => vec![s, t],
        Observes::True => vec![t, s],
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
