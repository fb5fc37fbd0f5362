//! `thirdarm ident calibrate --sim`, end to end: identification moves at five elbow poses on the
//! simulated arm whose mount follows the elbow, fitted into a schedule that recovers the simulated
//! mode at every pose and over the elbow's range 0.04-0.1 % low (measured about 0.07 %: the
//! servo's compliance in series with the mount) and its coupling within 0.001; and on the same
//! arm with a fixed mount, no pose dependence is reported.

mod common;

use common::*;
use thirdarm_daemon::config::Config;

fn calibrate(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let _one = common::process::one_at_a_time();
    let logs = dir.join("logs");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args([
            "ident",
            "calibrate",
            "--sim",
            "--ring",
            "3",
            "--json",
            "--log-dir",
        ])
        .arg(&logs)
        .args(extra)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("pose 1/"), "says where it is: {stderr}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {stderr}"))
}

#[test]
fn calibration_recovers_the_simulated_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let fit = calibrate(dir.path(), &[]);
    let cfg = Config::builtin_sim();
    let links = cfg.sim.arm.unwrap();
    let truth = |q: f64| links.mount_at(q, cfg.sim.mount_wn, cfg.sim.mount_zeta).0;
    let poses = fit["poses"].as_array().unwrap();
    assert_eq!(poses.len(), 5, "{fit}");
    for p in poses {
        let (q, wn) = (
            p["angle"].as_f64().unwrap(),
            p["wn"]["value"].as_f64().unwrap(),
        );
        let off = wn / truth(q) - 1.0;
        eprintln!(
            "elbow {q:+.3}: wn {wn:.4} rad/s, simulated {:.4} ({:+.3} %)",
            truth(q),
            100.0 * off
        );
        assert!(
            (-0.001..-0.0004).contains(&off),
            "elbow {q}: {wn} vs {}",
            truth(q)
        );
    }
    let m = &fit["model"];
    let (wn0, coupling) = (m["wn0"].as_f64().unwrap(), m["coupling"].as_f64().unwrap());
    eprintln!(
        "fitted wn0 {wn0:.4}, coupling {coupling:.4} (simulated {:.4})",
        links.coupling()
    );
    assert!((coupling - links.coupling()).abs() < 0.001, "{coupling}");
    let worst = (0..=30)
        .map(|i| -1.5 + 0.1 * i as f64)
        .map(|q| {
            let model = wn0 * ((1.0 + coupling) / (1.0 + coupling * q.cos())).sqrt();
            (model / truth(q) - 1.0).abs()
        })
        .fold(0.0, f64::max);
    eprintln!(
        "model vs simulation over the elbow's range: within {:.3} %",
        100.0 * worst
    );
    assert!(worst < 0.001, "{worst}");
    // The recommendation beats the seed paper's 0.656 s at <= 1 %.
    let best = fit["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["worst_residual"].as_f64().unwrap() <= 0.01)
        .unwrap();
    eprintln!("shortest within 1 %: {best}");
    assert!(best["penalty"].as_f64().unwrap() < 0.656, "{best}");
}

#[test]
fn a_fixed_mount_shows_no_pose_dependence() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("fixed.toml");
    let fixed = BUILTIN_SIM.replacen("pose_dependent = true", "pose_dependent = false", 1);
    assert_ne!(fixed, BUILTIN_SIM);
    std::fs::write(&config, fixed).unwrap();
    let fit = calibrate(
        dir.path(),
        &[
            "--config",
            config.to_str().unwrap(),
            "--poses",
            "-1.2,0,1.2",
        ],
    );
    assert!(fit["model"].is_null(), "{fit}");
    let verdict = fit["verdict"].as_str().unwrap();
    eprintln!("{verdict}");
    assert!(verdict.starts_with("no pose dependence"), "{verdict}");
    assert_eq!(fit["poses"].as_array().unwrap().len(), 3);
}
