//! What the unit tests of several modules share (compiled for tests only).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// `n` samples of seeded standard normal noise: ChaCha8 from `seed`, the stream the
/// FRF and spectra tests draw their records from.
pub(crate) fn normal_noise(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
}
