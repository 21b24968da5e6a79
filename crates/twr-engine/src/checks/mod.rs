//! What a response must pass before a step takes it, as pure functions of signals and
//! the engine: plausibility against the identified FRF ([`plausible`]), and the
//! measurements behind the alignment and clipping checks ([`align`], [`clip`]). The
//! sessions crate reads the files, asks these, and turns a [`Rejection`] into a
//! refusal that names the file.

pub mod align;
pub mod clip;
pub mod plausible;

use thiserror::Error;

/// Which check a response failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rejected {
    /// The copy of a drive channel a recording is cut at is missing, is no copy, fits
    /// twice or at an end of the recording, or the recording is shorter than the drive.
    Misaligned,
    /// A channel holds a non-finite sample.
    NonFinite,
    /// A channel is dead: every sample the same value.
    DeadChannel,
    /// A channel reaches its full scale, the 16-bit limit, or has a flat top.
    Clipped,
    /// The file is the drive itself, not a recorded response.
    DriveGivenBack,
    /// The response does not correlate with what the identified FRF predicts for its
    /// drive: another drive's response, shifted or reversed, channels swapped.
    NotTheRigsAnswer,
    /// The response has the predicted shape at the wrong scale (a unit slip).
    OffScale,
    /// The identification response moves a DOF far more or less than its drive at the
    /// band's low end (a unit slip in the SI response).
    SiScale,
}

/// A failed check: which one, and why, as the sentence a refusal gives after the
/// file's name.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{reason}")]
pub struct Rejection {
    /// The check that failed.
    pub kind: Rejected,
    /// The reason, naming the channel and the value.
    pub reason: String,
}

impl Rejection {
    /// A failed `kind` check, for `reason`.
    pub fn new(kind: Rejected, reason: impl Into<String>) -> Self {
        Self {
            kind,
            reason: reason.into(),
        }
    }
}

/// "sample K (T s)" of a record at `fs` Hz, as rejections name a place in a file.
pub fn sample_at(k: usize, fs: f64) -> String {
    format!("sample {k} ({:.3} s)", k as f64 / fs)
}
