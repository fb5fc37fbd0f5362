//! The address space of DESIGN.md section 5 decodes into the right commands; bundles nest;
//! timetags 'immediately', future and past; everything else is refused with a reason.

use rosc::{encoder, OscBundle, OscMessage, OscPacket, OscTime, OscType};
use shaper::ShaperType;
use thirdarm_daemon::command::Command;
use thirdarm_daemon::config::Config;
use thirdarm_daemon::osc::timetag::from_unix_ns;
use thirdarm_daemon::osc::{Action, Decoded, Decoder, Due};

const NOW: u64 = 1_765_000_000_000_000_000;
const IMMEDIATELY: OscTime = OscTime {
    seconds: 0,
    fractional: 1,
};

fn msg(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    })
}

fn bundle(timetag: OscTime, content: Vec<OscPacket>) -> OscPacket {
    OscPacket::Bundle(OscBundle { timetag, content })
}

fn decode(p: &OscPacket) -> Vec<Decoded> {
    Decoder::new(&Config::builtin_sim()).decode(&encoder::encode(p).unwrap(), NOW)
}

fn one(p: OscPacket) -> Result<Action, String> {
    let mut d = decode(&p);
    assert_eq!(d.len(), 1);
    d.remove(0).result
}

fn now(p: OscPacket) -> Command {
    match one(p) {
        Ok(Action::Now(c)) => c,
        other => panic!("expected a command now, got {other:?}"),
    }
}

fn refused(p: OscPacket, fragment: &str) {
    let e = one(p).expect_err("should be refused");
    assert!(e.contains(fragment), "reason {e:?} lacks {fragment:?}");
}

#[test]
fn every_address_decodes_into_its_command() {
    let cfg = Config::builtin_sim();
    let sh = cfg.joint_index("shoulder").unwrap();
    let elbow = cfg.joint_index("elbow").unwrap();
    use OscType::{Float as F, Int as I, String as S};
    assert_eq!(
        now(msg("/arm/shoulder/angle", vec![F(0.5)])),
        Command::MoveTo {
            joint: sh,
            angle: 0.5,
            velocity: None
        }
    );
    assert_eq!(
        now(msg("/arm/elbow/angle", vec![F(-0.25), F(2.0)])),
        Command::MoveTo {
            joint: elbow,
            angle: -0.25,
            velocity: Some(2.0)
        }
    );
    // An int where a float is expected.
    assert_eq!(
        now(msg("/arm/elbow/angle", vec![I(1)])),
        Command::MoveTo {
            joint: elbow,
            angle: 1.0,
            velocity: None
        }
    );
    let Command::Note {
        index,
        note: 38,
        velocity: 100,
        at_unix_ns: None,
    } = now(msg("/arm/note", vec![I(38), I(100)]))
    else {
        panic!()
    };
    assert_eq!(cfg.notes[index.get()].note, 38);
    // An integral float where an int is expected.
    assert!(matches!(
        now(msg("/arm/note", vec![F(42.0), F(0.0)])),
        Command::Note {
            note: 42,
            velocity: 0,
            ..
        }
    ));
    assert_eq!(
        now(msg("/arm/shaper/enable", vec![I(0)])),
        Command::ShaperEnable {
            joint: None,
            enabled: false
        }
    );
    assert_eq!(
        now(msg(
            "/arm/shoulder/shaper/enable",
            vec![OscType::Bool(true)]
        )),
        Command::ShaperEnable {
            joint: Some(sh),
            enabled: true
        }
    );
    let Command::ShaperDesign {
        joint,
        kind,
        wn,
        zeta,
        impulses,
    } = now(msg(
        "/arm/shoulder/shaper",
        vec![S("zvd".into()), F(8.5), F(0.1)],
    ))
    else {
        panic!()
    };
    assert_eq!(
        (joint, kind, wn, zeta as f32),
        (sh, ShaperType::Zvd, 8.5, 0.1)
    );
    assert_eq!(impulses.len(), 3);
    // Type only: keeps the configured wn and zeta.
    assert!(matches!(
        now(msg("/arm/shoulder/shaper", vec![S("ei".into())])),
        Command::ShaperDesign {
            kind: ShaperType::Ei,
            wn: 9.62,
            zeta: 0.1,
            ..
        }
    ));
    assert_eq!(now(msg("/arm/torque", vec![I(1)])), Command::Torque(true));
    assert_eq!(now(msg("/arm/stop", vec![])), Command::Stop);
    assert_eq!(now(msg("/arm/home", vec![])), Command::Home);
    assert_eq!(
        one(msg("/arm/condition", vec![S("shaped".into())])),
        Ok(Action::Condition("shaped".into()))
    );
    assert_eq!(
        one(msg("/imu/shoulder/angle", vec![F(0.125)])),
        Ok(Action::Imu {
            joint: sh,
            angle: 0.125
        })
    );
}

#[test]
fn bad_messages_are_refused_with_reasons() {
    use OscType::{Float as F, Int as I, String as S};
    refused(
        msg("/arm/shoulder/angle", vec![F(1.7)]),
        "outside its limits [-1.2, 1.6] rad",
    );
    refused(
        msg("/arm/shoulder/angle", vec![F(f32::NAN)]),
        "not a finite number",
    );
    refused(
        msg("/arm/shoulder/angle", vec![F(f32::INFINITY)]),
        "not a finite number",
    );
    refused(msg("/arm/shoulder/angle", vec![]), "expects f [f]");
    refused(
        msg("/arm/shoulder/angle", vec![S("x".into())]),
        "must be a number",
    );
    refused(
        msg("/arm/shoulder/angle", vec![F(0.1), F(9.0)]),
        "(0, 3.45] rad/s",
    );
    refused(
        msg("/arm/knee/angle", vec![F(0.1)]),
        "unknown joint \"knee\"",
    );
    refused(msg("/arm/note", vec![I(37), I(100)]), "not in the note map");
    refused(msg("/arm/note", vec![I(38), F(1.5)]), "not an integer");
    refused(msg("/arm/torque", vec![I(2)]), "must be 0 (off) or 1 (on)");
    refused(msg("/arm/stop", vec![I(1)]), "no arguments");
    refused(msg("/arm/elbow/shaper/enable", vec![I(1)]), "has no shaper");
    refused(
        msg("/arm/elbow/shaper", vec![S("zvd".into())]),
        "give wn and zeta",
    );
    refused(
        msg(
            "/arm/shoulder/shaper",
            vec![S("zvx".into()), F(9.0), F(0.1)],
        ),
        "unknown shaper type",
    );
    refused(
        msg(
            "/arm/shoulder/shaper",
            vec![S("zvd".into()), F(9.0), F(1.5)],
        ),
        "zeta = 1.5",
    );
    refused(
        msg("/arm/shoulder/shaper", vec![S("zvd".into()), F(9.0)]),
        "got 2 arguments",
    );
    refused(msg("/arm/dance", vec![]), "unknown address /arm/dance");
    refused(
        msg("/arm/*/angle", vec![F(0.1)]),
        "patterns are not supported",
    );
    refused(
        msg(
            "/arm/shoulder/angle",
            vec![OscType::Array(
                vec![OscType::Float(0.1)].into_iter().collect(),
            )],
        ),
        "array",
    );
}

#[test]
fn nested_bundles_are_unpacked_in_order() {
    let inner = bundle(
        IMMEDIATELY,
        vec![
            msg("/arm/stop", vec![]),
            bundle(IMMEDIATELY, vec![msg("/arm/home", vec![])]),
        ],
    );
    let p = bundle(
        IMMEDIATELY,
        vec![msg("/arm/torque", vec![OscType::Int(1)]), inner],
    );
    let got: Vec<_> = decode(&p)
        .into_iter()
        .map(|d| (d.address, d.due, d.result))
        .collect();
    assert_eq!(
        got,
        [
            (
                "/arm/torque".into(),
                Due::Now,
                Ok(Action::Now(Command::Torque(true)))
            ),
            ("/arm/stop".into(), Due::Now, Ok(Action::Now(Command::Stop))),
            ("/arm/home".into(), Due::Now, Ok(Action::Now(Command::Home))),
        ]
    );
}

#[test]
fn timetags_immediately_future_and_past() {
    let sh_move = || msg("/arm/shoulder/angle", vec![OscType::Float(0.5)]);
    let note = || msg("/arm/note", vec![OscType::Int(38), OscType::Int(90)]);
    // Immediately (0, 1) runs now: no panic, no schedule.
    assert!(matches!(
        one(bundle(IMMEDIATELY, vec![sh_move()])),
        Ok(Action::Now(_))
    ));
    // 2 s ahead: a move waits, a note carries its strike time.
    let ahead = NOW + 2_000_000_000;
    let Ok(Action::Later { at_unix_ns, .. }) = one(bundle(from_unix_ns(ahead), vec![sh_move()]))
    else {
        panic!()
    };
    assert_eq!(at_unix_ns, ahead);
    let Ok(Action::Now(Command::Note {
        at_unix_ns: Some(at),
        ..
    })) = one(bundle(from_unix_ns(ahead), vec![note()]))
    else {
        panic!()
    };
    assert_eq!(at, ahead);
    // In the past: a move runs now; a note keeps its time so that the control thread reports it late.
    let past = NOW - 1_000_000_000;
    assert!(matches!(
        one(bundle(from_unix_ns(past), vec![sh_move()])),
        Ok(Action::Now(_))
    ));
    assert!(matches!(
        one(bundle(from_unix_ns(past), vec![note()])),
        Ok(Action::Now(Command::Note { at_unix_ns: Some(t), .. })) if t == past
    ));
    // Before 1970 (NTP seconds with the top bit set and below the Unix epoch): past, not a panic.
    assert!(matches!(
        one(bundle(
            OscTime {
                seconds: 0x8000_0001,
                fractional: 7
            },
            vec![sh_move()]
        )),
        Ok(Action::Now(_))
    ));
    // Far in the future: refused with the limit.
    let far = NOW + 100_000_000_000_000;
    let e = one(bundle(from_unix_ns(far), vec![sh_move()])).unwrap_err();
    assert!(e.contains("beyond osc.max_ahead_s = 60 s"), "{e}");
    // A nested 'immediately' bundle inherits the enclosing time.
    let nested = bundle(
        from_unix_ns(ahead),
        vec![bundle(IMMEDIATELY, vec![sh_move()])],
    );
    assert!(matches!(one(nested), Ok(Action::Later { at_unix_ns, .. }) if at_unix_ns == ahead));
}

#[test]
fn a_live_redesign_becomes_the_known_design() {
    let cfg = Config::builtin_sim();
    let mut dec = Decoder::new(&cfg);
    let redesign = encoder::encode(&msg(
        "/arm/shoulder/shaper",
        vec![
            OscType::String("zvd".into()),
            OscType::Float(8.5),
            OscType::Float(0.12),
        ],
    ))
    .unwrap();
    let Ok(Action::Now(c)) = dec.decode(&redesign, NOW).remove(0).result else {
        panic!()
    };
    dec.commit(&c);
    let type_only = encoder::encode(&msg(
        "/arm/shoulder/shaper",
        vec![OscType::String("zv".into())],
    ))
    .unwrap();
    let got = dec.decode(&type_only, NOW).remove(0).result;
    assert!(
        matches!(
            got,
            Ok(Action::Now(Command::ShaperDesign {
                kind: ShaperType::Zv,
                wn: 8.5,
                ..
            }))
        ),
        "{got:?}"
    );
}

#[test]
fn the_log_record_has_the_arguments() {
    let d = decode(&msg(
        "/arm/shoulder/angle",
        vec![OscType::Float(0.5), OscType::Int(2)],
    ))
    .remove(0);
    assert_eq!(d.address, "/arm/shoulder/angle");
    assert_eq!(d.args, serde_json::json!([0.5, 2]));
}
