//! The OSC layer (docs/design.md, *OSC contract*): a UDP server on its own thread that decodes
//! and validates what the music software sends, hands commands to the control thread through a
//! bounded SPSC queue, logs every message through an [`OscSink`], and answers on the reply address
//! (errors, played notes, telemetry, shaper changes in effect). It holds no state of the arm: what
//! it needs of it (each joint's shaper design, the room left in the core's scheduler) it reads
//! from what the control thread publishes in [`crate::telemetry::Telemetry`].
//!
//! - [`timetag`]: NTP timetags to Unix ns ('immediately' included).
//! - [`framing`]: datagrams to messages, bundles unpacked with a bounded depth.
//! - [`args`]: typed argument reading and JSON rendering.
//! - [`decode`]: the address space, pure and testable.
//! - [`reply`]: rate-limited replies.
//! - [`server`]: the thread, the tokio runtime, the telemetry task and the counters.

pub mod args;
pub mod decode;
pub mod framing;
pub mod reply;
pub mod server;
pub mod timetag;

use thirdarm_log::{EventMsg, LinkMsg, OscInMsg};

use crate::config::JointIndex;

pub use decode::{Action, Decoded, Decoder};
pub use reply::Replier;
pub use server::{spawn, OscHandle, OscStats};
pub use timetag::Due;

/// What the OSC layer records; the MCAP logger implements it. Calls come from the OSC thread and
/// must not block for long (queue and return).
pub trait OscSink: Send + Sync {
    /// One `/osc/in` record per message received, accepted or not. `log_time_ns` is the arrival
    /// (ns since the Unix epoch), `publish_time_ns` the message's timetag, or the arrival.
    fn osc_in(&self, log_time_ns: u64, publish_time_ns: u64, msg: OscInMsg);
    /// An `/events` record (the OSC layer sends `condition` events).
    fn event(&self, log_time_ns: u64, event: EventMsg);
    /// A `/joint/{name}/link` record: an IMU's link angle received over OSC.
    fn link(&self, log_time_ns: u64, joint: JointIndex, msg: LinkMsg);
    /// A datagram from a host outside `osc.allow` was dropped, for `/stats` (`osc_foreign`).
    /// Called once per datagram of a flood: count, never queue a record.
    fn foreign(&self);
}

/// A sink that records nothing, for tools and tests that do not log.
#[derive(Debug, Clone, Copy, Default)]
pub struct NullSink;

impl OscSink for NullSink {
    fn osc_in(&self, _: u64, _: u64, _: OscInMsg) {}
    fn event(&self, _: u64, _: EventMsg) {}
    fn link(&self, _: u64, _: JointIndex, _: LinkMsg) {}
    fn foreign(&self) {}
}
