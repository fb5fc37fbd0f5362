//! Counterbalancing the order of conditions across subjects: a balanced Latin square (Williams
//! design) indexed by the subject's enrolment number, or a random order from a recorded seed.

/// The rows of a balanced Latin square for `n` conditions: every condition once in each row,
/// every position held by each condition equally often, and every ordered pair of conditions
/// adjacent equally often (Williams, 1949). For even `n` that takes `n` rows; for odd `n`, `2n`
/// (the square and its rows reversed).
pub fn balanced_latin_square(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return Vec::new();
    }
    // First row 0, 1, n-1, 2, n-2, ...; row i adds i to each entry.
    let first: Vec<usize> = (0..n)
        .map(|j| match j {
            0 => 0,
            j if j % 2 == 1 => j.div_ceil(2),
            j => n - j / 2,
        })
        .collect();
    let mut rows: Vec<Vec<usize>> = (0..n)
        .map(|i| first.iter().map(|c| (c + i) % n).collect())
        .collect();
    if n % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows
            .iter()
            .map(|r| r.iter().rev().copied().collect())
            .collect();
        rows.extend(mirrored);
    }
    rows
}

/// The order for the subject enrolled `enrolment`-th (from 0): row `enrolment` modulo the
/// square's rows, so each full round of rows is balanced.
pub fn latin_order(n: usize, enrolment: usize) -> Vec<usize> {
    let rows = balanced_latin_square(n);
    rows[enrolment % rows.len()].clone()
}

/// A random order of `n` conditions for the subject enrolled `enrolment`-th, from `seed`: the
/// same seed and enrolment give the same order (Fisher-Yates over SplitMix64).
pub fn random_order(n: usize, seed: u64, enrolment: usize) -> Vec<usize> {
    let mut rng = SplitMix64::new(seed ^ (enrolment as u64).wrapping_mul(0xA076_1D64_78BD_642F));
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.below(i + 1));
    }
    order
}

/// SplitMix64 (Steele, Lea and Flood, 2014): a small, seedable, portable generator, so an order
/// or a bootstrap can be repeated anywhere from its seed alone.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator started at `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform integer in `0..n` (`n > 0`), without modulo bias (Lemire's multiply-shift with
    /// rejection).
    pub fn below(&mut self, n: usize) -> usize {
        let n = n as u64;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(n);
            if (m as u64) >= n.wrapping_neg() % n {
                return (m >> 64) as usize;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each condition once per row, equally often per position, each ordered adjacent pair
    /// equally often.
    fn assert_balanced(rows: &[Vec<usize>], n: usize) {
        let mut position = vec![vec![0; n]; n];
        let mut pairs = vec![vec![0; n]; n];
        for r in rows {
            let mut sorted = r.clone();
            sorted.sort();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "{r:?}");
            for (p, &c) in r.iter().enumerate() {
                position[p][c] += 1;
            }
            for w in r.windows(2) {
                pairs[w[0]][w[1]] += 1;
            }
        }
        let per_position = rows.len() / n;
        assert!(
            position.iter().flatten().all(|&k| k == per_position),
            "{position:?}"
        );
        let per_pair = rows.len() / n;
        for (a, row) in pairs.iter().enumerate() {
            for (b, &k) in row.iter().enumerate() {
                assert_eq!(k, if a == b { 0 } else { per_pair }, "{a}->{b}: {pairs:?}");
            }
        }
    }

    #[test]
    fn latin_squares_are_balanced_for_even_and_odd_counts() {
        for n in 2..=7 {
            let rows = balanced_latin_square(n);
            assert_eq!(rows.len(), if n % 2 == 0 { n } else { 2 * n });
            assert_balanced(&rows, n);
        }
        assert_eq!(balanced_latin_square(4)[0], vec![0, 1, 3, 2]);
        assert_eq!(latin_order(3, 7), balanced_latin_square(3)[1]);
    }

    #[test]
    fn a_seed_gives_one_order_and_the_orders_vary() {
        let a: Vec<Vec<usize>> = (0..20).map(|e| random_order(4, 42, e)).collect();
        let b: Vec<Vec<usize>> = (0..20).map(|e| random_order(4, 42, e)).collect();
        assert_eq!(a, b);
        let mut distinct = a.clone();
        distinct.sort();
        distinct.dedup();
        assert!(distinct.len() > 5, "{distinct:?}");
        assert_ne!(
            a,
            (0..20).map(|e| random_order(4, 43, e)).collect::<Vec<_>>()
        );
    }

    #[test]
    fn below_is_uniform_enough() {
        let mut rng = SplitMix64::new(1);
        let mut counts = [0u32; 3];
        for _ in 0..30_000 {
            counts[rng.below(3)] += 1;
        }
        // Each within 5 standard deviations (sqrt(30000 * 2/9) = 81.6) of 10 000.
        assert!(
            counts.iter().all(|&c| (c as i64 - 10_000).abs() < 410),
            "{counts:?}"
        );
    }
}
