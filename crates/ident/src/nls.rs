//! The default estimator: nonlinear least squares of a damped sinusoid with offset and linear
//! drift, `y = exp(-s u) (a cos(w u) + b sin(w u)) + c + d (u - um)`, `u = t - t_start`,
//! by Levenberg-Marquardt on the 6 parameters with the analytic Jacobian.
//!
//! Hand-written for the hot path: the normal equations are accumulated in one pass per iteration
//! (no n x 6 Jacobian is stored), and on evenly spaced samples the damped exponential is advanced
//! by one complex product per sample instead of `exp` and `sin_cos`.

use nalgebra::{Matrix6, Vector6};

use crate::error::IdentError;
use crate::extrema::{linear_trend, refined_extrema};
use crate::logdec;
use crate::mode::ModeFit;
use crate::uncertainty::{inflation, lag1_autocorrelation};

/// A converged fit.
#[derive(Debug, Clone, PartialEq)]
pub struct NlsFit {
    /// The mode, with standard errors already inflated for correlated residuals.
    pub mode: ModeFit,
    /// `[s, w, a, b, c, d]` (1/s, rad/s, rad, rad, rad, rad/s).
    pub params: [f64; 6],
    /// Time origin `t_start` (s).
    pub t_start: f64,
    /// Centre of the drift term `um` (s after `t_start`).
    pub u_mid: f64,
    /// Initial amplitude `sqrt(a^2 + b^2)` (rad).
    pub amplitude: f64,
    /// Residual standard deviation (rad).
    pub residual_std: f64,
    /// Lag-1 autocorrelation of the residuals.
    pub r1: f64,
    /// The factor the Jacobian's standard errors were multiplied by.
    pub inflation: f64,
    /// Levenberg-Marquardt iterations taken.
    pub iterations: usize,
}

impl NlsFit {
    /// The fitted curve at `t` (s).
    pub fn model(&self, t: f64) -> f64 {
        let [s, w, a, b, c, d] = self.params;
        let u = t - self.t_start;
        let (sn, cs) = (w * u).sin_cos();
        (-s * u).exp() * (a * cs + b * sn) + c + d * (u - self.u_mid)
    }

    /// Offset at the start of the record (rad).
    pub fn offset(&self) -> f64 {
        self.params[4] - self.params[5] * self.u_mid
    }

    /// Drift (rad/s).
    pub fn drift(&self) -> f64 {
        self.params[5]
    }
}

const MAX_ITER: usize = 100;
/// Convergence: relative decrease of the residual sum of squares.
const RTOL: f64 = 1e-12;

/// Fit a damped sinusoid with offset and drift to `(t, y)`; starts from the spectrum's peak and a
/// regression log decrement.
pub fn fit(t: &[f64], y: &[f64]) -> Result<NlsFit, IdentError> {
    let wd0 = logdec::dominant(t, y)?;
    if t.iter().chain(y).any(|v| !v.is_finite()) {
        return Err(IdentError::Unfittable(
            "the record holds a non-finite value".into(),
        ));
    }
    let ex = refined_extrema(t, y, linear_trend(t, y), wd0);
    let s0 = logdec::regression(&ex)
        .ok()
        .map(|m| m.zeta * m.wn)
        .filter(|s| *s > 0.0 && *s < wd0)
        .unwrap_or(0.05 * wd0);
    let grid = Grid::new(t);
    let mut p = linear_start(&grid, y, s0, wd0);
    let mut acc = grid.accumulate(y, &p);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < MAX_ITER {
        iterations += 1;
        let mut a = acc.jtj;
        for i in 0..6 {
            a[(i, i)] *= 1.0 + lambda;
        }
        let Some(step) = a.cholesky().map(|c| c.solve(&acc.jtr)) else {
            lambda *= 10.0;
            continue;
        };
        let trial = p + step;
        let next = grid.accumulate(y, &trial);
        if next.rss < acc.rss {
            let gain = (acc.rss - next.rss) / acc.rss;
            p = trial;
            acc = next;
            lambda = (lambda / 10.0).max(1e-12);
            if gain < RTOL {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                break;
            }
        }
    }
    finish(t, y, &grid, p, acc, iterations)
}

fn finish(
    t: &[f64],
    y: &[f64],
    grid: &Grid,
    p: Vector6<f64>,
    acc: Normal,
    iterations: usize,
) -> Result<NlsFit, IdentError> {
    let n = t.len();
    let (s, w) = (p[0], p[1].abs());
    let amplitude = p[2].hypot(p[3]);
    let dof = n.saturating_sub(6).max(1) as f64;
    let residual_std = (acc.rss / dof).sqrt();
    let duration = t[n - 1] - t[0];
    let cycles = w * duration / std::f64::consts::TAU;
    if !(s > 0.0 && s < w && p.iter().all(|v| v.is_finite())) {
        return Err(IdentError::Unfittable(format!(
            "the fit found no damped oscillation (decay rate {s:.3} 1/s at {w:.3} rad/s)"
        )));
    }
    if amplitude < 3.0 * residual_std {
        return Err(IdentError::Unfittable(format!(
            "no oscillation: amplitude {amplitude:.2e} rad is below 3 times the noise {residual_std:.2e} rad"
        )));
    }
    if cycles < 1.5 {
        return Err(IdentError::Unfittable(format!(
            "only {cycles:.2} cycles in {duration:.2} s (need 1.5): too short"
        )));
    }
    let cov = acc.jtj.try_inverse().ok_or_else(|| {
        IdentError::Unfittable("the fit is degenerate (singular Jacobian)".into())
    })?;
    let residuals: Vec<f64> = (0..n).map(|k| y[k] - grid.value(&p, k)).collect();
    let r1 = lag1_autocorrelation(&residuals);
    let f = inflation(r1);
    let scale = residual_std * residual_std * f * f;
    let (vss, vww, vsw) = (
        cov[(0, 0)] * scale,
        cov[(1, 1)] * scale,
        cov[(0, 1)] * scale,
    );
    let wn = s.hypot(w);
    let zeta = s / wn;
    let wn3 = wn * wn * wn;
    // Gradients of wn and zeta in (s, w).
    let gwn = [s / wn, w / wn];
    let gz = [w * w / wn3, -s * w / wn3];
    let var = |g: [f64; 2]| g[0] * g[0] * vss + 2.0 * g[0] * g[1] * vsw + g[1] * g[1] * vww;
    let mode = ModeFit {
        wn,
        zeta,
        wn_std: Some(var(gwn).sqrt()),
        zeta_std: Some(var(gz).sqrt()),
    };
    let mut params = [0.0; 6];
    params.copy_from_slice(p.as_slice());
    params[1] = w;
    if p[1] < 0.0 {
        params[3] = -params[3];
    }
    Ok(NlsFit {
        mode,
        params,
        t_start: t[0],
        u_mid: grid.u_mid,
        amplitude,
        residual_std,
        r1,
        inflation: f,
        iterations,
    })
}

/// The sample times, and whether they are evenly spaced (for the fast recurrence).
struct Grid {
    u: Vec<f64>,
    dt: Option<f64>,
    u_mid: f64,
}

/// Normal equations at one parameter point.
struct Normal {
    jtj: Matrix6<f64>,
    jtr: Vector6<f64>,
    rss: f64,
}

impl Grid {
    fn new(t: &[f64]) -> Self {
        let n = t.len();
        let u: Vec<f64> = t.iter().map(|&x| x - t[0]).collect();
        let span = u[n - 1];
        let dt = span / (n - 1) as f64;
        let even = u
            .iter()
            .enumerate()
            .all(|(k, &x)| (x - k as f64 * dt).abs() <= 1e-9 * span.max(1.0));
        Grid {
            u_mid: 0.5 * span,
            dt: even.then_some(dt),
            u,
        }
    }

    /// `exp(-s u_k) (cos w u_k, sin w u_k)` for every k, by recurrence when evenly spaced.
    fn for_each_basis(&self, s: f64, w: f64, mut f: impl FnMut(usize, f64, f64)) {
        match self.dt {
            Some(dt) => {
                let e = (-s * dt).exp();
                let (sn, cs) = (w * dt).sin_cos();
                let (qr, qi) = (e * cs, e * sn);
                let (mut zr, mut zi) = (1.0, 0.0);
                for k in 0..self.u.len() {
                    f(k, zr, zi);
                    (zr, zi) = (zr * qr - zi * qi, zr * qi + zi * qr);
                    // Re-anchor every 1024 samples to keep the recurrence's rounding negligible.
                    if k % 1024 == 1023 && k + 1 < self.u.len() {
                        let u = self.u[k + 1];
                        let (sn, cs) = (w * u).sin_cos();
                        let e = (-s * u).exp();
                        (zr, zi) = (e * cs, e * sn);
                    }
                }
            }
            None => {
                for (k, &u) in self.u.iter().enumerate() {
                    let e = (-s * u).exp();
                    let (sn, cs) = (w * u).sin_cos();
                    f(k, e * cs, e * sn);
                }
            }
        }
    }

    fn value(&self, p: &Vector6<f64>, k: usize) -> f64 {
        let u = self.u[k];
        let (sn, cs) = (p[1] * u).sin_cos();
        (-p[0] * u).exp() * (p[2] * cs + p[3] * sn) + p[4] + p[5] * (u - self.u_mid)
    }

    fn accumulate(&self, y: &[f64], p: &Vector6<f64>) -> Normal {
        let (s, w, a, b, c, d) = (p[0], p[1], p[2], p[3], p[4], p[5]);
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        let mut rss = 0.0;
        // Upper triangle in a flat array: cheaper than indexing the matrix in the loop.
        let mut m = [0.0f64; 21];
        let mut v = [0.0f64; 6];
        self.for_each_basis(s, w, |k, ec, es| {
            let u = self.u[k];
            let osc = a * ec + b * es;
            let um = u - self.u_mid;
            let r = y[k] - (osc + c + d * um);
            let j = [-u * osc, u * (b * ec - a * es), ec, es, 1.0, um];
            rss += r * r;
            let mut idx = 0;
            for i in 0..6 {
                v[i] += j[i] * r;
                for jj in j.iter().skip(i) {
                    m[idx] += j[i] * jj;
                    idx += 1;
                }
            }
        });
        let mut idx = 0;
        for i in 0..6 {
            jtr[i] = v[i];
            for k in i..6 {
                jtj[(i, k)] = m[idx];
                jtj[(k, i)] = m[idx];
                idx += 1;
            }
        }
        Normal { jtj, jtr, rss }
    }
}

/// Linear least squares of `a, b, c, d` at fixed `s, w`: the start of the iteration.
fn linear_start(grid: &Grid, y: &[f64], s: f64, w: f64) -> Vector6<f64> {
    let mut m = nalgebra::Matrix4::<f64>::zeros();
    let mut r = nalgebra::Vector4::<f64>::zeros();
    grid.for_each_basis(s, w, |k, ec, es| {
        let j = nalgebra::Vector4::new(ec, es, 1.0, grid.u[k] - grid.u_mid);
        m += j * j.transpose();
        r += j * y[k];
    });
    let lin = m
        .cholesky()
        .map(|c| c.solve(&r))
        .unwrap_or_else(nalgebra::Vector4::zeros);
    Vector6::new(s, w, lin[0], lin[1], lin[2], lin[3])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Ringing;

    #[test]
    fn exact_on_clean_data_with_offset_and_drift() {
        let r = Ringing {
            wn: 7.82,
            zeta: 0.098,
            amplitude: 0.1,
            offset: 0.005,
            drift: 0.003,
        };
        for rate in [100.0, 1000.0] {
            let (t, y) = r.sample(3.0, rate, 300.0, 1);
            let f = fit(&t, &y).unwrap();
            assert!((f.mode.wn / 7.82 - 1.0).abs() < 1e-7, "{f:?}");
            assert!((f.mode.zeta / 0.098 - 1.0).abs() < 1e-6, "{f:?}");
            assert!((f.offset() - 0.005).abs() < 1e-8 && (f.drift() - 0.003).abs() < 1e-8);
            assert!((f.model(1.234) - r.at(1.234)).abs() < 1e-8);
        }
    }

    #[test]
    fn uneven_sampling_takes_the_direct_path() {
        let r = Ringing {
            wn: 9.62,
            zeta: 0.094,
            amplitude: 0.05,
            offset: 0.0,
            drift: 0.0,
        };
        let t: Vec<f64> = (0..2000)
            .map(|k| k as f64 * 1e-3 + 2e-4 * ((k * 7919) % 13) as f64 / 13.0)
            .collect();
        let y: Vec<f64> = t.iter().map(|&t| r.at(t)).collect();
        let f = fit(&t, &y).unwrap();
        assert!((f.mode.wn / 9.62 - 1.0).abs() < 1e-7 && (f.mode.zeta / 0.094 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn pure_noise_is_rejected() {
        let mut g = crate::synth::Gaussian::new(5);
        let t: Vec<f64> = (0..3000).map(|k| k as f64 * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|_| 1e-3 * g.next()).collect();
        let err = fit(&t, &y).unwrap_err();
        assert!(matches!(err, IdentError::Unfittable(_)), "{err}");
    }
}
