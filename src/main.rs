//! The `thirdarm` binary: the command line over the daemon library (`thirdarm_daemon`).
//!
//! - [`cli`]: the subcommands and their dispatch.
//! - [`cmd`]: one module per subcommand.
//! - [`outcome`]: how a subcommand fails and the exit code that follows.
//! - [`plot`]: the SVG charts of the `shaper` and `ident` reports.
//!
//! Argument parsing, plotting and progress bars live here, so the daemon library links none of
//! them.

mod cli;
mod cmd;
mod outcome;
mod plot;

fn main() -> std::process::ExitCode {
    cli::main()
}
