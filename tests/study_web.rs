//! `thirdarm study run --web`: a whole session answered on the rating page in headless Chromium
//! (Debian's `chromium` and `chromium-driver`, Selenium in CI's venv), on the simulated arm.
//! Every rating, the choice and the comment land in `ratings.csv` and in the daemon's log; an
//! out-of-scale answer is refused on the page with the reason; a reload mid-block shows what
//! is still missing; a host outside `--web-allow` gets 403.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use common::process::{one_at_a_time, Reaped};
use common::study::{logged, rows, scripted, write_protocol, BIN, PANEL, PROTOCOL};
use common::tools::{program, python_with, repo};
use serde_json::{json, Value};
use thirdarm_study::table::Kind;

/// The runner for `subject` with the page on a free loopback port, and its stdout's lines.
fn runner(
    dir: &std::path::Path,
    subject: &str,
    extra: &[&str],
) -> (Reaped, mpsc::Receiver<String>) {
    let protocol = write_protocol(dir, PROTOCOL);
    let biceps = PANEL.iter().find(|p| p.0 == subject).unwrap().3;
    let mut child = Command::new(BIN)
        .args(["study", "run"])
        .arg(&protocol)
        .args(["--subject", subject, "--sim", "--replies", "127.0.0.1:0"])
        .arg("--dir")
        .arg(dir)
        .args(["--web", "127.0.0.1:0"])
        .args(extra)
        .args(["--measure", &format!("biceps_cm={biceps}")])
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let out = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            println!("{line}");
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (Reaped(child), rx)
}

/// The page's address from the runner's line `rating page on http://ADDR/ for ...`.
fn page_url(lines: &mpsc::Receiver<String>) -> String {
    loop {
        let line = lines
            .recv_timeout(Duration::from_secs(30))
            .expect("the runner names its rating page");
        if let Some(rest) = line.strip_prefix("rating page on ") {
            return rest.split(' ').next().unwrap().to_string();
        }
    }
}

#[test]
fn a_whole_session_is_answered_on_the_rating_page_in_chromium() {
    let Some(python) = python_with("selenium", "selenium") else {
        return;
    };
    if program("chromium", "chromium").is_none()
        || program("chromedriver", "chromium-driver").is_none()
    {
        return;
    }
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let subject = "p1";
    let (mut child, lines) = runner(dir.path(), subject, &[]);
    let url = page_url(&lines);
    let conditions = ["stationary", "unshaped", "shaped"];
    let ratings: serde_json::Map<String, Value> = conditions
        .iter()
        .map(|c| {
            let items =
                ["comfort", "weight"].map(|i| (i.to_string(), json!(scripted(subject, c, i))));
            (c.to_string(), Value::Object(items.into_iter().collect()))
        })
        .collect();
    let comment = "lighter than I thought";
    let answers = json!({ "ratings": ratings, "choice": "shaped", "comment": comment });
    let out = Command::new(&python)
        .arg(repo().join("tests/clients/web_rating.py"))
        .arg(&url)
        .arg(answers.to_string())
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(out.status.success(), "the browser session failed");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let report: Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(
        child.wait().unwrap().success(),
        "the runner finished the session"
    );

    // On the page: the out-of-scale answer refused with the reason, the reload showing the
    // one item still missing and the one answered.
    let refusal = report["refusal"].as_str().unwrap();
    assert!(
        refusal.starts_with("Not saved: 99 is outside") && refusal.contains("scale 1-5"),
        "{refusal}"
    );
    assert_eq!(report["after_reload"], json!(["weight"]), "{report}");
    let answered = report["answered_after_reload"].as_str().unwrap();
    assert!(answered.starts_with("Answered: comfort "), "{answered}");
    assert_eq!(report["blocks"].as_array().unwrap().len(), 3, "{report}");

    // On disk: every rating, the choice and the comment, as given.
    let rows = rows(dir.path());
    for c in conditions {
        for item in ["comfort", "weight"] {
            let got: Vec<&str> = rows
                .iter()
                .filter(|r| r.kind == Kind::Rating && r.condition == c && r.item == item)
                .map(|r| r.value.as_str())
                .collect();
            assert_eq!(got, [scripted(subject, c, item).to_string()], "{c} {item}");
        }
    }
    let one = |k: Kind| -> Vec<&str> {
        rows.iter()
            .filter(|r| r.kind == k)
            .map(|r| r.value.as_str())
            .collect()
    };
    assert_eq!(one(Kind::Choice), ["shaped"]);
    assert_eq!(one(Kind::Comment), [comment]);

    // In the daemon's log: the same ratings, choice and comment.
    let events = logged(dir.path());
    let logged_ratings = events
        .iter()
        .filter(|e| e["kind"] == "study_rating")
        .count();
    assert_eq!(logged_ratings, 6, "{events:#?}");
    assert!(events
        .iter()
        .any(|e| e["kind"] == "study_choice" && e["condition"] == "shaped"));
    assert!(events
        .iter()
        .any(|e| e["kind"] == "study_comment" && e["comment"] == comment));
}

/// A bare HTTP/1.1 GET of `path` at `addr`: the status line.
fn get_status(addr: &str, path: &str) -> String {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    let _ = s.read_to_string(&mut text);
    text.lines().next().unwrap_or_default().to_string()
}

#[test]
fn a_host_outside_web_allow_gets_403_and_the_network_needs_the_list() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let (child, lines) = runner(dir.path(), "p2", &["--web-allow", "10.0.0.0/8"]);
    let url = page_url(&lines);
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    assert!(get_status(addr, "/").starts_with("HTTP/1.1 403"));
    assert!(get_status(addr, "/state").starts_with("HTTP/1.1 403"));
    drop(child);

    let out = Command::new(BIN)
        .args(["study", "run"])
        .arg(write_protocol(dir.path(), PROTOCOL))
        .args(["--subject", "p3", "--sim", "--web", "0.0.0.0:0"])
        .arg("--dir")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("name the tablets with --web-allow"), "{err}");
}
