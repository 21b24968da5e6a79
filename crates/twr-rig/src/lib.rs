//! The virtual rigs of twr as [`twr_core::Rig`]s: the 2-DOF (Z, pitch) servo-hydraulic
//! table of `MODEL.md` (rigid table about its CG, Merritt oil-column hydraulics with
//! leakage, two-stage voice-coil valves with their spool loops and dither, LVDTs with
//! calibration error and noise, hydraulic flow noise, and the digital modal PID at
//! 10 kHz with one sample of computation delay), the 6-DOF CUBE, and linear
//! state-space rigs from a file.
//!
//! - [`table`]: the 2-DOF table. [`RigParams`]: every parameter (SI units), the
//!   paper's presets (`B`, `C`, `D`, `E`, `E-prime`, `F`), validation and TOML rig
//!   files (schema: `RIG_FILE.md`); [`VirtualRig`]: the simulation (drive channels
//!   [`DRIVE_CHANNELS`], response channels [`OBSERVED_CHANNELS`]); [`ValveTestRig`]:
//!   the valve test mode (valve commands in, spool positions out, actuators held), for
//!   span and valve-dynamics matching; [`rig_info`], [`oil_column_modes`],
//!   [`closed_loop_poles`], [`square_wave_test`]: analysis and the tuning aid of paper
//!   section 3.6.
//! - [`cube6`]: the virtual 6-DOF CUBE (`CUBE6.md`), [`Cube6Rig`].
//! - [`statespace`]: a linear state-space rig from a file (`STATESPACE.md`), with
//!   its exact FRF ([`StateSpaceRig::frf`]).
//! - [`anyrig`]: a reproducible family of random state-space rigs from a seed
//!   ([`AnyRigSpec`]), the two rigs of issue 26 and the case list of
//!   `twr study anyrig` ([`anyrig_cases`]).
//! - [`spec`]: the one loader of every virtual rig (presets and rig files of every
//!   kind), [`RigModel`]; [`describe`]: what each rig tells the iteration.
//!
//! What the rigs share (hydraulics, controller, acquisition, modes and poles, the
//! square-wave test, range checks, noise streams) has one home in a private module
//! that imports none of them; the README draws the modules and what each may import.

pub mod anyrig;
pub mod cube6;
pub mod describe;
mod shared;
pub mod spec;
pub mod statespace;
pub mod table;

/// The table's analysis, where `twr_rig::analysis::rig_info` has always been.
pub use table::analysis;

pub use anyrig::{
    anyrig_case, anyrig_case_ids, anyrig_cases, AnyRigCase, AnyRigError, AnyRigSpec, ModalModel,
};
pub use cube6::{Cube6Params, Cube6Rig};
pub use describe::{cube6_description, table_description, table_description_observing};
pub use shared::controller::PidGains;
pub use shared::modal::{is_stable, Mode, Pole};
pub use shared::square_wave::SquareWaveOptions;
pub use shared::streams::MAX_PLAY;
pub use spec::{preset_names, Overrides, RigModel, RigReport, SimRig, SpecError};
pub use statespace::{StateSpaceRig, StateSpaceSpec};
pub use table::analysis::{
    rig_info, square_wave_test, Derived, LoopTuning, ModalLoop, RigInfo, SquareWaveReport,
};
pub use table::params::{
    cleanliness_code6, preset_label, ControllerSettings, Integrator, Observes, Physics,
    RigParamError, RigParams, DEFAULT_HYDRAULIC_NOISE, LAB_PAYLOAD_KG, LAB_RATED_FLOW,
    PHYSICS_NAMES, PRESETS,
};
pub use table::sim::{
    VirtualRig, DRIVE_CHANNELS, NOBS, N_OBSERVED, OBSERVED_CHANNELS, OBSERVED_UNITS,
    STREAMS_PER_PLAY,
};
pub use table::stability::{closed_loop_poles, oil_column_modes};
pub use table::valve_test::{ValveTestRig, VALVE_DRIVE_CHANNELS, VALVE_OBSERVED_CHANNELS};

/// The virtual rig a configuration without `[rig] preset` or `file` plays on: the
/// paper's condition F (the CLI's and the Python package's default).
pub const DEFAULT_PRESET: &str = "F";
