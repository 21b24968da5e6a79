//! A caller's player and observer, with their own error types, seen as a session's:
//! their errors converted into [`SessionError`].

use std::ops::ControlFlow;
use twr_core::frf::Frf;
use twr_core::Signals;
use twr_engine::engine::State;
use twr_engine::ident::SiReport;
use twr_engine::run::{Observer, Player};
use twr_engine::PlayId;

use crate::error::SessionError;

/// A player a session can play on: any [`Player`] whose error converts into a
/// [`SessionError`] (a rig's, the engine's, a session's own, or none).
pub trait SessionPlays: Player<Error: Into<SessionError>> {}

impl<P: Player<Error: Into<SessionError>> + ?Sized> SessionPlays for P {}

/// An observer a session can run beside its own persistence: any [`Observer`] whose
/// error converts into a [`SessionError`].
pub trait SessionObserves: Observer<Error: Into<SessionError>> {}

impl<O: Observer<Error: Into<SessionError>> + ?Sized> SessionObserves for O {}

/// A player whose errors are [`SessionError`]s.
pub(crate) struct SessionPlayer<'a, P: ?Sized>(pub(crate) &'a mut P);

impl<P: SessionPlays + ?Sized> Player for SessionPlayer<'_, P> {
    type Error = SessionError;
    fn play(&mut self, id: PlayId, drive: &Signals) -> Result<Signals, SessionError> {
        self.0.play(id, drive).map_err(Into::into)
    }
}

/// An observer whose errors are [`SessionError`]s.
pub(crate) struct SessionObserver<'a, O: ?Sized>(pub(crate) &'a mut O);

impl<O: SessionObserves + ?Sized> Observer for SessionObserver<'_, O> {
    type Error = SessionError;
    fn si(&mut self, pass: usize, drive: &Signals, response: &Signals) -> Result<(), SessionError> {
        self.0.si(pass, drive, response).map_err(Into::into)
    }
    fn identified(&mut self, frf: &Frf, report: &SiReport) -> Result<(), SessionError> {
        self.0.identified(frf, report).map_err(Into::into)
    }
    fn proposed(&mut self, state: &State, drive: &Signals) -> Result<(), SessionError> {
        self.0.proposed(state, drive).map_err(Into::into)
    }
    fn played(&mut self, state: &State, response: &Signals) -> Result<(), SessionError> {
        self.0.played(state, response).map_err(Into::into)
    }
    fn stepped(&mut self, state: &State) -> Result<ControlFlow<()>, SessionError> {
        self.0.stepped(state).map_err(Into::into)
    }
}
