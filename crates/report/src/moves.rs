//! Moves: what shaping cost and what it bought, per move.
//!
//! A move is a `move` event of a joint with a distance (`from != to`); it lasts until the
//! joint's next such move, or the end of the log. On the joint's `/joint/{name}/command`:
//!
//! - the *reference* ends on the first tick from which it is within [`SETTLED_RAD`] of the
//!   target, and the *shaped command* on the first tick from which it stays there until the
//!   move ends (none, when it never does: the next move came first);
//! - the **time penalty** is the shaped command's end minus the reference's: the time the
//!   shaper adds (its duration for a shaped move, 0 unshaped; docs/reference.md, *Shaped ramp
//!   and time penalty*);
//! - the **residual vibration** is the link angle's (`/joint/{name}/link`) deviation from its
//!   level, the mean over the window, from the shaped command's end over at most
//!   [`RESIDUAL_WINDOW_S`] (or until the move ends): its peak and RMS, also as a percentage of the
//!   move's distance. About the level, not the target: an IMU's constant offset (and a servo
//!   resting a tick off) is no vibration.
//!
//! The shaping condition of a move is the joint's shaper as the configuration set it, changed
//! by every `shaper_change` event of the joint logged up to the move, and the label of the last
//! `condition` event.

use serde::{Deserialize, Serialize};
use thirdarm_log::EventMsg;

use crate::read::{JointTrace, Run};

/// How close (rad) a command must be to its target to count as there: far below a servo tick
/// (2 pi / 4096 = 1.5 mrad), so only rounding is forgiven.
pub const SETTLED_RAD: f64 = 1e-9;

/// The longest time (s) after the shaped command's end over which the residual vibration is
/// measured: two time constants of the default mount (1 / (zeta wn) = 1.04 s at 9.62 rad/s,
/// zeta 0.1), so that a move followed by a long rest is not averaged down by the rest.
pub const RESIDUAL_WINDOW_S: f64 = 2.0;

/// One move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Move {
    /// The joint.
    pub joint: String,
    /// When the move was started (s since the start of the log).
    pub start_s: f64,
    /// When the joint's next move started, or the log ended (s).
    pub end_s: f64,
    /// The reference at the start (rad).
    pub from: f64,
    /// The target (rad).
    pub to: f64,
    /// |to - from| (rad).
    pub distance: f64,
    /// The ramp velocity (rad/s).
    pub velocity: f64,
    /// The joint's shaping when the move started.
    pub shaping: Shaping,
    /// The label of the last `/arm/condition` before the move.
    pub condition: Option<String>,
    /// When the reference reached the target (s); none if it did not before the move ended.
    pub reference_end_s: Option<f64>,
    /// When the shaped command reached the target for good (s); none if it did not.
    pub shaped_end_s: Option<f64>,
    /// `shaped_end_s - reference_end_s` (s).
    pub penalty_s: Option<f64>,
    /// The link's vibration after the shaped command's end; none without link angles then.
    pub residual: Option<Residual>,
}

/// A joint's shaping at some moment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shaping {
    /// Whether the joint's commands are shaped.
    pub enabled: bool,
    /// The shaper type (`zvd`, `ei`, ...); none for a joint without a shaper.
    pub shaper: Option<String>,
    /// Its design natural frequency (rad/s).
    pub wn: Option<f64>,
    /// Its design damping ratio.
    pub zeta: Option<f64>,
    /// Designed by the joint's pose schedule (its wn and zeta those of the pose then).
    pub scheduled: bool,
}

impl Shaping {
    /// How a table shows it, the numbers as a user writes them: `zvd 9.62/0.1`,
    /// `zvd 11.17/0.1 scheduled`, `off (zvd 9.62/0.1)` or `none`.
    pub fn label(&self) -> String {
        let Some(((t, wn), zeta)) = self.shaper.as_ref().zip(self.wn).zip(self.zeta) else {
            return "none".into();
        };
        let design = format!(
            "{} {}/{}{}",
            t,
            short(wn),
            short(zeta),
            if self.scheduled { " scheduled" } else { "" }
        );
        if self.enabled {
            design
        } else {
            format!("off ({design})")
        }
    }

    const NONE: Shaping = Shaping {
        enabled: false,
        shaper: None,
        wn: None,
        zeta: None,
        scheduled: false,
    };
}

/// `x` to four significant digits, without trailing zeros: 9.62, 0.1, 11.17, 0.1053 (an `f32`
/// widened, 9.619999885559082, prints as the 9.62 it was written as).
pub fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return x.to_string();
    }
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// The residual vibration of the link after a move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// Over what time after the shaped command's end (s).
    pub window_s: f64,
    /// How many link samples it is measured on.
    pub samples: u64,
    /// The largest |link - target| (rad).
    pub peak: f64,
    /// The RMS of link - target (rad).
    pub rms: f64,
    /// `peak` as a percentage of the move's distance.
    pub peak_pct: f64,
    /// `rms` as a percentage of the move's distance.
    pub rms_pct: f64,
}

/// Every move of the run, in the order they started.
pub fn moves(run: &Run) -> Vec<Move> {
    let starts: Vec<(f64, &str, f64, f64, f64)> = run
        .events
        .iter()
        .filter_map(|e| match &e.msg {
            EventMsg::Move {
                joint,
                from,
                to,
                velocity,
            } if from != to => Some((e.t, joint.as_str(), *from, *to, *velocity)),
            _ => None,
        })
        .collect();
    let empty = JointTrace::default();
    starts
        .iter()
        .enumerate()
        .map(|(i, &(start_s, joint, from, to, velocity))| {
            let end_s = starts[i + 1..]
                .iter()
                .find(|m| m.1 == joint)
                .map_or(run.end, |m| m.0);
            let trace = run.joints.get(joint).unwrap_or(&empty);
            let during: Vec<_> = trace
                .command
                .iter()
                .filter(|c| c.0 >= start_s && c.0 < end_s)
                .collect();
            let there = |y: f64| (y - to).abs() <= SETTLED_RAD;
            let reference_end_s = during.iter().find(|c| there(c.1)).map(|c| c.0);
            let shaped_end_s = match during.iter().rposition(|c| !there(c.2)) {
                None => during.first().map(|c| c.0),
                Some(k) => during.get(k + 1).map(|c| c.0),
            };
            let penalty_s = reference_end_s.zip(shaped_end_s).map(|(r, s)| s - r);
            let residual = shaped_end_s.and_then(|from_s| {
                let until = end_s.min(from_s + RESIDUAL_WINDOW_S);
                residual(&trace.link, from_s, until, (to - from).abs())
            });
            Move {
                joint: joint.to_string(),
                start_s,
                end_s,
                from,
                to,
                distance: (to - from).abs(),
                velocity,
                shaping: shaping_at(run, joint, start_s),
                condition: condition_at(run, start_s),
                reference_end_s,
                shaped_end_s,
                penalty_s,
                residual,
            }
        })
        .collect()
}

/// The deviation of `link` from its mean over `[from_s, until_s)`.
fn residual(link: &[(f64, f64)], from_s: f64, until_s: f64, distance: f64) -> Option<Residual> {
    let window: Vec<f64> = link
        .iter()
        .filter(|l| l.0 >= from_s && l.0 < until_s)
        .map(|l| l.1)
        .collect();
    if window.is_empty() {
        return None;
    }
    let level = window.iter().sum::<f64>() / window.len() as f64;
    let dev: Vec<f64> = window.iter().map(|y| y - level).collect();
    let peak = dev.iter().fold(0.0, |m: f64, d| m.max(d.abs()));
    let rms = (dev.iter().map(|d| d * d).sum::<f64>() / dev.len() as f64).sqrt();
    Some(Residual {
        window_s: until_s - from_s,
        samples: dev.len() as u64,
        peak,
        rms,
        peak_pct: 100.0 * peak / distance,
        rms_pct: 100.0 * rms / distance,
    })
}

/// The joint's shaping at `t`: its shaper in `/config`, then every change logged up to `t`.
pub fn shaping_at(run: &Run, joint: &str, t: f64) -> Shaping {
    let configured = run
        .config
        .as_ref()
        .and_then(|c| c["joints"].as_array())
        .and_then(|js| js.iter().find(|j| j["name"] == joint))
        .map(|j| &j["shaper"])
        .filter(|s| s.is_object())
        .map_or(Shaping::NONE, |s| Shaping {
            enabled: s["enabled"].as_bool().unwrap_or(true),
            shaper: s["type"].as_str().map(str::to_string),
            wn: s["wn"].as_f64(),
            zeta: s["zeta"].as_f64(),
            scheduled: s["schedule"].is_object(),
        });
    run.events
        .iter()
        .take_while(|e| e.t <= t)
        .fold(configured, |now, e| match &e.msg {
            EventMsg::ShaperChange {
                joint: j,
                enabled,
                shaper,
                wn,
                zeta,
                scheduled,
            } if j == joint => Shaping {
                enabled: *enabled && shaper != "none",
                shaper: (shaper != "none").then(|| shaper.clone()),
                wn: Some(*wn),
                zeta: Some(*zeta),
                scheduled: *scheduled,
            },
            _ => now,
        })
}

/// The label of the last `condition` event up to `t`.
fn condition_at(run: &Run, t: f64) -> Option<String> {
    run.events
        .iter()
        .take_while(|e| e.t <= t)
        .filter_map(|e| match &e.msg {
            EventMsg::Condition { label } => Some(label.clone()),
            _ => None,
        })
        .last()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn designs_are_labelled_as_a_user_writes_them() {
        let s = |wn: f64, zeta: f64, scheduled, enabled| Shaping {
            enabled,
            shaper: Some("zvd".into()),
            wn: Some(wn),
            zeta: Some(zeta),
            scheduled,
        };
        assert_eq!(s(9.62, 0.1, false, true).label(), "zvd 9.62/0.1");
        let widened = (f64::from(9.62f32), f64::from(0.1f32));
        assert_eq!(s(widened.0, widened.1, false, true).label(), "zvd 9.62/0.1");
        assert_eq!(
            s(11.172042009264448, 0.1, true, true).label(),
            "zvd 11.17/0.1 scheduled"
        );
        assert_eq!(s(9.62, 0.1, false, false).label(), "off (zvd 9.62/0.1)");
        assert_eq!(Shaping::NONE.label(), "none");
        assert_eq!(short(0.1053), "0.1053");
        assert_eq!(short(120.0), "120");
        assert_eq!(short(0.0), "0");
    }
}
