//! How long the supervisor waits before acting by itself: the periods of its timers, in one
//! place, so that the faults that promise a retry and the supervisor that keeps it agree.

/// Interval between attempts to open the port while it is absent or lost, ms.
pub const RETRY_MS: u64 = 500;
/// Longest the exit move to the rest pose may take before torque goes off anyway, ns.
pub const EXIT_TIMEOUT_NS: u64 = 10_000_000_000;
/// While connecting, what it waits for is said this often (ms): often enough that a console
/// shows it is alive and why, rarely enough to read.
pub const SAY_WAITING_MS: u64 = 1000;
