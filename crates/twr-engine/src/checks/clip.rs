//! Clipped, dead and given-back channels: checks of a response's samples alone.

use twr_core::Signals;

use crate::checks::{Rejected, Rejection};

/// The longest run of consecutive samples exactly at the largest |value| (same sign):
/// `(run, first sample of the run, the largest |value|)`.
pub fn flat_top(x: &[f64]) -> (usize, usize, f64) {
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let (mut best, mut at, mut run) = (0usize, 0usize, 0usize);
    let mut sign = 0.0;
    for (i, &v) in x.iter().enumerate() {
        if peak > 0.0 && v.abs() == peak && (run == 0 || v == sign) {
            run += 1;
            sign = v;
        } else if peak > 0.0 && v.abs() == peak {
            run = 1;
            sign = v;
        } else {
            run = 0;
        }
        if run > best {
            best = run;
            at = i + 1 - run;
        }
    }
    (best, at, peak)
}

/// Rejects a dead channel `c` (in `unit`): every sample the same value (all zero, or a
/// disconnected transducer's constant), which no response to a played drive is.
pub fn judge_dead_channel(c: &str, unit: &str, x: &[f64]) -> Result<(), Rejection> {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if !x.is_empty() && lo == hi {
        return Err(Rejection::new(
            Rejected::DeadChannel,
            format!(
                "dead channel: '{c}' is {lo:e} {unit} at every one of its {} samples; check the transducer and the recorder channel",
                x.len()
            ),
        ));
    }
    Ok(())
}

/// Rejects a response whose channels of the drive's names hold exactly the drive: the
/// drive file given as its own response.
pub fn judge_drive_given_back(resp: &Signals, drive: &Signals) -> Result<(), Rejection> {
    let same: Vec<&String> = drive
        .names()
        .iter()
        .enumerate()
        .filter(|(i, n)| {
            resp.index_of(n)
                .is_some_and(|j| resp.channel(j) == drive.channel(*i))
        })
        .map(|(_, n)| n)
        .collect();
    if !same.is_empty() && same.len() == drive.n_channels() {
        return Err(Rejection::new(
            Rejected::DriveGivenBack,
            format!(
                "channels {} hold exactly the drive they should answer: it is the drive file, not a recorded response",
                same.iter().map(|n| format!("'{n}'")).collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::flat_top;

    #[test]
    fn flat_tops_are_found_only_at_the_peak() {
        let x = [0.0, 1.0, 2.0, 2.0, 2.0, 1.0, -2.0, -2.0];
        assert_eq!(flat_top(&x), (3, 2, 2.0));
        let y = [0.0, 1.0, 1.0, 1.0, 3.0];
        assert_eq!(flat_top(&y).0, 1);
        assert_eq!(flat_top(&[0.0; 4]).0, 0);
    }
}
