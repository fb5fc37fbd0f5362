//! The control core: commands in, goal angles out, time passed in. No I/O, no clock, no
//! allocation after construction, so it runs identically in the 1 kHz thread, in tests on a
//! virtual clock and in benchmarks.
//!
//! Everything that moves follows the monotonic clock, not the count of ticks that ran: the core
//! computes its output sample by sample on the [`SampleClock`] grid, and each call steps every
//! sample from the last one computed up to the present one ([`ControlCore::advance`]), each at
//! its own instant (timetagged commands, note actions and strike holds included), so a tick
//! the host woke late writes the goal of the present instant, as if no tick had been lost. A gap
//! longer than `loop.max_gap_ms` is not caught up: every joint is held and the fault said.
//!
//! Per joint: a constant-velocity [`Ramp`] makes the unshaped reference, a [`StreamingShaper`]
//! shapes it (live enable and redesign without a jump), and the result is clamped to the joint's
//! hard limits intersected with the servo's own. Notes are scheduled so that the stick *meets the
//! drum* at the note's due time: each move starts early by its predicted duration (ramp to the
//! pose, or to the strike's contact angle, plus the shaper's delay and the joint's tracking lag);
//! a note that cannot make it starts at once. A note is played when the measured position reaches
//! the contact angle ([`super::contact`]), and reported with its lateness there.
//!
//! The core is the one owner of the state commands act on: it holds every timetagged command
//! until due (its [`Schedule`], on core time, converted from Unix time with the one
//! [`ClockOffset`]), and each joint's shaper design, which it publishes
//! ([`ControlCore::publish`]) once a change has fully taken effect. Commands arrive checked
//! ([`crate::command`]), so it neither re-validates them nor looks their notes up again.

use shaper::{Impulses, Split, StreamingShaper};

use super::contact::{Awaited, Contacts, Full, Missed, Outcome, Sample};
use super::event::{Fault, JointIx, RtEvent};
use super::ramp::Ramp;
use super::samples::SampleClock;
use super::schedule::{Action, ClockOffset, Landing, Schedule};
use crate::command::{Command, DesignParams, Note, ShaperDesign};
use crate::config::{self, Config, JointIndex, ShaperSchedule, ShaperType};
use crate::telemetry::{ActiveShaper, Telemetry};

/// The longest shaper a joint's delay line holds, s: ZVDDD (two damped periods) at the lowest
/// design frequency the config and OSC accept, 0.5 rad/s, lasts 25 s; a longer design (heavy
/// damping on top) is refused when it is asked for and the running shaper stays.
pub const LONGEST_SHAPER_S: f64 = 30.0;

/// One joint's output at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointOutput {
    /// The unshaped reference, rad.
    pub reference: f64,
    /// The shaped command, rad.
    pub shaped: f64,
    /// The goal sent to the servo (shaped, clamped to the limits), rad.
    pub goal: f64,
}

struct JointCore {
    ramp: Ramp,
    shaper: StreamingShaper<Box<[f64]>>,
    /// Hard limits (config intersected with the servo's own), rad.
    min: f64,
    max: f64,
    max_velocity: f64,
    rest: f64,
    /// How long after its command the measured position follows, s.
    lag_s: f64,
    /// Where the joint will be once everything asked of it so far is done: the target of the
    /// last move commanded or note pose scheduled. A note's moves are predicted from here, not
    /// from the ramp's present target: a bundle of notes scheduled at once moves the arm from
    /// each note's pose to the next one's.
    planned: f64,
    /// The velocity tolerance a type-only redesign is designed with.
    vtol: f64,
    /// The design asked for last (the one events report and move-time predictions use). Its wn
    /// and zeta passed the config's or a redesign's checks, so a type-only change may design at
    /// them without checking the frequency again.
    design: ActiveShaper,
    /// The design fully in effect: `design` once the shaper has finished handing over to it.
    active: ActiveShaper,
    /// A change is handing over.
    changing: bool,
    /// How the design follows another joint's angle, and the configured design it scales (at
    /// that joint's angle 0).
    schedule: Option<(ShaperSchedule, ActiveShaper)>,
    /// The schedule is in force (a live redesign suspends it until it is asked for again).
    following: bool,
    /// The earliest this joint may start a strike (core ns): when its last scheduled strike is
    /// back up.
    strike_free_ns: u64,
    out: JointOutput,
}

impl JointCore {
    /// Predicted time from a move's start at `from` until the servo's measured position
    /// arrives at `to`, when the shaper then delays by `shaping` (s): the ramp, the shaper's
    /// delay and the joint's tracking lag.
    fn move_time(&self, from: f64, to: f64, velocity: f64, shaping: f64) -> f64 {
        Ramp::duration(from, to, velocity) + shaping + self.lag_s
    }

    /// The mode a move with the scheduling joint at `q` is shaped for, when the joint follows
    /// a schedule.
    fn scheduled_mode(&self, q: f64) -> Option<(ShaperType, f64, f64)> {
        let (s, base) = self.schedule.filter(|_| self.following)?;
        let (wn, zeta) = s.mode_at(base.wn, base.zeta, q);
        Some((base.kind?, wn, zeta))
    }

    /// Record what a change did: one the shaper applies becomes active on the first tick with
    /// no earlier design left draining (the next tick for a change at rest, after the hand-over
    /// mid-move); one it does not (a redesign while disabled) is active at once, unless an
    /// earlier change is still handing over.
    fn changed(&mut self, change: shaper::Change) {
        if change != shaper::Change::Unchanged {
            self.changing = true;
        }
        if !self.changing {
            self.active = self.design;
        }
    }
}

/// Where the event sink of the core's public calls is told each event's instant (core ns).
pub type Emit<'a> = dyn FnMut(u64, RtEvent) + 'a;

/// The deterministic control core of the daemon.
pub struct ControlCore {
    dt: f64,
    samples: SampleClock,
    /// The next sample to compute; `None` until the first call after a reset anchors it at the
    /// present sample.
    next_sample: Option<NextSample>,
    /// The most samples one call catches up (`loop.max_gap_ms`).
    max_gap: u64,
    joints: Vec<JointCore>,
    notes: Vec<config::Note>,
    schedule: Schedule,
    /// The strikes on their way to the head, met from the state readings.
    contacts: Contacts,
    /// The earliest a note's pose may move the arm (core ns): the last scheduled strike's
    /// contact plus its hold, so that the arm stays at a drum until its stick has struck it. A
    /// pattern faster than the arm moves between drums comes late (and says so) rather than
    /// striking the air between them.
    pose_free_ns: u64,
    clock: ClockOffset,
    /// Timetagged commands released so far (run when due, or dropped by a stop).
    released: u64,
}

impl ControlCore {
    /// A core for `cfg`, every joint resting at its rest pose until [`Self::reset_to`] tells it
    /// where the servos are. `clock` converts timetags (Unix) into core time. Allocates here,
    /// never afterwards.
    pub fn new(cfg: &Config, clock: ClockOffset) -> anyhow::Result<Self> {
        let rate = f64::from(cfg.control_loop.rate_hz);
        let ring = shaper::buffer_len(LONGEST_SHAPER_S, rate);
        let mut joints = Vec::with_capacity(cfg.joints.len());
        for j in &cfg.joints {
            let (impulses, design) = match j.shaper {
                // Designed and validated when the config was read.
                Some(s) => (
                    s.impulses,
                    ActiveShaper {
                        kind: Some(s.kind),
                        wn: s.wn,
                        zeta: s.zeta,
                        enabled: s.enabled,
                        scheduled: s.schedule.is_some(),
                    },
                ),
                None => (Impulses::IDENTITY, ActiveShaper::default()),
            };
            let mut shaper = StreamingShaper::new(
                vec![0.0; ring].into_boxed_slice(),
                rate,
                Split::Linear,
                impulses,
            )?;
            if !design.enabled {
                shaper.set_enabled(false);
            }
            shaper.reset(j.rest);
            joints.push(JointCore {
                ramp: Ramp::at(j.rest),
                shaper,
                min: j.min,
                max: j.max,
                max_velocity: j.max_velocity,
                rest: j.rest,
                lag_s: j.lag_s(),
                planned: j.rest,
                vtol: j.shaper.map_or(shaper::DEFAULT_VTOL, |s| s.vtol),
                design,
                active: design,
                changing: false,
                schedule: j.shaper.and_then(|s| s.schedule).map(|s| (s, design)),
                following: true,
                strike_free_ns: 0,
                out: JointOutput {
                    reference: j.rest,
                    shaped: j.rest,
                    goal: j.rest,
                },
            });
        }
        // A scheduled shaper starts designed for where its scheduling joint rests.
        for i in 0..joints.len() {
            let Some((s, _)) = joints[i].schedule else {
                continue;
            };
            let q = joints[s.joint.get()].rest;
            let j = &mut joints[i];
            if let Some((kind, wn, zeta)) = j.scheduled_mode(q) {
                j.shaper
                    .redesign(kind.design_with_tolerance(wn, zeta, j.vtol)?)?;
                j.design = ActiveShaper {
                    wn,
                    zeta,
                    ..j.design
                };
                j.active = j.design;
            }
        }
        let samples = SampleClock::new(cfg.control_loop.rate_hz);
        Ok(ControlCore {
            dt: samples.period_s(),
            samples,
            next_sample: None,
            max_gap: samples.samples_in_ms(cfg.control_loop.max_gap_ms),
            joints,
            notes: cfg.notes.clone(),
            schedule: Schedule::new(),
            contacts: Contacts::new(cfg.joints.len()),
            pose_free_ns: 0,
            clock,
            released: 0,
        })
    }

    /// The Unix/core clock offset the core converts timetags with (the control loop stamps its
    /// records with the same one).
    pub fn clock(&self) -> ClockOffset {
        self.clock
    }

    /// The sample grid the core computes on (the control thread sleeps to it).
    pub fn samples(&self) -> SampleClock {
        self.samples
    }

    /// The most samples one tick catches up (`loop.max_gap_ms`), so that a caller can make room
    /// for their reports.
    pub fn max_gap_samples(&self) -> u64 {
        self.max_gap
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the core has no joints (never, for a validated config).
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The outputs of the last tick, in joint order.
    pub fn outputs(&self) -> impl Iterator<Item = JointOutput> + '_ {
        self.joints.iter().map(|j| j.out)
    }

    /// One joint's last output.
    pub fn output(&self, joint: usize) -> JointOutput {
        self.joints[joint].out
    }

    /// The shaper design fully in effect on a joint (a change still handing over is not).
    pub fn active_shaper(&self, joint: JointIndex) -> ActiveShaper {
        self.joints[joint.get()].active
    }

    /// Timetagged commands released so far: run when due, or dropped by a stop.
    pub fn released(&self) -> u64 {
        self.released
    }

    /// Publish what the OSC thread learns from the core: each joint's shaper design in effect and
    /// the timetagged commands released. Wait-free; stores only what changed.
    pub fn publish(&self, telemetry: &Telemetry) {
        for (i, j) in self.joints.iter().enumerate() {
            telemetry.set_shaper(JointIndex::new(i), &j.active);
        }
        telemetry.set_released(self.released);
    }

    /// Narrow a joint's limits to the servo's own position limits (rad).
    pub fn set_servo_limits(&mut self, joint: usize, min: f64, max: f64) {
        let j = &mut self.joints[joint];
        j.min = j.min.max(min);
        j.max = j.max.min(max);
    }

    /// Start over from where the servos are (torque on, reconnect): reference, shaper and goal
    /// all at the present position, so nothing snaps. Pending notes are dropped; timetagged
    /// commands stay held.
    pub fn reset_to(&mut self, positions: &[f64]) {
        for (j, &p) in self.joints.iter_mut().zip(positions) {
            let p = if p.is_finite() { p } else { j.out.goal };
            j.ramp.reset(p);
            j.shaper.reset(p);
            j.planned = p;
            j.out = JointOutput {
                reference: p,
                shaped: p,
                goal: p.clamp(j.min, j.max),
            };
        }
        self.schedule.clear();
        self.contacts.clear();
        self.pose_free_ns = 0;
        for j in &mut self.joints {
            j.strike_free_ns = 0;
        }
        // The servos were not driven meanwhile: the next call starts the grid afresh.
        self.next_sample = None;
    }

    /// A state reading of `joint` at core time `t_ns` (when the servo was asked): plays the note
    /// whose stick it shows on the drum's head (`/arm/note/played` with the lateness at
    /// contact).
    pub fn observe(
        &mut self,
        joint: usize,
        t_ns: u64,
        position: f64,
        velocity: f64,
        emit: &mut Emit<'_>,
    ) {
        let sample = Sample {
            t_ns,
            position,
            velocity,
        };
        match self.contacts.observe(joint as JointIx, sample) {
            Some(Outcome::Met(met)) => emit(
                t_ns,
                RtEvent::NotePlayed {
                    note: self.notes[usize::from(met.note)].note,
                    lateness_s: met.lateness_s,
                },
            ),
            Some(Outcome::Missed(m)) => emit(t_ns, self.no_contact(joint as JointIx, m)),
            None => {}
        }
    }

    /// Move `joint` to `angle` at `velocity` (default: the joint's max velocity). Angles and
    /// velocities come checked against the config (commands, note poses, rest poses); the clamp
    /// is for the servo's own limits, which may be narrower.
    fn move_to(
        &mut self,
        joint: usize,
        angle: f64,
        velocity: Option<f64>,
        emit: &mut dyn FnMut(RtEvent),
    ) {
        let j = &mut self.joints[joint];
        let v = velocity.unwrap_or(j.max_velocity);
        let to = angle.clamp(j.min, j.max);
        emit(RtEvent::Move {
            joint: joint as JointIx,
            from: j.ramp.position(),
            to,
            velocity: v,
        });
        j.ramp.retarget(to, v);
    }

    /// Hold every joint where its reference is now, drop pending notes and timetagged commands
    /// (`/arm/stop`, faults).
    pub fn stop(&mut self) {
        for j in &mut self.joints {
            j.ramp.hold();
            j.planned = j.ramp.target();
        }
        self.schedule.clear();
        self.contacts.clear();
        self.pose_free_ns = 0;
        for j in &mut self.joints {
            j.strike_free_ns = 0;
        }
        self.released += self.schedule.drop_held() as u64;
    }

    /// Move every joint to its rest pose and drop pending notes (`/arm/home`, shutdown).
    pub fn home(&mut self, emit: &mut dyn FnMut(RtEvent)) {
        self.schedule.clear();
        self.contacts.clear();
        self.pose_free_ns = 0;
        for j in &mut self.joints {
            j.strike_free_ns = 0;
        }
        for i in 0..self.joints.len() {
            let rest = self.joints[i].rest;
            self.joints[i].planned = rest;
        }
        for i in 0..self.joints.len() {
            self.follow_pose(i, None, emit);
            let rest = self.joints[i].rest;
            self.move_to(i, rest, None, emit);
        }
    }

    /// Whether every joint's reference is at its target and every shaper has settled, with no
    /// note pending (held timetagged commands do not count: they are not run while exiting).
    pub fn is_settled(&self) -> bool {
        self.joints
            .iter()
            .all(|j| j.ramp.is_done() && j.shaper.is_settled() && j.out.shaped == j.ramp.position())
            && self.schedule.is_empty()
    }

    /// Switch shaping on or off, on one joint or on all that have a shaper. Takes effect without
    /// a jump: from the next tick at rest, by a hand-over mid-move (the shaper decides). Asking
    /// it of a joint without a shaper (or of all, when none has one) is a fault.
    fn set_shaping(
        &mut self,
        joint: Option<JointIndex>,
        enabled: bool,
        emit: &mut dyn FnMut(RtEvent),
    ) {
        let mut any = false;
        for (i, j) in self.joints.iter_mut().enumerate() {
            if joint.is_some_and(|k| k.get() != i) {
                continue;
            }
            let Some(kind) = j.design.kind else {
                continue;
            };
            any = true;
            let change = j.shaper.set_enabled(enabled);
            if change != shaper::Change::Unchanged {
                j.design.enabled = enabled;
                j.changed(change);
                emit(RtEvent::ShaperChange {
                    joint: i as JointIx,
                    enabled,
                    shaper: kind.name(),
                    wn: j.design.wn,
                    zeta: j.design.zeta,
                    scheduled: j.design.scheduled,
                });
            }
        }
        if !any {
            emit(RtEvent::Fault {
                joint: joint.map(|j| j.get() as JointIx),
                fault: Fault::NoShaper,
            });
        }
    }

    /// The scheduling joint's angle once `pose` is reached (its pose angle, or where it will be).
    fn schedule_angle(&self, s: &ShaperSchedule, pose: &[(JointIndex, f64)]) -> f64 {
        pose.iter()
            .find(|&&(j, _)| j == s.joint)
            .map_or(self.joints[s.joint.get()].planned, |&(_, a)| a)
    }

    /// How long joint `i`'s shaper will delay a move that ends in `pose`: its scheduled design
    /// for that pose when it follows a schedule, else the design it runs.
    fn shaping_for(&self, i: usize, pose: &[(JointIndex, f64)]) -> f64 {
        let j = &self.joints[i];
        if !j.shaper.is_enabled() {
            return 0.0;
        }
        j.schedule
            .and_then(|(s, _)| j.scheduled_mode(self.schedule_angle(&s, pose)))
            .and_then(|(kind, wn, zeta)| kind.design_with_tolerance(wn, zeta, j.vtol).ok())
            .map_or(j.shaper.delay(), |imp| imp.duration())
    }

    /// A move of joint `i` starts with its scheduling joint headed for `q`: when it follows a
    /// schedule, design its shaper for that pose first (exactly at rest, handed over without a
    /// jump while an earlier move still drains).
    fn follow(&mut self, i: usize, q: f64, emit: &mut dyn FnMut(RtEvent)) {
        let j = &self.joints[i];
        let Some((kind, wn, zeta)) = j.scheduled_mode(q) else {
            return;
        };
        // Already this design, by the schedule (a command's design of the same mode is installed
        // again as the schedule's, so that it follows the pose from here on and says so).
        if j.design.scheduled
            && j.design.kind == Some(kind)
            && j.design.wn == wn
            && j.design.zeta == zeta
        {
            return;
        }
        let done = kind
            .design_with_tolerance(wn, zeta, j.vtol)
            .map_err(|_| Fault::ShaperRefused)
            .and_then(|impulses| self.install(i, (kind, wn, zeta, true), impulses, emit));
        if let Err(fault) = done {
            emit(RtEvent::Fault {
                joint: Some(i as JointIx),
                fault,
            });
        }
    }

    /// Joint `i`'s scheduled shaper, for a move to note `note`'s pose (or, without one, with
    /// the other joints where they will be).
    fn follow_pose(&mut self, i: usize, note: Option<usize>, emit: &mut dyn FnMut(RtEvent)) {
        if let Some((s, _)) = self.joints[i].schedule {
            let pose = note.map_or(&[][..], |n| &self.notes[n].pose[..]);
            let q = self.schedule_angle(&s, pose);
            self.follow(i, q, emit);
        }
    }

    /// Run `impulses` (designed for `kind` at `wn`, `zeta`, by the pose schedule or not) on joint
    /// `i` from the next tick, without a jump, and report the change.
    fn install(
        &mut self,
        i: usize,
        (kind, wn, zeta, scheduled): (ShaperType, f64, f64, bool),
        impulses: Impulses,
        emit: &mut dyn FnMut(RtEvent),
    ) -> Result<(), Fault> {
        let j = &mut self.joints[i];
        let change = j
            .shaper
            .redesign(impulses)
            .map_err(|_| Fault::ShaperTooLong)?;
        j.design = ActiveShaper {
            kind: Some(kind),
            wn,
            zeta,
            enabled: j.shaper.is_enabled(),
            scheduled,
        };
        j.changed(change);
        emit(RtEvent::ShaperChange {
            joint: i as JointIx,
            enabled: j.design.enabled,
            shaper: kind.name(),
            wn,
            zeta,
            scheduled,
        });
        Ok(())
    }

    /// Redesign a joint's shaper live: with the impulses designed outside the control thread, or
    /// (type only) designed here at the mode the joint runs now. It replaces a schedule until
    /// the joint is told to follow it again.
    fn redesign(&mut self, d: &ShaperDesign, emit: &mut dyn FnMut(RtEvent)) -> Result<(), Fault> {
        let i = d.joint().get();
        let j = &mut self.joints[i];
        let (wn, zeta, impulses) = match *d.params() {
            DesignParams::Given { wn, zeta, impulses } => (wn, zeta, impulses),
            DesignParams::Keep => {
                if j.design.kind.is_none() {
                    return Err(Fault::NoShaper);
                }
                let (wn, zeta) = (j.design.wn, j.design.zeta);
                let impulses = d
                    .kind()
                    .design_with_tolerance(wn, zeta, j.vtol)
                    .map_err(|_| Fault::ShaperRefused)?;
                (wn, zeta, impulses)
            }
        };
        self.install(i, (d.kind(), wn, zeta, false), impulses, emit)?;
        self.joints[i].following = false;
        Ok(())
    }

    /// Play a note (velocity 0 = note-off, which a strike ignores: it returns by itself),
    /// landing its strike at `due_ns` (core time) or as soon as it can.
    fn note(&mut self, n: Note, due_ns: Option<u64>, now_ns: u64, emit: &mut dyn FnMut(RtEvent)) {
        if n.velocity() == 0 {
            return;
        }
        let map = n.index().get();
        let m = &self.notes[map];
        let due = due_ns.unwrap_or(now_ns).max(now_ns);
        let s_to_ns = |s: f64| (s * 1e9).round() as u64;
        let pose_lead = m
            .pose
            .iter()
            .map(|&(j, a)| {
                let jc = &self.joints[j.get()];
                let shaping = self.shaping_for(j.get(), &m.pose);
                jc.move_time(jc.planned, a, jc.max_velocity, shaping)
            })
            .fold(0.0, f64::max);
        // The stick strikes from where it will be (it comes back there after each strike).
        let strike_lead = m.strike.map_or(0.0, |s| {
            let jc = &self.joints[s.joint.get()];
            let shaping = self.shaping_for(s.joint.get(), &m.pose);
            jc.move_time(jc.planned, s.contact, jc.max_velocity, shaping)
        });
        let moves_arm = m
            .pose
            .iter()
            .any(|&(j, a)| self.joints[j.get()].planned != a);
        for &(j, a) in &m.pose {
            self.joints[j.get()].planned = a;
        }
        // Start late by as much as the note cannot make it, from now or, when it moves the arm,
        // from the last strike's end; the strike lands that much late.
        let tick_ns = s_to_ns(self.dt);
        let lead = s_to_ns(pose_lead.max(strike_lead)).saturating_sub(tick_ns);
        let pose_earliest = if moves_arm {
            (self.pose_free_ns + s_to_ns(pose_lead)).saturating_sub(tick_ns)
        } else {
            0
        };
        // Nor does a stick strike again before its last strike is back up.
        let strike_earliest = m.strike.map_or(0, |s| {
            let jc = &self.joints[s.joint.get()];
            (jc.strike_free_ns + s_to_ns(strike_lead)).saturating_sub(tick_ns)
        });
        let shift = (now_ns + lead)
            .max(pose_earliest)
            .max(strike_earliest)
            .saturating_sub(due);
        // A ramp of n ticks started at tick k arrives at tick k + n - 1: start one tick later.
        let at = |lead_s: f64| (due + shift + tick_ns).saturating_sub(s_to_ns(lead_s));
        let mut ok = self.schedule.push(Action::Pose {
            at_ns: at(pose_lead),
            note: map as u8,
        });
        if let Some(s) = m.strike {
            ok &= self.schedule.push(Action::StrikeDown {
                at_ns: at(strike_lead),
                note: map as u8,
                due_ns: due_ns.unwrap_or(now_ns),
                joint: s.joint.get() as u8,
            });
            let contact = due + shift;
            let hold = u64::from(s.hold_ms) * 1_000_000;
            self.pose_free_ns = contact + hold + tick_ns;
            let jc = &mut self.joints[s.joint.get()];
            // The command may go down again once it is back up (the servo follows it).
            let back = Ramp::duration(s.down, jc.planned, jc.max_velocity);
            jc.strike_free_ns = contact + hold + s_to_ns(back) + tick_ns;
        }
        let note = m.note;
        if ok {
            emit(RtEvent::NoteScheduled {
                note,
                velocity: n.velocity(),
                due_unix_ns: self.clock.to_unix(due_ns.unwrap_or(now_ns)),
            });
        } else {
            emit(RtEvent::Fault {
                joint: None,
                fault: Fault::NoteQueueFull(note),
            });
        }
    }

    /// Apply one command arriving at core time `now` (in the control thread: no allocation):
    /// the samples before the present one are stepped first (see [`Self::step_next`]), so that
    /// it takes effect at the present sample, as if no tick had been lost. `at_unix_ns` is its
    /// timetag: a note's is when its strike lands; any other command with a future one is held
    /// until its sample. Returns the last torque switch asked for meanwhile (a held one that came
    /// due, or a [`Command::Torque`]), which is the bus's business, not the core's.
    pub fn apply(
        &mut self,
        command: Command,
        at_unix_ns: Option<u64>,
        now: u64,
        emit: &mut Emit<'_>,
    ) -> Option<bool> {
        let mut torque = None;
        while let Some(s) = self.step_next(now, false, emit) {
            torque = s.torque.or(torque);
        }
        let now = self.samples.at_or_before(now);
        let mut emit = |e| emit(now, e);
        let emit = &mut emit;
        let at = at_unix_ns.map(|u| self.clock.to_core(u));
        if let Command::Note(n) = command {
            self.note(n, at, now, emit);
            return torque;
        }
        let Some(at) = at else {
            return self.run(command, now, emit).or(torque);
        };
        if at > now && self.schedule.hold(at, command) {
            return torque;
        }
        // Due already, or (never while the OSC side keeps to the capacity) no slot left.
        self.released += 1;
        if at > now {
            emit(RtEvent::Fault {
                joint: None,
                fault: Fault::TimetagQueueFull,
            });
            return torque;
        }
        self.run(command, now, emit).or(torque)
    }

    /// Step every sample from the last one computed up to the one due at core time `now` (see
    /// [`Self::step_next`]). Returns how many were stepped and the last torque switch a held
    /// command asked for. Read the outputs with [`Self::outputs`].
    pub fn advance(&mut self, now: u64, emit: &mut Emit<'_>) -> Advanced {
        let mut done = Advanced::default();
        while let Some(s) = self.step_next(now, true, emit) {
            done.samples += 1;
            done.torque = s.torque.or(done.torque);
        }
        done
    }

    /// Step the next sample not computed yet, if it is due before the one due at core time `now`
    /// (or is that one, `with_present`), at its own instant: held commands and note actions
    /// due, ramps and shapers, strike holds. Its outputs are then [`Self::outputs`]. A caller
    /// that logs every sample's command steps them one by one; the first call after a reset
    /// starts at the present sample. A gap longer than `loop.max_gap_ms` is not caught up: every
    /// joint is held from the present sample on and the fault said.
    pub fn step_next(
        &mut self,
        now: u64,
        with_present: bool,
        emit: &mut Emit<'_>,
    ) -> Option<Stepped> {
        let mut next = match self.next_sample {
            Some(n) => n,
            None => self.sample(self.samples.index_at(now)),
        };
        if now >= next.gap_ns {
            // The host stalled too long: a shaped move resumed now would no longer be the one
            // planned for the mount. Hold everything from the present sample on.
            let present = self.samples.index_at(now);
            let ms = (present - next.k) * 1000 / u64::from(self.samples.rate_hz());
            self.stop();
            let ms = ms.min(u64::from(u32::MAX)) as u32;
            let fault = Fault::HostStalled { ms };
            next = self.sample(present);
            emit(next.t_ns, RtEvent::Fault { joint: None, fault });
        }
        // Due: before the present sample (the one after it is due too), or the present one.
        let due = if with_present {
            next.t_ns <= now
        } else {
            next.after_ns <= now
        };
        if !due {
            self.next_sample = Some(next);
            return None;
        }
        self.next_sample = Some(self.sample(next.k + 1));
        let t = next.t_ns;
        let torque = self.step(t, &mut |e| emit(t, e));
        Some(Stepped { t_ns: t, torque })
    }

    /// Sample `k` as the next to compute: its instant, the next one's, and from when a call
    /// would find it a gap too long to catch up.
    fn sample(&self, k: u64) -> NextSample {
        NextSample {
            k,
            t_ns: self.samples.time_of(k),
            after_ns: self.samples.time_of(k + 1),
            gap_ns: self.samples.time_of(k + self.max_gap + 1),
        }
    }

    fn run(&mut self, command: Command, now: u64, emit: &mut dyn FnMut(RtEvent)) -> Option<bool> {
        match command {
            Command::MoveTo(m) => {
                let j = m.joint().get();
                self.follow_pose(j, None, emit);
                self.move_to(j, m.angle(), m.velocity(), emit);
                self.joints[j].planned = self.joints[j].ramp.target();
            }
            Command::FollowSchedule(joint) => {
                let i = joint.get();
                self.joints[i].following = true;
                self.follow_pose(i, None, emit);
            }
            Command::Note(n) => self.note(n, None, now, emit),
            Command::ShaperEnable { joint, enabled } => self.set_shaping(joint, enabled, emit),
            Command::ShaperDesign(d) => {
                if let Err(fault) = self.redesign(&d, emit) {
                    emit(RtEvent::Fault {
                        joint: Some(d.joint().get() as JointIx),
                        fault,
                    });
                }
            }
            Command::Torque(on) => return Some(on),
            Command::Stop => self.stop(),
            Command::Home => self.home(emit),
        }
        None
    }

    /// Compute the sample at core time `now_ns`: run the held commands and note actions due,
    /// step every ramp and shaper, clamp. Returns the last torque switch a held command asked
    /// for.
    fn step(&mut self, now_ns: u64, emit: &mut dyn FnMut(RtEvent)) -> Option<bool> {
        let mut torque = None;
        while let Some(command) = self.schedule.pop_held(now_ns) {
            self.released += 1;
            torque = self.run(command, now_ns, emit).or(torque);
        }
        while let Some(action) = self.schedule.pop_due(now_ns) {
            self.run_action(action, emit);
        }
        for j in &mut self.joints {
            let reference = j.ramp.step(self.dt);
            let shaped = j.shaper.step(reference);
            j.out = JointOutput {
                reference,
                shaped,
                goal: shaped.clamp(j.min, j.max),
            };
            // A change has fully taken effect when no earlier design is left draining.
            if j.changing && j.shaper.draining() == 0 {
                j.changing = false;
                j.active = j.design;
            }
        }
        // The hold begins when the shaped command of its joint arrives at the down angle (the
        // note itself is played when the stick meets the head: see `observe`).
        while let Some(l) = {
            let joints = &self.joints;
            self.schedule
                .take_landed(|l| joints[usize::from(l.joint)].out.shaped == l.down)
        } {
            // Lift again after the hold; with the schedule full, lift at once rather than never.
            if !self.schedule.push(Action::StrikeUp {
                at_ns: now_ns + l.hold_ns,
                joint: l.joint,
                up: l.up,
            }) {
                let j = &mut self.joints[usize::from(l.joint)];
                let v = j.max_velocity;
                j.ramp.retarget(l.up, v);
            }
        }
        torque
    }

    fn run_action(&mut self, action: Action, emit: &mut dyn FnMut(RtEvent)) {
        match action {
            Action::Pose { note, .. } => {
                let n = note as usize;
                // Each scheduled shaper is designed for the pose before its move starts.
                for k in 0..self.notes[n].pose.len() {
                    let j = self.notes[n].pose[k].0.get();
                    self.follow_pose(j, Some(n), emit);
                }
                for k in 0..self.notes[n].pose.len() {
                    let (j, a) = self.notes[n].pose[k];
                    self.move_to(j.get(), a, None, emit);
                }
            }
            Action::StrikeDown {
                note,
                due_ns,
                joint,
                ..
            } => {
                let Some(strike) = self.notes[note as usize].strike else {
                    return;
                };
                // Back to where the stick is kept between strikes, not to where the last strike
                // may still hold it down.
                let up = self.joints[usize::from(joint)].planned;
                self.move_to(usize::from(joint), strike.down, None, emit);
                let landing = Landing {
                    hold_ns: u64::from(strike.hold_ms) * 1_000_000,
                    joint,
                    down: self.joints[usize::from(joint)].ramp.target(),
                    up,
                };
                let awaited = Awaited {
                    note,
                    joint,
                    due_ns,
                    contact: strike.contact,
                    direction: (strike.down - up).signum(),
                };
                let watched = match self.contacts.expect(awaited) {
                    Ok(replaced) => {
                        if let Some(m) = replaced {
                            emit(self.no_contact(joint, m));
                        }
                        true
                    }
                    Err(Full) => false,
                };
                if !(self.schedule.expect_landing(landing) && watched) {
                    emit(RtEvent::Fault {
                        joint: Some(joint),
                        fault: Fault::NoteQueueFull(self.notes[usize::from(note)].note),
                    });
                }
            }
            Action::StrikeUp { joint, up, at_ns } => {
                self.contacts.lifted(joint, at_ns);
                self.move_to(joint as usize, up, None, emit);
            }
        }
    }
}

impl ControlCore {
    /// The fault of a strike of `joint` that lifted without meeting its head.
    fn no_contact(&self, joint: JointIx, m: Missed) -> RtEvent {
        RtEvent::Fault {
            joint: Some(joint),
            fault: Fault::NoContact {
                note: self.notes[usize::from(m.note)].note,
                contact_mrad: mrad(m.contact),
                reached_mrad: mrad(m.reached),
            },
        }
    }
}

/// The next sample the core computes, with the instants its calls compare with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct NextSample {
    /// Its index on the grid.
    k: u64,
    /// Its instant, core ns.
    t_ns: u64,
    /// The next sample's instant: from then on it lies before the present one.
    after_ns: u64,
    /// From then on, more than `max_gap` samples lie between it and the present one.
    gap_ns: u64,
}

/// One sample [`ControlCore::step_next`] computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stepped {
    /// Its instant, core ns.
    pub t_ns: u64,
    /// The last torque switch a held command due then asked for.
    pub torque: Option<bool>,
}

/// What one [`ControlCore::advance`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Advanced {
    /// Samples computed: 1 for a tick on time, more for one the host woke late.
    pub samples: u64,
    /// The last torque switch a held command asked for.
    pub torque: Option<bool>,
}

/// An angle in whole milliradians, for a fault (which stays `Eq`); NaN (never measured) as 0.
fn mrad(angle: f64) -> i32 {
    if angle.is_finite() {
        (angle * 1e3).round() as i32
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    const MS: u64 = 1_000_000;
    /// Unix time at core time 0, the virtual clock's origin.
    const UNIX0: u64 = 1_765_000_000_000_000_000;

    fn core() -> (ControlCore, Config) {
        let cfg = Config::builtin_sim();
        let mut c = ControlCore::new(&cfg, ClockOffset::between(UNIX0, 0)).unwrap();
        c.reset_to(&[0.0; 4]);
        (c, cfg)
    }

    fn note(cfg: &Config, midi: i64) -> Note {
        let Command::Note(n) = Command::note(cfg, midi, 100).unwrap() else {
            unreachable!()
        };
        n
    }

    /// `ticks` ticks from `from_ms` on a virtual clock, as the control thread runs them: held
    /// commands due first, then the tick. Joint 0's outputs.
    fn run(
        c: &mut ControlCore,
        from_ms: u64,
        ticks: u64,
        events: &mut Vec<RtEvent>,
    ) -> Vec<JointOutput> {
        let mut outs = Vec::new();
        for k in 0..ticks {
            let now = (from_ms + k) * MS;
            c.advance(now, &mut |_, e| events.push(e));
            outs.push(c.output(0));
        }
        outs
    }

    fn shaper_changes(events: &[RtEvent]) -> Vec<(&'static str, f64, f64)> {
        events
            .iter()
            .filter_map(|e| match *e {
                RtEvent::ShaperChange {
                    shaper, wn, zeta, ..
                } => Some((shaper, wn, zeta)),
                _ => None,
            })
            .collect()
    }

    fn faults(events: &[RtEvent]) -> Vec<(Option<JointIx>, Fault)> {
        events
            .iter()
            .filter_map(|e| match *e {
                RtEvent::Fault { joint, fault } => Some((joint, fault)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn unshaped_move_is_the_ramp_and_shaped_move_is_delayed_by_the_shaper() {
        let (mut c, _) = core();
        let mut ev = Vec::new();
        c.set_shaping(None, false, &mut |e| ev.push(e));
        c.move_to(0, 1.45, None, &mut |e| ev.push(e));
        let outs = run(&mut c, 0, 1000, &mut ev);
        for o in &outs {
            assert_eq!(o.shaped, o.reference);
        }
        // 1.45 / 3.45 = 0.4203 s.
        let arrive = outs.iter().position(|o| o.shaped == 1.45).unwrap();
        assert_eq!(arrive, 420);

        let (mut c, _) = core();
        c.move_to(0, 1.45, None, &mut |e| ev.push(e));
        let outs = run(&mut c, 0, 2000, &mut ev);
        let arrive = outs.iter().position(|o| o.shaped == 1.45).unwrap();
        // Ramp plus the ZVD's duration (0.6564 s), to the tick.
        assert!((arrive as f64 - (420.3 + 656.4)).abs() <= 2.0, "{arrive}");
    }

    /// The first tick at which `f` of the outputs equals `at`.
    fn arrival(outs: &[JointOutput], at: f64, f: impl Fn(&JointOutput) -> f64) -> usize {
        outs.iter().position(|o| f(o) == at).unwrap()
    }

    #[test]
    fn a_switch_at_rest_is_in_effect_from_the_next_tick() {
        let (mut c, cfg) = core();
        let sh = cfg.joint_index("shoulder").unwrap();
        let mut ev = Vec::new();
        run(&mut c, 0, 500, &mut ev);
        // Off at rest: in effect from the next tick, and a move 0.1 s later is the ramp itself.
        c.set_shaping(None, false, &mut |e| ev.push(e));
        run(&mut c, 500, 1, &mut ev);
        assert!(!c.active_shaper(sh).enabled, "in effect after one tick");
        run(&mut c, 501, 99, &mut ev);
        c.move_to(sh.get(), 1.45, None, &mut |e| ev.push(e));
        let outs = run(&mut c, 600, 1400, &mut ev);
        let reference = arrival(&outs, 1.45, |o| o.reference);
        assert_eq!(reference, 420);
        assert!(arrival(&outs, 1.45, |o| o.shaped) <= reference + 1);
        for o in &outs {
            assert_eq!(o.shaped, o.reference);
        }

        // On again at rest (held longer than the ZVD's 0.6564 s): a move 0.1 s later is shaped
        // exactly as by a core that shaped all along, and arrives the design's duration after its
        // reference.
        c.set_shaping(None, true, &mut |e| ev.push(e));
        run(&mut c, 2000, 1, &mut ev);
        assert!(c.active_shaper(sh).enabled, "in effect after one tick");
        run(&mut c, 2001, 99, &mut ev);
        c.move_to(sh.get(), 0.0, None, &mut |e| ev.push(e));
        let outs = run(&mut c, 2100, 2000, &mut ev);
        let (mut fresh, _) = core();
        fresh.reset_to(&[1.45, 0.0, 0.0, 0.0]);
        fresh.move_to(sh.get(), 0.0, None, &mut |e| ev.push(e));
        for (k, (o, f)) in outs
            .iter()
            .zip(run(&mut fresh, 0, 2000, &mut ev))
            .enumerate()
        {
            assert!(
                (o.shaped - f.shaped).abs() < 1e-12,
                "tick {k}: {o:?} vs {f:?}"
            );
        }
        let lag = arrival(&outs, 0.0, |o| o.shaped) - arrival(&outs, 0.0, |o| o.reference);
        assert!((lag as f64 - 656.4).abs() <= 1.0, "{lag}");
    }

    #[test]
    fn a_switch_mid_move_still_hands_over_without_a_jump() {
        let (mut c, cfg) = core();
        let sh = cfg.joint_index("shoulder").unwrap();
        let mut ev = Vec::new();
        let before = c.active_shaper(sh);
        c.move_to(sh.get(), 1.45, None, &mut |e| ev.push(e));
        let mut outs = run(&mut c, 0, 200, &mut ev);
        c.set_shaping(None, false, &mut |e| ev.push(e));
        let mut k = 200;
        while c.active_shaper(sh) == before {
            outs.extend(run(&mut c, k, 1, &mut ev));
            k += 1;
            assert!(k < 10_000, "never took effect");
        }
        // Handed over, not swapped: it takes effect only once the ZVD has drained.
        assert!(k > 200 + 656, "in effect at {k}");
        outs.extend(run(&mut c, k, 2000, &mut ev));
        // The ramp steps 3.45 mrad a tick; catching up the group delay goes a little faster.
        let step = outs
            .windows(2)
            .map(|w| (w[1].shaped - w[0].shaped).abs())
            .fold(0.0, f64::max);
        assert!(step <= 1.25 * 3.45e-3, "largest step {step}");
        assert_eq!(outs.last().unwrap().shaped, 1.45);
    }

    /// The built-in config with the stick's tracking lag set to `lag_ms`.
    fn core_with_stick_lag(lag_ms: f64) -> (ControlCore, Config) {
        let stick = "name = \"stick\"\nlag_ms = ";
        let at = config::BUILTIN_SIM_TOML.find(stick).unwrap() + stick.len();
        let end = at + config::BUILTIN_SIM_TOML[at..].find('\n').unwrap();
        let text = format!(
            "{}{lag_ms}{}",
            &config::BUILTIN_SIM_TOML[..at],
            &config::BUILTIN_SIM_TOML[end..]
        );
        let cfg = Config::parse(&text, "test").unwrap();
        assert_eq!(cfg.joint(cfg.joint_index("stick").unwrap()).lag_ms, lag_ms);
        let mut c = ControlCore::new(&cfg, ClockOffset::between(UNIX0, 0)).unwrap();
        c.reset_to(&[0.0; 4]);
        (c, cfg)
    }

    /// The stick's servo: its position follows the shaped command `delay` ticks late and a drum
    /// head stops it at `head` (rad, striking upwards); read every 5 ms like `loop.state_hz`
    /// 200, with the velocity over the last reading.
    struct StickServo {
        history: std::collections::VecDeque<f64>,
        delay: usize,
        /// Where the head stops the stick (rad).
        head: f64,
        last: Option<(u64, f64)>,
    }

    impl StickServo {
        fn new(delay: usize, head: f64) -> Self {
            StickServo {
                history: std::collections::VecDeque::new(),
                delay,
                head,
                last: None,
            }
        }

        /// Tick `k`: take the command, and on a reading tick tell the core what is measured.
        fn tick(&mut self, c: &mut ControlCore, stick: usize, k: u64, ev: &mut Vec<RtEvent>) {
            self.history.push_back(c.output(stick).shaped);
            if self.history.len() > self.delay + 1 {
                self.history.pop_front();
            }
            if k % 5 != 0 {
                return;
            }
            let p = self.history[0].min(self.head);
            let t = k * MS;
            let v = self
                .last
                .map_or(0.0, |(t0, p0)| (p - p0) / ((t - t0) as f64 * 1e-9));
            self.last = Some((t, p));
            c.observe(stick, t, p, v, &mut |_, e| ev.push(e));
        }
    }

    fn played(ev: &[RtEvent]) -> Vec<(u8, f64)> {
        ev.iter()
            .filter_map(|e| match e {
                RtEvent::NotePlayed { note, lateness_s } => Some((*note, *lateness_s)),
                _ => None,
            })
            .collect()
    }

    /// A timetagged snare: the stick's servo follows 30 ms late and meets the head at the
    /// note's contact angle (0.5 rad) on the due tick, because the strike started early by its
    /// ramp to the contact angle plus the joint's lag; the note is played there.
    #[test]
    fn a_timed_note_meets_the_head_at_its_due_time() {
        let (mut c, cfg) = core_with_stick_lag(30.0);
        let mut ev = Vec::new();
        // Through `apply`, with the note's timetag in Unix time: due 2 s into core time.
        c.apply(
            Command::note(&cfg, 38, 100).unwrap(),
            Some(UNIX0 + 2000 * MS),
            0,
            &mut |_, e| ev.push(e),
        );
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(30, 0.5);
        let mut command_at_contact = None;
        for k in 0..3000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            if command_at_contact.is_none() && c.output(stick).shaped >= 0.5 {
                command_at_contact = Some(k);
            }
            servo.tick(&mut c, stick, k, &mut ev);
        }
        // The command gets there the lag before the due time; the servo on time.
        let k = command_at_contact.unwrap();
        // 0.5 rad at 6 rad/s is 83.3 ms of ramp: within a tick of 1970 ms.
        assert!((1970..=1971).contains(&k), "command at the head at {k} ms");
        let played = played(&ev);
        assert_eq!(played.len(), 1, "{played:?}");
        assert_eq!(played[0].0, 38);
        assert!(played[0].1.abs() <= 1e-3, "lateness {} s", played[0].1);
        // The schedule is logged in Unix time, like the timetag it came with.
        assert!(ev.contains(&RtEvent::NoteScheduled {
            note: 38,
            velocity: 100,
            due_unix_ns: UNIX0 + 2000 * MS
        }));
        // The pose arrived by then too (shoulder 0.35 rad, shaped), and the stick came back up.
        assert_eq!(c.output(0).shaped, 0.35);
        assert_eq!(c.output(stick).shaped, 0.0);
        assert!(
            !ev.iter().any(|e| matches!(e, RtEvent::Fault { .. })),
            "{ev:?}"
        );
    }

    /// Without the lag in the config the same servo meets the head 30 ms late, and the note is
    /// reported that late: the lateness is measured at the head, not at the command.
    #[test]
    fn lateness_is_measured_where_the_stick_meets_the_head() {
        let (mut c, cfg) = core_with_stick_lag(0.0);
        let mut ev = Vec::new();
        c.note(note(&cfg, 38), Some(2000 * MS), 0, &mut |e| ev.push(e));
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(30, 0.5);
        for k in 0..3000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            servo.tick(&mut c, stick, k, &mut ev);
        }
        let played = played(&ev);
        assert_eq!(played.len(), 1, "{played:?}");
        assert!((played[0].1 - 0.030).abs() <= 1e-3, "{played:?}");
    }

    #[test]
    fn a_note_that_cannot_make_it_plays_at_once_and_reports_its_lateness() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        // Due in 100 ms, but the shaped shoulder pose needs ~0.76 s.
        c.note(note(&cfg, 38), Some(100 * MS), 0, &mut |e| ev.push(e));
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(0, 0.5);
        for k in 0..2000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            servo.tick(&mut c, stick, k, &mut ev);
        }
        let played = played(&ev);
        assert_eq!(played.len(), 1, "{played:?}");
        // Pose lead: 0.35 rad at 3.45 rad/s + the ZVD scheduled for the snare's elbow (0.2 rad)
        // + the shoulder's lag; due at 0.1 s, so that much late for a servo as late as the
        // config says. This one follows at once: it meets the head the stick's lag sooner.
        let (sh, st) = (
            cfg.joint(JointIndex::new(0)),
            cfg.joint(JointIndex::new(stick)),
        );
        let s = sh.shaper.unwrap();
        let (wn, zeta) = s.schedule.unwrap().mode_at(s.wn, s.zeta, 0.2);
        let zvd = ShaperType::Zvd.design(wn, zeta).unwrap().duration();
        let late = 0.35 / 3.45 + zvd + sh.lag_s() - 0.1 - st.lag_s();
        assert!((played[0].1 - late).abs() < 0.002, "{played:?} vs {late}");
    }

    /// A crash then a closed hi-hat, both scheduled at once (one bundle): the hi-hat's pose is
    /// predicted from the crash's (1.3 rad of shoulder, not the 0.3 rad from rest), so its
    /// shaped shoulder command arrives the shoulder's lag before the hi-hat is due.
    #[test]
    fn notes_scheduled_together_move_from_each_pose_to_the_next_on_time() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        c.note(note(&cfg, 49), Some(1500 * MS), 0, &mut |e| ev.push(e));
        c.note(note(&cfg, 42), Some(3000 * MS), 0, &mut |e| ev.push(e));
        let lag_ms = cfg.joint(cfg.joint_index("shoulder").unwrap()).lag_ms;
        let arrive = 3000 - lag_ms.round() as u64;
        let outs = run(&mut c, 0, 3100, &mut ev);
        let first = outs.iter().position(|o| o.shaped == -0.3).unwrap() as u64;
        assert!(
            first.abs_diff(arrive) <= 1,
            "arrived at {first} ms, due by {arrive}"
        );
    }

    /// A closed hi-hat then a snare 0.3 s later: the arm cannot get from one drum to the other
    /// in that time, so it stays at the hi-hat until its strike is done, and the snare comes
    /// late, by what the move takes, instead of striking the air on the way.
    #[test]
    fn the_arm_stays_at_a_drum_until_its_strike_is_done() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        c.note(note(&cfg, 42), Some(1500 * MS), 0, &mut |e| ev.push(e));
        c.note(note(&cfg, 38), Some(1800 * MS), 0, &mut |e| ev.push(e));
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(0, 0.42);
        let mut left = None;
        for k in 0..4000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            if k > 1000 && left.is_none() && c.output(0).reference > -0.3 {
                left = Some(k);
            }
            servo.head = if k < 1600 { 0.42 } else { 0.5 };
            servo.tick(&mut c, stick, k, &mut ev);
        }
        // The hi-hat's contact at 1.5 s (this servo follows at once: the stick's lag early),
        // held 30 ms: the snare's pose starts then.
        let lag = cfg.joint(JointIndex::new(stick)).lag_s();
        let left = left.unwrap() as f64 * 1e-3;
        let free = 1.5 + 0.030;
        assert!((left - free).abs() <= 0.002, "left the hi-hat at {left} s");
        let played = played(&ev);
        assert_eq!(played.iter().map(|p| p.0).collect::<Vec<_>>(), vec![42, 38]);
        assert!((played[0].1 + lag).abs() < 1e-3, "{played:?}");
        // The snare: its pose's lead after the hi-hat's strike, instead of 0.3 s.
        let sh = cfg.joint(JointIndex::new(0));
        let s = sh.shaper.unwrap();
        let (wn, zeta) = s.schedule.unwrap().mode_at(s.wn, s.zeta, 0.2);
        let zvd = ShaperType::Zvd.design(wn, zeta).unwrap().duration();
        let late = free + 0.65 / 3.45 + zvd + sh.lag_s() - 1.8 - lag;
        assert!((played[1].1 - late).abs() < 0.003, "{played:?} vs {late}");
    }

    /// Two snares 50 ms apart: the stick strikes the second time only once it is back up from
    /// the first (down, held 40 ms, up), and the second note says how late that is.
    #[test]
    fn a_stick_strikes_again_only_once_it_is_back_up() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        c.note(note(&cfg, 38), Some(1000 * MS), 0, &mut |e| ev.push(e));
        c.note(note(&cfg, 38), Some(1050 * MS), 0, &mut |e| ev.push(e));
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(0, 0.5);
        for k in 0..3000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            servo.tick(&mut c, stick, k, &mut ev);
        }
        let played = played(&ev);
        assert_eq!(played.len(), 2, "{played:?}");
        let (first, second) = (1.0 + played[0].1, 1.05 + played[1].1);
        // Held 40 ms, 0.6 rad back up at 6 rad/s, then 0.5 rad down again to the head.
        let cycle = 0.040 + 0.6 / 6.0 + 0.5 / 6.0;
        assert!(second - first >= cycle - 0.002, "{first} then {second}");
        assert!(second - first <= cycle + 0.040, "{first} then {second}");
    }

    /// A head higher than the config says (the stick stops at 0.43 rad, short of the contact
    /// angle 0.5): no note is played, and the fault says how far the stick got.
    #[test]
    fn a_strike_that_never_meets_the_head_is_a_fault_not_a_note() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        c.note(note(&cfg, 38), Some(1000 * MS), 0, &mut |e| ev.push(e));
        let stick = cfg.joint_index("stick").unwrap().get();
        let mut servo = StickServo::new(0, 0.43);
        for k in 0..2000u64 {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            servo.tick(&mut c, stick, k, &mut ev);
        }
        assert_eq!(played(&ev), vec![]);
        let fault = ev.iter().find_map(|e| match e {
            RtEvent::Fault { joint, fault } => Some((*joint, *fault)),
            _ => None,
        });
        assert_eq!(
            fault,
            Some((
                Some(stick as JointIx),
                Fault::NoContact {
                    note: 38,
                    contact_mrad: 500,
                    reached_mrad: 430
                }
            ))
        );
        assert_eq!(c.output(stick).shaped, 0.0, "lifted all the same");
    }

    #[test]
    fn goals_stay_inside_the_servos_limits() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        c.set_servo_limits(0, -0.5, 0.5);
        let sh = cfg.joint_index("shoulder").unwrap();
        // Inside the config's limits [-1.2, 1.6], outside the servo's.
        c.apply(
            Command::move_to(&cfg, sh, 1.5, None).unwrap(),
            None,
            0,
            &mut |_, e| ev.push(e),
        );
        let outs = run(&mut c, 0, 2000, &mut ev);
        assert!(outs.iter().all(|o| o.goal <= 0.5 && o.goal >= -0.5));
        assert_eq!(outs.last().unwrap().goal, 0.5);
    }

    #[test]
    fn stop_holds_and_home_returns_to_rest() {
        let (mut c, _) = core();
        let mut ev = Vec::new();
        c.move_to(0, 1.0, None, &mut |e| ev.push(e));
        run(&mut c, 0, 100, &mut ev);
        c.stop();
        let held = c.output(0).reference;
        let outs = run(&mut c, 100, 1500, &mut ev);
        assert!(outs.iter().all(|o| o.reference == held));
        assert_eq!(outs.last().unwrap().shaped, held);
        c.home(&mut |e| ev.push(e));
        run(&mut c, 1600, 2000, &mut ev);
        assert!(c.is_settled());
        assert_eq!(c.output(0).shaped, 0.0);
    }

    #[test]
    fn a_future_tagged_move_starts_on_its_due_tick() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        let sh = cfg.joint_index("shoulder").unwrap();
        let mv = Command::move_to(&cfg, sh, 0.5, None).unwrap();
        assert_eq!(
            c.apply(mv, Some(UNIX0 + 300 * MS), 0, &mut |_, e| ev.push(e)),
            None
        );
        assert_eq!(c.released(), 0);
        let outs = run(&mut c, 0, 600, &mut ev);
        // The reference leaves 0 on the tick at 300 ms, one step of 3.45 rad/s x 1 ms.
        let first = outs.iter().position(|o| o.reference != 0.0).unwrap();
        assert_eq!(first, 300);
        assert!((outs[300].reference - 3.45e-3).abs() < 1e-12);
        assert_eq!(c.released(), 1);
        // A timetag already past runs at once (and counts as released).
        c.apply(mv, Some(UNIX0 + 10 * MS), 600 * MS, &mut |_, e| ev.push(e));
        assert_eq!(c.released(), 2);
    }

    #[test]
    fn a_held_torque_switch_is_returned_when_due_and_stop_drops_what_waits() {
        let (mut c, _) = core();
        let mut ev = Vec::new();
        let mut emit = |_, e| ev.push(e);
        assert_eq!(
            c.apply(Command::Torque(false), Some(UNIX0 + 10 * MS), 0, &mut emit),
            None
        );
        assert_eq!(c.advance(9 * MS, &mut emit).torque, None);
        assert_eq!(c.advance(10 * MS, &mut emit).torque, Some(false));
        // Held, then dropped by a stop: they are released too (the OSC side's count).
        for k in 1..=3 {
            c.apply(
                Command::Home,
                Some(UNIX0 + k * 100 * MS),
                20 * MS,
                &mut emit,
            );
        }
        assert_eq!(c.apply(Command::Stop, None, 20 * MS, &mut emit), None);
        assert_eq!(c.released(), 4);
        let moves_before = ev.len();
        run(&mut c, 20, 1000, &mut ev);
        assert!(
            !ev[moves_before..]
                .iter()
                .any(|e| matches!(e, RtEvent::Move { .. })),
            "a dropped /arm/home ran"
        );
        // The count reaches the OSC side through the telemetry.
        let t = Telemetry::new(4);
        c.publish(&t);
        assert_eq!(t.released(), 4);
    }

    #[test]
    fn a_timetagged_command_beyond_the_schedulers_room_is_dropped_and_reported() {
        let (mut c, _) = core();
        let mut ev = Vec::new();
        let mut emit = |_, e| ev.push(e);
        for _ in 0..=crate::control::schedule::HELD {
            c.apply(Command::Home, Some(UNIX0 + 100 * MS), 0, &mut emit);
        }
        // Released at once (so the OSC side's count stays right), and said.
        assert_eq!(c.released(), 1);
        assert_eq!(faults(&ev), [(None, Fault::TimetagQueueFull)]);
    }

    #[test]
    fn a_type_only_redesign_keeps_the_mode_the_core_runs_when_it_applies() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        let sh = cfg.joint_index("shoulder").unwrap();
        let vtol = cfg.joint(sh).shaper.unwrap().vtol;
        // Sent in this order: a type-only change due at 200 ms, then a full redesign due at
        // 100 ms. The type-only one keeps the mode of the redesign, which runs before it.
        c.apply(
            Command::shaper_type(sh, ShaperType::Zv),
            Some(UNIX0 + 200 * MS),
            0,
            &mut |_, e| ev.push(e),
        );
        c.apply(
            Command::shaper_design(&cfg, sh, ShaperType::Zvd, 8.5, 0.12).unwrap(),
            Some(UNIX0 + 100 * MS),
            0,
            &mut |_, e| ev.push(e),
        );
        run(&mut c, 0, 300, &mut ev);
        assert_eq!(shaper_changes(&ev), [("zvd", 8.5, 0.12), ("zv", 8.5, 0.12)]);
        assert_eq!(
            *c.joints[sh.get()].shaper.design(),
            ShaperType::Zv
                .design_with_tolerance(8.5, 0.12, vtol)
                .unwrap()
        );
        assert!(faults(&ev).is_empty());
    }

    #[test]
    fn shaper_changes_a_joint_cannot_take_are_faults_and_change_nothing() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        let elbow = cfg.joint_index("elbow").unwrap();
        let e = Some(elbow.get() as JointIx);
        let mut emit = |_, e| ev.push(e);
        // The elbow has no shaper: neither a type alone nor an enable can apply.
        c.apply(
            Command::shaper_type(elbow, ShaperType::Zv),
            None,
            0,
            &mut emit,
        );
        let enable = Command::ShaperEnable {
            joint: Some(elbow),
            enabled: true,
        };
        c.apply(enable, None, 0, &mut emit);
        assert_eq!(c.active_shaper(elbow), ActiveShaper::default());
        // Given a design, a type alone keeps its mode; EI refuses zeta 0.5 (its limit is 0.3).
        let zvd = Command::shaper_design(&cfg, elbow, ShaperType::Zvd, 12.0, 0.5).unwrap();
        c.apply(zvd, None, 0, &mut emit);
        c.apply(
            Command::shaper_type(elbow, ShaperType::Mzv),
            None,
            0,
            &mut emit,
        );
        c.apply(
            Command::shaper_type(elbow, ShaperType::Ei),
            None,
            0,
            &mut emit,
        );
        assert_eq!(
            faults(&ev),
            [
                (e, Fault::NoShaper),
                (e, Fault::NoShaper),
                (e, Fault::ShaperRefused)
            ]
        );
        assert_eq!(
            shaper_changes(&ev),
            [("zvd", 12.0, 0.5), ("mzv", 12.0, 0.5)]
        );
    }

    #[test]
    fn a_change_is_published_once_the_shaper_has_handed_over_to_it() {
        let (mut c, cfg) = core();
        let mut ev = Vec::new();
        let sh = cfg.joint_index("shoulder").unwrap();
        let t = Telemetry::new(4);
        let before = c.active_shaper(sh);
        assert_eq!(before.kind, Some(ShaperType::Zvd));
        c.publish(&t);
        // While the joint moves (at rest a change is in effect at once: the output is the rest
        // angle whatever the design).
        c.move_to(sh.get(), 1.0, None, &mut |e| ev.push(e));
        run(&mut c, 0, 200, &mut ev);
        c.apply(
            Command::shaper_design(&cfg, sh, ShaperType::Zv, 8.5, 0.12).unwrap(),
            None,
            200 * MS,
            &mut |_, e| ev.push(e),
        );
        c.publish(&t);
        assert_eq!(t.shaper(sh), (1, before), "published before it took effect");
        let mut k = 200;
        while c.active_shaper(sh) == before {
            c.advance(k * MS, &mut |_, e| ev.push(e));
            k += 1;
            assert!(k < 10_000, "never took effect");
        }
        // The hand-over from ZVD to ZV takes time (both in effect meanwhile), not one tick.
        assert!(k > 300, "{k}");
        let after = ActiveShaper {
            kind: Some(ShaperType::Zv),
            wn: 8.5,
            zeta: 0.12,
            enabled: true,
            scheduled: false,
        };
        assert_eq!(c.active_shaper(sh), after);
        c.publish(&t);
        assert_eq!(t.shaper(sh), (2, after));
        // Switching off is a change too; while switched off a redesign is in effect at once.
        c.set_shaping(Some(sh), false, &mut |e| ev.push(e));
        run(&mut c, k, 3000, &mut ev);
        assert!(!c.active_shaper(sh).enabled);
        let ei = Command::shaper_design(&cfg, sh, ShaperType::Ei, 8.0, 0.1).unwrap();
        c.apply(ei, None, 0, &mut |_, e| ev.push(e));
        assert_eq!(c.active_shaper(sh).kind, Some(ShaperType::Ei));
    }
}
