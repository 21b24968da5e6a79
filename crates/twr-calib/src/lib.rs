//! Calibration and tuning of a servo-hydraulic table (paper section 3), automated.
//!
//! Every procedure works on a [`Table`]: it may read and change the controller's
//! settings ([`twr_rig::ControllerSettings`]) and play drives through the table's
//! measurement interfaces (the closed position loop with an external pose reference,
//! the valve test mode); it never reads the table's physics, so it would work the same
//! on a real table offering the same channels.
//!
//! - [`span`]: valve span matching (3.2);
//! - [`valve`]: valve dynamics matching (3.3) with the valve loop's square-wave check;
//! - [`lvdt`]: LVDT calibration against the external reference (3.4);
//! - [`offset`]: CG / force-centre offset removal (3.5);
//! - [`pid`]: square-wave PID tuning of the modal loops (3.6);
//! - [`all`]: the procedures in the paper's order.
//!
//! The calibration study (TWR before and after) and the hydraulic environment study
//! (3.1) compose these procedures with the TWR engine: crate `twr-study`.

pub mod all;
pub mod lvdt;
pub mod offset;
pub mod pid;
pub mod span;
pub mod table;
pub mod util;
pub mod valve;

pub use table::{Table, VirtualTable};

use thiserror::Error;
use twr_core::RigError;

/// Why a procedure failed or refused.
#[derive(Debug, Error)]
pub enum CalibError {
    /// The table refused a drive or a setting.
    #[error("rig: {0}")]
    Rig(#[from] RigError),
    /// A setting was refused, with the reason.
    #[error("setting `{setting}` = {value} refused: {reason}")]
    Refused {
        /// The setting.
        setting: String,
        /// Its value.
        value: String,
        /// Why.
        reason: String,
    },
    /// A measurement could not be evaluated.
    #[error("measurement: {0}")]
    Measurement(String),
}

impl CalibError {
    /// A refusal from the rig's parameter validation.
    pub fn from_params(e: twr_rig::RigParamError) -> CalibError {
        match e {
            twr_rig::RigParamError::Invalid {
                key, value, reason, ..
            } => CalibError::Refused {
                setting: key,
                value,
                reason,
            },
            other => CalibError::Measurement(other.to_string()),
        }
    }
}
