//! How the simulated mount changes during a run (`sim.drift`): the socket is strapped on a
//! person, foam compresses, straps loosen, the wearer tenses and relaxes, so the mount a shaper
//! was designed for is not the mount an hour later. The simulated mount's natural frequency and
//! damping ratio are the configured ones times the factors of [`Drift::factors`] at the
//! simulated time since the start: a ramp, a step, or a slow random walk (seeded, so a run
//! repeats).

use rand::rngs::SmallRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::config::DriftConfig;

/// The random walk's knots are this far apart (s); between them the factors are interpolated,
/// so the mount changes smoothly.
pub const WALK_KNOT_S: f64 = 1.0;

/// The drift of one run, stepped forward in simulated time.
#[derive(Debug)]
pub struct Drift {
    cfg: DriftConfig,
    /// The random walk's knots so far: the logs of the wn and zeta factors at `k * WALK_KNOT_S`.
    knots: Vec<(f64, f64)>,
    walk: Option<(SmallRng, Normal<f64>, Normal<f64>)>,
}

impl Drift {
    /// The drift `cfg` describes.
    pub fn new(cfg: DriftConfig) -> Drift {
        let walk = match cfg {
            DriftConfig::Walk {
                wn_rms,
                zeta_rms,
                tau_s,
                seed,
            } => {
                // Increments per knot whose variance adds up to rms^2 over tau_s.
                let per = (WALK_KNOT_S / tau_s).sqrt();
                let n = |rms: f64| Normal::new(0.0, rms * per).ok();
                n(wn_rms)
                    .zip(n(zeta_rms))
                    .map(|(w, z)| (SmallRng::seed_from_u64(seed), w, z))
            }
            _ => None,
        };
        Drift {
            cfg,
            knots: vec![(0.0, 0.0)],
            walk,
        }
    }

    /// The factors (wn, zeta) at `t_s` seconds of simulated time. Walks are drawn as time
    /// goes, so call it with times that mostly increase (any time is answered).
    pub fn factors(&mut self, t_s: f64) -> (f64, f64) {
        let t = t_s.max(0.0);
        match self.cfg {
            DriftConfig::None => (1.0, 1.0),
            DriftConfig::Ramp {
                wn,
                zeta,
                start_s,
                over_s,
            } => {
                let f = ((t - start_s) / over_s).clamp(0.0, 1.0);
                (1.0 + (wn - 1.0) * f, 1.0 + (zeta - 1.0) * f)
            }
            DriftConfig::Step { wn, zeta, at_s } => {
                if t >= at_s {
                    (wn, zeta)
                } else {
                    (1.0, 1.0)
                }
            }
            DriftConfig::Walk { .. } => {
                let k = (t / WALK_KNOT_S).floor() as usize;
                while self.knots.len() <= k + 1 {
                    let (w, z) = *self.knots.last().expect("the first knot is there");
                    let (dw, dz) = match &mut self.walk {
                        Some((rng, nw, nz)) => (nw.sample(rng), nz.sample(rng)),
                        None => (0.0, 0.0),
                    };
                    self.knots.push((w + dw, z + dz));
                }
                let f = t / WALK_KNOT_S - k as f64;
                let (a, b) = (self.knots[k], self.knots[k + 1]);
                ((a.0 + (b.0 - a.0) * f).exp(), (a.1 + (b.1 - a.1) * f).exp())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_goes_from_the_mount_to_its_factors_over_its_time() {
        let mut d = Drift::new(DriftConfig::Ramp {
            wn: 0.9,
            zeta: 1.2,
            start_s: 10.0,
            over_s: 100.0,
        });
        assert_eq!(d.factors(0.0), (1.0, 1.0));
        assert_eq!(d.factors(10.0), (1.0, 1.0));
        let (w, z) = d.factors(60.0);
        assert!(
            (w - 0.95).abs() < 1e-12 && (z - 1.1).abs() < 1e-12,
            "{w} {z}"
        );
        assert_eq!(d.factors(110.0), (0.9, 1.2));
        assert_eq!(d.factors(1e6), (0.9, 1.2));
    }

    #[test]
    fn a_step_changes_the_mount_at_its_instant() {
        let mut d = Drift::new(DriftConfig::Step {
            wn: 0.9,
            zeta: 1.0,
            at_s: 5.0,
        });
        assert_eq!(d.factors(4.999), (1.0, 1.0));
        assert_eq!(d.factors(5.0), (0.9, 1.0));
    }

    fn walk(seed: u64) -> Drift {
        Drift::new(DriftConfig::Walk {
            wn_rms: 0.05,
            zeta_rms: 0.1,
            tau_s: 100.0,
            seed,
        })
    }

    /// The walk repeats with its seed, is continuous, and its log factor's spread after tau_s
    /// is the configured rms (over 400 seeds: within 10 %, about 3 standard errors).
    #[test]
    fn a_walk_repeats_with_its_seed_and_spreads_by_its_rms_over_tau() {
        let (mut a, mut b) = (walk(7), walk(7));
        for k in 0..2000 {
            let t = k as f64 * 0.1;
            assert_eq!(a.factors(t), b.factors(t));
        }
        let mut c = walk(7);
        let (mut last, mut jump) = (c.factors(0.0), 0.0f64);
        for k in 1..20_000 {
            let now = c.factors(k as f64 * 0.01);
            jump = jump.max((now.0 / last.0).ln().abs());
            last = now;
        }
        assert!(jump < 0.01, "a 10 ms step changed wn by {jump} (log)");
        let spread = |pick: fn((f64, f64)) -> f64| {
            let xs: Vec<f64> = (0..400)
                .map(|s| pick(walk(s).factors(100.0)).ln())
                .collect();
            (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt()
        };
        let (w, z) = (spread(|f| f.0), spread(|f| f.1));
        assert!((w / 0.05 - 1.0).abs() < 0.1, "wn log rms {w}");
        assert!((z / 0.1 - 1.0).abs() < 0.1, "zeta log rms {z}");
    }

    #[test]
    fn no_drift_is_the_mount_as_configured() {
        let mut d = Drift::new(DriftConfig::None);
        assert_eq!(d.factors(123.0), (1.0, 1.0));
    }
}
