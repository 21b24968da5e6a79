//! Durability metrics: rainflow counting (ASTM E1049-85), Basquin pseudo-damage,
//! damage ratios and level-crossing counts.
//!
//! A durability engineer judges a replicated drive by the fatigue damage its response
//! does, not by its rms: two responses of equal rms but different peaks or cycle
//! content do very different damage. The numbers here are *pseudo*-damage: no S-N
//! curve of a real material, only its slope, so only ratios (response over target,
//! channel by channel) mean something.
//!
//! - [`reversals`] and [`rainflow`] follow ASTM E1049-85 section 5.4.4 (the "rainflow
//!   counting for repeating histories" is *not* used: the residue is counted as half
//!   cycles, section 5.4.4 step 6). The algorithm, its tie-breaking (`X < Y` reads the
//!   next point, so equal ranges close a cycle), its treatment of plateaus and the order
//!   of the cycles are those of `rainflow.extract_cycles` of the Python package
//!   `rainflow` 3.x, cycle for cycle (checked by `tests/rainflow_reference.rs`).
//! - [`pseudo_damage`] is `D = sum_i n_i S_i^m` with `S_i` the cycle's **range**
//!   (peak to valley, in the channel's unit, not the amplitude) and `n_i` its count (1 for
//!   a full cycle, 0.5 for a half), summed in the order the cycles are extracted.
//! - [`level_crossings`] counts up-crossings of a grid of levels ([`LevelGrid`]).

use crate::signals::{by_name_pairs, Signals};
use crate::stats::ratio;
use serde::Serialize;
use std::collections::VecDeque;
use thiserror::Error;

/// The Basquin slopes reported side by side when none are asked for: 3 (welded
/// steel joints), 5 (typical of notched components) and 8 (smooth components).
pub const DEFAULT_SLOPES: [f64; 3] = [3.0, 5.0, 8.0];

/// Number of levels of the default [`LevelGrid`].
pub const DEFAULT_LEVELS: usize = 32;

/// Why a durability metric could not be computed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DurabilityError {
    #[error("sample {index} is not finite ({value}); rainflow counting needs finite samples")]
    NonFinite { index: usize, value: f64 },
    #[error("Basquin slope must lie in (0, {max}], got {0} (S-N curves have slopes of about 3 to 15; a larger one overflows the damage sum)", max = MAX_SLOPE)]
    BadSlope(f64),
    #[error("no Basquin slope was given")]
    NoSlopes,
    #[error("target channel '{0}' is missing from the response (response channels: {1})")]
    MissingChannel(String, String),
    #[error(
        "level grid needs at least one level and a finite range, got {n} levels over [{lo}, {hi}]"
    )]
    BadGrid { n: usize, lo: f64, hi: f64 },
}

/// One rainflow cycle, as `rainflow.extract_cycles` yields it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cycle {
    /// Range `|x1 - x2|` (peak to valley), channel unit.
    pub range: f64,
    /// Mean `(x1 + x2) / 2`, channel unit.
    pub mean: f64,
    /// 1 for a full cycle, 0.5 for a half cycle.
    pub count: f64,
    /// Sample index of the cycle's first reversal.
    pub start: usize,
    /// Sample index of the cycle's second reversal.
    pub end: usize,
}

fn check_finite(x: &[f64]) -> Result<(), DurabilityError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(DurabilityError::NonFinite {
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// The largest Basquin slope accepted: beyond any S-N curve (about 3 to 15), and a
/// slope of 1e6 made `sum n S^m` infinite.
pub const MAX_SLOPE: f64 = 30.0;

/// Refuses a Basquin slope outside (0, [`MAX_SLOPE`]].
pub fn check_slope(m: f64) -> Result<(), DurabilityError> {
    if m > 0.0 && m <= MAX_SLOPE {
        Ok(())
    } else {
        Err(DurabilityError::BadSlope(m))
    }
}

/// The reversal points of `x` as `(index, value)`: the first and last samples, and
/// every sample where the slope changes sign. A plateau counts once, at its last
/// sample's index with its (common) value. Fewer than two samples have no reversals.
///
/// This is `rainflow.reversals` exactly, including its quirks: the slope test is the
/// sign of the product of consecutive differences, and a plateau at the start leaves
/// the first slope zero (so the sample after it is not a reversal).
pub fn reversals(x: &[f64]) -> Result<Vec<(usize, f64)>, DurabilityError> {
    check_finite(x)?;
    Ok(reversals_unchecked(x))
}

fn reversals_unchecked(x: &[f64]) -> Vec<(usize, f64)> {
    if x.len() < 2 {
        return Vec::new();
    }
    let mut out = vec![(0, x[0])];
    let mut cur = x[1];
    let mut d_last = x[1] - x[0];
    // `k` is the index of the sample after `cur`'s position: a reversal at `cur` is
    // reported at `k - 1`, the last sample of a plateau.
    for (k, &next) in x.iter().enumerate().skip(2) {
        if next == cur {
            continue;
        }
        let d_next = next - cur;
        if d_last * d_next < 0.0 {
            out.push((k - 1, cur));
        }
        cur = next;
        d_last = d_next;
    }
    let last = x.len() - 1;
    out.push((last, x[last]));
    out
}

/// Rainflow cycles of `x` (ASTM E1049-85, 5.4.4), half cycles from the start point and
/// the residue, in the order `rainflow.extract_cycles` yields them.
pub fn rainflow(x: &[f64]) -> Result<Vec<Cycle>, DurabilityError> {
    check_finite(x)?;
    Ok(rainflow_of_reversals(&reversals_unchecked(x)))
}

fn cycle(a: (usize, f64), b: (usize, f64), count: f64) -> Cycle {
    Cycle {
        range: (a.1 - b.1).abs(),
        mean: 0.5 * (a.1 + b.1),
        count,
        start: a.0,
        end: b.0,
    }
}

fn rainflow_of_reversals(points_in: &[(usize, f64)]) -> Vec<Cycle> {
    let mut out = Vec::new();
    let mut stack: VecDeque<(usize, f64)> = VecDeque::new();
    for &p in points_in {
        stack.push_back(p);
        while stack.len() >= 3 {
            let n = stack.len();
            let (x1, x2, x3) = (stack[n - 3].1, stack[n - 2].1, stack[n - 1].1);
            let range_x = (x3 - x2).abs();
            let range_y = (x2 - x1).abs();
            if range_x < range_y {
                break;
            }
            if n == 3 {
                // Y holds the starting point: a half cycle, and the start moves on.
                out.push(cycle(stack[0], stack[1], 0.5));
                stack.pop_front();
            } else {
                // Y closes a full cycle: drop its peak and valley.
                out.push(cycle(stack[n - 3], stack[n - 2], 1.0));
                let last = stack.pop_back().expect("n >= 3");
                stack.pop_back();
                stack.pop_back();
                stack.push_back(last);
            }
        }
    }
    // The residue: every remaining range is a half cycle.
    while stack.len() > 1 {
        out.push(cycle(stack[0], stack[1], 0.5));
        stack.pop_front();
    }
    out
}

/// Pseudo-damage `D = sum_i n_i S_i^m` of rainflow cycles, `S_i` the range (channel
/// unit), `n_i` the count, Basquin slope `m`; unit: (channel unit)^m.
pub fn damage_of_cycles(cycles: &[Cycle], slope: f64) -> Result<f64, DurabilityError> {
    check_slope(slope)?;
    Ok(cycles.iter().map(|c| c.count * c.range.powf(slope)).sum())
}

/// Pseudo-damage of the time history `x` for Basquin slope `slope`: the sum over its
/// rainflow cycles of `count * range^slope`.
pub fn pseudo_damage(x: &[f64], slope: f64) -> Result<f64, DurabilityError> {
    check_slope(slope)?;
    damage_of_cycles(&rainflow(x)?, slope)
}

/// Pseudo-damage of `x` for each slope, from one rainflow count.
pub fn pseudo_damages(x: &[f64], slopes: &[f64]) -> Result<Vec<f64>, DurabilityError> {
    let cycles = rainflow(x)?;
    slopes
        .iter()
        .map(|&m| damage_of_cycles(&cycles, m))
        .collect()
}

/// Damage of one channel for one Basquin slope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SlopeDamage {
    /// Basquin slope m.
    pub slope: f64,
    /// Pseudo-damage of the target, (channel unit)^m.
    pub damage_target: f64,
    /// Pseudo-damage of the response, (channel unit)^m.
    pub damage_response: f64,
    /// `damage_response / damage_target`: 1 is a perfect replication in damage; 0 when
    /// both are zero, infinite (JSON `null`) when only the target is.
    pub damage_ratio: f64,
}

/// Damage of one channel for every slope asked for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelDamage {
    /// Channel name (shared by target and response).
    pub channel: String,
    /// One entry per slope, in the order asked for.
    pub slopes: Vec<SlopeDamage>,
}

impl ChannelDamage {
    /// The ratios in slope order.
    pub fn ratios(&self) -> Vec<f64> {
        self.slopes.iter().map(|s| s.damage_ratio).collect()
    }
}

/// Damage of `response` against `target` for one channel's samples and each slope.
pub fn channel_damage(
    channel: &str,
    target: &[f64],
    response: &[f64],
    slopes: &[f64],
) -> Result<ChannelDamage, DurabilityError> {
    if slopes.is_empty() {
        return Err(DurabilityError::NoSlopes);
    }
    let dt = pseudo_damages(target, slopes)?;
    let dr = pseudo_damages(response, slopes)?;
    let slopes = slopes
        .iter()
        .zip(dt.iter().zip(&dr))
        .map(|(&slope, (&t, &r))| SlopeDamage {
            slope,
            damage_target: t,
            damage_response: r,
            damage_ratio: ratio(r, t),
        })
        .collect();
    Ok(ChannelDamage {
        channel: channel.to_string(),
        slopes,
    })
}

/// Damage ratio response/target for every target channel (matched by name in the
/// response, which may carry more channels) and every Basquin slope: the number the
/// engine records per update and a damage-band stop rule tests.
pub fn damage_ratio(
    target: &Signals,
    response: &Signals,
    slopes: &[f64],
) -> Result<Vec<ChannelDamage>, DurabilityError> {
    by_name_pairs(target, response, DurabilityError::MissingChannel, |i, r| {
        let name = &target.names()[i];
        channel_damage(name, target.channel(i), response.channel(r), slopes)
    })
}

/// True when every ratio of every channel lies in `[lo, hi]` (a damage-band stop rule).
pub fn ratios_within(damage: &[ChannelDamage], lo: f64, hi: f64) -> bool {
    damage
        .iter()
        .flat_map(|c| &c.slopes)
        .all(|s| s.damage_ratio >= lo && s.damage_ratio <= hi)
}

/// Levels at which [`level_crossings`] counts, in the channel's unit.
///
/// The default grid of a target/response comparison is [`LevelGrid::spanning`] the
/// target: [`DEFAULT_LEVELS`] levels at the centres of equal bins over the target's
/// `[min, max]`, shared by target and response so their counts compare level by level.
/// Centres, not edges: a level at the extreme would count only the samples that touch
/// it exactly.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelGrid {
    /// Levels in increasing order, channel unit.
    pub levels: Vec<f64>,
}

impl LevelGrid {
    /// `n` levels at the centres of `n` equal bins over `[lo, hi]`.
    pub fn uniform(lo: f64, hi: f64, n: usize) -> Result<Self, DurabilityError> {
        if n == 0 || !lo.is_finite() || !hi.is_finite() || hi < lo {
            return Err(DurabilityError::BadGrid { n, lo, hi });
        }
        let w = (hi - lo) / n as f64;
        Ok(Self {
            levels: (0..n).map(|k| lo + (k as f64 + 0.5) * w).collect(),
        })
    }

    /// `n` levels over the range of `x` (see [`LevelGrid::uniform`]).
    pub fn spanning(x: &[f64], n: usize) -> Result<Self, DurabilityError> {
        check_finite(x)?;
        let lo = x.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Self::uniform(lo, hi, n)
    }
}

/// Up-crossings of each level: the number of consecutive sample pairs with
/// `x[i] < level <= x[i + 1]`.
///
/// ASTM E1049-85 section 4.2 counts up-crossings above a reference level and
/// down-crossings below it; for a history that starts and ends near its reference the
/// two differ by at most one per level, and up-crossings alone need no reference.
pub fn level_crossings(x: &[f64], grid: &LevelGrid) -> Result<Vec<u64>, DurabilityError> {
    check_finite(x)?;
    let mut counts = vec![0u64; grid.levels.len()];
    for w in x.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        // Levels in (a, b]: the grid is sorted, so find its slice by bisection.
        let first = grid.levels.partition_point(|&l| l <= a);
        let end = grid.levels.partition_point(|&l| l <= b);
        for c in &mut counts[first..end] {
            *c += 1;
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tuples(c: &[Cycle]) -> Vec<(f64, f64, f64, usize, usize)> {
        c.iter()
            .map(|c| (c.range, c.mean, c.count, c.start, c.end))
            .collect()
    }

    #[test]
    fn astm_e1049_example() {
        // ASTM E1049-85 figure 6: -2, 1, -3, 5, -1, 3, -4, 4, -2. Expected (table 4):
        // range 3: 0.5; 4: 1.5; 6: 0.5; 8: 1.0; 9: 0.5.
        let x = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0];
        let c = rainflow(&x).unwrap();
        assert_eq!(
            tuples(&c),
            vec![
                (3.0, -0.5, 0.5, 0, 1),
                (4.0, -1.0, 0.5, 1, 2),
                (4.0, 1.0, 1.0, 4, 5),
                (8.0, 1.0, 0.5, 2, 3),
                (9.0, 0.5, 0.5, 3, 6),
                (8.0, 0.0, 0.5, 6, 7),
                (6.0, 1.0, 0.5, 7, 8),
            ]
        );
        let mut by_range = std::collections::BTreeMap::<u64, f64>::new();
        for c in &c {
            *by_range.entry(c.range as u64).or_default() += c.count;
        }
        assert_eq!(
            by_range.into_iter().collect::<Vec<_>>(),
            vec![(3, 0.5), (4, 1.5), (6, 0.5), (8, 1.0), (9, 0.5)]
        );
    }

    #[test]
    fn reversals_skip_plateaus_and_monotone_runs() {
        let x = [0.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 3.0];
        // The plateau at 2 is reported at its last index (4), the one at 1 at 6.
        assert_eq!(
            reversals(&x).unwrap(),
            vec![(0, 0.0), (4, 2.0), (6, 1.0), (7, 3.0)]
        );
        // A flat start leaves the first slope zero: sample 2 is no reversal.
        assert_eq!(
            reversals(&[1.0, 1.0, 2.0, 0.0]).unwrap(),
            vec![(0, 1.0), (2, 2.0), (3, 0.0)]
        );
        assert!(reversals(&[1.0]).unwrap().is_empty());
        assert_eq!(reversals(&[1.0, 1.0]).unwrap(), vec![(0, 1.0), (1, 1.0)]);
        assert!(rainflow(&[]).unwrap().is_empty());
    }

    #[test]
    fn constant_amplitude_is_half_cycles_of_twice_the_amplitude() {
        // Amplitude 2 sampled at its peaks: 0, 2, 0, -2, ... (41 samples, 10 periods).
        // Every range equals the one before (X >= Y), so each closes against the start
        // point: ASTM counts half cycles, 0 -> 2, then 19 of range 4, then -2 -> 0.
        let x: Vec<f64> = (0..=40).map(|i| [0.0, 2.0, 0.0, -2.0][i % 4]).collect();
        let c = rainflow(&x).unwrap();
        assert_eq!(c.len(), 21);
        assert!(c.iter().all(|c| c.count == 0.5));
        assert!(c[1..20].iter().all(|c| c.range == 4.0 && c.mean == 0.0));
        assert_eq!(
            (c[0].range, c[0].mean, c[20].range, c[20].mean),
            (2.0, 1.0, 2.0, -1.0)
        );
        assert_eq!((c[20].start, c[20].end), (39, 40));
        // Damage, slope 3: 0.5 (2^3 + 19 4^3 + 2^3).
        assert_eq!(pseudo_damage(&x, 3.0).unwrap(), 616.0);
        // A closed loop inside a larger one is a full cycle, counted as it closes:
        // 0, 4, 1, 3, -4 gives 1-3 (full), then the residue 0-4 and 4-(-4).
        let c = rainflow(&[0.0, 4.0, 1.0, 3.0, -4.0]).unwrap();
        assert_eq!(
            tuples(&c),
            vec![
                (2.0, 2.0, 1.0, 2, 3),
                (4.0, 2.0, 0.5, 0, 1),
                (8.0, 0.0, 0.5, 1, 4)
            ]
        );
    }

    #[test]
    fn damage_scales_as_the_slope_power_of_the_gain() {
        let x: Vec<f64> = (0..500)
            .map(|i| ((i * 7919) % 1013) as f64 / 1013.0 - 0.5)
            .collect();
        let y: Vec<f64> = x.iter().map(|v| 1.1 * v).collect();
        let d = channel_damage("a", &x, &y, &DEFAULT_SLOPES).unwrap();
        for s in &d.slopes {
            let want = 1.1f64.powf(s.slope);
            assert!((s.damage_ratio - want).abs() < 1e-12 * want, "{s:?}");
        }
        assert!(ratios_within(std::slice::from_ref(&d), 1.0, 3.0));
        assert!(!ratios_within(&[d], 0.8, 1.25));
    }

    #[test]
    fn damage_ratio_matches_channels_by_name_and_refuses_nonsense() {
        let t = Signals::from_channels(10.0, &["Z", "P"], vec![vec![0.0, 1.0, 0.0]; 2]).unwrap();
        let r = Signals::from_channels(
            10.0,
            &["P", "Z"],
            vec![vec![0.0, 2.0, 0.0], vec![0.0, 1.0, 0.0]],
        )
        .unwrap();
        let d = damage_ratio(&t, &r, &[3.0]).unwrap();
        assert_eq!(d[0].channel, "Z");
        assert_eq!(d[0].ratios(), vec![1.0]);
        assert_eq!(d[1].ratios(), vec![8.0]);
        let other = Signals::from_channels(10.0, &["X"], vec![vec![0.0; 3]]).unwrap();
        assert_eq!(
            damage_ratio(&t, &other, &[3.0]).unwrap_err().to_string(),
            "target channel 'Z' is missing from the response (response channels: X)"
        );
        assert_eq!(damage_ratio(&t, &r, &[]), Err(DurabilityError::NoSlopes));
        assert_eq!(
            damage_ratio(&t, &r, &[-1.0]),
            Err(DurabilityError::BadSlope(-1.0))
        );
        for m in [f64::NAN, 0.0, 30.5, 1e6] {
            assert!(check_slope(m).is_err(), "{m}");
        }
        check_slope(MAX_SLOPE).unwrap();
        assert!(matches!(
            rainflow(&[0.0, f64::NAN]),
            Err(DurabilityError::NonFinite { index: 1, value }) if value.is_nan()
        ));
        // Both zero: ratio 0; only the target zero: infinite.
        let z = channel_damage("a", &[0.0; 4], &[0.0; 4], &[3.0]).unwrap();
        assert_eq!(z.ratios(), vec![0.0]);
        let inf = channel_damage("a", &[0.0; 4], &[0.0, 1.0, 0.0, 0.0], &[3.0]).unwrap();
        assert_eq!(inf.ratios(), vec![f64::INFINITY]);
    }

    #[test]
    fn level_crossings_count_up_crossings_on_bin_centres() {
        let g = LevelGrid::uniform(-1.0, 1.0, 4).unwrap();
        assert_eq!(g.levels, vec![-0.75, -0.25, 0.25, 0.75]);
        // Up -1 -> 1 crosses all four; 1 -> -1 none; -1 -> 0 the two lower; 0 -> 0.25
        // touches 0.25 (counted: x[i] < l <= x[i+1]).
        let x = [-1.0, 1.0, -1.0, 0.0, 0.25, -0.5];
        assert_eq!(level_crossings(&x, &g).unwrap(), vec![2, 2, 2, 1]);
        let s = LevelGrid::spanning(&x, 2).unwrap();
        assert_eq!(s.levels, vec![-0.5, 0.5]);
        assert!(LevelGrid::uniform(0.0, 1.0, 0).is_err());
    }
}
