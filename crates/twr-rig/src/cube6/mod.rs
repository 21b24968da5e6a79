//! The virtual 6-DOF CUBE of `MODEL.md` ("6-DOF extension") as a [`twr_core::Rig`]:
//! six actuators in three pairs (layout, Jacobian and pair-coordinate transform from
//! `twr_core::kinematics`), the rigid table about O with its CG and inertia, a rigid
//! payload or the quarter-car specimen, per-actuator Merritt hydraulics, two-stage
//! valves and LVDTs as on the 2-DOF table, hydrostatic-bearing cross-coupling, and the
//! digital modal PID per DOF at 10 kHz with one sample of delay, in pair coordinates.
//! Parameters, channels and every estimate: `CUBE6.md`.

pub mod analysis;
pub mod model;
pub mod params;
pub mod sim;

pub use analysis::{info, Cube6Derived, Cube6Info, Cube6SquareWave, DofTuning};
pub use params::{
    Cube6Error, Cube6Params, MassProperties, Payload, QuarterCar, RigidPayload, PRESETS,
};
pub use sim::{observed_channels, Cube6Rig, ACCELEROMETERS, QC_CHANNELS, STREAMS_PER_PLAY};
