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

/// Reads and checks a response against the pending drive; returns it in engine channel
/// names (SI) and its bytes.
pub(super) fn check_response(
    path: &Path,
    pending: &PendingDrive,
    files: &FilesConfig,
    needed: &[(String, String)],
) -> Result<(Signals, Vec<u8>), OfflineError> {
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
    if sig.len() != pending.samples {
        return Err(refuse(
            path,
            format!(
                "{} samples ({:.3} s), but the drive {} it should answer has {} ({:.3} s)",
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
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            return Err(refuse(
                path,
                format!("channel '{c}' sample {k} is {}", x[k]),
            ));
        }
        refuse_dead_channel(path, c, want, x)?;
        if let Some(&fs) = files.full_scale.get(c) {
            if let Some(k) = x.iter().position(|v| v.abs() >= fs) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{c}' sample {k} ({:.3} s) = {:e} {want} reaches the recorder's full scale {fs:e} {want}",
                        k as f64 / sig.fs(),
                        x[k]
                    ),
                ));
            }
        }
        let fi = names.iter().position(|n| n == c).expect("checked");
        let counted: Option<Vec<f64>> = match &raw {
            Some(Rpc3Data::Short(d)) => Some(d[fi].iter().map(|&q| f64::from(q)).collect()),
            _ => None,
        };
        if let Some(q) = &counted {
            if let Some(k) = q.iter().position(|v| v.abs() >= f64::from(rpc3::MAX_COUNT)) {
                return Err(refuse(
                    path,
                    format!(
                        "clipped: channel '{}' sample {k} ({:.3} s) is at the 16-bit limit ({} counts)",
                        file_names[fi],
                        k as f64 / sig.fs(),
                        q[k]
                    ),
                ));
            }
        }
        let (run, at, _) = flat_top(counted.as_deref().unwrap_or(x));
        if run >= files.clip_run {
            return Err(refuse(
                path,
                format!(
                    "clipped: channel '{}' stays at its largest |value| ({:e} {want}) for {run} consecutive samples from sample {at} ({:.3} s) (a flat top of {} or more is clipping; [files].clip_run)",
                    file_names[fi],
                    x[at].abs(),
                    at as f64 / sig.fs(),
                    files.clip_run
                ),
            ));
        }
    }
    Ok((sig, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_tops_are_found_only_at_the_peak() {
        let x = [0.0, 1.0, 2.0, 2.0, 2.0, 1.0, -2.0, -2.0];
        assert_eq!(flat_top(&x), (3, 2, 2.0));
        let y = [0.0, 1.0, 1.0, 1.0, 3.0];
        assert_eq!(flat_top(&y).0, 1);
        assert_eq!(flat_top(&[0.0; 4]).0, 0);
    }
}
