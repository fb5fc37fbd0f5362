//! Control tables as typed registers, their units, the models that share one layout, and the
//! hardware error bits.
//!
//! A [`Register<T>`] knows its address, its size (from `T`, the integer it holds on the wire),
//! its access, its range and its unit, so a read returns a `T` and a write of the wrong size does
//! not compile; [`Register::to_si`] / [`Register::from_si`] convert to and from SI units with the
//! model's own unit (the current unit differs between models, say). The untyped
//! [`Register`] (`Register<Untyped>`) is what a table lists and a tool looks up by name.
//!
//! The X-series and the MX(2.0) firmware share one control table layout:
//! [`x_series_layout!`](crate::x_series_layout) describes it once, and each model is data (a
//! [`Model`]) laid out by it: [`mx64`] for the MX-64(2.0) and [`xm430`] for the XM430-W350
//! (docs/reference.md, *MX-64(2.0) control table*). Both have the same addresses, sizes and
//! access; they differ in model number, current unit, limits and a few factory defaults.
//!
//! Angles follow one convention: radians, with tick 2048 (the middle of a turn) at 0 rad,
//! positive in the servo's positive (counter-clockwise) direction (docs/reference.md, *Units*).
//!
//! ```
//! use dynamixel::table::{mx64, xm430};
//!
//! // A typed register: Present Position is an i32 on the wire, in radians once converted.
//! let p = mx64::PRESENT_POSITION.get(&3072i32.to_le_bytes()).unwrap();
//! assert!((mx64::PRESENT_POSITION.to_si(p) - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
//! // The same address on another model, with that model's current unit.
//! assert_eq!(xm430::PRESENT_CURRENT.address, mx64::PRESENT_CURRENT.address);
//! assert_eq!(xm430::PRESENT_CURRENT.to_si(100), 100.0 * 0.00269);
//! assert_eq!(mx64::TABLE.by_name("goal_position").unwrap().address, 116);
//! ```

use core::f64::consts::PI;
use core::fmt;
use core::marker::PhantomData;
use core::time::Duration;

#[macro_use]
mod layout;

/// The model number an MX-64(2.0) answers a ping with.
pub const MX64_MODEL: u16 = mx64::MODEL.number;
/// The model number an XM430-W350 answers a ping with.
pub const XM430_W350_MODEL: u16 = xm430::MODEL.number;
/// Bytes of the control table: addresses 0..=661 (the last indirect data byte).
pub const TABLE_LEN: usize = 662;
/// Ticks per revolution.
pub const TICKS_PER_REV: f64 = 4096.0;
/// The tick that is 0 rad.
pub const CENTER_TICK: i32 = 2048;
/// First RAM address; everything below is EEPROM (writable only with torque off).
pub const RAM_START: u16 = 64;

/// Where a register lives: EEPROM keeps its value over a power cycle and is locked while torque is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    /// Non-volatile, writable only with torque off.
    Eeprom,
    /// Volatile, reset to defaults on reboot.
    Ram,
}

/// Whether a host may write the register.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only.
    Read,
    /// Read and write.
    ReadWrite,
}

/// The values a write may carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// Any value from `min` to `max` inclusive.
    Span(i64, i64),
    /// One of a list (operating mode).
    OneOf(&'static [i64]),
}

impl Range {
    /// True when `v` may be written.
    pub fn contains(&self, v: i64) -> bool {
        match *self {
            Range::Span(lo, hi) => (lo..=hi).contains(&v),
            Range::OneOf(set) => set.contains(&v),
        }
    }

    /// The smallest value a write may carry.
    pub fn min(&self) -> i64 {
        match *self {
            Range::Span(lo, _) => lo,
            Range::OneOf(set) => set.iter().copied().min().unwrap_or(0),
        }
    }

    /// The largest value a write may carry.
    pub fn max(&self) -> i64 {
        match *self {
            Range::Span(_, hi) => hi,
            Range::OneOf(set) => set.iter().copied().max().unwrap_or(0),
        }
    }
}

mod sealed {
    pub trait Sealed {}
}

/// The integer a register holds on the wire (little-endian): its size and sign are the
/// register's, so a [`Register<T>`] cannot be read into or written from a value of another
/// size. Implemented for `u8`, `u16`, `i16`, `u32` and `i32`, the shapes control tables use.
pub trait WireValue: Copy + PartialEq + fmt::Debug + sealed::Sealed {
    /// Bytes on the wire.
    const SIZE: usize;
    /// Two's complement.
    const SIGNED: bool;
    /// Write the little-endian bytes into `out[..SIZE]` (which must hold them).
    fn write_le(self, out: &mut [u8]);
    /// The value from the first `SIZE` bytes of `bytes`, if there are that many.
    fn read_le(bytes: &[u8]) -> Option<Self>;
    /// Widened without loss.
    fn to_i64(self) -> i64;
    /// Narrowed from a value checked to fit (by a register's range).
    fn from_i64(v: i64) -> Self;
}

macro_rules! wire_value {
    ($($t:ty),*) => {$(
        impl sealed::Sealed for $t {}
        impl WireValue for $t {
            const SIZE: usize = core::mem::size_of::<$t>();
            const SIGNED: bool = <$t>::MIN != 0;
            #[inline]
            fn write_le(self, out: &mut [u8]) {
                out[..Self::SIZE].copy_from_slice(&self.to_le_bytes());
            }
            #[inline]
            fn read_le(bytes: &[u8]) -> Option<Self> {
                Some(<$t>::from_le_bytes(bytes.get(..Self::SIZE)?.try_into().ok()?))
            }
            #[inline]
            fn to_i64(self) -> i64 {
                i64::from(self)
            }
            #[inline]
            fn from_i64(v: i64) -> Self {
                v as $t
            }
        }
    )*};
}
wire_value!(u8, u16, i16, u32, i32);

/// The value type of a register known only at run time (from its `size` and `signed`): the
/// registers a [`ControlTable`] lists, that a tool looks up by name, are `Register<Untyped>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Untyped {}

/// A raw unit and its SI equivalent: `si = (raw - zero) * per_unit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    /// What the SI value is, for messages ("angle (rad)").
    pub quantity: &'static str,
    /// SI units per raw unit.
    pub per_unit: f64,
    /// The raw value that is SI zero (tick 2048 for positions).
    pub zero: i64,
}

impl Unit {
    /// A count or a code: the raw value is the value.
    pub const NONE: Unit = Unit::new("value", 1.0, 0);
    /// A position: 4096 ticks per turn, tick 2048 = 0 rad.
    pub const POSITION: Unit = Unit::new("angle (rad)", RAD_PER_TICK, CENTER_TICK as i64);
    /// An angle offset (homing offset): ticks, 0 = 0 rad.
    pub const ANGLE: Unit = Unit::new("angle (rad)", RAD_PER_TICK, 0);
    /// A velocity: 0.229 rpm.
    pub const VELOCITY: Unit = Unit::new("velocity (rad/s)", RAD_S_PER_VELOCITY_UNIT, 0);
    /// An acceleration: 214.577 rev/min^2.
    pub const ACCELERATION: Unit =
        Unit::new("acceleration (rad/s^2)", RAD_S2_PER_ACCELERATION_UNIT, 0);
    /// A voltage: 0.1 V.
    pub const VOLTAGE: Unit = Unit::new("voltage (V)", VOLT_PER_VOLTAGE_UNIT, 0);
    /// A temperature: 1 degree Celsius.
    pub const TEMPERATURE: Unit = Unit::new("temperature (C)", 1.0, 0);
    /// A PWM duty cycle: 885 = 100 %, as a fraction.
    pub const PWM: Unit = Unit::new("duty cycle", 1.0 / PWM_FULL, 0);
    /// The return delay: 2 us, in seconds.
    pub const RETURN_DELAY: Unit = Unit::new("time (s)", 2e-6, 0);
    /// The bus watchdog: 20 ms, in seconds.
    pub const WATCHDOG: Unit = Unit::new("time (s)", 0.02, 0);
    /// The realtime tick: 1 ms, in seconds.
    pub const MILLISECOND: Unit = Unit::new("time (s)", 1e-3, 0);

    /// A unit of `per_unit` SI units per raw unit, SI zero at `zero`.
    pub const fn new(quantity: &'static str, per_unit: f64, zero: i64) -> Unit {
        Unit {
            quantity,
            per_unit,
            zero,
        }
    }

    /// A current unit of `ampere` amperes (model dependent: 3.36 mA on an MX-64(2.0)).
    pub const fn current(ampere: f64) -> Unit {
        Unit::new("current (A)", ampere, 0)
    }

    /// The SI value of `raw`.
    pub fn to_si(&self, raw: i64) -> f64 {
        (raw - self.zero) as f64 * self.per_unit
    }

    /// The nearest raw value to `si` (half away from zero), within `min..=max`.
    pub fn to_raw(&self, si: f64, min: i64, max: i64) -> Result<i64, UnitError> {
        let x = si / self.per_unit + self.zero as f64;
        let err = UnitError {
            quantity: self.quantity,
            value: si,
            min: self.to_si(min),
            max: self.to_si(max),
        };
        if !x.is_finite() {
            return Err(err);
        }
        // Round half away from zero without libm.
        let r = if x >= 0.0 {
            (x + 0.5) as i64
        } else {
            -((-x + 0.5) as i64)
        };
        if r < min || r > max {
            return Err(err);
        }
        Ok(r)
    }
}

/// One register of a control table, holding a `T` on the wire ([`WireValue`]), or known only at
/// run time ([`Untyped`], the default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Register<T = Untyped> {
    /// The e-manual's name.
    pub name: &'static str,
    /// First byte.
    pub address: u16,
    /// Bytes (1, 2 or 4), little-endian.
    pub size: u8,
    /// EEPROM or RAM.
    pub area: Area,
    /// Writable or not.
    pub access: Access,
    /// Two's complement value.
    pub signed: bool,
    /// Values a write may carry (the firmware's static range; limits set in other registers are
    /// checked by the servo on top).
    pub range: Range,
    /// Factory default.
    pub default: i64,
    /// What one raw unit is in SI units.
    pub unit: Unit,
    value: PhantomData<fn() -> T>,
}

impl<T: WireValue> Register<T> {
    /// A register holding a `T` at `address`: size and sign come from `T`, the area from the
    /// address.
    pub const fn new(
        name: &'static str,
        address: u16,
        access: Access,
        range: Range,
        default: i64,
        unit: Unit,
    ) -> Self {
        let area = if address < RAM_START {
            Area::Eeprom
        } else {
            Area::Ram
        };
        Register {
            name,
            address,
            size: T::SIZE as u8,
            area,
            access,
            signed: T::SIGNED,
            range,
            default,
            unit,
            value: PhantomData,
        }
    }

    /// The value from the bytes at this register's address (`None` when too short).
    pub fn get(&self, bytes: &[u8]) -> Option<T> {
        T::read_le(bytes)
    }

    /// The value in SI units ([`Register::unit`]).
    pub fn to_si(&self, value: T) -> f64 {
        self.unit.to_si(value.to_i64())
    }

    /// The value nearest `si` (SI units), within the register's range.
    pub fn from_si(&self, si: f64) -> Result<T, UnitError> {
        self.unit
            .to_raw(si, self.range.min(), self.range.max())
            .map(T::from_i64)
    }
}

impl<T> Register<T> {
    /// Decode this register's value from the bytes at its address, whatever its type.
    pub fn decode(&self, bytes: &[u8]) -> Option<i64> {
        let b = bytes.get(..usize::from(self.size))?;
        let mut raw = [0u8; 8];
        raw[..b.len()].copy_from_slice(b);
        let u = u64::from_le_bytes(raw);
        let bits = 8 * u32::from(self.size);
        Some(if self.signed && u >> (bits - 1) & 1 == 1 {
            (u as i64) - (1i64 << bits)
        } else {
            u as i64
        })
    }

    /// Encode `v` into this register's bytes (the low `size` bytes of the returned array).
    pub fn encode(&self, v: i64) -> [u8; 4] {
        (v as u32).to_le_bytes()
    }

    /// The first address after this register.
    pub const fn end(&self) -> u16 {
        self.address + self.size as u16
    }

    /// The same register without its value type, as a table lists it.
    pub const fn erase(self) -> Register {
        Register {
            name: self.name,
            address: self.address,
            size: self.size,
            area: self.area,
            access: self.access,
            signed: self.signed,
            range: self.range,
            default: self.default,
            unit: self.unit,
            value: PhantomData,
        }
    }
}

/// What distinguishes one model of the shared layout from another: its identity, its current
/// unit, the limits and factory defaults that differ, and the motor's datasheet figures (which
/// the simulator drives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// The model's name.
    pub name: &'static str,
    /// The model number a ping returns.
    pub number: u16,
    /// The firmware version the simulated servo reports (a real one reports its own).
    pub firmware: u8,
    /// Amperes per current unit.
    pub ampere_per_current_unit: f64,
    /// The largest Current Limit, also its factory value (current units).
    pub current_limit: i64,
    /// The factory Velocity Limit (0.229 rpm).
    pub velocity_limit: i64,
    /// The factory Position P Gain.
    pub position_p_gain: i64,
    /// Torque at full PWM and zero speed at 12 V (N m).
    pub stall_torque: f64,
    /// Current at stall at 12 V (A).
    pub stall_current: f64,
    /// Speed at full PWM and no load at 12 V (rpm).
    pub no_load_rpm: f64,
}

/// A model's control table: the model and every named register, by address.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTable {
    /// The model.
    pub model: Model,
    /// Every named register, by address. The indirect addresses and data (168-251, 578-661)
    /// are plain read-write bytes; see [`ControlTable::is_indirect`].
    pub registers: &'static [Register],
}

impl ControlTable {
    /// The register that holds byte `address`, if any.
    pub fn register_at(&self, address: u16) -> Option<&'static Register> {
        self.registers
            .iter()
            .find(|r| (r.address..r.end()).contains(&address))
    }

    /// The register whose name matches `name` (case-insensitive, spaces, dashes or
    /// underscores).
    pub fn by_name(&self, name: &str) -> Option<&'static Register> {
        let norm = |c: char| {
            if c == '_' || c == '-' {
                ' '
            } else {
                c.to_ascii_lowercase()
            }
        };
        self.registers.iter().find(|r| {
            r.name.len() == name.len() && r.name.chars().map(norm).eq(name.chars().map(norm))
        })
    }

    /// True for the indirect address and data areas (plain read-write bytes).
    pub const fn is_indirect(address: u16) -> bool {
        matches!(address, 168..=251 | 578..=661)
    }

    /// The table whose model answers a ping with `number`, among the models this crate knows.
    pub fn for_model(number: u16) -> Option<&'static ControlTable> {
        [&mx64::TABLE, &xm430::TABLE]
            .into_iter()
            .find(|t| t.model.number == number)
    }
}

/// The values of the Operating Mode register.
pub mod operating_mode {
    /// Current (torque) control.
    pub const CURRENT: i64 = 0;
    /// Velocity control.
    pub const VELOCITY: i64 = 1;
    /// Position control within one turn, goals held within the position limits.
    pub const POSITION: i64 = 3;
    /// Multi-turn position control.
    pub const EXTENDED_POSITION: i64 = 4;
    /// Multi-turn position control with a current limit.
    pub const CURRENT_BASED_POSITION: i64 = 5;
    /// Open-loop PWM.
    pub const PWM: i64 = 16;
}

/// The bits of the Drive Mode register.
pub mod drive_mode {
    /// Bit 0: the positive direction is clockwise.
    pub const REVERSE: i64 = 1 << 0;
    /// Bit 2: profile velocity and acceleration are times (ms), not rates.
    pub const TIME_BASED: i64 = 1 << 2;
}

/// The MX-64(2.0) (ROBOTIS e-manual *MX-64T/R/AR (2.0)*; docs/reference.md, *MX-64(2.0) control
/// table*).
pub mod mx64 {
    use super::Model;
    /// The MX-64(2.0)'s figures.
    pub const MODEL: Model = Model {
        name: "MX-64(2.0)",
        number: 311,
        firmware: 0x29,
        ampere_per_current_unit: 0.00336,
        current_limit: 1941,
        velocity_limit: 435,
        position_p_gain: 850,
        stall_torque: 6.0,
        stall_current: 4.1,
        no_load_rpm: 63.0,
    };
    x_series_layout!();
}

/// The XM430-W350 (ROBOTIS e-manual *XM430-W350*): the X-series layout, a 2.69 mA current unit
/// and a Current Limit of 1193.
pub mod xm430 {
    use super::Model;
    /// The XM430-W350's figures.
    pub const MODEL: Model = Model {
        name: "XM430-W350",
        number: 1020,
        firmware: 0x30,
        ampere_per_current_unit: 0.00269,
        current_limit: 1193,
        velocity_limit: 350,
        position_p_gain: 800,
        stall_torque: 4.1,
        stall_current: 2.3,
        no_load_rpm: 46.0,
    };
    x_series_layout!();
}

/// A physical value that does not fit a register.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitError {
    /// What was converted.
    pub quantity: &'static str,
    /// The value given (in SI units).
    pub value: f64,
    /// The smallest value allowed.
    pub min: f64,
    /// The largest value allowed.
    pub max: f64,
}

impl fmt::Display for UnitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} is outside {}..={}",
            self.quantity, self.value, self.min, self.max
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for UnitError {}

/// The unit of the Return Delay Time register (address 9).
pub const RETURN_DELAY_UNIT: Duration = Duration::from_micros(2);

/// The baud rates of an MX-64(2.0), ascending; the Baud Rate register (address 8) holds the
/// index of the rate in this list.
pub const BAUD_RATES: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// The rate a Baud Rate register value selects, if it is one.
pub const fn baud_from_index(index: u8) -> Option<u32> {
    let i = index as usize;
    if i < BAUD_RATES.len() {
        Some(BAUD_RATES[i])
    } else {
        None
    }
}

/// The Baud Rate register value for `baud`, if a servo supports that rate.
pub fn baud_index(baud: u32) -> Option<u8> {
    BAUD_RATES.iter().position(|&b| b == baud).map(|i| i as u8)
}

/// The Return Delay Time a register value gives.
pub const fn return_delay(register: u8) -> Duration {
    Duration::from_micros(RETURN_DELAY_UNIT.as_micros() as u64 * register as u64)
}

/// Radians per tick.
pub const RAD_PER_TICK: f64 = 2.0 * PI / TICKS_PER_REV;
/// rad/s per velocity unit (0.229 rpm).
pub const RAD_S_PER_VELOCITY_UNIT: f64 = 0.229 * 2.0 * PI / 60.0;
/// rad/s^2 per profile acceleration unit (214.577 rev/min^2).
pub const RAD_S2_PER_ACCELERATION_UNIT: f64 = 214.577 * 2.0 * PI / 3600.0;
/// Volts per voltage unit.
pub const VOLT_PER_VOLTAGE_UNIT: f64 = 0.1;
/// The PWM value of a full duty cycle (the PWM Limit's largest value).
pub const PWM_FULL: f64 = 885.0;

// The conversions docs/reference.md, *Units* names, as the registers of the MX-64(2.0) do them
// (position, velocity and acceleration are the same on every model of the layout).

/// Ticks to radians (2048 = 0 rad).
pub fn ticks_to_rad(ticks: i32) -> f64 {
    mx64::PRESENT_POSITION.to_si(ticks)
}

/// Radians to the nearest tick (2048 = 0 rad), within the goal position register's range.
pub fn rad_to_ticks(rad: f64) -> Result<i32, UnitError> {
    mx64::GOAL_POSITION.from_si(rad)
}

/// Velocity units (0.229 rpm) to rad/s.
pub fn velocity_to_rad_s(raw: i32) -> f64 {
    mx64::PRESENT_VELOCITY.to_si(raw)
}

/// Profile acceleration units (214.577 rev/min^2) to rad/s^2.
pub fn acceleration_to_rad_s2(raw: u32) -> f64 {
    mx64::PROFILE_ACCELERATION.to_si(raw)
}

/// MX-64(2.0) current units (3.36 mA) to amperes.
pub fn current_to_ampere(raw: i16) -> f64 {
    mx64::PRESENT_CURRENT.to_si(raw)
}

/// Voltage units (0.1 V) to volts.
pub fn voltage_to_volt(raw: u16) -> f64 {
    mx64::PRESENT_INPUT_VOLTAGE.to_si(raw)
}

/// Temperature register (C) to degrees Celsius.
pub fn temperature_to_celsius(raw: u8) -> f64 {
    mx64::PRESENT_TEMPERATURE.to_si(raw)
}

/// The Hardware Error Status bits (address 70). Only a reboot clears them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct HardwareError(pub u8);

impl HardwareError {
    /// Bit 0: input voltage out of the configured range.
    pub const INPUT_VOLTAGE: u8 = 1 << 0;
    /// Bit 2: internal temperature above the limit.
    pub const OVERHEATING: u8 = 1 << 2;
    /// Bit 3: motor encoder malfunction.
    pub const MOTOR_ENCODER: u8 = 1 << 3;
    /// Bit 4: electrical shock on the circuit.
    pub const ELECTRICAL_SHOCK: u8 = 1 << 4;
    /// Bit 5: persistent load above the maximum.
    pub const OVERLOAD: u8 = 1 << 5;
    const NAMES: [(u8, &'static str); 5] = [
        (Self::INPUT_VOLTAGE, "input voltage"),
        (Self::OVERHEATING, "overheating"),
        (Self::MOTOR_ENCODER, "motor encoder"),
        (Self::ELECTRICAL_SHOCK, "electrical shock"),
        (Self::OVERLOAD, "overload"),
    ];

    /// No bit set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when every bit of `bits` is set.
    pub fn contains(self, bits: u8) -> bool {
        self.0 & bits == bits
    }

    /// Names of the set bits.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Self::NAMES
            .into_iter()
            .filter(move |(b, _)| self.0 & b != 0)
            .map(|(_, n)| n)
    }
}

impl fmt::Display for HardwareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        for (i, n) in self.names().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(n)?;
        }
        let unknown = self.0 & !0b0011_1101;
        if unknown != 0 {
            write!(f, " (unknown bits {unknown:#04X})")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn registers_are_sorted_disjoint_and_inside_the_table() {
        for table in [&mx64::TABLE, &xm430::TABLE] {
            for w in table.registers.windows(2) {
                assert!(
                    w[0].end() <= w[1].address,
                    "{} overlaps {}",
                    w[0].name,
                    w[1].name
                );
            }
            let all = table.registers.iter();
            assert!(all.clone().all(|r| usize::from(r.end()) <= TABLE_LEN));
            assert!(all
                .clone()
                .all(|r| r.range.contains(r.default) || r.access == Access::Read));
            assert!(all
                .clone()
                .all(|r| (r.area == Area::Eeprom) == (r.address < RAM_START)));
            assert_eq!(
                table.register_at(118).map(|r| r.name),
                Some("Goal Position")
            );
            assert_eq!(
                table.by_name("goal_position").map(|r| (r.address, r.size)),
                Some((116, 4))
            );
        }
    }

    /// The two models share every address, size and access, and differ where their e-manuals do.
    #[test]
    fn the_models_share_the_layout() {
        assert_eq!(mx64::TABLE.registers.len(), xm430::TABLE.registers.len());
        for (m, x) in mx64::TABLE.registers.iter().zip(xm430::TABLE.registers) {
            assert_eq!(
                (m.name, m.address, m.size, m.access, m.signed),
                (x.name, x.address, x.size, x.access, x.signed)
            );
        }
        assert_eq!(
            (mx64::MODEL_NUMBER.default, xm430::MODEL_NUMBER.default),
            (311, 1020)
        );
        assert_eq!(xm430::CURRENT_LIMIT.range, Range::Span(0, 1193));
        assert_eq!(xm430::GOAL_CURRENT.range, Range::Span(-1193, 1193));
        assert!((xm430::PRESENT_CURRENT.to_si(-1000) + 2.69).abs() < 1e-12);
        assert_eq!(ControlTable::for_model(1020), Some(&xm430::TABLE));
        assert_eq!(ControlTable::for_model(311), Some(&mx64::TABLE));
        assert_eq!(ControlTable::for_model(1), None);
    }

    #[test]
    fn typed_registers_have_the_size_of_their_type() {
        for r in mx64::TABLE.registers {
            assert!(matches!(r.size, 1 | 2 | 4), "{}", r.name);
        }
        const {
            assert!(mx64::GOAL_POSITION.size == 4 && xm430::PRESENT_CURRENT.size == 2);
            assert!(mx64::GOAL_POSITION.signed && !mx64::PROFILE_VELOCITY.signed);
        }
        assert_eq!(mx64::PRESENT_CURRENT.get(&[0xFF, 0xFF]), Some(-1i16));
        assert_eq!(mx64::MODEL_NUMBER.get(&[0x37]), None);
        // Typed and untyped decoding agree.
        let b = [0xFF, 0xFD, 0xFF, 0xFF];
        assert_eq!(
            mx64::PRESENT_VELOCITY.get(&b).map(i64::from),
            mx64::PRESENT_VELOCITY.erase().decode(&b)
        );
    }

    #[test]
    fn signed_decode() {
        assert_eq!(mx64::PRESENT_CURRENT.decode(&[0xFF, 0xFF]), Some(-1));
        assert_eq!(
            mx64::PRESENT_VELOCITY.decode(&[0xFF, 0xFD, 0xFF, 0xFF]),
            Some(-513)
        );
        assert_eq!(mx64::GOAL_POSITION.decode(&[0x00, 0x08, 0, 0]), Some(2048));
        assert_eq!(mx64::MODEL_NUMBER.decode(&[0x37]), None);
    }

    #[test]
    fn units() {
        assert_eq!(ticks_to_rad(2048), 0.0);
        assert!((ticks_to_rad(3072) - PI / 2.0).abs() < 1e-12);
        assert_eq!(rad_to_ticks(PI / 2.0), Ok(3072));
        assert!(rad_to_ticks(f64::NAN).is_err());
        assert!((velocity_to_rad_s(1) - 0.023_980_83).abs() < 1e-8);
        assert_eq!(mx64::PROFILE_VELOCITY.from_si(3.45), Ok(144));
        assert!((current_to_ampere(-1) + 0.00336).abs() < 1e-15);
        assert_eq!(
            mx64::GOAL_CURRENT.from_si(10.0).unwrap_err().max,
            1941.0 * 0.00336
        );
        assert_eq!(mx64::PROFILE_VELOCITY.from_si(-0.1).unwrap_err().min, 0.0);
        assert!((mx64::RETURN_DELAY_TIME.to_si(250) - 500e-6).abs() < 1e-15);
        assert!((mx64::PRESENT_PWM.to_si(-885) + 1.0).abs() < 1e-15);
        assert!(HardwareError(0x24).names().eq(["overheating", "overload"]));
    }

    proptest! {
        #[test]
        fn ticks_round_trip(t in -1_048_575i32..=1_048_575) {
            prop_assert_eq!(rad_to_ticks(ticks_to_rad(t)), Ok(t));
        }
        #[test]
        fn velocity_round_trip(v in -1023i32..=1023) {
            prop_assert_eq!(mx64::GOAL_VELOCITY.from_si(velocity_to_rad_s(v)), Ok(v));
        }
        /// Every register of both tables: a raw value in its range, to SI and back, is itself.
        #[test]
        fn every_register_converts_to_si_and_back(pick in any::<prop::sample::Index>(), at in 0.0f64..=1.0) {
            let all: Vec<&Register> = mx64::TABLE.registers.iter().chain(xm430::TABLE.registers).collect();
            let r = all[pick.index(all.len())];
            let (lo, hi) = (r.range.min(), r.range.max());
            let raw = lo + ((hi - lo) as f64 * at) as i64;
            prop_assert_eq!(r.unit.to_raw(r.unit.to_si(raw), lo, hi), Ok(raw), "{}", r.name);
        }
        #[test]
        fn current_round_trip_on_both_models(i in -1193i16..=1193) {
            for r in [mx64::GOAL_CURRENT, xm430::GOAL_CURRENT] {
                prop_assert_eq!(r.from_si(r.to_si(i)), Ok(i));
            }
        }
    }
}
