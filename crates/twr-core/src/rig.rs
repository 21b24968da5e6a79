//! The one interface between TWR algorithms and a test rig.

use crate::signals::Signals;
use thiserror::Error;

/// Why a rig could not play a drive.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RigError {
    /// The drive's channels are not the rig's drive channels.
    #[error("drive channels [{got}] do not match the rig's drive channels [{expected}]")]
    Channels { expected: String, got: String },
    /// The rig cannot play at this sample rate.
    #[error("the rig cannot play a drive sampled at {fs} Hz: {reason}")]
    SampleRate { fs: f64, reason: String },
    /// A drive sample lies outside the rig's configured limits.
    #[error("drive channel '{channel}' exceeds its limit at sample {index}: {value} > {limit}")]
    Limit {
        channel: String,
        index: usize,
        value: f64,
        limit: f64,
    },
    /// Anything else the rig refuses, as one sentence.
    #[error("{0}")]
    Other(String),
}

/// A test rig as an algorithm sees it: it plays drives and returns responses.
///
/// Everything a TWR algorithm knows about a rig it learns through this trait, exactly
/// what a real laboratory offers: a virtual table, a file exchange with a real
/// controller, or a test double all look the same.
pub trait Rig {
    /// Names of the drive channels, in the order a drive must carry them.
    fn drive_channels(&self) -> Vec<String>;

    /// Names of the channels a response carries, in order.
    fn observed_channels(&self) -> Vec<String>;

    /// Plays `drive` (its channels exactly [`Rig::drive_channels`]) and returns the
    /// response, sampled at the drive's rate and of the same length.
    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError>;
}

/// Checks that `drive` carries exactly the rig's drive channels, in order.
pub fn check_drive_channels(rig_channels: &[String], drive: &Signals) -> Result<(), RigError> {
    if drive.names() != rig_channels {
        return Err(RigError::Channels {
            expected: rig_channels.join(", "),
            got: drive.names().join(", "),
        });
    }
    Ok(())
}

/// One channel of a rig: its name and SI unit (e.g. `"m"`, `"m/s^2"`, `"Pa"`, `"V"`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    /// Channel name.
    pub name: String,
    /// SI unit.
    pub unit: String,
}

impl Channel {
    /// A channel `name` in `unit`.
    pub fn new(name: impl Into<String>, unit: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            unit: unit.into(),
        }
    }
}

/// Which built-in control space fits a rig, with the channels it works on.
///
/// A *view* is a named set of observed channels that measure the drive channels' own
/// quantity, one per drive channel in order: e.g. `"sensed"` (the controller's LVDTs)
/// and `"true"` (the true positions, an external reference). The first view is the one
/// TWR observes by default; every view can be monitored.
#[derive(Debug, Clone, PartialEq)]
pub enum Kinematics {
    /// No built-in space: the identity space over the rig's channels.
    None,
    /// One actuator pair (`Z = (a1 + a2)/2`, `P = (a1 - a2)/2`, paper eq. 3-4).
    Pair {
        /// The two drive channels, actuator 1 first.
        drives: [String; 2],
        /// Named views, each the two channels observing the actuators.
        views: Vec<(String, [String; 2])>,
    },
    /// The 6-DOF table of [`crate::kinematics::CubeGeometry`].
    Cube6 {
        /// Drive channels in the order `x1 x2 y1 y2 z1 z2`.
        drives: [String; 6],
        /// Named views, each six channels in the drives' order.
        views: Vec<(String, [String; 6])>,
        /// The table's geometry.
        geometry: crate::kinematics::CubeGeometry,
    },
}

/// What a rig tells the iteration about itself before anything is played: its
/// channels and the control space that fits it. A real rig iterated through files has
/// none (its configuration names the channels); a virtual rig gives one, so a
/// configuration can leave the channels out.
#[derive(Debug, Clone, PartialEq)]
pub struct RigDescription {
    /// A short name for reports (e.g. `"preset F"`).
    pub name: String,
    /// Drive channels, in the order a drive carries them.
    pub drives: Vec<Channel>,
    /// Observed channels, in the order a response carries them.
    pub observed: Vec<Channel>,
    /// The built-in control space that fits.
    pub kinematics: Kinematics,
}

impl RigDescription {
    /// The unit of observed channel `name`, if the rig has it.
    pub fn observed_unit(&self, name: &str) -> Option<&str> {
        self.observed
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.unit.as_str())
    }

    /// The unit of drive channel `name`, if the rig has it.
    pub fn drive_unit(&self, name: &str) -> Option<&str> {
        self.drives
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.unit.as_str())
    }
}
