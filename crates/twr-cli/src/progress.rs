//! Progress display: spinners and bars on stderr, only when it is a terminal and
//! `--quiet` is not given; every step is also logged through `tracing` (`-v`,
//! `RUST_LOG=info`), so a run in a pipeline or CI leaves a readable trace.

use std::convert::Infallible;
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};
use twr_core::frf::Frf;
use twr_core::Signals;
use twr_engine::engine::State;
use twr_engine::ident::SiReport;
use twr_engine::run::Observer;

use crate::common::quiet;
use crate::interrupt::interrupted;

/// Whether progress should be drawn: stderr is a terminal and not `--quiet`.
pub fn visible() -> bool {
    !quiet() && std::io::stderr().is_terminal()
}

/// A spinner with a message and the elapsed time (hidden when not [`visible`]).
pub fn spinner() -> ProgressBar {
    if !visible() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new_spinner();
    pb.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .expect("a valid template"),
    );
    pb.enable_steady_tick(Duration::from_millis(120));
    pb
}

/// A bar of `len` steps (hidden when not [`visible`]).
pub fn bar(len: u64, what: &str) -> ProgressBar {
    if !visible() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{what} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {{msg}}"
        ))
        .expect("a valid template"),
    );
    pb
}

/// Shows a TWR run's phase and the error of each update as it happens.
pub struct SessionProgress {
    pb: ProgressBar,
}

impl SessionProgress {
    pub fn new() -> Self {
        let pb = spinner();
        pb.set_message("identification");
        Self { pb }
    }

    /// Removes the spinner (the caller prints the final table).
    pub fn finish(self) {
        self.pb.finish_and_clear();
    }
}

impl Observer for SessionProgress {
    type Error = Infallible;

    fn si(&mut self, pass: usize, _drive: &Signals, _response: &Signals) -> Result<(), Infallible> {
        tracing::info!(pass, "identification drive played");
        self.pb
            .set_message(format!("identification: pass {} played", pass + 1));
        Ok(())
    }

    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), Infallible> {
        tracing::info!(
            lines = frf.n_lines(),
            averages = frf.averages,
            warnings = report.warnings.len(),
            "FRF identified"
        );
        for w in &report.warnings {
            tracing::warn!("identification: {w}");
        }
        self.pb.set_message("identified; first drive");
        Ok(())
    }

    fn proposed(&mut self, state: &State, _drive: &Signals) -> Result<(), Infallible> {
        self.pb
            .set_message(format!("playing update {}", state.progress.update));
        Ok(())
    }

    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, Infallible> {
        if let Some(r) = state.progress.history.last() {
            let errs: Vec<String> = r
                .errors
                .iter()
                .map(|(k, v)| format!("{k} {:.3} %", 100.0 * v))
                .collect();
            tracing::info!(update = r.number, updated = ?r.updated, errors = %errs.join(", "), "update played");
            self.pb
                .set_message(format!("update {}: {}", r.number, errs.join(", ")));
        }
        if interrupted() {
            return Ok(ControlFlow::Break(()));
        }
        Ok(ControlFlow::Continue(()))
    }
}
