//! The observer that persists a `twr run` as it proceeds: every file of a step
//! written atomically and recorded in the folder's index, the index saved after each
//! step, the summary after each update.

use serde::Serialize;
use std::ops::ControlFlow;
use std::path::Path;
use twr_core::frf::Frf;
use twr_core::Signals;
use twr_engine::engine::{Engine, State};
use twr_engine::ident::SiReport;
use twr_engine::run::Observer;

use crate::error::SessionError;
use crate::layout::{
    si_suffix, update_dir, update_file, DRIVE_DOFS_FILE, DRIVE_FILE, FRF_FILE, METRICS_FILE,
    RESPONSE_FILE, SI_DIR, SI_REPORT_FILE, SUMMARY_FILE, TRACKED_FILE, UPDATE_STATE_FILE,
};
use crate::schema::{FrfFile, RunIndex, Summary};
use crate::store::{csv_bytes, json_bytes, mkdir, write_atomic, write_json};

/// Writes the session files as the run proceeds.
pub(crate) struct Writer<'a> {
    pub(crate) dir: &'a Path,
    pub(crate) engine: &'a Engine,
    pub(crate) strategy: String,
    pub(crate) report: Option<SiReport>,
    pub(crate) stop_after: Option<usize>,
    /// The folder's index (`None`: a folder of an older twr, resumed without one).
    pub(crate) index: Option<RunIndex>,
}

impl Writer<'_> {
    /// Writes `s` as CSV to `rel` (relative to the folder) and records it in the index.
    fn put_sig(&mut self, rel: &str, s: &Signals) -> Result<(), SessionError> {
        self.put(rel, &csv_bytes(s))
    }

    /// Writes `v` as JSON to `rel` and records it in the index.
    fn put_json<T: Serialize>(&mut self, rel: &str, v: &T) -> Result<(), SessionError> {
        self.put(rel, &json_bytes(v, rel)?)
    }

    fn put(&mut self, rel: &str, bytes: &[u8]) -> Result<(), SessionError> {
        write_atomic(&self.dir.join(rel), bytes)?;
        if let Some(ix) = &mut self.index {
            ix.record(rel, bytes);
        }
        Ok(())
    }

    /// Writes the index with the files put since it was last written.
    fn save_index(&mut self) -> Result<(), SessionError> {
        match &mut self.index {
            Some(ix) => ix.save(self.dir),
            None => Ok(()),
        }
    }

    /// Writes `summary.json` of `state` and returns it.
    pub(crate) fn summary(&self, state: &State) -> Result<Summary, SessionError> {
        let report = self
            .report
            .as_ref()
            .expect("identified before the first update");
        let s = Summary::new(&self.strategy, report, &state.progress);
        write_json(&self.dir.join(SUMMARY_FILE), &s)?;
        Ok(s)
    }
}

impl Observer for Writer<'_> {
    type Error = SessionError;

    fn si(&mut self, pass: usize, drive: &Signals, response: &Signals) -> Result<(), SessionError> {
        mkdir(&self.dir.join(SI_DIR))?;
        let sfx = si_suffix(pass);
        self.put_sig(&format!("{SI_DIR}/drive{sfx}.csv"), drive)?;
        self.put_sig(&format!("{SI_DIR}/response{sfx}.csv"), response)?;
        self.save_index()
    }

    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), SessionError> {
        self.put_json(SI_REPORT_FILE, report)?;
        self.put_json(FRF_FILE, &FrfFile::from_frf(frf))?;
        self.report = Some(report.clone());
        self.save_index()
    }

    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), SessionError> {
        let n = state.progress.update;
        let d = update_dir(self.dir, n);
        mkdir(&d)?;
        // A leftover response of an interrupted earlier attempt is stale.
        if let Some(ix) = &mut self.index {
            let stale = update_file(n, RESPONSE_FILE);
            ix.forget(self.dir, |k| k == stale)?;
        }
        let _ = std::fs::remove_file(d.join(RESPONSE_FILE));
        self.put_sig(&update_file(n, DRIVE_FILE), drive)?;
        let dofs = self.engine.drive_dof_signals(&state.drive)?;
        self.put_sig(&update_file(n, DRIVE_DOFS_FILE), &dofs)?;
        if let Some(t) = self.engine.tracked_signals(state)? {
            self.put_sig(&update_file(n, TRACKED_FILE), &t)?;
        }
        self.put_json(&update_file(n, UPDATE_STATE_FILE), &state.progress)?;
        self.save_index()
    }

    fn played(&mut self, state: &State, response: &Signals) -> Result<(), SessionError> {
        self.put_sig(&update_file(state.progress.update, RESPONSE_FILE), response)?;
        self.save_index()
    }

    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, SessionError> {
        let rec = state
            .progress
            .history
            .last()
            .expect("a step records its update");
        self.put_json(&update_file(rec.number, METRICS_FILE), rec)?;
        self.save_index()?;
        self.summary(state)?;
        Ok(match self.stop_after {
            Some(k) if rec.number >= k => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        })
    }
}
