//! Drum heads for the simulated arm: a striking joint's stick meets a stiff, damped head at the
//! contact angle of the note whose pose the arm is in, bounces, and is held there by its servo;
//! each contact's true (simulated) time is logged on `/sim/contact`, the truth a test compares
//! the daemon's own estimate of the contact with.
//!
//! The drum under the stick is found from the pose: every joint's load publishes its horn angle
//! ([`Pose`], through [`Probed`]), and a head is there when each joint of its note's pose is within
//! [`POSE_TOLERANCE`] of the pose's angle (notes sharing a pose share the first one's head). In
//! between drums the stick swings through the air.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use dynamixel::sim::HornLoad;
use thirdarm_log::ContactMsg;

use super::SimClock;
use crate::config::Config;
use crate::logger::{LogSender, Record};

/// How far (rad) each posed joint may be from a note's pose for its drum to be under the stick:
/// a drum head of 35 cm seen from a 60 cm arm spans about 0.3 rad.
pub const POSE_TOLERANCE: f64 = 0.15;
/// The head's stiffness against the stick (N·m/rad): with the servo's reflected inertia of
/// 0.005 kg·m² a contact mode of 1000 rad/s, stable at the simulator's 0.25 ms step (below
/// 8000 rad/s), and pressed by the servo's full 6 N·m it gives 1.2 mrad, under a position tick.
pub const STIFFNESS: f64 = 5000.0;
/// The head's damping (N·m·s/rad): a damping ratio of 0.2 on that mode, so a stick bounces off
/// at about half its speed, as off a tuned drum.
pub const DAMPING: f64 = 2.0;

/// The horn angle of every joint (f64 bits), published by each servo's load as it steps.
#[derive(Debug)]
pub struct Pose(Box<[AtomicU64]>);

impl Pose {
    /// Every joint at its rest angle.
    pub fn at_rest(cfg: &Config) -> Arc<Pose> {
        Arc::new(Pose(
            cfg.joints
                .iter()
                .map(|j| AtomicU64::new(j.rest.to_bits()))
                .collect(),
        ))
    }

    /// Joint `j`'s horn angle, rad.
    pub fn get(&self, j: usize) -> f64 {
        f64::from_bits(self.0[j].load(Ordering::Relaxed))
    }

    fn set(&self, j: usize, angle: f64) {
        self.0[j].store(angle.to_bits(), Ordering::Relaxed);
    }
}

/// A joint's load that also publishes the joint's horn angle in the [`Pose`].
pub struct Probed {
    pose: Arc<Pose>,
    joint: usize,
    inner: Box<dyn HornLoad>,
}

impl Probed {
    /// `inner` on joint `joint`, publishing into `pose`.
    pub fn new(pose: Arc<Pose>, joint: usize, inner: Box<dyn HornLoad>) -> Self {
        Probed { pose, joint, inner }
    }
}

impl HornLoad for Probed {
    fn step(&mut self, dt: f64, horn: f64, velocity: f64) -> f64 {
        self.pose.set(self.joint, horn);
        self.inner.step(dt, horn, velocity)
    }
}

/// One drum: where the arm must be, and the angle its head stops the stick at.
#[derive(Debug, Clone, PartialEq)]
struct Head {
    /// The first note of the map with this head.
    note: u8,
    pose: Vec<(usize, f64)>,
    contact: f64,
    /// +1 when the stick strikes towards larger angles.
    direction: f64,
}

/// The drum heads under one striking joint.
pub struct DrumHeads {
    joint: usize,
    name: String,
    heads: Vec<Head>,
    pose: Arc<Pose>,
    log: Option<LogSender>,
    clock: SimClock,
    /// The last step's simulated time (ns) and horn angle.
    last: Option<(u64, f64)>,
    /// Whether the stick is on a head.
    touching: bool,
}

impl DrumHeads {
    /// The heads of the config's notes struck by `joint`, or `None` when no note strikes with it.
    /// With `log`, every contact is logged on `/sim/contact`.
    pub fn for_joint(
        cfg: &Config,
        joint: usize,
        pose: Arc<Pose>,
        log: Option<LogSender>,
    ) -> Option<Self> {
        let rest = cfg.joints[joint].rest;
        let mut heads: Vec<Head> = Vec::new();
        for n in &cfg.notes {
            let Some(s) = n.strike.filter(|s| s.joint.get() == joint) else {
                continue;
            };
            let pose: Vec<(usize, f64)> = n.pose.iter().map(|&(j, a)| (j.get(), a)).collect();
            if heads.iter().any(|h| h.pose == pose) {
                continue;
            }
            heads.push(Head {
                note: n.note,
                pose,
                contact: s.contact,
                direction: (s.down - rest).signum(),
            });
        }
        (!heads.is_empty()).then(|| DrumHeads {
            joint,
            name: cfg.joints[joint].name.clone(),
            heads,
            pose,
            log,
            clock: SimClock::default(),
            last: None,
            touching: false,
        })
    }

    /// The head under the stick in the present pose.
    fn under(&self) -> Option<&Head> {
        self.heads.iter().find(|h| {
            h.pose
                .iter()
                .all(|&(j, a)| (self.pose.get(j) - a).abs() <= POSE_TOLERANCE)
        })
    }
}

impl HornLoad for DrumHeads {
    fn step(&mut self, dt: f64, horn: f64, velocity: f64) -> f64 {
        if !dt.is_finite() || dt <= 0.0 {
            return 0.0;
        }
        let now_ns = self.clock.elapsed_ns;
        let last = self.last.replace((now_ns, horn));
        let wall = crate::rt::unix_ns();
        self.clock.advance((dt * 1e9).round() as u64, wall);
        let Some(head) = self.under().cloned() else {
            self.touching = false;
            return 0.0;
        };
        let into = (horn - head.contact) * head.direction;
        if into <= 0.0 {
            self.touching = false;
            return 0.0;
        }
        if !std::mem::replace(&mut self.touching, true) {
            // The instant the horn passed the head's angle, between the last step and this one.
            let t_ns = match last {
                Some((t, h)) if h != horn && (h - head.contact) * head.direction <= 0.0 => {
                    let f = (head.contact - h) / (horn - h);
                    t + (f * (now_ns - t) as f64).round() as u64
                }
                _ => now_ns,
            };
            if let Some(log) = &self.log {
                log.send(Record::Contact {
                    t_ns: self.clock.unix_at(t_ns),
                    msg: ContactMsg {
                        joint: self.name.clone(),
                        note: head.note,
                        angle: head.contact,
                        speed: velocity * head.direction,
                    },
                });
            }
        }
        let push = (STIFFNESS * into + DAMPING * velocity * head.direction).max(0.0);
        -head.direction * push
    }
}

impl std::fmt::Debug for DrumHeads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrumHeads")
            .field("joint", &self.joint)
            .field("heads", &self.heads)
            .finish_non_exhaustive()
    }
}
