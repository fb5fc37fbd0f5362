//! Dynamixel Protocol 2.0: a byte-exact, sans-IO codec, the MX-64(2.0) control table, the bus
//! timing model, and (with the `std` feature) a transport over any byte [`port::Port`] and a
//! simulated servo bus.
//!
//! The codec is shared by the host side and the simulated servos, so both speak exactly the same
//! bytes. Encoding writes into a caller's buffer and never allocates: a 1 kHz control loop can
//! encode a sync write every millisecond.
//!
//! - [`packet`]: the wire layout, a never-panicking [`packet::Packet`] view and a stuffing
//!   [`packet::PacketWriter`].
//! - [`instruction`] / [`status`]: typed packets parsed from and emitted into bytes.
//! - [`decoder`]: a streaming, bounded-memory decoder that resynchronises after garbage.
//! - [`fast_read`]: fast sync/bulk read replies split into per-servo blocks.
//! - [`table`]: MX-64(2.0) registers and unit conversions.
//! - [`timing`]: wire time, packet lengths, firmware turnaround and baud rates, defined once for
//!   the transport's deadlines, the simulator's replies and a host's bus budget.
//! - [`transport`] (std): [`transport::Bus`] over a serial port or the simulated bus, deadlines
//!   from [`timing`].
//! - [`sim`] (std): simulated servos in memory ([`sim::SimBus`]) or on a pty ([`sim::PtySim`]).
//!
//! A control loop's per-tick write, into a buffer it owns:
//!
//! ```
//! let mut buf = [0u8; 64];
//! let n = dynamixel::instruction::encode_sync_write_u32(&mut buf, 116, &[(1, 2048), (2, 1024)]).unwrap();
//! assert_eq!(&buf[..4], &dynamixel::packet::HEADER);
//! assert_eq!(n, dynamixel::timing::sync_write_len(2, 4));
//! // 24 bytes take 240 us on the wire at 1 Mbps.
//! assert_eq!(dynamixel::timing::wire_time(n, 1_000_000).as_micros(), 240);
//! ```
//!
//! The same transport over a serial port (`Bus::open("/dev/ttyUSB0", 1_000_000)`) or over
//! simulated servos on a virtual clock:
//!
//! ```
//! # #[cfg(feature = "std")] {
//! use dynamixel::sim::{SimBus, SimServoConfig};
//! use dynamixel::table::mx64;
//! use dynamixel::transport::{Bus, Timing};
//!
//! let servos = [SimServoConfig::mx64(1), SimServoConfig::mx64(2)];
//! let mut bus = Bus::new(SimBus::new(&servos, 1_000_000), Timing::default());
//! assert_eq!(bus.ping(2).unwrap().model, dynamixel::table::MX64_MODEL);
//! let states = bus.sync_read(mx64::PRESENT_POSITION.address, 4, &[1, 2]).unwrap();
//! assert!(states.iter().all(|s| s.is_ok()));
//! # }
//! ```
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
