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
pub struct Pattern {
    trailing_ff: u8,
}

impl Pattern {
    /// Feed one payload byte; true when it completes `FF FF FD` (a stuffing `FD` follows it).
    #[inline(always)]
    pub fn push(&mut self, b: u8) -> bool {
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

/// Length of `data` once stuffed.
pub fn stuffed_len(data: &[u8]) -> usize {
    let mut p = Pattern::default();
    data.len() + data.iter().filter(|&&b| p.push(b)).count()
}

/// Stuff `src` into `dst`, returning the stuffed length.
///
/// Fails with [`Error::BufferTooSmall`] when `dst` cannot hold the result.
pub fn stuff(src: &[u8], dst: &mut [u8]) -> Result<usize, Error> {
    let mut p = Pattern::default();
    let mut n = 0;
    for &b in src {
        let extra = p.push(b);
        let need = n + 1 + usize::from(extra);
        let out = dst.get_mut(n..need).ok_or(Error::BufferTooSmall { needed: need })?;
        out[0] = b;
        if extra {
            out[1] = 0xFD;
        }
        n = need;
    }
    Ok(n)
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

    #[test]
    fn straddling_pattern_stuffs() {
        let mut out = [0u8; 8];
        let n = stuff(&[0xFF, 0xFF, 0xFF, 0xFD], &mut out).unwrap();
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
        let mut out = [0u8; 16];
        let n = stuff(&src, &mut out).unwrap();
        assert_eq!(&out[..n], &[0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 0xFD, 0xFD]);
        let m = unstuff_in_place(&mut out[..n]);
        assert_eq!(&out[..m], &src);
    }

    #[test]
    fn too_small_is_an_error() {
        let mut out = [0u8; 4];
        assert_eq!(stuff(&[0xFF, 0xFF, 0xFD, 0x00], &mut out), Err(Error::BufferTooSmall { needed: 5 }));
        assert_eq!(stuff(&[0xFF, 0xFF, 0xFD], &mut out[..3]), Err(Error::BufferTooSmall { needed: 4 }));
    }

    proptest! {
        #[test]
        fn round_trip(src in proptest::collection::vec(prop_oneof![Just(0xFFu8), Just(0xFD), Just(0x00), any::<u8>()], 0..64)) {
            let mut out = [0u8; 128];
            let n = stuff(&src, &mut out).unwrap();
            prop_assert_eq!(n, stuffed_len(&src));
            // No header can appear inside a stuffed payload.
            prop_assert!(!out[..n].windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]));
            let m = unstuff_in_place(&mut out[..n]);
            prop_assert_eq!(&out[..m], &src[..]);
        }
    }
}
