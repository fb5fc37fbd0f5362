//! The one seeded generator of the simulation and its tests: xorshift64* (Vigna, "An experimental
//! exploration of Marsaglia's xorshift generators, scrambled"), so that a noisy wire, a lossy fake
//! link or a fuzz run repeats exactly from its seed, with no allocation and no dependency.

/// A seeded xorshift64* generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeededRng(u64);

impl Default for SeededRng {
    /// Seeded with the golden ratio's bits, a conventional arbitrary seed.
    fn default() -> Self {
        SeededRng::new(0x9E37_79B9_7F4A_7C15)
    }
}

impl SeededRng {
    /// The generator of `seed` (a zero seed, which xorshift cannot leave, is made odd).
    pub const fn new(seed: u64) -> Self {
        SeededRng(seed | 1)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// A uniform draw in `[0, 1)`, from the top 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A uniform index below `n` (`n` > 0; the modulo's bias is below 2^-40 for any `n` a test
    /// uses).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sequence_is_xorshift64_star_and_repeats_from_its_seed() {
        // The published recurrence, step by step.
        let mut r = SeededRng::new(1);
        let mut s: u64 = 1;
        for _ in 0..1000 {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            assert_eq!(r.next_u64(), s.wrapping_mul(0x2545_F491_4F6C_DD1D));
        }
        // Its first output from seed 1, computed apart (in Python, modulo 2^64).
        assert_eq!(SeededRng::new(1).next_u64(), 0x47E4_CE4B_896C_DD1D);
        let (mut a, mut b) = (SeededRng::new(42), SeededRng::new(42));
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()));
        assert_eq!(SeededRng::new(0), SeededRng::new(1));
    }

    #[test]
    fn draws_fill_their_ranges_evenly() {
        let mut r = SeededRng::new(7);
        let n = 100_000;
        let mut counts = [0u32; 10];
        let mut sum = 0.0;
        for _ in 0..n {
            let u = r.unit();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            counts[r.below(10)] += 1;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.005, "{}", sum / n as f64);
        // Each of 10 bins within 5 standard deviations of n/10.
        let sd = (n as f64 * 0.1 * 0.9).sqrt();
        for c in counts {
            assert!(
                (f64::from(c) - n as f64 / 10.0).abs() < 5.0 * sd,
                "{counts:?}"
            );
        }
    }
}
