//! Figures of the calibration procedures (paper section 3): valve FRF overlays and
//! square-wave checks, LVDT readings against the reference, PID step responses,
//! gathered into one HTML file beside the findings.

use std::path::Path;
use twr_calib::{lvdt, pid, valve};
use twr_report::model::palette;
use twr_report::{Axis, Figure, FigureKind, LinePanel, Panel, ReportData, Section, Series};

fn line(title: &str, x: Axis, y: Axis, series: Vec<Series>) -> Panel {
    Panel::Line(LinePanel::new(title, x, y, series))
}

fn frf_series(f: &valve::ValveFrfs, when: &str, i0: usize) -> (Vec<Series>, Vec<Series>) {
    let mut mag = Vec::new();
    let mut phase = Vec::new();
    for v in 0..2 {
        let c = palette::cycle(i0 + v);
        let label = format!("valve {} {when}", v + 1);
        mag.push(
            Series::line(
                &label,
                f.freq_hz.clone(),
                f.magnitude_m_per_v[v].iter().map(|m| 1e3 * m).collect(),
                c,
            )
            .width(2),
        );
        phase.push(Series::line(&label, f.freq_hz.clone(), f.phase_deg[v].clone(), c).width(2));
    }
    (mag, phase)
}

/// Valve FRFs of the pair overlaid (paper 3.3) and the square-wave check of the gains.
pub fn valve(r: &valve::ValveReport) -> Vec<Figure> {
    let (mut mag, mut phase) = frf_series(&r.before, "before", 0);
    if let Some(a) = &r.after {
        let (m, p) = frf_series(a, "after", 2);
        mag.extend(m);
        phase.extend(p);
    }
    let freq = || Axis::log("Frequency [Hz]");
    let frf = Figure::new(
        "calib_valve_frf",
        FigureKind::Frf,
        "Valve FRFs of the pair, spool position per valve command (paper 3.3)",
        "H1 estimates from uncorrelated white-noise valve drives; matched valves overlay in \
         amplitude and phase.",
        vec![
            line(
                "Amplitude",
                freq(),
                Axis::log("|spool / command| [mm/V]"),
                mag,
            ),
            line("Phase", freq(), Axis::linear("Phase [deg]"), phase),
        ],
        2,
    );
    let c = &r.square_check;
    let t: Vec<f64> = (0..c.step_response[0].len())
        .map(|k| 1e3 * k as f64 / c.fs_hz)
        .collect();
    let steps = (0..2)
        .map(|v| {
            Series::line(
                format!("valve {}", v + 1),
                t.clone(),
                c.step_response[v].clone(),
                palette::cycle(v),
            )
            .width(2)
        })
        .collect();
    let square = Figure::new(
        "calib_valve_square",
        FigureKind::Traces,
        format!(
            "Valve-loop square-wave check of the proposed gains: {}",
            if c.passes { "passed" } else { "failed" }
        ),
        "Normalised mean spool step of each valve with the proposed valve-loop gains.",
        vec![line(
            "Spool step response",
            Axis::linear("Time [ms]"),
            Axis::linear("Normalised spool position [-]"),
            steps,
        )],
        1,
    );
    vec![frf, square]
}

/// Each LVDT's hold means against the external reference (paper 3.4).
pub fn lvdt(r: &lvdt::LvdtReport) -> Vec<Figure> {
    let panels = r
        .fits
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let x: Vec<f64> = f.reference_m.iter().map(|v| 1e3 * v).collect();
            let meas = Series::line(
                "LVDT reading",
                x.clone(),
                f.lvdt_m.iter().map(|v| 1e3 * v).collect(),
                palette::cycle(0),
            )
            .with_markers();
            let fit = Series::line(
                format!("fit: gain {:.5}, offset {:.2} um", f.gain, 1e6 * f.offset_m),
                x.clone(),
                f.reference_m
                    .iter()
                    .map(|v| 1e3 * (f.gain * v + f.offset_m))
                    .collect(),
                palette::cycle(1),
            );
            let ideal = Series::line("reading = reference", x.clone(), x, palette::cycle(7));
            line(
                &format!("Actuator {}", i + 1),
                Axis::linear("Reference position [mm]"),
                Axis::linear("LVDT reading [mm]"),
                vec![ideal, fit, meas],
            )
        })
        .collect();
    vec![Figure::new(
        "calib_lvdt",
        FigureKind::Other,
        "LVDT readings against the external reference (paper 3.4)",
        "Mean of each hold of the calibration sequence; the least-squares gain and offset give \
         the corrections.",
        panels,
        2,
    )]
}

/// Square-wave step responses of the tuned modal loops (paper 3.6).
pub fn pid(r: &pid::PidReport) -> Vec<Figure> {
    let panels = [("Z loop", &r.z), ("Pitch loop", &r.pitch)]
        .iter()
        .map(|(name, l)| {
            let t: Vec<f64> = (0..l.step_response.len())
                .map(|k| 1e3 * k as f64 / l.fs_hz)
                .collect();
            let s = Series::line(
                format!(
                    "Kp {:.0} V/m, overshoot {:.2} %",
                    l.chosen.gains.kp, l.chosen.figures.overshoot_pct
                ),
                t,
                l.step_response.clone(),
                palette::cycle(0),
            )
            .width(2);
            line(
                name,
                Axis::linear("Time [ms]"),
                Axis::linear("Normalised response [-]"),
                vec![s],
            )
        })
        .collect();
    vec![Figure::new(
        "calib_pid_steps",
        FigureKind::Traces,
        "Square-wave responses of the tuned modal loops (paper 3.6)",
        "Mean normalised step of each loop with the chosen gains: at most 5 % overshoot, no \
         oscillation.",
        panels,
        2,
    )]
}

/// Writes the figures as one self-contained HTML file.
pub fn write(
    path: &Path,
    title: &str,
    facts: Vec<(String, String)>,
    figures: Vec<Figure>,
) -> anyhow::Result<()> {
    let report = ReportData {
        title: title.to_string(),
        facts,
        warnings: vec![],
        sections: vec![Section {
            title: "Measurements".into(),
            text: vec![],
            tables: vec![],
            figures,
        }],
        appendix: vec![],
    };
    twr_report::write_html(&report, path)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}
