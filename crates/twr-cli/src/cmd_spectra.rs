//! `twr frf`, `twr psd`: the spectral analysis commands on time-history files.
//!
//! Both stream their files block by block ([`TimeHistoryReader`]) into the Welch
//! accumulators of `twr_core::spectra`, so memory does not grow with the record, and the
//! results are bit for bit those of the whole record in memory.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use num_complex::Complex64;
use serde::Serialize;
use twr_core::frf::{frf_from_spectra, refuse_dead_inputs, Estimator, Frf};
use twr_core::spectra::{CrossSpectra, CrossSpectraStream, PsdStream, SpectraError, WelchConfig};
use twr_core::stats::Stats;
use twr_formats::stream::{Block, StreamHeader, TimeHistoryReader, Units};
use twr_formats::uff::{self, Encoding};
use twr_formats::{kind_of, Kind};

use crate::common::{check_output, say, split_names, write_json, WelchArgs, CHUNK};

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

/// `twr frf`: checks the output and options, streams both records through the Welch
/// accumulators, estimates the FRF, refuses one the inputs cannot support, and writes
/// it as JSON or as a universal file.
pub fn frf(args: &FrfArgs) -> Result<()> {
    check_output(&args.out, args.force)?;
    let uff_out = uff_output(args)?;
    let cfg = args.welch.config()?;
    let est: Estimator = args
        .estimator
        .parse()
        .map_err(|e| anyhow::anyhow!("--estimator: {e}"))?;
    let mut streams = FrfStreams::open(args)?;
    let cs = streams.cross_spectra(&cfg, est, args)?;
    let frf = streams.estimate(&cs, est, args)?;
    // A universal file by its extension (the kind time histories are chosen by);
    // anything else is JSON.
    if uff_out {
        write_frf_uff(&frf, &streams, est, &cfg, args)?;
    } else {
        write_frf_json(&frf, est, &cfg, &args.out)?;
    }
    report_frf(&frf, &args.out);
    Ok(())
}

/// Whether `--out` is a universal file; `--binary` is refused for any other output.
fn uff_output(args: &FrfArgs) -> Result<bool> {
    let uff_out = matches!(kind_of(&args.out), Ok(Kind::Uff));
    if args.binary && !uff_out {
        bail!(
            "{}: --binary is for a universal file (.uff, .unv) output; this one is written as JSON",
            args.out.display()
        );
    }
    Ok(uff_out)
}

/// What every error of `twr frf` after its options are read is about.
fn frf_context(args: &FrfArgs) -> String {
    format!(
        "FRF of {} to {}",
        args.response.display(),
        args.drive.display()
    )
}

/// The drive and response of `twr frf` as streams, with the channels chosen of each.
struct FrfStreams {
    drive: TimeHistoryReader,
    response: TimeHistoryReader,
    dh: StreamHeader,
    rh: StreamHeader,
    /// Indices of the chosen drive (input) channels.
    di: Vec<usize>,
    /// Indices of the chosen response (output) channels.
    ri: Vec<usize>,
}

impl FrfStreams {
    /// Opens both files (in SI units) and picks `--inputs` and `--outputs`.
    fn open(args: &FrfArgs) -> Result<Self> {
        let drive = TimeHistoryReader::open(&args.drive, args.fs, Units::Si)?;
        let response = TimeHistoryReader::open(&args.response, args.fs, Units::Si)?;
        let (dh, rh) = (drive.header().clone(), response.header().clone());
        let di = pick(&dh, &args.inputs, "inputs")?;
        let ri = pick(&rh, &args.outputs, "outputs")?;
        Ok(Self {
            drive,
            response,
            dh,
            rh,
            di,
            ri,
        })
    }

    /// The cross-spectral matrices of the chosen channels, block by block; records of
    /// other rates or lengths are refused (a CSV file's length is known only at its
    /// end, so the rest of the longer one is counted for the message).
    fn cross_spectra(
        &mut self,
        cfg: &WelchConfig,
        est: Estimator,
        args: &FrfArgs,
    ) -> Result<CrossSpectra> {
        let what = || frf_context(args);
        if self.dh.fs != self.rh.fs {
            return Err(SpectraError::SampleRateMismatch {
                drive: self.dh.fs,
                response: self.rh.fs,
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
        if let (Some(d), Some(r)) = (self.dh.len, self.rh.len) {
            if d != r {
                return mismatch(d, r);
            }
        }
        let mut acc = CrossSpectraStream::new(
            self.di.len(),
            self.ri.len(),
            self.dh.fs,
            cfg,
            est.syy_mode(),
        )
        .with_context(what)?;
        let (mut bd, mut br) = (Block::new(), Block::new());
        loop {
            let a = self.drive.read_block(CHUNK, &mut bd)?;
            let b = self.response.read_block(CHUNK, &mut br)?;
            if a != b {
                // One record ends first (CSV files say their length only at their end).
                let d = self.drive.position() + count_rest(&mut self.drive)?;
                let r = self.response.position() + count_rest(&mut self.response)?;
                return mismatch(d, r);
            }
            if a == 0 {
                break;
            }
            acc.push(&bd.select(&self.di), &br.select(&self.ri))
                .with_context(what)?;
        }
        acc.finish().with_context(what)
    }

    /// The FRF of the spectra, refusing a dead input and inputs that cannot be told
    /// apart (H there would be a guess, not a measurement).
    fn estimate(&self, cs: &CrossSpectra, est: Estimator, args: &FrfArgs) -> Result<Frf> {
        let inputs = names_of(&self.dh, &self.di);
        refuse_dead_inputs(cs, &inputs).with_context(|| {
            format!(
                "{} (leave the channel out with --inputs)",
                frf_context(args)
            )
        })?;
        let frf = frf_from_spectra(cs, est, inputs, names_of(&self.rh, &self.ri))
            .with_context(|| frf_context(args))?;
        refuse_singular_inputs(&frf.freq, &frf.condition, &frf.inputs)
            .with_context(|| format!("{}", args.drive.display()))?;
        Ok(frf)
    }
}

/// The names of the channels `idx` of a stream.
fn names_of(h: &StreamHeader, idx: &[usize]) -> Vec<String> {
    idx.iter().map(|&i| h.names[i].clone()).collect()
}

/// The units of the channels `idx` of a stream.
fn units_of(h: &StreamHeader, idx: &[usize]) -> Vec<String> {
    idx.iter().map(|&i| h.units[i].clone()).collect()
}

/// Writes the FRF as a universal file: per output and input the FRF and the ordinary
/// coherence (dataset 58, or 58b with `--binary`), with a note of how it was made.
fn write_frf_uff(
    frf: &Frf,
    streams: &FrfStreams,
    est: Estimator,
    cfg: &WelchConfig,
    args: &FrfArgs,
) -> Result<()> {
    let note = format!(
        "twr {} {} FRF, {} averages, {} block {}",
        env!("CARGO_PKG_VERSION"),
        est,
        frf.averages,
        cfg.window.name(),
        cfg.block
    );
    let encoding = if args.binary {
        Encoding::Binary
    } else {
        Encoding::Ascii
    };
    let bytes = uff::from_frf(
        frf,
        &units_of(&streams.dh, &streams.di),
        &units_of(&streams.rh, &streams.ri),
        &note,
    )
    .and_then(|f| uff::encode_as(&f, encoding))
    .with_context(|| format!("cannot write {}", args.out.display()))?;
    twr_formats::atomic::write_bytes_atomic(&args.out, &bytes)
        .with_context(|| format!("cannot write {}", args.out.display()))
}

/// Writes the FRF as the JSON of `twr frf` ([`FrfJson`]).
fn write_frf_json(frf: &Frf, est: Estimator, cfg: &WelchConfig, out: &Path) -> Result<()> {
    let per = |part: fn(&Complex64) -> f64| -> Vec<Vec<Vec<f64>>> {
        (0..frf.n_out())
            .map(|o| {
                (0..frf.n_in())
                    .map(|i| frf.h_of(o, i).iter().map(part).collect())
                    .collect()
            })
            .collect()
    };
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
    write_json(out, &json)
}

/// What `twr frf` says of the FRF it wrote to `out`.
fn report_frf(frf: &Frf, out: &Path) {
    let worst = frf.condition.iter().cloned().fold(0.0, f64::max);
    say!(
        "FRF {} outputs x {} inputs, {} lines of {:.4} Hz, {} averages; worst input condition number {:.3e}",
        frf.n_out(),
        frf.n_in(),
        frf.n_lines(),
        frf.freq.get(1).copied().unwrap_or(0.0),
        frf.averages,
        worst
    );
    say!("wrote {}", out.display());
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

/// `twr psd`.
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
    say!(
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
        say!(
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
        say!("wrote {}", out.display());
    }
    Ok(())
}
