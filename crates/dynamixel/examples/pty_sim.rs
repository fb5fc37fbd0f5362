//! Serve simulated servos on a pseudo-terminal, for a tool written in another language:
//! `cargo run -p dynamixel --example pty_sim -- /tmp/dxl 1000000`.
//!
//! The path is a symlink to the pty; any program opens it as a serial port. With the official
//! Python SDK, for instance:
//!
//! ```text
//! from dynamixel_sdk import PortHandler, PacketHandler
//! port = PortHandler("/tmp/dxl"); port.openPort(); port.setBaudRate(1000000)
//! print(PacketHandler(2.0).ping(port, 1))   # (311, 0, 0): an MX-64(2.0)
//! ```
//!
//! It serves until its standard input closes (Ctrl-D).

use dynamixel::sim::{PtySim, SimServoConfig};
use std::io::Read;

fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let link = args.next().unwrap_or_else(|| "/tmp/dxl".into());
    let baud = args
        .next()
        .and_then(|b| b.parse().ok())
        .unwrap_or(1_000_000);
    let servos = vec![
        SimServoConfig::mx64(1),
        SimServoConfig::mx64(2),
        SimServoConfig::xm430(3),
    ];
    let sim = PtySim::spawn(&link, servos, baud, Vec::new())?;
    println!(
        "serving ids 1, 2 (MX-64(2.0)) and 3 (XM430-W350) at {baud} baud on {}",
        sim.path().display()
    );
    println!("Ctrl-D to stop");
    std::io::stdin().read_to_end(&mut Vec::new())?;
    let stats = sim.with_bus(|b| b.stats());
    println!("{stats:?}");
    sim.shutdown();
    Ok(())
}
