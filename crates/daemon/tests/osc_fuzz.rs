//! Hostile input: 1e5 random and mutated datagrams through the decode path never panic and every
//! one is refused or accepted with a reason; pathological nesting cannot exhaust the stack.

use rosc::{encoder, OscBundle, OscMessage, OscPacket, OscTime, OscType};
use thirdarm_daemon::config::Config;
use thirdarm_daemon::osc::timetag::from_unix_ns;
use thirdarm_daemon::osc::{Action, Decoder};

const NOW: u64 = 1_765_000_000_000_000_000;

/// Seeded, so that a failure reproduces.
type Rng = dynamixel::sim::SeededRng;

fn msg(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.into(),
        args,
    })
}

fn nest(p: OscPacket, depth: usize, tag: OscTime) -> OscPacket {
    (0..depth).fold(p, |p, _| {
        OscPacket::Bundle(OscBundle {
            timetag: tag,
            content: vec![p],
        })
    })
}

/// `inner` wrapped in `depth` 'immediately' bundles, built iteratively: rosc's encoder (and the
/// drop of a deep `OscPacket`) recurse once per level, too deep for a small stack.
fn nest_bytes(inner: Vec<u8>, depth: usize) -> Vec<u8> {
    (0..depth).fold(inner, |inner, _| {
        let mut b = b"#bundle\0".to_vec();
        b.extend([0, 0, 0, 0, 0, 0, 0, 1]);
        b.extend((inner.len() as u32).to_be_bytes());
        b.extend(inner);
        b
    })
}

/// Valid datagrams to mutate.
fn corpus() -> Vec<Vec<u8>> {
    use OscType::{Float as F, Int as I, String as S};
    let imm = OscTime {
        seconds: 0,
        fractional: 1,
    };
    let packets = vec![
        msg("/arm/shoulder/angle", vec![F(0.5)]),
        msg("/arm/elbow/angle", vec![F(0.5), F(1.0)]),
        msg("/arm/note", vec![I(38), I(100)]),
        msg("/arm/shaper/enable", vec![I(1)]),
        msg("/arm/shoulder/shaper/enable", vec![I(0)]),
        msg(
            "/arm/shoulder/shaper",
            vec![S("zvd".into()), F(9.0), F(0.1)],
        ),
        msg("/arm/condition", vec![S("unshaped".into())]),
        msg("/arm/torque", vec![I(1)]),
        msg("/arm/stop", vec![]),
        msg("/arm/home", vec![]),
        msg("/imu/shoulder/angle", vec![F(0.01)]),
        nest(
            msg("/arm/note", vec![I(42), I(64)]),
            3,
            from_unix_ns(NOW + 1_000_000_000),
        ),
        OscPacket::Bundle(OscBundle {
            timetag: imm,
            content: vec![msg("/arm/stop", vec![]), msg("/arm/home", vec![])],
        }),
    ];
    packets
        .iter()
        .map(|p| encoder::encode(p).unwrap())
        .collect()
}

/// One hostile datagram.
fn hostile(rng: &mut Rng, corpus: &[Vec<u8>]) -> Vec<u8> {
    let base = &corpus[rng.below(corpus.len())];
    match rng.below(10) {
        // Truncated.
        0 => base[..rng.below(base.len())].to_vec(),
        // Random bytes flipped.
        1 => {
            let mut b = base.clone();
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] = rng.next_u64() as u8;
            }
            b
        }
        // Wrong type tags: rewrite the tag characters.
        2 => {
            let mut b = base.clone();
            if let Some(comma) = b.iter().position(|&c| c == b',') {
                let tags = b"ifsbhdtTFNIcmr[]x?";
                let mut i = comma + 1;
                while i < b.len() && b[i] != 0 {
                    b[i] = tags[rng.below(tags.len())];
                    i += 1;
                }
            }
            b
        }
        // NaN / inf arguments.
        3 => {
            let v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -0.0][rng.below(5)];
            encoder::encode(&msg(
                "/arm/shoulder/angle",
                vec![OscType::Float(v), OscType::Double(f64::NAN)],
            ))
            .unwrap()
        }
        // Huge arrays: a type tag string of thousands of nested '['.
        4 => {
            let depth = 1 + rng.below(2_000);
            let mut b = b"/arm/shoulder/angle\0".to_vec();
            b.push(b',');
            b.extend(std::iter::repeat_n(b'[', depth));
            b.extend(std::iter::repeat_n(b']', depth));
            b.push(0);
            while !b.len().is_multiple_of(4) {
                b.push(0);
            }
            b
        }
        // Unknown addresses.
        5 => {
            let addr: String = (0..1 + rng.below(30))
                .map(|_| (b'!' + rng.below(94) as u8) as char)
                .collect();
            encoder::encode(&msg(
                &format!("/{addr}"),
                vec![OscType::Int(rng.next_u64() as i32)],
            ))
            .unwrap()
        }
        // Bundles nested 100 deep (and deeper).
        6 => nest_bytes(
            encoder::encode(&msg("/arm/stop", vec![])).unwrap(),
            17 + rng.below(200),
        ),
        // Timetags far in the future.
        7 => {
            let tag = OscTime {
                seconds: rng.next_u64() as u32,
                fractional: rng.next_u64() as u32,
            };
            encoder::encode(&nest(msg("/arm/home", vec![]), 1, tag)).unwrap()
        }
        // Pure noise.
        8 => (0..rng.below(600)).map(|_| rng.next_u64() as u8).collect(),
        // Many arguments.
        _ => encoder::encode(&msg(
            "/arm/note",
            (0..rng.below(400))
                .map(|i| OscType::Int(i as i32))
                .collect(),
        ))
        .unwrap(),
    }
}

#[test]
fn a_hundred_thousand_hostile_datagrams_never_panic_and_every_rejection_has_a_reason() {
    let dec = Decoder::new(&Config::builtin_sim());
    let corpus = corpus();
    let mut rng = Rng::new(0x1234_5678_9abc_def1);
    let (mut accepted, mut rejected) = (0u64, 0u64);
    for _ in 0..100_000 {
        let d = hostile(&mut rng, &corpus);
        for out in dec.decode(&d, NOW) {
            match out.result {
                Ok(_) => accepted += 1,
                Err(reason) => {
                    assert!(
                        !reason.to_string().trim().is_empty(),
                        "empty reason for {d:?}"
                    );
                    rejected += 1;
                }
            }
            assert!(out.args.is_array());
        }
    }
    // Most hostile input is refused, but mutations that stay valid are accepted.
    assert!(rejected > 50_000, "rejected {rejected}");
    assert!(accepted > 100, "accepted {accepted}");
    // The corpus itself is all valid.
    for d in &corpus {
        assert!(dec.decode(d, NOW).iter().all(|o| o.result.is_ok()));
    }
}

/// Run `f` on a thread with a small stack: a recursion proportional to the input would overflow it.
fn on_small_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn deep_nesting_cannot_exhaust_the_stack() {
    on_small_stack(|| {
        let dec = Decoder::new(&Config::builtin_sim());
        // 100 deep, and as deep as a 64 KB datagram allows (20 bytes per level).
        let stop = encoder::encode(&msg("/arm/stop", vec![])).unwrap();
        for depth in [100, 3_200] {
            let d = nest_bytes(stop.clone(), depth);
            assert!(d.len() <= 65_507);
            let out = dec.decode(&d, NOW);
            assert_eq!(out.len(), 1);
            assert!(out[0]
                .result
                .as_ref()
                .unwrap_err()
                .to_string()
                .contains("deeper than 16"));
        }
        // 16 deep is fine.
        assert!(matches!(
            dec.decode(&nest_bytes(stop, 16), NOW)[0].result,
            Ok(Action::Control { .. })
        ));
        // 30 000 nested array tags in one message: refused before rosc builds (and drops) them.
        let mut b = b"/arm/home\0\0\0,".to_vec();
        b.extend(std::iter::repeat_n(b'[', 30_000));
        b.extend(std::iter::repeat_n(b']', 30_000));
        b.extend([0, 0, 0]);
        assert!(dec.decode(&b, NOW)[0]
            .result
            .as_ref()
            .unwrap_err()
            .to_string()
            .contains("array"));
    });
}
