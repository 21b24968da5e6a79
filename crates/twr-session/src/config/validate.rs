//! Holding a configuration to the ranges that make sense, before anything is written.
//! Every error names the key, its value and what is allowed.

use twr_core::Signals;
use twr_engine::inverse::Regularisation;

use crate::config::load::Prepared;
use crate::config::schema::RunConfig;
use crate::error::{config, SessionError};

/// `key = value` is refused unless `ok`; `range` says what is allowed.
fn in_range(key: &str, value: f64, ok: bool, range: &str) -> Result<(), SessionError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(config(key, format!("{key} = {value}: must be in {range}")))
    }
}

/// `key` in the open interval `(lo, hi)`.
fn open_range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), SessionError> {
    in_range(key, v, v > lo && v < hi, &format!("({lo}, {hi})"))
}

/// `key` strictly positive (and finite).
fn positive(key: &str, v: f64) -> Result<(), SessionError> {
    in_range(key, v, v > 0.0, "(0, inf)")
}

/// `key` at least zero (and finite).
fn non_negative(key: &str, v: f64) -> Result<(), SessionError> {
    in_range(key, v, v >= 0.0, "[0, inf)")
}

/// `key` (a count) at least `min`.
fn at_least(key: &str, v: usize, min: usize) -> Result<(), SessionError> {
    if v >= min {
        Ok(())
    } else {
        Err(config(key, format!("{key} = {v}: must be at least {min}")))
    }
}

/// A frequency band `[lo, hi]` Hz: two increasing numbers inside (0, fs/2].
fn band_range(key: &str, (lo, hi): (f64, f64), fs: f64) -> Result<(), SessionError> {
    let ny = fs / 2.0;
    if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo && hi <= ny {
        Ok(())
    } else {
        Err(config(key, format!(
            "{key} = [{lo}, {hi}] Hz: must be two increasing numbers with 0 < low < high <= fs/2 = {ny} Hz"
        )))
    }
}

impl RunConfig {
    /// Checks every numeric key against its allowed range, and the target `prepared`
    /// holds against the identification, before a session writes anything. The errors
    /// name the key, its value and the allowed range.
    ///
    /// The engine itself ([`Engine::new`]) accepts wider gains (studies of divergence
    /// and back-off play `c2` above 2); a configuration file run by a user is held to
    /// the ranges here.
    pub fn validate(&self, prepared: &Prepared) -> Result<(), SessionError> {
        self.validate_ranges(prepared.target.fs())?;
        self.validate_prepared(prepared)
    }

    /// The ranges of every numeric key ([`RunConfig::validate`]'s first half), for a
    /// target sampled at `fs` Hz: what can be checked before the engine is built.
    pub fn validate_ranges(&self, fs: f64) -> Result<(), SessionError> {
        self.validate_iteration()?;
        // Also checked by the engine; here so that the error names the file.
        self.iteration.validate()?;
        self.robust.validate(&self.si)?;
        self.validate_inverse(fs)?;
        self.validate_si(fs)?;
        self.validate_limits()?;
        self.validate_space(fs)
    }

    /// The checks that need the prepared engine and target ([`RunConfig::validate`]'s
    /// second half): the SI block within the record, a target that can be reproduced.
    pub fn validate_prepared(&self, prepared: &Prepared) -> Result<(), SessionError> {
        let record = prepared.engine.target().len();
        if self.si.block > record {
            return Err(config("si.block", format!(
                "si.block = {}: must be at most the record's {record} samples (the target with iteration.pad_s)",
                self.si.block
            )));
        }
        validate_target(&prepared.target, self.si.block)
    }

    fn validate_iteration(&self) -> Result<(), SessionError> {
        let it = &self.iteration;
        open_range("iteration.c1", it.c1, 0.0, 2.0)?;
        open_range("iteration.c2", it.c2, 0.0, 2.0)?;
        at_least("iteration.updates", it.updates, 1)?;
        at_least("iteration.max_updates", it.max_updates, 1)?;
        at_least("iteration.divergence_updates", it.divergence_updates, 1)?;
        non_negative("iteration.divergence_tolerance", it.divergence_tolerance)?;
        if let Some(g) = it.error_goal {
            open_range("iteration.error_goal", g, 0.0, 1.0)?;
        }
        let lv = it.two_stage.level;
        in_range(
            "iteration.two_stage.level",
            lv,
            lv > 0.0 && lv <= 1.0,
            "(0, 1]",
        )?;
        at_least("iteration.two_stage.z_updates", it.two_stage.z_updates, 1)?;
        non_negative("iteration.pad_s[0]", it.pad_s.0)?;
        non_negative("iteration.pad_s[1]", it.pad_s.1)
    }

    fn validate_inverse(&self, fs: f64) -> Result<(), SessionError> {
        let inv = &self.inverse;
        match inv.regularisation {
            Regularisation::TruncatedSvd { rel_threshold } => open_range(
                "inverse.regularisation.rel_threshold",
                rel_threshold,
                0.0,
                1.0,
            )?,
            Regularisation::Tikhonov { rel } => {
                open_range("inverse.regularisation.rel", rel, 0.0, 1.0)?
            }
        }
        band_range("inverse.band", inv.band, fs)?;
        non_negative("inverse.rolloff[0]", inv.rolloff.0)?;
        non_negative("inverse.rolloff[1]", inv.rolloff.1)?;
        let width = inv.band.1 - inv.band.0;
        let r = inv.rolloff.0 + inv.rolloff.1;
        in_range(
            "inverse.rolloff (sum)",
            r,
            r <= width,
            &format!("[0, {width}] Hz, the width of inverse.band"),
        )?;
        if let Some(c) = inv.coherence_gain {
            in_range("inverse.coherence_gain", c, c > 0.0 && c <= 1.0, "(0, 1]")?;
        }
        if !(1..=64).contains(&inv.oversample) {
            return Err(config(
                "inverse.oversample",
                format!(
                    "inverse.oversample = {}: must be in [1, 64]",
                    inv.oversample
                ),
            ));
        }
        let t = inv.kernel_taper;
        in_range(
            "inverse.kernel_taper",
            t,
            (0.0..=0.5).contains(&t),
            "[0, 0.5]",
        )
    }

    fn validate_si(&self, fs: f64) -> Result<(), SessionError> {
        let si = &self.si;
        band_range("si.band", si.band, fs)?;
        non_negative("si.taper_s", si.taper_s)?;
        if let Some(l) = si.level {
            positive("si.level", l)?;
        }
        for (dof, l) in &si.levels {
            positive(&format!("si.levels.{dof}"), *l)?;
        }
        non_negative("si.zero_target_level", si.zero_target_level)?;
        if let Some(l) = si.refine_zero_target_level {
            non_negative("si.refine_zero_target_level", l)?;
        }
        let c = si.coherence_warn;
        in_range("si.coherence_warn", c, (0.0..=1.0).contains(&c), "[0, 1]")?;
        let k = si.condition_warn;
        in_range("si.condition_warn", k, k >= 1.0, "[1, inf)")?;
        Ok(si.validate(fs)?)
    }

    fn validate_limits(&self) -> Result<(), SessionError> {
        let l = &self.limits;
        for (key, v) in [
            ("limits.displacement", l.displacement),
            ("limits.velocity", l.velocity),
            ("limits.acceleration", l.acceleration),
        ] {
            if let Some(v) = v {
                positive(key, v)?;
            }
        }
        Ok(())
    }

    fn validate_space(&self, fs: f64) -> Result<(), SessionError> {
        let Some(space) = &self.space else {
            return Ok(());
        };
        for (dof, w) in &space.weights {
            positive(&format!("space.weights.{dof}"), *w)?;
        }
        for (dof, b) in &space.bands {
            band_range(&format!("space.bands.{dof}"), *b, fs)?;
        }
        Ok(())
    }
}

/// A target the iteration can reproduce: finite, at least one SI block long, and not
/// zero on every DOF (its errors would be 0/0).
pub fn validate_target(target: &Signals, block: usize) -> Result<(), SessionError> {
    if target.len() < block {
        return Err(config("target", format!(
            "target: {} samples ({:.3} s) is shorter than one SI block (si.block = {block} samples, {:.3} s)",
            target.len(),
            target.len() as f64 / target.fs(),
            block as f64 / target.fs()
        )));
    }
    for (name, x) in target.names().iter().zip(target.data()) {
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(config(
                "target",
                format!(
                    "target channel '{name}' sample {k} is {}: a target must be finite",
                    x[k]
                ),
            ));
        }
    }
    if target.data().iter().all(|x| x.iter().all(|v| *v == 0.0)) {
        return Err(config(
            "target",
            format!(
                "target: every DOF ({}) is all zero; there is nothing to reproduce",
                target.names().join(", ")
            ),
        ));
    }
    Ok(())
}
