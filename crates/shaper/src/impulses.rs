//! The impulse sequence a shaper convolves the command with, and its residual vibration.

use libm::{cos, exp, sin, sqrt};

use crate::error::ShaperError;
use crate::limits::{check_damping, check_frequency, DampingRange};

/// Capacity of an [`Impulses`] list: the longest design (3-hump EI, ZVDDD) has 5 impulses; the rest
/// is room for custom lists.
pub const MAX_IMPULSES: usize = 16;

/// Tolerance on the sum of a custom list's amplitudes.
const SUM_TOLERANCE: f64 = 1e-9;

/// The mode an impulse list was designed for, kept so that a sampled shaper can match its poles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignMode {
    /// Natural frequency (rad/s).
    pub wn: f64,
    /// Damping ratio.
    pub zeta: f64,
}

/// A validated impulse sequence: amplitudes summing to 1 at non-decreasing times starting at or
/// after 0, stored inline (no allocation) up to [`MAX_IMPULSES`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impulses {
    len: usize,
    amp: [f64; MAX_IMPULSES],
    time: [f64; MAX_IMPULSES],
    mode: Option<DesignMode>,
}

impl Impulses {
    /// The identity: one impulse of 1 at t = 0 (the command passes unshaped).
    pub const IDENTITY: Impulses = {
        let mut amp = [0.0; MAX_IMPULSES];
        amp[0] = 1.0;
        Impulses {
            len: 1,
            amp,
            time: [0.0; MAX_IMPULSES],
            mode: None,
        }
    };

    /// A custom list: `amplitudes[i]` at `times[i]` (s). Rejects empty or over-long lists, length
    /// mismatches, non-finite values, negative or decreasing times and sums other than 1.
    pub fn custom(amplitudes: &[f64], times: &[f64]) -> Result<Self, ShaperError> {
        if amplitudes.len() != times.len() {
            return Err(ShaperError::LengthMismatch {
                amplitudes: amplitudes.len(),
                times: times.len(),
            });
        }
        let imp = Self::from_parts(amplitudes, times, None)?;
        let sum = imp.amplitudes().iter().sum::<f64>();
        if (sum - 1.0).abs() > SUM_TOLERANCE || sum.is_nan() {
            return Err(ShaperError::AmplitudeSum { sum });
        }
        Ok(imp)
    }

    /// A designed list: validated like [`Impulses::custom`], then normalised to an exact unit sum
    /// (curve fits are published with rounded coefficients) and tagged with its design mode.
    pub(crate) fn designed(
        amplitudes: &[f64],
        times: &[f64],
        wn: f64,
        zeta: f64,
    ) -> Result<Self, ShaperError> {
        let mut imp = Self::from_parts(amplitudes, times, Some(DesignMode { wn, zeta }))?;
        let sum = imp.amplitudes().iter().sum::<f64>();
        if !(sum.is_finite() && sum > 0.0) {
            return Err(ShaperError::AmplitudeSum { sum });
        }
        for a in &mut imp.amp[..imp.len] {
            *a /= sum;
        }
        imp.fix_sum();
        Ok(imp)
    }

    fn from_parts(
        amplitudes: &[f64],
        times: &[f64],
        mode: Option<DesignMode>,
    ) -> Result<Self, ShaperError> {
        let len = amplitudes.len();
        if len == 0 {
            return Err(ShaperError::EmptyImpulses);
        }
        if len > MAX_IMPULSES {
            return Err(ShaperError::TooManyImpulses {
                len,
                max: MAX_IMPULSES,
            });
        }
        let mut imp = Impulses {
            len,
            amp: [0.0; MAX_IMPULSES],
            time: [0.0; MAX_IMPULSES],
            mode,
        };
        let mut prev = 0.0;
        for (index, (&amplitude, &time)) in amplitudes.iter().zip(times).enumerate() {
            if !(amplitude.is_finite() && time.is_finite() && time >= prev) {
                return Err(ShaperError::Impulse {
                    index,
                    amplitude,
                    time,
                });
            }
            imp.amp[index] = amplitude;
            imp.time[index] = time;
            prev = time;
        }
        Ok(imp)
    }

    /// Put the rounding error of the sum into the largest amplitude so that the sum is 1 to the
    /// last bit the arithmetic allows: a shaped move then ends exactly on its reference.
    fn fix_sum(&mut self) {
        let big = (0..self.len).fold(0, |b, i| {
            if self.amp[i].abs() > self.amp[b].abs() {
                i
            } else {
                b
            }
        });
        let rest: f64 = (0..self.len)
            .filter(|&i| i != big)
            .map(|i| self.amp[i])
            .sum();
        self.amp[big] = 1.0 - rest;
    }

    /// Number of impulses.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a list holds at least one impulse (present for API symmetry with `len`).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Amplitudes (sum 1).
    pub fn amplitudes(&self) -> &[f64] {
        &self.amp[..self.len]
    }

    /// Times (s), non-decreasing, the first usually 0.
    pub fn times(&self) -> &[f64] {
        &self.time[..self.len]
    }

    /// The mode the list was designed for, `None` for custom lists.
    pub fn design_mode(&self) -> Option<DesignMode> {
        self.mode
    }

    /// The shaper's duration = time of the last impulse (s): how much later a shaped move ends.
    pub fn duration(&self) -> f64 {
        self.time[self.len - 1]
    }

    /// Group delay `sum(A_i t_i)` (s): how far the shaped command lags the reference on average.
    pub fn group_delay(&self) -> f64 {
        self.amplitudes()
            .iter()
            .zip(self.times())
            .map(|(a, t)| a * t)
            .sum()
    }

    /// (amplitude, time) pairs.
    fn pairs(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.amplitudes()
            .iter()
            .copied()
            .zip(self.times().iter().copied())
    }

    /// Whether any amplitude is negative (such shapers overshoot a ramp, and may excite other modes).
    pub fn has_negative(&self) -> bool {
        self.amplitudes().iter().any(|&a| a < 0.0)
    }

    /// Residual vibration `V(w, zeta)` as a fraction of the unshaped command's, for a mode of
    /// natural frequency `w` (rad/s) and damping `zeta`: the formula of docs/reference.md,
    /// *Residual vibration*.
    pub fn residual_vibration(&self, w: f64, zeta: f64) -> Result<f64, ShaperError> {
        check_mode(w, zeta)?;
        Ok(self.residual_checked(w, zeta))
    }

    /// V for a mode the caller has validated (finite `w > 0`, `0 <= zeta < 1`).
    pub(crate) fn residual_checked(&self, w: f64, zeta: f64) -> f64 {
        let ((c, s), _) = vibration_vector(self.pairs(), self.duration(), w, zeta);
        sqrt(c * c + s * s)
    }

    /// `dV/dw` at `w` (per rad/s). At a zero of `V`, where `V` has a corner, this is the slope of
    /// `|V|` on either side, `|dP/dw|`: zero there means a double zero (ZVD and longer).
    pub fn residual_derivative(&self, w: f64, zeta: f64) -> Result<f64, ShaperError> {
        check_mode(w, zeta)?;
        let ((c, s), (dc, ds)) = vibration_vector(self.pairs(), self.duration(), w, zeta);
        let v = sqrt(c * c + s * s);
        let slope = sqrt(dc * dc + ds * ds);
        if v <= 1e-12 * (1.0 + slope) {
            Ok(slope)
        } else {
            Ok((c * dc + s * ds) / v)
        }
    }
}

/// The vibration vector `e^{-sigma t_n} sum A_i e^{(sigma + i w_d) t_i}` of (amplitude, time)
/// pairs ending at `tn`, and its derivative in `w`, as ((re, im), (d re, d im)); `|vector|` is V.
pub(crate) fn vibration_vector(
    pairs: impl Iterator<Item = (f64, f64)>,
    tn: f64,
    w: f64,
    zeta: f64,
) -> ((f64, f64), (f64, f64)) {
    let root = sqrt(1.0 - zeta * zeta);
    let (mut c, mut s, mut dc, mut ds) = (0.0, 0.0, 0.0, 0.0);
    for (a, t) in pairs {
        let (decay, phase) = (zeta * (t - tn), root * t);
        let m = a * exp(w * decay);
        let (co, si) = (m * cos(w * phase), m * sin(w * phase));
        c += co;
        s += si;
        // d/dw of m e^{i w phase} = (decay + i phase) m e^{i w phase}
        dc += decay * co - phase * si;
        ds += decay * si + phase * co;
    }
    ((c, s), (dc, ds))
}

/// Validate an evaluation mode: `w` finite > 0, `zeta` in `[0, 1)`.
pub(crate) fn check_mode(w: f64, zeta: f64) -> Result<(), ShaperError> {
    check_frequency(w)?;
    check_damping(zeta, DampingRange::UNDERDAMPED, "the evaluated mode")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_validation() {
        assert_eq!(Impulses::custom(&[], &[]), Err(ShaperError::EmptyImpulses));
        assert!(matches!(
            Impulses::custom(&[0.5, 0.6], &[0.0, 1.0]),
            Err(ShaperError::AmplitudeSum { .. })
        ));
        assert!(matches!(
            Impulses::custom(&[0.5, 0.5], &[0.0]),
            Err(ShaperError::LengthMismatch { .. })
        ));
        assert!(matches!(
            Impulses::custom(&[0.5, 0.5], &[1.0, 0.5]),
            Err(ShaperError::Impulse { index: 1, .. })
        ));
        assert!(matches!(
            Impulses::custom(&[0.5, 0.5], &[-1.0, 0.5]),
            Err(ShaperError::Impulse { index: 0, .. })
        ));
        assert!(matches!(
            Impulses::custom(&[f64::NAN, 1.0], &[0.0, 0.5]),
            Err(ShaperError::Impulse { .. })
        ));
        let many = [1.0 / 17.0; 17];
        assert!(matches!(
            Impulses::custom(&many, &[0.0; 17]),
            Err(ShaperError::TooManyImpulses { .. })
        ));
        let ok = Impulses::custom(&[0.25, 0.5, 0.25], &[0.0, 0.1, 0.2]).unwrap();
        assert_eq!(ok.len(), 3);
        assert!((ok.group_delay() - 0.1).abs() < 1e-15);
        assert_eq!(ok.duration(), 0.2);
        assert!(ok.design_mode().is_none());
    }

    #[test]
    fn identity_leaves_full_vibration() {
        let v = Impulses::IDENTITY.residual_vibration(5.0, 0.1).unwrap();
        assert!((v - 1.0).abs() < 1e-15);
        assert!(Impulses::IDENTITY.residual_vibration(0.0, 0.1).is_err());
        assert!(Impulses::IDENTITY.residual_vibration(1.0, 1.0).is_err());
    }

    #[test]
    fn derivative_matches_finite_difference() {
        let imp = Impulses::custom(&[0.3, 0.5, 0.2], &[0.0, 0.31, 0.66]).unwrap();
        for w in [3.0, 7.0, 9.62, 15.0] {
            let h = 1e-6;
            let fd = (imp.residual_vibration(w + h, 0.1).unwrap()
                - imp.residual_vibration(w - h, 0.1).unwrap())
                / (2.0 * h);
            assert!(
                (fd - imp.residual_derivative(w, 0.1).unwrap()).abs() < 1e-6,
                "w {w}"
            );
        }
    }
}
