//! The daemon as a process: `thirdarm run` with its OSC port, log directory and stderr, for the
//! tests that need a real process (signals, a kill, exit codes).

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rosc::OscType;

use super::BUILTIN_SIM;

/// The process tests of a binary run one at a time: each runs a 1 kHz loop on a simulated bus,
/// and the machine they run on may have two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Hold while a process test runs.
pub fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A `thirdarm run --sim` process with its OSC port, log directory and stderr; killed on drop so
/// that a failing test leaves nothing running.
pub struct Process {
    child: Reaped,
    /// Where it listens for OSC.
    pub osc: SocketAddr,
    logs: PathBuf,
    /// The stderr lines printed before the "running" line.
    pub startup: Vec<String>,
    stderr: mpsc::Receiver<String>,
    sender: UdpSocket,
    /// Where its replies go, when the test does not take them itself.
    _replies: Option<UdpSocket>,
    _dir: tempfile::TempDir,
}

impl Process {
    /// Start the daemon on the simulated arm with `config` (the built-in one when `None`), and
    /// wait until it says where it listens.
    pub fn start(config: Option<&str>) -> Process {
        Self::launch(config, true, None, &[], false)
    }

    /// [`Process::start`] with its replies sent to `reply` (a client under test listens there).
    pub fn start_replying_to(config: Option<&str>, reply: SocketAddr) -> Process {
        Self::launch(config, true, None, &["--reply", &reply.to_string()], false)
    }

    /// [`Process::start`] with its logs in `logs` (shared by several runs).
    pub fn start_in(config: Option<&str>, logs: &Path) -> Process {
        Self::launch(config, true, Some(logs), &[], false)
    }

    /// [`Process::start`] with more arguments of `thirdarm run`.
    pub fn start_with(config: Option<&str>, args: &[&str]) -> Process {
        Self::launch(config, true, None, args, false)
    }

    /// [`Process::start_with`], with the control loop at SCHED_FIFO where the machine allows it
    /// (as root, as in production): for measuring the loop itself.
    pub fn start_realtime_with(config: Option<&str>, args: &[&str]) -> Process {
        Self::launch(config, true, None, args, true)
    }

    /// Start the daemon on the port `config` names (no simulator).
    pub fn start_on_port(config: &str) -> Process {
        Self::launch(Some(config), false, None, &[], false)
    }

    /// Start the daemon on the port `config` names, with more arguments of `thirdarm run`.
    pub fn start_on_port_with(config: &str, args: &[&str]) -> Process {
        Self::launch(Some(config), false, None, args, false)
    }

    fn launch(
        config: Option<&str>,
        sim: bool,
        logs: Option<&Path>,
        args: &[&str],
        realtime: bool,
    ) -> Process {
        let dir = tempfile::tempdir().unwrap();
        let logs = logs.map_or_else(|| dir.path().join("logs"), Path::to_owned);
        let replies = if args.contains(&"--reply") {
            None
        } else {
            Some(UdpSocket::bind("127.0.0.1:0").unwrap())
        };
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_thirdarm"));
        cmd.arg("run");
        if let Some(text) = config {
            let file = dir.path().join("thirdarm.toml");
            std::fs::write(&file, text).unwrap();
            cmd.arg("--config").arg(file);
        }
        if sim {
            cmd.arg("--sim")
                .arg("--sim-link")
                .arg(dir.path().join("bus"));
        }
        let mut child = cmd
            .args(["--listen", "127.0.0.1:0"])
            .args(
                replies
                    .iter()
                    .flat_map(|r| ["--reply".to_string(), r.local_addr().unwrap().to_string()]),
            )
            .arg("--log-dir")
            .arg(&logs)
            .args((!realtime).then_some("--no-realtime"))
            .args(args)
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("thirdarm starts");
        let rx = stderr_lines(&mut child);
        let mut seen = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        let osc = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(line) => {
                    if let Some(rest) = line.split("thirdarm running: OSC on ").nth(1) {
                        let addr = rest.split(' ').next().unwrap();
                        break addr.parse().unwrap_or_else(|e| panic!("{addr}: {e}"));
                    }
                    seen.push(line);
                }
                Err(_) => {
                    let _ = child.kill();
                    panic!("no 'thirdarm running' line within 20 s; stderr: {seen:#?}");
                }
            }
        };
        Process {
            child: Reaped(child),
            osc,
            logs,
            startup: seen,
            stderr: rx,
            sender: UdpSocket::bind("127.0.0.1:0").unwrap(),
            _replies: replies,
            _dir: dir,
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.0.id()
    }

    /// CPU time the process has used so far (user and system, all threads), s.
    pub fn cpu_seconds(&self) -> f64 {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.pid())).unwrap();
        stat_cpu_ticks(&stat) as f64 / clock_ticks_per_second()
    }

    /// CPU time the threads named `name` have used so far, s: the scheduler's own account
    /// (`/proc/PID/task/TID/schedstat`, in ns), since a small thread uses only a few of the
    /// clock ticks `stat` counts in.
    pub fn thread_cpu_seconds(&self, name: &str) -> f64 {
        let mut ns = 0u64;
        for t in std::fs::read_dir(format!("/proc/{}/task", self.pid())).unwrap() {
            let dir = t.unwrap().path();
            let comm = std::fs::read_to_string(dir.join("comm")).unwrap_or_default();
            if comm.trim_end() == name {
                let sched = std::fs::read_to_string(dir.join("schedstat")).unwrap();
                ns += sched.split(' ').next().unwrap().parse::<u64>().unwrap();
            }
        }
        ns as f64 * 1e-9
    }

    /// Send one OSC message now.
    pub fn send(&self, addr: &str, args: Vec<OscType>) {
        super::send_osc(&self.sender, self.osc, addr, args);
    }

    /// Wait at most `timeout` for the process to exit.
    pub fn wait(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(
                start.elapsed() < timeout,
                "thirdarm still running {timeout:?} after the signal; stderr: {:#?}",
                self.stderr_lines()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The next stderr line, waiting at most `timeout` for it.
    pub fn next_line(&self, timeout: Duration) -> Option<String> {
        self.stderr.recv_timeout(timeout).ok()
    }

    /// The stderr lines printed since the "running" line (once the process has exited: all).
    pub fn stderr_lines(&self) -> Vec<String> {
        self.stderr.try_iter().collect()
    }

    /// The one MCAP file of the run.
    pub fn log_file(&self) -> PathBuf {
        let files = mcap_files(&self.logs);
        assert_eq!(files.len(), 1, "one log file: {files:?}");
        files[0].clone()
    }

    pub fn signal(&self, sig: nix::sys::signal::Signal) {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, sig).unwrap();
    }
}

/// The `*.mcap` files of `dir`, by name (a log's name is its start time, so also in the order
/// they were written).
pub fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
}

/// Run `cmd` with `typed` on its standard input (as a user at the terminal would type it), its
/// output piped; the output once it exited.
pub fn run_typed(cmd: &mut Command, typed: &[u8]) -> Output {
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A command that exits before reading it all closes the pipe: what it read is what counts.
    let _ = child.stdin.take().unwrap().write_all(typed);
    child.wait_with_output().unwrap()
}

/// A child process that is killed and reaped when dropped, so that a test that fails (or
/// returns early) leaves none behind; it is the child otherwise.
pub struct Reaped(pub Child);

impl std::ops::Deref for Reaped {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Reaped {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// The lines `child` writes on its (piped) stderr, as they come: read on a thread of their own,
/// so that the child never blocks on a full pipe and a test waits on them with a deadline.
pub fn stderr_lines(child: &mut Child) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    let stderr = child.stderr.take().expect("stderr piped");
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The built-in 3rdArm config on a `thirdarm sim` started by [`start_sim`] at `link`.
///
/// Two of the built-in values fit only the simulator the daemon runs in its own process: a
/// separate simulator process is a real serial peer, whose replies the scheduler of a loaded
/// 2-core test machine delays as a USB adapter would (the in-process simulator instead tells its
/// own stalls apart), so the bus gets a USB allowance of 2 ms, a U2D2's at latency timer 1 ms
/// plus a frame; and [`start_sim`] accounts bus time at the config's baud rate.
pub fn config_on_sim(link: &Path) -> String {
    let port = format!("port = \"{}\"", link.display());
    let allowance = "usb_allowance_us = 2000";
    let config = BUILTIN_SIM.replacen("port = \"sim\"", &port, 1).replacen(
        "usb_allowance_us = 0",
        allowance,
        1,
    );
    assert!(config.contains(&port) && config.contains(allowance));
    config
}

/// `bus.baud` of the built-in config.
/// The built-in config's baud rate, which [`start_sim`]'s servos listen at.
pub fn builtin_baud() -> &'static str {
    BUILTIN_SIM
        .lines()
        .find_map(|l| l.strip_prefix("baud = "))
        .expect("the built-in config sets bus.baud")
}

/// `thirdarm sim` at `link`, its servos at the built-in config's baud rate, with `extra`
/// arguments (servos, line noise); returns once the pty can be opened. Dropping it kills it.
pub fn start_sim(link: &Path, extra: &[&str]) -> Reaped {
    start_sim_at(link, builtin_baud(), extra)
}

/// [`start_sim`] with the servos at `baud`.
pub fn start_sim_at(link: &Path, baud: &str, extra: &[&str]) -> Reaped {
    let mut child = Command::new(env!("CARGO_BIN_EXE_thirdarm"))
        .arg("sim")
        .arg("--link")
        .arg(link)
        .args(["--baud", baud])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("thirdarm sim starts");
    // It prints the pty's path once the link can be opened.
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(link.exists(), "sim link {} ({line})", link.display());
    Reaped(child)
}

/// utime + stime of a `/proc/.../stat` line, in clock ticks.
fn stat_cpu_ticks(stat: &str) -> u64 {
    // The fields after the command name, which is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split(' ').collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap()
}

fn clock_ticks_per_second() -> f64 {
    // SAFETY: sysconf has no preconditions.
    unsafe { libc::sysconf(libc::_SC_CLK_TCK) as f64 }
}

/// A few moves on three joints, spread over `over`.
pub fn make_moves(p: &Process, over: Duration) {
    let step = over / 4;
    p.send("/arm/shoulder/angle", vec![OscType::Float(1.0)]);
    p.send("/arm/elbow/angle", vec![OscType::Float(0.5)]);
    std::thread::sleep(step);
    p.send("/arm/wrist/angle", vec![OscType::Float(-0.5)]);
    p.send("/arm/condition", vec![OscType::String("faults".into())]);
    std::thread::sleep(step);
    p.send("/arm/shoulder/angle", vec![OscType::Float(-0.5)]);
    std::thread::sleep(step * 2);
}

/// An MCAP file read the way `ident` reads it, unfinished or not.
pub fn read_unfinished(path: &Path, bytes: &[u8]) -> ident::read::Recording {
    ident::read::read_log(
        &path.display().to_string(),
        bytes,
        ident::read::JointFilter::All,
        &mut |_, _| {},
    )
    .expect("ident reads the file")
}
