//! Drive limits, checked on every proposed drive before it is played.

use serde::{Deserialize, Serialize};
use twr_core::Signals;

/// What to do with a proposed drive that exceeds a limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LimitAction {
    /// Do not play it; stop the iteration (the best drive so far is kept).
    #[default]
    Stop,
    /// Scale the whole drive down until it is within every limit, and play that.
    Scale,
}

/// Limits per drive channel (the same for every channel; `None` = unlimited).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveLimits {
    /// Peak |displacement|, m (the default is the virtual rig's stroke, 12.7 mm).
    pub displacement: Option<f64>,
    /// Peak |velocity| (first difference times fs), m/s.
    pub velocity: Option<f64>,
    /// Peak |acceleration| (second difference times fs^2), m/s^2.
    pub acceleration: Option<f64>,
    /// What to do with a drive over a limit.
    pub action: LimitAction,
}

impl Default for DriveLimits {
    fn default() -> Self {
        Self {
            displacement: Some(12.7e-3),
            velocity: None,
            acceleration: None,
            action: LimitAction::Stop,
        }
    }
}

/// One exceeded limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// Drive channel.
    pub channel: String,
    /// `"displacement"`, `"velocity"` or `"acceleration"`.
    pub quantity: String,
    /// Peak value found (SI unit of the quantity).
    pub value: f64,
    /// The limit.
    pub limit: f64,
    /// Sample index of the peak.
    pub index: usize,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "drive channel '{}' {} {:.6e} exceeds its limit {:.6e} at sample {}",
            self.channel, self.quantity, self.value, self.limit, self.index
        )
    }
}

fn peak(x: impl Iterator<Item = f64>) -> (f64, usize) {
    x.enumerate().fold(
        (0.0, 0),
        |(m, im), (i, v)| if v.abs() > m { (v.abs(), i) } else { (m, im) },
    )
}

impl DriveLimits {
    /// No limits at all.
    pub fn none() -> Self {
        Self {
            displacement: None,
            velocity: None,
            acceleration: None,
            action: LimitAction::Stop,
        }
    }

    /// Every limit `drive` exceeds (empty if it is within all of them).
    pub fn check(&self, drive: &Signals) -> Vec<Violation> {
        let fs = drive.fs();
        let mut out = Vec::new();
        for (name, x) in drive.names().iter().zip(drive.data()) {
            let mut test = |q: &str, lim: Option<f64>, (v, i): (f64, usize)| {
                if let Some(l) = lim {
                    if v > l {
                        out.push(Violation {
                            channel: name.clone(),
                            quantity: q.into(),
                            value: v,
                            limit: l,
                            index: i,
                        });
                    }
                }
            };
            test("displacement", self.displacement, peak(x.iter().copied()));
            if self.velocity.is_some() {
                test(
                    "velocity",
                    self.velocity,
                    peak(x.windows(2).map(|w| (w[1] - w[0]) * fs)),
                );
            }
            if self.acceleration.is_some() {
                test(
                    "acceleration",
                    self.acceleration,
                    peak(x.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]) * fs * fs)),
                );
            }
        }
        out
    }

    /// The factor (< 1) that brings every violation within its limit, with 1 % margin.
    pub fn scale_factor(violations: &[Violation]) -> f64 {
        violations
            .iter()
            .map(|v| 0.99 * v.limit / v.value)
            .fold(1.0, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_limit_is_checked_and_named() {
        let fs = 100.0;
        let x: Vec<f64> = (0..200)
            .map(|i| 0.01 * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / fs).sin())
            .collect();
        let s = Signals::from_channels(fs, &["a1"], vec![x]).unwrap();
        // Peak 0.01 m, velocity ~0.314 m/s, acceleration ~9.87 m/s^2.
        let ok = DriveLimits {
            displacement: Some(0.011),
            velocity: Some(0.33),
            acceleration: Some(10.0),
            action: LimitAction::Stop,
        };
        assert!(ok.check(&s).is_empty());
        let tight = DriveLimits {
            displacement: Some(0.009),
            velocity: Some(0.3),
            acceleration: Some(9.0),
            action: LimitAction::Stop,
        };
        let v = tight.check(&s);
        let q: Vec<&str> = v.iter().map(|v| v.quantity.as_str()).collect();
        assert_eq!(q, ["displacement", "velocity", "acceleration"]);
        assert!(v[0].to_string().contains("'a1'"));
        let f = DriveLimits::scale_factor(&v);
        assert!(f < 0.9 && f > 0.8, "{f}");
    }
}
