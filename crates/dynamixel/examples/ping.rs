//! Ping one servo: `cargo run -p dynamixel --example ping -- /dev/ttyUSB0 1000000 1`.
//!
//! Without a port argument it pings a simulated servo (`ping 7` pings simulated id 7).

mod common;

use dynamixel::port::Port;
use dynamixel::table::ControlTable;
use dynamixel::transport::{Bus, BusError};

fn ping<P: Port>(bus: &mut Bus<P>, id: u8) -> Result<(), BusError> {
    let p = bus.ping(id)?;
    let name = ControlTable::for_model(p.model).map_or("unknown model", |t| t.model.name);
    println!(
        "id {}: {name} (model {}), firmware {}, hardware error latched: {}",
        p.id, p.model, p.firmware, p.alert
    );
    Ok(())
}

fn main() -> Result<(), BusError> {
    let (serial, args) = common::serial_from_args()?;
    let id = args.first().and_then(|a| a.parse().ok()).unwrap_or(1);
    match serial {
        Some(mut bus) => ping(&mut bus, id),
        None => ping(&mut common::simulated(&[id], 57_600), id),
    }
}
