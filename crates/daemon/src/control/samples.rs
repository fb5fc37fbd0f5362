//! The control loop's one time base: a grid of sample instants on the monotonic clock, one every
//! `1 / loop.rate_hz` s.
//!
//! What moves (ramps, shapers, strike holds, timetagged actions) is computed sample by sample
//! on this grid, at the sample's own instant, however the host ran the loop: a tick that wakes
//! late steps every sample it missed before it writes the goal of the present one, so a shaped
//! move takes the same physical time on a busy laptop as on the virtual clock. The control
//! thread sleeps to the grid's instants too, so that a tick on time steps exactly one sample.
//!
//! The grid is absolute (sample `k` at `k / rate` s of the monotonic clock), so every party that
//! asks (the core, the thread, a test's virtual clock) agrees on it without exchanging an origin.

/// The sample grid of one control rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleClock {
    rate_hz: u32,
    /// The period in whole ns when the rate divides a second (1 kHz: 1 000 000), so that the
    /// control loop's conversions are one multiplication; 0 when it does not.
    period_ns: u64,
}

const NS_PER_S: u128 = 1_000_000_000;

impl SampleClock {
    /// The grid of `rate_hz` samples a second (at least 1).
    pub fn new(rate_hz: u32) -> Self {
        let rate_hz = rate_hz.max(1);
        let exact = NS_PER_S.is_multiple_of(u128::from(rate_hz));
        SampleClock {
            rate_hz,
            period_ns: if exact {
                (NS_PER_S / u128::from(rate_hz)) as u64
            } else {
                0
            },
        }
    }

    /// Samples a second.
    pub fn rate_hz(self) -> u32 {
        self.rate_hz
    }

    /// The sample period, s.
    pub fn period_s(self) -> f64 {
        1.0 / f64::from(self.rate_hz)
    }

    /// The index of the latest sample due at or before `t_ns`.
    pub fn index_at(self, t_ns: u64) -> u64 {
        if let Some(k) = t_ns.checked_div(self.period_ns) {
            return k;
        }
        (u128::from(t_ns) * u128::from(self.rate_hz) / NS_PER_S) as u64
    }

    /// When sample `k` is due: the first nanosecond at or after `k / rate` s.
    pub fn time_of(self, k: u64) -> u64 {
        if self.period_ns > 0 {
            return k.saturating_mul(self.period_ns);
        }
        (u128::from(k) * NS_PER_S).div_ceil(u128::from(self.rate_hz)) as u64
    }

    /// The instant of the latest sample due at or before `t_ns`.
    pub fn at_or_before(self, t_ns: u64) -> u64 {
        self.time_of(self.index_at(t_ns))
    }

    /// The first sample instant after `t_ns`: when the control thread wakes next.
    pub fn next_after(self, t_ns: u64) -> u64 {
        self.time_of(self.index_at(t_ns) + 1)
    }

    /// Whole samples in `ms` milliseconds (rounded up).
    pub fn samples_in_ms(self, ms: u32) -> u64 {
        (u64::from(ms) * u64::from(self.rate_hz)).div_ceil(1000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_1_khz_grid_is_whole_milliseconds() {
        let c = SampleClock::new(1000);
        assert_eq!(c.time_of(3), 3_000_000);
        assert_eq!(c.index_at(2_999_999), 2);
        assert_eq!(c.index_at(3_000_000), 3);
        assert_eq!(c.next_after(3_000_000), 4_000_000);
        assert_eq!(c.next_after(3_999_999), 4_000_000);
        assert_eq!(c.at_or_before(3_500_000), 3_000_000);
        assert_eq!(c.samples_in_ms(250), 250);
        assert_eq!(SampleClock::new(300).samples_in_ms(250), 75);
    }

    proptest! {
        /// Every sample's instant indexes back to it, the nanosecond before it to the sample
        /// before, at any rate the configuration accepts and an uptime of up to 99 days.
        #[test]
        fn sample_instants_and_indices_invert(rate in 50u32..=2000, k in 1u64..(1u64 << 34)) {
            let c = SampleClock::new(rate);
            let t = c.time_of(k);
            prop_assert_eq!(c.index_at(t), k);
            prop_assert_eq!(c.index_at(t - 1), k - 1);
            prop_assert!(c.next_after(t) > t);
            prop_assert_eq!(c.index_at(c.next_after(t)), k + 1);
        }
    }
}
