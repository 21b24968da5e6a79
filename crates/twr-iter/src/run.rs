//! The loop that plays the engine's drives on a rig: SI (and refinement), first drive,
//! updates until a stop. No file I/O here; an [`Observer`] sees every step (sessions
//! persist through it) and may interrupt.

use std::ops::ControlFlow;
use twr_core::frf::Frf;
use twr_core::{Rig, Signals};

use crate::engine::{Action, Engine, State, StopReason, TwrInverse};
use crate::ident::SiReport;
use crate::stepper::{Event, Stepper};
use crate::IterError;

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

/// Something that plays drives.
pub trait Player {
    /// Plays `drive` as play `id`, returning the response.
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, IterError>;
}

/// A [`Player`] over one [`Rig`] (the play id is ignored).
pub struct RigPlayer<'a>(pub &'a mut dyn Rig);

impl Player for RigPlayer<'_> {
    fn play(&mut self, _id: PlayId, drive: &Signals) -> Result<Signals, IterError> {
        Ok(self.0.play(drive)?)
    }
}

/// A [`Player`] from a closure.
pub struct FnPlayer<F>(pub F);

impl<F: FnMut(PlayId, &Signals) -> Result<Signals, IterError>> Player for FnPlayer<F> {
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, IterError> {
        (self.0)(id, drive)
    }
}

/// Sees every step of a run. Every method defaults to doing nothing.
pub trait Observer {
    /// An SI pass was played.
    fn si(&mut self, _pass: usize, _drive: &Signals, _response: &Signals) -> Result<(), IterError> {
        Ok(())
    }
    /// The FRF used for the iteration is known.
    fn identified(&mut self, _frf: &Frf, _report: &SiReport) -> Result<(), IterError> {
        Ok(())
    }
    /// `state` proposes `drive` (update `state.progress.update`), about to be played.
    fn proposed(&mut self, _state: &State, _drive: &Signals) -> Result<(), IterError> {
        Ok(())
    }
    /// The proposed drive was played; `response` is the rig's.
    fn played(&mut self, _state: &State, _response: &Signals) -> Result<(), IterError> {
        Ok(())
    }
    /// `state` has recorded the update just played (last of its history). Return
    /// `Break` to interrupt the run (it can be resumed).
    fn stepped(&mut self, _state: &State) -> Result<ControlFlow<()>, IterError> {
        Ok(ControlFlow::Continue(()))
    }
}

/// An observer that does nothing.
pub struct Quiet;
impl Observer for Quiet {}

/// Two observers, called in turn (the first's error wins); the run breaks if either
/// asks to. Used to add a progress display to a session's own persistence.
pub struct Tee<'a>(pub &'a mut dyn Observer, pub &'a mut dyn Observer);

impl Observer for Tee<'_> {
    fn si(&mut self, pass: usize, drive: &Signals, response: &Signals) -> Result<(), IterError> {
        self.0.si(pass, drive, response)?;
        self.1.si(pass, drive, response)
    }
    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), IterError> {
        self.0.identified(frf, report)?;
        self.1.identified(frf, report)
    }
    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), IterError> {
        self.0.proposed(state, drive)?;
        self.1.proposed(state, drive)
    }
    fn played(&mut self, state: &State, response: &Signals) -> Result<(), IterError> {
        self.0.played(state, response)?;
        self.1.played(state, response)
    }
    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, IterError> {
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

/// SI drives are checked against the drive limits too: one over a limit is refused,
/// not played (lower `si.level`; a refusal, as any drive over its limits). Shared by
/// in-process runs and offline sessions.
pub fn check_si_limits(engine: &Engine, drive: &Signals) -> Result<(), IterError> {
    let v = engine.config().limits.check(drive);
    if v.is_empty() {
        return Ok(());
    }
    let list: Vec<String> = v.iter().map(|v| v.to_string()).collect();
    Err(IterError::Refused(format!(
        "the SI drive was not played: {} (lower si.level or raise the limits)",
        list.join("; ")
    )))
}

/// Identification alone: SI run, FRF, optional refinement (the first part of [`run`]).
pub fn identify(
    engine: &Engine,
    player: &mut dyn Player,
    obs: &mut dyn Observer,
) -> Result<(Frf, SiReport), IterError> {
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
        _ => Err(IterError::Config(
            "the identification did not complete".into(),
        )),
    }
}

/// A whole run: identification, then the iteration until it stops.
pub fn run(
    engine: &Engine,
    player: &mut dyn Player,
    obs: &mut dyn Observer,
) -> Result<Outcome, IterError> {
    drive(Stepper::new(engine.clone())?, player, obs)
}

/// Continues an iteration from `state` and its pending `action` (`last_response`: the
/// response to the drive `state` holds, if any).
#[allow(clippy::too_many_arguments)]
pub fn iterate(
    engine: &Engine,
    _inv: &TwrInverse,
    frf: Frf,
    report: SiReport,
    state: State,
    action: Action,
    last_response: Option<Signals>,
    player: &mut dyn Player,
    obs: &mut dyn Observer,
) -> Result<Outcome, IterError> {
    let st = Stepper::resume(engine.clone(), frf, report, state, action, last_response)?;
    drive(st, player, obs)
}

/// Plays a stepper's drives on `player` until it stops (or the observer interrupts).
pub fn drive(
    mut st: Stepper,
    player: &mut dyn Player,
    obs: &mut dyn Observer,
) -> Result<Outcome, IterError> {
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
                    return outcome(st);
                }
            }
        }
    }
    outcome(st)
}

fn outcome(st: Stepper) -> Result<Outcome, IterError> {
    let last_response = st.last_response().cloned();
    match (st.frf(), st.report(), st.state()) {
        (Some(frf), Some(report), Some(state)) => Ok(Outcome {
            frf: frf.clone(),
            report: report.clone(),
            state: state.clone(),
            last_response,
        }),
        _ => Err(IterError::Config(
            "the run stopped before its first drive".into(),
        )),
    }
}
