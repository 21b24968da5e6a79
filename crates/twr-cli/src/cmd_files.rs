//! `twr convert` and `twr info`: time-history files between CSV, MTS RPC III and
//! universal files (chosen by extension), and what is in them.
//!
//! Both work in the file's own units: `convert` keeps names, units and values as written
//! (unless `--si`; a universal file writes micro as `u`), and `info` reports values in
//! the units the file names. Both stream CSV and RPC III block by block, so memory does
//! not grow with the record; a universal file is read and written whole.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use twr_core::stats::Stats;
use twr_formats::atomic::{self, AtomicError};
use twr_formats::csv::CsvWriter;
use twr_formats::rpc3::{
    self, DataType, OverflowPolicy, Rpc3Data, Rpc3Header, Rpc3WriteOptions, Rpc3Writer,
};
use twr_formats::stream::{Block, TimeHistoryReader, Units};
use twr_formats::{kind_of, Kind};

use crate::common::{check_output, say, CHUNK};

/// RPC III sample storage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StorageArg {
    /// SHORT_INTEGER: 16-bit counts with a per-channel scale (what every RPC III program reads).
    Short,
    /// FLOATING_POINT: 32-bit IEEE values.
    Float,
}

impl From<StorageArg> for DataType {
    fn from(a: StorageArg) -> Self {
        match a {
            StorageArg::Short => DataType::ShortInteger,
            StorageArg::Float => DataType::FloatingPoint,
        }
    }
}

/// Convert a time history between CSV, RPC III (.rsp, .drv, .tim) and universal files
/// (.uff, .unv: dataset 58 time responses), by extension.
///
/// Channel names, units and values are kept as written (a CSV in mm gives an RPC III
/// file in mm); `--si` converts known units to SI on the way. RPC III output stores
/// 16-bit counts with a per-channel scale that maps each channel's largest |value| to
/// 32752 counts (error at most half a count), or 32-bit floats with `--data-type float`.
/// An RPC III input written to RPC III keeps its header entries.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input file (.csv, .rsp, .drv, .tim, .uff, .unv).
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output file (.csv, .rsp, .drv, .tim, .uff, .unv); refused if it exists, unless --force.
    #[arg(value_name = "OUT")]
    pub output: PathBuf,
    /// Sample rate, Hz, of a CSV input without a `time` column.
    #[arg(long, value_name = "HZ")]
    pub fs: Option<f64>,
    /// Clip values the RPC III storage cannot hold, and report how many per channel,
    /// instead of refusing the conversion.
    #[arg(long)]
    pub clip: bool,
    /// Overwrite OUT if it exists.
    #[arg(long)]
    pub force: bool,
    /// RPC III sample storage (default: short, or the input's for an RPC III input).
    #[arg(long, value_enum, value_name = "TYPE")]
    pub data_type: Option<StorageArg>,
    /// Convert known units to SI (mm -> m, kN -> N, deg -> rad, g -> m/s^2, ...).
    #[arg(long)]
    pub si: bool,
    /// Write a universal file (.uff, .unv) as binary dataset 58b instead of ASCII
    /// (little-endian doubles: every bit of each value, 8 bytes a value against the
    /// text's 20.25).
    #[arg(long)]
    pub binary: bool,
}

/// Show what a time-history file holds: channels, units, sample rate, duration, and
/// min/max/mean/rms/std per channel in the file's units (one pass over the file).
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Time-history file (.csv, .rsp, .drv, .tim, .uff, .unv).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Sample rate, Hz, of a CSV without a `time` column (checked against an RPC III
    /// file's own DELTA_T).
    #[arg(long, value_name = "HZ")]
    pub fs: Option<f64>,
}

/// One channel in `twr info --json`.
#[derive(Debug, Serialize)]
pub struct ChannelInfo {
    /// 1-based channel number.
    pub index: usize,
    pub name: String,
    pub unit: String,
    /// Smallest value, file units (`null` when there are no samples).
    pub min: Option<f64>,
    /// Largest value, file units.
    pub max: Option<f64>,
    /// Mean, file units (0 when there are no samples).
    pub mean: f64,
    /// Root-mean-square, file units.
    pub rms: f64,
    /// Standard deviation about the mean (population form: `rms^2 = mean^2 + std^2`),
    /// file units.
    pub std: f64,
    /// RPC III SCALE (units per count), for RPC III files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

/// The whole of `twr info --json`.
#[derive(Debug, Serialize)]
pub struct FileInfo {
    pub file: String,
    /// `csv`, `rpc3` or `uff`.
    #[serde(serialize_with = "serialize_format")]
    pub format: Kind,
    /// RPC III storage (`SHORT_INTEGER` or `FLOATING_POINT`); `binary` for a universal
    /// file of 58b time responses.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_type: Option<&'static str>,
    /// Sample rate, Hz.
    pub fs_hz: f64,
    /// Samples per channel.
    pub samples: usize,
    /// Duration, s (samples / fs).
    pub duration_s: f64,
    pub channels: Vec<ChannelInfo>,
}

/// The name of a file kind in `twr info --json`.
fn format_name(kind: Kind) -> &'static str {
    match kind {
        Kind::Csv => "csv",
        Kind::Rpc3 => "rpc3",
        Kind::Uff => "uff",
    }
}

/// The name of a file kind in the text of `twr info`.
fn format_title(kind: Kind) -> &'static str {
    match kind {
        Kind::Csv => "CSV",
        Kind::Rpc3 => "RPC III",
        Kind::Uff => "UFF 58",
    }
}

/// [`FileInfo::format`] as its [`format_name`].
fn serialize_format<S: serde::Serializer>(kind: &Kind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(format_name(*kind))
}

/// Opens a file for streaming in its own units (or SI with `si`); an RPC III file's
/// rate is checked against `fs` when given.
fn open_input(path: &Path, fs: Option<f64>, si: bool) -> Result<TimeHistoryReader> {
    let units = if si { Units::Si } else { Units::AsWritten };
    match kind_of(path)? {
        Kind::Csv | Kind::Uff => Ok(TimeHistoryReader::open(path, fs, units)?),
        Kind::Rpc3 => {
            let r = TimeHistoryReader::open(path, None, units)?;
            if let (Some(given), Some(h)) = (fs, r.rpc3_header()) {
                check_rpc3_rate(path, h, given)?;
            }
            Ok(r)
        }
    }
}

fn check_rpc3_rate(path: &Path, h: &Rpc3Header, given: f64) -> Result<()> {
    let fs = h.sample_rate();
    if !(given.is_finite() && given > 0.0) || ((fs - given) / given).abs() > 1e-6 {
        bail!(
            "{}: the file's sample rate is {} Hz (DELTA_T = {} s) but --fs says {given} Hz",
            path.display(),
            fs,
            h.delta_t
        );
    }
    Ok(())
}

/// Writes `path` atomically through `fill` (a temporary file renamed into place only
/// when `fill` succeeds).
fn write_output(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>,
) -> Result<()> {
    atomic::write_atomic_file(path, fill).map_err(|e| match e {
        AtomicError::Fill(e) => e,
        AtomicError::Io(e) => anyhow::anyhow!("cannot write {}: {e}", path.display()),
    })
}

/// `twr convert IN OUT`, block by block for CSV and RPC III (memory does not grow with
/// the record); a universal file is read or written whole.
pub fn convert(args: &ConvertArgs) -> Result<()> {
    let out_kind = kind_of(&args.output)?;
    kind_of(&args.input)?;
    check_output(&args.output, args.force)?;
    if args.binary && out_kind != Kind::Uff {
        bail!(
            "{}: --binary is for a universal file (.uff, .unv) output",
            args.output.display()
        );
    }
    match out_kind {
        Kind::Csv => {
            let mut r = open_input(&args.input, args.fs, args.si)?;
            let h = r.header().clone();
            write_output(&args.output, |w| {
                let io = |e| anyhow::anyhow!("cannot write {}: {e}", args.output.display());
                let mut cw = CsvWriter::new(w, &h.names, &h.units, h.fs).map_err(io)?;
                let mut b = Block::new();
                while r.read_block(CHUNK, &mut b)? > 0 {
                    cw.write_block(&b.channels()).map_err(io)?;
                }
                Ok(())
            })?;
            say!(
                "wrote {}: {} channels, {} samples at {} Hz (CSV)",
                args.output.display(),
                h.n_channels(),
                r.position(),
                h.fs
            );
        }
        Kind::Uff => {
            if args.data_type.is_some() || args.clip {
                bail!(
                    "{}: --data-type and --clip are for RPC III outputs; a universal file holds the values in double precision",
                    args.output.display()
                );
            }
            // A universal file holds each channel as one dataset: written whole.
            let s = open_input(&args.input, args.fs, args.si)?.read_all()?;
            let encoding = if args.binary {
                twr_formats::uff::Encoding::Binary
            } else {
                twr_formats::uff::Encoding::Ascii
            };
            twr_formats::write_uff(&args.output, &s, encoding)?;
            say!(
                "wrote {}: {} channels, {} samples at {} Hz (UFF {} time responses)",
                args.output.display(),
                s.n_channels(),
                s.len(),
                s.fs(),
                if args.binary { "58b" } else { "58" }
            );
        }
        Kind::Rpc3 => {
            let (header, len, clipped) = convert_to_rpc3(args)?;
            for (c, &n) in clipped.iter().enumerate() {
                if n > 0 {
                    tracing::warn!(
                        "clipped {n} of {len} samples of channel '{}' to the RPC III range",
                        header.channels[c].name
                    );
                }
            }
            say!(
                "wrote {}: {} channels, {} samples at {} Hz (RPC III {})",
                args.output.display(),
                header.channels.len(),
                len,
                header.sample_rate(),
                header.data_type.keyword()
            );
        }
    }
    Ok(())
}

/// Writes the RPC III output: an RPC III input whose values nothing asks to change is
/// copied with its header and stored samples as they are; otherwise a new file (keeping
/// the input's other header entries when the values are unchanged) of the values,
/// stored as 16-bit counts at a per-channel scale found in a first pass (each channel's
/// largest |value| at 32752 counts) or as 32-bit floats. Returns the header written,
/// the samples per channel and the clipped counts.
fn convert_to_rpc3(args: &ConvertArgs) -> Result<(Rpc3Header, usize, Vec<usize>)> {
    let wanted = args.data_type.map(DataType::from);
    let rpc_in = kind_of(&args.input)? == Kind::Rpc3;
    if rpc_in && !args.si {
        let mut rd = rpc3::open_rpc3(&args.input)?;
        if let Some(given) = args.fs {
            check_rpc3_rate(&args.input, rd.header(), given)?;
        }
        let header = rd.header().clone();
        if wanted.is_none_or(|d| d == header.data_type) {
            let mut len = 0;
            write_output(&args.output, |f| {
                let mut w = Rpc3Writer::new(f, &header, &args.output)?;
                let mut g = match header.data_type {
                    DataType::ShortInteger => {
                        Rpc3Data::Short(vec![Vec::new(); header.channels.len()])
                    }
                    DataType::FloatingPoint => {
                        Rpc3Data::Float(vec![Vec::new(); header.channels.len()])
                    }
                };
                loop {
                    match &mut g {
                        Rpc3Data::Short(d) => d.iter_mut().for_each(Vec::clear),
                        Rpc3Data::Float(d) => d.iter_mut().for_each(Vec::clear),
                    }
                    if !rd.append_group(&mut g)? {
                        break;
                    }
                    w.write_raw(&g)?;
                }
                len = w.len();
                w.finish()?;
                Ok(())
            })?;
            let n = header.channels.len();
            return Ok((header, len, vec![0; n]));
        }
    }
    let data_type = wanted.unwrap_or(DataType::ShortInteger);
    let open = || open_input(&args.input, args.fs, args.si);
    let mut r = open()?;
    let h = r.header().clone();
    let n = h.n_channels();
    if n == 0 {
        bail!("{}: the record has no channels", args.input.display());
    }
    let scales = match data_type {
        DataType::FloatingPoint => vec![1.0; n],
        DataType::ShortInteger => {
            // First pass: each channel's peak; then read again from the start.
            let mut peaks = vec![0.0; n];
            let mut b = Block::new();
            while r.read_block(CHUNK, &mut b)? > 0 {
                for (c, p) in peaks.iter_mut().enumerate() {
                    *p = rpc3::peak_from(b.channel(c), *p);
                }
            }
            r = open()?;
            peaks.into_iter().map(rpc3::auto_scale).collect()
        }
    };
    let extra = match (r.rpc3_header(), args.si) {
        (Some(rh), false) => rh.extra.clone(),
        _ => {
            let drive = args
                .output
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("drv"));
            rpc3::default_extra(if drive { "DRIVE" } else { "RESPONSE" })
        }
    };
    let defaults = Rpc3WriteOptions::default();
    let header = Rpc3Header {
        source: String::new(),
        data_type,
        delta_t: 1.0 / h.fs,
        pts_per_frame: defaults.pts_per_frame,
        pts_per_group: defaults.pts_per_group,
        int_full_scale: (data_type == DataType::ShortInteger)
            .then_some(rpc3::DEFAULT_INT_FULL_SCALE),
        channels: (0..n)
            .map(|c| rpc3::channel_entry(&h.names[c], &h.units[c], scales[c]))
            .collect(),
        extra,
        len: 0,
    };
    let policy = if args.clip {
        OverflowPolicy::Clip
    } else {
        OverflowPolicy::Refuse
    };
    let (mut len, mut clipped) = (0, Vec::new());
    write_output(&args.output, |f| {
        let mut w = Rpc3Writer::new(f, &header, &args.output)?;
        let mut b = Block::new();
        while r.read_block(CHUNK, &mut b)? > 0 {
            w.write_values(&b.channels(), policy)
                .with_context(|| format!("converting {}", args.input.display()))?;
        }
        (len, clipped) = (w.len(), w.clipped().to_vec());
        w.finish()?;
        Ok(())
    })?;
    Ok((header, len, clipped))
}

/// Summary of a file (values in its own units), in one pass over it.
pub fn file_info(path: &Path, fs: Option<f64>) -> Result<FileInfo> {
    let mut r = open_input(path, fs, false)?;
    let h = r.header().clone();
    let mut stats = Stats::new(h.n_channels());
    let mut b = Block::new();
    while r.read_block(CHUNK, &mut b)? > 0 {
        stats.add(&b.channels());
    }
    let rpc = r.rpc3_header();
    let channels = stats
        .finish()
        .into_iter()
        .enumerate()
        .map(|(c, st)| ChannelInfo {
            index: c + 1,
            name: h.names[c].clone(),
            unit: h.units[c].clone(),
            min: st.min,
            max: st.max,
            mean: st.mean,
            rms: st.rms,
            std: st.std,
            scale: rpc
                .filter(|f| f.data_type == DataType::ShortInteger)
                .map(|f| f.channels[c].scale),
        })
        .collect();
    let samples = r.position();
    Ok(FileInfo {
        file: path.display().to_string(),
        format: kind_of(path)?,
        // An RPC III file's storage; a binary universal file (58b).
        data_type: rpc
            .map(|f| f.data_type.keyword())
            .or_else(|| r.uff_binary().filter(|&b| b).map(|_| "binary")),
        fs_hz: h.fs,
        samples,
        duration_s: samples as f64 / h.fs,
        channels,
    })
}

/// `twr info FILE`.
pub fn info(args: &InfoArgs) -> Result<()> {
    let i = file_info(&args.file, args.fs)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&i)?);
    } else {
        print!("{}", info_table(&i));
    }
    Ok(())
}

/// Six significant digits, fixed or exponent notation as suits the magnitude.
fn num(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-3..1e6).contains(&a) {
        let decimals = (5 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.5e}")
    }
}

/// Every digit of `x` (the sample rate and duration are shown as read, so a rate of
/// 1024.0000560068397 Hz shows its rounding), in exponent notation outside 1e-3..1e9,
/// where the fixed form runs to many digits (a few samples at MHz rates last under a
/// millisecond; rates themselves lie in `twr_formats::stream::PLAUSIBLE_FS`).
fn exact(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-3..1e9).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// The width of a text column: its longest entry, and at least the 4 characters of
/// its heading (`name`, `unit`).
fn column_width<'a>(cells: impl Iterator<Item = &'a str>) -> usize {
    cells.map(|c| c.chars().count()).max().unwrap_or(4).max(4)
}

/// The text form of `twr info`.
pub fn info_table(i: &FileInfo) -> String {
    let mut out = format!(
        "{}: {}{}, {} channels, {} samples at {} Hz, {} s\n",
        i.file,
        format_title(i.format),
        i.data_type.map(|d| format!(" {d}")).unwrap_or_default(),
        i.channels.len(),
        i.samples,
        exact(i.fs_hz),
        exact(i.duration_s)
    );
    let w = column_width(i.channels.iter().map(|c| c.name.as_str()));
    let wu = column_width(i.channels.iter().map(|c| c.unit.as_str()));
    let has_scale = i.channels.iter().any(|c| c.scale.is_some());
    out.push_str(&format!(
        "{:>3}  {:<w$}  {:<wu$}  {:>13}  {:>13}  {:>13}  {:>13}  {:>13}{}\n",
        "#",
        "name",
        "unit",
        "min",
        "max",
        "mean",
        "rms",
        "std",
        if has_scale { "          scale" } else { "" }
    ));
    let opt = |x: Option<f64>| x.map(num).unwrap_or_else(|| "-".into());
    for c in &i.channels {
        out.push_str(&format!(
            "{:>3}  {:<w$}  {:<wu$}  {:>13}  {:>13}  {:>13}  {:>13}  {:>13}{}\n",
            c.index,
            c.name,
            c.unit,
            opt(c.min),
            opt(c.max),
            num(c.mean),
            num(c.rms),
            num(c.std),
            c.scale.map(|s| format!("  {s:>13.6e}")).unwrap_or_default()
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use twr_formats::rpc3::{self, DataType};
    use twr_formats::Kind;

    use super::{convert, exact, file_info, info_table, ConvertArgs, StorageArg};

    #[test]
    fn rates_and_durations_keep_every_digit_without_running_to_hundreds() {
        assert_eq!(exact(1024.0000560068397), "1024.0000560068397");
        assert_eq!(exact(0.125), "0.125");
        assert_eq!(exact(1e-300), "1e-300");
        assert_eq!(exact(2e300), "2e300");
    }

    fn ncode() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../twr-formats/tests/data/ncode_5ch.rsp")
    }

    fn args(input: &Path, output: &Path) -> ConvertArgs {
        ConvertArgs {
            input: input.to_path_buf(),
            output: output.to_path_buf(),
            fs: None,
            clip: false,
            force: false,
            data_type: None,
            si: false,
            binary: false,
        }
    }

    #[test]
    fn info_of_the_ncode_file() {
        let i = file_info(&ncode(), None).unwrap();
        assert_eq!(i.format, Kind::Rpc3);
        assert_eq!(i.data_type, Some("SHORT_INTEGER"));
        assert_eq!(i.fs_hz, 250.0);
        assert_eq!(i.samples, 2048);
        assert_eq!(i.duration_s, 8.192);
        assert_eq!(i.channels.len(), 5);
        assert_eq!(i.channels[4].unit, "mm", "info shows the file's own units");
        assert!((i.channels[0].max.unwrap() - 241.96).abs() < 0.01);
        assert!((i.channels[0].rms - 70.1318).abs() < 0.01);
        let t = info_table(&i);
        assert!(
            t.contains("RPC III SHORT_INTEGER, 5 channels, 2048 samples at 250 Hz, 8.192 s"),
            "{t}"
        );
        assert!(t.contains("FDO_54xLoc_sh"), "{t}");
        let j = serde_json::to_value(&i).unwrap();
        assert_eq!(j["format"], "rpc3");
        assert_eq!(j["channels"][1]["unit"], "m/s^2");
        assert_eq!(j["fs_hz"], 250.0);
        let e = file_info(&ncode(), Some(200.0)).unwrap_err().to_string();
        assert!(
            e.contains("250 Hz") && e.contains("--fs says 200 Hz"),
            "{e}"
        );
    }

    #[test]
    fn rpc3_to_csv_to_rpc3_keeps_names_units_and_values_within_a_count() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("n.csv");
        let back = dir.path().join("n.rsp");
        convert(&args(&ncode(), &csv)).unwrap();
        let e = convert(&args(&ncode(), &csv)).unwrap_err().to_string();
        assert!(e.contains("already exists") && e.contains("--force"), "{e}");
        convert(&ConvertArgs {
            force: true,
            ..args(&ncode(), &csv)
        })
        .unwrap();
        convert(&args(&csv, &back)).unwrap();
        let a = rpc3::read_rpc3(&ncode()).unwrap();
        let b = rpc3::read_rpc3(&back).unwrap();
        assert_eq!(
            b.channels.iter().map(|c| &c.name).collect::<Vec<_>>(),
            a.channels.iter().map(|c| &c.name).collect::<Vec<_>>()
        );
        assert_eq!(b.channels[4].units, "mm");
        assert_eq!(b.sample_rate(), 250.0);
        for c in 0..5 {
            let (x, y) = (a.values(c), b.values(c));
            let q = b.channels[c].scale;
            assert_eq!(x.len(), y.len());
            assert!(x
                .iter()
                .zip(&y)
                .all(|(u, v)| (u - v).abs() <= q / 2.0 * (1.0 + 1e-9)));
        }
    }

    #[test]
    fn rpc3_to_rpc3_keeps_the_header_and_si_converts() {
        let dir = tempfile::tempdir().unwrap();
        let same = dir.path().join("same.rsp");
        convert(&args(&ncode(), &same)).unwrap();
        let a = rpc3::read_rpc3(&ncode()).unwrap();
        let b = rpc3::read_rpc3(&same).unwrap();
        assert_eq!(a.data, b.data);
        assert_eq!(a.extra, b.extra);
        let si = dir.path().join("si.csv");
        convert(&ConvertArgs {
            si: true,
            ..args(&ncode(), &si)
        })
        .unwrap();
        let s = twr_formats::csv::read_csv(&si, None).unwrap();
        assert_eq!(s.units()[4], "m");
        assert!((s.channel(4)[0] - a.values(4)[0] * 1e-3).abs() < 1e-12);
        let fl = dir.path().join("f.drv");
        convert(&ConvertArgs {
            data_type: Some(StorageArg::Float),
            ..args(&ncode(), &fl)
        })
        .unwrap();
        let f = rpc3::read_rpc3(&fl).unwrap();
        assert_eq!(f.data_type(), DataType::FloatingPoint);
        assert_eq!(
            f.values(0),
            a.values(0)
                .iter()
                .map(|v| f64::from(*v as f32))
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn csv_without_time_needs_fs_and_bad_extensions_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("a.csv");
        std::fs::write(&csv, "x [mm],y\n1,2\n3,-4\n").unwrap();
        let out = dir.path().join("a.tim");
        assert!(convert(&args(&csv, &out)).is_err());
        convert(&ConvertArgs {
            fs: Some(100.0),
            ..args(&csv, &out)
        })
        .unwrap();
        let f = rpc3::read_rpc3(&out).unwrap();
        assert_eq!(f.sample_rate(), 100.0);
        assert_eq!(f.channels[0].units, "mm");
        let v = f.values(1);
        assert!(
            (v[0] - 2.0).abs() < 1e-12 && (v[1] + 4.0).abs() < 1e-12,
            "{v:?}"
        );
        let e = convert(&args(&csv, &dir.path().join("a.xyz")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("a.xyz") && e.contains(".rsp"), "{e}");
    }
}
