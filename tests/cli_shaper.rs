//! `thirdarm shaper ...` end to end: the binary's output, JSON and exit codes.

use std::process::{Command, Output};

use serde_json::Value;

fn thirdarm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Run with `--json`, expect success and exactly one JSON object on stdout.
fn json(args: &[&str]) -> Value {
    let mut all = vec!["shaper"];
    all.extend_from_slice(args);
    all.push("--json");
    let out = thirdarm(&all);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        text.trim_end().lines().count(),
        1,
        "one line of JSON: {text}"
    );
    let v: Value = serde_json::from_str(&text).unwrap();
    assert!(v.is_object());
    v
}

fn f(v: &Value, path: &[&str]) -> f64 {
    path.iter()
        .fold(v, |v, k| &v[*k])
        .as_f64()
        .unwrap_or_else(|| panic!("{path:?} in {v}"))
}

#[test]
fn design_reproduces_the_paper() {
    let v = json(&["design"]);
    assert_eq!(v["type"], "zvd");
    let imp = v["impulses"].as_array().unwrap();
    let amps: Vec<f64> = imp
        .iter()
        .map(|i| i["amplitude"].as_f64().unwrap())
        .collect();
    let times: Vec<f64> = imp.iter().map(|i| i["time"].as_f64().unwrap()).collect();
    for (a, p) in amps.iter().zip([0.3344, 0.4877, 0.1778]) {
        assert!((a - p).abs() < 5e-5);
    }
    assert!((times[1] - 0.328214).abs() < 1e-6 && (times[2] - 0.656428).abs() < 1e-6);
    assert!((f(&v, &["group_delay"]) - 0.2768).abs() < 1e-4);
    assert!(f(&v, &["residual"]) < 1e-12);
    assert!(f(&v, &["sampled_residual"]) < 1e-5);
    let ei = json(&["design", "--type", "ei", "--vtol", "0.08"]);
    assert!((f(&ei, &["residual"]) - 0.08).abs() < 0.005);
}

#[test]
fn sensitivity_band_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("s.svg");
    let v = json(&["sensitivity", "--svg", svg.to_str().unwrap()]);
    assert!((f(&v, &["band", "relative_low"]) - 0.835).abs() < 0.0015);
    assert!((f(&v, &["band", "relative_high"]) - 1.175).abs() < 0.0015);
    assert_eq!(v["curve"].as_array().unwrap().len(), 401);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("5 % band") && text.contains("rad/s") && text.contains("zvd"));
}

#[test]
fn segments_reproduce_table_2() {
    let v = json(&["segments", "--distance", "1.34", "--velocity", "3.45"]);
    let segs = v["segments"].as_array().unwrap();
    assert_eq!(segs.len(), 5);
    for (s, (start, vel)) in segs.iter().zip([
        (0.0, 1.154),
        (0.3282, 2.836),
        (0.3884, 1.683),
        (0.6564, 2.296),
        (0.7166, 0.614),
    ]) {
        assert!(
            (f(s, &["start"]) - start).abs() < 5e-5 && (f(s, &["velocity"]) - vel).abs() < 5e-4,
            "{s}"
        );
    }
    assert_eq!(v["unshaped"].as_array().unwrap().len(), 1);
}

#[test]
fn simulate_suppresses_with_the_paper_penalty() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("sim.svg");
    let v = json(&["simulate", "--svg", svg.to_str().unwrap()]);
    let (unshaped, shaped) = (
        f(&v, &["unshaped", "residual_pct"]),
        f(&v, &["shaped", "residual_pct"]),
    );
    assert!(unshaped > 5.0, "unshaped {unshaped} %");
    assert!(
        shaped < 0.01 * unshaped,
        "shaped {shaped} % vs unshaped {unshaped} %"
    );
    assert!((f(&v, &["time_penalty"]) - 0.656).abs() < 0.001);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("shaped response") && text.contains("time (s)"));
}

#[test]
fn human_output_is_a_table() {
    let out = thirdarm(&["shaper", "segments"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("velocity (rad/s)") && text.contains("shaped"),
        "{text}"
    );
    assert_eq!(
        text.lines()
            .filter(|l| l.trim_start().starts_with("shaped") && !l.contains("ends"))
            .count(),
        5
    );
}

#[test]
fn invalid_values_exit_2_with_one_line() {
    for (args, needle) in [
        (vec!["design", "--wn", "-3"], "-3"),
        (vec!["design", "--zeta", "1.5"], "1.5"),
        (vec!["design", "--type", "zvx"], "zvx"),
        (vec!["design", "--type", "ei", "--vtol", "1.2"], "1.2"),
        (
            vec!["design", "--type", "3hump_ei", "--zeta", "0.25"],
            "0.25",
        ),
        (vec!["design", "--rate", "0"], "0"),
        (vec!["segments", "--velocity", "0"], "velocity"),
        (vec!["segments", "--distance", "0"], "distance"),
        (vec!["simulate", "--plant-zeta", "1"], "zeta"),
        (vec!["sensitivity", "--from", "20", "--to", "10"], "20"),
        (vec!["sensitivity", "--tol", "2"], "2"),
    ] {
        let mut all = vec!["shaper"];
        all.extend_from_slice(&args);
        let out = thirdarm(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.contains(needle)
                && (err.contains("allowed") || err.contains("must") || err.contains("valid")),
            "{args:?}: {err}"
        );
        assert!(out.stdout.is_empty());
    }
}
