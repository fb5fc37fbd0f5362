//! What the control thread hands the logger: small `Copy` records that cross a wait-free queue
//! without allocating. The logger thread turns them into the MCAP messages of `thirdarm_log`.

use thirdarm_log::{CommandMsg, EventMsg, StateMsg, StatsMsg};

use crate::control::event::{JointIx, RtEvent};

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
    /// The control loop's counters, once a second (`/stats`, with the counters the logger
    /// keeps itself added).
    Stats {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// The statistics.
        stats: LoopStats,
    },
    /// Something happened (`/events`).
    Event {
        /// Tick time, Unix ns.
        t_ns: u64,
        /// What.
        event: RtEvent,
    },
}

/// The control loop's part of `/stats`: only what the control thread counts, so that the record
/// stays small (the OSC and logger counters are the logger's to add).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopStats {
    /// Control ticks run since start.
    pub ticks: u64,
    /// Ticks the host woke a sample period or more late, since start.
    pub late_ticks: u64,
    /// The longest time one tick caught up since start, ms.
    pub catch_up_max_ms: f64,
    /// Ticks whose own work took a sample period or more, since start.
    pub overruns: u64,
    /// Tick wake-up lateness over the last second: median, 99th percentile, largest, us.
    pub jitter_p50_us: f64,
    /// See `jitter_p50_us`.
    pub jitter_p99_us: f64,
    /// See `jitter_p50_us`.
    pub jitter_max_us: f64,
    /// Failed bus transactions since start.
    pub bus_errors: u64,
    /// Replies that did not come in time since start.
    pub timeouts: u64,
    /// Late replies while the simulator's own thread stalled, since start (`--sim` only).
    pub sim_stalls: u64,
}

impl LoopStats {
    /// The `/stats` message, with the counters the logger keeps.
    pub fn to_msg(self, osc_rejected: u64, osc_foreign: u64, log_dropped: u64) -> StatsMsg {
        StatsMsg {
            ticks: self.ticks,
            late_ticks: self.late_ticks,
            catch_up_max_ms: self.catch_up_max_ms,
            overruns: self.overruns,
            jitter_p50_us: self.jitter_p50_us,
            jitter_p99_us: self.jitter_p99_us,
            jitter_max_us: self.jitter_max_us,
            bus_errors: self.bus_errors,
            timeouts: self.timeouts,
            sim_stalls: self.sim_stalls,
            osc_rejected,
            osc_foreign,
            log_dropped,
        }
    }
}

/// The `/events` message of an event, with joint indices turned into names.
pub fn event_msg(event: RtEvent, joints: &[String]) -> EventMsg {
    let name = |j: JointIx| {
        joints
            .get(j as usize)
            .cloned()
            .unwrap_or_else(|| format!("#{j}"))
    };
    match event {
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
            scheduled,
        } => EventMsg::ShaperChange {
            joint: name(joint),
            enabled,
            shaper: shaper.into(),
            wn,
            zeta,
            scheduled,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::event::Fault;

    #[test]
    fn records_stay_small_enough_for_a_deep_queue() {
        assert!(
            std::mem::size_of::<RtRecord>() <= 96,
            "{}",
            std::mem::size_of::<RtRecord>()
        );
    }

    #[test]
    fn events_name_their_joint() {
        let names = vec!["shoulder".to_string(), "elbow".to_string()];
        let m = event_msg(
            RtEvent::Fault {
                joint: Some(1),
                fault: Fault::NoReply,
            },
            &names,
        );
        assert_eq!(
            m,
            EventMsg::Fault {
                joint: Some("elbow".into()),
                message: "servo did not answer".into()
            }
        );
    }
}
