//! `thirdarm check-config` and `thirdarm run` on bad input, end to end: each broken config exits
//! 2 with a compiler-style `file:line:col: message` that points at the offending value, from both
//! subcommands; `run` without a config says what to give.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The shipped example configuration: the cases below break one thing in it.
const BASE: &str = include_str!("../config/thirdarm.toml");

/// Longest any invocation here may take: a bad config is refused before anything starts, so a
/// process still running after this has started the daemon instead of refusing.
const DEADLINE: Duration = Duration::from_secs(20);

/// Run the binary with `args`, killing it if it outlives [`DEADLINE`].
fn thirdarm(args: &[&str]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args(args)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > DEADLINE {
            let _ = child.kill();
            let out = child.wait_with_output().expect("output");
            panic!(
                "thirdarm {args:?} still running after {DEADLINE:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("output")
}

/// One broken configuration: `from` (found once in [`BASE`]) replaced by `to`, and where the
/// error must point: the first byte of `value` (unique in the broken text) plus `offset`.
struct Case {
    what: &'static str,
    from: &'static str,
    to: &'static str,
    value: &'static str,
    offset: usize,
    /// Words the message must contain: it names the value and what to change.
    says: &'static [&'static str],
}

const CASES: &[Case] = &[
    Case {
        what: "unknown key",
        from: "baud = 2000000\n",
        to: "baud = 2000000\nbogus = 1\n",
        value: "bogus = 1",
        offset: 0,
        says: &["bogus", "baud"],
    },
    Case {
        what: "a note's strike names a missing joint",
        from: "strike = { joint = \"stick\", contact = 0.5, down = 0.6, hold_ms = 40 }",
        to: "strike = { joint = \"drumstick\", contact = 0.5, down = 0.6, hold_ms = 40 }",
        value: "\"drumstick\"",
        offset: 0,
        says: &["drumstick", "shoulder, elbow, wrist, stick"],
    },
    Case {
        what: "a note's pose names a missing joint",
        from: "pose = { shoulder = 0.35, elbow = 0.2 }",
        to: "pose = { shoulder = 0.35, elbo = 0.2 }",
        value: "elbo = 0.2",
        offset: 0,
        says: &["\"elbo\"", "note 38"],
    },
    Case {
        what: "a repeated servo id",
        from: "id = 2\nmin = -1.5",
        to: "id = 1\nmin = -1.5",
        value: "id = 1\nmin = -1.5",
        offset: 5,
        says: &["id 1", "shoulder", "unique"],
    },
    Case {
        what: "reversed limits",
        from: "min = -1.2\nmax = 1.6",
        to: "min = -1.2\nmax = -1.3",
        value: "max = -1.3",
        offset: 6,
        says: &["-1.3", "-1.2", "reversed"],
    },
    Case {
        what: "a state rate the bus cannot carry at 1 Mbaud",
        from: "baud = 2000000\n",
        to: "baud = 1000000\n",
        value: "state_hz = 200",
        offset: 11,
        says: &["1000000 baud", "state_hz"],
    },
    Case {
        what: "a baud rate too slow for the goal writes alone",
        from: "baud = 2000000\n",
        to: "baud = 57600\n",
        value: "baud = 57600",
        offset: 7,
        says: &["57600 baud", "bus.baud"],
    },
    Case {
        what: "a value out of range",
        from: "rate_hz = 1000 ",
        to: "rate_hz = 5000 ",
        value: "rate_hz = 5000",
        offset: 10,
        says: &["loop.rate_hz = 5000", "50..=2000"],
    },
    Case {
        what: "a value of the wrong type",
        from: "baud = 2000000\n",
        to: "baud = \"fast\"\n",
        value: "baud = \"fast\"",
        offset: 7,
        says: &["\"fast\"", "expected"],
    },
    Case {
        what: "a TOML syntax error",
        from: "[osc]\n",
        to: "[osc\n",
        value: "[osc\n",
        offset: 4,
        says: &["unclosed table"],
    },
];

/// 1-based line and column (in characters) of byte `at` of `text`.
fn line_col(text: &str, at: usize) -> (usize, usize) {
    let before = &text[..at];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    (
        before.matches('\n').count() + 1,
        before[line_start..].chars().count() + 1,
    )
}

/// The broken text and the `file:line:col:` prefix its error must start with.
fn broken(case: &Case, file: &Path) -> (String, String) {
    assert_eq!(BASE.matches(case.from).count(), 1, "{}: from", case.what);
    let text = BASE.replacen(case.from, case.to, 1);
    assert_eq!(text.matches(case.value).count(), 1, "{}: value", case.what);
    let at = text.find(case.value).unwrap() + case.offset;
    let (line, col) = line_col(&text, at);
    (text, format!("{}:{line}:{col}: ", file.display()))
}

#[test]
fn the_example_config_is_valid() {
    // The cases break a file that is otherwise fine.
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/config/thirdarm.toml");
    let out = thirdarm(&["check-config", file]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("{file}: ok")));
}

#[test]
fn bad_configs_exit_2_pointing_at_the_value_from_check_config_and_run() {
    let dir = tempfile::tempdir().unwrap();
    for (i, case) in CASES.iter().enumerate() {
        let file = dir.path().join(format!("case{i}.toml"));
        let (text, prefix) = broken(case, &file);
        std::fs::write(&file, text).unwrap();
        let path = file.to_str().unwrap();
        let logs = dir.path().join("logs");
        let runs: [&[&str]; 2] = [
            &["check-config", path],
            &[
                "run",
                "--config",
                path,
                "--log-dir",
                logs.to_str().unwrap(),
                "--listen",
                "127.0.0.1:0",
                "--no-realtime",
                "--duration",
                "1",
            ],
        ];
        for args in runs {
            let out = thirdarm(args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{} ({}): {stderr}",
                case.what,
                args[0]
            );
            let first = stderr.lines().next().unwrap_or_default();
            assert!(
                first.starts_with(&prefix),
                "{} ({}): expected {prefix}..., got {first}",
                case.what,
                args[0]
            );
            for word in case.says {
                assert!(
                    first.contains(word),
                    "{} ({}): message lacks {word:?}: {first}",
                    case.what,
                    args[0]
                );
            }
            assert!(out.stdout.is_empty(), "{}: stdout not empty", case.what);
        }
        assert!(!logs.exists(), "{}: run started logging", case.what);
    }
}

#[test]
fn run_without_config_or_sim_exits_2_naming_both() {
    let out = thirdarm(&["run", "--listen", "127.0.0.1:0", "--duration", "1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--config") && stderr.contains("--sim"),
        "{stderr}"
    );
}

#[test]
fn a_missing_config_file_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("absent.toml");
    for sub in ["check-config", "run --config"] {
        let mut args: Vec<&str> = sub.split(' ').collect();
        args.push(file.to_str().unwrap());
        let out = thirdarm(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{sub}: {stderr}");
        assert!(
            stderr.starts_with(&format!("{}: ", file.display())),
            "{sub}: {stderr}"
        );
    }
}

#[test]
fn run_help_documents_the_simulator() {
    let out = thirdarm(&["run", "--help"]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for opt in ["--sim", "--config", "--sim-link", "--log-dir", "--listen"] {
        assert!(help.contains(opt), "run --help lacks {opt}: {help}");
    }
}

#[test]
fn run_sim_for_a_duration_exits_0_with_a_report_and_a_finished_log() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    let report = dir.path().join("report.json");
    let bus = dir.path().join("bus");
    let started = Instant::now();
    let out = thirdarm(&[
        "run",
        "--sim",
        "--duration",
        "1",
        "--no-realtime",
        "--listen",
        "127.0.0.1:0",
        "--sim-link",
        bus.to_str().unwrap(),
        "--log-dir",
        logs.to_str().unwrap(),
        "--report-json",
        report.to_str().unwrap(),
    ]);
    let took = started.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(took >= 1.0, "stopped before its duration: {took} s");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let seconds = r["seconds"].as_f64().unwrap();
    let ticks = r["ticks"].as_u64().unwrap();
    assert!((1.0..took + 0.1).contains(&seconds), "{r}");
    // 1 kHz; a loaded machine may lose some ticks to overruns, never gain any.
    assert!(
        ticks as f64 >= 500.0 && ticks as f64 <= 1000.0 * seconds + 10.0,
        "{r}"
    );
    let files = r["logs"].as_array().unwrap();
    assert_eq!(files.len(), 1, "{r}");
    let bytes = std::fs::read(files[0].as_str().unwrap()).unwrap();
    assert!(bytes.ends_with(mcap::MAGIC), "the log is finished");
    assert!(!bus.exists(), "the simulator's pty link is removed at exit");
}

#[test]
fn bad_run_options_exit_2_naming_the_option() {
    for (args, names) in [
        (&["run", "--sim", "--duration", "0"][..], "--duration"),
        (&["run", "--sim", "--duration=nan"][..], "--duration"),
        (
            &["run", "--sim-link", "/nonexistent/bus"][..],
            "required arguments were not provided:\n  --sim\n",
        ),
        (&["run", "--sim", "--listen", "localhost:x"][..], "--listen"),
    ] {
        let out = thirdarm(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(names), "{args:?}: {stderr}");
    }
}

#[test]
fn equal_listen_and_reply_flags_exit_2_like_the_same_in_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    let fix = "is the listen address: replies would come back as input; use another port";
    // In the file: pointed at the reply's value.
    let file = dir.path().join("same.toml");
    let text = BASE.replacen(
        "reply = \"127.0.0.1:7401\"",
        "reply = \"127.0.0.1:7400\"",
        1,
    );
    std::fs::write(&file, &text).unwrap();
    let at = text.find("\"127.0.0.1:7400\"   #").unwrap();
    let (line, col) = line_col(&text, at);
    let in_file = format!(
        "{}:{line}:{col}: osc.reply = 127.0.0.1:7400 {fix}",
        file.display()
    );
    // As flags, on the built-in config and over a file: named by the flag, with the value.
    let as_flags = format!("--reply: osc.reply = 127.0.0.1:7400 {fix}");
    let flags = [
        "--listen",
        "127.0.0.1:7400",
        "--reply",
        "127.0.0.1:7400",
        "--log-dir",
        logs.to_str().unwrap(),
        "--no-realtime",
        "--duration",
        "1",
    ];
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/config/thirdarm.toml");
    let runs: [(Vec<&str>, &str); 4] = [
        (vec!["check-config", file.to_str().unwrap()], &in_file),
        (
            [
                &["run", "--config", file.to_str().unwrap()][..],
                &flags[4..],
            ]
            .concat(),
            &in_file,
        ),
        ([&["run", "--sim"][..], &flags[..]].concat(), &as_flags),
        (
            [&["run", "--config", example][..], &flags[..]].concat(),
            &as_flags,
        ),
    ];
    for (args, expected) in runs {
        let out = thirdarm(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().next(), Some(expected), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}: stdout not empty");
    }
    assert!(!logs.exists(), "a refused run started logging");
}
