//! A linear 2-actuator test rig whose FRF is exactly known.
#![allow(dead_code, clippy::needless_range_loop)]

use nalgebra::DMatrix;
use num_complex::Complex64;
use std::f64::consts::PI;
use twr_core::frf::Frf;
use twr_core::{Rig, RigError, Signals};

/// One digital path: unity-DC-gain resonant biquad with a pure delay.
#[derive(Clone, Copy, Debug)]
pub struct Path {
    pub gain: f64,
    pub f0: f64,
    pub zeta: f64,
    pub delay: usize,
}

impl Path {
    /// A path of `gain` resonating at `f0` Hz with damping `zeta`, `delay` samples late.
    pub const fn new(gain: f64, f0: f64, zeta: f64, delay: usize) -> Self {
        Self {
            gain,
            f0,
            zeta,
            delay,
        }
    }

    fn coeffs(&self, fs: f64) -> (f64, f64, f64) {
        let th = 2.0 * PI * self.f0 / fs;
        let r = (-self.zeta * 2.0 * PI * self.f0 / fs).exp();
        let a1 = -2.0 * r * th.cos();
        let a2 = r * r;
        let k = 1.0 + a1 + a2;
        (k * self.gain, a1, a2)
    }
    pub fn response(&self, f: f64, fs: f64) -> Complex64 {
        let (k, a1, a2) = self.coeffs(fs);
        let z1 = Complex64::from_polar(1.0, -2.0 * PI * f / fs);
        k * z1.powu(self.delay as u32) / (1.0 + a1 * z1 + a2 * z1 * z1)
    }
    pub fn filter(&self, x: &[f64], fs: f64) -> Vec<f64> {
        let (k, a1, a2) = self.coeffs(fs);
        let mut y = vec![0.0; x.len()];
        for n in 0..x.len() {
            let xin = if n >= self.delay {
                x[n - self.delay]
            } else {
                0.0
            };
            let y1 = if n >= 1 { y[n - 1] } else { 0.0 };
            let y2 = if n >= 2 { y[n - 2] } else { 0.0 };
            y[n] = k * xin - a1 * y1 - a2 * y2;
        }
        y
    }
}

/// `a_true = P d` with a 2x2 matrix of paths (None = no coupling); sensed
/// `a = (1 + eps) a_true + noise`.
#[derive(Clone, Debug)]
pub struct LinearRig {
    pub paths: [[Option<Path>; 2]; 2],
    pub eps: [f64; 2],
    pub noise_rms: f64,
    pub seed: u64,
    pub plays: usize,
}

impl LinearRig {
    /// Two slightly different actuators with weak coupling.
    pub fn coupled() -> Self {
        let p1 = Path::new(1.0, 40.0, 0.3, 2);
        let p2 = Path::new(0.97, 42.0, 0.28, 2);
        let c12 = Path::new(0.05, 60.0, 0.4, 3);
        let c21 = Path::new(-0.03, 55.0, 0.4, 3);
        Self {
            paths: [[Some(p1), Some(c12)], [Some(c21), Some(p2)]],
            eps: [0.0; 2],
            noise_rms: 0.0,
            seed: 1,
            plays: 0,
        }
    }

    /// Actuator FRF (true positions from drives) at `f`.
    pub fn h_act(&self, f: f64, fs: f64) -> DMatrix<Complex64> {
        DMatrix::from_fn(2, 2, |o, i| {
            self.paths[o][i].map_or(Complex64::new(0.0, 0.0), |p| p.response(f, fs))
        })
    }

    /// The exact FRF of the sensed positions in the pair space (Z, P from Z, P drives)
    /// or actuator space, on the grid of a `block`-sample Welch estimate.
    pub fn frf(&self, fs: f64, block: usize, modal: bool, controlled: &[usize]) -> Frf {
        let freq: Vec<f64> = (0..=block / 2)
            .map(|k| k as f64 * fs / block as f64)
            .collect();
        let t =
            DMatrix::from_row_slice(2, 2, &[0.5, 0.5, 0.5, -0.5]).map(|v| Complex64::new(v, 0.0));
        let d =
            DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, -1.0]).map(|v| Complex64::new(v, 0.0));
        let e = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![
            Complex64::new(1.0 + self.eps[0], 0.0),
            Complex64::new(1.0 + self.eps[1], 0.0),
        ]));
        let blocks = freq
            .iter()
            .map(|&f| {
                let h = &e * self.h_act(f, fs);
                let full = if modal { &t * h * &d } else { h };
                DMatrix::from_fn(controlled.len(), controlled.len(), |o, i| {
                    full[(controlled[o], controlled[i])]
                })
            })
            .collect();
        let names: Vec<String> = if modal {
            controlled
                .iter()
                .map(|&c| ["Z", "P"][c].to_string())
                .collect()
        } else {
            controlled
                .iter()
                .map(|&c| ["a1", "a2"][c].to_string())
                .collect()
        };
        Frf::from_parts(freq, names.clone(), names, blocks)
    }

    fn gauss(&mut self, n: usize) -> Vec<f64> {
        let mut s = self.seed.wrapping_mul(0x9E3779B97F4A7C15)
            ^ (self.plays as u64).wrapping_mul(0xD1B54A32D192ED03);
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (a, b) = (u(), u());
                (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
            })
            .collect()
    }
}

impl Rig for LinearRig {
    fn drive_channels(&self) -> Vec<String> {
        vec!["a1".into(), "a2".into()]
    }
    fn observed_channels(&self) -> Vec<String> {
        ["a1", "a2", "a1_true", "a2_true"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }
    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError> {
        twr_core::rig::check_drive_channels(&self.drive_channels(), drive)?;
        let fs = drive.fs();
        let n = drive.len();
        let mut tru = vec![vec![0.0; n]; 2];
        for o in 0..2 {
            for i in 0..2 {
                if let Some(p) = self.paths[o][i] {
                    let y = p.filter(drive.channel(i), fs);
                    for (a, b) in tru[o].iter_mut().zip(y) {
                        *a += b;
                    }
                }
            }
        }
        self.plays += 1;
        let mut sensed = Vec::new();
        for o in 0..2 {
            let nz = self.gauss(n);
            sensed.push(
                tru[o]
                    .iter()
                    .zip(nz)
                    .map(|(a, z)| (1.0 + self.eps[o]) * a + self.noise_rms * z)
                    .collect::<Vec<f64>>(),
            );
        }
        let mut data = sensed;
        data.extend(tru);
        Ok(Signals::from_channels(fs, &["a1", "a2", "a1_true", "a2_true"], data).unwrap())
    }
}

/// The description [`LinearRig`] would give: an actuator pair with sensed and true views.
#[allow(dead_code)]
pub fn pair_description() -> twr_core::RigDescription {
    use twr_core::{Channel, Kinematics, RigDescription};
    RigDescription {
        name: "linear test rig".into(),
        drives: vec![Channel::new("a1", "m"), Channel::new("a2", "m")],
        observed: ["a1", "a2", "a1_true", "a2_true"]
            .iter()
            .map(|c| Channel::new(*c, "m"))
            .collect(),
        kinematics: Kinematics::Pair {
            drives: ["a1".into(), "a2".into()],
            views: vec![
                ("sensed".into(), ["a1".into(), "a2".into()]),
                ("true".into(), ["a1_true".into(), "a2_true".into()]),
            ],
        },
    }
}

/// Copies the folder `from` (with its subfolders) to `to`.
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}
