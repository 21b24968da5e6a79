//! The checks on a response file before a step takes it (see the module documentation
//! of [`super`], *Checks on a response*): reading it, the channels, rate and length it
//! must have, and the engine's checks of its samples ([`twr_engine::checks`]).

use std::path::Path;
use twr_core::Signals;
use twr_engine::checks::align::{
    cut_recording, judge_margins, retime, retiming, Alignment, CopyOf, DriveRef,
};
use twr_engine::checks::clip::{flat_top, judge_dead_channel};
use twr_engine::checks::{sample_at, Rejected, Rejection};
use twr_formats::rpc3::{self, Rpc3Data};

use crate::config::{AlignConfig, FilesConfig};
use crate::error::{refused_response, rejected, Refusal, SessionError};
use crate::schema::PendingDrive;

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

/// What a response is checked against: the drive it answers (as the rig played it,
/// engine names, SI), the `[files]` settings, the channels the step needs with their
/// SI units, and the sub-sample lag of the first response cut.
pub(super) struct Against<'a> {
    pub pending: &'a PendingDrive,
    pub played: &'a Signals,
    pub files: &'a FilesConfig,
    pub needed: &'a [(String, String)],
    pub reference_lag: Option<f64>,
}

impl Against<'_> {
    fn drive(&self) -> DriveRef<'_> {
        DriveRef {
            file: &self.pending.file,
            samples: self.pending.samples,
            fs: self.pending.fs,
        }
    }
}

/// A refusal of the response `file` of kind `refusal`.
fn refuse(refusal: Refusal, file: &Path, reason: impl AsRef<str>) -> SessionError {
    refused_response(refusal, file, reason)
}

/// Reads and checks a response against the pending drive; returns it in engine channel
/// names (SI), cut to the drive when `[files].align` is set, with its bytes and the
/// cut. With `align.resample`, a response whose copy lags by another fraction of a
/// sample than the first cut response's is brought to that timing; the checks judge
/// the samples as recorded.
pub(super) fn check_response(path: &Path, a: &Against<'_>) -> Result<Checked, SessionError> {
    let bytes = std::fs::read(path)
        .map_err(|e| refuse(Refusal::Unreadable, path, format!("cannot read it: {e}")))?;
    let (sig, raw) = read_response(path, &bytes, a.pending.fs)?;
    let file_names = sig.names().to_vec();
    let sig = rename_recorder_channels(path, sig, a)?;
    if ((sig.fs() - a.pending.fs) / a.pending.fs).abs() > 1e-6 {
        return Err(refuse(
            Refusal::Mismatch,
            path,
            format!(
                "sample rate {} Hz, but the drive {} it should answer is at {} Hz",
                sig.fs(),
                a.pending.file,
                a.pending.fs
            ),
        ));
    }
    let mut aligned = match &a.files.align {
        Some(c) => Some(align(path, &sig, c, a)?),
        None => None,
    };
    let start = aligned.map_or(0, |x| x.offset);
    let (sig, retimed) = cut_to_drive(path, sig, &mut aligned, a)?;
    refuse_other_length(path, &sig, a)?;
    let names: Vec<&str> = sig.names().iter().map(String::as_str).collect();
    for (c, want) in a.needed {
        let channel = NeededChannel {
            name: c,
            unit: want,
            file_name: &file_names[names.iter().position(|n| n == c).expect("checked")],
            index: names.iter().position(|n| n == c).expect("checked"),
        };
        check_channel(path, &sig, &channel, raw.as_ref(), start, a)?;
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

/// The response file read as signals (SI), with the raw RPC III counts for the
/// clipping check; refuses a file that cannot be read, or an RPC III drive file.
fn read_response(
    path: &Path,
    bytes: &[u8],
    fs: f64,
) -> Result<(Signals, Option<Rpc3Data>), SessionError> {
    let unreadable = |e: String| refuse(Refusal::Unreadable, path, e);
    let kind = twr_formats::kind_of(path).map_err(|e| unreadable(e.to_string()))?;
    match kind {
        twr_formats::Kind::Rpc3 => {
            let f = rpc3::parse_rpc3(bytes, &path.display().to_string())
                .map_err(|e| unreadable(e.to_string()))?;
            refuse_drive_header(path, &f)?;
            let s = f.to_signals().map_err(|e| unreadable(e.to_string()))?;
            let s = twr_formats::units::to_si(s).map_err(|e| unreadable(e.to_string()))?;
            Ok((s, Some(f.data)))
        }
        twr_formats::Kind::Uff => Ok((
            twr_formats::read_signals(path, None).map_err(|e| unreadable(e.to_string()))?,
            None,
        )),
        twr_formats::Kind::Csv => {
            let s = match twr_formats::read_signals(path, None) {
                Ok(s) => s,
                Err(e) => twr_formats::read_signals(path, Some(fs))
                    .map_err(|_| unreadable(e.to_string()))?,
            };
            Ok((s, None))
        }
    }
}

/// Refuses an RPC III file whose header says it is a drive (`TIME_TYPE = DRIVE`): a
/// drive file given as its own response.
fn refuse_drive_header(path: &Path, f: &rpc3::Rpc3File) -> Result<(), SessionError> {
    let drive = f.extra.iter().any(|(k, v)| {
        k.eq_ignore_ascii_case("TIME_TYPE") && v.trim().eq_ignore_ascii_case("DRIVE")
    });
    if drive {
        return Err(rejected(
            path,
            Rejection::new(
                Rejected::DriveGivenBack,
                "its header says TIME_TYPE = DRIVE: it is a drive file, not a recorded response; give the file the recorder wrote",
            ),
        ));
    }
    Ok(())
}

/// The recorder's channels renamed to the engine's (`[files].response_channels`);
/// refuses a response without a channel the step needs.
fn rename_recorder_channels(
    path: &Path,
    sig: Signals,
    a: &Against<'_>,
) -> Result<Signals, SessionError> {
    let map = &a.files.response_channels;
    let file_names = sig.names().to_vec();
    let names: Vec<String> = file_names
        .iter()
        .map(|n| map.get(n).cloned().unwrap_or(n.clone()))
        .collect();
    let sig = sig.renamed(names).map_err(|e| {
        refuse(
            Refusal::Mismatch,
            path,
            format!("after [files].response_channels renaming: {e}"),
        )
    })?;
    for (c, _) in a.needed {
        if sig.index_of(c).is_none() {
            let mapped: Vec<&String> = map
                .iter()
                .filter(|(_, v)| *v == c)
                .map(|(k, _)| k)
                .collect();
            return Err(refuse(
                Refusal::Mismatch,
                path,
                format!(
                    "no channel '{c}'{} (the file has: {}); name the recorder channels or map them in [files].response_channels",
                    if mapped.is_empty() { String::new() } else { format!(" (mapped from '{}')", mapped[0]) },
                    file_names.join(", ")
                ),
            ));
        }
    }
    Ok(sig)
}

/// Where the recording is cut to its drive ([`cut_recording`]).
fn align(
    path: &Path,
    sig: &Signals,
    copy: &AlignConfig,
    a: &Against<'_>,
) -> Result<Alignment, SessionError> {
    let copy = CopyOf {
        channel: &copy.channel,
        drive: &copy.drive,
    };
    cut_recording(sig, &copy, a.played, &a.drive()).map_err(|r| rejected(path, r))
}

/// The recording cut to the drive at `aligned` (the whole recording without
/// `[files].align`), and with `align.resample` the cut read to the first response's
/// timing (`aligned` records the shift).
fn cut_to_drive(
    path: &Path,
    sig: Signals,
    aligned: &mut Option<Alignment>,
    a: &Against<'_>,
) -> Result<(Signals, Option<Signals>), SessionError> {
    let n = a.pending.samples;
    let Some(al) = aligned else {
        return Ok((sig, None));
    };
    let start = al.offset;
    let resample = a.files.align.as_ref().filter(|c| c.resample);
    let retimed = match resample {
        Some(cfg) => {
            let centre = a
                .played
                .by_name(&cfg.drive)
                .map(twr_core::align::energy_centre)
                .unwrap_or(n as f64 / 2.0);
            let (shift, rate) = retiming(al, a.reference_lag, centre);
            match shift {
                Some(sh) => {
                    judge_margins(&sig, start, n).map_err(|r| rejected(path, r))?;
                    Some(retime(&sig, start, n, sh, rate))
                }
                None => None,
            }
        }
        None => None,
    };
    Ok((sig.slice(start, start + n), retimed))
}

/// Refuses a response (cut) of another length than its drive.
fn refuse_other_length(path: &Path, sig: &Signals, a: &Against<'_>) -> Result<(), SessionError> {
    let p = a.pending;
    if sig.len() == p.samples {
        return Ok(());
    }
    let hint = if sig.len() > p.samples {
        "; a recorder started before the drive and stopped after it is cut to the drive with [files].align, from its copy of a drive channel"
    } else {
        ""
    };
    Err(refuse(
        Refusal::Mismatch,
        path,
        format!(
            "{} samples ({:.3} s), but the drive {} it should answer has {} ({:.3} s){hint}",
            sig.len(),
            sig.len() as f64 / sig.fs(),
            p.file,
            p.samples,
            p.samples as f64 / p.fs
        ),
    ))
}

/// A channel the step needs: its engine name, the SI unit it must carry, its name in
/// the file, and its index in the renamed signals.
struct NeededChannel<'a> {
    name: &'a str,
    unit: &'a str,
    file_name: &'a str,
    index: usize,
}

/// Holds one needed channel of the cut response to its unit, finite samples, life and
/// the recorder's range (full scale, 16-bit counts, flat tops). Samples are named as
/// in the file given (the cut's offset `start` added).
fn check_channel(
    path: &Path,
    sig: &Signals,
    ch: &NeededChannel<'_>,
    raw: Option<&Rpc3Data>,
    start: usize,
    a: &Against<'_>,
) -> Result<(), SessionError> {
    let (c, want) = (ch.name, ch.unit);
    let u = &sig.units()[ch.index];
    if !(u == want || u.is_empty()) {
        return Err(refuse(
            Refusal::Mismatch,
            path,
            format!("channel '{c}' is in '{u}', expected '{want}' (or a unit twr converts to it)"),
        ));
    }
    let x = sig.channel(ch.index);
    let at = |k: usize| sample_at(k + start, sig.fs());
    let reject = |kind: Rejected, reason: String| rejected(path, Rejection::new(kind, reason));
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(reject(
            Rejected::NonFinite,
            format!("channel '{c}' {} is {}", at(k), x[k]),
        ));
    }
    judge_dead_channel(c, want, x).map_err(|r| rejected(path, r))?;
    if let Some(&fs) = a.files.full_scale.get(c) {
        if let Some(k) = x.iter().position(|v| v.abs() >= fs) {
            return Err(reject(
                Rejected::Clipped,
                format!(
                    "clipped: channel '{c}' {} = {:e} {want} reaches the recorder's full scale {fs:e} {want}",
                    at(k),
                    x[k]
                ),
            ));
        }
    }
    let counted = raw.and_then(|r| counts(r, ch.index, start, a.pending.samples));
    if let Some(q) = &counted {
        if let Some(k) = q.iter().position(|v| v.abs() >= f64::from(rpc3::MAX_COUNT)) {
            return Err(reject(
                Rejected::Clipped,
                format!(
                    "clipped: channel '{}' {} is at the 16-bit limit ({} counts)",
                    ch.file_name,
                    at(k),
                    q[k]
                ),
            ));
        }
    }
    let (run, from, _) = flat_top(counted.as_deref().unwrap_or(x));
    if run >= a.files.clip_run {
        return Err(reject(
            Rejected::Clipped,
            format!(
                "clipped: channel '{}' stays at its largest |value| ({:e} {want}) for {run} consecutive samples from {} (a flat top of {} or more is clipping; [files].clip_run)",
                ch.file_name,
                x[from].abs(),
                at(from),
                a.files.clip_run
            ),
        ));
    }
    Ok(())
}

/// The 16-bit counts of channel `i` of an RPC III file over the drive's `n` samples
/// from `start` (none for floating-point data).
fn counts(raw: &Rpc3Data, i: usize, start: usize, n: usize) -> Option<Vec<f64>> {
    match raw {
        Rpc3Data::Short(d) => Some(
            d[i][start..(start + n).min(d[i].len())]
                .iter()
                .map(|&q| f64::from(q))
                .collect(),
        ),
        _ => None,
    }
}
