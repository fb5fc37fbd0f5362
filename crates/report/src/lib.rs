//! What a thirdarm run did, from its MCAP log alone: the analysis behind `thirdarm report`.
//!
//! A pure library over the log contract of `thirdarm-log` (docs/design.md, *MCAP contract*): it
//! reads the bytes of a log ([`read::read`]) and turns them into a [`Report`] ([`analyse`]), a
//! plain serde value that the command line prints as a table or as JSON. It does no I/O and
//! draws nothing, so the binary owns the files and the plots.
//!
//! - **Moves** ([`moves`]): each `move` event of a joint, up to the joint's next move: the
//!   shaping condition it ran under, the time penalty of shaping (when the shaped command
//!   reaches the target minus when the reference does) and the residual vibration of the link
//!   after the shaped command has settled.
//! - **Notes** ([`notes`]): each played note with its strike time and lateness.
//! - **Counts**: loop, bus and OSC statistics from `/stats` and `/osc/in`, faults, rejected OSC
//!   messages.

pub mod moves;
pub mod notes;
pub mod read;

use serde::{Deserialize, Serialize};
use thirdarm_log::EventMsg;

pub use moves::{Move, Residual, Shaping, RESIDUAL_WINDOW_S, SETTLED_RAD};
pub use notes::{strike, Note};
pub use read::{read, At, JointTrace, ReadError, Run};

/// Everything `thirdarm report` says about a run. Times are s since the log's first message
/// (`start_unix_ns`), angles rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The log's first `log_time`, ns since the Unix epoch: the origin of every time here.
    pub start_unix_ns: u64,
    /// The log's last `log_time`, s since the start.
    pub duration_s: f64,
    /// Why reading stopped before the end of the file (a crashed run), if it did.
    pub truncated: Option<String>,
    /// Messages whose payload did not decode as their topic's type.
    pub malformed: u64,
    /// Every move with a distance, in the order they started.
    pub moves: Vec<Move>,
    /// Every played note, in the order they were played.
    pub notes: Vec<Note>,
    /// The control loop's counts.
    pub loop_stats: LoopStats,
    /// The servo bus's counts.
    pub bus: BusStats,
    /// OSC traffic.
    pub osc: OscStats,
    /// Every `fault` event.
    pub faults: Vec<Fault>,
    /// Every `bus_state` event (connected, torque on, ...), which frames the faults.
    pub bus_states: Vec<BusStateChange>,
    /// Every OSC message the daemon rejected, with its reason.
    pub rejections: Vec<Rejection>,
}

/// The loop's counts, from `/stats` (counts since the start, so the last message holds them).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopStats {
    /// How many `/stats` messages the log holds (one a second).
    pub stats_messages: u64,
    /// Control ticks.
    pub ticks: u64,
    /// Ticks the host woke a sample period or more late (their samples were caught up).
    pub late_ticks: u64,
    /// The longest time one tick caught up, ms.
    pub catch_up_max_ms: f64,
    /// Ticks whose own work took a sample period or more.
    pub overruns: u64,
    /// The largest one-second p99 of the wake-up lateness (us).
    pub jitter_p99_us_max: f64,
    /// The largest wake-up lateness of the run (us).
    pub jitter_max_us: f64,
    /// Log records dropped because the logger's queue was full.
    pub log_dropped: u64,
}

/// The bus's counts, from the last `/stats`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BusStats {
    /// Corrupt or failed replies.
    pub bus_errors: u64,
    /// Servos that did not answer in time.
    pub timeouts: u64,
    /// Late replies while the simulator's own thread stalled (`--sim` only).
    pub sim_stalls: u64,
}

/// OSC traffic: what `/osc/in` holds, and what `/stats` counted.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OscStats {
    /// Messages logged on `/osc/in` (from allowed hosts).
    pub received: u64,
    /// Of those, the rejected ones.
    pub rejected: u64,
    /// Datagrams from outside `osc.allow`, dropped unread (from `/stats`).
    pub foreign: u64,
}

/// A `fault` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// When (s since the start).
    pub t: f64,
    /// The joint concerned, if any.
    pub joint: Option<String>,
    /// The daemon's sentence (docs/design.md, *Faults*).
    pub message: String,
}

/// A `bus_state` event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BusStateChange {
    /// When (s since the start).
    pub t: f64,
    /// The state's phrase.
    pub state: String,
}

/// A rejected OSC message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rejection {
    /// When it arrived (s since the start).
    pub t: f64,
    /// Its sender (ip:port).
    pub from: String,
    /// Its address.
    pub address: String,
    /// Why it was rejected.
    pub error: String,
}

/// The report of a read log.
pub fn analyse(run: &Run) -> Report {
    let last = run.stats.last().map(|s| &s.msg);
    let max_of = |f: fn(&thirdarm_log::StatsMsg) -> f64| {
        run.stats.iter().map(|s| f(&s.msg)).fold(0.0, f64::max)
    };
    let loop_stats = LoopStats {
        stats_messages: run.stats.len() as u64,
        ticks: last.map_or(0, |s| s.ticks),
        late_ticks: last.map_or(0, |s| s.late_ticks),
        catch_up_max_ms: last.map_or(0.0, |s| s.catch_up_max_ms),
        overruns: last.map_or(0, |s| s.overruns),
        jitter_p99_us_max: max_of(|s| s.jitter_p99_us),
        jitter_max_us: max_of(|s| s.jitter_max_us),
        log_dropped: last.map_or(0, |s| s.log_dropped),
    };
    let bus = BusStats {
        bus_errors: last.map_or(0, |s| s.bus_errors),
        timeouts: last.map_or(0, |s| s.timeouts),
        sim_stalls: last.map_or(0, |s| s.sim_stalls),
    };
    let rejections: Vec<Rejection> = run
        .osc_in
        .iter()
        .filter(|m| !m.msg.accepted)
        .map(|m| Rejection {
            t: m.t,
            from: m.msg.from.clone(),
            address: m.msg.address.clone(),
            error: m.msg.error.clone().unwrap_or_default(),
        })
        .collect();
    let osc = OscStats {
        received: run.osc_in.len() as u64,
        rejected: rejections.len() as u64,
        foreign: last.map_or(0, |s| s.osc_foreign),
    };
    let mut faults = Vec::new();
    let mut bus_states = Vec::new();
    for e in &run.events {
        match &e.msg {
            EventMsg::Fault { joint, message } => faults.push(Fault {
                t: e.t,
                joint: joint.clone(),
                message: message.clone(),
            }),
            EventMsg::BusState { state } => bus_states.push(BusStateChange {
                t: e.t,
                state: state.clone(),
            }),
            _ => {}
        }
    }
    Report {
        start_unix_ns: run.start_unix_ns,
        duration_s: run.end,
        truncated: run.truncated.clone(),
        malformed: run.malformed,
        moves: moves::moves(run),
        notes: notes::notes(run),
        loop_stats,
        bus,
        osc,
        faults,
        bus_states,
        rejections,
    }
}
