//! `thirdarm ident fit` end to end on synthetic logs in the daemon's MCAP format: outputs, exit
//! codes and messages on bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ident::synth::{step_train, write_log, SynthJoint};

const WN: f64 = 9.62;
const ZETA: f64 = 0.094;

fn log_bytes(quiet_third_move: bool) -> Vec<u8> {
    let steps = [
        (1.0, 1.45),
        (7.0, 0.0),
        (13.0, 1.45),
        (19.0, 0.0),
        (25.0, 1.45),
    ];
    let (t, c, mut y) = step_train(WN, ZETA, &steps, 31.0, 200.0, 1e-3, 11);
    if quiet_third_move {
        for (k, &tk) in t.iter().enumerate() {
            if (13.0..19.0).contains(&tk) {
                y[k] = 1.45;
            }
        }
    }
    write_log(&[SynthJoint {
        name: "shoulder",
        t: &t,
        command: &c,
        link: Some(&y),
        position: None,
    }])
    .unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn ident(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .arg("ident")
        .arg("fit")
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn json_is_one_object_with_the_contract_fields() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "run.mcap", &log_bytes(false));
    let o = ident(&[log.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("stdout is one JSON object");
    assert_eq!(v["joint"], "shoulder");
    assert_eq!(v["experiment"], "forced");
    let wn = v["wn"].as_f64().unwrap();
    assert!((wn / WN - 1.0).abs() < 0.005, "{wn}");
    let ci = v["wn_ci95"].as_array().unwrap();
    assert!(
        ci[0].as_f64().unwrap() <= WN && WN <= ci[1].as_f64().unwrap(),
        "{ci:?}"
    );
    assert!(v["zeta_ci95"].is_array());
    assert_eq!(v["segments"].as_array().unwrap().len(), 5);
    assert!(v["recommendation"]["type"].is_string());
}

#[test]
fn toml_prints_the_config_line_and_the_table_is_readable() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "run.mcap", &log_bytes(false));
    let o = ident(&[log.to_str().unwrap(), "--toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = String::from_utf8(o.stdout).unwrap();
    assert!(
        line.starts_with("shaper = { type = \"") && line.trim_end().ends_with('}'),
        "{line}"
    );
    assert_eq!(line.lines().count(), 1);
    let o = ident(&[log.to_str().unwrap(), "--joint", "shoulder"]);
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("joint shoulder") && table.contains("recommendation"),
        "{table}"
    );
}

#[test]
fn plots_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "run.mcap", &log_bytes(false));
    let plots = dir.path().join("plots");
    let o = ident(&[log.to_str().unwrap(), "--plot", plots.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "segment-01.svg",
        "segment-01-residual.svg",
        "log-amplitude.svg",
        "sensitivity.svg",
    ] {
        let svg = std::fs::read_to_string(plots.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(svg.contains("<svg"), "{f}");
    }
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let text = write(dir.path(), "notes.txt", b"not a log at all");
    let o = ident(&[text.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not an MCAP file"), "{}", stderr(&o));

    let bytes = log_bytes(false);
    let stub = write(dir.path(), "stub.mcap", &bytes[..60]);
    let o = ident(&[stub.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"));

    let log = write(dir.path(), "run.mcap", &bytes);
    let o = ident(&[log.to_str().unwrap(), "--joint", "elbow"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("joint `elbow` is not in the log") && stderr(&o).contains("shoulder")
    );

    let o = ident(&[log.to_str().unwrap(), "--method", "guess"]);
    assert_eq!(o.status.code(), Some(2));

    let o = ident(&[dir.path().join("missing.mcap").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot read the log"));
}

#[test]
fn a_cut_log_and_a_quiet_segment_keep_the_other_results() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = log_bytes(true);
    let cut = write(dir.path(), "crashed.mcap", &bytes[..bytes.len() * 9 / 10]);
    let o = ident(&[cut.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("cut short"), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let fitted = v["segments"].as_array().unwrap().len();
    assert!((3..=4).contains(&fitted), "{fitted}");
    let rejected = v["rejected"].as_array().unwrap();
    assert!(
        rejected
            .iter()
            .any(|r| r["reason"].as_str().unwrap().contains("no oscillation")),
        "{rejected:?}"
    );
    assert!(v["truncation"]["bytes_lost"].as_u64().unwrap() > 0);
}
