//! The control thread's records ([`RtRecord`](crate::control::records::RtRecord)) turned into the MCAP messages of `thirdarm_log`:
//! the one conversion from the real-time form to the log contract.

use thirdarm_log::{EventMsg, StatsMsg};

use crate::config::JointIndex;
use crate::control::event::RtEvent;
use crate::control::records::LoopStats;
#[cfg(test)]
use crate::control::records::RtRecord;

impl LoopStats {
    /// The `/stats` message, with the counters the other threads keep.
    pub fn to_msg(self, others: OtherCounts) -> StatsMsg {
        let OtherCounts {
            fast_reads,
            osc_rejected,
            osc_foreign,
            log_dropped,
            live,
        } = others;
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
            // The log's name: only the simulator excuses a late reply.
            sim_stalls: self.excused,
            fast_reads,
            osc_rejected,
            osc_foreign,
            log_dropped,
            live_viewers: live.viewers,
            live_dropped: live.dropped,
            live_foreign: live.foreign,
        }
    }
}

/// The `/stats` counters the control thread does not keep, since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OtherCounts {
    /// State reads answered by one fast sync read (the bus thread's).
    pub fast_reads: u64,
    /// OSC messages rejected.
    pub osc_rejected: u64,
    /// OSC datagrams from outside `osc.allow`.
    pub osc_foreign: u64,
    /// Log records dropped.
    pub log_dropped: u64,
    /// The live view's counts.
    pub live: crate::live::LiveCounts,
}

/// The `/events` message of an event, with joint indices turned into names.
pub fn event_msg(event: RtEvent, joints: &[String]) -> EventMsg {
    let name = |j: JointIndex| {
        joints
            .get(j.get())
            .cloned()
            .unwrap_or_else(|| format!("#{}", j.get()))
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
            note: note.get().into(),
            velocity: velocity.into(),
            due: due_unix_ns as f64 * 1e-9,
        },
        RtEvent::NotePlayed { note, lateness_s } => EventMsg::NotePlayed {
            note: note.get().into(),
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
                joint: Some(JointIndex::new(1)),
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
