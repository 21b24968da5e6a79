//! Real FFT plans made once per length and process, shared by every caller.
//!
//! The engine's steps, the spectra, the framed inverse and the record filters all ask
//! for plans of the same few lengths over and over (an update: the kernel's block, the
//! framed convolution's size, the Welch block); planning costs twiddle tables and, for
//! the mixed-radix lengths, a search. The cache keeps the most recently used lengths
//! (bounded, since whole-record filters see arbitrary lengths whose plans hold memory
//! proportional to the length). A plan is deterministic in its length, so a cached plan
//! gives the same bits as a fresh one.

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use std::sync::{Arc, Mutex, OnceLock};

/// How many lengths each direction keeps.
const CAPACITY: usize = 16;

/// A bounded most-recently-used list of plans by length.
struct Cache<T: ?Sized> {
    plans: Vec<(usize, Arc<T>)>,
}

impl<T: ?Sized> Cache<T> {
    fn get_or_make(&mut self, n: usize, make: impl FnOnce() -> Arc<T>) -> Arc<T> {
        if let Some(i) = self.plans.iter().position(|(len, _)| *len == n) {
            let entry = self.plans.remove(i);
            let plan = Arc::clone(&entry.1);
            self.plans.push(entry);
            return plan;
        }
        if self.plans.len() == CAPACITY {
            self.plans.remove(0);
        }
        let plan = make();
        self.plans.push((n, Arc::clone(&plan)));
        plan
    }
}

type Forward = dyn RealToComplex<f64>;
type Inverse = dyn ComplexToReal<f64>;

fn forwards() -> &'static Mutex<Cache<Forward>> {
    static C: OnceLock<Mutex<Cache<Forward>>> = OnceLock::new();
    C.get_or_init(|| Mutex::new(Cache { plans: Vec::new() }))
}

fn inverses() -> &'static Mutex<Cache<Inverse>> {
    static C: OnceLock<Mutex<Cache<Inverse>>> = OnceLock::new();
    C.get_or_init(|| Mutex::new(Cache { plans: Vec::new() }))
}

/// The forward real FFT of length `n` (`n >= 1`).
pub fn forward(n: usize) -> Arc<Forward> {
    // A poisoned lock only means another thread panicked while holding it; the list of
    // plans is still whole.
    let mut c = forwards().lock().unwrap_or_else(|e| e.into_inner());
    c.get_or_make(n, || RealFftPlanner::<f64>::new().plan_fft_forward(n))
}

/// The inverse real FFT of length `n` (`n >= 1`; unnormalised, like realfft's).
pub fn inverse(n: usize) -> Arc<Inverse> {
    let mut c = inverses().lock().unwrap_or_else(|e| e.into_inner());
    c.get_or_make(n, || RealFftPlanner::<f64>::new().plan_fft_inverse(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cached_plan_is_the_same_plan_and_gives_a_fresh_plans_bits() {
        let a = forward(1000);
        let b = forward(1000);
        assert!(Arc::ptr_eq(&a, &b));
        let x: Vec<f64> = (0..1000)
            .map(|i| ((i * 7919) % 113) as f64 - 56.0)
            .collect();
        let fresh = RealFftPlanner::<f64>::new().plan_fft_forward(1000);
        let (mut x1, mut x2) = (x.clone(), x);
        let (mut s1, mut s2) = (a.make_output_vec(), fresh.make_output_vec());
        a.process(&mut x1, &mut s1).unwrap();
        fresh.process(&mut x2, &mut s2).unwrap();
        assert_eq!(s1, s2);
    }

    #[test]
    fn the_cache_stays_bounded_and_keeps_the_recent_lengths() {
        let mut c: Cache<usize> = Cache { plans: Vec::new() };
        for n in 0..40 {
            c.get_or_make(n, || Arc::new(n));
        }
        assert_eq!(c.plans.len(), CAPACITY);
        // Touching the oldest kept length makes it the newest.
        let oldest = c.plans[0].0;
        let mut made = false;
        c.get_or_make(oldest, || {
            made = true;
            Arc::new(0)
        });
        assert!(!made);
        assert_eq!(c.plans.last().unwrap().0, oldest);
    }
}
