//! Typed errors: every invalid input names the offending value and the range it must lie in.

use core::fmt;

/// Why a model, design, sensitivity query, streaming shaper or segment list could not be built.
///
/// Every variant carries the rejected value so that a tool can print one line that says what was
/// wrong and what would be accepted; nothing in this crate panics or returns NaN on bad input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShaperError {
    /// A natural or evaluation frequency that is not finite or not positive (rad/s).
    Frequency {
        /// The rejected value.
        value: f64,
    },
    /// A damping ratio outside what the model or the design's curve fit covers.
    Damping {
        /// The rejected value.
        value: f64,
        /// The largest accepted value.
        max: f64,
        /// Whether `max` itself is accepted.
        max_inclusive: bool,
        /// The design or model that imposes the limit.
        what: &'static str,
    },
    /// A vibration tolerance outside the range the design supports.
    Tolerance {
        /// The rejected value.
        value: f64,
        /// The largest accepted value.
        max: f64,
        /// Why the limit exists (e.g. the curve fit's validity).
        what: &'static str,
    },
    /// A custom impulse list with no impulses.
    EmptyImpulses,
    /// A custom impulse list longer than [`crate::MAX_IMPULSES`].
    TooManyImpulses {
        /// The requested length.
        len: usize,
        /// The capacity.
        max: usize,
    },
    /// A custom impulse list whose amplitude and time slices differ in length.
    LengthMismatch {
        /// Number of amplitudes.
        amplitudes: usize,
        /// Number of times.
        times: usize,
    },
    /// An impulse with a non-finite amplitude, or a time that is negative, non-finite or before
    /// the previous impulse's.
    Impulse {
        /// Index of the impulse in the list.
        index: usize,
        /// Its amplitude.
        amplitude: f64,
        /// Its time (s).
        time: f64,
    },
    /// Amplitudes that do not sum to 1 (the shaped command must end where the reference ends).
    AmplitudeSum {
        /// The actual sum.
        sum: f64,
    },
    /// A shaper type name that is not one of [`crate::ShaperType::ALL`]'s.
    UnknownType(UnknownName),
    /// A sample rate that is not finite or not positive (Hz).
    SampleRate {
        /// The rejected value.
        value: f64,
    },
    /// A time step that is not finite or not positive (s).
    TimeStep {
        /// The rejected value.
        value: f64,
    },
    /// A streaming shaper's ring buffer too short for the design's duration at the sample rate.
    BufferTooShort {
        /// Samples the design needs (duration * rate + 2).
        needed: usize,
        /// Samples the buffer holds.
        len: usize,
    },
    /// A frequency range that is empty, reversed or not finite, or an empty output buffer.
    Range {
        /// Start of the range (rad/s).
        from: f64,
        /// End of the range (rad/s).
        to: f64,
    },
    /// A band was asked around a point where V already exceeds the tolerance.
    NotWithinTolerance {
        /// V at the point (fraction).
        residual: f64,
        /// The tolerance (fraction).
        tolerance: f64,
    },
    /// A ramp distance that is zero or not finite (rad).
    Distance {
        /// The rejected value.
        value: f64,
    },
    /// A ramp velocity that is not finite or not positive (rad/s).
    Velocity {
        /// The rejected value.
        value: f64,
    },
    /// The pole-matched split cannot sample a mode at or above the Nyquist frequency.
    AboveNyquist {
        /// Damped frequency of the design mode (rad/s).
        wd: f64,
        /// Sample rate (Hz).
        rate: f64,
    },
    /// The pole-matched (Murphy-Watanabe) split needs the mode an impulse list was designed for; a
    /// custom list has none.
    NoDesignMode,
    /// The iterative solution of a design (UM-ZV times) did not converge.
    NoConvergence {
        /// The design.
        what: &'static str,
    },
}

impl fmt::Display for ShaperError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ShaperError::*;
        match *self {
            Frequency { value } => {
                write!(f, "frequency {value} rad/s is invalid: it must be finite and > 0")
            }
            Damping { value, max, max_inclusive, what } => {
                let close = if max_inclusive { ']' } else { ')' };
                write!(f, "damping ratio zeta = {value} is out of range for {what}: allowed [0, {max}{close}")
            }
            Tolerance { value, max, what } => {
                write!(f, "vibration tolerance vtol = {value} is out of range: allowed (0, {max}] ({what})")
            }
            EmptyImpulses => write!(f, "impulse list is empty: at least 1 impulse is needed"),
            TooManyImpulses { len, max } => {
                write!(f, "impulse list has {len} impulses: at most {max} are allowed")
            }
            LengthMismatch { amplitudes, times } => write!(
                f,
                "impulse list has {amplitudes} amplitudes but {times} times: the counts must match"
            ),
            Impulse { index, amplitude, time } => write!(
                f,
                "impulse {index} (amplitude {amplitude}, time {time} s) is invalid: amplitudes must be \
                 finite, times finite, >= 0 and non-decreasing"
            ),
            AmplitudeSum { sum } => {
                write!(f, "impulse amplitudes sum to {sum}: they must sum to 1 (within 1e-9)")
            }
            UnknownType(name) => {
                write!(f, "unknown shaper type `{name}`: valid types are ")?;
                for (i, valid) in name.valid.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    f.write_str(valid)?;
                }
                Ok(())
            }
            SampleRate { value } => {
                write!(f, "sample rate {value} Hz is invalid: it must be finite and > 0")
            }
            TimeStep { value } => write!(f, "time step {value} s is invalid: it must be finite and > 0"),
            BufferTooShort { needed, len } => write!(
                f,
                "ring buffer of {len} samples is too short for this shaper: at least {needed} are needed"
            ),
            Range { from, to } => write!(
                f,
                "frequency range {from} .. {to} rad/s is invalid: it must be finite with 0 <= from < to, \
                 and the output buffer non-empty"
            ),
            NotWithinTolerance { residual, tolerance } => write!(
                f,
                "residual vibration {residual} at the design point exceeds the tolerance {tolerance}: \
                 there is no band around it"
            ),
            Distance { value } => {
                write!(f, "distance {value} rad is invalid: it must be finite and non-zero")
            }
            Velocity { value } => {
                write!(f, "velocity {value} rad/s is invalid: it must be finite and > 0")
            }
            AboveNyquist { wd, rate } => write!(
                f,
                "design mode wd = {wd} rad/s is at or above the Nyquist frequency of {rate} Hz: it must \
                 be below pi * rate = {} rad/s",
                core::f64::consts::PI * rate
            ),
            NoDesignMode => write!(
                f,
                "the pole-matched split needs a designed shaper (a custom impulse list has no design \
                 mode): use the linear split"
            ),
            NoConvergence { what } => write!(f, "the {what} design did not converge"),
        }
    }
}

impl core::error::Error for ShaperError {}

/// A rejected shaper name, kept inline (no allocation) and cut to 32 bytes, for the error message.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct UnknownName {
    buf: [u8; 32],
    len: usize,
    /// The names that would have been accepted, for the message.
    valid: &'static [&'static str],
}

impl UnknownName {
    /// `s`, refused because it is none of `valid`.
    pub(crate) fn new(s: &str, valid: &'static [&'static str]) -> Self {
        let mut len = s.len().min(32);
        while !s.is_char_boundary(len) {
            len -= 1;
        }
        let mut buf = [0; 32];
        buf[..len].copy_from_slice(&s.as_bytes()[..len]);
        UnknownName { buf, len, valid }
    }

    /// The (possibly shortened) name as given.
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl fmt::Display for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Debug for UnknownName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}
