//! `thirdarm check-config FILE`: validate a configuration without starting anything.
//!
//! Exit 0 with a short summary on stdout, or exit 2 with `file:line:col: message` on stderr, so
//! that editors and CI can jump to the offending value.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::outcome::{CmdError, CmdResult};
use dynamixel::instruction::ReadKind;
use thirdarm_daemon::config::{BusLoad, BusPort, Config, ConfigError, FastSyncRead};

/// Arguments of `thirdarm check-config`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The TOML configuration file to validate.
    pub file: PathBuf,
}

/// Validate a configuration file.
pub fn run(args: Args) -> CmdResult {
    match check(&args) {
        Ok(summary) => {
            print!("{summary}");
            Ok(())
        }
        Err(e) => Err(CmdError::Diagnostic(e.to_string())),
    }
}

/// Load and validate the file; on success, a summary of what it configures.
pub fn check(args: &Args) -> Result<String, ConfigError> {
    Config::load(&args.file).map(|cfg| summary(&args.file.display().to_string(), &cfg))
}

/// A few lines saying what a valid config sets up.
fn summary(origin: &str, cfg: &Config) -> String {
    let port = match &cfg.bus.port {
        BusPort::Sim => "the simulated bus".to_owned(),
        BusPort::Device(p) => p.display().to_string(),
    };
    let b = cfg.bus_load().budget();
    let mut s = format!("{origin}: ok\n");
    let _ = writeln!(
        s,
        "bus: {port} at {} baud; {:.0} us of the {:.0} us tick used on average (limit {:.0} us); \
         the state read in {} group{}, each seen {:.0} us after its request ({:.0} us apart)",
        cfg.bus.baud,
        b.mean_us,
        b.tick_us,
        b.allowed_us,
        b.read_groups,
        if b.read_groups == 1 { "" } else { "s" },
        b.round_trip_us,
        b.read_interval_us
    );
    let _ = match cfg.bus.fast_sync_read {
        FastSyncRead::Auto => {
            let fast = BusLoad {
                state_read: ReadKind::Fast,
                ..cfg.bus_load()
            }
            .budget();
            writeln!(
                s,
                "state read: by fast sync read where every servo answers it (bus.fast_sync_read \
                 = \"auto\"): {:.0} us of bus time a cycle instead of {:.0} us, {:.0} us of the \
                 tick used on average",
                fast.read_us, b.read_us, fast.mean_us
            )
        }
        FastSyncRead::Off => writeln!(s, "state read: by sync read (bus.fast_sync_read = \"off\")"),
    };
    let _ = writeln!(
        s,
        "loop: {} Hz, state {} Hz; osc: {} -> {}",
        cfg.control_loop.rate_hz, cfg.control_loop.state_hz, cfg.osc.listen, cfg.osc.reply
    );
    let _ = match cfg.foxglove.listen {
        Some(addr) => {
            let d = &cfg.foxglove.decimate;
            let hz = |n: u32, rate: u32| f64::from(rate) / f64::from(n);
            writeln!(
                s,
                "live view: ws://{addr} for Foxglove, from {}; commands {:.0} Hz, states {:.0} Hz, \
                 link angles 1 in {}",
                cfg.foxglove
                    .allow
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", "),
                hz(d.command, cfg.control_loop.rate_hz),
                hz(d.state, cfg.control_loop.state_hz),
                d.link
            )
        }
        None => writeln!(
            s,
            "live view: off (foxglove.listen, or run --foxglove ADDR)"
        ),
    };
    for j in &cfg.joints {
        let shaper = match &j.shaper {
            Some(sh) => format!(
                "{} wn {} rad/s zeta {}{}",
                sh.kind,
                sh.wn,
                sh.zeta,
                if sh.enabled { "" } else { " (off)" }
            ),
            None => "unshaped".to_owned(),
        };
        let _ = writeln!(
            s,
            "joint {} (id {}): [{}, {}] rad, {} rad/s, {}",
            j.name, j.id, j.min, j.max, j.max_velocity, shaper
        );
    }
    let notes: Vec<String> = cfg.notes.iter().map(|n| n.note.to_string()).collect();
    let _ = writeln!(
        s,
        "notes: {}",
        if notes.is_empty() {
            "none".into()
        } else {
            notes.join(", ")
        }
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_names_every_joint_and_the_budget() {
        let s = summary("sim", &Config::builtin_sim());
        assert!(s.starts_with("sim: ok\n"), "{s}");
        for name in [
            "shoulder (id 1)",
            "elbow (id 2)",
            "wrist (id 3)",
            "stick (id 4)",
            "zvd wn 9.62",
        ] {
            assert!(s.contains(name), "{name} missing: {s}");
        }
        assert!(s.contains("notes: 38, 42, 46, 49, 51"), "{s}");
        assert!(s.contains("us of the 1000 us tick"), "{s}");
        // The state read of four servos at 4 Mbaud (docs/design.md, *Fast sync reads*).
        assert!(
            s.contains("fast sync read where every servo answers it (bus.fast_sync_read = \"auto\"): 365 us of bus time a cycle instead of 565 us"),
            "{s}"
        );
    }

    #[test]
    fn the_hardware_configs_state_read_is_shorter_by_fast_sync_read() {
        // config/thirdarm.toml at 2 Mbaud, 2 groups of 2 (docs/design.md, *Fast sync reads*).
        let file =
            std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/thirdarm.toml"));
        let s = summary("hw", &Config::load(file).unwrap());
        assert!(s.contains("in 2 groups"), "{s}");
        assert!(
            s.contains("840 us of bus time a cycle instead of 1000 us"),
            "{s}"
        );
    }

    #[test]
    fn fast_sync_reads_off_are_said() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.toml");
        let text = include_str!("../../crates/daemon/src/config/builtin_sim.toml").replacen(
            "[bus]\n",
            "[bus]\nfast_sync_read = \"off\"\n",
            1,
        );
        std::fs::write(&file, text).unwrap();
        let s = check(&Args { file }).unwrap();
        assert!(
            s.contains("state read: by sync read (bus.fast_sync_read = \"off\")"),
            "{s}"
        );
        std::fs::write(
            dir.path().join("b.toml"),
            "[bus]\nport = \"sim\"\nfast_sync_read = \"always\"\n",
        )
        .unwrap();
        let e = check(&Args {
            file: dir.path().join("b.toml"),
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("bus.fast_sync_read = \"always\" is not \"auto\" or \"off\""),
            "{e}"
        );
    }

    #[test]
    fn check_reports_the_file_position() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.toml");
        std::fs::write(&file, "[bus]\nport = \"sim\"\nbogus = 1\n").unwrap();
        let e = check(&Args { file: file.clone() }).unwrap_err();
        assert_eq!(
            e.to_string().split(": ").next().unwrap(),
            format!("{}:3:1", file.display())
        );
    }
}
