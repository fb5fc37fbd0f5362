//! A serial port as a [`Port`]: a U2D2 / USB2Dynamixel, any USB-serial adapter, or a
//! pseudo-terminal; and the FTDI latency timer, which decides how long every reply waits in the
//! adapter.

use std::io::{self, Read};
use std::os::fd::{AsRawFd, BorrowedFd};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, SerialPort, TTYPort};

use crate::port::Port;

/// A serial port (a U2D2 or any USB-serial adapter, a pseudo-terminal) as a [`Port`].
pub struct Serial {
    path: PathBuf,
    baud: u32,
    /// `None` after an I/O error, until [`Port::reopen`].
    tty: Option<TTYPort>,
}

impl std::fmt::Debug for Serial {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Serial")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .field("open", &self.tty.is_some())
            .finish()
    }
}

fn open_tty(path: &Path, baud: u32) -> io::Result<TTYPort> {
    serialport::new(path.to_string_lossy(), baud)
        .timeout(Duration::from_millis(10))
        .open_native()
        .map_err(io::Error::from)
}

fn not_connected() -> io::Error {
    io::Error::new(
        io::ErrorKind::NotConnected,
        "port closed after an earlier error",
    )
}

impl Serial {
    /// Open `path` at `baud`.
    pub fn open(path: impl AsRef<Path>, baud: u32) -> io::Result<Self> {
        let path = path.as_ref().to_owned();
        let tty = open_tty(&path, baud)?;
        Ok(Serial {
            path,
            baud,
            tty: Some(tty),
        })
    }

    /// The port's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The open port, or `NotConnected` after an error.
    fn tty(&mut self) -> io::Result<&mut TTYPort> {
        self.tty.as_mut().ok_or_else(not_connected)
    }

    /// Pass `r` on, closing the port when it is an error.
    fn closing<T>(&mut self, r: io::Result<T>) -> io::Result<T> {
        if r.is_err() {
            self.tty = None;
        }
        r
    }
}

impl Port for Serial {
    type Instant = Instant;

    fn now(&self) -> Instant {
        Instant::now()
    }

    fn baud(&self) -> u32 {
        self.baud
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }

    fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        // Straight to write(2): the serial crate's writer polls the port first, and a tty's poll
        // with no input waiting flushes the kernel's receive work from a worker of ordinary
        // priority, so a real-time caller would wait on it. No tcdrain either: it would block
        // for the wire time (longer through some USB drivers), which the deadlines count.
        let r = self.tty().and_then(|t| {
            let fd = raw(t);
            let mut rest = bytes;
            while !rest.is_empty() {
                match nix::unistd::write(fd, rest) {
                    Ok(0) => return Err(io::Error::from(io::ErrorKind::WriteZero)),
                    Ok(n) => rest = &rest[n..],
                    Err(nix::errno::Errno::EINTR) => {}
                    Err(e) => return Err(io::Error::from(e)),
                }
            }
            Ok(())
        });
        self.closing(r)
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> io::Result<usize> {
        loop {
            // Past the deadline, one last look without waiting: a reply that came in time is
            // not late because this thread was (preempted between the write and the read).
            let left = deadline.saturating_duration_since(Instant::now());
            let r = self.tty().and_then(|t| {
                t.set_timeout(left).map_err(io::Error::other)?;
                t.read(buf)
            });
            match r {
                Ok(0) => {
                    let eof = Err(io::Error::new(io::ErrorKind::UnexpectedEof, "port closed"));
                    return self.closing(eof);
                }
                Ok(n) => return Ok(n),
                Err(e)
                    if e.kind() == io::ErrorKind::TimedOut
                        || e.kind() == io::ErrorKind::Interrupted =>
                {
                    if left.is_zero() {
                        return Ok(0);
                    }
                }
                Err(e) => return self.closing(Err(e)),
            }
        }
    }

    fn read_ready(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // Ask how many bytes the line discipline holds (FIONREAD), and read only those: a poll,
        // or a read that finds the tty empty, first flushes the kernel's receive work and waits
        // for the worker thread doing it, which runs at ordinary priority and can be starved
        // for milliseconds on a busy machine. Bytes that worker has not delivered yet are seen
        // at a later call.
        let r = self.tty().and_then(|t| {
            let ready = t.bytes_to_read().map_err(io::Error::from)? as usize;
            if ready == 0 || buf.is_empty() {
                return Ok(0);
            }
            let want = ready.min(buf.len());
            loop {
                match nix::unistd::read(raw(t), &mut buf[..want]) {
                    Ok(0) => {
                        return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "port closed"))
                    }
                    Ok(n) => return Ok(n),
                    Err(nix::errno::Errno::EINTR) => {}
                    Err(e) => return Err(io::Error::from(e)),
                }
            }
        });
        self.closing(r)
    }

    fn wait_until(&mut self, t: Instant) {
        let now = Instant::now();
        if t > now {
            std::thread::sleep(t - now);
        }
    }

    fn discard_input(&mut self) -> io::Result<()> {
        self.tty()?
            .clear(ClearBuffer::Input)
            .map_err(io::Error::from)
    }

    fn reopen(&mut self) -> io::Result<()> {
        self.tty = None;
        self.tty = Some(open_tty(&self.path, self.baud)?);
        Ok(())
    }
}

/// The port's descriptor, borrowed for one system call.
fn raw(tty: &TTYPort) -> BorrowedFd<'_> {
    // SAFETY: the descriptor is the open port's, and the borrow does not outlive `tty`.
    unsafe { BorrowedFd::borrow_raw(tty.as_raw_fd()) }
}

/// Where USB serial adapters appear in sysfs.
const USB_SERIAL_SYSFS: &str = "/sys/bus/usb-serial/devices";

/// The latency timer file under `sysfs` for the port at `path` (symlinks resolved), if the
/// port is a USB serial device.
fn latency_file(sysfs: &Path, path: &Path) -> Option<PathBuf> {
    let dev = std::fs::canonicalize(path).ok()?;
    let f = sysfs.join(dev.file_name()?).join("latency_timer");
    f.exists().then_some(f)
}

fn read_latency(sysfs: &Path, path: &Path) -> io::Result<Option<u32>> {
    let Some(f) = latency_file(sysfs, path) else {
        return Ok(None);
    };
    let s = std::fs::read_to_string(&f)?;
    s.trim()
        .parse()
        .map(Some)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("{}: {e}", f.display())))
}

fn write_latency(sysfs: &Path, path: &Path, ms: u32) -> io::Result<()> {
    if !(1..=255).contains(&ms) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("latency timer {ms} ms outside 1..=255"),
        ));
    }
    let f = latency_file(sysfs, path).ok_or_else(|| {
        io::Error::new(
            io::ErrorKind::NotFound,
            format!("{} is not an FTDI USB-serial port", path.display()),
        )
    })?;
    std::fs::write(f, format!("{ms}\n"))
}

/// The FTDI latency timer (ms) of the port at `path`; `None` when the port is no FTDI
/// USB-serial adapter (a pty, a CDC-ACM device).
pub fn latency_timer(path: impl AsRef<Path>) -> io::Result<Option<u32>> {
    read_latency(Path::new(USB_SERIAL_SYSFS), path.as_ref())
}

/// Set the FTDI latency timer (1..=255 ms; needs write permission on sysfs, usually root or a
/// udev rule). Fails with `NotFound` when the port is no FTDI adapter.
pub fn set_latency_timer(path: impl AsRef<Path>, ms: u32) -> io::Result<()> {
    write_latency(Path::new(USB_SERIAL_SYSFS), path.as_ref(), ms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_timer_through_a_fake_sysfs() {
        let root = std::env::temp_dir().join(format!("dxl-sysfs-{}", std::process::id()));
        let dev = root.join("dev");
        let sysfs = root.join("sys");
        std::fs::create_dir_all(sysfs.join("ttyUSB7")).unwrap();
        std::fs::create_dir_all(&dev).unwrap();
        std::fs::write(dev.join("ttyUSB7"), b"").unwrap();
        std::os::unix::fs::symlink(dev.join("ttyUSB7"), root.join("u2d2")).unwrap();
        std::fs::write(sysfs.join("ttyUSB7/latency_timer"), b"16\n").unwrap();
        let port = root.join("u2d2");
        assert_eq!(read_latency(&sysfs, &port).unwrap(), Some(16));
        write_latency(&sysfs, &port, 1).unwrap();
        assert_eq!(read_latency(&sysfs, &port).unwrap(), Some(1));
        assert_eq!(
            write_latency(&sysfs, &port, 0).unwrap_err().kind(),
            io::ErrorKind::InvalidInput
        );
        assert_eq!(read_latency(&sysfs, &dev).unwrap(), None);
        std::fs::remove_dir_all(root).unwrap();
    }
}
