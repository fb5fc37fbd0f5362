//! `thirdarm ident calibrate --daemon`: against a running daemon whose log is flushed only every
//! 3 s, the routine waits for that flush (the daemon's own `log.flush_ms`, read from its log)
//! before it fits, so the last step's ringing is in what it fits.

mod common;

use std::process::Command;

use common::process::{one_at_a_time, Process};
use common::BUILTIN_SIM;

#[test]
fn the_calibration_waits_for_the_running_daemons_flush() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    let config = BUILTIN_SIM.replacen("flush_ms = 500", "flush_ms = 3000", 1);
    assert_ne!(config, BUILTIN_SIM);
    let p = Process::start_in(Some(&config), &logs);
    let out = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args([
            "ident",
            "calibrate",
            "--poses",
            "0",
            "--ring",
            "1.5",
            "--json",
        ])
        .arg("--daemon")
        .arg(p.osc.to_string())
        .arg("--log-dir")
        .arg(&logs)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The step out and the step back: the second ended less than 3 s before the routine did.
    assert_eq!(v["poses"][0]["segments"], 2, "{v}");
    let wn = v["poses"][0]["wn"]["value"].as_f64().unwrap();
    assert!((wn / 9.62 - 1.0).abs() < 0.01, "{v}");
}
