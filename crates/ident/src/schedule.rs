//! The mount's mode as a function of another joint's angle (the elbow's, for the shoulder), fitted
//! from identification segments made at several poses, and the shaper schedule the daemon runs.
//!
//! Each segment's pose is the followed joint's mean measured position while the mode rang (a
//! segment during which that joint moved is left out). Segments at one pose are pooled; the poses
//! are fitted with the physical model of a planar two-link arm: the inertia about the shoulder is
//! `J(q) = a + b cos q` at a constant stiffness `k`, so `1 / wn^2 = a/k + (b/k) cos q`, a straight
//! line in `cos q` (weighted by each pose's interval). `wn(0)` and `coupling = b/a` are what
//! `shaper.schedule` takes. Damping is fitted as a constant or, when the data support a slope
//! (two standard errors), as linear in `q`. With fewer than three poses, or a slope in `cos q`
//! within two standard errors of zero, there is no pose dependence to schedule, and the fit says so
//! rather than inventing one.

use serde::Serialize;
use shaper::ShaperType;

use crate::error::IdentError;
use crate::identify::{Identification, SegmentResult};
use crate::linreg::fit_line;
use crate::read::Recording;
use crate::uncertainty::Z95;
use crate::uncertainty::{pool, Pooled};

/// Segments whose followed joint's angle differs by less than this (rad) are at one pose.
pub const SAME_POSE: f64 = 0.05;
/// A segment during which the followed joint moved more than this (rad) has no single pose.
pub const STILL: f64 = 0.02;
/// The shortest still part of a segment fitted again (s), as the segmenter asks of a segment.
pub const MIN_STILL_S: f64 = 1.0;
/// A pose dependence whose frequencies differ by less than this over the poses (fraction) is
/// not worth a schedule: ZVD's 5 % band is some 28 % wide.
pub const MIN_SPREAD: f64 = 0.005;
/// Residual vibration the comparison of designs asks of each (fraction of the unshaped move's).
pub const TOLERANCE: f64 = 0.01;

/// The mode at one pose.
#[derive(Debug, Clone, Serialize)]
pub struct PoseFit {
    /// The followed joint's angle (rad): the mean over the pose's segments.
    pub angle: f64,
    /// Segments pooled.
    pub segments: usize,
    /// Natural frequency (rad/s), pooled.
    pub wn: Pooled,
    /// Damping ratio, pooled.
    pub zeta: Pooled,
}

/// `wn(q) = wn0 sqrt((1 + coupling) / (1 + coupling cos q))`, `zeta(q) = zeta0 + zeta_slope q`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Model {
    /// Natural frequency at angle 0 (rad/s).
    pub wn0: f64,
    /// `b / a` of the inertia `a + b cos q`.
    pub coupling: f64,
    /// Damping ratio at angle 0.
    pub zeta0: f64,
    /// Damping slope (1/rad); 0 when the damping is fitted as a constant.
    pub zeta_slope: f64,
}

impl Model {
    /// The mode at angle `q`.
    pub fn at(&self, q: f64) -> (f64, f64) {
        let f = ((1.0 + self.coupling) / (1.0 + self.coupling * q.cos())).sqrt();
        (self.wn0 * f, self.zeta0 + self.zeta_slope * q)
    }

    /// The `shaper = { ... }` line of the followed joint's `[[joint]]` for a `kind` shaper.
    pub fn toml_line(&self, kind: ShaperType, follows: &str) -> String {
        let slope = if self.zeta_slope == 0.0 {
            String::new()
        } else {
            format!(", zeta_slope = {:.5}", self.zeta_slope)
        };
        format!(
            "shaper = {{ type = \"{}\", wn = {:.4}, zeta = {:.4}, schedule = {{ joint = \"{follows}\", coupling = {:.4}{slope} }} }}",
            kind.name(),
            self.wn0,
            self.zeta0,
            self.coupling
        )
    }
}

/// One way of shaping every pose, and how it does at the worst of them.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    /// Shaper type name.
    #[serde(rename = "type")]
    pub shaper: &'static str,
    /// Scheduled (designed for each pose's modelled mode) or one design for all poses.
    pub scheduled: bool,
    /// The longest duration over the poses (s): the time penalty of a move.
    pub penalty: f64,
    /// The worst residual vibration over the fitted poses (fraction).
    pub worst_residual: f64,
}

/// The schedule fitted from a log.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduleFit {
    /// The joint on the mount.
    pub joint: String,
    /// The joint whose angle the mode follows.
    pub follows: String,
    /// The mode at each pose, in angle order.
    pub poses: Vec<PoseFit>,
    /// The model, when the data support a pose dependence.
    pub model: Option<Model>,
    /// Why there is no model, or what it rests on.
    pub verdict: String,
    /// The model's largest deviation from a pose's pooled wn (fraction), when there is a model.
    pub worst_fit: Option<f64>,
    /// Scheduled short designs against one robust design for every pose, shortest first.
    pub candidates: Vec<Candidate>,
}

/// One segment at one pose: the followed joint's angle, and `(value, std)` of wn and zeta.
#[derive(Debug, Clone, Copy)]
struct AtPose {
    angle: f64,
    wn: (f64, Option<f64>),
    zeta: (f64, Option<f64>),
}

/// Segment `g` of `joint` at the pose of `follows`: as fitted, when that joint stayed still; fitted
/// again on the part before it moved, when it moved later on (a calibration's next pose begins
/// while its last step still rings); `None` when under [`MIN_STILL_S`] of it was still.
fn at_pose(rec: &Recording, joint: &str, follows: &str, g: &SegmentResult) -> Option<AtPose> {
    let (t, y) = rec.joints.get(follows)?.position.window(g.start, g.end);
    let first = *y.first()?;
    let moved = y.iter().position(|v| (v - first).abs() > STILL);
    let still = &y[..moved.unwrap_or(y.len())];
    let angle = still.iter().sum::<f64>() / still.len() as f64;
    let std = |ci: Option<[f64; 2]>| ci.map(|c| (c[1] - c[0]) / (2.0 * Z95));
    let Some(k) = moved else {
        return Some(AtPose {
            angle,
            wn: (g.wn, std(g.wn_ci95)),
            zeta: (g.zeta, std(g.zeta_ci95)),
        });
    };
    let log = rec.joints.get(joint)?;
    let response = if log.link.is_empty() {
        &log.position
    } else {
        &log.link
    };
    let (tw, yw) = response.window(g.start, t[k]);
    if tw.last().is_none_or(|&end| end - g.start < MIN_STILL_S) {
        return None;
    }
    let f = crate::nls::fit(tw, yw).ok()?;
    Some(AtPose {
        angle,
        wn: (f.mode.wn, f.mode.wn_std),
        zeta: (f.mode.zeta, f.mode.zeta_std),
    })
}

/// Fit the schedule of `id`'s joint on `follows` from the segments `id` fitted in `rec`.
pub fn fit(rec: &Recording, id: &Identification, follows: &str) -> Result<ScheduleFit, IdentError> {
    if !rec.joints.contains_key(follows) {
        return Err(IdentError::UnknownJoint {
            joint: follows.into(),
            available: rec.joints.keys().cloned().collect::<Vec<_>>().join(", "),
        });
    }
    let mut at: Vec<AtPose> = id
        .segments
        .iter()
        .filter_map(|g| at_pose(rec, &id.joint, follows, g))
        .collect();
    at.sort_by(|a, b| a.angle.total_cmp(&b.angle));
    let mut poses: Vec<PoseFit> = Vec::new();
    for group in at.chunk_by(|a, b| b.angle - a.angle <= SAME_POSE) {
        let wn = pool(&group.iter().map(|g| g.wn).collect::<Vec<_>>());
        let zeta = pool(&group.iter().map(|g| g.zeta).collect::<Vec<_>>());
        if let (Some(wn), Some(zeta)) = (wn, zeta) {
            poses.push(PoseFit {
                angle: group.iter().map(|g| g.angle).sum::<f64>() / group.len() as f64,
                segments: group.len(),
                wn,
                zeta,
            });
        }
    }

    let (model, verdict) = model_of(&poses);
    let worst_fit = model.map(|m| {
        poses
            .iter()
            .map(|p| (m.at(p.angle).0 / p.wn.value - 1.0).abs())
            .fold(0.0, f64::max)
    });
    let candidates = model.map_or_else(Vec::new, |m| compare(&m, &poses));
    Ok(ScheduleFit {
        joint: id.joint.clone(),
        follows: follows.to_owned(),
        poses,
        model,
        verdict,
        worst_fit,
        candidates,
    })
}

/// The model through the poses, or why there is none.
fn model_of(poses: &[PoseFit]) -> (Option<Model>, String) {
    if poses.len() < 3 {
        return (
            None,
            format!(
                "{} pose(s): a pose dependence needs identification at three or more (ident calibrate makes them)",
                poses.len()
            ),
        );
    }
    let c: Vec<f64> = poses.iter().map(|p| p.angle.cos()).collect();
    let inv: Vec<f64> = poses.iter().map(|p| p.wn.value.powi(-2)).collect();
    // The standard error of 1/wn^2 is 2 std(wn) / wn^3.
    let w: Vec<f64> = poses
        .iter()
        .map(|p| {
            p.wn.std
                .map_or(1.0, |s| (p.wn.value.powi(3) / (2.0 * s)).powi(2))
        })
        .collect();
    let Some(line) = fit_line(&c, &inv, Some(&w)) else {
        return (
            None,
            "the poses do not change cos(angle): no pose dependence can be seen".into(),
        );
    };
    let significant = line
        .slope_std
        .is_some_and(|s| line.slope.abs() > 2.0 * s.max(f64::MIN_POSITIVE));
    if !significant {
        return (
            None,
            format!(
                "no pose dependence: 1/wn^2 changes with cos(angle) by {:.3e} +- {:.1e}, within two standard errors of none; one shaper fits every pose",
                line.slope,
                line.slope_std.unwrap_or(f64::NAN)
            ),
        );
    }
    let (alpha, beta) = (line.intercept, line.slope);
    // Significant, but too small to matter: the frequencies the line predicts over the poses
    // differ by less than a design's band would notice.
    let spread = {
        let wn_at = |c: f64| (alpha + beta * c).max(f64::MIN_POSITIVE).sqrt().recip();
        let (lo, hi) = c.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &c| {
            (a.min(wn_at(c)), b.max(wn_at(c)))
        });
        hi / lo - 1.0
    };
    if spread < MIN_SPREAD {
        return (
            None,
            format!(
                "no pose dependence worth scheduling: the fitted frequencies differ by {:.2} % over the poses (under {} %); one shaper fits every pose",
                100.0 * spread,
                100.0 * MIN_SPREAD
            ),
        );
    }
    if alpha <= 0.0 || (alpha + beta) <= 0.0 || (beta / alpha).abs() >= 1.0 {
        return (
            None,
            format!("the poses' frequencies fit no positive inertia a + b cos q (1/wn^2 = {alpha:.3e} + {beta:.3e} cos q)"),
        );
    }
    let q: Vec<f64> = poses.iter().map(|p| p.angle).collect();
    let z: Vec<f64> = poses.iter().map(|p| p.zeta.value).collect();
    let zw: Vec<f64> = poses
        .iter()
        .map(|p| p.zeta.std.map_or(1.0, |s| s.powi(-2)))
        .collect();
    let zline = fit_line(&q, &z, Some(&zw));
    let (zeta0, zeta_slope) = match zline {
        Some(l) if l.slope_std.is_some_and(|s| l.slope.abs() > 2.0 * s) => (l.intercept, l.slope),
        _ => {
            let p = pool(
                &poses
                    .iter()
                    .map(|p| (p.zeta.value, p.zeta.std))
                    .collect::<Vec<_>>(),
            );
            (p.map_or(f64::NAN, |p| p.value), 0.0)
        }
    };
    let model = Model {
        wn0: (alpha + beta).sqrt().recip(),
        coupling: beta / alpha,
        zeta0,
        zeta_slope,
    };
    let verdict = format!(
        "the mode follows the pose over {} poses: inertia 1 + {:.3} cos q, damping {}",
        poses.len(),
        model.coupling,
        if zeta_slope == 0.0 {
            "constant"
        } else {
            "linear in q"
        }
    );
    (Some(model), verdict)
}

/// Scheduled short designs (each pose designed at the model's mode there) against one robust
/// design at the middle of the fitted range, judged at every pose's measured mode.
fn compare(m: &Model, poses: &[PoseFit]) -> Vec<Candidate> {
    let residual = |imp: &shaper::Impulses, p: &PoseFit| {
        imp.residual_vibration(p.wn.value, p.zeta.value)
            .unwrap_or(1.0)
    };
    let mut out = Vec::new();
    for kind in [
        ShaperType::Zv,
        ShaperType::UmZv,
        ShaperType::Mzv,
        ShaperType::Zvd,
    ] {
        let (mut worst, mut penalty) = (0.0f64, 0.0f64);
        for p in poses {
            let (wn, zeta) = m.at(p.angle);
            let Ok(imp) = kind.design(wn, zeta) else {
                worst = 1.0;
                continue;
            };
            worst = worst.max(residual(&imp, p));
            penalty = penalty.max(imp.duration());
        }
        out.push(Candidate {
            shaper: kind.name(),
            scheduled: true,
            penalty,
            worst_residual: worst,
        });
    }
    let (lo, hi) = poses.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.wn.value), b.max(p.wn.value))
    });
    let zeta = poses.iter().map(|p| p.zeta.value).sum::<f64>() / poses.len() as f64;
    for kind in [
        ShaperType::Zvd,
        ShaperType::Ei,
        ShaperType::Zvdd,
        ShaperType::TwoHumpEi,
        ShaperType::Zvddd,
    ] {
        let Ok(imp) = kind.design((lo * hi).sqrt(), zeta) else {
            continue;
        };
        let worst = poses.iter().map(|p| residual(&imp, p)).fold(0.0, f64::max);
        out.push(Candidate {
            shaper: kind.name(),
            scheduled: false,
            penalty: imp.duration(),
            worst_residual: worst,
        });
    }
    out.sort_by(|a, b| a.penalty.total_cmp(&b.penalty));
    out
}

impl ScheduleFit {
    /// The shortest candidate within [`TOLERANCE`] at every pose.
    pub fn best(&self) -> Option<&Candidate> {
        self.candidates
            .iter()
            .find(|c| c.worst_residual <= TOLERANCE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(angle: f64, wn: f64, std: f64, zeta: f64) -> PoseFit {
        let p = |v: f64, s: f64| Pooled {
            value: v,
            std: Some(s),
            ci95: None,
            q: 0.0,
            df: 0,
            inconsistent: false,
        };
        PoseFit {
            angle,
            segments: 1,
            wn: p(wn, std),
            zeta: p(zeta, 1e-3),
        }
    }

    /// Poses on the exact model (coupling 0.68) give it back, with a constant damping.
    #[test]
    fn the_model_is_recovered_from_poses_on_it() {
        let truth = Model {
            wn0: 9.62,
            coupling: 0.68,
            zeta0: 0.094,
            zeta_slope: 0.0,
        };
        let poses: Vec<PoseFit> = [-1.2, -0.6, 0.0, 0.6, 1.2]
            .iter()
            .enumerate()
            .map(|(i, &q)| {
                // A little scatter, within the stated error.
                let wn = truth.at(q).0 * (1.0 + 1e-4 * (i as f64 - 2.0));
                pose(q, wn, 0.01, 0.094)
            })
            .collect();
        let (m, verdict) = model_of(&poses);
        let m = m.unwrap_or_else(|| panic!("{verdict}"));
        assert!((m.wn0 / 9.62 - 1.0).abs() < 1e-3, "{m:?}");
        assert!((m.coupling - 0.68).abs() < 0.01, "{m:?}");
        assert_eq!(m.zeta_slope, 0.0);
        assert!(m
            .toml_line(ShaperType::Zvd, "elbow")
            .contains("coupling = 0.6"));
        // Scheduled ZVD is within 1 % everywhere; the comparison lists it.
        let cands = compare(&m, &poses);
        let zvd = cands
            .iter()
            .find(|c| c.scheduled && c.shaper == "zvd")
            .unwrap();
        assert!(zvd.worst_residual < 0.01, "{zvd:?}");
    }

    #[test]
    fn a_fixed_mode_has_no_pose_dependence() {
        let poses: Vec<PoseFit> = [-1.0, 0.0, 1.0]
            .iter()
            .enumerate()
            .map(|(i, &q)| pose(q, 9.62 + 0.005 * (i as f64 - 1.0), 0.01, 0.094))
            .collect();
        let (m, verdict) = model_of(&poses);
        assert!(m.is_none(), "{m:?}");
        assert!(verdict.starts_with("no pose dependence"), "{verdict}");
        let (m, verdict) = model_of(&poses[..2]);
        assert!(
            m.is_none() && verdict.contains("three or more"),
            "{verdict}"
        );
    }
}
