//! `thirdarm run`: the daemon, on hardware or on the simulated arm, until SIGTERM/SIGINT.
//!
//! Under systemd (`Type=notify`) it reports readiness once the control loop ticks, and feeds the
//! watchdog only while ticks advance, so a stalled loop gets the service restarted.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::outcome::{CmdError, CmdResult};
use thirdarm_daemon::config::{Config, Override};
use thirdarm_daemon::daemon::{Daemon, Finished, Options};

/// Arguments of `thirdarm run`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    thirdarm run --sim                      simulated 3rdArm, built-in config, OSC on 127.0.0.1:7400\n  \
    thirdarm run --config /etc/thirdarm/thirdarm.toml\n\n\
    Send it OSC, e.g. `oscsend localhost 7400 /arm/shoulder/angle f 1.0`. SIGINT/SIGTERM moves the\n\
    arm to its rest pose, switches torque off (safety.torque_off_on_exit) and finishes the MCAP log;\n\
    while the servos are not connected (no port, connecting) it stops at once, without a rest move.")]
pub struct Args {
    /// Configuration file (TOML). Required on hardware; with --sim the built-in 3rdArm config
    /// (4 joints, ZVD on the shoulder) is used when omitted.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Run on the simulated arm: MX-64(2.0) servos on a pseudo-terminal, reached through the same
    /// serial code as hardware, the shoulder on an elastic mount (sim.mount_wn, sim.mount_zeta).
    #[arg(long)]
    sim: bool,
    /// With --sim: where to put the simulator's pty link (default: a temporary path).
    #[arg(long, value_name = "PATH", requires = "sim")]
    sim_link: Option<PathBuf>,
    /// Override log.dir: where the MCAP files go.
    #[arg(long, value_name = "DIR")]
    log_dir: Option<String>,
    /// Override osc.listen (e.g. 127.0.0.1:0 for any free port; the address is printed).
    #[arg(long, value_name = "ADDR")]
    listen: Option<SocketAddr>,
    /// Override osc.reply: where errors, played notes and telemetry go.
    #[arg(long, value_name = "ADDR")]
    reply: Option<SocketAddr>,
    /// Override osc.allow: the hosts that may send OSC, as addresses or CIDR ranges,
    /// comma-separated (e.g. 192.168.1.20,10.0.0.0/24). Needed to --listen on a network address.
    #[arg(long, value_name = "HOSTS", value_delimiter = ',')]
    allow: Option<Vec<String>>,
    /// Override foxglove.listen: serve the live view for Foxglove here (open
    /// `ws://ADDR` in Foxglove's "Open connection"; port 0 picks a free one, printed). Hosts
    /// other than this one need foxglove.allow in the config.
    #[arg(long, value_name = "ADDR")]
    foxglove: Option<SocketAddr>,
    /// Stop by itself after this many seconds (measurements, demos).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Do not ask for SCHED_FIFO / locked memory.
    #[arg(long)]
    no_realtime: bool,
    /// At exit, write the loop-statistics report (ticks, overruns, jitter) as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    report_json: Option<PathBuf>,
}

impl Args {
    /// The options that override the configuration's values, each named by its flag: they are
    /// validated together with the file, so a flag cannot make a configuration the file could
    /// not.
    fn overrides(&self) -> Vec<Override> {
        let mut o = Vec::new();
        if let Some(d) = &self.log_dir {
            o.push(Override::new("--log-dir", "log.dir", d.as_str()));
        }
        if let Some(a) = self.listen {
            o.push(Override::new("--listen", "osc.listen", a.to_string()));
        }
        if let Some(a) = self.reply {
            o.push(Override::new("--reply", "osc.reply", a.to_string()));
        }
        if let Some(a) = self.foxglove {
            o.push(Override::new(
                "--foxglove",
                "foxglove.listen",
                a.to_string(),
            ));
        }
        if let Some(hosts) = &self.allow {
            o.push(Override::new("--allow", "osc.allow", hosts.clone()));
        }
        o
    }
}

/// Run the daemon.
pub fn run(args: Args) -> CmdResult {
    let overrides = args.overrides();
    let cfg = match &args.config {
        Some(path) => Config::load_with(path, &overrides),
        None if args.sim => Config::builtin_sim_with(&overrides),
        None => return Err(CmdError::Invalid(
            "no configuration: give --config FILE (see config/thirdarm.toml), or --sim for the \
                 simulated arm"
                .into(),
        )),
    }
    .map_err(|e| CmdError::Diagnostic(e.to_string()))?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(CmdError::Invalid(format!(
                "--duration {d} is not a positive number of seconds"
            )));
        }
    }
    thirdarm_daemon::logger::tracing_layer::install();

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let daemon = Daemon::start(
        cfg,
        Options {
            sim_link: args.sim_link,
            sim: args.sim,
            no_realtime: args.no_realtime,
        },
    )?;
    let allow = &daemon.config().osc.allow;
    tracing::info!(
        "thirdarm running: OSC on {} from {}, replies to {}, log {}",
        daemon.osc_addr().map_or("-".into(), |a| a.to_string()),
        allow
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        daemon.config().osc.reply,
        daemon
            .log_file()
            .map_or("(not logging)".into(), |p| p.display().to_string()),
    );
    if let Some(addr) = daemon.live_addr() {
        tracing::info!(
            "live view for Foxglove on ws://{addr} from {} (Open connection > Foxglove WebSocket)",
            daemon
                .config()
                .foxglove
                .allow
                .iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let finished = supervise(daemon, &stop, args.duration.map(Duration::from_secs_f64));
    report(&finished, args.report_json.as_deref())?;
    Ok(())
}

/// Wait for a signal or the duration while feeding systemd; then shut down.
fn supervise(daemon: Daemon, stop: &AtomicBool, duration: Option<Duration>) -> Finished {
    let started = Instant::now();
    let watchdog = systemd_watchdog();
    let mut ready = false;
    let mut last_ticks = 0;
    let mut last_feed = Instant::now();
    while !stop.load(Ordering::Relaxed)
        && !daemon.control_finished()
        && duration.is_none_or(|d| started.elapsed() < d)
    {
        std::thread::sleep(Duration::from_millis(50));
        let ticks = daemon.ticks();
        if !ready && ticks > 0 {
            ready = true;
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
        }
        if let Some(every) = watchdog {
            if ticks > last_ticks && last_feed.elapsed() >= every {
                let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
                last_feed = Instant::now();
            }
        }
        last_ticks = ticks;
    }
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
    if daemon.driving() {
        tracing::info!("stopping: moving to the rest pose, then finishing the log");
    } else {
        tracing::info!(
            "stopping: the servos are not connected, so no rest move; finishing the log"
        );
    }
    let finished = daemon.shutdown();
    tracing::info!("stopped");
    finished
}

/// Half the systemd watchdog period, when the service has one.
fn systemd_watchdog() -> Option<Duration> {
    let mut usec = 0;
    if sd_notify::watchdog_enabled(false, &mut usec) {
        Some(Duration::from_micros(usec / 2))
    } else {
        None
    }
}

/// `part` of `whole` in percent (0 of nothing).
fn percent(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

fn report(f: &Finished, json: Option<&std::path::Path>) -> anyhow::Result<()> {
    let r = &f.report;
    let j = &r.jitter;
    eprintln!(
        "loop: {} ticks in {:.1} s, {} late ({:.2} %, longest catch-up {:.1} ms), {} overruns ({:.2} %); \
         wake-up jitter p50 {:.0} us, p99 {:.0} us, p99.9 {:.0} us, max {:.0} us; \
         bus errors {}, timeouts {}; OSC received {}, rejected {}, dropped from outside osc.allow {}; logger CPU {:.1} % of a core, {} records dropped",
        r.ticks,
        f.ran_for.as_secs_f64(),
        r.late_ticks,
        percent(r.late_ticks, r.ticks),
        r.catch_up_max_ns as f64 * 1e-6,
        r.overruns,
        percent(r.overruns, r.ticks),
        j.p50_us,
        j.p99_us,
        j.p999_us,
        j.max_us,
        r.bus_errors,
        r.timeouts,
        f.osc.received,
        f.osc.rejected,
        f.osc.foreign,
        100.0 * f.logger_cpu_s / f.ran_for.as_secs_f64().max(1e-9),
        f.log_dropped
    );
    let l = &r.command_latency;
    if l.count > 0 {
        eprintln!(
            "OSC in -> sync write out: {} commands, p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            l.count, l.p50_us, l.p99_us, l.max_us
        );
    }
    for p in &f.logs {
        eprintln!("log: {}", p.display());
    }
    if let Some(path) = json {
        let v = serde_json::json!({
            "ticks": r.ticks,
            "seconds": f.ran_for.as_secs_f64(),
            "late_ticks": r.late_ticks,
            "catch_up_max_ms": r.catch_up_max_ns as f64 * 1e-6,
            "overruns": r.overruns,
            "jitter_p50_us": j.p50_us,
            "jitter_p99_us": j.p99_us,
            "jitter_p999_us": j.p999_us,
            "jitter_max_us": j.max_us,
            "bus_errors": r.bus_errors,
            "timeouts": r.timeouts,
            "osc_received": f.osc.received,
            "osc_rejected": f.osc.rejected,
            "osc_foreign": f.osc.foreign,
            "logger_cpu_s": f.logger_cpu_s,
            "log_dropped": f.log_dropped,
            "latency_count": l.count,
            "latency_p50_us": l.p50_us,
            "latency_p99_us": l.p99_us,
            "latency_max_us": l.max_us,
            "logs": f.logs,
        });
        std::fs::write(path, serde_json::to_string_pretty(&v)?)?;
    }
    Ok(())
}
