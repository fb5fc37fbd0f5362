//! The daemon's configuration: TOML in, a validated [`Config`] out.
//!
//! Every key is checked (unknown keys are errors), every value range-checked, and every error
//! points at the offending value as `file:line:col: message`, naming the allowed range or the fix.
//! The file layer (`raw`) keeps spans; the validated values ([`Settings`]) are plain fields in the
//! units of the whole project (rad, rad/s, s unless a field's name says otherwise: `_hz`, `_ms`,
//! `_us`).
//!
//! A [`Config`] is immutable: only validation makes one, and it gives read access to its
//! [`Settings`] alone, so nothing downstream sees a value that skipped the checks. Values from
//! outside the file (command-line flags) are [`Override`]s, set in the file's values before
//! validation, so `--listen X --reply X` is refused exactly like the same two lines in the file.

mod allow;
mod budget;
mod error;
mod overrides;
mod raw;
mod shaping;
mod validate;

use std::net::{IpAddr, SocketAddr};
use std::ops::Deref;
use std::path::{Path, PathBuf};

use dynamixel::instruction::ReadKind;
use serde::Serialize;

pub use allow::{ForeignHosts, IpRange, FOREIGN_LOGGED};
pub use budget::{
    goal_write_time, state_read_groups, state_read_time, BusBudget, BusLoad, BUDGET_FRACTION,
    STATE_ADDRESS, STATE_BYTES,
};
/// The baud rates a servo supports, for validating `bus.baud`.
pub use dynamixel::table::BAUD_RATES as SERVO_BAUDS;
pub use error::ConfigError;
pub use overrides::Override;
pub use shaper::{Impulses, ShaperType, DEFAULT_VTOL};
pub use shaping::{design, ParamError, WN_MAX, WN_MIN};

/// Most joints a config may have, so that the control thread can keep per-joint state in
/// fixed-size arrays.
pub const MAX_JOINTS: usize = 16;

/// The built-in configuration of `thirdarm run --sim` without `--config`: the 3rdArm's 4 joints.
pub const BUILTIN_SIM_TOML: &str = include_str!("builtin_sim.toml");

/// The position of a joint in [`Settings::joints`]: only a validated config hands these out, so a
/// `JointIndex` always names an existing joint of the config it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct JointIndex(u8);

impl JointIndex {
    /// Index into [`Settings::joints`] (and into any per-joint array sized by it).
    pub fn get(self) -> usize {
        usize::from(self.0)
    }

    /// Only the config (and the crate's own tests) makes indices; `i < MAX_JOINTS` by construction.
    pub(crate) fn new(i: usize) -> Self {
        debug_assert!(i < MAX_JOINTS);
        JointIndex(i as u8)
    }
}

/// The position of a note mapping in [`Settings::notes`], handed out by [`Config::note_index`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct NoteIndex(u8);

impl NoteIndex {
    /// Index into [`Settings::notes`].
    pub fn get(self) -> usize {
        usize::from(self.0)
    }

    /// Only the config (and the crate's own tests) makes indices; `i < 256` by construction.
    pub(crate) fn new(i: usize) -> Self {
        debug_assert!(i <= usize::from(u8::MAX));
        NoteIndex(i as u8)
    }
}

/// A MIDI note number (0..=127): what the music software sends and the note map is keyed by,
/// never an index into the map (that is a [`NoteIndex`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct MidiNote(u8);

impl MidiNote {
    /// The highest MIDI note number.
    pub const MAX: u8 = 127;

    /// Note `n`, if it is a MIDI note number.
    pub fn new(n: u8) -> Option<Self> {
        (n <= Self::MAX).then_some(MidiNote(n))
    }

    /// The number.
    pub fn get(self) -> u8 {
        self.0
    }
}

impl std::fmt::Display for MidiNote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// The whole validated configuration: read its values through [`Settings`] (`cfg.osc.listen`).
///
/// There is no way to change one: a different configuration is a different text or other
/// [`Override`]s, validated again.
///
/// ```compile_fail
/// let mut cfg = thirdarm_daemon::config::Config::builtin_sim();
/// cfg.osc.listen = "127.0.0.1:7401".parse().unwrap(); // no `DerefMut`: refused
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Config(Settings);

impl Deref for Config {
    type Target = Settings;

    fn deref(&self) -> &Settings {
        &self.0
    }
}

/// The values of a configuration, as plain fields. Code reads them through a [`Config`], which
/// only validation makes; a `Settings` built by hand is never one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    /// The serial bus to the servos.
    pub bus: BusConfig,
    /// Control and state rates (`[loop]` in the file).
    #[serde(rename = "loop")]
    pub control_loop: LoopConfig,
    /// The OSC server and its replies.
    pub osc: OscConfig,
    /// The live view for Foxglove.
    pub foxglove: FoxgloveConfig,
    /// The MCAP log.
    pub log: LogConfig,
    /// The joints, in file order; a [`JointIndex`] of the [`Config`] indexes this (`[[joint]]` in
    /// the file).
    pub joints: Vec<Joint>,
    /// The note map, in file order (`[[note]]` in the file).
    pub notes: Vec<Note>,
    /// The simulated arm of `--sim`.
    pub sim: SimConfig,
    /// What keeps the wearer safe when the daemon stops or stalls.
    pub safety: SafetyConfig,
}

/// Where the servos are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusPort {
    /// The simulated bus behind a pseudo-terminal (`port = "sim"`).
    Sim,
    /// A serial device such as `/dev/ttyUSB0`.
    Device(PathBuf),
}

impl Serialize for BusPort {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            BusPort::Sim => s.serialize_str("sim"),
            BusPort::Device(p) => p.serialize(s),
        }
    }
}

/// `[bus]`: the serial link and the servos' timing, which the bus-time budget is computed from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BusConfig {
    /// Serial device, or the simulator.
    pub port: BusPort,
    /// Baud rate (bit/s), one of [`SERVO_BAUDS`]; default 1000000.
    pub baud: u32,
    /// The servos' Return Delay Time (us, 2 us steps, 0..=508); default 500, the factory value.
    pub return_delay_us: u32,
    /// Extra time per read round trip for the USB-serial adapter (us, 0..=20000); default 1000.
    pub usb_allowance_us: u32,
    /// Whether the state is read by fast sync read when the servos answer it; default
    /// [`FastSyncRead::Auto`].
    pub fast_sync_read: FastSyncRead,
}

/// `bus.fast_sync_read`: whether the control loop reads the servos' state with a fast sync read
/// (one combined reply) instead of a sync read (one reply per servo).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FastSyncRead {
    /// Try one when the servos are connected, and use it if every servo answered it. A fast
    /// read that misses a servo is read again at once by sync read, which shows which servo it
    /// was, and sync reads are used until the next connection.
    Auto,
    /// Always sync reads.
    Off,
}

impl FastSyncRead {
    /// The config's spelling of each value.
    pub const VALUES: [(&'static str, FastSyncRead); 2] =
        [("auto", FastSyncRead::Auto), ("off", FastSyncRead::Off)];
}

/// `[loop]`: the control loop's rates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopConfig {
    /// Control rate (Hz, 50..=2000): one sync write of goal positions per tick; default 1000.
    pub rate_hz: u32,
    /// State rate (Hz): one sync read every `rate_hz / state_hz` ticks; divides `rate_hz`;
    /// default 200.
    pub state_hz: u32,
    /// The longest gap between two ticks the core catches up (ms, 10..=1000; default 250):
    /// after a longer stall of the host every joint is held where it is, rather than play a
    /// move whose shaping has gone out of step with the arm.
    pub max_gap_ms: u32,
}

impl LoopConfig {
    /// Control ticks between two state reads.
    pub fn ticks_per_state(&self) -> u32 {
        self.rate_hz / self.state_hz
    }
}

/// `[osc]`: the OSC server.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OscConfig {
    /// UDP address the server listens on; default 127.0.0.1:7400.
    pub listen: SocketAddr,
    /// UDP address replies and telemetry go to; default 127.0.0.1:7401. Inside `allow`.
    pub reply: SocketAddr,
    /// The hosts whose datagrams are read; those of any other host are dropped undecoded.
    /// Default [`IpRange::LOOPBACK`]; required once `listen` is not a loopback address, since
    /// then any host of the network could move the arm.
    pub allow: Vec<IpRange>,
    /// Telemetry rate (Hz, 0..=1000, at most `loop.rate_hz`; 0 = off); default 50.
    pub telemetry_hz: u32,
    /// How far ahead a timetag may schedule (s, (0, 3600]); later ones are refused; default 60.
    pub max_ahead_s: f64,
}

impl OscConfig {
    /// Whether a datagram from `ip` may be read.
    pub fn allows(&self, ip: IpAddr) -> bool {
        self.allow.iter().any(|r| r.contains(ip))
    }
}

/// `[foxglove]`: the live view, a Foxglove WebSocket server with the log's topics and schemas.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoxgloveConfig {
    /// TCP address the server listens on; `None` (the default) = no live view.
    pub listen: Option<SocketAddr>,
    /// The hosts that may connect; any other is closed at once. Default [`IpRange::LOOPBACK`];
    /// required once `listen` is not a loopback address, as for `osc.allow`.
    pub allow: Vec<IpRange>,
    /// How many of each joint stream's messages make one sent live.
    pub decimate: Decimation,
}

impl FoxgloveConfig {
    /// Whether a viewer at `ip` may connect.
    pub fn allows(&self, ip: IpAddr) -> bool {
        self.allow.iter().any(|r| r.contains(ip))
    }
}

/// `foxglove.decimate`: one message in every `n` of a joint stream goes to the live view (1..=1000
/// each). The defaults give 50 Hz, which draws the mount's 1.5 Hz ringing smoothly and keeps a
/// viewer's cost small (each message is one WebSocket frame, one write to its socket). The
/// global topics (events, stats, log lines, OSC in) are never decimated: each is rare and each
/// counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Decimation {
    /// `/joint/{name}/command`, one per control tick; default 20 (50 Hz at 1 kHz).
    pub command: u32,
    /// `/joint/{name}/state`, one per state read; default 4 (50 Hz at 200 Hz).
    pub state: u32,
    /// `/joint/{name}/link`, at the IMU's rate; default 10 (50 Hz from the simulated 500 Hz IMU).
    pub link: u32,
}

impl Decimation {
    /// The decimation of `stream`.
    pub fn of(&self, stream: thirdarm_log::JointStream) -> u32 {
        match stream {
            thirdarm_log::JointStream::Command => self.command,
            thirdarm_log::JointStream::State => self.state,
            thirdarm_log::JointStream::Link => self.link,
        }
    }
}

/// `[log]`: the MCAP recorder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogConfig {
    /// Directory of the MCAP files (relative to the working directory unless absolute);
    /// default `logs`.
    pub dir: PathBuf,
    /// Longest time data may sit unflushed (ms, 10..=10000); default 500.
    pub flush_ms: u32,
    /// Start a new file past this size (MB, 1..=1048576); default 1024.
    pub rotate_mb: u32,
}

/// One `[[joint]]`: a servo and how it may move.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Joint {
    /// Name used in OSC addresses and log topics (`[a-z][a-z0-9_]*`, at most 32 characters).
    pub name: String,
    /// Dynamixel ID (0..=252), unique on the bus.
    pub id: u8,
    /// Lower hard limit (rad, >= -pi).
    pub min: f64,
    /// Upper hard limit (rad, <= pi, > min).
    pub max: f64,
    /// Ramp velocity of a move when the message names none (rad/s, (0, 10.4]).
    pub max_velocity: f64,
    /// Rest pose (rad, within the limits); default 0.
    pub rest: f64,
    /// Tracking lag (ms, [0, MAX_LAG_MS]): how long after its command the servo's measured
    /// position passes an angle, fitted by `thirdarm ident fit`; default 0. Notes start their
    /// pose and strike this much earlier, so that the stick, not its command, meets the drum
    /// on time.
    pub lag_ms: f64,
    /// The command shaper; `None` = this joint is never shaped.
    pub shaper: Option<ShaperConfig>,
}

impl Joint {
    /// Whether `angle` is within the joint's hard limits.
    pub fn contains(&self, angle: f64) -> bool {
        angle >= self.min && angle <= self.max
    }

    /// [`Self::lag_ms`] in seconds.
    pub fn lag_s(&self) -> f64 {
        self.lag_ms * 1e-3
    }
}

/// A joint's command shaper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShaperConfig {
    /// The design (`type` in the file).
    #[serde(rename = "type", serialize_with = "shaping::serialize_kind")]
    pub kind: ShaperType,
    /// Design natural frequency (rad/s).
    pub wn: f64,
    /// Design damping ratio.
    pub zeta: f64,
    /// Residual vibration tolerance of the EI family (fraction); [`DEFAULT_VTOL`] when not given.
    pub vtol: f64,
    /// Whether shaping is on at start; default true.
    pub enabled: bool,
    /// The designed impulses, so that nothing downstream designs again or fails.
    #[serde(skip)]
    pub impulses: Impulses,
    /// How the design follows another joint's angle (`wn` and `zeta` above are then the
    /// design at that joint's angle 0); `None`: one design at every pose.
    pub schedule: Option<ShaperSchedule>,
}

/// A shaper scheduled by the pose: the mount's inertia changes with another joint's angle `q`
/// (the elbow's, for the shoulder), `J(q) = J0 (1 + coupling cos q) / (1 + coupling)`, so the
/// mode the shaper is designed for is `wn(q) = wn sqrt((1 + coupling) / (1 + coupling cos q))`,
/// `zeta(q) = zeta + zeta_slope q` (`thirdarm ident` fits both from a calibration log).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShaperSchedule {
    /// The joint whose angle sets the mode.
    pub joint: JointIndex,
    /// `b / a` of `J(q) = a + b cos q`, in (-1, 1).
    pub coupling: f64,
    /// How the damping ratio changes with the angle (1/rad).
    pub zeta_slope: f64,
}

impl ShaperSchedule {
    /// The mode to design for at angle `q`, from the design `wn0`, `zeta0` at angle 0.
    pub fn mode_at(&self, wn0: f64, zeta0: f64, q: f64) -> (f64, f64) {
        (
            wn0 * wn_factor(self.coupling, q),
            zeta0 + self.zeta_slope * q,
        )
    }
}

/// `wn(q) / wn(0)` of a mode whose inertia goes as `1 + coupling cos q` at constant stiffness.
pub fn wn_factor(coupling: f64, q: f64) -> f64 {
    ((1.0 + coupling) / (1.0 + coupling * q.cos())).sqrt()
}

/// One `[[note]]`: what a MIDI note does.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Note {
    /// Its MIDI note number, unique in the map.
    pub note: MidiNote,
    /// Joints to move before the strike, with their angles (rad), sorted by joint.
    pub pose: Vec<(JointIndex, f64)>,
    /// The strike, if the note hits something.
    pub strike: Option<Strike>,
}

/// A strike: a joint goes down towards an angle beyond the drum's head, meets the head, holds,
/// and comes back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Strike {
    /// The striking joint.
    pub joint: JointIndex,
    /// Where the stick meets the head (rad): strictly between the joint's rest and `down`. The
    /// strike is timed to it: a note's time is when the measured position reaches it.
    pub contact: f64,
    /// Where the command goes (rad, within the joint's limits): beyond `contact`, so that the
    /// stick is still moving when it meets the head and presses on it while held.
    pub down: f64,
    /// Time held down before returning (ms, 1..=2000); default 40.
    pub hold_ms: u32,
}

/// `[sim]`: the simulated elastic mount of `--sim`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimConfig {
    /// Natural frequency of the mount (rad/s, (0, 1000]); default 9.62 (the seed paper's forced fit,
    /// docs/reference.md).
    pub mount_wn: f64,
    /// Damping ratio of the mount ([0, 1)); default 0.094.
    pub mount_zeta: f64,
    /// The joint on the mount; default `shoulder` if there is one, else the first joint.
    pub mount_joint: JointIndex,
    /// Drum heads under the striking joints: each note's strike meets a stiff, damped head at
    /// its `contact` angle when the arm is at the note's pose, and every contact's true time is
    /// logged on `/sim/contact`; default true.
    pub drum_heads: bool,
    /// The mount's inertia follows the elbow (`None`: a fixed mount, `sim.pose_dependent =
    /// false`); default on when there is an elbow (`sim.elbow_joint`, or a joint named `elbow`),
    /// with the 3rdArm's links.
    pub arm: Option<SimArmLinks>,
    /// The simulated IMU's white noise on each link angle sample (rad rms, [0, 0.1]); default
    /// 5e-4 (0.03 deg, a good MEMS IMU's attitude estimate).
    pub imu_noise: f64,
    /// The simulated IMU's constant offset (rad, [-0.1, 0.1]); default 0.01.
    pub imu_bias: f64,
    /// Seed of the IMU's noise, so that a run repeats; default 1.
    pub imu_seed: u64,
    /// How the mount changes during the run; default [`DriftConfig::None`].
    pub drift: DriftConfig,
}

/// `sim.drift`: the simulated mount's wn and zeta are the configured ones times factors that
/// change with simulated time, for testing what follows the wearer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum DriftConfig {
    /// The mount stays as configured.
    None,
    /// From 1 at `start_s` to the factors `wn` and `zeta` at `start_s + over_s`, linearly, then
    /// held.
    Ramp {
        /// Factor of wn at the end ([0.5, 2]).
        wn: f64,
        /// Factor of zeta at the end ([0.2, 5]; the drifted zeta stays below 1).
        zeta: f64,
        /// When the ramp starts, s of simulated time (>= 0).
        start_s: f64,
        /// How long it takes, s (> 0).
        over_s: f64,
    },
    /// The factors `wn` and `zeta` from `at_s` on.
    Step {
        /// Factor of wn after the step ([0.5, 2]).
        wn: f64,
        /// Factor of zeta after the step ([0.2, 5]; the drifted zeta stays below 1).
        zeta: f64,
        /// When, s of simulated time (>= 0).
        at_s: f64,
    },
    /// The logs of the factors walk at random (Gaussian steps each second, seeded), spreading
    /// by `wn_rms` and `zeta_rms` over `tau_s`.
    Walk {
        /// Rms of the log of the wn factor after `tau_s` ([0, 0.5]).
        wn_rms: f64,
        /// Rms of the log of the zeta factor after `tau_s` ([0, 1]).
        zeta_rms: f64,
        /// The time over which the walk spreads by its rms, s (> 0).
        tau_s: f64,
        /// Seed, so that a run repeats.
        seed: u64,
    },
}

/// The two links of a planar arm whose elbow sets the shoulder mount's inertia.
///
/// About the shoulder, rods of mass `m` and length `l`, the forearm hinged at the upper arm's
/// end: `J(q) = a + b cos q` with `a = m1 l1^2 / 3 + m2 (l1^2 + l2^2 / 3)` and `b = m2 l1 l2`
/// (q the elbow angle, 0 collinear). The mount's stiffness `k` and damping coefficient `c` stay,
/// so `wn(q) = wn0 sqrt(J(0) / J(q))` and `zeta(q) = zeta0 sqrt(J(0) / J(q))`: the configured
/// `mount_wn` and `mount_zeta` are those of the collinear pose, the seed paper's worst case.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimArmLinks {
    /// The joint whose angle bends the arm.
    pub elbow: JointIndex,
    /// Upper arm: mass (kg) and length (m).
    pub upper: (f64, f64),
    /// Forearm with what it carries (wrist, stick): mass (kg) and length (m).
    pub fore: (f64, f64),
}

impl SimArmLinks {
    /// `b / a` of `J(q) = a + b cos q`: how strongly the elbow couples into the inertia.
    pub fn coupling(&self) -> f64 {
        let ((m1, l1), (m2, l2)) = (self.upper, self.fore);
        let a = m1 * l1 * l1 / 3.0 + m2 * (l1 * l1 + l2 * l2 / 3.0);
        let b = m2 * l1 * l2;
        b / a
    }

    /// The mount's natural frequency and damping ratio at elbow angle `q`, from the collinear
    /// pose's `wn0` and `zeta0`.
    pub fn mount_at(&self, q: f64, wn0: f64, zeta0: f64) -> (f64, f64) {
        let f = wn_factor(self.coupling(), q);
        (wn0 * f, zeta0 * f)
    }
}

/// `[safety]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyConfig {
    /// Switch torque off after the exit move to the rest pose; default true.
    pub torque_off_on_exit: bool,
    /// The servos' Bus Watchdog (ms, 20..=2540 in 20 ms steps, above the tick); default 100.
    pub bus_watchdog_ms: u32,
}

impl Config {
    /// Read and validate a config file; errors are `path:line:col: message`.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Config::load_with(path, &[])
    }

    /// Read a config file, set `overrides` in it, validate; errors are `path:line:col: message`,
    /// or `source: message` about an override's value.
    pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Config, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::unplaced(&origin, format!("cannot read the config: {e}")))?;
        Config::parse_with(&text, &origin, overrides)
    }

    /// Validate config text; `origin` names it in errors (a file name).
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        Config::parse_with(text, origin, &[])
    }

    /// Validate config text with `overrides` set in it.
    pub fn parse_with(
        text: &str,
        origin: &str,
        overrides: &[Override],
    ) -> Result<Config, ConfigError> {
        validate::parse(text, origin, overrides)
    }

    /// The built-in configuration of `thirdarm run --sim`: the 3rdArm's shoulder (ID 1, ZVD at
    /// wn 9.62, zeta 0.1), elbow (2), wrist (3) and stick (4), a drum note map, `bus.port = "sim"`.
    pub fn builtin_sim() -> Config {
        match Config::builtin_sim_with(&[]) {
            Ok(cfg) => cfg,
            // The text is a constant checked by a unit test; reaching this is a build defect.
            Err(e) => unreachable!("the built-in config is invalid: {e}"),
        }
    }

    /// The built-in configuration with `overrides` set in it (`run --sim --listen ...`).
    pub fn builtin_sim_with(overrides: &[Override]) -> Result<Config, ConfigError> {
        Config::parse_with(BUILTIN_SIM_TOML, "<builtin sim config>", overrides)
    }

    /// The joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<JointIndex> {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .map(JointIndex::new)
    }

    /// Every joint's index, in order.
    pub fn joint_indices(&self) -> impl ExactSizeIterator<Item = JointIndex> {
        (0..self.joints.len()).map(JointIndex::new)
    }

    /// The joint at `index`.
    pub fn joint(&self, index: JointIndex) -> &Joint {
        &self.joints[index.get()]
    }

    /// The mapping of MIDI note `note`.
    pub fn note_index(&self, note: MidiNote) -> Option<NoteIndex> {
        self.notes
            .iter()
            .position(|n| n.note == note)
            .map(NoteIndex::new)
    }
}

impl Settings {
    /// The bus load these settings put on the bus, for the budget check and the control thread's
    /// deadlines.
    pub fn bus_load(&self) -> BusLoad {
        BusLoad {
            baud: self.bus.baud,
            servos: self.joints.len() as u32,
            rate_hz: self.control_loop.rate_hz,
            state_hz: self.control_loop.state_hz,
            return_delay_us: self.bus.return_delay_us,
            usb_allowance_us: self.bus.usb_allowance_us,
            state_read: ReadKind::Plain,
        }
    }
}
