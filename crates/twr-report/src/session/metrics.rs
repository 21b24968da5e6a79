//! Per-DOF metrics of a response against the target, and the spectra and formatting
//! every section shares.

use twr_core::metrics::{asd_error_db, peak_error, signal_rms_error};
use twr_core::spectra::{psd, WelchConfig};
use twr_core::{rms, Signals};

use crate::model::{display_unit, Figure, Panel, Rgb, Series};

/// Samples of `[start, end)` s.
pub(super) fn window_idx(fs: f64, len: usize, w: (f64, f64)) -> (usize, usize) {
    let a = ((w.0 * fs).round().max(0.0) as usize).min(len);
    let b = ((w.1 * fs).round().max(0.0) as usize).min(len);
    (a, b.max(a))
}

/// Significant-digit formatting for tables (4 digits).
pub fn fmt_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return if v.is_nan() { "-".into() } else { "inf".into() };
    }
    if v == 0.0 {
        return "0".into();
    }
    let e = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&e) {
        let d = sig.saturating_sub(1);
        return format!("{v:.d$e}");
    }
    let d = (sig as i32 - 1 - e).clamp(0, 12) as usize;
    format!("{v:.d$}")
}

pub(super) fn pct(v: f64) -> String {
    fmt_sig(100.0 * v, 4)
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

/// Up to this many DOFs share one figure of each per-channel kind; more get one folded
/// figure per DOF (a 12-channel figure of 24 panels cannot be read).
pub(super) const FEW_DOFS: usize = 4;

/// The figures of per-DOF `panels` (DOF index, panel) made like `proto`: one figure of
/// them all for a few DOFs; for more, one folded figure per DOF, its id and title
/// naming the DOF.
pub(super) fn per_dof_figures(
    ctx: &Ctx,
    proto: Figure,
    panels: Vec<(usize, Panel)>,
) -> Vec<Figure> {
    if ctx.dofs.len() <= FEW_DOFS {
        let mut f = proto;
        f.panels = panels.into_iter().map(|(_, p)| p).collect();
        return vec![f];
    }
    let mut out: Vec<Figure> = Vec::new();
    for (i, p) in panels {
        match out.last_mut() {
            Some(f) if f.id == dof_id(&proto.id, &ctx.dofs[i]) => f.panels.push(p),
            _ => {
                let mut f = proto.clone();
                f.id = dof_id(&proto.id, &ctx.dofs[i]);
                f.title = format!("{}: {}", ctx.dofs[i], proto.title);
                f.panels = vec![p];
                out.push(f.collapsed());
            }
        }
    }
    for f in &mut out {
        f.columns = f.columns.min(f.panels.len()).max(1);
    }
    out
}

/// A file-name-safe figure id for DOF `dof` of figure `id`.
fn dof_id(id: &str, dof: &str) -> String {
    let safe: String = dof
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("{id}-{safe}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    pub(super) fn table_numbers_keep_four_significant_digits() {
        assert_eq!(fmt_sig(20.0535, 4), "20.05");
        assert_eq!(fmt_sig(0.8223, 4), "0.8223");
        assert_eq!(fmt_sig(3.198458e-5, 4), "3.198e-5");
        assert_eq!(fmt_sig(-0.2154, 4), "-0.2154");
        assert_eq!(fmt_sig(0.0, 4), "0");
        assert_eq!(fmt_sig(f64::NAN, 4), "-");
    }
}
