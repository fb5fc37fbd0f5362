//! What the control thread hands the logger: small `Copy` records that cross a wait-free queue
//! without allocating. The logger thread turns them into the MCAP messages of `ident::logformat`.

use ident::logformat::{CommandMsg, EventMsg, StateMsg, StatsMsg};

/// A joint, by its index in the configuration's joint list.
pub type JointIx = u8;

/// One record from the control thread. Times are nanoseconds since the Unix epoch of the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RtRecord {
    /// A joint's command at one tick (`/joint/{name}/command`).
    Command {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// Which joint.
        joint: JointIx,
        /// Reference, shaped angle and goal ticks.
        msg: CommandMsg,
    },
    /// A joint's servo state as read from the bus (`/joint/{name}/state`).
    State {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// Which joint.
        joint: JointIx,
        /// The decoded registers.
        msg: StateMsg,
    },
    /// A measured link angle (`/joint/{name}/link`).
    Link {
        /// Measurement time, Unix ns.
        t_ns: u64,
        /// Which joint.
        joint: JointIx,
        /// Link angle, rad.
        angle: f64,
    },
    /// The control loop's counters, once a second (`/stats`); the logger fills in
    /// `osc_rejected` and `log_dropped`, which it counts.
    Stats {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// The statistics.
        stats: StatsMsg,
    },
    /// Something happened (`/events`).
    Event {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// What.
        event: RtEvent,
    },
}

/// A discrete event of the control thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RtEvent {
    /// A move started.
    Move {
        /// Which joint.
        joint: JointIx,
        /// Reference at the start, rad.
        from: f64,
        /// Target, rad.
        to: f64,
        /// Ramp velocity, rad/s.
        velocity: f64,
    },
    /// Shaping switched or redesigned.
    ShaperChange {
        /// Which joint.
        joint: JointIx,
        /// Shaping on after the change.
        enabled: bool,
        /// Shaper type name.
        shaper: &'static str,
        /// Design frequency, rad/s.
        wn: f64,
        /// Design damping ratio.
        zeta: f64,
    },
    /// A note was scheduled to land at `due_unix_ns`.
    NoteScheduled {
        /// MIDI note.
        note: u8,
        /// MIDI velocity.
        velocity: u8,
        /// When the strike is due, Unix ns.
        due_unix_ns: u64,
    },
    /// A note's strike landed.
    NotePlayed {
        /// MIDI note.
        note: u8,
        /// Landing time minus due time, s.
        lateness_s: f64,
    },
    /// A fault.
    Fault {
        /// The joint concerned, if one is.
        joint: Option<JointIx>,
        /// What went wrong.
        fault: Fault,
    },
    /// The bus changed state.
    Bus(BusState),
}

/// Faults the control thread reports (formatted into words by the logger thread).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The servo reported a hardware error (Hardware Error Status bits); it is held.
    HardwareError(u8),
    /// The servo did not answer a read.
    NoReply,
    /// A reply was corrupt or carried a status error.
    BadReply,
    /// A note could not be scheduled: too many pending.
    NoteQueueFull(u8),
    /// A note with no entry in the note map.
    UnknownNote(u8),
    /// A live redesign was longer than the joint's delay line holds; the old shaper stays.
    ShaperTooLong,
    /// The control loop wrote nothing for longer than the Bus Watchdog, which has stopped the
    /// servos; it was cleared and armed again.
    WatchdogRearmed,
    /// The servo's Return Delay Time is not `bus.return_delay_us` and its torque was on, so it
    /// could not be written: replies may miss their deadlines.
    ReturnDelayDiffers,
}

/// States of the serial link to the servos.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusState {
    /// Port open, servos answering; control resumed from their present positions.
    Connected,
    /// The port is gone (cable pulled); retrying.
    Disconnected,
    /// Torque switched on.
    TorqueOn,
    /// Torque switched off.
    TorqueOff,
}

impl BusState {
    /// The word logged in `/events` and sent on `/arm/error`.
    pub fn name(self) -> &'static str {
        match self {
            BusState::Connected => "bus connected",
            BusState::Disconnected => "bus disconnected",
            BusState::TorqueOn => "torque on",
            BusState::TorqueOff => "torque off",
        }
    }
}

impl Fault {
    /// A sentence for the log and the music software.
    pub fn describe(self) -> String {
        match self {
            Fault::HardwareError(bits) => format!(
                "hardware error 0x{bits:02x} ({}); joint held, reboot the servo to clear it",
                hardware_error_words(bits)
            ),
            Fault::NoReply => "servo did not answer".into(),
            Fault::BadReply => "corrupt or failed reply from servo".into(),
            Fault::NoteQueueFull(n) => format!("note {n} dropped: too many notes pending"),
            Fault::UnknownNote(n) => format!("note {n} is not in the note map"),
            Fault::WatchdogRearmed => {
                "control stalled longer than the bus watchdog, which stopped the servos; re-armed"
                    .into()
            }
            Fault::ReturnDelayDiffers => {
                "return delay differs from bus.return_delay_us and torque is on; \
                 switch torque off (/arm/torque 0) and back on to set it"
                    .into()
            }
            Fault::ShaperTooLong => {
                "shaper redesign refused: longer than the delay line; the previous shaper stays"
                    .into()
            }
        }
    }
}

/// The MX-64(2.0) Hardware Error Status bits in words.
pub fn hardware_error_words(bits: u8) -> String {
    let words: Vec<&str> = dynamixel::table::HardwareError(bits).names().collect();
    if words.is_empty() {
        "unknown bits".into()
    } else {
        words.join(", ")
    }
}

impl RtEvent {
    /// The `/events` message, with joint indices turned into names.
    pub fn to_msg(self, joints: &[String]) -> EventMsg {
        let name = |j: JointIx| {
            joints
                .get(j as usize)
                .cloned()
                .unwrap_or_else(|| format!("#{j}"))
        };
        match self {
            RtEvent::Move {
                joint,
                from,
                to,
                velocity,
            } => EventMsg::Move {
                joint: name(joint),
                from,
                to,
                velocity,
            },
            RtEvent::ShaperChange {
                joint,
                enabled,
                shaper,
                wn,
                zeta,
            } => EventMsg::ShaperChange {
                joint: name(joint),
                enabled,
                shaper: shaper.into(),
                wn,
                zeta,
            },
            RtEvent::NoteScheduled {
                note,
                velocity,
                due_unix_ns,
            } => EventMsg::NoteScheduled {
                note: note.into(),
                velocity: velocity.into(),
                due: due_unix_ns as f64 * 1e-9,
            },
            RtEvent::NotePlayed { note, lateness_s } => EventMsg::NotePlayed {
                note: note.into(),
                lateness: lateness_s,
            },
            RtEvent::Fault { joint, fault } => EventMsg::Fault {
                joint: joint.map(name),
                message: fault.describe(),
            },
            RtEvent::Bus(state) => EventMsg::BusState {
                state: state.name().into(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_stay_small_enough_for_a_deep_queue() {
        assert!(
            std::mem::size_of::<RtRecord>() <= 96,
            "{}",
            std::mem::size_of::<RtRecord>()
        );
    }

    #[test]
    fn hardware_error_bits_in_words() {
        assert_eq!(hardware_error_words(0x24), "overheating, overload");
        assert!(Fault::HardwareError(0x20).describe().contains("reboot"));
    }

    #[test]
    fn events_name_their_joint() {
        let names = vec!["shoulder".to_string(), "elbow".to_string()];
        let m = RtEvent::Fault {
            joint: Some(1),
            fault: Fault::NoReply,
        }
        .to_msg(&names);
        assert_eq!(
            m,
            EventMsg::Fault {
                joint: Some("elbow".into()),
                message: "servo did not answer".into()
            }
        );
    }
}
