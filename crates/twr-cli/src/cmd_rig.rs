//! `twr simulate` and `twr rig info`: the virtual 2-DOF table from the command line.

use crate::common::check_output;
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};
use twr_core::Rig;
use twr_rig::{
    rig_info as analyse, square_wave_test, RigInfo, RigParams, SquareWaveOptions, SquareWaveReport,
    VirtualRig, PRESETS,
};

/// Play a drive on the virtual table and write its response.
///
/// The drive carries the actuator position references `a1`, `a2` (m, or a unit the
/// reader converts, e.g. `a1 [mm]`) at any rate up to half the controller rate. The
/// response has the drive's rate and length, with the channels a1, a2 (sensed LVDT),
/// a1_true, a2_true, spool1, spool2 (m), dp1, dp2 (Pa), u1, u2 (V). Each run starts
/// from rest.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Rig: a preset (B, C, D, E, E-prime, F) or a TOML rig file.
    #[arg(long, default_value = "B")]
    pub rig: String,
    /// Drive time history (.csv, .rsp, .drv, .tim) with channels a1, a2.
    #[arg(long)]
    pub drive: PathBuf,
    /// Sample rate (Hz) for a CSV drive without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Response file to write (kind by extension).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the sensor and hydraulic noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Switch the sensor and hydraulic noise on (the presets have it off).
    #[arg(long)]
    pub noise: bool,
    /// Which play of the seed's noise sequence this is (each play of a rig draws
    /// fresh noise). `twr run` numbers its plays 0 for the identification, 1 for a
    /// refinement and 100 + n for update n: pass the same to reproduce a noisy run.
    #[arg(long, default_value_t = 0)]
    pub play: u64,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Show a rig's parameters, derived quantities, oil-column modes, closed-loop poles
/// and stability, and the square-wave tuning test of each modal loop.
#[derive(Debug, clap::Args)]
pub struct RigInfoArgs {
    /// Rig: a preset (B, C, D, E, E-prime, F) or a TOML rig file.
    #[arg(value_name = "RIG")]
    pub rig: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A preset name or the path of a TOML rig file.
pub fn load_rig(spec: &str) -> Result<RigParams> {
    if PRESETS.contains(&spec) || spec == "E'" {
        return Ok(RigParams::preset(spec)?);
    }
    let path = Path::new(spec);
    if !path.exists() {
        bail!(
            "rig '{spec}' is neither a preset ({}) nor an existing rig file",
            PRESETS.join(", ")
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read rig file {}", path.display()))?;
    Ok(RigParams::from_toml_str(
        &text,
        &path.display().to_string(),
    )?)
}

/// `twr simulate`.
pub fn simulate(args: &SimulateArgs) -> Result<()> {
    check_output(&args.out, args.force)?;
    let mut params = load_rig(&args.rig)?;
    if args.noise {
        params.noise = true;
    }
    let mut rig = VirtualRig::new(params, args.seed)?;
    rig.set_plays(args.play);
    let drive = twr_formats::read_signals(&args.drive, args.fs)?;
    let response = rig
        .play(&drive)
        .with_context(|| format!("rig '{}' cannot play {}", args.rig, args.drive.display()))?;
    twr_formats::write_signals(&args.out, &response)?;
    tracing::info!(
        "wrote {} ({} channels, {} samples at {} Hz)",
        args.out.display(),
        response.n_channels(),
        response.len(),
        response.fs()
    );
    Ok(())
}

#[derive(Serialize)]
struct InfoJson {
    #[serde(flatten)]
    info: RigInfo,
    square_wave: SquareWaveReport,
}

/// `twr rig info`.
pub fn rig_info(args: &RigInfoArgs) -> Result<()> {
    let params = load_rig(&args.rig)?;
    params.validate()?;
    let info = analyse(&params);
    let sq = square_wave_test(&params, &SquareWaveOptions::default())?;
    if args.json {
        let j = InfoJson {
            info,
            square_wave: sq,
        };
        let mut text = serde_json::to_string_pretty(&j)?;
        text.push('\n');
        return write_stdout(&text);
    }
    write_stdout(&render_text(&args.rig, &info, &sq))
}

/// Writes to stdout, returning an error (not a panic) on a closed pipe.
fn write_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|_| out.flush())
        .context("cannot write to stdout")
}

fn render_text(spec: &str, info: &RigInfo, sq: &SquareWaveReport) -> String {
    use std::fmt::Write;
    let p = &info.params;
    let d = &info.derived;
    let mut s = String::new();
    let _ = writeln!(s, "rig {spec} ({})", p.name);
    let _ = writeln!(
        s,
        "  mass {:.1} kg (payload {:.1} kg), pitch inertia {:.2} kg m^2, arms r1 {:+.4} m, r2 {:+.4} m",
        d.total_mass_kg, p.payload_kg, d.total_pitch_inertia_kg_m2, d.arms_m[0], d.arms_m[1]
    );
    let _ = writeln!(
        s,
        "  K_h {:.4e} N/m, leakage rate {:.1} 1/s, valve bandwidth {:.1} / {:.1} Hz, flow/volt {:.3e} / {:.3e} m^3/(s V)",
        d.hydraulic_stiffness_n_per_m,
        d.leakage_rate_per_s,
        d.valve_bandwidth_hz[0],
        d.valve_bandwidth_hz[1],
        d.flow_per_volt_m3_per_s_v[0],
        d.flow_per_volt_m3_per_s_v[1]
    );
    let _ = writeln!(
        s,
        "  LVDT eps {:+.4} / {:+.4}, CG offset {:+.5} m, noise {}, TWR observes {:?}",
        p.lvdt_eps[0],
        p.lvdt_eps[1],
        p.cg_offset_m,
        if p.noise { "on" } else { "off" },
        p.twr_observes.channels()
    );
    let _ = writeln!(
        s,
        "  PID Z kp {} V/m ki {} V/(m s) kd {}; pitch kp {} ki {} kd {}; controller {} Hz, plant step {:.0} us ({})",
        p.pid_z.kp,
        p.pid_z.ki,
        p.pid_z.kd,
        p.pid_pitch.kp,
        p.pid_pitch.ki,
        p.pid_pitch.kd,
        d.controller_rate_hz,
        d.plant_step_s * 1e6,
        d.integrator
    );
    let _ = writeln!(s, "oil-column modes (valves blocked):");
    for m in &info.oil_column_modes {
        let _ = writeln!(
            s,
            "  {:>5}  {:8.2} Hz  damping {:.3}",
            m.dof, m.freq_hz, m.damping_ratio
        );
    }
    let _ = writeln!(
        s,
        "closed loop: {} (spectral radius {:.6}); least damped poles:",
        if info.stable { "STABLE" } else { "UNSTABLE" },
        info.spectral_radius
    );
    let mut osc: Vec<_> = info
        .closed_loop_poles
        .iter()
        .filter(|q| q.s_im > 0.0)
        .collect();
    osc.sort_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio));
    for q in osc.iter().take(4) {
        let _ = writeln!(
            s,
            "  {:8.2} Hz  damping {:+.3}  |z| {:.6}",
            q.freq_hz, q.damping_ratio, q.z_abs
        );
    }
    let _ = writeln!(
        s,
        "square-wave test ({} mm, {} Hz; paper 3.6: <= 5 % overshoot, no oscillation):",
        sq.options.amplitude_m * 1e3,
        sq.options.freq_hz
    );
    for l in [&sq.z, &sq.pitch] {
        let _ = writeln!(
            s,
            "  {:>5}  overshoot {:6.2} %  rise {:6.2} ms  tracking {:.3e} m rms  {}  {}",
            format!("{:?}", l.modal_loop),
            l.overshoot_pct,
            l.rise_time_s * 1e3,
            l.tracking_error_rms_m,
            if l.oscillates {
                "oscillates"
            } else {
                "no oscillation"
            },
            if l.meets_5pct_rule {
                "OK"
            } else {
                "FAILS the 5 % rule"
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_rig_takes_presets_and_files() {
        assert_eq!(load_rig("F").unwrap().name, "F");
        assert_eq!(load_rig("E'").unwrap().name, "E-prime");
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("r.toml");
        std::fs::write(&f, "preset = \"C\"\npayload_kg = 100.0\n").unwrap();
        let p = load_rig(f.to_str().unwrap()).unwrap();
        assert_eq!((p.name.as_str(), p.payload_kg), ("C", 100.0));
        std::fs::write(&f, "table_mass_kg = -5.0\n").unwrap();
        let e = format!("{:#}", load_rig(f.to_str().unwrap()).unwrap_err());
        assert!(e.contains("r.toml") && e.contains("table_mass_kg"), "{e}");
        let e = load_rig("nope").unwrap_err().to_string();
        assert!(e.contains("'nope'") && e.contains("B, C, D"), "{e}");
    }

    #[test]
    fn text_report_names_modes_and_stability() {
        let p = RigParams::preset("B").unwrap();
        let info = analyse(&p);
        let sq = square_wave_test(&p, &SquareWaveOptions::default()).unwrap();
        let t = render_text("B", &info, &sq);
        assert!(
            t.contains("STABLE") && t.contains("174.54 Hz") && t.contains("113.13 Hz"),
            "{t}"
        );
    }
}
