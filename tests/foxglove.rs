//! `deploy/foxglove-layout.json` is valid JSON whose every panel is placed, and whose every
//! referenced topic and field (`/topic.field`) exists in the log of a `run --sim`.

mod common;

use std::collections::BTreeSet;
use std::time::Duration;

use common::tools::repo;
use common::*;
use rosc::OscType;
use serde_json::Value;

/// Every string under the keys `value` (a plot's message path) and `topicPath` (a raw-message
/// panel's topic) of the layout's panels.
fn paths(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("value" | "topicPath", Value::String(s)) => out.push(s.clone()),
                    _ => paths(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| paths(x, out)),
        _ => {}
    }
}

/// The panel ids the layout tree places.
fn placed(v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::String(id) => {
            out.insert(id.clone());
        }
        Value::Object(m) => {
            for k in ["first", "second"] {
                placed(&m[k], out);
            }
        }
        other => panic!("a layout node is a panel id or a split: {other}"),
    }
}

#[test]
fn every_topic_and_field_of_the_layout_is_in_a_sim_log() {
    let text = std::fs::read_to_string(repo().join("deploy/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let panels = layout["configById"].as_object().expect("configById");
    let mut ids = BTreeSet::new();
    placed(&layout["layout"], &mut ids);
    assert_eq!(
        ids,
        panels.keys().cloned().collect::<BTreeSet<_>>(),
        "every panel placed once, and only those"
    );
    let mut refs = Vec::new();
    paths(&layout["configById"], &mut refs);
    for want in [
        "/joint/shoulder/command.reference",
        "/joint/shoulder/command.shaped",
        "/joint/shoulder/link.angle",
    ] {
        assert!(refs.iter().any(|r| r == want), "the layout plots {want}");
    }
    assert!(
        refs.iter().any(|r| r.starts_with("/stats.")),
        "and the stats"
    );

    // A short run with a move, so that every topic has messages.
    let d = start(|_| {});
    d.send("/arm/shoulder/angle", vec![OscType::Float(0.5)]);
    d.send("/arm/condition", vec![OscType::String("foxglove".into())]);
    assert!(wait_for(Duration::from_secs(3), || (d.servo_position(1)
        - 0.5)
        .abs()
        < 0.01));
    assert!(wait_for(Duration::from_secs(3), || d
        .daemon
        .osc_stats()
        .received
        >= 2));
    // /stats comes once a second of ticks.
    assert!(wait_for(Duration::from_secs(5), || d.daemon.ticks() >= 1500));
    let finished = d.daemon.shutdown();
    let log = read_mcap(&finished.logs[0]);
    let mut need_stats = true;
    for r in &refs {
        let (topic, field) = match r.split_once('.') {
            Some((t, f)) => (t, Some(f)),
            None => (r.as_str(), None),
        };
        let msgs = log
            .get(topic)
            .unwrap_or_else(|| panic!("{r}: no topic {topic} in the log"));
        assert!(!msgs.is_empty(), "{r}: {topic} has messages");
        if topic == "/stats" {
            need_stats = false;
        }
        if let Some(f) = field {
            for m in msgs {
                let v = f
                    .split('.')
                    .try_fold(&m.value, |v, k| v.get(k))
                    .unwrap_or_else(|| panic!("{r}: no field {f} in {}", m.value));
                assert!(v.is_number(), "{r}: a plotted field is a number: {v}");
            }
        }
    }
    assert!(!need_stats);
}
