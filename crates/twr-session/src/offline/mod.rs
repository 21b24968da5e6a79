//! Offline iteration through files: the session of [`crate::run`] as a state machine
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
//! The layout of [`crate::layout`] (so that `twr report` reads offline sessions too),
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
//!                              file above with its SHA-256 (see
//!                              [`crate::integrity::checksum`])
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
//!   any unit and offset; [`crate::config::AlignConfig`]) the record is cut where that copy matches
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
//! a second command on a folder another one is writing ([`crate::lock::SessionLock`]).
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
//! `drive_files` (the drive files for the rig), `state` (loading a folder), `commit`
//! (the step protocol and recovery), `checks` (what a response file must pass, with
//! the engine's [`twr_engine::checks`]), `init`, `next`, `status`, `undo`. The files'
//! types are [`crate::schema`]'s, their checksums [`crate::integrity`]'s.

mod checks;
mod commit;
mod drive_files;
mod init;
mod next;
mod state;
mod status;
mod undo;

#[cfg(feature = "fault-injection")]
pub use commit::FailPoint;
pub use commit::{recover, Hook};
pub use init::{init, init_from_file, Started};
pub use next::{next, response_correlation, NextOptions, NextOutcome};
pub use state::read_state;
pub use status::{margins, status, Margin, StatusReport};
pub use twr_engine::checks::align::{
    lag_text, MAX_SUBSAMPLE_SHIFT, MIN_ALIGN_CONTRAST, MIN_ALIGN_CORRELATION,
};
pub use twr_engine::checks::plausible::{
    derivative_note, low_frequency_scales, predicted_correlation, ChannelCorrelation, DofScale,
    MAX_GAIN_FACTOR, MAX_SI_SCALE_FACTOR, MIN_JUDGED_LEVEL, MIN_PREDICTED_CORRELATION,
};
pub use undo::{undo, undoable, UndoOptions, UndoOutcome};

/// The layout version of `offline.json` this twr writes. Version 1 (an earlier twr)
/// fingerprinted files with FNV-1a; it is read and its fingerprints replaced by the
/// SHA-256 of the same files ([`state::migrate`]).
pub const FORMAT_VERSION: u32 = 2;
