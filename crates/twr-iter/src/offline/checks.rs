//! The checks on a response file before a step takes it (see the module documentation
//! of [`super`], *Checks on a response*).

use super::*;

/// A refusal of the response `file`, for `reason`.
pub(super) fn refuse(file: &Path, reason: impl Into<String>) -> OfflineError {
    OfflineError::Refused {
        file: file.display().to_string(),
        reason: reason.into(),
    }
}

/// The longest run of consecutive samples exactly at the largest |value| (same sign).
pub(super) fn flat_top(x: &[f64]) -> (usize, usize, f64) {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (mut best, mut at, mut run) = (0usize, 0usize, 0usize);
    let mut sign = 0.0;
    for (i, &v) in x.iter().enumerate() {
        if peak > 0.0 && v.abs() == peak && (run == 0 || v == sign) {
            run += 1;
            sign = v;
        } else if peak > 0.0 && v.abs() == peak {
            run = 1;
            sign = v;
        } else {
            run = 0;
        }
        if run > best {
            best = run;
            at = i + 1 - run;
        }
    }
    (best, at, peak)
}

/// Refuses an RPC III file whose header says it is a drive (`TIME_TYPE = DRIVE`): a
/// drive file given as its own response.
pub(super) fn refuse_drive_header(path: &Path, f: &rpc3::Rpc3File) -> Result<(), OfflineError> {
    let drive = f.extra.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("TIME_TYPE") && v.trim().eq_ignore_ascii_case("DRIVE")
    });
    if drive {
        return Err(refuse(
            path,
            "its header says TIME_TYPE = DRIVE: it is a drive file, not a recorded response; give the file the recorder wrote",
        ));
    }
    Ok(())
}

/// Refuses a dead channel: every sample the same value (all zero, or a disconnected
/// transducer's constant), which no response to a played drive is.
pub(super) fn refuse_dead_channel(
    path: &Path,
    c: &str,
    unit: &str,
    x: &[f64],
) -> Result<(), OfflineError> {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if !x.is_empty() && lo == hi {
        return Err(refuse(
            path,
            format!(
                "dead channel: '{c}' is {lo:e} {unit} at every one of its {} samples; check the transducer and the recorder channel",
                x.len()
            ),
        ));
    }
    Ok(())
}

/// Refuses a response whose channels of the drive's names hold exactly the drive: the
/// drive file given as its own response.
pub(super) fn refuse_drive_as_response(
    path: &Path,
    resp: &Signals,
    drive: &Signals,
) -> Result<(), OfflineError> {
    let same: Vec<&String> = drive
        .names()
        .iter()
        .enumerate()
        .filter(|(i, n)| {
            resp.index_of(n)
                .is_some_and(|j| resp.channel(j) == drive.channel(*i))
        })
        .map(|(_, n)| n)
        .collect();
    if !same.is_empty() && same.len() == drive.n_channels() {
        return Err(refuse(
            path,
            format!(
                "channels {} hold exactly the drive they should answer: it is the drive file, not a recorded response",
                same.iter().map(|n| format!("'{n}'")).collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    Ok(())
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

/// What `next` warns of about the timing of the cut response `a` (none, one or both,
/// joined): its lag moved since the first cut response (`first`: that one's play and
/// lag), unless `align.resample` read it to that timing; and its drift within the play,
/// unless `resample` corrected it. `f_hi`: the top of the SI band, Hz.
pub(super) fn alignment_warning(
    first: Option<(&str, f64)>,
    a: &Alignment,
    f_hi: f64,
    pending: &PendingDrive,
) -> Option<String> {
    let shift = match (first, a.fraction) {
        (Some(first), Some(f)) if a.shifted.is_none() => timing_warning(first, f, f_hi, pending.fs),
        _ => None,
    };
    let drift = match a.drift {
        _ if a.corrected_rate.is_some() => None,
        Some(d) => drift_warning(d, pending.samples, f_hi, pending.fs),
        None if a.drift_beyond => Some(large_drift_warning(pending.samples)),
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

/// "sample K (T s)" of a record at `fs` Hz, as refusals name a place in a file.
fn sample_at(k: usize, fs: f64) -> String {
    format!("sample {k} ({:.3} s)", k as f64 / fs)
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

/// Cuts `sig` (a recording, channels renamed) to the drive it answers, at the sample
/// where its copy of the drive channel of `align` matches `played` (the drive as the
/// rig played it) best; refuses a recording without such a copy, shorter than the
/// drive, or with the copy fitting in two places.
fn align_recording(
    path: &Path,
    sig: &Signals,
    align: &AlignConfig,
    played: &Signals,
    pending: &PendingDrive,
) -> Result<Alignment, OfflineError> {
    let Some(ci) = sig.index_of(&align.channel) else {
        return Err(refuse(
            path,
            format!(
                "no channel '{}', the copy of drive '{}' that [files].align cuts the recording at (the file has: {})",
                align.channel,
                align.drive,
                sig.names().join(", ")
            ),
        ));
    };
    let x = sig.channel(ci);
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(refuse(
            path,
            format!("channel '{}' sample {k} is {}", align.channel, x[k]),
        ));
    }
    let n = pending.samples;
    if x.len() < n {
        return Err(refuse(
            path,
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
        .by_name(&align.drive)
        .map_err(|e| refuse(path, format!("[files].align: {e}")))?;
    if d.iter().all(|v| *v == d[0]) {
        return Err(refuse(
            path,
            format!(
                "drive channel '{}' of {} holds no variation, so no recording can be cut at it; align on another drive channel ([files].align)",
                align.drive, pending.file
            ),
        ));
    }
    let Some(m) = twr_core::align::locate(x, d) else {
        return Err(refuse(
            path,
            format!(
                "channel '{}' holds no variation, so it is no copy of drive '{}' ([files].align)",
                align.channel, align.drive
            ),
        ));
    };
    let at = |l: usize| sample_at(l, sig.fs());
    // Which end of the recording the best fit sits at, when there is more than one lag:
    // the recorder may have started after the drive (first) or stopped before its end.
    let lags = x.len() - n + 1;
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
        return Err(refuse(
            path,
            format!(
                "channel '{}' is no copy of drive '{}' ([files].align): its best correlation with it is {:.4} at {}, a recorded copy gives {MIN_ALIGN_CORRELATION} or more (a recorder on a clock of its own that drifts against the controller's gives less){inverted}",
                align.channel,
                align.drive,
                m.correlation,
                at(m.offset)
            ),
        ));
    }
    if let Some((l2, c2)) = m.runner_up {
        if 1.0 - c2 < MIN_ALIGN_CONTRAST * (1.0 - m.correlation).max(ALIGN_RESOLUTION) {
            return Err(refuse(
                path,
                format!(
                    "ambiguous cut: drive '{}' fits channel '{}' at {} (correlation {:.6}) and almost as well at {} ({c2:.6}): the recording holds the drive twice, or the drive repeats itself; record one play per file",
                    align.drive,
                    align.channel,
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
        return Err(refuse(
            path,
            format!(
                "drive '{}' fits channel '{}' best at the recording's {which} (correlation {:.6}, short of a copy's); record from before the drive starts until after it ends",
                align.drive, align.channel, m.correlation
            ),
        ));
    }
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

/// Reads and checks a response against the pending drive (`played`: the drive as the
/// rig played it, engine names, SI); returns it in engine channel names (SI), cut to
/// the drive when `[files].align` is set, with its bytes and the cut. With
/// `align.resample`, a response whose copy lags by another fraction of a sample than
/// `reference_lag` (the first cut response's) is brought to that timing; the checks
/// judge the samples as recorded.
pub(super) fn check_response(
    path: &Path,
    pending: &PendingDrive,
    played: &Signals,
    files: &FilesConfig,
    needed: &[(String, String)],
    reference_lag: Option<f64>,
) -> Result<Checked, OfflineError> {
    let bytes = std::fs::read(path).map_err(|e| refuse(path, format!("cannot read it: {e}")))?;
    let kind = twr_formats::kind_of(path).map_err(|e| refuse(path, e.to_string()))?;
    // Raw values for clipping: RPC III counts, or the values.
    let (sig, raw): (Signals, Option<Rpc3Data>) = match kind {
        twr_formats::Kind::Rpc3 => {
            let f = rpc3::parse_rpc3(&bytes, &path.display().to_string())
                .map_err(|e| refuse(path, e.to_string()))?;
            refuse_drive_header(path, &f)?;
            let s = f.to_signals().map_err(|e| refuse(path, e.to_string()))?;
            let s = twr_formats::units::to_si(s).map_err(|e| refuse(path, e))?;
            (s, Some(f.data))
        }
        twr_formats::Kind::Uff => (
            twr_formats::read_signals(path, None).map_err(|e| refuse(path, e.to_string()))?,
            None,
        ),
        twr_formats::Kind::Csv => {
            let s = match twr_formats::read_signals(path, None) {
                Ok(s) => s,
                Err(e) => twr_formats::read_signals(path, Some(pending.fs))
                    .map_err(|_| refuse(path, e.to_string()))?,
            };
            (s, None)
        }
    };
    // Rename recorder channels.
    let file_names = sig.names().to_vec();
    let names: Vec<String> = file_names
        .iter()
        .map(|n| files.response_channels.get(n).cloned().unwrap_or(n.clone()))
        .collect();
    let sig = sig.renamed(names.clone()).map_err(|e| {
        refuse(
            path,
            format!("after [files].response_channels renaming: {e}"),
        )
    })?;
    for (c, _) in needed {
        if sig.index_of(c).is_none() {
            let mapped: Vec<&String> = files
                .response_channels
                .iter()
                .filter(|(_, v)| *v == c)
                .map(|(k, _)| k)
                .collect();
            return Err(refuse(
                path,
                format!(
                    "no channel '{c}'{} (the file has: {}); name the recorder channels or map them in [files].response_channels",
                    if mapped.is_empty() { String::new() } else { format!(" (mapped from '{}')", mapped[0]) },
                    file_names.join(", ")
                ),
            ));
        }
    }
    if ((sig.fs() - pending.fs) / pending.fs).abs() > 1e-6 {
        return Err(refuse(
            path,
            format!(
                "sample rate {} Hz, but the drive {} it should answer is at {} Hz",
                sig.fs(),
                pending.file,
                pending.fs
            ),
        ));
    }
    let mut aligned = match &files.align {
        Some(a) => Some(align_recording(path, &sig, a, played, pending)?),
        None => None,
    };
    let start = aligned.map_or(0, |a| a.offset);
    let resample = files.align.as_ref().filter(|a| a.resample);
    let (sig, retimed) = match (&mut aligned, resample) {
        (Some(a), Some(cfg)) => {
            let centre = played
                .by_name(&cfg.drive)
                .map(twr_core::align::energy_centre)
                .unwrap_or(pending.samples as f64 / 2.0);
            let (shift, rate) = retiming(a, reference_lag, centre);
            let retimed = match shift {
                Some(sh) => {
                    refuse_short_margins(path, &sig, start, pending.samples)?;
                    Some(retime(&sig, start, pending.samples, sh, rate))
                }
                None => None,
            };
            (sig.slice(start, start + pending.samples), retimed)
        }
        (Some(_), None) => (sig.slice(start, start + pending.samples), None),
        (None, _) => (sig, None),
    };
    if sig.len() != pending.samples {
        let hint = if sig.len() > pending.samples {
            "; a recorder started before the drive and stopped after it is cut to the drive with [files].align, from its copy of a drive channel"
        } else {
            ""
        };
        return Err(refuse(
            path,
            format!(
                "{} samples ({:.3} s), but the drive {} it should answer has {} ({:.3} s){hint}",
                sig.len(),
                sig.len() as f64 / sig.fs(),
                pending.file,
                pending.samples,
                pending.samples as f64 / pending.fs
            ),
        ));
    }
    for (c, want) in needed {
        let i = sig.index_of(c).expect("checked");
        let u = &sig.units()[i];
        if !(u == want || u.is_empty()) {
            return Err(refuse(
                path,
                format!(
                    "channel '{c}' is in '{u}', expected '{want}' (or a unit twr converts to it)"
                ),
            ));
        }
        let x = sig.channel(i);
        // Samples are named as in the file given (the cut's offset added).
        let at = |k: usize| sample_at(k + start, sig.fs());
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(refuse(path, format!("channel '{c}' {} is {}", at(k), x[k])));
        }
        refuse_dead_channel(path, c, want, x)?;
        if let Some(&fs) = files.full_scale.get(c) {
            if let Some(k) = x.iter().position(|v| v.abs() >= fs) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{c}' {} = {:e} {want} reaches the recorder's full scale {fs:e} {want}",
                        at(k),
                        x[k]
                    ),
                ));
            }
        }
        let fi = names.iter().position(|n| n == c).expect("checked");
        let counted: Option<Vec<f64>> = match &raw {
            Some(Rpc3Data::Short(d)) => Some(
                d[fi][start..(start + pending.samples).min(d[fi].len())]
                    .iter()
                    .map(|&q| f64::from(q))
                    .collect(),
            ),
            _ => None,
        };
        if let Some(q) = &counted {
            if let Some(k) = q.iter().position(|v| v.abs() >= f64::from(rpc3::MAX_COUNT)) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{}' {} is at the 16-bit limit ({} counts)",
                        file_names[fi],
                        at(k),
                        q[k]
                    ),
                ));
            }
        }
        let (run, from, _) = flat_top(counted.as_deref().unwrap_or(x));
        if run >= files.clip_run {
            return Err(refuse(
                path,
                format!(
                    "clipped: channel '{}' stays at its largest |value| ({:e} {want}) for {run} consecutive samples from {} (a flat top of {} or more is clipping; [files].clip_run)",
                    file_names[fi],
                    x[from].abs(),
                    at(from),
                    files.clip_run
                ),
            ));
        }
    }
    let (sig, recorded) = match retimed {
        Some(r) => (r, Some(sig)),
        None => (sig, None),
    };
    Ok(Checked {
        sig,
        recorded,
        bytes,
        aligned,
    })
}

/// A response that passed [`check_response`].
pub(super) struct Checked {
    /// In engine names and SI, cut to the drive (and read to the first response's
    /// timing with `align.resample`): what the engine takes.
    pub sig: Signals,
    /// The cut as recorded, where `sig` was read to another timing: what duplicates
    /// and a drive given back as its response are judged by.
    pub recorded: Option<Signals>,
    /// The file's bytes.
    pub bytes: Vec<u8>,
    /// Where the recording was cut.
    pub aligned: Option<Alignment>,
}

/// The recorded samples `align.resample` interpolates from around the cut, each side.
const RESAMPLE_MARGIN: usize = 64;

/// Refuses a recording that `align.resample` cannot read to another timing from recorded
/// samples alone: fewer than [`RESAMPLE_MARGIN`] samples before or after the drive.
/// (Every sample is finite: a `Signals` holds no other.)
fn refuse_short_margins(
    path: &Path,
    sig: &Signals,
    start: usize,
    n: usize,
) -> Result<(), OfflineError> {
    let m = RESAMPLE_MARGIN;
    let (before, after) = (start, sig.len() - (start + n));
    if before < m || after < m {
        return Err(refuse(
            path,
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
fn retiming(a: &mut Alignment, reference: Option<f64>, centre: f64) -> (Option<f64>, f64) {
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
fn retime(sig: &Signals, start: usize, n: usize, shift: f64, rate: f64) -> Signals {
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

    #[test]
    fn flat_tops_are_found_only_at_the_peak() {
        let x = [0.0, 1.0, 2.0, 2.0, 2.0, 1.0, -2.0, -2.0];
        assert_eq!(flat_top(&x), (3, 2, 2.0));
        let y = [0.0, 1.0, 1.0, 1.0, 3.0];
        assert_eq!(flat_top(&y).0, 1);
        assert_eq!(flat_top(&[0.0; 4]).0, 0);
    }
}
