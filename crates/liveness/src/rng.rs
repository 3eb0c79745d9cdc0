//! SplitMix64 (Steele, Lea and Flood 2014), the generator `ds-learn` uses: tiny and fully
//! specified, so that a seed gives the same scenes on every platform and dependency version.

/// The generator state.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The generator of one item of a stream: `seed`, then each of `path` mixed in turn, so that
    /// (seed, family, scene) gives one scene independently of every other.
    pub fn for_item(seed: u64, path: &[u64]) -> Self {
        let mut state = SplitMix64::new(seed);
        for p in path {
            let mixed = state.next_u64() ^ p.wrapping_mul(0xD6E8_FEB8_6659_FD93);
            state = SplitMix64::new(mixed);
        }
        state
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [low, high).
    pub fn range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Uniform over the integers low..=high (low <= high).
    pub fn integer(&mut self, low: u32, high: u32) -> u32 {
        let span = u64::from(high - low) + 1;
        // The multiply-shift map of 64 random bits onto [0, span): unbiased to 2^-32 for span
        // below 2^32.
        low + ((u128::from(self.next_u64()) * u128::from(span)) >> 64) as u32
    }

    /// A fair coin.
    pub fn coin(&mut self) -> bool {
        self.next_u64() >> 63 == 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first outputs of SplitMix64 from seed 1234567, computed independently from the
    /// algorithm's definition (Python integers).
    #[test]
    fn matches_the_reference_sequence() {
        let mut r = SplitMix64::new(1234567);
        let first: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        assert_eq!(
            first,
            vec![
                6457827717110365317,
                3203168211198807973,
                9817491932198370423
            ]
        );
    }

    #[test]
    fn ranges_stay_in_bounds_and_items_differ() {
        let mut r = SplitMix64::new(9);
        for _ in 0..10_000 {
            let x = r.range(-3.0, 3.0);
            assert!((-3.0..3.0).contains(&x));
            let k = r.integer(1, 5);
            assert!((1..=5).contains(&k));
        }
        let mut counts = [0usize; 5];
        for _ in 0..50_000 {
            counts[(r.integer(1, 5) - 1) as usize] += 1;
        }
        assert!(
            counts.iter().all(|c| (9_000..11_000).contains(c)),
            "{counts:?}"
        );
        let a = SplitMix64::for_item(1, &[2, 3]).next_u64();
        let b = SplitMix64::for_item(1, &[2, 4]).next_u64();
        let c = SplitMix64::for_item(1, &[3, 3]).next_u64();
        assert!(a != b && a != c && b != c);
        assert_eq!(a, SplitMix64::for_item(1, &[2, 3]).next_u64());
    }
}
