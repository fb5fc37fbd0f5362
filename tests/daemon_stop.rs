//! Always stoppable: `--duration`, SIGINT and SIGTERM end `thirdarm run` quickly in every phase
//! before the servos are driven (no port at all, or a bus where one servo never answers), with
//! exit 0, a finished log and a console that says what it did (no rest move without a bus) and,
//! while connecting, what it waits for.

mod common;

use std::time::{Duration, Instant};

use common::process::*;
use common::*;
use nix::sys::signal::Signal;

/// The built-in sim config with `bus.port` set to `port`.
fn config_on_port(port: &str) -> String {
    let line = format!("port = \"{port}\"");
    let config = BUILTIN_SIM.replacen("port = \"sim\"", &line, 1);
    assert!(config.contains(&line));
    config
}

/// A port that does not exist (the U2D2 unplugged, a typo in `bus.port`).
const NO_PORT: &str = "/nonexistent/thirdarm-test-port";

/// The log is complete: footer, summary with statistics, nothing cut.
fn assert_finished_log(p: &Process) {
    let path = p.log_file();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.ends_with(mcap::MAGIC), "footer magic at the end");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary readable")
        .expect("the file has a summary");
    assert!(summary.stats.is_some(), "summary statistics");
    assert!(read_unfinished(&path, &bytes).truncation.is_none());
}

/// Exit status 0 and a console saying it stopped without a rest move.
fn assert_stopped_without_rest_move(p: &Process, status: std::process::ExitStatus) {
    let stderr = p.stderr_lines();
    assert_eq!(status.code(), Some(0), "{status:?}; stderr: {stderr:#?}");
    assert!(
        stderr.iter().any(|l| l.contains("no rest move")),
        "{stderr:#?}"
    );
    assert!(
        !stderr.iter().any(|l| l.contains("moving to the rest pose")),
        "{stderr:#?}"
    );
}

#[test]
fn duration_ends_a_run_without_a_port_in_time() {
    let _one = one_at_a_time();
    let started = Instant::now();
    let mut p = Process::start_on_port_with(&config_on_port(NO_PORT), &["--duration", "2"]);
    let status = p.wait(Duration::from_secs(4).saturating_sub(started.elapsed()));
    eprintln!(
        "--duration 2 without a port: exited {:.0} ms after start",
        started.elapsed().as_secs_f64() * 1e3
    );
    assert_stopped_without_rest_move(&p, status);
    assert_finished_log(&p);
}

#[test]
fn sigint_ends_a_run_without_a_port_at_once() {
    signal_ends_a_run_without_a_port(Signal::SIGINT);
}

#[test]
fn sigterm_ends_a_run_without_a_port_at_once() {
    signal_ends_a_run_without_a_port(Signal::SIGTERM);
}

fn signal_ends_a_run_without_a_port(sig: Signal) {
    let _one = one_at_a_time();
    let mut p = Process::start_on_port(&config_on_port(NO_PORT));
    // Into the retries (the first failed open may have been said before the "running" line).
    wait_for_line(&p, Duration::from_millis(700), "cannot open the servo port");
    let signalled = Instant::now();
    p.signal(sig);
    let status = p.wait(Duration::from_secs(2));
    eprintln!(
        "{sig} without a port: exited {:.0} ms after the signal",
        signalled.elapsed().as_secs_f64() * 1e3
    );
    assert_stopped_without_rest_move(&p, status);
    assert_finished_log(&p);
}

/// Wait at most `timeout` for a line containing `text`.
fn wait_for_line(p: &Process, timeout: Duration, text: &str) {
    let deadline = Instant::now() + timeout;
    while let Some(line) = p.next_line(deadline.saturating_duration_since(Instant::now())) {
        if line.contains(text) {
            return;
        }
    }
}

/// A bus where the stick's servo (id 4) never answers: connecting says once a second what it
/// waits for and why, and a SIGTERM still ends the run at once.
#[test]
fn while_connecting_it_says_what_it_waits_for_once_a_second_and_stops_at_once() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("bus");
    let mut sim = start_sim(&link, &["--servos", "1,2,3"]);
    let mut p = Process::start_on_port(&config_on_sim(&link));
    let started = Instant::now();
    let waiting = "connecting, waiting";
    let mut said = Vec::new();
    // How many of those name the silent stick (a reply of another servo the loaded machine
    // delayed past its deadline may be the newest reason once).
    let mut stick = 0;
    while started.elapsed() < Duration::from_millis(3500) {
        let Some(line) = p.next_line(Duration::from_millis(3600).saturating_sub(started.elapsed()))
        else {
            break;
        };
        if line.contains(waiting) {
            stick += usize::from(line.contains("stick: connecting, waiting: no answer"));
            said.push(started.elapsed());
        }
        assert!(!line.contains("bus connected"), "{line}");
    }
    eprintln!("said it waits at {said:?}, {stick} times for the stick");
    assert!(
        2 * stick > said.len(),
        "{stick} of {} name the stick",
        said.len()
    );
    // At 0, 1, 2 and 3 s after the start (give or take the start itself).
    assert!(
        (3..=5).contains(&said.len()),
        "said {} times in 3.5 s: {said:?}",
        said.len()
    );
    assert!(
        said.windows(2)
            .all(|w| w[1] - w[0] >= Duration::from_millis(900)),
        "at most once a second: {said:?}"
    );
    let signalled = Instant::now();
    p.signal(Signal::SIGTERM);
    let status = p.wait(Duration::from_secs(2));
    eprintln!(
        "SIGTERM while connecting: exited {:.0} ms after the signal",
        signalled.elapsed().as_secs_f64() * 1e3
    );
    assert_stopped_without_rest_move(&p, status);
    assert_finished_log(&p);
    let log = read_mcap(&p.log_file());
    let waits = events(&log)
        .iter()
        .filter(|m| m.value["kind"] == "fault")
        .count();
    // The first may have come before the "running" line the console is read from.
    assert!(
        waits == said.len() || waits == said.len() + 1,
        "the log holds what the console said: {waits} faults"
    );
    let _ = sim.kill();
    let _ = sim.wait();
}
