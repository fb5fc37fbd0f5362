//! Benchmarks of the daemon's hot paths: one control tick of the core for the 3rdArm's 4 joints
//! (ramps, shapers, schedule); one tick of the supervisor around it (the core, the goal write and
//! state read it plans, its reports) over the fake link; and the logger's cost per logged message
//! (JSON + MCAP + zstd).
//!
//! Run: `cargo bench --bench daemon -- --warm-up-time 1 --measurement-time 3`.
//! Loop jitter and OSC-to-bus latency are measured on the running daemon instead:
//! `scripts/loop-report.sh` (see README).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use thirdarm_daemon::command::Command;
use thirdarm_daemon::config::Config;
use thirdarm_daemon::config::MAX_JOINTS;
use thirdarm_daemon::control::core::ControlCore;
use thirdarm_daemon::control::drive::run_tick;
use thirdarm_daemon::control::fake::{FakeLink, VirtualLink};
use thirdarm_daemon::control::link::ServoReading;
use thirdarm_daemon::control::schedule::ClockOffset;
use thirdarm_daemon::control::supervisor::{Phase, Supervisor, SupervisorParams};
use thirdarm_daemon::logger::{Created, McapFile};
use thirdarm_log::{CommandMsg, StateMsg};

fn core_tick(c: &mut Criterion) {
    let cfg = Config::builtin_sim();
    let mut core = ControlCore::new(&cfg, ClockOffset::default()).unwrap();
    let moves = [0.5, -0.5].map(|target| {
        cfg.joints
            .iter()
            .map(|j| {
                let joint = cfg.joint_index(&j.name).unwrap();
                Command::move_to(&cfg, joint, target, None).unwrap()
            })
            .collect::<Vec<_>>()
    });
    core.reset_to(&[0.0; 4]);
    let first = cfg.joint_indices().next().unwrap();
    let mut now = 0u64;
    let mut sink = |_t, _e| {};
    c.bench_function("control core tick, 4 joints, moving", |b| {
        b.iter(|| {
            now += 1_000_000;
            // Keep every joint moving so that no shaper takes its settled shortcut.
            if now.is_multiple_of(500_000_000) {
                for &m in &moves[((now / 500_000_000) % 2) as usize] {
                    core.apply(m, None, now, &mut sink);
                }
            }
            core.advance(black_box(now), &mut sink);
            black_box(core.output(first));
        })
    });
}

/// What the control thread does per tick beside sleeping: the supervisor's tick, its bus
/// operations (here on the fake link, so the bytes on a wire are not measured) and taking its
/// records for the logger.
fn supervisor_tick(c: &mut Criterion) {
    let cfg = Config::builtin_sim();
    let ids: Vec<u8> = cfg.joints.iter().map(|j| j.id).collect();
    let core = ControlCore::new(&cfg, ClockOffset::default()).unwrap();
    let mut sup = Supervisor::new(core, &ids, SupervisorParams::from_config(&cfg));
    let mut link = FakeLink::new(&ids, &[0.0; 4]);
    let mut readings = [Ok(ServoReading::default()); MAX_JOINTS];
    let shoulder = cfg.joint_index("shoulder").unwrap();
    let moves = [0.5, -0.5].map(|a| Command::move_to(&cfg, shoulder, a, None).unwrap());
    let mut now = 0u64;
    let mut tick = |sup: &mut Supervisor, link: &mut FakeLink, now: u64| {
        link.set_time(now);
        sup.handle_tick(now);
        run_tick(sup, link, &mut readings, now, || {});
        while let Some(record) = sup.poll_event() {
            black_box(record);
        }
    };
    while sup.phase() != Phase::Running {
        now += 1_000_000;
        tick(&mut sup, &mut link, now);
    }
    c.bench_function("supervisor tick, 4 joints, moving, fake link", |b| {
        b.iter(|| {
            now += 1_000_000;
            if now.is_multiple_of(500_000_000) {
                let m = moves[((now / 500_000_000) % 2) as usize];
                sup.handle_command(now, m, None).unwrap();
            }
            tick(&mut sup, &mut link, black_box(now));
        })
    });
}

fn logger_write(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let joints: Vec<String> = ["shoulder", "elbow", "wrist", "stick"]
        .map(String::from)
        .to_vec();
    let Created::File(mut f) = McapFile::create(
        &dir.path().join("bench.mcap"),
        &joints,
        &serde_json::json!({}),
        0,
    )
    .unwrap() else {
        panic!("a fresh directory");
    };
    let mut t = 0u64;
    c.bench_function("log one tick: 4 commands (JSON, MCAP, zstd)", |b| {
        b.iter(|| {
            t += 1_000_000;
            for j in 0..4 {
                let msg = CommandMsg {
                    reference: 0.1 + j as f64,
                    shaped: 0.09 + (t % 977) as f64 * 1e-6,
                    goal: 2048 + (t % 101) as i32,
                };
                f.writer().command(j, t, black_box(&msg)).unwrap();
            }
        })
    });
    c.bench_function("log one state message", |b| {
        b.iter(|| {
            t += 1_000_000;
            let msg = StateMsg {
                position: (t % 4096) as f64 * 1.5e-3,
                velocity: 0.2,
                current: -0.0336,
                voltage: 12.1,
                temperature: 41.0,
                hardware_error: 0,
            };
            f.writer().state(0, t, black_box(&msg)).unwrap();
        })
    });
    f.finish().unwrap();
}

criterion_group!(benches, core_tick, supervisor_tick, logger_write);
criterion_main!(benches);
