//! Offline iteration through files: the session of [`crate::session`] as a state machine
//! saved in its folder, so that the same [`Engine`] runs step by step against a real
//! rig whose controller plays drive files and records response files (`twr session
//! init | next | status`).
//!
//! # The cycle
//!
//! 1. [`init`] writes the configuration, the target and the identification drive, and
//!    records in `offline.json` that this drive awaits a response.
//! 2. The lab plays the drive file on the rig and records the response.
//! 3. [`next`] checks the response against the drive it answers (see *Checks*), runs one
//!    engine step (identification, or one update by [`Engine::step`]) and writes the next
//!    drive and the updated metrics. Repeat 2-3 until the engine stops.
//! 4. [`status`] shows the phase, the error per update and the drive's margin to its
//!    limits.
//! 5. [`undo`] takes back the last accepted response (one that passed the checks but
//!    should not have been given): the folder returns to the bytes it had before that
//!    step, and the drive awaits a response again.
//!
//! With the same configuration and a deterministic rig (noise off), a session driven
//! this way with CSV drive files gives exactly the result of `twr run` (CSV carries the
//! full `f64` precision); RPC III `SHORT_INTEGER` drives are quantised to 16 bits, so
//! the rig plays a drive within half a count of the engine's.
//!
//! # Folder layout
//!
//! The layout of [`crate::session`] (so that `twr report` reads offline sessions too),
//! plus the files the rig plays and the state of the cycle:
//!
//! ```text
//! config.toml, target.csv, space.json, frf.json, summary.json   as for `twr run`
//! si/drive.csv                 SI drive (SI units, engine channel names, exact)
//! si/drive.drv                 the file to play, when the drive format is RPC III
//!                              (`si/drive_play.csv` for CSV with other units or names)
//! si/recorded.<ext>            the response file as accepted (bytes as given)
//! si/response.csv              the response as the engine used it (SI, engine names)
//! update_NNN/drive.csv, drive_dofs.csv, state.json, tracked.csv, response.csv,
//!                              metrics.json as for `twr run`; plus drive.<ext> and recorded.<ext>
//! offline.json                 the state of the cycle: which drive awaits a response
//!                              (its file and hash), every accepted response (its
//!                              hash, data hash and the drive it answered), the stop,
//!                              the configuration as recorded, and the index: every
//!                              file above with its SHA-256 (see [`checksum`])
//! undo/step_KKK/               what the step that accepted response KKK replaced, for
//!                              [`undo`]: state.json (offline.json before it),
//!                              added.json (the files it added), restore/ (the files it
//!                              overwrote, as they were)
//! ```
//!
//! # Files written for the rig
//!
//! Drive files carry the rig's drive channels (`a1`, `a2`, renamed by
//! `[files].drive_channels`), in `[files].drive_units` (default `m`; e.g. `mm`), at the
//! target's sample rate, with the lead-in and lead-out of `iteration.pad_s`. RPC III
//! drives are `TIME_TYPE = DRIVE`, `SHORT_INTEGER` (or `FLOATING_POINT` with
//! `rpc_data = "float"`) with each channel's scale chosen so that its peak is 32752
//! counts; the true length is in the `SAMPLES` key when it is not a whole frame.
//!
//! # Checks on a response
//!
//! A response is refused, with the reason and nothing in the folder changed, when:
//! - it lacks a channel the engine needs (observed, and monitored once the SI response
//!   had them), after `[files].response_channels` renames recorder channels;
//! - a needed channel is not in metres (after conversion of known units to SI);
//! - its sample rate or its length differ from the drive's. A recorder started before
//!   the drive and stopped after it writes a longer record: with `[files].align` (a
//!   recorder channel holding a copy of one drive channel, the command as played, in
//!   any unit and offset; [`AlignConfig`]) the record is cut where that copy matches
//!   the drive best ([`twr_core::align`]), and refused when the copy is missing, no
//!   copy (correlation below [`MIN_ALIGN_CORRELATION`]; an inverted one is named), fits
//!   in two places ([`MIN_ALIGN_CONTRAST`]: the drive twice in one recording, or a drive
//!   that repeats itself), fits best at the record's first or last possible sample short
//!   of a copy's exactness (a recorder started late or stopped early), or the record is
//!   shorter than the drive. The recording is
//!   kept as given, the cut is in `offline.json` (`aligned`), and the engine's
//!   `response.csv` holds the cut record. The copy's lag beyond the whole-sample cut
//!   is measured at every cut; one that moves by more than [`MAX_SUBSAMPLE_SHIFT`] from
//!   the first response's (a recorder on a clock of its own), or that drifts within
//!   the play (a clock of another rate), is warned of, or with `align.resample` the
//!   response is read to the first one's timing and the controller's rate;
//! - a needed channel holds a non-finite value, or is clipped: a sample at or beyond
//!   `[files].full_scale` (SI) of that channel, an RPC III count at the 16-bit limit
//!   (|count| >= 32767), or a flat top of `[files].clip_run` (default 5) or more
//!   consecutive samples exactly at the channel's largest |value|;
//! - it is a duplicate: byte-identical to an accepted response, or with the same data;
//! - it is stale: last modified before the drive it should answer was written
//!   (override with [`NextOptions::ignore_time`]);
//! - the drive file awaiting a response was changed since twr wrote it;
//! - a needed channel is dead (every sample the same value, all zero included);
//! - it is a drive, not a response: an RPC III header with `TIME_TYPE = DRIVE`, or
//!   channels holding exactly the drive they should answer;
//! - it is not the rig's answer to its drive (an update's): on a channel, its
//!   correlation in the SI band with the response the identified FRF predicts for the
//!   drive is below [`MIN_PREDICTED_CORRELATION`] (another drive's response, shifted
//!   or reversed in time, channels swapped; see [`predicted_correlation`]), or its
//!   amplitude there is off the prediction's by more than [`MAX_GAIN_FACTOR`] (a unit
//!   slip: mm recorded as m, g as m/s^2);
//! - it is an identification response from which a DOF driven and observed in the
//!   same unit (or observed as its velocity or acceleration, the gain then divided by
//!   `2 pi f` or `(2 pi f)^2`) follows its drive, at the lowest lines of the SI band, by more than
//!   [`MAX_SI_SCALE_FACTOR`] or less than its inverse (a position-controlled rig gives
//!   about 1; a unit slip the ratio of the units), unless
//!   [`NextOptions::accept_si_scale`];
//! - the session's `config.toml` was edited since it was recorded in `offline.json`
//!   (the changed key is named; [`NextOptions::accept_config_change`] accepts it);
//! - a file of the session differs from the index in `offline.json` (edited,
//!   truncated, replaced or removed: `next` and `status` name it and say to restore
//!   it), or `offline.json` from its own seal, an update's `state.json` or `frf.json` is not one twr wrote (sessions of an
//!   older twr, without an index), or a `.step/COMMIT` is unreadable (the message says
//!   what to delete);
//! - the session has stopped.
//!
//! Refusals leave the folder unchanged (exit code 3 on the command line), and so does
//! a second command on a folder another one is writing ([`crate::session::SessionLock`]).
//!
//! # Atomicity
//!
//! [`init`] builds the folder beside its destination and renames it into place. Each
//! [`next`] writes every file of the step into `DIR/.step/`, then a `COMMIT` list, then
//! moves the files into place, removes those the list names for removal (an undo's),
//! moves `offline.json` (with the index of the step's files) last, and removes
//! `.step`. Every command first completes a committed step left by an interrupted one
//! (or discards an uncommitted one), so the folder is always either before or after a
//! whole step.
//!
//! # Code
//!
//! `files` (the `[files]` section, drive files for the rig), `state` (`offline.json`,
//! loading a folder), `commit` (the step protocol and recovery), `index` (checksums),
//! `checks` and `plausible` (what a response must pass), `init`, `next`, `status`,
//! `undo`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;
use twr_core::Signals;
use twr_formats::rpc3::{self, DataType, Rpc3Data, Rpc3WriteOptions};

use crate::engine::{Action, Engine, Progress, StopReason, TwrInverse, UpdateRecord};
use crate::ident::{FrfFile, SiReport};
use crate::recorded::{self, ConfigRecord};
use crate::run::check_si_limits;
use crate::session::{update_dir, RunConfig, SessionLock, Summary};
use crate::{io_err, IterError};

// One file per responsibility; the public items are this module's.
mod checks;
mod commit;
mod files;
pub(crate) mod index;
mod init;
mod next;
mod plausible;
mod state;
mod status;
mod undo;

use checks::*;
pub use checks::{
    lag_text, Alignment, MAX_SUBSAMPLE_SHIFT, MIN_ALIGN_CONTRAST, MIN_ALIGN_CORRELATION,
};
pub use commit::UNDO_DIR;
use commit::*;
pub use files::*;
pub use index::checksum;
pub use init::*;
pub use next::*;
pub use plausible::{
    derivative_note, low_frequency_scales, predicted_correlation, ChannelCorrelation, DofScale,
    MAX_GAIN_FACTOR, MAX_SI_SCALE_FACTOR, MIN_JUDGED_LEVEL, MIN_PREDICTED_CORRELATION,
};
pub use state::*;
pub use status::*;
pub use undo::*;

/// The cycle's state file in a session folder.
pub const STATE_FILE: &str = "offline.json";
/// Staging folder of a step in progress.
pub const STAGING: &str = ".step";
const COMMIT: &str = "COMMIT";
const FORMAT_VERSION: u32 = 1;

/// Why an offline step did not happen.
#[derive(Debug, Error)]
pub enum OfflineError {
    /// The response file was refused; the session folder is unchanged.
    #[error("{file}: refused: {reason} (the session is unchanged)")]
    Refused {
        /// The response file given.
        file: String,
        /// Why.
        reason: String,
    },
    /// The session itself cannot proceed (configuration, files, numerics).
    #[error(transparent)]
    Iter(#[from] IterError),
}

// Small helpers shared by the submodules.

/// FNV-1a 64 of bytes, hex (a fingerprint against accidents, not an adversary).
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}-{}", bytes.len())
}

fn data_fingerprint(s: &Signals, channels: &[String]) -> String {
    let mut bytes = Vec::new();
    for c in channels {
        if let Some(i) = s.index_of(c) {
            bytes.extend_from_slice(c.as_bytes());
            for v in s.channel(i) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
    }
    fingerprint(&bytes)
}

/// `v` as the pretty JSON every session file holds (`what`: the file, for the error).
pub(crate) fn json_bytes<T: Serialize>(v: &T, what: &str) -> Result<Vec<u8>, IterError> {
    serde_json::to_vec_pretty(v).map_err(|e| IterError::Io {
        path: what.into(),
        message: e.to_string(),
    })
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, IterError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, e))
}

/// `s` as the CSV text [`twr_formats::csv::write_csv`] writes.
pub(crate) fn csv_bytes(s: &Signals) -> Vec<u8> {
    let mut v = Vec::new();
    twr_formats::csv::write_csv_to(&mut v, s).expect("writing to memory");
    v
}

fn read_sig(path: &Path) -> Result<Signals, IterError> {
    twr_formats::read_signals(path, None).map_err(IterError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprints_differ_for_one_changed_byte() {
        assert_ne!(fingerprint(b"abc"), fingerprint(b"abd"));
        assert_eq!(fingerprint(b"abc"), fingerprint(b"abc"));
    }
}
