//! The OSC link of a command that drives the daemon (the study runner, the physics check):
//! commands out to its `osc.listen`, its replies in on the command's port (the daemon's
//! `osc.reply`), and, under `--sim`, the daemon itself as a child process.
//!
//! Conditions are switched with the daemon's own messages (`/arm/{joint}/shaper`,
//! `/arm/{joint}/shaper/enable`) and a switch counts only once the daemon's
//! `/arm/{joint}/shaper/active` reply shows it in effect (docs/design.md, *User study*). A switch
//! to the state in effect changes nothing and gets no reply, so the runner tracks each joint's
//! state from the replies, starting from the full state the daemon sends on `/arm/shaper/active`.
//!
//! The study's records (the session, the blocks' boundaries, the answers) are built here, as the
//! log's `/events` records, and sent through the daemon's one generic `/annotate kind record`,
//! which checks them only against the log's contract (docs/design.md, *OSC contract*).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

use crate::outcome::CmdError;
use rosc::{OscMessage, OscPacket, OscType};
use serde_json::Value;
use thirdarm_log::EventMsg;

/// How long the daemon has to confirm a condition switch.
const SWITCH_TIMEOUT: Duration = Duration::from_secs(5);
/// How long the daemon has to drive the servos (telemetry flowing) after the runner starts.
const READY_TIMEOUT: Duration = Duration::from_secs(30);

/// A joint's shaper as the daemon reports it in effect.
#[derive(Debug, Clone, PartialEq)]
pub struct Active {
    /// The type (`none` without a shaper).
    pub kind: String,
    /// Design natural frequency, rad/s.
    pub wn: f32,
    /// Design damping ratio.
    pub zeta: f32,
    /// Shaping on.
    pub enabled: bool,
    /// The design follows the joint's pose schedule (its wn and zeta are those of the pose now).
    pub scheduled: bool,
}

impl Active {
    /// Whether `self` has `other`'s design: both following the schedule of the same type, or
    /// both fixed with the same type, wn and zeta (to the f32 of the reply).
    fn same_design(&self, other: &Active) -> bool {
        let near = |a: f32, b: f32| (a - b).abs() <= 1e-5 * b.abs().max(1.0);
        self.kind == other.kind
            && self.scheduled == other.scheduled
            && (other.scheduled || near(self.wn, other.wn) && near(self.zeta, other.zeta))
    }

    /// Whether `self` is `target`: its design, on or off alike.
    fn is(&self, target: &Active) -> bool {
        self.same_design(target) && self.enabled == target.enabled
    }
}

enum Reply {
    Shaper(String, Active),
    Error(String),
}

/// A `thirdarm run --sim` child, stopped with SIGTERM (a rest move and a finished log).
struct SimChild {
    child: Child,
    log: Option<PathBuf>,
}

/// The link to one daemon.
pub struct DaemonLink {
    osc: SocketAddr,
    socket: UdpSocket,
    replies: mpsc::Receiver<Reply>,
    ready: Arc<AtomicBool>,
    /// Each joint's shaper in effect, as last reported.
    pub state: BTreeMap<String, Active>,
    sim: Option<SimChild>,
}

impl DaemonLink {
    /// Link to the daemon at `osc`, receiving its replies on `replies`.
    pub fn connect(osc: SocketAddr, replies: SocketAddr) -> anyhow::Result<DaemonLink> {
        let listen = UdpSocket::bind(replies)
            .with_context(|| format!("receiving the daemon's replies on {replies}"))?;
        Self::with_socket(osc, listen, None)
    }

    /// Start `thirdarm run --sim` (on `config`, default the built-in arm; asking for real time
    /// when `realtime`) with its log in `logs` and its replies to `replies`, and link to it.
    pub fn start_sim(
        replies: SocketAddr,
        logs: &Path,
        config: Option<&Path>,
        realtime: bool,
    ) -> anyhow::Result<DaemonLink> {
        let listen = UdpSocket::bind(replies)
            .with_context(|| format!("receiving the daemon's replies on {replies}"))?;
        let reply_to = listen.local_addr()?;
        let mut cmd = Command::new(std::env::current_exe()?);
        cmd.args(["run", "--sim", "--listen", "127.0.0.1:0"]);
        if !realtime {
            cmd.arg("--no-realtime");
        }
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        cmd.env("NO_COLOR", "1")
            .arg("--reply")
            .arg(reply_to.to_string())
            .arg("--log-dir")
            .arg(logs)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        // SAFETY: prctl and getppid are async-signal-safe and touch no memory of the parent.
        // The daemon is told to stop (SIGTERM: a rest move, a finished log) when the runner
        // dies, so a killed session leaves no arm running. A runner killed between the fork
        // and the prctl would never send it: then the child is already an orphan, and is not
        // started at all.
        let runner = std::process::id() as libc::pid_t;
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() != runner {
                    return Err(std::io::Error::other(
                        "the study runner ended while starting it",
                    ));
                }
                Ok(())
            });
        }
        let mut child = cmd.spawn().context("starting thirdarm run --sim")?;
        let stderr = child.stderr.take().expect("piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut running = false;
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if running {
                    eprintln!("daemon: {line}");
                } else if let Some(rest) = line.split("thirdarm running: OSC on ").nth(1) {
                    running = true;
                    let _ = tx.send(rest.to_owned());
                } else {
                    eprintln!("daemon: {line}");
                }
            }
        });
        let running = match rx.recv_timeout(READY_TIMEOUT) {
            Ok(r) => r,
            Err(_) => {
                let _ = child.kill();
                bail!("the simulated daemon did not start within {READY_TIMEOUT:?}");
            }
        };
        let osc: SocketAddr = running
            .split(' ')
            .next()
            .unwrap_or_default()
            .parse()
            .with_context(|| format!("the daemon's running line: {running}"))?;
        let log = running.rsplit(", log ").next().map(PathBuf::from);
        Self::with_socket(osc, listen, Some(SimChild { child, log }))
    }

    fn with_socket(
        osc: SocketAddr,
        listen: UdpSocket,
        sim: Option<SimChild>,
    ) -> anyhow::Result<DaemonLink> {
        let ready = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let flag = ready.clone();
        std::thread::spawn(move || receive(&listen, &tx, &flag));
        let bind = if osc.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
        Ok(DaemonLink {
            osc,
            socket: UdpSocket::bind(bind)?,
            replies: rx,
            ready,
            state: BTreeMap::new(),
            sim,
        })
    }

    /// The log file of the daemon this runner started, if it did.
    pub fn sim_log(&self) -> Option<&Path> {
        self.sim.as_ref().and_then(|s| s.log.as_deref())
    }

    /// Send one message to the daemon.
    pub fn send(&self, addr: &str, args: Vec<OscType>) -> anyhow::Result<()> {
        send_to(&self.socket, self.osc, addr, args).context("sending to the daemon")
    }

    /// Send one packet (a timetagged bundle, say) to the daemon.
    pub fn send_packet(&self, packet: &OscPacket) -> anyhow::Result<()> {
        let bytes = rosc::encoder::encode(packet).map_err(|e| anyhow::anyhow!("encoding: {e}"))?;
        self.socket
            .send_to(&bytes, self.osc)
            .with_context(|| format!("sending to the daemon at {}", self.osc))?;
        Ok(())
    }

    /// Wait until the daemon drives the servos: its position telemetry arrives.
    pub fn wait_ready(&mut self) -> anyhow::Result<()> {
        let deadline = Instant::now() + READY_TIMEOUT;
        while !self.ready.load(Ordering::Relaxed) {
            if Instant::now() > deadline {
                bail!(
                    "no telemetry from the daemon at {} within {READY_TIMEOUT:?}: is it running, \
                     with osc.reply (--reply) set to this runner's --replies address and \
                     osc.telemetry_hz above 0?",
                    self.osc
                );
            }
            self.pump(Duration::from_millis(50));
        }
        Ok(())
    }

    /// Have the daemon log `record` on `/events`: `/annotate` with its kind and its other
    /// fields as a JSON object.
    pub fn annotate(&self, record: &EventMsg) -> anyhow::Result<()> {
        let Value::Object(mut fields) = serde_json::to_value(record)? else {
            bail!("an /events record is a JSON object");
        };
        let kind = match fields.remove("kind") {
            Some(Value::String(kind)) => kind,
            other => bail!("an /events record's kind is a string, not {other:?}"),
        };
        self.send(
            "/annotate",
            vec![
                OscType::String(kind),
                OscType::String(Value::Object(fields).to_string()),
            ],
        )
    }

    /// Begin a session: its record logged, and every joint's shaper in effect asked for
    /// (`/arm/shaper/active`), the state the conditions are switched from.
    pub fn begin(&mut self, session: &EventMsg) -> anyhow::Result<()> {
        self.annotate(session)?;
        self.send("/arm/shaper/active", vec![])?;
        let deadline = Instant::now() + SWITCH_TIMEOUT;
        while self.state.is_empty() {
            if Instant::now() > deadline {
                bail!("the daemon did not report its shaper designs on /arm/shaper/active");
            }
            self.pump(Duration::from_millis(20));
        }
        // The designs come in one burst; the rest of it follows within microseconds.
        self.pump(Duration::from_millis(200));
        Ok(())
    }

    /// Put each joint of `targets` into its state and wait until the daemon reports every one
    /// in effect.
    pub fn switch(&mut self, targets: &BTreeMap<String, Active>) -> anyhow::Result<()> {
        for (joint, target) in targets {
            let now = self.state.get(joint);
            if now.is_some_and(|s| s.is(target)) {
                continue;
            }
            if target.kind != "none" && now.is_none_or(|s| !s.same_design(target)) {
                // Back to the schedule, or a fixed design.
                let args = if target.scheduled {
                    vec![OscType::String("schedule".into())]
                } else {
                    vec![
                        OscType::String(target.kind.clone()),
                        OscType::Float(target.wn),
                        OscType::Float(target.zeta),
                    ]
                };
                self.send(&format!("/arm/{joint}/shaper"), args)?;
            }
            if now.is_none_or(|s| s.enabled != target.enabled) {
                self.send(
                    &format!("/arm/{joint}/shaper/enable"),
                    vec![OscType::Int(i32::from(target.enabled))],
                )?;
            }
        }
        let deadline = Instant::now() + SWITCH_TIMEOUT;
        let mut errors = Vec::new();
        loop {
            let pending: Vec<&String> = targets
                .iter()
                .filter(|(j, t)| !self.state.get(*j).is_some_and(|s| s.is(t)))
                .map(|(j, _)| j)
                .collect();
            if pending.is_empty() {
                return Ok(());
            }
            if Instant::now() > deadline {
                bail!(
                    "the daemon did not confirm the switch of {} within {SWITCH_TIMEOUT:?} \
                     (wanted {:?}, in effect {:?}){}",
                    pending
                        .iter()
                        .map(|j| j.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    targets,
                    self.state,
                    if errors.is_empty() {
                        String::new()
                    } else {
                        format!("; the daemon said: {}", errors.join("; "))
                    }
                );
            }
            errors.extend(self.pump(Duration::from_millis(20)));
        }
    }

    /// Take the replies that arrive within `wait`: shaper states into [`Self::state`]; errors
    /// are printed and returned.
    fn pump(&mut self, wait: Duration) -> Vec<String> {
        let mut errors = Vec::new();
        let deadline = Instant::now() + wait;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.replies.recv_timeout(left) {
                Ok(Reply::Shaper(joint, a)) => {
                    self.state.insert(joint, a);
                }
                Ok(Reply::Error(e)) => {
                    eprintln!("daemon error: {e}");
                    errors.push(e);
                }
                Err(_) => return errors,
            }
        }
    }

    /// Stop the daemon this runner started (a rest move, then its log finished).
    pub fn stop(&mut self) -> anyhow::Result<()> {
        if let Some(mut sim) = self.sim.take() {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(sim.child.id() as libc::pid_t, libc::SIGTERM);
            }
            let status = sim.child.wait()?;
            if !status.success() {
                bail!("the simulated daemon ended with {status}");
            }
        }
        Ok(())
    }
}

impl Drop for DaemonLink {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

/// The receiving thread: shaper states and errors to the runner, telemetry to the ready flag.
fn receive(socket: &UdpSocket, tx: &mpsc::Sender<Reply>, ready: &AtomicBool) {
    let mut buf = vec![0u8; 65_536];
    loop {
        let Ok((n, _)) = socket.recv_from(&mut buf) else {
            return;
        };
        let Ok((_, packet)) = rosc::decoder::decode_udp(&buf[..n]) else {
            continue;
        };
        for m in messages(packet) {
            let parts: Vec<&str> = m.addr.split('/').collect();
            let reply = match (parts.as_slice(), &m.args[..]) {
                (["", "arm", _, "position"], _) => {
                    ready.store(true, Ordering::Relaxed);
                    continue;
                }
                (
                    ["", "arm", joint, "shaper", "active"],
                    [OscType::String(kind), OscType::Float(wn), OscType::Float(zeta), OscType::Int(on), OscType::Int(scheduled)],
                ) => Reply::Shaper(
                    joint.to_string(),
                    Active {
                        kind: kind.clone(),
                        wn: *wn,
                        zeta: *zeta,
                        enabled: *on != 0,
                        scheduled: *scheduled != 0,
                    },
                ),
                (["", "arm", "error"], [OscType::String(e)]) => Reply::Error(e.clone()),
                _ => continue,
            };
            if tx.send(reply).is_err() {
                return;
            }
        }
    }
}

/// The newest `.mcap` file in `dir`.
pub fn newest_log(dir: &Path) -> Result<PathBuf, CmdError> {
    let entries = std::fs::read_dir(dir).map_err(|e| {
        CmdError::Invalid(format!(
            "{}: cannot read the log directory ({e}); pass the daemon's log.dir with --log-dir",
            dir.display()
        ))
    })?;
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .max_by_key(|p| p.metadata().and_then(|m| m.modified()).ok())
        .ok_or_else(|| {
            CmdError::Invalid(format!(
                "{}: no .mcap log; is the daemon logging there (log.dir)?",
                dir.display()
            ))
        })
}

/// How long past its `log.flush_ms` a running daemon's log is waited for: the logger's loop
/// and the disk.
const FLUSH_MARGIN: Duration = Duration::from_millis(300);

/// The running daemon's log in `dir` (the newest file), once it holds everything sent so far
/// ([`wait_flushed`]).
pub fn flushed_log(dir: &Path) -> Result<PathBuf, CmdError> {
    let log = newest_log(dir)?;
    wait_flushed(&log).map_err(CmdError::Failed)?;
    Ok(log)
}

/// Wait until the running daemon's `log` holds everything sent to it so far: the daemon's own
/// `log.flush_ms`, read from the `/config` at the log's start, and a margin.
pub fn wait_flushed(log: &Path) -> anyhow::Result<()> {
    let bytes = std::fs::read(log).with_context(|| format!("cannot read {}", log.display()))?;
    let flush_ms = thirdarm_report::read(&bytes)
        .ok()
        .and_then(|run| run.config?["log"]["flush_ms"].as_u64())
        .with_context(|| {
            format!(
                "{}: no /config with log.flush_ms: is this a thirdarm log?",
                log.display()
            )
        })?;
    std::thread::sleep(Duration::from_millis(flush_ms) + FLUSH_MARGIN);
    Ok(())
}

/// Send one OSC message from `socket` to `to`.
pub fn send_to(
    socket: &UdpSocket,
    to: SocketAddr,
    addr: &str,
    args: Vec<OscType>,
) -> anyhow::Result<()> {
    let bytes = rosc::encoder::encode(&OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    }))
    .map_err(|e| anyhow::anyhow!("encoding {addr}: {e}"))?;
    socket
        .send_to(&bytes, to)
        .with_context(|| format!("sending {addr} to {to}"))?;
    Ok(())
}

/// The messages of a packet, bundles unpacked.
pub fn messages(packet: OscPacket) -> Vec<OscMessage> {
    let mut out = Vec::new();
    let mut stack = vec![packet];
    while let Some(p) = stack.pop() {
        match p {
            OscPacket::Message(m) => out.push(m),
            OscPacket::Bundle(b) => stack.extend(b.content.into_iter().rev()),
        }
    }
    out
}
