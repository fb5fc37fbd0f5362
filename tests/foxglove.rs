//! Foxglove: `deploy/foxglove-layout.json` is valid JSON whose every panel is placed, and whose
//! every referenced topic and field (`/topic.field`) exists in the log of a `run --sim`; the
//! live view (`run --foxglove`) advertises the log's channels to Foxglove's own client, which
//! decodes them against their schemas and sees a move sent over OSC; its front door admits the
//! hosts of `foxglove.allow` only. What the live view costs is `tests/foxglove_cost.rs`.

mod common;

use std::collections::BTreeSet;
use std::time::Duration;

use common::tools::repo;
use common::*;
use common::{process, viewer};
use rosc::OscType;
use serde_json::Value;
use thirdarm_daemon::config::Override;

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

/// The joint names of the built-in sim config.
fn builtin_joints() -> Vec<String> {
    let cfg = thirdarm_daemon::config::Config::builtin_sim_with(&[]).unwrap();
    cfg.joints.iter().map(|j| j.name.clone()).collect()
}

#[test]
fn a_live_viewer_decodes_the_logs_topics_and_sees_a_move_sent_over_osc() {
    let Some(client) = viewer::client_dir() else {
        return;
    };
    let _one = process::one_at_a_time();
    let p = process::Process::start_with(None, &["--foxglove", "127.0.0.1:0"]);
    let url = viewer::live_url(&p);
    let v = viewer::Viewer::start(
        &client,
        &url,
        3.0,
        viewer::Mode::Read,
        &[
            "+/joint/shoulder/command",
            "/joint/shoulder/link",
            "+/events",
        ],
    );
    p.send("/arm/shoulder/angle", vec![OscType::Float(0.8)]);
    let got = v.report();

    // The same channels as a log: every topic, with its schema's name, JSON.
    let channels = thirdarm_log::Channels::new(&builtin_joints());
    let want: BTreeSet<(String, String)> = channels
        .specs()
        .iter()
        .map(|s| (s.topic.clone(), s.schema_name.to_string()))
        .collect();
    let advertised: BTreeSet<(String, String)> = got["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            assert_eq!(c["encoding"], "json");
            assert_eq!(c["schemaEncoding"], "jsonschema");
            (
                c["topic"].as_str().unwrap().to_string(),
                c["schemaName"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(advertised, want);
    // So the shipped layout opens on the live connection as on a file.
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("deploy/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let mut refs = Vec::new();
    paths(&layout["configById"], &mut refs);
    for r in &refs {
        let topic = r.split_once('.').map_or(r.as_str(), |(t, _)| t);
        assert!(
            advertised.iter().any(|(t, _)| t == topic),
            "the layout's {topic} is advertised live"
        );
    }

    let topics = &got["topics"];
    for topic in ["/joint/shoulder/command", "/joint/shoulder/link", "/events"] {
        let t = &topics[topic];
        assert!(t["count"].as_u64().unwrap() > 0, "{topic}: {t}");
        assert_eq!(t["invalid"], 0, "{topic}: {}", t["firstError"]);
    }
    for topic in ["/joint/shoulder/command", "/joint/shoulder/link"] {
        let t = &topics[topic];
        let span_s = (t["lastNs"].as_str().unwrap().parse::<u64>().unwrap()
            - t["firstNs"].as_str().unwrap().parse::<u64>().unwrap()) as f64
            * 1e-9;
        assert!(span_s >= 2.5, "{topic}: {span_s} s of messages in 3 s");
    }
    // The move: its event, and the command stream's reference and shaped command reaching it.
    let target = 0.8;
    let moved = topics["/events"]["messages"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| {
            let m = &e["msg"];
            m["kind"] == "move"
                && m["joint"] == "shoulder"
                && (m["to"].as_f64().unwrap() - 0.8).abs() < 1e-6
        });
    assert!(moved, "the move's event went live: {}", topics["/events"]);
    let commands = topics["/joint/shoulder/command"]["messages"]
        .as_array()
        .unwrap();
    let last = &commands.last().unwrap()["msg"];
    assert!(
        (last["reference"].as_f64().unwrap() - target).abs() < 1e-6,
        "{last}"
    );
    assert!(
        (last["shaped"].as_f64().unwrap() - target).abs() < 1e-3,
        "the shaped command arrived at the target: {last}"
    );
    assert!(
        commands
            .iter()
            .any(|c| c["msg"]["shaped"].as_f64().unwrap().abs() < 0.05),
        "and started from rest in the stream"
    );
}

#[test]
fn the_front_door_lets_in_the_hosts_of_foxglove_allow_only() {
    let Some(client) = viewer::client_dir() else {
        return;
    };
    // Listening on every address, this host allowed: a viewer comes in through the door.
    {
        let d = start(|o| {
            o.push(Override::new("test", "foxglove.listen", "0.0.0.0:0"));
            o.push(Override::new(
                "test",
                "foxglove.allow",
                vec!["127.0.0.1".to_string()],
            ));
        });
        let port = d.daemon.live_addr().unwrap().port();
        let v = viewer::Viewer::start(
            &client,
            &format!("ws://127.0.0.1:{port}"),
            1.5,
            viewer::Mode::Read,
            &["/joint/shoulder/link"],
        );
        let got = v.report();
        let link = &got["topics"]["/joint/shoulder/link"];
        assert!(link["count"].as_u64().unwrap() > 30, "{link}");
        assert_eq!(link["invalid"], 0);
        drop(d.daemon.shutdown());
    }

    // This host not allowed: the connection is closed at once, and counted.
    let d = start(|o| {
        o.push(Override::new("test", "foxglove.listen", "127.0.0.1:0"));
        o.push(Override::new(
            "test",
            "foxglove.allow",
            vec!["10.0.0.0/8".to_string()],
        ));
    });
    let addr = d.daemon.live_addr().unwrap();
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    use std::io::{Read, Write};
    let _ = s.write_all(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n");
    let mut buf = [0u8; 64];
    assert_eq!(s.read(&mut buf).unwrap_or(0), 0, "closed without a word");
    // /stats comes once a second of ticks.
    let t = d.daemon.ticks();
    assert!(wait_for(Duration::from_secs(5), || d.daemon.ticks() >= t + 1500));
    let finished = d.daemon.shutdown();
    let log = read_mcap(&finished.logs[0]);
    let last = &log["/stats"].last().unwrap().value;
    assert_eq!(last["live_foreign"], 1, "{last}");
    assert_eq!(last["live_viewers"], 0, "{last}");
}
