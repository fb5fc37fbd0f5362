//! Bus-time budget: whether the configured baud rate, servo count and loop rates fit the control
//! tick (REFERENCE.md section 5).
//!
//! Model, per control tick: one sync write of the goal positions (`14 + 5 N` bytes) and, every
//! `rate_hz / state_hz` ticks, one sync read of the state block (`14 + N` bytes out; per servo its
//! return delay, a firmware turnaround and a status packet of `11 + STATE_BYTES` bytes; plus the
//! USB-serial adapter's round-trip allowance). The read is spread over the ticks between two reads,
//! so the mean bus time per tick is `write + read * state_hz / rate_hz`; it must stay within
//! [`BUDGET_FRACTION`] of the tick so that jitter and retries have room.

use serde::Serialize;

/// Bytes of the per-servo state block read at the state rate: Present Current (126) through
/// Present Temperature (146), inclusive.
pub const STATE_BYTES: u32 = 21;
/// Firmware turnaround per replying servo, on top of its return delay (us).
pub const TURNAROUND_US: f64 = 50.0;
/// Share of the tick the bus may be busy on average.
pub const BUDGET_FRACTION: f64 = 0.8;
/// Bits on the wire per byte (8N1).
const BITS_PER_BYTE: f64 = 10.0;

/// The inputs of the budget, as configured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusLoad {
    /// Baud rate (bit/s).
    pub baud: u32,
    /// Number of servos on the bus.
    pub servos: u32,
    /// Control rate (Hz): one sync write per tick.
    pub rate_hz: u32,
    /// State rate (Hz): one sync read every `rate_hz / state_hz` ticks.
    pub state_hz: u32,
    /// The servos' return delay (us).
    pub return_delay_us: u32,
    /// Extra time per read round trip for the USB-serial adapter (us).
    pub usb_allowance_us: u32,
}

/// The bus time a [`BusLoad`] needs, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BusBudget {
    /// Sync write of the goal positions, every tick (us).
    pub write_us: f64,
    /// One whole sync read transaction: instruction, every reply, USB allowance (us).
    pub read_us: f64,
    /// Mean bus time per tick (us).
    pub mean_us: f64,
    /// Tick period (us).
    pub tick_us: f64,
    /// The most the bus may be busy per tick on average: `BUDGET_FRACTION * tick_us` (us).
    pub allowed_us: f64,
}

impl BusBudget {
    /// Whether the load fits.
    pub fn fits(&self) -> bool {
        self.mean_us <= self.allowed_us
    }
}

impl BusLoad {
    /// The bus time this load needs.
    pub fn budget(&self) -> BusBudget {
        let byte_us = BITS_PER_BYTE * 1e6 / f64::from(self.baud);
        let n = f64::from(self.servos);
        let write_us = (14.0 + 5.0 * n) * byte_us;
        let reply_us =
            f64::from(self.return_delay_us) + TURNAROUND_US + f64::from(11 + STATE_BYTES) * byte_us;
        let read_us = (14.0 + n) * byte_us + n * reply_us + f64::from(self.usb_allowance_us);
        let mean_us = write_us + read_us * f64::from(self.state_hz) / f64::from(self.rate_hz);
        let tick_us = 1e6 / f64::from(self.rate_hz);
        BusBudget {
            write_us,
            read_us,
            mean_us,
            tick_us,
            allowed_us: BUDGET_FRACTION * tick_us,
        }
    }

    /// What would make a load that does not fit fit, as advice naming the config keys; `None`
    /// when it fits already.
    pub fn advice(&self) -> Option<String> {
        let b = self.budget();
        if b.fits() {
            return None;
        }
        let mut fixes = Vec::new();
        if let Some(baud) = SERVO_BAUDS
            .iter()
            .copied()
            .find(|&baud| baud > self.baud && BusLoad { baud, ..*self }.budget().fits())
        {
            fixes.push(format!("raise bus.baud to {baud}"));
        }
        if let Some(state_hz) = divisors_desc(self.rate_hz).find(|&s| {
            s < self.state_hz
                && BusLoad {
                    state_hz: s,
                    ..*self
                }
                .budget()
                .fits()
        }) {
            fixes.push(format!("lower loop.state_hz to {state_hz}"));
        }
        if self.return_delay_us > 0
            && (BusLoad {
                return_delay_us: 0,
                ..*self
            })
            .budget()
            .fits()
        {
            fixes.push(
                "set bus.return_delay_us = 0 (and the servos' Return Delay Time, address 9)".into(),
            );
        }
        if let Some(rate_hz) = (1..self.rate_hz).rev().find(|&r| {
            r % 10 == 0
                && self.state_hz <= r
                && r % self.state_hz == 0
                && BusLoad {
                    rate_hz: r,
                    ..*self
                }
                .budget()
                .fits()
        }) {
            fixes.push(format!("lower loop.rate_hz to {rate_hz}"));
        }
        let fixes = if fixes.is_empty() {
            "use fewer servos on this bus".to_owned()
        } else {
            fixes.join(", or ")
        };
        Some(format!(
            "the bus cannot carry this load: with {n} servo{plural} at {baud} baud it is busy {mean:.0} us of \
             each {tick:.0} us tick on average (sync write {w:.0} us every tick + sync read {r:.0} us at {s} Hz), over the \
             {pct:.0} % budget of {allowed:.0} us; {fixes}",
            n = self.servos,
            plural = if self.servos == 1 { "" } else { "s" },
            baud = self.baud,
            mean = b.mean_us,
            tick = b.tick_us,
            w = b.write_us,
            r = b.read_us,
            s = self.state_hz,
            pct = BUDGET_FRACTION * 100.0,
            allowed = b.allowed_us,
        ))
    }
}

/// The baud rates an MX-64(2.0) supports (control table address 8), ascending.
pub const SERVO_BAUDS: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// The divisors of `n`, largest first.
fn divisors_desc(n: u32) -> impl Iterator<Item = u32> {
    (1..=n).rev().filter(move |d| n % d == 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn four_servos(baud: u32) -> BusLoad {
        BusLoad {
            baud,
            servos: 4,
            rate_hz: 1000,
            state_hz: 1000,
            return_delay_us: 0,
            usb_allowance_us: 0,
        }
    }

    #[test]
    fn wire_times_match_the_reference_table() {
        // REFERENCE.md section 5: sync write 34 B = 340 us at 1 Mbps, 85 us at 4 Mbps.
        let b = four_servos(1_000_000).budget();
        assert!((b.write_us - 340.0).abs() < 1e-9);
        assert!((four_servos(4_000_000).budget().write_us - 85.0).abs() < 1e-9);
        // Read: 18 B out + 4 x (50 us + 32 B) = 180 + 200 + 1280 us.
        assert!((b.read_us - (180.0 + 200.0 + 1280.0)).abs() < 1e-9);
    }

    #[test]
    fn a_full_read_every_tick_does_not_fit_at_1_mbps_but_a_slower_state_rate_does() {
        let every_tick = four_servos(1_000_000);
        assert!(!every_tick.budget().fits());
        let advice = every_tick.advice().unwrap();
        assert!(advice.contains("raise bus.baud to"), "{advice}");
        assert!(advice.contains("lower loop.state_hz to"), "{advice}");
        let slower = BusLoad {
            state_hz: 200,
            ..every_tick
        };
        assert!(slower.budget().fits());
        assert_eq!(slower.advice(), None);
    }

    #[test]
    fn advised_fixes_do_fit() {
        let load = BusLoad {
            return_delay_us: 500,
            state_hz: 500,
            ..four_servos(1_000_000)
        };
        let advice = load.advice().unwrap();
        let state_hz: u32 = advice
            .split("lower loop.state_hz to ")
            .nth(1)
            .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
            .and_then(|s| s.parse().ok())
            .unwrap();
        assert!(BusLoad { state_hz, ..load }.budget().fits());
        assert!(
            !BusLoad {
                state_hz: state_hz + 1,
                ..load
            }
            .budget()
            .fits()
                || 1000 % (state_hz + 1) != 0
        );
    }
}
