//! Per-DOF metrics of a response against the target, and the spectra and formatting
//! every section shares.

use twr_core::metrics::{asd_error_db, peak_error, signal_rms_error};
use twr_core::spectra::{psd, WelchConfig};
use twr_core::{rms, Signals};
use twr_session::schema::ControlSpace;

use super::config::CfgView;
use super::files::Update;
use crate::model::{display_unit, palette, Rgb, Series};

/// Samples of `[start, end)` s.
pub(super) fn window_idx(fs: f64, len: usize, w: (f64, f64)) -> (usize, usize) {
    let a = ((w.0 * fs).round().max(0.0) as usize).min(len);
    let b = ((w.1 * fs).round().max(0.0) as usize).min(len);
    (a, b.max(a))
}

/// Per-DOF metrics of one response against the target.
#[derive(Debug, Clone, Default)]
pub(super) struct DofMetrics {
    pub(super) rel: f64,
    pub(super) signal: f64,
    pub(super) peak: f64,
    pub(super) max_db: Option<f64>,
    pub(super) response_rms: f64,
    /// Pseudo-damage ratio response/target per slope of `DEFAULT_SLOPES` (rainflow,
    /// Basquin); empty for a zero target.
    pub(super) damage: Vec<f64>,
}

pub(super) struct Ctx {
    pub(super) fs: f64,
    pub(super) band: (f64, f64),
    pub(super) welch: WelchConfig,
    pub(super) dofs: Vec<String>,
    pub(super) units: Vec<String>,
    pub(super) target: Signals,
    /// Normaliser of each DOF's relative error (own target rms, or the largest one for a
    /// zero target: the engine's rule).
    pub(super) norm: Vec<f64>,
    pub(super) zero_target: Vec<bool>,
}

impl Ctx {
    /// The context of `target` (in the space's DOFs): its units (the file's, else the
    /// space's, else m), the band and Welch block of the configuration, and each DOF's
    /// normaliser (the engine's rule: its own rms, or the largest for a zero target).
    pub(super) fn new(target: Signals, space: Option<&ControlSpace>, cv: &CfgView) -> Ctx {
        let dofs: Vec<String> = target.names().to_vec();
        let units: Vec<String> = target
            .units()
            .iter()
            .enumerate()
            .map(|(i, u)| {
                if !u.is_empty() {
                    u.clone()
                } else {
                    space
                        .and_then(|s| s.units.get(i).cloned())
                        .unwrap_or_else(|| "m".into())
                }
            })
            .collect();
        let trms: Vec<f64> = target.data().iter().map(|c| rms(c)).collect();
        let tmax = trms.iter().cloned().fold(0.0, f64::max);
        let zero_target: Vec<bool> = trms.iter().map(|&r| r <= 1e-9 * tmax).collect();
        let norm: Vec<f64> = trms
            .iter()
            .zip(&zero_target)
            .map(|(&r, &z)| if z { tmax } else { r })
            .collect();
        let block = cv.block.min(target.len()) & !1;
        Ctx {
            fs: target.fs(),
            band: cv.band,
            welch: WelchConfig::with_block(block.max(16)),
            dofs,
            units,
            target,
            norm,
            zero_target,
        }
    }

    pub(super) fn metrics(&self, resp: &Signals) -> Vec<DofMetrics> {
        (0..self.dofs.len())
            .map(|i| {
                let t = self.target.channel(i);
                let r = resp.channel(i);
                let n = t.len().min(r.len());
                let (t, r) = (&t[..n], &r[..n]);
                let e: Vec<f64> = t.iter().zip(r).map(|(a, b)| a - b).collect();
                let rel = if self.norm[i] > 0.0 {
                    rms(&e) / self.norm[i]
                } else {
                    f64::NAN
                };
                let max_db = if self.zero_target[i] || n < self.welch.block {
                    None
                } else {
                    asd_error_db(t, r, self.fs, &self.welch)
                        .ok()
                        .and_then(|a| a.max_abs_db(self.band.0, self.band.1))
                };
                DofMetrics {
                    rel,
                    signal: if self.zero_target[i] {
                        f64::NAN
                    } else {
                        signal_rms_error(t, r)
                    },
                    peak: if self.zero_target[i] {
                        f64::NAN
                    } else {
                        peak_error(t, r)
                    },
                    max_db,
                    response_rms: rms(r),
                    damage: if self.zero_target[i] {
                        Vec::new()
                    } else {
                        twr_core::durability::channel_damage(
                            &self.dofs[i],
                            t,
                            r,
                            &twr_core::durability::DEFAULT_SLOPES,
                        )
                        .map(|c| c.ratios())
                        .unwrap_or_default()
                    },
                }
            })
            .collect()
    }

    /// (display factor, display unit) of DOF `i`.
    pub(super) fn unit(&self, i: usize) -> (f64, String) {
        display_unit(self.units.get(i).map_or("", String::as_str))
    }

    pub(super) fn psd(&self, x: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        if x.len() < self.welch.block {
            return None;
        }
        psd(x, self.fs, &self.welch).ok()
    }
}

/// The first and the last played update's responses, with their legend labels.
pub(super) struct Played<'a> {
    /// The first update's response and label, when it is not also the last.
    pub(super) first: Option<(&'a Signals, String)>,
    /// The last update's response and label.
    pub(super) last: (&'a Signals, String),
}

impl<'a> Played<'a> {
    /// The responses of `first` and `last` (both played).
    pub(super) fn new(first: &'a Update, last: &'a Update) -> Self {
        let response = |u: &'a Update| u.response.as_ref().expect("played");
        Played {
            first: (first.number != last.number)
                .then(|| (response(first), format!("update {}", first.number))),
            last: (response(last), format!("update {} (last)", last.number)),
        }
    }

    /// The series `make` draws of DOF `i` of the first (thin, in [`palette::FIRST`])
    /// and the last response (`last_width` wide, in [`palette::LAST`]).
    pub(super) fn series<T>(
        &self,
        i: usize,
        last_width: u32,
        make: impl Fn(&[f64], &str, Rgb, u32) -> Option<T>,
    ) -> Vec<T> {
        let first = self
            .first
            .as_ref()
            .and_then(|(r, l)| make(r.channel(i), l, palette::FIRST, 1));
        let (r, l) = &self.last;
        first
            .into_iter()
            .chain(make(r.channel(i), l, palette::LAST, last_width))
            .collect()
    }
}

/// ASD series in display units (`unit^2/Hz`), skipping the 0 Hz line.
pub(super) fn asd_series(
    ctx: &Ctx,
    i: usize,
    x: &[f64],
    label: &str,
    color: Rgb,
    width: u32,
) -> Option<Series> {
    let (f, p) = ctx.psd(x)?;
    let (k, _) = ctx.unit(i);
    let (f, p): (Vec<f64>, Vec<f64>) = f
        .into_iter()
        .zip(p)
        .skip(1)
        .map(|(f, p)| (f, p * k * k))
        .unzip();
    Some(Series::line(label, f, p, color).width(width))
}

pub(super) fn db_series(ctx: &Ctx, i: usize, r: &[f64], label: &str, color: Rgb) -> Option<Series> {
    let t = ctx.target.channel(i);
    let n = t.len().min(r.len());
    if n < ctx.welch.block {
        return None;
    }
    let a = asd_error_db(&t[..n], &r[..n], ctx.fs, &ctx.welch).ok()?;
    let (f, y): (Vec<f64>, Vec<f64>) = a
        .freq_hz
        .iter()
        .zip(&a.db)
        .skip(1)
        .map(|(&f, d)| (f, d.unwrap_or(f64::NAN)))
        .unzip();
    Some(Series::line(label, f, y, color).width(2))
}

pub(super) fn shade_outside(band: (f64, f64), fmax: f64) -> Vec<(f64, f64)> {
    vec![(1e-6, band.0), (band.1, fmax.max(band.1) * 10.0)]
}
