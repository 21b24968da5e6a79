//! The digital controller every virtual table runs at its controller rate: a PID per
//! modal DOF (in the time loop and as rows of the linear closed loop) and the valve
//! dither.

use crate::shared::check::{finite, non_negative, Refusal};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Gains of one modal PID loop (Z or pitch). The controller works in volts per metre
/// of modal error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, V/m (MODEL.md: 1.0 V/mm = 1000 V/m).
    pub kp: f64,
    /// Integral gain, V/(m s) (MODEL.md: 3 V/(mm s) = 3000 V/(m s)).
    pub ki: f64,
    /// Derivative gain, V s/m (0 by default).
    pub kd: f64,
    /// Time constant of the derivative's first-order filter, s.
    pub derivative_filter_s: f64,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            kp: 1000.0,
            ki: 3000.0,
            kd: 0.0,
            derivative_filter_s: 1.0 / (2.0 * PI * 500.0),
        }
    }
}

impl PidGains {
    /// Refuses gains that are not finite and a negative filter time constant; the keys
    /// are named `{name}.kp` etc.
    pub(crate) fn check(&self, name: &str) -> Result<(), Refusal> {
        finite(&format!("{name}.kp"), self.kp)?;
        finite(&format!("{name}.ki"), self.ki)?;
        finite(&format!("{name}.kd"), self.kd)?;
        non_negative(
            &format!("{name}.derivative_filter_s"),
            self.derivative_filter_s,
        )
    }
}

/// A PID loop at the controller period T: `u = kp e + I + D` with `I += ki T e` and the
/// filtered derivative `D = dk D + dd (e - e_prev)`, `dk = tau / (tau + T)`,
/// `dd = kd / (tau + T)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DiscretePid {
    /// Proportional gain, V/m.
    pub kp: f64,
    /// ki T, V/m.
    pub kit: f64,
    /// Derivative filter pole tau / (tau + T).
    pub dk: f64,
    /// Derivative gain kd / (tau + T), V/m.
    pub dd: f64,
}

/// The state of one PID loop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PidState {
    /// Integrator, V.
    pub integ: f64,
    /// Filtered derivative, V.
    pub deriv: f64,
    /// The previous sample's error, m.
    pub e_prev: f64,
}

impl DiscretePid {
    /// The loop of gains `g` at the controller period `tc` (s).
    pub fn new(g: &PidGains, tc: f64) -> DiscretePid {
        DiscretePid {
            kp: g.kp,
            kit: g.ki * tc,
            dk: g.derivative_filter_s / (g.derivative_filter_s + tc),
            dd: g.kd / (g.derivative_filter_s + tc),
        }
    }

    /// One controller sample with error `e` (m): updates the state and returns
    /// `kp e + I + D` (V), to which the caller adds its feed-forward and feedback terms
    /// (in that order, so that every sum rounds as it always has).
    #[inline(always)]
    pub fn step(&self, s: &mut PidState, e: f64) -> f64 {
        s.integ += self.kit * e;
        s.deriv = self.dk * s.deriv + self.dd * (e - s.e_prev);
        s.e_prev = e;
        self.kp * e + s.integ + s.deriv
    }

    /// The loop's rows of a linear closed loop at references zero, where its error is
    /// `e = -sense . x` over the plant's first `sense.len()` states: writes the rows
    /// of its integrator, derivative and previous error into `m` at `at` and returns
    /// its command's coefficients on those plant states (the command's coefficients on
    /// the loop's own states are `1`, `dk` and `-dd`: see [`DiscretePid::own_terms`]).
    pub fn closed_loop_rows(
        &self,
        m: &mut nalgebra::DMatrix<f64>,
        at: LoopStates,
        sense: &[f64],
    ) -> Vec<f64> {
        m[(at.integ, at.integ)] = 1.0;
        m[(at.deriv, at.deriv)] = self.dk;
        m[(at.deriv, at.e_prev)] = -self.dd;
        sense
            .iter()
            .enumerate()
            .map(|(c, &row)| {
                // I' = I + ki T e, D' = dk D + dd (e - e_prev), e_prev' = e
                m[(at.integ, c)] = -self.kit * row;
                m[(at.deriv, c)] = -self.dd * row;
                m[(at.e_prev, c)] = -row;
                // u' = kp e + I' + D'
                -self.kp * row + m[(at.integ, c)] + m[(at.deriv, c)]
            })
            .collect()
    }

    /// The command's coefficients on the loop's integrator, derivative and previous
    /// error in the closed loop: `[1, dk, -dd]`.
    pub fn own_terms(&self) -> [f64; 3] {
        [1.0, self.dk, -self.dd]
    }
}

/// Where a PID loop's states sit in a closed-loop state vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LoopStates {
    /// The integrator.
    pub integ: usize,
    /// The filtered derivative.
    pub deriv: usize,
    /// The previous error.
    pub e_prev: usize,
}

/// The LVDTs of `N` actuators as the controller reads them: the reading is
/// `gain ((1 + eps) a + zero + noise) + offset`, with the calibration error `eps` and
/// zero error of the sensor and the controller's gain and offset settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Lvdts<const N: usize> {
    /// gain (1 + eps).
    scale: [f64; N],
    /// The reading at zero position, gain zero + offset, m.
    zero: [f64; N],
    /// gain (it scales the noise too).
    gain: [f64; N],
}

impl<const N: usize> Lvdts<N> {
    /// The LVDTs of these settings (`gain`, `offset` m) and errors (`eps`, `zero` m).
    pub fn new(gain: &[f64; N], eps: &[f64; N], zero: &[f64; N], offset: &[f64; N]) -> Self {
        Lvdts {
            scale: std::array::from_fn(|i| gain[i] * (1.0 + eps[i])),
            zero: std::array::from_fn(|i| gain[i] * zero[i] + offset[i]),
            gain: *gain,
        }
    }

    /// The reading of LVDT `i` at the true position `a` with the noise `noise` (m).
    #[inline(always)]
    pub fn read(&self, i: usize, a: f64, noise: f64) -> f64 {
        self.scale[i] * a + self.zero[i] + self.gain[i] * noise
    }
}

/// The valve dither, a sine advanced once per plant step by rotation (no `sin` per
/// step): `amplitude * sin` is the command added to the valves during the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Dither {
    /// Amplitude, V.
    pub amplitude: f64,
    sin: f64,
    cos: f64,
    step_sin: f64,
    step_cos: f64,
}

impl Dither {
    /// A dither of `amplitude` V at `freq_hz`, advanced by `step_s` seconds a step,
    /// starting at phase 0.
    pub fn new(amplitude: f64, freq_hz: f64, step_s: f64) -> Dither {
        let (step_sin, step_cos) = (2.0 * PI * freq_hz * step_s).sin_cos();
        Dither {
            amplitude,
            sin: 0.0,
            cos: 1.0,
            step_sin,
            step_cos,
        }
    }

    /// The command of the current plant step, V.
    #[inline(always)]
    pub fn command(&self) -> f64 {
        self.amplitude * self.sin
    }

    /// On to the next plant step.
    #[inline(always)]
    pub fn advance(&mut self) {
        let s2 = self.sin * self.step_cos + self.cos * self.step_sin;
        self.cos = self.cos * self.step_cos - self.sin * self.step_sin;
        self.sin = s2;
    }
}
