//! The control side of the daemon: the deterministic core (commands in, goals out, time passed in)
//! and the real-time thread that runs it against the bus.

pub mod ramp;
pub mod core;
pub mod schedule;
pub mod link;
pub mod thread;
pub mod dxl_link;
