//! The OSC address space (docs/design.md, *OSC contract*): from a datagram to validated
//! actions, one per message, each either accepted or rejected with a reason. Pure (no I/O, time
//! passed in), so the fuzz tests run it directly. It checks what the config decides; what depends
//! on the state of the arm (which design a joint runs, whether it has a shaper yet) the control
//! core resolves when it applies the command, in order, and reports as a fault.

use rosc::{OscMessage, OscPacket};
use serde_json::Value;
use shaper::ShaperType;
use thirdarm_log::EventMsg;

use super::args::{arity, flag, float, int, string, to_json};
use super::framing::{split, Element};
use super::timetag::Due;
use crate::command::Command;
use crate::config::{Config, JointIndex};

/// Longest `/arm/condition` label kept.
pub const MAX_LABEL: usize = 256;

/// Longest text argument of a `/study/*` message (a protocol file, a comment).
pub const MAX_STUDY_TEXT: usize = 16_384;

/// What an accepted message asks for (a [`Command`] is large; it is handed on by value).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// A command for the control thread, handed over at once with its timetag (see
    /// [`crate::command::Timed::at_unix_ns`]): for a note any timetag, for the others only a
    /// future one (a past one runs at once).
    Control {
        /// The command.
        command: Command,
        /// Its timetag, ns since the Unix epoch.
        at_unix_ns: Option<u64>,
    },
    /// Label the experimental condition (logged).
    Condition(String),
    /// A user-study record from `thirdarm study run` (`/study/*`), logged as an `/events`
    /// kind; `/study/session` also has every joint's shaper design sent back, so the runner
    /// knows the state it switches conditions from (docs/design.md, *User study*).
    Study(EventMsg),
    /// An IMU's link angle for a joint (logged, and sent as telemetry).
    Imu {
        /// The joint.
        joint: JointIndex,
        /// Link angle (rad).
        angle: f64,
    },
}

/// One message of a datagram, decoded: what it said and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    /// The address as received (empty if the datagram could not be split into messages).
    pub address: String,
    /// The arguments as JSON, for the log.
    pub args: Value,
    /// When it was due.
    pub due: Due,
    /// The action, or why not.
    pub result: Result<Action, String>,
}

/// Decodes datagrams against a config.
#[derive(Debug, Clone)]
pub struct Decoder {
    cfg: Config,
    max_ahead_ns: u64,
}

/// The addresses understood, for the "unknown address" reason.
const ADDRESSES: &str = "/arm/{joint}/angle, /arm/note, /arm/shaper/enable, /arm/{joint}/shaper/enable, \
                         /arm/{joint}/shaper, /arm/condition, /arm/torque, /arm/stop, /arm/home, /imu/{joint}/angle, \
                         /study/session, /study/subject, /study/block, /study/rating, /study/choice, /study/comment";

impl Decoder {
    /// A decoder for `cfg`'s joints, notes and limits.
    pub fn new(cfg: &Config) -> Self {
        Decoder {
            cfg: cfg.clone(),
            max_ahead_ns: (cfg.osc.max_ahead_s * 1e9) as u64,
        }
    }

    /// Decode every message of `datagram` at wall-clock time `now_unix_ns`. A datagram that cannot
    /// be split gives one rejected entry.
    pub fn decode(&self, datagram: &[u8], now_unix_ns: u64) -> Vec<Decoded> {
        match split(datagram) {
            Err(reason) => vec![Decoded {
                address: String::new(),
                args: Value::Array(vec![]),
                due: Due::Now,
                result: Err(reason),
            }],
            Ok(elements) => elements
                .into_iter()
                .map(|e| self.message(e, now_unix_ns))
                .collect(),
        }
    }

    fn message(&self, e: Element<'_>, now: u64) -> Decoded {
        let (address, parsed) = parse_message(e.bytes);
        let (args, result) = match parsed {
            Err(reason) => (Value::Array(vec![]), Err(reason)),
            Ok(m) => (to_json(&m.args), self.route(&m, e.due, now)),
        };
        Decoded {
            address,
            args,
            due: e.due,
            result,
        }
    }

    fn joint(&self, name: &str, address: &str) -> Result<JointIndex, String> {
        self.cfg.joint_index(name).ok_or_else(|| {
            let names: Vec<&str> = self.cfg.joints.iter().map(|j| j.name.as_str()).collect();
            format!(
                "{address}: unknown joint \"{name}\": joints are {}",
                names.join(", ")
            )
        })
    }

    fn route(&self, m: &OscMessage, due: Due, now: u64) -> Result<Action, String> {
        let addr = m.addr.as_str();
        let at = match due {
            Due::Now => None,
            Due::At(t) if t > now.saturating_add(self.max_ahead_ns) => {
                return Err(format!(
                    "{addr}: timetag is {:.3} s ahead, beyond osc.max_ahead_s = {} s",
                    (t - now) as f64 * 1e-9,
                    self.cfg.osc.max_ahead_s
                ))
            }
            Due::At(t) => Some(t),
        };
        let a = &m.args[..];
        let segments: Vec<&str> = addr.split('/').skip(1).collect();
        let ctx = |e: String| format!("{addr} {e}");
        let command = match segments.as_slice() {
            ["arm", "note"] => {
                arity(a, 2..=2, "i i (note, velocity)").map_err(ctx)?;
                let note = int(a, 0, "note").map_err(ctx)?;
                let velocity = int(a, 1, "velocity").map_err(ctx)?;
                // A note's timetag is when its strike lands, even a past one (it is reported
                // late); the control core schedules it.
                let command = Command::note(&self.cfg, note, velocity).map_err(|r| ctx(r.0))?;
                return Ok(Action::Control {
                    command,
                    at_unix_ns: at,
                });
            }
            ["arm", "shaper", "enable"] => {
                arity(a, 1..=1, "i (0 or 1)").map_err(ctx)?;
                let enabled = flag(a, 0, "enable").map_err(ctx)?;
                Command::ShaperEnable {
                    joint: None,
                    enabled,
                }
            }
            ["arm", "condition"] => {
                arity(a, 1..=1, "s (label)").map_err(ctx)?;
                let label = string(a, 0, "label").map_err(ctx)?;
                if label.len() > MAX_LABEL {
                    return Err(format!(
                        "{addr}: label of {} bytes is longer than {MAX_LABEL}",
                        label.len()
                    ));
                }
                return Ok(Action::Condition(label.to_owned()));
            }
            ["arm", "torque"] => {
                arity(a, 1..=1, "i (0 or 1)").map_err(ctx)?;
                Command::Torque(flag(a, 0, "torque").map_err(ctx)?)
            }
            ["arm", "stop"] => {
                arity(a, 0..=0, "no arguments").map_err(ctx)?;
                Command::Stop
            }
            ["arm", "home"] => {
                arity(a, 0..=0, "no arguments").map_err(ctx)?;
                Command::Home
            }
            ["arm", j, "angle"] => {
                let joint = self.joint(j, addr)?;
                arity(a, 1..=2, "f [f] (angle rad, velocity rad/s)").map_err(ctx)?;
                let angle = float(a, 0, "angle").map_err(ctx)?;
                let velocity = if a.len() == 2 {
                    Some(float(a, 1, "velocity").map_err(ctx)?)
                } else {
                    None
                };
                Command::move_to(&self.cfg, joint, angle, velocity).map_err(|r| ctx(r.0))?
            }
            ["arm", j, "shaper", "enable"] => {
                let joint = self.joint(j, addr)?;
                arity(a, 1..=1, "i (0 or 1)").map_err(ctx)?;
                let enabled = flag(a, 0, "enable").map_err(ctx)?;
                Command::ShaperEnable {
                    joint: Some(joint),
                    enabled,
                }
            }
            ["arm", j, "shaper"] => {
                let joint = self.joint(j, addr)?;
                arity(a, 1..=3, "s [f f] (type, wn rad/s, zeta)").map_err(ctx)?;
                if a.len() == 2 {
                    return Err(format!(
                        "{addr} expects s [f f] (type, or type, wn and zeta), got 2 arguments"
                    ));
                }
                let name = string(a, 0, "type").map_err(ctx)?;
                if name == "schedule" && a.len() == 1 {
                    // Back to the configured schedule, which a live design replaced.
                    Command::follow_schedule(&self.cfg, joint).map_err(|r| ctx(r.0))?
                } else {
                    let kind: ShaperType = name.parse().map_err(|e| format!("{addr}: {e}"))?;
                    if a.len() == 1 {
                        // Keeps the wn and zeta the joint runs when the core applies it.
                        Command::shaper_type(joint, kind)
                    } else {
                        let wn = float(a, 1, "wn").map_err(ctx)?;
                        let zeta = float(a, 2, "zeta").map_err(ctx)?;
                        Command::shaper_design(&self.cfg, joint, kind, wn, zeta)
                            .map_err(|r| ctx(r.0))?
                    }
                }
            }
            ["study", what] => return study(what, a).map(Action::Study).map_err(ctx),
            ["imu", j, "angle"] => {
                let joint = self.joint(j, addr)?;
                arity(a, 1..=1, "f (link angle rad)").map_err(ctx)?;
                let angle = float(a, 0, "angle").map_err(ctx)?;
                return Ok(Action::Imu { joint, angle });
            }
            _ => {
                return Err(format!(
                    "unknown address {addr}: the daemon understands {ADDRESSES}"
                ))
            }
        };
        Ok(Action::Control {
            command,
            at_unix_ns: at.filter(|&t| t > now),
        })
    }
}

/// A `/study/{what}` message as its `/events` record, or why not (the address is added by the
/// caller).
fn study(what: &str, a: &[rosc::OscType]) -> Result<EventMsg, String> {
    let text = |i: usize, name: &str| -> Result<String, String> {
        let s = string(a, i, name)?;
        if s.len() > MAX_STUDY_TEXT {
            return Err(format!(
                "{name} of {} bytes is longer than {MAX_STUDY_TEXT}",
                s.len()
            ));
        }
        Ok(s.to_owned())
    };
    Ok(match what {
        "session" => {
            arity(
                a,
                4..=4,
                "s s s s (subject, protocol, order, counterbalance)",
            )?;
            EventMsg::StudySession {
                subject: text(0, "subject")?,
                protocol: text(1, "protocol")?,
                order: text(2, "order")?,
                counterbalance: text(3, "counterbalance")?,
            }
        }
        "subject" => {
            arity(a, 3..=3, "s s s (subject, measure, value)")?;
            EventMsg::StudySubject {
                subject: text(0, "subject")?,
                measure: text(1, "measure")?,
                value: text(2, "value")?,
            }
        }
        "block" => {
            arity(a, 4..=4, "s i s s (subject, block, condition, start|end)")?;
            let phase = text(3, "phase")?;
            if phase != "start" && phase != "end" {
                return Err(format!("phase \"{phase}\" must be start or end"));
            }
            EventMsg::StudyBlock {
                subject: text(0, "subject")?,
                block: int(a, 1, "block")?,
                condition: text(2, "condition")?,
                phase,
            }
        }
        "rating" => {
            arity(
                a,
                5..=5,
                "s i s s i (subject, block, condition, item, value)",
            )?;
            EventMsg::StudyRating {
                subject: text(0, "subject")?,
                block: int(a, 1, "block")?,
                condition: text(2, "condition")?,
                item: text(3, "item")?,
                value: int(a, 4, "value")?,
            }
        }
        "choice" => {
            arity(a, 2..=2, "s s (subject, condition)")?;
            EventMsg::StudyChoice {
                subject: text(0, "subject")?,
                condition: text(1, "condition")?,
            }
        }
        "comment" => {
            arity(a, 2..=2, "s s (subject, comment)")?;
            EventMsg::StudyComment {
                subject: text(0, "subject")?,
                comment: text(1, "comment")?,
            }
        }
        _ => {
            return Err(format!(
                "is not a study message: the daemon understands {ADDRESSES}"
            ))
        }
    })
}

/// The address (as far as it can be read) and the decoded message, or why it could not be.
fn parse_message(bytes: &[u8]) -> (String, Result<OscMessage, String>) {
    let Some(end) = bytes.iter().position(|&b| b == 0) else {
        return (String::new(), Err("address is not NUL-terminated".into()));
    };
    let address = String::from_utf8_lossy(&bytes[..end]).into_owned();
    if let Some(c) = address
        .chars()
        .find(|c| matches!(c, '*' | '?' | '[' | ']' | '{' | '}' | ',' | '#' | ' '))
    {
        let r = format!("address {address} contains '{c}': patterns are not supported, send the literal address");
        return (address, Err(r));
    }
    // The type tag string follows the padded address; arrays are refused before rosc builds them
    // (rosc nests arrays as deep as the tags say, and dropping a deep one recurses).
    let tags_at = (end + 4) & !3;
    let tags = bytes.get(tags_at..).unwrap_or(&[]);
    if tags.first() != Some(&b',') {
        return (
            address,
            Err("missing type tag string (it must start with ',')".into()),
        );
    }
    let tag_end = tags.iter().position(|&b| b == 0).unwrap_or(tags.len());
    if tags[..tag_end].iter().any(|&b| b == b'[' || b == b']') {
        let r = format!("{address}: array arguments are not accepted by any address");
        return (address, Err(r));
    }
    let r = match rosc::decoder::decode_udp(bytes) {
        Err(e) => Err(format!("{address}: {e}")),
        Ok((rest, _)) if !rest.is_empty() => Err(format!(
            "{address}: {} bytes after the arguments",
            rest.len()
        )),
        Ok((_, OscPacket::Message(m))) => Ok(m),
        Ok((_, OscPacket::Bundle(_))) => Err("a bundle where a message was expected".into()),
    };
    (address, r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rosc::OscType::{Int as I, String as S};

    fn decode(addr: &str, args: Vec<rosc::OscType>) -> Result<Action, String> {
        let bytes = rosc::encoder::encode(&OscPacket::Message(OscMessage {
            addr: addr.into(),
            args,
        }))
        .unwrap();
        let mut d = Decoder::new(&Config::builtin_sim()).decode(&bytes, 0);
        d.remove(0).result
    }

    #[test]
    fn study_messages_become_their_events() {
        let s = |v: &str| S(v.into());
        assert_eq!(
            decode(
                "/study/rating",
                vec![s("p1"), I(2), s("shaped"), s("comfort"), I(4)]
            ),
            Ok(Action::Study(EventMsg::StudyRating {
                subject: "p1".into(),
                block: 2,
                condition: "shaped".into(),
                item: "comfort".into(),
                value: 4,
            }))
        );
        assert_eq!(
            decode("/study/block", vec![s("p1"), I(1), s("zv"), s("end")]),
            Ok(Action::Study(EventMsg::StudyBlock {
                subject: "p1".into(),
                block: 1,
                condition: "zv".into(),
                phase: "end".into(),
            }))
        );
        assert_eq!(
            decode("/study/choice", vec![s("p1"), s("unshaped")]),
            Ok(Action::Study(EventMsg::StudyChoice {
                subject: "p1".into(),
                condition: "unshaped".into(),
            }))
        );
    }

    #[test]
    fn malformed_study_messages_are_refused_with_the_address_and_reason() {
        let s = |v: &str| S(v.into());
        let e = decode(
            "/study/rating",
            vec![s("p1"), I(2), s("shaped"), s("comfort")],
        )
        .unwrap_err();
        assert_eq!(
            e,
            "/study/rating expects s i s s i (subject, block, condition, item, value), got 4 argument(s)"
        );
        let e = decode("/study/block", vec![s("p1"), I(1), s("zv"), s("middle")]).unwrap_err();
        assert_eq!(e, "/study/block phase \"middle\" must be start or end");
        let e = decode(
            "/study/comment",
            vec![s("p1"), s(&"x".repeat(MAX_STUDY_TEXT + 1))],
        )
        .unwrap_err();
        assert!(
            e.contains("comment of 16385 bytes is longer than 16384"),
            "{e}"
        );
        let e = decode("/study/ratings", vec![]).unwrap_err();
        assert!(
            e.starts_with("/study/ratings is not a study message"),
            "{e}"
        );
    }
}
