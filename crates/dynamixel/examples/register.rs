//! Read a register by name, or write it:
//! `cargo run -p dynamixel --example register -- /dev/ttyUSB0 1000000 1 goal_position 2048`.
//!
//! The name is looked up in the servo's own table (found from its model number), so the raw
//! value and its SI conversion are that model's. Without a port argument it talks to a
//! simulated servo: `register 1 present_position`, `register 1 led 1`. Then, the same read and
//! write with the typed API, where the register's type is checked by the compiler.

mod common;

use dynamixel::port::Port;
use dynamixel::table::{mx64, ControlTable};
use dynamixel::transport::Bus;

fn run<P: Port>(bus: &mut Bus<P>, args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let id: u8 = args.first().map_or(Ok(1), |a| a.parse())?;
    let name = args.get(1).map_or("present_position", String::as_str);
    let model = bus.ping(id)?.model;
    let table = ControlTable::for_model(model).ok_or(format!("model {model} has no table"))?;
    let reg = table
        .by_name(name)
        .ok_or(format!("{} has no register {name:?}", table.model.name))?;
    if let Some(value) = args.get(2) {
        let v: i64 = value.parse()?;
        if !reg.range.contains(v) {
            return Err(format!("{} takes {:?}, not {v}", reg.name, reg.range).into());
        }
        bus.write_bytes(id, reg.address, &reg.encode(v)[..usize::from(reg.size)])?;
    }
    let mut b = [0u8; 4];
    let b = &mut b[..usize::from(reg.size)];
    bus.read_bytes(id, reg.address, b)?;
    let raw = reg.decode(b).ok_or("short reply")?;
    println!(
        "id {id} ({}): {} (address {}) = {raw}, {} {:.4}",
        table.model.name,
        reg.name,
        reg.address,
        reg.unit.quantity,
        reg.unit.to_si(raw),
    );

    // Typed: the value is an i32 because Present Position is one.
    let ticks: i32 = bus.read(id, mx64::PRESENT_POSITION)?;
    println!(
        "typed: present position {ticks} ticks = {:+.4} rad",
        mx64::PRESENT_POSITION.to_si(ticks)
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match common::serial_from_args()? {
        (Some(mut bus), args) => run(&mut bus, &args),
        (None, args) => run(&mut common::simulated(&[1], 57_600), &args),
    }
}
