use super::*;
use crate::command::Note;
use crate::config::{Config, MidiNote, ShaperType};

const MS: u64 = 1_000_000;
/// Unix time at core time 0, the virtual clock's origin.
const UNIX0: u64 = 1_765_000_000_000_000_000;

fn midi(n: u8) -> MidiNote {
    MidiNote::new(n).unwrap()
}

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
        outs.push(c.output(JointIndex::new(0)));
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

fn faults(events: &[RtEvent]) -> Vec<(Option<JointIndex>, Fault)> {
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
    c.joints[0].move_to(1.45, None, &mut |e| ev.push(e));
    let outs = run(&mut c, 0, 1000, &mut ev);
    for o in &outs {
        assert_eq!(o.shaped, o.reference);
    }
    // 1.45 / 3.45 = 0.4203 s.
    let arrive = outs.iter().position(|o| o.shaped == 1.45).unwrap();
    assert_eq!(arrive, 420);

    let (mut c, _) = core();
    c.joints[0].move_to(1.45, None, &mut |e| ev.push(e));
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
    c.joints[sh.get()].move_to(1.45, None, &mut |e| ev.push(e));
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
    c.joints[sh.get()].move_to(0.0, None, &mut |e| ev.push(e));
    let outs = run(&mut c, 2100, 2000, &mut ev);
    let (mut fresh, _) = core();
    fresh.reset_to(&[1.45, 0.0, 0.0, 0.0]);
    fresh.joints[sh.get()].move_to(0.0, None, &mut |e| ev.push(e));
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
    c.joints[sh.get()].move_to(1.45, None, &mut |e| ev.push(e));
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
    fn tick(&mut self, c: &mut ControlCore, stick: JointIndex, k: u64, ev: &mut Vec<RtEvent>) {
        self.history.push_back(c.output(stick).shaped);
        if self.history.len() > self.delay + 1 {
            self.history.pop_front();
        }
        if !k.is_multiple_of(5) {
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

fn played(ev: &[RtEvent]) -> Vec<(MidiNote, f64)> {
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
    let stick = cfg.joint_index("stick").unwrap();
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
    assert_eq!(played[0].0, midi(38));
    assert!(played[0].1.abs() <= 1e-3, "lateness {} s", played[0].1);
    // The schedule is logged in Unix time, like the timetag it came with.
    assert!(ev.contains(&RtEvent::NoteScheduled {
        note: midi(38),
        velocity: 100,
        due_unix_ns: UNIX0 + 2000 * MS
    }));
    // The pose arrived by then too (shoulder 0.35 rad, shaped), and the stick came back up.
    assert_eq!(c.output(JointIndex::new(0)).shaped, 0.35);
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
    let stick = cfg.joint_index("stick").unwrap();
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
    let stick = cfg.joint_index("stick").unwrap();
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
    let (sh, st) = (cfg.joint(JointIndex::new(0)), cfg.joint(stick));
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
    let stick = cfg.joint_index("stick").unwrap();
    let mut servo = StickServo::new(0, 0.42);
    let mut left = None;
    for k in 0..4000u64 {
        c.advance(k * MS, &mut |_, e| ev.push(e));
        if k > 1000 && left.is_none() && c.output(JointIndex::new(0)).reference > -0.3 {
            left = Some(k);
        }
        servo.head = if k < 1600 { 0.42 } else { 0.5 };
        servo.tick(&mut c, stick, k, &mut ev);
    }
    // The hi-hat's contact at 1.5 s (this servo follows at once: the stick's lag early),
    // held 30 ms: the snare's pose starts then.
    let lag = cfg.joint(stick).lag_s();
    let left = left.unwrap() as f64 * 1e-3;
    let free = 1.5 + 0.030;
    assert!((left - free).abs() <= 0.002, "left the hi-hat at {left} s");
    let played = played(&ev);
    assert_eq!(
        played.iter().map(|p| p.0).collect::<Vec<_>>(),
        vec![midi(42), midi(38)]
    );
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
    let stick = cfg.joint_index("stick").unwrap();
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
    let stick = cfg.joint_index("stick").unwrap();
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
            Some(stick),
            Fault::NoContact {
                note: midi(38),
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
    c.set_servo_limits(JointIndex::new(0), -0.5, 0.5);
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
    c.joints[0].move_to(1.0, None, &mut |e| ev.push(e));
    run(&mut c, 0, 100, &mut ev);
    c.stop();
    let held = c.output(JointIndex::new(0)).reference;
    let outs = run(&mut c, 100, 1500, &mut ev);
    assert!(outs.iter().all(|o| o.reference == held));
    assert_eq!(outs.last().unwrap().shaped, held);
    c.home(&mut |e| ev.push(e));
    run(&mut c, 1600, 2000, &mut ev);
    assert!(c.is_settled());
    assert_eq!(c.output(JointIndex::new(0)).shaped, 0.0);
}

#[test]
fn a_type_only_redesign_keeps_the_mode_the_core_runs_when_it_applies() {
    let (mut c, cfg) = core();
    let mut ev = Vec::new();
    let sh = cfg.joint_index("shoulder").unwrap();
    let vtol = cfg.joint(sh).shaper.unwrap().vtol;
    // A full redesign at 100 ms, then a type-only change at 200 ms (as the supervisor hands
    // them over when their timetags come due): the type-only one keeps the redesign's mode.
    run(&mut c, 0, 100, &mut ev);
    c.apply(
        Command::shaper_design(&cfg, sh, ShaperType::Zvd, 8.5, 0.12).unwrap(),
        None,
        100 * MS,
        &mut |_, e| ev.push(e),
    );
    run(&mut c, 100, 100, &mut ev);
    c.apply(
        Command::shaper_type(sh, ShaperType::Zv),
        None,
        200 * MS,
        &mut |_, e| ev.push(e),
    );
    run(&mut c, 200, 100, &mut ev);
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
    let e = Some(elbow);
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
    c.joints[sh.get()].move_to(1.0, None, &mut |e| ev.push(e));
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
