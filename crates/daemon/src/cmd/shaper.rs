//! `thirdarm shaper`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm shaper`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `thirdarm shaper`.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm shaper` is not available in this build yet".into()))
}
