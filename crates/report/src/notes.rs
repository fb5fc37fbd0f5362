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
            Note {
                note,
                velocity: matched.map(|m| m.1),
                due_s: matched.map(|m| m.2),
                strike_s,
                lateness_s,
            }
        })
        .collect()
}
