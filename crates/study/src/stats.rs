//! The statistics of a within-subject rating study: means with Student t intervals, a
//! proportion's Wilson interval, the Wilcoxon signed-rank test with its matched-pairs
//! rank-biserial effect size, and Spearman's rank correlation. Each follows the textbook
//! definition that `scipy.stats` implements (docs/design.md, *User study*), so that the summary
//! can be checked against it.

use serde::Serialize;

/// The 97.5 % point of the standard normal distribution: the z of every 95 % interval here.
pub const Z_975: f64 = 1.959_963_984_540_054;

/// A mean with its two-sided 95 % Student t interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanCi {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator); NaN below two values.
    pub sd: f64,
    /// Lower end of the interval; NaN below two values.
    pub lo: f64,
    /// Upper end of the interval; NaN below two values.
    pub hi: f64,
}

/// The mean of `xs` and its 95 % t interval, `mean -/+ t(0.975, n-1) sd / sqrt(n)`.
pub fn mean_ci(xs: &[f64]) -> MeanCi {
    let n = xs.len();
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return MeanCi {
            n,
            mean,
            sd: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let sd = var.sqrt();
    let half = t_quantile(0.975, (n - 1) as f64) * sd / (n as f64).sqrt();
    MeanCi {
        n,
        mean,
        sd,
        lo: mean - half,
        hi: mean + half,
    }
}

/// The percentile bootstrap 95 % interval of the mean of `xs` over `resamples` resamples drawn
/// with a seeded generator (the same seed, the same interval): the option for ratings, whose
/// bounded, discrete scale a t interval may overshoot.
pub fn bootstrap_mean_ci(xs: &[f64], resamples: usize, seed: u64) -> (f64, f64) {
    let n = xs.len();
    if n == 0 || resamples == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = crate::order::SplitMix64::new(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| xs[rng.below(n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * resamples as f64) as usize).min(resamples - 1)];
    (at(0.025), at(0.975))
}

/// The standard normal distribution function.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// The regularized incomplete beta function I_x(a, b), by its continued fraction (modified
/// Lentz), taken on the side where it converges fast.
pub fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front =
        libm::lgamma(a + b) - libm::lgamma(a) - libm::lgamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_fraction(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_fraction(b, a, 1.0 - x) / b
    }
}

fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    d = 1.0 / if d.abs() < TINY { TINY } else { d };
    let mut h = d;
    for m in 1..500 {
        let m = f64::from(m);
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < TINY { TINY } else { d };
            c = 1.0 + num / c;
            if c.abs() < TINY {
                c = TINY;
            }
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// Student's t distribution function with `df` degrees of freedom.
pub fn t_cdf(t: f64, df: f64) -> f64 {
    let tail = 0.5 * beta_inc(df / 2.0, 0.5, df / (df + t * t));
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The `p` quantile of Student's t with `df` degrees of freedom (`p` in (0.5, 1)), by bisection
/// on the distribution function to the last bits.
pub fn t_quantile(p: f64, df: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while t_cdf(hi, df) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A proportion `k / n` with its 95 % Wilson score interval (no continuity correction).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Proportion {
    /// Successes.
    pub k: usize,
    /// Trials.
    pub n: usize,
    /// `k / n`.
    pub share: f64,
    /// Lower end of the Wilson interval.
    pub lo: f64,
    /// Upper end of the Wilson interval.
    pub hi: f64,
}

/// `k` of `n` with its Wilson interval: centre `(p + z²/2n) / (1 + z²/n)`, half-width
/// `z / (1 + z²/n) * sqrt(p(1-p)/n + z²/4n²)`.
pub fn wilson(k: usize, n: usize) -> Proportion {
    if n == 0 {
        return Proportion {
            k,
            n,
            share: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let nf = n as f64;
    let p = k as f64 / nf;
    let z2 = Z_975 * Z_975;
    let denom = 1.0 + z2 / nf;
    let centre = (p + z2 / (2.0 * nf)) / denom;
    let half = Z_975 / denom * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    Proportion {
        k,
        n,
        share: p,
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    }
}

/// How close (relative to the larger magnitude) two values must be to count as tied, and a
/// difference as zero.
///
/// The study's values are means of integer ratings, so two that are equal in exact arithmetic
/// may differ in their last bits by the order of the sums (2/3 comes out as 0.6666666666666665,
/// ...667 or ...670); two that differ in exact arithmetic differ by at least `1 / (n1 n2)` for
/// means over `n1` and `n2` ratings, many orders of magnitude above this tolerance for any
/// session's counts.
pub const TIE_RTOL: f64 = 1e-9;

/// Whether `a` and `b` are the same value to [`TIE_RTOL`].
pub fn tied(a: f64, b: f64) -> bool {
    (a - b).abs() <= TIE_RTOL * a.abs().max(b.abs())
}

/// The ranks of `xs` from 1, ties (equal to [`TIE_RTOL`]) given the mean of the ranks they span.
pub fn midranks(xs: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..xs.len()).collect();
    idx.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut ranks = vec![0.0; xs.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && tied(xs[idx[j + 1]], xs[idx[i]]) {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            ranks[k] = r;
        }
        i = j + 1;
    }
    ranks
}

/// How a Wilcoxon p-value was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PMethod {
    /// From the distribution of W+ over every sign pattern of the actual ranks (ties included).
    Exact,
    /// From the normal approximation with the tie-corrected variance, no continuity correction.
    Normal,
}

/// Up to this many non-zero differences the Wilcoxon p-value is exact.
pub const EXACT_MAX: usize = 25;

/// The Wilcoxon signed-rank test of paired samples `x`, `y`, two-sided.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// Pairs given.
    pub pairs: usize,
    /// Non-zero differences, the pairs the test uses (zero differences are dropped).
    pub n: usize,
    /// Sum of the ranks of the positive differences `x - y`.
    pub w_plus: f64,
    /// Sum of the ranks of the negative differences.
    pub w_minus: f64,
    /// `min(W+, W-)`, the statistic of the two-sided test.
    pub statistic: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// How `p` was found.
    pub method: PMethod,
    /// The normal deviate of W+ (tie-corrected), given whichever method found `p`.
    pub z: f64,
    /// Matched-pairs rank-biserial correlation `(W+ - W-) / (W+ + W-)`: +1 when every
    /// non-zero difference favours `x`.
    pub rank_biserial: f64,
}

/// The Wilcoxon signed-rank test of `x` against `y` (paired, same length): zero differences
/// dropped, tied absolute differences mid-ranked (both to [`TIE_RTOL`]: equal values reached by
/// different sums are equal), the exact p for at most [`EXACT_MAX`] non-zero differences and
/// the tie-corrected normal approximation above. `None` without a non-zero difference.
pub fn wilcoxon(x: &[f64], y: &[f64]) -> Option<Wilcoxon> {
    assert_eq!(x.len(), y.len(), "paired samples of different lengths");
    let d: Vec<f64> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| !tied(**a, **b))
        .map(|(a, b)| a - b)
        .collect();
    let n = d.len();
    if n == 0 {
        return None;
    }
    let abs: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let ranks = midranks(&abs);
    let w_plus: f64 = ranks
        .iter()
        .zip(&d)
        .filter(|(_, d)| **d > 0.0)
        .map(|(r, _)| r)
        .sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let w_minus = total - w_plus;
    let nf = n as f64;
    let ties: f64 = tie_sizes(&abs).iter().map(|&t| t * t * t - t).sum();
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties / 48.0;
    let z = if var > 0.0 {
        (w_plus - total / 2.0) / var.sqrt()
    } else {
        0.0
    };
    let (p, method) = if n <= EXACT_MAX {
        (exact_p(&ranks, w_plus), PMethod::Exact)
    } else {
        (
            (2.0 * (1.0 - normal_cdf(z.abs()))).min(1.0),
            PMethod::Normal,
        )
    };
    Some(Wilcoxon {
        pairs: x.len(),
        n,
        w_plus,
        w_minus,
        statistic: w_plus.min(w_minus),
        p,
        method,
        z,
        rank_biserial: (w_plus - w_minus) / total,
    })
}

/// The sizes of the groups of equal values (to [`TIE_RTOL`]) in `xs`.
fn tie_sizes(xs: &[f64]) -> Vec<f64> {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    let mut out = Vec::new();
    let mut i = 0;
    while i < s.len() {
        let j = s[i..].iter().take_while(|v| tied(**v, s[i])).count();
        out.push(j as f64);
        i += j;
    }
    out
}

/// Two-sided `2 min(P(W+ <= w), P(W+ >= w))` (at most 1) under the null, where each rank's sign
/// is + or - with probability 1/2. Mid-ranks are multiples of 1/2, so the distribution is
/// counted over doubled ranks, exactly, with ties as they are.
fn exact_p(ranks: &[f64], w_plus: f64) -> f64 {
    let doubled: Vec<usize> = ranks.iter().map(|r| (2.0 * r).round() as usize).collect();
    let max: usize = doubled.iter().sum();
    let mut counts = vec![0u64; max + 1];
    counts[0] = 1;
    let mut reach = 0;
    for &r in &doubled {
        for s in (0..=reach).rev() {
            if counts[s] > 0 {
                counts[s + r] += counts[s];
            }
        }
        reach += r;
    }
    let w = (2.0 * w_plus).round() as usize;
    let all = 2f64.powi(ranks.len() as i32);
    let le: u64 = counts[..=w].iter().sum();
    let ge: u64 = counts[w..].iter().sum();
    (2.0 * le.min(ge) as f64 / all).min(1.0)
}

/// Spearman's rank correlation of paired `x`, `y`: Pearson's correlation of their mid-ranks.
/// NaN below three pairs or when either is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    assert_eq!(x.len(), y.len(), "paired samples of different lengths");
    if x.len() < 3 {
        return f64::NAN;
    }
    pearson(&midranks(x), &midranks(y))
}

/// Pearson's correlation coefficient; NaN when either sample is constant.
pub fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let mut sxy = 0.0;
    let mut sxx = 0.0;
    let mut syy = 0.0;
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    if sxx == 0.0 || syy == 0.0 {
        f64::NAN
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn t_quantiles_are_the_table_values() {
        // Student's t table, two-sided 95 %.
        for (df, t) in [
            (1.0, 12.706_204_736),
            (2.0, 4.302_652_730),
            (5.0, 2.570_581_836),
            (10.0, 2.228_138_852),
            (29.0, 2.045_229_642),
        ] {
            close(t_quantile(0.975, df), t, 1e-8);
        }
        // df = 1 is the Cauchy distribution: F(t) = 1/2 + atan(t)/pi.
        for t in [-3.0, -0.5, 0.0, 0.7, 10.0] {
            close(
                t_cdf(t, 1.0),
                0.5 + f64::atan(t) / std::f64::consts::PI,
                1e-13,
            );
        }
        // df = 2: F(t) = 1/2 + t / (2 sqrt(2 + t²)).
        for t in [-2.0, 0.3, 4.0] {
            close(t_cdf(t, 2.0), 0.5 + t / (2.0 * (2.0 + t * t).sqrt()), 1e-13);
        }
    }

    #[test]
    fn a_mean_interval_is_mean_plus_minus_t_sem() {
        let xs = [2.0, 4.0, 4.0, 5.0];
        let m = mean_ci(&xs);
        close(m.mean, 3.75, 1e-15);
        // sd² = (3.0625 + 0.0625 * 2 + 1.5625) / 3 = 1.583.. .
        close(m.sd, (4.75_f64 / 3.0).sqrt(), 1e-14);
        let half = 3.182_446_305_284 * m.sd / 2.0;
        close(m.lo, 3.75 - half, 1e-9);
        close(m.hi, 3.75 + half, 1e-9);
        assert!(mean_ci(&[3.0]).lo.is_nan());
    }

    /// The percentile bootstrap, computed here the textbook way with the same seeded generator:
    /// resample with replacement, sort the means, take the 2.5 % and 97.5 % points.
    #[test]
    fn the_bootstrap_is_the_percentile_interval_of_the_resampled_means() {
        let xs = [1.3, 2.1, 2.2, 3.7, 4.05, 4.9, 5.0, 4.6];
        let (resamples, seed) = (2000, 9);
        let mut rng = crate::order::SplitMix64::new(seed);
        let mut means: Vec<f64> = (0..resamples)
            .map(|_| {
                let mut sum = 0.0;
                for _ in 0..xs.len() {
                    sum += xs[rng.below(xs.len())];
                }
                sum / xs.len() as f64
            })
            .collect();
        means.sort_by(f64::total_cmp);
        let expected = (means[50], means[1950]);
        assert_eq!(bootstrap_mean_ci(&xs, resamples, seed), expected);
        assert_ne!(
            bootstrap_mean_ci(&xs, resamples, seed + 1),
            expected,
            "another seed, other resamples"
        );
        // A constant sample resamples to itself.
        assert_eq!(bootstrap_mean_ci(&[4.0; 5], 100, 1), (4.0, 4.0));
    }

    /// Its coverage on simulated data: the interval of the mean of 40 ratings drawn uniformly
    /// from 1-5 (true mean 3) contains 3 in about 95 % of 400 simulated studies.
    #[test]
    fn the_bootstrap_interval_covers_the_true_mean_about_95_percent_of_the_time() {
        let mut draw = crate::order::SplitMix64::new(77);
        let trials = 400;
        let covered = (0..trials)
            .filter(|&t| {
                let xs: Vec<f64> = (0..40).map(|_| (draw.below(5) + 1) as f64).collect();
                let (lo, hi) = bootstrap_mean_ci(&xs, 1000, t);
                lo <= 3.0 && 3.0 <= hi
            })
            .count();
        // Binomial(400, 0.95): sd 4.4; the percentile bootstrap undercovers a little at n = 40.
        assert!((360..=395).contains(&covered), "{covered} of {trials}");
    }

    #[test]
    fn wilson_matches_its_closed_form_and_the_textbook_case() {
        // 0 of n: the interval is [0, z²/(n + z²)].
        let p = wilson(0, 10);
        close(p.lo, 0.0, 1e-15);
        close(p.hi, Z_975 * Z_975 / (10.0 + Z_975 * Z_975), 1e-15);
        // k = n/2: symmetric about 1/2.
        let p = wilson(5, 10);
        close(p.lo + p.hi, 1.0, 1e-15);
        // Newcombe (1998), 81 of 263: 0.2553 to 0.3662.
        let p = wilson(81, 263);
        close(p.lo, 0.2553, 5e-5);
        close(p.hi, 0.3662, 5e-5);
    }

    #[test]
    fn midranks_share_ties() {
        assert_eq!(midranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
    }

    #[test]
    fn wilcoxon_exact_without_ties_is_the_table_distribution() {
        // Every difference positive: W+ = n(n+1)/2 and p = 2 / 2^n.
        let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let y = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let w = wilcoxon(&x, &y).unwrap();
        assert_eq!((w.n, w.w_plus, w.w_minus, w.statistic), (6, 21.0, 0.0, 0.0));
        close(w.p, 2.0 / 64.0, 1e-15);
        assert_eq!(w.rank_biserial, 1.0);
        // n = 4, ranks 1..4 with rank 1 negative: W+ = 9; P(W+ >= 9) counts the sign patterns
        // with positive ranks summing to 9 or 10: {2,3,4}, {1,2,3,4}: 2 of 16, so p = 0.25.
        let w = wilcoxon(&[0.0, 2.0, 3.0, 4.0], &[1.0, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!((w.w_plus, w.statistic), (9.0, 1.0));
        close(w.p, 0.25, 1e-15);
        close(w.rank_biserial, 0.8, 1e-15);
    }

    #[test]
    fn wilcoxon_drops_zeros_and_counts_ties_exactly() {
        // Differences 0, 1, 1, -1, 2: the zero dropped; |d| = 1, 1, 1, 2 ranked 2, 2, 2, 4.
        let x = [3.0, 4.0, 4.0, 2.0, 5.0];
        let y = [3.0, 3.0, 3.0, 3.0, 3.0];
        let w = wilcoxon(&x, &y).unwrap();
        assert_eq!((w.pairs, w.n, w.w_plus, w.w_minus), (5, 4, 8.0, 2.0));
        // Sign patterns (16) of ranks 2, 2, 2, 4 with W+ >= 8: {2,2,4} x3, {2,2,2,4}: 4;
        // W+ <= 8 is 15 of 16; p = 2 * 4/16.
        close(w.p, 0.5, 1e-15);
        // The normal deviate with the tie correction: var = 4*5*9/24 - (27 - 3)/48 = 7.
        close(w.z, (8.0 - 5.0) / 7.0_f64.sqrt(), 1e-14);
        assert!(wilcoxon(&[1.0, 2.0], &[1.0, 2.0]).is_none());
    }

    /// The two-sided exact p of the signed-rank test by brute force over every sign pattern,
    /// on ranks given in halves (integers): independent of [`exact_p`]'s counting.
    fn brute_force_p(doubled_ranks: &[u64], doubled_w_plus: u64) -> f64 {
        let n = doubled_ranks.len();
        let (mut le, mut ge) = (0u64, 0u64);
        for signs in 0u32..(1 << n) {
            let w: u64 = (0..n)
                .filter(|i| signs >> i & 1 == 1)
                .map(|i| doubled_ranks[i])
                .sum();
            le += u64::from(w <= doubled_w_plus);
            ge += u64::from(w >= doubled_w_plus);
        }
        (2.0 * le.min(ge) as f64 / f64::from(1u32 << n)).min(1.0)
    }

    /// Mid-ranks of integer keys, doubled so that they stay integers.
    fn doubled_midranks(keys: &[i64]) -> Vec<u64> {
        keys.iter()
            .map(|&k| {
                let below = keys.iter().filter(|&&o| o < k).count() as u64;
                let same = keys.iter().filter(|&&o| o == k).count() as u64;
                2 * below + same + 1
            })
            .collect()
    }

    /// Comfort scores are means of three integer ratings, and differences equal in exact
    /// arithmetic come out of different sums in different last bits (5/3 - 3/3, 8/3 - 6/3 and
    /// 10/3 - 8/3 are three different floats): ranked as ties, as an enumeration over the exact
    /// differences (in thirds, integers) finds.
    #[test]
    fn equal_differences_from_different_sums_are_ties() {
        // Per subject, the sums of three ratings in the two conditions.
        let sums: [(i64, i64); 8] = [
            (5, 3),
            (8, 6),
            (10, 8),
            (7, 6),
            (6, 7),
            (12, 9),
            (9, 11),
            (14, 10),
        ];
        let mean = |s: i64| s as f64 / 3.0;
        let x: Vec<f64> = sums.iter().map(|s| mean(s.0)).collect();
        let y: Vec<f64> = sums.iter().map(|s| mean(s.1)).collect();
        let d: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a - b).collect();
        assert!(d[0] != d[1] && d[1] != d[2], "the floats differ: {d:?}");
        let thirds: Vec<i64> = sums.iter().map(|s| s.0 - s.1).collect();
        let ranks = doubled_midranks(&thirds.iter().map(|t| t.abs()).collect::<Vec<_>>());
        let w_plus: u64 = ranks
            .iter()
            .zip(&thirds)
            .filter(|(_, t)| **t > 0)
            .map(|(r, _)| r)
            .sum();
        let w = wilcoxon(&x, &y).unwrap();
        assert_eq!(w.w_plus, w_plus as f64 / 2.0);
        // |d| in thirds: 1, 1 (mid-rank 1.5), 2, 2, 2, 2 (4.5), 3 (7), 4 (8); positive: three
        // 2s, a 1, the 3 and the 4.
        assert_eq!(w.w_plus, 30.0);
        close(w.p, brute_force_p(&ranks, w_plus), 1e-15);
        close(w.p, 0.125, 1e-15);
        // The tie correction of the normal deviate counts the four 2s and the two 1s:
        // var = n(n+1)(2n+1)/24 - sum(t^3 - t)/48.
        let var = 8.0 * 9.0 * 17.0 / 24.0 - (60.0 + 6.0) / 48.0;
        close(w.z, (30.0 - 18.0) / f64::sqrt(var), 1e-12);
        // A difference that is zero in exact arithmetic is dropped, however it came out.
        let z = wilcoxon(&[mean(10) - mean(3), 2.0], &[mean(7), 1.0]).unwrap();
        assert_eq!(z.n, 1, "{z:?}");
    }

    /// Spearman's mid-ranks count the same ties.
    #[test]
    fn spearman_ranks_equal_means_from_different_sums_as_ties() {
        let x: Vec<f64> = [5, 8, 10, 4]
            .iter()
            .map(|&s| s as f64 / 3.0 - (s - 2) as f64 / 3.0)
            .collect();
        assert_eq!(midranks(&x), vec![2.5, 2.5, 2.5, 2.5], "{x:?}");
    }

    /// Above [`EXACT_MAX`] non-zero differences, on tied data whose W+ is not W- (so z is not
    /// 0 whatever the variance): the tie-corrected normal approximation, written out here, and
    /// the value `scipy.stats.wilcoxon(x, y, method="approx", correction=False)` gives for it
    /// (scipy 1.17).
    #[test]
    fn wilcoxon_above_the_exact_limit_is_the_tie_corrected_normal_approximation() {
        let x: Vec<f64> = (0..40)
            .map(|i| f64::from(i % 5) + 1.0 + f64::from(u8::from(i % 2 == 0)))
            .collect();
        let y: Vec<f64> = (0..40).map(|i| f64::from((i * 7 + 3) % 5) + 1.0).collect();
        let w = wilcoxon(&x, &y).unwrap();
        assert_eq!(w.method, PMethod::Normal);
        assert_eq!((w.n, w.w_plus, w.w_minus), (32, 338.0, 190.0));
        // The ties among the 32 |d|, by hand: count each size.
        let d: Vec<i64> = x
            .iter()
            .zip(&y)
            .map(|(a, b)| (a - b) as i64)
            .filter(|d| *d != 0)
            .collect();
        let mut correction = 0.0;
        for size in 1..=5 {
            let t = d.iter().filter(|v| v.abs() == size).count() as f64;
            correction += t * t * t - t;
        }
        let n = 32.0;
        let var = n * (n + 1.0) * (2.0 * n + 1.0) / 24.0 - correction / 48.0;
        let z = (338.0 - n * (n + 1.0) / 4.0) / var.sqrt();
        close(w.z, z, 1e-12);
        close(w.p, 2.0 * (1.0 - normal_cdf(z)), 1e-15);
        close(w.p, 0.16212226704447286, 1e-12);
        // Without the tie correction the p would differ (so the test sees it).
        let plain = n * (n + 1.0) * (2.0 * n + 1.0) / 24.0;
        let p_plain = 2.0 * (1.0 - normal_cdf((338.0 - 264.0) / plain.sqrt()));
        assert!((p_plain - w.p).abs() > 1e-3, "{p_plain} vs {}", w.p);
        // Independently: Φ(1.959964) = 0.975.
        close(normal_cdf(Z_975), 0.975, 1e-12);
    }

    /// 25 non-zero differences are counted exactly, 26 approximated: at the edge, differences
    /// 1..=n, the first four negative (W+ = n(n+1)/2 - 10).
    #[test]
    fn the_exact_p_stops_at_25_differences() {
        for (n, method) in [
            (EXACT_MAX, PMethod::Exact),
            (EXACT_MAX + 1, PMethod::Normal),
        ] {
            let d: Vec<f64> = (1..=n)
                .map(|i| if i <= 4 { -(i as f64) } else { i as f64 })
                .collect();
            let w = wilcoxon(&d, &vec![0.0; n]).unwrap();
            assert_eq!((w.n, w.method), (n, method));
            let total = (n * (n + 1) / 2) as f64;
            assert_eq!(w.w_plus, total - 10.0);
            if method == PMethod::Exact {
                // W+ >= total - 10 is W- <= 10: the sign patterns whose negative ranks sum to
                // at most 10, counted by brute force over the ranks that can (1..=10).
                let at_most_10 = (0u32..1 << 10)
                    .filter(|m| {
                        (0..10)
                            .filter(|i| m >> i & 1 == 1)
                            .map(|i| i + 1)
                            .sum::<u32>()
                            <= 10
                    })
                    .count();
                close(w.p, 2.0 * at_most_10 as f64 / 2f64.powi(n as i32), 1e-15);
            } else {
                let var = (n * (n + 1) * (2 * n + 1)) as f64 / 24.0;
                let z = (w.w_plus - total / 2.0) / var.sqrt();
                close(w.p, 2.0 * (1.0 - normal_cdf(z)), 1e-15);
            }
        }
    }

    #[test]
    fn spearman_is_one_for_monotone_and_the_rank_formula_without_ties() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        close(spearman(&x, &[1.0, 4.0, 9.0, 16.0, 25.0]), 1.0, 1e-15);
        close(spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]), -1.0, 1e-15);
        // Without ties rho = 1 - 6 sum d² / (n (n² - 1)): d = (0, -1, 1, 0, 0) gives 0.9.
        close(spearman(&x, &[1.0, 3.0, 2.0, 4.0, 5.0]), 0.9, 1e-15);
        assert!(spearman(&x, &[2.0; 5]).is_nan());
    }
}
