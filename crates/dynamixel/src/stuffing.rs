//! Byte stuffing of Protocol 2.0.
//!
//! From the instruction byte to the last parameter, every `FF FF FD` of the payload is followed by
//! an extra `FD` on the wire, so that no header (`FF FF FD 00`) can appear inside a packet. The
//! pattern is matched on the payload bytes themselves, so it may straddle two values: `FF FF FF FD`
//! stuffs to `FF FF FF FD FD` (the trailing-`FF` count saturates at two instead of restarting).

use crate::Error;

/// Tracks the end of the unstuffed byte stream to recognise `FF FF FD`.
///
/// The pattern cannot overlap itself (its suffix `FD` is no prefix), so after a match the state
/// simply restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Pattern {
    trailing_ff: u8,
}

impl Pattern {
    /// Feed one payload byte; true when it completes `FF FF FD` (a stuffing `FD` follows it).
    #[inline(always)]
    fn push(&mut self, b: u8) -> bool {
        match b {
            0xFF => {
                self.trailing_ff = if self.trailing_ff == 0 { 1 } else { 2 };
                false
            }
            0xFD if self.trailing_ff == 2 => {
                self.trailing_ff = 0;
                true
            }
            _ => {
                self.trailing_ff = 0;
                false
            }
        }
    }
}

/// Length of `data` once stuffed (to size a buffer).
pub fn stuffed_len(data: &[u8]) -> usize {
    let mut p = Pattern::default();
    data.len() + data.iter().filter(|&&b| p.push(b)).count()
}

/// Stuff the first `len` bytes of `buf` in place; returns the stuffed length.
///
/// A match ends at every `FD` preceded by two `FF` of the payload (a match ends in `FD`, so its
/// bytes never start another), which lets the bytes move backwards in one pass. Payloads
/// without the pattern cost one scan. Fails when `buf` has no room for the extra bytes.
pub fn stuff_in_place(buf: &mut [u8], len: usize) -> Result<usize, Error> {
    let data = &buf[..len];
    let matches =
        |i: usize| i >= 2 && data[i] == 0xFD && data[i - 1] == 0xFF && data[i - 2] == 0xFF;
    let extra = (2..len).filter(|&i| matches(i)).count();
    if extra == 0 {
        return Ok(len);
    }
    let total = len + extra;
    if buf.len() < total {
        return Err(Error::BufferTooSmall { needed: total });
    }
    let mut w = total;
    for r in (0..len).rev() {
        let b = buf[r];
        if b == 0xFD && r >= 2 && buf[r - 1] == 0xFF && buf[r - 2] == 0xFF {
            w -= 1;
            buf[w] = 0xFD;
        }
        w -= 1;
        buf[w] = b;
    }
    Ok(total)
}

/// Remove stuffing in place and return the unstuffed length.
///
/// A correctly stuffed payload has an `FD` after every `FF FF FD`; that `FD` is dropped. When a
/// sender forgot to stuff (the official Python SDK does so whenever stuffing would lengthen a
/// packet) the byte after the pattern is kept, which recovers what that sender meant. On correctly
/// stuffed input both readings agree.
pub fn unstuff_in_place(buf: &mut [u8]) -> usize {
    let mut p = Pattern::default();
    let mut w = 0;
    let mut skip_fd = false;
    for r in 0..buf.len() {
        let b = buf[r];
        if skip_fd {
            skip_fd = false;
            if b == 0xFD {
                continue;
            }
        }
        buf[w] = b;
        w += 1;
        skip_fd = p.push(b);
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn unstuffed(mut v: [u8; 16], n: usize) -> ([u8; 16], usize) {
        let m = unstuff_in_place(&mut v[..n]);
        (v, m)
    }

    /// Stuff `src` into a fresh buffer.
    fn stuffed(src: &[u8]) -> ([u8; 128], usize) {
        let mut out = [0u8; 128];
        out[..src.len()].copy_from_slice(src);
        let n = stuff_in_place(&mut out, src.len()).unwrap();
        (out, n)
    }

    #[test]
    fn straddling_pattern_stuffs() {
        let (out, n) = stuffed(&[0xFF, 0xFF, 0xFF, 0xFD]);
        assert_eq!(&out[..n], &[0xFF, 0xFF, 0xFF, 0xFD, 0xFD]);
        let mut b = [0u8; 16];
        b[..5].copy_from_slice(&[0xFF, 0xFF, 0xFF, 0xFD, 0xFD]);
        let (u, m) = unstuffed(b, 5);
        assert_eq!(&u[..m], &[0xFF, 0xFF, 0xFF, 0xFD]);
    }

    #[test]
    fn the_sdk_misread_payload_round_trips() {
        // FF FF FD FF FD FD: one pattern at the start only.
        let src = [0xFF, 0xFF, 0xFD, 0xFF, 0xFD, 0xFD];
        let (mut out, n) = stuffed(&src);
        assert_eq!(&out[..n], &[0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFD, 0xFD]);
        let m = unstuff_in_place(&mut out[..n]);
        assert_eq!(&out[..m], &src);
    }

    #[test]
    fn too_small_is_an_error() {
        let mut out = [0xFF, 0xFF, 0xFD, 0x00];
        assert_eq!(
            stuff_in_place(&mut out, 4),
            Err(Error::BufferTooSmall { needed: 5 })
        );
        assert_eq!(
            stuff_in_place(&mut out[..3], 3),
            Err(Error::BufferTooSmall { needed: 4 })
        );
    }

    proptest! {
        #[test]
        fn round_trip(src in proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFD), Just(0x00), any::<u8>()], 0..64)) {
            let (mut out, n) = stuffed(&src);
            prop_assert_eq!(n, stuffed_len(&src));
            // No header can appear inside a stuffed payload.
            prop_assert!(!out[..n].windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]));
            // Stuffed bytes are the source with an FD after each FF FF FD, nothing else.
            let mut expect = Vec::new();
            for (i, &b) in src.iter().enumerate() {
                expect.push(b);
                if i >= 2 && src[i - 2..=i] == [0xFF, 0xFF, 0xFD] {
                    expect.push(0xFD);
                }
            }
            prop_assert_eq!(&out[..n], &expect[..]);
            let m = unstuff_in_place(&mut out[..n]);
            prop_assert_eq!(&out[..m], &src[..]);
        }
    }
}
