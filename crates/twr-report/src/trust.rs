//! The robust iteration's per-line trust (`history[i].trust` of a session's
//! `summary.json`, type [`LineTrust`] of twr-iter): where the update believed the error
//! and where it left lines alone because their error was noise, and the back-off.

use twr_session::schema::{LineTrust, UpdateRecord};

use crate::model::{
    palette, per_dof_figures, Axis, Figure, FigureKind, HLine, LinePanel, Panel, Rgb, Section,
    Series, Table,
};

/// Per-line trust of one update: the update number and what it recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateTrust {
    /// The update whose error the trust was computed from.
    pub number: usize,
    /// The trust.
    pub trust: LineTrust,
}

/// The trust records of a summary's history, in update order (empty for the paper's
/// plain algorithms, which record none).
pub fn history_trust(history: &[UpdateRecord]) -> Vec<UpdateTrust> {
    history
        .iter()
        .filter_map(|r| {
            Some(UpdateTrust {
                number: r.number,
                trust: r.trust.clone()?,
            })
        })
        .collect()
}

/// Mean of `v` over the lines of `freq` inside `band` (Hz).
fn band_mean(freq: &[f64], v: &[f64], band: (f64, f64)) -> f64 {
    let (s, n) = freq
        .iter()
        .zip(v)
        .filter(|(f, _)| **f >= band.0 && **f <= band.1)
        .fold((0.0, 0usize), |(s, n), (_, x)| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Fraction of the lines of `freq` inside `band` where `gain` is below 0.5.
fn held_fraction(freq: &[f64], gain: &[f64], band: (f64, f64)) -> f64 {
    let held: Vec<f64> = gain
        .iter()
        .map(|&g| if g < 0.5 { 1.0 } else { 0.0 })
        .collect();
    band_mean(freq, &held, band)
}

const GAIN: Rgb = Rgb(148, 103, 189);

/// The section "Per-line trust" of a session whose updates recorded trust; `None` when
/// none did. `band` is the control band (Hz); `backoff` the state's gain scale and
/// retreats, when known.
pub fn trust_section(
    records: &[UpdateTrust],
    band: (f64, f64),
    backoff: Option<(f64, Vec<usize>)>,
) -> Option<Section> {
    let last = records.last()?;
    let tracked = records.iter().any(|u| u.trust.estimate_var.is_some());
    Some(Section {
        title: "Per-line trust (robust iteration)".into(),
        text: trust_text(records, last, tracked, backoff),
        tables: vec![trust_table(records, band, tracked)],
        figures: trust_figures(last),
    })
}

/// What the gain does, whether the residuals were tracked and what back-off did.
fn trust_text(
    records: &[UpdateTrust],
    last: &UpdateTrust,
    tracked: bool,
    backoff: Option<(f64, Vec<usize>)>,
) -> Vec<String> {
    let mut text = vec![format!(
        "Each update corrected the error line by line with the gain g = 1 - kappa N/E \
         (clipped to 0..1): N is the noise floor the identification measured from its \
         repeated halves (what no drive can correct), E the error's PSD. Lines whose error \
         is only noise are left alone (g near 0) instead of being filled with the last \
         play's noise. {} of the updates recorded trust; the figure shows update {}.",
        records.len(),
        last.number
    )];
    if tracked {
        text.push(
            "The residuals were tracked: E is the PSD of a per-line estimate of the \
             repeatable error (the previous estimate less what the FRF predicts the update \
             changed, combined with the new play in proportion to their variances), and N \
             the variance of that estimate. It is the noise floor on a line just \
             re-measured and falls as plays average on a line the updates leave alone, so \
             a residual under the noise is corrected once it stands out."
                .into(),
        );
    }
    if let Some((scale, retreats)) = backoff {
        text.push(if retreats.is_empty() {
            format!("Back-off: no update was worse than the best; gain scale {scale:.3}.")
        } else {
            format!(
                "Back-off: updates {} went back towards the best drive after a worse error; \
                 gain scale now {scale:.3}.",
                retreats
                    .iter()
                    .map(|r| r.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        });
    }
    text
}

/// Per update and DOF in `band`: mean coherence and gain, the share of lines held
/// back, and with tracking the estimate's variance over the noise floor.
fn trust_table(records: &[UpdateTrust], band: (f64, f64), tracked: bool) -> Table {
    let mut rows = Vec::new();
    for u in records {
        for (d, dof) in u.trust.dofs.iter().enumerate() {
            let f = &u.trust.freq;
            let mut row = vec![
                u.number.to_string(),
                dof.clone(),
                format!("{:.3}", band_mean(f, &u.trust.coherence[d], band)),
                format!("{:.3}", band_mean(f, &u.trust.gain[d], band)),
                format!("{:.1} %", 100.0 * held_fraction(f, &u.trust.gain[d], band)),
            ];
            if tracked {
                row.push(match &u.trust.estimate_var {
                    Some(v) => format!(
                        "{:.3}",
                        band_mean(f, &v[d], band) / band_mean(f, &u.trust.noise_psd[d], band)
                    ),
                    None => "-".into(),
                });
            }
            rows.push(row);
        }
    }
    let mut header = ["update", "DOF", "coherence", "mean gain", "held back"]
        .map(String::from)
        .to_vec();
    if tracked {
        header.push("estimate variance / noise floor".into());
    }
    Table {
        caption: format!(
            "Trust per update and DOF in the band {}-{} Hz: mean SI coherence, mean gain, \
             share of lines held back (gain < 0.5){}",
            band.0,
            band.1,
            if tracked {
                ", and the tracked estimate's mean variance over the mean noise floor"
            } else {
                ""
            }
        ),
        header,
        rows,
    }
}

/// The two panels of DOF `d` of `t`: gain and coherence per line; the error's PSD
/// against the noise floor (and the tracked estimate's variance).
fn trust_panels(t: &LineTrust, d: usize) -> [Panel; 2] {
    let dof = &t.dofs[d];
    let line =
        |label: &str, y: &[f64], color| Series::line(label, t.freq.clone(), y.to_vec(), color);
    let mut p = LinePanel::new(
        format!("{dof}: gain and coherence per line"),
        Axis::log("Frequency [Hz]"),
        Axis::linear("[-]").with_range(0.0, 1.05),
        vec![
            line("SI coherence", &t.coherence[d], palette::SI),
            line("update gain", &t.gain[d], GAIN).width(2),
        ],
    );
    p.hlines.push(HLine {
        y: 0.5,
        label: "0.5".into(),
        color: palette::ERROR,
        width: 1,
    });
    let psd = vec![
        line("error PSD", &t.error_psd[d], palette::LAST),
        line("noise floor", &t.noise_psd[d], palette::ERROR),
    ]
    .into_iter()
    .chain(
        t.estimate_var
            .as_ref()
            .map(|v| line("tracked estimate's variance", &v[d], palette::SI)),
    )
    .collect();
    [
        Panel::Line(p),
        Panel::Line(LinePanel::new(
            format!("{dof}: error and noise floor"),
            Axis::log("Frequency [Hz]"),
            Axis::log("PSD [unit^2/Hz]"),
            psd,
        )),
    ]
}

/// The figure of the last recorded trust: one for a few DOFs, one folded figure per
/// DOF (its two panels, opened on demand) for more.
fn trust_figures(last: &UpdateTrust) -> Vec<Figure> {
    let t = &last.trust;
    let panels = (0..t.dofs.len())
        .flat_map(|d| trust_panels(t, d).map(|p| (d, p)))
        .collect();
    let fig = Figure::new(
        "trust",
        FigureKind::Other,
        format!("Per-line trust of update {}", last.number),
        "Left: the SI coherence and the gain the update applied per line. Right: the \
         error's PSD against the noise floor (and, with tracking, the variance of the \
         tracked estimate, which takes its place in the gain); where they meet, the gain \
         falls to zero.",
        vec![],
        2,
    );
    per_dof_figures(&t.dofs, fig, panels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trust(gain: Vec<f64>) -> LineTrust {
        let n = gain.len();
        LineTrust {
            dofs: vec!["Z".into()],
            freq: (1..=n).map(|k| k as f64).collect(),
            coherence: vec![vec![0.9; n]],
            noise_psd: vec![vec![1e-12; n]],
            error_psd: vec![vec![1e-10; n]],
            gain: vec![gain],
            estimate_var: None,
        }
    }

    fn record(number: usize, trust: Option<LineTrust>) -> UpdateRecord {
        UpdateRecord {
            number,
            stage: "z".into(),
            updated: vec!["Z".into()],
            errors: Default::default(),
            levels: Default::default(),
            error: 0.01,
            monitors: Default::default(),
            drive_scale: 1.0,
            trust,
            damage: None,
        }
    }

    #[test]
    fn the_table_counts_held_lines_in_band() {
        let t = trust(vec![1.0, 0.2, 0.9, 0.0]);
        let recs = history_trust(&[record(1, Some(t)), record(2, None)]);
        assert_eq!(recs.len(), 1);
        assert_eq!(recs[0].number, 1);
        let sec = trust_section(&recs, (1.0, 3.0), Some((0.5, vec![4]))).unwrap();
        let row = &sec.tables[0].rows[0];
        // lines 1, 2, 3 in band: gains 1.0, 0.2, 0.9 -> mean 0.7, one of three held
        assert_eq!(row[3], "0.700");
        assert_eq!(row[4], "33.3 %");
        assert!(sec.text[1].contains("updates 4"), "{}", sec.text[1]);
        assert_eq!(sec.figures[0].panels.len(), 2);
    }

    #[test]
    fn tracked_residuals_show_their_variance_against_the_floor() {
        let mut t = trust(vec![1.0, 0.2, 0.9, 0.0]);
        t.estimate_var = Some(vec![vec![0.25e-12; 4]]);
        let recs = history_trust(&[record(1, Some(trust(vec![1.0; 4]))), record(2, Some(t))]);
        let sec = trust_section(&recs, (1.0, 3.0), None).unwrap();
        let table = &sec.tables[0];
        assert_eq!(
            table.header.last().unwrap(),
            "estimate variance / noise floor"
        );
        assert_eq!(
            table.rows[0].last().unwrap(),
            "-",
            "update 1 was not tracked"
        );
        assert_eq!(table.rows[1].last().unwrap(), "0.250");
        assert!(
            sec.text.iter().any(|x| x.contains("were tracked")),
            "{:?}",
            sec.text
        );
        let Panel::Line(p) = &sec.figures[0].panels[1] else {
            panic!("the second panel is the PSDs");
        };
        assert_eq!(
            p.series.len(),
            3,
            "error, noise floor and the estimate's variance"
        );
    }

    #[test]
    fn plain_sessions_have_no_trust_section() {
        assert!(trust_section(&history_trust(&[record(1, None)]), (1.0, 50.0), None).is_none());
    }
}
