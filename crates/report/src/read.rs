//! One pass over a log: every topic the report looks at, decoded into its `thirdarm-log` type.
//!
//! The file is read with the linear reader of `thirdarm_log::linear`, so an unfinished file (a
//! crashed run) is read up to its last complete chunk, and what was lost is said.

use std::collections::{BTreeMap, HashMap};

use mcap::records::Record;
use thirdarm_log::{
    linear, parse_joint_topic, CommandMsg, ContactMsg, EventMsg, JointStream, LinkMsg, OscInMsg,
    StatsMsg, CONFIG_TOPIC, EVENTS_TOPIC, OSC_IN_TOPIC, SIM_CONTACT_TOPIC, STATS_TOPIC,
};

/// Why a log could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The bytes are not an MCAP file.
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    /// The file holds no complete message (an empty or cut-short file).
    #[error("no complete message in the file{0}")]
    Empty(String),
}

/// One joint's logged streams, times in s since the log's first message.
#[derive(Debug, Clone, Default)]
pub struct JointTrace {
    /// `/joint/{name}/command`: (t, reference, shaped), every control tick.
    pub command: Vec<(f64, f64, f64)>,
    /// `/joint/{name}/link`: (t, angle), when measured.
    pub link: Vec<(f64, f64)>,
}

/// A message of a global topic with its time (s since the log's first message).
#[derive(Debug, Clone, PartialEq)]
pub struct At<T> {
    /// `log_time`, s since the log's first message.
    pub t: f64,
    /// The message.
    pub msg: T,
}

/// What the report reads from a log.
#[derive(Debug, Clone, Default)]
pub struct Run {
    /// The smallest `log_time` of the file (ns since the Unix epoch): the origin of every `t`.
    pub start_unix_ns: u64,
    /// The largest `log_time`, s since the start.
    pub end: f64,
    /// The effective configuration (`/config`), when logged.
    pub config: Option<serde_json::Value>,
    /// Per joint, by name.
    pub joints: BTreeMap<String, JointTrace>,
    /// `/events`, in file order.
    pub events: Vec<At<EventMsg>>,
    /// `/stats`, in file order.
    pub stats: Vec<At<StatsMsg>>,
    /// `/osc/in`, in file order.
    pub osc_in: Vec<At<OscInMsg>>,
    /// `/sim/contact` (a simulated run's true contacts of the sticks with the drums), in time
    /// order.
    pub contacts: Vec<At<ContactMsg>>,
    /// Messages whose payload did not decode as their topic's type.
    pub malformed: u64,
    /// Why reading stopped before the end of the file, if it did (a crashed run).
    pub truncated: Option<String>,
}

/// A decoded message before its time is made relative.
enum Decoded {
    Config(serde_json::Value),
    Command(String, CommandMsg),
    Link(String, LinkMsg),
    Event(EventMsg),
    Stats(StatsMsg),
    OscIn(OscInMsg),
    Contact(ContactMsg),
}

/// Which decoder a channel's messages go to.
#[derive(Clone)]
enum Kind {
    Config,
    Command(String),
    Link(String),
    Events,
    Stats,
    OscIn,
    Contact,
    Ignored,
}

impl Kind {
    fn of(topic: &str) -> Kind {
        match topic {
            CONFIG_TOPIC => Kind::Config,
            EVENTS_TOPIC => Kind::Events,
            STATS_TOPIC => Kind::Stats,
            OSC_IN_TOPIC => Kind::OscIn,
            SIM_CONTACT_TOPIC => Kind::Contact,
            _ => match parse_joint_topic(topic) {
                Some((j, JointStream::Command)) => Kind::Command(j.into()),
                Some((j, JointStream::Link)) => Kind::Link(j.into()),
                _ => Kind::Ignored,
            },
        }
    }

    /// `None` for an ignored topic, `Some(Err)` for a payload that does not decode.
    fn decode(&self, data: &[u8]) -> Option<Result<Decoded, serde_json::Error>> {
        Some(match self {
            Kind::Config => serde_json::from_slice(data).map(Decoded::Config),
            Kind::Command(j) => {
                serde_json::from_slice(data).map(|m| Decoded::Command(j.clone(), m))
            }
            Kind::Link(j) => serde_json::from_slice(data).map(|m| Decoded::Link(j.clone(), m)),
            Kind::Events => serde_json::from_slice(data).map(Decoded::Event),
            Kind::Stats => serde_json::from_slice(data).map(Decoded::Stats),
            Kind::OscIn => serde_json::from_slice(data).map(Decoded::OscIn),
            Kind::Contact => serde_json::from_slice(data).map(Decoded::Contact),
            Kind::Ignored => return None,
        })
    }
}

/// Read every message the report uses from the bytes of a log, finished or not.
pub fn read(bytes: &[u8]) -> Result<Run, ReadError> {
    let mut channels: HashMap<u16, Kind> = HashMap::new();
    let mut raw: Vec<(u64, Decoded)> = Vec::new();
    let mut malformed = 0u64;
    let scan = linear::scan(bytes, |record, _| {
        on_record(record, &mut channels, &mut raw, &mut malformed)
    })
    .map_err(|e| ReadError::NotMcap(e.0))?;
    let truncated = scan.cut;
    let Some(start) = raw.iter().map(|(t, _)| *t).min() else {
        return Err(ReadError::Empty(
            truncated.map(|t| format!(" ({t})")).unwrap_or_default(),
        ));
    };
    let mut run = Run {
        start_unix_ns: start,
        malformed,
        truncated,
        ..Run::default()
    };
    for (ns, d) in raw {
        let t = seconds_since(start, ns);
        run.end = run.end.max(t);
        match d {
            Decoded::Config(c) => {
                run.config.get_or_insert(c);
            }
            Decoded::Command(j, m) => {
                run.joints
                    .entry(j)
                    .or_default()
                    .command
                    .push((t, m.reference, m.shaped))
            }
            Decoded::Link(j, m) => run.joints.entry(j).or_default().link.push((t, m.angle)),
            Decoded::Event(msg) => run.events.push(At { t, msg }),
            Decoded::Stats(msg) => run.stats.push(At { t, msg }),
            Decoded::OscIn(msg) => run.osc_in.push(At { t, msg }),
            Decoded::Contact(msg) => run.contacts.push(At { t, msg }),
        }
    }
    run.contacts.sort_by(|a, b| a.t.total_cmp(&b.t));
    for j in run.joints.values_mut() {
        j.command.sort_by(|a, b| a.0.total_cmp(&b.0));
        j.link.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(run)
}

/// Keep a channel's kind, or decode a message of a kept topic.
fn on_record(
    record: Record<'_>,
    channels: &mut HashMap<u16, Kind>,
    raw: &mut Vec<(u64, Decoded)>,
    malformed: &mut u64,
) {
    match record {
        Record::Channel(ch) => {
            channels.insert(ch.id, Kind::of(&ch.topic));
        }
        Record::Message { header, data } => {
            let kind = channels.get(&header.channel_id).unwrap_or(&Kind::Ignored);
            match kind.decode(&data) {
                Some(Ok(d)) => raw.push((header.log_time, d)),
                Some(Err(_)) => *malformed += 1,
                None => {}
            }
        }
        _ => {}
    }
}

/// `ns` (a `log_time`) as s since `start`: the one conversion of every time of the report.
pub fn seconds_since(start: u64, ns: u64) -> f64 {
    (i128::from(ns) - i128::from(start)) as f64 * 1e-9
}
