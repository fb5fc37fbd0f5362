//! The forced-response fit: the whole move, from the command's start to the end of the ringing,
//! fitted as the plant's response to the logged command delayed by the servo, with the delay a
//! parameter. A free-decay fit of a forced run made too early (before the servo's delay has
//! passed) biases wn low and zeta high (docs/reference.md, *Identification accuracy*: -1.9 % and
//! +7.3 % at 20 ms); this fit has no such blind spot and reports the delay itself.
//!
//! Model: `y = G(wn, zeta) * u(t - delay) + offset`, `G` the unit-gain second-order plant of the
//! `shaper` crate simulated exactly (first-order hold) from rest; parameters fitted by the
//! `levenberg-marquardt` crate with a central-difference Jacobian.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{Dyn, Matrix, OMatrix, OVector, Owned, Vector4, U4};
use shaper::{Hold, SecondOrder};

use crate::error::IdentError;
use crate::mode::ModeFit;
use crate::read::Series;
use crate::uncertainty::{inflation, lag1_autocorrelation};

/// Longest servo delay considered (s).
pub const MAX_DELAY: f64 = 0.2;

/// A converged forced-response fit.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseFit {
    /// The mode, with inflated standard errors.
    pub mode: ModeFit,
    /// Servo delay (s).
    pub delay: f64,
    /// Its standard error (s).
    pub delay_std: f64,
    /// Constant offset of the sensor (rad).
    pub offset: f64,
    /// Residual standard deviation (rad).
    pub residual_std: f64,
}

struct Problem<'a> {
    t: &'a [f64],
    y: &'a [f64],
    command: &'a Series,
    dt: f64,
    p: Vector4<f64>,
}

impl Problem<'_> {
    /// Simulated response at every sample for parameters `p`, or `None` outside the model's range.
    fn simulate(&self, p: &Vector4<f64>) -> Option<Vec<f64>> {
        let (wn, zeta, delay, offset) = (p[0], p[1], p[2], p[3]);
        if !(0.0..=MAX_DELAY).contains(&delay) {
            return None;
        }
        let mut plant = SecondOrder::new(wn, zeta)
            .ok()?
            .discretize(self.dt, Hold::First)
            .ok()?;
        let mut cursor = 0;
        let mut u = |t: f64| interpolate(self.command, t, &mut cursor);
        plant.rest_at(u(self.t[0] - delay));
        let mut out = Vec::with_capacity(self.t.len());
        out.push(plant.position() + offset);
        for &tk in &self.t[1..] {
            out.push(plant.step(u(tk - delay)) + offset);
        }
        Some(out)
    }
}

/// Linear interpolation of `s` at `t` (held at the ends), for increasing `t` via `cursor`.
fn interpolate(s: &Series, t: f64, cursor: &mut usize) -> f64 {
    while *cursor + 1 < s.t.len() && s.t[*cursor + 1] <= t {
        *cursor += 1;
    }
    let k = *cursor;
    if t <= s.t[0] {
        return s.y[0];
    }
    if k + 1 >= s.t.len() {
        return s.y[s.y.len() - 1];
    }
    let f = (t - s.t[k]) / (s.t[k + 1] - s.t[k]);
    s.y[k] + f * (s.y[k + 1] - s.y[k])
}

impl LeastSquaresProblem<f64, Dyn, U4> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U4>;
    type ParameterStorage = Owned<f64, U4>;

    fn set_params(&mut self, x: &Vector4<f64>) {
        self.p = *x;
    }

    fn params(&self) -> Vector4<f64> {
        self.p
    }

    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let sim = self.simulate(&self.p)?;
        Some(OVector::<f64, Dyn>::from_iterator(
            sim.len(),
            sim.iter().zip(self.y).map(|(s, y)| s - y),
        ))
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U4>> {
        let n = self.t.len();
        let mut j = OMatrix::<f64, Dyn, U4>::zeros(n);
        let steps = [1e-6 * self.p[0], 1e-6, 1e-6, 1e-7];
        for (c, h) in steps.into_iter().enumerate() {
            let (mut hi, mut lo) = (self.p, self.p);
            hi[c] += h;
            lo[c] -= h;
            // One-sided at the delay's bounds.
            let (a, b, width) = match (self.simulate(&hi), self.simulate(&lo)) {
                (Some(a), Some(b)) => (a, b, 2.0 * h),
                (Some(a), None) => (a, self.simulate(&self.p)?, h),
                (None, Some(b)) => (self.simulate(&self.p)?, b, h),
                (None, None) => return None,
            };
            for k in 0..n {
                j[(k, c)] = (a[k] - b[k]) / width;
            }
        }
        Some(j)
    }
}

/// Fit the response `(t, y)` to `command` from a start `guess` (wn, zeta from a free-decay fit).
///
/// `t` should begin before the move starts and end when the ringing has died out.
pub fn fit(
    t: &[f64],
    y: &[f64],
    command: &Series,
    guess: ModeFit,
) -> Result<ResponseFit, IdentError> {
    let n = t.len();
    if n < 20 || command.len() < 2 {
        return Err(IdentError::Unfittable(format!(
            "{n} samples and {} command samples are too few for a forced-response fit",
            command.len()
        )));
    }
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let mut cursor = 0;
    let offset0 = y[0] - interpolate(command, t[0], &mut cursor);
    let mut problem = Problem {
        t,
        y,
        command,
        dt,
        p: Vector4::new(guess.wn, guess.zeta, 0.02, offset0),
    };
    // Start from the delay that fits best on a coarse grid: the cost is far from convex in it.
    let best = (0..=20)
        .map(|i| MAX_DELAY * i as f64 / 20.0)
        .filter_map(|d| {
            let p = Vector4::new(guess.wn, guess.zeta, d, offset0);
            let sim = problem.simulate(&p)?;
            Some((
                d,
                sim.iter().zip(y).map(|(s, y)| (s - y).powi(2)).sum::<f64>(),
            ))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.02, |b| b.0);
    problem.p[2] = best;
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    if !report.termination.was_successful() {
        return Err(IdentError::Unfittable(format!(
            "the forced-response fit did not converge ({:?})",
            report.termination
        )));
    }
    let p = problem.p;
    let r = problem.residuals().ok_or_else(|| {
        IdentError::Unfittable("the forced-response fit left the model's range".into())
    })?;
    let j = problem
        .jacobian()
        .ok_or_else(|| IdentError::Unfittable("degenerate forced-response fit".into()))?;
    let rss = r.norm_squared();
    let residual_std = (rss / (n - 4) as f64).sqrt();
    let f = inflation(lag1_autocorrelation(r.as_slice()));
    let jtj: Matrix<f64, U4, U4, _> = j.transpose() * &j;
    let cov = jtj.try_inverse().ok_or_else(|| {
        IdentError::Unfittable("the forced-response fit is degenerate (singular Jacobian)".into())
    })? * (residual_std * residual_std * f * f);
    Ok(ResponseFit {
        mode: ModeFit {
            wn: p[0],
            zeta: p[1],
            wn_std: Some(cov[(0, 0)].sqrt()),
            zeta_std: Some(cov[(1, 1)].sqrt()),
        },
        delay: p[2],
        delay_std: cov[(2, 2)].sqrt(),
        offset: p[3],
        residual_std,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1.45 rad ramp at 3.45 rad/s through a 20 ms servo delay and the forced plant, at 1 kHz.
    fn forced_run(delay: f64) -> (Vec<f64>, Vec<f64>, Series) {
        let rate = 1000.0;
        let t: Vec<f64> = (0..5000).map(|k| k as f64 / rate).collect();
        let ramp = |t: f64| (3.45 * (t - 0.5)).clamp(0.0, 1.45);
        let command = Series {
            t: t.clone(),
            y: t.iter().map(|&t| ramp(t)).collect(),
        };
        let mut plant = SecondOrder::new(9.62, 0.094)
            .unwrap()
            .discretize(1.0 / rate, Hold::First)
            .unwrap();
        plant.rest_at(0.0);
        let mut g = crate::synth::Gaussian::new(4);
        let y: Vec<f64> = t
            .iter()
            .map(|&t| plant.step(ramp(t - delay)) + 0.01 + 1e-3 * g.next())
            .collect();
        (t, y, command)
    }

    #[test]
    fn recovers_the_mode_and_the_servo_delay() {
        let (t, y, c) = forced_run(0.02);
        let guess = ModeFit {
            wn: 9.0,
            zeta: 0.12,
            wn_std: None,
            zeta_std: None,
        };
        let f = fit(&t, &y, &c, guess).unwrap();
        assert!((f.mode.wn / 9.62 - 1.0).abs() < 1e-3, "{f:?}");
        assert!((f.mode.zeta / 0.094 - 1.0).abs() < 0.01, "{f:?}");
        assert!((f.delay - 0.02).abs() < 1e-3, "{f:?}");
        assert!((f.offset - 0.01).abs() < 1e-3, "{f:?}");
        let ci = 1.96 * f.mode.wn_std.unwrap();
        assert!((f.mode.wn - 9.62).abs() < ci * 2.0, "{f:?}");
    }

    #[test]
    fn too_little_data_is_an_error() {
        let c = Series {
            t: vec![0.0, 1.0],
            y: vec![0.0, 1.0],
        };
        let guess = ModeFit {
            wn: 9.0,
            zeta: 0.1,
            wn_std: None,
            zeta_std: None,
        };
        assert!(fit(&[0.0; 5], &[0.0; 5], &c, guess).is_err());
    }
}
