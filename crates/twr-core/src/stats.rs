//! Summary statistics of a record (min, max, mean, rms, standard deviation) in one
//! streaming pass, without overflow.
//!
//! A plain sum of squares overflows once |x| passes about 1.3e154 (values of 1e300
//! gave rms = inf). Here every channel is accumulated in units of a power of two within
//! a factor 2 of the largest |x| seen so far (as LAPACK's `dnrm2` scales), so every
//! |x| / scale is below 2 and the squares cannot overflow. Dividing by a power of two
//! is exact, so for ordinary values the results are those of the unscaled sums to the
//! last bit, and for values up to `f64::MAX` they are finite and accurate to rounding.

/// `num / den` as the metrics and damage ratios report it: 0 when both are zero (a
/// perfect match of nothing), infinite when only `den` is.
pub(crate) fn ratio(num: f64, den: f64) -> f64 {
    if den == 0.0 {
        if num == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        num / den
    }
}

/// Statistics of one channel over a record, in the channel's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelStats {
    /// Samples.
    pub count: usize,
    /// Smallest value (`None` without samples).
    pub min: Option<f64>,
    /// Largest value (`None` without samples).
    pub max: Option<f64>,
    /// Mean (0 without samples).
    pub mean: f64,
    /// Root-mean-square, `sqrt(sum x^2 / n)` (0 without samples).
    pub rms: f64,
    /// Standard deviation about the mean, `sqrt(sum (x - mean)^2 / n)`: the population
    /// form, so `rms^2 = mean^2 + std^2` (0 without samples).
    pub std: f64,
}

/// Min, max, mean, rms and standard deviation per channel in one pass over blocks of
/// samples. Mean and standard deviation are exact per block (two passes over the block)
/// and combined across blocks by Chan's parallel update, so they do not depend on how
/// the record is split into blocks beyond rounding.
#[derive(Debug, Clone)]
pub struct Stats {
    ch: Vec<Running>,
}

/// One channel's running sums, all in units of `scale` (a power of two; 0 before the
/// first non-zero block): the true sums are `scale * mean`, `scale^2 * sum_sq`, ...
#[derive(Debug, Clone, Copy)]
struct Running {
    n: usize,
    min: f64,
    max: f64,
    scale: f64,
    /// Sum of (x / scale)^2.
    sum_sq: f64,
    /// Mean of x / scale.
    mean: f64,
    /// Sum of squared deviations of x / scale from `mean`.
    m2: f64,
}

/// A power of two within a factor 2 of `amax` (so `|x| / scale < 2`), finite for
/// every finite `amax`; 1 for zero or non-finite `amax` (nothing to scale, or a value
/// no scale can help).
fn power_of_two_scale(amax: f64) -> f64 {
    if !(amax.is_finite() && amax > 0.0) {
        return 1.0;
    }
    // Clamped to the normal range: 2^1023 is the largest finite power of two.
    let e = (amax.log2().floor() as i32).clamp(-1022, 1023);
    2f64.powi(e)
}

impl Running {
    const EMPTY: Running = Running {
        n: 0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        scale: 0.0,
        sum_sq: 0.0,
        mean: 0.0,
        m2: 0.0,
    };

    /// Moves the sums to a scale `new >= self.scale` (both powers of two: exact
    /// unless tiny values fall below the subnormal range, where they do not count).
    fn rescale(&mut self, new: f64) {
        if self.scale > 0.0 && self.scale != new {
            let r = self.scale / new;
            self.mean *= r;
            self.sum_sq *= r * r;
            self.m2 *= r * r;
        }
        self.scale = new;
    }

    fn add(&mut self, x: &[f64]) {
        let mut amax = 0.0f64;
        for &v in x {
            self.min = self.min.min(v);
            self.max = self.max.max(v);
            amax = amax.max(v.abs());
        }
        self.rescale(self.scale.max(power_of_two_scale(amax)));
        let s = self.scale;
        let nb = x.len() as f64;
        let mut sum = 0.0;
        for &v in x {
            let y = v / s;
            self.sum_sq += y * y;
            sum += y;
        }
        let mean_b = sum / nb;
        let m2_b: f64 = x.iter().map(|v| (v / s - mean_b) * (v / s - mean_b)).sum();
        let na = self.n as f64;
        let n = na + nb;
        let delta = mean_b - self.mean;
        self.mean += delta * nb / n;
        self.m2 += m2_b + delta * delta * na * nb / n;
        self.n += x.len();
    }

    fn finish(&self) -> ChannelStats {
        if self.n == 0 {
            return ChannelStats {
                count: 0,
                min: None,
                max: None,
                mean: 0.0,
                rms: 0.0,
                std: 0.0,
            };
        }
        let n = self.n as f64;
        ChannelStats {
            count: self.n,
            min: Some(self.min),
            max: Some(self.max),
            mean: self.scale * self.mean,
            rms: self.scale * (self.sum_sq / n).sqrt(),
            std: self.scale * (self.m2 / n).max(0.0).sqrt(),
        }
    }
}

impl Stats {
    /// No samples yet, `n` channels.
    pub fn new(n: usize) -> Self {
        Stats {
            ch: vec![Running::EMPTY; n],
        }
    }

    /// Adds the next samples of every channel (one slice per channel).
    pub fn add(&mut self, chans: &[&[f64]]) {
        assert_eq!(chans.len(), self.ch.len(), "one slice per channel");
        for (r, x) in self.ch.iter_mut().zip(chans) {
            if !x.is_empty() {
                r.add(x);
            }
        }
    }

    /// The statistics of everything added.
    pub fn finish(&self) -> Vec<ChannelStats> {
        self.ch.iter().map(Running::finish).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats_of(x: &[f64], block: usize) -> ChannelStats {
        let mut s = Stats::new(1);
        for b in x.chunks(block) {
            s.add(&[b]);
        }
        s.finish()[0]
    }

    #[test]
    fn huge_values_give_finite_exact_rms_and_std() {
        let x = [1e300, -1e300, 3.0];
        // rms = 1e300 sqrt(2/3) (the 9 is 600 orders down); mean = 1; std^2 = rms^2 - 1.
        let want = 1e300 * (2.0f64 / 3.0).sqrt();
        for block in [1, 2, 3] {
            let s = stats_of(&x, block);
            assert!(((s.rms - want) / want).abs() < 1e-15, "{} {block}", s.rms);
            assert!(((s.std - want) / want).abs() < 1e-15, "{} {block}", s.std);
            assert!((s.mean - 1.0).abs() < 1e-12, "{} {block}", s.mean);
            assert_eq!((s.min, s.max), (Some(-1e300), Some(1e300)));
        }
        // The largest finite values: the mean and rms are f64::MAX itself.
        let s = stats_of(&[f64::MAX, f64::MAX], 1);
        assert_eq!((s.mean, s.rms, s.std), (f64::MAX, f64::MAX, 0.0));
    }

    #[test]
    fn ordinary_values_match_the_unscaled_sums_to_the_bit() {
        let x: Vec<f64> = (0..1000)
            .map(|i| ((i * 7919) % 1013) as f64 / 101.3 - 4.0)
            .collect();
        let s = stats_of(&x, 1000);
        assert_eq!(s.rms, crate::rms(&x));
        let mean = x.iter().sum::<f64>() / 1000.0;
        assert_eq!(s.mean, mean);
        let std = (x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / 1000.0).sqrt();
        assert_eq!(s.std, std);
        // Split into blocks whose peaks differ (the scale grows on the way): equal to
        // rounding.
        let t = stats_of(&x, 37);
        assert!((t.rms - s.rms).abs() < 1e-14 * s.rms);
        assert!((t.std - s.std).abs() < 1e-14 * s.std);
        assert!((t.mean - s.mean).abs() < 1e-14);
        assert_eq!(t.count, 1000);
    }

    #[test]
    fn tiny_values_and_empty_channels() {
        let s = stats_of(&[3e-300, -4e-300], 2);
        let want = 5e-300 / 2f64.sqrt();
        assert!(((s.rms - want) / want).abs() < 1e-15, "{}", s.rms);
        let z = stats_of(&[0.0, 0.0], 1);
        assert_eq!((z.mean, z.rms, z.std), (0.0, 0.0, 0.0));
        let e = Stats::new(1).finish()[0];
        assert_eq!((e.count, e.min, e.rms), (0, None, 0.0));
    }
}
