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
