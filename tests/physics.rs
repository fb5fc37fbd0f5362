//! `thirdarm physics --sim` end to end, in the real process on this machine as it is: a daemon on
//! the simulated arm at elbow 1.2 rad (where the one fixed ZVD misses the mount's mode), moved
//! out and back scheduled, fixed and unshaped, then timetagged notes; the check read from the
//! run's log. The loop follows the clock, so the scheduled shaper holds however the host runs
//! it; CI's machine is shared with the rest of the tests.

use std::process::Command;

use serde_json::Value;

#[test]
fn on_this_machine_the_schedule_holds_penalties_are_the_designs_and_notes_meet_their_drums() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args([
            "physics", "--sim", "--poses", "1.2", "--notes", "4", "--json",
        ])
        .arg("--log-dir")
        .arg(dir.path().join("logs"))
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("ERROR"), "{stderr}");
    let p: Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&p).unwrap());
    let pose = &p["poses"][0];
    let pct = |way: &str| pose[way]["residual_pct_of_unshaped"].as_f64().unwrap();
    // A shared CI machine gets 1.5 %; a run on an idle or loaded 2-core machine measured
    // about 0.4-0.9 % (docs/design.md, *One time base*).
    assert!(pct("scheduled") <= 1.5, "{pose}");
    assert!(
        pct("fixed") > 3.0,
        "the fixed design misses the bent arm's mode: {pose}"
    );
    assert!(
        pose["unshaped"]["residual_rms"].as_f64().unwrap() > 0.05,
        "{pose}"
    );
    for way in ["scheduled", "fixed"] {
        let m = &pose[way];
        let (penalty, design) = (
            m["penalty_s"].as_f64().unwrap(),
            m["design_s"].as_f64().unwrap(),
        );
        assert!((penalty - design).abs() <= 0.005, "{way}: {m}");
    }
    let notes = &p["notes"];
    assert_eq!(notes["played"], 4, "{notes}");
    let ms = |k: &str| -> Vec<f64> {
        notes[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    assert_eq!(
        ms("contact_ms").len(),
        4,
        "every note's contact found: {notes}"
    );
    assert!(ms("contact_ms").iter().all(|c| c.abs() <= 5.0), "{notes}");
    assert!(
        ms("reported_error_ms").iter().all(|e| e.abs() <= 2.0),
        "{notes}"
    );
    let l = &p["control_loop"];
    assert!(l["ticks"].as_u64().unwrap() > 20_000, "{l}");
}
