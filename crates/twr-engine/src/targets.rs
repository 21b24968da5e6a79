//! Built-in targets of the paper's study, in the pair's modal space (`Z`, `P`, metres),
//! and their actuator-space form.

use std::f64::consts::PI;
use twr_core::noise::{apply_taper, noise, NoiseSpec, Shape};
use twr_core::Signals;

use crate::error::{config, EngineError};

/// Acquisition rate of the built-in targets, Hz (MODEL.md).
pub const FS: f64 = 1024.0;

/// The paper's sine: 5 Hz, 1 mm amplitude on Z, zero pitch, `duration` s at `fs` Hz,
/// with a 1 s raised-cosine fade-in and fade-out (a rig starts from rest).
pub fn sine(fs: f64, duration: f64) -> Signals {
    let n = (duration * fs).round() as usize;
    let mut z: Vec<f64> = (0..n)
        .map(|i| 1e-3 * (2.0 * PI * 5.0 * i as f64 / fs).sin())
        .collect();
    apply_taper(&mut z, (1.0 * fs).round() as usize);
    zp(fs, z)
}

/// ISO 8608 displacement PSD of class `g0` (`G_d(n0)`, m^3; class A = 16e-6) at speed
/// `v` m/s: `G_z(f) = G_d(n0) n0^2 v / f^2`, m^2/Hz (n0 = 0.1 cycle/m).
pub fn iso8608_psd(f: f64, g0: f64, v: f64) -> f64 {
    let n0 = 0.1;
    g0 * n0 * n0 * v / (f * f)
}

/// A synthetic vertical road record: ISO 8608 class A shape at 70 km/h, band 1-50 Hz
/// (high-pass for the stroke, low-pass as the paper's 0-50 Hz record), Gaussian, scaled
/// to 1.6 mm rms (the unscaled class-A level in this band is 1.75 mm) outside its 2 s
/// raised-cosine fades, `duration` s at `fs` Hz, zero pitch; seeded. The fades spread
/// the 1 Hz edge by about 0.5 Hz, still inside the default iteration band (from 0.5 Hz).
/// Over 60 s its crest factor is about 3.4-4.
pub fn road(fs: f64, duration: f64, seed: u64) -> Signals {
    let n = (duration * fs).round() as usize;
    let v = 70.0 / 3.6;
    let pts: Vec<(f64, f64)> = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
        .iter()
        .map(|&f| (f, iso8608_psd(f, 16e-6, v)))
        .collect();
    let spec = NoiseSpec {
        shape: Shape::Asd(pts),
        f_lo: 1.0,
        f_hi: 50.0,
        rms: 1.6e-3,
        taper_s: 2.0,
    };
    zp(fs, noise(n, fs, &spec, seed, 0))
}

fn zp(fs: f64, z: Vec<f64>) -> Signals {
    let n = z.len();
    Signals::new(
        fs,
        vec!["Z".into(), "P".into()],
        vec!["m".into(), "m".into()],
        vec![z, vec![0.0; n]],
    )
    .expect("finite samples")
}

/// A built-in target by name: `sine` (20 s) or `road` (60 s), at [`FS`].
pub fn builtin(name: &str, seed: u64) -> Result<Signals, EngineError> {
    match name {
        "sine" => Ok(sine(FS, 20.0)),
        "road" => Ok(road(FS, 60.0, seed)),
        other => Err(config(
            "target.builtin",
            format!("unknown built-in target '{other}' (allowed: sine, road)"),
        )),
    }
}

/// Actuator-space form `a1 = Z + P`, `a2 = Z - P` of a `Z`, `P` target.
pub fn to_actuators(zp: &Signals, names: [&str; 2]) -> Result<Signals, EngineError> {
    let s = zp.select(&["Z", "P"])?;
    let (z, p) = (s.channel(0), s.channel(1));
    Ok(Signals::new(
        s.fs(),
        names.iter().map(|n| n.to_string()).collect(),
        vec!["m".into(), "m".into()],
        vec![
            z.iter().zip(p).map(|(a, b)| a + b).collect(),
            z.iter().zip(p).map(|(a, b)| a - b).collect(),
        ],
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use twr_core::rms;

    #[test]
    fn sine_is_1_mm_at_5_hz_with_zero_pitch() {
        let s = sine(FS, 20.0);
        assert_eq!(s.len(), 20480);
        let z = s.channel(0);
        let peak = z.iter().cloned().fold(0.0, f64::max);
        assert!((peak - 1e-3).abs() < 1e-6, "{peak}");
        assert!(s.channel(1).iter().all(|v| *v == 0.0));
        // Steady part rms = amplitude / sqrt(2).
        assert!((rms(&z[2048..18432]) - 1e-3 / 2f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn road_has_the_papers_level_and_crest_factor() {
        let s = road(FS, 60.0, 7);
        let z = s.channel(0);
        let n = z.len();
        let r = rms(&z[2048..n - 2048]);
        assert!((r - 1.6e-3).abs() < 0.03e-3, "rms {r}");
        let peak = z.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let crest = peak / r;
        assert!((3.0..4.6).contains(&crest), "crest {crest}");
        // Unscaled class-A level in 1-50 Hz (analytic integral of the PSD).
        let v = 70.0 / 3.6;
        let ms: f64 = 16e-6 * 0.01 * v * (1.0 - 1.0 / 50.0);
        assert!((ms.sqrt() - 1.75e-3).abs() < 0.01e-3);
        assert!(
            z[0].abs() < 0.05 * r && z[n - 1].abs() < 0.05 * r,
            "{} {}",
            z[0],
            z[n - 1]
        );
        let a = to_actuators(&s, ["a1", "a2"]).unwrap();
        assert_eq!(a.channel(0), z);
    }
}
