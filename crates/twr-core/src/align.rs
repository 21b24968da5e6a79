//! Locating a known signal in a longer recording: where a drive starts in the record of
//! a recorder that was started before the controller played it.
//!
//! The measure is the correlation coefficient of the template with each window of the
//! recording of the template's length (the normalised cross-correlation),
//!
//! ```text
//! c(L) = sum_i (x[L+i] - mx(L)) (t[i] - mt) / sqrt(sum_i (x[L+i] - mx(L))^2  sum_i (t[i] - mt)^2)
//! ```
//!
//! with `mx(L)` the window's mean and `mt` the template's. `c` is 1 for a window that is
//! the template scaled by a positive factor plus any offset, whatever the units and the
//! DC offset of the recorder, and -1 for an inverted copy. The sums over every lag come
//! from an FFT cross-correlation in blocks of about twice the template (overlap-save)
//! and running sums: `O(m log n)` for a recording of `m` samples and a template of `n`.
//! The FFT work needs memory in proportion to the template; the correlation at every
//! lag is kept (8 bytes per recorded sample).

use num_complex::Complex64;

/// Where a template matches a recording best.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Sample of the recording at which the template starts.
    pub offset: usize,
    /// Normalised correlation there (in [-1, 1]).
    pub correlation: f64,
    /// The best other local maximum of the correlation (offset, correlation), if the
    /// recording allows more than one lag: a second place where the template fits
    /// almost as well (a drive played twice, a periodic drive) makes the match
    /// ambiguous.
    pub runner_up: Option<(usize, f64)>,
    /// The lowest correlation (offset, correlation): near -1, an inverted copy.
    pub lowest: (usize, f64),
}

/// The normalised correlation of `template` with every window of `recording` (lags
/// `0..=recording.len() - template.len()`); `None` when the recording is shorter than
/// the template or either has no variation. Windows without variation have correlation
/// 0.
pub fn correlation_by_lag(recording: &[f64], template: &[f64]) -> Option<Vec<f64>> {
    let (m, n) = (recording.len(), template.len());
    if n == 0 || m < n {
        return None;
    }
    // Centred on the record's mean only for conditioning; each window's own mean is
    // removed through its running sum.
    let mx = recording.iter().sum::<f64>() / m as f64;
    let mt = template.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = recording.iter().map(|v| v - mx).collect();
    let t: Vec<f64> = template.iter().map(|v| v - mt).collect();
    let et = t.iter().map(|v| v * v).sum::<f64>();
    if et <= 0.0 || x.iter().all(|v| *v == x[0]) {
        return None;
    }
    // With the template centred, sum (x - mx(L)) t = sum x t.
    let dots = sliding_dots(&x, &t);
    // Running sums over each window, restarted from scratch every `refresh` lags so
    // that rounding does not accumulate over a long record (every `n` at least, so that
    // the restarts cost O(m) in all).
    let refresh = n.max(4096);
    let lags = m - n + 1;
    let mut out = Vec::with_capacity(lags);
    let (mut s1, mut s2) = (0.0, 0.0);
    for l in 0..lags {
        if l % refresh == 0 {
            s1 = x[l..l + n].iter().sum();
            s2 = x[l..l + n].iter().map(|v| v * v).sum();
        } else {
            let (a, b) = (x[l + n - 1], x[l - 1]);
            s1 += a - b;
            s2 += a * a - b * b;
        }
        let var = (s2 - s1 * s1 / n as f64).max(0.0);
        let denom = (var * et).sqrt();
        // A window without variation (to rounding) matches nothing.
        out.push(if denom > 1e-12 * (s2 * et).sqrt() {
            (dots[l] / denom).clamp(-1.0, 1.0)
        } else {
            0.0
        });
    }
    Some(out)
}

/// `sum_i x[l + i] t[i]` for every lag `l` in `0..=x.len() - t.len()`, by FFT in
/// blocks (overlap-save), so that memory stays proportional to the template however
/// long the recording: a recorder left running for an hour is 18 M samples at 5 kHz.
fn sliding_dots(x: &[f64], t: &[f64]) -> Vec<f64> {
    let (m, n) = (x.len(), t.len());
    let size = (2 * n).next_power_of_two().max(64);
    let hop = size - n + 1; // lags per block
    let fwd = crate::fftplan::forward(size);
    let inv = crate::fftplan::inverse(size);
    let mut ta = vec![0.0; size];
    ta[..n].copy_from_slice(t);
    let mut ts: Vec<Complex64> = fwd.make_output_vec();
    fwd.process(&mut ta, &mut ts)
        .expect("buffer sizes come from the plan");
    let scale = 1.0 / size as f64;
    for c in &mut ts {
        *c = c.conj() * scale; // correlation: X conj(T)
    }
    let lags = m - n + 1;
    let mut out = Vec::with_capacity(lags);
    let mut block = vec![0.0; size];
    let mut spec: Vec<Complex64> = fwd.make_output_vec();
    let mut back = vec![0.0; size];
    let mut start = 0;
    while start < lags {
        let end = (start + size).min(m);
        block.fill(0.0);
        block[..end - start].copy_from_slice(&x[start..end]);
        fwd.process(&mut block, &mut spec)
            .expect("buffer sizes come from the plan");
        for (a, b) in spec.iter_mut().zip(&ts) {
            *a *= b;
        }
        spec[0].im = 0.0;
        if let Some(last) = spec.last_mut() {
            last.im = 0.0; // size is even
        }
        inv.process(&mut spec, &mut back)
            .expect("buffer sizes come from the plan");
        // Circular correlation: lag l < hop reads block[l..l + n] without wrapping.
        let take = hop.min(lags - start);
        out.extend_from_slice(&back[..take]);
        start += take;
    }
    out
}

/// The lag of the largest correlation of `template` in `recording`, and the best other
/// local maximum (see [`Match`]); `None` as for [`correlation_by_lag`].
pub fn locate(recording: &[f64], template: &[f64]) -> Option<Match> {
    let c = correlation_by_lag(recording, template)?;
    let best = (0..c.len()).fold(0, |b, l| if c[l] > c[b] { l } else { b });
    let is_peak = |l: usize| (l == 0 || c[l] >= c[l - 1]) && (l + 1 == c.len() || c[l] >= c[l + 1]);
    let runner_up = (0..c.len())
        .filter(|&l| l != best && is_peak(l))
        // The main lobe's own shoulders are not peaks; a plateau next to the best is.
        .filter(|&l| l.abs_diff(best) > 1)
        .map(|l| (l, c[l]))
        .fold(None, |r: Option<(usize, f64)>, (l, v)| match r {
            Some((_, rv)) if rv >= v => r,
            _ => Some((l, v)),
        });
    let low = (0..c.len()).fold(0, |b, l| if c[l] < c[b] { l } else { b });
    Some(Match {
        offset: best,
        correlation: c[best],
        runner_up,
        lowest: (low, c[low]),
    })
}

/// The sub-sample delay of `copy` behind `template` (samples; negative: ahead), for a
/// copy already cut at the whole sample where it fits best (`|delay| <= 0.5` then): the
/// slope of the cross-spectrum's phase, `arg(C conj(T)) = -2 pi k delay / n` at line
/// `k`, fitted by least squares over the lines that carry the template (cross-spectrum
/// magnitude above 1e-3 of its peak), each weighted by that magnitude. Both are
/// Hann-windowed with their means removed, so gain and offset do not matter. `None`
/// for copies of other lengths, shorter than 16 samples, or without variation.
///
/// A recorder sampling on the controller's clock sees the same delay at every play; one
/// on a clock of its own starts at a random point between two of the controller's
/// samples, and the delay moves from play to play (at most half a sample either way).
pub fn subsample_delay(template: &[f64], copy: &[f64]) -> Option<f64> {
    let n = template.len();
    if copy.len() != n || n < 16 {
        return None;
    }
    let w: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
        .collect();
    let spectrum = |x: &[f64]| -> Vec<Complex64> {
        let m = x.iter().sum::<f64>() / n as f64;
        let mut buf: Vec<f64> = x.iter().zip(&w).map(|(v, w)| (v - m) * w).collect();
        let fwd = crate::fftplan::forward(n);
        let mut out = fwd.make_output_vec();
        fwd.process(&mut buf, &mut out)
            .expect("buffer sizes come from the plan");
        out
    };
    let (t, c) = (spectrum(template), spectrum(copy));
    // Lines 1 .. below Nyquist (the Nyquist line's phase is 0 or pi whatever the delay).
    let lines = n.div_ceil(2);
    let cross: Vec<Complex64> = (1..lines).map(|k| c[k] * t[k].conj()).collect();
    let peak = cross.iter().map(|z| z.norm()).fold(0.0, f64::max);
    if peak.is_nan() || peak <= 0.0 {
        return None;
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (i, z) in cross.iter().enumerate() {
        let weight = z.norm();
        if weight < 1e-3 * peak {
            continue;
        }
        let omega = 2.0 * std::f64::consts::PI * (i + 1) as f64 / n as f64;
        num += weight * omega * z.arg();
        den += weight * omega * omega;
    }
    (den > 0.0).then(|| -num / den)
}

/// How much more the second half of `copy` lags the template than the first half,
/// samples ([`subsample_delay`] of each half): the lag a recorder whose clock runs at
/// another rate than the controller's gains over half the record (0 on one clock;
/// 50 ppm over 60 s at 1024 Hz is 1.5 samples a half). Each half's lag is the lag at
/// its centre of energy, so a record that fades in and out gives a little less. `None` as for
/// [`subsample_delay`] of a half, or when either half's lag reaches a whole sample
/// from the cut (where the phase at the Nyquist frequency wraps: a drift larger than
/// this measure can follow; the copy's correlation then falls too).
pub fn lag_drift(template: &[f64], copy: &[f64]) -> Option<f64> {
    lag_trend(template, copy)?.drift
}

/// How `copy`'s lag behind `template` moves through the record, from its halves: what
/// [`half_lags`], [`lag_drift`] and [`lag_rate`] give, each half measured once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagTrend {
    /// The lag of each half (samples).
    pub halves: (f64, f64),
    /// [`lag_drift`]: `None` where a half lags a whole sample or more from the cut.
    pub drift: Option<f64>,
    /// [`lag_rate`], samples per sample.
    pub rate: Option<f64>,
}

/// The [`LagTrend`] of `copy`; `None` as for [`half_lags`].
pub fn lag_trend(template: &[f64], copy: &[f64]) -> Option<LagTrend> {
    let (first, second) = half_lags(template, copy)?;
    let drift = (first.abs() < 1.0 && second.abs() < 1.0).then_some(second - first);
    let h = template.len() / 2;
    let apart = h as f64 + energy_centre(&template[h..2 * h]) - energy_centre(&template[..h]);
    Some(LagTrend {
        halves: (first, second),
        drift,
        rate: drift.filter(|_| apart > 0.0).map(|d| d / apart),
    })
}

/// The [`subsample_delay`] of each half of `copy` behind the same half of `template`
/// (beyond a whole sample from the cut they wrap, and [`lag_drift`] refuses them);
/// `None` where a half cannot be measured (no variation, too short).
pub fn half_lags(template: &[f64], copy: &[f64]) -> Option<(f64, f64)> {
    let n = template.len();
    if copy.len() != n {
        return None;
    }
    let h = n / 2;
    Some((
        subsample_delay(&template[..h], &copy[..h])?,
        subsample_delay(&template[h..2 * h], &copy[h..2 * h])?,
    ))
}

/// The sample whose lag [`subsample_delay`] gives when the lag changes through the
/// record: the phase slope weighs each line by `|T|^2 w^2`, so each time by the squared
/// rate of change of the Hann-windowed template (Parseval), not by its squared values.
/// A drive whose low frequencies come first and high ones later has its centre late.
pub fn energy_centre(template: &[f64]) -> f64 {
    let n = template.len();
    let m = template.iter().sum::<f64>() / n.max(1) as f64;
    let windowed: Vec<f64> = template
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let w = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos();
            w * (v - m)
        })
        .collect();
    let (mut num, mut den) = (0.0, 0.0);
    for (i, pair) in windowed.windows(2).enumerate() {
        let e = (pair[1] - pair[0]).powi(2);
        num += e * (i as f64 + 0.5);
        den += e;
    }
    if den > 0.0 {
        num / den
    } else {
        n as f64 / 2.0
    }
}

/// The rate at which `copy`'s lag behind `template` grows, samples per sample (a
/// recorder clock faster than the controller's by that fraction: its samples come
/// closer together): [`lag_drift`] over
/// the distance between the halves' [`energy_centre`]s, to a few percent of the rate.
/// `None` as for [`lag_drift`].
pub fn lag_rate(template: &[f64], copy: &[f64]) -> Option<f64> {
    lag_trend(template, copy)?.rate
}

/// [`fractional_shift`] by a shift that grows through the record: `y[k] = x(start + k +
/// shift + rate k)`, the taps made for each sample (the window from a table). Brings a
/// record sampled by a clock `rate` faster than the controller's back to its timing.
pub fn drifting_shift(x: &[f64], start: usize, n: usize, shift: f64, rate: f64) -> Vec<f64> {
    // The Kaiser window over [-64, 64] in steps of 1/64, interpolated linearly (it is
    // smooth: the interpolation moves the result by less than 1e-6 of its amplitude);
    // made once, for every channel and call.
    const STEPS: usize = 64;
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let half = SHIFT_HALF_TAPS as f64;
    let table = TABLE.get_or_init(|| {
        (0..=2 * SHIFT_HALF_TAPS as usize * STEPS)
            .map(|i| kaiser_window(i as f64 / STEPS as f64 - half))
            .collect()
    });
    let window = |t: f64| {
        let u = ((t + half) * STEPS as f64).clamp(0.0, (table.len() - 1) as f64);
        let i = (u.floor() as usize).min(table.len() - 2);
        let a = u - i as f64;
        table[i] * (1.0 - a) + table[i + 1] * a
    };
    (0..n)
        .map(|k| {
            let p = start as f64 + k as f64 + shift + rate * k as f64;
            let whole = p.floor();
            let frac = p - whole;
            let base = whole as i64;
            // sinc(j - frac) = -(-1)^j sin(pi frac) / (pi (j - frac)): one sine per sample.
            let s = (std::f64::consts::PI * frac).sin();
            (1 - SHIFT_HALF_TAPS..=SHIFT_HALF_TAPS)
                .filter_map(|j| {
                    let v = *x.get(usize::try_from(base + j).ok()?)?;
                    let t = j as f64 - frac;
                    let sinc = if t == 0.0 {
                        1.0
                    } else {
                        let sign = if j % 2 == 0 { -1.0 } else { 1.0 };
                        sign * s / (std::f64::consts::PI * t)
                    };
                    Some(v * sinc * window(t))
                })
                .sum()
        })
        .collect()
}

/// Half the taps of the interpolator of [`fractional_shift`].
const SHIFT_HALF_TAPS: i64 = 64;

/// `n` samples of `x` read `shift` samples later than sample `start`,
/// `y[k] = x(start + k + shift)`, between samples by a Kaiser-windowed sinc (128 taps,
/// beta 10), samples beyond `x` taken as 0 (so a record cut from a longer one is
/// interpolated from the samples around the cut). A record whose timing lags by
/// `shift` samples is so brought back; for content below a tenth of the sample rate
/// the error is below 2e-6 of its amplitude (it grows towards the Nyquist frequency,
/// where the window cuts).
pub fn fractional_shift(x: &[f64], start: usize, n: usize, shift: f64) -> Vec<f64> {
    let whole = shift.floor();
    let frac = shift - whole;
    // y[k] = sum_j x[base + k + j] h[j], h[j] = sinc(j - frac) w(j - frac).
    let taps: Vec<(i64, f64)> = (1 - SHIFT_HALF_TAPS..=SHIFT_HALF_TAPS)
        .map(|j| (j, kaiser_sinc(j as f64 - frac)))
        .collect();
    let base = start as i64 + whole as i64;
    (0..n as i64)
        .map(|k| {
            taps.iter()
                .filter_map(|&(j, h)| {
                    let m = usize::try_from(base + k + j).ok()?;
                    Some(x.get(m)? * h)
                })
                .sum()
        })
        .collect()
}

/// The interpolator's weight at `t` samples from the point read: sinc times a Kaiser
/// window (beta 10) over the taps.
fn kaiser_sinc(t: f64) -> f64 {
    let pi_t = std::f64::consts::PI * t;
    let sinc = if t == 0.0 { 1.0 } else { pi_t.sin() / pi_t };
    sinc * kaiser_window(t)
}

/// The Kaiser window (beta 10) of the interpolator at `t` samples from its centre.
fn kaiser_window(t: f64) -> f64 {
    let r = (t / SHIFT_HALF_TAPS as f64).clamp(-1.0, 1.0);
    let beta = 10.0;
    bessel_i0(beta * (1.0 - r * r).sqrt()) / bessel_i0(beta)
}

/// The modified Bessel function of the first kind of order 0 (its power series, to
/// the double's precision for the arguments of a Kaiser window).
fn bessel_i0(v: f64) -> f64 {
    let (mut sum, mut term) = (1.0, 1.0);
    for k in 1..60 {
        term *= (v / (2.0 * k as f64)).powi(2);
        sum += term;
        if term < 1e-17 * sum {
            break;
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded white noise (the crate's own generator).
    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let spec = crate::noise::NoiseSpec::white(0.0, 512.0, 1.0);
        crate::noise::noise(n, 1024.0, &spec, seed, 0)
    }

    /// The definition, summed directly for every lag.
    fn direct(x: &[f64], t: &[f64]) -> Vec<f64> {
        let mt = t.iter().sum::<f64>() / t.len() as f64;
        let et: f64 = t.iter().map(|v| (v - mt).powi(2)).sum();
        (0..=x.len() - t.len())
            .map(|l| {
                let w = &x[l..l + t.len()];
                let mx = w.iter().sum::<f64>() / w.len() as f64;
                let dot: f64 = w.iter().zip(t).map(|(a, b)| (a - mx) * (b - mt)).sum();
                let ex: f64 = w.iter().map(|a| (a - mx).powi(2)).sum();
                dot / (ex * et).sqrt()
            })
            .collect()
    }

    /// 40 sines of 1-100 Hz at 1024 Hz (seeded amplitudes, frequencies and phases) at
    /// times `(k - delay) / fs`: a band-limited record and an exact delayed copy.
    fn sines(n: usize, delay: f64) -> Vec<f64> {
        sampled(n, |_| delay)
    }

    /// The same 40 sines, sample `k` taken `lag(k)` samples late: a copy whose lag
    /// changes through the record (a recorder clock of another rate).
    fn sampled(n: usize, lag: impl Fn(f64) -> f64) -> Vec<f64> {
        let r = noise(120, 77);
        (0..n)
            .map(|k| {
                let t = (k as f64 - lag(k as f64)) / 1024.0;
                (0..40)
                    .map(|i| {
                        let (a, f, p) = (
                            r[3 * i],
                            1.0 + 99.0 * r[3 * i + 1].abs().fract(),
                            r[3 * i + 2],
                        );
                        a * (2.0 * std::f64::consts::PI * f * t + p).sin()
                    })
                    .sum::<f64>()
            })
            .collect()
    }

    #[test]
    fn the_subsample_delay_of_an_exact_delayed_copy_is_found() {
        let template = sines(4096, 0.0);
        for delay in [-0.5, -0.31, 0.0, 0.1, 0.37, 0.5] {
            // In other units, with an offset.
            let copy: Vec<f64> = sines(4096, delay)
                .iter()
                .map(|v| 787.4 * v + 0.02)
                .collect();
            let got = subsample_delay(&template, &copy).unwrap();
            assert!((got - delay).abs() < 1e-4, "{delay}: {got}");
        }
        // 16-bit quantisation of the copy (a recorder's resolution) moves it by less.
        let copy = sines(4096, 0.25);
        let q = copy.iter().map(|v| v.abs()).fold(0.0, f64::max) / 32767.0;
        let quantised: Vec<f64> = copy.iter().map(|v| (v / q).round() * q).collect();
        let got = subsample_delay(&template, &quantised).unwrap();
        assert!((got - 0.25).abs() < 1e-3, "{got}");
        // White noise to Nyquist, delayed by whole samples: 0 at a cut to the sample,
        // and refusals.
        let x = noise(3000, 5);
        assert!(subsample_delay(&x[100..2100], &x[100..2100]).unwrap().abs() < 1e-12);
        assert_eq!(subsample_delay(&x[..100], &x[..99]), None);
        assert_eq!(subsample_delay(&x[..100], &[1.0; 100]), None);
    }

    #[test]
    fn a_copy_on_a_clock_of_another_rate_drifts_by_the_rate_times_half_the_record() {
        // 40 ppm over 4096 samples: the copy at times (k - 0.1 - 4e-5 k) / fs.
        // A half without variation cannot be measured: no trend (not a drift beyond
        // the measure), while a drift of more than a sample per half has halves but
        // no drift.
        let mut flat = sines(4096, 0.0);
        flat[2048..].fill(1.0);
        assert_eq!(lag_trend(&flat, &flat), None);
        let far = lag_trend(&sines(4096, 0.0), &sampled(4096, |k| 5e-4 * k)).unwrap();
        assert!(
            far.halves.1 >= 1.0 && far.drift.is_none() && far.rate.is_none(),
            "{far:?}"
        );
        let template = sines(4096, 0.0);
        for rate in [0.0, 4e-5, -1e-4] {
            let copy = sampled(4096, |k| 0.1 + rate * k);
            let got = lag_drift(&template, &copy).unwrap();
            let want = rate * 2048.0;
            assert!((got - want).abs() < 2e-3, "{rate}: {got} vs {want}");
        }
    }

    #[test]
    fn a_record_on_a_fast_clock_is_read_back_on_time_and_its_rate_found() {
        // The 40 sines sampled at (k - 0.2 - rate k) / fs: a clock `rate` fast (its
        // samples come closer than the controller's, so the lag grows).
        let on_time = sines(3000, 0.0);
        let peak = on_time.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for rate in [0.0, 5e-5, -2e-4] {
            let rec = sampled(3000, |k| 0.2 + rate * k);
            // Recorded sample m holds x((m - 0.2 - rate m) / fs): on-time sample k is
            // at m = (k + 0.2) / (1 - rate).
            let y = drifting_shift(
                &rec,
                500,
                2000,
                0.2 / (1.0 - rate) + 500.0 * rate / (1.0 - rate),
                rate / (1.0 - rate),
            );
            let worst = y
                .iter()
                .zip(&on_time[500..2500])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 2e-6 * peak, "rate {rate}: {worst} of {peak}");
            // The rate from the copy's halves, to a few percent (measured: 1.7 % at
            // -2e-4, where the lag moves by 0.3 samples within each half); what is left
            // after a correction is that share of the drift.
            let got = lag_rate(&on_time, &rec).unwrap();
            assert!(
                (got - rate).abs() < 1e-7 + 0.03 * rate.abs(),
                "{rate}: {got}"
            );
        }
        // With no rate it is fractional_shift.
        let rec = sines(3000, 0.37);
        let a = drifting_shift(&rec, 400, 1000, 0.37, 0.0);
        let b = fractional_shift(&rec, 400, 1000, 0.37);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-6 * peak, "{worst}");
    }

    #[test]
    fn the_lag_of_a_drifting_copy_is_that_at_the_centre_its_measure_weighs() {
        // 2 Hz in the first half, 80 Hz in the second (a drive whose spectrum changes):
        // the lag of the whole is the lag where the rate of change is, late.
        let n = 8192;
        let x = |t: f64| {
            let split = 0.5 * n as f64 / 1024.0;
            if t < split {
                (2.0 * std::f64::consts::PI * 2.0 * t).sin()
            } else {
                0.3 * (2.0 * std::f64::consts::PI * 80.0 * t).sin()
            }
        };
        let (l0, rate) = (0.1, 5e-5);
        let template: Vec<f64> = (0..n).map(|k| x(k as f64 / 1024.0)).collect();
        let copy: Vec<f64> = (0..n)
            .map(|k| x((k as f64 - l0 - rate * k as f64) / 1024.0))
            .collect();
        let whole = subsample_delay(&template, &copy).unwrap();
        let centre = energy_centre(&template);
        assert!(centre > 0.6 * n as f64, "{centre}");
        assert!(
            (l0 + rate * centre - whole).abs() < 5e-3,
            "{whole} vs {}",
            l0 + rate * centre
        );
    }

    #[test]
    fn a_record_lagging_by_a_fraction_of_a_sample_is_read_back_on_time() {
        let on_time = sines(3000, 0.0);
        for lag in [-0.9, -0.5, -0.13, 0.0, 0.3, 0.5, 1.7] {
            let late = sines(3000, lag);
            // Cut 500 samples in, 2000 long: the taps reach into the samples around.
            let y = fractional_shift(&late, 500, 2000, lag);
            let peak = on_time.iter().map(|v| v.abs()).fold(0.0, f64::max);
            let worst = y
                .iter()
                .zip(&on_time[500..2500])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(worst < 2e-6 * peak, "lag {lag}: {worst} of {peak}");
        }
        // A whole shift is the samples themselves.
        let x = noise(300, 3);
        let y = fractional_shift(&x, 10, 100, 2.0);
        assert!(y
            .iter()
            .zip(&x[12..112])
            .all(|(a, b)| (a - b).abs() < 1e-12));
        // I0 against its values (Abramowitz and Stegun table 9.8).
        assert!((bessel_i0(1.0) - 1.266_065_877_752).abs() < 1e-11);
        assert!((bessel_i0(8.0) - 427.564_115_6).abs() < 1e-6);
    }

    #[test]
    fn the_fft_correlation_is_the_direct_sum_at_every_lag() {
        // An offset record, so that the windows' means matter.
        let x: Vec<f64> = noise(5000, 1)
            .iter()
            .enumerate()
            .map(|(i, v)| v + 3.0 + 1e-4 * i as f64)
            .collect();
        let t = noise(700, 2);
        let fast = correlation_by_lag(&x, &t).unwrap();
        let slow = direct(&x, &t);
        assert_eq!(fast.len(), 4301);
        let worst = fast
            .iter()
            .zip(&slow)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "{worst}");
    }

    #[test]
    fn a_scaled_offset_copy_is_found_at_its_sample_with_correlation_one() {
        let t = noise(3000, 7);
        let lead = 1234;
        // The recorder writes mm with a 5 mm offset; noise before and after.
        let mut x: Vec<f64> = noise(lead, 8).iter().map(|v| 5.0 + 1e-3 * v).collect();
        x.extend(t.iter().map(|v| 5.0 + 1000.0 * v));
        x.extend(noise(800, 9).iter().map(|v| 5.0 + 1e-3 * v));
        let m = locate(&x, &t).unwrap();
        assert_eq!(m.offset, lead);
        assert!(m.correlation > 0.999_999, "{m:?}");
        let (_, r) = m.runner_up.unwrap();
        assert!(r < 0.2, "{m:?}");
        // Inverted, the best positive correlation is poor and the lowest is -1 there.
        let inv: Vec<f64> = x.iter().map(|v| -v).collect();
        let m = locate(&inv, &t).unwrap();
        assert!(m.correlation < 0.2);
        assert_eq!(m.lowest.0, lead);
        assert!(m.lowest.1 < -0.999_999, "{m:?}");
    }

    #[test]
    fn a_template_recorded_twice_has_a_runner_up_as_good_as_the_best() {
        let t = noise(1000, 3);
        let mut x = vec![0.0; 300];
        x.extend(&t);
        x.extend(vec![0.0; 500]);
        x.extend(&t);
        x.extend(vec![0.0; 200]);
        let m = locate(&x, &t).unwrap();
        let (l2, c2) = m.runner_up.unwrap();
        let mut at = [m.offset, l2];
        at.sort_unstable();
        assert_eq!(at, [300, 1800]);
        assert!(c2 > 0.999_999 && m.correlation > 0.999_999, "{m:?}");
    }

    #[test]
    fn shorter_or_flat_inputs_have_no_match() {
        assert!(locate(&[1.0, 2.0], &[1.0, 2.0, 3.0]).is_none());
        assert!(locate(&[1.0, 2.0, 3.0], &[2.0, 2.0]).is_none());
        assert!(locate(&[4.0; 10], &[1.0, 2.0]).is_none());
        // Same length: one lag, no runner-up.
        let m = locate(&[1.0, 3.0, 2.0], &[1.0, 3.0, 2.0]).unwrap();
        assert_eq!((m.offset, m.runner_up, m.lowest.0), (0, None, 0));
        assert!((m.correlation - 1.0).abs() < 1e-12);
    }
}
