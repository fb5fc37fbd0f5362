//! Notes: when each strike landed, against when it was due.
//!
//! A strike's time is as the daemon defines it (docs/design.md, *Time bases*: the tick on which
//! its joint's shaped command reaches the strike's `down` angle), which the daemon logs as the
//! `note_played` event with the lateness it measured. [`strike`] is the one place the report
//! reads a strike's time, so that a strike timed by measured contact changes this function only.

use serde::{Deserialize, Serialize};
use thirdarm_log::EventMsg;

use crate::read::{At, Run};

/// One played note.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Note {
    /// MIDI note number.
    pub note: i32,
    /// MIDI velocity, from the note's `note_scheduled` event.
    pub velocity: Option<i32>,
    /// When it was due (s since the start of the log): its timetag, or its arrival.
    pub due_s: Option<f64>,
    /// When its strike landed (s since the start of the log).
    pub strike_s: f64,
    /// How late the strike landed (s; negative = early), as the daemon measured it.
    pub lateness_s: f64,
    /// When the stick really met the drum, in a simulated run (s since the start of the log):
    /// the simulator's first contact from [`CONTACT_BEFORE_S`] before the daemon's estimate.
    pub contact_s: Option<f64>,
}

/// How much earlier than the daemon's estimate of a contact the simulator's true contact is
/// looked for (s): the estimate runs about a servo period late; a contact more than this early,
/// or [`CONTACT_AFTER_S`] late, belongs to another strike.
pub const CONTACT_BEFORE_S: f64 = 0.02;
/// See [`CONTACT_BEFORE_S`].
pub const CONTACT_AFTER_S: f64 = 0.05;

impl Note {
    /// How late the stick really met the drum (s), when both its due time and the
    /// simulator's contact are known.
    pub fn contact_lateness_s(&self) -> Option<f64> {
        Some(self.contact_s? - self.due_s?)
    }
}

/// A strike's time (s since the start of the log) and lateness (s) from its `note_played`
/// event; `None` for any other event.
pub fn strike(event: &At<EventMsg>) -> Option<(i32, f64, f64)> {
    match event.msg {
        EventMsg::NotePlayed { note, lateness } => Some((note, event.t, lateness)),
        _ => None,
    }
}

/// Every played note, each matched with the earliest unmatched `note_scheduled` event of the
/// same note number before it.
pub fn notes(run: &Run) -> Vec<Note> {
    let mut scheduled: Vec<Option<(i32, i32, f64)>> = run
        .events
        .iter()
        .filter_map(|e| match e.msg {
            EventMsg::NoteScheduled {
                note,
                velocity,
                due,
            } => Some(Some((
                note,
                velocity,
                due - run.start_unix_ns as f64 * 1e-9,
            ))),
            _ => None,
        })
        .collect();
    run.events
        .iter()
        .filter_map(strike)
        .map(|(note, strike_s, lateness_s)| {
            let matched = scheduled
                .iter_mut()
                .find(|s| s.is_some_and(|s| s.0 == note))
                .and_then(Option::take);
            let due_s = matched.map(|m| m.2);
            let estimate = due_s.map_or(strike_s, |d| d + lateness_s);
            let contact_s = run
                .contacts
                .iter()
                .map(|c| c.t)
                .find(|&t| t >= estimate - CONTACT_BEFORE_S)
                .filter(|&t| t <= estimate + CONTACT_AFTER_S);
            Note {
                note,
                velocity: matched.map(|m| m.1),
                due_s,
                strike_s,
                lateness_s,
                contact_s,
            }
        })
        .collect()
}
