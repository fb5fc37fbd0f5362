//! `thirdarm report` on a real run of the simulated arm: a shaped and an unshaped move of the
//! same distance, timetagged notes (two on time, one too soon to make it), a rejected message and
//! a fault.
//! Each figure of `report --json` is computed again here from the same log, through this test's
//! own reader (`common::read_mcap`, the `mcap` crate's message stream) and its own arithmetic,
//! and must agree; the `--svg` plots must parse as SVG with one line per series.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::*;
use rosc::{OscMessage, OscType};
use serde_json::Value;

/// How close two times or angles recomputed from the same log must agree: the report and this
/// test read the same numbers, so only the order of floating-point operations differs.
const SAME: f64 = 1e-9;
/// The longest a residual is measured after the shaped command's end (docs: `thirdarm report`).
const WINDOW_S: f64 = 2.0;

/// Wait until the simulated shoulder is at `target`, then for the residual window to pass.
fn settle(d: &SimDaemon, target: f64) {
    assert!(
        wait_for(Duration::from_secs(10), || (d.servo_position(1) - target)
            .abs()
            < 0.01),
        "the shoulder reached {target} (at {})",
        d.servo_position(1)
    );
    // The shaped command ends up to the shaper's duration (0.66 s) after the servo is near the
    // target; the residual window follows it.
    std::thread::sleep(Duration::from_secs_f64(0.7 + WINDOW_S + 0.3));
}

fn shaping(d: &SimDaemon, on: i32) {
    d.send("/arm/shaper/enable", vec![OscType::Int(on)]);
    let mut seen = Vec::new();
    assert!(
        d.wait_reply(Duration::from_secs(5), &mut seen, |m| {
            m.addr == "/arm/shoulder/shaper/active" && m.args.get(3) == Some(&OscType::Int(on))
        }),
        "shaping {on} in effect"
    );
}

#[test]
fn the_report_s_figures_are_those_recomputed_from_the_log() {
    let d = start(|_| {});
    d.send("/arm/shoulder/angle", vec![OscType::Float(1.0)]);
    settle(&d, 1.0);
    shaping(&d, 0);
    d.send("/arm/shoulder/angle", vec![OscType::Float(0.0)]);
    settle(&d, 0.0);
    shaping(&d, 1);
    d.send("/arm/condition", vec![OscType::String("notes".into())]);
    let now = unix_ns();
    let on_time = [
        (38, now + 1_500_000_000, now),
        (42, now + 3_000_000_000, now),
    ];
    for (note, tag, _) in on_time {
        d.send_at(
            tag,
            "/arm/note",
            vec![OscType::Int(note), OscType::Int(100)],
        );
    }
    let mut seen: Vec<OscMessage> = Vec::new();
    let played = |seen: &[OscMessage]| seen.iter().filter(|m| m.addr == "/arm/note/played").count();
    let both = wait_for(Duration::from_secs(10), || {
        seen.extend(d.drain_replies());
        played(&seen) >= 2
    });
    assert!(both, "two notes played: {seen:?}");
    // Too soon: the pose alone takes longer than 20 ms, so it lands late and says by how much.
    let late_sent = unix_ns();
    let late_tag = late_sent + 20_000_000;
    d.send_at(
        late_tag,
        "/arm/note",
        vec![OscType::Int(49), OscType::Int(90)],
    );
    d.send("/arm/bogus", vec![OscType::Float(1.0)]);
    assert!(
        d.wait_reply(Duration::from_secs(4), &mut seen, |m| m.addr
            == "/arm/note/played"
            && m.args.first() == Some(&OscType::Int(49))),
        "the late note was played"
    );
    // A fault: a timetagged enable for a joint without a shaper, which only the core can refuse
    // (docs/design.md, *Faults*).
    d.send_at(
        unix_ns() + 100_000_000,
        "/arm/elbow/shaper/enable",
        vec![OscType::Int(1)],
    );
    assert!(
        d.wait_reply(Duration::from_secs(3), &mut seen, |m| m.addr
            == "/arm/error"
            && matches!(&m.args[0], OscType::String(s) if s.starts_with("elbow: "))),
        "the fault is reported"
    );
    let replies = seen;
    let finished = d.daemon.shutdown();
    let log_path = &finished.logs[0];

    let svg_dir = d.dir.path().join("svg");
    let out = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .arg("report")
        .arg(log_path)
        .arg("--json")
        .arg("--svg")
        .arg(&svg_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_str(&stdout).expect("one JSON object on stdout");

    // The same report as tables: a line per move and per note.
    let table = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .arg("report")
        .arg(log_path)
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&table.stdout);
    let n_moves = report["moves"].as_array().unwrap().len();
    assert!(table.contains(&format!("moves: {n_moves}\n")), "{table}");
    assert!(table.contains("notes: 3\n"), "{table}");
    assert_eq!(table.matches("  note ").count(), 3, "{table}");
    assert!(table.contains("/arm/bogus from 127.0.0.1:"), "{table}");

    let log = read_mcap(log_path);
    let t0 = log.values().flatten().map(|m| m.log_time).min().unwrap();
    assert_eq!(report["start_unix_ns"].as_u64(), Some(t0));
    let s = |ns: u64| (ns - t0) as f64 * 1e-9;
    let end = s(log.values().flatten().map(|m| m.log_time).max().unwrap());
    close(&report["duration_s"], end, "duration");

    check_moves(&log, &report["moves"], s, end);
    check_notes(
        &log,
        &report["notes"],
        &replies,
        &on_time,
        (late_tag, late_sent),
    );
    check_counts(&log, &report, s);
    check_svgs(&svg_dir, &report["moves"]);
}

fn close(v: &Value, expected: f64, what: &str) {
    let got = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: {v} is not a number"));
    assert!(
        (got - expected).abs() <= SAME * expected.abs().max(1.0),
        "{what}: report {got}, recomputed {expected}"
    );
}

/// Per move: start, reference and shaped ends, penalty, residual peak and RMS, recomputed; and
/// the shaped move's residual at most 5 % of the unshaped one's.
fn check_moves(
    log: &BTreeMap<String, Vec<Logged>>,
    moves: &Value,
    s: impl Fn(u64) -> f64,
    end: f64,
) {
    let starts: Vec<(f64, String, f64, f64)> = events(log)
        .iter()
        .filter(|e| e.value["kind"] == "move" && e.value["from"] != e.value["to"])
        .map(|e| {
            let v = &e.value;
            (
                s(e.log_time),
                v["joint"].as_str().unwrap().to_string(),
                v["from"].as_f64().unwrap(),
                v["to"].as_f64().unwrap(),
            )
        })
        .collect();
    let moves = moves.as_array().unwrap();
    assert_eq!(moves.len(), starts.len(), "one move per move event");
    for (i, (t, joint, from, to)) in starts.iter().enumerate() {
        let m = &moves[i];
        let what = format!("move {i} ({joint} {from} -> {to})");
        assert_eq!(m["joint"], joint.as_str(), "{what}");
        close(&m["start_s"], *t, &what);
        let until = starts[i + 1..]
            .iter()
            .find(|n| &n.1 == joint)
            .map_or(end, |n| n.0);
        let cmd: Vec<(f64, f64, f64)> = log[&format!("/joint/{joint}/command")]
            .iter()
            .map(|c| {
                let v = &c.value;
                (
                    s(c.log_time),
                    v["reference"].as_f64().unwrap(),
                    v["shaped"].as_f64().unwrap(),
                )
            })
            .filter(|c| c.0 >= *t && c.0 < until)
            .collect();
        let at = |y: f64| (y - to).abs() <= 1e-9;
        let ref_end = cmd.iter().find(|c| at(c.1)).map(|c| c.0);
        // The shaped command's end: the tick after its last one away from the target.
        let mut shaped_end = cmd.first().map(|c| c.0);
        for w in cmd.windows(2) {
            if !at(w[0].2) {
                shaped_end = Some(w[1].0);
            }
        }
        if cmd.last().is_some_and(|c| !at(c.2)) {
            shaped_end = None;
        }
        match (ref_end, shaped_end) {
            (Some(r), Some(e)) => {
                close(&m["reference_end_s"], r, &what);
                close(&m["shaped_end_s"], e, &what);
                close(&m["penalty_s"], e - r, &what);
            }
            _ => assert!(m["penalty_s"].is_null(), "{what}: {m}"),
        }
        let link: Vec<f64> = log
            .get(&format!("/joint/{joint}/link"))
            .into_iter()
            .flatten()
            .filter(|l| {
                let t = s(l.log_time);
                shaped_end.is_some_and(|e| t >= e && t < until.min(e + WINDOW_S))
            })
            .map(|l| l.value["angle"].as_f64().unwrap())
            .collect();
        if link.is_empty() {
            assert!(m["residual"].is_null(), "{what}: {m}");
            continue;
        }
        // About the link's level over the window (the simulated IMU has an offset).
        let level = link.iter().sum::<f64>() / link.len() as f64;
        let link: Vec<f64> = link.iter().map(|y| y - level).collect();
        let peak = link.iter().map(|d| d.abs()).fold(0.0, f64::max);
        let rms = (link.iter().map(|d| d * d).sum::<f64>() / link.len() as f64).sqrt();
        let r = &m["residual"];
        assert_eq!(r["samples"].as_u64(), Some(link.len() as u64), "{what}");
        close(&r["peak"], peak, &what);
        close(&r["rms"], rms, &what);
        let dist = (to - from).abs();
        close(&r["peak_pct"], 100.0 * peak / dist, &what);
        close(&r["rms_pct"], 100.0 * rms / dist, &what);
    }
    // Moves 0 and 1: the same 1 rad on the shoulder, shaped then not.
    let (shaped, unshaped) = (&moves[0], &moves[1]);
    assert_eq!(shaped["shaping"]["enabled"], true);
    assert_eq!(unshaped["shaping"]["enabled"], false);
    let penalty = shaped["penalty_s"].as_f64().unwrap();
    eprintln!(
        "shaped: penalty {penalty:.3} s, residual peak {} rms {}; unshaped: penalty {}, peak {} rms {}",
        shaped["residual"]["peak"],
        shaped["residual"]["rms"],
        unshaped["penalty_s"],
        unshaped["residual"]["peak"],
        unshaped["residual"]["rms"]
    );
    // ZVD at 9.62 rad/s, zeta 0.1 lasts 0.656 s (docs/reference.md, *Shaped ramp and time
    // penalty*): 656 or 657 ticks. Its delays count ticks, so the ticks an overrun skips (a
    // loaded machine) add their time to the penalty, never ticks.
    let times: Vec<f64> = log["/joint/shoulder/command"]
        .iter()
        .map(|c| s(c.log_time))
        .collect();
    let (r, e) = (
        shaped["reference_end_s"].as_f64().unwrap(),
        shaped["shaped_end_s"].as_f64().unwrap(),
    );
    let ticks = times.iter().filter(|t| **t >= r && **t < e).count();
    assert!((655..=658).contains(&ticks), "shaped penalty {ticks} ticks");
    assert!(penalty >= 0.655, "shaped penalty {penalty} s");
    assert!(unshaped["penalty_s"].as_f64().unwrap().abs() < 0.0015);
    for f in ["peak", "rms"] {
        let (a, b) = (
            shaped["residual"][f].as_f64().unwrap(),
            unshaped["residual"][f].as_f64().unwrap(),
        );
        assert!(a <= 0.05 * b, "shaped residual {f} {a} vs unshaped {b}");
    }
}

/// Per note: its strike recomputed as the daemon defines it (the stick's shaped command reaching
/// its down angle) against the tag it was sent with, and the lateness the music software heard.
fn check_notes(
    log: &BTreeMap<String, Vec<Logged>>,
    notes: &Value,
    replies: &[OscMessage],
    on_time: &[(i32, u64, u64)],
    (late_tag, late_sent): (u64, u64),
) {
    let config = &log["/config"][0].value;
    let notes = notes.as_array().unwrap();
    assert_eq!(notes.len(), 3, "{notes:?}");
    let contacts = &log["/sim/contact"];
    // (note, timetag, when it was sent), each Unix ns.
    let sent: Vec<(i32, u64, u64)> = on_time
        .iter()
        .copied()
        .chain([(49, late_tag, late_sent)])
        .collect();
    for (n, (note, tag, sent_at)) in notes.iter().zip(sent) {
        assert_eq!(n["note"].as_i64(), Some(note as i64));
        // The note's drum: the first note of the map with its pose.
        let map = config["notes"].as_array().unwrap();
        let pose = &map.iter().find(|e| e["note"] == note).unwrap()["pose"];
        let drum = map.iter().find(|e| &e["pose"] == pose).unwrap()["note"].clone();
        // A note is played when its stick meets the drum: the simulator's true contact.
        let landed = contacts
            .iter()
            .find(|c| c.log_time > sent_at && c.value["note"] == drum)
            .expect("the stick met the drum")
            .log_time;
        let lateness = (landed as i128 - tag as i128) as f64 * 1e-9;
        let reported = n["lateness_s"].as_f64().unwrap();
        // The daemon estimates the contact from the measured positions (docs: Time bases).
        assert!(
            (reported - lateness).abs() < 0.002,
            "note {note}: report {reported}, the simulator's contact {lateness}"
        );
        let heard = replies
            .iter()
            .find(|m| m.addr == "/arm/note/played" && m.args[0] == OscType::Int(note))
            .map(|m| match m.args[1] {
                OscType::Float(f) => f as f64,
                _ => panic!("{m:?}"),
            })
            .unwrap();
        assert!(
            (heard - reported).abs() < 1e-6,
            "note {note}: heard {heard}"
        );
        eprintln!("note {note}: {:.2} ms late", lateness * 1e3);
        // Each strike lands within 5 ms of its tag, or is reported late with its lateness (as
        // checked above: the log's, the report's and the reply's agree). On a loaded machine
        // the ticks an overrun skips make an on-time note a few ms late, never early.
        if note == 49 {
            assert!(lateness > 0.005, "the too-soon note is late: {lateness}");
        } else {
            assert!(lateness >= -0.005, "note {note} is not early: {lateness}");
            if lateness > 0.005 {
                eprintln!(
                    "note {note} landed {:.2} ms late and was reported so",
                    lateness * 1e3
                );
            }
        }
    }
}

/// The loop and bus counts, the faults and the rejected messages.
fn check_counts(log: &BTreeMap<String, Vec<Logged>>, report: &Value, s: impl Fn(u64) -> f64) {
    let stats = &log["/stats"];
    let last = &stats.last().unwrap().value;
    let l = &report["loop_stats"];
    assert_eq!(l["stats_messages"].as_u64(), Some(stats.len() as u64));
    for k in ["ticks", "overruns", "log_dropped"] {
        assert_eq!(l[k], last[k], "{k}");
    }
    for k in ["bus_errors", "timeouts", "sim_stalls"] {
        assert_eq!(report["bus"][k], last[k], "{k}");
    }
    assert_eq!(report["osc"]["foreign"], last["osc_foreign"]);
    let max = |k: &str| {
        stats
            .iter()
            .map(|m| m.value[k].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    close(&l["jitter_max_us"], max("jitter_max_us"), "jitter max");
    close(&l["jitter_p99_us_max"], max("jitter_p99_us"), "jitter p99");
    let faults: Vec<&Logged> = events(log)
        .iter()
        .filter(|e| e.value["kind"] == "fault")
        .collect();
    let listed = report["faults"].as_array().unwrap();
    assert_eq!(listed.len(), faults.len());
    assert!(
        faults.iter().any(|f| f.value["joint"] == "elbow"),
        "the elbow's fault is logged"
    );
    for (r, f) in listed.iter().zip(&faults) {
        assert_eq!(r["joint"], f.value["joint"]);
        assert_eq!(r["message"], f.value["message"]);
        close(&r["t"], s(f.log_time), "fault time");
    }
    let osc = &log["/osc/in"];
    let rejected: Vec<&Logged> = osc
        .iter()
        .filter(|m| m.value["accepted"] == false)
        .collect();
    assert_eq!(report["osc"]["received"].as_u64(), Some(osc.len() as u64));
    let listed = report["rejections"].as_array().unwrap();
    assert_eq!(listed.len(), rejected.len());
    assert!(rejected.iter().any(|m| m.value["address"] == "/arm/bogus"));
    for (r, m) in listed.iter().zip(&rejected) {
        assert_eq!(r["address"], m.value["address"]);
        assert_eq!(r["error"], m.value["error"]);
        close(&r["t"], s(m.log_time), "rejection time");
    }
}

/// One SVG per move, valid XML, with one data line per plotted series (and its legend entry).
fn check_svgs(dir: &Path, moves: &Value) {
    let moves = moves.as_array().unwrap();
    for (i, m) in moves.iter().enumerate() {
        let joint = m["joint"].as_str().unwrap();
        let path = dir.join(format!("move-{i:03}-{joint}.svg"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
        let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{path:?}: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        let lines = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline") && n.attribute("stroke-width") == Some("2"))
            .filter(|n| {
                n.attribute("points")
                    .unwrap_or("")
                    .split_whitespace()
                    .count()
                    > 2
            })
            .count();
        let mut series = vec!["reference", "shaped command"];
        if joint == "shoulder" {
            series.push("link angle");
        }
        assert_eq!(lines, series.len(), "{path:?}: one line per series");
        for name in series {
            assert!(
                doc.descendants()
                    .any(|n| n.text().map(str::trim) == Some(name)),
                "{path:?}: legend {name}"
            );
        }
    }
}

#[test]
fn a_file_that_is_not_a_log_is_invalid_input_and_a_missing_one_a_failure() {
    let run = |file: &str| {
        Command::new(env!("CARGO_BIN_EXE_thirdarm"))
            .args(["report", file])
            .output()
            .unwrap()
    };
    let not_mcap = run(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"));
    assert_eq!(not_mcap.status.code(), Some(2));
    let err = String::from_utf8_lossy(&not_mcap.stderr);
    assert!(err.contains("Cargo.toml: not an MCAP file"), "{err}");
    let missing = run("/nonexistent/run.mcap");
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("cannot read /nonexistent/run.mcap"));
}
