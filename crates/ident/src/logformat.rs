//! The MCAP message contract of DESIGN.md section 6: the one definition shared by the daemon's log
//! writer and the `ident` reader, so that the two cannot drift apart.
//!
//! Every channel uses message encoding [`MESSAGE_ENCODING`] (`json`) and a schema with encoding
//! [`SCHEMA_ENCODING`] (`jsonschema`). Each message type implements [`LogMessage`], which names its
//! schema and carries the schema text, so a writer registers a channel with
//! `(T::SCHEMA_NAME, SCHEMA_ENCODING, T::SCHEMA)` and serialises `T` with `serde_json`.
//!
//! `log_time` is nanoseconds since the Unix epoch of the control tick (or of arrival, for inputs);
//! `publish_time` the same unless an OSC timetag set it. Units: rad, rad/s, s, A, V, degrees C.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// Topic of the effective configuration, written once at start.
pub const CONFIG_TOPIC: &str = "/config";
/// Topic of every OSC message received ([`OscInMsg`]).
pub const OSC_IN_TOPIC: &str = "/osc/in";
/// Topic of discrete events ([`EventMsg`]).
pub const EVENTS_TOPIC: &str = "/events";
/// Topic of the 1 Hz loop statistics ([`StatsMsg`]).
pub const STATS_TOPIC: &str = "/stats";
/// Topic of log lines ([`LogMsg`], `foxglove.Log`).
pub const LOG_TOPIC: &str = "/log";

/// Topic of a joint's per-tick command ([`CommandMsg`]): `/joint/{joint}/command`.
pub fn command_topic(joint: &str) -> String {
    format!("/joint/{joint}/command")
}

/// Topic of a joint's servo state ([`StateMsg`]): `/joint/{joint}/state`.
pub fn state_topic(joint: &str) -> String {
    format!("/joint/{joint}/state")
}

/// Topic of a joint's measured link angle ([`LinkMsg`]): `/joint/{joint}/link`.
pub fn link_topic(joint: &str) -> String {
    format!("/joint/{joint}/link")
}

/// Which per-joint stream a topic carries; the inverse of [`command_topic`], [`state_topic`] and
/// [`link_topic`], used by readers to sort channels without string matching of their own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointStream {
    /// `/joint/{name}/command`.
    Command,
    /// `/joint/{name}/state`.
    State,
    /// `/joint/{name}/link`.
    Link,
}

/// Split a per-joint topic into its joint name and stream; `None` for any other topic.
pub fn parse_joint_topic(topic: &str) -> Option<(&str, JointStream)> {
    let rest = topic.strip_prefix("/joint/")?;
    let (joint, stream) = rest.rsplit_once('/')?;
    if joint.is_empty() || joint.contains('/') {
        return None;
    }
    let stream = match stream {
        "command" => JointStream::Command,
        "state" => JointStream::State,
        "link" => JointStream::Link,
        _ => return None,
    };
    Some((joint, stream))
}

/// A message type of the log: its schema's name and text (JSON Schema), serialised as JSON.
pub trait LogMessage: Serialize + DeserializeOwned {
    /// The schema record's `name`.
    const SCHEMA_NAME: &'static str;
    /// The schema record's data: a JSON Schema document.
    const SCHEMA: &'static str;
}

/// `/joint/{name}/command`, every control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandMsg {
    /// The commanded angle before shaping (rad).
    pub reference: f64,
    /// The angle after the shaper, i.e. what is sent (rad, before the conversion to ticks).
    pub shaped: f64,
    /// The goal position written to the servo (ticks, 4096 per revolution, after clamping).
    pub goal: i32,
}

/// JSON Schema of [`CommandMsg`].
pub const COMMAND_SCHEMA: &str = r#"{
  "title": "thirdarm.Command",
  "description": "A joint's command at one control tick",
  "type": "object",
  "properties": {
    "reference": { "type": "number", "description": "commanded angle before shaping, rad" },
    "shaped": { "type": "number", "description": "angle after the shaper, rad" },
    "goal": { "type": "integer", "description": "goal position written to the servo, ticks" }
  },
  "required": ["reference", "shaped", "goal"],
  "additionalProperties": false
}"#;

impl LogMessage for CommandMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Command";
    const SCHEMA: &'static str = COMMAND_SCHEMA;
}

/// `/joint/{name}/state`, at the state rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateMsg {
    /// Present position (rad).
    pub position: f64,
    /// Present velocity (rad/s).
    pub velocity: f64,
    /// Present current (A).
    pub current: f64,
    /// Present input voltage (V).
    pub voltage: f64,
    /// Present temperature (degrees C).
    pub temperature: f64,
    /// Hardware Error Status register (address 70) as read; 0 when healthy.
    pub hardware_error: u8,
}

/// JSON Schema of [`StateMsg`].
pub const STATE_SCHEMA: &str = r#"{
  "title": "thirdarm.State",
  "description": "A servo's state as read from the bus",
  "type": "object",
  "properties": {
    "position": { "type": "number", "description": "present position, rad" },
    "velocity": { "type": "number", "description": "present velocity, rad/s" },
    "current": { "type": "number", "description": "present current, A" },
    "voltage": { "type": "number", "description": "present input voltage, V" },
    "temperature": { "type": "number", "description": "present temperature, degrees C" },
    "hardware_error": { "type": "integer", "minimum": 0, "maximum": 255, "description": "Hardware Error Status bits" }
  },
  "required": ["position", "velocity", "current", "voltage", "temperature", "hardware_error"],
  "additionalProperties": false
}"#;

impl LogMessage for StateMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.State";
    const SCHEMA: &'static str = STATE_SCHEMA;
}

/// `/joint/{name}/link`, whenever the link angle is measured (IMU or simulator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkMsg {
    /// Link angle (rad).
    pub angle: f64,
}

/// JSON Schema of [`LinkMsg`].
pub const LINK_SCHEMA: &str = r#"{
  "title": "thirdarm.Link",
  "description": "A measured link angle (IMU or simulator)",
  "type": "object",
  "properties": {
    "angle": { "type": "number", "description": "link angle, rad" }
  },
  "required": ["angle"],
  "additionalProperties": false
}"#;

impl LogMessage for LinkMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Link";
    const SCHEMA: &'static str = LINK_SCHEMA;
}

/// `/stats`, once a second: counters since start and the last second's tick jitter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatsMsg {
    /// Control ticks run since start.
    pub ticks: u64,
    /// Ticks that missed their deadline since start.
    pub overruns: u64,
    /// Median tick wake-up jitter (microseconds).
    pub jitter_p50_us: f64,
    /// 99th percentile of the tick wake-up jitter (microseconds).
    pub jitter_p99_us: f64,
    /// Largest tick wake-up jitter (microseconds).
    pub jitter_max_us: f64,
    /// Bus transactions that failed (CRC, status error, framing) since start.
    pub bus_errors: u64,
    /// Bus replies that did not arrive in time since start.
    pub timeouts: u64,
    /// OSC messages rejected since start.
    pub osc_rejected: u64,
    /// Log messages dropped because the logger queue was full, since start.
    pub log_dropped: u64,
}

/// JSON Schema of [`StatsMsg`].
pub const STATS_SCHEMA: &str = r#"{
  "title": "thirdarm.Stats",
  "description": "Control loop and bus statistics, once a second",
  "type": "object",
  "properties": {
    "ticks": { "type": "integer", "minimum": 0 },
    "overruns": { "type": "integer", "minimum": 0 },
    "jitter_p50_us": { "type": "number" },
    "jitter_p99_us": { "type": "number" },
    "jitter_max_us": { "type": "number" },
    "bus_errors": { "type": "integer", "minimum": 0 },
    "timeouts": { "type": "integer", "minimum": 0 },
    "osc_rejected": { "type": "integer", "minimum": 0 },
    "log_dropped": { "type": "integer", "minimum": 0 }
  },
  "required": ["ticks", "overruns", "jitter_p50_us", "jitter_p99_us", "jitter_max_us",
               "bus_errors", "timeouts", "osc_rejected", "log_dropped"],
  "additionalProperties": false
}"#;

impl LogMessage for StatsMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Stats";
    const SCHEMA: &'static str = STATS_SCHEMA;
}

/// `/osc/in`, one per OSC message received (bundles unpacked), accepted or not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OscInMsg {
    /// Sender address, `ip:port`.
    pub from: String,
    /// OSC address pattern as received.
    pub address: String,
    /// The arguments as JSON (numbers, strings, ...), in order.
    pub args: serde_json::Value,
    /// Whether the daemon acted on the message.
    pub accepted: bool,
    /// Why it was rejected; `None` when accepted.
    pub error: Option<String>,
}

/// JSON Schema of [`OscInMsg`].
pub const OSC_IN_SCHEMA: &str = r#"{
  "title": "thirdarm.OscIn",
  "description": "An OSC message as received, and what became of it",
  "type": "object",
  "properties": {
    "from": { "type": "string", "description": "sender ip:port" },
    "address": { "type": "string" },
    "args": { "type": "array" },
    "accepted": { "type": "boolean" },
    "error": { "type": ["string", "null"], "description": "why it was rejected" }
  },
  "required": ["from", "address", "args", "accepted", "error"],
  "additionalProperties": false
}"#;

impl LogMessage for OscInMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.OscIn";
    const SCHEMA: &'static str = OSC_IN_SCHEMA;
}

/// `/events`: discrete things that happened, tagged by `kind` (`move`, `shaper_change`, ...).
///
/// Serialised flat: `{"kind": "move", "joint": "shoulder", ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EventMsg {
    /// A move was started on a joint.
    Move {
        /// Joint name.
        joint: String,
        /// Reference angle at the start (rad).
        from: f64,
        /// Target angle (rad).
        to: f64,
        /// Ramp velocity (rad/s).
        velocity: f64,
    },
    /// Shaping was switched or redesigned on a joint.
    ShaperChange {
        /// Joint name.
        joint: String,
        /// Whether shaping is on after the change.
        enabled: bool,
        /// Shaper type name (`zv`, `zvd`, `ei`, ...).
        shaper: String,
        /// Design natural frequency (rad/s).
        wn: f64,
        /// Design damping ratio.
        zeta: f64,
    },
    /// The experimental condition label changed (`/arm/condition`).
    Condition {
        /// The new label.
        label: String,
    },
    /// A note was scheduled.
    NoteScheduled {
        /// MIDI note number.
        note: i32,
        /// MIDI velocity.
        velocity: i32,
        /// When it is due (s since the Unix epoch).
        due: f64,
    },
    /// A note was played.
    NotePlayed {
        /// MIDI note number.
        note: i32,
        /// How late it was played (s; negative = early).
        lateness: f64,
    },
    /// A fault (servo hardware error, limit, bus failure).
    Fault {
        /// Joint concerned, if any.
        joint: Option<String>,
        /// What happened.
        message: String,
    },
    /// The bus changed state (`connected`, `lost`, `torque_on`, ...).
    BusState {
        /// The new state.
        state: String,
    },
}

/// JSON Schema of [`EventMsg`]: one alternative per `kind`.
pub const EVENT_SCHEMA: &str = r#"{
  "title": "thirdarm.Event",
  "description": "A discrete event, tagged by kind",
  "type": "object",
  "oneOf": [
    { "properties": { "kind": { "const": "move" }, "joint": { "type": "string" },
        "from": { "type": "number" }, "to": { "type": "number" }, "velocity": { "type": "number" } },
      "required": ["kind", "joint", "from", "to", "velocity"], "additionalProperties": false },
    { "properties": { "kind": { "const": "shaper_change" }, "joint": { "type": "string" },
        "enabled": { "type": "boolean" }, "shaper": { "type": "string" },
        "wn": { "type": "number" }, "zeta": { "type": "number" } },
      "required": ["kind", "joint", "enabled", "shaper", "wn", "zeta"], "additionalProperties": false },
    { "properties": { "kind": { "const": "condition" }, "label": { "type": "string" } },
      "required": ["kind", "label"], "additionalProperties": false },
    { "properties": { "kind": { "const": "note_scheduled" }, "note": { "type": "integer" },
        "velocity": { "type": "integer" }, "due": { "type": "number" } },
      "required": ["kind", "note", "velocity", "due"], "additionalProperties": false },
    { "properties": { "kind": { "const": "note_played" }, "note": { "type": "integer" },
        "lateness": { "type": "number" } },
      "required": ["kind", "note", "lateness"], "additionalProperties": false },
    { "properties": { "kind": { "const": "fault" }, "joint": { "type": ["string", "null"] },
        "message": { "type": "string" } },
      "required": ["kind", "joint", "message"], "additionalProperties": false },
    { "properties": { "kind": { "const": "bus_state" }, "state": { "type": "string" } },
      "required": ["kind", "state"], "additionalProperties": false }
  ]
}"#;

impl LogMessage for EventMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Event";
    const SCHEMA: &'static str = EVENT_SCHEMA;
}

/// Severity of a [`LogMsg`], numbered as `foxglove.Log`'s `level` enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum LogLevel {
    /// 0: unknown.
    Unknown,
    /// 1: debug.
    Debug,
    /// 2: info.
    Info,
    /// 3: warning.
    Warning,
    /// 4: error.
    Error,
    /// 5: fatal.
    Fatal,
}

impl From<LogLevel> for u8 {
    fn from(l: LogLevel) -> u8 {
        l as u8
    }
}

impl TryFrom<u8> for LogLevel {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        Ok(match v {
            0 => LogLevel::Unknown,
            1 => LogLevel::Debug,
            2 => LogLevel::Info,
            3 => LogLevel::Warning,
            4 => LogLevel::Error,
            5 => LogLevel::Fatal,
            _ => return Err(format!("log level {v} is outside 0..=5")),
        })
    }
}

/// A `foxglove.Log` timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogTime {
    /// Whole seconds since the Unix epoch.
    pub sec: u32,
    /// Nanoseconds within the second (0..1e9).
    pub nsec: u32,
}

impl LogTime {
    /// Split nanoseconds since the Unix epoch (an MCAP `log_time`).
    pub fn from_nanos(ns: u64) -> Self {
        // Seconds fit u32 until 2106.
        LogTime {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `/log`: one log line, in Foxglove's `foxglove.Log` shape so viewers show it natively.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogMsg {
    /// When the line was logged.
    pub timestamp: LogTime,
    /// Severity.
    pub level: LogLevel,
    /// The text.
    pub message: String,
    /// Logger name (the Rust module path).
    pub name: String,
    /// Source file.
    pub file: String,
    /// Source line.
    pub line: u32,
}

/// JSON Schema of `foxglove.Log` ([`LogMsg`]).
pub const LOG_SCHEMA: &str = r#"{
  "title": "foxglove.Log",
  "description": "A log message",
  "$comment": "Generated by https://github.com/foxglove/schemas",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "title": "time",
      "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999999999 }
      },
      "description": "Timestamp of log message"
    },
    "level": {
      "title": "foxglove.LogLevel",
      "description": "Log level",
      "oneOf": [
        { "title": "UNKNOWN", "const": 0 },
        { "title": "DEBUG", "const": 1 },
        { "title": "INFO", "const": 2 },
        { "title": "WARNING", "const": 3 },
        { "title": "ERROR", "const": 4 },
        { "title": "FATAL", "const": 5 }
      ]
    },
    "message": { "type": "string", "description": "Log message" },
    "name": { "type": "string", "description": "Process or node name" },
    "file": { "type": "string", "description": "Filename" },
    "line": { "type": "integer", "minimum": 0, "description": "Line number in the file" }
  }
}"#;

impl LogMessage for LogMsg {
    const SCHEMA_NAME: &'static str = "foxglove.Log";
    const SCHEMA: &'static str = LOG_SCHEMA;
}

/// JSON Schema of `/config`: the effective configuration, as a JSON object mirroring the TOML file.
pub const CONFIG_SCHEMA: &str = r#"{
  "title": "thirdarm.Config",
  "description": "The daemon's effective configuration (the TOML file as JSON, defaults filled in)",
  "type": "object"
}"#;

/// Schema name of `/config`.
pub const CONFIG_SCHEMA_NAME: &str = "thirdarm.Config";

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// The property names of a schema (or of one of its `oneOf` alternatives).
    fn keys(schema: &Value) -> Vec<String> {
        let mut k: Vec<String> = schema["properties"]
            .as_object()
            .expect("properties")
            .keys()
            .cloned()
            .collect();
        k.sort();
        k
    }

    fn json_keys<T: Serialize>(msg: &T) -> Vec<String> {
        let mut k: Vec<String> = serde_json::to_value(msg)
            .unwrap()
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        k.sort();
        k
    }

    /// Checks that the schema parses, names itself like the schema record, and lists exactly the
    /// fields serde writes, all of them required.
    fn schema_matches<T: LogMessage>(msg: &T) {
        let schema: Value = serde_json::from_str(T::SCHEMA).expect("schema is JSON");
        assert_eq!(schema["title"], T::SCHEMA_NAME);
        assert_eq!(keys(&schema), json_keys(msg));
        let mut req: Vec<String> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect();
        req.sort();
        assert_eq!(req, json_keys(msg));
        let text = serde_json::to_string(msg).unwrap();
        let back: T = serde_json::from_str(&text).unwrap();
        assert_eq!(
            serde_json::to_value(&back).unwrap(),
            serde_json::to_value(msg).unwrap()
        );
    }

    #[test]
    fn flat_schemas_match_structs() {
        schema_matches(&CommandMsg {
            reference: 0.5,
            shaped: 0.25,
            goal: 2211,
        });
        schema_matches(&StateMsg {
            position: 0.1,
            velocity: -0.2,
            current: 0.3,
            voltage: 12.1,
            temperature: 35.0,
            hardware_error: 0,
        });
        schema_matches(&LinkMsg { angle: 0.01 });
        schema_matches(&StatsMsg {
            ticks: 1000,
            overruns: 1,
            jitter_p50_us: 3.0,
            jitter_p99_us: 20.0,
            jitter_max_us: 55.0,
            bus_errors: 0,
            timeouts: 0,
            osc_rejected: 2,
            log_dropped: 0,
        });
        schema_matches(&OscInMsg {
            from: "127.0.0.1:9000".into(),
            address: "/arm/shoulder/angle".into(),
            args: serde_json::json!([0.5]),
            accepted: false,
            error: Some("angle 9 is outside -1.2..1.6".into()),
        });
    }

    #[test]
    fn every_event_kind_matches_its_schema_alternative() {
        let schema: Value = serde_json::from_str(EVENT_SCHEMA).unwrap();
        let alts = schema["oneOf"].as_array().unwrap();
        let events = [
            EventMsg::Move {
                joint: "shoulder".into(),
                from: 0.0,
                to: 1.45,
                velocity: 3.45,
            },
            EventMsg::ShaperChange {
                joint: "shoulder".into(),
                enabled: true,
                shaper: "zvd".into(),
                wn: 9.62,
                zeta: 0.1,
            },
            EventMsg::Condition {
                label: "shaped".into(),
            },
            EventMsg::NoteScheduled {
                note: 38,
                velocity: 100,
                due: 1.5e9,
            },
            EventMsg::NotePlayed {
                note: 38,
                lateness: 0.002,
            },
            EventMsg::Fault {
                joint: None,
                message: "bus lost".into(),
            },
            EventMsg::BusState {
                state: "connected".into(),
            },
        ];
        assert_eq!(events.len(), alts.len());
        for (ev, alt) in events.iter().zip(alts) {
            let v = serde_json::to_value(ev).unwrap();
            assert_eq!(v["kind"], alt["properties"]["kind"]["const"], "{v}");
            assert_eq!(keys(alt), json_keys(ev));
            let back: EventMsg = serde_json::from_value(v).unwrap();
            assert_eq!(&back, ev);
        }
    }

    #[test]
    fn log_msg_is_foxglove_shaped() {
        let m = LogMsg {
            timestamp: LogTime::from_nanos(1_700_000_000_123_456_789),
            level: LogLevel::Warning,
            message: "no link topic".into(),
            name: "thirdarm::ident".into(),
            file: "read.rs".into(),
            line: 12,
        };
        let v = serde_json::to_value(&m).unwrap();
        assert_eq!(v["level"], 3);
        assert_eq!(v["timestamp"]["sec"], 1_700_000_000u32);
        assert_eq!(v["timestamp"]["nsec"], 123_456_789u32);
        let schema: Value = serde_json::from_str(LOG_SCHEMA).unwrap();
        assert_eq!(keys(&schema), json_keys(&m));
        assert!(serde_json::from_str::<LogLevel>("6").is_err());
    }

    #[test]
    fn joint_topics_round_trip() {
        for (f, s) in [
            (command_topic as fn(&str) -> String, JointStream::Command),
            (state_topic, JointStream::State),
            (link_topic, JointStream::Link),
        ] {
            assert_eq!(parse_joint_topic(&f("shoulder")), Some(("shoulder", s)));
        }
        assert_eq!(parse_joint_topic("/joint//link"), None);
        assert_eq!(parse_joint_topic("/joint/a/b/link"), None);
        assert_eq!(parse_joint_topic("/joint/a/torque"), None);
        assert_eq!(parse_joint_topic(STATS_TOPIC), None);
        assert!(serde_json::from_str::<Value>(CONFIG_SCHEMA).is_ok());
    }
}
