//! The supervisor's operations run on a link: the one loop between the sans-IO policy
//! ([`super::supervisor`]) and whatever carries its bytes ([`super::link::ServoLink`]), shared by
//! the control thread, the fake rig and the benches.

use super::link::{LinkError, ServoLink, ServoReading};
use super::supervisor::{Op, Reply, Supervisor};

/// Run the supervisor's operations of the tick at `now` on `link`, handing each outcome back,
/// with `readings` as room for the state reads (one slot per servo, kept between the ticks
/// that collect one read). `written` is called the moment a goal write has gone out: the loop
/// measures command latency up to there.
pub fn run_tick<L: ServoLink + ?Sized>(
    sup: &mut Supervisor,
    link: &mut L,
    readings: &mut [Result<ServoReading, LinkError>],
    now: u64,
    mut written: impl FnMut(),
) {
    while let Some(op) = sup.poll_tick() {
        let outcome = match op {
            Op::Open => link
                .open()
                .map(|()| Reply::Opened(link.adapter_latency_us())),
            Op::ReadStates(ids) => {
                let out = &mut readings[..ids.len()];
                match link.read_states(ids, out) {
                    Ok(()) => {
                        sup.handle_readings(now, out);
                        continue;
                    }
                    Err(e) => Err(e),
                }
            }
            Op::RequestStates(ids) => link.request_states(ids).map(|()| Reply::Done),
            Op::CollectStates(n) => {
                let out = &mut readings[..n];
                match link.collect_states(out) {
                    Ok(true) => {
                        sup.handle_readings(now, out);
                        continue;
                    }
                    Ok(false) => Ok(Reply::Pending),
                    Err(e) => Err(e),
                }
            }
            Op::ReadModel(id) => link.model_number(id).map(Reply::Model),
            Op::ReadLimits(id) => link
                .position_limits(id)
                .map(|(lo, hi)| Reply::Limits(lo, hi)),
            Op::EnsureReturnDelay { id, us } => {
                link.ensure_return_delay(id, us).map(Reply::ReturnDelay)
            }
            Op::ReadHardwareError(id) => link.read_hardware_error(id).map(Reply::HardwareError),
            Op::SetTorque { ids, on } => link.set_torque(ids, on).map(|()| Reply::Done),
            Op::SetWatchdog { ids, ms } => link.set_watchdog(ids, ms).map(|()| Reply::Done),
            Op::WriteGoals(goals) => {
                let r = link.write_goals(goals);
                if r.is_ok() {
                    written();
                }
                r.map(|()| Reply::Done)
            }
        };
        match outcome {
            Ok(reply) => sup.handle_reply(now, reply),
            Err(e) => sup.handle_link_error(now, e),
        }
    }
}
