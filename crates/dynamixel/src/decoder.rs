//! A streaming decoder: bytes in as they arrive, whole packets out.
//!
//! Memory is bounded by the const parameter `N` (the largest packet accepted). After anything
//! wrong (an impossible ID or LEN, a packet longer than `N`, a CRC mismatch) the decoder reports
//! the error and rescans from the byte after the bad header, never skipping the length a damaged
//! header claims, so a valid packet hidden behind garbage is still found. A packet is yielded only
//! when its CRC matches.

use crate::packet::{is_valid_id, Packet, BROADCAST_ID, HEADER, PREFIX_LEN, STATUS_INSTRUCTION};
use crate::status::Status;
use crate::{crc, stuffing, Error, InstructionPacket};

/// One packet with a good CRC, borrowed from the decoder until its next call.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    bytes: &'a [u8],
    body: &'a [u8],
}

impl<'a> Frame<'a> {
    /// The packet's ID.
    pub fn id(&self) -> u8 {
        self.bytes[4]
    }
    /// The instruction byte (0x55 for status).
    pub fn instruction(&self) -> u8 {
        self.bytes[7]
    }
    /// True for a status (reply) packet.
    pub fn is_status(&self) -> bool {
        self.instruction() == STATUS_INSTRUCTION
    }
    /// True for a fast sync/bulk read reply (a status from the broadcast ID), whose body is not
    /// stuffed and is split by [`crate::fast_read`].
    pub fn is_fast_read_reply(&self) -> bool {
        self.is_status() && self.id() == BROADCAST_ID
    }
    /// The body after the instruction byte, unstuffed (left as received for a fast-read reply).
    pub fn body(&self) -> &'a [u8] {
        self.body
    }
    /// The whole packet as received, header to CRC.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }
    /// As a typed status packet.
    pub fn status(&self) -> Result<Status<'a>, Error> {
        Status::parse(self.id(), self.instruction(), self.body)
    }
    /// As a typed instruction packet.
    pub fn instruction_packet(&self) -> Result<InstructionPacket<'a>, Error> {
        if self.is_status() {
            return Err(Error::WrongKind {
                instruction: STATUS_INSTRUCTION,
            });
        }
        Ok(InstructionPacket {
            id: self.id(),
            instruction: crate::Instruction::parse(self.instruction(), self.body)?,
        })
    }
}

/// Streaming Protocol 2.0 decoder holding at most `N` bytes (the largest packet it accepts).
#[derive(Debug, Clone)]
pub struct Decoder<const N: usize = 1024> {
    raw: [u8; N],
    len: usize,
    body: [u8; N],
    /// Bytes of the last yielded frame, dropped at the next call.
    yielded: usize,
}

impl<const N: usize> Default for Decoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

enum Scan {
    NeedMore,
    Frame { total: usize, body_len: usize },
    Bad(Error),
}

impl<const N: usize> Decoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Decoder {
            raw: [0; N],
            len: 0,
            body: [0; N],
            yielded: 0,
        }
    }

    /// Forget buffered bytes (a servo does this after an inter-byte gap over 1.5 ms).
    pub fn reset(&mut self) {
        self.len = 0;
        self.yielded = 0;
    }

    /// Bytes buffered towards the next packet.
    pub fn buffered(&self) -> usize {
        self.len - self.yielded
    }

    /// Take bytes from the front of `input` (advancing it) until a packet or an error is ready.
    ///
    /// Returns `None` when `input` is used up without a complete packet; call again with more.
    /// Typical use: `while let Some(r) = dec.decode(&mut input) { ... }`.
    pub fn decode<'d>(&'d mut self, input: &mut &[u8]) -> Option<Result<Frame<'d>, Error>> {
        if self.yielded > 0 {
            self.drop_front(self.yielded);
            self.yielded = 0;
        }
        loop {
            let take = (N - self.len).min(input.len());
            self.raw[self.len..self.len + take].copy_from_slice(&input[..take]);
            self.len += take;
            *input = &input[take..];
            match self.scan() {
                Scan::NeedMore if input.is_empty() => return None,
                Scan::NeedMore => continue,
                Scan::Bad(e) => return Some(Err(e)),
                Scan::Frame { total, body_len } => {
                    self.yielded = total;
                    return Some(Ok(Frame {
                        bytes: &self.raw[..total],
                        body: &self.body[..body_len],
                    }));
                }
            }
        }
    }

    fn drop_front(&mut self, n: usize) {
        self.raw.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// Align the buffer on a header (keeping a partial one at the end) and try to take a packet.
    fn scan(&mut self) -> Scan {
        let start = find_header(&self.raw[..self.len]);
        if start > 0 {
            self.drop_front(start);
        }
        let b = &self.raw[..self.len];
        if b.len() < PREFIX_LEN {
            return Scan::NeedMore;
        }
        let id = b[4];
        let length = u16::from_le_bytes([b[5], b[6]]);
        let total = PREFIX_LEN + usize::from(length);
        let bad = if !is_valid_id(id) {
            Some(Error::BadId(id))
        } else if length < 3 {
            Some(Error::BadLength(length))
        } else if total > N {
            Some(Error::TooLong {
                length: total,
                max: N,
            })
        } else {
            None
        };
        if let Some(e) = bad {
            self.drop_front(1);
            return Scan::Bad(e);
        }
        if b.len() < total {
            return Scan::NeedMore;
        }
        let received = u16::from_le_bytes([b[total - 2], b[total - 1]]);
        let computed = crc::checksum(&b[..total - 2]);
        if received != computed {
            self.drop_front(1);
            return Scan::Bad(Error::BadCrc { received, computed });
        }
        let packet = match Packet::new_checked(&b[..total]) {
            Ok(p) => p,
            Err(e) => {
                self.drop_front(1);
                return Scan::Bad(e);
            }
        };
        let raw_body = packet.raw_body();
        let n = raw_body.len();
        self.body[..n].copy_from_slice(raw_body);
        let body_len = if packet.is_status() && packet.id() == BROADCAST_ID {
            n
        } else {
            stuffing::unstuff_in_place(&mut self.body[..n])
        };
        Scan::Frame { total, body_len }
    }
}

/// Index of the first (possibly partial, at the end) header, or `b.len()` minus what cannot start one.
fn find_header(b: &[u8]) -> usize {
    let mut i = 0;
    while let Some(off) = b[i..].iter().position(|&x| x == 0xFF) {
        i += off;
        let rest = &b[i..];
        let n = rest.len().min(4);
        if rest[..n] == HEADER[..n] {
            return i;
        }
        i += 1;
    }
    b.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    const PING: [u8; 10] = [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E];

    #[test]
    fn byte_at_a_time() {
        let mut d: Decoder<64> = Decoder::new();
        let mut got = 0;
        for &b in PING.iter().chain(PING.iter()) {
            let mut one: &[u8] = &[b];
            while let Some(r) = d.decode(&mut one) {
                assert_eq!(r.unwrap().bytes(), &PING);
                got += 1;
            }
        }
        assert_eq!(got, 2);
    }

    #[test]
    fn a_false_header_claiming_a_long_length_does_not_hide_the_next_packet() {
        // A fake header with LEN 40 followed by a real ping: the ping must still come out.
        let mut s = [0u8; 7 + 10];
        s[..7].copy_from_slice(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 40, 0]);
        s[7..].copy_from_slice(&PING);
        let mut d: Decoder<64> = Decoder::new();
        let mut input: &[u8] = &s;
        let mut frames = 0;
        let mut errors = 0;
        // The fake header is only disproved once 47 bytes are in; feed padding after the ping.
        let pad = [0u8; 40];
        let mut pad_in: &[u8] = &pad;
        while let Some(r) = d.decode(&mut input) {
            match r {
                Ok(_) => frames += 1,
                Err(_) => errors += 1,
            }
        }
        while let Some(r) = d.decode(&mut pad_in) {
            match r {
                Ok(f) => {
                    assert_eq!(f.bytes(), &PING);
                    frames += 1
                }
                Err(e) => {
                    assert!(matches!(e, Error::BadCrc { .. }));
                    errors += 1
                }
            }
        }
        assert_eq!((frames, errors), (1, 1));
    }

    #[test]
    fn oversize_packets_are_rejected_within_bounds() {
        let mut d: Decoder<16> = Decoder::new();
        let mut input: &[u8] = &[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x30, 0x00, 0x01];
        assert_eq!(
            d.decode(&mut input).unwrap().err(),
            Some(Error::TooLong {
                length: 55,
                max: 16
            })
        );
        assert!(d.decode(&mut input).is_none());
    }
}
