//! Weighted straight-line regression, the building block of detrending and the log decrement.

/// `y = intercept + slope x`, with standard errors from the residual scatter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Value at `x = 0`.
    pub intercept: f64,
    /// Slope.
    pub slope: f64,
    /// Standard error of the slope (NaN-free: 0 when the fit is exact, `None` with two points).
    pub slope_std: Option<f64>,
}

impl Line {
    /// The line's value at `x`.
    pub fn at(&self, x: f64) -> f64 {
        self.intercept + self.slope * x
    }
}

/// Least-squares line through `(x, y)` with weights `w` (all 1 when `None`). `None` when fewer
/// than two points or all `x` equal.
pub fn fit_line(x: &[f64], y: &[f64], w: Option<&[f64]>) -> Option<Line> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let wt = |i: usize| w.map_or(1.0, |w| w[i]);
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        sw += wt(i);
        sx += wt(i) * x[i];
        sy += wt(i) * y[i];
    }
    let (mx, my) = (sx / sw, sy / sw);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for i in 0..n {
        let dx = x[i] - mx;
        sxx += wt(i) * dx * dx;
        sxy += wt(i) * dx * (y[i] - my);
    }
    if sxx <= 0.0 || !sxx.is_finite() {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let slope_std = (n > 2).then(|| {
        // Weights are taken as relative: the scale comes from the weighted residuals.
        let rss: f64 = (0..n)
            .map(|i| wt(i) * (y[i] - intercept - slope * x[i]).powi(2))
            .sum();
        (rss / (n - 2) as f64 / sxx).sqrt()
    });
    Some(Line {
        intercept,
        slope,
        slope_std,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_an_exact_line() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y: Vec<f64> = x.iter().map(|x| 2.0 - 0.5 * x).collect();
        let l = fit_line(&x, &y, None).unwrap();
        assert!((l.slope + 0.5).abs() < 1e-12 && (l.intercept - 2.0).abs() < 1e-12);
        assert_eq!(l.slope_std, Some(0.0));
        assert!(fit_line(&[1.0, 1.0], &[0.0, 1.0], None).is_none());
    }

    #[test]
    fn slope_error_matches_the_textbook_formula() {
        // Residuals +-1 alternating on x = 0..4: rss = 5 (mean-corrected), sxx = 10.
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let y = [1.0, -1.0, 1.0, -1.0, 1.0];
        let l = fit_line(&x, &y, None).unwrap();
        let rss: f64 = x.iter().zip(&y).map(|(x, y)| (y - l.at(*x)).powi(2)).sum();
        assert!((l.slope_std.unwrap() - (rss / 3.0 / 10.0).sqrt()).abs() < 1e-12);
    }
}
