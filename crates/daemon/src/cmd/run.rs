//! `thirdarm run`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run the daemon.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm run` is not available in this build yet".into()))
}
