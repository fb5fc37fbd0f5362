//! What the control thread publishes for the OSC thread, shared without locks: the latest
//! per-joint values the telemetry task sends to the music software, the shaper design each joint
//! runs (the control core owns it; the OSC side only reads it here), and how many timetagged
//! commands the core has released (the OSC side's flow control for the core's scheduler).
//!
//! Each value is one [`AtomicF64`]; NaN is the "not valid" mark, so the
//! value and its validity are one word and can never be seen torn apart. A shaper design is
//! several words, published under a sequence count (a seqlock) that readers check. Stores are
//! wait-free and allocation-free, fit for the control thread.

use std::sync::atomic::{fence, AtomicU64, Ordering};

use shaper::ShaperType;

use crate::cell::AtomicF64;
use crate::config::JointIndex;

/// A joint's shaper design as the core runs it: the type (`None` = the joint has no shaper),
/// its mode and whether shaping is on.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActiveShaper {
    /// The shaper type, if the joint has one.
    pub kind: Option<ShaperType>,
    /// Design natural frequency, rad/s (0 without a shaper).
    pub wn: f64,
    /// Design damping ratio (0 without a shaper).
    pub zeta: f64,
    /// Shaping on.
    pub enabled: bool,
    /// Designed by the joint's pose schedule (it follows the pose), not by a command.
    pub scheduled: bool,
}

/// One shared value, NaN while there is none.
#[derive(Debug)]
struct Slot(AtomicF64);

impl Slot {
    fn new() -> Self {
        Slot(AtomicF64::new(f64::NAN))
    }

    fn store(&self, v: f64) {
        self.0.store(if v.is_finite() { v } else { f64::NAN });
    }

    fn load(&self) -> Option<f64> {
        let v = self.0.load();
        v.is_finite().then_some(v)
    }
}

/// One joint's shaper design, written by one thread (the control thread) and read by others.
///
/// `seq` is odd while a write is under way and counts writes (two per write); a reader that sees
/// it odd or changed across its reads tries again.
#[derive(Debug, Default)]
struct ShaperSlot {
    seq: AtomicU64,
    /// Bit 8: enabled; bits 0..8: 0 = no shaper, else 1 + the type's place in [`ShaperType::ALL`].
    kind: AtomicU64,
    wn: AtomicF64,
    zeta: AtomicF64,
}

const ENABLED_BIT: u64 = 1 << 8;
/// The bit of the packed kind that says the design follows the pose schedule.
const SCHEDULED_BIT: u64 = 1 << 9;

impl ShaperSlot {
    fn encode(s: &ActiveShaper) -> u64 {
        let kind = s.kind.map_or(0, |k| {
            1 + ShaperType::ALL.iter().position(|&t| t == k).unwrap_or(0) as u64
        });
        kind | if s.enabled { ENABLED_BIT } else { 0 } | if s.scheduled { SCHEDULED_BIT } else { 0 }
    }

    /// Publish `s` if it differs from what is published (only the single writer calls this).
    fn store(&self, s: &ActiveShaper) {
        let kind = Self::encode(s);
        let same = self.kind.load(Ordering::Relaxed) == kind
            && self.wn.load().to_bits() == s.wn.to_bits()
            && self.zeta.load().to_bits() == s.zeta.to_bits();
        if same && self.seq.load(Ordering::Relaxed) != 0 {
            return;
        }
        let seq = self.seq.load(Ordering::Relaxed);
        self.seq.store(seq + 1, Ordering::Relaxed);
        fence(Ordering::Release);
        self.kind.store(kind, Ordering::Relaxed);
        self.wn.store(s.wn);
        self.zeta.store(s.zeta);
        self.seq.store(seq + 2, Ordering::Release);
    }

    /// The published design and its version (0 = never published), or `None` while a write is
    /// under way.
    fn try_load(&self) -> Option<(u64, ActiveShaper)> {
        let before = self.seq.load(Ordering::Acquire);
        if before % 2 == 1 {
            return None;
        }
        let kind = self.kind.load(Ordering::Relaxed);
        let wn = self.wn.load();
        let zeta = self.zeta.load();
        fence(Ordering::Acquire);
        if self.seq.load(Ordering::Relaxed) != before {
            return None;
        }
        let code = (kind & 0xff) as usize;
        let shaper = ActiveShaper {
            kind: code
                .checked_sub(1)
                .and_then(|i| ShaperType::ALL.get(i).copied()),
            wn,
            zeta,
            enabled: kind & ENABLED_BIT != 0,
            scheduled: kind & SCHEDULED_BIT != 0,
        };
        Some((before / 2, shaper))
    }
}

/// Per joint: the servo's present position, the measured (IMU or simulated) link angle and the
/// shaper design in effect.
#[derive(Debug)]
struct JointSlots {
    position: Slot,
    link: Slot,
    shaper: ShaperSlot,
}

/// The shared telemetry of every joint of a config, indexed by [`JointIndex`].
#[derive(Debug)]
pub struct Telemetry {
    joints: Box<[JointSlots]>,
    released: AtomicU64,
}

impl Telemetry {
    /// Telemetry for `joints` joints, every value invalid until stored.
    pub fn new(joints: usize) -> Self {
        let joints = (0..joints)
            .map(|_| JointSlots {
                position: Slot::new(),
                link: Slot::new(),
                shaper: ShaperSlot::default(),
            })
            .collect();
        Telemetry {
            joints,
            released: AtomicU64::new(0),
        }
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

    /// Publish the shaper design fully in effect on a joint (from the control thread; a store
    /// of what is already published changes nothing, so it may be called every tick).
    pub fn set_shaper(&self, joint: JointIndex, shaper: &ActiveShaper) {
        self.joints[joint.get()].shaper.store(shaper);
    }

    /// The shaper design in effect on a joint, with a version that grows with every change
    /// (0 until the control thread first publishes).
    pub fn shaper(&self, joint: JointIndex) -> (u64, ActiveShaper) {
        let slot = &self.joints[joint.get()].shaper;
        loop {
            if let Some(v) = slot.try_load() {
                return v;
            }
            std::hint::spin_loop();
        }
    }

    /// Publish how many timetagged commands the control core has released so far (run when
    /// due, or dropped by a stop).
    pub fn set_released(&self, released: u64) {
        self.released.store(released, Ordering::Release);
    }

    /// Timetagged commands the control core has released so far.
    pub fn released(&self) -> u64 {
        self.released.load(Ordering::Acquire)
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

    fn design(k: u32) -> ActiveShaper {
        ActiveShaper {
            kind: Some(ShaperType::ALL[k as usize % ShaperType::ALL.len()]),
            wn: f64::from(k),
            zeta: f64::from(k) * 1e-6,
            enabled: k.is_multiple_of(2),
            scheduled: k.is_multiple_of(3),
        }
    }

    #[test]
    fn a_shaper_design_is_versioned_and_a_repeated_store_is_no_change() {
        let t = Telemetry::new(2);
        let j = JointIndex::new(1);
        assert_eq!(t.shaper(j).0, 0);
        t.set_shaper(j, &design(3));
        assert_eq!(t.shaper(j), (1, design(3)));
        t.set_shaper(j, &design(3));
        assert_eq!(t.shaper(j).0, 1);
        let none = ActiveShaper {
            kind: None,
            wn: 0.0,
            zeta: 0.0,
            enabled: false,
            scheduled: false,
        };
        t.set_shaper(j, &none);
        assert_eq!(t.shaper(j), (2, none));
        // Publishing "no shaper" first still counts as a publication.
        t.set_shaper(JointIndex::new(0), &none);
        assert_eq!(t.shaper(JointIndex::new(0)), (1, none));
    }

    #[test]
    fn a_reader_never_sees_a_design_torn_between_two_stores() {
        let t = Arc::new(Telemetry::new(1));
        let j = JointIndex::new(0);
        let writer = {
            let t = Arc::clone(&t);
            std::thread::spawn(move || {
                for k in 1..50_000u32 {
                    t.set_shaper(j, &design(k));
                }
            })
        };
        let mut last = 0;
        while !writer.is_finished() {
            let (version, d) = t.shaper(j);
            if version > 0 {
                // Every field from the same store.
                assert_eq!(d, design(d.wn as u32));
                assert!(version >= last);
                last = version;
            }
        }
        writer.join().unwrap();
        assert_eq!(t.shaper(j), (49_999, design(49_999)));
    }
}
