//! What the live view costs the daemon: a `run --sim` at SCHED_FIFO (where allowed, as in
//! production) goes through three 10 s phases of the same moves, with no viewer, with one viewer
//! of the shipped layout's topics, and with that one and another that stops reading. This test
//! is alone in its binary, so nothing of the suite runs beside its measurements.
//!
//! The daemon's CPU as a whole (from /proc) moves by a few percent of a core from one 10 s
//! phase to the next by itself (the simulated arm's physics and bus dominate it), more than the
//! live view costs, so a difference of two such totals cannot tell the live view's share. The
//! share is measured where it is spent: the live view's own thread, which does all the work of
//! serving viewers (the logger only hands it what it encoded anyway). The totals are printed
//! beside it.

mod common;

use std::time::Duration;

use common::process::{self, Process};
use common::{read_mcap, unix_ns, viewer, Logged};

/// The daemon's CPU and the live view thread's over `phase`, in % of one core, while the usual
/// moves run; and the phase's start and end, Unix ns.
struct Phase {
    daemon: f64,
    live: f64,
    t0: u64,
    t1: u64,
}

fn phase_while_moving(p: &Process, phase: Duration) -> Phase {
    let (d0, l0, t0) = (
        p.cpu_seconds(),
        p.thread_cpu_seconds("thirdarm-live"),
        unix_ns(),
    );
    process::make_moves(p, phase);
    let (d1, l1, t1) = (
        p.cpu_seconds(),
        p.thread_cpu_seconds("thirdarm-live"),
        unix_ns(),
    );
    let s = (t1 - t0) as f64 * 1e-9;
    Phase {
        daemon: 100.0 * (d1 - d0) / s,
        live: 100.0 * (l1 - l0) / s,
        t0,
        t1,
    }
}

/// The overrun share (% of ticks) of the log's `/stats` within a phase.
fn overrun_share(stats: &[Logged], p: &Phase) -> f64 {
    let inside: Vec<&Logged> = stats
        .iter()
        .filter(|s| s.log_time >= p.t0 && s.log_time <= p.t1)
        .collect();
    let (a, b) = (inside.first().unwrap(), inside.last().unwrap());
    let d = |k: &str| b.value[k].as_f64().unwrap() - a.value[k].as_f64().unwrap();
    100.0 * d("overruns") / d("ticks")
}

#[test]
fn a_viewer_and_one_that_stops_reading_cost_the_loop_and_the_cpu_nothing() {
    let Some(client) = viewer::client_dir() else {
        return;
    };
    let p = Process::start_realtime_with(None, &["--foxglove", "127.0.0.1:0"]);
    let url = viewer::live_url(&p);
    // The topics of the shipped layout's plots.
    let topics = [
        "/joint/shoulder/command",
        "/joint/shoulder/link",
        "/joint/shoulder/state",
        "/stats",
        "/events",
    ];
    let len = Duration::from_secs(10);
    // Settle (connect, first moves), then the three phases.
    process::make_moves(&p, Duration::from_secs(2));
    let none = phase_while_moving(&p, len);
    let secs = len.as_secs_f64() * 2.0 + 4.0;
    let reader = viewer::Viewer::start(&client, &url, secs, viewer::Mode::Read, &topics);
    let one = phase_while_moving(&p, len);
    let stall_s = len.as_secs_f64() + 2.0;
    let stalled = viewer::Viewer::start(&client, &url, stall_s, viewer::Mode::Stall, &topics);
    let two = phase_while_moving(&p, len);
    let stalled = stalled.report();
    let reader = reader.report();
    p.signal(nix::sys::signal::Signal::SIGINT);
    let mut p = p;
    assert!(p.wait(Duration::from_secs(20)).success());
    let log = read_mcap(&p.log_file());
    let stats = &log["/stats"];
    let shares = [&none, &one, &two].map(|ph| overrun_share(stats, ph));
    eprintln!(
        "daemon CPU (% of a core): no viewer {:.2}, one viewer {:.2}, one more that stopped \
         reading {:.2}; of it the live view's thread: {:.2}, {:.2}, {:.2}; overruns (% of \
         ticks): {:.3}, {:.3}, {:.3}",
        none.daemon,
        one.daemon,
        two.daemon,
        none.live,
        one.live,
        two.live,
        shares[0],
        shares[1],
        shares[2]
    );
    let last = &stats.last().unwrap().value;
    let count = |v: &serde_json::Value| {
        v["topics"]["/joint/shoulder/command"]["count"]
            .as_u64()
            .unwrap()
    };
    eprintln!(
        "command messages: {} to the viewer that read ({secs} s), {} to the one that stopped; \
         /stats live_dropped {}",
        count(&reader),
        count(&stalled),
        last["live_dropped"]
    );
    assert!(
        none.live < 0.05,
        "without a viewer the live view's thread used {:.3} % of a core",
        none.live
    );
    assert!(
        one.live > 0.02,
        "the live view's thread was not measured ({:.3} % of a core with a viewer)",
        one.live
    );
    for (what, ph, share) in [
        ("one viewer", &one, shares[1]),
        ("and a stalled one", &two, shares[2]),
    ] {
        assert!(
            ph.live < 0.5,
            "{what}: the live view's thread used {:.2} % of a core",
            ph.live
        );
        assert!(
            (share - shares[0]).abs() < 0.5,
            "{what}: overruns {share:.3} % of ticks against {:.3} % without a viewer",
            shares[0]
        );
    }
    // The reader kept getting the command stream at its decimated rate (50 Hz) beside the
    // stalled viewer, and nothing was dropped on the daemon's side of the queue.
    let read = count(&reader);
    assert!(
        read as f64 >= 0.9 * 50.0 * secs,
        "{read} command messages in {secs} s"
    );
    assert_eq!(last["live_dropped"], 0);
    let viewers: Vec<u64> = stats
        .iter()
        .filter(|s| s.log_time > two.t0 + 1_000_000_000 && s.log_time < two.t1)
        .map(|s| s.value["live_viewers"].as_u64().unwrap())
        .collect();
    assert!(
        !viewers.is_empty() && viewers.iter().all(|v| *v == 2),
        "both viewers stayed connected: {viewers:?}"
    );
}
