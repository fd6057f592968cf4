//! Counter-based randomness: every stream is a pure function of (seed, scene, episode, purpose),
//! and draw `i` of a stream is a pure function of its key and `i`, so nothing depends on thread
//! order or on how many draws other code made. Never `thread_rng`, never the clock.

/// What a stream is used for; part of the key so that two uses never share draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Purpose {
    FloorPlan = 1,
    Furniture = 2,
    StartGoal = 3,
    Language = 5,
    Viewpoints = 7,
    CarveRooms = 8,
    CarveFurniture = 9,
    RegionNames = 10,
    Bench = 11,
}

/// splitmix64's output function: a bijective 64-bit mixer.
pub(crate) fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// FNV-1a of a string: stable across platforms and Rust releases (std's hashers are not), used
/// to key streams by scan names and real episode ids.
pub(crate) fn key_of_str(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

/// One random stream.
#[derive(Debug, Clone)]
pub(crate) struct KeyedRng {
    key: u64,
    counter: u64,
}

impl KeyedRng {
    pub(crate) fn new(seed: u64, scene: u64, episode: u64, purpose: Purpose) -> Self {
        let mut key = mix64(seed);
        key = mix64(key ^ mix64(scene.wrapping_add(1)));
        key = mix64(key ^ mix64(episode.wrapping_add(2)));
        key = mix64(key ^ (purpose as u64));
        Self { key, counter: 0 }
    }

    /// A derived stream, e.g. one per attempt or per item, without consuming draws of `self`.
    pub(crate) fn child(&self, index: u64) -> Self {
        Self { key: mix64(self.key ^ mix64(index.wrapping_add(0x5851_f42d_4c95_7f2d))), counter: 0 }
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.counter = self.counter.wrapping_add(1);
        mix64(self.key ^ self.counter.wrapping_mul(0x9e37_79b9_7f4a_7c15))
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    pub(crate) fn range_f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform in 0..n (n > 0); the tiny modulo bias is irrelevant here.
    pub(crate) fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            return 0;
        }
        (self.next_u64() % n as u64) as usize
    }

    /// Uniform integer in lo..=hi.
    pub(crate) fn range_usize(&mut self, lo: usize, hi: usize) -> usize {
        lo + self.below(hi.saturating_sub(lo) + 1)
    }

    pub(crate) fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    pub(crate) fn pick<'a, T>(&mut self, items: &'a [T]) -> Option<&'a T> {
        if items.is_empty() {
            None
        } else {
            Some(&items[self.below(items.len())])
        }
    }

    /// Fisher-Yates.
    pub(crate) fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.below(i + 1);
            items.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_pure_functions_of_their_key() {
        let a: Vec<u64> = {
            let mut r = KeyedRng::new(7, 1, 2, Purpose::StartGoal);
            (0..5).map(|_| r.next_u64()).collect()
        };
        let mut r = KeyedRng::new(7, 1, 2, Purpose::StartGoal);
        let b: Vec<u64> = (0..5).map(|_| r.next_u64()).collect();
        assert_eq!(a, b);
        let mut other = KeyedRng::new(7, 1, 2, Purpose::Language);
        assert_ne!(a[0], other.next_u64());
        let mut other_seed = KeyedRng::new(8, 1, 2, Purpose::StartGoal);
        assert_ne!(a[0], other_seed.next_u64());
        let mut r = KeyedRng::new(7, 1, 2, Purpose::StartGoal);
        assert!((0..1000).map(|_| r.uniform()).all(|u| (0.0..1.0).contains(&u)));
        assert_eq!(key_of_str("abc"), key_of_str("abc"));
        assert_ne!(key_of_str("abc"), key_of_str("abd"));
    }
}
