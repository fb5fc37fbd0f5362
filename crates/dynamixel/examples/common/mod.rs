//! What the examples share: a serial port from the command line, or simulated servos when none
//! is given, so that every example runs anywhere.

use dynamixel::serial::Serial;
use dynamixel::sim::{SimBus, SimServoConfig};
use dynamixel::table::mx64;
use dynamixel::transport::{Bus, BusError, Timing};

/// The bus the arguments name (`PORT [BAUD]`, the factory 57600 baud unless given), and the
/// arguments after them; `None` and all the arguments when the first is not a device path.
pub fn serial_from_args() -> Result<(Option<Bus<Serial>>, Vec<String>), BusError> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    if !args.first().is_some_and(|a| a.starts_with('/')) {
        return Ok((None, args));
    }
    let path = args.remove(0);
    let factory = dynamixel::table::baud_from_index(mx64::BAUD_RATE.default as u8);
    let baud = match args.first().and_then(|b| b.parse().ok()) {
        Some(b) => {
            args.remove(0);
            b
        }
        None => factory.unwrap_or(57_600),
    };
    Ok((Some(Bus::open(path, baud)?), args))
}

/// Simulated servos with `ids` (MX-64(2.0) and XM430-W350 alternately) at `baud`, on the
/// simulator's virtual clock.
pub fn simulated(ids: &[u8], baud: u32) -> Bus<SimBus> {
    let servos: Vec<_> = ids
        .iter()
        .enumerate()
        .map(|(i, &id)| match i % 2 {
            0 => SimServoConfig::mx64(id),
            _ => SimServoConfig::xm430(id),
        })
        .collect();
    Bus::new(SimBus::new(&servos, baud), Timing::default())
}
