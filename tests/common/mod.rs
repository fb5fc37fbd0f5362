//! Helpers of the end-to-end tests: a daemon on the simulated arm with its OSC on a free port and
//! its log in a temporary directory, an OSC peer, and an MCAP reader; the daemon as a process in
//! [`process`].
#![allow(dead_code)] // each test file uses a different subset

pub mod process;
pub mod study;
pub mod tools;
pub mod viewer;

use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rosc::{OscBundle, OscMessage, OscPacket, OscType};
use serde_json::Value;
use thirdarm_daemon::config::{Config, Override};
use thirdarm_daemon::daemon::{Daemon, Options};

/// The built-in sim config as text, for runs that change one of its values.
pub const BUILTIN_SIM: &str = include_str!("../../crates/daemon/src/config/builtin_sim.toml");

/// Timing-sensitive tests run one at a time (each runs a 1 kHz loop and a simulated bus).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A daemon on the simulated arm and the socket its replies go to.
pub struct SimDaemon {
    _serial: std::sync::MutexGuard<'static, ()>,
    pub daemon: Daemon,
    pub osc: SocketAddr,
    replies: Arc<Mutex<Vec<OscMessage>>>,
    pub sender: UdpSocket,
    pub dir: tempfile::TempDir,
}

/// The config `text` (the built-in sim config when `None`) with OSC on a free port, replies to
/// `reply`, log in `dir`, and then `edits` (which may override those too).
pub fn sim_config_from(
    text: Option<&str>,
    dir: &Path,
    reply: SocketAddr,
    edits: &[Override],
) -> Config {
    let mut all = vec![
        Override::new("test", "osc.listen", "127.0.0.1:0"),
        Override::new("test", "osc.reply", reply.to_string()),
        Override::new("test", "log.dir", dir.join("logs").to_str().unwrap()),
    ];
    all.extend_from_slice(edits);
    Config::parse_with(text.unwrap_or(BUILTIN_SIM), "test config", &all)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// [`sim_config_from`] the built-in sim config.
pub fn sim_config(dir: &Path, reply: SocketAddr, edits: &[Override]) -> Config {
    sim_config_from(None, dir, reply, edits)
}

/// Start a daemon on the simulated arm, with the overrides `edit` adds set in the config.
pub fn start(edit: impl FnOnce(&mut Vec<Override>)) -> SimDaemon {
    start_with(false, edit)
}

/// [`start`], without asking for real-time scheduling when `no_realtime` (as `--no-realtime`).
pub fn start_with(no_realtime: bool, edit: impl FnOnce(&mut Vec<Override>)) -> SimDaemon {
    let mut edits = Vec::new();
    edit(&mut edits);
    start_from(None, no_realtime, &edits)
}

/// A daemon on the simulated arm with config `text` (the built-in one when `None`) and `edits`.
pub fn start_from(text: Option<&str>, no_realtime: bool, edits: &[Override]) -> SimDaemon {
    let serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    thirdarm_daemon::logger::tracing_layer::install();
    let dir = tempfile::tempdir().unwrap();
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let cfg = sim_config_from(text, dir.path(), socket.local_addr().unwrap(), edits);
    // Collect replies as they come (telemetry alone would overflow the socket's buffer).
    let replies = Arc::new(Mutex::new(Vec::new()));
    {
        let replies = Arc::downgrade(&replies);
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Some(r) = replies.upgrade() {
                if let Ok(n) = socket.recv(&mut buf) {
                    if let Ok((_, p)) = rosc::decoder::decode_udp(&buf[..n]) {
                        let mut v = Vec::new();
                        flatten(p, &mut v);
                        r.lock().unwrap().extend(v);
                    }
                }
            }
        });
    }
    let daemon = Daemon::start(
        cfg,
        Options {
            sim_link: Some(dir.path().join("bus")),
            sim: true,
            no_realtime,
        },
    )
    .expect("daemon starts on the simulated arm");
    let osc = daemon.osc_addr().unwrap();
    let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
    SimDaemon {
        _serial: serial,
        daemon,
        osc,
        replies,
        sender,
        dir,
    }
}

/// The bytes of one OSC message `addr` with `args`: how the tests write OSC.
pub fn osc_message(addr: &str, args: Vec<OscType>) -> Vec<u8> {
    rosc::encoder::encode(&OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    }))
    .unwrap()
}

/// Send one OSC message `addr` with `args` from `socket` to `to`, now.
pub fn send_osc(socket: &UdpSocket, to: SocketAddr, addr: &str, args: Vec<OscType>) {
    socket.send_to(&osc_message(addr, args), to).unwrap();
}

impl SimDaemon {
    /// Send one OSC message now.
    pub fn send(&self, addr: &str, args: Vec<OscType>) {
        send_osc(&self.sender, self.osc, addr, args);
    }

    /// Send a packet (message or bundle).
    pub fn send_packet(&self, p: &OscPacket) {
        let bytes = rosc::encoder::encode(p).unwrap();
        self.sender.send_to(&bytes, self.osc).unwrap();
    }

    /// Send raw bytes.
    pub fn send_raw(&self, bytes: &[u8]) {
        self.sender.send_to(bytes, self.osc).unwrap();
    }

    /// Send a message in a bundle timetagged `at_unix_ns`.
    pub fn send_at(&self, at_unix_ns: u64, addr: &str, args: Vec<OscType>) {
        let p = OscPacket::Bundle(OscBundle {
            timetag: thirdarm_daemon::osc::timetag::from_unix_ns(at_unix_ns),
            content: vec![OscPacket::Message(OscMessage {
                addr: addr.into(),
                args,
            })],
        });
        self.send_packet(&p);
    }

    /// The present position (rad) of simulated servo `id`.
    pub fn servo_position(&self, id: u8) -> f64 {
        self.daemon
            .sim()
            .unwrap()
            .pty
            .with_bus(|b| b.servo(id).unwrap().position_rad())
    }

    /// Every OSC reply received since the last call.
    pub fn drain_replies(&self) -> Vec<OscMessage> {
        std::mem::take(&mut *self.replies.lock().unwrap())
    }

    /// Wait at most `timeout` for a reply that `pred` accepts, adding every reply received to
    /// `seen`; whether one came.
    pub fn wait_reply(
        &self,
        timeout: Duration,
        seen: &mut Vec<OscMessage>,
        pred: impl Fn(&OscMessage) -> bool,
    ) -> bool {
        wait_for(timeout, || {
            seen.extend(self.drain_replies());
            seen.iter().any(&pred)
        })
    }
}

fn flatten(p: OscPacket, out: &mut Vec<OscMessage>) {
    match p {
        OscPacket::Message(m) => out.push(m),
        OscPacket::Bundle(b) => b.content.into_iter().for_each(|c| flatten(c, out)),
    }
}

/// Wait until `cond` holds, at most `timeout`; whether it did.
pub fn wait_for(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    cond()
}

/// Unix time now, ns.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// One logged message.
#[derive(Debug, Clone)]
pub struct Logged {
    pub log_time: u64,
    pub publish_time: u64,
    pub schema: String,
    pub encoding: String,
    pub value: Value,
}

/// Every message of an MCAP file by topic; reads a file cut short up to its last whole chunk,
/// through the same linear scan as `thirdarm report` and `ident` (`thirdarm_log::linear`).
pub fn read_mcap(path: &Path) -> BTreeMap<String, Vec<Logged>> {
    use mcap::records::Record;
    let bytes = std::fs::read(path).unwrap();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // Per channel id: its topic, schema name and message encoding.
    let mut channels: BTreeMap<u16, (String, String, String)> = BTreeMap::new();
    let mut out: BTreeMap<String, Vec<Logged>> = BTreeMap::new();
    thirdarm_log::linear::scan(&bytes, |record, _| match record {
        Record::Schema { header, .. } => {
            schemas.insert(header.id, header.name);
        }
        Record::Channel(c) => {
            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
            channels.insert(c.id, (c.topic, schema, c.message_encoding));
        }
        Record::Message { header, data } => {
            let (topic, schema, encoding) = &channels[&header.channel_id];
            out.entry(topic.clone()).or_default().push(Logged {
                log_time: header.log_time,
                publish_time: header.publish_time,
                schema: schema.clone(),
                encoding: encoding.clone(),
                value: serde_json::from_slice(&data).unwrap(),
            });
        }
        _ => {}
    })
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    out
}

/// The values of field `f` of a topic, with their log times in s.
pub fn series(log: &BTreeMap<String, Vec<Logged>>, topic: &str, f: &str) -> Vec<(f64, f64)> {
    log.get(topic)
        .map(|v| {
            v.iter()
                .map(|m| (m.log_time as f64 * 1e-9, m.value[f].as_f64().unwrap()))
                .collect()
        })
        .unwrap_or_default()
}

/// The `/events` messages of a log.
pub fn events(log: &BTreeMap<String, Vec<Logged>>) -> &[Logged] {
    log.get("/events").map(Vec::as_slice).unwrap_or_default()
}
