//! `twr convert` and `twr info`: time-history files between CSV and MTS RPC III (chosen by
//! extension), and what is in them.
//!
//! Both work in the file's own units: `convert` keeps names, units and values as written
//! (unless `--si`), and `info` reports values in the units the file names.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use twr_core::{rms, Signals};
use twr_formats::rpc3::{self, DataType, OverflowPolicy, Rpc3File, Rpc3WriteOptions};
use twr_formats::{kind_of, Kind};

use crate::common::check_output;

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

/// Convert a time history between CSV and RPC III (.rsp, .drv, .tim), by extension.
///
/// Channel names, units and values are kept as written (a CSV in mm gives an RPC III
/// file in mm); `--si` converts known units to SI on the way. RPC III output stores
/// 16-bit counts with a per-channel scale that maps each channel's largest |value| to
/// 32752 counts (error at most half a count), or 32-bit floats with `--data-type float`.
/// An RPC III input written to RPC III keeps its header entries.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input file (.csv, .rsp, .drv, .tim).
    #[arg(value_name = "IN")]
    pub input: PathBuf,
    /// Output file (.csv, .rsp, .drv, .tim); refused if it exists, unless --force.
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
}

/// Show what a time-history file holds: channels, units, sample rate, duration, and
/// min/max/rms per channel in the file's units.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Time-history file (.csv, .rsp, .drv, .tim).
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
    /// Root-mean-square, file units.
    pub rms: f64,
    /// RPC III SCALE (units per count), for RPC III files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

/// The whole of `twr info --json`.
#[derive(Debug, Serialize)]
pub struct FileInfo {
    pub file: String,
    /// `csv` or `rpc3`.
    pub format: &'static str,
    /// RPC III storage (`SHORT_INTEGER` or `FLOATING_POINT`).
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

/// A file's contents in its own units, and its RPC III form when it is one.
fn read_raw(path: &Path, fs: Option<f64>) -> Result<(Signals, Option<Rpc3File>)> {
    match kind_of(path)? {
        Kind::Csv => {
            let s = twr_formats::csv::read_csv(path, fs)?;
            Ok((s, None))
        }
        Kind::Rpc3 => {
            let f = rpc3::read_rpc3(path)?;
            let s = f.to_signals()?;
            if let Some(given) = fs {
                if !(given.is_finite() && given > 0.0) || ((s.fs() - given) / given).abs() > 1e-6 {
                    bail!(
                        "{}: the file's sample rate is {} Hz (DELTA_T = {} s) but --fs says {given} Hz",
                        path.display(),
                        s.fs(),
                        f.delta_t
                    );
                }
            }
            Ok((s, Some(f)))
        }
    }
}

/// `twr convert IN OUT`.
pub fn convert(args: &ConvertArgs) -> Result<()> {
    let out_kind = kind_of(&args.output)?;
    kind_of(&args.input)?;
    check_output(&args.output, args.force)?;
    let (mut s, rpc_in) = read_raw(&args.input, args.fs)?;
    if args.si {
        s = twr_formats::units::to_si(s)
            .map_err(|m| anyhow::anyhow!("{}: {m}", args.input.display()))?;
    }
    match out_kind {
        Kind::Csv => {
            twr_formats::csv::write_csv(&args.output, &s)?;
            println!(
                "wrote {}: {} channels, {} samples at {} Hz (CSV)",
                args.output.display(),
                s.n_channels(),
                s.len(),
                s.fs()
            );
        }
        Kind::Rpc3 => {
            let file = rpc3_output(args, &s, rpc_in)?;
            for (c, &n) in file.clipped.iter().enumerate() {
                if n > 0 {
                    tracing::warn!(
                        "clipped {n} of {} samples of channel '{}' to the RPC III range",
                        file.len(),
                        file.channels[c].name
                    );
                }
            }
            rpc3::write_rpc3(&args.output, &file)?;
            println!(
                "wrote {}: {} channels, {} samples at {} Hz (RPC III {})",
                args.output.display(),
                file.n_channels(),
                file.len(),
                file.sample_rate(),
                file.data_type().keyword()
            );
        }
    }
    Ok(())
}

/// The RPC III file to write: an RPC III input re-encoded with its header when nothing
/// asks to change its values, otherwise a new file (keeping the input's other header
/// entries when the values are unchanged).
fn rpc3_output(args: &ConvertArgs, s: &Signals, rpc_in: Option<Rpc3File>) -> Result<Rpc3File> {
    let wanted = args.data_type.map(DataType::from);
    if let Some(f) = &rpc_in {
        if !args.si && wanted.is_none_or(|d| d == f.data_type()) {
            return Ok(f.clone());
        }
    }
    let drive = args
        .output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("drv"));
    let opts = Rpc3WriteOptions {
        data_type: wanted.unwrap_or(DataType::ShortInteger),
        overflow: if args.clip {
            OverflowPolicy::Clip
        } else {
            OverflowPolicy::Refuse
        },
        time_type: if drive { "DRIVE" } else { "RESPONSE" }.to_string(),
        ..Rpc3WriteOptions::default()
    };
    let mut file = Rpc3File::from_signals(s, &opts)
        .with_context(|| format!("converting {}", args.input.display()))?;
    if let (Some(f), false) = (rpc_in, args.si) {
        file.extra = f.extra;
    }
    Ok(file)
}

/// Summary of a file (values in its own units).
pub fn file_info(path: &Path, fs: Option<f64>) -> Result<FileInfo> {
    let (s, rpc) = read_raw(path, fs)?;
    let channels = (0..s.n_channels())
        .map(|c| {
            let x = s.channel(c);
            ChannelInfo {
                index: c + 1,
                name: s.names()[c].clone(),
                unit: s.units()[c].clone(),
                min: x.iter().copied().reduce(f64::min),
                max: x.iter().copied().reduce(f64::max),
                rms: rms(x),
                scale: rpc
                    .as_ref()
                    .filter(|f| f.data_type() == DataType::ShortInteger)
                    .map(|f| f.channels[c].scale),
            }
        })
        .collect();
    Ok(FileInfo {
        file: path.display().to_string(),
        format: if rpc.is_some() { "rpc3" } else { "csv" },
        data_type: rpc.as_ref().map(|f| f.data_type().keyword()),
        fs_hz: s.fs(),
        samples: s.len(),
        duration_s: s.duration(),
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

/// The text form of `twr info`.
pub fn info_table(i: &FileInfo) -> String {
    let mut out = format!(
        "{}: {}{}, {} channels, {} samples at {} Hz, {} s\n",
        i.file,
        if i.format == "rpc3" { "RPC III" } else { "CSV" },
        i.data_type.map(|d| format!(" {d}")).unwrap_or_default(),
        i.channels.len(),
        i.samples,
        i.fs_hz,
        i.duration_s
    );
    let w = i
        .channels
        .iter()
        .map(|c| c.name.chars().count())
        .max()
        .unwrap_or(4)
        .max(4);
    let wu = i
        .channels
        .iter()
        .map(|c| c.unit.chars().count())
        .max()
        .unwrap_or(4)
        .max(4);
    let has_scale = i.channels.iter().any(|c| c.scale.is_some());
    out.push_str(&format!(
        "{:>3}  {:<w$}  {:<wu$}  {:>13}  {:>13}  {:>13}{}\n",
        "#",
        "name",
        "unit",
        "min",
        "max",
        "rms",
        if has_scale { "          scale" } else { "" }
    ));
    let opt = |x: Option<f64>| x.map(num).unwrap_or_else(|| "-".into());
    for c in &i.channels {
        out.push_str(&format!(
            "{:>3}  {:<w$}  {:<wu$}  {:>13}  {:>13}  {:>13}{}\n",
            c.index,
            c.name,
            c.unit,
            opt(c.min),
            opt(c.max),
            num(c.rms),
            c.scale.map(|s| format!("  {s:>13.6e}")).unwrap_or_default()
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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
        }
    }

    #[test]
    fn info_of_the_ncode_file() {
        let i = file_info(&ncode(), None).unwrap();
        assert_eq!(i.format, "rpc3");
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
