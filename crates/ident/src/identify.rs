//! The whole job for one joint: pick the series, segment, fit each segment (one bad segment does
//! not lose the others), pool per experiment, recommend. Its result is the `--json` report.

use serde::Serialize;

use crate::error::IdentError;
use crate::estimate::Method;
use crate::mode::ModeFit;
use crate::nls::{self, NlsFit};
use crate::read::{Recording, Series, Truncation};
use crate::recommend::{recommend, Recommendation};
use crate::response;
use crate::segment::{find_segments, Experiment, Rejected, Window};
use crate::uncertainty::{ci95, pool_modes, Pooled};
use thirdarm_log::{command_topic, link_topic, state_topic};

/// Where the response came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// `/joint/{name}/link`: the measured link angle.
    Link,
    /// `/joint/{name}/state` `position`: the servo's own encoder, a fallback.
    ServoPosition,
}

/// One fitted segment.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentResult {
    /// Forced or free.
    pub experiment: Experiment,
    /// Start (s from the start of the log).
    pub start: f64,
    /// End (s).
    pub end: f64,
    /// Samples fitted.
    pub samples: usize,
    /// Natural frequency (rad/s).
    pub wn: f64,
    /// 95 % interval of wn, when the method gives one.
    pub wn_ci95: Option<[f64; 2]>,
    /// Damping ratio.
    pub zeta: f64,
    /// 95 % interval of zeta.
    pub zeta_ci95: Option<[f64; 2]>,
    /// Details of the least-squares fit (methods `nls`, `response`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nls: Option<NlsDetails>,
    /// The servo delay (s) and its standard error, from a forced-response fit (method `response`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay: Option<[f64; 2]>,
    /// The fitted curve, for plots.
    #[serde(skip)]
    pub curve: Option<NlsFit>,
}

/// What the least-squares fit found besides the mode.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct NlsDetails {
    /// Initial amplitude (rad).
    pub amplitude: f64,
    /// Offset at the start (rad), relative to nothing: the sensor's level.
    pub offset: f64,
    /// Drift (rad/s).
    pub drift: f64,
    /// Residual standard deviation (rad).
    pub residual_std: f64,
    /// Lag-1 autocorrelation of the residuals.
    pub r1: f64,
    /// Factor applied to the error bars for it.
    pub inflation: f64,
}

/// The segments of one experiment pooled.
#[derive(Debug, Clone, Serialize)]
pub struct Pooling {
    /// Forced or free.
    pub experiment: Experiment,
    /// Segments pooled.
    pub segments: usize,
    /// wn pooled (rad/s).
    pub wn: Pooled,
    /// zeta pooled.
    pub zeta: Pooled,
}

/// The report for one joint.
#[derive(Debug, Clone, Serialize)]
pub struct Identification {
    /// Joint name.
    pub joint: String,
    /// Where the response came from.
    pub source: Source,
    /// The estimator used.
    pub method: Method,
    /// The experiment the headline numbers come from: forced when there is any forced segment
    /// (the shaper is designed from the forced model), else free.
    pub experiment: Experiment,
    /// Natural frequency (rad/s).
    pub wn: f64,
    /// 95 % interval of wn.
    pub wn_ci95: Option<[f64; 2]>,
    /// Damping ratio.
    pub zeta: f64,
    /// 95 % interval of zeta.
    pub zeta_ci95: Option<[f64; 2]>,
    /// Whether the headline experiment's segments agree (Cochran's Q, both parameters).
    pub consistent: bool,
    /// Each experiment's pooling (the headline one first).
    pub pooled: Vec<Pooling>,
    /// Every fitted segment in time order.
    pub segments: Vec<SegmentResult>,
    /// Every rejected candidate, with why.
    pub rejected: Vec<Rejected>,
    /// The shaper to use.
    pub recommendation: Option<Recommendation>,
    /// Things the user should know (fallbacks, truncation, disagreement).
    pub warnings: Vec<String>,
    /// Set when the log was cut short.
    pub truncation: Option<Truncation>,
    /// Every joint's tracking lag, for its `lag_ms` (those that moved; name order).
    pub lags: Vec<crate::lag::JointLag>,
}

/// Identify `joint` in `rec` with `method`; without a name, the only joint with a link topic (or,
/// when none has one, the only joint with a servo state).
pub fn identify(
    rec: &Recording,
    joint: Option<&str>,
    method: Method,
) -> Result<Identification, IdentError> {
    let names = || {
        let v: Vec<&str> = rec.joints.keys().map(String::as_str).collect();
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let name = match joint {
        Some(j) => {
            if !rec.joints.contains_key(j) {
                return Err(IdentError::UnknownJoint {
                    joint: j.into(),
                    available: names(),
                });
            }
            j.to_string()
        }
        None => {
            // The joint with a measured link angle is the one being identified; failing that,
            // the only one with any response.
            let pick = |f: fn(&crate::read::JointLog) -> bool| -> Vec<&String> {
                rec.joints
                    .iter()
                    .filter(|(_, l)| f(l))
                    .map(|(n, _)| n)
                    .collect()
            };
            let linked = pick(|l| !l.link.is_empty());
            let with = if linked.is_empty() {
                pick(|l| !l.position.is_empty())
            } else {
                linked
            };
            match with.as_slice() {
                [one] => (*one).clone(),
                [] => {
                    return Err(IdentError::UnknownJoint {
                        joint: "(any)".into(),
                        available: names(),
                    })
                }
                _ => return Err(IdentError::AmbiguousJoint { available: names() }),
            }
        }
    };
    let log = &rec.joints[&name];
    let mut warnings = Vec::new();
    if let Some(t) = &rec.truncation {
        warnings.push(format!(
            "the log was cut short: {} bytes after byte {} were lost ({}); fitted what was whole",
            t.bytes_lost, t.bytes_read, t.reason
        ));
    }
    if rec.malformed > 0 {
        warnings.push(format!(
            "{} joint messages did not decode and were skipped",
            rec.malformed
        ));
    }
    let (response, source): (&Series, Source) = if !log.link.is_empty() {
        (&log.link, Source::Link)
    } else if !log.position.is_empty() {
        warnings.push(format!(
            "no `{}` messages: using the servo position from `{}`, which sees the mount's vibration only through the servo's tracking error",
            link_topic(&name),
            state_topic(&name)
        ));
        (&log.position, Source::ServoPosition)
    } else {
        return Err(IdentError::MissingTopic {
            joint: name.clone(),
            topic: link_topic(&name),
            hint: "log the link angle (IMU or simulator) or the servo state",
        });
    };
    if log.shaped.is_empty() {
        return Err(IdentError::MissingTopic {
            joint: name.clone(),
            topic: command_topic(&name),
            hint: "segments are found from the commanded moves; record with `thirdarm run`",
        });
    }
    let (windows, mut rejected) = find_segments(&log.shaped, response);
    let mut segments = Vec::new();
    for w in windows {
        match fit_window(response, &log.shaped, &w, method) {
            Ok(s) => segments.push(s),
            Err(e) => rejected.push(Rejected {
                experiment: w.experiment,
                start: w.start,
                end: w.end,
                reason: e.to_string(),
            }),
        }
    }
    rejected.sort_by(|a, b| a.start.total_cmp(&b.start));
    let pooled: Vec<Pooling> = [Experiment::Forced, Experiment::Free]
        .into_iter()
        .filter_map(|e| {
            let fits: Vec<ModeFit> = segments
                .iter()
                .filter(|s| s.experiment == e)
                .map(|s| ModeFit {
                    wn: s.wn,
                    zeta: s.zeta,
                    wn_std: s
                        .wn_ci95
                        .map(|c| (c[1] - c[0]) / (2.0 * crate::uncertainty::Z95)),
                    zeta_std: s
                        .zeta_ci95
                        .map(|c| (c[1] - c[0]) / (2.0 * crate::uncertainty::Z95)),
                })
                .collect();
            let (wn, zeta) = pool_modes(&fits)?;
            Some(Pooling {
                experiment: e,
                segments: fits.len(),
                wn,
                zeta,
            })
        })
        .collect();
    let Some(head) = pooled.first().cloned() else {
        let reasons = if rejected.is_empty() {
            "no commanded move or release found".to_string()
        } else {
            rejected
                .iter()
                .map(|r| {
                    format!(
                        "{} {:.2}-{:.2} s: {}",
                        r.experiment.name(),
                        r.start,
                        r.end,
                        r.reason
                    )
                })
                .collect::<Vec<_>>()
                .join("; ")
        };
        return Err(IdentError::NoSegments {
            joint: name,
            reasons,
        });
    };
    let consistent = !(head.wn.inconsistent || head.zeta.inconsistent);
    if !consistent {
        let spread = |f: fn(&SegmentResult) -> f64, centre: f64| {
            let own = segments
                .iter()
                .filter(|s| s.experiment == head.experiment)
                .map(f);
            let (lo, hi) = own.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
            100.0 * (hi - lo) / centre
        };
        warnings.push(format!(
            "the {} segments disagree beyond their error bars (Cochran's Q: wn {:.1}, zeta {:.1} on {} df; spread wn {:.2} %, zeta {:.1} %): a different wearer, a loose socket, or dynamics the model lacks; the intervals were widened",
            head.experiment.name(),
            head.wn.q,
            head.zeta.q,
            head.wn.df,
            spread(|s| s.wn, head.wn.value),
            spread(|s| s.zeta, head.zeta.value),
        ));
    }
    if pooled.len() > 1 {
        warnings.push(
            "the log holds forced and free segments; they are different models and were pooled separately (the headline is forced)".into(),
        );
    }
    let wn_range = head.wn.ci95.unwrap_or([head.wn.value; 2]);
    let zeta_range = head.zeta.ci95.unwrap_or([head.zeta.value; 2]);
    let recommendation = recommend(head.wn.value, head.zeta.value, wn_range, zeta_range).ok();
    Ok(Identification {
        joint: name,
        source,
        method,
        experiment: head.experiment,
        wn: head.wn.value,
        wn_ci95: head.wn.ci95,
        zeta: head.zeta.value,
        zeta_ci95: head.zeta.ci95,
        consistent,
        pooled,
        segments,
        rejected,
        recommendation,
        warnings,
        truncation: rec.truncation.clone(),
        lags: crate::lag::fit_all(rec),
    })
}

/// Fit one window with `method`.
fn fit_window(
    response: &Series,
    command: &Series,
    w: &Window,
    method: Method,
) -> Result<SegmentResult, IdentError> {
    let (t, y) = response.window(w.start, w.end);
    let (mut mode, curve) = match method {
        Method::Nls | Method::Response => {
            let f = nls::fit(t, y)?;
            (f.mode, Some(f))
        }
        m => (m.fit(t, y, w.level)?, None),
    };
    let mut delay = None;
    if method == Method::Response && w.experiment == Experiment::Forced {
        // From a little before the move to the end of the ringing.
        let (tr, yr) = response.window(w.move_start - RESPONSE_LEAD, w.end);
        let r = response::fit(tr, yr, command, mode)?;
        mode = r.mode;
        delay = Some([r.delay, r.delay_std]);
    }
    let nls = curve.as_ref().map(|f| NlsDetails {
        amplitude: f.amplitude,
        offset: f.offset(),
        drift: f.drift(),
        residual_std: f.residual_std,
        r1: f.r1,
        inflation: f.inflation,
    });
    Ok(SegmentResult {
        experiment: w.experiment,
        start: w.start,
        end: w.end,
        samples: t.len(),
        wn: mode.wn,
        wn_ci95: mode.wn_std.map(|s| ci95(mode.wn, s)),
        zeta: mode.zeta,
        zeta_ci95: mode.zeta_std.map(|s| ci95(mode.zeta, s)),
        nls,
        delay,
        curve,
    })
}

/// How long before a move the forced-response fit starts (s): the plant at rest.
const RESPONSE_LEAD: f64 = 0.1;
