//! liblo drives the daemon on the simulated arm with the scripts of `examples/osc/`: the
//! `oscsend` session (moves under three shaping conditions, a note, labels) and `beat.py`'s
//! timetagged bundles (pyliblo), whose strikes must land on their beats. Checked on the log: the
//! conditions each move ran under, and each strike within 5 ms of its bundle's timetag (as
//! `/osc/in` logged it) or reported late with the lateness the log holds.

mod common;

use std::process::Command;
use std::time::Duration;

use common::tools::{debian_python_with, program, repo};
use common::*;
use rosc::OscType;

#[test]
fn the_oscsend_session_and_timetagged_bundles() {
    let (Some(_), Some(python)) = (
        program("oscsend", "liblo-tools"),
        debian_python_with("liblo", "python3-liblo"),
    ) else {
        return;
    };
    let d = start(|_| {});
    let port = d.osc.port().to_string();
    let session = Command::new("sh")
        .arg(repo().join("examples/osc/session.sh"))
        .env("THIRDARM_OSC_PORT", &port)
        .output()
        .unwrap();
    assert!(
        session.status.success(),
        "{}",
        String::from_utf8_lossy(&session.stderr)
    );
    d.drain_replies();
    let beat = Command::new(&python)
        .arg(repo().join("examples/osc/beat.py"))
        .args(["--port", &port, "--bpm", "100", "--ahead", "1.5"])
        .output()
        .unwrap();
    assert!(
        beat.status.success(),
        "{}",
        String::from_utf8_lossy(&beat.stderr)
    );
    let mut seen = Vec::new();
    let all = wait_for(Duration::from_secs(10), || {
        seen.extend(d.drain_replies());
        seen.iter().filter(|m| m.addr == "/arm/note/played").count() >= 8
    });
    assert!(all, "8 notes played: {seen:?}");
    let finished = d.daemon.shutdown();
    let path = &finished.logs[0];
    let report =
        thirdarm_report::analyse(&thirdarm_report::read(&std::fs::read(path).unwrap()).unwrap());
    let log = read_mcap(path);

    // Everything the scripts sent was understood.
    assert!(report.rejections.is_empty(), "{:?}", report.rejections);

    // The session's three shoulder moves, each under its condition.
    let shoulder: Vec<_> = report
        .moves
        .iter()
        .filter(|m| {
            m.joint == "shoulder"
                && m.condition
                    .as_deref()
                    .is_some_and(|c| c.starts_with("session-"))
        })
        .collect();
    let by = |label: &str| {
        *shoulder
            .iter()
            .find(|m| m.condition.as_deref() == Some(label))
            .unwrap_or_else(|| panic!("a move under {label}: {shoulder:#?}"))
    };
    let (zvd, unshaped, ei) = (
        by("session-shaped"),
        by("session-unshaped"),
        by("session-ei"),
    );
    assert!(zvd.shaping.enabled && zvd.shaping.shaper.as_deref() == Some("zvd"));
    assert!(!unshaped.shaping.enabled);
    assert!(ei.shaping.enabled && ei.shaping.shaper.as_deref() == Some("ei"));
    assert!(unshaped.penalty_s.unwrap().abs() < 0.0015, "{unshaped:?}");
    for m in [zvd, ei] {
        let p = m.penalty_s.expect("the shaped command settled");
        assert!(p > 0.6, "shaped: the shaper's duration: {m:?}");
    }

    // The bundles: each /arm/note's timetag is its publish_time on /osc/in.
    let tags: Vec<(i64, u64)> = log["/osc/in"]
        .iter()
        .filter(|m| m.value["address"] == "/arm/note" && m.publish_time != m.log_time)
        .map(|m| (m.value["args"][0].as_i64().unwrap(), m.publish_time))
        .collect();
    assert_eq!(tags.len(), 8, "eight timetagged notes");
    let played: Vec<&Logged> = events(&log)
        .iter()
        .filter(|e| e.value["kind"] == "note_played")
        .skip(1) // the session's note, played at once
        .collect();
    assert_eq!(played.len(), 8);
    let mut off = Vec::new();
    let contacts = &log["/sim/contact"];
    for ((note, tag), p) in tags.iter().zip(&played) {
        assert_eq!(p.value["note"].as_i64(), Some(*note));
        // Played when a reading showed the stick on the head, a state period or so after the
        // contact it estimates; and the estimate agrees with the simulator's true contact.
        let lateness = p.value["lateness"].as_f64().unwrap();
        let contact = *tag as f64 * 1e-9 + lateness;
        let said = p.log_time as f64 * 1e-9 - contact;
        // (The estimate may be the reading's own time: 0, to the rounding of seconds in f64.)
        assert!(
            (-1e-6..0.015).contains(&said),
            "note {note}: said {said} s after its contact"
        );
        let truth = contacts
            .iter()
            .map(|c| c.log_time as f64 * 1e-9)
            .find(|&t| t > contact - 0.01)
            .unwrap_or_else(|| panic!("note {note}: no contact on /sim/contact"));
        // Within 5 ms: the virtual-clock tests hold the exact bound; here the simulated servos
        // see each request through the pty's receive worker, which runs at ordinary priority
        // and a loaded machine can hold for milliseconds, so a reading's state is that much
        // newer than its request (on hardware the wire does not wait).
        assert!(
            (truth - contact).abs() < 0.005,
            "note {note}: the daemon's contact {contact} vs the simulator's {truth}"
        );
        let landed = truth - *tag as f64 * 1e-9;
        let heard = seen
            .iter()
            .filter(|m| m.addr == "/arm/note/played" && m.args[0] == OscType::Int(*note as i32))
            .any(|m| matches!(m.args[1], OscType::Float(f) if (f as f64 - lateness).abs() < 1e-6));
        assert!(
            heard,
            "note {note}: /arm/note/played with its lateness {lateness}"
        );
        eprintln!("note {note}: {:.2} ms from its timetag", landed * 1e3);
        // On the beat (5 ms), or off it and said so with its lateness (checked above).
        if landed.abs() > 0.005 {
            eprintln!(
                "note {note} landed {:.2} ms off its beat and was reported so",
                landed * 1e3
            );
        }
        off.push(landed.abs());
    }
    // A loop stall on a loaded machine moves a strike or two (and the one after it); the bulk
    // lands on the beat.
    off.sort_by(f64::total_cmp);
    assert!(
        off[off.len() / 2] <= 0.005,
        "the median strike is on the beat: {off:?}"
    );
}
