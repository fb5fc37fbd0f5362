//! The MCAP contract of thirdarm's logs, in one crate that depends on no other crate of the
//! project, so that the daemon that writes the logs, `ident` that reads them, its synthetic logs
//! and the tests all share one definition that cannot drift apart.
//!
//! - [`topic`]: the topic names (`/joint/{name}/command|state|link`, `/osc/in`, `/events`,
//!   `/stats`, `/log`, `/config`).
//! - [`msg`]: one type per topic, serialised as JSON ([`MESSAGE_ENCODING`]), whose JSON Schema
//!   ([`SCHEMA_ENCODING`]) is derived from the type ([`LogMessage::schema`]).
//! - [`error`]: why a message could not be encoded or written.
//! - [`channels`]: every channel of a log in one list, and the [`Encoder`] of each topic's type;
//!   the writer and the daemon's live view both use them.
//! - [`writer`]: the one [`LogWriter`], which registers every channel and writes each topic's
//!   type only.
//! - [`linear`]: reading a possibly unfinished file record by record.
//! - [`lock`]: the advisory lock a writer holds on its file, and [`recover`]: a crashed file
//!   (no summary, an open chunk) rewritten through the writer into a complete one.
//!
//! Times: `log_time` is nanoseconds since the Unix epoch of the control tick (or of arrival, for
//! inputs); `publish_time` the same unless an OSC timetag or a due time set it. The contract is
//! described for people in docs/design.md, *MCAP contract*.

pub mod channels;
pub mod error;
pub mod linear;
pub mod lock;
pub mod msg;
pub mod recover;
pub mod topic;
pub mod writer;

pub use channels::{ChannelIx, ChannelSpec, Channels, Encoded, Encoder, Global};
pub use error::WriteError;
pub use msg::{
    CommandMsg, ConfigMsg, ContactMsg, EventMsg, LinkMsg, LogLevel, LogMessage, LogMsg, LogTime,
    OscInMsg, StateMsg, StatsMsg, MESSAGE_ENCODING, SCHEMA_ENCODING,
};
pub use recover::{recover_dir, recover_file, Outcome, RecoverError, Recovered};
pub use topic::{
    command_topic, link_topic, parse_joint_topic, state_topic, JointStream, CONFIG_TOPIC,
    EVENTS_TOPIC, LOG_TOPIC, OSC_IN_TOPIC, SIM_CONTACT_TOPIC, STATS_TOPIC,
};
pub use writer::LogWriter;
