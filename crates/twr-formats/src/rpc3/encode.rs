//! The writer: header records and demultiplexed, padded groups.

use std::collections::HashSet;

use super::parse::{channel_key_number, FILE_KEYS};
use super::text::{encode_cp1252, format_real};
use super::{
    check_framing, Rpc3Data, Rpc3Error, Rpc3File, BLOCK_BYTES, KEY_BYTES, RECORDS_PER_BLOCK,
    RECORD_BYTES, VALUE_BYTES,
};

fn unwritable(reason: String) -> Rpc3Error {
    Rpc3Error::Unwritable(reason)
}

/// Encodes a file in memory: `FORMAT = BINARY` (little-endian), the interpreted keys
/// first, then each channel's keys, then [`Rpc3File::extra`] in order; `FRAMES` whole
/// frames in whole groups, the padding repeating each channel's last value; `SAMPLES` the
/// true length.
pub fn encode_rpc3(file: &Rpc3File) -> Result<Vec<u8>, Rpc3Error> {
    check_framing(file.pts_per_frame, file.pts_per_group)?;
    let n = file.channels.len();
    if n == 0 {
        return Err(unwritable(
            "the file has no channels (CHANNELS must be at least 1)".into(),
        ));
    }
    if file.data.n_channels() != n {
        return Err(unwritable(format!(
            "{} channel entries but data for {} channels",
            n,
            file.data.n_channels()
        )));
    }
    let len = file.len();
    for c in 0..n {
        let l = file.data.channel_len(c).unwrap_or(0);
        if l != len {
            return Err(unwritable(format!(
                "channel '{}' has {l} samples but channel '{}' has {len}",
                file.channels[c].name, file.channels[0].name
            )));
        }
    }
    if !(file.delta_t.is_finite() && file.delta_t > 0.0) {
        return Err(unwritable(format!(
            "DELTA_T must be finite and positive, got {}",
            file.delta_t
        )));
    }
    if let Some(fs) = file.int_full_scale {
        if !(1..=32767).contains(&fs) {
            return Err(unwritable(format!(
                "INT_FULL_SCALE must be between 1 and 32767, got {fs}"
            )));
        }
    }
    if let Rpc3Data::Float(d) = &file.data {
        for (c, ch) in d.iter().enumerate() {
            if let Some(i) = ch.iter().position(|v| !v.is_finite()) {
                return Err(unwritable(format!(
                    "channel '{}' sample {i} is {}, not a finite number",
                    file.channels[c].name, ch[i]
                )));
            }
        }
    }

    let ppf = file.pts_per_frame;
    let ppg = file.pts_per_group;
    let frames = len.div_ceil(ppf);
    let groups = frames.div_ceil(ppg / ppf);

    let mut recs: Vec<(String, String)> = Vec::new();
    let mut put = |k: &str, v: String| recs.push((k.to_string(), v));
    put("FORMAT", "BINARY".into());
    put("NUM_HEADER_BLOCKS", String::new());
    put("NUM_PARAMS", String::new());
    put("FILE_TYPE", "TIME_HISTORY".into());
    put("DATA_TYPE", file.data_type().keyword().into());
    put("DELTA_T", format_real(file.delta_t));
    put("CHANNELS", n.to_string());
    put("PTS_PER_FRAME", ppf.to_string());
    put("PTS_PER_GROUP", ppg.to_string());
    put("FRAMES", frames.to_string());
    put("SAMPLES", len.to_string());
    if let Some(fs) = file.int_full_scale {
        put("INT_FULL_SCALE", fs.to_string());
    }
    for (i, ch) in file.channels.iter().enumerate() {
        let k = i + 1;
        for (what, x) in [
            ("SCALE", Some(ch.scale)),
            ("LOWER_LIMIT", ch.lower_limit),
            ("UPPER_LIMIT", ch.upper_limit),
        ] {
            if let Some(x) = x {
                if !x.is_finite() || (what == "SCALE" && x == 0.0) {
                    return Err(unwritable(format!(
                        "{what}.CHAN_{k} of channel '{}' is {x}",
                        ch.name
                    )));
                }
            }
        }
        put(&format!("DESC.CHAN_{k}"), ch.name.clone());
        put(&format!("UNITS.CHAN_{k}"), ch.units.clone());
        put(&format!("SCALE.CHAN_{k}"), format_real(ch.scale));
        if let Some(x) = ch.lower_limit {
            put(&format!("LOWER_LIMIT.CHAN_{k}"), format_real(x));
        }
        if let Some(x) = ch.upper_limit {
            put(&format!("UPPER_LIMIT.CHAN_{k}"), format_real(x));
        }
    }
    let mut seen: HashSet<&str> = HashSet::new();
    for (k, v) in &file.extra {
        if FILE_KEYS.contains(&k.as_str()) || channel_key_number(k).is_some_and(|c| c <= n) {
            return Err(Rpc3Error::Encode {
                key: k.clone(),
                value: v.clone(),
                reason: "the writer sets this key itself; remove it from the extra entries".into(),
            });
        }
        if !seen.insert(k) {
            return Err(Rpc3Error::Encode {
                key: k.clone(),
                value: v.clone(),
                reason: "the key appears twice among the extra entries".into(),
            });
        }
    }
    recs.extend(file.extra.iter().cloned());
    let num_params = recs.len();
    let blocks = num_params.div_ceil(RECORDS_PER_BLOCK).max(1);
    recs[1].1 = blocks.to_string();
    recs[2].1 = num_params.to_string();

    let bpp = file.data_type().bytes();
    let data_bytes = groups
        .checked_mul(ppg)
        .and_then(|p| p.checked_mul(n))
        .and_then(|p| p.checked_mul(bpp))
        .ok_or_else(|| unwritable("the data size overflows".into()))?;
    let mut out = Vec::with_capacity(blocks * BLOCK_BYTES + data_bytes);
    for (k, v) in &recs {
        out.extend_from_slice(&field(k, v, k, KEY_BYTES)?);
        out.extend_from_slice(&field(k, v, v, VALUE_BYTES)?);
    }
    out.resize(blocks * BLOCK_BYTES, 0);
    debug_assert_eq!(out.len() % RECORD_BYTES, 0);

    for g in 0..groups {
        let span = g * ppg..(g + 1) * ppg;
        match &file.data {
            Rpc3Data::Short(d) => {
                for ch in d {
                    let last = ch.last().copied().unwrap_or(0);
                    for i in span.clone() {
                        let q = ch.get(i).copied().unwrap_or(last);
                        out.extend_from_slice(&q.to_le_bytes());
                    }
                }
            }
            Rpc3Data::Float(d) => {
                for ch in d {
                    let last = ch.last().copied().unwrap_or(0.0);
                    for i in span.clone() {
                        let v = ch.get(i).copied().unwrap_or(last);
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
    }
    Ok(out)
}

/// One NUL-padded field; the text must leave room for a terminating NUL, and a key must
/// be printable ASCII.
fn field(key: &str, value: &str, text: &str, width: usize) -> Result<Vec<u8>, Rpc3Error> {
    let err = |reason: String| Rpc3Error::Encode {
        key: key.to_string(),
        value: value.to_string(),
        reason,
    };
    let is_key = width == KEY_BYTES;
    if is_key && (text.is_empty() || !text.bytes().all(|b| b.is_ascii_graphic())) {
        return Err(err(
            "a key must be non-empty printable ASCII without blanks".into(),
        ));
    }
    if !is_key && text.trim() != text {
        return Err(err(
            "a value must not begin or end with blanks (readers strip them)".into(),
        ));
    }
    if text.contains('\0') {
        return Err(err("text must not hold NUL characters".into()));
    }
    let mut b = encode_cp1252(text).map_err(|c| {
        err(format!(
            "character '{c}' is not in the Windows-1252 code page"
        ))
    })?;
    if b.len() >= width {
        return Err(err(format!(
            "{} bytes do not fit the {width}-byte field with its terminating NUL",
            b.len()
        )));
    }
    b.resize(width, 0);
    Ok(b)
}
