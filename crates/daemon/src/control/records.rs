//! The supervisor's reports and the loop's statistics as the logger's records: the one place the
//! control thread meets the log's message types.

use thirdarm_log::{CommandMsg, StateMsg};

use super::supervisor::Report;
use crate::logger::record::{LoopStats, RtRecord};
use crate::loopstats::{JitterSummary, RunReport};

/// The record of a report made at Unix time `t_ns`.
pub fn record(t_ns: u64, report: Report) -> RtRecord {
    match report {
        Report::Event(event) => RtRecord::Event { t_ns, event },
        Report::Command {
            joint,
            output,
            goal,
        } => RtRecord::Command {
            t_ns,
            joint,
            msg: CommandMsg {
                reference: output.reference,
                shaped: output.shaped,
                goal,
            },
        },
        Report::State {
            joint,
            reading: s,
            hardware_error,
        } => RtRecord::State {
            t_ns,
            joint,
            msg: StateMsg {
                position: s.position,
                velocity: s.velocity,
                current: s.current,
                voltage: s.voltage,
                temperature: s.temperature,
                hardware_error,
            },
        },
    }
}

/// The loop's counters so far (ticks, late ticks, overruns, the longest catch-up; bus errors,
/// timeouts, simulator stalls) and the last second's jitter, as the `/stats` record at `t_ns`.
pub fn stats(
    t_ns: u64,
    run: &RunReport,
    jitter: &JitterSummary,
    (bus_errors, timeouts, sim_stalls): (u64, u64, u64),
) -> RtRecord {
    let stats = LoopStats {
        ticks: run.ticks,
        late_ticks: run.late_ticks,
        catch_up_max_ms: run.catch_up_max_ns as f64 * 1e-6,
        overruns: run.overruns,
        jitter_p50_us: jitter.p50_us,
        jitter_p99_us: jitter.p99_us,
        jitter_max_us: jitter.max_us,
        bus_errors,
        timeouts,
        sim_stalls,
    };
    RtRecord::Stats { t_ns, stats }
}
