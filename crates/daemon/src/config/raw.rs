//! The configuration file as written: serde structs that mirror the TOML one to one, with every
//! value wrapped in [`Spanned`] so that validation can point at it. Unknown keys are refused by
//! `deny_unknown_fields`; everything optional is an `Option` so that defaults live in one place
//! ([`super::validate`]). Integers are read as `i64` so that a range error names the allowed range
//! instead of a Rust type.

use std::collections::BTreeMap;

use serde::Deserialize;
use serde_spanned::Spanned;

/// A spanned value; the span is a byte range of the source text.
pub(super) type S<T> = Spanned<T>;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawConfig {
    pub bus: Option<S<RawBus>>,
    #[serde(rename = "loop")]
    pub control_loop: Option<S<RawLoop>>,
    pub osc: Option<S<RawOsc>>,
    pub foxglove: Option<S<RawFoxglove>>,
    pub log: Option<S<RawLog>>,
    #[serde(default)]
    pub joint: Vec<S<RawJoint>>,
    #[serde(default)]
    pub note: Vec<S<RawNote>>,
    pub sim: Option<S<RawSim>>,
    pub safety: Option<S<RawSafety>>,
}

/// `[bus]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBus {
    pub port: S<String>,
    pub baud: Option<S<i64>>,
    pub return_delay_us: Option<S<i64>>,
    pub usb_allowance_us: Option<S<i64>>,
    pub fast_sync_read: Option<S<String>>,
}

/// `[loop]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLoop {
    pub rate_hz: Option<S<i64>>,
    pub state_hz: Option<S<i64>>,
    pub max_gap_ms: Option<S<i64>>,
}

/// `[osc]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawOsc {
    pub listen: Option<S<String>>,
    pub reply: Option<S<String>>,
    pub allow: Option<S<Vec<S<String>>>>,
    pub telemetry_hz: Option<S<i64>>,
    pub max_ahead_s: Option<S<f64>>,
}

/// `[foxglove]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFoxglove {
    pub listen: Option<S<String>>,
    pub allow: Option<S<Vec<S<String>>>>,
    pub decimate: Option<S<RawDecimate>>,
}

/// `foxglove.decimate = { ... }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDecimate {
    pub command: Option<S<i64>>,
    pub state: Option<S<i64>>,
    pub link: Option<S<i64>>,
}

/// `[log]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLog {
    pub dir: Option<S<String>>,
    pub flush_ms: Option<S<i64>>,
    pub rotate_mb: Option<S<i64>>,
}

/// One `[[joint]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawJoint {
    pub name: S<String>,
    pub id: S<i64>,
    pub min: S<f64>,
    pub max: S<f64>,
    pub max_velocity: S<f64>,
    pub rest: Option<S<f64>>,
    pub lag_ms: Option<S<f64>>,
    pub shaper: Option<S<RawShaper>>,
}

/// A joint's `shaper = { ... }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawShaper {
    #[serde(rename = "type")]
    pub kind: S<String>,
    pub wn: S<f64>,
    pub zeta: S<f64>,
    pub vtol: Option<S<f64>>,
    pub enabled: Option<S<bool>>,
    pub schedule: Option<S<RawSchedule>>,
}

/// A shaper's `schedule = { ... }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSchedule {
    pub joint: S<String>,
    pub coupling: S<f64>,
    pub zeta_slope: Option<S<f64>>,
}

/// One `[[note]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNote {
    pub note: S<i64>,
    #[serde(default)]
    pub pose: BTreeMap<S<String>, S<f64>>,
    pub strike: Option<S<RawStrike>>,
}

/// A note's `strike = { ... }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStrike {
    pub joint: S<String>,
    pub contact: S<f64>,
    pub down: S<f64>,
    pub hold_ms: Option<S<i64>>,
}

/// `[sim]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSim {
    pub mount_wn: Option<S<f64>>,
    pub mount_zeta: Option<S<f64>>,
    pub mount_joint: Option<S<String>>,
    pub drum_heads: Option<S<bool>>,
    pub pose_dependent: Option<S<bool>>,
    pub elbow_joint: Option<S<String>>,
    pub upper_arm: Option<S<RawLink>>,
    pub forearm: Option<S<RawLink>>,
    pub imu_noise: Option<S<f64>>,
    pub imu_bias: Option<S<f64>>,
    pub imu_seed: Option<S<i64>>,
    pub drift: Option<S<RawDrift>>,
}

/// `sim.drift = { ... }`: every key of every kind; the validation refuses those of another kind.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDrift {
    pub kind: S<String>,
    pub wn: Option<S<f64>>,
    pub zeta: Option<S<f64>>,
    pub start_s: Option<S<f64>>,
    pub over_s: Option<S<f64>>,
    pub at_s: Option<S<f64>>,
    pub wn_rms: Option<S<f64>>,
    pub zeta_rms: Option<S<f64>>,
    pub tau_s: Option<S<f64>>,
    pub seed: Option<S<i64>>,
}

/// A simulated link: `{ mass, length }`.
#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLink {
    pub mass: S<f64>,
    pub length: S<f64>,
}

/// `[safety]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSafety {
    pub torque_off_on_exit: Option<S<bool>>,
    pub bus_watchdog_ms: Option<S<i64>>,
}
