//! A flood of malformed OSC over real UDP against a running daemon, which must reject every
//! datagram with a reason, count each rejection in `/stats`, rate-limit its error replies and
//! still obey a valid command after.

mod common;

use std::time::{Duration, Instant};

use common::process::one_at_a_time;
use common::*;
use proptest::prelude::Rng;
use proptest::test_runner::{RngAlgorithm, TestRng};
use rosc::{OscMessage, OscPacket, OscTime, OscType};
use thirdarm_daemon::control::held::HELD;

/// How many datagrams the flood sends.
const FLOOD: usize = 100_000;

/// A bundle framed by hand, so that its elements may be anything.
fn bundle(tag: OscTime, elements: &[Vec<u8>]) -> Vec<u8> {
    let mut b = b"#bundle\0".to_vec();
    b.extend_from_slice(&tag.seconds.to_be_bytes());
    b.extend_from_slice(&tag.fractional.to_be_bytes());
    for e in elements {
        b.extend_from_slice(&(e.len() as u32).to_be_bytes());
        b.extend_from_slice(e);
    }
    b
}

const IMMEDIATELY: OscTime = OscTime {
    seconds: 0,
    fractional: 1,
};

/// A message with a hand-written type tag string and argument bytes.
fn raw_message(addr: &str, tags: &str, payload: &[u8]) -> Vec<u8> {
    fn padded(out: &mut Vec<u8>, s: &[u8]) {
        out.extend_from_slice(s);
        out.push(0);
        while !out.len().is_multiple_of(4) {
            out.push(0);
        }
    }
    let mut m = Vec::new();
    padded(&mut m, addr.as_bytes());
    padded(&mut m, tags.as_bytes());
    m.extend_from_slice(payload);
    m
}

/// Valid messages, for the mutations (each would move or change the arm if accepted).
fn valid_messages() -> Vec<Vec<u8>> {
    vec![
        common::osc_message("/arm/shoulder/angle", vec![OscType::Float(0.5)]),
        common::osc_message(
            "/arm/shoulder/angle",
            vec![OscType::Float(0.5), OscType::Float(1.0)],
        ),
        common::osc_message("/arm/note", vec![OscType::Int(38), OscType::Int(100)]),
        common::osc_message(
            "/arm/shoulder/shaper",
            vec![
                OscType::String("zvd".into()),
                OscType::Float(8.5),
                OscType::Float(0.1),
            ],
        ),
        common::osc_message("/arm/elbow/angle", vec![OscType::Double(0.25)]),
    ]
}

/// Messages that are well formed but refused by what they say.
fn refused_messages() -> Vec<Vec<u8>> {
    let f = OscType::Float;
    let i = OscType::Int;
    let s = |x: &str| OscType::String(x.into());
    vec![
        common::osc_message("/arm/shoulder/angle", vec![f(f32::NAN)]),
        common::osc_message("/arm/shoulder/angle", vec![f(f32::INFINITY)]),
        common::osc_message("/arm/shoulder/angle", vec![f(f32::NEG_INFINITY)]),
        common::osc_message("/arm/shoulder/angle", vec![OscType::Double(f64::NAN)]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(f32::NAN)]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(f32::INFINITY)]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(0.0)]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(-1.0)]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(100.0)]),
        common::osc_message("/arm/shoulder/angle", vec![f(10.0)]),
        common::osc_message("/arm/shoulder/angle", vec![f(-10.0)]),
        common::osc_message("/arm/shoulder/angle", vec![]),
        common::osc_message("/arm/shoulder/angle", vec![s("0.5")]),
        common::osc_message("/arm/shoulder/angle", vec![f(0.5), f(1.0), f(1.0)]),
        common::osc_message("/imu/shoulder/angle", vec![f(f32::NAN)]),
        common::osc_message("/arm/note", vec![i(200), i(100)]),
        common::osc_message("/arm/note", vec![i(38), i(300)]),
        common::osc_message("/arm/note", vec![i(1), i(100)]),
        common::osc_message("/arm/note", vec![i(38)]),
        common::osc_message("/arm/note", vec![f(38.5), i(100)]),
        common::osc_message("/arm/torque", vec![i(2)]),
        common::osc_message("/arm/shaper/enable", vec![i(7)]),
        common::osc_message("/arm/shoulder/shaper", vec![s("bogus")]),
        common::osc_message("/arm/shoulder/shaper", vec![s("zvd"), f(8.5)]),
        common::osc_message("/arm/shoulder/shaper", vec![s("zvd"), f(f32::NAN), f(0.1)]),
        common::osc_message(
            "/arm/shoulder/shaper",
            vec![s("zvd"), f(8.5), f(f32::INFINITY)],
        ),
        common::osc_message("/arm/elbow/shaper/enable", vec![i(1)]),
        common::osc_message("/arm/stop", vec![i(1)]),
        common::osc_message("/arm/home", vec![f(1.0)]),
        common::osc_message("/arm/condition", vec![s(&"x".repeat(300))]),
        common::osc_message("/arm/*/angle", vec![f(0.5)]),
        common::osc_message("/arm/shoulder/angle/extra", vec![f(0.5)]),
        common::osc_message("/arm/Shoulder/angle", vec![f(0.5)]),
        common::osc_message("/arm", vec![]),
        common::osc_message("/", vec![]),
    ]
}

/// A random lowercase word of 1 to 12 letters.
fn word(rng: &mut TestRng) -> String {
    let n = 1 + rng.next_u32() as usize % 12;
    (0..n)
        .map(|_| (b'a' + (rng.next_u32() % 26) as u8) as char)
        .collect()
}

fn pick<'a, T>(rng: &mut TestRng, v: &'a [T]) -> &'a T {
    &v[rng.next_u32() as usize % v.len()]
}

/// A timetag at least 120 s past `now_ns` (beyond osc.max_ahead_s = 60) and at most in 2104.
fn far_future(rng: &mut TestRng, now_ns: u64) -> OscTime {
    use thirdarm_daemon::osc::timetag::{from_unix_ns, to_unix_ns};
    let earliest = now_ns + 120_000_000_000;
    let last = to_unix_ns(OscTime {
        seconds: 0x7fff_ffff,
        fractional: 0,
    })
    .unwrap();
    from_unix_ns(earliest + rng.next_u64() % (last - earliest))
}

/// The messages the bad datagrams are made from.
struct Corpus {
    valid: Vec<Vec<u8>>,
    refused: Vec<Vec<u8>>,
}

/// One bad datagram and how many rejections it must cause (a datagram whose framing is wrong is
/// one rejection; a well framed bundle is one per message).
fn bad_datagram(c: &Corpus, rng: &mut TestRng, now_ns: u64) -> (Vec<u8>, u64) {
    let (valid, refused) = (&c.valid, &c.refused);
    match rng.next_u32() % 14 {
        // Noise, bare or behind a plausible first byte.
        0 => {
            let mut b = vec![0u8; rng.next_u32() as usize % 257];
            rng.fill_bytes(&mut b);
            (b, 1)
        }
        1 => {
            let mut b = vec![0u8; 1 + rng.next_u32() as usize % 64];
            rng.fill_bytes(&mut b);
            b[0] = b'/';
            (b, 1)
        }
        2 => {
            // Never exactly 8 bytes of tail: that is an empty bundle, which holds no message.
            let mut tail = vec![0u8; [0, 3, 9, 12, 20, 40][rng.next_u32() as usize % 6]];
            rng.fill_bytes(&mut tail);
            let mut b = b"#bundle\0".to_vec();
            b.extend_from_slice(&tail);
            (b, 1)
        }
        // A valid message cut short.
        3 => {
            let m = pick(rng, valid);
            let n = rng.next_u32() as usize % m.len();
            (m[..n].to_vec(), 1)
        }
        // The float's type tag replaced: every other tag misreads or leaves bytes over.
        4 => {
            let tag = *pick(rng, b"ihdstbScrmTFNIZx[");
            let payload = 0.5f32.to_be_bytes();
            let tags = format!(",{}", tag as char);
            (raw_message("/arm/shoulder/angle", &tags, &payload), 1)
        }
        // NaN, inf, out of range, wrong arity, unknown or pattern addresses.
        5 | 6 => (pick(rng, refused).clone(), 1),
        7 => {
            let addr = match rng.next_u32() % 3 {
                0 => format!("/arm/{}/angle", word(rng)),
                1 => format!("/{}", word(rng)),
                _ => format!("/arm/shoulder/{}", word(rng)),
            };
            (common::osc_message(&addr, vec![OscType::Float(0.5)]), 1)
        }
        // Huge arrays and argument lists (arrays are refused unparsed, at any depth).
        8 => {
            let n = 100 + rng.next_u32() as usize % 3000;
            let m = match rng.next_u32() % 3 {
                0 => raw_message(
                    "/arm/shoulder/angle",
                    &format!(",[{}]", "f".repeat(n)),
                    &vec![0u8; 4 * n],
                ),
                1 => raw_message(
                    "/arm/shoulder/angle",
                    &format!(",{}{}", "[".repeat(n), "]".repeat(n)),
                    &[],
                ),
                _ => common::osc_message("/arm/shoulder/angle", vec![OscType::Float(0.5); n]),
            };
            (m, 1)
        }
        // Bundles nested too deep: refused whole, the valid message inside too.
        9 => {
            let depth = *pick(rng, &[17, 50, 100, 100, 200]);
            let mut b = pick(rng, valid).clone();
            for _ in 0..depth {
                b = bundle(IMMEDIATELY, &[b]);
            }
            (b, 1)
        }
        // Valid messages timetagged far in the future: each refused.
        10 => {
            let k = 1 + rng.next_u32() as usize % 4;
            let elements: Vec<Vec<u8>> = (0..k).map(|_| pick(rng, valid).clone()).collect();
            (bundle(far_future(rng, now_ns), &elements), k as u64)
        }
        // More messages than a datagram may hold: refused whole.
        11 => {
            let n = 257 + rng.next_u32() as usize % 100;
            (bundle(IMMEDIATELY, &vec![valid[0].clone(); n]), 1)
        }
        // Broken framing inside a bundle.
        12 => {
            let mut b = bundle(IMMEDIATELY, &[valid[0].clone()]);
            match rng.next_u32() % 3 {
                0 => b[19] = 3,                    // element size not a multiple of 4
                1 => b.truncate(b.len() - 4),      // element longer than what is left
                _ => b.extend_from_slice(&[0, 0]), // stray bytes at the end
            }
            (b, 1)
        }
        // Well framed, nested as deep as allowed, every message refused.
        _ => {
            let k = 1 + rng.next_u32() as usize % 4;
            let elements: Vec<Vec<u8>> = (0..k).map(|_| pick(rng, refused).clone()).collect();
            let mut b = bundle(IMMEDIATELY, &elements);
            for _ in 1..1 + rng.next_u32() as usize % 16 {
                b = bundle(IMMEDIATELY, &[b]);
            }
            (b, k as u64)
        }
    }
}

/// Bytes waiting in the receive queue of the UDP socket bound to 127.0.0.1:`port`, and the
/// datagrams the kernel dropped on it (`/proc/net/udp`).
fn udp_queue(port: u16) -> Option<(u64, u64)> {
    let table = std::fs::read_to_string("/proc/net/udp").ok()?;
    let local = format!("0100007F:{port:04X}");
    table.lines().skip(1).find_map(|l| {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.get(1) != Some(&local.as_str()) {
            return None;
        }
        let rx = u64::from_str_radix(f.get(4)?.split(':').nth(1)?, 16).ok()?;
        let drops = f.last()?.parse().ok()?;
        Some((rx, drops))
    })
}

/// Wait until the daemon's receive queue holds under `bytes`; a daemon that has not read it down
/// within 5 s has stopped reading, which fails the test (and bounds its time).
fn wait_queue_below(port: u16, bytes: u64) {
    let start = Instant::now();
    while let Some((rx, _)) = udp_queue(port).filter(|(rx, _)| *rx >= bytes) {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "the OSC server stopped reading: {rx} bytes waiting for 5 s"
        );
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// Sends datagrams no faster than the daemon takes them from its receive queue, so that the
/// kernel drops none and the test measures the daemon, not the socket buffer (without
/// `/proc/net/udp`, by sleeping instead).
struct Pacer {
    port: u16,
    proc_net: bool,
    in_flight: usize,
}

impl Pacer {
    fn new(port: u16) -> Pacer {
        Pacer {
            port,
            proc_net: udp_queue(port).is_some(),
            in_flight: 0,
        }
    }

    fn send(&mut self, d: &SimDaemon, bytes: &[u8]) {
        d.send_raw(bytes);
        // A small datagram costs about 1 KB of the socket's 208 KB budget.
        self.in_flight += bytes.len() + 1024;
        if self.in_flight > 48 << 10 {
            if self.proc_net {
                wait_queue_below(self.port, 64 << 10);
            } else {
                std::thread::sleep(Duration::from_millis(2));
            }
            self.in_flight = 0;
        }
    }

    /// Wait until the daemon has read everything; the datagrams the kernel dropped.
    fn drain(&self) -> u64 {
        wait_queue_below(self.port, 1);
        udp_queue(self.port).map_or(0, |(_, drops)| drops)
    }
}

#[test]
fn a_flood_of_bad_osc_is_refused_counted_and_not_echoed_and_the_arm_still_obeys() {
    let _one = one_at_a_time();
    let d = start(|_| {});
    let mut pacer = Pacer::new(d.osc.port());
    let mut rng = TestRng::deterministic_rng(RngAlgorithm::ChaCha);
    let corpus = Corpus {
        valid: valid_messages(),
        refused: refused_messages(),
    };
    let started = Instant::now();
    let mut expected = 0;
    for _ in 0..FLOOD {
        let (bytes, rejections) = bad_datagram(&corpus, &mut rng, unix_ns());
        pacer.send(&d, &bytes);
        expected += rejections;
    }
    // And the largest datagrams UDP carries (64 KB): noise, 12000 arguments, an array of 12000.
    let mut noise = vec![0u8; 65_507];
    rng.fill_bytes(&mut noise);
    let largest = [
        noise,
        common::osc_message("/arm/shoulder/angle", vec![OscType::Float(0.5); 12_000]),
        raw_message(
            "/arm/shoulder/angle",
            &format!(",[{}]", "f".repeat(12_000)),
            &vec![0u8; 48_000],
        ),
    ];
    for bytes in &largest {
        assert!(bytes.len() <= 65_507);
        pacer.send(&d, bytes);
        expected += 1;
    }
    let dropped = pacer.drain();
    let flood_s = started.elapsed().as_secs_f64();
    eprintln!(
        "flood: {FLOOD} datagrams, {expected} messages to refuse, in {flood_s:.2} s; kernel dropped {dropped}"
    );
    assert!(d.daemon.ticks() > 0 && !d.daemon.control_finished());
    // Let the logger catch up and a /stats record follow, and the error summary go out.
    std::thread::sleep(Duration::from_millis(2200));
    let flood_replies = d.drain_replies();

    // Timetagged moves are held boundedly: HELD wait, the rest are refused; /arm/stop
    // drops those waiting, so that none moves the arm when due.
    let due = unix_ns() + 2_000_000_000;
    let too_many = 44;
    for _ in 0..HELD + too_many {
        let p = OscPacket::Bundle(rosc::OscBundle {
            timetag: thirdarm_daemon::osc::timetag::from_unix_ns(due),
            content: vec![OscPacket::Message(OscMessage {
                addr: "/arm/shoulder/angle".into(),
                args: vec![OscType::Float(-0.5)],
            })],
        });
        pacer.send(&d, &rosc::encoder::encode(&p).unwrap());
    }
    d.send("/arm/stop", vec![]);

    // A valid command still moves the arm.
    d.send("/arm/shoulder/angle", vec![OscType::Float(0.5)]);
    assert!(
        wait_for(Duration::from_secs(5), || (d.servo_position(1) - 0.5).abs()
            < 0.01),
        "the shoulder reached 0.5 rad after the flood (at {})",
        d.servo_position(1)
    );
    // Past the held moves' time (and a /stats record later), the shoulder is still there.
    let past_due = Duration::from_nanos((due + 1_100_000_000).saturating_sub(unix_ns()));
    std::thread::sleep(past_due.max(Duration::from_millis(1100)));
    assert!(
        (d.servo_position(1) - 0.5).abs() < 0.01,
        "a held move ran after /arm/stop: shoulder at {}",
        d.servo_position(1)
    );
    let dropped = dropped.max(pacer.drain());
    let f = d.daemon.shutdown();

    // Every bad message was refused, none accepted (but the held moves, the stop and the last
    // move); only the kernel may have lost some (a dropped datagram held at most 4 messages).
    let accepted = HELD as u64 + 2;
    let expected = expected + too_many as u64;
    assert_eq!(f.osc.accepted, accepted, "{:?}", f.osc);
    assert_eq!(f.osc.received, f.osc.rejected + accepted, "{:?}", f.osc);
    assert!(
        f.osc.rejected <= expected,
        "{} > {expected}",
        f.osc.rejected
    );
    assert!(
        f.osc.rejected + 4 * dropped >= expected,
        "{} rejected of {expected}, {dropped} dropped by the kernel",
        f.osc.rejected
    );

    // Each rejection is counted in /stats and logged on /osc/in with its reason.
    let log = read_mcap(&f.logs[0]);
    let stats = &log["/stats"].last().unwrap().value;
    eprintln!("last /stats: {stats}");
    assert_eq!(
        stats["osc_rejected"].as_u64(),
        Some(f.osc.rejected),
        "/stats counts every rejection ({} datagrams, log_dropped {})",
        FLOOD,
        stats["log_dropped"]
    );
    let refused: Vec<&str> = log["/osc/in"]
        .iter()
        .filter(|m| m.value["accepted"] == false)
        .map(|m| m.value["error"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(refused.len() as u64, f.osc.rejected, "/osc/in rejections");
    assert!(
        refused.iter().all(|e| !e.is_empty()),
        "every one has a reason"
    );
    let refused_held = refused
        .iter()
        .filter(|e| e.contains("timetagged commands are already waiting"))
        .count();
    assert_eq!(refused_held, too_many, "held beyond HELD");
    let flood_rejected = f.osc.rejected - too_many as u64;
    for reason in [
        "deeper than 16",
        "beyond osc.max_ahead_s",
        "array arguments",
        "is not a finite number",
        "unknown address",
        "more than 256 messages",
        "outside its limits",
        "patterns are not supported",
        "not an OSC packet",
        "empty packet",
    ] {
        assert!(
            refused.iter().any(|e| e.contains(reason)),
            "no rejection says {reason:?}"
        );
    }

    // Error replies are rate-limited: a burst, then about 10/s, and a count of the rest.
    let errors: Vec<String> = flood_replies
        .iter()
        .filter(|m| m.addr == "/arm/error")
        .map(|m| match m.args.first() {
            Some(OscType::String(s)) => s.clone(),
            other => panic!("/arm/error with {other:?}"),
        })
        .collect();
    let suppressed: u64 = errors
        .iter()
        .filter_map(|e| e.strip_suffix(" errors suppressed (rate limit 10/s)"))
        .map(|n| n.parse::<u64>().unwrap())
        .sum();
    let individual = errors
        .iter()
        .filter(|e| !e.contains("errors suppressed"))
        .count() as u64;
    let window_s = flood_s + 2.2;
    eprintln!(
        "error replies: {individual} sent, {suppressed} suppressed, for {} rejections in {window_s:.1} s",
        flood_rejected
    );
    assert!(
        individual as f64 <= 20.0 + 10.0 * window_s + 2.0,
        "{individual} error replies in {window_s:.1} s"
    );
    assert!(individual * 20 < flood_rejected);
    let faults = events(&log)
        .iter()
        .filter(|m| m.value["kind"] == "fault")
        .count() as u64;
    assert!(
        individual + suppressed >= flood_rejected
            && individual + suppressed <= flood_rejected + faults,
        "sent {individual} + suppressed {suppressed} vs {} rejections, {faults} faults",
        flood_rejected
    );
}
