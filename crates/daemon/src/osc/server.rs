//! The OSC server: a std thread running a tokio current-thread runtime that receives datagrams,
//! drops those from hosts outside `osc.allow` undecoded, decodes the others, queues commands for the control thread (timetagged ones too: the control core's
//! scheduler holds them until due), logs every message, answers errors, sends telemetry at
//! `osc.telemetry_hz` and `/arm/{joint}/shaper/active` when a shaper change has taken effect.

use std::io;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use rosc::OscType;
use thirdarm_log::{EventMsg, LinkMsg, OscInMsg};
use tokio::sync::oneshot;

use super::decode::{Action, Decoder};
use super::reply::{Replier, SUMMARY_PERIOD};
use super::timetag::Due;
use super::OscSink;
use crate::address::{LINK, POSITION, SHAPER_ACTIVE};
use crate::command::admit::{admit, ArmState, Shapers};
use crate::command::{Command, Timed};
use crate::config::{Config, ForeignHosts, IpRange, JointIndex, FOREIGN_LOGGED};
use crate::control::held::HELD;
use crate::rejection::Rejection;
use crate::server_thread::ServerThread;
use crate::telemetry::ActiveShaper;
use crate::telemetry::Telemetry;

/// How often the server looks for a shaper change that has taken effect.
pub const SHAPER_POLL: Duration = Duration::from_millis(10);
/// The server's counters (messages; an undecodable datagram counts as one message).
/// `received = accepted + rejected`; `queue_dropped` counts commands lost to a full control queue;
/// `foreign` counts datagrams from outside `osc.allow`, which are none of the others.
#[derive(Debug, Default)]
struct Counters {
    received: AtomicU64,
    accepted: AtomicU64,
    rejected: AtomicU64,
    queue_dropped: AtomicU64,
    foreign: AtomicU64,
}

/// A snapshot of the counters, for `/stats`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OscStats {
    /// Messages received.
    pub received: u64,
    /// Messages acted on.
    pub accepted: u64,
    /// Messages refused (with a reason, logged and answered).
    pub rejected: u64,
    /// Commands dropped because the control queue was full.
    pub queue_dropped: u64,
    /// Datagrams from hosts outside `osc.allow`, dropped undecoded and unanswered.
    pub foreign: u64,
}

/// The running server; [`OscHandle::shutdown`] (or dropping it) stops it.
#[derive(Debug)]
pub struct OscHandle {
    counters: Arc<Counters>,
    local_addr: SocketAddr,
    thread: ServerThread,
}

impl OscHandle {
    /// The counters now.
    pub fn stats(&self) -> OscStats {
        let c = &self.counters;
        OscStats {
            received: c.received.load(Ordering::Relaxed),
            accepted: c.accepted.load(Ordering::Relaxed),
            rejected: c.rejected.load(Ordering::Relaxed),
            queue_dropped: c.queue_dropped.load(Ordering::Relaxed),
            foreign: c.foreign.load(Ordering::Relaxed),
        }
    }

    /// The address the server listens on (useful when the config asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// Stop the server and wait for its thread.
    pub fn shutdown(self) {
        self.thread.stop();
    }
}

/// Start the server on `cfg.osc.listen`, answering through `replier` (the daemon's one way out,
/// which it shares with the logger). Binding errors are returned here, before the thread starts.
pub fn spawn(
    cfg: &Config,
    commands: rtrb::Producer<Timed<Command>>,
    sink: Arc<dyn OscSink>,
    telemetry: Arc<Telemetry>,
    replier: Replier,
) -> io::Result<OscHandle> {
    let socket = std::net::UdpSocket::bind(cfg.osc.listen)?;
    socket.set_nonblocking(true)?;
    let local_addr = socket.local_addr()?;
    let counters = Arc::new(Counters::default());
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let server = Server {
        allow: cfg.osc.allow.clone(),
        foreign_seen: ForeignHosts::default(),
        decoder: Decoder::new(cfg),
        commands,
        sink,
        telemetry,
        replier,
        counters: Arc::clone(&counters),
        held_sent: 0,
        joint_names: cfg.joints.iter().map(|j| j.name.clone()).collect(),
        shaper_seen: vec![0; cfg.joints.len()],
        shaper_addrs: cfg
            .joints
            .iter()
            .map(|j| SHAPER_ACTIVE.for_joint(&j.name))
            .collect(),
        telemetry_addrs: cfg
            .joints
            .iter()
            .map(|j| (POSITION.for_joint(&j.name), LINK.for_joint(&j.name)))
            .collect(),
    };
    let telemetry_hz = cfg.osc.telemetry_hz;
    let thread = ServerThread::spawn("osc", runtime, move |stopped| {
        server.run(socket, telemetry_hz, stopped)
    })?;
    Ok(OscHandle {
        counters,
        local_addr,
        thread,
    })
}

struct Server {
    allow: Vec<IpRange>,
    foreign_seen: ForeignHosts,
    decoder: Decoder,
    commands: rtrb::Producer<Timed<Command>>,
    sink: Arc<dyn OscSink>,
    telemetry: Arc<Telemetry>,
    replier: Replier,
    counters: Arc<Counters>,
    /// Timetagged commands queued for the core's scheduler so far; those the core has not
    /// released yet (its count in the telemetry) are waiting there.
    held_sent: u64,
    joint_names: Vec<String>,
    /// Per joint, the version of the shaper design last seen in the telemetry.
    shaper_seen: Vec<u64>,
    shaper_addrs: Vec<String>,
    telemetry_addrs: Vec<(String, String)>,
}

/// The OSC side's view of the arm for [`admit`]: the designs the core published (until its first
/// publication a joint counts as having a shaper: only the core knows), and the room left of the
/// core's [`HELD`] slots, those the server queued less those the core released.
struct Published<'a> {
    telemetry: &'a Telemetry,
    held_sent: u64,
}

impl Shapers for Published<'_> {
    fn joints(&self) -> usize {
        self.telemetry.len()
    }

    fn has_shaper(&self, joint: JointIndex) -> bool {
        let (version, s) = self.telemetry.shaper(joint);
        version == 0 || s.kind.is_some()
    }
}

impl ArmState for Published<'_> {
    fn held_room(&self) -> usize {
        let waiting = self.held_sent.saturating_sub(self.telemetry.released());
        HELD.saturating_sub(usize::try_from(waiting).unwrap_or(usize::MAX))
    }
}

/// The arguments of `/arm/{joint}/shaper/active`: type (`none` without one), wn, zeta, enabled,
/// scheduled (the design follows the pose schedule).
fn shaper_args(s: &ActiveShaper) -> Vec<OscType> {
    vec![
        OscType::String(s.kind.map_or("none", |k| k.name()).into()),
        OscType::Float(s.wn as f32),
        OscType::Float(s.zeta as f32),
        OscType::Int(i32::from(s.enabled)),
        OscType::Int(i32::from(s.scheduled)),
    ]
}

/// Wall-clock time, ns since the Unix epoch.
fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Server {
    async fn run(
        mut self,
        socket: std::net::UdpSocket,
        telemetry_hz: u32,
        mut stopped: oneshot::Receiver<()>,
    ) {
        let socket = match tokio::net::UdpSocket::from_std(socket) {
            Ok(s) => s,
            Err(e) => {
                self.replier.error(&format!("OSC server cannot start: {e}"));
                return;
            }
        };
        let mut buf = vec![0u8; 65_536];
        let mut telemetry = (telemetry_hz > 0).then(|| {
            let mut iv =
                tokio::time::interval(Duration::from_secs_f64(1.0 / f64::from(telemetry_hz)));
            iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            iv
        });
        let mut summary = tokio::time::interval(SUMMARY_PERIOD);
        let mut shapers = tokio::time::interval(SHAPER_POLL);
        shapers.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = &mut stopped => break,
                r = socket.recv_from(&mut buf) => {
                    if let Ok((n, from)) = r {
                        if self.allow.iter().any(|r| r.contains(from.ip())) {
                            self.datagram(&buf[..n], from);
                        } else {
                            self.foreign(from.ip());
                        }
                    }
                }
                _ = async { match telemetry.as_mut() { Some(iv) => { iv.tick().await; } None => std::future::pending().await } } => {
                    self.send_telemetry();
                }
                _ = summary.tick() => {
                    self.replier.flush_summary();
                }
                _ = shapers.tick() => {
                    self.send_shaper_changes();
                }
            }
        }
    }

    /// A datagram from a host outside `osc.allow`: counted, its host logged if new among the
    /// first [`FOREIGN_LOGGED`], nothing else. It costs no decoding, no log record and no reply,
    /// so that a flood of them leaves an allowed peer's `/arm/stop` only the socket's own queue
    /// to wait behind.
    fn foreign(&mut self, ip: IpAddr) {
        self.counters.foreign.fetch_add(1, Ordering::Relaxed);
        self.sink.foreign();
        let why = Rejection::HostNotAllowed { ip };
        match self.foreign_seen.note(ip) {
            None => {}
            Some(false) => tracing::warn!("{why} (only counted from now on)"),
            Some(true) => tracing::warn!(
                "{why}; {FOREIGN_LOGGED} hosts outside it have sent, further ones are only counted (/stats osc_foreign)"
            ),
        }
    }

    fn datagram(&mut self, bytes: &[u8], from: SocketAddr) {
        let received = Instant::now();
        let now = unix_now_ns();
        for d in self.decoder.decode(bytes, now) {
            self.counters.received.fetch_add(1, Ordering::Relaxed);
            let outcome = d.result.and_then(|action| {
                self.act(action, received, now)
                    .map_err(|e| e.at(&d.address))
            });
            let error = match outcome {
                Ok(()) => {
                    self.counters.accepted.fetch_add(1, Ordering::Relaxed);
                    None
                }
                Err(e) => {
                    self.counters.rejected.fetch_add(1, Ordering::Relaxed);
                    let e = e.to_string();
                    self.replier.error(&e);
                    Some(e)
                }
            };
            let publish = match d.due {
                Due::At(t) => t,
                Due::Now => now,
            };
            let msg = OscInMsg {
                from: from.to_string(),
                address: d.address,
                args: d.args,
                accepted: error.is_none(),
                error,
            };
            self.sink.osc_in(now, publish, msg);
        }
    }

    /// Act on a decoded message. A command is refused at once, with its message, when the
    /// state the core published says it may not be accepted now ([`admit`]); the core asks the
    /// same rule again when the command comes to run (a redesign still queued may give a joint
    /// its first shaper, a timetagged change meets the design in effect at its tag).
    fn act(&mut self, action: Action, received: Instant, now: u64) -> Result<(), Rejection> {
        match action {
            Action::Control {
                command,
                at_unix_ns,
            } => {
                let timed = Timed {
                    command,
                    at_unix_ns,
                    received,
                    received_unix_ns: now,
                };
                let arm = Published {
                    telemetry: &self.telemetry,
                    held_sent: self.held_sent,
                };
                admit(&arm, &timed.command, timed.is_held())
                    .map_err(|r| r.rejection(&self.joint_names, HELD))?;
                self.push(timed)?;
                if timed.is_held() {
                    self.held_sent += 1;
                }
                Ok(())
            }
            Action::Condition(label) => {
                self.sink.event(now, EventMsg::Condition { label });
                Ok(())
            }
            Action::Annotation(event) => {
                self.sink.event(now, event);
                Ok(())
            }
            Action::ShaperState => {
                self.send_shaper_state();
                Ok(())
            }
            Action::Imu { joint, angle } => {
                self.telemetry.set_link(joint, angle);
                self.sink.link(now, joint, LinkMsg { angle });
                Ok(())
            }
        }
    }

    /// Hand a command to the control thread; a full queue drops it.
    fn push(&mut self, timed: Timed<Command>) -> Result<(), Rejection> {
        let capacity = self.commands.buffer().capacity();
        self.commands.push(timed).map_err(|_| {
            self.counters.queue_dropped.fetch_add(1, Ordering::Relaxed);
            Rejection::QueueFull { capacity }
        })
    }

    /// `/arm/{joint}/shaper/active s f f i` (type, wn, zeta, enabled) for every joint whose
    /// published design changed since the last look (not for the first publication: nothing
    /// changed then).
    fn send_shaper_changes(&mut self) {
        for (i, seen) in self.shaper_seen.iter_mut().enumerate() {
            let (version, s) = self.telemetry.shaper(JointIndex::new(i));
            if version == *seen {
                continue;
            }
            if *seen != 0 {
                self.replier.send(&self.shaper_addrs[i], shaper_args(&s));
            }
            *seen = version;
        }
    }

    /// `/arm/{joint}/shaper/active` for every joint whose design the core has published,
    /// changed or not: a study runner learns the state it will switch conditions from (a
    /// switch to the state in effect changes nothing, so it would get no reply).
    fn send_shaper_state(&mut self) {
        self.send_shaper_changes();
        for (i, addr) in self.shaper_addrs.iter().enumerate() {
            let (version, s) = self.telemetry.shaper(JointIndex::new(i));
            if version != 0 {
                self.replier.send(addr, shaper_args(&s));
            }
        }
    }

    fn send_telemetry(&self) {
        for (i, (position, link)) in self.telemetry_addrs.iter().enumerate() {
            let j = JointIndex::new(i);
            if let Some(p) = self.telemetry.position(j) {
                self.replier.send(position, vec![OscType::Float(p as f32)]);
            }
            if let Some(l) = self.telemetry.link(j) {
                self.replier.send(link, vec![OscType::Float(l as f32)]);
            }
        }
    }
}
