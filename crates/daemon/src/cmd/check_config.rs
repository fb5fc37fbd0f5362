//! `thirdarm check-config`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm check-config`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Validate a configuration file.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm check-config` is not available in this build yet".into()))
}
