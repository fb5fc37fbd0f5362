//! The log directory, end to end: one that cannot be created (`thirdarm run --duration` exits 0
//! having controlled the arm without a log, and says so on stderr and over OSC), one shared by
//! two daemons started together, and one on a filesystem that fills up and is freed.

mod common;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::process::{one_at_a_time, Process};
use common::{events, read_mcap};
use rosc::{OscPacket, OscType};

/// A log directory that cannot be created: the daemon runs on without a log, and says so on
/// stderr and to the music software (`/arm/error`).
#[test]
fn an_unwritable_log_directory_is_reported_over_osc_and_control_goes_on() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    // A directory under a regular file cannot be created, whoever runs the test.
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "").unwrap();
    let report = dir.path().join("report.json");
    let replies = UdpSocket::bind("127.0.0.1:0").unwrap();
    replies
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .args(["run", "--sim", "--duration", "2", "--no-realtime"])
        .args(["--listen", "127.0.0.1:0", "--reply"])
        .arg(replies.local_addr().unwrap().to_string())
        .arg("--log-dir")
        .arg(blocker.join("logs"))
        .arg("--sim-link")
        .arg(dir.path().join("bus"))
        .arg("--report-json")
        .arg(&report)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("thirdarm starts");
    let stderr = child.stderr.take().unwrap();
    let stderr = std::thread::spawn(move || std::io::read_to_string(stderr).unwrap_or_default());
    let mut errors = Vec::new();
    let mut buf = [0u8; 4096];
    let start = Instant::now();
    let status = loop {
        if let Ok(n) = replies.recv(&mut buf) {
            if let Ok((_, OscPacket::Message(m))) = rosc::decoder::decode_udp(&buf[..n]) {
                if m.addr == "/arm/error" {
                    errors.push(format!("{:?}", m.args));
                }
            }
        }
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("a 2 s run still going after 20 s");
        }
    };
    let stderr = stderr.join().unwrap();
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("logging stopped"), "{stderr}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert!(r["ticks"].as_u64().unwrap() > 500, "control went on: {r}");
    assert_eq!(r["logs"], serde_json::json!([]), "{r}");
    assert!(
        errors.iter().any(|e| e.contains("logging stopped")),
        "the music software was not told that logging stopped; /arm/error got {errors:?}"
    );
}

/// Two daemons started together on one log directory (the same second, so the same file name
/// is wanted): neither truncates the other's log; both are complete and distinct.
#[test]
fn two_daemons_on_one_directory_keep_both_logs() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    let (a, b) = (
        Process::start_in(None, &logs),
        Process::start_in(None, &logs),
    );
    a.send("/arm/condition", vec![OscType::String("a".into())]);
    b.send("/arm/condition", vec![OscType::String("b".into())]);
    std::thread::sleep(Duration::from_millis(1500));
    for p in [&a, &b] {
        p.signal(nix::sys::signal::Signal::SIGTERM);
    }
    let (mut a, mut b) = (a, b);
    assert!(a.wait(Duration::from_secs(20)).success());
    assert!(b.wait(Duration::from_secs(20)).success());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 2, "{files:?}");
    let mut labels = Vec::new();
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert!(bytes.ends_with(mcap::MAGIC), "{} is finished", f.display());
        let log = read_mcap(f);
        for e in events(&log) {
            if e.value["kind"] == "condition" {
                labels.push(e.value["label"].as_str().unwrap().to_owned());
            }
        }
    }
    labels.sort();
    assert_eq!(labels, ["a", "b"], "each daemon's own log: {files:?}");
}

/// The log directory on a 2 MiB filesystem that fills up while the daemon runs: it says that
/// logging stopped, goes on controlling, leaves no empty file of its retries, says when it logs
/// again once space is freed, and every message after that is in a complete, readable file.
#[test]
fn a_full_disk_stops_the_log_and_freeing_it_resumes_without_empty_files() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    let Some(_mount) = Tmpfs::mount(&logs, "2m") else {
        return;
    };
    let mut p = Process::start_in(None, &logs);
    p.send("/arm/condition", vec![OscType::String("before".into())]);
    std::thread::sleep(Duration::from_millis(1000));
    // Fill what is left.
    let filler = logs.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 64 << 10];
        while f.write_all(&block).is_ok() {}
    }
    let said = |p: &Process, what: &str| {
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if p.next_line(Duration::from_millis(200))
                .is_some_and(|l| l.contains(what))
            {
                return true;
            }
        }
        false
    };
    assert!(said(&p, "logging stopped"), "{:#?}", p.stderr_lines());
    // Control goes on meanwhile; what is sent now is lost and counted.
    p.send("/arm/shoulder/angle", vec![OscType::Float(0.3)]);
    std::thread::sleep(Duration::from_millis(6000));
    std::fs::remove_file(&filler).unwrap();
    assert!(said(&p, "logging resumed in"), "{:#?}", p.stderr_lines());
    p.send("/arm/condition", vec![OscType::String("after".into())]);
    std::thread::sleep(Duration::from_millis(1500));
    p.signal(nix::sys::signal::Signal::SIGTERM);
    assert!(p.wait(Duration::from_secs(20)).success());
    let files: Vec<PathBuf> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    for f in &files {
        assert!(
            std::fs::metadata(f).unwrap().len() > 0,
            "an empty file was left: {files:?}"
        );
    }
    // The file logging resumed in is complete and holds what came after.
    let last = files
        .iter()
        .filter(|f| f.extension().is_some_and(|x| x == "mcap"))
        .max_by_key(|f| std::fs::metadata(f).unwrap().modified().unwrap())
        .unwrap();
    assert!(std::fs::read(last).unwrap().ends_with(mcap::MAGIC));
    let log = read_mcap(last);
    assert!(
        events(&log)
            .iter()
            .any(|e| e.value["kind"] == "condition" && e.value["label"] == "after"),
        "{}",
        last.display()
    );
    let dropped = log["/stats"]
        .last()
        .map_or(0, |s| s.value["log_dropped"].as_u64().unwrap());
    assert!(dropped > 0, "what could not be written is counted");
}

/// A tmpfs mounted for a test (root only), unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mount a tmpfs of `size` at `at`; `None` (skipped loudly, failed under CI) when mounting
    /// is not allowed here.
    fn mount(at: &Path, size: &str) -> Option<Tmpfs> {
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Tmpfs(at.to_owned())),
            other => common::tools::missing(
                "a small filesystem (mount -t tmpfs, as root)",
                &format!("running the tests as root ({other:?})"),
            ),
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}
