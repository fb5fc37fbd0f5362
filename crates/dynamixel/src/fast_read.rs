//! Fast sync read / fast bulk read replies: one status packet from the broadcast ID holding a
//! block per servo, `ERR | ID | data | CRC`, where each block's CRC runs over everything from the
//! header to the end of that block's data (the last block's CRC is the packet's). Not stuffed.
//!
//! A damaged block is reported as an error for that servo while the blocks before it stay valid.

use crate::packet::{PacketWriter, BROADCAST_ID, CRC_LEN, PREFIX_LEN, STATUS_INSTRUCTION};
use crate::status::{ErrorField, ERR_LEN};
use crate::{crc, Error};

/// Bytes of a block besides its data: ERR, ID and CRC.
pub const BLOCK_OVERHEAD: usize = ERR_LEN + 1 + CRC_LEN;

/// Bytes of a fast sync or bulk read reply: one packet holding a block per servo, `data` bytes
/// of register data in total (never stuffed).
pub const fn fast_read_reply_len(servos: usize, data: usize) -> usize {
    // Each block closes with a CRC, the last block's being the packet's own.
    PREFIX_LEN + 1 + servos * BLOCK_OVERHEAD + data
}

/// One servo's block of a fast-read reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FastBlock<'a> {
    /// The servo.
    pub id: u8,
    /// Its ERR byte.
    pub error: ErrorField,
    /// Its data.
    pub data: &'a [u8],
}

/// Iterator over the blocks of a fast-read reply, given each block's data length in order.
#[derive(Debug, Clone)]
pub struct FastBlocks<'a, I> {
    packet: &'a [u8],
    lengths: I,
    /// Start of the next block.
    pos: usize,
    /// CRC of `packet[..pos]`.
    crc: u16,
    done: bool,
}

/// Split `packet` (a whole fast-read reply as received, header to CRC) into blocks whose data
/// lengths are `lengths` (one per servo, in request order).
///
/// Each item is a block or the error that stopped the walk (not a fast-read reply, a CRC
/// mismatch, a short packet, bytes left over); after an error the iterator ends.
pub fn blocks<'a, I: Iterator<Item = usize>>(packet: &'a [u8], lengths: I) -> FastBlocks<'a, I> {
    let head = PREFIX_LEN + 1;
    let crc = crc::checksum(packet.get(..head).unwrap_or(&[]));
    FastBlocks {
        packet,
        lengths,
        pos: head,
        crc,
        done: false,
    }
}

impl<'a, I: Iterator<Item = usize>> Iterator for FastBlocks<'a, I> {
    type Item = Result<FastBlock<'a>, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let r = self.step();
        if !matches!(r, Some(Ok(_))) {
            self.done = true;
        }
        r
    }
}

impl<'a, I: Iterator<Item = usize>> FastBlocks<'a, I> {
    fn step(&mut self) -> Option<Result<FastBlock<'a>, Error>> {
        let p = self.packet;
        if p.len() < PREFIX_LEN + 1 || p[4] != BROADCAST_ID || p[7] != STATUS_INSTRUCTION {
            return Some(Err(Error::WrongKind {
                instruction: p.get(7).copied().unwrap_or(0),
            }));
        }
        let Some(n) = self.lengths.next() else {
            return (self.pos != p.len()).then_some(Err(Error::BadParams {
                instruction: STATUS_INSTRUCTION,
                reason: "reply longer than the blocks requested",
            }));
        };
        let end = self.pos + 2 + n;
        let Some(block) = p.get(self.pos..end + 2) else {
            return Some(Err(Error::Truncated {
                needed: end + 2,
                got: p.len(),
            }));
        };
        let computed = crc::update(self.crc, &block[..2 + n]);
        let received = u16::from_le_bytes([block[2 + n], block[3 + n]]);
        if computed != received {
            return Some(Err(Error::BadCrc { received, computed }));
        }
        // The running CRC continues over the block's own CRC bytes.
        self.crc = crc::update(computed, &block[2 + n..]);
        self.pos = end + 2;
        Some(Ok(FastBlock {
            id: block[1],
            error: ErrorField::from_byte(block[0]),
            data: &block[2..2 + n],
        }))
    }
}

/// Emit a fast-read reply holding `blocks` into `buf`; returns the packet length.
pub fn encode_reply(buf: &mut [u8], blocks: &[FastBlock<'_>]) -> Result<usize, Error> {
    let data = blocks.iter().map(|b| b.data.len()).sum::<usize>();
    let total = fast_read_reply_len(blocks.len(), data);
    let length = u16::try_from(total - PREFIX_LEN).map_err(|_| Error::TooLong {
        length: total,
        max: u16::MAX as usize + PREFIX_LEN,
    })?;
    let mut w = PacketWriter::start_unstuffed(buf, BROADCAST_ID, STATUS_INSTRUCTION)?;
    w.announce_length(length);
    for (i, b) in blocks.iter().enumerate() {
        if i > 0 {
            w.push_running_crc()?;
        }
        w.push(b.error.to_byte())?;
        w.push(b.id)?;
        w.push_slice(b.data)?;
    }
    w.finish()
}
