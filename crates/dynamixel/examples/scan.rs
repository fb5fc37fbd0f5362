//! List the servos on a bus: `cargo run -p dynamixel --example scan -- /dev/ttyUSB0 1000000`.
//!
//! Without a port argument it scans simulated servos instead, so the example runs anywhere.

mod common;

use dynamixel::port::Port;
use dynamixel::table::ControlTable;
use dynamixel::transport::{Bus, BusError};

/// Scan, then read each servo's present position with its model's table.
fn report<P: Port>(bus: &mut Bus<P>) -> Result<(), BusError> {
    for p in bus.scan()? {
        let Some(table) = ControlTable::for_model(p.model) else {
            println!("id {:3}: model {} (no table in this crate)", p.id, p.model);
            continue;
        };
        // Present Position has the same address on every model of the layout; its conversion
        // is the table's.
        let reg = dynamixel::table::mx64::PRESENT_POSITION;
        let ticks = bus.read(p.id, reg)?;
        println!(
            "id {:3}: {} (model {}), firmware {}, position {:+.3} rad{}",
            p.id,
            table.model.name,
            p.model,
            p.firmware,
            reg.to_si(ticks),
            if p.alert { " (hardware error)" } else { "" }
        );
    }
    Ok(())
}

fn main() -> Result<(), BusError> {
    match common::serial_from_args()? {
        (Some(mut bus), _) => report(&mut bus),
        (None, _) => report(&mut common::simulated(&[1, 7], 57_600)),
    }
}
