//! Honest error bars: inflation for correlated residuals, and the combination of several segments
//! by inverse-variance weighting with Cochran's Q test of their agreement.

use serde::Serialize;

use crate::mode::ModeFit;

/// Standard normal quantile of a two-sided 95 % interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// Lag-1 autocorrelation of a residual series (0 for fewer than 3 values or no variance).
pub fn lag1_autocorrelation(r: &[f64]) -> f64 {
    if r.len() < 3 {
        return 0.0;
    }
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    let var: f64 = r.iter().map(|x| (x - mean).powi(2)).sum();
    if var <= 0.0 {
        return 0.0;
    }
    let cov: f64 = r.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum();
    (cov / var).clamp(-0.99, 0.99)
}

/// Factor `sqrt((1 + r1) / (1 - r1))` by which white-noise standard errors understate those of an
/// AR(1) residual with lag-1 correlation `r1`; never below 1 (negative correlation is not taken
/// as a licence to shrink the bars).
pub fn inflation(r1: f64) -> f64 {
    ((1.0 + r1) / (1.0 - r1)).sqrt().max(1.0)
}

/// Symmetric 95 % interval `[x - 1.96 s, x + 1.96 s]`.
pub fn ci95(x: f64, std: f64) -> [f64; 2] {
    [x - Z95 * std, x + Z95 * std]
}

/// One parameter combined over segments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pooled {
    /// The combined value.
    pub value: f64,
    /// Its standard error (widened by the Birge ratio `sqrt(Q / df)` when Q exceeds df); `None`
    /// for a single segment whose method gives no error bar.
    pub std: Option<f64>,
    /// 95 % interval, when there is a standard error.
    pub ci95: Option<[f64; 2]>,
    /// Cochran's Q (0 for a single segment).
    pub q: f64,
    /// Degrees of freedom of Q (segments - 1).
    pub df: usize,
    /// Whether Q exceeds its 95 % critical value: the segments disagree more than their error bars
    /// allow (a different wearer, a loose socket, or forced and free runs mixed).
    pub inconsistent: bool,
}

/// Inverse-variance weighted mean of `(value, std)` pairs; segments without a standard error are
/// pooled by their plain mean with the scatter (Student's t) as the error. `None` when empty.
pub fn pool(values: &[(f64, Option<f64>)]) -> Option<Pooled> {
    if values.is_empty() {
        return None;
    }
    let df = values.len() - 1;
    if let Some(stds) = values
        .iter()
        .map(|v| v.1.filter(|s| *s > 0.0))
        .collect::<Option<Vec<_>>>()
    {
        let w: Vec<f64> = stds.iter().map(|s| 1.0 / (s * s)).collect();
        let sw: f64 = w.iter().sum();
        let value = values.iter().zip(&w).map(|(v, w)| v.0 * w).sum::<f64>() / sw;
        let q: f64 = values
            .iter()
            .zip(&w)
            .map(|(v, w)| w * (v.0 - value).powi(2))
            .sum();
        let birge = if df > 0 && q > df as f64 {
            (q / df as f64).sqrt()
        } else {
            1.0
        };
        let std = birge / sw.sqrt();
        return Some(Pooled {
            value,
            std: Some(std),
            ci95: Some(ci95(value, std)),
            q,
            df,
            inconsistent: df > 0 && q > chi2_critical_95(df),
        });
    }
    if values.len() < 2 {
        let value = values[0].0;
        return Some(Pooled {
            value,
            std: None,
            ci95: None,
            q: 0.0,
            df: 0,
            inconsistent: false,
        });
    }
    let n = values.len() as f64;
    let value = values.iter().map(|v| v.0).sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v.0 - value).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let std = sd / n.sqrt();
    let t = student_t_975(df);
    Some(Pooled {
        value,
        std: Some(std),
        ci95: Some([value - t * std, value + t * std]),
        q: 0.0,
        df,
        inconsistent: false,
    })
}

/// 95th percentile of chi-squared with `df` degrees of freedom (a table to 10, then
/// Wilson-Hilferty, within 0.3 % there).
pub fn chi2_critical_95(df: usize) -> f64 {
    const C: [f64; 10] = [
        3.841, 5.991, 7.815, 9.488, 11.070, 12.592, 14.067, 15.507, 16.919, 18.307,
    ];
    if (1..=10).contains(&df) {
        return C[df - 1];
    }
    let k = df as f64;
    let z = 1.644_853_626_951_472_2;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// 97.5th percentile of Student's t with `df` degrees of freedom (table to 10, then the normal
/// limit with its first correction).
fn student_t_975(df: usize) -> f64 {
    const T: [f64; 10] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    ];
    match df {
        0 => f64::INFINITY,
        1..=10 => T[df - 1],
        _ => Z95 + (Z95.powi(3) + Z95) / (4.0 * df as f64),
    }
}

/// Pool the wn and the zeta of several fits.
pub fn pool_modes(fits: &[ModeFit]) -> Option<(Pooled, Pooled)> {
    let wn: Vec<(f64, Option<f64>)> = fits.iter().map(|f| (f.wn, f.wn_std)).collect();
    let zeta: Vec<(f64, Option<f64>)> = fits.iter().map(|f| (f.zeta, f.zeta_std)).collect();
    Some((pool(&wn)?, pool(&zeta)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inflation_matches_the_ar1_formula() {
        assert_eq!(inflation(0.0), 1.0);
        assert!((inflation(0.5) - 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(inflation(-0.5), 1.0);
        let r: Vec<f64> = (0..1000)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        assert!(lag1_autocorrelation(&r) < -0.98);
    }

    #[test]
    fn inverse_variance_weighting_by_hand() {
        // 1 +- 1 and 2 +- 0.5: weights 1 and 4, mean 1.8, std 1/sqrt 5, Q = 1*0.64 + 4*0.04 = 0.8.
        let p = pool(&[(1.0, Some(1.0)), (2.0, Some(0.5))]).unwrap();
        assert!((p.value - 1.8).abs() < 1e-12);
        assert!((p.std.unwrap() - 1.0 / 5f64.sqrt()).abs() < 1e-12);
        assert!((p.q - 0.8).abs() < 1e-12 && p.df == 1 && !p.inconsistent);
    }

    #[test]
    fn disagreeing_segments_are_flagged_and_widened() {
        let p = pool(&[(7.8, Some(0.01)), (9.6, Some(0.01)), (7.81, Some(0.01))]).unwrap();
        assert!(p.inconsistent);
        assert!(p.std.unwrap() > 0.01 / 3f64.sqrt() * 10.0, "{p:?}");
    }

    #[test]
    fn chi2_critical_values() {
        for (df, c) in [
            (1, 3.841),
            (4, 9.488),
            (11, 19.675),
            (30, 43.773),
            (100, 124.342),
        ] {
            assert!((chi2_critical_95(df) / c - 1.0).abs() < 0.01, "{df}");
        }
    }

    #[test]
    fn without_error_bars_the_scatter_is_used() {
        let p = pool(&[(1.0, None), (3.0, None)]).unwrap();
        assert_eq!(p.value, 2.0);
        assert!((p.ci95.unwrap()[1] - (2.0 + 12.706)).abs() < 1e-9);
        let one = pool(&[(1.0, None)]).unwrap();
        assert_eq!((one.value, one.ci95), (1.0, None));
        assert!(pool(&[]).is_none());
    }
}
