//! Status (reply) packets: `55 | ERR | params`, with the ERR byte typed as an alert flag apart
//! from an error number.

use crate::packet::{PacketWriter, MIN_PACKET_LEN, STATUS_INSTRUCTION};
use crate::Error;

/// Bytes of a status body before its parameters: the ERR byte.
pub const ERR_LEN: usize = 1;
/// Parameter bytes of a ping's reply: model number (2) and firmware version (1).
pub const PING_PARAMS_LEN: usize = 3;

/// Bytes of a status packet with `params` parameter bytes (before byte stuffing).
pub const fn status_len(params: usize) -> usize {
    MIN_PACKET_LEN + ERR_LEN + params
}

/// The error number in bits 0-6 of a status packet's ERR byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorNumber {
    /// 1: the instruction failed.
    ResultFail,
    /// 2: undefined instruction, or action without reg write.
    Instruction,
    /// 3: the servo saw a CRC mismatch.
    Crc,
    /// 4: a value outside the register's range.
    DataRange,
    /// 5: data shorter than the register it addresses.
    DataLength,
    /// 6: a value beyond a configured limit.
    DataLimit,
    /// 7: write to a read-only register, read past the table, EEPROM with torque on.
    Access,
    /// A number this protocol does not define (8..=127).
    Other(u8),
}

impl ErrorNumber {
    /// The number as it is on the wire, or None for 0 (no error).
    pub const fn from_number(n: u8) -> Option<Self> {
        Some(match n & 0x7F {
            0 => return None,
            1 => ErrorNumber::ResultFail,
            2 => ErrorNumber::Instruction,
            3 => ErrorNumber::Crc,
            4 => ErrorNumber::DataRange,
            5 => ErrorNumber::DataLength,
            6 => ErrorNumber::DataLimit,
            7 => ErrorNumber::Access,
            x => ErrorNumber::Other(x),
        })
    }

    /// The wire number (1..=127).
    pub const fn number(self) -> u8 {
        match self {
            ErrorNumber::ResultFail => 1,
            ErrorNumber::Instruction => 2,
            ErrorNumber::Crc => 3,
            ErrorNumber::DataRange => 4,
            ErrorNumber::DataLength => 5,
            ErrorNumber::DataLimit => 6,
            ErrorNumber::Access => 7,
            ErrorNumber::Other(x) => x & 0x7F,
        }
    }
}

impl core::fmt::Display for ErrorNumber {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ErrorNumber::ResultFail => f.write_str("result fail"),
            ErrorNumber::Instruction => f.write_str("instruction error"),
            ErrorNumber::Crc => f.write_str("CRC error"),
            ErrorNumber::DataRange => f.write_str("data range error"),
            ErrorNumber::DataLength => f.write_str("data length error"),
            ErrorNumber::DataLimit => f.write_str("data limit error"),
            ErrorNumber::Access => f.write_str("access error"),
            ErrorNumber::Other(x) => write!(f, "error number {x}"),
        }
    }
}

/// The ERR byte of a status packet.
///
/// `alert` (bit 7) says the servo has a hardware error (read Hardware Error Status); it does not
/// make the reply itself wrong. `error` says the instruction was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorField {
    /// Bit 7: a hardware error is latched in the servo.
    pub alert: bool,
    /// Bits 0-6: why the instruction failed, if it did.
    pub error: Option<ErrorNumber>,
}

impl ErrorField {
    /// No alert, no error.
    pub const OK: ErrorField = ErrorField {
        alert: false,
        error: None,
    };

    /// Decode an ERR byte.
    pub const fn from_byte(b: u8) -> Self {
        ErrorField {
            alert: b & 0x80 != 0,
            error: ErrorNumber::from_number(b & 0x7F),
        }
    }

    /// Encode as an ERR byte.
    pub const fn to_byte(self) -> u8 {
        let n = match self.error {
            Some(e) => e.number(),
            None => 0,
        };
        n | if self.alert { 0x80 } else { 0 }
    }
}

/// A typed status packet, borrowing its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status<'a> {
    /// The replying servo.
    pub id: u8,
    /// The ERR byte.
    pub error: ErrorField,
    /// Parameters (unstuffed).
    pub params: &'a [u8],
}

impl<'a> Status<'a> {
    /// Parse from a packet's ID, instruction byte and unstuffed body (`ERR | params`).
    pub fn parse(id: u8, instruction: u8, body: &'a [u8]) -> Result<Self, Error> {
        if instruction != STATUS_INSTRUCTION {
            return Err(Error::WrongKind { instruction });
        }
        match body.split_first() {
            Some((&err, params)) => Ok(Status {
                id,
                error: ErrorField::from_byte(err),
                params,
            }),
            None => Err(Error::BadLength(3)),
        }
    }

    /// Bytes of the packet before byte stuffing (smoltcp's `buffer_len`).
    pub fn buffer_len(&self) -> usize {
        status_len(self.params.len())
    }

    /// Emit into `buf`, stuffed; returns the packet length.
    pub fn emit(&self, buf: &mut [u8]) -> Result<usize, Error> {
        let mut w = PacketWriter::start(buf, self.id, STATUS_INSTRUCTION)?;
        w.push(self.error.to_byte())?;
        w.push_slice(self.params)?;
        w.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_err_byte_round_trips() {
        for b in 0..=255u8 {
            let f = ErrorField::from_byte(b);
            assert_eq!(f.to_byte(), b);
            assert_eq!(f.alert, b >= 0x80);
            assert_eq!(f.error.is_none(), b & 0x7F == 0);
        }
        assert_eq!(ErrorField::from_byte(0x87).error, Some(ErrorNumber::Access));
    }
}
