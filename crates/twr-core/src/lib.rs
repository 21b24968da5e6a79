//! Core numerics of twr: time histories, the rig interface, windows, Welch spectra,
//! FRF estimation (Welch H1/H2/Hv, and the best linear approximation from periodic
//! excitation), random drives and multisines, filters and error metrics.
//!
//! Pure numerics: nothing here reads or writes files or talks to a terminal.
//! Units are SI throughout (s, Hz, m, rad, N, Pa, V).

pub mod align;
pub mod bla;
pub mod durability;
pub mod excitation;
pub mod fftfilt;
pub mod fftplan;
pub mod filter;
pub mod frf;
pub mod kinematics;
pub mod linalg;
pub mod metrics;
pub mod noise;
pub mod rig;
pub mod signals;
pub mod spectra;
pub mod stats;
pub mod suggest;
#[cfg(test)]
mod testing;
pub mod window;

pub use rig::{Channel, Kinematics, Rig, RigDescription, RigError};
pub use signals::{rms, SignalError, Signals};
