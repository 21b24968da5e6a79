//! A cache of deterministic intermediates shared by cases (e.g. one calibration per
//! condition), safe under rayon: the value is computed outside the lock, so a worker
//! that steals another case while computing never waits on itself. Two workers may
//! compute the same value at once; it is deterministic, so either copy is the same.

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};

/// Values by key, each computed at most once per worker that misses it.
#[derive(Debug)]
pub struct Memo<K, V> {
    map: Mutex<HashMap<K, Arc<V>>>,
}

impl<K: Eq + Hash + Clone, V> Default for Memo<K, V> {
    fn default() -> Self {
        Self {
            map: Mutex::new(HashMap::new()),
        }
    }
}

impl<K: Eq + Hash + Clone, V> Memo<K, V> {
    /// The value of `key`, computed by `f` when absent.
    pub fn get_or_try<E>(&self, key: &K, f: impl FnOnce() -> Result<V, E>) -> Result<Arc<V>, E> {
        if let Some(v) = self.lock().get(key) {
            return Ok(Arc::clone(v));
        }
        let v = Arc::new(f()?);
        Ok(Arc::clone(self.lock().entry(key.clone()).or_insert(v)))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<K, Arc<V>>> {
        // A panic in another worker cannot leave the map half-updated (one insert).
        self.map.lock().unwrap_or_else(|p| p.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn computes_once_per_key_sequentially_and_agrees_in_parallel() {
        let m: Memo<u32, u64> = Memo::default();
        let calls = AtomicUsize::new(0);
        let f = |k: u32| {
            calls.fetch_add(1, Ordering::SeqCst);
            Ok::<u64, ()>(u64::from(k) * 10)
        };
        assert_eq!(*m.get_or_try(&3, || f(3)).unwrap(), 30);
        assert_eq!(*m.get_or_try(&3, || f(3)).unwrap(), 30);
        assert_eq!(calls.load(Ordering::SeqCst), 1);
        let got: Vec<u64> = (0..64u32)
            .into_par_iter()
            .map(|i| *m.get_or_try(&(i % 4), || f(i % 4)).unwrap())
            .collect();
        for (i, g) in got.iter().enumerate() {
            assert_eq!(*g, (i as u64 % 4) * 10);
        }
        assert_eq!(
            m.get_or_try(&9, || Err::<u64, &str>("no")).unwrap_err(),
            "no"
        );
    }
}
