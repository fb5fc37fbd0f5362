//! Pd vanilla plays `examples/pd/thirdarm.pd` against the daemon on the simulated arm, headless
//! (`pd -nogui`, started by the patch's `loadbang`), as a musician would: the patch's drum
//! pattern through the note map, a shaped move, shaping off, an unshaped move, shaping on, a
//! shaped move, one beyond the shoulder's limit. What is checked is what the log and Pd's own printout hold: every note played
//! and reported with the lateness the log has, the unshaped move ringing, the shaped ones paying
//! the shaper's duration and settling, the refused move's reason on `/arm/error`.

mod common;

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::process::stderr_lines;
use common::tools::{program, repo};
use common::*;
use thirdarm_daemon::config::Override;

/// The patch's pattern, in the order it plays it.
const PATTERN: [i32; 8] = [42, 42, 42, 42, 38, 38, 51, 51];

#[test]
fn pd_plays_the_example_patch() {
    let Some(pd) = program("pd", "puredata-core") else {
        return;
    };
    // Pd listens for the replies on a port of its own.
    let pd_port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let d = start(|e| {
        e.push(Override::new(
            "test",
            "osc.reply",
            format!("127.0.0.1:{pd_port}"),
        ))
    });
    // The patch as shipped, with its two port numbers (7400, 7401) set to this run's.
    let shipped = std::fs::read_to_string(repo().join("examples/pd/thirdarm.pd")).unwrap();
    for default in ["connect localhost 7400;", "netreceive -u -b 7401;"] {
        assert_eq!(shipped.matches(default).count(), 1, "{default}");
    }
    let patch = shipped
        .replace(
            "connect localhost 7400;",
            &format!("connect localhost {};", d.osc.port()),
        )
        .replace(
            "netreceive -u -b 7401;",
            &format!("netreceive -u -b {pd_port};"),
        );
    let file = d.dir.path().join("thirdarm.pd");
    std::fs::write(&file, patch).unwrap();

    let mut child = Command::new(pd)
        .args(["-nogui", "-noaudio", "-nomidi", "-stderr", "-open"])
        .arg(&file)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("pd starts");
    let rx = stderr_lines(&mut child);
    let mut printed = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(40);
    while !printed.iter().any(|l: &String| l == "thirdarm: demo done") {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) => printed.push(line),
            Err(_) => {
                let _ = child.kill();
                panic!("the patch did not finish within 40 s; Pd printed {printed:#?}");
            }
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    let finished = d.daemon.shutdown();
    let bytes = std::fs::read(&finished.logs[0]).unwrap();
    let run = thirdarm_report::read(&bytes).unwrap();
    let report = thirdarm_report::analyse(&run);

    // Every note of the pattern was played, and Pd heard each one with the log's lateness.
    let heard: Vec<(i32, f64)> = printed
        .iter()
        .filter_map(|l| l.strip_prefix("played: "))
        .map(|l| {
            let mut it = l.split_whitespace();
            let note = it.next().unwrap().parse().unwrap();
            (note, it.next().unwrap().parse().unwrap())
        })
        .collect();
    let played: Vec<i32> = report.notes.iter().map(|n| n.note).collect();
    assert_eq!(
        played, PATTERN,
        "the log's played notes; Pd printed {printed:#?}"
    );
    assert_eq!(heard.len(), PATTERN.len(), "Pd printed {printed:#?}");
    for (n, (note, lateness)) in report.notes.iter().zip(&heard) {
        assert_eq!(n.note, *note);
        // Pd's floats are 32-bit and printed with 6 digits.
        assert!(
            (n.lateness_s - lateness).abs() < 1e-5 * n.lateness_s.abs().max(1.0),
            "note {note}: log {} s, Pd heard {lateness} s",
            n.lateness_s
        );
        // Sent without a timetag, a note is due on arrival: it lands late by its pose and strike
        // (the shaped pose alone takes the shaper's 0.656 s), and says so.
        assert!(n.lateness_s > 0.005, "note {note}: {}", n.lateness_s);
    }

    // The shoulder's own moves: shaped to 1, unshaped back to 0, shaped to 1 again (and the exit
    // move to rest).
    let shoulder: Vec<_> = report
        .moves
        .iter()
        .filter(|m| m.joint == "shoulder")
        .collect();
    let off = shoulder
        .iter()
        .position(|m| !m.shaping.enabled)
        .expect("an unshaped move");
    let (unshaped, shaped) = (shoulder[off], shoulder[off + 1]);
    assert_eq!((unshaped.from, unshaped.to), (1.0, 0.0), "{unshaped:?}");
    assert!(!unshaped.shaping.enabled);
    assert!(unshaped.penalty_s.unwrap().abs() < 0.0015, "{unshaped:?}");
    let rings = unshaped.residual.as_ref().unwrap();
    assert!(rings.peak_pct > 20.0, "the unshaped move rings: {rings:?}");
    assert_eq!((shaped.from, shaped.to), (0.0, 1.0), "{shaped:?}");
    assert!(shaped.shaping.enabled);
    let penalty = shaped.penalty_s.expect("the shaped command settled");
    // ZVD's 0.656 s are 656 or 657 ticks; on a loaded machine the ticks an overrun skips add
    // their time to the penalty, not ticks.
    let (r, e) = (
        shaped.reference_end_s.unwrap(),
        shaped.shaped_end_s.unwrap(),
    );
    let ticks = run.joints["shoulder"]
        .command
        .iter()
        .filter(|c| c.0 >= r && c.0 < e)
        .count();
    assert!((655..=658).contains(&ticks), "ZVD's 0.656 s: {ticks} ticks");
    assert!(penalty >= 0.655, "{penalty} s");
    let settled = shaped.residual.as_ref().unwrap();
    eprintln!(
        "from Pd: unshaped residual {:.2} % peak, shaped {:.2} % peak, penalty {penalty:.3} s",
        rings.peak_pct, settled.peak_pct
    );
    assert!(
        settled.peak_pct < 5.0,
        "the shaped move settles: {settled:?}"
    );
    // Its last move, beyond the shoulder's limit, was refused, and Pd showed why.
    assert_eq!(report.rejections.len(), 1, "{:?}", report.rejections);
    let refused = &report.rejections[0];
    assert_eq!(refused.address, "/arm/shoulder/angle");
    assert!(refused.error.contains("outside its limits"), "{refused:?}");
    assert!(
        printed
            .iter()
            .any(|l| l.starts_with("error: ") && l.contains("outside its limits")),
        "Pd printed the /arm/error: {printed:#?}"
    );
}
