//! The ranges a mode's inputs must lie in, and the checks that hold them: the leaf every
//! constructor of the crate validates with, so each limit is written once.

use crate::error::ShaperError;

/// The damping ratios a design (or a model) accepts: `[0, max)`, or `[0, max]` when `inclusive`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DampingRange {
    /// The largest damping ratio, accepted or not by `inclusive`.
    pub max: f64,
    /// Whether `max` itself is accepted.
    pub inclusive: bool,
}

impl DampingRange {
    /// Every underdamped or undamped mode, `[0, 1)`: what the closed forms cover.
    pub const UNDERDAMPED: DampingRange = DampingRange {
        max: 1.0,
        inclusive: false,
    };

    /// `[0, max]`: a curve fit's published range.
    pub(crate) const fn up_to(max: f64) -> DampingRange {
        DampingRange {
            max,
            inclusive: true,
        }
    }

    /// Whether `zeta` lies in the range (NaN does not).
    pub fn contains(self, zeta: f64) -> bool {
        let below = if self.inclusive {
            zeta <= self.max
        } else {
            zeta < self.max
        };
        zeta.is_finite() && zeta >= 0.0 && below
    }
}

/// Accept `value` when it is finite and strictly positive.
pub(crate) fn positive(value: f64) -> bool {
    value.is_finite() && value > 0.0
}

/// Check a natural frequency (rad/s).
pub(crate) fn check_frequency(value: f64) -> Result<f64, ShaperError> {
    if positive(value) {
        Ok(value)
    } else {
        Err(ShaperError::Frequency { value })
    }
}

/// Check a damping ratio against `range`, blaming `what` (the design or model) when it is outside.
pub(crate) fn check_damping(
    value: f64,
    range: DampingRange,
    what: &'static str,
) -> Result<f64, ShaperError> {
    if range.contains(value) {
        Ok(value)
    } else {
        Err(ShaperError::Damping {
            value,
            max: range.max,
            max_inclusive: range.inclusive,
            what,
        })
    }
}
