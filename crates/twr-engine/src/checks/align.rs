//! Recordings longer than their drive: where a recorder's copy of a drive channel says
//! the drive starts, how far the copy lags beyond the whole-sample cut, and reading a
//! response to another timing (`[files].align` of an offline session). Pure functions
//! of signals; the session reads the files and records the [`Alignment`].

use serde::{Deserialize, Serialize};
use twr_core::Signals;

use crate::checks::{sample_at, Rejected, Rejection};

/// The drive a recording answers, as far as the checks need it.
#[derive(Debug, Clone, Copy)]
pub struct DriveRef<'a> {
    /// Its file in the session, for messages.
    pub file: &'a str,
    /// Its samples.
    pub samples: usize,
    /// Its sample rate, Hz.
    pub fs: f64,
}

/// The recorder channel holding a copy of a drive channel (`[files].align`).
#[derive(Debug, Clone, Copy)]
pub struct CopyOf<'a> {
    /// The recorder channel (after renaming).
    pub channel: &'a str,
    /// The drive channel it copies (engine name).
    pub drive: &'a str,
}

fn misaligned(reason: String) -> Rejection {
    Rejection::new(Rejected::Misaligned, reason)
}

/// A recording's copy of its drive channel must correlate with the drive at least this
/// well where it is cut ([`FilesConfig::align`]). A recorder clocked with the
/// controller reproduces the command to its resolution (16 bits: 1 - 1e-8); one on a
/// clock of its own samples up to half a sample off, which costs about 0.016 for white
/// noise to 100 Hz at 1 kHz (and drifts: 50 ppm is 3 samples over 60 s at 1 kHz, which
/// can fall below this). A response, or the identification drive's copy given for an
/// update's, correlates far less; but the copy of another update's drive of the same
/// session, once the iteration has converged, can correlate above it: the cut finds
/// where the drive is, not which drive was played (the FRF check judges the response).
pub const MIN_ALIGN_CORRELATION: f64 = 0.95;

/// The best other place in the recording where the drive channel fits must fit at least
/// this many times worse (in `1 - correlation`) than the chosen one, or the cut is
/// ambiguous: a drive played twice in one recording, or a drive that repeats itself
/// within what the recorder's lead allows.
pub const MIN_ALIGN_CONTRAST: f64 = 10.0;

/// A copy whose `1 - correlation` is below this counts as exact in
/// [`MIN_ALIGN_CONTRAST`] (a 16-bit recorder gives about 1e-8), so that a second exact
/// copy is ambiguous too.
const ALIGN_RESOLUTION: f64 = 1e-6;

/// The most the recorded copy's sub-sample delay ([`Alignment::fraction`]) may move from
/// the first cut response's before `next` warns, samples: a recorder on the
/// controller's clock keeps it to its quantisation (below 1e-3); one on a clock of its
/// own moves it by up to a sample from play to play.
pub const MAX_SUBSAMPLE_SHIFT: f64 = 0.05;

/// The warning of a recorder whose sub-sample timing moved by more than
/// [`MAX_SUBSAMPLE_SHIFT`] since the first cut response (`first`: its play and delay),
/// with the phase that costs at `f_hi` Hz (the top of the SI band) at `fs` Hz.
fn timing_warning(first: (&str, f64), now: f64, f_hi: f64, fs: f64) -> Option<String> {
    // Not modulo a sample: a lag near half a sample cut at the other neighbour gives
    // the engine a response a whole sample apart in timing, which is what it sees.
    let shift = now - first.1;
    if shift.abs() <= MAX_SUBSAMPLE_SHIFT {
        return None;
    }
    Some(format!(
        "the recorder's copy of the command lags the drive by {} samples beyond the cut, {} at {}: a shift of {} samples, {:.1} degrees of phase at {f_hi} Hz (the top of the SI band), which the iteration takes for the rig's response; a recorder on a clock of its own starts between two of the controller's samples at every play: record on the controller's sample clock",
        lag_text(now),
        lag_text(first.1),
        first.0,
        lag_text(shift),
        360.0 * shift.abs() * f_hi / fs
    ))
}

/// The warning of a recorder whose copy lags the drive by more than
/// [`MAX_SUBSAMPLE_SHIFT`] samples more in the second half of a drive of `n` samples
/// than in the first (`drift`): its clock runs at another rate than the controller's.
fn drift_warning(drift: f64, n: usize, f_hi: f64, fs: f64) -> Option<String> {
    if drift.abs() <= MAX_SUBSAMPLE_SHIFT {
        return None;
    }
    let ppm = drift / (n / 2) as f64 * 1e6;
    Some(format!(
        "the recorder's copy of the command lags the drive by {} samples more in the second half of the drive than in the first: its clock runs {:.0} ppm {} than the controller's, {:.1} degrees of phase at {f_hi} Hz (the top of the SI band) over the drive, which the iteration takes for the rig's response: record on the controller's sample clock, or set [files].align.resample to read each response to the controller's rate",
        lag_text(drift),
        ppm.abs(),
        if ppm > 0.0 { "faster" } else { "slower" },
        360.0 * 2.0 * drift.abs() * f_hi / fs
    ))
}

/// The warning of a copy whose lag moves by a sample or more between the halves of the
/// drive (`twr_core::align::lag_drift` cannot follow it), for a drive of `n` samples.
fn large_drift_warning(n: usize) -> String {
    format!(
        "the recorder's copy of the command lags the drive in one half of the drive by a sample or more beyond the other ({n} samples): its clock runs at another rate than the controller's by {:.0} ppm or more, which neither the cut nor [files].align.resample corrects: record on the controller's sample clock",
        1e6 / (n / 2) as f64
    )
}

/// What a step warns of about the timing of the cut response `a` (none, one or both,
/// joined): its lag moved since the first cut response (`first`: that one's play and
/// lag), unless `align.resample` read it to that timing; and its drift within the play,
/// unless `resample` corrected it. `f_hi`: the top of the SI band, Hz.
pub fn alignment_warning(
    first: Option<(&str, f64)>,
    a: &Alignment,
    f_hi: f64,
    drive: &DriveRef<'_>,
) -> Option<String> {
    let shift = match (first, a.fraction) {
        (Some(first), Some(f)) if a.shifted.is_none() => timing_warning(first, f, f_hi, drive.fs),
        _ => None,
    };
    let drift = match a.drift {
        _ if a.corrected_rate.is_some() => None,
        Some(d) => drift_warning(d, drive.samples, f_hi, drive.fs),
        None if a.drift_beyond => Some(large_drift_warning(drive.samples)),
        None => None,
    };
    match (drift, shift) {
        (Some(d), Some(s)) => Some(format!("{d}; {s}")),
        (d, s) => d.or(s),
    }
}

/// A sub-sample lag, samples, signed to three decimals (`+0.000` for an exact copy,
/// never `-0.000`).
pub fn lag_text(samples: f64) -> String {
    let f = if samples.abs() < 5e-4 { 0.0 } else { samples };
    format!("{f:+.3}")
}

/// Where a recording longer than its drive was cut ([`FilesConfig::align`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// Sample of the recording at which the drive starts.
    pub offset: usize,
    /// The same in seconds.
    pub offset_s: f64,
    /// Samples in the recording (the drive has fewer, or as many).
    pub recorded_samples: usize,
    /// Correlation of the recorded copy with the drive channel there.
    pub correlation: f64,
    /// How far the recorded copy lags the drive beyond the whole-sample cut, samples
    /// (`twr_core::align::subsample_delay`); constant from play to play for a recorder
    /// on the controller's clock (none in files of earlier versions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fraction: Option<f64>,
    /// With `[files].align.resample`: the samples the response was read later by, to
    /// the first cut response's timing (`fraction` less that one's; at the drive's
    /// centre of energy where a drift is corrected too).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shifted: Option<f64>,
    /// How much more the copy lags in the second half of the drive than in the first
    /// (`twr_core::align::lag_drift`), samples: a recorder clock of another rate than
    /// the controller's (corrected by `resample`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift: Option<f64>,
    /// The rate the copy's lag grows at, samples per sample
    /// (`twr_core::align::lag_rate`; 2e-5: a recorder clock 20 ppm fast, its lag
    /// growing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate: Option<f64>,
    /// With `[files].align.resample`: the rate corrected (where the drift is
    /// measurable, 1e-3 samples a half or more).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corrected_rate: Option<f64>,
    /// A half of the drive lags a whole sample or more from the cut: a drift larger
    /// than `drift` can measure.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub drift_beyond: bool,
}

/// Where to cut `sig` (a recording, channels renamed) to the drive it answers: at the
/// sample where its copy of the drive channel (`copy`) matches `played` (the drive as
/// the rig played it) best; rejects a recording without such a copy, shorter than the
/// drive, or with the copy fitting in two places or at an end.
pub fn cut_recording(
    sig: &Signals,
    copy: &CopyOf<'_>,
    played: &Signals,
    pending: &DriveRef<'_>,
) -> Result<Alignment, Rejection> {
    let (x, d) = copy_and_drive(sig, copy, played, pending)?;
    let n = pending.samples;
    let Some(m) = twr_core::align::locate(x, d) else {
        return Err(misaligned(format!(
            "channel '{}' holds no variation, so it is no copy of drive '{}' ([files].align)",
            copy.channel, copy.drive
        )));
    };
    judge_fit(&m, x.len() - n + 1, sig.fs(), copy)?;
    let cut = &x[m.offset..m.offset + n];
    let trend = twr_core::align::lag_trend(d, cut);
    Ok(Alignment {
        offset: m.offset,
        offset_s: m.offset as f64 / sig.fs(),
        recorded_samples: x.len(),
        correlation: m.correlation,
        fraction: twr_core::align::subsample_delay(d, cut),
        shifted: None,
        drift: trend.and_then(|t| t.drift),
        rate: trend.and_then(|t| t.rate),
        corrected_rate: None,
        // Both halves measured, but not their drift: a half a whole sample or more off.
        drift_beyond: trend.is_some_and(|t| t.drift.is_none()),
    })
}

/// The recording's copy channel and the drive channel it copies: the copy present,
/// finite and at least the drive's length, the drive channel with some variation.
fn copy_and_drive<'a>(
    sig: &'a Signals,
    copy: &CopyOf<'_>,
    played: &'a Signals,
    pending: &DriveRef<'_>,
) -> Result<(&'a [f64], &'a [f64]), Rejection> {
    let Some(ci) = sig.index_of(copy.channel) else {
        return Err(misaligned(
            format!(
                "no channel '{}', the copy of drive '{}' that [files].align cuts the recording at (the file has: {})",
                copy.channel,
                copy.drive,
                sig.names().join(", ")
            ),
        ));
    };
    let x = sig.channel(ci);
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(misaligned(format!(
            "channel '{}' sample {k} is {}",
            copy.channel, x[k]
        )));
    }
    let n = pending.samples;
    if x.len() < n {
        return Err(misaligned(
            format!(
                "{} samples ({:.3} s), fewer than the drive {} it should answer ({n}, {:.3} s): with [files].align the recorder must start before the drive and stop after it",
                x.len(),
                x.len() as f64 / sig.fs(),
                pending.file,
                n as f64 / pending.fs
            ),
        ));
    }
    let d = played
        .by_name(copy.drive)
        .map_err(|e| misaligned(format!("[files].align: {e}")))?;
    if d.iter().all(|v| *v == d[0]) {
        return Err(misaligned(
            format!(
                "drive channel '{}' of {} holds no variation, so no recording can be cut at it; align on another drive channel ([files].align)",
                copy.drive, pending.file
            ),
        ));
    }
    Ok((x, d))
}

/// Rejects a fit `m` (over `lags` possible lags, of a recording at `fs` Hz) that is no
/// copy, is ambiguous (a second place fits almost as well), or sits at an end of the
/// recording short of a copy's exactness.
fn judge_fit(
    m: &twr_core::align::Match,
    lags: usize,
    fs: f64,
    copy: &CopyOf<'_>,
) -> Result<(), Rejection> {
    let at = |l: usize| sample_at(l, fs);
    // Which end of the recording the best fit sits at, when there is more than one lag:
    // the recorder may have started after the drive (first) or stopped before its end.
    let first = match m.offset {
        _ if lags == 1 => None,
        0 => Some(true),
        l if l == lags - 1 => Some(false),
        _ => None,
    };
    if m.correlation < MIN_ALIGN_CORRELATION {
        let (lo_at, lo) = m.lowest;
        let inverted = if -lo >= MIN_ALIGN_CORRELATION {
            format!(
                "; it holds the drive inverted (correlation {lo:.6} at {}): check the sign of the recorder channel",
                at(lo_at)
            )
        } else if let Some(f) = first {
            format!(
                "; the best fit is at the recording's {}",
                if f {
                    "first sample: did the recorder start after the drive?"
                } else {
                    "last possible sample: did the recorder stop before the drive's end?"
                }
            )
        } else {
            String::new()
        };
        return Err(misaligned(
            format!(
                "channel '{}' is no copy of drive '{}' ([files].align): its best correlation with it is {:.4} at {}, a recorded copy gives {MIN_ALIGN_CORRELATION} or more (a recorder on a clock of its own that drifts against the controller's gives less){inverted}",
                copy.channel,
                copy.drive,
                m.correlation,
                at(m.offset)
            ),
        ));
    }
    if let Some((l2, c2)) = m.runner_up {
        if 1.0 - c2 < MIN_ALIGN_CONTRAST * (1.0 - m.correlation).max(ALIGN_RESOLUTION) {
            return Err(misaligned(
                format!(
                    "ambiguous cut: drive '{}' fits channel '{}' at {} (correlation {:.6}) and almost as well at {} ({c2:.6}): the recording holds the drive twice, or the drive repeats itself; record one play per file",
                    copy.drive,
                    copy.channel,
                    at(m.offset),
                    m.correlation,
                    at(l2)
                ),
            ));
        }
    }
    // The best fit at an end, short of a copy's exactness: the fit is the drive shifted
    // by the samples the recorder missed.
    if let Some(f) = first.filter(|_| 1.0 - m.correlation > ALIGN_RESOLUTION) {
        let which = if f {
            "first sample: the recorder probably started after the drive"
        } else {
            "last possible sample: the recorder probably stopped before the drive's end"
        };
        return Err(misaligned(
            format!(
                "drive '{}' fits channel '{}' best at the recording's {which} (correlation {:.6}, short of a copy's); record from before the drive starts until after it ends",
                copy.drive, copy.channel, m.correlation
            ),
        ));
    }
    Ok(())
}

/// The recorded samples `align.resample` interpolates from around the cut, each side.
const RESAMPLE_MARGIN: usize = 64;

/// Rejects a recording that `align.resample` cannot read to another timing from recorded
/// samples alone: fewer than [`RESAMPLE_MARGIN`] samples before or after the drive.
/// (Every sample is finite: a `Signals` holds no other.)
pub fn judge_margins(sig: &Signals, start: usize, n: usize) -> Result<(), Rejection> {
    let m = RESAMPLE_MARGIN;
    let (before, after) = (start, sig.len() - (start + n));
    if before < m || after < m {
        return Err(misaligned(
            format!(
                "[files].align.resample reads each response from the {m} recorded samples around the drive, and this recording has {before} before the drive and {after} after it: start the recorder earlier and stop it later"
            ),
        ));
    }
    Ok(())
}

/// The drift below which `align.resample` reads a response by one shift, samples per
/// half drive (a clock within 1e-3 / 30000 = 0.03 ppm of the controller's over a drive
/// of 60000 samples).
const MIN_CORRECTED_DRIFT: f64 = 1e-3;

/// How `align.resample` reads the cut response `a` (its lag `fraction`, and its `rate`
/// measured at the drive's energy `centre`): `shift` samples later at its first sample,
/// `rate` more per sample, so that it lags by `reference` (the first response's lag;
/// the first response itself keeps its own) with no drift. Records the mean shift and
/// the rate corrected in `a`.
pub fn retiming(a: &mut Alignment, reference: Option<f64>, centre: f64) -> (Option<f64>, f64) {
    let Some(lag) = a.fraction else {
        return (None, 0.0);
    };
    let reference = reference.unwrap_or(lag);
    let rate = a
        .rate
        .filter(|_| a.drift.is_some_and(|d| d.abs() >= MIN_CORRECTED_DRIFT))
        .unwrap_or(0.0);
    // The same timing: the samples as recorded (interpolating would change their bits).
    if (lag - reference).abs() < 1e-9 && rate == 0.0 {
        return (None, 0.0);
    }
    a.shifted = Some(lag - reference);
    a.corrected_rate = (rate != 0.0).then_some(rate);
    (Some(lag - reference - rate * centre), rate)
}

/// The `n` samples of every channel of `sig` from `start`, read `shift` samples later
/// and `rate` more per sample (`twr_core::align::fractional_shift` or
/// `drifting_shift`, from the samples around the cut).
pub fn retime(sig: &Signals, start: usize, n: usize, shift: f64, rate: f64) -> Signals {
    use twr_core::align::{drifting_shift, fractional_shift};
    let data = (0..sig.n_channels())
        .map(|c| match rate {
            0.0 => fractional_shift(sig.channel(c), start, n, shift),
            r => drifting_shift(sig.channel(c), start, n, shift, r),
        })
        .collect();
    Signals::new(sig.fs(), sig.names().to_vec(), sig.units().to_vec(), data)
        .expect("the channels of a valid record, each n long")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retiming_reads_a_drifting_response_to_the_reference_lag_throughout() {
        use twr_core::align::{
            drifting_shift, energy_centre, lag_drift, lag_rate, subsample_delay,
        };
        // A drive of 2 Hz first and 80 Hz later (its lag is measured late in it),
        // recorded 0.3 samples late at its start by a clock 50 ppm fast, 200 samples
        // of margin each side; the identification lagged 0.1.
        let (n, margin, fs) = (8192usize, 200usize, 1024.0);
        let x = |t: f64| {
            if t < 4.0 {
                (2.0 * std::f64::consts::PI * 2.0 * t).sin()
            } else {
                0.3 * (2.0 * std::f64::consts::PI * 80.0 * t).sin()
            }
        };
        let (l0, rate, reference) = (0.3, 5e-5, 0.1);
        let drive: Vec<f64> = (0..n).map(|k| x(k as f64 / fs)).collect();
        let recording: Vec<f64> = (0..n + 2 * margin)
            .map(|m| {
                let k = m as f64 - margin as f64;
                x((k - l0 - rate * k) / fs)
            })
            .collect();
        let cut = &recording[margin..margin + n];
        let mut a = Alignment {
            offset: margin,
            offset_s: margin as f64 / fs,
            recorded_samples: recording.len(),
            correlation: 1.0,
            fraction: subsample_delay(&drive, cut),
            shifted: None,
            drift: lag_drift(&drive, cut),
            rate: lag_rate(&drive, cut),
            corrected_rate: None,
            drift_beyond: false,
        };
        let (shift, r) = retiming(&mut a, Some(reference), energy_centre(&drive));
        let out = drifting_shift(&recording, margin, n, shift.unwrap(), r);
        // What the identification's timing gives: the drive 0.1 samples late, evenly.
        let want: Vec<f64> = (0..n).map(|k| x((k as f64 - reference) / fs)).collect();
        let left = subsample_delay(&want, &out).unwrap();
        let drift = lag_drift(&want, &out).unwrap();
        assert!(left.abs() < 5e-3, "left {left}");
        assert!(drift.abs() < 5e-3, "drift {drift}");
        assert!((a.corrected_rate.unwrap() - rate).abs() < 0.03 * rate);
    }
}
