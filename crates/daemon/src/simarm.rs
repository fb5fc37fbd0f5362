//! The simulated 3rdArm of `thirdarm run --sim`: four MX-64(2.0) servos behind a pseudo-terminal
//! (the daemon reaches them through the same serial code as hardware), the shoulder on an elastic
//! mount whose link angle is reported as if by an IMU, and drum heads under the stick
//! ([`drums`]).
//!
//! The mount is the seed paper's forced model (docs/reference.md, *Mount model*),
//! `th'' + 2 zeta wn th' + wn^2 th = wn^2 u` with `u` the horn angle, stepped exactly by `shaper`'s
//! [`DiscretePlant`]; its spring pulls back on the horn with `J wn^2 (th - u)` so that present
//! current shows the load. Link samples are stamped with
//! the Unix time of the simulated instant they belong to, as a real IMU stamps its samples.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use dynamixel::sim::{HornLoad, PtySim, PtySimHandle, SimBus, SimServoConfig, SERVER_THREAD};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use shaper::{DiscretePlant, Hold, SecondOrder};

use crate::cell::AtomicF64;
use crate::config::{Config, DriftConfig, SimArmLinks};
use crate::control::dxl_link::{DxlLink, Excuse};
use crate::logger::{LogSender, Record};
use drift::Drift;

pub mod drift;
pub mod drums;
pub mod pose;

use pose::Pose;

/// Inertia of the links on the mount seen at the shoulder, kg·m²: it scales the spring's pull on
/// the horn, `J wn^2 (th - u)`, which exists so that present current shows the load.
///
/// The configured mount is the mode seen *from the command*, which is what the seed paper's forced
/// identification measured on the real arm (the servo's own compliance included). Here the pull
/// works against the simulated servo's position loop (default P gain 850: about 29 N·m/rad at
/// the horn), so the horn gives way, and the mode seen from the command is the mount in series
/// with that loop: `wn' ~ wn sqrt(K / (K + J wn^2))`, with the motor's back-EMF adding damping.
/// Measured on the virtual clock (`the_mode_seen_from_the_command_is_the_configured_mount`,
/// mount 9.62 rad/s, 0.094): J = 0.02 gives 9.348, 0.1053 (-2.8 %, +12 %); the bias is linear in
/// J, -0.14 % on wn and +0.64 % on zeta per 0.001 kg·m². At 5e-4 it is -0.07 % and +0.3 %,
/// well inside what identification asks of the simulator. The price: the pull at 0.35 rad of
/// ringing is 0.016 N·m, about 3 units (3.36 mA) of present current, and the horn sways by under
/// a tick.
pub const LINK_INERTIA: f64 = 5e-4;
/// Slack on every reply deadline under `--sim`: the simulated servos answer from an ordinary
/// thread, whose wake-up on a loaded machine can take milliseconds (a U2D2 has its own allowance,
/// `bus.usb_allowance_us`).
pub const SIM_REPLY_ALLOWANCE: Duration = Duration::from_millis(3);
/// Rate of the simulated IMU, Hz.
pub const IMU_HZ: f64 = 500.0;
/// One IMU period in simulated ns.
const IMU_PERIOD_NS: u64 = (1e9 / IMU_HZ) as u64;

/// The latest simulated link angle, readable from any thread.
#[derive(Debug, Default)]
pub struct LinkAngle(AtomicF64);

impl LinkAngle {
    /// The angle, rad.
    pub fn get(&self) -> f64 {
        self.0.load()
    }
    fn set(&self, v: f64) {
        self.0.store(v);
    }
}

/// The Unix time of simulated instants, for stamping the link samples.
///
/// The pty simulator advances its servos in bursts, each by the wall time since the last one
/// (a 1 ms poll on an idle bus, longer when its thread is preempted), so the load's steps run at
/// or after the instants they simulate, never before. Stamping a sample with the wall clock of
/// its step puts every sample of a burst at the burst's end: on a `run --sim` log that added
/// 0.4 mrad rms of timing noise to the ringing (the same ringing on the virtual clock fits to
/// 1e-12 rad) and made `ident`'s consistency check flag five identical moves as disagreeing.
/// Instead, `wall - simulated` is the simulation's origin plus a lag that is never negative, so
/// its smallest value so far estimates the origin, and a sample is stamped origin + simulated
/// time: evenly spaced, on the same clock as the control ticks' stamps.
///
/// On a virtual clock (a test's, [`SimTime::Virtual`]) the origin is given and the wall clock
/// never asked.
#[derive(Debug, Clone, Copy, Default)]
struct SimClock {
    elapsed_ns: u64,
    origin_ns: Option<u64>,
    fixed: bool,
}

/// Which clock the simulated arm stamps its samples and contacts with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimTime {
    /// The wall clock: the arm is served in real time (`run --sim`).
    #[default]
    Wall,
    /// A virtual clock: simulated time 0 is this Unix time, ns (tests on a virtual clock).
    Virtual(u64),
}

impl SimClock {
    fn new(time: SimTime) -> Self {
        match time {
            SimTime::Wall => SimClock::default(),
            SimTime::Virtual(origin) => SimClock {
                elapsed_ns: 0,
                origin_ns: Some(origin),
                fixed: true,
            },
        }
    }

    /// Advance by `dt_ns` of simulated time, stepped at Unix time `wall_ns`; the Unix time of
    /// the instant reached.
    fn advance(&mut self, dt_ns: u64, wall_ns: u64) -> u64 {
        self.elapsed_ns += dt_ns;
        if !self.fixed {
            let origin = wall_ns.saturating_sub(self.elapsed_ns);
            let origin = self.origin_ns.map_or(origin, |o| o.min(origin));
            self.origin_ns = Some(origin);
        }
        self.unix_at(self.elapsed_ns)
    }

    /// The Unix time of the simulated instant `sim_ns` (as estimated so far).
    fn unix_at(&self, sim_ns: u64) -> u64 {
        self.origin_ns.unwrap_or_default() + sim_ns
    }
}

/// The elastic mount on a servo horn.
pub struct ElasticMount {
    /// The mount at the collinear pose (or always, without `arm`).
    model: SecondOrder,
    /// The links whose elbow sets the inertia, and where the elbow is.
    arm: Option<(SimArmLinks, Arc<Pose>)>,
    /// The plant as discretised: for which step (s), elbow angle (rad) and drift factors.
    plant: Option<(f64, f64, (f64, f64), DiscretePlant)>,
    /// How the mount changes with simulated time (`sim.drift`).
    drift: Drift,
    angle: Arc<LinkAngle>,
    imu: Option<(LogSender, usize)>,
    /// The IMU's error: white noise and constant offset, rad.
    imu_error: Option<(Normal<f64>, SmallRng, f64)>,
    clock: SimClock,
    next_sample_ns: u64,
}

/// An elbow move smaller than this (rad) keeps the mount's discretisation: it changes wn by
/// under 1e-5 of itself.
const REDISCRETISE_RAD: f64 = 1e-4;
/// A drift of the mount's factors smaller than this keeps its discretisation.
const REDISCRETISE_DRIFT: f64 = 1e-5;
/// The drifted damping ratio is held below this (a walk could carry it past 1).
const MAX_DRIFTED_ZETA: f64 = 0.99;

impl ElasticMount {
    /// A mount of natural frequency `wn` (rad/s) and damping `zeta`, at rest at `position`.
    /// With `imu`, link angles are logged at [`IMU_HZ`] as `/joint/{name}/link` of that joint.
    pub fn new(
        wn: f64,
        zeta: f64,
        position: f64,
        imu: Option<(LogSender, usize)>,
    ) -> Result<(Self, Arc<LinkAngle>), shaper::ShaperError> {
        Self::on(SimTime::Wall, wn, zeta, position, imu)
    }

    /// [`Self::new`], its link samples stamped on `time`.
    pub fn on(
        time: SimTime,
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
                arm: None,
                plant: None,
                drift: Drift::new(DriftConfig::None),
                angle: angle.clone(),
                imu,
                imu_error: None,
                clock: SimClock::new(time),
                next_sample_ns: 0,
            },
            angle,
        ))
    }

    /// The mount's inertia follows `links`' elbow, read from `pose`: `wn` and `zeta` of
    /// [`Self::new`] are the collinear pose's.
    pub fn with_arm(mut self, links: SimArmLinks, pose: Arc<Pose>) -> Self {
        self.arm = Some((links, pose));
        self
    }

    /// The logged IMU samples carry white noise of `noise` rad rms (seeded by `seed`) and an
    /// offset of `bias` rad, as a real IMU's attitude estimate does.
    pub fn with_imu_error(mut self, noise: f64, bias: f64, seed: u64) -> Self {
        self.imu_error = Normal::new(0.0, noise)
            .ok()
            .map(|n| (n, SmallRng::seed_from_u64(seed), bias));
        self
    }

    /// The mount changes during the run as `drift` says.
    pub fn with_drift(mut self, drift: DriftConfig) -> Self {
        self.drift = Drift::new(drift);
        self
    }

    /// The drift's factors now, and the collinear pose's wn and zeta with them.
    fn drifted(&mut self) -> ((f64, f64), f64, f64) {
        let f = self.drift.factors(self.clock.elapsed_ns as f64 * 1e-9);
        let zeta = (self.model.zeta() * f.1).min(MAX_DRIFTED_ZETA);
        (f, self.model.wn() * f.0, zeta)
    }

    /// The elbow angle now (0, collinear, without an arm), the drift's factors, and the mount
    /// there and then.
    fn mount_now(&mut self) -> (f64, (f64, f64), SecondOrder) {
        let (f, wn0, zeta0) = self.drifted();
        let (q, (wn, zeta)) = match &self.arm {
            Some((links, pose)) => {
                let q = pose.get(links.elbow.get());
                (q, links.mount_at(q, wn0, zeta0))
            }
            None => (0.0, (wn0, zeta0)),
        };
        (q, f, SecondOrder::new(wn, zeta).unwrap_or(self.model))
    }
}

impl HornLoad for ElasticMount {
    fn step(&mut self, dt: f64, horn: f64, _horn_velocity: f64) -> f64 {
        if !dt.is_finite() || dt <= 0.0 {
            return 0.0;
        }
        let start = self.angle.get();
        let (q, f, model) = self.mount_now();
        // Re-discretise only when the simulator changes its step, the elbow moves or the mount
        // drifts.
        let near = |a: (f64, f64)| {
            (a.0 - f.0).abs() < REDISCRETISE_DRIFT && (a.1 - f.1).abs() < REDISCRETISE_DRIFT
        };
        let plant = match &mut self.plant {
            Some((d, at, fa, p)) if *d == dt && (*at - q).abs() < REDISCRETISE_RAD && near(*fa) => {
                p
            }
            slot => {
                let (position, velocity, input) = match slot {
                    Some((_, _, _, p)) => (p.position(), p.velocity(), p.input()),
                    None => (start, 0.0, horn),
                };
                let mut p = match model.discretize(dt, Hold::First) {
                    Ok(p) => p,
                    Err(_) => return 0.0,
                };
                p.set_state(position, velocity, input);
                &mut slot.insert((dt, q, f, p)).3
            }
        };
        let link = plant.step(horn);
        self.angle.set(link);
        let t_ns = self
            .clock
            .advance((dt * 1e9).round() as u64, crate::rt::unix_ns());
        if self.clock.elapsed_ns >= self.next_sample_ns {
            self.next_sample_ns += IMU_PERIOD_NS;
            if let Some((log, joint)) = &self.imu {
                let error = self
                    .imu_error
                    .as_mut()
                    .map_or(0.0, |(n, rng, bias)| *bias + n.sample(rng));
                log.send(Record::Link {
                    t_ns,
                    joint: *joint,
                    angle: link + error,
                });
            }
        }
        // The spring's stiffness is the collinear pose's inertia times its (drifted) wn^2 at
        // every pose.
        let wn0 = self.model.wn() * f.0;
        LINK_INERTIA * wn0 * wn0 * (link - horn)
    }
}

/// A running simulated arm.
pub struct SimArm {
    /// The pseudo-terminal servos.
    pub pty: PtySimHandle,
    /// The mount's link angle.
    pub link: Arc<LinkAngle>,
}

/// The simulated arm, to be served: its servos, the loads on their horns, and the mount's link
/// angle.
pub struct SimArmParts {
    /// The config's servos, at their rest angles.
    pub servos: Vec<SimServoConfig>,
    /// The mount on `cfg.sim.mount_joint`'s horn, the drums under every striking joint.
    pub loads: Vec<(u8, Box<dyn HornLoad>)>,
    /// The mount's link angle.
    pub link: Arc<LinkAngle>,
}

/// The config's simulated arm: the mount on `cfg.sim.mount_joint` (its IMU's link angles to
/// `imu`, the log) and, with `cfg.sim.drum_heads`, the drums under every striking joint, each
/// telling its contacts to the sink `contacts` makes for it; all stamped on `time`.
pub fn parts(
    cfg: &Config,
    time: SimTime,
    imu: Option<LogSender>,
    mut contacts: impl FnMut() -> Option<drums::ContactSink>,
) -> anyhow::Result<SimArmParts> {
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
    let pose = Pose::at_rest(cfg);
    let (mount, link) = ElasticMount::on(
        time,
        cfg.sim.mount_wn,
        cfg.sim.mount_zeta,
        mount_joint.rest,
        imu.map(|s| (s, mount_ix)),
    )?;
    let mount = mount
        .with_imu_error(cfg.sim.imu_noise, cfg.sim.imu_bias, cfg.sim.imu_seed)
        .with_drift(cfg.sim.drift);
    let mount = match cfg.sim.arm {
        Some(links) => mount.with_arm(links, pose.clone()),
        None => mount,
    };
    let mut mount = Some(mount);
    let mut loads: Vec<(u8, Box<dyn HornLoad>)> = Vec::with_capacity(cfg.joints.len());
    for (i, j) in cfg.joints.iter().enumerate() {
        let heads = cfg
            .sim
            .drum_heads
            .then(|| drums::DrumHeads::for_joint(cfg, i, time, pose.clone(), contacts()))
            .flatten();
        // The mount's joint carries the mount (a striking joint on a mount is not simulated).
        let load: Box<dyn HornLoad> = match (mount.take_if(|_| i == mount_ix), heads) {
            (Some(m), _) => Box::new(m),
            (None, Some(h)) => Box::new(h),
            (None, None) => Box::new(dynamixel::sim::NoLoad),
        };
        loads.push((j.id, Box::new(pose::Probed::new(pose.clone(), i, load))));
    }
    Ok(SimArmParts {
        servos,
        loads,
        link,
    })
}

/// Serve the config's simulated arm ([`parts`]) on a pty at `link_path`, in real time. `log`
/// takes the IMU's link angles and the drums' contacts.
pub fn spawn(cfg: &Config, link_path: &Path, log: Option<LogSender>) -> anyhow::Result<SimArm> {
    let contacts = || {
        log.clone().map(|log| -> drums::ContactSink {
            Box::new(move |t_ns, msg| log.send(Record::Contact { t_ns, msg }))
        })
    };
    let arm = parts(cfg, SimTime::Wall, log.clone(), contacts)?;
    let pty = PtySim::spawn(link_path, arm.servos, cfg.bus.baud, arm.loads)?;
    Ok(SimArm {
        pty,
        link: arm.link,
    })
}

/// The simulated arm of `run --sim` in this process: its servos on a pseudo-terminal, where the
/// daemon's serial code reaches them as it would hardware.
pub struct Simulated {
    /// The arm.
    pub arm: SimArm,
    /// The pty's path (the daemon's bus port).
    port: PathBuf,
    /// The temporary directory of the pty, when none was given.
    dir: Option<tempfile::TempDir>,
}

impl Simulated {
    /// Serve `cfg`'s arm at `at` (a fresh temporary path when `None`), its IMU and drum contacts
    /// to `log`; its serving thread at [`crate::rt::SIM_PRIORITY`] when `realtime`.
    pub fn start(
        cfg: &Config,
        at: Option<&Path>,
        log: LogSender,
        realtime: bool,
    ) -> anyhow::Result<Self> {
        let (port, dir) = match at {
            Some(p) => (p.to_path_buf(), None),
            None => {
                let d = tempfile::tempdir()?;
                (d.path().join("thirdarm-sim-bus"), Some(d))
            }
        };
        let arm = spawn(cfg, &port, Some(log))
            .with_context(|| format!("cannot start the simulated arm at {}", port.display()))?;
        if realtime {
            crate::rt::raise_threads_named(SERVER_THREAD, crate::rt::SIM_PRIORITY);
        }
        Ok(Simulated { arm, port, dir })
    }

    /// The link to the arm's pty, not opened yet: the simulated servos' thread may answer a
    /// little later than the timing of hardware allows ([`SIM_REPLY_ALLOWANCE`]), and a timeout
    /// while it stalled is excused, not the servo's.
    pub fn link(&self, cfg: &Config) -> DxlLink {
        let mut timing = cfg.bus_load().timing();
        timing.usb_allowance = timing.usb_allowance.max(SIM_REPLY_ALLOWANCE);
        let stalls = self.arm.pty.stalls().clone();
        let excuse: Excuse = Arc::new(move |id, since| stalls.excuses(id, since));
        DxlLink::new(self.port.clone(), cfg.bus.baud, timing).with_simulator(excuse)
    }

    /// The mount's link angle, as an IMU would report it.
    pub fn imu(&self) -> Arc<dyn Fn() -> f64 + Send + Sync> {
        let link = self.arm.link.clone();
        Arc::new(move || link.get())
    }

    /// Stop serving; the pty and its temporary directory go.
    pub fn shutdown(self) {
        self.arm.pty.shutdown();
        drop(self.dir);
    }
}

/// The config's simulated arm ([`parts`]) on a simulated bus on a virtual clock whose time 0 is
/// Unix time `unix_origin_ns`: the drums tell their contacts to `contacts`.
pub fn virtual_bus(
    cfg: &Config,
    unix_origin_ns: u64,
    contacts: impl FnMut() -> Option<drums::ContactSink>,
) -> anyhow::Result<(SimBus, Arc<LinkAngle>)> {
    let arm = parts(cfg, SimTime::Virtual(unix_origin_ns), None, contacts)?;
    let mut bus = SimBus::new(&arm.servos, cfg.bus.baud);
    for (id, load) in arm.loads {
        bus.set_load(id, load);
    }
    Ok((bus, arm.link))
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

    /// The shoulder's servo on the virtual clock with the mount on its horn, fed the daemon's
    /// unshaped 1.45 rad ramp at 3.45 rad/s one goal per 1 ms tick, as the daemon does; the
    /// ringing of the link after the move, fitted as `ident` fits a forced segment, is the
    /// configured mount, and the horn holds its goal.
    #[test]
    fn the_mode_seen_from_the_command_is_the_configured_mount() {
        use dynamixel::sim::SimBus;
        use dynamixel::table::{self, mx64};
        let (wn, zeta, target) = (9.62, 0.094, 1.45);
        let (m, link) = ElasticMount::new(wn, zeta, 0.0, None).unwrap();
        let mut bus = SimBus::new(&[SimServoConfig::mx64(1)], 4_000_000);
        assert!(bus.set_load(1, Box::new(m)));
        fn servo(b: &mut SimBus) -> &mut dynamixel::sim::SimServo {
            b.servo_mut(1).unwrap()
        }
        servo(&mut bus).apply_write(mx64::TORQUE_ENABLE.address, &[1]);
        let (mut t, mut y, mut horn) = (Vec::new(), Vec::new(), Vec::new());
        let mut command = 0.0f64;
        for k in 0..3500 {
            command = (command + 3.45e-3).min(target);
            let goal = table::rad_to_ticks(command).unwrap().to_le_bytes();
            servo(&mut bus).apply_write(mx64::GOAL_POSITION.address, &goal);
            bus.advance(std::time::Duration::from_millis(1));
            t.push(k as f64 * 1e-3);
            y.push(link.get());
            horn.push(bus.servo(1).unwrap().position_rad());
        }
        // The ramp ends at 0.42 s and the servo follows about 30 ms later: fit from 0.9 s.
        let from = 900;
        let fit = ident::nls::fit(&t[from..], &y[from..]).unwrap();
        eprintln!(
            "VIRT {} {} {} {}",
            fit.mode.wn, fit.mode.zeta, fit.residual_std, fit.r1
        );
        assert!(fit.amplitude > 0.2, "the move rings: {}", fit.amplitude);
        assert!(
            (fit.mode.wn / wn - 1.0).abs() < 1e-3,
            "wn {} vs the mount's {wn}",
            fit.mode.wn
        );
        assert!(
            (fit.mode.zeta / zeta - 1.0).abs() < 5e-3,
            "zeta {} vs the mount's {zeta}",
            fit.mode.zeta
        );
        let sway = horn[from..]
            .iter()
            .map(|h| (h - target).abs())
            .fold(0.0, f64::max);
        assert!(sway < 2e-3, "the horn gives way by {sway} rad");
    }

    proptest::proptest! {
        /// Steps simulated in bursts (1 to 40 steps of 0.25 ms, each burst run 0 to 20 ms after
        /// the last instant it covers) are never stamped early, and from the second burst on
        /// are stamped late by no more than the shortest lag of the bursts before.
        #[test]
        fn samples_are_stamped_at_their_simulated_instant_not_when_the_burst_ran(
            bursts in proptest::collection::vec((1u64..=40, 0u64..20_000_000), 1..200)
        ) {
            let origin = 1_700_000_000_000_000_000u64;
            let step = 250_000;
            let mut clock = SimClock::default();
            let (mut sim, mut shortest) = (0, u64::MAX);
            for (k, &(n, lag)) in bursts.iter().enumerate() {
                let wall = origin + sim + n * step + lag;
                for _ in 0..n {
                    sim += step;
                    let late = clock.advance(step, wall) as i128 - (origin + sim) as i128;
                    proptest::prop_assert!(late >= 0, "early by {} ns", -late);
                    if k > 0 {
                        proptest::prop_assert!(late <= shortest as i128, "late by {late} ns");
                    }
                }
                shortest = shortest.min(lag);
            }
        }
    }

    /// The period of the link's ringing after a step of the horn to 1 rad, from its upward
    /// crossings of the final value.
    fn ringing_period(m: &mut ElasticMount, link: &LinkAngle) -> f64 {
        let dt = 0.25e-3;
        let mut last = 0.0;
        let mut crossings = Vec::new();
        for k in 0..(6.0 / dt) as usize {
            m.step(dt, 1.0, 0.0);
            let y = link.get();
            if last < 1.0 && y >= 1.0 {
                crossings.push(k as f64 * dt);
            }
            last = y;
        }
        crossings[2] - crossings[1]
    }

    /// A mount drifted 10 % down in frequency and 50 % up in damping rings at the drifted mode:
    /// the damped period 2 pi / (wn sqrt(1 - zeta^2)) of wn = 0.9 x 9.62, zeta = 1.5 x 0.1.
    #[test]
    fn a_drifted_mount_rings_at_the_drifted_mode() {
        let (m, link) = ElasticMount::new(9.62, 0.1, 0.0, None).unwrap();
        let mut m = m.with_drift(DriftConfig::Step {
            wn: 0.9,
            zeta: 1.5,
            at_s: 0.0,
        });
        let (wn, zeta) = (9.62 * 0.9, 0.15f64);
        let want = 2.0 * std::f64::consts::PI / (wn * (1.0 - zeta * zeta).sqrt());
        let period = ringing_period(&mut m, &link);
        assert!(
            (period / want - 1.0).abs() < 2e-3,
            "period {period} vs {want}"
        );
    }

    /// A drift named in the configuration reaches the mount; a key of another kind, or a
    /// damping ratio drifted past 1, is refused with the reason.
    #[test]
    fn sim_drift_is_read_from_the_configuration_and_checked() {
        let with = |drift: &str| {
            let text = crate::config::BUILTIN_SIM_TOML
                .replace("[sim]\n", &format!("[sim]\ndrift = {drift}\n"));
            Config::parse_with(&text, "test", &[]).map(|c| c.sim.drift)
        };
        assert_eq!(
            with("{ kind = \"ramp\", wn = 0.9, over_s = 600 }").unwrap(),
            DriftConfig::Ramp {
                wn: 0.9,
                zeta: 1.0,
                start_s: 0.0,
                over_s: 600.0
            }
        );
        assert!(matches!(
            with("{ kind = \"walk\", wn_rms = 0.05, seed = 3 }").unwrap(),
            DriftConfig::Walk { seed: 3, .. }
        ));
        let err = with("{ kind = \"step\", wn = 0.9, over_s = 5 }")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("sim.drift.over_s is not a key of a step drift"),
            "{err}"
        );
        let err = with("{ kind = \"step\", zeta = 20, at_s = 1 }")
            .unwrap_err()
            .to_string();
        assert!(err.contains("sim.drift.zeta = 20 is out of range"), "{err}");
        let text = crate::config::BUILTIN_SIM_TOML
            .replace("mount_zeta = 0.094", "mount_zeta = 0.5")
            .replace(
                "[sim]\n",
                "[sim]\ndrift = { kind = \"step\", zeta = 2.5, at_s = 1 }\n",
            );
        let err = Config::parse_with(&text, "test", &[])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("damping ratio 1.25") && err.contains("it must stay below 1"),
            "{err}"
        );
        let err = with("{ kind = \"ramp\", wn = 0.9 }")
            .unwrap_err()
            .to_string();
        assert!(err.contains("a ramp drift needs sim.drift.over_s"), "{err}");
    }

    /// With the built-in arm's links, bending the elbow to its limit (1.5 rad) raises the
    /// mount's frequency by more than a quarter, and the mount rings at the predicted mode.
    #[test]
    fn the_mount_stiffens_as_the_elbow_bends() {
        let cfg = Config::builtin_sim();
        let links = cfg.sim.arm.expect("on in the built-in arm");
        let elbow = links.elbow.get();
        let pose = Pose::at_rest(&cfg);
        let (wn0, zeta0) = (cfg.sim.mount_wn, cfg.sim.mount_zeta);
        let (wn, zeta) = links.mount_at(1.5, wn0, zeta0);
        assert!(wn / wn0 >= 1.25, "{wn} vs {wn0}");
        assert!(
            (zeta / zeta0 - wn / wn0).abs() < 1e-12,
            "same damping coefficient"
        );
        assert_eq!(links.mount_at(0.0, wn0, zeta0), (wn0, zeta0));
        for (q, wn, zeta) in [(0.0, wn0, zeta0), (1.5, wn, zeta)] {
            pose.set(elbow, q);
            let (m, link) = ElasticMount::new(wn0, zeta0, 0.0, None).unwrap();
            let mut m = m.with_arm(links, pose.clone());
            let period = ringing_period(&mut m, &link);
            let expected = std::f64::consts::TAU / (wn * (1.0 - zeta * zeta).sqrt());
            assert!(
                (period / expected - 1.0).abs() < 2e-3,
                "{q}: {period} vs {expected}"
            );
        }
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
