//! `thirdarm dxl`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm dxl`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `thirdarm dxl`.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm dxl` is not available in this build yet".into()))
}
