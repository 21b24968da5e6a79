//! Welch estimation of auto and cross spectral density matrices.
//!
//! One engine ([`cross_spectra`], and the PSD functions built on the same code) cuts
//! every channel into segments of `block` samples, optionally removes each segment's
//! mean, applies the window, takes each channel's real FFT **once per segment** and
//! accumulates the products `conj(A_i) B_j` of all requested channel pairs. The result
//! is the averaged, one-sided spectral *density* in `unit_a * unit_b / Hz`, identical
//! to `scipy.signal.csd(a, b, fs, window, nperseg=block, noverlap, detrend,
//! scaling='density')` (and `welch` for the auto spectra):
//!
//! ```text
//! S_ab[k] = c_k / (fs * sum(w^2) * n_avg) * sum_segments conj(A[k]) B[k]
//! ```
//!
//! with `c_k = 2` except at DC and (for an even block) Nyquist, where `c_k = 1`.
//!
//! Segments start every `step = block - noverlap` samples, `noverlap = floor(overlap *
//! block)`; trailing samples that do not fill a segment are not used (as scipy does).
//! A record shorter than one block is an error ([`SpectraError::RecordTooShort`]): it
//! is never zero-padded. A non-finite sample is an error naming the channel and index
//! ([`SpectraError::NonFinite`]); it is detected from the sums (the data are read
//! once), so samples after the last whole segment, which are not used, are not checked.
//!
//! The work is parallel (rayon): the FFTs of a batch of segments, then the frequency
//! lines, each line's products added in segment order. Every sum is thus one sequential
//! sum over the segments, so results are bit-identical whatever the number of threads,
//! and a record fed in chunks ([`CrossSpectraStream`], [`PsdStream`]: long files read
//! block by block, in memory that does not grow with the record) gives bit for bit the
//! result of the whole record in memory, whatever the chunk lengths.

use nalgebra::DMatrixView;
use num_complex::Complex64;
use rayon::iter::{IndexedParallelIterator, ParallelIterator};
use rayon::slice::ParallelSliceMut;
use thiserror::Error;

use crate::window::Window;

/// Removal of a trend from each segment before windowing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Detrend {
    /// Use the samples as they are (the default; scipy `detrend=False`).
    #[default]
    None,
    /// Subtract each segment's mean (scipy `detrend='constant'`).
    Mean,
}

impl std::str::FromStr for Detrend {
    type Err = String;
    /// Parses `none` (or `off`, `false`) and `mean` (or `constant`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" | "off" | "false" => Ok(Detrend::None),
            "mean" | "constant" => Ok(Detrend::Mean),
            _ => Err(format!("unknown detrend '{s}' (allowed: none, mean)")),
        }
    }
}

/// Settings of a Welch estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WelchConfig {
    /// Segment (block) length in samples, at least 2; the FFT length. The line spacing
    /// is `fs / block` Hz.
    pub block: usize,
    /// Overlap of consecutive segments as a fraction of `block`, in `[0, 1)`.
    pub overlap: f64,
    /// Window applied to each segment.
    pub window: Window,
    /// Trend removal per segment.
    pub detrend: Detrend,
}

impl Default for WelchConfig {
    /// Block 2048, 50 % overlap, Hann, no detrending.
    fn default() -> Self {
        Self {
            block: 2048,
            overlap: 0.5,
            window: Window::Hann,
            detrend: Detrend::None,
        }
    }
}

impl WelchConfig {
    /// A default configuration with the given block length.
    pub fn with_block(block: usize) -> Self {
        Self {
            block,
            ..Self::default()
        }
    }

    /// Checks `block >= 2` and `0 <= overlap < 1`.
    pub fn validate(&self) -> Result<(), SpectraError> {
        if self.block < 2 {
            return Err(SpectraError::BlockTooSmall { block: self.block });
        }
        if !(self.overlap.is_finite() && (0.0..1.0).contains(&self.overlap)) {
            return Err(SpectraError::BadOverlap {
                overlap: self.overlap,
            });
        }
        if let Window::Tukey { alpha } = self.window {
            if !(alpha.is_finite() && (0.0..=1.0).contains(&alpha)) {
                return Err(SpectraError::BadTukeyAlpha { alpha });
            }
        }
        Ok(())
    }

    /// Overlapping samples, `floor(overlap * block)` (a value within 1e-9 of an integer
    /// is taken as that integer), at most `block - 1`.
    pub fn noverlap(&self) -> usize {
        let v = self.overlap * self.block as f64;
        let r = v.round();
        let k = if (v - r).abs() < 1e-9 { r } else { v.floor() };
        (k.max(0.0) as usize).min(self.block.saturating_sub(1))
    }

    /// Hop between segment starts, `block - noverlap` samples.
    pub fn step(&self) -> usize {
        self.block - self.noverlap()
    }

    /// Number of segments averaged for a record of `len` samples (0 if shorter than a
    /// block).
    pub fn n_segments(&self, len: usize) -> usize {
        if len < self.block || self.block == 0 {
            0
        } else {
            (len - self.block) / self.step() + 1
        }
    }

    /// Number of one-sided frequency lines, `block / 2 + 1`.
    pub fn n_lines(&self) -> usize {
        self.block / 2 + 1
    }

    /// Line frequencies `k fs / block`, Hz, `k = 0 .. n_lines`.
    pub fn frequencies(&self, fs: f64) -> Vec<f64> {
        (0..self.n_lines())
            .map(|k| k as f64 * fs / self.block as f64)
            .collect()
    }
}

/// Why a spectral or FRF estimate could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SpectraError {
    #[error("block length must be at least 2 samples, got {block}")]
    BlockTooSmall { block: usize },
    #[error("overlap must be a fraction in [0, 1), got {overlap}")]
    BadOverlap { overlap: f64 },
    #[error("Tukey window alpha must be in [0, 1], got {alpha}")]
    BadTukeyAlpha { alpha: f64 },
    #[error("sample rate must be finite and positive, got {0} Hz")]
    BadSampleRate(f64),
    #[error("no {0} channels were given")]
    NoChannels(&'static str),
    #[error("record of {len} samples is shorter than one block of {block} samples")]
    RecordTooShort { len: usize, block: usize },
    #[error("{channel} has {len} samples but {first} has {first_len}")]
    UnequalLength {
        channel: String,
        len: usize,
        first: String,
        first_len: usize,
    },
    #[error("{channel} has a non-finite sample ({value}) at index {index}")]
    NonFinite {
        channel: String,
        index: usize,
        value: f64,
    },
    #[error("{what}: {given} channels were pushed into a stream of {expected}")]
    ChannelCount {
        what: &'static str,
        given: usize,
        expected: usize,
    },
    #[error("drive sample rate {drive} Hz differs from response sample rate {response} Hz")]
    SampleRateMismatch { drive: f64, response: f64 },
    #[error("drive has {drive} samples but response has {response}")]
    LengthMismatch { drive: usize, response: usize },
    #[error(
        "the H2 estimator needs as many outputs as inputs, got {n_in} inputs and {n_out} outputs"
    )]
    NotSquare { n_in: usize, n_out: usize },
    #[error("{what}: {given} names for {expected} channels")]
    NameCount {
        what: &'static str,
        given: usize,
        expected: usize,
    },
    /// [`crate::frf::Estimator::Bla`] was asked of Welch spectra.
    #[error("the BLA estimator needs a periodic excitation record and its layout (twr_core::bla), not Welch spectra")]
    NotWelch,
    /// An FRF input whose auto spectrum is zero at every line (a channel zero, or
    /// constant and detrended, in every sample): the FRF would have a zero column from
    /// a singular input matrix ([`crate::frf::refuse_dead_inputs`]).
    #[error("input '{name}' is never excited (its auto spectrum is zero at every line: a channel zero, or constant with the mean removed, in every sample): an FRF needs every input excited; leave it out")]
    DeadInput { name: String },
}

/// How much of the output auto-spectral matrix [`cross_spectra_with`] computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SyyMode {
    /// The full `n_y x n_y` matrix (needed by the H2 estimator).
    #[default]
    Full,
    /// Only the diagonal (the outputs' PSDs), enough for H1 and Hv; the off-diagonal
    /// entries of [`CrossSpectra::syy`] are then NaN, so a misuse cannot go unnoticed.
    Diagonal,
}

/// Averaged one-sided cross-spectral density matrices of inputs `x` and outputs `y`.
///
/// Per frequency line, `S_xx` (`n_x x n_x`), `S_xy` (`n_x x n_y`) and `S_yy`
/// (`n_y x n_y`) with `S_ab[i][j] = scipy.signal.csd(a_i, b_j, scaling='density')`,
/// i.e. `E[conj(A_i) B_j]`, in `unit_a unit_b / Hz`. Each block is stored
/// column-major, the blocks one after the other in frequency order.
#[derive(Debug, Clone, PartialEq)]
pub struct CrossSpectra {
    /// Line frequencies, Hz.
    pub freq: Vec<f64>,
    /// Number of input channels.
    pub n_x: usize,
    /// Number of output channels.
    pub n_y: usize,
    /// Number of segments averaged.
    pub averages: usize,
    /// Whether `S_yy` was computed in full (else only its diagonal, see [`SyyMode`]).
    pub syy_full: bool,
    sxx: Vec<Complex64>,
    sxy: Vec<Complex64>,
    syy: Vec<Complex64>,
}

impl CrossSpectra {
    /// Spectral matrices from their blocks (for estimators that form their own sums, such
    /// as [`crate::bla`]'s pooled period spectra): `sxx` (`n_x x n_x`) and `sxy` (`n_x x
    /// n_y`) one column-major block per line, `syy_diag` the `n_y` output auto spectra
    /// per line (`S_yy` is then [`SyyMode::Diagonal`]).
    pub(crate) fn from_blocks(
        freq: Vec<f64>,
        (n_x, n_y): (usize, usize),
        averages: usize,
        sxx: Vec<Complex64>,
        sxy: Vec<Complex64>,
        syy_diag: &[f64],
    ) -> CrossSpectra {
        let nl = freq.len();
        debug_assert_eq!(sxx.len(), nl * n_x * n_x);
        debug_assert_eq!(sxy.len(), nl * n_x * n_y);
        debug_assert_eq!(syy_diag.len(), nl * n_y);
        let mut syy = vec![Complex64::new(f64::NAN, f64::NAN); nl * n_y * n_y];
        for l in 0..nl {
            for b in 0..n_y {
                syy[l * n_y * n_y + b * n_y + b] = Complex64::new(syy_diag[l * n_y + b], 0.0);
            }
        }
        CrossSpectra {
            freq,
            n_x,
            n_y,
            averages,
            syy_full: false,
            sxx,
            sxy,
            syy,
        }
    }

    /// Number of frequency lines.
    pub fn n_lines(&self) -> usize {
        self.freq.len()
    }

    /// `S_xx` at `line`, `n_x x n_x` (Hermitian).
    pub fn sxx(&self, line: usize) -> DMatrixView<'_, Complex64> {
        let n = self.n_x * self.n_x;
        DMatrixView::from_slice(&self.sxx[line * n..(line + 1) * n], self.n_x, self.n_x)
    }

    /// `S_xy` at `line`, `n_x x n_y`.
    pub fn sxy(&self, line: usize) -> DMatrixView<'_, Complex64> {
        let n = self.n_x * self.n_y;
        DMatrixView::from_slice(&self.sxy[line * n..(line + 1) * n], self.n_x, self.n_y)
    }

    /// `S_yy` at `line`, `n_y x n_y` (off-diagonal NaN unless [`Self::syy_full`]).
    pub fn syy(&self, line: usize) -> DMatrixView<'_, Complex64> {
        let n = self.n_y * self.n_y;
        DMatrixView::from_slice(&self.syy[line * n..(line + 1) * n], self.n_y, self.n_y)
    }

    /// `S_xx[i][j]` at `line`.
    pub fn sxx_at(&self, i: usize, j: usize, line: usize) -> Complex64 {
        self.sxx[line * self.n_x * self.n_x + j * self.n_x + i]
    }

    /// `S_xy[i][j]` at `line` (input `i`, output `j`).
    pub fn sxy_at(&self, i: usize, j: usize, line: usize) -> Complex64 {
        self.sxy[line * self.n_x * self.n_y + j * self.n_x + i]
    }

    /// `S_yy[i][j]` at `line`.
    pub fn syy_at(&self, i: usize, j: usize, line: usize) -> Complex64 {
        self.syy[line * self.n_y * self.n_y + j * self.n_y + i]
    }

    /// PSD of input `i` over all lines, `unit^2 / Hz`.
    pub fn psd_x(&self, i: usize) -> Vec<f64> {
        (0..self.n_lines())
            .map(|l| self.sxx_at(i, i, l).re)
            .collect()
    }

    /// PSD of output `j` over all lines, `unit^2 / Hz`.
    pub fn psd_y(&self, j: usize) -> Vec<f64> {
        (0..self.n_lines())
            .map(|l| self.syy_at(j, j, l).re)
            .collect()
    }

    /// Cross spectrum `S_xy[i][j]` over all lines.
    pub fn csd_xy(&self, i: usize, j: usize) -> Vec<Complex64> {
        (0..self.n_lines()).map(|l| self.sxy_at(i, j, l)).collect()
    }

    /// Ordinary coherence `|S_xy|^2 / (S_xx S_yy)` between input `i` and output `j`
    /// over all lines (0 where either auto spectrum is 0), as `scipy.signal.coherence`.
    pub fn coherence_xy(&self, i: usize, j: usize) -> Vec<f64> {
        (0..self.n_lines())
            .map(|l| {
                let d = self.sxx_at(i, i, l).re * self.syy_at(j, j, l).re;
                if d > 0.0 {
                    self.sxy_at(i, j, l).norm_sqr() / d
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// Cross-spectral matrices of inputs `x` and outputs `y` (full `S_yy`): see
/// [`CrossSpectra`] and the module documentation. All channels must have the same
/// length, at least one block; `fs` in Hz.
pub fn cross_spectra(
    x: &[&[f64]],
    y: &[&[f64]],
    fs: f64,
    cfg: &WelchConfig,
) -> Result<CrossSpectra, SpectraError> {
    cross_spectra_with(x, y, fs, cfg, SyyMode::Full)
}

/// Names channel `c` of the combined vector `z = [x; y]` in errors.
fn xy_label(nx: usize) -> impl Fn(usize) -> String {
    move |c: usize| {
        if c < nx {
            format!("input channel {c}")
        } else {
            format!("output channel {}", c - nx)
        }
    }
}

/// Cross rows of the combined vector `z = [x; y]`: rows `i < nx` (all of them when
/// `S_yy` is wanted in full) take every `j >= i`; the other channels only their auto
/// spectra.
fn cross_rows(nx: usize, ny: usize, mode: SyyMode) -> usize {
    if mode == SyyMode::Full {
        nx + ny
    } else {
        nx
    }
}

/// [`cross_spectra`] choosing how much of `S_yy` to compute ([`SyyMode::Diagonal`]
/// saves about `n_y^2 / 2` products per line and segment).
pub fn cross_spectra_with(
    x: &[&[f64]],
    y: &[&[f64]],
    fs: f64,
    cfg: &WelchConfig,
    mode: SyyMode,
) -> Result<CrossSpectra, SpectraError> {
    if x.is_empty() {
        return Err(SpectraError::NoChannels("input"));
    }
    if y.is_empty() {
        return Err(SpectraError::NoChannels("output"));
    }
    let (nx, ny) = (x.len(), y.len());
    let mut chans: Vec<&[f64]> = Vec::with_capacity(nx + ny);
    chans.extend_from_slice(x);
    chans.extend_from_slice(y);
    let acc = welch_core(&chans, fs, cfg, cross_rows(nx, ny, mode), &xy_label(nx))?;
    Ok(assemble(&acc, nx, ny, mode, cfg.frequencies(fs)))
}

/// The [`CrossSpectra`] of summed, scaled products.
fn assemble(
    acc: &Accumulated,
    nx: usize,
    ny: usize,
    mode: SyyMode,
    freq: Vec<f64>,
) -> CrossSpectra {
    let n = nx + ny;
    let cross = cross_rows(nx, ny, mode);
    let nl = acc.n_lines;
    let mut sxx = vec![Complex64::new(0.0, 0.0); nl * nx * nx];
    let mut sxy = vec![Complex64::new(0.0, 0.0); nl * nx * ny];
    let nan = Complex64::new(f64::NAN, f64::NAN);
    let fill = if mode == SyyMode::Full {
        Complex64::new(0.0, 0.0)
    } else {
        nan
    };
    let mut syy = vec![fill; nl * ny * ny];
    for l in 0..nl {
        for i in 0..cross {
            for j in i..n {
                let v = acc.cross(l, i, j);
                if i < nx && j < nx {
                    sxx[l * nx * nx + j * nx + i] = v;
                    sxx[l * nx * nx + i * nx + j] = v.conj();
                } else if i < nx {
                    sxy[l * nx * ny + (j - nx) * nx + i] = v;
                } else {
                    let (a, b) = (i - nx, j - nx);
                    syy[l * ny * ny + b * ny + a] = v;
                    syy[l * ny * ny + a * ny + b] = v.conj();
                }
            }
        }
        for c in cross.max(nx)..n {
            let b = c - nx;
            syy[l * ny * ny + b * ny + b] = Complex64::new(acc.auto(l, c), 0.0);
        }
    }
    CrossSpectra {
        freq,
        n_x: nx,
        n_y: ny,
        averages: acc.averages,
        syy_full: mode == SyyMode::Full,
        sxx,
        sxy,
        syy,
    }
}

/// Cross-spectral matrices of a record that arrives in chunks (a long file read block by
/// block): the same segments, the same sums in the same order, hence **bit for bit** the
/// [`CrossSpectra`] that [`cross_spectra_with`] gives for the whole record, whatever the
/// chunk lengths. Memory: the sums, one batch of spectra, and the samples not yet used
/// by a whole segment (at most a block plus a batch of hops per channel).
pub struct CrossSpectraStream {
    nx: usize,
    ny: usize,
    mode: SyyMode,
    freq: Vec<f64>,
    stream: WelchStream,
}

impl CrossSpectraStream {
    /// A stream of `n_x` input and `n_y` output channels sampled at `fs` Hz.
    pub fn new(
        n_x: usize,
        n_y: usize,
        fs: f64,
        cfg: &WelchConfig,
        mode: SyyMode,
    ) -> Result<Self, SpectraError> {
        if n_x == 0 {
            return Err(SpectraError::NoChannels("input"));
        }
        if n_y == 0 {
            return Err(SpectraError::NoChannels("output"));
        }
        Ok(CrossSpectraStream {
            nx: n_x,
            ny: n_y,
            mode,
            freq: cfg.frequencies(fs),
            stream: WelchStream::new(n_x + n_y, cross_rows(n_x, n_y, mode), fs, cfg)?,
        })
    }

    /// Adds the next chunk: the same samples of every input (`x`) and output (`y`)
    /// channel, one length for all (any length, also 0).
    pub fn push(&mut self, x: &[&[f64]], y: &[&[f64]]) -> Result<(), SpectraError> {
        let label = xy_label(self.nx);
        let mut chans: Vec<&[f64]> = Vec::with_capacity(self.nx + self.ny);
        check_chunk(x, self.nx, "inputs", &label)?;
        check_chunk(y, self.ny, "outputs", &|c| label(c + self.nx))?;
        chans.extend_from_slice(x);
        chans.extend_from_slice(y);
        check_chunk(&chans, self.nx + self.ny, "channels", &label)?;
        self.stream.push(&chans, &label)
    }

    /// Samples per channel pushed so far.
    pub fn samples(&self) -> usize {
        self.stream.total
    }

    /// The cross spectra of everything pushed; [`SpectraError::RecordTooShort`] if that
    /// is less than one block.
    pub fn finish(self) -> Result<CrossSpectra, SpectraError> {
        let label = xy_label(self.nx);
        let acc = self.stream.finish(&label)?;
        Ok(assemble(&acc, self.nx, self.ny, self.mode, self.freq))
    }
}

/// One-sided power spectral density of one channel (scipy `welch`, density scaling):
/// `(freq in Hz, PSD in unit^2/Hz)`.
pub fn psd(x: &[f64], fs: f64, cfg: &WelchConfig) -> Result<(Vec<f64>, Vec<f64>), SpectraError> {
    let (f, mut p) = psd_matrix(&[x], fs, cfg)?;
    Ok((f, p.pop().expect("one channel")))
}

/// Names channel `c` of a PSD run in errors.
fn channel_label(c: usize) -> String {
    format!("channel {c}")
}

/// PSDs of many channels at once (same engine, only the diagonal products):
/// `(freq in Hz, psd[channel][line] in unit^2/Hz)`.
pub fn psd_matrix(
    channels: &[&[f64]],
    fs: f64,
    cfg: &WelchConfig,
) -> Result<(Vec<f64>, Vec<Vec<f64>>), SpectraError> {
    if channels.is_empty() {
        return Err(SpectraError::NoChannels("input"));
    }
    let acc = welch_core(channels, fs, cfg, 0, &channel_label)?;
    Ok((cfg.frequencies(fs), autos(&acc, channels.len())))
}

/// The auto spectra `psd[channel][line]` of a run without cross rows.
fn autos(acc: &Accumulated, n: usize) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; acc.n_lines]; n];
    for l in 0..acc.n_lines {
        for (c, o) in out.iter_mut().enumerate() {
            o[l] = acc.auto(l, c);
        }
    }
    out
}

/// [`psd_matrix`] of a record that arrives in chunks: bit for bit the same result for
/// any chunk lengths (see [`CrossSpectraStream`]).
pub struct PsdStream {
    n: usize,
    freq: Vec<f64>,
    stream: WelchStream,
}

impl PsdStream {
    /// A stream of `n` channels sampled at `fs` Hz.
    pub fn new(n: usize, fs: f64, cfg: &WelchConfig) -> Result<Self, SpectraError> {
        if n == 0 {
            return Err(SpectraError::NoChannels("input"));
        }
        Ok(PsdStream {
            n,
            freq: cfg.frequencies(fs),
            stream: WelchStream::new(n, 0, fs, cfg)?,
        })
    }

    /// Adds the next chunk: the same samples of every channel, one length for all.
    pub fn push(&mut self, channels: &[&[f64]]) -> Result<(), SpectraError> {
        check_chunk(channels, self.n, "channels", &channel_label)?;
        self.stream.push(channels, &channel_label)
    }

    /// Samples per channel pushed so far.
    pub fn samples(&self) -> usize {
        self.stream.total
    }

    /// `(freq in Hz, psd[channel][line] in unit^2/Hz)` of everything pushed.
    pub fn finish(self) -> Result<(Vec<f64>, Vec<Vec<f64>>), SpectraError> {
        let acc = self.stream.finish(&channel_label)?;
        Ok((self.freq, autos(&acc, self.n)))
    }
}

/// Acceleration spectral density (ASD) in the vibration-testing sense of the paper's
/// eq. 2: the one-sided PSD of an acceleration, `unit^2 / Hz` (same as [`psd`]).
/// For the *amplitude* spectral density `unit / sqrt(Hz)` use
/// [`amplitude_spectral_density`].
pub fn asd(x: &[f64], fs: f64, cfg: &WelchConfig) -> Result<(Vec<f64>, Vec<f64>), SpectraError> {
    psd(x, fs, cfg)
}

/// Amplitude spectral density `sqrt(PSD)`, `unit / sqrt(Hz)`.
pub fn amplitude_spectral_density(
    x: &[f64],
    fs: f64,
    cfg: &WelchConfig,
) -> Result<(Vec<f64>, Vec<f64>), SpectraError> {
    let (f, p) = psd(x, fs, cfg)?;
    Ok((f, p.into_iter().map(f64::sqrt).collect()))
}

/// Mean square in the band `[f_lo, f_hi]` Hz of a one-sided density on uniformly spaced
/// lines: `sum psd[k] * df` over the lines inside the band (rectangle rule,
/// `df = freq[1] - freq[0]`), `unit^2`. Its square root is the band rms.
pub fn band_mean_square(freq: &[f64], psd: &[f64], f_lo: f64, f_hi: f64) -> f64 {
    if freq.len() < 2 {
        return 0.0;
    }
    let df = freq[1] - freq[0];
    freq.iter()
        .zip(psd)
        .filter(|(f, _)| **f >= f_lo && **f <= f_hi)
        .map(|(_, p)| p * df)
        .sum()
}

/// SIMD width the accumulation rows are aligned and padded to, in f64.
const W: usize = 4;

fn align_down(i: usize) -> usize {
    i / W * W
}

fn align_up(i: usize) -> usize {
    i.div_ceil(W) * W
}

/// Which products one Welch run accumulates, and where they sit within a line.
///
/// Channels `0..cross` are "cross rows": row `i` holds `conj(Z_i) Z_j` for `j` from
/// `align_down(i)` to the padded width (so each row is whole SIMD vectors; the few
/// entries left of the diagonal are computed and ignored). Channels `cross..n` get
/// only their auto spectra `|Z_c|^2`, in one padded run after the rows.
struct Layout {
    n: usize,
    cross: usize,
    /// Padded channel count: the width of a gathered line.
    width: usize,
    /// Start of each cross row within a line.
    row_off: Vec<usize>,
    /// Start of the auto-only run within a line.
    auto_off: usize,
    /// Entries per line.
    per_line: usize,
}

impl Layout {
    fn new(n: usize, cross: usize) -> Self {
        let width = align_up(n).max(cross + align_up(n - cross));
        let mut row_off = Vec::with_capacity(cross);
        let mut off = 0;
        for i in 0..cross {
            row_off.push(off);
            off += width - align_down(i);
        }
        let auto_off = off;
        let per_line = auto_off + align_up(n - cross);
        Self {
            n,
            cross,
            width,
            row_off,
            auto_off,
            per_line,
        }
    }
}

/// Summed, scaled products of one Welch run, laid out per line as [`Layout`] says.
struct Accumulated {
    n_lines: usize,
    averages: usize,
    layout: Layout,
    re: Vec<f64>,
    im: Vec<f64>,
}

impl Accumulated {
    /// `S[i][j]` at line `l`, for a cross row `i` and `j >= i`.
    fn cross(&self, l: usize, i: usize, j: usize) -> Complex64 {
        let k = l * self.layout.per_line + self.layout.row_off[i] + j - align_down(i);
        if i == j {
            // Exactly real in exact arithmetic; drop the rounding of the im part.
            Complex64::new(self.re[k], 0.0)
        } else {
            Complex64::new(self.re[k], self.im[k])
        }
    }

    /// Auto spectrum of channel `c` at line `l` (any channel).
    fn auto(&self, l: usize, c: usize) -> f64 {
        if c < self.layout.cross {
            self.cross(l, c, c).re
        } else {
            self.re[l * self.layout.per_line + self.layout.auto_off + c - self.layout.cross]
        }
    }
}

/// Spectra of at most this many bytes are held at once (one batch of segments x
/// channels x lines); the batch is at least `R` and at most [`MAX_BATCH`] segments.
const SPEC_BUDGET: usize = 8 << 20;
/// Most segments transformed in one batch.
const MAX_BATCH: usize = 64;
/// Segments whose products are added to a line's sums in one pass (a rank-`R` update:
/// the sums of a line are loaded and stored once per `R` segments).
const R: usize = 4;
/// Frequency lines per parallel task of the accumulation (their sums stay in cache
/// while every pass of a batch is added).
const LINES_PER_TASK: usize = 8;

/// The one Welch engine: the sums over the segments seen so far of `conj(Z_i) Z_j` for
/// the cross rows `i < cross`, `j >= i`, and of `|Z_c|^2` for the other channels.
///
/// Segments are fed in batches ([`Engine::add`]): every channel's windowed real FFT of
/// every segment of the batch (in parallel), then per frequency line (lines in
/// parallel) the products of the batch's segments added **in segment order**, `R` at a
/// time. Each line's sum is thus the same sequential sum over all segments whatever the
/// batches, the chunks a stream arrives in, or the number of threads: results are
/// bit-identical for any of them.
struct Engine {
    block: usize,
    step: usize,
    nl: usize,
    detrend: Detrend,
    win: Vec<f64>,
    fft: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    layout: Layout,
    /// Segments per batch.
    batch: usize,
    /// Unscaled sums, `nl x per_line` each.
    re: Vec<f64>,
    im: Vec<f64>,
    /// Spectra of one batch, `[segment][channel][line]` (kept between batches).
    spec: Vec<Complex64>,
    /// Segments summed so far.
    n_seg: usize,
    /// Set when the sums went non-finite from finite samples (overflow): no more
    /// searches for a culprit sample.
    overflowed: bool,
}

impl Engine {
    /// An empty engine for `n` channels, the first `cross` of them cross rows.
    fn new(n: usize, cross: usize, cfg: &WelchConfig) -> Self {
        let block = cfg.block;
        let nl = cfg.n_lines();
        let layout = Layout::new(n, cross);
        let per_batch = (SPEC_BUDGET / (16 * n * nl).max(1)) / R * R;
        let batch = per_batch.clamp(R, MAX_BATCH);
        Engine {
            block,
            step: cfg.step(),
            nl,
            detrend: cfg.detrend,
            win: cfg.window.coefficients(block),
            fft: crate::fftplan::forward(block),
            re: vec![0.0; nl * layout.per_line],
            im: vec![0.0; nl * layout.per_line],
            layout,
            batch,
            spec: Vec::new(),
            n_seg: 0,
            overflowed: false,
        }
    }

    /// Adds the `count` segments of `chans` that start at `0, step, 2 step, ...` (each
    /// channel must hold them all). `base` is the index of the channels' first sample
    /// in the whole record and `label` names channel `c`, for the error that a
    /// non-finite sample makes.
    fn add(
        &mut self,
        chans: &[&[f64]],
        count: usize,
        base: usize,
        label: &dyn Fn(usize) -> String,
    ) -> Result<(), SpectraError> {
        let n = chans.len();
        debug_assert_eq!(n, self.layout.n);
        let mut done = 0;
        while done < count {
            let bs = (count - done).min(self.batch);
            self.transform(chans, done, bs);
            self.accumulate_batch(bs);
            done += bs;
        }
        self.n_seg += count;
        // A non-finite sample turns the sums non-finite: only then look for it, so the
        // happy path reads the data once. (Samples after the last whole segment are not
        // used, hence not checked.)
        if count > 0 && !self.overflowed && self.re.iter().chain(&self.im).any(|v| !v.is_finite()) {
            let used = (count - 1) * self.step + self.block;
            for (c, ch) in chans.iter().enumerate() {
                if let Some(i) = ch[..used].iter().position(|v| !v.is_finite()) {
                    return Err(SpectraError::NonFinite {
                        channel: label(c),
                        index: base + i,
                        value: ch[i],
                    });
                }
            }
            self.overflowed = true;
        }
        Ok(())
    }

    /// Windowed FFTs of segments `first..first + bs` of every channel into `spec`.
    fn transform(&mut self, chans: &[&[f64]], first: usize, bs: usize) {
        let (n, nl) = (chans.len(), self.nl);
        self.spec
            .resize(self.batch * n * nl, Complex64::new(0.0, 0.0));
        let (fft, win, detrend) = (&self.fft, &self.win, self.detrend);
        let (block, step) = (self.block, self.step);
        self.spec[..bs * n * nl]
            .par_chunks_mut(nl)
            .enumerate()
            .for_each_init(
                || (fft.make_input_vec(), fft.make_scratch_vec()),
                |(inbuf, scratch), (k, out)| {
                    let (r, c) = (k / n, k % n);
                    let start = (first + r) * step;
                    window_segment(&chans[c][start..start + block], win, detrend, inbuf);
                    fft.process_with_scratch(inbuf, out, scratch)
                        .expect("buffer sizes come from the plan");
                },
            );
    }

    /// Adds the products of the `bs` transformed segments to every line's sums.
    fn accumulate_batch(&mut self, bs: usize) {
        let (nl, lay, spec) = (self.nl, &self.layout, &self.spec);
        let (n, per_line, width) = (lay.n, lay.per_line, lay.width);
        let chunk = LINES_PER_TASK * per_line;
        self.re
            .par_chunks_mut(chunk)
            .zip(self.im.par_chunks_mut(chunk))
            .enumerate()
            .for_each_init(
                || (vec![0.0; R * width], vec![0.0; R * width]),
                |(zr, zi), (t, (re, im))| {
                    let l0 = t * LINES_PER_TASK;
                    let mut p0 = 0;
                    while p0 < bs {
                        let pr = (bs - p0).min(R);
                        for (dl, (ar, ai)) in re
                            .chunks_exact_mut(per_line)
                            .zip(im.chunks_exact_mut(per_line))
                            .enumerate()
                        {
                            let l = l0 + dl;
                            for r in 0..R {
                                let row = r * width;
                                if r < pr {
                                    for c in 0..n {
                                        let v = spec[((p0 + r) * n + c) * nl + l];
                                        zr[row + c] = v.re;
                                        zi[row + c] = v.im;
                                    }
                                } else {
                                    // A short last pass: zero spectra add nothing.
                                    zr[row..row + n].fill(0.0);
                                    zi[row..row + n].fill(0.0);
                                }
                            }
                            accumulate(zr, zi, lay, ar, ai);
                        }
                        p0 += pr;
                    }
                },
            );
    }

    /// Density scaling, averaging and the one-sided doubling of the sums.
    fn finish(mut self, fs: f64) -> Accumulated {
        let wss: f64 = self.win.iter().map(|w| w * w).sum();
        let scale = 1.0 / (fs * wss * self.n_seg as f64);
        let (nl, per_line) = (self.nl, self.layout.per_line);
        for l in 0..nl {
            let edge = l == 0 || (self.block.is_multiple_of(2) && l == nl - 1);
            let s = if edge { scale } else { 2.0 * scale };
            let r = l * per_line..(l + 1) * per_line;
            self.re[r.clone()].iter_mut().for_each(|v| *v *= s);
            self.im[r].iter_mut().for_each(|v| *v *= s);
        }
        Accumulated {
            n_lines: nl,
            averages: self.n_seg,
            layout: self.layout,
            re: self.re,
            im: self.im,
        }
    }
}

/// Checks a configuration and a sample rate.
fn check_setup(fs: f64, cfg: &WelchConfig) -> Result<(), SpectraError> {
    cfg.validate()?;
    if !(fs.is_finite() && fs > 0.0) {
        return Err(SpectraError::BadSampleRate(fs));
    }
    Ok(())
}

/// Welch over whole records held in memory: checks the inputs, then one [`Engine`] run
/// over every segment.
fn welch_core(
    chans: &[&[f64]],
    fs: f64,
    cfg: &WelchConfig,
    cross: usize,
    label: &dyn Fn(usize) -> String,
) -> Result<Accumulated, SpectraError> {
    check_setup(fs, cfg)?;
    let len = chans[0].len();
    for (c, ch) in chans.iter().enumerate() {
        if ch.len() != len {
            return Err(SpectraError::UnequalLength {
                channel: label(c),
                len: ch.len(),
                first: label(0),
                first_len: len,
            });
        }
    }
    if len < cfg.block {
        return Err(SpectraError::RecordTooShort {
            len,
            block: cfg.block,
        });
    }
    let mut engine = Engine::new(chans.len(), cross, cfg);
    engine.add(chans, cfg.n_segments(len), 0, label)?;
    Ok(engine.finish(fs))
}

/// Welch fed chunk by chunk: the samples not yet used by a whole segment are kept
/// (at most a block plus a batch of hops per channel); segments start at the same
/// positions, `0, step, 2 step, ...` of the whole record, as in memory.
struct WelchStream {
    fs: f64,
    cfg: WelchConfig,
    engine: Engine,
    /// Pending samples per channel, from record index `buf_start`.
    bufs: Vec<Vec<f64>>,
    buf_start: usize,
    /// Samples per channel pushed so far.
    total: usize,
}

impl WelchStream {
    fn new(n: usize, cross: usize, fs: f64, cfg: &WelchConfig) -> Result<Self, SpectraError> {
        check_setup(fs, cfg)?;
        Ok(WelchStream {
            fs,
            cfg: *cfg,
            engine: Engine::new(n, cross, cfg),
            bufs: vec![Vec::new(); n],
            buf_start: 0,
            total: 0,
        })
    }

    /// Appends one chunk (`chans` in stream order, equal lengths, checked by the
    /// caller) and sums the segments it completes, a whole batch at a time.
    fn push(
        &mut self,
        chans: &[&[f64]],
        label: &dyn Fn(usize) -> String,
    ) -> Result<(), SpectraError> {
        for (b, ch) in self.bufs.iter_mut().zip(chans) {
            b.extend_from_slice(ch);
        }
        self.total += chans.first().map_or(0, |c| c.len());
        self.run(false, label)
    }

    /// Sums the segments that lie whole in the pending samples (only whole batches
    /// unless `all`) and drops the samples no later segment needs.
    fn run(&mut self, all: bool, label: &dyn Fn(usize) -> String) -> Result<(), SpectraError> {
        let avail = self.cfg.n_segments(self.bufs[0].len());
        let count = if all {
            avail
        } else {
            avail / self.engine.batch * self.engine.batch
        };
        if count == 0 {
            return Ok(());
        }
        let refs: Vec<&[f64]> = self.bufs.iter().map(Vec::as_slice).collect();
        self.engine.add(&refs, count, self.buf_start, label)?;
        let used = count * self.cfg.step();
        for b in &mut self.bufs {
            b.drain(..used);
        }
        self.buf_start += used;
        Ok(())
    }

    /// Sums the last segments and scales; an error if fewer than a block was pushed.
    fn finish(mut self, label: &dyn Fn(usize) -> String) -> Result<Accumulated, SpectraError> {
        if self.total < self.cfg.block {
            return Err(SpectraError::RecordTooShort {
                len: self.total,
                block: self.cfg.block,
            });
        }
        self.run(true, label)?;
        Ok(self.engine.finish(self.fs))
    }
}

/// Checks a pushed chunk: `want` channels of one length; `what` and `label` name them.
fn check_chunk(
    chans: &[&[f64]],
    want: usize,
    what: &'static str,
    label: &dyn Fn(usize) -> String,
) -> Result<(), SpectraError> {
    if chans.len() != want {
        return Err(SpectraError::ChannelCount {
            what,
            given: chans.len(),
            expected: want,
        });
    }
    if let Some(first) = chans.first() {
        for (c, ch) in chans.iter().enumerate() {
            if ch.len() != first.len() {
                return Err(SpectraError::UnequalLength {
                    channel: label(c),
                    len: ch.len(),
                    first: label(0),
                    first_len: first.len(),
                });
            }
        }
    }
    Ok(())
}

/// `(seg - mean) * w` into `out` (the mean only with [`Detrend::Mean`]).
fn window_segment(seg: &[f64], win: &[f64], detrend: Detrend, out: &mut [f64]) {
    let mean = match detrend {
        Detrend::None => 0.0,
        Detrend::Mean => seg.iter().sum::<f64>() / seg.len() as f64,
    };
    for ((d, &v), &w) in out.iter_mut().zip(seg).zip(win) {
        *d = (v - mean) * w;
    }
}

/// Adds the products of the `R` gathered segments of one line to the line's sums;
/// AVX2/FMA when the processor has them. `zr`, `zi`: `[segment][channel]`, rows of
/// `layout.width` (zero beyond the channels).
fn accumulate(zr: &[f64], zi: &[f64], layout: &Layout, re: &mut [f64], im: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the processor supports the features the function is built for.
            unsafe { accumulate_avx2(zr, zi, layout, re, im) };
            return;
        }
    }
    accumulate_generic::<false>(zr, zi, layout, re, im);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn accumulate_avx2(zr: &[f64], zi: &[f64], layout: &Layout, re: &mut [f64], im: &mut [f64]) {
    accumulate_generic::<true>(zr, zi, layout, re, im);
}

#[inline(always)]
fn accumulate_generic<const FMA: bool>(
    zr: &[f64],
    zi: &[f64],
    layout: &Layout,
    re: &mut [f64],
    im: &mut [f64],
) {
    let madd = |a: f64, b: f64, c: f64| if FMA { a.mul_add(b, c) } else { a * b + c };
    let w = layout.width;
    let zr: [&[f64]; R] = std::array::from_fn(|r| &zr[r * w..(r + 1) * w]);
    let zi: [&[f64]; R] = std::array::from_fn(|r| &zi[r * w..(r + 1) * w]);
    for i in 0..layout.cross {
        let j0 = align_down(i);
        let off = layout.row_off[i];
        let len = w - j0;
        let p: [f64; R] = std::array::from_fn(|r| zr[r][i]);
        let q: [f64; R] = std::array::from_fn(|r| zi[r][i]);
        let ar = &mut re[off..off + len];
        let ai = &mut im[off..off + len];
        // conj(p + iq) (yr + i yi) = (p yr + q yi) + i (p yi - q yr), W at a time
        // (fixed-size arrays, so the compiler keeps each group in one vector register).
        for (v, (ar, ai)) in ar
            .chunks_exact_mut(W)
            .zip(ai.chunks_exact_mut(W))
            .enumerate()
        {
            let j = j0 + v * W;
            let mut sr: [f64; W] = ar.try_into().expect("chunk of W");
            let mut si: [f64; W] = (&*ai).try_into().expect("chunk of W");
            for r in 0..R {
                let yr: &[f64; W] = zr[r][j..j + W].try_into().expect("W");
                let yi: &[f64; W] = zi[r][j..j + W].try_into().expect("W");
                for t in 0..W {
                    sr[t] = madd(p[r], yr[t], madd(q[r], yi[t], sr[t]));
                    si[t] = madd(p[r], yi[t], madd(-q[r], yr[t], si[t]));
                }
            }
            ar.copy_from_slice(&sr);
            ai.copy_from_slice(&si);
        }
    }
    let c0 = layout.cross;
    let len = align_up(layout.n - c0);
    let a = &mut re[layout.auto_off..layout.auto_off + len];
    for (v, a) in a.chunks_exact_mut(W).enumerate() {
        let c = c0 + v * W;
        let mut acc: [f64; W] = (&*a).try_into().expect("chunk of W");
        for r in 0..R {
            let yr: &[f64; W] = zr[r][c..c + W].try_into().expect("W");
            let yi: &[f64; W] = zi[r][c..c + W].try_into().expect("W");
            for t in 0..W {
                acc[t] = madd(yr[t], yr[t], madd(yi[t], yi[t], acc[t]));
            }
        }
        a.copy_from_slice(&acc);
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the formulas
mod tests {
    use super::*;
    use crate::testing::normal_noise as noise;

    #[test]
    fn config_defaults_and_validation() {
        let c = WelchConfig::default();
        assert_eq!(
            (c.block, c.noverlap(), c.step(), c.n_lines()),
            (2048, 1024, 1024, 1025)
        );
        assert_eq!(c.n_segments(2048), 1);
        assert_eq!(c.n_segments(2047), 0);
        assert_eq!(c.n_segments(4096 + 1023), 3);
        let odd = WelchConfig { block: 1001, ..c };
        assert_eq!(odd.noverlap(), 500); // as scipy's nperseg // 2
        assert_eq!(odd.n_lines(), 501);
        let c3 = WelchConfig {
            block: 100,
            overlap: 0.29,
            ..c
        };
        assert_eq!(c3.noverlap(), 29);
        assert!(matches!(
            WelchConfig { block: 1, ..c }.validate(),
            Err(SpectraError::BlockTooSmall { block: 1 })
        ));
        for bad in [1.0, -0.1, f64::NAN] {
            assert!(WelchConfig { overlap: bad, ..c }.validate().is_err());
        }
    }

    #[test]
    fn short_record_and_unequal_lengths_are_errors() {
        let x = noise(100, 1);
        let e = psd(&x, 10.0, &WelchConfig::with_block(128)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "record of 100 samples is shorter than one block of 128 samples"
        );
        let y = noise(99, 2);
        let e = cross_spectra(&[&x], &[&y], 10.0, &WelchConfig::with_block(32)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "output channel 0 has 99 samples but input channel 0 has 100"
        );
        let mut z = x.clone();
        z[7] = f64::NAN;
        let e = psd_matrix(&[&x, &z], 10.0, &WelchConfig::with_block(32)).unwrap_err();
        assert!(e.to_string().contains("channel 1") && e.to_string().contains("index 7"));
        assert!(matches!(
            psd(&x, 0.0, &WelchConfig::with_block(32)),
            Err(SpectraError::BadSampleRate(_))
        ));
    }

    /// Direct, unoptimised Welch for one pair: the definition, to check the engine.
    fn naive_csd(a: &[f64], b: &[f64], fs: f64, cfg: &WelchConfig) -> Vec<Complex64> {
        let w = cfg.window.coefficients(cfg.block);
        let nseg = cfg.n_segments(a.len());
        let nl = cfg.n_lines();
        let mut acc = vec![Complex64::new(0.0, 0.0); nl];
        let dft = |x: &[f64], k: usize| -> Complex64 {
            x.iter()
                .enumerate()
                .map(|(t, v)| {
                    let ph = -2.0 * std::f64::consts::PI * (k * t) as f64 / cfg.block as f64;
                    Complex64::from_polar(*v, ph)
                })
                .sum()
        };
        for s in 0..nseg {
            let st = s * cfg.step();
            let prep = |x: &[f64]| -> Vec<f64> {
                let seg = &x[st..st + cfg.block];
                let m = if cfg.detrend == Detrend::Mean {
                    seg.iter().sum::<f64>() / cfg.block as f64
                } else {
                    0.0
                };
                seg.iter().zip(&w).map(|(v, w)| (v - m) * w).collect()
            };
            let (pa, pb) = (prep(a), prep(b));
            for (k, acc_k) in acc.iter_mut().enumerate() {
                *acc_k += dft(&pa, k).conj() * dft(&pb, k);
            }
        }
        let wss: f64 = w.iter().map(|v| v * v).sum();
        acc.iter()
            .enumerate()
            .map(|(k, v)| {
                let edge = k == 0 || (cfg.block.is_multiple_of(2) && k == nl - 1);
                v * (if edge { 1.0 } else { 2.0 }) / (fs * wss * nseg as f64)
            })
            .collect()
    }

    #[test]
    fn engine_matches_the_definition_for_every_pair() {
        let n = 40 * 7 + 13;
        let x0 = noise(n, 3);
        let x1: Vec<f64> = noise(n, 4).iter().map(|v| v + 0.3).collect();
        let y0: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| 0.5 * a - b).collect();
        let y1 = noise(n, 5);
        let y2 = noise(n, 6);
        for (block, overlap, detrend) in [(40, 0.5, Detrend::None), (33, 0.3, Detrend::Mean)] {
            let cfg = WelchConfig {
                block,
                overlap,
                window: Window::Hann,
                detrend,
            };
            let xs = [x0.as_slice(), x1.as_slice()];
            let ys = [y0.as_slice(), y1.as_slice(), y2.as_slice()];
            let cs = cross_spectra(&xs, &ys, 50.0, &cfg).unwrap();
            assert_eq!(cs.averages, cfg.n_segments(n));
            let close = |a: Complex64, b: Complex64, what: &str| {
                assert!(
                    (a - b).norm() <= 1e-12 * (1.0 + b.norm()),
                    "{what}: {a} vs {b}"
                );
            };
            for l in 0..cs.n_lines() {
                for i in 0..2 {
                    for j in 0..2 {
                        let want = naive_csd(xs[i], xs[j], 50.0, &cfg)[l];
                        close(cs.sxx_at(i, j, l), want, "sxx");
                    }
                    for j in 0..3 {
                        let want = naive_csd(xs[i], ys[j], 50.0, &cfg)[l];
                        close(cs.sxy_at(i, j, l), want, "sxy");
                    }
                }
                for i in 0..3 {
                    for j in 0..3 {
                        let want = naive_csd(ys[i], ys[j], 50.0, &cfg)[l];
                        close(cs.syy_at(i, j, l), want, "syy");
                    }
                }
            }
            // Diagonal mode: same diagonal, NaN elsewhere, same S_xy.
            let d = cross_spectra_with(&xs, &ys, 50.0, &cfg, SyyMode::Diagonal).unwrap();
            assert_eq!(d.sxy(3), cs.sxy(3));
            assert_eq!(d.syy_at(1, 1, 3), cs.syy_at(1, 1, 3));
            assert!(d.syy_at(0, 1, 3).re.is_nan());
            // psd and psd_matrix agree with the auto spectra.
            let (_, p) = psd(&y1, 50.0, &cfg).unwrap();
            for (l, v) in p.iter().enumerate() {
                assert!((v - cs.syy_at(1, 1, l).re).abs() <= 1e-12 * v.abs().max(1e-300));
            }
        }
    }

    #[test]
    fn results_do_not_depend_on_grouping_or_threads() {
        // 599 segments: several groups and a short last pass of R in each group.
        let n = 64 * 300 + 5;
        let x = noise(n, 7);
        let y: Vec<f64> = noise(n, 8)
            .iter()
            .zip(&x)
            .map(|(e, v)| e + 0.5 * v)
            .collect();
        let cfg = WelchConfig::with_block(64);
        let (_, p) = psd(&x, 1.0, &cfg).unwrap();
        let want = naive_csd(&x, &x, 1.0, &cfg);
        let wxy = naive_csd(&x, &y, 1.0, &cfg);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| cross_spectra(&[&x], &[&y], 1.0, &cfg).unwrap())
        };
        let (one, two, three) = (run(1), run(2), run(3));
        assert!(
            bits(&one) == bits(&two),
            "bitwise equal whatever the thread count"
        );
        assert!(
            bits(&one) == bits(&three),
            "bitwise equal whatever the thread count"
        );
        for l in 0..cfg.n_lines() {
            assert!((p[l] - want[l].re).abs() < 1e-12 * want[l].re, "line {l}");
            let d = (one.sxy_at(0, 0, l) - wxy[l]).norm();
            assert!(
                d < 1e-12 * (want[l].re * one.syy_at(0, 0, l).re).sqrt(),
                "line {l}"
            );
        }
    }

    /// Every spectral value of `cs`, as bits (NaN-safe, and -0 differs from 0).
    fn bits(cs: &CrossSpectra) -> Vec<u64> {
        let mut v: Vec<u64> = cs.freq.iter().map(|f| f.to_bits()).collect();
        v.push(cs.averages as u64);
        for c in cs.sxx.iter().chain(&cs.sxy).chain(&cs.syy) {
            v.push(c.re.to_bits());
            v.push(c.im.to_bits());
        }
        v
    }

    /// Chunk lengths for a stream of `n` samples: `first`, then a varied sequence
    /// (including empty chunks), so chunk and segment boundaries fall everywhere.
    fn chunks(n: usize, first: usize) -> Vec<std::ops::Range<usize>> {
        let mut out = Vec::new();
        let (mut i, mut len, mut k) = (0, first, 0u64);
        while i < n {
            let e = (i + len).min(n);
            out.push(i..e);
            i = e;
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            len = [0, 1, 3, 17, 64, 129, 1000][(k >> 60) as usize % 7];
        }
        out
    }

    #[test]
    fn streams_give_the_in_memory_result_bit_for_bit() {
        let n = 64 * 37 + 29;
        let x0 = noise(n, 11);
        let x1: Vec<f64> = noise(n, 12).iter().map(|v| v - 0.7).collect();
        let y0: Vec<f64> = x0.iter().zip(&x1).map(|(a, b)| a - 0.25 * b).collect();
        let (y1, y2) = (noise(n, 13), noise(n, 14));
        let xs = [x0.as_slice(), x1.as_slice()];
        let ys = [y0.as_slice(), y1.as_slice(), y2.as_slice()];
        for (block, overlap, detrend) in [
            (64, 0.5, Detrend::None),
            (50, 0.3, Detrend::Mean),
            (33, 0.0, Detrend::None),
            (n, 0.5, Detrend::Mean), // one segment: the whole record
        ] {
            let cfg = WelchConfig {
                block,
                overlap,
                window: Window::Hann,
                detrend,
            };
            for mode in [SyyMode::Full, SyyMode::Diagonal] {
                let whole = cross_spectra_with(&xs, &ys, 100.0, &cfg, mode).unwrap();
                for first in [1, 7, 64, 1000, n] {
                    let mut st = CrossSpectraStream::new(2, 3, 100.0, &cfg, mode).unwrap();
                    for r in chunks(n, first) {
                        let cx: Vec<&[f64]> = xs.iter().map(|c| &c[r.clone()]).collect();
                        let cy: Vec<&[f64]> = ys.iter().map(|c| &c[r.clone()]).collect();
                        st.push(&cx, &cy).unwrap();
                    }
                    assert_eq!(st.samples(), n);
                    let got = st.finish().unwrap();
                    assert_eq!(got.averages, cfg.n_segments(n));
                    assert!(
                        bits(&got) == bits(&whole),
                        "block {block}, {mode:?}, first chunk {first}"
                    );
                }
            }
            let all = [x0.as_slice(), x1.as_slice(), y0.as_slice(), y2.as_slice()];
            let (f, p) = psd_matrix(&all, 100.0, &cfg).unwrap();
            let mut st = PsdStream::new(4, 100.0, &cfg).unwrap();
            for r in chunks(n, 5) {
                let c: Vec<&[f64]> = all.iter().map(|c| &c[r.clone()]).collect();
                st.push(&c).unwrap();
            }
            let (f2, p2) = st.finish().unwrap();
            assert_eq!(f, f2);
            let b = |p: &Vec<Vec<f64>>| -> Vec<u64> {
                p.iter().flatten().map(|v| v.to_bits()).collect()
            };
            assert!(b(&p) == b(&p2), "psd stream, block {block}");
        }
    }

    #[test]
    fn stream_errors_name_what_is_wrong() {
        let cfg = WelchConfig::with_block(32);
        let x = noise(100, 1);
        let mut st = PsdStream::new(2, 10.0, &cfg).unwrap();
        st.push(&[&x[..20], &x[..20]]).unwrap();
        assert_eq!(
            st.finish().unwrap_err(),
            SpectraError::RecordTooShort { len: 20, block: 32 }
        );
        let mut st = PsdStream::new(2, 10.0, &cfg).unwrap();
        let e = st.push(&[&x[..20]]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "channels: 1 channels were pushed into a stream of 2"
        );
        let e = st.push(&[&x[..20], &x[..19]]).unwrap_err();
        assert!(matches!(
            e,
            SpectraError::UnequalLength {
                len: 19,
                first_len: 20,
                ..
            }
        ));
        // A non-finite sample is named by its index in the whole record.
        let mut z = noise(64 * 40, 2);
        z[64 * 30 + 5] = f64::INFINITY;
        let mut st = CrossSpectraStream::new(1, 1, 10.0, &cfg, SyyMode::Diagonal).unwrap();
        let mut err = None;
        for r in chunks(z.len(), 100) {
            if let Err(e) = st.push(&[&z[r.clone()]], &[&z[r]]) {
                err = Some(e);
                break;
            }
        }
        let e = match err {
            Some(e) => e,
            None => st.finish().unwrap_err(),
        };
        assert_eq!(
            e,
            SpectraError::NonFinite {
                channel: "input channel 0".into(),
                index: 64 * 30 + 5,
                value: f64::INFINITY
            }
        );
        assert!(matches!(
            CrossSpectraStream::new(0, 1, 10.0, &cfg, SyyMode::Full),
            Err(SpectraError::NoChannels("input"))
        ));
        assert!(matches!(
            PsdStream::new(1, -1.0, &cfg),
            Err(SpectraError::BadSampleRate(_))
        ));
    }

    #[test]
    fn psd_and_streams_do_not_depend_on_threads() {
        let n = 128 * 90 + 3;
        let chans: Vec<Vec<f64>> = (0..5).map(|c| noise(n, 20 + c)).collect();
        let refs: Vec<&[f64]> = chans.iter().map(Vec::as_slice).collect();
        let cfg = WelchConfig::with_block(128);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let (_, p) = psd_matrix(&refs, 1.0, &cfg).unwrap();
                    let mut st = CrossSpectraStream::new(2, 3, 1.0, &cfg, SyyMode::Full).unwrap();
                    for r in chunks(n, 999) {
                        let c: Vec<&[f64]> = refs.iter().map(|c| &c[r.clone()]).collect();
                        st.push(&c[..2], &c[2..]).unwrap();
                    }
                    (p, bits(&st.finish().unwrap()))
                })
        };
        let one = run(1);
        let p_bits =
            |p: &Vec<Vec<f64>>| -> Vec<u64> { p.iter().flatten().map(|v| v.to_bits()).collect() };
        for t in [2, 3] {
            let other = run(t);
            assert!(p_bits(&one.0) == p_bits(&other.0), "psd, {t} threads");
            assert!(one.1 == other.1, "cross spectra stream, {t} threads");
        }
    }

    #[test]
    fn sine_power_lands_on_its_line() {
        // A sine of amplitude A on line k: one-sided density integrates to A^2/2.
        let fs = 256.0;
        let block = 256;
        let a = 3.0;
        let x: Vec<f64> = (0..block * 8)
            .map(|t| a * (2.0 * std::f64::consts::PI * 32.0 * t as f64 / fs).sin())
            .collect();
        let cfg = WelchConfig {
            block,
            overlap: 0.0,
            window: Window::Rectangular,
            detrend: Detrend::None,
        };
        let (f, p) = psd(&x, fs, &cfg).unwrap();
        assert_eq!(f[32], 32.0);
        let df = f[1];
        assert!((p[32] * df - a * a / 2.0).abs() < 1e-9);
        assert!(p.iter().enumerate().all(|(k, v)| k == 32 || *v < 1e-20));
        assert!((band_mean_square(&f, &p, 0.0, 128.0) - a * a / 2.0).abs() < 1e-9);
        let (_, asd_amp) = amplitude_spectral_density(&x, fs, &cfg).unwrap();
        assert!((asd_amp[32] - p[32].sqrt()).abs() < 1e-12);
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn noise(n: usize, seed: u64, scale: f64, offset: f64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let v: f64 = StandardNormal.sample(&mut rng);
                offset + scale * v
            })
            .collect()
    }

    fn mean_square(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// Rectangular window, no overlap, whole segments: the integral of the one-sided
        /// density is exactly the mean square (Parseval per segment), any block parity.
        #[test]
        fn parseval_rectangular_exact(
            block in 2usize..300, nseg in 1usize..12, seed in 0u64..1000,
            scale in 1e-3f64..1e3, offset in -2.0f64..2.0, fs in 1.0f64..5000.0,
        ) {
            let x = noise(block * nseg, seed, scale, offset * scale);
            let cfg = WelchConfig { block, overlap: 0.0, window: Window::Rectangular, detrend: Detrend::None };
            let (f, p) = psd(&x, fs, &cfg).unwrap();
            let integral = p.iter().sum::<f64>() * (f[1] - f[0]);
            let want = mean_square(&x);
            prop_assert!((integral - want).abs() <= 1e-11 * want, "{integral} vs {want}");
            // With the mean removed per segment: the mean of the segment variances.
            let cfg_d = WelchConfig { detrend: Detrend::Mean, ..cfg };
            let (_, pd) = psd(&x, fs, &cfg_d).unwrap();
            let var: f64 = x.chunks(block).map(|s| {
                let m = s.iter().sum::<f64>() / block as f64;
                s.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / block as f64
            }).sum::<f64>() / nseg as f64;
            let id = pd.iter().sum::<f64>() * (f[1] - f[0]);
            prop_assert!((id - var).abs() <= 1e-9 * want.max(var), "{id} vs {var}");
        }

        /// Hann (density scaling divides by sum w^2, the power correction): the integral
        /// equals the window-weighted mean square of each segment, averaged; for white
        /// noise that is the variance within its random error.
        #[test]
        fn parseval_hann_density(
            block in prop::sample::select(vec![64usize, 100, 127, 256]),
            seed in 0u64..1000, scale in 1e-2f64..1e2,
        ) {
            let n = block * 64;
            let x = noise(n, seed, scale, 0.0);
            let cfg = WelchConfig { block, overlap: 0.5, window: Window::Hann, detrend: Detrend::None };
            let (f, p) = psd(&x, 1000.0, &cfg).unwrap();
            let integral = p.iter().sum::<f64>() * (f[1] - f[0]);
            // Exact identity: average over segments of sum (x w)^2 / sum w^2.
            let w = cfg.window.coefficients(block);
            let wss: f64 = w.iter().map(|v| v * v).sum();
            let nseg = cfg.n_segments(n);
            let weighted: f64 = (0..nseg).map(|s| {
                let seg = &x[s * cfg.step()..s * cfg.step() + block];
                seg.iter().zip(&w).map(|(v, w)| (v * w) * (v * w)).sum::<f64>() / wss
            }).sum::<f64>() / nseg as f64;
            prop_assert!((integral - weighted).abs() <= 1e-11 * weighted);
            // Statistical: within 5 standard errors of the sample variance.
            let var = mean_square(&x);
            let rel_se = (2.0 / (n as f64 / 2.0)).sqrt();
            prop_assert!((integral / var - 1.0).abs() < 5.0 * rel_se, "{integral} vs {var}");
        }

        /// Cross spectra are conjugate-linear in x and linear in y.
        #[test]
        fn cross_spectra_are_bilinear(
            seed in 0u64..1000, a in -3.0f64..3.0, b in -3.0f64..3.0, c in -3.0f64..3.0,
            block in prop::sample::select(vec![16usize, 31, 64]),
            overlap in prop::sample::select(vec![0.0, 0.25, 0.5, 0.75]),
        ) {
            let n = 400;
            let x1 = noise(n, seed, 1.0, 0.1);
            let x2 = noise(n, seed + 1, 2.0, 0.0);
            let y = noise(n, seed + 2, 0.5, -0.3);
            let mix: Vec<f64> = x1.iter().zip(&x2).map(|(p, q)| a * p + b * q).collect();
            let cy: Vec<f64> = y.iter().map(|v| c * v).collect();
            let cfg = WelchConfig { block, overlap, window: Window::Hamming, detrend: Detrend::Mean };
            let s1 = cross_spectra(&[&x1], &[&y], 10.0, &cfg).unwrap();
            let s2 = cross_spectra(&[&x2], &[&y], 10.0, &cfg).unwrap();
            let sm = cross_spectra(&[&mix], &[&cy], 10.0, &cfg).unwrap();
            let scale: f64 = (0..s1.n_lines()).map(|l| s1.sxy_at(0, 0, l).norm() + s2.sxy_at(0, 0, l).norm()).sum::<f64>() / s1.n_lines() as f64;
            for l in 0..s1.n_lines() {
                let want = (s1.sxy_at(0, 0, l) * a + s2.sxy_at(0, 0, l) * b) * c;
                prop_assert!((sm.sxy_at(0, 0, l) - want).norm() <= 1e-12 * scale * (1.0 + (a.abs() + b.abs()) * c.abs()));
                // The output's PSD scales with c^2.
                let py = s1.syy_at(0, 0, l).re;
                prop_assert!((sm.syy_at(0, 0, l).re - c * c * py).abs() <= 1e-12 * c * c * py.abs().max(1e-300) + 1e-300);
            }
        }
    }
}
