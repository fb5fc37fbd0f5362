//! What the control thread needs from the servo bus, as a trait: the Dynamixel transport
//! implements it for hardware and the simulator's pty alike, and tests can stand in a fake.
//! Methods called every tick must not allocate.

/// One servo's state as read at the state rate, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ServoReading {
    /// Present position, rad.
    pub position: f64,
    /// Present velocity, rad/s.
    pub velocity: f64,
    /// Present current, A.
    pub current: f64,
    /// Present input voltage, V.
    pub voltage: f64,
    /// Present temperature, degrees C.
    pub temperature: f64,
    /// Whether the status packet had its alert bit set (read Hardware Error Status).
    pub alert: bool,
}

/// How a bus transaction failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkError {
    /// The port is gone (cable pulled, pty closed): reopen it.
    Disconnected,
    /// No reply within the computed deadline.
    Timeout,
    /// A reply was corrupt or carried a status error.
    BadReply,
}

/// The servo bus as the control thread drives it.
pub trait ServoLink {
    /// Sync write goal positions (ticks) to `(id, goal)` pairs; no reply.
    fn write_goals(&mut self, goals: &[(u8, i32)]) -> Result<(), LinkError>;

    /// Sync read the state block of `ids` into `out` (same order), one result per servo, so that
    /// one silent servo does not lose the others. `Err` only when the port itself failed.
    fn read_states(
        &mut self,
        ids: &[u8],
        out: &mut [Result<ServoReading, LinkError>],
    ) -> Result<(), LinkError>;

    /// Read one servo's Hardware Error Status (address 70).
    fn read_hardware_error(&mut self, id: u8) -> Result<u8, LinkError>;

    /// Make servo `id`'s Return Delay Time (EEPROM, address 9) `us` microseconds, which the reply
    /// deadlines assume. Written only while its torque is off (else the servo refuses); returns
    /// whether the servo now has that delay.
    fn ensure_return_delay(&mut self, id: u8, us: u32) -> Result<bool, LinkError>;

    /// Switch torque on or off on `ids`.
    fn set_torque(&mut self, ids: &[u8], on: bool) -> Result<(), LinkError>;

    /// Arm the Bus Watchdog of `ids` (`ms`, 20 ms units; 0 disarms).
    fn set_watchdog(&mut self, ids: &[u8], ms: u32) -> Result<(), LinkError>;

    /// The servos' own position limits (rad), where they can be read.
    fn position_limits(&mut self, id: u8) -> Result<(f64, f64), LinkError>;

    /// Close and open the port again after [`LinkError::Disconnected`].
    fn reopen(&mut self) -> Result<(), LinkError>;

    /// Bus time of one sync read of `servos` servos' state blocks, us (for grouping reads so
    /// that each fits a tick).
    fn read_time_us(&self, servos: usize) -> f64;

    /// Bus time of the per-tick sync write of `servos` goals, us.
    fn write_time_us(&self, servos: usize) -> f64;
}
