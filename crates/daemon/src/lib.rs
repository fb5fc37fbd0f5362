//! The thirdarm daemon: OSC in, 1 kHz shaped control, Dynamixel bus out, MCAP logs.
//!
//! - [`config`]: the TOML configuration, validated.
//! - [`address`]: the OSC address space as data, in and out.
//! - [`osc`] and [`command`]: what the music software sends, decoded into typed commands or
//!   refused with a typed [`rejection::Rejection`].
//! - [`control`]: the deterministic control core and the real-time thread that runs it.
//! - [`logger`]: everything to MCAP, and on to [`live`], the Foxglove live view.
//! - `simarm` (feature `sim`): the simulated arm of `--sim`; with it `control::fake`, the fake
//!   link of the tests and benches.
//! - [`daemon`]: all of it assembled.
//!
//! The `thirdarm` binary (the root package) owns the command line and the plots, so this library
//! links no argument parser, plotting or progress-bar crate.

pub mod address;
pub mod cell;
pub mod command;
pub mod config;
pub mod control;
pub mod daemon;
pub mod live;
pub mod logger;
pub mod loopstats;
pub mod osc;
pub mod rejection;
pub mod rt;
pub mod server_thread;
#[cfg(feature = "sim")]
pub mod simarm;
pub mod telemetry;
