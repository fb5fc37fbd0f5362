//! Robustness of a shaper: residual vibration over a frequency range, and the band of frequencies
//! around the design point where it stays under a tolerance (the usual "5 % insensitivity").

use crate::error::ShaperError;
use crate::impulses::{check_mode, Impulses};

/// Fill `out` with `V(w, zeta)` at `out.len()` frequencies spaced evenly from `from` to `to`
/// (rad/s, both included; a single slot gets `from`). Returns the frequency step.
pub fn sensitivity_curve(
    impulses: &Impulses,
    zeta: f64,
    from: f64,
    to: f64,
    out: &mut [f64],
) -> Result<f64, ShaperError> {
    if !(from.is_finite() && to.is_finite() && from >= 0.0 && from < to) || out.is_empty() {
        return Err(ShaperError::Range { from, to });
    }
    check_mode(to, zeta)?;
    let step = if out.len() > 1 {
        (to - from) / (out.len() - 1) as f64
    } else {
        0.0
    };
    for (i, v) in out.iter_mut().enumerate() {
        // V at w = 0 is the static case: no vibration is excited (the limit of the formula is 1 for
        // a unit-sum list, which is the right value: a slow mode follows the command).
        let w = (from + step * i as f64).max(f64::MIN_POSITIVE);
        *v = impulses.residual_vibration(w, zeta)?;
    }
    Ok(step)
}

/// The frequencies (rad/s) around a point between which `V <= tolerance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    /// Lower edge (rad/s).
    pub low: f64,
    /// Upper edge (rad/s).
    pub high: f64,
}

impl Band {
    /// Width relative to `w0`, e.g. 0.287 for ZVD at 5 %.
    pub fn relative_width(&self, w0: f64) -> f64 {
        (self.high - self.low) / w0
    }
}

/// Relative scan step: fine enough not to step over the narrowest band of any design (ZV's is 6 %
/// wide) nor over a dip of the multi-hump shapers.
const SCAN_STEP: f64 = 1e-3;
/// Highest frequency scanned, as a multiple of `w0`.
const SCAN_MAX: f64 = 20.0;

/// How far above the tolerance the design point itself may sit: an EI design point is a hump of
/// height `vtol` (exactly, or within the curve fit's error), and its band spans the outer crossings.
const HUMP_ALLOWANCE: f64 = 1.2;
/// How far from `w0` (relative) the scan looks for the dips either side of such a hump.
const HUMP_REACH: f64 = 0.3;

/// The band around `w0` (rad/s) where `V(w, zeta) <= tolerance`, for a mode of damping `zeta`.
///
/// Scans outward from `w0` in steps of 0.1 % of `w0` until `V` exceeds the tolerance, then
/// bisects each edge to full precision. A design point on a hump of at most 1.2 times the tolerance
/// (the extra-insensitive shapers, whose `V(w0)` *is* the tolerance) counts as inside when there
/// is a point under the tolerance within 30 % on each side; then the band runs between the outer
/// crossings. Fails if `V(w0)` is higher. An edge not found below `w0 * 1e-3` (resp. above
/// `20 w0`) is reported at that limit.
pub fn band(impulses: &Impulses, w0: f64, zeta: f64, tolerance: f64) -> Result<Band, ShaperError> {
    check_mode(w0, zeta)?;
    if !(tolerance > 0.0 && tolerance < 1.0) {
        return Err(ShaperError::Tolerance {
            value: tolerance,
            max: 1.0,
            what: "a band tolerance",
        });
    }
    let excess = |w: f64| impulses.residual_vibration(w, zeta).map(|v| v - tolerance);
    let at = excess(w0)? + tolerance;
    let on_hump = at > tolerance;
    let not_within = ShaperError::NotWithinTolerance {
        residual: at,
        tolerance,
    };
    if at > HUMP_ALLOWANCE * tolerance {
        return Err(not_within);
    }
    let edge = |dir: f64, limit: f64| -> Result<f64, ShaperError> {
        let mut inside = None;
        let mut k = 1.0;
        loop {
            let w = w0 * (1.0 + dir * SCAN_STEP * k);
            if (dir < 0.0 && w <= limit) || (dir > 0.0 && w >= limit) {
                return inside.map(|_| limit).ok_or(not_within);
            }
            let over = excess(w)? > 0.0;
            match (over, inside) {
                (false, _) => inside = Some(w),
                (true, Some(i)) => return bisect(&excess, i, w),
                (true, None) if !on_hump => return bisect(&excess, w0, w),
                (true, None) if SCAN_STEP * k > HUMP_REACH => return Err(not_within),
                (true, None) => {}
            }
            k += 1.0;
        }
    };
    Ok(Band {
        low: edge(-1.0, w0 * SCAN_STEP)?,
        high: edge(1.0, w0 * SCAN_MAX)?,
    })
}

/// The crossing between `inside` (excess <= 0) and `outside` (excess > 0).
fn bisect(
    excess: &impl Fn(f64) -> Result<f64, ShaperError>,
    mut inside: f64,
    mut outside: f64,
) -> Result<f64, ShaperError> {
    for _ in 0..100 {
        let mid = 0.5 * (inside + outside);
        if mid == inside || mid == outside {
            break;
        }
        if excess(mid)? > 0.0 {
            outside = mid;
        } else {
            inside = mid;
        }
    }
    Ok(inside)
}
