//! The vibrating mode: `th'' + 2 zeta wn th' + wn^2 th = wn^2 u(t)`, with its exact responses and an
//! exact discrete-time stepper for simulation at any time step.

use libm::{cos, exp, sin, sqrt};

use crate::error::ShaperError;
use crate::impulses::Impulses;
use crate::limits::{check_damping, check_frequency, positive, DampingRange};

/// An underdamped (or undamped) second-order mode with unit DC gain: the arm's elastic mount.
///
/// The constructor validates `wn` (finite, > 0 rad/s) and `zeta` (in `[0, 1)`), so every method is
/// total and returns finite numbers for finite arguments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrder {
    wn: f64,
    zeta: f64,
}

impl SecondOrder {
    /// A mode of natural frequency `wn` (rad/s) and damping ratio `zeta` (`0 <= zeta < 1`).
    pub fn new(wn: f64, zeta: f64) -> Result<Self, ShaperError> {
        Ok(SecondOrder {
            wn: check_frequency(wn)?,
            zeta: check_damping(zeta, DampingRange::UNDERDAMPED, "a second-order mode")?,
        })
    }

    /// Natural frequency (rad/s).
    pub fn wn(&self) -> f64 {
        self.wn
    }

    /// Damping ratio.
    pub fn zeta(&self) -> f64 {
        self.zeta
    }

    /// Damped frequency `wn sqrt(1 - zeta^2)` (rad/s): the frequency the mode actually rings at.
    pub fn wd(&self) -> f64 {
        self.wn * sqrt(1.0 - self.zeta * self.zeta)
    }

    /// Damped period `2 pi / wd` (s).
    pub fn period(&self) -> f64 {
        core::f64::consts::TAU / self.wd()
    }

    /// Decay rate `zeta wn` (1/s).
    fn sigma(&self) -> f64 {
        self.zeta * self.wn
    }

    /// Response to a unit step of `u` at `t = 0` from rest (rad per rad); 0 for `t < 0`.
    pub fn step_response(&self, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let (s, wd) = (self.sigma(), self.wd());
        1.0 - exp(-s * t) * (cos(wd * t) + s / wd * sin(wd * t))
    }

    /// Response to a unit-slope ramp of `u` starting at `t = 0` from rest (rad per rad/s); 0 for
    /// `t < 0`. Tends to `t - 2 zeta / wn` (the ramp's lag).
    pub fn ramp_response(&self, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let (s, wd, wn, z) = (self.sigma(), self.wd(), self.wn, self.zeta);
        let lag = 2.0 * z / wn;
        t - lag + exp(-s * t) * (lag * cos(wd * t) + (2.0 * z * z - 1.0) / wd * sin(wd * t))
    }

    /// Response to a unit impulse of `u` at `t = 0` (rad per rad s); 0 for `t < 0`.
    pub fn impulse_response(&self, t: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        let wd = self.wd();
        self.wn * self.wn / wd * exp(-self.sigma() * t) * sin(wd * t)
    }

    /// Residual vibration `V` that `impulses` leave on this mode (fraction of the unshaped one).
    pub fn residual_vibration(&self, impulses: &Impulses) -> f64 {
        // The mode was validated by the constructor.
        impulses.residual_checked(self.wn, self.zeta)
    }

    /// The exact discrete-time equivalent for a fixed time step `dt` (s), starting at rest at 0.
    pub fn discretize(&self, dt: f64, hold: Hold) -> Result<DiscretePlant, ShaperError> {
        if !positive(dt) {
            return Err(ShaperError::TimeStep { value: dt });
        }
        let (s, wd) = (self.sigma(), self.wd());
        let decay = exp(-s * dt);
        let (c, sn) = (cos(wd * dt), sin(wd * dt));
        let h = self.impulse_response(dt);
        let phi = [
            [decay * (c + s / wd * sn), decay * sn / wd],
            [-h, decay * (c - s / wd * sn)],
        ];
        let step = self.step_response(dt);
        Ok(DiscretePlant {
            phi,
            by_level: [step, h],
            by_slope: [self.ramp_response(dt) / dt, step / dt],
            hold,
            position: 0.0,
            velocity: 0.0,
            input: 0.0,
        })
    }
}

/// How the input behaves between two samples of a [`DiscretePlant`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// Zero-order hold: each input value is held constant over the following step (a servo that
    /// jumps its goal once per tick).
    Zero,
    /// First-order hold: the input moves linearly from the previous value to the new one over the
    /// step (the sampled version of a continuous command).
    First,
}

/// The mode's exact state transition over one time step (no Euler): `x[k+1] = Phi x[k] + input terms`,
/// built from the closed-form step and ramp responses, so a simulation at any `dt` lands on the
/// continuous solution at the sample instants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscretePlant {
    phi: [[f64; 2]; 2],
    /// State response over one step to a unit constant input.
    by_level: [f64; 2],
    /// State response over one step to an input rising by 1 over the step.
    by_slope: [f64; 2],
    hold: Hold,
    position: f64,
    velocity: f64,
    input: f64,
}

impl DiscretePlant {
    /// Advance one time step with input `u` (rad) and return the new position (rad).
    ///
    /// With [`Hold::Zero`], `u` is held over the step; with [`Hold::First`], `u` is the input at
    /// the end of the step and the input ramps to it from the previous call's value.
    pub fn step(&mut self, u: f64) -> f64 {
        let (level, slope) = match self.hold {
            Hold::Zero => (u, 0.0),
            Hold::First => (self.input, u - self.input),
        };
        let (p, v) = (self.position, self.velocity);
        self.position = self.phi[0][0] * p
            + self.phi[0][1] * v
            + level * self.by_level[0]
            + slope * self.by_slope[0];
        self.velocity = self.phi[1][0] * p
            + self.phi[1][1] * v
            + level * self.by_level[1]
            + slope * self.by_slope[1];
        self.input = u;
        self.position
    }

    /// Put the plant at rest at `position` with the input there too (no transient).
    pub fn rest_at(&mut self, position: f64) {
        self.set_state(position, 0.0, position);
    }

    /// Set position (rad), velocity (rad/s) and the present input (rad).
    pub fn set_state(&mut self, position: f64, velocity: f64, input: f64) {
        self.position = position;
        self.velocity = velocity;
        self.input = input;
    }

    /// Present position (rad).
    pub fn position(&self) -> f64 {
        self.position
    }

    /// Present velocity (rad/s).
    pub fn velocity(&self) -> f64 {
        self.velocity
    }

    /// The last input applied (rad).
    pub fn input(&self) -> f64 {
        self.input
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validates() {
        assert!(SecondOrder::new(0.0, 0.1).is_err());
        assert!(SecondOrder::new(f64::NAN, 0.1).is_err());
        assert!(SecondOrder::new(1.0, 1.0).is_err());
        assert!(SecondOrder::new(1.0, -0.01).is_err());
        let m = SecondOrder::new(9.62, 0.1).unwrap();
        assert!(m.discretize(0.0, Hold::Zero).is_err());
        assert!(m.discretize(f64::INFINITY, Hold::Zero).is_err());
    }

    #[test]
    fn responses_are_consistent_derivatives() {
        let m = SecondOrder::new(9.62, 0.094).unwrap();
        let h = 1e-6;
        for i in 1..200 {
            let t = i as f64 * 0.01;
            let d_ramp = (m.ramp_response(t + h) - m.ramp_response(t - h)) / (2.0 * h);
            let d_step = (m.step_response(t + h) - m.step_response(t - h)) / (2.0 * h);
            assert!((d_ramp - m.step_response(t)).abs() < 1e-7, "t {t}");
            assert!((d_step - m.impulse_response(t)).abs() < 1e-6, "t {t}");
        }
        // Initial conditions of the ODE: rest at 0, and the ramp lag 2 zeta / wn.
        assert!(m.step_response(1e-9).abs() < 1e-12);
        assert!((m.ramp_response(50.0) - (50.0 - 2.0 * 0.094 / 9.62)).abs() < 1e-12);
    }

    #[test]
    fn discrete_plant_matches_closed_forms_at_any_step() {
        let m = SecondOrder::new(9.62, 0.094).unwrap();
        for dt in [1e-3, 0.0137, 0.1] {
            let mut zoh = m.discretize(dt, Hold::Zero).unwrap();
            let mut foh = m.discretize(dt, Hold::First).unwrap();
            for k in 1..=(2.0 / dt) as usize {
                let t = k as f64 * dt;
                let y = zoh.step(1.0);
                assert!((y - m.step_response(t)).abs() < 1e-12, "zoh dt {dt} t {t}");
                let r = foh.step(t);
                assert!((r - m.ramp_response(t)).abs() < 1e-12, "foh dt {dt} t {t}");
                assert!((foh.velocity() - m.step_response(t)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn rest_stays_at_rest() {
        let m = SecondOrder::new(7.82, 0.0).unwrap();
        let mut p = m.discretize(1e-3, Hold::First).unwrap();
        p.rest_at(0.7);
        for _ in 0..1000 {
            assert!((p.step(0.7) - 0.7).abs() < 1e-12);
        }
    }
}
