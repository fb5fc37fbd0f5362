//! The examples against the simulator: each is included as a module, so its own code runs here.

// Its `main` and the port parsing it shares with the other examples are not called here.
#[allow(dead_code)]
#[path = "../examples/sync_loop.rs"]
mod sync_loop;

use dynamixel::sim::{SimBus, SimServoConfig};
use dynamixel::transport::{Bus, Timing};

fn bus(servos: &[SimServoConfig], baud: u32) -> Bus<SimBus> {
    Bus::new(SimBus::new(servos, baud), Timing::default())
}

/// Four servos of two models at 4 Mbps: every tick fits the millisecond, every read succeeds,
/// and the servos follow the sine.
#[test]
fn the_sync_loop_runs_at_1_khz_on_four_simulated_servos() {
    let servos = [
        SimServoConfig::mx64(1),
        SimServoConfig::xm430(2),
        SimServoConfig::mx64(3),
        SimServoConfig::xm430(4),
    ];
    let mut bus = bus(&servos, 4_000_000);
    let t0 = bus.port().now();
    let r = sync_loop::run(&mut bus, &[1, 2, 3, 4], 1000).unwrap();
    assert_eq!(r.overruns, 0, "{r:?}");
    // A second of control (and the set-up writes) on the virtual clock.
    let took = bus.port().now() - t0;
    assert!(took >= std::time::Duration::from_secs(1), "{took:?}");
    for s in &r.servos {
        assert_eq!((s.reads, s.last_error), (1000, None), "{s:?}");
        assert!(s.max_lag_rad > 0.0 && s.max_lag_rad < 0.1, "{s:?}");
    }
}
