//! `thirdarm sim`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm sim`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `thirdarm sim`.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm sim` is not available in this build yet".into()))
}
