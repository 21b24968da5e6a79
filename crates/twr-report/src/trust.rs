//! The robust iteration's per-line trust (`history[i].trust` of a session's
//! `summary.json`, type [`LineTrust`] of twr-iter): where the update believed the error
//! and where it left lines alone because their error was noise, and the back-off.

use twr_session::schema::{LineTrust, UpdateRecord};

use crate::model::{
    palette, Axis, Figure, FigureKind, HLine, LinePanel, Panel, Rgb, Section, Series, Table,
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
    let t = &last.trust;
    let mut sec = Section {
        title: "Per-line trust (robust iteration)".into(),
        ..Section::default()
    };
    sec.text.push(format!(
        "Each update corrected the error line by line with the gain g = 1 - kappa N/E \
         (clipped to 0..1): N is the noise floor the identification measured from its \
         repeated halves (what no drive can correct), E the error's PSD. Lines whose error \
         is only noise are left alone (g near 0) instead of being filled with the last \
         play's noise. {} of the updates recorded trust; the figure shows update {}.",
        records.len(),
        last.number
    ));
    let tracked = records.iter().any(|u| u.trust.estimate_var.is_some());
    if tracked {
        sec.text.push(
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
        sec.text.push(if retreats.is_empty() {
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
    sec.tables.push(Table {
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
    });
    let mut panels = Vec::new();
    for (d, dof) in t.dofs.iter().enumerate() {
        let mut p = LinePanel::new(
            format!("{dof}: gain and coherence per line"),
            Axis::log("Frequency [Hz]"),
            Axis::linear("[-]").with_range(0.0, 1.05),
            vec![
                Series::line(
                    "SI coherence",
                    t.freq.clone(),
                    t.coherence[d].clone(),
                    palette::SI,
                ),
                Series::line("update gain", t.freq.clone(), t.gain[d].clone(), GAIN).width(2),
            ],
        );
        p.hlines.push(HLine {
            y: 0.5,
            label: "0.5".into(),
            color: palette::ERROR,
            width: 1,
        });
        panels.push(Panel::Line(p));
        panels.push(Panel::Line(LinePanel::new(
            format!("{dof}: error and noise floor"),
            Axis::log("Frequency [Hz]"),
            Axis::log("PSD [unit^2/Hz]"),
            vec![
                Series::line(
                    "error PSD",
                    t.freq.clone(),
                    t.error_psd[d].clone(),
                    palette::LAST,
                ),
                Series::line(
                    "noise floor",
                    t.freq.clone(),
                    t.noise_psd[d].clone(),
                    palette::ERROR,
                ),
            ]
            .into_iter()
            .chain(t.estimate_var.as_ref().map(|v| {
                Series::line(
                    "tracked estimate's variance",
                    t.freq.clone(),
                    v[d].clone(),
                    palette::SI,
                )
            }))
            .collect(),
        )));
    }
    let fig = Figure::new(
        "trust",
        FigureKind::Other,
        format!("Per-line trust of update {}", last.number),
        "Left: the SI coherence and the gain the update applied per line. Right: the \
         error's PSD against the noise floor (and, with tracking, the variance of the \
         tracked estimate, which takes its place in the gain); where they meet, the gain \
         falls to zero.",
        panels,
        2,
    );
    if t.dofs.len() <= FEW_DOFS {
        sec.figures.push(fig);
    } else {
        // Many DOFs: one folded figure each (its two panels), opened on demand.
        for (d, dof) in t.dofs.iter().enumerate() {
            let mut f = fig.clone();
            f.id = format!("trust-{}", file_safe(dof));
            f.title = format!("{dof}: {}", fig.title);
            f.panels = fig.panels[2 * d..2 * d + 2].to_vec();
            sec.figures.push(f.collapsed());
        }
    }
    Some(sec)
}

/// Up to this many DOFs share one trust figure; more get one folded figure each.
const FEW_DOFS: usize = 4;

/// `name` with every character but ASCII letters and digits replaced by `_` (figure ids
/// name PNG files).
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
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
