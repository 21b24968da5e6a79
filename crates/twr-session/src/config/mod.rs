//! The configuration of a TWR session (`twr run CONFIG.toml`, `twr session init`): any
//! rig, as N drive channels and M >= N response channels, a control space, a strategy,
//! a target, identification, inverse, iteration and limits.
//!
//! Every key has a default; unknown keys are errors. Paths are relative to the file.
//!
//! ```toml
//! strategy = "two-stage"   # nonmodal | modal | modal-z | two-stage | modal-subset | staged
//!                          # | translations, or a table: [strategy] kind = "staged" ...
//! observe = "sensed"       # which of the rig's views TWR observes (virtual rigs: sensed | true)
//! seed = 1                 # seed of the SI noise (and of the virtual rig's noise)
//!
//! [rig]                    # the rig (read by the command line, not by the engine)
//! preset = "F"             # a virtual rig, or `file = "rig.toml"`; physics = "lab"; noise = true
//!
//! [space]                  # the control space; defaults from the rig when it describes itself
//! kind = "pair"            # identity | pair | cube6 | four-poster | matrix
//! drives = ["a1", "a2"]    # the rig's drive channels
//! responses = ["a1", "a2"] # the response channels the DOFs are computed from
//! # matrix: dofs = [...], drive_dofs = [...], t = [[...]], drive_map = [[...]], units = [...]
//! weights = { Z = 1.0 }    # per response DOF, in the least-squares inverse
//! bands = { Z = [0.5, 50.0] }   # per response DOF, Hz
//! normalise = { P = "Z" }  # a DOF's relative error by another DOF's target rms
//! monitors = { true = ["a1_true", "a2_true"] }   # the same space on other channels
//!
//! [target]                 # neither builtin nor file: the built-in road
//! builtin = "road"         # sine | road; or `file = "target.csv"`
//! channels = { Z = "vertical" }   # DOF (or response channel) <- file column
//! seed = 7                 # seed of the synthetic road
//!
//! [si]                     # see twr_engine::ident::SiConfig
//! [inverse]                # see twr_engine::inverse::InverseConfig
//! [iteration]              # see twr_engine::engine::IterConfig
//! [limits]                 # see twr_engine::limits::DriveLimits
//! [files]                  # offline sessions: see FilesConfig
//! ```
//!
//! A target file's channels are the space's DOFs (those it lacks get a zero target: the
//! paper's zero rotation target; an all-zero column that is not a DOF is ignored) or
//! every response channel of the space (turned into DOFs by `t`). Each channel's unit
//! (after the reader's conversion to SI) must be its DOF's; a column without a unit is
//! taken as given in the DOF's unit.

//!
//! Code: [`schema`] (the types, one per section), [`space`] (resolving the control
//! space and mapping the target onto it), [`validate`] (the ranges), [`load`] (reading
//! a file, the target, the engine), [`files`] (`[files]`), [`change`] (a configuration
//! as a session recorded it, and the changes since).

pub mod change;
pub mod files;
pub mod load;
pub mod schema;
pub mod space;
pub mod validate;

#[cfg(test)]
mod tests;

pub use change::{config_change, refuse_unless_accepted, rig_file_text, ConfigRecord};
pub use files::{AlignConfig, FilesConfig, RpcData};
pub use load::{check_pairs, config_from_str, load_config, Prepared};
pub use schema::{GeometrySpec, RigSpec, RunConfig, SpaceKind, SpaceSpec, TargetSpec};
pub use space::{target_in_space, ResolvedSpace};
pub use validate::validate_target;
