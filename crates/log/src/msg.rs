//! The message types of the log. Each one's JSON Schema is derived from the type itself
//! ([`LogMessage::schema`]), so the schema a file carries cannot disagree with what is written
//! in it; the field names are the contract that readers (Foxglove, `ident`, scripts) rely on.
//!
//! Units: rad, rad/s, s, A, V, degrees C.

use std::borrow::Cow;

use schemars::generate::SchemaSettings;
use schemars::{json_schema, JsonSchema, Schema, SchemaGenerator};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// A message type of the log: serialised as JSON, described by a JSON Schema derived from it.
pub trait LogMessage: Serialize + DeserializeOwned + JsonSchema {
    /// The schema record's `name` (and the schema's `title`), e.g. `thirdarm.Command`.
    const SCHEMA_NAME: &'static str;

    /// The schema record's data: the JSON Schema of what is *written* (the serialise contract:
    /// every field present, `None` as `null`), with every subschema inlined, because viewers
    /// show a self-contained schema best.
    fn schema() -> String {
        let mut schema = SchemaSettings::draft2020_12()
            .for_serialize()
            .with(|s| s.inline_subschemas = true)
            .into_generator()
            .into_root_schema_for::<Self>();
        schema.insert("title".into(), Self::SCHEMA_NAME.into());
        serde_json::to_string_pretty(&schema).expect("a schema is JSON")
    }
}

/// `/joint/{name}/command`, every control tick: a joint's command at one control tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CommandMsg {
    /// The commanded angle before shaping (rad).
    pub reference: f64,
    /// The angle after the shaper, i.e. what is sent (rad, before the conversion to ticks).
    pub shaped: f64,
    /// The goal position written to the servo (ticks, 4096 per revolution, after clamping).
    pub goal: i32,
}

impl LogMessage for CommandMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Command";
}

/// `/joint/{name}/state`, at the state rate: a servo's state as read from the bus.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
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

impl LogMessage for StateMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.State";
}

/// `/joint/{name}/link`, whenever the link angle is measured (IMU or simulator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkMsg {
    /// Link angle (rad).
    pub angle: f64,
}

impl LogMessage for LinkMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Link";
}

/// `/sim/contact`: a simulated stick met a drum's head (logged at the simulated instant of
/// contact).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactMsg {
    /// The striking joint's name.
    pub joint: String,
    /// The drum: the first note of the map whose pose and strike this head is under.
    pub note: u8,
    /// The head's contact angle (rad).
    pub angle: f64,
    /// How fast the stick hit the head (rad/s, towards it).
    pub speed: f64,
}

impl LogMessage for ContactMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.SimContact";
}

/// `/stats`, once a second: counters since start and the last second's tick jitter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StatsMsg {
    /// Control ticks run since start.
    pub ticks: u64,
    /// Ticks the host woke a sample period or more late since start: the core caught up the
    /// samples they missed, so motion kept its timing (0 in logs from before it was counted).
    #[serde(default)]
    pub late_ticks: u64,
    /// The longest time one tick caught up since start, ms.
    #[serde(default)]
    pub catch_up_max_ms: f64,
    /// Ticks whose own work took a sample period or more, since start.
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
    /// Under `--sim`, replies that missed their deadline while the simulator's own thread was
    /// stalled, or that it had sent and the host's tty layer held, since start: the machine's
    /// scheduling, not a servo fault (not in `timeouts`).
    pub sim_stalls: u64,
    /// State reads answered by one fast sync read since start (0 where the servos do not
    /// answer it, with `bus.fast_sync_read = "off"`, and in logs from before it was counted).
    #[serde(default)]
    pub fast_reads: u64,
    /// OSC messages rejected since start.
    pub osc_rejected: u64,
    /// OSC datagrams from hosts outside `osc.allow` since start, dropped undecoded.
    pub osc_foreign: u64,
    /// Log messages dropped because the logger queue was full, since start.
    pub log_dropped: u64,
    /// Foxglove viewers connected to the live view now (0 without `foxglove.listen`).
    #[serde(default)]
    pub live_viewers: u64,
    /// Messages for the live view dropped because its queue was full, since start.
    #[serde(default)]
    pub live_dropped: u64,
    /// Connections to the live view from hosts outside `foxglove.allow`, closed at once, since
    /// start.
    #[serde(default)]
    pub live_foreign: u64,
}

impl LogMessage for StatsMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Stats";
}

/// `/osc/in`, one per OSC message received (bundles unpacked), accepted or not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OscInMsg {
    /// Sender address, `ip:port`.
    pub from: String,
    /// OSC address pattern as received.
    pub address: String,
    /// The arguments as a JSON array (numbers, strings, ...), in order.
    #[schemars(with = "Vec<serde_json::Value>")]
    pub args: serde_json::Value,
    /// Whether the daemon acted on the message.
    pub accepted: bool,
    /// Why it was rejected; `null` when accepted.
    pub error: Option<String>,
}

impl LogMessage for OscInMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.OscIn";
}

/// `/events`: discrete things that happened, tagged by `kind` (`move`, `shaper_change`, ...).
///
/// Serialised flat: `{"kind": "move", "joint": "shoulder", ...}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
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
        /// Designed by the joint's pose schedule, not by a command (false in logs from before
        /// it was recorded).
        #[serde(default)]
        scheduled: bool,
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
    /// A note was played: its stick met the drum's head (the measured position reached the
    /// strike's contact angle).
    NotePlayed {
        /// MIDI note number.
        note: i32,
        /// How late the stick met the head (s; negative = early).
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
    /// A user-study session began (`/annotate study_session`): who, which protocol, in which order.
    StudySession {
        /// The subject's id.
        subject: String,
        /// The protocol file's text, as run.
        protocol: String,
        /// The session's conditions in order, comma-separated.
        order: String,
        /// How the order was drawn: `latin N` (row N of the balanced Latin square) or
        /// `random SEED`.
        counterbalance: String,
    },
    /// A piece of subject data (`/annotate study_subject`).
    StudySubject {
        /// The subject's id.
        subject: String,
        /// The measure (`biceps_circumference_cm`, ...).
        measure: String,
        /// The answer as given.
        value: String,
    },
    /// A study block began or ended (`/annotate study_block`): the condition boundaries.
    StudyBlock {
        /// The subject's id.
        subject: String,
        /// The block, from 1.
        block: i64,
        /// Its condition.
        condition: String,
        /// `start` or `end`.
        phase: String,
    },
    /// A rating after a block (`/annotate study_rating`).
    StudyRating {
        /// The subject's id.
        subject: String,
        /// The block rated, from 1.
        block: i64,
        /// Its condition.
        condition: String,
        /// The rating item.
        item: String,
        /// The rating, within the item's scale.
        value: i64,
    },
    /// The forced choice between the moving conditions (`/annotate study_choice`).
    StudyChoice {
        /// The subject's id.
        subject: String,
        /// The condition preferred.
        condition: String,
    },
    /// The subject's free comment (`/annotate study_comment`).
    StudyComment {
        /// The subject's id.
        subject: String,
        /// The comment.
        comment: String,
    },
}

impl LogMessage for EventMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Event";
}

impl EventMsg {
    /// Whether a client may have the daemon log this record (`/annotate`, docs/design.md, *OSC
    /// contract*): the user study's records are the study runner's to write, while every other
    /// kind is the daemon's own account of what it did, which no sender may forge.
    pub fn is_annotation(&self) -> bool {
        matches!(
            self,
            EventMsg::StudySession { .. }
                | EventMsg::StudySubject { .. }
                | EventMsg::StudyBlock { .. }
                | EventMsg::StudyRating { .. }
                | EventMsg::StudyChoice { .. }
                | EventMsg::StudyComment { .. }
        )
    }
}

/// Severity of a [`LogMsg`], numbered as `foxglove.Log`'s `level` enum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
#[repr(u8)]
pub enum LogLevel {
    /// 0: unknown.
    Unknown = 0,
    /// 1: debug.
    Debug = 1,
    /// 2: info.
    Info = 2,
    /// 3: warning.
    Warning = 3,
    /// 4: error.
    Error = 4,
    /// 5: fatal.
    Fatal = 5,
}

impl LogLevel {
    /// Every level, in number order (`ALL[n] as u8 == n`).
    pub const ALL: [LogLevel; 6] = [
        LogLevel::Unknown,
        LogLevel::Debug,
        LogLevel::Info,
        LogLevel::Warning,
        LogLevel::Error,
        LogLevel::Fatal,
    ];

    /// `foxglove.LogLevel`'s name of the level.
    pub fn name(self) -> &'static str {
        match self {
            LogLevel::Unknown => "UNKNOWN",
            LogLevel::Debug => "DEBUG",
            LogLevel::Info => "INFO",
            LogLevel::Warning => "WARNING",
            LogLevel::Error => "ERROR",
            LogLevel::Fatal => "FATAL",
        }
    }
}

impl From<LogLevel> for u8 {
    fn from(l: LogLevel) -> u8 {
        l as u8
    }
}

impl TryFrom<u8> for LogLevel {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        LogLevel::ALL
            .get(usize::from(v))
            .copied()
            .ok_or_else(|| format!("log level {v} is outside 0..=5"))
    }
}

/// Written by hand because the level is serialised as its number (`into = "u8"`): the derived
/// schema would allow any byte, this one lists the numbers and their `foxglove.LogLevel` names.
impl JsonSchema for LogLevel {
    fn schema_name() -> Cow<'static, str> {
        "foxglove.LogLevel".into()
    }

    fn inline_schema() -> bool {
        true
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        let levels: Vec<serde_json::Value> = LogLevel::ALL
            .iter()
            .map(|&l| serde_json::json!({ "title": l.name(), "const": l as u8 }))
            .collect();
        json_schema!({
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": levels,
        })
    }
}

/// A `foxglove.Log` timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct LogTime {
    /// Whole seconds since the Unix epoch.
    pub sec: u32,
    /// Nanoseconds within the second (0..1e9).
    #[schemars(range(max = 999_999_999))]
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
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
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

impl LogMessage for LogMsg {
    const SCHEMA_NAME: &'static str = "foxglove.Log";
}

/// `/config`, once per file: the daemon's effective configuration, the TOML file as a JSON
/// object with the defaults filled in. Its shape is the configuration's, not this crate's, so the
/// schema only says it is an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(transparent)]
pub struct ConfigMsg(
    #[schemars(with = "serde_json::Map<String, serde_json::Value>")] pub serde_json::Value,
);

impl LogMessage for ConfigMsg {
    const SCHEMA_NAME: &'static str = "thirdarm.Config";
}

#[cfg(test)]
mod tests {
    //! The drift test: every message the writer can produce is checked against the schema the
    //! file carries for it, and the field names of the contract are pinned, so neither a serde
    //! attribute that the schema derivation misreads nor a renamed field gets through.

    use super::*;
    use serde_json::{json, Value};

    /// One message: its schema (as the log carries it) and its JSON (as the log carries it).
    struct Case {
        name: &'static str,
        schema: Value,
        value: Value,
    }

    /// A [`Case`] of `msg`, after checking that it survives a JSON round trip unchanged.
    fn case<T: LogMessage + PartialEq + std::fmt::Debug>(msg: T) -> Case {
        let text = serde_json::to_string(&msg).unwrap();
        let back: T = serde_json::from_str(&text).unwrap();
        assert_eq!(back, msg, "{text}");
        Case {
            name: T::SCHEMA_NAME,
            schema: serde_json::from_str(&T::schema()).expect("a schema is JSON"),
            value: serde_json::from_str(&text).unwrap(),
        }
    }

    fn events() -> Vec<EventMsg> {
        vec![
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
                scheduled: true,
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
                lateness: -0.002,
            },
            EventMsg::Fault {
                joint: None,
                message: "bus lost".into(),
            },
            EventMsg::Fault {
                joint: Some("elbow".into()),
                message: "overheating".into(),
            },
            EventMsg::BusState {
                state: "connected".into(),
            },
            EventMsg::StudySession {
                subject: "p01".into(),
                protocol: "name = \"t\"".into(),
                order: "stationary,unshaped,shaped".into(),
                counterbalance: "latin 0".into(),
            },
            EventMsg::StudySubject {
                subject: "p01".into(),
                measure: "biceps_cm".into(),
                value: "31.5".into(),
            },
            EventMsg::StudyBlock {
                subject: "p01".into(),
                block: 1,
                condition: "shaped".into(),
                phase: "start".into(),
            },
            EventMsg::StudyRating {
                subject: "p01".into(),
                block: 1,
                condition: "shaped".into(),
                item: "comfort".into(),
                value: 4,
            },
            EventMsg::StudyChoice {
                subject: "p01".into(),
                condition: "shaped".into(),
            },
            EventMsg::StudyComment {
                subject: "p01".into(),
                comment: "smoother".into(),
            },
        ]
    }

    /// A message of every type and of every event kind.
    fn cases() -> Vec<Case> {
        let mut c = vec![
            case(CommandMsg {
                reference: 0.5,
                shaped: 0.25,
                goal: 2211,
            }),
            case(StateMsg {
                position: 0.1,
                velocity: -0.2,
                current: 0.3,
                voltage: 12.1,
                temperature: 35.0,
                hardware_error: 0x24,
            }),
            case(LinkMsg { angle: 0.01 }),
            case(ContactMsg {
                joint: "stick".into(),
                note: 38,
                angle: 0.5,
                speed: 5.9,
            }),
            case(StatsMsg {
                ticks: 1000,
                late_ticks: 4,
                catch_up_max_ms: 3.0,
                overruns: 1,
                jitter_p50_us: 3.0,
                jitter_p99_us: 20.0,
                jitter_max_us: 55.0,
                bus_errors: 0,
                timeouts: 0,
                sim_stalls: 3,
                fast_reads: 200,
                osc_rejected: 2,
                osc_foreign: 10_000,
                log_dropped: 0,
                live_viewers: 1,
                live_dropped: 7,
                live_foreign: 2,
            }),
            case(OscInMsg {
                from: "127.0.0.1:9000".into(),
                address: "/arm/shoulder/angle".into(),
                args: json!([0.5, "x"]),
                accepted: false,
                error: Some("angle 9 is outside -1.2..1.6".into()),
            }),
            case(OscInMsg {
                from: "127.0.0.1:9000".into(),
                address: "/arm/shoulder/angle".into(),
                args: json!([0.5]),
                accepted: true,
                error: None,
            }),
            case(LogMsg {
                timestamp: LogTime::from_nanos(1_700_000_000_123_456_789),
                level: LogLevel::Warning,
                message: "no link topic".into(),
                name: "thirdarm::ident".into(),
                file: "read.rs".into(),
                line: 12,
            }),
            case(ConfigMsg(
                json!({ "bus": { "baud": 4_000_000 }, "joints": [] }),
            )),
        ];
        c.extend(events().into_iter().map(case));
        c
    }

    /// Whether `value` is of JSON Schema type `ty`.
    fn has_type(value: &Value, ty: &str) -> bool {
        match ty {
            "null" => value.is_null(),
            "boolean" => value.is_boolean(),
            "integer" => value.is_i64() || value.is_u64(),
            "number" => value.is_number(),
            "string" => value.is_string(),
            "array" => value.is_array(),
            "object" => value.is_object(),
            _ => panic!("unknown type {ty}"),
        }
    }

    /// `value` against `schema`, for the part of JSON Schema that derived schemas use; a `$ref`
    /// is an error because the log's schemas are self-contained.
    fn check(schema: &Value, value: &Value) -> Result<(), String> {
        if schema == &Value::Bool(true) {
            return Ok(());
        }
        let s = schema
            .as_object()
            .ok_or(format!("schema {schema} is no object"))?;
        if s.contains_key("$ref") {
            return Err(format!("{schema} is not inlined"));
        }
        if let Some(alts) = s.get("oneOf").and_then(Value::as_array) {
            let ok = alts.iter().filter(|a| check(a, value).is_ok()).count();
            if ok != 1 {
                return Err(format!("{value} matches {ok} alternatives of {schema}"));
            }
        }
        if let Some(c) = s.get("const") {
            if c != value {
                return Err(format!("{value} is not {c}"));
            }
        }
        match s.get("type") {
            Some(Value::String(t)) if !has_type(value, t) => {
                return Err(format!("{value} is not of type {t}"))
            }
            Some(Value::Array(ts)) if !ts.iter().any(|t| has_type(value, t.as_str().unwrap())) => {
                return Err(format!("{value} is none of {ts:?}"))
            }
            _ => {}
        }
        let num = value.as_f64();
        if let (Some(min), Some(v)) = (s.get("minimum").and_then(Value::as_f64), num) {
            if v < min {
                return Err(format!("{v} < {min}"));
            }
        }
        if let (Some(max), Some(v)) = (s.get("maximum").and_then(Value::as_f64), num) {
            if v > max {
                return Err(format!("{v} > {max}"));
            }
        }
        if let (Some(items), Some(a)) = (s.get("items"), value.as_array()) {
            a.iter().try_for_each(|v| check(items, v))?;
        }
        if let Some(obj) = value.as_object() {
            let props = s.get("properties").and_then(Value::as_object);
            for (k, v) in obj {
                match props.and_then(|p| p.get(k)) {
                    Some(p) => check(p, v).map_err(|e| format!("{k}: {e}"))?,
                    None if s.get("additionalProperties") == Some(&Value::Bool(false)) => {
                        return Err(format!("{k} is not in the schema"))
                    }
                    None => {}
                }
            }
            for r in s
                .get("required")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
            {
                if !obj.contains_key(r.as_str().unwrap()) {
                    return Err(format!("{r} is required"));
                }
            }
        }
        Ok(())
    }

    #[test]
    fn every_message_matches_the_schema_the_log_carries_for_it() {
        for c in cases() {
            assert_eq!(c.schema["title"], c.name);
            check(&c.schema, &c.value).unwrap_or_else(|e| panic!("{}: {e}\n{}", c.name, c.schema));
        }
    }

    #[test]
    fn the_check_rejects_what_the_schemas_forbid() {
        let cmd = case(CommandMsg {
            reference: 0.5,
            shaped: 0.25,
            goal: 2211,
        });
        let mut extra = cmd.value.clone();
        extra["torque"] = json!(1);
        assert!(check(&cmd.schema, &extra).is_err());
        let mut missing = cmd.value.clone();
        missing.as_object_mut().unwrap().remove("goal");
        assert!(check(&cmd.schema, &missing).is_err());
        let mut fractional = cmd.value.clone();
        fractional["goal"] = json!(2211.5);
        assert!(check(&cmd.schema, &fractional).is_err());
        let ev = case(EventMsg::Condition { label: "a".into() });
        assert!(check(&ev.schema, &json!({ "kind": "conditions", "label": "a" })).is_err());
        assert!(check(&ev.schema, &json!({ "kind": "condition", "joint": "a" })).is_err());
        let log = case(LogMsg {
            timestamp: LogTime::from_nanos(0),
            level: LogLevel::Info,
            message: String::new(),
            name: String::new(),
            file: String::new(),
            line: 0,
        });
        let mut level = log.value.clone();
        level["level"] = json!(6);
        assert!(check(&log.schema, &level).is_err());
        let config = case(ConfigMsg(json!({})));
        assert!(check(&config.schema, &json!([1])).is_err());
    }

    /// The field names readers rely on, per schema (for events: per kind). A change here breaks
    /// every existing reader: fields may be added, never renamed or removed.
    #[test]
    fn the_contract_keeps_its_field_names() {
        let expected: &[(&str, &[&str])] = &[
            ("thirdarm.Command", &["goal", "reference", "shaped"]),
            (
                "thirdarm.State",
                &[
                    "current",
                    "hardware_error",
                    "position",
                    "temperature",
                    "velocity",
                    "voltage",
                ],
            ),
            ("thirdarm.Link", &["angle"]),
            ("thirdarm.SimContact", &["angle", "joint", "note", "speed"]),
            (
                "thirdarm.Stats",
                &[
                    "bus_errors",
                    "catch_up_max_ms",
                    "fast_reads",
                    "jitter_max_us",
                    "jitter_p50_us",
                    "jitter_p99_us",
                    "late_ticks",
                    "live_dropped",
                    "live_foreign",
                    "live_viewers",
                    "log_dropped",
                    "osc_foreign",
                    "osc_rejected",
                    "overruns",
                    "sim_stalls",
                    "ticks",
                    "timeouts",
                ],
            ),
            (
                "thirdarm.OscIn",
                &["accepted", "address", "args", "error", "from"],
            ),
            (
                "foxglove.Log",
                &["file", "level", "line", "message", "name", "timestamp"],
            ),
            ("thirdarm.Config", &[]),
            ("move", &["from", "joint", "kind", "to", "velocity"]),
            (
                "shaper_change",
                &[
                    "enabled",
                    "joint",
                    "kind",
                    "scheduled",
                    "shaper",
                    "wn",
                    "zeta",
                ],
            ),
            ("condition", &["kind", "label"]),
            ("note_scheduled", &["due", "kind", "note", "velocity"]),
            ("note_played", &["kind", "lateness", "note"]),
            ("fault", &["joint", "kind", "message"]),
            ("bus_state", &["kind", "state"]),
            (
                "study_session",
                &["counterbalance", "kind", "order", "protocol", "subject"],
            ),
            ("study_subject", &["kind", "measure", "subject", "value"]),
            (
                "study_block",
                &["block", "condition", "kind", "phase", "subject"],
            ),
            (
                "study_rating",
                &["block", "condition", "item", "kind", "subject", "value"],
            ),
            ("study_choice", &["condition", "kind", "subject"]),
            ("study_comment", &["comment", "kind", "subject"]),
        ];
        let props = |s: &Value| -> Vec<String> {
            let mut k: Vec<String> = s["properties"]
                .as_object()
                .map(|p| p.keys().cloned().collect())
                .unwrap_or_default();
            k.sort();
            k
        };
        let mut seen: Vec<(String, Vec<String>)> = Vec::new();
        for c in cases() {
            let key = match c.value.get("kind") {
                Some(kind) if c.name == EventMsg::SCHEMA_NAME => kind.as_str().unwrap().to_string(),
                _ => c.name.to_string(),
            };
            // The schema lists the fields (for an event, its alternative), and the message has
            // every one of them.
            let schema = match c.schema.get("oneOf") {
                Some(alts) if c.name == EventMsg::SCHEMA_NAME => alts
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|a| check(a, &c.value).is_ok())
                    .unwrap()
                    .clone(),
                _ => c.schema.clone(),
            };
            let fields = props(&schema);
            if c.name != ConfigMsg::SCHEMA_NAME {
                let mut written: Vec<String> =
                    c.value.as_object().unwrap().keys().cloned().collect();
                written.sort();
                assert_eq!(written, fields, "{key}");
            }
            if !seen.iter().any(|(k, _)| *k == key) {
                seen.push((key, fields));
            }
        }
        let expected: Vec<(String, Vec<String>)> = expected
            .iter()
            .map(|(k, f)| (k.to_string(), f.iter().map(|s| s.to_string()).collect()))
            .collect();
        assert_eq!(seen, expected);
        let alts = serde_json::from_str::<Value>(&EventMsg::schema()).unwrap()["oneOf"]
            .as_array()
            .unwrap()
            .len();
        assert_eq!(alts, 13, "one alternative per event kind");
    }

    #[test]
    fn log_msg_is_foxglove_shaped() {
        let c = case(LogMsg {
            timestamp: LogTime::from_nanos(1_700_000_000_123_456_789),
            level: LogLevel::Warning,
            message: "no link topic".into(),
            name: "thirdarm::ident".into(),
            file: "read.rs".into(),
            line: 12,
        });
        assert_eq!(c.value["level"], 3);
        assert_eq!(c.value["timestamp"]["sec"], 1_700_000_000u32);
        assert_eq!(c.value["timestamp"]["nsec"], 123_456_789u32);
        assert_eq!(
            c.schema["properties"]["level"]["oneOf"][3],
            json!({ "title": "WARNING", "const": 3 })
        );
        for (n, l) in LogLevel::ALL.iter().enumerate() {
            assert_eq!(*l as usize, n);
        }
        assert!(serde_json::from_str::<LogLevel>("6").is_err());
        assert_eq!(
            serde_json::from_str::<LogLevel>("5").unwrap(),
            LogLevel::Fatal
        );
    }
}
