//! The latest per-joint values the telemetry task sends to the music software, shared between the
//! control thread (which stores) and the OSC thread (which reads) without locks.
//!
//! Each value is one `AtomicU64` holding the bits of an `f64`; NaN is the "not valid" mark, so the
//! value and its validity are one word and can never be seen torn apart. Stores are wait-free and
//! allocation-free, fit for the control thread.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::config::JointIndex;

/// The bits stored for "no value yet / not valid".
const INVALID: u64 = f64::NAN.to_bits();

/// One shared value.
#[derive(Debug)]
struct Slot(AtomicU64);

impl Slot {
    fn new() -> Self {
        Slot(AtomicU64::new(INVALID))
    }

    fn store(&self, v: f64) {
        let bits = if v.is_finite() { v.to_bits() } else { INVALID };
        self.0.store(bits, Ordering::Relaxed);
    }

    fn load(&self) -> Option<f64> {
        let v = f64::from_bits(self.0.load(Ordering::Relaxed));
        v.is_finite().then_some(v)
    }
}

/// Per joint: the servo's present position and the measured (IMU or simulated) link angle.
#[derive(Debug)]
struct JointSlots {
    position: Slot,
    link: Slot,
}

/// The shared telemetry of every joint of a config, indexed by [`JointIndex`].
#[derive(Debug)]
pub struct Telemetry {
    joints: Box<[JointSlots]>,
}

impl Telemetry {
    /// Telemetry for `joints` joints, every value invalid until stored.
    pub fn new(joints: usize) -> Self {
        let joints = (0..joints)
            .map(|_| JointSlots {
                position: Slot::new(),
                link: Slot::new(),
            })
            .collect();
        Telemetry { joints }
    }

    /// Store a joint's present position (rad); a non-finite value marks it invalid.
    pub fn set_position(&self, joint: JointIndex, angle: f64) {
        self.joints[joint.get()].position.store(angle);
    }

    /// Store a joint's measured link angle (rad); a non-finite value marks it invalid.
    pub fn set_link(&self, joint: JointIndex, angle: f64) {
        self.joints[joint.get()].link.store(angle);
    }

    /// Mark a joint's position invalid (the bus is gone, the servo does not answer).
    pub fn clear_position(&self, joint: JointIndex) {
        self.set_position(joint, f64::NAN);
    }

    /// The last valid present position (rad).
    pub fn position(&self, joint: JointIndex) -> Option<f64> {
        self.joints[joint.get()].position.load()
    }

    /// The last valid link angle (rad).
    pub fn link(&self, joint: JointIndex) -> Option<f64> {
        self.joints[joint.get()].link.load()
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether there are no joints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn values_are_invalid_until_stored_and_non_finite_invalidates() {
        let t = Telemetry::new(2);
        let j = JointIndex::new(1);
        assert_eq!(t.position(j), None);
        t.set_position(j, 0.25);
        t.set_link(j, -0.5);
        assert_eq!((t.position(j), t.link(j)), (Some(0.25), Some(-0.5)));
        assert_eq!(t.position(JointIndex::new(0)), None);
        t.set_link(j, f64::INFINITY);
        assert_eq!(t.link(j), None);
        t.clear_position(j);
        assert_eq!(t.position(j), None);
    }

    #[test]
    fn a_reader_never_sees_a_value_that_was_not_stored() {
        let t = Arc::new(Telemetry::new(1));
        let j = JointIndex::new(0);
        let writer = {
            let t = Arc::clone(&t);
            std::thread::spawn(move || {
                for i in 0..100_000u32 {
                    t.set_position(j, f64::from(i) * 1e-3);
                }
            })
        };
        let mut last = -1.0;
        while !writer.is_finished() {
            if let Some(v) = t.position(j) {
                assert!(
                    v >= last && (v * 1e3 - (v * 1e3).round()).abs() < 1e-6,
                    "{v}"
                );
                last = v;
            }
        }
        writer.join().unwrap();
        assert_eq!(t.position(j), Some(99_999.0 * 1e-3));
    }
}
