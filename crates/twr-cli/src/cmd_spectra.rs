//! `twr frf`, `twr psd`: the spectral analysis commands on time-history files.
//!
//! Both stream their files block by block ([`TimeHistoryReader`]) into the Welch
//! accumulators of `twr_core::spectra`, so memory does not grow with the record, and the
//! results are bit for bit those of the whole record in memory.

use crate::common::{check_output, split_names, write_json, WelchArgs};
use anyhow::{bail, Context, Result};
use serde::Serialize;
use std::path::PathBuf;
use twr_core::frf::{frf_from_spectra, Estimator};
use twr_core::spectra::{CrossSpectraStream, PsdStream, SpectraError};
use twr_core::stats::Stats;
use twr_formats::stream::{Block, StreamHeader, TimeHistoryReader, Units};

/// Samples per channel read at a time (64 s at 1024 Hz: 24 channels take 12.6 MB).
pub const CHUNK: usize = 1 << 16;

/// Indices of the channels named in the comma-separated `names` (all when `None`);
/// `what` names the option in errors. A name given twice is refused: the FRF of two
/// copies of one input splits H between them.
fn pick(h: &StreamHeader, names: &Option<String>, what: &str) -> Result<Vec<usize>> {
    let list = names.as_deref().map(split_names);
    if let Some(l) = &list {
        if let Some((i, n)) = l.iter().enumerate().find(|(i, n)| l[..*i].contains(n)) {
            bail!(
                "--{what}: channel '{n}' is given twice (items {} and {} of the list); give each channel once",
                l.iter().position(|m| m == n).expect("found") + 1,
                i + 1
            );
        }
    }
    let refs: Option<Vec<&str>> = list
        .as_ref()
        .map(|l| l.iter().map(String::as_str).collect());
    h.indices(refs.as_deref())
        .with_context(|| format!("--{what}"))
}

/// Estimate the FRF matrix and coherences from a drive and its response.
#[derive(Debug, clap::Args)]
pub struct FrfArgs {
    /// Drive (input) time history (.csv, .rsp, .drv, .tim, .uff, .unv).
    #[arg(long)]
    pub drive: PathBuf,
    /// Response (output) time history, same rate and length as the drive.
    #[arg(long)]
    pub response: PathBuf,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Drive channels to use, comma-separated (default: all).
    #[arg(long)]
    pub inputs: Option<String>,
    /// Response channels to use, comma-separated (default: all).
    #[arg(long)]
    pub outputs: Option<String>,
    /// Estimator: h1 (noise on the outputs), h2 (noise on the inputs), hv.
    #[arg(long, default_value = "h1")]
    pub estimator: String,
    #[command(flatten)]
    pub welch: WelchArgs,
    /// Output file: JSON, or with the extension .uff or .unv Universal File Format
    /// dataset 58 (per output and input the FRF and the ordinary coherence) for modal
    /// and test software.
    #[arg(long)]
    pub out: PathBuf,
    /// Write the universal file as binary dataset 58b (little-endian doubles) instead
    /// of ASCII.
    #[arg(long)]
    pub binary: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// The JSON of `twr frf`: `h_re`/`h_im` are indexed [output][input][frequency].
#[derive(Serialize)]
struct FrfJson<'a> {
    freq_hz: &'a [f64],
    inputs: &'a [String],
    outputs: &'a [String],
    estimator: String,
    window: String,
    block: usize,
    overlap: f64,
    averages: usize,
    h_re: Vec<Vec<Vec<f64>>>,
    h_im: Vec<Vec<Vec<f64>>>,
    /// Multiple coherence, [output][frequency].
    coherence: &'a [Vec<f64>],
    /// Condition number of the input cross-spectral matrix per line (null if singular).
    condition_number: Vec<Option<f64>>,
}

pub fn frf(args: &FrfArgs) -> Result<()> {
    check_output(&args.out, args.force)?;
    let uff_out = matches!(twr_formats::kind_of(&args.out), Ok(twr_formats::Kind::Uff));
    if args.binary && !uff_out {
        anyhow::bail!(
            "{}: --binary is for a universal file (.uff, .unv) output; this one is written as JSON",
            args.out.display()
        );
    }
    let cfg = args.welch.config()?;
    let est: Estimator = args
        .estimator
        .parse()
        .map_err(|e| anyhow::anyhow!("--estimator: {e}"))?;
    let mut drive = TimeHistoryReader::open(&args.drive, args.fs, Units::Si)?;
    let mut response = TimeHistoryReader::open(&args.response, args.fs, Units::Si)?;
    let (dh, rh) = (drive.header().clone(), response.header().clone());
    let di = pick(&dh, &args.inputs, "inputs")?;
    let ri = pick(&rh, &args.outputs, "outputs")?;
    let what = || {
        format!(
            "FRF of {} to {}",
            args.response.display(),
            args.drive.display()
        )
    };
    if dh.fs != rh.fs {
        return Err(SpectraError::SampleRateMismatch {
            drive: dh.fs,
            response: rh.fs,
        })
        .with_context(what);
    }
    let mismatch = |d: usize, r: usize| {
        Err(SpectraError::LengthMismatch {
            drive: d,
            response: r,
        })
        .with_context(what)
    };
    if let (Some(d), Some(r)) = (dh.len, rh.len) {
        if d != r {
            return mismatch(d, r);
        }
    }
    let mut acc = CrossSpectraStream::new(di.len(), ri.len(), dh.fs, &cfg, est.syy_mode())
        .with_context(what)?;
    let (mut bd, mut br) = (Block::new(), Block::new());
    loop {
        let a = drive.read_block(CHUNK, &mut bd)?;
        let b = response.read_block(CHUNK, &mut br)?;
        if a != b {
            // One record ends first (CSV files say their length only at their end).
            let d = drive.position() + count_rest(&mut drive)?;
            let r = response.position() + count_rest(&mut response)?;
            return mismatch(d, r);
        }
        if a == 0 {
            break;
        }
        acc.push(&bd.select(&di), &br.select(&ri))
            .with_context(what)?;
    }
    let cs = acc.finish().with_context(what)?;
    let names = |h: &StreamHeader, idx: &[usize]| -> Vec<String> {
        idx.iter().map(|&i| h.names[i].clone()).collect()
    };
    twr_core::frf::refuse_dead_inputs(&cs, &names(&dh, &di))
        .with_context(|| format!("{} (leave the channel out with --inputs)", what()))?;
    let frf = frf_from_spectra(&cs, est, names(&dh, &di), names(&rh, &ri)).with_context(what)?;
    let per = |part: fn(&num_complex::Complex64) -> f64| -> Vec<Vec<Vec<f64>>> {
        (0..frf.n_out())
            .map(|o| {
                (0..frf.n_in())
                    .map(|i| frf.h_of(o, i).iter().map(part).collect())
                    .collect()
            })
            .collect()
    };
    refuse_singular_inputs(&frf.freq, &frf.condition, &frf.inputs)
        .with_context(|| format!("{}", args.drive.display()))?;
    // A universal file by its extension (the kind time histories are chosen by);
    // anything else is JSON.
    if uff_out {
        let units = |h: &StreamHeader, idx: &[usize]| -> Vec<String> {
            idx.iter().map(|&i| h.units[i].clone()).collect()
        };
        let note = format!(
            "twr {} {} FRF, {} averages, {} block {}",
            env!("CARGO_PKG_VERSION"),
            est,
            frf.averages,
            cfg.window.name(),
            cfg.block
        );
        let bytes = twr_formats::uff::from_frf(&frf, &units(&dh, &di), &units(&rh, &ri), &note)
            .and_then(|f| {
                let encoding = if args.binary {
                    twr_formats::uff::Encoding::Binary
                } else {
                    twr_formats::uff::Encoding::Ascii
                };
                twr_formats::uff::encode_as(&f, encoding)
            })
            .with_context(|| format!("cannot write {}", args.out.display()))?;
        twr_formats::atomic::write_bytes_atomic(&args.out, &bytes)
            .with_context(|| format!("cannot write {}", args.out.display()))?;
        report_frf(&frf, &args.out);
        return Ok(());
    }
    let json = FrfJson {
        freq_hz: &frf.freq,
        inputs: &frf.inputs,
        outputs: &frf.outputs,
        estimator: est.to_string(),
        window: cfg.window.name(),
        block: cfg.block,
        overlap: cfg.overlap,
        averages: frf.averages,
        h_re: per(|c| c.re),
        h_im: per(|c| c.im),
        coherence: &frf.coherence,
        condition_number: frf
            .condition
            .iter()
            .map(|c| c.is_finite().then_some(*c))
            .collect(),
    };
    write_json(&args.out, &json)?;
    report_frf(&frf, &args.out);
    Ok(())
}

/// What `twr frf` says of the FRF it wrote to `out`.
fn report_frf(frf: &twr_core::frf::Frf, out: &std::path::Path) {
    let worst = frf.condition.iter().cloned().fold(0.0, f64::max);
    crate::say!(
        "FRF {} outputs x {} inputs, {} lines of {:.4} Hz, {} averages; worst input condition number {:.3e}",
        frf.n_out(),
        frf.n_in(),
        frf.n_lines(),
        frf.freq.get(1).copied().unwrap_or(0.0),
        frf.averages,
        worst
    );
    crate::say!("wrote {}", out.display());
}

/// Refuses an FRF whose input cross-spectral matrix is singular at some line
/// (condition number not finite): H there is a minimum-norm guess (it splits the
/// response between collinear inputs, or is 0 where no input has energy), not a
/// measurement.
fn refuse_singular_inputs(freq: &[f64], condition: &[f64], inputs: &[String]) -> Result<()> {
    let bad: Vec<usize> = (0..condition.len())
        .filter(|&l| !condition[l].is_finite())
        .collect();
    if let Some(&first) = bad.first() {
        bail!(
            "the inputs {} cannot be told apart: their cross-spectral matrix is singular \
             (condition number {}) at {} of {} lines, the first at {} Hz; the drive channels are \
             collinear or carry no energy there (drive each input with its own broadband signal)",
            inputs.join(", "),
            condition[first],
            bad.len(),
            condition.len(),
            freq[first]
        );
    }
    Ok(())
}

/// Power (or amplitude) spectral densities of every channel of a file.
#[derive(Debug, clap::Args)]
pub struct PsdArgs {
    /// Time history (.csv, .rsp, .drv, .tim, .uff, .unv).
    pub file: PathBuf,
    /// Sample rate (Hz) for CSV files without a time column.
    #[arg(long)]
    pub fs: Option<f64>,
    #[command(flatten)]
    pub welch: WelchArgs,
    /// Write amplitude spectral density (sqrt of the PSD, unit/sqrt(Hz)) instead of PSD.
    #[arg(long)]
    pub asd: bool,
    /// Output JSON file (freq_hz, channels, units, and psd or asd [channel][frequency]).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
}

#[derive(Serialize)]
struct PsdJson<'a> {
    freq_hz: &'a [f64],
    channels: &'a [String],
    units: Vec<String>,
    kind: &'static str,
    window: String,
    block: usize,
    overlap: f64,
    values: Vec<Vec<f64>>,
}

/// Reads the rest of a stream, counting its samples.
fn count_rest(r: &mut TimeHistoryReader) -> Result<usize> {
    let mut b = Block::new();
    let mut n = 0;
    loop {
        let k = r.read_block(CHUNK, &mut b)?;
        if k == 0 {
            return Ok(n);
        }
        n += k;
    }
}

pub fn psd(args: &PsdArgs) -> Result<()> {
    if let Some(out) = &args.out {
        check_output(out, args.force)?;
    }
    let cfg = args.welch.config()?;
    let mut r = TimeHistoryReader::open(&args.file, args.fs, Units::Si)?;
    let h = r.header().clone();
    let what = || format!("PSD of {}", args.file.display());
    let mut acc = PsdStream::new(h.n_channels(), h.fs, &cfg).with_context(what)?;
    let mut stats = Stats::new(h.n_channels());
    let mut b = Block::new();
    while r.read_block(CHUNK, &mut b)? > 0 {
        let c = b.channels();
        acc.push(&c).with_context(what)?;
        stats.add(&c);
    }
    let (freq, psds) = acc.finish().with_context(what)?;
    let stats = stats.finish();
    let df = h.fs / cfg.block as f64;
    crate::say!(
        "{:<16} {:>14} {:>14} {:>12}",
        "channel",
        "rms",
        "rms from PSD",
        "peak at Hz"
    );
    for (c, p) in psds.iter().enumerate() {
        let ms: f64 = p.iter().sum::<f64>() * df;
        let peak = p
            .iter()
            .enumerate()
            .fold((0, 0.0), |m, (k, v)| if *v > m.1 { (k, *v) } else { m });
        crate::say!(
            "{:<16} {:>14.6e} {:>14.6e} {:>12.3}",
            h.names[c],
            stats[c].rms,
            ms.sqrt(),
            freq[peak.0]
        );
    }
    if let Some(out) = &args.out {
        let (kind, values, suffix) = if args.asd {
            (
                "asd",
                psds.iter()
                    .map(|p| p.iter().map(|v| v.sqrt()).collect())
                    .collect(),
                "/sqrt(Hz)",
            )
        } else {
            ("psd", psds, "^2/Hz")
        };
        let units = h
            .units
            .iter()
            .map(|u| {
                if u.is_empty() {
                    format!("1{suffix}")
                } else {
                    format!("{u}{suffix}")
                }
            })
            .collect();
        write_json(
            out,
            &PsdJson {
                freq_hz: &freq,
                channels: &h.names,
                units,
                kind,
                window: cfg.window.name(),
                block: cfg.block,
                overlap: cfg.overlap,
                values,
            },
        )?;
        crate::say!("wrote {}", out.display());
    }
    Ok(())
}
