//! Whole-chain tests through MCAP files written in the daemon's format: synthetic runs of
//! commanded steps through a known plant, read back, segmented, fitted and pooled.

use ident::estimate::Method;
use ident::read::{read_log, JointFilter, Recording};
use ident::segment::Experiment;
use ident::synth::{step_train, write_log, SynthJoint};
use ident::{identify, IdentError};

const WN: f64 = 9.62;
const ZETA: f64 = 0.094;
/// Five 1.45 rad moves and back, 6 s apart.
const STEPS: [(f64, f64); 5] = [
    (1.0, 1.45),
    (7.0, 0.0),
    (13.0, 1.45),
    (19.0, 0.0),
    (25.0, 1.45),
];

fn log(link: bool, position: bool) -> Vec<u8> {
    let (t, c, y) = step_train(WN, ZETA, &STEPS, 31.0, 200.0, 1e-3, 7);
    write_log(&[SynthJoint {
        name: "shoulder",
        t: &t,
        command: &c,
        link: link.then_some(&y[..]),
        position: position.then_some(&y[..]),
    }])
    .unwrap()
}

fn read(bytes: &[u8]) -> Recording {
    read_log("run.mcap", bytes, JointFilter::All, &mut |_, _| {}).unwrap()
}

#[test]
fn five_moves_recover_the_forced_model() {
    let id = identify(&read(&log(true, false)), None, Method::Nls).unwrap();
    assert_eq!(id.joint, "shoulder");
    assert_eq!(id.experiment, Experiment::Forced);
    assert_eq!(id.segments.len(), 5, "{:?}", id.rejected);
    let (wl, wh) = (id.wn_ci95.unwrap()[0], id.wn_ci95.unwrap()[1]);
    assert!(wl <= WN && WN <= wh, "{:?}", id.wn_ci95);
    let z = id.zeta_ci95.unwrap();
    assert!(z[0] <= ZETA && ZETA <= z[1], "{z:?}");
    assert!((id.wn / WN - 1.0).abs() < 0.002 && (id.zeta / ZETA - 1.0).abs() < 0.02);
    assert!(id.consistent);
    let rec = id.recommendation.as_ref().unwrap();
    assert!(rec.covers && rec.worst_residual <= 0.05);
    assert!(id.warnings.is_empty(), "{:?}", id.warnings);
    // The JSON report carries the contract's fields.
    let v = serde_json::to_value(&id).unwrap();
    for k in [
        "joint",
        "experiment",
        "wn",
        "wn_ci95",
        "zeta",
        "zeta_ci95",
        "segments",
        "recommendation",
    ] {
        assert!(v.get(k).is_some(), "{k}");
    }
    assert_eq!(v["experiment"], "forced");
}

#[test]
fn the_servo_position_is_the_fallback_with_a_warning() {
    let id = identify(&read(&log(false, true)), Some("shoulder"), Method::Nls).unwrap();
    assert_eq!(id.segments.len(), 5);
    assert!(
        id.warnings
            .iter()
            .any(|w| w.contains("/joint/shoulder/state")),
        "{:?}",
        id.warnings
    );
}

#[test]
fn a_truncated_log_still_fits_its_whole_chunks() {
    let bytes = log(true, false);
    let cut = &bytes[..bytes.len() * 6 / 10];
    let id = identify(&read(cut), None, Method::Nls).unwrap();
    let tr = id.truncation.as_ref().unwrap();
    assert!(tr.bytes_lost > 0);
    assert!(
        !id.segments.is_empty() && id.segments.len() < 5,
        "{}",
        id.segments.len()
    );
    assert!(id.warnings.iter().any(|w| w.contains("cut short")));
    assert!((id.wn / WN - 1.0).abs() < 0.005);
}

#[test]
fn a_segment_without_ringing_is_rejected_and_the_others_kept() {
    // The third move's ringing is removed (as if shaped): its segment has no oscillation.
    let (t, c, mut y) = step_train(WN, ZETA, &STEPS, 31.0, 200.0, 1e-3, 7);
    for (k, &tk) in t.iter().enumerate() {
        if (13.0..19.0).contains(&tk) {
            y[k] = 1.45 + 1e-3 * ((k * 7919 % 101) as f64 / 50.0 - 1.0);
        }
    }
    let bytes = write_log(&[SynthJoint {
        name: "shoulder",
        t: &t,
        command: &c,
        link: Some(&y),
        position: None,
    }])
    .unwrap();
    let id = identify(&read(&bytes), None, Method::Nls).unwrap();
    assert_eq!(id.segments.len(), 4);
    assert!(
        id.rejected
            .iter()
            .any(|r| r.start > 13.0 && r.start < 13.2 && r.reason.contains("no oscillation")),
        "{:?}",
        id.rejected
    );
}

#[test]
fn missing_joint_and_missing_topic_name_what_is_there() {
    let rec = read(&log(true, false));
    let err = identify(&rec, Some("elbow"), Method::Nls).unwrap_err();
    assert!(matches!(err, IdentError::UnknownJoint { .. }));
    assert!(err.to_string().contains("shoulder"), "{err}");
    let err = identify(&read(&log(false, false)), Some("shoulder"), Method::Nls).unwrap_err();
    assert!(matches!(err, IdentError::MissingTopic { .. }), "{err}");
    assert!(err.to_string().contains("/joint/shoulder/link"), "{err}");
}

#[test]
fn the_papers_method_runs_on_the_same_log() {
    let id = identify(&read(&log(true, false)), None, Method::Logdec).unwrap();
    assert_eq!(id.segments.len(), 5);
    assert!(id
        .segments
        .iter()
        .all(|s| s.wn_ci95.is_none() && s.nls.is_none()));
    // Pooled by the scatter of the five readings.
    assert!(id.wn_ci95.is_some());
    assert!((id.wn / WN - 1.0).abs() < 0.02, "{}", id.wn);
}

#[test]
fn the_forced_response_fit_reports_the_servo_delay() {
    // step_train steps exactly at a sample; read back, the command is interpolated linearly
    // between samples, so the step seems to ramp over one sample (5 ms at 200 Hz): its centre,
    // half a sample late, is the delay found.
    let id = identify(&read(&log(true, false)), None, Method::Response).unwrap();
    assert_eq!(id.segments.len(), 5, "{:?}", id.rejected);
    for s in &id.segments {
        let [d, sd] = s.delay.unwrap();
        assert!((d - 0.0025).abs() < 5e-4 && sd < 1e-3, "{d} +- {sd}");
    }
    assert!((id.wn / WN - 1.0).abs() < 0.002, "{}", id.wn);
}

#[test]
fn without_a_joint_name_the_one_with_a_link_topic_is_fitted() {
    let (t, c, y) = step_train(WN, ZETA, &STEPS, 31.0, 200.0, 1e-3, 7);
    let still = vec![0.0; t.len()];
    let bytes = write_log(&[
        SynthJoint {
            name: "elbow",
            t: &t,
            command: &still,
            link: None,
            position: Some(&still),
        },
        SynthJoint {
            name: "shoulder",
            t: &t,
            command: &c,
            link: Some(&y),
            position: Some(&y),
        },
    ])
    .unwrap();
    let rec = read(&bytes);
    assert_eq!(identify(&rec, None, Method::Nls).unwrap().joint, "shoulder");
    // Two joints with only servo states: the user must choose.
    let bytes = write_log(&[
        SynthJoint {
            name: "elbow",
            t: &t,
            command: &still,
            link: None,
            position: Some(&still),
        },
        SynthJoint {
            name: "shoulder",
            t: &t,
            command: &c,
            link: None,
            position: Some(&y),
        },
    ])
    .unwrap();
    let err = identify(&read(&bytes), None, Method::Nls).unwrap_err();
    assert!(matches!(err, IdentError::AmbiguousJoint { .. }), "{err}");
}
