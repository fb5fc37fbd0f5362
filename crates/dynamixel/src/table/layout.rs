//! The control table layout shared by the X-series and the MX(2.0) firmware, described once by
//! [`x_series_layout!`](crate::x_series_layout).

/// Lay out the X-series / MX(2.0) control table in this module, for the `MODEL` in scope (a
/// [`Model`](crate::table::Model)): every register as a typed
/// [`Register<T>`](crate::table::Register) constant, `ALL` (every register, untyped, by address)
/// and `TABLE` (the [`ControlTable`](crate::table::ControlTable)). [`crate::table::mx64`] and
/// [`crate::table::xm430`] are two invocations; another model of the family is a third:
///
/// ```
/// mod xm540 {
///     // The names the layout uses internally do not collide with the module's own.
///     use dynamixel::table::{Model, Register};
///     pub const MODEL: Model = Model {
///         name: "XM540-W270",
///         number: 1120,
///         current_limit: 2047,
///         // The rest of the figures taken from the XM430-W350 for this example.
///         ..dynamixel::table::xm430::MODEL
///     };
///     dynamixel::x_series_layout!();
///     pub const GOAL: Register<i32> = GOAL_POSITION;
/// }
/// assert_eq!(xm540::MODEL_NUMBER.default, 1120);
/// assert_eq!(xm540::GOAL.address, 116);
/// assert_eq!(xm540::TABLE.by_name("current limit").unwrap().default, 2047);
/// ```
#[macro_export]
macro_rules! x_series_layout {
    () => {
        $crate::x_series_layout! { @registers
            /// Model number.
            MODEL_NUMBER: u16 = ("Model Number", 0, R, Span(0, 65535), MODEL.number as i64, NONE);
            /// Model information.
            MODEL_INFORMATION: u32 = ("Model Information", 2, R, Span(0, u32::MAX as i64), 0, NONE);
            /// Firmware version.
            FIRMWARE_VERSION: u8 = ("Firmware Version", 6, R, Span(0, 255), MODEL.firmware as i64, NONE);
            /// ID.
            ID: u8 = ("ID", 7, RW, Span(0, 252), 1, NONE);
            /// Baud rate: the index of the rate in [`crate::table::BAUD_RATES`] (factory 57600).
            BAUD_RATE: u8 = ("Baud Rate", 8, RW, Span(0, $crate::table::BAUD_RATES.len() as i64 - 1), 1, NONE);
            /// Return delay, 2 us ([`crate::table::RETURN_DELAY_UNIT`]).
            RETURN_DELAY_TIME: u8 = ("Return Delay Time", 9, RW, Span(0, 254), 250, RETURN_DELAY);
            /// Drive mode ([`crate::table::drive_mode`]).
            DRIVE_MODE: u8 = ("Drive Mode", 10, RW, Span(0, 5), 0, NONE);
            /// Operating mode ([`crate::table::operating_mode`]).
            OPERATING_MODE: u8 = ("Operating Mode", 11, RW, Range::OneOf(&[
                operating_mode::CURRENT,
                operating_mode::VELOCITY,
                operating_mode::POSITION,
                operating_mode::EXTENDED_POSITION,
                operating_mode::CURRENT_BASED_POSITION,
                operating_mode::PWM,
            ]), operating_mode::POSITION, NONE);
            /// Secondary (shadow) ID, 255 = off.
            SECONDARY_ID: u8 = ("Secondary ID", 12, RW, Span(0, 255), 255, NONE);
            /// Protocol type.
            PROTOCOL_TYPE: u8 = ("Protocol Type", 13, RW, Span(1, 2), 2, NONE);
            /// Homing offset, ticks.
            HOMING_OFFSET: i32 = ("Homing Offset", 20, RW, Span(-1_044_479, 1_044_479), 0, ANGLE);
            /// Moving threshold, 0.229 rpm.
            MOVING_THRESHOLD: u32 = ("Moving Threshold", 24, RW, Span(0, 1023), 10, VELOCITY);
            /// Temperature limit, C.
            TEMPERATURE_LIMIT: u8 = ("Temperature Limit", 31, RW, Span(0, 100), 80, TEMPERATURE);
            /// Max voltage limit, 0.1 V.
            MAX_VOLTAGE_LIMIT: u16 = ("Max Voltage Limit", 32, RW, Span(95, 160), 160, VOLTAGE);
            /// Min voltage limit, 0.1 V.
            MIN_VOLTAGE_LIMIT: u16 = ("Min Voltage Limit", 34, RW, Span(95, 160), 95, VOLTAGE);
            /// PWM limit (885 = 100 %).
            PWM_LIMIT: u16 = ("PWM Limit", 36, RW, Span(0, 885), 885, PWM);
            /// Current limit, in the model's current unit.
            CURRENT_LIMIT: u16 = ("Current Limit", 38, RW, Span(0, MODEL.current_limit), MODEL.current_limit, CURRENT);
            /// Acceleration limit, 214.577 rev/min^2.
            ACCELERATION_LIMIT: u32 = ("Acceleration Limit", 40, RW, Span(0, 32767), 32767, ACCELERATION);
            /// Velocity limit, 0.229 rpm.
            VELOCITY_LIMIT: u32 = ("Velocity Limit", 44, RW, Span(0, 1023), MODEL.velocity_limit, VELOCITY);
            /// Max position limit, ticks.
            MAX_POSITION_LIMIT: u32 = ("Max Position Limit", 48, RW, Span(0, 4095), 4095, POSITION);
            /// Min position limit, ticks.
            MIN_POSITION_LIMIT: u32 = ("Min Position Limit", 52, RW, Span(0, 4095), 0, POSITION);
            /// Which hardware errors turn torque off ([`crate::table::HardwareError`] bits).
            SHUTDOWN: u8 = ("Shutdown", 63, RW, Span(0, 255), 0x34, NONE);
            /// Torque enable.
            TORQUE_ENABLE: u8 = ("Torque Enable", 64, RW, Span(0, 1), 0, NONE);
            /// LED.
            LED: u8 = ("LED", 65, RW, Span(0, 1), 0, NONE);
            /// Status return level (0 ping only, 1 ping + read, 2 all).
            STATUS_RETURN_LEVEL: u8 = ("Status Return Level", 68, RW, Span(0, 2), 2, NONE);
            /// A reg write waits for action.
            REGISTERED_INSTRUCTION: u8 = ("Registered Instruction", 69, R, Span(0, 1), 0, NONE);
            /// Hardware error bits ([`crate::table::HardwareError`]).
            HARDWARE_ERROR_STATUS: u8 = ("Hardware Error Status", 70, R, Span(0, 255), 0, NONE);
            /// Velocity I gain.
            VELOCITY_I_GAIN: u16 = ("Velocity I Gain", 76, RW, Span(0, 16383), 1920, NONE);
            /// Velocity P gain.
            VELOCITY_P_GAIN: u16 = ("Velocity P Gain", 78, RW, Span(0, 16383), 100, NONE);
            /// Position D gain.
            POSITION_D_GAIN: u16 = ("Position D Gain", 80, RW, Span(0, 16383), 0, NONE);
            /// Position I gain.
            POSITION_I_GAIN: u16 = ("Position I Gain", 82, RW, Span(0, 16383), 0, NONE);
            /// Position P gain.
            POSITION_P_GAIN: u16 = ("Position P Gain", 84, RW, Span(0, 16383), MODEL.position_p_gain, NONE);
            /// Feedforward 2nd gain.
            FEEDFORWARD_2ND_GAIN: u16 = ("Feedforward 2nd Gain", 88, RW, Span(0, 16383), 0, NONE);
            /// Feedforward 1st gain.
            FEEDFORWARD_1ST_GAIN: u16 = ("Feedforward 1st Gain", 90, RW, Span(0, 16383), 0, NONE);
            /// Bus watchdog, 20 ms units (0 off; reads 255 after it expired).
            BUS_WATCHDOG: u8 = ("Bus Watchdog", 98, RW, Span(0, 127), 0, WATCHDOG);
            /// Goal PWM.
            GOAL_PWM: i16 = ("Goal PWM", 100, RW, Span(-885, 885), 885, PWM);
            /// Goal current, in the model's current unit.
            GOAL_CURRENT: i16 = ("Goal Current", 102, RW, Span(-MODEL.current_limit, MODEL.current_limit), MODEL.current_limit, CURRENT);
            /// Goal velocity, 0.229 rpm.
            GOAL_VELOCITY: i32 = ("Goal Velocity", 104, RW, Span(-1023, 1023), 0, VELOCITY);
            /// Profile acceleration, 214.577 rev/min^2 (ms when time-based).
            PROFILE_ACCELERATION: u32 = ("Profile Acceleration", 108, RW, Span(0, 32767), 0, ACCELERATION);
            /// Profile velocity, 0.229 rpm (ms when time-based); 0 = no profile.
            PROFILE_VELOCITY: u32 = ("Profile Velocity", 112, RW, Span(0, 32767), 0, VELOCITY);
            /// Goal position, ticks.
            GOAL_POSITION: i32 = ("Goal Position", 116, RW, Span(-1_048_575, 1_048_575), 0, POSITION);
            /// Realtime tick, ms, wraps at 32767.
            REALTIME_TICK: u16 = ("Realtime Tick", 120, R, Span(0, 32767), 0, MILLISECOND);
            /// 1 while moving.
            MOVING: u8 = ("Moving", 122, R, Span(0, 1), 0, NONE);
            /// Moving status bits.
            MOVING_STATUS: u8 = ("Moving Status", 123, R, Span(0, 255), 0, NONE);
            /// Present PWM.
            PRESENT_PWM: i16 = ("Present PWM", 124, R, Span(-885, 885), 0, PWM);
            /// Present current, in the model's current unit.
            PRESENT_CURRENT: i16 = ("Present Current", 126, R, Span(-32768, 32767), 0, CURRENT);
            /// Present velocity, 0.229 rpm.
            PRESENT_VELOCITY: i32 = ("Present Velocity", 128, R, Span(i32::MIN as i64, i32::MAX as i64), 0, VELOCITY);
            /// Present position, ticks.
            PRESENT_POSITION: i32 = ("Present Position", 132, R, Span(i32::MIN as i64, i32::MAX as i64), 0, POSITION);
            /// The profile's velocity now, 0.229 rpm.
            VELOCITY_TRAJECTORY: i32 = ("Velocity Trajectory", 136, R, Span(i32::MIN as i64, i32::MAX as i64), 0, VELOCITY);
            /// The profile's position now, ticks.
            POSITION_TRAJECTORY: i32 = ("Position Trajectory", 140, R, Span(i32::MIN as i64, i32::MAX as i64), 0, POSITION);
            /// Input voltage, 0.1 V.
            PRESENT_INPUT_VOLTAGE: u16 = ("Present Input Voltage", 144, R, Span(0, 65535), 120, VOLTAGE);
            /// Temperature, C.
            PRESENT_TEMPERATURE: u8 = ("Present Temperature", 146, R, Span(0, 255), 30, TEMPERATURE);
        }
    };
    (@registers $(
        $(#[$doc:meta])*
        $NAME:ident: $t:ty = ($name:literal, $address:literal, $access:ident, $range:expr, $default:expr, $unit:ident);
    )*) => {
        // The registers are laid out in a module of their own, so that the names the layout
        // uses do not collide with the invoking module's, and re-exported from it.
        mod x_series_registers {
            use super::MODEL;
            use $crate::table::{
                operating_mode, Access::{Read as R, ReadWrite as RW}, ControlTable, Range,
                Range::Span, Register, Unit,
            };
            /// This model's current unit.
            const CURRENT: Unit = Unit::current(MODEL.ampere_per_current_unit);
            $(
                $(#[$doc])*
                pub const $NAME: Register<$t> =
                    Register::new($name, $address, $access, $range, $default, $crate::x_series_layout!(@unit $unit));
            )*
            /// Every named register, by address.
            pub const ALL: &[Register] = &[$($NAME.erase()),*];
            /// The model and its registers.
            pub const TABLE: ControlTable = ControlTable {
                model: MODEL,
                registers: ALL,
            };
        }
        pub use x_series_registers::*;
    };
    (@unit CURRENT) => { CURRENT };
    (@unit $unit:ident) => { Unit::$unit };
}
