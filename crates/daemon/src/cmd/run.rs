//! `thirdarm run` and `thirdarm check-config`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Arguments of `thirdarm check-config`.
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {}

/// Run the daemon.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm run` is not available in this build yet".into()))
}

/// Validate a configuration file.
pub fn check_config(_args: CheckConfigArgs) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm check-config` is not available in this build yet".into()))
}
