//! A 1 kHz control loop: every millisecond one sync write of every servo's goal position and one
//! sync read of every present position, each servo's read with its own result (a silent servo
//! costs that tick its deadline, not the others' values).
//!
//! `cargo run -p dynamixel --example sync_loop -- /dev/ttyUSB0 4000000 1 2 3 4` moves real
//! servos (0.5 rad sine at 0.5 Hz around the centre, for 2 s: keep the horns free), and sets
//! their Return Delay Time to 0 first (an EEPROM register: it stays so). Without a
//! port argument it drives simulated servos 1-4 at 4 Mbps on the simulator's virtual clock, so
//! 2 s of control take a fraction of that. At 1 Mbps four servos do not fit a millisecond (a
//! 34-byte write, an 18-byte read and four 15-byte replies are 1.1 ms on the wire).

mod common;

use dynamixel::port::Port;
use dynamixel::serial::Serial;
use dynamixel::sim::SimBus;
use dynamixel::table;
use dynamixel::table::mx64;
use dynamixel::transport::{Bus, ReplyError};
use std::time::Duration;

/// The loop's period.
pub const PERIOD: Duration = Duration::from_millis(1);

/// A port whose clock the loop can wait on: real time on a serial port, the virtual clock of
/// the simulator (which waiting advances).
pub trait Clock: Port {
    /// Return at `t` on the port's clock.
    fn sleep_until(&mut self, t: Self::Instant);
}

impl Clock for Serial {
    fn sleep_until(&mut self, t: std::time::Instant) {
        std::thread::sleep(t.saturating_duration_since(std::time::Instant::now()));
    }
}

impl Clock for SimBus {
    fn sleep_until(&mut self, t: Duration) {
        let now = Port::now(self);
        self.advance(t.saturating_sub(now));
    }
}

/// One servo's record over the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoRecord {
    /// The servo.
    pub id: u8,
    /// Ticks its position was read.
    pub reads: u32,
    /// The last error of a tick its position was not read.
    pub last_error: Option<ReplyError>,
    /// The largest distance between its goal and its position once moving (rad), after the
    /// first 100 ms.
    pub max_lag_rad: f64,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Ticks run.
    pub ticks: u32,
    /// Ticks whose transactions did not fit the period.
    pub overruns: u32,
    /// Per servo, in `ids` order.
    pub servos: Vec<ServoRecord>,
}

/// The goal at time `t` (s): a 0.5 rad sine at 0.5 Hz.
pub fn goal_rad(t: f64) -> f64 {
    0.5 * (std::f64::consts::TAU * 0.5 * t).sin()
}

/// Run `ticks` periods on `ids`: return delay 0 and torque on first, then the loop. Nothing is
/// allocated once it runs.
pub fn run<P: Clock>(
    bus: &mut Bus<P>,
    ids: &[u8],
    ticks: u32,
) -> Result<Record, Box<dyn std::error::Error>> {
    for &id in ids {
        // Return Delay Time is in EEPROM: writable with torque off only.
        bus.write(id, mx64::TORQUE_ENABLE, 0)?;
        bus.write(id, mx64::RETURN_DELAY_TIME, 0)?;
        bus.write(id, mx64::TORQUE_ENABLE, 1)?;
    }
    let mut t = bus.timing();
    t.return_delay = table::return_delay(0);
    bus.set_timing(t);

    let mut goals = vec![(0u8, 0i32); ids.len()];
    let mut positions = vec![Ok(0i32); ids.len()];
    let mut record = Record {
        ticks,
        overruns: 0,
        servos: ids
            .iter()
            .map(|&id| ServoRecord {
                id,
                reads: 0,
                last_error: None,
                max_lag_rad: 0.0,
            })
            .collect(),
    };
    let start = bus.port().now();
    for k in 0..ticks {
        let t = f64::from(k) * PERIOD.as_secs_f64();
        let goal = mx64::GOAL_POSITION.from_si(goal_rad(t))?;
        for (g, &id) in goals.iter_mut().zip(ids) {
            *g = (id, goal);
        }
        bus.sync_write(mx64::GOAL_POSITION, &goals)?;
        bus.sync_read_into(mx64::PRESENT_POSITION, ids, &mut positions)?;
        for (s, p) in record.servos.iter_mut().zip(&positions) {
            match p {
                Ok(ticks) => {
                    s.reads += 1;
                    if t >= 0.1 {
                        let lag = (mx64::PRESENT_POSITION.to_si(*ticks) - goal_rad(t)).abs();
                        s.max_lag_rad = s.max_lag_rad.max(lag);
                    }
                }
                Err(e) => s.last_error = Some(*e),
            }
        }
        let next = start + PERIOD * (k + 1);
        if bus.port().now() > next {
            record.overruns += 1;
        }
        bus.port_mut().sleep_until(next);
    }
    for &id in ids {
        bus.write(id, mx64::TORQUE_ENABLE, 0)?;
    }
    Ok(record)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (serial, args) = common::serial_from_args()?;
    let ids: Vec<u8> = args.iter().map(|a| a.parse()).collect::<Result<_, _>>()?;
    let record = match serial {
        Some(mut bus) => run(&mut bus, &ids, 2000)?,
        None => run(
            &mut common::simulated(&[1, 2, 3, 4], 4_000_000),
            &[1, 2, 3, 4],
            2000,
        )?,
    };
    println!(
        "{} ticks, {} overran the period",
        record.ticks, record.overruns
    );
    for s in &record.servos {
        println!(
            "id {}: read {} of {} ticks, largest lag {:.4} rad{}",
            s.id,
            s.reads,
            record.ticks,
            s.max_lag_rad,
            s.last_error
                .map(|e| format!(", last error: {e}"))
                .unwrap_or_default()
        );
    }
    Ok(())
}
