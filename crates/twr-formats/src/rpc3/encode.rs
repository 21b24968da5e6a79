//! The writer: header records and demultiplexed, padded groups, streamed
//! ([`Rpc3Writer`]); [`encode_rpc3`] is its in-memory user.

use std::collections::HashSet;
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::build::{check_framing, quantize, OverflowPolicy};
use super::error::Rpc3Error;
use super::file::{Rpc3Data, Rpc3File, Rpc3Header};
use super::layout::{
    channel_key_number, BLOCK_BYTES, FILE_KEYS, KEY_BYTES, RECORDS_PER_BLOCK, RECORD_BYTES,
    VALUE_BYTES,
};
use super::text::{encode_cp1252, format_real};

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
    let header = Rpc3Header {
        source: file.source.clone(),
        data_type: file.data_type(),
        delta_t: file.delta_t,
        pts_per_frame: file.pts_per_frame,
        pts_per_group: file.pts_per_group,
        int_full_scale: file.int_full_scale,
        channels: file.channels.clone(),
        extra: file.extra.clone(),
        len,
    };
    let groups = len.div_ceil(file.pts_per_group);
    let size = groups
        .checked_mul(file.pts_per_group)
        .and_then(|p| p.checked_mul(n))
        .and_then(|p| p.checked_mul(file.data_type().bytes()))
        .ok_or_else(|| unwritable("the data size overflows".into()))?;
    let mut w = Rpc3Writer::new(Cursor::new(Vec::with_capacity(size)), &header, "memory")?;
    w.write_raw(&file.data)?;
    Ok(w.finish()?.into_inner())
}

/// A streaming RPC III writer: the header is written first with the counts still zero,
/// the samples follow group by group as they come ([`Rpc3Writer::write_raw`],
/// [`Rpc3Writer::write_values`]), and [`Rpc3Writer::finish`] pads the last group with
/// each channel's last value and rewrites the header with the true `FRAMES` and
/// `SAMPLES` (same records, so the same size). Memory: one group.
pub struct Rpc3Writer<W: Write + Seek> {
    w: W,
    dest: PathBuf,
    header: Rpc3Header,
    /// Samples of the group being filled, per channel.
    group: Rpc3Data,
    /// Samples per channel accepted so far.
    written: usize,
    /// Values clipped per channel by [`Rpc3Writer::write_values`].
    clipped: Vec<usize>,
    /// Encoded group, reused.
    bytes: Vec<u8>,
}

impl<W: Write + Seek> Rpc3Writer<W> {
    /// Checks `header` (framing, channels, `DELTA_T`, scales, limits, extra keys) and
    /// writes it to `w` with a length of zero; `header.len` is ignored. `dest` names the
    /// destination in I/O errors.
    pub fn new(mut w: W, header: &Rpc3Header, dest: impl AsRef<Path>) -> Result<Self, Rpc3Error> {
        let mut header = header.clone();
        header.len = 0;
        let bytes = header_bytes(&header)?;
        let dest = dest.as_ref().to_path_buf();
        w.write_all(&bytes).map_err(|cause| Rpc3Error::Io {
            op: "writing",
            path: dest.clone(),
            cause,
        })?;
        let n = header.channels.len();
        let group = Rpc3Data::empty(header.data_type, n, header.pts_per_group);
        Ok(Rpc3Writer {
            w,
            dest,
            header,
            group,
            written: 0,
            clipped: vec![0; n],
            bytes: Vec::new(),
        })
    }

    /// Samples per channel written so far.
    pub fn len(&self) -> usize {
        self.written
    }

    /// True when no sample has been written.
    pub fn is_empty(&self) -> bool {
        self.written == 0
    }

    /// Values clipped per channel so far by [`Rpc3Writer::write_values`] with
    /// [`OverflowPolicy::Clip`].
    pub fn clipped(&self) -> &[usize] {
        &self.clipped
    }

    fn io(&self, cause: std::io::Error) -> Rpc3Error {
        Rpc3Error::Io {
            op: "writing",
            path: self.dest.clone(),
            cause,
        }
    }

    /// Appends stored samples (the file's storage type, one equal-length run per
    /// channel).
    pub fn write_raw(&mut self, data: &Rpc3Data) -> Result<(), Rpc3Error> {
        let n = self.header.channels.len();
        if data.data_type() != self.header.data_type || data.n_channels() != n {
            return Err(unwritable(format!(
                "{} data for {} channels given to a {} writer of {n} channels",
                data.data_type().keyword(),
                data.n_channels(),
                self.header.data_type.keyword()
            )));
        }
        let len = data.channel_len(0).unwrap_or(0);
        for c in 0..n {
            let l = data.channel_len(c).unwrap_or(0);
            if l != len {
                return Err(unwritable(format!(
                    "channel '{}' has {l} samples but channel '{}' has {len}",
                    self.header.channels[c].name, self.header.channels[0].name
                )));
            }
        }
        if let Rpc3Data::Float(d) = data {
            for (c, ch) in d.iter().enumerate() {
                if let Some(i) = ch.iter().position(|v| !v.is_finite()) {
                    return Err(unwritable(format!(
                        "channel '{}' sample {} is {}, not a finite number",
                        self.header.channels[c].name,
                        self.written + i,
                        ch[i]
                    )));
                }
            }
        }
        let ppg = self.header.pts_per_group;
        let mut done = 0;
        while done < len {
            let have = self.group.channel_len(0).unwrap_or(0);
            let take = (ppg - have).min(len - done);
            match (&mut self.group, data) {
                (Rpc3Data::Short(g), Rpc3Data::Short(d)) => {
                    for (g, d) in g.iter_mut().zip(d) {
                        g.extend_from_slice(&d[done..done + take]);
                    }
                }
                (Rpc3Data::Float(g), Rpc3Data::Float(d)) => {
                    for (g, d) in g.iter_mut().zip(d) {
                        g.extend_from_slice(&d[done..done + take]);
                    }
                }
                _ => unreachable!("storage checked above"),
            }
            done += take;
            self.written += take;
            if have + take == ppg {
                self.flush_group()?;
            }
        }
        Ok(())
    }

    /// Appends values in the channels' units: `SHORT_INTEGER` stores each as the nearest
    /// count at its channel's `SCALE`, `FLOATING_POINT` as the nearest `f32`; a value the
    /// storage cannot hold is refused (naming channel, sample and value) or clipped and
    /// counted ([`Rpc3Writer::clipped`]), as `policy` says.
    pub fn write_values(&mut self, x: &[&[f64]], policy: OverflowPolicy) -> Result<(), Rpc3Error> {
        let n = self.header.channels.len();
        if x.len() != n {
            return Err(unwritable(format!(
                "values for {} channels given to a writer of {n} channels",
                x.len()
            )));
        }
        let len = x.first().map_or(0, |c| c.len());
        let mut raw = Rpc3Data::empty(self.header.data_type, n, len);
        for (c, ch) in x.iter().enumerate() {
            quantize(
                ch,
                self.written,
                &self.header.channels[c],
                policy,
                &mut self.clipped[c],
                &mut raw,
                c,
            )?;
        }
        self.write_raw(&raw)
    }

    /// Writes the full group buffer as one demultiplexed group, little-endian.
    fn flush_group(&mut self) -> Result<(), Rpc3Error> {
        self.bytes.clear();
        match &mut self.group {
            Rpc3Data::Short(g) => {
                for ch in g.iter_mut() {
                    self.bytes.extend(ch.iter().flat_map(|q| q.to_le_bytes()));
                    ch.clear();
                }
            }
            Rpc3Data::Float(g) => {
                for ch in g.iter_mut() {
                    self.bytes.extend(ch.iter().flat_map(|v| v.to_le_bytes()));
                    ch.clear();
                }
            }
        }
        let r = self.w.write_all(&self.bytes);
        r.map_err(|e| self.io(e))
    }

    /// Pads and writes the last group, rewrites the header with the true counts, and
    /// returns the destination (positioned at its end).
    pub fn finish(mut self) -> Result<W, Rpc3Error> {
        let ppg = self.header.pts_per_group;
        if self.group.channel_len(0).unwrap_or(0) > 0 {
            match &mut self.group {
                Rpc3Data::Short(g) => {
                    for ch in g.iter_mut() {
                        let last = ch.last().copied().unwrap_or(0);
                        ch.resize(ppg, last);
                    }
                }
                Rpc3Data::Float(g) => {
                    for ch in g.iter_mut() {
                        let last = ch.last().copied().unwrap_or(0.0);
                        ch.resize(ppg, last);
                    }
                }
            }
            self.flush_group()?;
        }
        self.header.len = self.written;
        let bytes = header_bytes(&self.header)?;
        let r = self
            .w
            .seek(SeekFrom::Start(0))
            .and_then(|_| self.w.write_all(&bytes))
            .and_then(|_| self.w.seek(SeekFrom::End(0)))
            .and_then(|_| self.w.flush());
        r.map_err(|e| self.io(e))?;
        Ok(self.w)
    }
}

/// The header blocks of `h` (its `len` gives `FRAMES` and `SAMPLES`), after checking
/// everything that must hold for a valid file.
fn header_bytes(h: &Rpc3Header) -> Result<Vec<u8>, Rpc3Error> {
    check_framing(h.pts_per_frame, h.pts_per_group)?;
    let n = h.channels.len();
    if n == 0 {
        return Err(unwritable(
            "the file has no channels (CHANNELS must be at least 1)".into(),
        ));
    }
    if !(h.delta_t.is_finite() && h.delta_t > 0.0) {
        return Err(unwritable(format!(
            "DELTA_T must be finite and positive, got {}",
            h.delta_t
        )));
    }
    if let Some(fs) = h.int_full_scale {
        if !(1..=32767).contains(&fs) {
            return Err(unwritable(format!(
                "INT_FULL_SCALE must be between 1 and 32767, got {fs}"
            )));
        }
    }
    let ppf = h.pts_per_frame;
    let frames = h.len.div_ceil(ppf);

    let mut recs: Vec<(String, String)> = Vec::new();
    let mut put = |k: &str, v: String| recs.push((k.to_string(), v));
    put("FORMAT", "BINARY".into());
    put("NUM_HEADER_BLOCKS", String::new());
    put("NUM_PARAMS", String::new());
    put("FILE_TYPE", "TIME_HISTORY".into());
    put("DATA_TYPE", h.data_type.keyword().into());
    put("DELTA_T", format_real(h.delta_t));
    put("CHANNELS", n.to_string());
    put("PTS_PER_FRAME", ppf.to_string());
    put("PTS_PER_GROUP", h.pts_per_group.to_string());
    put("FRAMES", frames.to_string());
    put("SAMPLES", h.len.to_string());
    if let Some(fs) = h.int_full_scale {
        put("INT_FULL_SCALE", fs.to_string());
    }
    for (i, ch) in h.channels.iter().enumerate() {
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
    for (k, v) in &h.extra {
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
    recs.extend(h.extra.iter().cloned());
    let num_params = recs.len();
    let blocks = num_params.div_ceil(RECORDS_PER_BLOCK).max(1);
    recs[1].1 = blocks.to_string();
    recs[2].1 = num_params.to_string();

    let mut out = Vec::with_capacity(blocks * BLOCK_BYTES);
    for (k, v) in &recs {
        out.extend_from_slice(&field(k, v, k, KEY_BYTES)?);
        out.extend_from_slice(&field(k, v, v, VALUE_BYTES)?);
    }
    out.resize(blocks * BLOCK_BYTES, 0);
    debug_assert_eq!(out.len() % RECORD_BYTES, 0);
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
