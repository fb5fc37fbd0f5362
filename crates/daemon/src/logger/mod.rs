//! The logger thread: everything the daemon does, to MCAP, in the contract of `thirdarm_log`.
//!
//! Two inputs: a wait-free SPSC queue of `Copy` records from the control thread (which must never
//! block or allocate), and a bounded channel for the other threads (OSC, tracing). A full queue
//! drops and counts; the count is in `/stats` as `log_dropped`. Chunks are closed every
//! `flush_ms`, so a SIGKILL loses at most that much; `finish` writes the summary. Each file is
//! created new (never over another's) and locked before anything is written. When the disk is
//! full or the directory unwritable the logger says so once (event, OSC error, stderr), finishes
//! the file it had where it still can, counts what it cannot write (in `log_dropped` too), and
//! tries a new file every [`RETRY_AFTER`], leaving no empty file of a try that failed; once one
//! opens it says so, with how much was lost. Control is never held up by it.
//!
//! At start, once its own file is open (and locked), the logger recovers on a thread of its own
//! every unfinished `*.mcap` in its directory that no running writer holds: a crashed run's file
//! is rewritten complete, its original bytes kept as `*.mcap.crashed`, and each is reported.

mod file;
pub mod record;
pub mod tracing_layer;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use thirdarm_log::{
    Channels, ContactMsg, Encoded, Encoder, EventMsg, LinkMsg, LogMsg, OscInMsg, Outcome,
    RecoverError, WriteError,
};

use crate::config::MidiNote;
use crate::control::event::{BusState, RtEvent};
use crate::control::records::RtRecord;
use crate::live::{LiveCounts, LiveFeed};
pub use file::{Created, FileSink, McapFile};

/// How long the logger waits before trying a new file after a write error.
pub const RETRY_AFTER: Duration = Duration::from_secs(5);

/// How many names (`_2`, `_3`, ...) a file may take when runs of the same second share a
/// directory.
const MAX_SUFFIX: u32 = 100;

/// Capacity of the channel from the non-real-time threads.
const CHANNEL_CAPACITY: usize = 16_384;

/// What the logger needs to know.
#[derive(Debug, Clone)]
pub struct LoggerConfig {
    /// Directory of the log files (created if missing).
    pub dir: PathBuf,
    /// Close and write the open chunk at least this often, ms.
    pub flush_ms: u64,
    /// Start a new file when one grows past this many bytes (0 = never).
    pub rotate_bytes: u64,
    /// Joint names in configuration order (indices of `RtRecord`s refer to these).
    pub joints: Vec<String>,
    /// The effective configuration, written once on `/config` in each file.
    pub config_json: serde_json::Value,
}

/// A record from a non-real-time thread.
#[derive(Debug, Clone)]
pub enum Record {
    /// An OSC message as received (`/osc/in`).
    OscIn {
        /// Arrival, Unix ns.
        t_ns: u64,
        /// The timetag's time when it set one, else the arrival.
        publish_ns: u64,
        /// The message.
        msg: OscInMsg,
    },
    /// An event (`/events`) from outside the control thread (condition labels).
    Event {
        /// Unix ns.
        t_ns: u64,
        /// The message.
        msg: EventMsg,
    },
    /// A link angle measured outside the control thread (IMU over OSC, simulator).
    Link {
        /// Measurement time, Unix ns.
        t_ns: u64,
        /// Joint index in configuration order.
        joint: usize,
        /// Angle, rad.
        angle: f64,
    },
    /// A log line (`/log`).
    Log {
        /// Unix ns.
        t_ns: u64,
        /// The line.
        msg: LogMsg,
    },
    /// A simulated stick met a drum's head (`/sim/contact`).
    Contact {
        /// The simulated instant of contact, Unix ns.
        t_ns: u64,
        /// The contact.
        msg: ContactMsg,
    },
}

/// Sends records to the logger from any non-real-time thread; cheap to clone; never blocks.
#[derive(Clone)]
pub struct LogSender {
    tx: SyncSender<Record>,
    dropped: Arc<AtomicU64>,
    /// OSC datagrams dropped for their host (`osc.allow`): counted here, not queued as records,
    /// since a flood of them must not fill the logger's queue.
    osc_foreign: Arc<AtomicU64>,
}

impl LogSender {
    /// Queue a record; when the channel is full it is dropped and counted.
    pub fn send(&self, record: Record) {
        match self.tx.try_send(record) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
            // The logger has finished: nothing is logged any more, nothing to count.
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// What the logger passes on to the music software and the operator as it goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Notice<'a> {
    /// A fault of the arm, or of logging itself (`/arm/error`, stderr).
    Error(&'a str),
    /// The daemon waits for the bus and retries by itself (`/arm/error`, stderr as a warning).
    Warning(&'a str),
    /// A change of the bus that is no fault: connected (how many servos, which model), stopped
    /// without one (stderr).
    Info(&'a str),
    /// A note's strike landed (`/arm/note/played`).
    NotePlayed {
        /// MIDI note.
        note: MidiNote,
        /// Landing minus due time, s.
        lateness_s: f64,
    },
}

/// Receives [`Notice`]s, on the logger thread.
pub type NoticeFn = Box<dyn Fn(Notice<'_>) + Send>;

impl crate::osc::OscSink for LogSender {
    fn osc_in(&self, log_time_ns: u64, publish_time_ns: u64, msg: OscInMsg) {
        self.send(Record::OscIn {
            t_ns: log_time_ns,
            publish_ns: publish_time_ns,
            msg,
        });
    }
    fn event(&self, log_time_ns: u64, msg: EventMsg) {
        self.send(Record::Event {
            t_ns: log_time_ns,
            msg,
        });
    }
    fn link(&self, log_time_ns: u64, joint: crate::config::JointIndex, msg: LinkMsg) {
        self.send(Record::Link {
            t_ns: log_time_ns,
            joint: joint.get(),
            angle: msg.angle,
        });
    }
    fn foreign(&self) {
        self.osc_foreign.fetch_add(1, Ordering::Relaxed);
    }
}

/// The running logger thread.
pub struct Logger {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<LogOutcome>>,
    current: Arc<Mutex<Option<PathBuf>>>,
    sender: LogSender,
}

impl Logger {
    /// Start the logger thread. `rt` is the consumer end of the control thread's queue; `dropped`
    /// counts records either producer had to drop (a full queue), `fast_reads` the state reads a
    /// fast sync read answered (the bus thread's count). With `live`, every message written is
    /// offered to the live view too.
    pub fn spawn(
        cfg: LoggerConfig,
        rt: rtrb::Consumer<RtRecord>,
        dropped: Arc<AtomicU64>,
        fast_reads: Arc<AtomicU64>,
        live: Option<LiveFeed>,
        notify: NoticeFn,
    ) -> std::io::Result<Logger> {
        let (tx, rx) = mpsc::sync_channel(CHANNEL_CAPACITY);
        let dir = cfg.dir.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let current = Arc::new(Mutex::new(None));
        let osc_foreign = Arc::new(AtomicU64::new(0));
        let sender = LogSender {
            tx,
            dropped: dropped.clone(),
            osc_foreign: osc_foreign.clone(),
        };
        let worker = Worker {
            enc: Encoder::new(Channels::new(&cfg.joints)),
            live,
            cfg,
            rt,
            rx,
            dropped,
            notify,
            osc_rejected: 0,
            osc_foreign,
            fast_reads,
            current: current.clone(),
            stop: stop.clone(),
            file: None,
            files: Vec::new(),
            part: 0,
            failed_at: None,
            lost: 0,
            run_stamp: file_stamp(),
        };
        let (opened_tx, opened_rx) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("thirdarm-log".into())
            .spawn(move || worker.run(opened_tx))?;
        // Return once the first file exists (or failed), so callers can name it.
        let _ = opened_rx.recv_timeout(Duration::from_secs(5));
        let own = current.lock().ok().and_then(|g| g.clone());
        spawn_recovery(dir, own)?;
        Ok(Logger {
            stop,
            thread: Some(thread),
            current,
            sender,
        })
    }

    /// A sender for the other threads.
    pub fn sender(&self) -> LogSender {
        self.sender.clone()
    }

    /// The file being written now, if any.
    pub fn current_file(&self) -> Option<PathBuf> {
        self.current.lock().ok().and_then(|g| g.clone())
    }

    /// Drain what is queued, write the summary, close the file.
    pub fn finish(mut self) -> LogOutcome {
        self.stop.store(true, Ordering::Release);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Worker {
    cfg: LoggerConfig,
    /// Encodes each message once, for the file and the live view.
    enc: Encoder,
    live: Option<LiveFeed>,
    rt: rtrb::Consumer<RtRecord>,
    rx: Receiver<Record>,
    /// Records dropped by both producers (for `/stats`).
    dropped: Arc<AtomicU64>,
    /// State reads a fast sync read answered (for `/stats`).
    fast_reads: Arc<AtomicU64>,
    notify: NoticeFn,
    /// Rejected OSC messages seen on `/osc/in`.
    osc_rejected: u64,
    /// OSC datagrams from outside `osc.allow`, counted by the OSC thread through its sender.
    osc_foreign: Arc<AtomicU64>,
    current: Arc<Mutex<Option<PathBuf>>>,
    stop: Arc<AtomicBool>,
    file: Option<McapFile>,
    files: Vec<PathBuf>,
    part: u32,
    failed_at: Option<Instant>,
    /// Records that found no file to go to since logging stopped.
    lost: u64,
    run_stamp: String,
}

impl Worker {
    fn run(mut self, opened: mpsc::Sender<()>) -> LogOutcome {
        self.open();
        let _ = opened.send(());
        let flush_every = Duration::from_millis(self.cfg.flush_ms.max(1));
        let mut last_flush = Instant::now();
        loop {
            let stopping = self.stop.load(Ordering::Acquire);
            let mut n = 0usize;
            while let Ok(r) = self.rt.pop() {
                self.rt_record(r);
                n += 1;
            }
            while let Ok(r) = self.rx.try_recv() {
                self.record(r);
                n += 1;
            }
            if let Some(live) = self.live.as_mut() {
                live.send_due(Instant::now());
            }
            if last_flush.elapsed() >= flush_every {
                last_flush = Instant::now();
                self.with_file(McapFile::flush);
                self.rotate_if_big();
            }
            if self.file.is_none() && self.failed_at.is_some_and(|t| t.elapsed() >= RETRY_AFTER) {
                self.open();
            }
            if stopping {
                break;
            }
            if n == 0 {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        self.close();
        LogOutcome {
            files: self.files,
            cpu_s: thread_cpu_seconds(),
        }
    }

    fn open(&mut self) {
        if let Err(e) = std::fs::create_dir_all(&self.cfg.dir) {
            self.fail(anyhow::anyhow!(
                "cannot create log directory {}: {e}",
                self.cfg.dir.display()
            ));
            return;
        }
        self.part += 1;
        let name = if self.part == 1 {
            format!("thirdarm-{}.mcap", self.run_stamp)
        } else {
            format!("thirdarm-{}-{}.mcap", self.run_stamp, self.part)
        };
        // Two runs started in the same second take different names: the file is created new, so
        // the first to create a name has it.
        let mut created = None;
        for n in 1..=MAX_SUFFIX {
            let path = if n == 1 {
                self.cfg.dir.join(&name)
            } else {
                self.cfg
                    .dir
                    .join(name.replace(".mcap", &format!("_{n}.mcap")))
            };
            let made = McapFile::create(
                &path,
                &self.cfg.joints,
                &self.cfg.config_json,
                crate::rt::unix_ns(),
            );
            match made {
                Ok(Created::Exists) => continue,
                Ok(Created::File(f)) => created = Some(Ok((path, *f))),
                Err(e) => created = Some(Err(e)),
            }
            break;
        }
        match created {
            Some(Ok((path, f))) => {
                if self.failed_at.take().is_some() {
                    let lost = std::mem::take(&mut self.lost);
                    (self.notify)(Notice::Error(&format!(
                        "logging resumed in {}; {lost} records could not be written meanwhile",
                        path.display()
                    )));
                }
                self.files.push(path.clone());
                if let Ok(mut g) = self.current.lock() {
                    *g = Some(path);
                }
                self.file = Some(f);
            }
            Some(Err(e)) => self.fail(e),
            None => self.fail(anyhow::anyhow!(
                "{} names like {name} are taken in {}",
                MAX_SUFFIX,
                self.cfg.dir.display()
            )),
        }
    }

    fn close(&mut self) {
        if let Some(f) = self.file.take() {
            if let Err(e) = f.finish() {
                (self.notify)(Notice::Error(&format!(
                    "log file could not be finished: {e:#}"
                )));
            }
        }
        if let Ok(mut g) = self.current.lock() {
            *g = None;
        }
    }

    fn rotate_if_big(&mut self) {
        let big = self.file.as_ref().is_some_and(|f| {
            self.cfg.rotate_bytes > 0 && f.bytes_written() >= self.cfg.rotate_bytes
        });
        if big {
            self.close();
            self.open();
        }
    }

    fn fail(&mut self, e: anyhow::Error) {
        let first = self.failed_at.is_none();
        self.failed_at = Some(Instant::now());
        // Finished where it still can be (a summary fits in what a full disk frees on a delete);
        // else left for the next run's recovery, up to its last flushed chunk.
        if let Some(f) = self.file.take() {
            let _ = f.finish();
        }
        if let Ok(mut g) = self.current.lock() {
            *g = None;
        }
        let msg = format!(
            "logging stopped: {e:#}; control goes on, retrying every {} s",
            RETRY_AFTER.as_secs()
        );
        if first {
            (self.notify)(Notice::Error(&msg));
        }
    }

    /// Run `op` on the open file, if any; whether there was one.
    fn with_file(&mut self, op: impl FnOnce(&mut McapFile) -> anyhow::Result<()>) -> bool {
        let Some(f) = self.file.as_mut() else {
            return false;
        };
        if let Err(e) = op(f) {
            self.fail(e);
        }
        true
    }

    /// Encode one message, offer it to the live view and write it to the open file. Without a
    /// file (logging stopped) it is lost to the log and counted; the failure was reported.
    fn emit(
        &mut self,
        log_time: u64,
        publish_time: u64,
        encode: impl FnOnce(&mut Encoder) -> Result<Encoded<'_>, WriteError>,
    ) {
        let written = match encode(&mut self.enc) {
            Ok(msg) => {
                if let Some(live) = self.live.as_mut() {
                    live.offer(msg, log_time);
                }
                match self.file.as_mut() {
                    Some(f) => f
                        .writer()
                        .write_encoded(msg.channel, log_time, publish_time, msg.data)
                        .map(|()| true),
                    None => Ok(false),
                }
            }
            Err(e) => Err(e),
        };
        match written {
            Ok(true) => {}
            Ok(false) => {
                self.lost += 1;
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => self.fail(e.into()),
        }
    }

    fn rt_record(&mut self, r: RtRecord) {
        match r {
            RtRecord::Command { t_ns, joint, msg } => {
                self.emit(t_ns, t_ns, |e| e.command(joint.get(), &msg))
            }
            RtRecord::State { t_ns, joint, msg } => {
                self.emit(t_ns, t_ns, |e| e.state(joint.get(), &msg))
            }
            RtRecord::Stats { t_ns, stats } => {
                let msg = stats.to_msg(record::OtherCounts {
                    fast_reads: self.fast_reads.load(Ordering::Relaxed),
                    osc_rejected: self.osc_rejected,
                    osc_foreign: self.osc_foreign.load(Ordering::Relaxed),
                    log_dropped: self.dropped.load(Ordering::Relaxed),
                    live: self
                        .live
                        .as_ref()
                        .map_or(LiveCounts::default(), LiveFeed::counts),
                });
                self.emit(t_ns, t_ns, |e| e.stats(&msg));
            }
            RtRecord::Event { t_ns, event } => {
                let msg = record::event_msg(event, &self.cfg.joints);
                match (event, &msg) {
                    (RtEvent::NotePlayed { note, lateness_s }, _) => {
                        (self.notify)(Notice::NotePlayed { note, lateness_s })
                    }
                    (RtEvent::Fault { fault, .. }, EventMsg::Fault { joint, message }) => {
                        let text = match joint {
                            Some(j) => format!("{j}: {message}"),
                            None => message.clone(),
                        };
                        (self.notify)(if fault.is_error() {
                            Notice::Error(&text)
                        } else {
                            Notice::Warning(&text)
                        });
                    }
                    (RtEvent::Bus(BusState::Disconnected), _) => {
                        (self.notify)(Notice::Error("bus disconnected; retrying every 500 ms"))
                    }
                    (RtEvent::Bus(BusState::Connected), _) => {
                        let text = format!(
                            "bus connected: {} servos, model MX-64(2.0) ({})",
                            self.cfg.joints.len(),
                            dynamixel::table::MX64_MODEL
                        );
                        (self.notify)(Notice::Info(&text));
                    }
                    (RtEvent::Bus(s @ BusState::StoppedWithoutBus), _) => {
                        (self.notify)(Notice::Info(s.name()))
                    }
                    _ => {}
                }
                let publish = match event {
                    RtEvent::NoteScheduled { due_unix_ns, .. } => due_unix_ns,
                    _ => t_ns,
                };
                self.emit(t_ns, publish, |e| e.event(&msg));
            }
        }
    }

    fn record(&mut self, r: Record) {
        match r {
            Record::OscIn {
                t_ns,
                publish_ns,
                msg,
            } => {
                if !msg.accepted {
                    self.osc_rejected += 1;
                }
                self.emit(t_ns, publish_ns, |e| e.osc_in(&msg))
            }
            Record::Event { t_ns, msg } => self.emit(t_ns, t_ns, |e| e.event(&msg)),
            Record::Link { t_ns, joint, angle } => {
                self.emit(t_ns, t_ns, |e| e.link(joint, &LinkMsg { angle }))
            }
            Record::Log { t_ns, msg } => self.emit(t_ns, t_ns, |e| e.log(&msg)),
            Record::Contact { t_ns, msg } => self.emit(t_ns, t_ns, |e| e.sim_contact(&msg)),
        }
    }
}

/// Recover the crashed logs of `dir` on a thread of its own (a long file takes a while, and the
/// logger must keep up meanwhile), saying what it did. The thread is not joined: a daemon that
/// stops mid-recovery leaves the crashed file as it was (the recovery renames only a complete
/// file), and the next start does it again. `own` is this daemon's file, which it holds itself
/// and so does not mention.
fn spawn_recovery(dir: PathBuf, own: Option<PathBuf>) -> std::io::Result<()> {
    std::thread::Builder::new()
        .name("thirdarm-recover".into())
        .spawn(move || {
            let results = match thirdarm_log::recover::recover_dir(&dir) {
                Ok(r) => r,
                // The logger has reported an unusable directory already.
                Err(_) => return,
            };
            for (path, result) in results {
                if own.as_deref() != Some(path.as_path()) {
                    report_recovery(&path, result);
                }
            }
        })?;
    Ok(())
}

/// Say what the recovery of one file did; complete and empty files go unmentioned.
fn report_recovery(path: &std::path::Path, result: Result<Outcome, RecoverError>) {
    match result {
        Ok(Outcome::Recovered(r)) => tracing::warn!(
            "recovered the crashed log {}: {} messages of its complete chunks, {} bytes of its \
             open chunk lost; the original is kept as {}",
            path.display(),
            r.messages,
            r.bytes_lost,
            r.crashed.as_deref().unwrap_or(path).display()
        ),
        Ok(Outcome::InUse) => tracing::info!(
            "left the log {} alone: a running thirdarm writes it",
            path.display()
        ),
        Ok(Outcome::Complete | Outcome::Empty) => {}
        Err(e) => tracing::warn!("cannot recover the crashed log {}: {e}", path.display()),
    }
}

/// What the logger leaves when it finishes.
#[derive(Debug, Clone, Default)]
pub struct LogOutcome {
    /// The files written, in order.
    pub files: Vec<PathBuf>,
    /// CPU time the logger thread used, s.
    pub cpu_s: f64,
}

/// CPU time of the calling thread, s.
fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid out pointer; the clock exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// `20261214T153000Z`: the run's start in UTC, for file names that sort by time.
fn file_stamp() -> String {
    let s = humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string();
    s.replace(['-', ':'], "")
}
