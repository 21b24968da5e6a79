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
//! The work is parallel (rayon) over up to four groups of segments, each with its own
//! FFT buffers and accumulator, summed in a fixed order: results do not depend on the
//! number of threads.

use nalgebra::DMatrixView;
use num_complex::Complex64;
use rayon::prelude::*;
use realfft::RealFftPlanner;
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
    let n = nx + ny;
    let mut chans: Vec<&[f64]> = Vec::with_capacity(n);
    chans.extend_from_slice(x);
    chans.extend_from_slice(y);
    let label = |c: usize| {
        if c < nx {
            format!("input channel {c}")
        } else {
            format!("output channel {}", c - nx)
        }
    };
    // Pairs of the combined vector z = [x; y]: rows i < nx (all of them when S_yy is
    // wanted in full) take every j >= i; the other channels only their auto spectra.
    let cross = if mode == SyyMode::Full { n } else { nx };
    let acc = welch_core(&chans, fs, cfg, cross, &label)?;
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
    Ok(CrossSpectra {
        freq: cfg.frequencies(fs),
        n_x: nx,
        n_y: ny,
        averages: acc.averages,
        syy_full: mode == SyyMode::Full,
        sxx,
        sxy,
        syy,
    })
}

/// One-sided power spectral density of one channel (scipy `welch`, density scaling):
/// `(freq in Hz, PSD in unit^2/Hz)`.
pub fn psd(x: &[f64], fs: f64, cfg: &WelchConfig) -> Result<(Vec<f64>, Vec<f64>), SpectraError> {
    let (f, mut p) = psd_matrix(&[x], fs, cfg)?;
    Ok((f, p.pop().expect("one channel")))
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
    let label = |c: usize| format!("channel {c}");
    let acc = welch_core(channels, fs, cfg, 0, &label)?;
    let mut out = vec![vec![0.0; acc.n_lines]; channels.len()];
    for l in 0..acc.n_lines {
        for (c, o) in out.iter_mut().enumerate() {
            o[l] = acc.auto(l, c);
        }
    }
    Ok((cfg.frequencies(fs), out))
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

/// Most parallel groups of segments (each with its own accumulator); fixed, so the
/// summation order and thus the result do not depend on the number of threads.
const MAX_GROUPS: usize = 4;
/// Memory budget for the groups' accumulators, bytes (fewer groups when larger).
const ACC_BUDGET: usize = 256 << 20;
/// Segments whose products are added to the accumulators in one pass (a rank-`R`
/// update per line: each accumulator is loaded and stored once per `R` segments).
const R: usize = 4;

/// The one Welch engine: checks the inputs, then accumulates, over all segments,
/// `conj(Z_i) Z_j` for `i < cross`, `j >= i`, and `|Z_c|^2` for the other channels.
///
/// The segments are split into at most [`MAX_GROUPS`] contiguous groups, run in
/// parallel, each with its own FFT buffers and accumulator, summed in group order.
/// Within a group, `R` segments at a time: every channel's windowed real FFT once,
/// then per line the `R x n` spectra are gathered and every requested pair's products
/// added to that line's accumulator (which, per line, stays in L1 cache).
fn welch_core(
    chans: &[&[f64]],
    fs: f64,
    cfg: &WelchConfig,
    cross: usize,
    label: &dyn Fn(usize) -> String,
) -> Result<Accumulated, SpectraError> {
    cfg.validate()?;
    if !(fs.is_finite() && fs > 0.0) {
        return Err(SpectraError::BadSampleRate(fs));
    }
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
    let block = cfg.block;
    let nl = cfg.n_lines();
    let n_seg = cfg.n_segments(len);
    let layout = Layout::new(chans.len(), cross);
    let per_line = layout.per_line;

    let win = cfg.window.coefficients(block);
    let job = Job {
        chans,
        block,
        step: cfg.step(),
        nl,
        detrend: cfg.detrend,
        win: &win,
        fft: RealFftPlanner::<f64>::new().plan_fft_forward(block),
        layout: &layout,
    };
    let acc_bytes = 16 * nl * per_line;
    let n_groups = n_seg
        .div_ceil(R)
        .min(MAX_GROUPS)
        .min((ACC_BUDGET / acc_bytes.max(1)).max(1));
    let groups: Vec<(usize, usize)> = (0..n_groups)
        .map(|g| (g * n_seg / n_groups, (g + 1) * n_seg / n_groups))
        .collect();
    let parts: Vec<(Vec<f64>, Vec<f64>)> =
        groups.par_iter().map(|&(s0, s1)| job.run(s0, s1)).collect();
    let mut parts = parts.into_iter();
    let (mut re, mut im) = parts.next().expect("at least one group");
    for (r, i) in parts {
        re.iter_mut().zip(&r).for_each(|(a, b)| *a += b);
        im.iter_mut().zip(&i).for_each(|(a, b)| *a += b);
    }
    // A non-finite sample turns the sums non-finite: only then look for it, so the
    // happy path reads the data once. (Samples after the last whole segment are not
    // used, hence not checked.)
    if re.iter().chain(&im).any(|v| !v.is_finite()) {
        for (c, ch) in chans.iter().enumerate() {
            if let Some(index) = ch.iter().position(|v| !v.is_finite()) {
                return Err(SpectraError::NonFinite {
                    channel: label(c),
                    index,
                    value: ch[index],
                });
            }
        }
    }

    // Density scaling, averaging and the one-sided doubling.
    let wss: f64 = win.iter().map(|w| w * w).sum();
    let scale = 1.0 / (fs * wss * n_seg as f64);
    for l in 0..nl {
        let edge = l == 0 || (block.is_multiple_of(2) && l == nl - 1);
        let s = if edge { scale } else { 2.0 * scale };
        let r = l * per_line..(l + 1) * per_line;
        re[r.clone()].iter_mut().for_each(|v| *v *= s);
        im[r].iter_mut().for_each(|v| *v *= s);
    }
    Ok(Accumulated {
        n_lines: nl,
        averages: n_seg,
        layout,
        re,
        im,
    })
}

/// Everything a group of segments needs, shared read-only between threads.
struct Job<'a> {
    chans: &'a [&'a [f64]],
    block: usize,
    step: usize,
    nl: usize,
    detrend: Detrend,
    win: &'a [f64],
    fft: std::sync::Arc<dyn realfft::RealToComplex<f64>>,
    layout: &'a Layout,
}

impl Job<'_> {
    /// Unscaled sums over segments `s0..s1`: `(re, im)`, `nl x per_line` each.
    fn run(&self, s0: usize, s1: usize) -> (Vec<f64>, Vec<f64>) {
        let (nl, n) = (self.nl, self.chans.len());
        let lay = self.layout;
        let mut acc_re = vec![0.0; nl * lay.per_line];
        let mut acc_im = vec![0.0; nl * lay.per_line];
        let mut inbuf = self.fft.make_input_vec();
        let mut scratch = self.fft.make_scratch_vec();
        // Spectra of R segments, [segment][channel][line].
        let mut spec = vec![Complex64::new(0.0, 0.0); R * n * nl];
        // One line of them, [segment][channel padded to width], re and im apart.
        let mut zr = vec![0.0; R * lay.width];
        let mut zi = vec![0.0; R * lay.width];
        let mut s = s0;
        while s < s1 {
            let cs = (s1 - s).min(R);
            for r in 0..cs {
                let start = (s + r) * self.step;
                for (c, ch) in self.chans.iter().enumerate() {
                    let seg = &ch[start..start + self.block];
                    window_segment(seg, self.win, self.detrend, &mut inbuf);
                    let out = &mut spec[(r * n + c) * nl..(r * n + c + 1) * nl];
                    self.fft
                        .process_with_scratch(&mut inbuf, out, &mut scratch)
                        .expect("buffer sizes come from the plan");
                }
            }
            // A short last pass: zero spectra for the missing segments add nothing.
            spec[cs * n * nl..].fill(Complex64::new(0.0, 0.0));
            for (l, (ar, ai)) in acc_re
                .chunks_exact_mut(lay.per_line)
                .zip(acc_im.chunks_exact_mut(lay.per_line))
                .enumerate()
            {
                for r in 0..R {
                    for c in 0..n {
                        let v = spec[(r * n + c) * nl + l];
                        zr[r * lay.width + c] = v.re;
                        zi[r * lay.width + c] = v.im;
                    }
                }
                accumulate(&zr, &zi, lay, ar, ai);
            }
            s += cs;
        }
        (acc_re, acc_im)
    }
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
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
    }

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
        let (one, three) = (run(1), run(3));
        assert_eq!(one, three, "bitwise equal whatever the thread count");
        for l in 0..cfg.n_lines() {
            assert!((p[l] - want[l].re).abs() < 1e-12 * want[l].re, "line {l}");
            let d = (one.sxy_at(0, 0, l) - wxy[l]).norm();
            assert!(
                d < 1e-12 * (want[l].re * one.syy_at(0, 0, l).re).sqrt(),
                "line {l}"
            );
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
