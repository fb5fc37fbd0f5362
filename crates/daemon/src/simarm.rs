//! The simulated 3rdArm of `thirdarm run --sim`: four MX-64(2.0) servos behind a pseudo-terminal
//! (the daemon reaches them through the same serial code as hardware), the shoulder on an elastic
//! mount whose link angle is reported as if by an IMU.
//!
//! The mount is the paper's forced model, `th'' + 2 zeta wn th' + wn^2 th = wn^2 u` with `u` the
//! horn angle, stepped exactly by `shaper`'s [`DiscretePlant`]; its spring pulls back on the horn
//! with `J wn^2 (th - u)` so that present current shows the load.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use dynamixel::sim::{HornLoad, PtySim, PtySimHandle, SimServoConfig};
use shaper::{DiscretePlant, Hold, SecondOrder};

use crate::config::Config;
use crate::logger::{LogSender, Record};

/// Inertia of the links on the mount seen at the shoulder, kg·m² (small against the servo, so the
/// horn follows its goal and the mode seen from the command is the mount's).
pub const LINK_INERTIA: f64 = 0.02;
/// Name of the simulator's serving thread (given by the `dynamixel` crate).
pub const SERVER_THREAD: &str = "dxl-pty-sim";
/// Rate of the simulated IMU, Hz.
pub const IMU_HZ: f64 = 500.0;

/// The latest simulated link angle, readable from any thread (f64 bits).
#[derive(Debug, Default)]
pub struct LinkAngle(AtomicU64);

impl LinkAngle {
    /// The angle, rad.
    pub fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
    fn set(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
}

/// The elastic mount on a servo horn.
pub struct ElasticMount {
    model: SecondOrder,
    plant: Option<(f64, DiscretePlant)>,
    angle: Arc<LinkAngle>,
    imu: Option<(LogSender, usize)>,
    since_sample: f64,
}

impl ElasticMount {
    /// A mount of natural frequency `wn` (rad/s) and damping `zeta`, at rest at `position`.
    /// With `imu`, link angles are logged at [`IMU_HZ`] as `/joint/{name}/link` of that joint.
    pub fn new(
        wn: f64,
        zeta: f64,
        position: f64,
        imu: Option<(LogSender, usize)>,
    ) -> Result<(Self, Arc<LinkAngle>), shaper::ShaperError> {
        let model = SecondOrder::new(wn, zeta)?;
        let angle = Arc::new(LinkAngle::default());
        angle.set(position);
        Ok((
            Self {
                model,
                plant: None,
                angle: angle.clone(),
                imu,
                since_sample: 0.0,
            },
            angle,
        ))
    }
}

impl HornLoad for ElasticMount {
    fn step(&mut self, dt: f64, horn: f64, _horn_velocity: f64) -> f64 {
        if dt.is_nan() || dt <= 0.0 {
            return 0.0;
        }
        let model = self.model;
        let start = self.angle.get();
        // Re-discretise only when the simulator changes its step.
        let plant = match &mut self.plant {
            Some((d, p)) if *d == dt => p,
            slot => {
                let (position, velocity, input) = match slot {
                    Some((_, p)) => (p.position(), p.velocity(), p.input()),
                    None => (start, 0.0, horn),
                };
                let mut p = match model.discretize(dt, Hold::First) {
                    Ok(p) => p,
                    Err(_) => return 0.0,
                };
                p.set_state(position, velocity, input);
                &mut slot.insert((dt, p)).1
            }
        };
        let link = plant.step(horn);
        self.angle.set(link);
        self.since_sample += dt;
        if self.since_sample >= 1.0 / IMU_HZ {
            self.since_sample -= 1.0 / IMU_HZ;
            if let Some((log, joint)) = &self.imu {
                log.send(Record::Link {
                    t_ns: crate::rt::unix_ns(),
                    joint: *joint,
                    angle: link,
                });
            }
        }
        LINK_INERTIA * model.wn() * model.wn() * (link - horn)
    }
}

/// A running simulated arm.
pub struct SimArm {
    /// The pseudo-terminal servos.
    pub pty: PtySimHandle,
    /// The mount's link angle.
    pub link: Arc<LinkAngle>,
}

/// Serve the config's servos on a pty at `link_path`, the mount on `cfg.sim.mount_joint`.
pub fn spawn(cfg: &Config, link_path: &Path, imu: Option<LogSender>) -> anyhow::Result<SimArm> {
    let servos: Vec<SimServoConfig> = cfg
        .joints
        .iter()
        .map(|j| {
            let mut s = SimServoConfig::mx64(j.id);
            s.initial_position_rad = j.rest;
            s
        })
        .collect();
    let mount_ix = cfg.sim.mount_joint.get();
    let mount_joint = &cfg.joints[mount_ix];
    let (mount, link) = ElasticMount::new(
        cfg.sim.mount_wn,
        cfg.sim.mount_zeta,
        mount_joint.rest,
        imu.map(|s| (s, mount_ix)),
    )?;
    let loads: Vec<(u8, Box<dyn HornLoad>)> = vec![(mount_joint.id, Box::new(mount))];
    let pty = PtySim::spawn(link_path, servos, cfg.bus.baud, loads)?;
    Ok(SimArm { pty, link })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mount_rings_at_its_frequency_and_settles_on_the_horn() {
        let (mut m, link) = ElasticMount::new(9.62, 0.1, 0.0, None).unwrap();
        let dt = 0.25e-3;
        let mut peak = 0.0f64;
        let mut last = 0.0;
        let mut crossings = Vec::new();
        // Step the horn to 1 rad and watch the link.
        for k in 0..(6.0 / dt) as usize {
            m.step(dt, 1.0, 0.0);
            let y = link.get();
            peak = peak.max(y);
            if (last - 1.0) < 0.0 && (y - 1.0) >= 0.0 {
                crossings.push(k as f64 * dt);
            }
            last = y;
        }
        // Overshoot of a zeta = 0.1 mode: exp(-zeta pi / sqrt(1 - zeta^2)) = 72.9 %.
        assert!((peak - 1.729).abs() < 2e-3, "peak {peak}");
        // Upward crossings of the final value one damped period apart (2 pi / wd = 0.6564 s).
        let period = crossings[2] - crossings[1];
        assert!((period - 0.6564).abs() < 1e-3, "period {period}");
        assert!((link.get() - 1.0).abs() < 0.05);
    }

    #[test]
    fn spring_pulls_the_horn_towards_the_link() {
        let (mut m, _link) = ElasticMount::new(9.62, 0.1, 0.0, None).unwrap();
        let tau = m.step(1e-3, 0.5, 0.0);
        assert!(
            tau < 0.0,
            "the link lags behind the horn, so it pulls back: {tau}"
        );
    }
}
