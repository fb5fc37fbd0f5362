//! The report of logs written through the one `LogWriter`, whose every figure is known in closed
//! form: a move's ends and penalty, a residual of known peak and RMS, notes matched to their
//! schedule, the counts, and a file cut short.

use std::io::Cursor;

use thirdarm_log::{CommandMsg, ConfigMsg, EventMsg, LinkMsg, LogWriter, OscInMsg, StatsMsg};
use thirdarm_report::{analyse, read, RESIDUAL_WINDOW_S};

/// Unix time of the log's first message (ns).
const T0: u64 = 1_800_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn ns(ms: u64) -> u64 {
    T0 + ms * MS
}

fn stats(ticks: u64, p99: f64, max: f64) -> StatsMsg {
    StatsMsg {
        ticks,
        late_ticks: ticks / 100,
        catch_up_max_ms: ticks as f64 / 1000.0,
        overruns: ticks / 1000,
        jitter_p50_us: 50.0,
        jitter_p99_us: p99,
        jitter_max_us: max,
        bus_errors: 2,
        timeouts: 1,
        sim_stalls: 3,
        fast_reads: 0,
        osc_rejected: 1,
        osc_foreign: 4,
        log_dropped: 0,
        live_viewers: 0,
        live_dropped: 0,
        live_foreign: 0,
    }
}

/// 6 s at 1 kHz on `shoulder`: a move 0 -> 1 rad started at 1 s, its reference a 0.5 s ramp, its
/// shaped command a ramp 0.3 s longer; the link alternates +-0.01 rad about the target after the
/// shaped command's end, and 0.2 rad off before. A note due at 2.5 s lands at 2.503 s.
fn log(chunk: u64) -> Vec<u8> {
    let mut w = LogWriter::create(Cursor::new(Vec::new()), &["shoulder"], chunk).unwrap();
    let config = serde_json::json!({"joints": [{"name": "shoulder",
        "shaper": {"type": "zvd", "wn": 9.62, "zeta": 0.1, "vtol": 0.05, "enabled": true}}]});
    w.config(ns(0), &ConfigMsg(config)).unwrap();
    let ramp =
        |ms: u64, from: u64, len: u64| (ms.saturating_sub(from) as f64 / len as f64).min(1.0);
    for ms in 0..6000u64 {
        if ms == 1000 {
            let m = EventMsg::Move {
                joint: "shoulder".into(),
                from: 0.0,
                to: 1.0,
                velocity: 2.0,
            };
            w.event(ns(ms), ns(ms), &m).unwrap();
        }
        if ms == 2000 {
            let n = EventMsg::NoteScheduled {
                note: 38,
                velocity: 90,
                due: ns(2500) as f64 * 1e-9,
            };
            w.event(ns(ms), ns(2500), &n).unwrap();
        }
        if ms == 2503 {
            let p = EventMsg::NotePlayed {
                note: 38,
                lateness: 0.003,
            };
            w.event(ns(ms), ns(ms), &p).unwrap();
        }
        let c = CommandMsg {
            reference: ramp(ms, 1000, 500),
            shaped: ramp(ms, 1000, 800),
            goal: 0,
        };
        w.command(0, ns(ms), &c).unwrap();
        if ms % 2 == 0 {
            let angle = if ms >= 1800 {
                1.0 + if ms % 4 == 0 { 0.01 } else { -0.01 }
            } else {
                0.2
            };
            w.link(0, ns(ms), &LinkMsg { angle }).unwrap();
        }
        if ms % 1000 == 999 {
            let k = ms / 1000 + 1;
            w.stats(ns(ms), &stats(k * 1000, 100.0 + k as f64, 900.0 - k as f64))
                .unwrap();
        }
    }
    for (ms, accepted) in [(3000, true), (3100, false)] {
        let m = OscInMsg {
            from: "127.0.0.1:9000".into(),
            address: if accepted { "/arm/home" } else { "/arm/nope" }.into(),
            args: serde_json::json!([]),
            accepted,
            error: (!accepted).then(|| "unknown address /arm/nope".into()),
        };
        w.osc_in(ns(ms), ns(ms), &m).unwrap();
    }
    let f = EventMsg::Fault {
        joint: Some("shoulder".into()),
        message: "servo did not answer".into(),
    };
    w.event(ns(4000), ns(4000), &f).unwrap();
    w.finish().unwrap().into_inner()
}

#[test]
fn a_move_s_penalty_and_residual_are_the_closed_form() {
    let r = analyse(&read(&log(64 * 1024)).unwrap());
    assert_eq!(r.start_unix_ns, T0);
    assert!((r.duration_s - 5.999).abs() < 1e-9, "{}", r.duration_s);
    assert_eq!(r.moves.len(), 1, "{:?}", r.moves);
    let m = &r.moves[0];
    assert_eq!(m.joint, "shoulder");
    assert!((m.start_s - 1.0).abs() < 1e-9);
    assert_eq!((m.from, m.to, m.distance, m.velocity), (0.0, 1.0, 1.0, 2.0));
    assert!(m.shaping.enabled);
    assert_eq!(m.shaping.label(), "zvd 9.62/0.1");
    assert!((m.reference_end_s.unwrap() - 1.5).abs() < 1e-9);
    assert!((m.shaped_end_s.unwrap() - 1.8).abs() < 1e-9);
    assert!((m.penalty_s.unwrap() - 0.3).abs() < 1e-9);
    let res = m.residual.as_ref().unwrap();
    assert!((res.window_s - RESIDUAL_WINDOW_S).abs() < 1e-9);
    assert_eq!(res.samples, (RESIDUAL_WINDOW_S * 500.0) as u64);
    assert!((res.peak - 0.01).abs() < 1e-12 && (res.rms - 0.01).abs() < 1e-12);
    assert!((res.peak_pct - 1.0).abs() < 1e-9 && (res.rms_pct - 1.0).abs() < 1e-9);
}

#[test]
fn notes_counts_faults_and_rejections() {
    let r = analyse(&read(&log(64 * 1024)).unwrap());
    assert_eq!(r.notes.len(), 1);
    let n = &r.notes[0];
    assert_eq!((n.note, n.velocity), (38, Some(90)));
    assert!((n.due_s.unwrap() - 2.5).abs() < 1e-6, "{:?}", n.due_s);
    assert!((n.strike_s - 2.503).abs() < 1e-9);
    assert_eq!(n.lateness_s, 0.003);
    let l = &r.loop_stats;
    assert_eq!((l.stats_messages, l.ticks, l.overruns), (6, 6000, 6));
    assert_eq!((l.late_ticks, l.catch_up_max_ms), (60, 6.0));
    assert_eq!((l.jitter_p99_us_max, l.jitter_max_us), (106.0, 899.0));
    assert_eq!(
        (r.bus.bus_errors, r.bus.timeouts, r.bus.sim_stalls),
        (2, 1, 3)
    );
    assert_eq!((r.osc.received, r.osc.rejected, r.osc.foreign), (2, 1, 4));
    assert_eq!(r.rejections.len(), 1);
    assert_eq!(r.rejections[0].address, "/arm/nope");
    assert!((r.rejections[0].t - 3.1).abs() < 1e-9);
    assert_eq!(r.faults.len(), 1);
    assert_eq!(r.faults[0].joint.as_deref(), Some("shoulder"));
}

#[test]
fn a_shaper_switched_off_is_the_move_s_condition() {
    let mut bytes = log(64 * 1024);
    // The same log with the shaper switched off before the move: rewrite it with the event.
    let run = read(&bytes).unwrap();
    assert!(thirdarm_report::moves::shaping_at(&run, "shoulder", 0.5).enabled);
    let mut w = LogWriter::create(Cursor::new(Vec::new()), &["shoulder"], 1024).unwrap();
    let off = EventMsg::ShaperChange {
        joint: "shoulder".into(),
        enabled: false,
        shaper: "zvd".into(),
        wn: 9.62,
        zeta: 0.1,
        scheduled: false,
    };
    w.event(ns(500), ns(500), &off).unwrap();
    let m = EventMsg::Move {
        joint: "shoulder".into(),
        from: 0.0,
        to: 1.0,
        velocity: 2.0,
    };
    w.event(ns(1000), ns(1000), &m).unwrap();
    bytes = w.finish().unwrap().into_inner();
    let r = analyse(&read(&bytes).unwrap());
    assert!(!r.moves[0].shaping.enabled);
    assert_eq!(r.moves[0].shaping.label(), "off (zvd 9.62/0.1)");
    // No command logged for it: no ends, no penalty, no residual.
    assert_eq!(r.moves[0].penalty_s, None);
    assert_eq!(r.moves[0].residual, None);
}

#[test]
fn a_file_cut_short_is_read_to_its_last_whole_chunk() {
    let bytes = log(16 * 1024);
    let whole = analyse(&read(&bytes).unwrap());
    let cut = &bytes[..bytes.len() * 2 / 3];
    let r = analyse(&read(cut).unwrap());
    assert!(r.truncated.is_some());
    assert!(r.duration_s < whole.duration_s);
    assert_eq!(r.moves.len(), 1);
    assert!(read(b"not an mcap file at all").is_err());
}
