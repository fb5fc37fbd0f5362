//! Bus-time budget: whether the configured baud rate, servo count and loop rates fit the control
//! tick, and how the control loop splits the state read so that each part fits one.
//!
//! Model, per control tick: one sync write of the goal positions and, `state_hz` times a second,
//! one sync read of the state block ([`STATE_ADDRESS`], [`STATE_BYTES`]): the request, then per
//! servo its return delay, the firmware turnaround and its status packet (or, by fast sync read,
//! one turnaround and return delay and one combined packet). Packet lengths and wire
//! times come from [`dynamixel::timing`]. The read is split-phase: its request goes out after a
//! tick's goal write and its replies are taken at later ticks, so no tick waits for them, and the
//! next write waits only until they have left the wire. Two things must hold:
//!
//! - **The wire:** the mean bus time per tick, `write + read * state_hz / rate_hz`, stays within
//!   [`BUDGET_FRACTION`] of the tick, so that jitter and retries have room; a read too long to
//!   sit beside a tick's write is split into groups that each do ([`state_read_groups`]).
//! - **The round trip:** the USB-serial adapter delays when the host sees the replies (its
//!   latency timer, `bus.usb_allowance_us`), not the tick: but a group's read, its bus time plus
//!   that allowance, must be over before the next group's is due, or the readings fall behind
//!   `state_hz`.

use std::time::Duration;

use dynamixel::instruction::{self, ReadKind};
use dynamixel::table::{self, mx64};
use dynamixel::timing::{self, Timing};
use serde::Serialize;

/// First register of the per-servo state block read at the state rate: Present Current.
pub const STATE_ADDRESS: u16 = mx64::PRESENT_CURRENT.address;
/// Bytes of the state block: Present Current through Present Temperature, one contiguous read.
pub const STATE_BYTES: u16 = mx64::PRESENT_TEMPERATURE.end() - STATE_ADDRESS;
/// Share of the tick the bus may be busy on average.
pub const BUDGET_FRACTION: f64 = 0.8;

/// A duration in microseconds, exact for whole nanoseconds.
fn micros(d: Duration) -> f64 {
    d.as_nanos() as f64 / 1e3
}

/// Bus time of the per-tick sync write of `servos` goal positions.
pub fn goal_write_time(baud: u32, servos: usize) -> Duration {
    let goal = usize::from(mx64::GOAL_POSITION.size);
    timing::wire_time(instruction::sync_write_len(servos, goal), baud)
}

/// Bus time of one sync read (of `kind`) of `servos` state blocks. Without the USB allowance:
/// that only delays when the host sees the replies, the wire is free meanwhile.
pub fn state_read_time(kind: ReadKind, baud: u32, servos: usize, t: &Timing) -> Duration {
    t.sync_read_time(kind, baud, servos, usize::from(STATE_BYTES))
}

/// Into how many groups the control loop splits the state read of `servos` servos at `rate_hz`,
/// reading one group per tick at the start of each state cycle: the fewest groups such that one
/// group's read fits in [`BUDGET_FRACTION`] of the tick beside the goal write (one servo per
/// group when not even that fits).
pub fn state_read_groups(
    kind: ReadKind,
    baud: u32,
    servos: usize,
    rate_hz: u32,
    t: &Timing,
) -> usize {
    let tick_us = 1e6 / f64::from(rate_hz.max(1));
    let allowed_us = BUDGET_FRACTION * tick_us - micros(goal_write_time(baud, servos));
    let per_group = (1..=servos)
        .rev()
        .find(|&k| micros(state_read_time(kind, baud, k, t)) <= allowed_us)
        .unwrap_or(1);
    servos.div_ceil(per_group).max(1)
}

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
    /// How the state is read: sync read, or fast sync read.
    pub state_read: ReadKind,
}

/// The bus time a [`BusLoad`] needs, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BusBudget {
    /// Sync write of the goal positions, every tick (us).
    pub write_us: f64,
    /// The whole state read's bus time: instruction and every reply, all groups (us).
    pub read_us: f64,
    /// Mean bus time per tick (us).
    pub mean_us: f64,
    /// Tick period (us).
    pub tick_us: f64,
    /// The most the bus may be busy per tick on average: `BUDGET_FRACTION * tick_us` (us).
    pub allowed_us: f64,
    /// Groups the state read is split into, read one after the other.
    pub read_groups: usize,
    /// One group's read from its request to the last reply the host sees: its bus time plus
    /// the USB allowance (us).
    pub round_trip_us: f64,
    /// Time between two groups' reads: the state period over the groups (us).
    pub read_interval_us: f64,
}

impl BusBudget {
    /// Whether the load fits: the wire on average, and each read's round trip before the next.
    pub fn fits(&self) -> bool {
        self.mean_us <= self.allowed_us && self.round_trip_us <= self.read_interval_us
    }
}

impl BusLoad {
    /// The transport timing this load assumes: the configured return delay and USB allowance,
    /// the firmware's turnaround.
    pub fn timing(&self) -> Timing {
        Timing {
            return_delay: Duration::from_micros(u64::from(self.return_delay_us)),
            turnaround: timing::TURNAROUND,
            usb_allowance: Duration::from_micros(u64::from(self.usb_allowance_us)),
        }
    }

    /// The bus time this load needs.
    pub fn budget(&self) -> BusBudget {
        let (n, t) = (self.servos as usize, self.timing());
        let write_us = micros(goal_write_time(self.baud, n));
        let groups = self.read_groups();
        let per = n.div_ceil(groups);
        // Every group but perhaps the last has `per` servos; the whole read's bus time.
        let read_us: f64 = (0..groups)
            .map(|g| {
                micros(state_read_time(
                    self.state_read,
                    self.baud,
                    per.min(n - g * per),
                    &t,
                ))
            })
            .sum();
        let mean_us = write_us + read_us * f64::from(self.state_hz) / f64::from(self.rate_hz);
        let tick_us = 1e6 / f64::from(self.rate_hz);
        let state_us = if self.state_hz == 0 {
            f64::INFINITY
        } else {
            1e6 / f64::from(self.state_hz)
        };
        BusBudget {
            write_us,
            read_us,
            mean_us,
            tick_us,
            allowed_us: BUDGET_FRACTION * tick_us,
            read_groups: groups,
            round_trip_us: micros(
                state_read_time(self.state_read, self.baud, per, &t) + t.usb_allowance,
            ),
            read_interval_us: state_us / groups as f64,
        }
    }

    /// Into how many groups the control loop splits the state read ([`state_read_groups`]).
    pub fn read_groups(&self) -> usize {
        state_read_groups(
            self.state_read,
            self.baud,
            self.servos as usize,
            self.rate_hz,
            &self.timing(),
        )
    }

    /// What would make a load that does not fit fit, as advice naming the config keys; `None`
    /// when it fits already.
    pub fn advice(&self) -> Option<String> {
        let b = self.budget();
        if b.fits() {
            return None;
        }
        let mut fixes = Vec::new();
        if let Some(baud) = table::BAUD_RATES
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
        let plural = if self.servos == 1 { "" } else { "s" };
        if b.mean_us > b.allowed_us {
            return Some(format!(
                "the bus cannot carry this load: with {n} servo{plural} at {baud} baud it is busy {mean:.0} us of \
                 each {tick:.0} us tick on average (sync write {w:.0} us every tick + sync read {r:.0} us at {s} Hz), over the \
                 {pct:.0} % budget of {allowed:.0} us; {fixes}",
                n = self.servos,
                baud = self.baud,
                mean = b.mean_us,
                tick = b.tick_us,
                w = b.write_us,
                r = b.read_us,
                s = self.state_hz,
                pct = BUDGET_FRACTION * 100.0,
                allowed = b.allowed_us,
            ));
        }
        Some(format!(
            "the state reads cannot keep up: with {n} servo{plural} at {baud} baud each read ({g} \
             per cycle) takes {rt:.0} us from its request to its last reply seen (its bus time + \
             bus.usb_allowance_us = {allowance} us), longer than the {iv:.0} us between two reads at \
             loop.state_hz = {s}; {fixes}",
            n = self.servos,
            baud = self.baud,
            g = b.read_groups,
            rt = b.round_trip_us,
            allowance = self.usb_allowance_us,
            iv = b.read_interval_us,
            s = self.state_hz,
        ))
    }
}

/// The divisors of `n`, largest first.
fn divisors_desc(n: u32) -> impl Iterator<Item = u32> {
    (1..=n).rev().filter(move |d| n.is_multiple_of(*d))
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
            state_read: ReadKind::Plain,
        }
    }

    #[test]
    fn state_block_spans_current_to_temperature() {
        assert_eq!(STATE_ADDRESS, 126);
        assert_eq!(STATE_BYTES, 21);
    }

    #[test]
    fn wire_times_match_the_reference_table() {
        // docs/reference.md, *Timing on the wire*: sync write 34 B = 340 us at 1 Mbps, 85 us at 4 Mbps.
        let b = four_servos(1_000_000).budget();
        assert!((b.write_us - 340.0).abs() < 1e-9);
        let fast = four_servos(4_000_000).budget();
        assert!((fast.write_us - 85.0).abs() < 1e-9);
        // Read at 4 Mbps, one group: 18 B out + 4 x (50 us + 32 B) = 45 + 200 + 320 us.
        assert_eq!(fast.read_groups, 1);
        assert!((fast.read_us - (45.0 + 200.0 + 320.0)).abs() < 1e-9);
        // At 1 Mbps one servo a group (see below): 4 x (15 B out + 50 us + 32 B).
        assert_eq!(b.read_groups, 4);
        assert!((b.read_us - 4.0 * (150.0 + 50.0 + 320.0)).abs() < 1e-9);
    }

    /// The worked example of docs/design.md: 2 Mbps, 4 servos, state 200 Hz, a U2D2's 1 ms
    /// allowance. The allowance delays when a reading is seen, not the tick: the wire is busy
    /// 356 us a tick on average, and each group's round trip (1.5 ms) is over well before the
    /// next group's read, 2.5 ms later.
    #[test]
    fn a_fast_sync_read_waits_one_turnaround_and_sends_one_header() {
        // At 4 Mbps: the same 18 B out, 50 us once, and one packet of 8 B head + 4 x (4 B of
        // framing + 21 B) = 108 B, against the sync read's 45 + 200 + 320 us.
        let fast = BusLoad {
            state_read: ReadKind::Fast,
            ..four_servos(4_000_000)
        }
        .budget();
        assert_eq!(fast.read_groups, 1);
        assert!(
            (fast.read_us - (45.0 + 50.0 + 270.0)).abs() < 1e-9,
            "{fast:?}"
        );
    }

    #[test]
    fn the_adapters_allowance_counts_in_the_round_trip_not_on_the_wire() {
        let load = BusLoad {
            baud: 2_000_000,
            servos: 4,
            rate_hz: 1000,
            state_hz: 200,
            return_delay_us: 0,
            usb_allowance_us: 1000,
            state_read: ReadKind::Plain,
        };
        let b = load.budget();
        assert_eq!(b.read_groups, 2);
        assert!((b.write_us - 170.0).abs() < 1e-9, "{b:?}");
        // Two reads of two servos: 2 x (16 B out + 2 x (50 us + 32 B)) at 5 us a byte.
        assert!(
            (b.read_us - 2.0 * (80.0 + 100.0 + 320.0)).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b.mean_us - (170.0 + 1000.0 * 0.2)).abs() < 1e-9, "{b:?}");
        assert!((b.round_trip_us - 1500.0).abs() < 1e-9, "{b:?}");
        assert!((b.read_interval_us - 2500.0).abs() < 1e-9, "{b:?}");
        assert!(b.fits());
        // A 16 ms latency timer (the FTDI default) cannot keep 200 Hz: the advice says so.
        let slow = BusLoad {
            usb_allowance_us: 17_000,
            state_read: ReadKind::Plain,
            ..load
        };
        assert!(!slow.budget().fits());
        let advice = slow.advice().unwrap();
        assert!(
            advice.contains("cannot keep up") && advice.contains("lower loop.state_hz to"),
            "{advice}"
        );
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
        // The advice is the largest state rate that fits: the next divisor of the control rate
        // above it does not.
        let next = divisors_desc(load.rate_hz)
            .filter(|&d| d > state_hz)
            .last()
            .unwrap();
        assert!(
            !BusLoad {
                state_hz: next,
                ..load
            }
            .budget()
            .fits(),
            "advised {state_hz} Hz, but {next} Hz fits too"
        );
    }

    #[test]
    fn the_state_read_is_split_into_groups_that_fit_a_tick() {
        let t = four_servos(1_000_000).timing();
        // 4 Mbps: a read of all four (565 us) fits beside the 85 us write in 800 us.
        assert_eq!(
            state_read_groups(ReadKind::Plain, 4_000_000, 4, 1000, &t),
            1
        );
        // 2 Mbps: 4 servos take 930 us, 3 take 715 us, 2 take 500 us; 800 - 170 us leaves room
        // for 2.
        assert_eq!(
            state_read_groups(ReadKind::Plain, 2_000_000, 4, 1000, &t),
            2
        );
        // 1 Mbps: not even one servo (520 us) fits beside the 340 us write: one per tick.
        assert_eq!(
            state_read_groups(ReadKind::Plain, 1_000_000, 4, 1000, &t),
            4
        );
        // At 250 Hz a tick is 4 ms: everything fits at 1 Mbps.
        assert_eq!(state_read_groups(ReadKind::Plain, 1_000_000, 4, 250, &t), 1);
        // Every group really fits, and one group fewer would not.
        for (kind, baud) in [ReadKind::Plain, ReadKind::Fast]
            .into_iter()
            .flat_map(|k| table::BAUD_RATES.map(|b| (k, b)))
        {
            for servos in 1..=8 {
                let g = state_read_groups(kind, baud, servos, 1000, &t);
                let per = servos.div_ceil(g);
                let allowed = BUDGET_FRACTION * 1000.0 - micros(goal_write_time(baud, servos));
                if per > 1 {
                    assert!(micros(state_read_time(kind, baud, per, &t)) <= allowed);
                }
                if g > 1 {
                    let bigger = servos.div_ceil(g - 1);
                    assert!(micros(state_read_time(kind, baud, bigger, &t)) > allowed);
                }
            }
        }
        assert_eq!(four_servos(2_000_000).read_groups(), 2);
    }
}
