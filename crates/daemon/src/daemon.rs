//! The daemon assembled: the reply socket, the live view (with `foxglove.listen`), logger,
//! (simulated) bus, control thread, OSC server, in that order, and taken down in reverse. The reply socket comes first so that there is one way
//! out to the music software from the start: the logger and the OSC server each hold a clone of
//! the one [`Replier`], and the control thread none (it reports through the logger's queue). `thirdarm run` is this plus signals and systemd; tests start it in
//! process.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::command::{Command, Timed};
use crate::config::{BusPort, Config, JointIndex};
use crate::control::core::ControlCore;
use crate::control::dxl_link::DxlLink;
use crate::control::io_thread::IoLink;
use crate::control::schedule::ClockOffset;
use crate::control::supervisor::{Supervisor, SupervisorParams};
use crate::control::thread::{ControlLoop, LoopShared};
use crate::live::{self, LiveView};
use crate::logger::{Logger, LoggerConfig, Notice};
use crate::loopstats::RunReport;
use crate::osc::{self, OscHandle, Replier};
use crate::rt::{BUS_PRIORITY, CONTROL_PRIORITY};
#[cfg(feature = "sim")]
use crate::simarm::{SimArm, Simulated};
use crate::telemetry::Telemetry;

/// Capacity of the OSC -> control command queue.
pub const COMMAND_QUEUE: usize = 1024;
/// Capacity of the control -> logger record queue: over 10 s of 4 joints at 1 kHz.
pub const RECORD_QUEUE: usize = 1 << 16;

/// How to start.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Run on the simulated arm; the pty link goes here (a fresh temporary path when `None`).
    pub sim_link: Option<PathBuf>,
    /// Force the simulator even if the config names a device.
    pub sim: bool,
    /// Do not ask for SCHED_FIFO (tests on a shared machine).
    pub no_realtime: bool,
}

/// A running daemon.
pub struct Daemon {
    cfg: Arc<Config>,
    shared: Arc<LoopShared>,
    control: Option<JoinHandle<RunReport>>,
    osc: Option<OscHandle>,
    logger: Option<Logger>,
    live: Option<LiveView>,
    sim: Option<Simulated>,
    started: Instant,
}

/// What a finished run leaves.
#[derive(Debug, Clone)]
pub struct Finished {
    /// The loop's timing.
    pub report: RunReport,
    /// The MCAP files written.
    pub logs: Vec<PathBuf>,
    /// CPU time of the logger thread, s.
    pub logger_cpu_s: f64,
    /// Log records dropped because a queue to the logger was full.
    pub log_dropped: u64,
    /// How long it ran.
    pub ran_for: Duration,
    /// OSC messages received, accepted, rejected.
    pub osc: osc::OscStats,
}

impl Daemon {
    /// Start everything; returns once the control thread runs, without waiting for the servo
    /// port (the control thread opens it, retrying, and can be stopped meanwhile).
    pub fn start(cfg: Config, opts: Options) -> anyhow::Result<Daemon> {
        let cfg = Arc::new(cfg);
        let use_sim = opts.sim || cfg.bus.port == BusPort::Sim;
        let (records_tx, records_rx) = rtrb::RingBuffer::new(RECORD_QUEUE);
        let (commands_tx, commands_rx) = rtrb::RingBuffer::<Timed<Command>>::new(COMMAND_QUEUE);
        let shared = Arc::new(LoopShared::default());

        let replier = Replier::new(cfg.osc.reply)
            .with_context(|| format!("cannot open a socket to reply to {}", cfg.osc.reply))?;
        let config_json = serde_json::to_value(&*cfg)?;
        let joints: Vec<String> = cfg.joints.iter().map(|j| j.name.clone()).collect();
        let (live, feed) = match cfg.foxglove.listen {
            Some(addr) => {
                let config = serde_json::to_vec(&thirdarm_log::ConfigMsg(config_json.clone()))?;
                let (view, feed) = live::spawn(
                    &cfg.foxglove,
                    addr,
                    &thirdarm_log::Channels::new(&joints),
                    config,
                )
                .with_context(|| format!("cannot serve the live view on {addr}"))?;
                (Some(view), Some(feed))
            }
            None => (None, None),
        };
        let logger = {
            let replier = replier.clone();
            Logger::spawn(
                LoggerConfig {
                    dir: cfg.log.dir.clone(),
                    flush_ms: u64::from(cfg.log.flush_ms),
                    rotate_bytes: u64::from(cfg.log.rotate_mb) << 20,
                    joints,
                    config_json,
                },
                records_rx,
                shared.log_dropped.clone(),
                shared.fast_reads.clone(),
                feed,
                Box::new(move |notice| match notice {
                    Notice::Error(msg) => {
                        tracing::error!("{msg}");
                        replier.error(msg);
                    }
                    Notice::Warning(msg) => {
                        tracing::warn!("{msg}");
                        replier.error(msg);
                    }
                    Notice::Info(msg) => tracing::info!("{msg}"),
                    Notice::NotePlayed { note, lateness_s } => {
                        replier.note_played(note.get(), lateness_s);
                    }
                }),
            )?
        };

        crate::logger::tracing_layer::attach(Some(logger.sender()));
        let sim = match use_sim {
            true => Some(Simulated::start(
                &cfg,
                opts.sim_link.as_deref(),
                logger.sender(),
                !opts.no_realtime,
            )?),
            false => None,
        };
        let link = match (&sim, &cfg.bus.port) {
            (Some(s), _) => s.link(&cfg),
            (None, BusPort::Device(p)) => dxl_link(p.clone(), &cfg),
            (None, BusPort::Sim) => unreachable!("use_sim covers the simulated port"),
        }
        .with_fast_sync_read(cfg.bus.fast_sync_read, shared.fast_reads.clone());
        // The port's system calls are made on a thread of their own, one priority below the
        // control thread's, so that the tty layer never holds a tick.
        let bus_priority = if opts.no_realtime { 0 } else { BUS_PRIORITY };
        let link = IoLink::spawn(link, bus_priority).context("cannot start the bus thread")?;

        let telemetry = Arc::new(Telemetry::new(cfg.joints.len()));
        // The one Unix/monotonic offset: the core converts timetags with it, the supervisor
        // stamps its reports with it.
        let clock = ClockOffset::between(crate::rt::unix_ns(), crate::rt::monotonic_ns());
        let core = ControlCore::new(&cfg, clock).context("cannot design the configured shapers")?;
        // What the OSC side reads of the core, there before the first OSC message is taken.
        core.publish(&telemetry);
        let server = osc::spawn(
            &cfg,
            commands_tx,
            Arc::new(logger.sender()),
            telemetry.clone(),
            replier,
        )
        .with_context(|| format!("cannot listen for OSC on {}", cfg.osc.listen))?;

        let ids: Vec<u8> = cfg.joints.iter().map(|j| j.id).collect();
        let params = SupervisorParams::from_config(&cfg);
        let rt_priority = if opts.no_realtime {
            0
        } else {
            CONTROL_PRIORITY
        };
        let imu = sim.as_ref().map(|s| (cfg.sim.mount_joint.get(), s.imu()));
        let control = {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name("thirdarm-control".into())
                .spawn(move || {
                    let published = telemetry.clone();
                    let telemetry =
                        Box::new(move |joint: usize, _shaped: f64, position: Option<f64>| {
                            let j = JointIndex::new(joint);
                            if let Some(p) = position {
                                telemetry.set_position(j, p);
                            }
                            // The simulated mount's link angle, as an IMU would report it.
                            if let Some((mount, angle)) = &imu {
                                if *mount == joint {
                                    telemetry.set_link(j, angle());
                                }
                            }
                        });
                    ControlLoop {
                        rt_priority,
                        sup: Supervisor::new(core, &ids, params),
                        link,
                        commands: commands_rx,
                        records: records_tx,
                        shared,
                        telemetry,
                        published,
                    }
                    .run()
                })?
        };

        Ok(Daemon {
            cfg,
            shared,
            control: Some(control),
            osc: Some(server),
            logger: Some(logger),
            live,
            sim,
            started: Instant::now(),
        })
    }

    /// The effective configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Where the OSC server listens.
    pub fn osc_addr(&self) -> Option<SocketAddr> {
        self.osc.as_ref().map(|o| o.local_addr())
    }

    /// The OSC server's counters now (what `shutdown` reports at the end).
    pub fn osc_stats(&self) -> osc::OscStats {
        self.osc.as_ref().map(|o| o.stats()).unwrap_or_default()
    }

    /// Where Foxglove viewers connect (`ws://` this), with `foxglove.listen`.
    pub fn live_addr(&self) -> Option<SocketAddr> {
        self.live.as_ref().map(LiveView::local_addr)
    }

    /// The MCAP file being written.
    pub fn log_file(&self) -> Option<PathBuf> {
        self.logger.as_ref().and_then(|l| l.current_file())
    }

    /// The simulated arm, under `--sim`.
    #[cfg(feature = "sim")]
    pub fn sim(&self) -> Option<&SimArm> {
        self.sim.as_ref().map(|s| &s.arm)
    }

    /// Control ticks so far (advances while the loop runs; systemd's watchdog follows it).
    pub fn ticks(&self) -> u64 {
        self.shared.ticks.load(Ordering::Relaxed)
    }

    /// Whether the servos are being driven: connected and running, so that a stop now moves
    /// them to rest; otherwise it ends at once.
    pub fn driving(&self) -> bool {
        self.shared.driving.load(Ordering::Relaxed)
    }

    /// Whether the control thread has ended.
    pub fn control_finished(&self) -> bool {
        self.shared.finished.load(Ordering::Acquire)
    }

    /// Ask for the exit sequence (rest pose, torque off); `wait` for it.
    pub fn request_shutdown(&self) {
        self.shared.shutdown.store(true, Ordering::Relaxed);
    }

    /// Shut down: exit move, torque off, OSC off, log finished; waits for all of it.
    pub fn shutdown(mut self) -> Finished {
        self.request_shutdown();
        let report = self
            .control
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let osc = self.osc_stats();
        if let Some(o) = self.osc.take() {
            o.shutdown();
        }
        crate::logger::tracing_layer::attach(None);
        let log = self.logger.take().map(Logger::finish).unwrap_or_default();
        if let Some(l) = self.live.take() {
            l.shutdown();
        }
        if let Some(s) = self.sim.take() {
            s.shutdown();
        }
        Finished {
            report,
            logs: log.files,
            logger_cpu_s: log.cpu_s,
            log_dropped: self.shared.log_dropped.load(Ordering::Relaxed),
            ran_for: self.started.elapsed(),
            osc,
        }
    }
}

/// The link to the servo port, not opened yet (the control thread opens it).
fn dxl_link(port: PathBuf, cfg: &Config) -> DxlLink {
    DxlLink::new(port, cfg.bus.baud, cfg.bus_load().timing())
}

/// A build without the simulator (the library without its `sim` feature) cannot be asked for
/// one: the simulated arm of such a build can never exist.
#[cfg(not(feature = "sim"))]
enum Simulated {}

#[cfg(not(feature = "sim"))]
impl Simulated {
    fn start(
        _cfg: &Config,
        _at: Option<&std::path::Path>,
        _log: crate::logger::LogSender,
        _realtime: bool,
    ) -> anyhow::Result<Self> {
        anyhow::bail!(
            "this build has no simulated arm (bus.port = \"sim\" or --sim): build \
             thirdarm-daemon with its `sim` feature (the thirdarm binary does), or give bus.port \
             a serial device such as /dev/ttyUSB0"
        )
    }

    fn shutdown(self) {
        match self {}
    }

    fn link(&self, _cfg: &Config) -> DxlLink {
        match *self {}
    }

    fn imu(&self) -> Arc<dyn Fn() -> f64 + Send + Sync> {
        match *self {}
    }
}

#[cfg(all(test, not(feature = "sim")))]
mod tests {
    use super::*;
    use crate::config::Override;

    /// Built without the simulator (as `.ci/features` tests it), `bus.port = "sim"` is refused
    /// with the reason and the fix, before any OSC port is taken.
    #[test]
    fn a_build_without_the_simulator_says_so_and_names_the_fix() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Config::builtin_sim_with(&[
            Override::new("test", "log.dir", dir.path().display().to_string()),
            Override::new("test", "osc.listen", "127.0.0.1:0"),
            Override::new("test", "osc.reply", "127.0.0.1:9"),
        ])
        .unwrap();
        assert_eq!(cfg.bus.port, BusPort::Sim);
        let opts = Options {
            no_realtime: true,
            ..Options::default()
        };
        let err = format!("{:#}", Daemon::start(cfg, opts).err().unwrap());
        assert!(
            err.contains("no simulated arm") && err.contains("`sim` feature"),
            "{err}"
        );
        assert!(err.contains("/dev/ttyUSB0"), "names the other fix: {err}");
    }
}
