//! Identification end to end: the daemon records five unshaped 1.45 rad shoulder moves on the
//! simulated arm, and `thirdarm ident fit` recovers the simulated mount's forced model from that
//! log alone, as it would from a rehearsal on the real arm; and a mount drifted by `sim.drift`
//! is the one it fits.

mod common;

use std::process::Command;
use std::time::Duration;

use common::*;
use rosc::OscType;
use thirdarm_daemon::config::Override;

/// The five moves' targets (rad): out to 1.45 and back, from the rest pose at 0.
const TARGETS: [f32; 5] = [1.45, 0.0, 1.45, 0.0, 1.45];
/// Time each move is left to ring (s): the ramp takes 0.42 s at 3.45 rad/s, and the mount's
/// envelope exp(-zeta wn t) falls to 10 % in another 2.5 s.
const RING: Duration = Duration::from_millis(3000);

/// Record the five unshaped moves on `d` and fit the log with `thirdarm ident fit`: its JSON.
fn record_and_fit(d: SimDaemon) -> serde_json::Value {
    // Unshaped moves: the switch hands over gradually, so give it time before the first move.
    d.send("/arm/shaper/enable", vec![OscType::Int(0)]);
    std::thread::sleep(Duration::from_millis(1500));
    for target in TARGETS {
        d.send("/arm/shoulder/angle", vec![OscType::Float(target)]);
        std::thread::sleep(RING);
    }
    let finished = d.daemon.shutdown();
    assert_eq!(finished.logs.len(), 1, "one log file: {:?}", finished.logs);

    let out = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args(["ident", "fit"])
        .arg(&finished.logs[0])
        .args(["--joint", "shoulder", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ident fit failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

/// The fit `v` is the mount (`wn`, `zeta`) within 1 % of wn and 10 % of zeta.
fn fitted_within(v: &serde_json::Value, wn: f64, zeta: f64) {
    let (got_wn, got_zeta) = (v["wn"].as_f64().unwrap(), v["zeta"].as_f64().unwrap());
    assert!(
        (got_wn / wn - 1.0).abs() <= 0.01,
        "wn {got_wn} vs {wn}: {v}"
    );
    assert!(
        (got_zeta / zeta - 1.0).abs() <= 0.10,
        "zeta {got_zeta} vs {zeta}: {v}"
    );
}

/// The simulated servos advance over a stall of their thread before they read the goals that
/// arrived meanwhile, so on a loaded machine a stall longer than the 100 ms default trips their
/// Bus Watchdog and freezes every later move (measured: a 150 ms stall leaves the register at
/// 255 and the shoulder deaf). These tests are about identification: allow the longest watchdog
/// the servos have.
fn longest_watchdog() -> Override {
    Override::new("test", "safety.bus_watchdog_ms", 2540)
}

#[test]
fn five_unshaped_moves_recorded_on_the_sim_recover_the_mounts_forced_model() {
    let d = start(|o| o.push(longest_watchdog()));
    let (wn, zeta) = (
        d.daemon.config().sim.mount_wn,
        d.daemon.config().sim.mount_zeta,
    );
    let v = record_and_fit(d);
    let (got_wn, got_zeta) = (v["wn"].as_f64().unwrap(), v["zeta"].as_f64().unwrap());
    eprintln!(
        "mount wn {wn}, zeta {zeta}; fitted wn {got_wn:.4} ({:+.2} %), zeta {got_zeta:.4} ({:+.1} %), {} segments",
        100.0 * (got_wn / wn - 1.0),
        100.0 * (got_zeta / zeta - 1.0),
        v["segments"].as_array().map_or(0, Vec::len)
    );
    eprintln!("rejected: {}; warnings: {}", v["rejected"], v["warnings"]);
    assert_eq!(v["joint"], "shoulder");
    assert_eq!(v["experiment"], "forced", "{v}");
    // A move can still be lost on a starved machine; the fit of the others must hold, but most
    // moves must have been seen.
    let segments = v["segments"].as_array().unwrap();
    assert!(
        segments.len() > TARGETS.len() / 2,
        "{} of {} moves found: {v}",
        segments.len(),
        TARGETS.len()
    );
    assert!(
        segments.iter().all(|s| s["experiment"] == "forced"),
        "every move's ringing is a forced segment: {v}"
    );
    fitted_within(&v, wn, zeta);
}

/// A mount drifted before the first move (`sim.drift`, a step at 0 s to 0.85 of its wn and 1.3
/// of its zeta) is the mount `ident` fits: the drift reaches the simulated physics the daemon
/// drives, not only the simulator's own tests.
#[test]
fn a_drifted_mount_is_the_mount_ident_fits() {
    let text = BUILTIN_SIM.replace(
        "[sim]\n",
        "[sim]\ndrift = { kind = \"step\", wn = 0.85, zeta = 1.3, at_s = 0 }\n",
    );
    let d = start_from(Some(&text), false, &[longest_watchdog()]);
    let (wn, zeta) = (
        0.85 * d.daemon.config().sim.mount_wn,
        1.3 * d.daemon.config().sim.mount_zeta,
    );
    let v = record_and_fit(d);
    let (got_wn, got_zeta) = (v["wn"].as_f64().unwrap(), v["zeta"].as_f64().unwrap());
    eprintln!(
        "drifted mount wn {wn:.4}, zeta {zeta:.4}; fitted wn {got_wn:.4} ({:+.2} %), zeta \
         {got_zeta:.4} ({:+.1} %)",
        100.0 * (got_wn / wn - 1.0),
        100.0 * (got_zeta / zeta - 1.0)
    );
    fitted_within(&v, wn, zeta);
}
