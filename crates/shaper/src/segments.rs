//! A shaped ramp as constant-velocity segments: the form a servo's "goal position + profile
//! velocity" interface takes (the seed paper's Table 2: docs/reference.md, *Shaped ramp and time
//! penalty*).
//!
//! A ramp of duration `T = distance / velocity` convolved with impulses `A_i` at `t_i` is piecewise
//! linear, with breakpoints at every `t_i` and `t_i + T` and, between them, the velocity
//! `velocity * sum(A_i of the ramps in progress)`.

use crate::error::ShaperError;
use crate::impulses::{Impulses, MAX_IMPULSES};

/// Capacity of a [`Segments`] list: one segment between each pair of the `2 n` breakpoints.
pub const MAX_SEGMENTS: usize = 2 * MAX_IMPULSES;

/// One constant-velocity piece of a shaped move.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Segment {
    /// Start time (s) after the move's start.
    pub start: f64,
    /// End time (s): the next segment's start.
    pub end: f64,
    /// Position at the start (rad), relative to the move's start.
    pub from: f64,
    /// Position at the end (rad).
    pub to: f64,
    /// Signed velocity (rad/s); 0 for a hold between two widely spaced impulses.
    pub velocity: f64,
}

/// The segments of one shaped move, stored inline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segments {
    len: usize,
    items: [Segment; MAX_SEGMENTS],
    end: f64,
}

impl Segments {
    /// The segments, in time order.
    pub fn as_slice(&self) -> &[Segment] {
        &self.items[..self.len]
    }

    /// When the shaped move ends (s): the ramp's duration plus the shaper's.
    pub fn end_time(&self) -> f64 {
        self.end
    }
}

/// Shape a ramp of `distance` (rad, either sign) at `velocity` (rad/s, > 0) with `impulses`.
///
/// Breakpoints closer than 1e-12 s are merged, so a ramp exactly as long as an impulse spacing
/// gives one segment there, not a zero-length one.
pub fn shaped_ramp(
    impulses: &Impulses,
    distance: f64,
    velocity: f64,
) -> Result<Segments, ShaperError> {
    if !(distance.is_finite() && distance != 0.0) {
        return Err(ShaperError::Distance { value: distance });
    }
    if !crate::limits::positive(velocity) {
        return Err(ShaperError::Velocity { value: velocity });
    }
    let ramp = distance.abs() / velocity;
    let v = velocity * distance.signum();
    let (amp, time) = (impulses.amplitudes(), impulses.times());

    // Breakpoints: every t_i and t_i + T, sorted, near-duplicates merged.
    let mut points = [0.0; 2 * MAX_IMPULSES];
    let n = amp.len();
    for i in 0..n {
        points[2 * i] = time[i];
        points[2 * i + 1] = time[i] + ramp;
    }
    let points = &mut points[..2 * n];
    points.sort_unstable_by(f64::total_cmp);
    let mut m = 0;
    for i in 0..points.len() {
        if m == 0 || points[i] - points[m - 1] > 1e-12 {
            points[m] = points[i];
            m += 1;
        }
    }

    // The shaped position at t, exactly: sum of clipped ramps.
    let position = |t: f64| -> f64 {
        amp.iter()
            .zip(time)
            .map(|(a, ti)| a * v * (t - ti).clamp(0.0, ramp))
            .sum()
    };
    let mut out = Segments {
        len: 0,
        items: [Segment::default(); MAX_SEGMENTS],
        end: points[m - 1],
    };
    for w in points[..m].windows(2) {
        let (start, stop) = (w[0], w[1]);
        let mid = 0.5 * (start + stop);
        let active: f64 = amp
            .iter()
            .zip(time)
            .filter(|(_, &ti)| ti <= mid && mid < ti + ramp)
            .map(|(a, _)| a)
            .sum();
        out.items[out.len] = Segment {
            start,
            end: stop,
            from: position(start),
            to: position(stop),
            velocity: v * active,
        };
        out.len += 1;
    }
    Ok(out)
}
