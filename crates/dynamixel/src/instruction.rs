//! Instruction packets: one typed [`Instruction`] per instruction of Protocol 2.0, parsed from
//! bytes ([`Instruction::parse`]) and emitted into a caller's buffer ([`Instruction::emit`])
//! without allocating.
//!
//! Every view is built from parts the same way, whether it was received or is to be sent: a sync
//! write from [`SyncWriteEntry`]s ([`SyncWrite::new`], or [`SyncWrite::from_values`] for one
//! typed value per servo), a bulk read from [`BulkReadEntry`]s, a bulk write from
//! [`BulkWriteEntry`]s; iterating a view yields those entries again, and a view built from parts
//! equals the same view parsed back from its packet.
//!
//! ```
//! use dynamixel::instruction::{Instruction, SyncWrite, SyncWriteEntry};
//! use dynamixel::BROADCAST_ID;
//!
//! let entries = [
//!     SyncWriteEntry { id: 1, data: &2048i32.to_le_bytes() },
//!     SyncWriteEntry { id: 2, data: &1024i32.to_le_bytes() },
//! ];
//! let ins = Instruction::SyncWrite(SyncWrite::new(116, 4, &entries).unwrap());
//! let mut buf = [0u8; 64];
//! let n = ins.emit(BROADCAST_ID, &mut buf).unwrap();
//! assert_eq!(n, ins.buffer_len());
//! // Parsed back, it is the same instruction.
//! let mut decoder: dynamixel::Decoder = dynamixel::Decoder::new();
//! let frame = decoder.decode(&mut &buf[..n]).unwrap().unwrap();
//! assert_eq!(frame.instruction_packet().unwrap().instruction, ins);
//! ```
//!
//! Every instruction knows its packet length before it is built ([`Instruction::buffer_len`]),
//! from the formulas of [`crate::timing`].

use crate::packet::{PacketWriter, MIN_PACKET_LEN};
use crate::table::WireValue;
use crate::Error;

/// Bytes of a start address: the parameters of a write begin with it.
pub const ADDRESS_LEN: usize = 2;
/// Bytes of an address and a length: a read's parameters, the head of a sync read or write.
pub const RANGE_LEN: usize = ADDRESS_LEN + 2;
/// Bytes of one bulk read entry, and of a bulk write entry's head: ID, address, length.
pub const BULK_READ_ENTRY_LEN: usize = 1 + RANGE_LEN;

/// Bytes of an instruction packet with `params` parameter bytes (before byte stuffing).
pub const fn instruction_len(params: usize) -> usize {
    MIN_PACKET_LEN + params
}

/// Bytes of a sync read (or fast sync read) request to `servos` servos.
pub const fn sync_read_len(servos: usize) -> usize {
    instruction_len(RANGE_LEN + servos)
}

/// Bytes of a sync write of `data_len` bytes to each of `servos` servos.
pub const fn sync_write_len(servos: usize, data_len: usize) -> usize {
    instruction_len(RANGE_LEN + servos * (1 + data_len))
}

/// Bytes of a bulk read (or fast bulk read) request of `entries` ranges.
pub const fn bulk_read_len(entries: usize) -> usize {
    instruction_len(entries * BULK_READ_ENTRY_LEN)
}

/// Bytes of a bulk write of `entries` ranges carrying `data` bytes in total.
pub const fn bulk_write_len(entries: usize, data: usize) -> usize {
    instruction_len(entries * BULK_READ_ENTRY_LEN + data)
}

/// How the servos answer a read from several of them: a sync read (0x82) or bulk read (0x92)
/// gets one status packet per servo, a fast sync read (0x8A) or fast bulk read (0x9A) one packet
/// from the broadcast ID holding every servo's block ([`crate::fast_read`]), which saves a
/// header and a turnaround per servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ReadKind {
    /// Sync or bulk read: a status packet per servo, each after its own turnaround.
    #[default]
    Plain,
    /// Fast sync or bulk read: one combined packet, the servos' blocks back to back.
    Fast,
}

impl ReadKind {
    /// The bulk read request of `ranges`.
    pub const fn bulk(self, ranges: BulkRead<'_>) -> Instruction<'_> {
        match self {
            ReadKind::Plain => Instruction::BulkRead(ranges),
            ReadKind::Fast => Instruction::FastBulkRead(ranges),
        }
    }

    /// The sync read request: `length` bytes at `address` of each of `ids`.
    pub const fn instruction(self, address: u16, length: u16, ids: &[u8]) -> Instruction<'_> {
        match self {
            ReadKind::Plain => Instruction::SyncRead {
                address,
                length,
                ids,
            },
            ReadKind::Fast => Instruction::FastSyncRead {
                address,
                length,
                ids,
            },
        }
    }

    /// The answer to a read of `length` bytes from each of `servos` servos: how many packets,
    /// each after a turnaround and the return delay, and their bytes in all (before stuffing,
    /// which a fast-read reply never has).
    pub const fn replies(self, servos: usize, length: usize) -> (usize, usize) {
        match self {
            ReadKind::Plain => (servos, servos * crate::status::status_len(length)),
            ReadKind::Fast => (
                if servos == 0 { 0 } else { 1 },
                crate::fast_read::fast_read_reply_len(servos, servos * length),
            ),
        }
    }
}

/// Instruction bytes.
pub mod code {
    /// Is a servo there; model and firmware.
    pub const PING: u8 = 0x01;
    /// Read a range of the control table.
    pub const READ: u8 = 0x02;
    /// Write a range of the control table.
    pub const WRITE: u8 = 0x03;
    /// Write later, on action.
    pub const REG_WRITE: u8 = 0x04;
    /// Execute a registered write.
    pub const ACTION: u8 = 0x05;
    /// Restore factory settings.
    pub const FACTORY_RESET: u8 = 0x06;
    /// Restart the servo.
    pub const REBOOT: u8 = 0x08;
    /// Clear the multi-turn count.
    pub const CLEAR: u8 = 0x10;
    /// Store or restore the control table.
    pub const CONTROL_TABLE_BACKUP: u8 = 0x20;
    /// Read the same range of several servos.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same range of several servos.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Sync read answered by one combined packet.
    pub const FAST_SYNC_READ: u8 = 0x8A;
    /// Read different ranges of several servos.
    pub const BULK_READ: u8 = 0x92;
    /// Write different ranges of several servos.
    pub const BULK_WRITE: u8 = 0x93;
    /// Bulk read answered by one combined packet.
    pub const FAST_BULK_READ: u8 = 0x9A;
}

/// The fixed key that must follow the option byte of a clear instruction.
pub const CLEAR_KEY: [u8; 4] = [0x44, 0x58, 0x4C, 0x22];
/// The fixed key ("CTRL") that must follow the option byte of a control table backup.
pub const BACKUP_KEY: [u8; 4] = [0x43, 0x54, 0x52, 0x4C];

/// What a factory reset keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ResetMode {
    /// 0xFF: reset everything, ID included.
    All,
    /// 0x01: keep the ID.
    ExceptId,
    /// 0x02: keep the ID and the baud rate.
    ExceptIdAndBaud,
}

impl ResetMode {
    /// The parameter byte.
    pub const fn byte(self) -> u8 {
        match self {
            ResetMode::All => 0xFF,
            ResetMode::ExceptId => 0x01,
            ResetMode::ExceptIdAndBaud => 0x02,
        }
    }
    fn from_byte(b: u8) -> Option<Self> {
        match b {
            0xFF => Some(ResetMode::All),
            0x01 => Some(ResetMode::ExceptId),
            0x02 => Some(ResetMode::ExceptIdAndBaud),
            _ => None,
        }
    }
}

/// Direction of a control table backup.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BackupOp {
    /// 0x01: store the table.
    Store,
    /// 0x02: restore it.
    Restore,
}

/// One servo's block of a sync write: its ID and the data for the common range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SyncWriteEntry<'a> {
    /// The servo.
    pub id: u8,
    /// Bytes written at the sync write's address (as many as its length says).
    pub data: &'a [u8],
}

/// One servo's range in a bulk read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BulkReadEntry {
    /// The servo.
    pub id: u8,
    /// First address.
    pub address: u16,
    /// Bytes to read.
    pub length: u16,
}

/// One servo's write in a bulk write: its ID, its own address and its own data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BulkWriteEntry<'a> {
    /// The servo.
    pub id: u8,
    /// First address.
    pub address: u16,
    /// Bytes to write there.
    pub data: &'a [u8],
}

/// Where a view's entries come from: the parameters of a received packet (validated by
/// [`Instruction::parse`]), or the caller's entries (checked by the view's `new`). A view of
/// either kind iterates, compares and emits the same way, so a packet built from parts and the
/// same packet parsed back are equal.
#[derive(Debug, Clone, Copy)]
enum Source<'a, E> {
    Wire(&'a [u8]),
    Parts(&'a [E]),
}

impl<'a, E: Copy> Source<'a, E> {
    /// The wire bytes cut into entries by `cut`, or the parts as they are: one iterator type
    /// for both (one of the two halves is always empty).
    fn iter<I: Iterator<Item = E> + 'a>(
        self,
        cut: impl FnOnce(&'a [u8]) -> I,
    ) -> impl Iterator<Item = E> + 'a {
        let (wire, parts): (&'a [u8], &'a [E]) = match self {
            Source::Wire(w) => (w, &[]),
            Source::Parts(p) => (&[], p),
        };
        cut(wire).chain(parts.iter().copied())
    }
}

fn bad_params(instruction: u8, reason: &'static str) -> Error {
    Error::BadParams {
        instruction,
        reason,
    }
}

/// Sync write parameters: one address and length, then one [`SyncWriteEntry`] per servo.
#[derive(Debug, Clone, Copy)]
pub struct SyncWrite<'a> {
    address: u16,
    length: u16,
    blocks: Source<'a, SyncWriteEntry<'a>>,
}

impl<'a> SyncWrite<'a> {
    /// `length` bytes at `address` of each entry's servo: every entry's data must have
    /// `length` bytes ([`Error::DataLength`]), and there must be at least one entry and one
    /// byte ([`Error::BadParams`]), as [`Instruction::parse`] requires of a received one.
    pub fn new(
        address: u16,
        length: u16,
        entries: &'a [SyncWriteEntry<'a>],
    ) -> Result<Self, Error> {
        if length == 0 || entries.is_empty() {
            return Err(bad_params(
                code::SYNC_WRITE,
                "sync write needs at least one servo and one byte",
            ));
        }
        if let Some(e) = entries.iter().find(|e| e.data.len() != usize::from(length)) {
            return Err(Error::DataLength {
                id: e.id,
                expected: usize::from(length),
                got: e.data.len(),
            });
        }
        Ok(SyncWrite {
            address,
            length,
            blocks: Source::Parts(entries),
        })
    }

    /// One `value` per servo at `address`, their little-endian bytes packed into `scratch`
    /// (`(1 + T::SIZE)` bytes per servo): the allocation-free way to build a control loop's
    /// per-tick goals, which [`crate::transport::Bus::sync_write`] takes.
    pub fn from_values<T: WireValue>(
        address: u16,
        values: &[(u8, T)],
        scratch: &'a mut [u8],
    ) -> Result<Self, Error> {
        let per = 1 + T::SIZE;
        let needed = per * values.len();
        let blocks = scratch
            .get_mut(..needed)
            .ok_or(Error::BufferTooSmall { needed })?;
        if values.is_empty() {
            return Err(bad_params(
                code::SYNC_WRITE,
                "sync write needs at least one servo",
            ));
        }
        for (block, &(id, v)) in blocks.chunks_exact_mut(per).zip(values) {
            block[0] = id;
            v.write_le(&mut block[1..]);
        }
        Ok(SyncWrite {
            address,
            length: T::SIZE as u16,
            blocks: Source::Wire(blocks),
        })
    }

    /// Number of servos written.
    pub fn servos(&self) -> usize {
        match self.blocks {
            Source::Wire(w) => w.len() / (1 + usize::from(self.length)),
            Source::Parts(p) => p.len(),
        }
    }
    /// First address written.
    pub fn address(&self) -> u16 {
        self.address
    }
    /// Bytes written to each servo.
    pub fn length(&self) -> u16 {
        self.length
    }
    /// The entries, in packet order.
    pub fn iter(&self) -> impl Iterator<Item = SyncWriteEntry<'a>> + 'a {
        let per = 1 + usize::from(self.length);
        self.blocks.iter(move |w| {
            w.chunks_exact(per).map(|c| SyncWriteEntry {
                id: c[0],
                data: &c[1..],
            })
        })
    }
}

impl PartialEq for SyncWrite<'_> {
    fn eq(&self, other: &Self) -> bool {
        (self.address, self.length) == (other.address, other.length) && self.iter().eq(other.iter())
    }
}
impl Eq for SyncWrite<'_> {}

/// Bulk read parameters: one [`BulkReadEntry`] (5 bytes on the wire) per servo.
#[derive(Debug, Clone, Copy)]
pub struct BulkRead<'a> {
    entries: Source<'a, BulkReadEntry>,
}

impl<'a> BulkRead<'a> {
    /// Read each entry's range; at least one entry ([`Error::BadParams`]).
    pub fn new(entries: &'a [BulkReadEntry]) -> Result<Self, Error> {
        if entries.is_empty() {
            return Err(bad_params(
                code::BULK_READ,
                "bulk read needs at least one entry",
            ));
        }
        Ok(BulkRead {
            entries: Source::Parts(entries),
        })
    }
    /// Number of entries.
    pub fn entries(&self) -> usize {
        match self.entries {
            Source::Wire(w) => w.len() / BULK_READ_ENTRY_LEN,
            Source::Parts(p) => p.len(),
        }
    }
    /// The entries in order.
    pub fn iter(&self) -> impl Iterator<Item = BulkReadEntry> + 'a {
        self.entries.iter(|w| {
            w.chunks_exact(BULK_READ_ENTRY_LEN).map(|c| BulkReadEntry {
                id: c[0],
                address: u16::from_le_bytes([c[1], c[2]]),
                length: u16::from_le_bytes([c[3], c[4]]),
            })
        })
    }
}

impl PartialEq for BulkRead<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.iter().eq(other.iter())
    }
}
impl Eq for BulkRead<'_> {}

/// Bulk write parameters: one [`BulkWriteEntry`] (`id | address | length | data` on the wire)
/// per servo.
#[derive(Debug, Clone, Copy)]
pub struct BulkWrite<'a> {
    entries: Source<'a, BulkWriteEntry<'a>>,
}

impl<'a> BulkWrite<'a> {
    /// Write each entry's data at its address: at least one entry ([`Error::BadParams`]), each
    /// with at most 65535 bytes ([`Error::TooLong`]).
    pub fn new(entries: &'a [BulkWriteEntry<'a>]) -> Result<Self, Error> {
        if entries.is_empty() {
            return Err(bad_params(
                code::BULK_WRITE,
                "bulk write needs at least one entry",
            ));
        }
        if let Some(e) = entries
            .iter()
            .find(|e| e.data.len() > usize::from(u16::MAX))
        {
            return Err(Error::TooLong {
                length: e.data.len(),
                max: usize::from(u16::MAX),
            });
        }
        Ok(BulkWrite {
            entries: Source::Parts(entries),
        })
    }
    /// Number of entries.
    pub fn entries(&self) -> usize {
        self.iter().count()
    }
    /// Data bytes of all entries together.
    pub fn data_len(&self) -> usize {
        self.iter().map(|e| e.data.len()).sum()
    }
    /// The entries in order.
    pub fn iter(&self) -> impl Iterator<Item = BulkWriteEntry<'a>> + 'a {
        self.entries.iter(|mut rest| {
            core::iter::from_fn(move || {
                let (head, tail) = rest.split_at_checked(BULK_READ_ENTRY_LEN)?;
                let n = usize::from(u16::from_le_bytes([head[3], head[4]]));
                let (data, tail) = tail.split_at_checked(n)?;
                rest = tail;
                Some(BulkWriteEntry {
                    id: head[0],
                    address: u16::from_le_bytes([head[1], head[2]]),
                    data,
                })
            })
        })
    }

    /// True when `raw` is whole entries.
    fn validate(raw: &[u8]) -> bool {
        let mut rest = raw;
        while !rest.is_empty() {
            let Some((head, tail)) = rest.split_at_checked(BULK_READ_ENTRY_LEN) else {
                return false;
            };
            let n = usize::from(u16::from_le_bytes([head[3], head[4]]));
            let Some((_, tail)) = tail.split_at_checked(n) else {
                return false;
            };
            rest = tail;
        }
        true
    }
}

impl PartialEq for BulkWrite<'_> {
    fn eq(&self, other: &Self) -> bool {
        self.iter().eq(other.iter())
    }
}
impl Eq for BulkWrite<'_> {}

/// A typed instruction, borrowing its data from the packet or the caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Instruction<'a> {
    /// 0x01.
    Ping,
    /// 0x02.
    Read {
        /// First address.
        address: u16,
        /// Bytes.
        length: u16,
    },
    /// 0x03.
    Write {
        /// First address.
        address: u16,
        /// Bytes to write.
        data: &'a [u8],
    },
    /// 0x04.
    RegWrite {
        /// First address.
        address: u16,
        /// Bytes to write on action.
        data: &'a [u8],
    },
    /// 0x05.
    Action,
    /// 0x06.
    FactoryReset(ResetMode),
    /// 0x08.
    Reboot,
    /// 0x10 with option 0x01: clear the multi-turn count.
    ClearMultiTurn,
    /// 0x20.
    ControlTableBackup(BackupOp),
    /// 0x82.
    SyncRead {
        /// First address.
        address: u16,
        /// Bytes per servo.
        length: u16,
        /// Servos, in reply order.
        ids: &'a [u8],
    },
    /// 0x83.
    SyncWrite(SyncWrite<'a>),
    /// 0x8A.
    FastSyncRead {
        /// First address.
        address: u16,
        /// Bytes per servo.
        length: u16,
        /// Servos, in block order.
        ids: &'a [u8],
    },
    /// 0x92.
    BulkRead(BulkRead<'a>),
    /// 0x93.
    BulkWrite(BulkWrite<'a>),
    /// 0x9A.
    FastBulkRead(BulkRead<'a>),
}

fn u16_at(p: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([p[i], p[i + 1]])
}

impl<'a> Instruction<'a> {
    /// Parse from an instruction byte and unstuffed parameters.
    pub fn parse(instruction: u8, p: &'a [u8]) -> Result<Self, Error> {
        let bad = |reason| Err(bad_params(instruction, reason));
        Ok(match instruction {
            code::PING if p.is_empty() => Instruction::Ping,
            code::PING => return bad("ping takes no parameters"),
            code::READ if p.len() == RANGE_LEN => Instruction::Read {
                address: u16_at(p, 0),
                length: u16_at(p, 2),
            },
            code::READ => return bad("read takes address and length (4 bytes)"),
            code::WRITE | code::REG_WRITE => {
                if p.len() <= ADDRESS_LEN {
                    return bad("write needs an address and at least one data byte");
                }
                let (address, data) = (u16_at(p, 0), &p[ADDRESS_LEN..]);
                if instruction == code::WRITE {
                    Instruction::Write { address, data }
                } else {
                    Instruction::RegWrite { address, data }
                }
            }
            code::ACTION if p.is_empty() => Instruction::Action,
            code::ACTION => return bad("action takes no parameters"),
            code::FACTORY_RESET => match p {
                [b] => match ResetMode::from_byte(*b) {
                    Some(m) => Instruction::FactoryReset(m),
                    None => return bad("reset mode must be 0xFF, 0x01 or 0x02"),
                },
                _ => return bad("factory reset takes one mode byte"),
            },
            code::REBOOT if p.is_empty() => Instruction::Reboot,
            code::REBOOT => return bad("reboot takes no parameters"),
            code::CLEAR => match p {
                [0x01, key @ ..] if key == CLEAR_KEY => Instruction::ClearMultiTurn,
                _ => return bad("clear takes option 0x01 and the key 44 58 4C 22"),
            },
            code::CONTROL_TABLE_BACKUP => match p {
                [op @ (0x01 | 0x02), key @ ..] if key == BACKUP_KEY => {
                    Instruction::ControlTableBackup(if *op == 1 {
                        BackupOp::Store
                    } else {
                        BackupOp::Restore
                    })
                }
                _ => return bad("backup takes 0x01 (store) or 0x02 (restore) and the key CTRL"),
            },
            code::SYNC_READ | code::FAST_SYNC_READ => {
                if p.len() <= RANGE_LEN {
                    return bad("sync read needs address, length and at least one id");
                }
                let (address, length, ids) = (u16_at(p, 0), u16_at(p, 2), &p[RANGE_LEN..]);
                if instruction == code::SYNC_READ {
                    Instruction::SyncRead {
                        address,
                        length,
                        ids,
                    }
                } else {
                    Instruction::FastSyncRead {
                        address,
                        length,
                        ids,
                    }
                }
            }
            code::SYNC_WRITE => {
                if p.len() < RANGE_LEN {
                    return bad("sync write needs address and length");
                }
                let (address, length, blocks) = (u16_at(p, 0), u16_at(p, 2), &p[RANGE_LEN..]);
                if length == 0 || blocks.is_empty() || blocks.len() % (1 + usize::from(length)) != 0
                {
                    return bad("sync write blocks must be id + length bytes each");
                }
                Instruction::SyncWrite(SyncWrite {
                    address,
                    length,
                    blocks: Source::Wire(blocks),
                })
            }
            code::BULK_READ | code::FAST_BULK_READ => {
                if p.is_empty() || !p.len().is_multiple_of(BULK_READ_ENTRY_LEN) {
                    return bad("bulk read entries are 5 bytes each (id, address, length)");
                }
                let r = BulkRead {
                    entries: Source::Wire(p),
                };
                if instruction == code::BULK_READ {
                    Instruction::BulkRead(r)
                } else {
                    Instruction::FastBulkRead(r)
                }
            }
            code::BULK_WRITE => {
                if p.is_empty() || !BulkWrite::validate(p) {
                    return bad("bulk write entries are id, address, length and length data bytes");
                }
                Instruction::BulkWrite(BulkWrite {
                    entries: Source::Wire(p),
                })
            }
            other => return Err(Error::UnknownInstruction(other)),
        })
    }

    /// The instruction byte.
    pub fn code(&self) -> u8 {
        match self {
            Instruction::Ping => code::PING,
            Instruction::Read { .. } => code::READ,
            Instruction::Write { .. } => code::WRITE,
            Instruction::RegWrite { .. } => code::REG_WRITE,
            Instruction::Action => code::ACTION,
            Instruction::FactoryReset(_) => code::FACTORY_RESET,
            Instruction::Reboot => code::REBOOT,
            Instruction::ClearMultiTurn => code::CLEAR,
            Instruction::ControlTableBackup(_) => code::CONTROL_TABLE_BACKUP,
            Instruction::SyncRead { .. } => code::SYNC_READ,
            Instruction::SyncWrite(_) => code::SYNC_WRITE,
            Instruction::FastSyncRead { .. } => code::FAST_SYNC_READ,
            Instruction::BulkRead(_) => code::BULK_READ,
            Instruction::BulkWrite(_) => code::BULK_WRITE,
            Instruction::FastBulkRead(_) => code::FAST_BULK_READ,
        }
    }

    /// Bytes of this instruction's packet (smoltcp's `buffer_len`): what [`Instruction::emit`]
    /// writes, unless byte stuffing adds one byte after each `FF FF FD` in the body (only data
    /// can hold that pattern: a multi-turn goal of -131073, say).
    pub fn buffer_len(&self) -> usize {
        match *self {
            Instruction::Ping | Instruction::Action | Instruction::Reboot => instruction_len(0),
            Instruction::Read { .. } => instruction_len(RANGE_LEN),
            Instruction::Write { data, .. } | Instruction::RegWrite { data, .. } => {
                instruction_len(ADDRESS_LEN + data.len())
            }
            Instruction::FactoryReset(_) => instruction_len(1),
            Instruction::ClearMultiTurn => instruction_len(1 + CLEAR_KEY.len()),
            Instruction::ControlTableBackup(_) => instruction_len(1 + BACKUP_KEY.len()),
            Instruction::SyncRead { ids, .. } | Instruction::FastSyncRead { ids, .. } => {
                sync_read_len(ids.len())
            }
            Instruction::SyncWrite(s) => sync_write_len(s.servos(), usize::from(s.length)),
            Instruction::BulkRead(b) | Instruction::FastBulkRead(b) => bulk_read_len(b.entries()),
            Instruction::BulkWrite(b) => bulk_write_len(b.entries(), b.data_len()),
        }
    }

    /// Emit as a packet to `id` into `buf`; returns the packet length.
    pub fn emit(&self, id: u8, buf: &mut [u8]) -> Result<usize, Error> {
        let mut w = PacketWriter::start(buf, id, self.code())?;
        match *self {
            Instruction::Ping | Instruction::Action | Instruction::Reboot => {}
            Instruction::Read { address, length } => {
                w.push_u16(address)?;
                w.push_u16(length)?;
            }
            Instruction::Write { address, data } | Instruction::RegWrite { address, data } => {
                w.push_u16(address)?;
                w.push_slice(data)?;
            }
            Instruction::FactoryReset(m) => w.push(m.byte())?,
            Instruction::ClearMultiTurn => {
                w.push(0x01)?;
                w.push_slice(&CLEAR_KEY)?;
            }
            Instruction::ControlTableBackup(op) => {
                w.push(if op == BackupOp::Store { 1 } else { 2 })?;
                w.push_slice(&BACKUP_KEY)?;
            }
            Instruction::SyncRead {
                address,
                length,
                ids,
            }
            | Instruction::FastSyncRead {
                address,
                length,
                ids,
            } => {
                w.push_u16(address)?;
                w.push_u16(length)?;
                w.push_slice(ids)?;
            }
            Instruction::SyncWrite(s) => {
                w.push_u16(s.address)?;
                w.push_u16(s.length)?;
                for e in s.iter() {
                    w.push(e.id)?;
                    w.push_slice(e.data)?;
                }
            }
            Instruction::BulkRead(b) | Instruction::FastBulkRead(b) => {
                for e in b.iter() {
                    w.push(e.id)?;
                    w.push_u16(e.address)?;
                    w.push_u16(e.length)?;
                }
            }
            Instruction::BulkWrite(b) => {
                for e in b.iter() {
                    w.push(e.id)?;
                    w.push_u16(e.address)?;
                    // At most u16::MAX bytes: checked by `BulkWrite::new` or by the packet.
                    w.push_u16(e.data.len() as u16)?;
                    w.push_slice(e.data)?;
                }
            }
        }
        w.finish()
    }
}

/// A typed instruction and the ID it is sent to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InstructionPacket<'a> {
    /// Destination servo or [`crate::packet::BROADCAST_ID`].
    pub id: u8,
    /// What to do.
    pub instruction: Instruction<'a>,
}

impl InstructionPacket<'_> {
    /// Bytes of the packet before byte stuffing ([`Instruction::buffer_len`]).
    pub fn buffer_len(&self) -> usize {
        self.instruction.buffer_len()
    }

    /// Emit into `buf`; returns the packet length.
    pub fn emit(&self, buf: &mut [u8]) -> Result<usize, Error> {
        self.instruction.emit(self.id, buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packet::BROADCAST_ID;

    #[test]
    fn views_check_their_parts() {
        let e = [
            SyncWriteEntry {
                id: 1,
                data: &[0, 0, 0, 0],
            },
            SyncWriteEntry {
                id: 2,
                data: &[0, 0],
            },
        ];
        assert_eq!(
            SyncWrite::new(116, 4, &e),
            Err(Error::DataLength {
                id: 2,
                expected: 4,
                got: 2
            })
        );
        assert!(matches!(
            SyncWrite::new(116, 4, &[]),
            Err(Error::BadParams { .. })
        ));
        assert!(matches!(BulkRead::new(&[]), Err(Error::BadParams { .. })));
        assert!(matches!(BulkWrite::new(&[]), Err(Error::BadParams { .. })));
        let mut scratch = [0u8; 4];
        assert_eq!(
            SyncWrite::from_values(116, &[(1, 7i32)], &mut scratch),
            Err(Error::BufferTooSmall { needed: 5 })
        );
    }

    /// Values packed by `from_values` and the same bytes given as entries make one packet.
    #[test]
    fn typed_values_and_entries_emit_the_same_packet() {
        let (mut a, mut b, mut scratch) = ([0u8; 64], [0u8; 64], [0u8; 64]);
        let v = [(1u8, -131_073i32), (2, 7)];
        let typed = SyncWrite::from_values(116, &v, &mut scratch).unwrap();
        let na = Instruction::SyncWrite(typed)
            .emit(BROADCAST_ID, &mut a)
            .unwrap();
        let d = [v[0].1.to_le_bytes(), v[1].1.to_le_bytes()];
        let e = [
            SyncWriteEntry { id: 1, data: &d[0] },
            SyncWriteEntry { id: 2, data: &d[1] },
        ];
        let parts = SyncWrite::new(116, 4, &e).unwrap();
        assert_eq!(typed, parts);
        let nb = Instruction::SyncWrite(parts)
            .emit(BROADCAST_ID, &mut b)
            .unwrap();
        assert_eq!(&a[..na], &b[..nb]);
        // -131073 is FF FD FF FF: stuffed once.
        assert_eq!(na, sync_write_len(2, 4) + 1);
    }

    #[test]
    fn malformed_parameters_are_typed_errors() {
        assert!(matches!(
            Instruction::parse(code::READ, &[1, 2, 3]),
            Err(Error::BadParams { .. })
        ));
        assert!(matches!(
            Instruction::parse(code::SYNC_WRITE, &[0x74, 0, 4, 0, 1, 2]),
            Err(Error::BadParams { .. })
        ));
        assert!(matches!(
            Instruction::parse(code::BULK_WRITE, &[1, 0x74, 0, 4, 0, 1]),
            Err(Error::BadParams { .. })
        ));
        assert!(matches!(
            Instruction::parse(code::CLEAR, &[1, 0, 0, 0, 0]),
            Err(Error::BadParams { .. })
        ));
        assert_eq!(
            Instruction::parse(0x77, &[]),
            Err(Error::UnknownInstruction(0x77))
        );
    }
}
