//! How a subcommand fails, and the exit code and message each failure gives: the leaf every
//! subcommand and the command line share.

use std::process::ExitCode;

/// How a subcommand failed, which decides the exit code.
#[derive(Debug)]
pub enum CmdError {
    /// The user's input is invalid (a value out of range, a bad file): exit 2.
    Invalid(String),
    /// A diagnostic that already says where, compiler style (`file:line:col: message`):
    /// printed as it is, exit 2.
    Diagnostic(String),
    /// The job itself failed (I/O, hardware): exit 1.
    Failed(anyhow::Error),
}

impl From<anyhow::Error> for CmdError {
    fn from(e: anyhow::Error) -> Self {
        CmdError::Failed(e)
    }
}

impl From<std::io::Error> for CmdError {
    fn from(e: std::io::Error) -> Self {
        CmdError::Failed(e.into())
    }
}

/// What every subcommand returns.
pub type CmdResult = Result<(), CmdError>;

impl CmdError {
    /// Print the failure on stderr and give its exit code: 2 for the user's input, 1 for the job.
    pub fn report(self) -> ExitCode {
        match self {
            CmdError::Invalid(msg) => {
                eprintln!("error: {msg}");
                ExitCode::from(2)
            }
            CmdError::Diagnostic(msg) => {
                eprintln!("{msg}");
                ExitCode::from(2)
            }
            CmdError::Failed(e) => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        }
    }
}
