//! What the procedures see of a table: its tunable settings and its measurement
//! interfaces (the closed position loop with the external reference, and the valve
//! test mode). Nothing else: the procedures never read the table's physics.

use crate::CalibError;
use twr_core::Rig;
use twr_rig::{ControllerSettings, RigParams, ValveTestRig, VirtualRig};

/// A servo-hydraulic table as a technician sees it during calibration.
pub trait Table {
    /// The controller's current settings.
    fn settings(&self) -> ControllerSettings;
    /// Changes the controller's settings; refused (with a reason) when the controller
    /// or the valve electronics would not accept them.
    fn set_settings(&mut self, s: &ControllerSettings) -> Result<(), CalibError>;
    /// The closed position loop: drives `a1`, `a2` (m); observes at least `a1`, `a2`
    /// (the controller's LVDT readings, m) and `ref_a1`, `ref_a2` (the external
    /// reference at the two actuator points, m).
    fn position_loop(&mut self) -> &mut dyn Rig;
    /// The valve test mode: drives `u1`, `u2` (V); observes `u1`, `u2` (V) and
    /// `spool1`, `spool2` (m).
    fn valve_test(&mut self) -> &mut dyn Rig;
    /// Sample rate of the external reference, Hz (a property of the measurement system).
    fn reference_rate_hz(&self) -> f64;
    /// Nominal actuator spacing d, m (the drawing's value, known to the technician).
    fn nominal_spacing_m(&self) -> f64;
    /// Controller sample rate, Hz (the fastest drive the position loop plays is half).
    fn controller_rate_hz(&self) -> f64;
    /// Dither frequency, Hz (a setting of the valve electronics the technician reads).
    fn dither_freq_hz(&self) -> f64;
}

/// The virtual rig as a [`Table`]. It keeps its parameters private: procedures reach
/// it only through [`Table`].
#[derive(Debug)]
pub struct VirtualTable {
    params: RigParams,
    seed: u64,
    plays: u64,
    rig: VirtualRig,
    valve: ValveTestRig,
}

impl VirtualTable {
    /// A table from rig parameters; `seed` seeds every noise source.
    pub fn new(params: RigParams, seed: u64) -> Result<VirtualTable, CalibError> {
        let rig = VirtualRig::new(params.clone(), seed).map_err(CalibError::from_params)?;
        let valve = ValveTestRig::new(params.clone(), seed ^ 0x5EED_7A1E)
            .map_err(CalibError::from_params)?;
        Ok(VirtualTable {
            params,
            seed,
            plays: 0,
            rig,
            valve,
        })
    }

    /// The rig parameters with the current settings: what a corrected rig file holds.
    pub fn corrected_params(&self) -> RigParams {
        self.params.clone()
    }
}

impl Table for VirtualTable {
    fn settings(&self) -> ControllerSettings {
        self.params.settings()
    }

    fn set_settings(&mut self, s: &ControllerSettings) -> Result<(), CalibError> {
        let p = self.params.with_settings(s);
        p.validate().map_err(CalibError::from_params)?;
        // keep the noise streams running on: a new setting is a new measurement
        let base = self.plays.max(self.rig.plays()) + 1000;
        let mut rig = VirtualRig::new(p.clone(), self.seed).map_err(CalibError::from_params)?;
        rig.set_plays(base);
        let mut valve = ValveTestRig::new(p.clone(), self.seed ^ 0x5EED_7A1E)
            .map_err(CalibError::from_params)?;
        valve.set_plays(base);
        self.plays = base;
        self.rig = rig;
        self.valve = valve;
        self.params = p;
        Ok(())
    }

    fn position_loop(&mut self) -> &mut dyn Rig {
        &mut self.rig
    }

    fn valve_test(&mut self) -> &mut dyn Rig {
        &mut self.valve
    }

    fn reference_rate_hz(&self) -> f64 {
        self.params.reference_rate_hz
    }

    fn nominal_spacing_m(&self) -> f64 {
        self.params.actuator_spacing_m
    }

    fn controller_rate_hz(&self) -> f64 {
        self.params.controller_rate_hz
    }

    fn dither_freq_hz(&self) -> f64 {
        self.params.dither_freq_hz
    }
}
