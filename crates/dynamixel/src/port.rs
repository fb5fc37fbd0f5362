//! What a [`crate::transport::Bus`] needs from a byte link to the servos, as a trait: a serial
//! port ([`crate::serial::Serial`]) and the simulated bus ([`crate::sim::SimBus`]) both are one,
//! so the transport does not know which it drives.

use std::io;
use std::ops::Add;
use std::time::Duration;

/// What the transport needs from a byte link to the servos (the idea of dynamixel2's
/// `SerialPort` trait): the link owns its clock, so a simulated link can run on virtual time.
///
/// After an error a link may stay failed (a [`crate::serial::Serial`] port does: every call errs with
/// `NotConnected`) until [`Port::reopen`] succeeds; the transport reports the error either way.
pub trait Port {
    /// A point in time on the link's clock.
    type Instant: Copy + Ord + Add<Duration, Output = Self::Instant>;

    /// The link's time now.
    fn now(&self) -> Self::Instant;

    /// Bits per second on the wire.
    fn baud(&self) -> u32;

    /// What to call the link in an error message (a device path).
    fn name(&self) -> String;

    /// Send every byte (without waiting for them to leave the adapter).
    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()>;

    /// Wait until bytes arrive or `deadline` passes: `Ok(n)` with `n > 0` bytes read into
    /// `buf`, `Ok(0)` once the deadline has passed with nothing (a timeout is no error), `Err`
    /// when the link is gone. Called after the deadline, it still returns what has arrived: a
    /// reply on time is not late because the caller was.
    fn read(&mut self, buf: &mut [u8], deadline: Self::Instant) -> io::Result<usize>;

    /// The bytes that have arrived already, without waiting: `Ok(0)` when none have. A host
    /// that must not block (a control loop gathering a read's replies over several ticks) reads
    /// with this.
    fn read_ready(&mut self, buf: &mut [u8]) -> io::Result<usize>;

    /// Wait until `t` on the link's clock (return at once when it has passed): the host holds
    /// its next packet until the replies of the last read have left the half-duplex wire.
    fn wait_until(&mut self, t: Self::Instant);

    /// Drop bytes received and not read yet (stale replies before a new request).
    fn discard_input(&mut self) -> io::Result<()>;

    /// Close and open the link again, after an error showed it gone.
    fn reopen(&mut self) -> io::Result<()>;
}
