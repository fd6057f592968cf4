//! Counter-based randomness: every draw is a pure function of (seed, episode, frame, purpose,
//! counter), so results never depend on thread order or on how many draws other code made.

/// A stream of random numbers for one (seed, episode, frame, purpose) key.
#[derive(Debug, Clone)]
pub struct KeyedRng {
    key: u64,
    counter: u64,
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a over the UTF-8 bytes: fixed and platform-independent (std's hashers are not
/// guaranteed stable across releases).
fn stable_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

impl KeyedRng {
    pub fn new(seed: u64, episode_id: &str, frame_idx: u32, purpose: &str) -> Self {
        let mut key = splitmix64(seed);
        key = splitmix64(key ^ stable_hash(episode_id));
        key = splitmix64(key ^ u64::from(frame_idx));
        key = splitmix64(key ^ stable_hash(purpose));
        Self { key, counter: 0 }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.counter += 1;
        splitmix64(self.key ^ splitmix64(self.counter))
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_f64() * n as f64) as usize % n.max(1)
    }

    /// Fisher-Yates shuffle.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i + 1);
            items.swap(i, j);
        }
    }

    pub fn choose<'a, T>(&mut self, items: &'a [T]) -> Option<&'a T> {
        if items.is_empty() {
            None
        } else {
            Some(&items[self.below(items.len())])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_depend_only_on_the_key() {
        let a: Vec<u64> = (0..5)
            .map({
                let mut r = KeyedRng::new(7, "ep1", 3, "family");
                move |_| r.next_u64()
            })
            .collect();
        let mut r = KeyedRng::new(7, "ep1", 3, "family");
        let b: Vec<u64> = (0..5).map(|_| r.next_u64()).collect();
        assert_eq!(a, b);
        assert_ne!(KeyedRng::new(7, "ep1", 3, "order").next_u64(), a[0]);
        assert_ne!(KeyedRng::new(8, "ep1", 3, "family").next_u64(), a[0]);
        assert_ne!(KeyedRng::new(7, "ep1", 4, "family").next_u64(), a[0]);
        // A pinned value: changing the generator changes every dataset, so it must be deliberate.
        assert_eq!(stable_hash("a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn uniform_is_roughly_uniform() {
        let mut r = KeyedRng::new(1, "e", 0, "u");
        let mut bins = [0u32; 10];
        for _ in 0..10_000 {
            let x = r.next_f64();
            assert!((0.0..1.0).contains(&x));
            bins[(x * 10.0) as usize] += 1;
        }
        assert!(bins.iter().all(|&b| (850..1150).contains(&b)), "{bins:?}");
    }
}
