//! One `f64` shared between threads without a lock: the bits in an `AtomicU64`, so a reader
//! never sees half a write, and a store from the control thread is wait-free and allocates
//! nothing. The telemetry the control thread publishes and the simulated arm's shared angles
//! are made of it.

use std::sync::atomic::{AtomicU64, Ordering};

/// An `f64` any thread may read and write. Relaxed: each value stands alone (a reader wants the
/// latest, not an order with other values; what needs an order, like a shaper design of several
/// values, is published under a sequence count instead).
#[derive(Debug, Default)]
pub struct AtomicF64(AtomicU64);

impl AtomicF64 {
    /// A cell holding `v`.
    pub const fn new(v: f64) -> Self {
        AtomicF64(AtomicU64::new(v.to_bits()))
    }

    /// The value last stored.
    pub fn load(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }

    /// Replace the value.
    pub fn store(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_comes_back_bit_for_bit() {
        let c = AtomicF64::default();
        assert_eq!(c.load().to_bits(), 0.0f64.to_bits());
        for v in [1.5, -0.0, f64::MIN_POSITIVE, f64::INFINITY, -1e300] {
            c.store(v);
            assert_eq!(c.load().to_bits(), v.to_bits());
        }
        c.store(f64::NAN);
        assert!(c.load().is_nan());
        assert_eq!(AtomicF64::new(2.25).load(), 2.25);
    }

    #[test]
    fn a_value_written_on_one_thread_is_read_whole_on_another() {
        let c = std::sync::Arc::new(AtomicF64::new(0.0));
        let writer = {
            let c = c.clone();
            std::thread::spawn(move || {
                for i in 0..10_000 {
                    c.store(if i % 2 == 0 { 1.0 / 3.0 } else { -7.25e-10 });
                }
            })
        };
        for _ in 0..10_000 {
            let v = c.load();
            assert!(v == 0.0 || v == 1.0 / 3.0 || v == -7.25e-10, "{v}");
        }
        writer.join().unwrap();
    }
}
