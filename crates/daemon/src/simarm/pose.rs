//! The simulated arm's pose as its servos step: every joint's load publishes its horn angle, so
//! that a load can depend on another joint (the drums under the stick on where the arm is, the
//! mount's inertia on the elbow).

use std::sync::Arc;

use dynamixel::sim::HornLoad;

use crate::cell::AtomicF64;
use crate::config::Config;

/// The horn angle of every joint, published by each servo's load as it steps.
#[derive(Debug)]
pub struct Pose(Box<[AtomicF64]>);

impl Pose {
    /// Every joint at its rest angle.
    pub fn at_rest(cfg: &Config) -> Arc<Pose> {
        Arc::new(Pose(
            cfg.joints.iter().map(|j| AtomicF64::new(j.rest)).collect(),
        ))
    }

    /// Joint `j`'s horn angle, rad.
    pub fn get(&self, j: usize) -> f64 {
        self.0[j].load()
    }

    pub(super) fn set(&self, j: usize, angle: f64) {
        self.0[j].store(angle);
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
