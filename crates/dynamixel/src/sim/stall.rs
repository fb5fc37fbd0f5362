//! How late the pty simulator's own thread runs, so that a host in the same process can tell a
//! reply the simulator sent late (its thread was not scheduled) from a servo that did not answer.
//!
//! A real servo answers from its own microcontroller whatever the host machine is doing; the
//! simulated ones answer from an ordinary thread of the host's machine, which a loaded machine
//! (a build, a second daemon, no real-time rights) may not run for milliseconds. The host's reply
//! deadline then runs out through no fault of any servo. The serving thread announces, each
//! time it goes to sleep or starts work, by when it expects to run again; waking later than that
//! by more than [`STALL_THRESHOLD`] is a stall of its own, measured and remembered here.
//!
//! The host's own side can be late too: the replies cross the kernel's tty layer, whose receive
//! work runs on a worker thread of ordinary priority that a busy machine may not run for
//! milliseconds, in either direction. So the meter also remembers when the serving thread last
//! received the host's bytes and wrote each servo's last reply: a request not received, or a
//! reply written but not received in time, was held by the host, not a silent servo.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Lateness of the serving thread beyond which it counts as stalled. Below it, a reply is at
/// most this much late plus its poll period (about 2 ms in all), which the host's reply
/// allowance under simulation covers; above it, a reply may miss the host's deadline.
pub const STALL_THRESHOLD: Duration = Duration::from_millis(1);

/// The longest the serving thread's work between two waits should take (decode a request,
/// step the servos): past it, the thread was preempted while working.
pub(crate) const WORK_BUDGET: Duration = Duration::from_millis(1);

/// The serving thread's stalls, shared with the host (all atomics, lock-free, no allocation).
///
/// Times are nanoseconds since the meter was made, on the monotonic clock of [`Instant`].
#[derive(Debug)]
pub struct StallMeter {
    origin: Instant,
    /// When the serving thread expects to run again.
    due_ns: AtomicU64,
    /// When the last stall ended (0: none yet).
    last_end_ns: AtomicU64,
    /// Stalls measured so far.
    count: AtomicU64,
    /// Longest stall so far.
    longest_ns: AtomicU64,
    /// Longest stall since [`StallMeter::take_recent_longest`] last looked.
    recent_ns: AtomicU64,
    /// Per servo id, when its last reply was written (ns since the origin, plus one; 0: never).
    answered_ns: Box<[AtomicU64]>,
    /// When the host's bytes last arrived (ns since the origin, plus one; 0: never).
    received_ns: AtomicU64,
}

impl Default for StallMeter {
    fn default() -> Self {
        Self::new(Instant::now())
    }
}

impl StallMeter {
    /// A meter whose thread is due to run at `origin`.
    pub fn new(origin: Instant) -> Self {
        StallMeter {
            origin,
            due_ns: AtomicU64::new(0),
            last_end_ns: AtomicU64::new(0),
            count: AtomicU64::new(0),
            longest_ns: AtomicU64::new(0),
            recent_ns: AtomicU64::new(0),
            answered_ns: (0..=u8::MAX).map(|_| AtomicU64::new(0)).collect(),
            received_ns: AtomicU64::new(0),
        }
    }

    /// The serving thread received bytes from the host at `at`.
    pub(crate) fn received(&self, at: Instant) {
        self.received_ns.store(self.ns(at) + 1, Ordering::Release);
    }

    /// Whether the serving thread received any bytes from the host at or after `since`: a
    /// request sent then and never received was held by the host.
    pub fn received_since(&self, since: Instant) -> bool {
        let at = self.received_ns.load(Ordering::Acquire);
        at > 0 && at > self.ns(since)
    }

    /// Whether a reply of servo `id` to a request sent at `since` that did not come by the
    /// deadline is the machine's lateness rather than the servo's silence: the serving thread
    /// stalled, never received the request, or wrote the reply.
    pub fn excuses(&self, id: u8, since: Instant) -> bool {
        self.stalled_since(since) || !self.received_since(since) || self.answered_since(id, since)
    }

    /// The serving thread wrote a reply of servo `id` at `at`.
    pub(crate) fn answered(&self, id: u8, at: Instant) {
        self.answered_ns[usize::from(id)].store(self.ns(at) + 1, Ordering::Release);
    }

    /// Whether the serving thread wrote a reply of servo `id` at or after `since`: a host that
    /// did not receive it by its deadline was late itself, the servo was not silent.
    pub fn answered_since(&self, id: u8, since: Instant) -> bool {
        let at = self.answered_ns[usize::from(id)].load(Ordering::Acquire);
        at > 0 && at > self.ns(since)
    }

    fn ns(&self, t: Instant) -> u64 {
        t.saturating_duration_since(self.origin).as_nanos() as u64
    }

    /// The serving thread will run again by `due` (it sleeps until then at the latest, or works
    /// until then at the most).
    pub(crate) fn expect_by(&self, due: Instant) {
        self.due_ns.store(self.ns(due), Ordering::SeqCst);
    }

    /// The serving thread runs at `now`: if it is later than it expected by more than
    /// [`STALL_THRESHOLD`], that is a stall, counted and remembered. Returns whether it was.
    pub(crate) fn ran_at(&self, now: Instant) -> bool {
        let now_ns = self.ns(now);
        let late = now_ns.saturating_sub(self.due_ns.load(Ordering::SeqCst));
        if late <= STALL_THRESHOLD.as_nanos() as u64 {
            return false;
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.longest_ns.fetch_max(late, Ordering::Relaxed);
        self.recent_ns.fetch_max(late, Ordering::Relaxed);
        // Before the next `expect_by`, so that a host that sees the new due also sees this end.
        self.last_end_ns.store(now_ns, Ordering::SeqCst);
        true
    }

    /// Stalls of the serving thread measured so far.
    pub fn stalls(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    /// The longest stall measured so far (how late the thread woke).
    pub fn longest(&self) -> Duration {
        Duration::from_nanos(self.longest_ns.load(Ordering::Relaxed))
    }

    /// The longest stall since the last call (zero if none), forgotten once taken: a monitor
    /// that looks once a second sees each second's worst, which [`StallMeter::longest`], the
    /// record so far, hides once one long stall has happened.
    pub fn take_recent_longest(&self) -> Duration {
        Duration::from_nanos(self.recent_ns.swap(0, Ordering::Relaxed))
    }

    /// Whether the serving thread was stalled at some time from `since` to now: a stall that
    /// ended since then, or one going on now (the thread is late and has not run yet). A host
    /// whose reply deadline ran out during a transaction begun at `since` asks this, to tell the
    /// simulator's lateness from a silent servo.
    pub fn stalled_since(&self, since: Instant) -> bool {
        self.stalled_between(since, Instant::now())
    }

    fn stalled_between(&self, since: Instant, now: Instant) -> bool {
        // The due first: a thread that ran since has stored its stall's end before its new due.
        let due = self.due_ns.load(Ordering::SeqCst);
        let ongoing = self.ns(now) > due + STALL_THRESHOLD.as_nanos() as u64;
        let last_end = self.last_end_ns.load(Ordering::SeqCst);
        ongoing || (last_end > 0 && last_end >= self.ns(since))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn waking_on_time_or_within_the_threshold_is_no_stall() {
        let t0 = Instant::now();
        let m = StallMeter::new(t0);
        m.expect_by(t0 + MS);
        assert!(!m.ran_at(t0 + MS / 2), "early");
        m.expect_by(t0 + 2 * MS);
        assert!(!m.ran_at(t0 + 3 * MS), "late by exactly the threshold");
        assert_eq!(m.stalls(), 0);
        assert!(!m.stalled_between(t0, t0 + 3 * MS));
    }

    #[test]
    fn a_late_wake_is_a_stall_seen_by_transactions_it_overlaps_only() {
        let t0 = Instant::now();
        let m = StallMeter::new(t0);
        m.expect_by(t0 + MS);
        // Preempted: runs 7 ms after it was due.
        assert!(m.ran_at(t0 + 8 * MS));
        m.expect_by(t0 + 9 * MS);
        assert_eq!(m.stalls(), 1);
        assert_eq!(m.longest(), 7 * MS);
        // A transaction begun before the stall ended overlaps it ...
        assert!(m.stalled_between(t0 + 5 * MS, t0 + 9 * MS));
        assert!(m.stalled_between(t0 + 8 * MS, t0 + 9 * MS));
        // ... one begun after it does not.
        assert!(!m.stalled_between(t0 + 8 * MS + MS / 10, t0 + 9 * MS));
    }

    #[test]
    fn each_look_sees_the_worst_stall_since_the_last_one() {
        let t0 = Instant::now();
        let m = StallMeter::new(t0);
        m.expect_by(t0 + MS);
        assert!(m.ran_at(t0 + 8 * MS));
        assert_eq!(m.take_recent_longest(), 7 * MS);
        // A shorter stall after it: the record stays 7 ms, the recent worst is the new one.
        m.expect_by(t0 + 9 * MS);
        assert!(m.ran_at(t0 + 12 * MS));
        assert_eq!((m.longest(), m.take_recent_longest()), (7 * MS, 3 * MS));
        assert_eq!(m.take_recent_longest(), Duration::ZERO);
    }

    #[test]
    fn a_request_not_received_or_a_reply_written_is_the_hosts_lateness() {
        let t0 = Instant::now();
        let m = StallMeter::new(t0);
        m.expect_by(t0 + 10 * MS);
        assert!(!m.answered_since(3, t0), "never answered");
        // Sent at 1 ms and never received: the host held it.
        assert!(m.excuses(3, t0 + MS));
        // Received at 2 ms, servo 3 answered, servo 4 did not.
        m.received(t0 + 2 * MS);
        m.answered(3, t0 + 2 * MS);
        assert!(m.answered_since(3, t0 + MS));
        assert!(m.answered_since(3, t0 + 2 * MS));
        assert!(!m.answered_since(3, t0 + 3 * MS), "an older reply");
        assert!(m.excuses(3, t0 + MS));
        assert!(!m.excuses(4, t0 + MS), "received and not answered: silent");
    }

    #[test]
    fn a_stall_going_on_is_seen_before_the_thread_runs_again() {
        let t0 = Instant::now();
        let m = StallMeter::new(t0);
        m.expect_by(t0 + 2 * MS);
        assert!(!m.stalled_between(t0 + MS, t0 + 3 * MS));
        assert!(m.stalled_between(t0 + MS, t0 + 3 * MS + MS / 10));
        assert_eq!(m.stalls(), 0, "counted when the thread runs");
    }
}
