//! A `tracing` layer that copies log lines into the MCAP file's `/log` topic (`foxglove.Log`), so
//! that a log viewer shows what the daemon said next to what the arm did.
//!
//! The subscriber is installed when the program starts, before any log file exists; the running
//! logger [`attach`]es itself later and detaches when it finishes.

use std::fmt::Write as _;
use std::sync::Mutex;

use thirdarm_log::{LogLevel, LogMsg, LogTime};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::Context;
use tracing_subscriber::Layer;

use super::{LogSender, Record};

/// The logger that log lines go to, while one runs.
static SINK: Mutex<Option<LogSender>> = Mutex::new(None);

/// Send log lines to `sender` from now on (`None`: stop).
pub fn attach(sender: Option<LogSender>) {
    if let Ok(mut g) = SINK.lock() {
        *g = sender;
    }
}

/// What is logged without `RUST_LOG`: `info`, but only the warnings of the Foxglove SDK, whose
/// own lines (its inner port, each viewer) are not the operator's business, and nothing of its
/// per-viewer connection task, which reports a viewer's network going away (a closed laptop, a
/// dropped Wi-Fi) as an error: that is no fault of the arm, and the viewer sees it itself.
pub const DEFAULT_FILTER: &str =
    "info,foxglove=warn,foxglove::websocket::connected_client::poller=off";

/// Install the process's subscriber: log lines to stderr (journald picks them up under systemd) and
/// through [`McapLayer`] to the running MCAP log's `/log`; `RUST_LOG` filters, default
/// [`DEFAULT_FILTER`].
/// Installing again (a second test in the same process) keeps the first subscriber.
pub fn install() {
    use tracing_subscriber::prelude::*;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_FILTER));
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr))
        .with(McapLayer)
        .try_init();
}

/// Forwards every event to the attached logger (never blocks; drops when its queue is full).
/// Only non-real-time threads log, so the lock here never touches the control loop.
#[derive(Debug, Default)]
pub struct McapLayer;

struct MessageVisitor(String);

impl Visit for MessageVisitor {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0.push_str(value);
        } else {
            let _ = write!(self.0, " {}={value}", field.name());
        }
    }
}

impl<S: Subscriber> Layer<S> for McapLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let Some(sender) = SINK.lock().ok().and_then(|g| g.clone()) else {
            return;
        };
        let meta = event.metadata();
        let mut v = MessageVisitor(String::new());
        event.record(&mut v);
        let t_ns = crate::rt::unix_ns();
        let level = match *meta.level() {
            Level::TRACE | Level::DEBUG => LogLevel::Debug,
            Level::INFO => LogLevel::Info,
            Level::WARN => LogLevel::Warning,
            Level::ERROR => LogLevel::Error,
        };
        sender.send(Record::Log {
            t_ns,
            msg: LogMsg {
                timestamp: LogTime::from_nanos(t_ns),
                level,
                message: v.0,
                name: meta.target().to_string(),
                file: meta.file().unwrap_or("").to_string(),
                line: meta.line().unwrap_or(0),
            },
        });
    }
}
