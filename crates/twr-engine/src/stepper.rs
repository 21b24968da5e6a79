//! The whole TWR procedure as a state machine driven from outside: ask for the drive to
//! play, play it on any rig (in process, through files, from Python), submit the
//! response, until done. Identification (and its second pass), the first drive and
//! every update follow the same [`Engine`] calls as [`crate::run::run`], which is this
//! machine driven by a [`crate::run::Player`].

use twr_core::frf::Frf;
use twr_core::Signals;

use crate::engine::{Action, Engine, State, StopReason, TwrInverse};
use crate::error::EngineError;
use crate::ident::SiReport;
use crate::record::UpdateRecord;

/// Which play this is: the rig may use it (e.g. a virtual rig seeds its noise from it,
/// so a resumed session meets the same noise as an uninterrupted one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlayId {
    /// Identification run `pass` (0; 1 for a second pass: the paper's refinement or the
    /// level-true SI's pass raised toward the first model's drive).
    Si {
        /// Pass number.
        pass: usize,
    },
    /// Drive update `n` (1 = first drive).
    Update(usize),
}

impl PlayId {
    /// A distinct number per play (SI passes 0, 1; update n is 100 + n).
    pub fn index(self) -> u64 {
        match self {
            PlayId::Si { pass } => pass as u64,
            PlayId::Update(n) => 100 + n as u64,
        }
    }
}

/// SI drives are checked against the drive limits too: one over a limit is refused,
/// not played (lower `si.level`; a refusal, as any drive over its limits). Shared by
/// in-process runs and offline sessions.
pub fn check_si_limits(engine: &Engine, drive: &Signals) -> Result<(), EngineError> {
    let violations = engine.config().limits.check(drive);
    if violations.is_empty() {
        return Ok(());
    }
    Err(EngineError::SiOverLimits { violations })
}

/// What a submitted response led to.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// An identification pass was taken; a second pass (the paper's refinement or the
    /// level-true SI's) is next.
    Refining,
    /// The identification is complete: the FRF and its report are known (the first drive
    /// is pending, unless the schedule is empty).
    Identified,
    /// An update was recorded (the last of the history).
    Updated,
}

/// The TWR procedure for one engine, step by step.
#[derive(Debug, Clone)]
pub struct Stepper {
    engine: Engine,
    pending: Option<(PlayId, Signals)>,
    frf: Option<Frf>,
    report: Option<SiReport>,
    inverse: Option<TwrInverse>,
    state: Option<State>,
    stop: Option<StopReason>,
    last_response: Option<Signals>,
}

impl Stepper {
    /// A new procedure: the identification drive is pending (checked against the drive
    /// limits: one over a limit is refused, not played).
    pub fn new(engine: Engine) -> Result<Self, EngineError> {
        let drive = engine.si_drive()?;
        check_si_limits(&engine, &drive)?;
        Ok(Self {
            engine,
            pending: Some((PlayId::Si { pass: 0 }, drive)),
            frf: None,
            report: None,
            inverse: None,
            state: None,
            stop: None,
            last_response: None,
        })
    }

    /// A procedure resumed after its identification, from `state` and its pending
    /// `action` (`last_response`: the response to the drive `state` holds, if any).
    pub fn resume(
        engine: Engine,
        frf: Frf,
        report: SiReport,
        state: State,
        action: Action,
        last_response: Option<Signals>,
    ) -> Result<Self, EngineError> {
        let inverse = engine.inverse_for(&frf, &report)?;
        let mut s = Self {
            engine,
            pending: None,
            frf: Some(frf),
            report: Some(report),
            inverse: Some(inverse),
            state: Some(state),
            stop: None,
            last_response,
        };
        s.take(action);
        Ok(s)
    }

    fn take(&mut self, action: Action) {
        match action {
            Action::Play { update, drive } => {
                self.pending = Some((PlayId::Update(update), drive));
            }
            Action::Stop(r) => {
                self.pending = None;
                self.stop = Some(r);
            }
        }
    }

    /// The drive awaiting its response, with which play it is; `None` once done.
    pub fn pending(&self) -> Option<(PlayId, &Signals)> {
        self.pending.as_ref().map(|(id, d)| (*id, d))
    }

    /// True once the procedure has stopped.
    pub fn done(&self) -> bool {
        self.pending.is_none()
    }

    /// The engine.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The FRF used for the iteration, once identified.
    pub fn frf(&self) -> Option<&Frf> {
        self.frf.as_ref()
    }

    /// The identification report, once identified.
    pub fn report(&self) -> Option<&SiReport> {
        self.report.as_ref()
    }

    /// The iteration state (from the first drive on).
    pub fn state(&self) -> Option<&State> {
        self.state.as_ref()
    }

    /// The state, mutably (to mark an interruption).
    pub fn state_mut(&mut self) -> Option<&mut State> {
        self.state.as_mut()
    }

    /// Every update's record so far.
    pub fn history(&self) -> &[UpdateRecord] {
        self.state.as_ref().map_or(&[], |s| &s.progress.history)
    }

    /// Why it stopped, once it has.
    pub fn stop(&self) -> Option<&StopReason> {
        self.stop.as_ref()
    }

    /// The response to the last played drive.
    pub fn last_response(&self) -> Option<&Signals> {
        self.last_response.as_ref()
    }

    /// Takes the response to the pending drive and moves on.
    pub fn submit(&mut self, response: Signals) -> Result<Event, EngineError> {
        let Some((id, drive)) = self.pending.take() else {
            return Err(EngineError::OutOfOrder(
                "no drive awaits a response: the procedure has stopped",
            ));
        };
        let out = self.advance(id, &drive, &response);
        if out.is_err() {
            // Nothing was taken: the same drive still awaits its response.
            self.pending = Some((id, drive));
        } else {
            self.last_response = Some(response);
        }
        out
    }

    fn advance(
        &mut self,
        id: PlayId,
        drive: &Signals,
        response: &Signals,
    ) -> Result<Event, EngineError> {
        let e = &self.engine;
        match id {
            PlayId::Si { pass } => {
                let (frf, rep) = e.identify(drive, response)?;
                let inv = e.inverse_for(&frf, &rep)?;
                if pass == 0 {
                    if let Some(d) = e.second_si_drive(&inv)? {
                        check_si_limits(e, &d)?;
                        self.pending = Some((PlayId::Si { pass: 1 }, d));
                        return Ok(Event::Refining);
                    }
                }
                let (state, action) = e.start(&inv)?;
                self.frf = Some(frf);
                self.report = Some(rep);
                self.inverse = Some(inv);
                self.state = Some(state);
                self.take(action);
                Ok(Event::Identified)
            }
            PlayId::Update(_) => {
                let (inv, state) = match (&self.inverse, &self.state) {
                    (Some(i), Some(s)) => (i, s),
                    _ => {
                        return Err(EngineError::OutOfOrder(
                            "an update was pending before the identification",
                        ))
                    }
                };
                let (s, a) = e.step(inv, state, response)?;
                self.state = Some(s);
                self.take(a);
                Ok(Event::Updated)
            }
        }
    }
}
