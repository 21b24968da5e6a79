//! The virtual 2-DOF (Z, pitch) servo-hydraulic table of `MODEL.md`: its parameters
//! and rig files, its plant, the simulation that plays it as a [`twr_core::Rig`], the
//! valve test mode, and the analysis behind `twr rig info`.

pub mod analysis;
pub mod model;
pub mod params;
mod plant;
pub mod sim;
pub mod stability;
pub mod valve_test;
