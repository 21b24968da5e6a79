//! The seeded random streams of the virtual rigs: play k of a rig made with seed s
//! draws its noise from ChaCha8 streams of s that only that play uses, so repeated
//! plays differ while a whole session is reproducible from the seed.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The largest play number a virtual rig takes (`twr simulate --play`, `set_plays`):
/// play k draws the noise streams `STREAMS_PER_PLAY k + j`, which must not wrap around
/// (a wrapped play would draw another play's noise). Far beyond any session's count.
pub const MAX_PLAY: u64 = 1 << 60;

/// ChaCha8 stream `stream` of `seed`.
pub(crate) fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// One standard normal draw.
#[inline(always)]
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}
