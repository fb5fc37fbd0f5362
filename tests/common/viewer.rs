//! A live Foxglove viewer for the tests: `tests/clients/foxglove/viewer.mjs`, Foxglove's own
//! WebSocket client (`@foxglove/ws-protocol`) in Node, which checks every message against the
//! schema its channel advertises (see that file for what it prints).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use serde_json::Value;

use super::process::{Process, Reaped};
use super::tools::{missing, program, repo};

/// The client's directory, if Node and the client's packages are there (`npm ci` in it; `.ci/run`
/// does), else [`missing`].
pub fn client_dir() -> Option<PathBuf> {
    program("node", "nodejs")?;
    let dir = repo().join("tests/clients/foxglove");
    if dir.join("node_modules/@foxglove/ws-protocol").is_dir() {
        Some(dir)
    } else {
        missing(
            "the Foxglove viewer's packages",
            "`npm ci --prefix tests/clients/foxglove`",
        )
    }
}

/// How the viewer behaves once subscribed.
#[derive(Debug, Clone, Copy)]
pub enum Mode {
    /// Read everything.
    Read,
    /// Stop reading its socket, and stay connected.
    Stall,
}

/// A running viewer.
pub struct Viewer {
    child: Reaped,
    lines: mpsc::Receiver<String>,
}

impl Viewer {
    /// Connect to `url` and subscribe to `topics` (a leading `+` keeps that topic's messages),
    /// for `seconds` once subscribed; waits until it has subscribed.
    pub fn start(
        dir: &std::path::Path,
        url: &str,
        seconds: f64,
        mode: Mode,
        topics: &[&str],
    ) -> Viewer {
        let mode = match mode {
            Mode::Read => "read",
            Mode::Stall => "stall",
        };
        let mut child = Command::new("node")
            .current_dir(dir)
            .arg("viewer.mjs")
            .arg(url)
            .arg(seconds.to_string())
            .arg(mode)
            .args(topics)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("node starts");
        let (tx, lines) = mpsc::channel();
        let out = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let v = Viewer {
            child: Reaped(child),
            lines,
        };
        let first = v.lines.recv_timeout(Duration::from_secs(20));
        assert_eq!(
            first.as_deref(),
            Ok("subscribed"),
            "the viewer subscribes to {topics:?} at {url}"
        );
        v
    }

    /// Wait for the viewer's report (it ends `seconds` after subscribing).
    pub fn report(mut self) -> Value {
        let line = self
            .lines
            .recv_timeout(Duration::from_secs(60))
            .expect("the viewer reports");
        let status = self.child.0.wait().unwrap();
        assert!(status.success(), "the viewer failed: {status}");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }
}

/// The address of the live view from the daemon's stderr ("live view for Foxglove on ws://...").
pub fn live_url(p: &Process) -> String {
    loop {
        let line = p
            .next_line(Duration::from_secs(10))
            .expect("the daemon names its live view");
        if let Some(rest) = line.split("live view for Foxglove on ").nth(1) {
            return rest.split(' ').next().unwrap().to_string();
        }
    }
}
