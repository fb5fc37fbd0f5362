//! A clean first run: a minute of `run --sim --no-realtime` with moves and notes prints no error;
//! the simulator's own stalls are counted in `/stats`, and a servo made silent on purpose is
//! still reported. One exception, as on hardware: a stall longer than the servos' Bus Watchdog,
//! of the simulator's thread or of the control loop (which an overloaded machine can give threads
//! that are not real-time), stops the servos, and the daemon says so and what it cost (the notes
//! of that moment), and one longer than a strike's hold lets the stick skip its head (the
//! simulated servo takes the whole stroke at once); such errors are allowed only around a stall
//! long enough for them that the simulator or the daemon's own `/stats` (`jitter_max_us`, each
//! second's worst wake-up) measured.
//!
//! The one wall-clock test of its kind: a minute, as a session on a laptop would run, paced by
//! the wall clock but every wait bounded by a deadline.

mod common;

use std::time::{Duration, Instant};

use common::*;
use rosc::OscType;

/// `foxglove.Log`'s level of an error.
const ERROR_LEVEL: u64 = 4;
/// The built-in config's `safety.bus_watchdog_ms`.
const WATCHDOG: Duration = Duration::from_millis(100);
/// The built-in config's shortest strike `hold_ms`.
const SHORTEST_HOLD: Duration = Duration::from_millis(30);
/// What a stall causes, and the shortest stall that causes it: past the watchdog the re-arm,
/// past a strike's hold a stick that did not reach the head.
const STALL_CONSEQUENCES: [(&str, Duration); 2] = [
    ("longer than the bus watchdog", WATCHDOG),
    ("not played", SHORTEST_HOLD),
];

#[test]
fn a_minute_of_moves_and_notes_without_real_time_prints_no_error() {
    let d = start_with(true, |_| {});
    let stalls = d.daemon.sim().unwrap().pty.stalls().clone();
    let t0 = Instant::now();
    // 30 moves and 30 notes, one every second, alternating.
    let poses = [0.6, -0.4, 1.0, 0.2, -0.8];
    let notes = [38, 42, 46, 49, 51];
    // Windows (Unix ns) around the seconds in which the simulator stalled long enough for a
    // consequence, with the second's longest stall.
    let mut long_stalls: Vec<(u64, u64, Duration)> = Vec::new();
    let mut sampled_at = unix_ns();
    stalls.take_recent_longest();
    for k in 0..60u32 {
        let due = t0 + Duration::from_secs(u64::from(k));
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        let now = unix_ns();
        let worst = stalls.take_recent_longest();
        if worst >= SHORTEST_HOLD {
            long_stalls.push((sampled_at - 1_000_000_000, now + 3_000_000_000, worst));
        }
        sampled_at = now;
        let i = (k / 2) as usize % 5;
        if k % 2 == 0 {
            d.send("/arm/shoulder/angle", vec![OscType::Float(poses[i])]);
        } else {
            d.send("/arm/note", vec![OscType::Int(notes[i]), OscType::Int(100)]);
        }
    }
    std::thread::sleep((t0 + Duration::from_secs(60)).saturating_duration_since(Instant::now()));
    let clean_until = unix_ns();

    // The same run: the wrist's servo (id 3) goes silent on purpose, and is reported.
    d.daemon.sim().unwrap().pty.set_silent(3, true);
    let reported = wait_for(Duration::from_secs(3), || {
        d.drain_replies()
            .iter()
            .any(|m| m.addr == "/arm/error" && format!("{:?}", m.args).contains("did not answer"))
    });
    d.daemon.sim().unwrap().pty.set_silent(3, false);
    let f = d.daemon.shutdown();
    assert!(
        reported,
        "the silent servo is reported to the music software"
    );

    let log = read_mcap(&f.logs[0]);
    // The control loop's own stalls: each second's worst wake-up.
    for m in &log["/stats"] {
        let worst =
            Duration::from_secs_f64(m.value["jitter_max_us"].as_f64().unwrap_or(0.0) * 1e-6);
        if worst >= SHORTEST_HOLD {
            long_stalls.push((
                m.log_time - 2_000_000_000,
                m.log_time + 3_000_000_000,
                worst,
            ));
        }
    }
    let mut excused = Vec::new();
    let errors: Vec<&str> = log["/log"]
        .iter()
        .filter(|m| m.log_time < clean_until && m.value["level"] == ERROR_LEVEL)
        .map(|m| (m.log_time, m.value["message"].as_str().unwrap_or("")))
        .filter(|&(t, text)| {
            let explained = STALL_CONSEQUENCES.iter().any(|&(says, cause)| {
                text.contains(says)
                    && long_stalls
                        .iter()
                        .any(|&(from, to, stall)| stall >= cause && (from..=to).contains(&t))
            });
            if explained {
                excused.push(text);
            }
            !explained
        })
        .map(|(_, text)| text)
        .collect();
    if !excused.is_empty() {
        eprintln!(
            "{} error lines during {} stalls past a {SHORTEST_HOLD:?} hold: {excused:?}",
            excused.len(),
            long_stalls.len()
        );
    }
    let stats = &log["/stats"];
    let before = stats
        .iter()
        .rev()
        .find(|m| m.log_time < clean_until)
        .expect("a /stats record in the first minute");
    let last = stats.last().unwrap();
    eprintln!(
        "simulator thread: {} stalls, longest {:?}; /stats before the fault: sim_stalls {}, \
         timeouts {}, bus_errors {}; at the end: sim_stalls {}, timeouts {}",
        stalls.stalls(),
        stalls.longest(),
        before.value["sim_stalls"],
        before.value["timeouts"],
        before.value["bus_errors"],
        last.value["sim_stalls"],
        last.value["timeouts"],
    );
    assert!(
        errors.is_empty(),
        "{} error lines: {errors:?}",
        errors.len()
    );
    if long_stalls.iter().all(|&(_, _, stall)| stall < WATCHDOG) {
        assert_eq!(before.value["timeouts"], 0, "{}", before.value);
        assert_eq!(before.value["bus_errors"], 0, "{}", before.value);
    }
    // Late replies the simulator's stalls explain are counted, not reported.
    assert!(
        before.value["sim_stalls"].as_u64().unwrap() <= last.value["sim_stalls"].as_u64().unwrap()
    );
    // The silent servo is a fault in the log and counted as a timeout.
    assert!(f.report.timeouts > 0, "{:?}", f.report);
    let wrist_silent = events(&log).iter().any(|m| {
        m.log_time >= clean_until
            && m.value["kind"] == "fault"
            && m.value["joint"] == "wrist"
            && m.value["message"] == "servo did not answer"
    });
    assert!(wrist_silent, "the wrist's silence is logged");
    // Notes were played and moves made: the run did what it was asked.
    let played = events(&log)
        .iter()
        .filter(|m| m.value["kind"] == "note_played")
        .count();
    let lost = excused.iter().filter(|e| e.contains("not played")).count();
    assert!(
        played + lost >= 25,
        "{played} notes played of 30, {lost} lost to stalls"
    );
}
