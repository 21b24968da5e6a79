//! `twr simulate` and `twr rig info`: every virtual rig (the 2-DOF table, the 6-DOF
//! CUBE, a state-space rig file) from the command line, through the one loader
//! `twr_rig::spec`.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use twr_core::{RigDescription, Signals};
use twr_rig::cube6::{Cube6Info, Payload};
use twr_rig::statespace::StateSpaceInfo;
use twr_rig::{
    is_stable, Mode, Overrides, Physics, Pole, RigInfo, RigModel, RigReport, SquareWaveReport,
};

use crate::common::{check_output, write_stdout};

/// Play a drive on a virtual rig and write its response.
///
/// The drive carries the rig's drive channels: `a1`, `a2` on the 2-DOF table,
/// `x1 x2 y1 y2 z1 z2` on the 6-DOF CUBE (actuator position references, m, or a unit
/// the reader converts, e.g. `a1 [mm]`), the `inputs` of a state-space rig file. The
/// table and the CUBE play any rate up to half their controller rate, a state-space rig
/// only its own. The response has the drive's rate and length (channels: `twr rig info
/// RIG`); each run starts from rest.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Rig: a preset (B, C, D, E, E-prime, F, cube6, cube6-C, ..., cube6-qc) or a TOML
    /// rig file (`kind = "table"`, `"cube6"` or `"statespace"`).
    #[arg(long, default_value = "B")]
    pub rig: String,
    /// Drive time history (.csv, .rsp, .drv, .tim, .uff, .unv) with the rig's drive channels.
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
    /// Physics bundle of the 2-DOF table: `linear` (the paper's table) or `lab`
    /// (orifice flow, spool saturation at the rated flow, noise, 450 kg payload;
    /// MODEL.md "Realistic hydraulics"). A rig file's own keys still win.
    #[arg(long, value_name = "linear|lab")]
    pub physics: Option<Physics>,
    /// Which play of the seed's noise sequence this is (each play of a rig draws
    /// fresh noise). `twr run` numbers its plays 0 for the identification, 1 for its
    /// second pass and 100 + n for update n: pass the same to reproduce a noisy run
    /// (0 to 2^60).
    #[arg(long, default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=twr_rig::MAX_PLAY))]
    pub play: u64,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
    /// Play a rig whose closed loop `twr rig info` finds unstable (its response grows
    /// without bound; refused by default).
    #[arg(long)]
    pub allow_unstable: bool,
}

/// Show a rig's parameters, derived quantities, oil-column modes, closed-loop poles
/// and stability, and the square-wave tuning test of each modal loop (a state-space
/// rig: its poles, stability and static gains).
#[derive(Debug, clap::Args)]
pub struct RigInfoArgs {
    /// Rig: a preset (B, C, D, E, E-prime, F, cube6, cube6-C, ..., cube6-qc) or a TOML
    /// rig file.
    #[arg(value_name = "RIG")]
    pub rig: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `twr simulate`.
pub fn simulate(args: &SimulateArgs) -> Result<()> {
    check_output(&args.out, args.force)?;
    let model = RigModel::load(
        &args.rig,
        &Overrides {
            noise: args.noise.then_some(true),
            physics: args.physics,
        },
    )?;
    if !args.allow_unstable {
        refuse_unstable(&args.rig, &model)?;
    }
    let drive = twr_formats::read_signals(&args.drive, args.fs)?;
    check_drive_units(&args.rig, &model.describe(), &drive, &args.drive)?;
    let mut rig = model.build(args.seed)?;
    rig.set_play(args.play);
    let response = rig
        .play(&drive)
        .with_context(|| format!("rig '{}' cannot play {}", args.rig, args.drive.display()))?;
    if let Some((c, k)) = first_non_finite(&response) {
        bail!(
            "rig '{}' diverged while playing {}: its channel '{c}' is not finite from sample {k}; the rig's closed loop cannot follow this drive (see twr rig info {})",
            args.rig,
            args.drive.display(),
            args.rig
        );
    }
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

/// Refuses a rig whose closed loop is unstable (spectral radius >= 1), as `twr rig
/// info` reports it.
fn refuse_unstable(spec: &str, model: &RigModel) -> Result<()> {
    let radius = match model {
        RigModel::Table(p) => twr_rig::analysis::rig_info(p).spectral_radius,
        other => match other.report()? {
            RigReport::Cube6(i) => i.spectral_radius,
            RigReport::StateSpace(i) => i.spectral_radius,
            RigReport::Table { info, .. } => info.spectral_radius,
        },
    };
    if !is_stable(radius) {
        bail!(
            "rig '{spec}': its closed loop is UNSTABLE (largest |z| of the closed-loop poles = {radius:.6}, needs < 1; see twr rig info {spec}); nothing was played. Pass --allow-unstable to play it anyway"
        );
    }
    Ok(())
}

/// Refuses a drive channel of the rig in a unit other than the rig's (after the
/// reader's conversion of known units to SI): an unknown unit (`furlong`) or another
/// quantity (`N` for a position). A channel without a unit is taken in the rig's.
fn check_drive_units(spec: &str, rig: &RigDescription, drive: &Signals, path: &Path) -> Result<()> {
    for (name, unit) in drive.names().iter().zip(drive.units()) {
        let Some(want) = rig.drives.iter().find(|c| &c.name == name) else {
            continue;
        };
        if !unit.is_empty() && unit != &want.unit {
            bail!(
                "{}: drive channel '{name}' is in '{unit}', but rig '{spec}' takes '{}' (or a unit twr converts to it, e.g. mm)",
                path.display(),
                want.unit
            );
        }
    }
    Ok(())
}

/// The first non-finite sample of `s`: channel name and sample index.
fn first_non_finite(s: &Signals) -> Option<(String, usize)> {
    s.names().iter().zip(s.data()).find_map(|(n, x)| {
        x.iter()
            .position(|v| !v.is_finite())
            .map(|k| (n.clone(), k))
    })
}

/// `twr rig info`.
pub fn rig_info(args: &RigInfoArgs) -> Result<()> {
    let model = RigModel::load(&args.rig, &Overrides::default())?;
    let report = model.report()?;
    if args.json {
        let mut text = serde_json::to_string_pretty(&report)?;
        text.push('\n');
        return write_stdout(&text);
    }
    let text = match &report {
        RigReport::Table { info, square_wave } => render_text(&args.rig, info, square_wave),
        RigReport::Cube6(info) => render_cube6(&args.rig, info),
        RigReport::StateSpace(info) => render_statespace(&args.rig, info),
    };
    write_stdout(&text)
}

/// The text of `twr rig info` for the 2-DOF table.
fn render_text(spec: &str, info: &RigInfo, sq: &SquareWaveReport) -> String {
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
    write_modes(
        &mut s,
        "oil-column modes (valves blocked):",
        &info.oil_column_modes,
        5,
    );
    write_closed_loop(
        &mut s,
        info.stable,
        info.spectral_radius,
        &info.closed_loop_poles,
    );
    let _ = writeln!(
        s,
        "square-wave test ({} mm, {} Hz; paper 3.6: <= 5 % overshoot, no oscillation):",
        sq.options.amplitude_m * 1e3,
        sq.options.freq_hz
    );
    for l in [&sq.z, &sq.pitch] {
        let _ = writeln!(
            s,
            "  {:>5}  overshoot {:6.2} %  rise {:6.2} ms  tracking {:.3e} m rms  {}",
            format!("{:?}", l.modal_loop),
            l.overshoot_pct,
            l.rise_time_s * 1e3,
            l.tracking_error_rms_m,
            square_wave_verdict(l.oscillates, l.meets_5pct_rule)
        );
    }
    s
}

/// The text of `twr rig info` for the 6-DOF CUBE.
fn render_cube6(spec: &str, info: &Cube6Info) -> String {
    let p = &info.params;
    let d = &info.derived;
    let mut s = String::new();
    let _ = writeln!(s, "rig {spec} ({}): the 6-DOF CUBE", p.name);
    let _ = writeln!(
        s,
        "  rigid moving mass {:.1} kg, CG ({:+.4}, {:+.4}, {:+.4}) m from the top centre; payload: {}",
        d.rigid_mass_kg,
        d.cg_m[0],
        d.cg_m[1],
        d.cg_m[2],
        match &p.payload {
            Payload::None => "none".to_string(),
            Payload::Rigid(r) => format!("rigid {:.1} kg", r.mass_kg),
            Payload::QuarterCar(q) => format!(
                "quarter car ({:.0} kg unsprung, {:.0} kg body)",
                q.unsprung_mass_kg, q.body_mass_kg
            ),
        }
    );
    let _ = writeln!(
        s,
        "  K_h {:.4e} N/m, leakage rate {:.1} 1/s, valve bandwidth {:.1}..{:.1} Hz, {} plant states ({}), noise {}, TWR observes {:?}",
        d.hydraulic_stiffness_n_per_m,
        d.leakage_rate_per_s,
        d.valve_bandwidth_hz.iter().copied().fold(f64::INFINITY, f64::min),
        d.valve_bandwidth_hz.iter().copied().fold(0.0, f64::max),
        d.plant_states,
        d.integrator,
        if p.noise { "on" } else { "off" },
        p.twr_observes
    );
    write_modes(
        &mut s,
        "oil-column modes (valves blocked):",
        &info.oil_column_modes,
        5,
    );
    if !info.specimen_modes.is_empty() {
        write_modes(
            &mut s,
            "quarter-car modes (table held):",
            &info.specimen_modes,
            9,
        );
    }
    write_closed_loop(
        &mut s,
        info.stable,
        info.spectral_radius,
        &info.closed_loop_poles,
    );
    let sq = &info.square_wave;
    let _ = writeln!(
        s,
        "square-wave test per DOF ({} mm, {} Hz; paper 3.6: <= 5 % overshoot, no oscillation):",
        sq.options.amplitude_m * 1e3,
        sq.options.freq_hz
    );
    for l in &sq.dofs {
        let _ = writeln!(
            s,
            "  {:>5}  overshoot {:6.2} %  rise {:6.2} ms  cross-talk {:5.1} %  {}",
            l.dof,
            l.overshoot_pct,
            l.rise_time_s * 1e3,
            100.0 * l.cross_talk_rel,
            square_wave_verdict(l.oscillates, l.meets_5pct_rule)
        );
    }
    s
}

/// The text of `twr rig info` for a state-space rig.
fn render_statespace(spec: &str, info: &StateSpaceInfo) -> String {
    let sp = &info.spec;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "rig {spec} ({}): state-space model, {:?} at {} Hz, {} states, {} inputs, {} outputs",
        sp.name,
        sp.time,
        sp.fs,
        info.states,
        sp.inputs.len(),
        sp.outputs.len()
    );
    let _ = writeln!(
        s,
        "{} (spectral radius {:.6}); poles:",
        stability(info.stable),
        info.spectral_radius
    );
    for q in info.poles.iter().filter(|q| q.z_im >= 0.0) {
        let _ = writeln!(
            s,
            "  z = {:+.6} {:+.6}i  |z| {:.6}  {:8.3} Hz  damping {:+.3}",
            q.z_re, q.z_im, q.z_abs, q.freq_hz, q.damping_ratio
        );
    }
    match &info.dc_gain {
        Some(g) => {
            let _ = writeln!(
                s,
                "static gains (rows: outputs, columns: {}):",
                sp.inputs.join(" ")
            );
            for (name, row) in sp.outputs.iter().zip(g) {
                let cells: Vec<String> = row.iter().map(|v| format!("{v:+.4e}")).collect();
                let _ = writeln!(s, "  {name:>8}  {}", cells.join("  "));
            }
        }
        None => {
            let _ = writeln!(s, "static gains: none (a pole at z = 1: an integrator)");
        }
    }
    s
}

/// A title line and one line per mode, its dominant motion right-aligned in `width`.
fn write_modes(s: &mut String, title: &str, modes: &[Mode], width: usize) {
    let _ = writeln!(s, "{title}");
    for m in modes {
        let _ = writeln!(
            s,
            "  {:>width$}  {:8.2} Hz  damping {:.3}",
            m.dof, m.freq_hz, m.damping_ratio
        );
    }
}

/// How many of the least damped oscillating closed-loop poles `twr rig info` lists.
const LEAST_DAMPED_SHOWN: usize = 4;

/// The closed loop's verdict and its least damped oscillating poles (one of each
/// conjugate pair), as the table and the CUBE report them.
fn write_closed_loop(s: &mut String, stable: bool, spectral_radius: f64, poles: &[Pole]) {
    let _ = writeln!(
        s,
        "closed loop: {} (spectral radius {spectral_radius:.6}); least damped poles:",
        stability(stable)
    );
    let mut osc: Vec<&Pole> = poles.iter().filter(|q| q.s_im > 0.0).collect();
    osc.sort_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio));
    for q in osc.iter().take(LEAST_DAMPED_SHOWN) {
        let _ = writeln!(
            s,
            "  {:8.2} Hz  damping {:+.3}  |z| {:.6}",
            q.freq_hz, q.damping_ratio, q.z_abs
        );
    }
}

/// The word for a closed loop's stability.
fn stability(stable: bool) -> &'static str {
    if stable {
        "STABLE"
    } else {
        "UNSTABLE"
    }
}

/// The two verdicts of a square-wave loop test (paper 3.6): oscillation, then the
/// 5 % overshoot rule.
fn square_wave_verdict(oscillates: bool, meets_5pct_rule: bool) -> String {
    let oscillation = if oscillates {
        "oscillates"
    } else {
        "no oscillation"
    };
    let rule = if meets_5pct_rule {
        "OK"
    } else {
        "FAILS the 5 % rule"
    };
    format!("{oscillation}  {rule}")
}

#[cfg(test)]
mod tests {
    use super::{render_cube6, render_text};
    use twr_rig::{
        rig_info as analyse, square_wave_test, Overrides, RigModel, RigParams, RigReport,
        SquareWaveOptions,
    };

    #[test]
    fn cube6_text_report_lists_six_modes_and_every_loop() {
        let RigReport::Cube6(info) = RigModel::load("cube6", &Overrides::default())
            .unwrap()
            .report()
            .unwrap()
        else {
            panic!("not a cube6 report")
        };
        let t = render_cube6("cube6", &info);
        assert!(t.contains("STABLE") && t.contains("6-DOF"), "{t}");
        for dof in ["X", "Y", "Z", "Roll", "Pitch", "Yaw"] {
            assert!(
                t.lines()
                    .any(|l| l.trim_start().starts_with(dof) && l.contains("overshoot")),
                "{dof}: {t}"
            );
        }
        assert_eq!(info.oil_column_modes.len(), 6);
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
