//! What every virtual table does around its controller loop: checks of the drive,
//! the drive interpolated to the controller rate, the anti-alias filter and the
//! resampling of the response at the drive's time stamps.

use twr_core::filter::{butter_lowpass, Sos};
use twr_core::{RigError, Signals};

/// Refuses a drive rate above half the controller rate `fc` (or not a rate at all).
pub(crate) fn check_drive_rate(fs: f64, fc: f64) -> Result<(), RigError> {
    if fs.is_finite() && fs > 0.0 && fs <= fc / 2.0 {
        return Ok(());
    }
    Err(RigError::SampleRate {
        fs,
        reason: format!(
            "the {fc} Hz controller plays drives sampled at up to {} Hz",
            fc / 2.0
        ),
    })
}

/// Refuses a drive channel beyond the stroke `stroke` (m), naming the first sample.
pub(crate) fn check_drive_stroke(
    channels: &[&[f64]],
    names: &[&str],
    stroke: f64,
) -> Result<(), RigError> {
    for (ch, name) in channels.iter().zip(names) {
        if let Some(i) = ch.iter().position(|v| v.abs() > stroke) {
            return Err(RigError::Limit {
                channel: name.to_string(),
                index: i,
                value: ch[i].abs(),
                limit: stroke,
            });
        }
    }
    Ok(())
}

/// Refuses drive channels whose unit is not `si` (or empty: SI by convention), naming
/// the channel, its unit and what the rig plays. `what` says what the channels are.
pub(crate) fn check_drive_units(drive: &Signals, si: &str, what: &str) -> Result<(), RigError> {
    for (name, unit) in drive.names().iter().zip(drive.units()) {
        let u = unit.trim();
        if !(u.is_empty() || u == si) {
            return Err(RigError::Other(format!(
                "drive channel '{name}' is in '{unit}': the rig plays {what} in {si} (files in \
                 mm, um, cm or in are converted when read; any other unit is refused rather \
                 than played as {si})"
            )));
        }
    }
    Ok(())
}

/// How a drive of `n` samples at `fs` maps onto the controller rate `fc`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Timing {
    /// Controller samples per drive sample.
    pub ratio: f64,
    /// Drive samples per controller sample.
    pub inv_ratio: f64,
    /// The last controller sample a play simulates (the drive's last time stamp,
    /// rounded up).
    pub last_tick: usize,
}

impl Timing {
    /// The timing of `n >= 1` drive samples at `fs` on a controller at `fc`.
    pub fn new(n: usize, fs: f64, fc: f64) -> Timing {
        let ratio = fc / fs;
        Timing {
            ratio,
            inv_ratio: fs / fc,
            last_tick: ((n - 1) as f64 * ratio).ceil() as usize,
        }
    }
}

/// The value of `d` at the fractional sample `q >= 0`, linear between samples and
/// held after the last one.
#[inline(always)]
pub(crate) fn interpolate(d: &[f64], q: f64) -> f64 {
    let n = d.len();
    let j = q as usize; // q >= 0: truncation is floor (and avoids a libm call)
    if j + 1 >= n {
        d[n - 1]
    } else {
        let f = q - j as f64;
        d[j] + f * (d[j + 1] - d[j])
    }
}

/// `p + f (v - p)`: the resampled value between `p` and `v` at fraction `f`.
#[inline(always)]
pub(crate) fn lerp(p: f64, v: f64, f: f64) -> f64 {
    p + f * (v - p)
}

/// The anti-alias low-pass of a play at the controller rate `fc`: `order` poles at
/// `hz`, lowered to 0.4 x the drive rate `fs` for slow drives.
pub(crate) fn anti_alias(order: usize, hz: f64, fs: f64, fc: f64) -> Result<Vec<Sos>, RigError> {
    butter_lowpass(order, hz.min(0.4 * fs), fc)
        .map_err(|e| RigError::Other(format!("anti-alias filter: {e}")))
}

/// A cascade of second-order sections run on `N` channels at once (transposed direct
/// form II, as `twr_core::filter`), each with its own state.
#[derive(Debug, Clone)]
pub(crate) struct SosBank<const N: usize> {
    b: Vec<[f64; 3]>,
    a: Vec<[f64; 2]>,
    s0: Vec<[f64; N]>,
    s1: Vec<[f64; N]>,
}

impl<const N: usize> SosBank<N> {
    /// The cascade `sos` on `N` channels, at rest.
    pub fn new(sos: &[Sos]) -> Self {
        Self {
            b: sos.iter().map(|s| s.b).collect(),
            a: sos.iter().map(|s| s.a).collect(),
            s0: vec![[0.0; N]; sos.len()],
            s1: vec![[0.0; N]; sos.len()],
        }
    }

    /// Filters one sample of every channel in place, in plain arithmetic (the 2-DOF
    /// table's rounding).
    #[inline(always)]
    pub fn process(&mut self, x: &mut [f64; N]) {
        self.run::<Plain>(x);
    }

    /// Filters one sample of every channel in place with fused multiply-adds (the
    /// CUBE's rounding: correctly rounded, so the same on the FMA and portable paths).
    #[inline(always)]
    pub fn process_fused(&mut self, x: &mut [f64; N]) {
        self.run::<Fused>(x);
    }

    #[inline(always)]
    fn run<R: Rounding>(&mut self, x: &mut [f64; N]) {
        for sec in 0..self.b.len() {
            let (b, a) = (&self.b[sec], &self.a[sec]);
            let s0 = &mut self.s0[sec];
            let s1 = &mut self.s1[sec];
            for c in 0..N {
                [x[c], s0[c], s1[c]] = R::section(b, a, x[c], s0[c], s1[c]);
            }
        }
    }
}

/// How a second-order section rounds: `[y, s0, s1]` of input `v` from the states
/// `s0`, `s1` (transposed direct form II, numerator `b`, denominator `1, a`).
trait Rounding {
    fn section(b: &[f64; 3], a: &[f64; 2], v: f64, s0: f64, s1: f64) -> [f64; 3];
}

/// Plain arithmetic.
struct Plain;

impl Rounding for Plain {
    #[inline(always)]
    fn section(b: &[f64; 3], a: &[f64; 2], v: f64, s0: f64, s1: f64) -> [f64; 3] {
        let y = b[0] * v + s0;
        [y, b[1] * v - a[0] * y + s1, b[2] * v - a[1] * y]
    }
}

/// Fused multiply-adds.
struct Fused;

impl Rounding for Fused {
    #[inline(always)]
    fn section(b: &[f64; 3], a: &[f64; 2], v: f64, s0: f64, s1: f64) -> [f64; 3] {
        let y = b[0].mul_add(v, s0);
        let s0 = b[1].mul_add(v, (-a[0]).mul_add(y, s1));
        [y, s0, b[2].mul_add(v, -a[1] * y)]
    }
}

/// Linear resampling of a controller-rate sequence at the drive's time stamps: output
/// sample `i` sits at controller sample `i ratio`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Resampler {
    next: usize,
    n: usize,
    ratio: f64,
}

impl Resampler {
    /// `n` output samples, `ratio` controller samples apart.
    pub fn new(n: usize, ratio: f64) -> Resampler {
        Resampler { next: 0, n, ratio }
    }

    /// The output samples that fall in (k - 1, k] once controller sample `k` is known:
    /// `emit(f)` for each, `f` the fraction of the way from sample `k - 1` to `k`.
    #[inline(always)]
    pub fn take(&mut self, k: usize, mut emit: impl FnMut(f64)) {
        let kf = k as f64;
        while self.next < self.n {
            let pi = self.next as f64 * self.ratio;
            if pi > kf {
                break;
            }
            emit(pi - (kf - 1.0));
            self.next += 1;
        }
    }
}

/// Pads `v` to `n` elements with its last one (or `zero` when empty): the output
/// samples past the last controller sample.
pub(crate) fn pad_with_last<T: Copy>(v: &mut Vec<T>, n: usize, zero: T) {
    if v.len() < n {
        let last = v.last().copied().unwrap_or(zero);
        v.resize(n, last);
    }
}

/// The response of a play of `n` drive samples: every channel padded to `n` with its
/// last value (the samples past the last controller sample).
pub(crate) fn padded_response(
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
    mut data: Vec<Vec<f64>>,
    n: usize,
) -> Result<Signals, RigError> {
    for ch in data.iter_mut() {
        pad_with_last(ch, n, 0.0);
    }
    response(fs, names, units, data)
}

/// The bound a true position must stay inside: the stroke (m) when its limit is on,
/// infinite when off.
pub(crate) fn stroke_bound(limit_on: bool, stroke_m: f64) -> f64 {
    if limit_on {
        stroke_m
    } else {
        f64::INFINITY
    }
}

/// A response from channel data (`Signals::new`, its refusal as a rig error).
pub(crate) fn response(
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
    data: Vec<Vec<f64>>,
) -> Result<Signals, RigError> {
    Signals::new(fs, names, units, data).map_err(|e| RigError::Other(e.to_string()))
}

/// The empty response of an empty drive.
pub(crate) fn empty_response(
    fs: f64,
    names: Vec<String>,
    units: Vec<String>,
) -> Result<Signals, RigError> {
    Signals::zeros(fs, names, units, 0).map_err(|e| RigError::Other(e.to_string()))
}
