//! The `thirdarm` binary: everything lives in `crates/daemon`; this is its entry point.

fn main() -> std::process::ExitCode {
    thirdarm_daemon::cli::main()
}
