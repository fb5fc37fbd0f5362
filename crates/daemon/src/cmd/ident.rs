//! `thirdarm ident`.

use crate::cli::{CmdError, CmdResult};

/// Arguments of `thirdarm ident`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Run `thirdarm ident`.
pub fn run(_args: Args) -> CmdResult {
    Err(CmdError::Invalid("`thirdarm ident` is not available in this build yet".into()))
}
