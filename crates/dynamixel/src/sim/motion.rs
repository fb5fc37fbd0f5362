//! Motion of one simulated servo: the velocity-based (or time-based) profile generator and the
//! position loop driving a DC motor model against the horn load.

use crate::table::{
    mx64, xm430, Model, RAD_PER_TICK, RAD_S2_PER_ACCELERATION_UNIT, RAD_S_PER_VELOCITY_UNIT,
};

/// Motor and gear train, reflected to the horn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorModel {
    /// Torque at full PWM and zero speed (N·m).
    pub stall_torque: f64,
    /// Current at stall (A).
    pub stall_current: f64,
    /// Speed at full PWM and no load (rad/s).
    pub no_load_speed: f64,
    /// Inertia of rotor and gears seen at the horn (kg·m²).
    pub inertia: f64,
}

impl MotorModel {
    /// MX-64(2.0) at 12 V: 6.0 N·m stall, 4.1 A, 63 rpm no load (datasheet).
    pub const MX64_12V: MotorModel = MotorModel::of(&mx64::MODEL);
    /// XM430-W350 at 12 V: 4.1 N·m stall, 2.3 A, 46 rpm no load (datasheet).
    pub const XM430_W350_12V: MotorModel = MotorModel::of(&xm430::MODEL);

    /// The motor of `model` at 12 V from its datasheet figures. The reflected inertia is not in
    /// a datasheet: it is chosen in proportion to the stall torque, 0.005 kg·m² for the
    /// MX-64(2.0)'s 6 N·m, for a mechanical time constant of about 5 ms.
    pub const fn of(model: &Model) -> MotorModel {
        MotorModel {
            stall_torque: model.stall_torque,
            stall_current: model.stall_current,
            no_load_speed: model.no_load_rpm * 2.0 * core::f64::consts::PI / 60.0,
            inertia: 0.005 * (model.stall_torque / 6.0),
        }
    }

    /// Torque constant (N·m/A).
    pub fn torque_constant(&self) -> f64 {
        self.stall_torque / self.stall_current
    }

    /// Torque at PWM fraction `u` (-1..1) and horn speed `omega`: the DC motor line.
    pub fn torque(&self, u: f64, omega: f64) -> f64 {
        self.stall_torque * (u - omega / self.no_load_speed)
    }
}

/// The profile generator's settings, in the servo's units converted to ticks and seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Profile {
    /// Profile velocity 0: the reference jumps to the goal.
    Step,
    /// Trapezoid (or rectangle when `accel` is infinite) in ticks/s and ticks/s².
    Trapezoid {
        /// Cruise velocity (ticks/s).
        velocity: f64,
        /// Acceleration (ticks/s²), infinite for a rectangular profile.
        accel: f64,
    },
}

impl Profile {
    /// From the profile registers of a velocity-based profile.
    pub fn velocity_based(profile_velocity: u32, profile_acceleration: u32) -> Self {
        if profile_velocity == 0 {
            return Profile::Step;
        }
        let velocity = f64::from(profile_velocity) * RAD_S_PER_VELOCITY_UNIT / RAD_PER_TICK;
        let accel = if profile_acceleration == 0 {
            f64::INFINITY
        } else {
            f64::from(profile_acceleration) * RAD_S2_PER_ACCELERATION_UNIT / RAD_PER_TICK
        };
        Profile::Trapezoid { velocity, accel }
    }

    /// From the profile registers of a time-based profile (total time and acceleration time in
    /// ms) for a move of `distance` ticks.
    pub fn time_based(total_ms: u32, accel_ms: u32, distance: f64) -> Self {
        if total_ms == 0 {
            return Profile::Step;
        }
        let t = f64::from(total_ms) / 1000.0;
        let ta = (f64::from(accel_ms) / 1000.0).min(t / 2.0);
        let velocity = (distance.abs() / (t - ta)).max(1e-9);
        let accel = if ta == 0.0 {
            f64::INFINITY
        } else {
            velocity / ta
        };
        Profile::Trapezoid { velocity, accel }
    }
}

/// One piece of a plan: constant acceleration for `duration` seconds from a start state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Segment {
    duration: f64,
    position: f64,
    velocity: f64,
    accel: f64,
}

impl Segment {
    fn at(&self, t: f64) -> (f64, f64) {
        (
            self.position + self.velocity * t + 0.5 * self.accel * t * t,
            self.velocity + self.accel * t,
        )
    }
}

/// The profile's reference: planned in closed form whenever the goal or the profile changes
/// (from the reference's present position and velocity, so a new goal mid-move continues
/// smoothly), then evaluated at each control period, so arrival times are exact to the period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Trajectory {
    /// Reference position (ticks).
    pub position: f64,
    /// Reference velocity (ticks/s).
    pub velocity: f64,
    plan: [Segment; 4],
    segments: usize,
    elapsed: f64,
    planned_for: Option<(f64, Profile)>,
}

impl Trajectory {
    /// At rest at `position`.
    pub fn at_rest(position: f64) -> Self {
        Trajectory {
            position,
            ..Trajectory::default()
        }
    }

    /// True when the reference rests at `goal`.
    pub fn done(&self, goal: f64) -> bool {
        self.position == goal && self.velocity == 0.0
    }

    /// Advance by `dt` towards `goal` under `profile`.
    pub fn step(&mut self, goal: f64, profile: Profile, dt: f64) {
        let (vmax, a) = match profile {
            Profile::Step => {
                *self = Trajectory::at_rest(goal);
                return;
            }
            Profile::Trapezoid { velocity, accel } => (velocity, accel),
        };
        if self.planned_for != Some((goal, profile)) {
            self.replan(goal, vmax, a);
            self.planned_for = Some((goal, profile));
        }
        self.elapsed += dt;
        let mut t = self.elapsed;
        for seg in &self.plan[..self.segments] {
            if t < seg.duration {
                (self.position, self.velocity) = seg.at(t);
                return;
            }
            t -= seg.duration;
        }
        self.position = goal;
        self.velocity = 0.0;
    }

    fn push(&mut self, seg: Segment) -> (f64, f64) {
        self.plan[self.segments] = seg;
        self.segments += 1;
        seg.at(seg.duration)
    }

    /// Plan from the present reference state to rest at `goal`.
    fn replan(&mut self, goal: f64, vmax: f64, a: f64) {
        self.segments = 0;
        self.elapsed = 0.0;
        let (mut p, mut v) = (self.position, self.velocity);
        if !a.is_finite() {
            let d = goal - p;
            if d != 0.0 {
                self.push(Segment {
                    duration: d.abs() / vmax,
                    position: p,
                    velocity: vmax.copysign(d),
                    accel: 0.0,
                });
            }
            return;
        }
        let s = (goal - p).signum();
        // Moving away, or too fast to stop before the goal: brake to rest first.
        if s * v < 0.0 || v * v / (2.0 * a) > (goal - p).abs() {
            p = self
                .push(Segment {
                    duration: v.abs() / a,
                    position: p,
                    velocity: v,
                    accel: -a.copysign(v),
                })
                .0;
            v = 0.0;
        }
        let d = goal - p;
        if d == 0.0 {
            return;
        }
        let s = d.signum();
        let (dist, u) = (d.abs(), (s * v).max(0.0));
        // Peak speed: the cruise speed if there is room to reach it and brake, else the
        // triangle's apex.
        let peak = if u >= vmax || (2.0 * vmax * vmax - u * u) / (2.0 * a) <= dist {
            vmax
        } else {
            ((2.0 * a * dist + u * u) / 2.0).sqrt()
        };
        let change = (peak * peak - u * u).abs() / (2.0 * a);
        let brake = peak * peak / (2.0 * a);
        let cruise = (dist - change - brake).max(0.0);
        let accel = if peak >= u { s * a } else { -s * a };
        (p, v) = self.push(Segment {
            duration: (peak - u).abs() / a,
            position: p,
            velocity: s * u,
            accel,
        });
        if cruise > 0.0 {
            (p, v) = self.push(Segment {
                duration: cruise / peak,
                position: p,
                velocity: v,
                accel: 0.0,
            });
        }
        self.push(Segment {
            duration: peak / a,
            position: p,
            velocity: v,
            accel: -s * a,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Time for the reference to reach a goal from rest, stepping at 1 ms.
    fn arrival_ms(distance: f64, profile: Profile) -> usize {
        let mut t = Trajectory::at_rest(0.0);
        for k in 1..100_000 {
            t.step(distance, profile, 0.001);
            if t.done(distance) {
                return k;
            }
        }
        panic!("never arrived");
    }

    #[test]
    fn trapezoid_matches_the_closed_form() {
        for &(dist, pv, pa) in &[
            (1000.0, 100u32, 20u32),
            (4000.0, 300, 50),
            (100.0, 200, 10),
            (2048.0, 50, 0),
        ] {
            let p = Profile::velocity_based(pv, pa);
            let Profile::Trapezoid {
                velocity: v,
                accel: a,
            } = p
            else {
                panic!()
            };
            let expect = if a.is_infinite() {
                dist / v
            } else if dist >= v * v / a {
                v / a + dist / v
            } else {
                2.0 * (dist / a).sqrt()
            };
            let got = arrival_ms(dist, p) as f64 / 1000.0;
            assert!(
                (got - expect).abs() <= 0.002,
                "d {dist} v {pv} a {pa}: {got} vs {expect}"
            );
        }
    }

    #[test]
    fn a_new_goal_mid_move_continues_smoothly_and_arrives() {
        let p = Profile::velocity_based(200, 30);
        let Profile::Trapezoid { accel, .. } = p else {
            panic!()
        };
        let mut t = Trajectory::at_rest(0.0);
        let mut prev_v = 0.0;
        for k in 0..4000 {
            // Reverse the goal after 300 ms.
            let goal = if k < 300 { 3000.0 } else { -500.0 };
            t.step(goal, p, 0.001);
            assert!(
                (t.velocity - prev_v).abs() <= accel * 0.001 * 1.000_001 + 1e-9,
                "jump at {k}"
            );
            prev_v = t.velocity;
        }
        assert!(t.done(-500.0));
    }

    #[test]
    fn time_based_profile_takes_its_time() {
        let p = Profile::time_based(800, 200, 1500.0);
        let got = arrival_ms(1500.0, p) as f64 / 1000.0;
        assert!((got - 0.8).abs() <= 0.002, "{got}");
    }
}
