//! `thirdarm log recover FILE`: rewrite a crashed run's log (no summary, an open chunk) into a
//! complete MCAP file in place, so that readers other than thirdarm's open it (the work is done by
//! `thirdarm_log::recover`; the daemon does the same at start for its log directory).

use std::path::PathBuf;

use thirdarm_log::{recover_file, Outcome, RecoverError};

use crate::outcome::{CmdError, CmdResult};

/// Arguments of `thirdarm log`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Rewrite a crashed log into a complete MCAP file (every message of every complete chunk,
    /// with summary and indexes); the original bytes are kept as FILE.crashed.
    Recover {
        /// The log file (`*.mcap`).
        file: PathBuf,
    },
}

/// Run `thirdarm log`.
pub fn run(args: Args) -> CmdResult {
    match args.command {
        Command::Recover { file } => recover(&file),
    }
}

fn recover(file: &std::path::Path) -> CmdResult {
    let shown = file.display();
    match recover_file(file) {
        Ok(Outcome::Recovered(r)) => {
            println!(
                "{shown}: recovered {} messages; {} bytes of the open chunk lost{}",
                r.messages,
                r.bytes_lost,
                r.cut.map(|c| format!(" ({c})")).unwrap_or_default()
            );
            if let Some(c) = r.crashed {
                println!("original kept as {}", c.display());
            }
            Ok(())
        }
        Ok(Outcome::Complete) => {
            println!("{shown}: already complete; left alone");
            Ok(())
        }
        Ok(Outcome::InUse) => Err(CmdError::Failed(anyhow::anyhow!(
            "{shown} is being written by a running thirdarm; left alone"
        ))),
        Ok(Outcome::Empty) => Err(CmdError::Invalid(format!(
            "{shown}: no complete chunk to recover; left alone"
        ))),
        Err(e @ RecoverError::NotMcap(_)) => Err(CmdError::Invalid(format!("{shown}: {e}"))),
        Err(e) => Err(CmdError::Failed(
            anyhow::Error::new(e).context(format!("cannot recover {shown}; it is left as it was")),
        )),
    }
}
