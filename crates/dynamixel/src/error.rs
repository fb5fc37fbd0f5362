//! The codec's error type: every malformed input or impossible request becomes one of these.

use core::fmt;

/// Why a packet could not be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// The output buffer is too small; `needed` bytes were required at least.
    BufferTooSmall {
        /// Bytes the packet needs (at the point of failure).
        needed: usize,
    },
    /// The packet would not fit the 16-bit LEN field or the decoder's buffer.
    TooLong {
        /// Length of the packet in bytes.
        length: usize,
        /// The largest length allowed here.
        max: usize,
    },
    /// The bytes do not start with `FF FF FD 00`.
    BadHeader,
    /// An ID outside 0..=252 and 254 (broadcast).
    BadId(u8),
    /// A LEN field too small for the packet kind (3 for instructions, 4 for status).
    BadLength(u16),
    /// The buffer ends before the length the LEN field announces.
    Truncated {
        /// Bytes the packet announces.
        needed: usize,
        /// Bytes available.
        got: usize,
    },
    /// The CRC received differs from the CRC computed over the bytes received.
    BadCrc {
        /// CRC in the packet.
        received: u16,
        /// CRC computed over the packet.
        computed: u16,
    },
    /// An instruction byte this protocol does not define.
    UnknownInstruction(u8),
    /// The parameters do not have the shape the instruction requires.
    BadParams {
        /// The instruction byte.
        instruction: u8,
        /// What is wrong.
        reason: &'static str,
    },
    /// A status packet was expected and an instruction arrived, or the reverse.
    WrongKind {
        /// The instruction byte found.
        instruction: u8,
    },
    /// A per-servo data block does not have the length announced for the transaction.
    DataLength {
        /// The servo whose data is wrong.
        id: u8,
        /// Bytes required.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::BufferTooSmall { needed } => {
                write!(f, "output buffer too small: {needed} bytes needed")
            }
            Error::TooLong { length, max } => {
                write!(f, "packet of {length} bytes exceeds the maximum {max}")
            }
            Error::BadHeader => write!(f, "packet does not start with FF FF FD 00"),
            Error::BadId(id) => write!(f, "id {id} is invalid (allowed 0..=252, 254 broadcast)"),
            Error::BadLength(l) => write!(f, "LEN field {l} is too small for the packet"),
            Error::Truncated { needed, got } => {
                write!(f, "packet truncated: {got} of {needed} bytes")
            }
            Error::BadCrc { received, computed } => {
                write!(
                    f,
                    "CRC mismatch: received {received:#06X}, computed {computed:#06X}"
                )
            }
            Error::UnknownInstruction(i) => write!(f, "unknown instruction {i:#04X}"),
            Error::BadParams {
                instruction,
                reason,
            } => {
                write!(
                    f,
                    "bad parameters for instruction {instruction:#04X}: {reason}"
                )
            }
            Error::WrongKind { instruction } => {
                write!(f, "unexpected packet kind (instruction {instruction:#04X})")
            }
            Error::DataLength { id, expected, got } => {
                write!(
                    f,
                    "data for id {id} has {got} bytes, the transaction needs {expected}"
                )
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for Error {}
