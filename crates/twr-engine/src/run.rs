//! The loop that plays the engine's drives on a rig: SI (and refinement), first drive,
//! updates until a stop. No file I/O here; an [`Observer`] sees every step (sessions
//! persist through it) and may interrupt.

use std::convert::Infallible;
use std::ops::ControlFlow;
use twr_core::frf::Frf;
use twr_core::{Rig, Signals};

use crate::engine::{Action, Engine, State, StopReason, TwrInverse};
use crate::error::EngineError;
use crate::ident::SiReport;
use crate::stepper::{Event, PlayId, Stepper};

/// Something that plays drives: a rig in process, a rig behind files or a command, a
/// Python callable. The player brings its own error type (as a `Sink` does in
/// ripgrep's searcher), so the engine never knows what playing involves; the loops
/// below return it, and it must take the engine's own errors.
pub trait Player {
    /// Why a play failed.
    type Error;
    /// Plays `drive` as play `id`, returning the response.
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, Self::Error>;
}

/// A [`Player`] over one [`Rig`] (the play id is ignored).
pub struct RigPlayer<'a>(pub &'a mut dyn Rig);

impl Player for RigPlayer<'_> {
    type Error = EngineError;
    fn play(&mut self, _id: PlayId, drive: &Signals) -> Result<Signals, EngineError> {
        Ok(self.0.play(drive)?)
    }
}

/// A [`Player`] from a closure; its error type is the closure's.
pub struct FnPlayer<F>(pub F);

impl<F, E> Player for FnPlayer<F>
where
    F: FnMut(PlayId, &Signals) -> Result<Signals, E>,
{
    type Error = E;
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, E> {
        (self.0)(id, drive)
    }
}

/// Sees every step of a run (a session persists through it) and may interrupt it.
/// Every method defaults to doing nothing. Its error type is its own (a session's
/// file errors, say); the run's player error must take it.
pub trait Observer {
    /// Why observing a step failed.
    type Error;
    /// An SI pass was played.
    fn si(
        &mut self,
        _pass: usize,
        _drive: &Signals,
        _response: &Signals,
    ) -> Result<(), Self::Error> {
        Ok(())
    }
    /// The FRF used for the iteration is known.
    fn identified(&mut self, _frf: &Frf, _report: &SiReport) -> Result<(), Self::Error> {
        Ok(())
    }
    /// `state` proposes `drive` (update `state.progress.update`), about to be played.
    fn proposed(&mut self, _state: &State, _drive: &Signals) -> Result<(), Self::Error> {
        Ok(())
    }
    /// The proposed drive was played; `response` is the rig's.
    fn played(&mut self, _state: &State, _response: &Signals) -> Result<(), Self::Error> {
        Ok(())
    }
    /// `state` has recorded the update just played (last of its history). Return
    /// `Break` to interrupt the run (it can be resumed).
    fn stepped(&mut self, _state: &State) -> Result<ControlFlow<()>, Self::Error> {
        Ok(ControlFlow::Continue(()))
    }
}

/// An observer that does nothing.
pub struct Quiet;

impl Observer for Quiet {
    type Error = Infallible;
}

/// Two observers of one error type, called in turn (the first's error wins); the run
/// breaks if either asks to. Used to add a progress display to a session's own
/// persistence.
pub struct Tee<'a, E>(
    pub &'a mut dyn Observer<Error = E>,
    pub &'a mut dyn Observer<Error = E>,
);

impl<E> Observer for Tee<'_, E> {
    type Error = E;
    fn si(&mut self, pass: usize, drive: &Signals, response: &Signals) -> Result<(), E> {
        self.0.si(pass, drive, response)?;
        self.1.si(pass, drive, response)
    }
    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), E> {
        self.0.identified(frf, report)?;
        self.1.identified(frf, report)
    }
    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), E> {
        self.0.proposed(state, drive)?;
        self.1.proposed(state, drive)
    }
    fn played(&mut self, state: &State, response: &Signals) -> Result<(), E> {
        self.0.played(state, response)?;
        self.1.played(state, response)
    }
    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, E> {
        let a = self.0.stepped(state)?;
        let b = self.1.stepped(state)?;
        Ok(if a.is_break() || b.is_break() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        })
    }
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The FRF the iteration used.
    pub frf: Frf,
    /// The SI report.
    pub report: SiReport,
    /// The final state (history, best update, stop reason).
    pub state: State,
    /// Response to the last played drive.
    pub last_response: Option<Signals>,
}

impl Outcome {
    /// Why it stopped.
    pub fn stop(&self) -> Option<&StopReason> {
        self.state.progress.stop.as_ref()
    }
}

/// Identification alone: SI run, FRF, optional refinement (the first part of [`run`]).
pub fn identify<P, O>(
    engine: &Engine,
    player: &mut P,
    obs: &mut O,
) -> Result<(Frf, SiReport), P::Error>
where
    P: Player + ?Sized,
    O: Observer + ?Sized,
    P::Error: From<EngineError> + From<O::Error>,
{
    let mut st = Stepper::new(engine.clone())?;
    while let Some((PlayId::Si { pass }, drive)) = st.pending() {
        let drive = drive.clone();
        let resp = player.play(PlayId::Si { pass }, &drive)?;
        obs.si(pass, &drive, &resp)?;
        if st.submit(resp)? == Event::Identified {
            break;
        }
    }
    match (st.frf(), st.report()) {
        (Some(f), Some(r)) => {
            obs.identified(f, r)?;
            Ok((f.clone(), r.clone()))
        }
        _ => Err(EngineError::OutOfOrder("the identification did not complete").into()),
    }
}

/// A whole run: identification, then the iteration until it stops.
pub fn run<P, O>(engine: &Engine, player: &mut P, obs: &mut O) -> Result<Outcome, P::Error>
where
    P: Player + ?Sized,
    O: Observer + ?Sized,
    P::Error: From<EngineError> + From<O::Error>,
{
    drive(Stepper::new(engine.clone())?, player, obs)
}

/// Continues an iteration from `state` and its pending `action` (`last_response`: the
/// response to the drive `state` holds, if any).
#[allow(clippy::too_many_arguments)]
pub fn iterate<P, O>(
    engine: &Engine,
    _inv: &TwrInverse,
    frf: Frf,
    report: SiReport,
    state: State,
    action: Action,
    last_response: Option<Signals>,
    player: &mut P,
    obs: &mut O,
) -> Result<Outcome, P::Error>
where
    P: Player + ?Sized,
    O: Observer + ?Sized,
    P::Error: From<EngineError> + From<O::Error>,
{
    let st = Stepper::resume(engine.clone(), frf, report, state, action, last_response)?;
    drive(st, player, obs)
}

/// Plays a stepper's drives on `player` until it stops (or the observer interrupts).
pub fn drive<P, O>(mut st: Stepper, player: &mut P, obs: &mut O) -> Result<Outcome, P::Error>
where
    P: Player + ?Sized,
    O: Observer + ?Sized,
    P::Error: From<EngineError> + From<O::Error>,
{
    while let Some((id, drive)) = st.pending() {
        let drive = drive.clone();
        if let (PlayId::Update(_), Some(state)) = (id, st.state()) {
            obs.proposed(state, &drive)?;
        }
        let resp = player.play(id, &drive)?;
        match (id, st.state()) {
            (PlayId::Si { pass }, _) => obs.si(pass, &drive, &resp)?,
            (PlayId::Update(_), Some(state)) => obs.played(state, &resp)?,
            (PlayId::Update(_), None) => {}
        }
        match st.submit(resp)? {
            Event::Refining => {}
            Event::Identified => {
                let (f, r) = (
                    st.frf().expect("identified"),
                    st.report().expect("identified"),
                );
                obs.identified(f, r)?;
            }
            Event::Updated => {
                let state = st.state().expect("an update has a state");
                if let ControlFlow::Break(()) = obs.stepped(state)? {
                    if !st.done() {
                        let s = st.state_mut().expect("an update has a state");
                        s.progress.stop = Some(StopReason::Interrupted);
                    }
                    return Ok(outcome(st)?);
                }
            }
        }
    }
    Ok(outcome(st)?)
}

fn outcome(st: Stepper) -> Result<Outcome, EngineError> {
    let last_response = st.last_response().cloned();
    match (st.frf(), st.report(), st.state()) {
        (Some(frf), Some(report), Some(state)) => Ok(Outcome {
            frf: frf.clone(),
            report: report.clone(),
            state: state.clone(),
            last_response,
        }),
        _ => Err(EngineError::OutOfOrder(
            "the run stopped before its first drive",
        )),
    }
}
