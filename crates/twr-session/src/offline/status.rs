//! `twr session status`: the phase, the errors per update and the drive margins.

use serde::Serialize;
use std::path::Path;
use twr_core::Signals;
use twr_engine::engine::StopReason;
use twr_engine::ident::SiReport;
use twr_engine::limits::DriveLimits;
use twr_engine::UpdateRecord;

use super::commit::recover;
use super::state::{load, Loaded};
use super::undo::undoable;
use crate::error::SessionError;
use crate::layout::{update_dir, update_file, DRIVE_FILE, STATE_FILE, SUMMARY_FILE};
use crate::lock::SessionLock;
use crate::schema::{Accepted, PendingDrive, Play, Summary};
use crate::store::{read_json, read_sig};

/// Peak of a drive channel against its limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margin {
    /// Drive channel (engine name).
    pub channel: String,
    /// `displacement` (m), `velocity` (m/s) or `acceleration` (m/s^2).
    pub quantity: String,
    /// Peak |value|, SI.
    pub peak: f64,
    /// The limit, SI, if any.
    pub limit: Option<f64>,
    /// `1 - peak / limit` (fraction; negative: over the limit).
    pub margin: Option<f64>,
}

/// What [`status`] reports.
#[derive(Debug, Clone, Serialize)]
pub struct StatusReport {
    /// `identification`, `refinement`, `iteration` or `stopped`.
    pub phase: String,
    /// Strategy.
    pub strategy: String,
    /// The drive awaiting a response.
    pub awaiting: Option<PendingDrive>,
    /// Why it stopped.
    pub stop: Option<StopReason>,
    /// Update with the lowest combined error.
    pub best: Option<usize>,
    /// Every update played.
    pub history: Vec<UpdateRecord>,
    /// The SI report, once identified.
    pub si: Option<SiReport>,
    /// Margins of the drive awaiting a response (or of the last drive), per channel.
    pub margins: Vec<Margin>,
    /// The drive the margins are of (relative path).
    pub margins_of: Option<String>,
    /// Steps completed on opening (an interrupted step finished, or discarded).
    pub recovered: Option<String>,
    /// The play whose accepted response [`undo`] would take back.
    pub undoable: Option<Play>,
    /// Every response accepted, in order (with where each recording was cut, under
    /// `[files].align`).
    pub accepted: Vec<Accepted>,
}

fn peak(x: impl Iterator<Item = f64>) -> f64 {
    x.fold(0.0, |m, v| m.max(v.abs()))
}

/// Margins of a drive (SI) to the configured limits, per channel and quantity.
pub fn margins(drive: &Signals, limits: &DriveLimits) -> Vec<Margin> {
    let fs = drive.fs();
    let mut out = Vec::new();
    for (name, x) in drive.names().iter().zip(drive.data()) {
        let q = [
            ("displacement", limits.displacement, peak(x.iter().copied())),
            (
                "velocity",
                limits.velocity,
                peak(x.windows(2).map(|w| (w[1] - w[0]) * fs)),
            ),
            (
                "acceleration",
                limits.acceleration,
                peak(x.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]) * fs * fs)),
            ),
        ];
        for (quantity, limit, p) in q {
            out.push(Margin {
                channel: name.clone(),
                quantity: quantity.into(),
                peak: p,
                limit,
                margin: limit.map(|l| 1.0 - p / l),
            });
        }
    }
    out
}

/// The state of an offline session (completing an interrupted step first).
pub fn status(dir: &Path) -> Result<StatusReport, SessionError> {
    if !dir.join(STATE_FILE).is_file() {
        load(dir, false)?; // names what is missing
    }
    // An interrupted step is completed only when no other command is writing the
    // folder (status itself never waits for the lock).
    let (recovered, settled) = match SessionLock::acquire(dir) {
        Ok(_lock) => (recover(dir)?, true),
        Err(SessionError::Locked { holder, .. }) => (
            Some(format!(
                "a step is being written by {holder}; shown as before it (files not checked against the index)"
            )),
            false,
        ),
        Err(e) => return Err(e),
    };
    // A step being written changes files the index lists: checked when settled.
    let Loaded {
        cfg, state, change, ..
    } = load(dir, settled)?;
    let recovered = match change {
        Some(c) => Some(format!(
            "config.toml was changed since the session recorded it ({c}); `session next` refuses it until restored or accepted{}",
            recovered.map(|r| format!("; {r}")).unwrap_or_default()
        )),
        None => recovered,
    };
    let summary: Option<Summary> = match dir.join(SUMMARY_FILE) {
        p if p.is_file() => Some(read_json(&p)?),
        _ => None,
    };
    let margins_of = match &state.awaiting {
        Some(p) => Some(p.engine_file.clone()),
        None => {
            let mut last = None;
            let mut n = 1;
            while update_dir(dir, n).join(DRIVE_FILE).is_file() {
                last = Some(update_file(n, DRIVE_FILE));
                n += 1;
            }
            last
        }
    };
    let margins = match &margins_of {
        Some(f) => margins(&read_sig(&dir.join(f))?, &cfg.limits),
        None => Vec::new(),
    };
    Ok(StatusReport {
        phase: state.phase().into(),
        strategy: state.strategy.clone(),
        awaiting: state.awaiting.clone(),
        stop: state.stop.clone(),
        best: summary.as_ref().and_then(|s| s.best),
        history: summary
            .as_ref()
            .map(|s| s.history.clone())
            .unwrap_or_default(),
        si: summary.map(|s| s.si),
        margins,
        margins_of,
        recovered,
        undoable: undoable(dir, &state),
        accepted: state.accepted.clone(),
    })
}
