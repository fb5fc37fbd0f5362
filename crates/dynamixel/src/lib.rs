//! Dynamixel Protocol 2.0 for hosts and simulators: a byte-exact, sans-IO codec, typed control
//! tables (MX-64(2.0), XM430-W350, any model of their layout), the bus timing model, a transport
//! over any byte [`port::Port`] with deadlines computed from the bytes on the wire, and a
//! simulated servo bus (in memory on a virtual clock, or on a pseudo-terminal).
//!
//! The codec is shared by the host side and the simulated servos, so both speak exactly the same
//! bytes, stuffing included. Encoding writes into a caller's buffer and never allocates: a 1 kHz
//! control loop can encode a sync write every millisecond.
//!
//! # Quick start
//!
//! Simulated servos here, so that the example runs anywhere; on hardware the bus is
//! `Bus::open("/dev/ttyUSB0", 1_000_000)?` and the rest is the same.
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use dynamixel::sim::{SimBus, SimServoConfig};
//! use dynamixel::table::mx64;
//! use dynamixel::transport::{Bus, Timing};
//! use std::time::Duration;
//!
//! let servos = [SimServoConfig::mx64(1), SimServoConfig::xm430(2)];
//! let mut bus = Bus::new(SimBus::new(&servos, 1_000_000), Timing::default());
//! let found: Vec<u16> = bus.scan()?.iter().map(|p| p.model).collect();
//! assert_eq!(found, [311, 1020]);
//!
//! // Typed registers: Goal Position is an i32, converted from radians by the table.
//! bus.write(1, mx64::TORQUE_ENABLE, 1)?;
//! bus.write(1, mx64::GOAL_POSITION, mx64::GOAL_POSITION.from_si(0.5)?)?;
//! bus.port_mut().advance(Duration::from_millis(500)); // the simulator's clock
//! let position = mx64::PRESENT_POSITION.to_si(bus.read(1, mx64::PRESENT_POSITION)?);
//! assert!((position - 0.5).abs() < 0.01, "{position} rad");
//!
//! // A control loop's tick: one sync write, one sync read with a result per servo.
//! bus.sync_write(mx64::GOAL_POSITION, &[(1, 2048), (2, 2048)])?;
//! for (id, r) in [1, 2].into_iter().zip(bus.sync_read(mx64::PRESENT_POSITION, &[1, 2])?) {
//!     match r {
//!         Ok(ticks) => println!("{id}: {:.3} rad", mx64::PRESENT_POSITION.to_si(ticks)),
//!         Err(e) => println!("{id}: {e}"), // the others' values are kept
//!     }
//! }
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Without any feature, the codec alone: a control loop's per-tick write into a buffer it owns.
//!
//! ```
//! use dynamixel::instruction::{Instruction, SyncWrite};
//!
//! let (mut scratch, mut buf) = ([0u8; 16], [0u8; 64]);
//! let goals = SyncWrite::from_values(116, &[(1, 2048i32), (2, 1024)], &mut scratch).unwrap();
//! let n = Instruction::SyncWrite(goals).emit(dynamixel::BROADCAST_ID, &mut buf).unwrap();
//! assert_eq!(&buf[..4], &dynamixel::packet::HEADER);
//! assert_eq!(n, dynamixel::instruction::sync_write_len(2, 4));
//! // 24 bytes take 240 us on the wire at 1 Mbps.
//! assert_eq!(dynamixel::timing::wire_time(n, 1_000_000).as_micros(), 240);
//! ```
//!
//! # Modules
//!
//! - [`packet`]: the wire layout, a never-panicking [`packet::Packet`] view and a stuffing
//!   [`packet::PacketWriter`].
//! - [`instruction`] / [`status`]: typed packets parsed from and emitted into bytes, every
//!   instruction view constructible from parts.
//! - [`decoder`]: a streaming, bounded-memory decoder that resynchronises after garbage.
//! - [`fast_read`]: fast sync/bulk read replies split into per-servo blocks.
//! - [`table`]: typed registers ([`table::Register`]), units, and the models of the X-series /
//!   MX(2.0) layout ([`table::mx64`], [`table::xm430`]).
//! - [`timing`]: wire time, packet lengths, firmware turnaround and baud rates, defined once for
//!   the transport's deadlines, the simulator's replies and a host's bus budget.
//! - `port` and `transport` (feature `std`): the [`port::Port`] trait and
//!   [`transport::Bus`] over it, typed and raw.
//! - `serial` (feature `serialport`): a serial port (U2D2, any USB-serial adapter, a pty).
//! - `sim` (feature `sim`; `PtySim` with `pty`): simulated servos of any model.
//!
//! # Features
//!
//! | feature | adds | pulls in |
//! |---|---|---|
//! | (none) | codec, control tables, timing; `no_std`, no allocation | nothing |
//! | `std` | `Port`, `Bus`, `std::error::Error` impls | `thiserror` |
//! | `serialport` | `serial::Serial`, `Bus::open` | `std`, `serialport` |
//! | `sim` | `sim::SimBus` on a virtual clock | `std` |
//! | `pty` | `sim::PtySim`, the simulator on a pseudo-terminal (Unix) | `sim`, `nix` |
//! | `tracing` | the serial transport's warnings (a slow FTDI latency timer) | `tracing` |
//!
//! The default is `serialport`, `sim`, `pty` and `tracing`.
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(docsrs, feature(doc_cfg))]
#![warn(missing_docs)]

pub mod crc;
pub mod decoder;
mod error;
pub mod fast_read;
pub mod instruction;
pub mod packet;
pub mod status;
pub mod stuffing;
pub mod table;
pub mod timing;

#[cfg(feature = "std")]
#[cfg_attr(docsrs, doc(cfg(feature = "std")))]
pub mod port;
#[cfg(feature = "serialport")]
#[cfg_attr(docsrs, doc(cfg(feature = "serialport")))]
pub mod serial;
#[cfg(feature = "sim")]
#[cfg_attr(docsrs, doc(cfg(feature = "sim")))]
pub mod sim;
#[cfg(feature = "std")]
#[cfg_attr(docsrs, doc(cfg(feature = "std")))]
pub mod transport;

pub use decoder::{Decoder, Frame};
pub use error::Error;
pub use instruction::{Instruction, InstructionPacket};
pub use packet::{Packet, PacketWriter, BROADCAST_ID};
pub use status::{ErrorField, ErrorNumber, Status};
