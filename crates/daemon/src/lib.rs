//! The thirdarm daemon and its command-line tools.

pub mod cli;
pub mod cmd;
