//! The thirdarm daemon and its command-line tools.
//!
//! - [`config`]: the TOML configuration, validated.
//! - [`osc`] and [`command`]: what the music software sends, decoded into typed commands.
//! - [`control`]: the deterministic control core and the real-time thread that runs it.
//! - [`logger`]: everything to MCAP.
//! - [`simarm`]: the simulated arm of `--sim`.
//! - [`daemon`]: all of it assembled; [`cli`] and [`cmd`]: the `thirdarm` command line.

pub mod cli;
pub mod cmd;
pub mod command;
pub mod config;
pub mod control;
pub mod daemon;
pub mod logger;
pub mod loopstats;
pub mod osc;
pub mod plot;
pub mod rt;
pub mod simarm;
pub mod telemetry;
