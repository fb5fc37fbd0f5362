//! `thirdarm ident calibrate`: the identification routine for a pose schedule. It drives a
//! running daemon over OSC (or, with `--sim`, one it starts on the simulated arm): shaping off, and
//! at each of a set of elbow poses a shoulder step out and back, each left to ring; then shaping on
//! and home. The daemon logs it as usual, and the log is fitted by `ident schedule`.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use rosc::{OscMessage, OscPacket, OscType};

use crate::outcome::CmdError;

/// Arguments of `thirdarm ident calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The running daemon's OSC address (its osc.listen).
    #[arg(
        long,
        value_name = "ADDR",
        default_value = "127.0.0.1:7400",
        conflicts_with = "sim"
    )]
    daemon: SocketAddr,
    /// Start `thirdarm run --sim` for the routine (rehearsal and tests) instead of driving a
    /// running daemon.
    #[arg(long)]
    sim: bool,
    /// With --sim: the configuration of the simulated run (default: the built-in 3rdArm).
    #[arg(long, value_name = "FILE", requires = "sim")]
    config: Option<PathBuf>,
    /// Where the daemon writes its logs (its log.dir); the newest file there is fitted. With
    /// --sim: where the simulated run's log goes.
    #[arg(long, value_name = "DIR", default_value = "logs")]
    log_dir: PathBuf,
    /// The joint on the mount.
    #[arg(long, value_name = "NAME", default_value = "shoulder")]
    joint: String,
    /// The joint whose angle changes the mount's mode.
    #[arg(long, value_name = "NAME", default_value = "elbow")]
    follows: String,
    /// The followed joint's angles to identify at (rad), comma-separated.
    #[arg(
        long,
        value_name = "RAD,...",
        value_delimiter = ',',
        allow_hyphen_values = true,
        default_value = "-1.2,-0.6,0,0.6,1.2"
    )]
    poses: Vec<f64>,
    /// The step of the mount's joint at each pose (rad): out and back, each left to ring.
    #[arg(long, value_name = "RAD", default_value_t = 0.6)]
    step: f64,
    /// How long each step is left to ring (s).
    #[arg(long, value_name = "S", default_value_t = 4.0)]
    ring: f64,
    /// Print the fit as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// A daemon started for the routine with `--sim`, stopped (and its log finished) on drop.
struct SimRun {
    child: Child,
}

impl SimRun {
    /// `thirdarm run --sim`, logging into `log_dir`; returns once it listens, with its address.
    fn start(log_dir: &Path, config: Option<&Path>) -> Result<(SimRun, SocketAddr), CmdError> {
        let exe = std::env::current_exe().map_err(|e| CmdError::Failed(e.into()))?;
        let mut cmd = Command::new(exe);
        cmd.args(["run", "--sim", "--listen", "127.0.0.1:0", "--log-dir"])
            .arg(log_dir);
        if let Some(c) = config {
            cmd.arg("--config").arg(c);
        }
        let mut child = cmd
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                CmdError::Failed(anyhow::anyhow!("cannot start thirdarm run --sim: {e}"))
            })?;
        let stderr = child.stderr.take().expect("piped");
        let mut lines = BufReader::new(stderr).lines();
        let addr = loop {
            let Some(Ok(line)) = lines.next() else {
                return Err(CmdError::Failed(anyhow::anyhow!(
                    "thirdarm run --sim ended before it listened"
                )));
            };
            if let Some(rest) = line.split("thirdarm running: OSC on ").nth(1) {
                let addr = rest.split(' ').next().unwrap_or_default();
                break addr.parse().map_err(|e| {
                    CmdError::Failed(anyhow::anyhow!("unreadable address {addr}: {e}"))
                })?;
            }
        };
        // Keep reading its console so that it never blocks on a full pipe.
        std::thread::spawn(move || lines.for_each(drop));
        Ok((SimRun { child }, addr))
    }

    /// SIGTERM, and wait for the finished log.
    fn stop(mut self) {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
        let _ = self.child.wait();
    }
}

impl Drop for SimRun {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn send(
    socket: &UdpSocket,
    to: SocketAddr,
    addr: &str,
    args: Vec<OscType>,
) -> Result<(), CmdError> {
    let bytes = rosc::encoder::encode(&OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    }))
    .map_err(|e| CmdError::Failed(anyhow::anyhow!("{e}")))?;
    socket
        .send_to(&bytes, to)
        .map_err(|e| CmdError::Failed(anyhow::anyhow!("cannot send to {to}: {e}")))?;
    Ok(())
}

/// Run the routine; the log it was recorded in.
pub fn run(a: &CalibrateArgs) -> Result<PathBuf, CmdError> {
    if !(a.step.is_finite() && a.step != 0.0 && a.ring > 0.5 && !a.poses.is_empty()) {
        return Err(CmdError::Invalid(format!(
            "--step {} --ring {} --poses {:?}: give a non-zero step, at least 0.5 s of ringing and one pose",
            a.step, a.ring, a.poses
        )));
    }
    let (sim, daemon) = if a.sim {
        let (s, addr) = SimRun::start(&a.log_dir, a.config.as_deref())?;
        (Some(s), addr)
    } else {
        (None, a.daemon)
    };
    let socket = UdpSocket::bind("0.0.0.0:0").map_err(|e| CmdError::Failed(e.into()))?;
    let wait = |s: f64| std::thread::sleep(Duration::from_secs_f64(s));
    let joint = format!("/arm/{}/angle", a.joint);
    let follows = format!("/arm/{}/angle", a.follows);
    send(
        &socket,
        daemon,
        "/arm/condition",
        vec![OscType::String("calibrate".into())],
    )?;
    send(
        &socket,
        daemon,
        &format!("/arm/{}/shaper/enable", a.joint),
        vec![OscType::Int(0)],
    )?;
    send(&socket, daemon, &joint, vec![OscType::Float(0.0)])?;
    wait(1.5);
    for (i, &q) in a.poses.iter().enumerate() {
        eprintln!(
            "pose {}/{}: {} at {q} rad, {} stepped {} rad out and back",
            i + 1,
            a.poses.len(),
            a.follows,
            a.joint,
            a.step
        );
        send(&socket, daemon, &follows, vec![OscType::Float(q as f32)])?;
        wait(1.5);
        send(&socket, daemon, &joint, vec![OscType::Float(a.step as f32)])?;
        wait(a.ring);
        send(&socket, daemon, &joint, vec![OscType::Float(0.0)])?;
        wait(a.ring);
    }
    send(
        &socket,
        daemon,
        &format!("/arm/{}/shaper/enable", a.joint),
        vec![OscType::Int(1)],
    )?;
    send(&socket, daemon, "/arm/home", vec![])?;
    match sim {
        Some(s) => {
            s.stop();
            crate::cmd::daemon_link::newest_log(&a.log_dir)
        }
        // The running daemon's log holds everything up to its last flush (log.flush_ms).
        None => crate::cmd::daemon_link::flushed_log(&a.log_dir),
    }
}

impl CalibrateArgs {
    /// The joint on the mount and the joint it follows.
    pub fn joints(&self) -> (&str, &str) {
        (&self.joint, &self.follows)
    }

    /// Whether to print JSON.
    pub fn json(&self) -> bool {
        self.json
    }
}
